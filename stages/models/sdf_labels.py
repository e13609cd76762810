"""PointSDF's normalised frame and its training labels for one object view (paper §IV-D).

PointSDF (Van der Merwe et al., ICRA 2020) learns the signed distance of the *full* object from
one partial-view point cloud. Everything the network sees lives in a normalised frame attached
to that cloud, computed the way the PointSDF data generation does it:

- the cloud is resampled (with replacement) to :data:`CLOUD_POINTS` points;
- the origin is the centre of the cloud's axis-aligned bounding box (PointSDF's choice, not the
  centroid: the bounding-box centre does not move with the point density of a partial view);
- one isotropic ``scale`` (normalised units per metre) maps the cloud's largest bounding-box
  extent to ``1 / 1.03``, so the visible part lies in about ``[-0.49, 0.49]`` per axis.

``p_norm = (p_world - centre) * scale`` and ``d_norm = d_metres * scale``; the inverse maps are
``p_world = p_norm / scale + centre`` and ``d_metres = d_norm / scale``.

Labels, 3072 per view (ARCHITECTURE §4 "PointSDF training labels"), in this order:

1. ``[0, 1024)``: 1024 surface samples of the true mesh perturbed by Gaussian noise of variance
   :data:`SURFACE_VARIANCE_A` (std 0.05) per axis, normalised units;
2. ``[1024, 2048)``: the *same* 1024 surface samples perturbed by variance
   :data:`SURFACE_VARIANCE_B` (std 0.0158);
3. ``[2048, 3072)``: 1024 points uniform in ``[-0.6, 0.6]^3`` (normalised units), which covers the
   hidden back of the object too.

The target of each query is the exact signed distance to the true mesh (:class:`MeshSDF`,
metres, positive outside), converted to normalised units and squashed as
``label = tanh(SDF_TANH_GAIN * d_norm)`` in ``(-1, 1)``. PointSDF regresses the normalised SDF
through a tanh output unit; with the gain 1 used here ``tanh(d) = d`` within 3 % for
``|d| < 0.3`` (everything near the object), the labels stay bounded far away, and the map is
inverted exactly by ``d_norm = atanh(label) / SDF_TANH_GAIN``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stages.errors import InputError
from stages.geometry.sdf import MeshSDF

if TYPE_CHECKING:  # trimesh loads with the first labels made (PointSDF's queries need none)
    import trimesh

log = logging.getLogger(__name__)

CLOUD_POINTS = 1000
"""Points of the network's input cloud (PointSDF resamples every view to this size)."""
EXTENT_MARGIN = 1.03
"""The cloud's largest bounding-box extent is scaled to ``1 / EXTENT_MARGIN`` normalised units."""
SURFACE_SAMPLES = 1024
"""Surface samples of the true mesh per view; each is used twice (two noise levels)."""
UNIFORM_SAMPLES = 1024
"""Queries uniform in the box ``[-UNIFORM_HALF_EXTENT, UNIFORM_HALF_EXTENT]^3`` (normalised)."""
UNIFORM_HALF_EXTENT = 0.6
"""Normalised units; half side of the box of uniform queries."""
SURFACE_VARIANCE_A = 0.0025
"""Normalised units squared; per-axis variance of the coarse surface perturbation."""
SURFACE_VARIANCE_B = 0.00025
"""Normalised units squared; per-axis variance of the fine surface perturbation."""
QUERIES_PER_VIEW = 2 * SURFACE_SAMPLES + UNIFORM_SAMPLES
"""3072 labelled queries per view."""
SDF_TANH_GAIN = 1.0
"""``label = tanh(SDF_TANH_GAIN * d_norm)``; dimensionless (per normalised unit)."""


@dataclass(frozen=True)
class CloudFrame:
    """The normalised frame of one partial view.

    Attributes:
        centre: (3,) world, m; the bounding-box centre of the observed cloud (normalised origin).
        scale: normalised units per metre (``p_norm = (p_world - centre) * scale``).
    """

    centre: np.ndarray
    scale: float

    def to_normalised(self, points_world: np.ndarray) -> np.ndarray:
        """Points (N, 3) world, m -> (N, 3) normalised units."""
        return (np.asarray(points_world, dtype=np.float64) - self.centre) * self.scale

    def to_world(self, points_norm: np.ndarray) -> np.ndarray:
        """Points (N, 3) normalised units -> (N, 3) world, m."""
        return np.asarray(points_norm, dtype=np.float64) / self.scale + self.centre


@dataclass(frozen=True)
class SDFLabels:
    """PointSDF's training example for one view; every array is in the normalised frame.

    Attributes:
        cloud: (1000, 3) the resampled partial-view cloud, normalised units.
        queries: (3072, 3) labelled query points, normalised units, ordered as in the module doc.
        labels: (3072,) ``tanh(SDF_TANH_GAIN * d_norm)`` in (-1, 1), positive outside.
        surface: (1024, 3) the unperturbed true-surface samples behind ``queries[:2048]``.
        centre: (3,) world, m; see :class:`CloudFrame`.
        scale: normalised units per metre; see :class:`CloudFrame`.
    """

    cloud: np.ndarray
    queries: np.ndarray
    labels: np.ndarray
    surface: np.ndarray
    centre: np.ndarray
    scale: float

    @property
    def frame(self) -> CloudFrame:
        """The view's :class:`CloudFrame`."""
        return CloudFrame(self.centre, self.scale)


def _as_cloud(cloud_world) -> np.ndarray:
    cloud = np.asarray(cloud_world, dtype=np.float64)
    if cloud.ndim != 2 or cloud.shape[1] != 3 or len(cloud) == 0:
        raise InputError(f"point cloud must have shape (N, 3) with N > 0, got {cloud.shape}")
    if not np.all(np.isfinite(cloud)):
        raise InputError("point cloud must be finite (no NaN or inf)")
    return cloud


def cloud_frame(cloud_world: np.ndarray) -> CloudFrame:
    """The normalised frame of a partial-view cloud (N, 3) world, m.

    Raises :class:`InputError` for a wrong shape, non-finite values, or a cloud with no extent.
    """
    cloud = _as_cloud(cloud_world)
    lo, hi = cloud.min(axis=0), cloud.max(axis=0)
    max_extent = float(np.max(hi - lo))
    if max_extent <= 1e-9:
        raise InputError("point cloud has no spatial extent (all points coincide)")
    return CloudFrame(centre=0.5 * (lo + hi), scale=1.0 / (EXTENT_MARGIN * max_extent))


def normalise_cloud(
    cloud_world: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, CloudFrame]:
    """Resample a cloud (N, 3) world, m to (1000, 3) normalised units; also returns its frame.

    A cloud of exactly 1000 points is kept in order; any other size is drawn with replacement
    by ``rng`` (as PointSDF does), so a view of a few hundred points is still accepted.
    """
    cloud = _as_cloud(cloud_world)
    frame = cloud_frame(cloud)
    if len(cloud) != CLOUD_POINTS:
        cloud = cloud[rng.choice(len(cloud), size=CLOUD_POINTS, replace=True)]
    return frame.to_normalised(cloud), frame


def sample_surface(mesh: trimesh.Trimesh, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` points uniform by area on ``mesh`` (mesh frame), (count, 3); seeded by ``rng``."""
    triangles = np.asarray(mesh.triangles, dtype=np.float64)
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    if not np.isfinite(areas).all() or areas.sum() <= 0.0:
        raise InputError("mesh has no surface area to sample")
    face = rng.choice(len(triangles), size=count, p=areas / areas.sum())
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1.0  # reflect into the triangle so the barycentric samples stay uniform
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    a, b, c = triangles[face, 0], triangles[face, 1], triangles[face, 2]
    return a + u[:, None] * (b - a) + v[:, None] * (c - a)


def to_label(sdf_norm: np.ndarray) -> np.ndarray:
    """Normalised signed distance (N,) -> PointSDF label ``tanh(SDF_TANH_GAIN * d)`` (N,)."""
    return np.tanh(SDF_TANH_GAIN * np.asarray(sdf_norm, dtype=np.float64))


def make_sdf_labels(
    cloud_world: np.ndarray,
    mesh: trimesh.Trimesh,
    rng: np.random.Generator,
    T_world_mesh: np.ndarray | None = None,
) -> SDFLabels:
    """PointSDF's training example for one view of one object.

    Args:
        cloud_world: (N, 3) world, m; the observed partial-view cloud of the object.
        mesh: the object's true mesh, vertices in the mesh frame (m).
        rng: the only source of randomness (resampling, surface samples, noise, uniform queries).
        T_world_mesh: (4, 4) pose of the mesh frame in the world; identity when None.

    Returns:
        :class:`SDFLabels`: cloud (1000, 3), queries (3072, 3), labels (3072,), surface
        (1024, 3), all normalised, plus the frame's ``centre`` (3,) m and ``scale`` (1/m).
    """
    import trimesh

    if not isinstance(mesh, trimesh.Trimesh):
        raise InputError(f"make_sdf_labels needs a trimesh.Trimesh, got {type(mesh).__name__}")
    cloud, frame = normalise_cloud(cloud_world, rng)
    sdf = MeshSDF(mesh, T_world_mesh)
    surface_mesh = sample_surface(mesh, SURFACE_SAMPLES, rng)
    R, t = sdf.T_world_mesh[:3, :3], sdf.T_world_mesh[:3, 3]
    surface = frame.to_normalised(surface_mesh @ R.T + t)
    std_a, std_b = np.sqrt(SURFACE_VARIANCE_A), np.sqrt(SURFACE_VARIANCE_B)
    queries = np.concatenate(
        [
            surface + rng.normal(0.0, std_a, size=surface.shape),
            surface + rng.normal(0.0, std_b, size=surface.shape),
            rng.uniform(-UNIFORM_HALF_EXTENT, UNIFORM_HALF_EXTENT, size=(UNIFORM_SAMPLES, 3)),
        ]
    )
    sdf_metres = sdf.query(frame.to_world(queries)).values
    labels = to_label(sdf_metres * frame.scale)
    log.debug(
        "PointSDF labels: %d queries, %.1f %% inside, scale %.2f per m",
        len(queries),
        100.0 * np.mean(labels < 0.0),
        frame.scale,
    )
    return SDFLabels(
        cloud=cloud,
        queries=queries,
        labels=labels,
        surface=surface,
        centre=frame.centre,
        scale=frame.scale,
    )
