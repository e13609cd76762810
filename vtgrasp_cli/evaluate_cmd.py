"""``vtgrasp evaluate``: the paper's experiments -> results.csv, report.md, plots."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from stages.evaluate import EXPERIMENTS, METHODS, EvaluateConfig
from vtgrasp_cli.options import choices, comma_choices, comma_metavar, default
from vtgrasp_cli.stage_config import (
    StageOptions,
    artifact_folder_out,
    build_config,
    command_line,
    config_option,
    from_option,
)

Experiment = choices("Experiment", EXPERIMENTS)

EVALUATE = StageOptions(
    stage="evaluate",
    config_class=EvaluateConfig,
    fields={
        "out": "out",
        "experiment": "experiment",
        "methods": "methods",
        "objects": "objects",
        "object_names": "object_names",
        "poses": "poses",
        "models": "models",
        "seed": "seed",
        "workers": "workers",
        "physics": "physics",
    },
    convert={"object_names": lambda names: tuple(names) or None},
    location=artifact_folder_out,
)
"""Which option sets which field of :class:`EvaluateConfig`. The other fields (the squeeze, the
h_c gate and regrasps, the contacts' SDF^, the paper's planners, pictures, Ray) are config keys
(``--config FILE``; presets in ``data/configs/evaluate/``; docs/config-reference.md)."""


def _methods_help() -> str:
    """``--methods``' help: every registered method with its one-line summary."""
    listed = "; ".join(f"{name}: {m.summary}" for name, m in METHODS.items())
    return f"Methods to run, a comma list (default: the experiment's). {listed}."


OutOption = Annotated[
    Path, typer.Option("--out", help="Evaluation folder (runs/, results, report).")
]
ExperimentOption = Annotated[
    Experiment,
    typer.Option(
        "--experiment",
        help="grasping: 18 objects at 3 yaws; contact: 5 objects at 5 poses (the paper's).",
    ),
]
MethodsOption = Annotated[
    str,
    typer.Option(
        "--methods",
        parser=comma_choices(METHODS),
        metavar=comma_metavar(METHODS),
        help=_methods_help(),
    ),
]
ObjectsOption = Annotated[
    str, typer.Option("--objects", help="Object set (train, ycb-like) or folder of meshes.")
]
ObjectNamesOption = Annotated[
    list[str],
    typer.Option(
        "--object",
        metavar="NAME",
        help="Evaluate this object (repeatable; default: the experiment's).",
    ),
]
PosesOption = Annotated[
    int, typer.Option("--poses", help="Yaws per object in [0, 360) (default 3; contact: 5).")
]
ModelsOption = Annotated[
    Path, typer.Option("--models", help="Checkpoints folder (default: shipped).")
]
SeedOption = Annotated[int, typer.Option("--seed", help="Random seed.")]
WorkersOption = Annotated[
    int,
    typer.Option(
        "--workers",
        min=0,
        help="Worker processes, each scene in a fresh one (OMPL seeds once per process, so a "
        "fresh one keeps arm paths reproducible); 0: in this process, for debugging (arm "
        "paths after the first plan differ from a run with workers).",
    ),
]
PhysicsOption = Annotated[
    Path,
    typer.Option("--physics", help="Physics config (TOML or YAML; default: the built-in values)."),
]


def evaluate_command(
    ctx: typer.Context,
    out: OutOption = None,
    experiment: ExperimentOption = default(EvaluateConfig, "experiment"),
    methods: MethodsOption = None,
    objects: ObjectsOption = default(EvaluateConfig, "objects"),
    object_names: ObjectNamesOption = None,
    poses: PosesOption = None,
    models: ModelsOption = None,
    seed: SeedOption = default(EvaluateConfig, "seed"),
    workers: WorkersOption = default(EvaluateConfig, "workers"),
    physics: PhysicsOption = None,
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Run an experiment (resumable), into OUT/results.csv, report.md and PNG plots."""
    from stages import evaluate

    config = build_config(ctx, EVALUATE)
    config = replace(config, command=command_line(ctx, ("vtgrasp", "evaluate")))
    tasks, _ = evaluate.resolve(config)  # bad input: one line before the progress bar opens
    for line in evaluate.object_provenance(config, tasks):
        typer.echo(line)
    result = _run_with_progress(config)
    typer.echo(f"{_summary(result)} -> {config.out / evaluate.REPORT_FILE}")


def _run_with_progress(config: EvaluateConfig):
    """Run the evaluation under a progress bar (episodes done, executed, successes)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from stages import evaluate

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

        return evaluate.run(config, progress=report)


def _summary(result) -> str:
    """One line: episodes, scenes run now, successes and errors."""
    rows = result.rows
    wins = sum(bool(r["success"]) for r in rows)
    errors = sum(r["outcome_status"] == "error" for r in rows)
    line = f"{len(rows)} episodes ({result.ran} scenes run now), success {wins}/{len(rows)}"
    if errors:
        line += f", {errors} errors (rerun to retry)"
    return line
