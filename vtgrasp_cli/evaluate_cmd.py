"""``vtgrasp evaluate``: the paper's experiments -> results.csv, report.md, plots."""

from __future__ import annotations

import shlex
from pathlib import Path

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from stages.evaluate import EvaluateConfig
from vtgrasp_cli.options import default, parse_methods


def evaluate_command(
    out: Path = typer.Option(..., "--out", help="Evaluation folder (runs/, results, report)."),
    experiment: str = typer.Option(
        default(EvaluateConfig, "experiment"), "--experiment", help="grasping or contact."
    ),
    methods: str = typer.Option(
        None, "--methods", help="Comma list of ours,b1,b2,b3,b4,b5 (default: the experiment's)."
    ),
    objects: str = typer.Option(
        default(EvaluateConfig, "objects"), "--objects", help="Object set or folder of meshes."
    ),
    object_names: list[str] = typer.Option(
        None, "--object", help="Evaluate this object (repeatable; default: the experiment's)."
    ),
    poses: int = typer.Option(
        None, "--poses", help="Yaws per object in [0, 360) (default 3; contact: 5)."
    ),
    models: Path = typer.Option(None, "--models", help="Checkpoints folder (default: shipped)."),
    seed: int = typer.Option(default(EvaluateConfig, "seed"), "--seed", help="Random seed."),
    workers: int = typer.Option(
        default(EvaluateConfig, "workers"),
        "--workers",
        min=0,
        help="Scenes at once, each in a fresh process (OMPL seeds once per process, so a "
        "fresh one keeps arm paths reproducible); 0: in this process.",
    ),
    executor: str = typer.Option(
        default(EvaluateConfig, "executor"), "--executor", help="local (process pool) or ray."
    ),
    address: str = typer.Option(None, "--address", help="Ray cluster address (with ray)."),
    paper_faithful: bool = typer.Option(
        default(EvaluateConfig, "paper_faithful"),
        "--paper-faithful",
        help="The paper's planners: plan-preshape's objective, Eq. 5 on SDF^ alone (no table cut).",
    ),
    prefer_opposed: int = typer.Option(
        default(EvaluateConfig, "prefer_opposed"),
        "--prefer-opposed",
        min=1,
        help="Beyond the paper: ours' plan-preshape takes, of its first N feasible candidates, "
        "the one whose checked contacts oppose best; 1: the first (the paper's order).",
    ),
    approach_sdf: bool = typer.Option(
        default(EvaluateConfig, "approach_sdf"),
        "--approach-sdf",
        help="Beyond the paper (opt-in): plan-preshape keeps the hand off SDF^ at the "
        "preshape and on the arm path's final approach.",
    ),
    pool_score: str = typer.Option(
        default(EvaluateConfig, "pool_score"),
        "--pool-score",
        help="How --prefer-opposed's pool is ranked: opposition (the checked contacts' "
        "opposition angle) or weight (beyond the paper: the weight they hold at SDF^'s "
        "centroid).",
    ),
    contact_sdf: str = typer.Option(
        default(EvaluateConfig, "contact_sdf"),
        "--contact-sdf",
        help="SDF^ of every method but B4: pointsdf, visible-mesh or true-mesh (oracle).",
    ),
    hc_threshold: float = typer.Option(
        default(EvaluateConfig, "hc_threshold"),
        "--hc-threshold",
        min=0.0,
        max=1.0,
        help="Lift only if h_c >= this (default 0: h_c recorded, never gating, as the paper's "
        "experiments; execute gates at 0.5).",
    ),
    regrasp: int = typer.Option(
        default(EvaluateConfig, "regrasp"),
        "--regrasp",
        min=0,
        help="Beyond the paper: after an h_c rejection, replan and try again up to N times "
        "(needs --hc-threshold above 0); the row is the last attempt's.",
    ),
    squeeze: str = typer.Option(
        default(EvaluateConfig, "squeeze"),
        "--squeeze",
        help="normal (tips along their pad normals), joints (paper), force (a flexor push "
        "regulated by touch), centroid (tip forces towards the tips' centroid on the joint PD) or "
        "balanced (internal forces inside the contacts' friction cones, on the joint PD).",
    ),
    physics: Path = typer.Option(
        None, "--physics", help="Physics config (TOML or YAML; default: the built-in values)."
    ),
    no_pictures: bool = typer.Option(False, "--no-pictures", help="Skip grasp/tactile.png."),
) -> None:
    """Run an experiment (resumable) -> OUT/results.csv, report.md and PNG plots."""
    from stages import evaluate

    config = EvaluateConfig(
        out=out,
        experiment=experiment,
        methods=parse_methods(methods),
        objects=objects,
        object_names=tuple(object_names) if object_names else None,
        poses=poses,
        models=models,
        seed=seed,
        workers=workers,
        executor=executor,
        ray_address=address,
        paper_faithful=paper_faithful,
        prefer_opposed=prefer_opposed,
        approach_sdf=approach_sdf,
        pool_score=pool_score,
        contact_sdf=contact_sdf,
        hc_threshold=hc_threshold,
        regrasp=regrasp,
        squeeze=squeeze,
        pictures=not no_pictures,
        physics=physics,
        command=None,
    )
    flags = [
        ("--experiment", experiment),
        ("--methods", methods),
        ("--objects", objects),
        *(("--object", name) for name in object_names or ()),
        ("--poses", poses),
        ("--models", models),
        ("--seed", seed),
        ("--workers", workers),
        ("--executor", executor),
        ("--address", address),
        ("--prefer-opposed", prefer_opposed),
        ("--pool-score", None if pool_score == "opposition" else pool_score),
        ("--contact-sdf", contact_sdf),
        ("--hc-threshold", hc_threshold),
        ("--regrasp", regrasp or None),
        ("--squeeze", squeeze),
        ("--physics", physics),
        ("--out", out),
    ]
    words = ["vtgrasp", "evaluate"] + [str(w) for f, v in flags if v is not None for w in (f, v)]
    words += ["--paper-faithful"] * paper_faithful + ["--no-pictures"] * no_pictures
    words += ["--approach-sdf"] * approach_sdf
    config.command = shlex.join(words)
    evaluate.resolve(config)  # bad input: one line before the progress bar opens
    columns = (
        TextColumn("[bold]evaluate"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} episodes"),
        TextColumn("executed {task.fields[executed]}  success {task.fields[success]}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns) as bar:
        task = bar.add_task("evaluate", total=None, executed=0, success="-")

        def report(done: int, total: int, successes: int, executed: int) -> None:
            ratio = f"{successes}/{done} ({successes / done:.0%})" if done else "-"
            bar.update(task, completed=done, total=total, executed=executed, success=ratio)

        result = evaluate.run(config, progress=report)
    rows = result.rows
    wins = sum(bool(r["success"]) for r in rows)
    errors = sum(r["outcome_status"] == "error" for r in rows)
    line = f"{len(rows)} episodes ({result.ran} scenes run now), success {wins}/{len(rows)}"
    if errors:
        line += f", {errors} errors (rerun to retry)"
    typer.echo(f"{line} -> {out / evaluate.REPORT_FILE}")
