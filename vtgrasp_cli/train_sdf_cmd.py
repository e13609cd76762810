"""``vtgrasp train-sdf`` and ``vtgrasp eval-sdf``: PointSDF from the partial views of grasps.h5,
and its real-mesh evaluation."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from stages import train_sdf
from stages.train_sdf import EvalSDFConfig, TrainSDFConfig
from vtgrasp_cli.options import default, parse_numbers


def _degrees(values: Sequence[float]) -> str:
    """``(0.0, 120.0)`` -> ``"0,120"``: a yaw list default as the option's text."""
    return ",".join(f"{v:g}" for v in values)


def train_sdf_command(
    data: Path = typer.Option(..., "--data", help="grasps.h5 whose partial views to learn from."),
    out: Path = typer.Option(..., "--out", help="pointsdf.pt to write (resumed if it exists)."),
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
        "--restart",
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
    loss: str = typer.Option(
        default(TrainSDFConfig, "loss"), "--loss", help="l1 or mse, on the tanh outputs."
    ),
    decoder_width: int | None = typer.Option(
        None, "--decoder-width", help="Width of the decoder's layers (default: PointSDFConfig's)."
    ),
    decoder_layers: int | None = typer.Option(
        None, "--decoder-layers", help="Hidden layers of the decoder (default: PointSDFConfig's)."
    ),
    query_embed: int | None = typer.Option(
        None, "--query-embed", help="Width of the query embedding (default: PointSDFConfig's)."
    ),
) -> None:
    """Train PointSDF on the dataset's partial views, labelled from the true meshes (§IV-D)."""
    config = TrainSDFConfig(
        data=data,
        out=out,
        epochs=epochs,
        batch_size=batch_size,
        queries=queries,
        lr=lr,
        seed=seed,
        val_fraction=val_fraction,
        restart=restart,
        loss=loss,
        network=train_sdf.network_sizes(
            decoder_width=decoder_width, decoder_layers=decoder_layers, query_embed_dim=query_embed
        ),
        eval_objects=eval_objects,
        eval_yaws_deg=parse_numbers(eval_yaws, "--eval-yaws"),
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
            "train-sdf", total=epochs, loss=float("nan"), near=float("nan"), sign=float("nan")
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

        path = train_sdf.run(config, progress=report)
    typer.echo(f"wrote {path}")


def eval_sdf_command(
    model: Path = typer.Option(..., "--model", help="A finished pointsdf.pt."),
    objects: str = typer.Option(..., "--objects", help="Object set or mesh folder to render."),
    out: Path = typer.Option(..., "--out", help="Metrics JSON to write."),
    yaws: str = typer.Option(
        _degrees(default(EvalSDFConfig, "yaws_deg")),
        "--yaws",
        help="Yaws to render, degrees, comma-separated.",
    ),
    seed: int = typer.Option(
        default(EvalSDFConfig, "seed"), "--seed", help="Camera noise and label sampling seed."
    ),
) -> None:
    """Measure a trained PointSDF on rendered partial views of real meshes (no training)."""
    config = EvalSDFConfig(
        model=model,
        objects=objects,
        out=out,
        yaws_deg=parse_numbers(yaws, "--yaws"),
        seed=seed,
    )
    result = train_sdf.run_eval(config)
    mean = result["mean"]
    typer.echo(
        f"{len(result['per_object'])} objects: near-surface MAE {1e3 * mean['near_mae_m']:.2f} mm"
        f" (predicting 0: {1e3 * mean['zero_near_mae_m']:.2f} mm), sign accuracy"
        f" {mean['sign_acc']:.3f} (uniform queries {mean['uniform_sign_acc']:.3f},"
        f" inside IoU {mean['uniform_inside_iou']:.3f}); wrote {out}"
    )
