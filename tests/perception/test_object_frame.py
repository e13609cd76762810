"""PCA object frame and size on synthetic clouds with known pose and extents."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from stages.errors import InputError
from stages.geometry.rigid import transform_points
from stages.perception.object_frame import align_axes_to_world, object_frame


def box_cloud(extents, T_world_box: np.ndarray, n: int = 20_000, seed: int = 0) -> np.ndarray:
    """Points (n, 3) on the whole surface of a box, in the world."""
    pts, _ = trimesh.sample.sample_surface(trimesh.creation.box(extents=extents), n, seed=seed)
    return transform_points(T_world_box, pts)


def pose(yaw: float, centre) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = centre
    return T


@pytest.mark.parametrize("mode", ["pca_upright", "pca", "box_upright"])
def test_upright_box_frame_follows_its_sides(mode):
    extents, T_box = (0.10, 0.06, 0.20), pose(0.3, (0.6, 0.05, 0.85))
    frame = object_frame(box_cloud(extents, T_box), mode=mode)
    R = frame.T_world_object[:3, :3]
    # (the 3-D PCA of surface samples is exact only up to sampling noise, ~0.5 deg here)
    assert np.allclose(R[:, 2], [0, 0, 1], atol=0.01)  # z up
    assert np.allclose(R[:, 0], T_box[:3, 0], atol=0.01)  # box x is the side nearest world x
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(frame.size, extents, atol=0.002)
    assert np.allclose(frame.T_world_object[:3, 3], T_box[:3, 3], atol=0.001)


def test_lu_pca_frame_of_a_lying_box_puts_z_on_its_most_vertical_axis():
    # a box lying on its side and turned: its short axis is vertical
    T_box = np.eye(4)
    T_box[:3, :3] = Rotation.from_euler("ZX", [1.2, np.pi / 2]).as_matrix()
    T_box[:3, 3] = (0.6, 0.0, 0.78)
    frame = object_frame(box_cloud((0.2, 0.06, 0.1), T_box), mode="pca")
    R = frame.T_world_object[:3, :3]
    assert R[:, 2] @ [0, 0, 1] > 0.999
    assert np.allclose(np.sort(frame.size), [0.06, 0.1, 0.2], atol=0.002)
    assert frame.size[2] == pytest.approx(0.06, abs=0.002)  # height along world up


def test_frames_are_right_handed_with_z_up_and_x_forward_for_any_rotation():
    rng = np.random.default_rng(5)
    for R_in in Rotation.random(50, random_state=7).as_matrix():
        axes = R_in.copy()
        axes[:, rng.integers(3)] *= -1  # also left-handed inputs
        R = align_axes_to_world(axes)
        assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
        assert R[2, 2] >= 0 and abs(R[2, 2]) == pytest.approx(np.abs(axes[2]).max())
        assert R[0, 0] >= 0
        # the frame's axes are the input axes up to order and sign
        assert np.allclose(np.sort(np.abs(axes.T @ R), axis=0)[-1], 1.0)


def test_square_footprint_gets_a_tight_box_in_box_mode():
    extents = (0.06, 0.06, 0.12)
    cloud = box_cloud(extents, pose(0.5, (0.6, 0.0, 0.81)))
    tight = object_frame(cloud, mode="box_upright")
    assert np.allclose(tight.size, extents, atol=0.002)
    yaw = np.arctan2(tight.T_world_object[1, 0], tight.T_world_object[0, 0])
    assert np.mod(yaw - 0.5 + np.pi / 4, np.pi / 2) - np.pi / 4 == pytest.approx(0.0, abs=0.01)


def test_bad_clouds_are_rejected():
    cloud = box_cloud((0.1, 0.1, 0.1), np.eye(4), n=100)
    cloud[3, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        object_frame(cloud)
    with pytest.raises(InputError, match="at least 3"):
        object_frame(np.zeros((2, 3)))
    with pytest.raises(InputError, match="unknown object frame mode"):
        object_frame(np.random.default_rng(0).normal(size=(10, 3)), mode="sorted")  # type: ignore[arg-type]
