"""Point clouds from depth images: back-projection to the world frame, cropping, resampling.

Depth images hold z (m) per pixel with 0 for a missing pixel (see
:mod:`stages.geometry.pinhole`); clouds are (N, 3) float64 arrays in metres, in the frame their
name carries (``cloud_world``, ``p_obj``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from stages.errors import InputError
from stages.geometry.pinhole import CameraIntrinsics
from stages.geometry.rigid import as_rigid_transform

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned box in the world frame (m) that holds the table top and the object.

    Attributes:
        min_xyz: lower corner (x, y, z).
        max_xyz: upper corner (x, y, z).
    """

    min_xyz: tuple[float, float, float]
    max_xyz: tuple[float, float, float]

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.min_xyz, float), np.asarray(self.max_xyz, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise InputError(f"workspace needs min < max on x, y, z, got {lo} and {hi}")

    @classmethod
    def around(
        cls,
        table_point_world: np.ndarray | tuple[float, float, float],
        half_extent_xy: float = 0.35,
        below: float = 0.3,
        above: float = 0.6,
    ) -> Workspace:
        """A box around a point on the object's vertical axis (the table-top point under it,
        or its centre): +-half_extent_xy in x and y, z from ``below`` under to ``above`` over
        the point (m). The default ``below`` keeps the table top in the box for a point up to
        0.3 m above it; what lies under the table is removed with the table."""
        c = np.asarray(table_point_world, dtype=float).reshape(3)
        if not np.all(np.isfinite(c)):
            raise InputError(f"workspace centre must be finite, got {c}")
        lo = (c[0] - half_extent_xy, c[1] - half_extent_xy, c[2] - below)
        hi = (c[0] + half_extent_xy, c[1] + half_extent_xy, c[2] + above)
        return cls(tuple(float(v) for v in lo), tuple(float(v) for v in hi))  # type: ignore[arg-type]

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the world points (N, 3) lie inside the box."""
        pts = np.asarray(points, dtype=float)
        lo, hi = np.asarray(self.min_xyz), np.asarray(self.max_xyz)
        return np.all((pts >= lo) & (pts <= hi), axis=1)


def check_depth(depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """The depth image as (H, W) float64 after checking shape and values; raises InputError."""
    d = np.asarray(depth)
    if d.ndim != 2 or d.shape != (intrinsics.height, intrinsics.width):
        raise InputError(
            f"depth image has shape {d.shape}, expected ({intrinsics.height}, "
            f"{intrinsics.width}) for the given intrinsics"
        )
    if not np.issubdtype(d.dtype, np.number):
        raise InputError(f"depth image must be numeric, got dtype {d.dtype}")
    d = d.astype(np.float64)
    bad = ~np.isfinite(d)
    if bad.any():
        raise InputError(
            f"depth image has {int(bad.sum())} NaN/inf pixels; mark missing depth with 0"
        )
    if (d < 0).any():
        raise InputError(f"depth image has {int((d < 0).sum())} negative pixels")
    return d


def check_points(points: np.ndarray, name: str, min_points: int = 1) -> np.ndarray:
    """The cloud as (N, 3) float64 after checking shape, finiteness and size."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"{name} must have shape (N, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError(f"{name} has {int((~np.isfinite(pts)).any(axis=1).sum())} NaN/inf points")
    if len(pts) < min_points:
        raise InputError(f"{name} has {len(pts)} points, needs at least {min_points}")
    return pts


def depth_to_cloud(
    depth: np.ndarray, intrinsics: CameraIntrinsics, T_world_camera: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame point cloud of the valid pixels of a depth image.

    Args:
        depth: (H, W) z in metres, 0 = missing (dropped); NaN/inf/negative raise InputError.
        intrinsics: pinhole intrinsics of the image.
        T_world_camera: (4, 4) camera pose, OpenCV camera frame.

    Returns:
        ``(cloud_world, pixels)``: (N, 3) float64 points in metres and (N,) int64 flat pixel
        indices (row * W + column) they came from, in row-major order.
    """
    d = check_depth(depth, intrinsics)
    T = as_rigid_transform(T_world_camera, "T_world_camera")
    pixels = np.flatnonzero(d > 0)
    if len(pixels) == 0:
        raise InputError("depth image has no valid pixels (all 0)")
    rows, cols = np.divmod(pixels, intrinsics.width)
    z = d.reshape(-1)[pixels]
    p_cam = np.stack(
        [(cols - intrinsics.cx) / intrinsics.fx * z, (rows - intrinsics.cy) / intrinsics.fy * z, z],
        axis=1,
    )
    cloud = p_cam @ T[:3, :3].T + T[:3, 3]
    log.debug("depth image -> %d world points", len(cloud))
    return cloud, pixels


def resample_cloud(points: np.ndarray, n: int = 1000, seed: int = 0) -> np.ndarray:
    """A fixed-size cloud (n, 3) for models with a fixed input size (PointSDF takes 1000).

    Draws n points without replacement when the cloud has at least n, else keeps every point
    once and fills up with random repeats. Seeded: the same cloud and seed give the same output.
    """
    pts = check_points(points, "cloud to resample")
    if n <= 0:
        raise InputError(f"resample size must be positive, got {n}")
    rng = np.random.default_rng(seed)
    if len(pts) >= n:
        idx = rng.choice(len(pts), size=n, replace=False)
    else:
        idx = np.concatenate([np.arange(len(pts)), rng.integers(0, len(pts), n - len(pts))])
        rng.shuffle(idx)
    return pts[idx]
