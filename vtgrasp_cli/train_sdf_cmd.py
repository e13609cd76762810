"""``vtgrasp train-sdf`` and ``vtgrasp eval-sdf``: PointSDF from the partial views of grasps.h5,
and its real-mesh evaluation."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import typer

from stages import train_sdf
from stages.train_sdf import LOSSES, EvalSDFConfig, TrainSDFConfig
from vtgrasp_cli.options import choices, default, parse_numbers
from vtgrasp_cli.stage_config import (
    StageOptions,
    artifact_out,
    build_config,
    config_option,
    from_option,
)

Loss = choices("Loss", LOSSES)


def _degrees(values: Sequence[float]) -> str:
    """``(0.0, 120.0)`` -> ``"0,120"``: a yaw list default as the option's text."""
    return ",".join(f"{v:g}" for v in values)


TRAIN_SDF = StageOptions(
    stage="train-pointsdf",
    config_class=TrainSDFConfig,
    fields={
        **{
            name: name
            for name in (
                "data",
                "out",
                "epochs",
                "seed",
                "restart",
                "eval_objects",
                "batch_size",
                "queries",
                "lr",
                "val_fraction",
                "loss",
            )
        },
        "eval_yaws": "eval_yaws_deg",
        "decoder_width": "network.decoder_width",
        "decoder_layers": "network.decoder_layers",
        "query_embed": "network.query_embed_dim",
    },
    convert={
        "eval_yaws": lambda text: parse_numbers(text, "--eval-yaws"),
        # None: PointSDFConfig's size (its module imports torch: not read for --help)
        "decoder_width": int,
        "decoder_layers": int,
        "query_embed": int,
    },
    location=artifact_out,
    recorded_inputs={"data": "data"},
)
"""Which option sets which field of :class:`TrainSDFConfig` (``--from`` a
checkpoint's manifest trains on the data it records, when that file is here unchanged)."""
EVAL_SDF = StageOptions(
    stage="eval-sdf",
    config_class=EvalSDFConfig,
    fields={
        "model": "model",
        "objects": "objects",
        "out": "out",
        "yaws": "yaws_deg",
        "seed": "seed",
    },
    convert={"yaws": lambda text: parse_numbers(text, "--yaws")},
    location=artifact_out,
)
"""Which option sets which field of :class:`EvalSDFConfig` (it writes no manifest: no
``--from``)."""


def train_sdf_command(
    ctx: typer.Context,
    data: Path = typer.Option(None, "--data", help="grasps.h5 whose partial views to learn from."),
    out: Path = typer.Option(None, "--out", help="pointsdf.pt to write (resumed if it exists)."),
    epochs: int = typer.Option(
        default(TrainSDFConfig, "epochs"), "--epochs", help="Epochs (lr x0.1 at 1/3 and 2/3)."
    ),
    seed: int = typer.Option(
        default(TrainSDFConfig, "seed"),
        "--seed",
        help="Random seed (labels, split, weights, batches).",
    ),
    restart: bool = typer.Option(
        default(TrainSDFConfig, "restart"),
        "--restart/--no-restart",
        help="Ignore an existing checkpoint.",
    ),
    eval_objects: str = typer.Option(
        default(TrainSDFConfig, "eval_objects"),
        "--eval-objects",
        help="Object set or mesh folder to render and evaluate at the end.",
    ),
    eval_yaws: str = typer.Option(
        _degrees(default(TrainSDFConfig, "eval_yaws_deg")),
        "--eval-yaws",
        help="Evaluation yaws, degrees, comma-separated.",
    ),
    batch_size: int = typer.Option(
        default(TrainSDFConfig, "batch_size"), "--batch-size", help="Views per step."
    ),
    queries: int = typer.Option(
        default(TrainSDFConfig, "queries"),
        "--queries",
        help="Labelled queries per view per step.",
    ),
    lr: float = typer.Option(
        default(TrainSDFConfig, "lr"), "--lr", help="Initial Adam learning rate."
    ),
    val_fraction: float = typer.Option(
        default(TrainSDFConfig, "val_fraction"), "--val-fraction", help="Objects held out."
    ),
    loss: Loss = typer.Option(
        default(TrainSDFConfig, "loss"), "--loss", help="The loss on the tanh outputs."
    ),
    decoder_width: int | None = typer.Option(
        None,
        "--decoder-width",
        help="Width of the decoder's layers (default: PointSDFConfig's).",
    ),
    decoder_layers: int | None = typer.Option(
        None,
        "--decoder-layers",
        help="Hidden layers of the decoder (default: PointSDFConfig's).",
    ),
    query_embed: int | None = typer.Option(
        None,
        "--query-embed",
        help="Width of the query embedding (default: PointSDFConfig's).",
    ),
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Train PointSDF on the dataset's partial views, labelled from the true meshes (§IV-D)."""
    config = build_config(ctx, TRAIN_SDF)
    path = _train_with_progress(config)
    typer.echo(f"wrote {path}")


def _train_with_progress(config: TrainSDFConfig) -> Path:
    """Train under a progress bar (epoch, loss, validation near-surface MAE and sign)."""
    from rich.progress import (
        BarColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("[bold]train-sdf"),
        BarColumn(),
        TextColumn("epoch {task.completed}/{task.total}"),
        TextColumn(
            "loss {task.fields[loss]:.4f}  val near-surface MAE {task.fields[near]:.2f} mm"
            "  sign {task.fields[sign]:.1%}"
        ),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns) as bar:
        task = bar.add_task(
            "train-sdf",
            total=config.epochs,
            loss=float("nan"),
            near=float("nan"),
            sign=float("nan"),
        )

        def report(epoch: int, total: int, row: dict[str, float]) -> None:
            bar.update(
                task,
                completed=epoch,
                total=total,
                loss=row["train_loss"],
                near=1e3 * row["val_near_mae_m"],
                sign=row["val_sign_acc"],
            )

        return train_sdf.run(config, progress=report)


def eval_sdf_command(
    ctx: typer.Context,
    model: Path = typer.Option(None, "--model", help="A finished pointsdf.pt."),
    objects: str = typer.Option(None, "--objects", help="Object set or mesh folder to render."),
    out: Path = typer.Option(None, "--out", help="Metrics JSON to write."),
    yaws: str = typer.Option(
        _degrees(default(EvalSDFConfig, "yaws_deg")),
        "--yaws",
        help="Yaws to render, degrees, comma-separated.",
    ),
    seed: int = typer.Option(
        default(EvalSDFConfig, "seed"), "--seed", help="Camera noise and label sampling seed."
    ),
    config_file: list[Path] = config_option(),
) -> None:
    """Measure a trained PointSDF on rendered partial views of real meshes (no training)."""
    config = build_config(ctx, EVAL_SDF)
    result = train_sdf.run_eval(config)
    mean = result["mean"]
    typer.echo(
        f"{len(result['per_object'])} objects: near-surface MAE {1e3 * mean['near_mae_m']:.2f} mm"
        f" (predicting 0: {1e3 * mean['zero_near_mae_m']:.2f} mm), sign accuracy"
        f" {mean['sign_acc']:.3f} (uniform queries {mean['uniform_sign_acc']:.3f},"
        f" inside IoU {mean['uniform_inside_iou']:.3f}); wrote {config.out}"
    )
