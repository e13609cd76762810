"""The whole perception chain: depth image -> object cloud, object frame, size and voxel grid.

``perceive`` runs, in order: back-projection of the depth image to a world cloud
(:mod:`~stages.perception.cloud`), a crop to the workspace box, table removal and object
clustering (:mod:`~stages.perception.segmentation`), the PCA object frame and size
(:mod:`~stages.perception.object_frame`) and the 32^3 occupancy grid
(:mod:`~stages.perception.voxels`).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import trimesh

from stages.geometry.pinhole import CameraIntrinsics
from stages.geometry.rigid import invert, transform_points
from stages.perception.cloud import Workspace, depth_to_cloud, resample_cloud
from stages.perception.object_frame import FrameMode, object_frame
from stages.perception.segmentation import SegmentationConfig, segment_object
from stages.perception.voxels import (
    GRID_DIM,
    INNER_DIM,
    VoxelGrid,
    occupancy_from_mesh,
    occupancy_from_points,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PerceptionConfig:
    """Parameters of :func:`perceive`.

    Attributes:
        workspace: world box to keep before segmentation; None = a box around the expected
            object location (``Workspace.around``), or no crop when that is not given either.
        segmentation: table removal and clustering parameters.
        frame_mode: object frame convention: "pca_upright" (z = world up, footprint PCA) or
            "pca" (3-D PCA as Lu et al.); see :mod:`~stages.perception.object_frame`.
        grid_dim: voxels per axis of the occupancy grid (32).
        inner_dim: voxels per axis of the central block the object fills (26).
    """

    workspace: Workspace | None = None
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    frame_mode: FrameMode = "pca_upright"
    grid_dim: int = GRID_DIM
    inner_dim: int = INNER_DIM


@dataclass(frozen=True, eq=False)
class Perception:
    """What one depth image tells about the object on the table.

    Attributes:
        cloud_world: (N, 3) float64 world points (m) of every valid depth pixel.
        pixels: (N,) int64 flat pixel index (row * W + column) of each point of ``cloud_world``.
        object_indices: (M,) int64 indices of the object's points in ``cloud_world``.
        object_mask: (H, W) bool, the pixels whose points were kept as the object.
        table_plane: (4,) float64 table plane (a, b, c, d), unit normal up (world frame).
        T_world_object: (4, 4) float64 object frame (PCA axes aligned to the world, z up;
            origin at the centre of the object cloud's bounding box).
        size: (3,) float64 object extents (m) along the object frame's x, y, z.
        grid: the voxel grid geometry (object frame, voxel size).
        voxels: (32, 32, 32) bool occupancy of the object cloud in the object frame.
    """

    cloud_world: np.ndarray
    pixels: np.ndarray
    object_indices: np.ndarray
    object_mask: np.ndarray
    table_plane: np.ndarray
    T_world_object: np.ndarray
    size: np.ndarray
    grid: VoxelGrid
    voxels: np.ndarray

    @property
    def object_cloud_world(self) -> np.ndarray:
        """(M, 3) float64 object points in the world frame (m)."""
        return self.cloud_world[self.object_indices]

    @property
    def object_cloud_object(self) -> np.ndarray:
        """(M, 3) float64 object points in the object frame (m)."""
        return transform_points(invert(self.T_world_object), self.object_cloud_world)

    @property
    def voxel_size(self) -> float:
        """Voxel edge length (m) = max(size) / 26."""
        return self.grid.voxel_size

    def resampled_object_cloud(
        self, n: int = 1000, seed: int = 0, frame: Literal["world", "object"] = "world"
    ) -> np.ndarray:
        """A fixed-size (n, 3) sample of the object cloud (e.g. PointSDF's 1000 points)."""
        cloud = self.object_cloud_world if frame == "world" else self.object_cloud_object
        return resample_cloud(cloud, n, seed)

    def full_voxels(
        self, mesh: trimesh.Trimesh, mesh_frame: Literal["world", "object"] = "world"
    ) -> np.ndarray:
        """(32, 32, 32) bool occupancy of the object's true mesh in this view's grid."""
        return occupancy_from_mesh(mesh, self.grid, mesh_frame=mesh_frame)


FLOATING_HEIGHT = 0.02
"""m; an object cloud whose lowest point is higher than this above the table plane is seen only
in part (every ycb-like object's cloud reaches within 6.4 mm of the table at yaws 0/120/240)."""


def view_warnings(object_points: np.ndarray, table_plane: np.ndarray) -> list[str]:
    """One line per reason the perceived object is implausible for a table-top view (empty
    when none): its points start more than :data:`FLOATING_HEIGHT` above the table."""
    from stages.perception.segmentation import height_above_plane

    lowest = float(height_above_plane(object_points, table_plane).min())
    if lowest > FLOATING_HEIGHT:
        return [
            f"the object's cloud starts {lowest * 100:.1f} cm above the table: it is seen "
            "only in part (planning uses what is seen)"
        ]
    return []


def perceive(
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray,
    config: PerceptionConfig = PerceptionConfig(),
    expected_object_xyz: np.ndarray | tuple[float, float, float] | None = None,
) -> Perception:
    """Segment the object on the table from one depth image and describe it.

    Args:
        depth: (H, W) depth image, z in metres, 0 = missing pixel.
        intrinsics: pinhole intrinsics of the depth image.
        T_world_camera: (4, 4) camera pose in the world, OpenCV camera frame.
        config: chain parameters.
        expected_object_xyz: (3,) rough object location (m): a point on the object's vertical
            axis, from the table-top point under it up to its centre; it centres the default
            workspace (``Workspace.around``) and picks the cluster (by horizontal distance).

    Returns:
        The scene cloud, the object cloud and mask, the table plane, the object frame, size and
        occupancy grid. Raises InputError on bad input (wrong shapes, NaN) and when no table or
        no object is found.
    """
    expected = None if expected_object_xyz is None else np.asarray(expected_object_xyz, float)
    cloud, pixels = depth_to_cloud(depth, intrinsics, T_world_camera)
    workspace = config.workspace
    if workspace is None and expected is not None:
        workspace = Workspace.around(expected)
    candidates = np.arange(len(cloud))
    if workspace is not None:
        candidates = np.flatnonzero(workspace.contains(cloud))
    seg = segment_object(cloud[candidates], config.segmentation, expected)
    object_indices = candidates[seg.object_indices]
    object_points = cloud[object_indices]
    frame = object_frame(object_points, config.frame_mode)
    grid = VoxelGrid.for_object(frame.T_world_object, frame.size, config.grid_dim, config.inner_dim)
    voxels = occupancy_from_points(object_points, grid)
    mask = np.zeros(intrinsics.height * intrinsics.width, dtype=bool)
    mask[pixels[object_indices]] = True
    log.info(
        "perceived object: %d points, size %s mm, %d occupied voxels",
        len(object_indices),
        np.round(frame.size * 1000).astype(int).tolist(),
        int(voxels.sum()),
    )
    return Perception(
        cloud_world=cloud,
        pixels=pixels,
        object_indices=object_indices,
        object_mask=mask.reshape(intrinsics.height, intrinsics.width),
        table_plane=seg.table_plane,
        T_world_object=frame.T_world_object,
        size=frame.size,
        grid=grid,
        voxels=voxels,
    )
