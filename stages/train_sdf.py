"""``vtgrasp train-sdf``: train PointSDF (paper §IV-D) on the partial views of ``grasps.h5``.

Data. Every dataset row is one partial view: its ``cloud`` (1000, 3) world, m, the object's name
in ``attrs["object_set"]`` and its settled true pose ``T_world_object_true`` (4, 4). Each row gets
one fixed set of PointSDF labels from the true mesh (:func:`~stages.models.sdf_labels.
make_sdf_labels`: 3072 queries in the view's normalised frame), drawn from a generator seeded by
``(seed, row)`` only, so a row's labels do not depend on the other rows. Building them costs
0.1-1 s per row (meshing a blob dominates, so each object's mesh is built once), so they are
cached next to the checkpoint in ``<stem>.labels.npz`` (keyed by the dataset's sha256, the seed
and the row count) and reused by a resumed or repeated run.

Split. Validation rows are those of a share ``val_fraction`` of the *objects*
(:func:`~stages.io.splits.split_by_object`), so validation measures unseen shapes.

Training. Adam; Lu's step schedule stretched to the run (:meth:`Schedule.scaled`: x0.1 at 1/3
and 2/3 of the epochs). Each epoch visits every training view once in shuffled minibatches of
``batch_size`` views; each view contributes ``queries`` of its 3072 labels, drawn anew each step
(without replacement within the step). PointSDF's own code regresses the tanh output with a mean
squared error; we default to the L1 error of the tanh outputs (``loss="l1"``, DeepSDF's choice):
the quantity we are judged on is the near-surface *absolute* error, and the squared error's
gradient vanishes as the residual shrinks, so near-surface millimetres get almost no pull late in
training. ``loss="mse"`` gives PointSDF's original objective.

Metrics (:func:`sdf_metrics`), in METRES. For every labelled query of every evaluated view, the
prediction is converted exactly as :class:`~stages.models.pointsdf.PointSDFField` does
(``d_m = atanh(clamp(y)) / tanh_gain / scale``) and compared with the exact mesh distance
``d_true_m`` behind its label. Pooled over all queries of all views (not averaged per view):

- ``mae_m``: mean ``|d_m - d_true_m|`` over all 3072 queries of every view;
- ``near_mae_m``: the same over the queries with ``|d_true_m| < NEAR_SURFACE_M`` (1 cm);
- ``sign_acc``: share of all queries with ``sign(d_m) == sign(d_true_m)`` (0 counts as outside);
- ``near_sign_acc``: the same over the near-surface queries;
- ``far_sign_acc``: the same over the other queries (``|d_true_m| >= 1 cm``);
- ``loss``: the training loss on the tanh outputs; ``near_fraction``: share of near queries;
- ``zero_near_mae_m``: the ``near_mae_m`` of a network that predicts 0 (the surface) everywhere,
  the floor any useful model must beat (the band's queries sit millimetres from the surface);
- ``uniform_sign_acc``: sign accuracy over the recipe's uniform block only (queries 2048-3071,
  uniform in the view's ``[-0.6, 0.6]^3`` normalised box): inside/outside classification of the
  volume around the object, hidden back included, as occupancy models are scored;
- ``uniform_inside_iou``: intersection over union of the predicted and the true inside sets
  among those uniform queries (not inflated by the empty space that ``uniform_sign_acc`` counts).

The queries follow the label recipe, so two thirds of them lie within a few centimetres of the
surface and one third is uniform in the view's ``[-0.6, 0.6]^3`` normalised box. The per-epoch
history (``val_*``) uses every third query of each validation view (:data:`EPOCH_VAL_STRIDE`);
the final ``validation`` metrics use all of them.

How hard these are (measured on the labels of ``runs/train200``): 76 % of the queries lie in
the 1 cm band, at a median 1.8 mm from the surface. A network that predicts 0 everywhere has
``near_mae_m`` = 2.6 mm, so that number alone says little; adding Gaussian noise of 0.5 / 1 / 2
mm to the exact distances gives ``sign_acc`` 0.95 / 0.91 / 0.85, i.e. 95 % over all queries
needs sub-millimetre errors. ``far_sign_acc`` is the sign test that is not dominated by the
millimetre band.

Real-mesh evaluation. With ``eval_objects`` (a set name or a folder of meshes, e.g. the YCB
scans in ``shared/ycb``), :func:`evaluate_objects` renders every object of the set at each of
``eval_yaws_deg`` with :func:`stages.scene.run` (camera noise on), labels the perceived cloud
from the true mesh at the true pose in the same way and reports the metrics per object
(all its yaws pooled) and their mean over objects. ``vtgrasp eval-sdf`` (:func:`run_eval`,
:class:`EvalSDFConfig`) runs the same evaluation on a finished checkpoint and writes it as JSON.

Outputs: ``out`` (checkpoint kind ``pointsdf``), ``<stem>.metrics.json`` (final validation
and evaluation metrics plus the per-epoch history), ``<stem>.curves.png`` and the manifest.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stages.errors import InputError
from stages.io.atomic import atomic_path, write_text
from stages.io.manifest import sha256_file
from stages.io.splits import split_by_object

if TYPE_CHECKING:
    import torch

    from stages.models.pointsdf import PointSDF, PointSDFConfig
    from stages.models.sdf_labels import SDFLabels

# torch, h5py, trimesh and the models are imported inside the functions that use them, so that
# importing this module (the CLI reads the configs' defaults from it) stays light.

log = logging.getLogger(__name__)

NEAR_SURFACE_M = 0.01
"""m; queries with ``|true SDF|`` below this count as near the surface."""
LABELS_SCHEMA = "vtgrasp.sdf_labels/1"
LOSSES = ("l1", "mse")
EVAL_CHUNK = 8
"""Views decoded per no-grad batch in evaluation."""
EVAL_YAWS_DEG = (0.0, 120.0, 240.0)
"""Yaws (degrees) at which each real-mesh evaluation object is rendered by default."""
EPOCH_VAL_STRIDE = 3
"""The per-epoch validation uses every third labelled query of each view (1024 of 3072, the same
mix of coarse, fine and uniform queries) to keep it cheap; the final metrics use all 3072."""

Progress = Callable[[int, int, dict[str, float]], None]


def _default_network() -> PointSDFConfig:
    from stages.models.pointsdf import PointSDFConfig

    return PointSDFConfig()


def network_sizes(**sizes: int | None) -> PointSDFConfig:
    """The default :class:`~stages.models.pointsdf.PointSDFConfig` with the given fields
    (``decoder_width``, ``decoder_layers``, ``query_embed_dim``, ...) replaced; None keeps a
    field's default."""
    return dataclasses.replace(
        _default_network(), **{k: v for k, v in sizes.items() if v is not None}
    )


@dataclass(frozen=True)
class TrainSDFConfig:
    """One PointSDF training run.

    CPU budget (one torch thread, a 2-core machine with another training on the other core):
    1,005 views (907 train / 98 validation), 60 epochs took about 5 s per epoch
    with the default :class:`PointSDFConfig` (128-wide decoder) and about 11 s with the
    256-wide one shipped before (whose step cost about 16 ms per view at 8 views x 256 queries,
    the encoder's 1000 points and the decoder's queries about equally). Small batches of 8
    views (PointSDF: 32 x 64 queries) give 4x the optimiser steps for the same compute, which
    is what a run this short is limited by. The one-off label build adds about 0.1-0.25 s per
    row (1,005 rows in about 60 s; cached).
    """

    data: Path
    """``grasps.h5`` with ``cloud``, ``object_name`` and ``T_world_object_true``."""
    out: Path
    """Checkpoint to write (``pointsdf.pt``)."""
    epochs: int = 40
    """Epochs in total (the learning rate drops x0.1 at 1/3 and 2/3)."""
    batch_size: int = 8
    """Views per step (PointSDF: 32)."""
    queries: int = 256
    """Labelled queries per view per step, of its 3072 (PointSDF: 64)."""
    lr: float = 1e-3
    """Adam learning rate of the first third."""
    seed: int = 0
    """Seeds the labels, the split, the initial weights and every epoch's shuffling."""
    val_fraction: float = 0.1
    """Share of the objects held out for validation."""
    restart: bool = False
    """Train from scratch over an existing checkpoint instead of resuming it."""
    loss: str = "l1"
    """``l1`` (default) or ``mse`` (PointSDF's) on the tanh outputs."""
    network: PointSDFConfig = field(default_factory=_default_network)
    """Network sizes."""
    eval_objects: str | None = None
    """Object set or mesh folder rendered for the final real-view evaluation (None: skip)."""
    eval_yaws_deg: tuple[float, ...] = EVAL_YAWS_DEG
    """Yaws (degrees) at which each evaluation object is rendered."""

    def training_settings(self) -> dict[str, Any]:
        """What determines the weights (compared on resume): not paths, restart or evaluation."""
        d = dataclasses.asdict(self)
        for key in ("data", "out", "restart", "eval_objects", "eval_yaws_deg"):
            d.pop(key)
        d["network"] = self.network.to_dict()
        return d

    def validate(self) -> None:
        """InputError for settings that cannot train."""
        from stages.models.sdf_labels import QUERIES_PER_VIEW

        if self.epochs < 1:
            raise InputError(f"--epochs must be at least 1, got {self.epochs}")
        if self.batch_size < 1:
            raise InputError(f"--batch-size must be at least 1, got {self.batch_size}")
        if not 1 <= self.queries <= QUERIES_PER_VIEW:
            raise InputError(f"--queries must be in 1..{QUERIES_PER_VIEW}, got {self.queries}")
        if not (math.isfinite(self.lr) and self.lr > 0.0):
            raise InputError(f"--lr must be a positive number, got {self.lr}")
        if self.loss not in LOSSES:
            raise InputError(f"--loss must be one of {', '.join(LOSSES)}, got {self.loss!r}")
        net = self.network
        for flag, value, least in (
            ("--decoder-width", net.decoder_width, 1),
            ("--decoder-layers", net.decoder_layers, 2),
            ("--query-embed", net.query_embed_dim, 1),
        ):
            if value < least:
                raise InputError(f"{flag} must be at least {least}, got {value}")
        if not all(math.isfinite(y) for y in self.eval_yaws_deg) or not self.eval_yaws_deg:
            raise InputError(f"--eval-yaws must be finite degrees, got {self.eval_yaws_deg}")


@dataclass
class ViewSet:
    """Labelled views, normalised frame, stacked (V views).

    Attributes:
        clouds: (V, 1000, 3) float32 normalised input clouds.
        queries: (V, 3072, 3) float32 normalised query points.
        labels: (V, 3072) float32 ``tanh(gain * d_norm)`` targets.
        scales: (V,) float64 normalised units per metre of each view.
        names: (V,) object name of each view.
        columns: (Q,) the recipe index (0-3071) of each query column; None: all, in order.
    """

    clouds: np.ndarray
    queries: np.ndarray
    labels: np.ndarray
    scales: np.ndarray
    names: list[str]
    columns: np.ndarray | None = None

    def recipe_columns(self) -> np.ndarray:
        """(Q,) recipe index of each query column (see :mod:`stages.models.sdf_labels`)."""
        return np.arange(self.labels.shape[1]) if self.columns is None else self.columns

    def __len__(self) -> int:
        return len(self.clouds)

    def thinned(self, stride: int) -> ViewSet:
        """The same views with every ``stride``-th labelled query only."""
        return ViewSet(
            self.clouds,
            np.ascontiguousarray(self.queries[:, ::stride]),
            np.ascontiguousarray(self.labels[:, ::stride]),
            self.scales,
            self.names,
            self.recipe_columns()[::stride],
        )

    def subset(self, index: np.ndarray) -> ViewSet:
        return ViewSet(
            self.clouds[index],
            self.queries[index],
            self.labels[index],
            self.scales[index],
            [self.names[i] for i in index],
            self.columns,
        )

    @classmethod
    def from_labels(cls, examples: Sequence[SDFLabels], names: Sequence[str]) -> ViewSet:
        return cls(
            clouds=np.stack([e.cloud for e in examples]).astype(np.float32),
            queries=np.stack([e.queries for e in examples]).astype(np.float32),
            labels=np.stack([e.labels for e in examples]).astype(np.float32),
            scales=np.array([e.scale for e in examples], dtype=np.float64),
            names=list(names),
        )


# ---------------------------------------------------------------------------- data


def read_views(path: str | Path) -> tuple[str, list[str], np.ndarray, np.ndarray]:
    """The committed rows of a ``grasps.h5``: (object_set, names, clouds (N, 1000, 3) world m,
    T_world_object_true (N, 4, 4)); InputError when missing, of another schema or empty."""
    from stages.io.grasp_dataset import open_grasps
    from stages.models.sdf_labels import CLOUD_POINTS

    path = Path(path)
    with open_grasps(path) as file:
        missing = [k for k in ("cloud", "object_name", "T_world_object_true") if k not in file]
        if missing or "object_set" not in file.attrs:
            what = ", ".join(missing) if missing else "attribute object_set"
            raise InputError(f"{path}: grasp dataset lacks {what}")
        rows = int(file.attrs.get("committed", len(file["cloud"])))
        rows = min(rows, len(file["cloud"]))
        if rows < 1:
            raise InputError(f"{path}: the grasp dataset has no rows")
        object_set = str(file.attrs["object_set"])
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in file["object_name"][:rows]]
        clouds = np.asarray(file["cloud"][:rows], dtype=np.float64)
        poses = np.asarray(file["T_world_object_true"][:rows], dtype=np.float64)
    if clouds.shape[1:] != (CLOUD_POINTS, 3) or poses.shape[1:] != (4, 4):
        raise InputError(f"{path}: unexpected cloud {clouds.shape} or pose {poses.shape} shapes")
    return object_set, names, clouds, poses


def _labels_meta(sha256: str, seed: int, rows: int) -> dict[str, Any]:
    return {"schema": LABELS_SCHEMA, "data_sha256": sha256, "seed": int(seed), "rows": rows}


def _load_cached(path: Path, meta: dict[str, Any], names: list[str]) -> ViewSet | None:
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as cache:
            if json.loads(str(cache["meta"])) != meta:
                return None
            return ViewSet(
                cache["clouds"], cache["queries"], cache["labels"], cache["scales"], names
            )
    except (OSError, ValueError, KeyError) as err:
        log.warning("ignoring unreadable label cache %s (%s)", path, err)
        return None


def build_views(
    path: str | Path, seed: int, cache: Path | None = None, sha256: str | None = None
) -> ViewSet:
    """Labelled views of every committed row of ``grasps.h5`` ``path``.

    Row ``i`` is labelled with ``np.random.default_rng([seed, 1, i])`` against the true mesh of
    its object at ``T_world_object_true``. With ``cache`` the result is read from / written to
    that ``.npz`` (valid while the dataset's sha256, ``seed`` and row count match).
    """
    from stages.models.sdf_labels import make_sdf_labels
    from stages.objects.registry import get_object

    object_set, names, clouds, poses = read_views(path)
    meta = _labels_meta(sha256 or sha256_file(path), seed, len(names))
    if cache is not None:
        cached = _load_cached(cache, meta, names)
        if cached is not None:
            log.info("train-sdf: labels of %d views read from %s", len(cached), cache)
            return cached
    start = time.perf_counter()
    examples = []
    meshes: dict[str, object] = {}  # each object's mesh built once (4-5 views per object)
    for i, (name, cloud, T) in enumerate(zip(names, clouds, poses, strict=True)):
        if name not in meshes:
            meshes[name] = get_object(object_set, name).surface_mesh()
        mesh = meshes[name]
        try:
            examples.append(make_sdf_labels(cloud, mesh, np.random.default_rng([seed, 1, i]), T))
        except InputError as err:
            raise InputError(f"{path}: row {i} ({name}): {err}") from None
    views = ViewSet.from_labels(examples, names)
    log.info("train-sdf: labelled %d views in %.0f s", len(views), time.perf_counter() - start)
    if cache is not None:
        with atomic_path(cache) as tmp, open(tmp, "wb") as handle:
            np.savez(
                handle,
                meta=np.array(json.dumps(meta)),
                clouds=views.clouds,
                queries=views.queries,
                labels=views.labels,
                scales=views.scales,
            )
    return views


# ---------------------------------------------------------------------------- metrics


def _loss(pred: torch.Tensor, target: torch.Tensor, kind: str) -> torch.Tensor:
    """Mean L1 (``l1``) or squared (``mse``) error of tanh outputs ``pred`` against ``target``."""
    if kind == "l1":
        return (pred - target).abs().mean()
    return ((pred - target) ** 2).mean()


def predict_views(model: PointSDF, views: ViewSet) -> np.ndarray:
    """Tanh outputs (V, 3072) of ``model`` at every labelled query of ``views`` (no grad)."""
    import torch

    model.eval()
    out = np.empty(views.labels.shape, dtype=np.float64)
    with torch.no_grad():
        for start in range(0, len(views), EVAL_CHUNK):
            stop = start + EVAL_CHUNK
            clouds = torch.as_tensor(views.clouds[start:stop])
            queries = torch.as_tensor(views.queries[start:stop])
            out[start:stop] = model(clouds, queries).double().numpy()
    return out


def sdf_metrics(
    pred: np.ndarray,
    labels: np.ndarray,
    scales: np.ndarray,
    gain: float,
    loss: str = "l1",
    columns: np.ndarray | None = None,
) -> dict[str, float]:
    """Metres metrics of tanh outputs ``pred`` (V, Q) against ``labels`` (V, Q); see module doc.

    Args:
        pred, labels: tanh-scaled normalised distances, (V, Q).
        scales: (V,) normalised units per metre of each view.
        gain: the labels' tanh gain.
        columns: (Q,) recipe index of each column (default ``0 .. Q-1``), to find the uniform
            block of the recipe.
    """
    from stages.models.pointsdf import TANH_CLAMP
    from stages.models.sdf_labels import SURFACE_SAMPLES

    labels = np.asarray(labels, dtype=np.float64)
    scales = np.asarray(scales, dtype=np.float64)[:, None]
    d_pred = np.arctanh(np.clip(pred, -TANH_CLAMP, TANH_CLAMP)) / gain / scales
    d_true = np.arctanh(np.clip(labels, -TANH_CLAMP, TANH_CLAMP)) / gain / scales
    err = np.abs(d_pred - d_true)
    near = np.abs(d_true) < NEAR_SURFACE_M
    same_sign = (d_pred > 0.0) == (d_true > 0.0)
    residual = pred - labels
    # the uniform block of the recipe: the volume around the view, hidden back included
    columns = np.arange(labels.shape[1]) if columns is None else np.asarray(columns)
    uniform = columns >= 2 * SURFACE_SAMPLES
    inside_pred, inside_true = d_pred[:, uniform] <= 0.0, d_true[:, uniform] <= 0.0
    union = np.logical_or(inside_pred, inside_true).sum()
    return {
        "loss": float(np.mean(np.abs(residual)) if loss == "l1" else np.mean(residual**2)),
        "mae_m": float(err.mean()),
        "near_mae_m": float(err[near].mean()) if near.any() else float("nan"),
        "sign_acc": float(same_sign.mean()),
        "near_sign_acc": float(same_sign[near].mean()) if near.any() else float("nan"),
        "far_sign_acc": float(same_sign[~near].mean()) if (~near).any() else float("nan"),
        "near_fraction": float(near.mean()),
        "zero_near_mae_m": float(np.abs(d_true[near]).mean()) if near.any() else float("nan"),
        "uniform_sign_acc": float(same_sign[:, uniform].mean()),
        "uniform_inside_iou": float(np.logical_and(inside_pred, inside_true).sum() / union)
        if union
        else float("nan"),
    }


def evaluate_views(model: PointSDF, views: ViewSet, loss: str = "l1") -> dict[str, float]:
    """:func:`sdf_metrics` of ``model`` on all labelled queries of ``views`` (pooled)."""
    pred = predict_views(model, views)
    return sdf_metrics(
        pred, views.labels, views.scales, model.config.tanh_gain, loss, views.recipe_columns()
    )


def render_views(objects: str, yaws_deg: Sequence[float], seed: int = 0) -> dict[str, ViewSet]:
    """Rendered, perceived and labelled partial views of every object of set/folder ``objects``.

    Each object is settled on the table at each yaw (degrees) by :func:`stages.scene.run`
    (noise on, ``seed``); its perceived cloud is labelled from the true mesh at the true pose
    with ``np.random.default_rng([seed, 2, object_index, yaw_index])``. Returns name -> views.
    """
    from stages.io.run_files import read_cloud
    from stages.models.sdf_labels import make_sdf_labels
    from stages.objects.registry import get_object, load_object_set
    from stages.scene import SceneConfig
    from stages.scene import run as run_scene

    out: dict[str, ViewSet] = {}
    with tempfile.TemporaryDirectory(prefix="vtgrasp-sdf-eval-") as tmp:
        for k, name in enumerate(load_object_set(objects)):
            mesh = get_object(objects, name).surface_mesh()
            examples = []
            for j, yaw in enumerate(yaws_deg):
                run_dir = Path(tmp) / f"{name}_{j}"
                scene = run_scene(
                    SceneConfig(
                        object=name, run=run_dir, objects=objects, yaw_deg=float(yaw), seed=seed
                    )
                ).scene
                T = np.asarray(scene["truth"]["T_world_object"], dtype=np.float64)
                rng = np.random.default_rng([seed, 2, k, j])
                examples.append(make_sdf_labels(read_cloud(run_dir), mesh, rng, T))
            out[name] = ViewSet.from_labels(examples, [name] * len(examples))
    return out


def evaluate_objects(
    model: PointSDF, views: dict[str, ViewSet], loss: str = "l1"
) -> dict[str, Any]:
    """Per-object metrics (``per_object``: name -> metrics, each object's views pooled) and their
    unweighted mean over objects (``mean``)."""
    per_object = {name: evaluate_views(model, v, loss) for name, v in views.items()}
    keys = next(iter(per_object.values())).keys() if per_object else []
    mean = {k: float(np.mean([m[k] for m in per_object.values()])) for k in keys}
    return {
        "per_object": per_object,
        "mean": mean,
        "views_per_object": {name: len(v) for name, v in views.items()},
    }


# ---------------------------------------------------------------------------- training


def train_epoch(
    model: PointSDF,
    optimiser: torch.optim.Optimizer,
    views: ViewSet,
    batch_size: int,
    queries: int,
    rng: np.random.Generator,
    loss: str = "l1",
) -> float:
    """One pass over ``views`` in shuffled minibatches; returns the mean step loss.

    Every step takes ``batch_size`` views and, per view, ``queries`` of its labels drawn
    without replacement by ``rng`` (the only randomness).
    """
    import torch

    from stages.models.sdf_labels import QUERIES_PER_VIEW

    model.train()
    order = rng.permutation(len(views))
    total, steps = 0.0, 0
    for start in range(0, len(order), batch_size):
        index = np.sort(order[start : start + batch_size])
        pick = np.argpartition(rng.random((len(index), QUERIES_PER_VIEW)), queries - 1, axis=1)
        pick = pick[:, :queries]
        rows = index[:, None]
        clouds = torch.as_tensor(views.clouds[index])
        q = torch.as_tensor(views.queries[rows, pick])
        target = torch.as_tensor(views.labels[rows, pick])
        optimiser.zero_grad(set_to_none=True)
        value = _loss(model(clouds, q), target, loss)
        value.backward()
        optimiser.step()
        total += float(value.detach())
        steps += 1
    return total / max(steps, 1)


def labels_cache_path(out: str | Path) -> Path:
    """``<stem>.labels.npz`` next to the checkpoint ``out``."""
    out = Path(out)
    return out.with_name(out.stem + ".labels.npz")


def _check_inputs(config: TrainSDFConfig) -> Path:
    """Validate the settings, the dataset's schema and the evaluation set before anything is
    hashed or labelled; the dataset's path."""
    config.validate()
    data = Path(config.data)
    read_views(data)  # schema and fields first: a bad file fails before hashing or labelling
    if config.eval_objects is not None:
        from stages.objects.registry import load_object_set

        if not load_object_set(config.eval_objects):  # an unknown set fails now, not at the end
            raise InputError(f"--eval-objects {config.eval_objects}: no objects found")
    return data


def _split_views(config: TrainSDFConfig, views):
    """Train, validation and per-epoch validation views (split by object) and the split's
    record."""
    train_idx, val_idx = split_by_object(views.names, config.val_fraction, config.seed)
    train_views, val_views = views.subset(train_idx), views.subset(val_idx)
    split = {
        "train_rows": len(train_idx),
        "val_rows": len(val_idx),
        "train_objects": len(set(train_views.names)),
        "val_objects": len(set(val_views.names)),
        "fraction": config.val_fraction,
        "seed": config.seed,
    }
    return train_views, val_views, val_views.thinned(EPOCH_VAL_STRIDE), split


def _train_epochs(
    config, training, model, optimiser, train_views, epoch_val_views, split, progress
):
    """The epochs left of the schedule, each checkpointed (resumable)."""
    from stages.models.training import Schedule, set_lr

    schedule = Schedule.scaled(config.epochs, config.lr)
    model_config = {"pointsdf": config.network.to_dict()}
    for epoch in range(training.start_epoch, config.epochs):
        tic = time.perf_counter()
        rng = training.epoch_rng(epoch)
        lr = schedule.lr_at(epoch)
        set_lr(optimiser, lr)
        train_loss = train_epoch(
            model, optimiser, train_views, config.batch_size, config.queries, rng, config.loss
        )
        val = evaluate_views(model, epoch_val_views, config.loss)
        row = {
            "train_loss": train_loss,
            "lr": lr,
            "seconds": time.perf_counter() - tic,
            **{f"val_{k}": v for k, v in val.items()},
        }
        training.end_epoch(row, {"pointsdf": model}, model_config, {"pointsdf": optimiser}, split)
        log.info(
            "train-sdf epoch %d/%d: loss %.4f val near MAE %.2f mm",
            epoch + 1,
            config.epochs,
            train_loss,
            1e3 * val["near_mae_m"],
        )
        if progress is not None:
            progress(epoch + 1, config.epochs, row)


def _final_metrics(config: TrainSDFConfig, model, val_views) -> dict[str, Any]:
    """The trained model on the whole validation split and on the rendered evaluation set."""
    metrics: dict[str, Any] = {
        "validation": evaluate_views(model, val_views, config.loss),
        "near_surface_m": NEAR_SURFACE_M,
    }
    if config.eval_objects is not None:
        rendered = render_views(config.eval_objects, config.eval_yaws_deg, config.seed)
        metrics["eval"] = {
            "objects": str(config.eval_objects),
            "yaws_deg": list(config.eval_yaws_deg),
            **evaluate_objects(model, rendered, config.loss),
        }
    return metrics


TRAINING_CURVES = {
    "loss (tanh units)": ["train_loss", "val_loss"],
    "validation error (m)": ["val_mae_m", "val_near_mae_m"],
    "validation sign accuracy": ["val_sign_acc", "val_near_sign_acc"],
}
"""The checkpoint's training-curve plots: title -> history columns."""


def run(config: TrainSDFConfig, progress: Progress | None = None) -> Path:
    """Train (or resume) PointSDF as configured; returns the checkpoint path.

    ``progress(epoch, epochs, row)`` is called after every finished epoch (1-based ``epoch``)
    with that epoch's history row (``train_loss`` and the ``val_*`` metrics, metres).
    A checkpoint that is already complete (same settings and data) is returned as is.
    """
    import torch

    from stages.models.pointsdf import PointSDF
    from stages.models.training import TrainingRun

    data = _check_inputs(config)
    training = TrainingRun(
        config.out,
        "pointsdf",
        config.training_settings(),
        {"data": data},
        config.seed,
        restart=config.restart,
    )
    if training.complete:
        log.info("train-sdf: %s is already complete", config.out)
        return Path(config.out)
    views = build_views(
        data, config.seed, labels_cache_path(config.out), training.inputs["data"]["sha256"]
    )
    train_views, val_views, epoch_val_views, split = _split_views(config, views)
    torch.manual_seed(config.seed)
    model = PointSDF(config.network)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    training.restore({"pointsdf": model}, {"pointsdf": optimiser})
    _train_epochs(config, training, model, optimiser, train_views, epoch_val_views, split, progress)
    metrics = _final_metrics(config, model, val_views)
    model_config = {"pointsdf": config.network.to_dict()}
    return training.finish(metrics, {"pointsdf": model}, model_config, split, TRAINING_CURVES)


# ---------------------------------------------------------------------------- evaluation only


def evaluate_checkpoint(
    model_path: str | Path, objects: str, yaws_deg: Sequence[float], seed: int = 0, loss: str = "l1"
) -> dict[str, Any]:
    """The real-mesh evaluation of a finished ``pointsdf.pt`` (``vtgrasp eval-sdf``).

    Renders and labels the views of set/folder ``objects`` at ``yaws_deg`` exactly as the end of
    :func:`run` does (:func:`render_views` with ``seed``) and returns :func:`evaluate_objects`'s
    result plus the checkpoint's path and sha256, so that a metric added after training can be
    measured on a shipped checkpoint without retraining it.
    """
    from stages.models.pointsdf import load_pointsdf
    from stages.objects.registry import load_object_set

    model = load_pointsdf(model_path)
    if not load_object_set(objects):
        raise InputError(f"--objects {objects}: no objects found")
    if not yaws_deg or not all(math.isfinite(y) for y in yaws_deg):
        raise InputError(f"--yaws must be finite degrees, got {list(yaws_deg)}")
    rendered = render_views(objects, yaws_deg, seed)
    return {
        "checkpoint": str(model_path),
        "checkpoint_sha256": sha256_file(model_path),
        "objects": str(objects),
        "yaws_deg": list(yaws_deg),
        "seed": seed,
        "near_surface_m": NEAR_SURFACE_M,
        **evaluate_objects(model, rendered, loss),
    }


@dataclass(frozen=True)
class EvalSDFConfig:
    """One real-mesh evaluation of a finished PointSDF (``vtgrasp eval-sdf``)."""

    model: Path
    """A finished ``pointsdf.pt``."""
    objects: str
    """Object set or mesh folder whose objects are rendered."""
    out: Path
    """Metrics JSON to write (the result of :func:`evaluate_checkpoint`)."""
    yaws_deg: tuple[float, ...] = EVAL_YAWS_DEG
    """Yaws (degrees) at which each object is rendered."""
    seed: int = 0
    """Seeds the camera noise and the label sampling."""


def run_eval(config: EvalSDFConfig) -> dict[str, Any]:
    """:func:`evaluate_checkpoint` as configured; writes ``config.out`` atomically (JSON,
    only once the evaluation succeeded) and returns the result."""
    result = evaluate_checkpoint(config.model, config.objects, config.yaws_deg, config.seed)
    write_text(Path(config.out), json.dumps(result, indent=2) + "\n")
    return result
