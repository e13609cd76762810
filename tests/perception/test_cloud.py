"""Depth image -> world cloud, workspace crop, fixed-size resampling."""

from __future__ import annotations

import numpy as np
import pytest

from stages.errors import InputError
from stages.geometry.pinhole import CameraIntrinsics
from stages.geometry.rigid import invert, transform_points
from stages.perception.cloud import Workspace, depth_to_cloud, resample_cloud

INTR = CameraIntrinsics.from_fov(64, 48, 75.0, 65.0)


def pose_looking_down(height: float) -> np.ndarray:
    """Camera ``height`` m above the origin, optical axis along world -z, image x = world x."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = height
    return T


def test_back_projection_inverts_the_projection():
    rng = np.random.default_rng(0)
    T = pose_looking_down(1.0)
    T[:3, 3] += [0.1, -0.2, 0.0]
    depth = rng.uniform(0.6, 2.0, (48, 64))
    depth[5, 7] = 0.0  # missing
    cloud, pixels = depth_to_cloud(depth, INTR, T)
    assert cloud.shape == (64 * 48 - 1, 3) and cloud.dtype == np.float64
    assert 5 * 64 + 7 not in pixels
    p_cam = transform_points(invert(T), cloud)
    assert np.allclose(p_cam[:, 2], depth.reshape(-1)[pixels])
    uv = INTR.project(p_cam)
    rows, cols = np.divmod(pixels, 64)
    assert np.allclose(uv, np.stack([cols, rows], axis=1), atol=1e-9)


def test_plane_at_known_distance_lands_at_its_world_height():
    depth = np.full((48, 64), 1.25)
    cloud, _ = depth_to_cloud(depth, INTR, pose_looking_down(2.0))
    assert np.allclose(cloud[:, 2], 0.75)
    # the image's full width at 1.25 m spans 2 * 1.25 * tan(37.5 deg) (less one pixel)
    width = cloud[:, 0].max() - cloud[:, 0].min()
    assert width == pytest.approx(2 * 1.25 * np.tan(np.radians(37.5)) * 63 / 64, rel=1e-9)


@pytest.mark.parametrize(
    ("value", "message"), [(np.nan, "NaN"), (np.inf, "NaN/inf"), (-0.1, "negative")]
)
def test_bad_depth_values_are_rejected(value, message):
    depth = np.ones((48, 64))
    depth[3, 4] = value
    with pytest.raises(InputError, match=message):
        depth_to_cloud(depth, INTR, np.eye(4))


def test_bad_shapes_and_poses_are_rejected():
    with pytest.raises(InputError, match="shape"):
        depth_to_cloud(np.ones((64, 48)), INTR, np.eye(4))
    with pytest.raises(InputError, match="no valid pixels"):
        depth_to_cloud(np.zeros((48, 64)), INTR, np.eye(4))
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(InputError, match="rotation"):
        depth_to_cloud(np.ones((48, 64)), INTR, T)
    T = np.eye(4)
    T[1, 3] = np.nan
    with pytest.raises(InputError, match="finite"):
        depth_to_cloud(np.ones((48, 64)), INTR, T)


def test_workspace_around_a_table_point():
    ws = Workspace.around((0.6, 0.0, 0.75), half_extent_xy=0.3, below=0.05, above=0.5)
    assert Workspace.around((0.6, 0.0, 0.75)).min_xyz == pytest.approx((0.25, -0.35, 0.45))
    pts = np.array([[0.6, 0.0, 0.75], [0.95, 0.0, 0.8], [0.6, 0.29, 1.24], [0.6, 0.0, 0.69]])
    assert ws.contains(pts).tolist() == [True, False, True, False]
    with pytest.raises(InputError):
        Workspace((0.0, 0.0, 0.0), (1.0, -1.0, 1.0))


def test_resampling_is_seeded_and_fixed_size():
    pts = np.random.default_rng(1).normal(size=(2500, 3))
    a, b = resample_cloud(pts, 1000, seed=3), resample_cloud(pts, 1000, seed=3)
    assert a.shape == (1000, 3) and np.array_equal(a, b)
    assert len(np.unique(a, axis=0)) == 1000  # without replacement when there are enough
    assert not np.array_equal(a, resample_cloud(pts, 1000, seed=4))
    few = resample_cloud(pts[:300], 1000, seed=3)
    assert few.shape == (1000, 3)
    assert len(np.unique(few, axis=0)) == 300  # every point kept, the rest repeats
    with pytest.raises(InputError, match="NaN"):
        resample_cloud(np.full((10, 3), np.nan), 5)
    with pytest.raises(InputError, match="at least 1"):
        resample_cloud(np.zeros((0, 3)), 5)
