"""``vtgrasp train-autoencoder`` and ``vtgrasp train-classifiers``: option -> config, progress."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from stages import train_autoencoder, train_classifiers
from stages.train_autoencoder import TrainAutoencoderConfig
from stages.train_classifiers import TrainClassifiersConfig
from vtgrasp_cli.options import default


def epoch_progress(title: str, total: int, keys: tuple[str, ...]) -> tuple[Progress, Callable]:
    """A rich bar over epochs that shows the latest values of ``keys`` from each epoch's row."""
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
    data: Path = typer.Option(..., "--data", help="grasps.h5 from vtgrasp collect."),
    out: Path = typer.Option(..., "--out", help="autoencoder.pt to write."),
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
        "--restart",
        help="Ignore an existing checkpoint.",
    ),
) -> None:
    """Pretrain the voxel autoencoder on 3D reconstruction (Lu et al.); resumes by default."""
    config = TrainAutoencoderConfig(
        data=data,
        out=out,
        epochs=epochs,
        batch_size=batch_size,
        val_fraction=val_fraction,
        seed=seed,
        restart=restart,
    )
    bar, report = epoch_progress("autoencoder", epochs, ("train_loss", "val_iou"))
    with bar:
        path = train_autoencoder.run(config, progress=report)
    typer.echo(f"wrote {path}")


def train_classifiers_command(
    data: Path = typer.Option(..., "--data", help="grasps.h5 from vtgrasp collect."),
    autoencoder: Path = typer.Option(..., "--autoencoder", help="Trained autoencoder.pt."),
    out: Path = typer.Option(..., "--out", help="classifiers.pt to write."),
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
        None,
        "--train-grasps",
        help="Train on the first N grasps of the training objects only (the validation "
        "objects stay the whole file's: a learning curve).",
    ),
    restart: bool = typer.Option(
        default(TrainClassifiersConfig, "restart"),
        "--restart",
        help="Ignore an existing checkpoint.",
    ),
) -> None:
    """Train h_p, h_c and the MDN priors g, g_pos on the frozen encoder; resumes by default."""
    config = TrainClassifiersConfig(
        data=data,
        autoencoder=autoencoder,
        out=out,
        epochs=epochs,
        val_fraction=val_fraction,
        seed=seed,
        split_seed=split_seed,
        train_grasps=train_grasps,
        restart=restart,
    )
    bar, report = epoch_progress("classifiers", epochs, ("h_p_val_accuracy", "h_c_val_accuracy"))
    with bar:
        path = train_classifiers.run(config, progress=report)
    typer.echo(f"wrote {path}")
