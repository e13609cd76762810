"""Rigid transforms: the one pose check, inversion and point mapping against scipy rotations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stages.errors import InputError
from stages.geometry.rigid import as_rigid_transform, invert, transform_points


def _pose(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    T[:3, 3] = rng.uniform(-1.0, 1.0, 3)
    return T


def test_a_rigid_transform_passes_as_float64():
    T = _pose(0)
    checked = as_rigid_transform(T.tolist(), "T_world_palm")
    assert checked.dtype == np.float64 and checked.shape == (4, 4)
    np.testing.assert_array_equal(checked, T)
    # orthonormal to the 1e-6 tolerance: rounding of a stored pose is accepted
    as_rigid_transform(np.round(T, 7))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda T: T[:3], r"T_x must have shape \(4, 4\), got \(3, 4\)"),
        (lambda T: np.where(np.eye(4, dtype=bool), np.nan, T), "T_x must be finite"),
        (lambda T: T @ np.diag([2.0, 1.0, 1.0, 1.0]), "not a rigid transform.*proper rotation"),
        (lambda T: T @ np.diag([-1.0, 1.0, 1.0, 1.0]), "not a rigid transform.*proper rotation"),
        (lambda T: np.vstack([T[:3], [0.1, 0.0, 0.0, 1.0]]), r"last row must be \[0, 0, 0, 1\]"),
    ],
    ids=["shape", "nan", "scaled", "reflection", "last-row"],
)
def test_a_bad_pose_is_one_input_error_naming_it(change, message):
    with pytest.raises(InputError, match=message):
        as_rigid_transform(change(_pose(1)), "T_x")


def test_invert_composes_to_the_identity():
    for seed in range(5):
        T = _pose(seed)
        np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(T @ invert(T), np.eye(4), atol=1e-12)
        np.testing.assert_allclose(invert(T), np.linalg.inv(T), atol=1e-12)


def test_transform_points_matches_homogeneous_coordinates_and_round_trips():
    T = _pose(2)
    p_b = np.random.default_rng(3).uniform(-0.5, 0.5, (100, 3))
    p_a = transform_points(T, p_b)
    homogeneous = (T @ np.c_[p_b, np.ones(100)].T).T[:, :3]
    np.testing.assert_allclose(p_a, homogeneous, atol=1e-12)
    np.testing.assert_allclose(transform_points(invert(T), p_a), p_b, atol=1e-12)
    # distances are kept: the map is rigid
    np.testing.assert_allclose(
        np.linalg.norm(p_a[1:] - p_a[0], axis=1), np.linalg.norm(p_b[1:] - p_b[0], axis=1)
    )
