"""Occupancy voxel grids in the object frame: 32^3, the object in the central 26^3 (Lu et al.).

Following Lu et al.'s code (``data_proc_lib.py`` / ``gen_voxel_from_pcd.cpp`` in
QingkaiLu/multi-fingered_grasp_planners), the grid is centred on the object frame origin, the
voxel size is the object's largest extent / 26, and a 3-voxel margin on each side makes it 32^3;
the margin holds what the partial view's box missed (the full object behind the visible side).

Voxel ``(i, j, k)`` covers ``p_obj`` in ``[(i - 16) s, (i - 15) s) x ...`` for voxel size s, so
the frame origin is the corner shared by the eight central voxels. Index order follows the
object axes: ``grid[i, j, k]`` is x index i, y index j, z index k.

Two grids per view: the partial grid from the object's point cloud (the classifiers' input)
and the full grid from the object's true mesh (the voxel autoencoder's reconstruction target),
both in the same frame and voxel size. The mesh grid marks voxels whose centre is inside the
mesh by the generalised winding number (libigl ``fast_winding_number``; robust for open,
non-watertight scans such as the YCB meshes) plus voxels the surface passes through.

For a closed mesh (every directed edge matched by its reverse) the winding number at a point is
exactly the signed count of surface crossings on a ray from it, an integer, so
:func:`occupancy_from_mesh` counts them along the grid's z columns instead (about 10-100x faster
than ``fast_winding_number`` on a 32^3 grid) and gives the same grid: the fast winding number
differs from the exact one by far less than the 0.5 to the threshold (below 0.01 on the 18
ycb-like and 32 train meshes checked, where the grids came out identical in 150 of 150 views).
A column that passes within rounding distance of an edge, a vertex or a voxel centre on the
surface, where counting would be ill-conditioned, is left to ``fast_winding_number`` (evaluated
on those centres only; its value at a point does not depend on the other queries).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal

import igl
import numpy as np
import trimesh

from stages.errors import InputError
from stages.geometry.rigid import as_rigid_transform, invert, transform_points
from stages.perception.cloud import check_points

log = logging.getLogger(__name__)

GRID_DIM = 32
INNER_DIM = 26


@dataclass(frozen=True, eq=False)
class VoxelGrid:
    """Geometry of an object-frame occupancy grid.

    Attributes:
        T_world_object: (4, 4) float64 pose of the object frame (the grid centre) in the world.
        voxel_size: edge length of one voxel (m).
        dim: voxels per axis (32).
        inner_dim: voxels per axis of the central block sized to the object (26).
    """

    T_world_object: np.ndarray
    voxel_size: float
    dim: int = GRID_DIM
    inner_dim: int = INNER_DIM

    def __post_init__(self) -> None:
        as_rigid_transform(self.T_world_object, "voxel grid T_world_object")
        if not np.isfinite(self.voxel_size) or self.voxel_size <= 0:
            raise InputError(f"voxel size must be positive and finite, got {self.voxel_size}")
        if self.dim % 2 or self.inner_dim % 2 or not 0 < self.inner_dim <= self.dim:
            raise InputError(
                f"grid dims must be even with inner <= dim, got {self.inner_dim}, {self.dim}"
            )

    @classmethod
    def for_object(
        cls,
        T_world_object: np.ndarray,
        size: np.ndarray,
        dim: int = GRID_DIM,
        inner_dim: int = INNER_DIM,
    ) -> VoxelGrid:
        """The grid of an object of extents ``size`` (3,) m: voxel size = max extent / inner."""
        size = np.asarray(size, dtype=float).reshape(3)
        if not np.all(np.isfinite(size)) or size.max() <= 0:
            raise InputError(f"object size must be finite with a positive extent, got {size}")
        return cls(np.asarray(T_world_object, float), float(size.max()) / inner_dim, dim, inner_dim)

    def indices(self, p_obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Voxel indices (N, 3) int64 of object-frame points (N, 3) m, and (N,) bool inside.

        Points on the outer faces of the central block (|p| = inner_dim / 2 voxels, e.g. the
        extreme points of the cloud that set the voxel size) are kept in the block.
        """
        half = self.dim // 2
        half_inner = self.inner_dim / 2 * self.voxel_size
        p = np.asarray(p_obj, dtype=float)
        idx = np.floor(p / self.voxel_size).astype(np.int64) + half
        in_block = np.all(np.abs(p) <= half_inner * (1 + 1e-9), axis=1)
        lo, hi = half - self.inner_dim // 2, half + self.inner_dim // 2 - 1
        idx[in_block] = np.clip(idx[in_block], lo, hi)
        inside = np.all((idx >= 0) & (idx < self.dim), axis=1)
        return idx, inside

    def centres_object(self) -> np.ndarray:
        """Voxel centres (dim, dim, dim, 3) in the object frame (m)."""
        c = (np.arange(self.dim) - self.dim // 2 + 0.5) * self.voxel_size
        return np.stack(np.meshgrid(c, c, c, indexing="ij"), axis=-1)

    def centres_world(self) -> np.ndarray:
        """Voxel centres (dim, dim, dim, 3) in the world frame (m)."""
        c = self.centres_object().reshape(-1, 3)
        return transform_points(self.T_world_object, c).reshape(self.dim, self.dim, self.dim, 3)


def occupancy_from_points(points_world: np.ndarray, grid: VoxelGrid) -> np.ndarray:
    """Occupancy (dim, dim, dim) bool of the voxels holding at least one of the world points
    (N, 3); points outside the grid are ignored."""
    pts = check_points(points_world, "cloud to voxelise")
    p_obj = transform_points(invert(grid.T_world_object), pts)
    idx, inside = grid.indices(p_obj)
    occ = np.zeros((grid.dim,) * 3, dtype=bool)
    i = idx[inside]
    occ[i[:, 0], i[:, 1], i[:, 2]] = True
    if not inside.all():
        log.debug("%d of %d points fell outside the voxel grid", int((~inside).sum()), len(pts))
    return occ


def occupancy_from_mesh(
    mesh: trimesh.Trimesh,
    grid: VoxelGrid,
    mesh_frame: Literal["world", "object"] = "world",
    winding_threshold: float = 0.5,
    surface: bool = True,
    seed: int = 0,
) -> np.ndarray:
    """Occupancy (dim, dim, dim) bool of the solid a (possibly open) triangle mesh encloses.

    Args:
        mesh: the object's true mesh, vertices in metres.
        grid: the grid (frame and voxel size), e.g. that of the partial view.
        mesh_frame: whether the mesh vertices are in the world or the object frame.
        winding_threshold: a voxel centre with generalised winding number above this is inside
            (0.5 for a closed mesh; holes in a scan lower it locally but rarely below 0.5).
        surface: also mark the voxels the surface passes through (by dense surface sampling,
            about 4 samples per voxel face area), so walls thinner than a voxel still appear.
        seed: seed of the surface sampling.
    """
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError("object mesh must be a non-empty trimesh.Trimesh")
    vertices = np.asarray(mesh.vertices, dtype=float)
    if not np.all(np.isfinite(vertices)):
        raise InputError("object mesh has NaN/inf vertices")
    if mesh_frame == "world":
        v_obj = transform_points(invert(grid.T_world_object), vertices)
    elif mesh_frame == "object":
        v_obj = vertices
    else:
        raise InputError(f"mesh_frame must be 'world' or 'object', got {mesh_frame!r}")
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    v_obj = np.ascontiguousarray(v_obj)
    queries = grid.centres_object().reshape(-1, 3)
    if _integer_margin(winding_threshold) >= THRESHOLD_MARGIN and is_closed(faces):
        winding, ambiguous = column_winding_numbers(v_obj, faces, grid)
        winding = winding.reshape(-1)
        ambiguous = np.repeat(ambiguous.reshape(-1), grid.dim)  # (i, j) column -> its k voxels
        if ambiguous.any():
            winding[ambiguous] = igl.fast_winding_number(v_obj, faces, queries[ambiguous])
    else:  # an open mesh (a scan): the winding number is fractional near its holes
        winding = igl.fast_winding_number(v_obj, faces, queries)
    occ = (winding > winding_threshold).reshape((grid.dim,) * 3)
    if surface:
        mesh_obj = trimesh.Trimesh(v_obj, faces, process=False)
        count = int(np.clip(4.0 * mesh_obj.area / grid.voxel_size**2, 1000, 500_000))
        samples, _ = trimesh.sample.sample_surface(mesh_obj, count, seed=seed)
        idx, inside = grid.indices(samples)
        i = idx[inside]
        occ[i[:, 0], i[:, 1], i[:, 2]] = True
    log.debug("mesh occupancy: %d voxels", int(occ.sum()))
    return occ


THRESHOLD_MARGIN = 0.1
"""The exact (integer) winding number of a closed mesh replaces ``fast_winding_number`` only
for thresholds at least this far from an integer (its approximation error is below 0.01)."""
AMBIGUITY_TOLERANCE = 1e-9
"""Relative to the grid's extent: a column closer than this to a projected edge or vertex, or
a voxel centre closer than this to a crossing, is left to ``fast_winding_number``."""


def _integer_margin(value: float) -> float:
    return abs(value - round(value))


def is_closed(faces: np.ndarray) -> bool:
    """Whether the triangles ``faces`` (F, 3) int form a closed oriented surface: every directed
    edge a->b is matched by an edge b->a (watertight and consistently wound, with any number of
    shells). Then the generalised winding number is an integer off the surface."""
    a = faces.reshape(-1)
    b = np.roll(faces, -1, axis=1).reshape(-1)
    n = int(faces.max()) + 1 if faces.size else 0
    return bool(np.array_equal(np.sort(a * n + b), np.sort(b * n + a)))


def column_winding_numbers(
    v_obj: np.ndarray, faces: np.ndarray, grid: VoxelGrid
) -> tuple[np.ndarray, np.ndarray]:
    """Exact winding numbers of a closed mesh at the voxel centres, by crossings along z.

    Args:
        v_obj: (V, 3) float64 vertices in the grid's (object) frame, m.
        faces: (F, 3) int64 triangles, closed (:func:`is_closed`).
        grid: the grid; its voxel centres are those of :meth:`VoxelGrid.centres_object`.

    Returns:
        ``winding`` (dim, dim, dim) float64: at each centre, the number of triangles the ray
        from it towards +z crosses with their normal up, minus those crossed with their normal
        down (+1 inside an outward-wound shell, 0 outside); ``ambiguous`` (dim, dim) bool, the
        (x, y) columns whose counts are not to be trusted (a column within rounding distance of
        a projected edge or vertex, or a centre within it of a crossing); their ``winding`` is
        meaningless.
    """
    dim, s = grid.dim, grid.voxel_size
    c = (np.arange(dim) - dim // 2 + 0.5) * s  # exactly the coordinates of centres_object()
    tol = AMBIGUITY_TOLERANCE * s * dim
    tri = v_obj[faces]  # (F, 3, 3)
    x, y, z = tri[..., 0], tri[..., 1], tri[..., 2]  # (F, 3) each
    # columns whose (x, y) fall in each triangle's bounding box (widened, so that a column on
    # its border is tested exactly below)
    lo = np.ceil((np.stack([x.min(1), y.min(1)], 1) - tol - c[0]) / s - 1e-6).astype(np.int64)
    hi = np.floor((np.stack([x.max(1), y.max(1)], 1) + tol - c[0]) / s + 1e-6).astype(np.int64)
    lo, hi = np.clip(lo, 0, dim), np.clip(hi, -1, dim - 1)
    ni, nj = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0), np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    count = ni * nj
    t = np.repeat(np.arange(len(faces)), count)  # (K,) the triangle of each (triangle, column)
    start = np.cumsum(count) - count
    r = np.arange(len(t)) - start[t]  # rank of the column within its triangle's box
    ci = lo[t, 0] + r // nj[t]
    cj = lo[t, 1] + r % nj[t]
    px, py = c[ci], c[cj]
    tx, ty = x[t], y[t]  # (K, 3)
    ex, ey = np.roll(tx, -1, axis=1) - tx, np.roll(ty, -1, axis=1) - ty  # edge i -> i + 1
    # edge functions (twice the signed area of edge i and the column point): > 0 on the left
    e = ex * (py[:, None] - ty) - ey * (px[:, None] - tx)
    length = np.hypot(ex, ey)
    distance = np.where(
        length > 0,
        np.abs(e) / np.where(length > 0, length, 1.0),
        np.hypot(px[:, None] - tx, py[:, None] - ty),
    )
    near_edge = (distance <= tol).any(axis=1)
    area2 = e.sum(axis=1)  # twice the projected signed area (> 0: normal up)
    inside = ~near_edge & (
        ((e > 0).all(axis=1) & (area2 > 0)) | ((e < 0).all(axis=1) & (area2 < 0))
    )
    ambiguous = np.zeros((dim, dim), dtype=bool)
    ambiguous[ci[near_edge], cj[near_edge]] = True
    # the crossing's height by barycentric interpolation (weight of vertex i: edge i + 1)
    k = np.flatnonzero(inside)
    weights = np.roll(e[k], -1, axis=1) / area2[k, None]
    z_cross = (weights * z[t[k]]).sum(axis=1)
    above = np.searchsorted(c, z_cross)  # centres 0 .. above - 1 lie below the crossing
    gap = np.minimum(
        np.abs(z_cross - c[np.clip(above - 1, 0, dim - 1)]),
        np.abs(z_cross - c[np.clip(above, 0, dim - 1)]),
    )
    touching = gap <= tol
    ambiguous[ci[k[touching]], cj[k[touching]]] = True
    crossings = np.zeros((dim, dim, dim + 1))
    np.add.at(crossings, (ci[k], cj[k], above), np.sign(area2[k]))
    # winding at centre m = the crossings above it: slots m + 1 .. dim
    winding = np.cumsum(crossings[..., ::-1], axis=-1)[..., ::-1][..., 1:]
    return winding, ambiguous
