"""``vtgrasp train-classifiers``: h_p, h_c and the MDN priors on the frozen voxel encoder.

From ``grasps.h5`` and a finished ``autoencoder.pt`` (its encoder is frozen; latents are
computed once), four models are trained together, epoch by epoch, in one resumable run:

- ``h_p`` preshape classifier: latent + size + palm pose (object frame) + the preshape's 8
  joints -> success logit (paper §IV-A; Lu et al.);
- ``h_c`` in-contact classifier: the same with all 16 hand joints measured after the squeeze
  (``q_final``), the configuration the lift gate sees (paper §IV-C);
- ``g`` MDN prior over the 14-number preshape (palm pose + 8 joints), 2 components, on all
  grasps, its palm orientation modelled as ``g_orientation`` says (von Mises roll and yaw by
  default: :mod:`stages.models.palm_orientation`);
- ``g_pos`` the same MDN on successful grasps only, the preshape sampler of baseline B3.

Rows whose lift was out of the arm's reach (``status`` ``lift_unreachable``) are left out of the
classifiers' data: their label 0 says nothing about the grasp. Validation is split by object
(:mod:`stages.io.splits`, same seed as the autoencoder's by default), so the metrics measure
unseen objects. Training follows Lu's code: Adam, batch 128 (classifiers) / 64 (MDNs), lr 1e-3
dropped x0.1 at 1/3 and 2/3 of the epochs; beyond Lu, the classifiers' object branch trains
with dropout 0.3 by default (``object_dropout``; 0 is Lu's network).

Output: ``classifiers.pt`` (kind ``classifiers``; ``models`` h_p, h_c, g, g_pos; the
autoencoder's sha256 under ``inputs``; ``model_config["bounds"]``: the box of the training
preshapes, used as the L-BFGS-B bounds by ``plan-preshape``; ``model_config["mdn"]``: the
keyword arguments g and g_pos are built with, their orientation model among them), with
``classifiers.metrics.json``
(accuracy at 0.5, ROC-AUC, average precision, precision and recall for h_p and h_c; validation
NLL of the MDNs; ``validation``: the classifiers' validation predictions row by row) and
``classifiers.curves.png``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from stages.errors import InputError
from stages.io.splits import split_by_object

if TYPE_CHECKING:
    import torch

    from stages.models.grasp_classifier import GraspClassifier
    from stages.models.mdn import MixtureDensityNetwork
    from stages.models.voxel_autoencoder import VoxelAutoencoder

# torch, sklearn, h5py and the models are imported inside the functions that use them, so that
# importing this module (the CLI reads the config's defaults from it) stays light.

log = logging.getLogger(__name__)

CLASSIFIERS = ("h_p", "h_c")
MDNS = ("g", "g_pos")


@dataclass(frozen=True)
class TrainClassifiersConfig:
    """One classifier + MDN training run."""

    RECORD_DEFAULTS: ClassVar[Mapping[str, object]] = MappingProxyType(
        {"g_orientation": "euler", "object_dropout": 0.0}
    )
    """What a manifest without these keys ran with (:func:`stages.config.with_record_defaults`):
    the checkpoints before von Mises g's and before the object-branch dropout became defaults."""

    data: Path
    """``grasps.h5``."""
    autoencoder: Path
    """A finished ``autoencoder.pt``; its encoder gives the latents."""
    out: Path
    """Checkpoint to write (``classifiers.pt``)."""
    epochs: int = 90
    """Epochs in total (Lu: 90); the learning rate drops x0.1 at 1/3 and 2/3."""
    classifier_batch: int = 128
    """Grasps per step of h_p and h_c (Lu: 128)."""
    mdn_batch: int = 64
    """Grasps per step of the MDN priors g and g_pos (Lu: 64)."""
    lr: float = 1e-3
    """Adam learning rate of the first third of the epochs (x0.1 at 1/3 and again at 2/3)."""
    weight_decay: float = 0.0
    """Adam's L2 weight decay on the classifiers (not the MDNs)."""
    pose_encoding: str = "rpy"
    """Palm orientation as the classifiers read it: ``rotation`` (matrix) or ``rpy`` (Lu's);
    see :mod:`stages.models.grasp_classifier`."""
    object_dropout: float = 0.3
    """Beyond Lu: dropout probability in [0, 1) on h_p's and h_c's object branch, its input
    (latent and size) and its output, while training; 0: Lu's network. Chosen on the
    selection split (``split_seed = 1``, never the reported one): h_p's ROC-AUC +0.024
    [+0.005, +0.043] over Lu's on a 7,060-grasp snapshot (docs/experiments)."""
    g_orientation: str = "von_mises"
    """Palm orientation of the MDNs g and g_pos: ``von_mises`` or ``euler`` (Lu's, the older
    checkpoints'); see :mod:`stages.models.palm_orientation`."""
    val_fraction: float = 0.1
    """Share of the objects held out for validation."""
    seed: int = 0
    """Seeds the initial weights and the shuffling (and the split, without ``split_seed``)."""
    split_seed: int | None = None
    """Seed of the split by object; None: ``seed`` (the autoencoder's split for the same seed)."""
    train_grasps: int | None = None
    """Train on the first this many grasps (file order, i.e. the order they were collected)
    of the training objects only; the validation objects stay those of the whole file, so runs
    at several sizes form a learning curve on the same unseen objects. None: all."""
    restart: bool = False
    """Train from scratch even if ``out`` holds a resumable or finished run."""

    def resolved(self) -> dict:
        record = self._resolved()
        if self.train_grasps is not None:  # (checkpoints trained on all rows keep their key)
            record["train_grasps"] = self.train_grasps
        return record

    def _resolved(self) -> dict:
        return {
            "epochs": self.epochs,
            "classifier_batch": self.classifier_batch,
            "mdn_batch": self.mdn_batch,
            "lr": self.lr,
            "weight_decay": self.weight_decay,
            "pose_encoding": self.pose_encoding,
            "object_dropout": self.object_dropout,
            "g_orientation": self.g_orientation,
            "val_fraction": self.val_fraction,
            "split_seed": self.split_seed,
        }


@dataclass
class GraspTable:
    """The dataset columns the classifiers use, one row per executed grasp (N rows)."""

    names: np.ndarray  # (N,) object names
    voxels: np.ndarray  # (N, 32, 32, 32) uint8 partial-view grids, object frame
    size: np.ndarray  # (N, 3) m
    palm_pose: np.ndarray  # (N, 6) xyz m + rpy rad, object frame
    preshape_joints: np.ndarray  # (N, 8) rad
    q_final: np.ndarray  # (N, 16) rad
    label: np.ndarray  # (N,) {0, 1}
    reachable: np.ndarray  # (N,) bool: the lift was within the arm's reach

    @property
    def preshape(self) -> np.ndarray:
        """(N, 14) palm pose + 8 joints, the MDN's variable."""
        return np.concatenate([self.palm_pose, self.preshape_joints], axis=1)


def load_table(path: Path) -> GraspTable:
    from stages.io.grasp_dataset import open_grasps

    with open_grasps(path) as f:
        n = int(f.attrs["committed"])
        if n == 0:
            raise InputError(f"{path}: the dataset holds no grasps")
        return GraspTable(
            names=np.asarray(f["object_name"].asstr()[:n]),
            voxels=f["voxels"][:n],
            size=f["size"][:n].astype(np.float32),
            palm_pose=f["palm_pose"][:n].astype(np.float32),
            preshape_joints=f["preshape_joints"][:n].astype(np.float32),
            q_final=f["q_final"][:n].astype(np.float32),
            label=f["label"][:n].astype(np.int64),
            reachable=np.asarray(f["status"].asstr()[:n]) != "lift_unreachable",
        )


def load_encoder(path: Path) -> tuple[VoxelAutoencoder, dict]:
    """The frozen autoencoder of a finished checkpoint, and the checkpoint record."""
    from stages.io.checkpoint import load_checkpoint, require_complete
    from stages.models.voxel_autoencoder import VoxelAutoencoder

    record = load_checkpoint(path, "autoencoder")
    require_complete(record, path)
    model = VoxelAutoencoder(**record["model_config"]["autoencoder"])
    model.load_state_dict(record["models"]["autoencoder"])
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model, record


def encode_all(model: VoxelAutoencoder, voxels: np.ndarray, batch: int = 256) -> torch.Tensor:
    """(N, 100) latents of (N, 32, 32, 32) grids."""
    import torch

    with torch.no_grad():
        out = [
            model.encode(torch.as_tensor(voxels[s : s + batch], dtype=torch.float32)[:, None])
            for s in range(0, len(voxels), batch)
        ]
        return torch.cat(out)


def classification_metrics(probability: np.ndarray, label: np.ndarray) -> dict:
    """Accuracy at 0.5, ROC-AUC, average precision, precision, recall, base rate, PR curve."""
    from sklearn.metrics import (
        average_precision_score,
        precision_recall_curve,
        precision_score,
        recall_score,
        roc_auc_score,
    )

    predicted = probability >= 0.5
    both = len(np.unique(label)) == 2
    precision, recall, _ = precision_recall_curve(label, probability) if both else ([], [], [])
    return {
        "n": int(len(label)),
        "positive_rate": float(label.mean()),
        "accuracy": float((predicted == label).mean()),
        "majority_accuracy": float(max(label.mean(), 1 - label.mean())),
        "roc_auc": float(roc_auc_score(label, probability)) if both else None,
        "average_precision": float(average_precision_score(label, probability)) if both else None,
        "precision": float(precision_score(label, predicted, zero_division=0)),
        "recall": float(recall_score(label, predicted, zero_division=0)),
        "pr_curve": {
            "precision": np.round(precision, 4).tolist(),
            "recall": np.round(recall, 4).tolist(),
        },
    }


class _Inputs:
    """Tensors of one subset of rows (latent, size, palm pose, joints, label, preshape)."""

    def __init__(self, table: GraspTable, latents: torch.Tensor, rows: np.ndarray):
        import torch

        self.rows = rows
        t = torch.as_tensor
        self.latent = latents[rows]
        self.size = t(table.size[rows])
        self.palm = t(table.palm_pose[rows])
        self.joints = {"h_p": t(table.preshape_joints[rows]), "h_c": t(table.q_final[rows])}
        self.label = t(table.label[rows])
        self.preshape = t(table.preshape[rows])

    def __len__(self) -> int:
        return len(self.rows)

    def take(self, idx: np.ndarray, name: str) -> tuple[torch.Tensor, ...]:
        return self.latent[idx], self.size[idx], self.palm[idx], self.joints[name][idx]


def _probabilities(model: GraspClassifier, data: _Inputs, name: str) -> np.ndarray:
    import torch

    model.eval()
    idx = np.arange(len(data))
    with torch.no_grad():
        return model.probability(*data.take(idx, name)).numpy()


def _nll(model: MixtureDensityNetwork, data: _Inputs) -> float:
    import torch

    model.eval()
    with torch.no_grad():
        return float(model.nll_loss(data.latent, data.size, data.preshape)) if len(data) else np.nan


def mdn_config(g_orientation: str = "von_mises") -> dict:
    """The keyword arguments of g and g_pos (``model_config["mdn"]``; the bundle loader builds
    them from it, and build the Euler MDN when a checkpoint has none)."""
    from stages.models import palm_orientation

    if g_orientation not in palm_orientation.ORIENTATIONS:
        raise InputError(
            f"g_orientation must be one of {palm_orientation.ORIENTATIONS}, got {g_orientation!r}"
        )
    if g_orientation == "euler":
        return {"orientation": "euler"}
    return {"orientation": g_orientation, "angle_floor": palm_orientation.ANGLE_FLOOR}


def build_models(
    latent_dim: int,
    pose_encoding: str = "rpy",
    mdn: dict | None = None,
    object_dropout: float = 0.0,
) -> dict[str, torch.nn.Module]:
    """h_p, h_c, g and g_pos, untrained (the bundle loader rebuilds them the same way);
    ``mdn``: g's and g_pos' keyword arguments (:func:`mdn_config`; None: the default);
    ``object_dropout``: the classifiers' (:class:`GraspClassifier`)."""
    from stages.models.grasp_classifier import ALL_JOINTS, PRESHAPE_JOINTS, GraspClassifier
    from stages.models.mdn import MixtureDensityNetwork

    mdn = mdn_config() if mdn is None else mdn
    return {
        "h_p": GraspClassifier(PRESHAPE_JOINTS, latent_dim, pose_encoding, object_dropout),
        "h_c": GraspClassifier(ALL_JOINTS, latent_dim, pose_encoding, object_dropout),
        "g": MixtureDensityNetwork(latent_dim, **mdn),
        "g_pos": MixtureDensityNetwork(latent_dim, **mdn),
    }


def _subsets(config: TrainClassifiersConfig, table):
    """The rows each model trains and validates on (split by object): ``(subsets, split
    record)``; the classifiers' rows are the reachable ones, g_pos' the successful ones."""
    split_seed = config.seed if config.split_seed is None else config.split_seed
    train_all, val_all = split_by_object(table.names, config.val_fraction, split_seed)
    if config.train_grasps is not None:
        if config.train_grasps < 1:
            raise InputError(f"--train-grasps must be at least 1, got {config.train_grasps}")
        train_all = train_all[: config.train_grasps]  # sorted rows: the first collected
    keep = table.reachable
    subsets = {
        "classifier": (train_all[keep[train_all]], val_all[keep[val_all]]),
        "g": (train_all, val_all),
        "g_pos": (train_all[table.label[train_all] == 1], val_all[table.label[val_all] == 1]),
    }
    if len(subsets["g_pos"][0]) < 2:
        raise InputError(f"{config.data}: fewer than 2 successful grasps to train the B3 prior")
    split = {
        "seed": split_seed,
        "fraction": config.val_fraction,
        "train_objects": len(set(table.names[train_all])),
        "val_objects": len(set(table.names[val_all])),
        **{f"{k}_rows": [len(a), len(b)] for k, (a, b) in subsets.items()},
    }
    return subsets, split


def _fit_normalisers(models: dict, data: dict) -> None:
    """Each model's input normaliser from its training rows."""
    import torch

    clf_train = data["classifier"][0]
    for name in CLASSIFIERS:
        idx = np.arange(len(clf_train))
        _, size, palm, joints = clf_train.take(idx, name)
        models[name].fit_normaliser(torch.cat([palm, joints], dim=1), size)
    for name in MDNS:
        models[name].fit_normaliser(data[name][0].preshape, data[name][0].size)


def _train_model_epoch(config, name: str, model, optimiser, subset, rng) -> float:
    """One epoch of model ``name`` over its training rows in ``rng``'s order; the mean loss."""
    model.train()
    batch = config.classifier_batch if name in CLASSIFIERS else config.mdn_batch
    order = rng.permutation(len(subset))
    total = 0.0
    for start in range(0, len(order), batch):
        idx = order[start : start + batch]
        if name in CLASSIFIERS:
            loss = model.loss(*subset.take(idx, name), subset.label[idx])
        else:
            loss = model.nll_loss(subset.latent[idx], subset.size[idx], subset.preshape[idx])
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        total += loss.item() * len(idx)
    return total / len(order)


def _train_epochs(config, training, models, optimisers, data, model_config, split, progress):
    """The epochs left of the schedule (every model in turn), each checkpointed."""
    from stages.models.training import Schedule, set_lr

    schedule = Schedule.scaled(config.epochs, config.lr)
    for epoch in range(training.start_epoch, config.epochs):
        rng = training.epoch_rng(epoch)
        row = {"lr": schedule.lr_at(epoch)}
        for name, model in models.items():
            set_lr(optimisers[name], schedule.lr_at(epoch))
            subset = data["classifier" if name in CLASSIFIERS else name][0]
            row[f"{name}_train_loss"] = _train_model_epoch(
                config, name, model, optimisers[name], subset, rng
            )
        val = data["classifier"][1]
        for name in CLASSIFIERS:
            p = _probabilities(models[name], val, name)
            row[f"{name}_val_accuracy"] = float(((p >= 0.5) == val.label.numpy()).mean())
        for name in MDNS:
            row[f"{name}_val_nll"] = _nll(models[name], data[name][1])
        training.end_epoch(row, models, model_config, optimisers, split)
        if progress is not None:
            progress(epoch + 1, config.epochs, row)


def _final_metrics(models: dict, data: dict, ae_record: dict, names: np.ndarray) -> dict:
    """Validation metrics and training accuracy / NLL of every model, and the classifiers'
    validation predictions (``validation``: file rows, object names (``names`` of every
    row), labels, h_p's and h_c's probabilities; what a paired comparison of two checkpoints
    on the same rows needs)."""
    metrics: dict = {}
    val = data["classifier"][1]
    predictions = {
        "rows": val.rows.tolist(),
        "objects": [str(n) for n in names[val.rows]],
        "label": val.label.numpy().astype(int).tolist(),
    }
    for name in CLASSIFIERS:
        train = data["classifier"][0]
        p_val = _probabilities(models[name], val, name)
        predictions[name] = p_val.astype(float).tolist()
        metrics[name] = classification_metrics(p_val, val.label.numpy())
        metrics[name]["train_accuracy"] = float(
            ((_probabilities(models[name], train, name) >= 0.5) == train.label.numpy()).mean()
        )
    for name in MDNS:
        metrics[name] = {
            "val_nll": _nll(models[name], data[name][1]),
            "train_nll": _nll(models[name], data[name][0]),
        }
    metrics["autoencoder_val_iou"] = ae_record.get("metrics", {}).get("iou")
    metrics["validation"] = predictions
    return metrics


TRAINING_CURVES = {
    "classifier loss": ["h_p_train_loss", "h_c_train_loss"],
    "validation accuracy": ["h_p_val_accuracy", "h_c_val_accuracy"],
    "MDN NLL": ["g_train_loss", "g_val_nll", "g_pos_train_loss", "g_pos_val_nll"],
}
"""The checkpoint's training-curve plots: title -> history columns."""


def run(
    config: TrainClassifiersConfig, progress: Callable[[int, int, dict], None] | None = None
) -> Path:
    """Train (or resume) h_p, h_c, g and g_pos; returns the checkpoint path."""
    import torch

    from stages.models.training import TrainingRun

    mdn = mdn_config(config.g_orientation)  # a bad name is refused before the data is read
    if not 0.0 <= config.object_dropout < 1.0:
        raise InputError(f"object_dropout must be in [0, 1), got {config.object_dropout}")
    table = load_table(Path(config.data))
    encoder, ae_record = load_encoder(Path(config.autoencoder))
    latent_dim = encoder.latent_dim
    subsets, split = _subsets(config, table)
    training = TrainingRun(
        config.out,
        "classifiers",
        config.resolved(),
        {"data": config.data, "autoencoder": config.autoencoder},
        config.seed,
        config.restart,
    )
    torch.manual_seed(config.seed)
    latents = encode_all(encoder, table.voxels)
    data = {
        k: (_Inputs(table, latents, a), _Inputs(table, latents, b)) for k, (a, b) in subsets.items()
    }
    models = build_models(latent_dim, config.pose_encoding, mdn, config.object_dropout)
    _fit_normalisers(models, data)
    preshape = data["g"][0].preshape.numpy()
    model_config = {
        "latent_dim": latent_dim,
        "pose_encoding": config.pose_encoding,
        "object_dropout": config.object_dropout,
        "mdn": mdn,
        "bounds": {"lower": preshape.min(axis=0).tolist(), "upper": preshape.max(axis=0).tolist()},
        "autoencoder_sha256": training.inputs["autoencoder"]["sha256"],
    }
    optimisers = {
        n: torch.optim.Adam(
            m.parameters(),
            lr=config.lr,
            weight_decay=config.weight_decay if n in CLASSIFIERS else 0.0,
        )
        for n, m in models.items()
    }
    training.restore(models, optimisers)
    if training.complete:
        log.info("%s is already trained (%d epochs)", config.out, training.start_epoch)
        return Path(config.out)
    _train_epochs(config, training, models, optimisers, data, model_config, split, progress)
    metrics = _final_metrics(models, data, ae_record, table.names)
    return training.finish(metrics, models, model_config, split, TRAINING_CURVES)
