"""``vtgrasp evaluate``: the paper's experiments -> results.csv, report.md, plots."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from stages.evaluate import EvaluateConfig
from vtgrasp_cli.options import default, parse_methods
from vtgrasp_cli.stage_config import (
    StageOptions,
    artifact_folder_out,
    build_config,
    command_line,
    config_option,
    from_option,
)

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
        "executor": "executor",
        "address": "ray_address",
        "paper_faithful": "paper_faithful",
        "prefer_opposed": "preshape.prefer_opposed",
        "approach_sdf": "preshape.approach_sdf",
        "pool_score": "preshape.pool_score",
        "contact_sdf": "contact_sdf",
        "hc_threshold": "execute.episode.hc_threshold",
        "regrasp": "execute.regrasp",
        "squeeze": "execute.episode.squeeze.mode",
        "physics": "physics",
        "pictures": "execute.pictures",
    },
    convert={"methods": parse_methods, "object_names": lambda names: tuple(names) or None},
    location=artifact_folder_out,
)
"""Which option sets which field of :class:`EvaluateConfig` (and of its stage configs)."""


OutOption = Annotated[
    Path, typer.Option("--out", help="Evaluation folder (runs/, results, report).")
]
ExperimentOption = Annotated[str, typer.Option("--experiment", help="grasping or contact.")]
MethodsOption = Annotated[
    str,
    typer.Option(
        "--methods", help="Comma list of ours,b1,b2,b3,b4,b5 (default: the experiment's)."
    ),
]
ObjectsOption = Annotated[str, typer.Option("--objects", help="Object set or folder of meshes.")]
ObjectNamesOption = Annotated[
    list[str],
    typer.Option("--object", help="Evaluate this object (repeatable; default: the experiment's)."),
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
        help="Scenes at once, each in a fresh process (OMPL seeds once per process, so a "
        "fresh one keeps arm paths reproducible); 0: in this process.",
    ),
]
ExecutorOption = Annotated[str, typer.Option("--executor", help="local (process pool) or ray.")]
AddressOption = Annotated[str, typer.Option("--address", help="Ray cluster address (with ray).")]
PaperFaithfulOption = Annotated[
    bool,
    typer.Option(
        "--paper-faithful",
        help="The paper's planners: plan-preshape's objective, Eq. 5 on SDF^ alone (no table cut).",
    ),
]
PreferOpposedOption = Annotated[
    int,
    typer.Option(
        "--prefer-opposed",
        min=1,
        help="Beyond the paper: ours' plan-preshape takes, of its first N feasible candidates, "
        "the one whose checked contacts oppose best; 1: the first (the paper's order).",
    ),
]
ApproachSdfOption = Annotated[
    bool,
    typer.Option(
        "--approach-sdf",
        help="Beyond the paper (opt-in): plan-preshape keeps the hand off SDF^ at the "
        "preshape and on the arm path's final approach.",
    ),
]
PoolScoreOption = Annotated[
    str,
    typer.Option(
        "--pool-score",
        help="How --prefer-opposed's pool is ranked: opposition (the checked contacts' "
        "opposition angle) or weight (beyond the paper: the weight they hold at SDF^'s "
        "centroid).",
    ),
]
ContactSdfOption = Annotated[
    str,
    typer.Option(
        "--contact-sdf",
        help="SDF^ of every method but B4: pointsdf, visible-mesh or true-mesh (oracle).",
    ),
]
HcThresholdOption = Annotated[
    float,
    typer.Option(
        "--hc-threshold",
        min=0.0,
        max=1.0,
        help="Lift only if h_c >= this (default 0: h_c recorded, never gating, as the paper's "
        "experiments; execute gates at 0.5).",
    ),
]
RegraspOption = Annotated[
    int,
    typer.Option(
        "--regrasp",
        min=0,
        help="Beyond the paper: after an h_c rejection, replan and try again up to N times "
        "(needs --hc-threshold above 0); the row is the last attempt's.",
    ),
]
SqueezeOption = Annotated[
    str,
    typer.Option(
        "--squeeze",
        help="normal (tips along their pad normals), joints (paper), force (a flexor push "
        "regulated by touch), centroid (tip forces towards the tips' centroid on the joint PD) or "
        "balanced (internal forces inside the contacts' friction cones, on the joint PD).",
    ),
]
PhysicsOption = Annotated[
    Path,
    typer.Option("--physics", help="Physics config (TOML or YAML; default: the built-in values)."),
]
PicturesOption = Annotated[
    bool, typer.Option("--pictures/--no-pictures", help="--no-pictures: skip grasp/tactile.png.")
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
    executor: ExecutorOption = default(EvaluateConfig, "executor"),
    address: AddressOption = None,
    paper_faithful: PaperFaithfulOption = default(EvaluateConfig, "paper_faithful"),
    prefer_opposed: PreferOpposedOption = default(EvaluateConfig, "preshape.prefer_opposed"),
    approach_sdf: ApproachSdfOption = default(EvaluateConfig, "preshape.approach_sdf"),
    pool_score: PoolScoreOption = default(EvaluateConfig, "preshape.pool_score"),
    contact_sdf: ContactSdfOption = default(EvaluateConfig, "contact_sdf"),
    hc_threshold: HcThresholdOption = default(EvaluateConfig, "execute.episode.hc_threshold"),
    regrasp: RegraspOption = default(EvaluateConfig, "execute.regrasp"),
    squeeze: SqueezeOption = default(EvaluateConfig, "execute.episode.squeeze.mode"),
    physics: PhysicsOption = None,
    pictures: PicturesOption = default(EvaluateConfig, "execute.pictures"),
    config_file: Path = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Run an experiment (resumable) -> OUT/results.csv, report.md and PNG plots."""
    from stages import evaluate

    config = build_config(ctx, EVALUATE)
    config = replace(config, command=command_line(ctx, ("vtgrasp", "evaluate")))
    evaluate.resolve(config)  # bad input: one line before the progress bar opens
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
