"""``vtgrasp train-sdf``: PointSDF from the partial views of grasps.h5."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from stages import train_sdf
from stages.errors import InputError


def _yaws(text: str, option: str = "--eval-yaws") -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise InputError(f"{option} must be comma-separated degrees, got {text!r}") from None


def train_sdf_command(
    data: Path = typer.Option(..., "--data", help="grasps.h5 whose partial views to learn from."),
    out: Path = typer.Option(..., "--out", help="pointsdf.pt to write (resumed if it exists)."),
    epochs: int = typer.Option(40, "--epochs", help="Epochs (lr x0.1 at 1/3 and 2/3)."),
    seed: int = typer.Option(0, "--seed", help="Random seed (labels, split, weights, batches)."),
    restart: bool = typer.Option(False, "--restart", help="Ignore an existing checkpoint."),
    eval_objects: str = typer.Option(
        None, "--eval-objects", help="Object set or mesh folder to render and evaluate at the end."
    ),
    eval_yaws: str = typer.Option("0,120,240", "--eval-yaws", help="Evaluation yaws, degrees."),
    batch_size: int = typer.Option(8, "--batch-size", help="Views per step."),
    queries: int = typer.Option(256, "--queries", help="Labelled queries per view per step."),
    lr: float = typer.Option(1e-3, "--lr", help="Initial Adam learning rate."),
    val_fraction: float = typer.Option(0.1, "--val-fraction", help="Objects held out."),
    loss: str = typer.Option("l1", "--loss", help="l1 or mse, on the tanh outputs."),
) -> None:
    """Train PointSDF on the dataset's partial views, labelled from the true meshes (§IV-D)."""
    config = train_sdf.TrainSDFConfig(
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
        eval_objects=eval_objects,
        eval_yaws_deg=_yaws(eval_yaws),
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
    yaws: str = typer.Option("0,120,240", "--yaws", help="Yaws to render, degrees."),
    seed: int = typer.Option(0, "--seed", help="Camera noise and label sampling seed."),
) -> None:
    """Measure a trained PointSDF on rendered partial views of real meshes (no training)."""
    import json

    from stages.io.atomic import write_text

    result = train_sdf.evaluate_checkpoint(model, objects, _yaws(yaws, "--yaws"), seed)
    write_text(out, json.dumps(result, indent=2) + "\n")
    mean = result["mean"]
    typer.echo(
        f"{len(result['per_object'])} objects: near-surface MAE {1e3 * mean['near_mae_m']:.2f} mm"
        f" (predicting 0: {1e3 * mean['zero_near_mae_m']:.2f} mm), sign accuracy"
        f" {mean['sign_acc']:.3f} (uniform queries {mean['uniform_sign_acc']:.3f},"
        f" inside IoU {mean['uniform_inside_iou']:.3f}); wrote {out}"
    )
