"""``vtgrasp collect``: simulated grasp trials into grasps.h5."""

from __future__ import annotations

import time
from pathlib import Path

import typer

from stages.collect import EXECUTORS, CollectConfig
from vtgrasp_cli.options import choices, default
from vtgrasp_cli.stage_config import (
    StageOptions,
    artifact_out,
    build_config,
    config_option,
    from_option,
)


def _back_offs(text: str) -> tuple[float, ...]:
    """``"0,0.015"`` -> ``(0.0, 0.015)``; InputError (one line) for anything else."""
    from stages.errors import InputError

    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--back-offs must be a comma list of metres, got {text!r}") from None


Executor = choices("Executor", EXECUTORS)

COLLECT = StageOptions(
    stage="collect",
    config_class=CollectConfig,
    fields={
        **{
            name: name
            for name in (
                "objects",
                "grasps",
                "out",
                "seed",
                "workers",
                "executor",
                "resume",
                "chunk",
                "physics",
                "back_offs",
            )
        },
        "address": "ray_address",
    },
    convert={"back_offs": _back_offs},
    location=artifact_out,
)
"""Which option sets which field of :class:`CollectConfig`."""


def collect_command(
    ctx: typer.Context,
    objects: str = typer.Option(None, "--objects", help="Object set (train, ycb-like) or folder."),
    grasps: int = typer.Option(None, "--grasps", help="Executed grasps to collect."),
    out: Path = typer.Option(None, "--out", help="grasps.h5 to write."),
    seed: int = typer.Option(default(CollectConfig, "seed"), "--seed", help="Random seed."),
    workers: int = typer.Option(
        default(CollectConfig, "workers"),
        "--workers",
        min=0,
        help="Worker processes (trials need no fresh process, unlike evaluate's scenes); 0: in "
        "this process.",
    ),
    executor: Executor = typer.Option(
        default(CollectConfig, "executor"),
        "--executor",
        help="local: a process pool on this machine; ray: Ray tasks.",
    ),
    address: str = typer.Option(None, "--address", help="Ray cluster address (with ray)."),
    resume: bool = typer.Option(
        default(CollectConfig, "resume"),
        "--resume/--no-resume",
        help="Continue an interrupted file (its recorded settings must match).",
    ),
    chunk: int = typer.Option(
        default(CollectConfig, "chunk"), "--chunk", min=1, help="Trials per written chunk."
    ),
    physics: Path = typer.Option(
        None, "--physics", help="Physics config (TOML or YAML; default: the built-in values)."
    ),
    back_offs: str = typer.Option(
        ",".join(f"{v:g}" for v in default(CollectConfig, "back_offs")),
        "--back-offs",
        help="m, comma list: each heuristic preshape is also tried this much further back "
        "along its approach, in order (e.g. 0,0.015,0.03,0.045; default 0: Lu's standoffs).",
    ),
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Collect executed grasps of heuristic preshapes with true-mesh contacts, into OUT.

    Each preshape is Lu's bounding-box heuristic, its contacts Eq. 5 on the true mesh (paper
    §V-A), and each grasp is executed by the episode engine as `vtgrasp execute --controller
    b5` would."""

    config = build_config(ctx, COLLECT)
    path = _collect_with_progress(config)
    typer.echo(f"wrote {path}")


def _collect_with_progress(config: CollectConfig) -> Path:
    """Collect under a progress bar (grasps, rate of this run, success ratio)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from stages import collect

    start = time.perf_counter()
    columns = (
        TextColumn("[bold]collect"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TextColumn("{task.fields[rate]:.2f} grasps/s  success {task.fields[ratio]:.0%}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns) as bar:
        task = bar.add_task("collect", total=config.grasps, rate=0.0, ratio=0.0)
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

        return collect.run(config, progress=report)
