"""``vtgrasp collect``: simulated grasp trials into grasps.h5."""

from __future__ import annotations

import time
from pathlib import Path

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from stages.collect import CollectConfig
from vtgrasp_cli.options import default


def collect_command(
    objects: str = typer.Option(..., "--objects", help="Object set (train, ycb-like) or folder."),
    grasps: int = typer.Option(..., "--grasps", help="Executed grasps to collect."),
    out: Path = typer.Option(..., "--out", help="grasps.h5 to write."),
    seed: int = typer.Option(default(CollectConfig, "seed"), "--seed", help="Random seed."),
    workers: int = typer.Option(
        default(CollectConfig, "workers"),
        "--workers",
        min=1,
        help="Trials at once (1: in this process; trials need no fresh process, unlike "
        "evaluate's scenes).",
    ),
    executor: str = typer.Option(
        default(CollectConfig, "executor"), "--executor", help="local (process pool) or ray."
    ),
    address: str = typer.Option(None, "--address", help="Ray cluster address (with ray)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an interrupted file."),
    chunk: int = typer.Option(
        default(CollectConfig, "chunk"), "--chunk", min=1, help="Trials per written chunk."
    ),
    physics: Path = typer.Option(
        None, "--physics", help="Physics config (TOML or YAML; default: the built-in values)."
    ),
    back_offs: str = typer.Option(
        "0",
        "--back-offs",
        help="m, comma list: each heuristic preshape is also tried this much further back "
        "along its approach, in order (e.g. 0,0.015,0.03,0.045; default 0: Lu's standoffs).",
    ),
) -> None:
    """Collect grasps with heuristic preshapes and Eq. 5 on the true mesh (paper §V-A), each
    executed by the episode engine as `vtgrasp execute --controller b5` would."""
    from stages import collect
    from stages.errors import InputError

    try:
        backs = tuple(float(v) for v in back_offs.split(","))
    except ValueError:
        raise InputError(f"--back-offs must be a comma list of metres, got {back_offs!r}") from None
    config = CollectConfig(
        objects=objects,
        grasps=grasps,
        out=out,
        seed=seed,
        workers=workers,
        executor=executor,
        ray_address=address,
        resume=resume,
        chunk=chunk,
        physics=physics,
        back_offs=backs,
    )
    start = time.perf_counter()
    columns = (
        TextColumn("[bold]collect"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TextColumn("{task.fields[rate]:.2f} grasps/s  success {task.fields[ratio]:.0%}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns) as bar:
        task = bar.add_task("collect", total=grasps, rate=0.0, ratio=0.0)
        baseline: dict[str, int] = {}  # grasps already in a resumed file

        def report(n_grasps: int, n_success: int, trials: int) -> None:
            baseline.setdefault("grasps", n_grasps)
            elapsed = max(time.perf_counter() - start, 1e-9)
            bar.update(
                task,
                completed=n_grasps,
                rate=(n_grasps - baseline["grasps"]) / elapsed,
                ratio=n_success / max(n_grasps, 1),
            )

        path = collect.run(config, progress=report)
    typer.echo(f"wrote {path}")
