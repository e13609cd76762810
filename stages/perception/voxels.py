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
    queries = grid.centres_object().reshape(-1, 3)
    winding = igl.fast_winding_number(np.ascontiguousarray(v_obj), faces, queries)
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
