"""``vtgrasp train-autoencoder`` and ``vtgrasp train-classifiers``: option -> config, progress."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import typer

from stages import train_autoencoder, train_classifiers
from stages.train_autoencoder import TrainAutoencoderConfig
from stages.train_classifiers import TrainClassifiersConfig
from vtgrasp_cli.options import default
from vtgrasp_cli.stage_config import (
    StageOptions,
    artifact_out,
    build_config,
    config_option,
    from_option,
)

if TYPE_CHECKING:
    from rich.progress import Progress

TRAIN_AUTOENCODER = StageOptions(
    stage="train-autoencoder",
    config_class=TrainAutoencoderConfig,
    fields={
        name: name
        for name in ("data", "out", "epochs", "batch_size", "val_fraction", "seed", "restart")
    },
    location=artifact_out,
    recorded_inputs={"data": "data"},
)
TRAIN_CLASSIFIERS = StageOptions(
    stage="train-classifiers",
    config_class=TrainClassifiersConfig,
    fields={
        name: name
        for name in (
            "data",
            "autoencoder",
            "out",
            "epochs",
            "val_fraction",
            "seed",
            "split_seed",
            "train_grasps",
            "restart",
        )
    },
    location=artifact_out,
    recorded_inputs={"data": "data", "autoencoder": "autoencoder"},
)
"""Which option sets which field of the trainers' configs (``--from`` a checkpoint's manifest
trains on the inputs it records, when those files are here unchanged)."""


def epoch_progress(title: str, total: int, keys: tuple[str, ...]) -> tuple[Progress, Callable]:
    """A rich bar over epochs that shows the latest values of ``keys`` from each epoch's row."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (
        TextColumn(f"[bold]{title}"),
        BarColumn(),
        TextColumn("epoch {task.completed}/{task.total}"),
        TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(),
    )
    bar = Progress(*columns)
    task = bar.add_task(title, total=total, status="")

    def report(epoch: int, epochs: int, row: dict) -> None:
        status = "  ".join(f"{k} {row[k]:.3f}" for k in keys if k in row)
        bar.update(task, completed=epoch, total=epochs, status=status)

    return bar, report


def train_autoencoder_command(
    ctx: typer.Context,
    data: Path = typer.Option(None, "--data", help="grasps.h5 from vtgrasp collect."),
    out: Path = typer.Option(None, "--out", help="autoencoder.pt to write."),
    epochs: int = typer.Option(
        default(TrainAutoencoderConfig, "epochs"), "--epochs", min=1, help="Training epochs."
    ),
    batch_size: int = typer.Option(
        default(TrainAutoencoderConfig, "batch_size"),
        "--batch-size",
        min=1,
        help="Grids per optimiser step.",
    ),
    val_fraction: float = typer.Option(
        default(TrainAutoencoderConfig, "val_fraction"),
        "--val-fraction",
        help="Share of objects held out.",
    ),
    seed: int = typer.Option(
        default(TrainAutoencoderConfig, "seed"), "--seed", help="Random seed."
    ),
    restart: bool = typer.Option(
        default(TrainAutoencoderConfig, "restart"),
        "--restart/--no-restart",
        help="Ignore an existing checkpoint.",
    ),
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Pretrain the voxel autoencoder on 3D reconstruction (Lu et al.); resumes by default."""
    config = build_config(ctx, TRAIN_AUTOENCODER)
    bar, report = epoch_progress("autoencoder", config.epochs, ("train_loss", "val_iou"))
    with bar:
        path = train_autoencoder.run(config, progress=report)
    typer.echo(f"wrote {path}")


def train_classifiers_command(
    ctx: typer.Context,
    data: Path = typer.Option(None, "--data", help="grasps.h5 from vtgrasp collect."),
    autoencoder: Path = typer.Option(None, "--autoencoder", help="Trained autoencoder.pt."),
    out: Path = typer.Option(None, "--out", help="classifiers.pt to write."),
    epochs: int = typer.Option(
        default(TrainClassifiersConfig, "epochs"),
        "--epochs",
        min=1,
        help="Training epochs (Lu: 90).",
    ),
    val_fraction: float = typer.Option(
        default(TrainClassifiersConfig, "val_fraction"),
        "--val-fraction",
        help="Share of objects held out.",
    ),
    seed: int = typer.Option(
        default(TrainClassifiersConfig, "seed"), "--seed", help="Random seed."
    ),
    split_seed: int = typer.Option(
        default(TrainClassifiersConfig, "split_seed"),
        "--split-seed",
        help="Seed of the split by object (default: --seed).",
    ),
    train_grasps: int = typer.Option(
        default(TrainClassifiersConfig, "train_grasps"),
        "--train-grasps",
        help="Train on the first N grasps of the training objects only (the validation "
        "objects stay the whole file's: a learning curve).",
    ),
    restart: bool = typer.Option(
        default(TrainClassifiersConfig, "restart"),
        "--restart/--no-restart",
        help="Ignore an existing checkpoint.",
    ),
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Train h_p, h_c and the MDN priors g, g_pos on the frozen encoder; resumes by default."""
    config = build_config(ctx, TRAIN_CLASSIFIERS)
    bar, report = epoch_progress(
        "classifiers", config.epochs, ("h_p_val_accuracy", "h_c_val_accuracy")
    )
    with bar:
        path = train_classifiers.run(config, progress=report)
    typer.echo(f"wrote {path}")
