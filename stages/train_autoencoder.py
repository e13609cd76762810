"""``vtgrasp train-autoencoder``: pretrain the voxel autoencoder on 3D reconstruction (Lu et al.).

Input: the partial-view grids ``voxels`` of ``grasps.h5``; target: the full-object grids
``voxels_full`` of the same rows (true mesh in the perceived object frame). Rows of one object
are on one side of a validation split by object (:mod:`stages.io.splits`), so the reported IoU
is on shapes never seen in training. Loss: binary cross-entropy with occupied voxels weighted
``pos_weight`` (they are ~5 % of the grid). Adam with Lu's step schedule stretched to
``epochs``. Each epoch is checkpointed; a rerun with the same config resumes
(:class:`~stages.models.training.TrainingRun`).

Augmentation: the PCA object frame has no preferred sign for its horizontal axes, so each
training grid pair is flipped along x and/or y at random (the same flip for input and target).

Output: ``autoencoder.pt`` (kind ``autoencoder``; ``models["autoencoder"]``), with
``autoencoder.metrics.json`` (validation IoU at 0.5, BCE) and ``autoencoder.curves.png``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stages.errors import InputError
from stages.io.splits import split_by_object

if TYPE_CHECKING:
    import torch

    from stages.models.voxel_autoencoder import VoxelAutoencoder

# torch, h5py and the models are imported inside the functions that use them, so that importing
# this module (the CLI reads the config's defaults from it) stays light.

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainAutoencoderConfig:
    """One autoencoder training run."""

    data: Path
    """``grasps.h5`` with ``voxels`` and ``voxels_full``."""
    out: Path
    """Checkpoint to write (``autoencoder.pt``)."""
    epochs: int = 30
    """Lu trained 90 epochs on 13.8k grids; 30 fit a CPU budget
    (docs/experiments/2026-12-24-dataset-and-checkpoints.md)."""
    batch_size: int = 16
    """Small batches: with ~2k grids, 64 gave too few optimiser steps per CPU-minute (the
    reconstruction stayed a mean blob, IoU 0.21, after 11 epochs; 16 reached 0.35 in 2)."""
    lr: float = 1e-3
    """Adam learning rate of the first third of the epochs (x0.1 at 1/3 and again at 2/3)."""
    pos_weight: float = 10.0
    """Weight of occupied voxels in the BCE."""
    val_fraction: float = 0.1
    """Share of objects held out for validation."""
    seed: int = 0
    """Seeds the split by object, the initial weights and the shuffling."""
    restart: bool = False
    """Train from scratch even if ``out`` holds a resumable or finished run."""

    def resolved(self) -> dict:
        """The settings a resumed run must share (paths and ``restart`` excluded)."""
        return {
            "epochs": self.epochs,
            "batch_size": self.batch_size,
            "lr": self.lr,
            "pos_weight": self.pos_weight,
            "val_fraction": self.val_fraction,
        }


def load_grids(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(names (N,), partial (N, 32, 32, 32) uint8, full (N, 32, 32, 32) uint8) of a dataset."""
    from stages.io.grasp_dataset import open_grasps

    with open_grasps(path) as f:
        n = int(f.attrs["committed"])
        if n == 0:
            raise InputError(f"{path}: the dataset holds no grasps")
        names = f["object_name"].asstr()[:n]
        return np.asarray(names), f["voxels"][:n], f["voxels_full"][:n]


def _flip(batch: torch.Tensor, flips: np.ndarray) -> torch.Tensor:
    """Flip each (1, 32, 32, 32) grid of ``batch`` (B, 1, D, H, W) along x / y per ``flips``."""
    out = batch.clone()
    for axis, dim in ((0, 2), (1, 3)):
        rows = np.flatnonzero(flips[:, axis])
        if len(rows):
            out[rows] = out[rows].flip(dim)
    return out


def evaluate(
    model: VoxelAutoencoder,
    partial: np.ndarray,
    full: np.ndarray,
    pos_weight: float,
    batch: int = 128,
) -> dict[str, float]:
    """Mean BCE and IoU (threshold 0.5) of reconstructions of ``partial`` against ``full``."""
    import torch

    from stages.models.voxel_autoencoder import reconstruction_iou, reconstruction_loss

    model.eval()
    losses, ious = [], []
    with torch.no_grad():
        for start in range(0, len(partial), batch):
            x = torch.as_tensor(partial[start : start + batch], dtype=torch.float32)[:, None]
            y = torch.as_tensor(full[start : start + batch], dtype=torch.float32)[:, None]
            logits = model(x)
            losses.append(float(reconstruction_loss(logits, y, pos_weight)) * len(x))
            ious.append(reconstruction_iou(logits, y).numpy())
    iou = np.concatenate(ious)
    return {
        "loss": sum(losses) / len(partial),
        "iou": float(iou.mean()),
        "iou_median": float(np.median(iou)),
    }


def run(
    config: TrainAutoencoderConfig, progress: Callable[[int, int, dict], None] | None = None
) -> Path:
    """Train (or resume) the autoencoder; returns the checkpoint path.

    ``progress(epoch, epochs, row)`` is called after every epoch (1-based epoch).
    """
    import torch

    from stages.models.training import Schedule, TrainingRun, set_lr
    from stages.models.voxel_autoencoder import LATENT_DIM, VoxelAutoencoder, reconstruction_loss

    names, partial, full = load_grids(Path(config.data))
    train_idx, val_idx = split_by_object(names, config.val_fraction, config.seed)
    split = {
        "seed": config.seed,
        "fraction": config.val_fraction,
        "train_objects": len(set(names[train_idx])),
        "val_objects": len(set(names[val_idx])),
        "train_rows": len(train_idx),
        "val_rows": len(val_idx),
    }
    training = TrainingRun(
        config.out,
        "autoencoder",
        config.resolved(),
        {"data": config.data},
        config.seed,
        config.restart,
    )
    torch.manual_seed(config.seed)
    model = VoxelAutoencoder(LATENT_DIM)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    training.restore({"autoencoder": model}, {"autoencoder": optimiser})
    model_config = {"autoencoder": {"latent_dim": LATENT_DIM}}
    if training.complete:
        log.info("%s is already trained (%d epochs)", config.out, training.start_epoch)
        return Path(config.out)
    schedule = Schedule.scaled(config.epochs, config.lr)
    x_train = torch.as_tensor(partial[train_idx], dtype=torch.float32)[:, None]
    y_train = torch.as_tensor(full[train_idx], dtype=torch.float32)[:, None]
    for epoch in range(training.start_epoch, config.epochs):
        rng = training.epoch_rng(epoch)
        set_lr(optimiser, schedule.lr_at(epoch))
        model.train()
        order = rng.permutation(len(train_idx))
        flips = rng.random((len(order), 2)) < 0.5
        total = 0.0
        for start in range(0, len(order), config.batch_size):
            rows = order[start : start + config.batch_size]
            f = flips[start : start + config.batch_size]
            x, y = _flip(x_train[rows], f), _flip(y_train[rows], f)
            loss = reconstruction_loss(model(x), y, config.pos_weight)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += loss.item() * len(rows)
        val = evaluate(model, partial[val_idx], full[val_idx], config.pos_weight)
        row = {
            "train_loss": total / len(order),
            "val_loss": val["loss"],
            "val_iou": val["iou"],
            "lr": schedule.lr_at(epoch),
        }
        training.end_epoch(
            row, {"autoencoder": model}, model_config, {"autoencoder": optimiser}, split
        )
        if progress is not None:
            progress(epoch + 1, config.epochs, row)
    metrics = evaluate(model, partial[val_idx], full[val_idx], config.pos_weight)
    metrics["train"] = evaluate(model, partial[train_idx], full[train_idx], config.pos_weight)
    return training.finish(
        metrics,
        {"autoencoder": model},
        model_config,
        split,
        {"BCE": ["train_loss", "val_loss"], "IoU (validation)": ["val_iou"]},
    )
