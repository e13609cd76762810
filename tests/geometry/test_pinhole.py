"""Pinhole intrinsics: FOV <-> focal lengths, projection against back-projection, input checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stages.errors import InputError
from stages.geometry.pinhole import CameraIntrinsics


def test_from_fov_gives_the_focal_lengths_and_centre():
    intr = CameraIntrinsics.from_fov(640, 576, 75.0, 65.0)
    assert intr.fx == pytest.approx(320.0 / math.tan(math.radians(37.5)), rel=1e-12)
    assert intr.fy == pytest.approx(288.0 / math.tan(math.radians(32.5)), rel=1e-12)
    assert (intr.cx, intr.cy) == (319.5, 287.5)
    assert intr.fov_deg == pytest.approx((75.0, 65.0), abs=1e-12)
    np.testing.assert_array_equal(
        intr.K, [[intr.fx, 0.0, 319.5], [0.0, intr.fy, 287.5], [0.0, 0.0, 1.0]]
    )


def test_back_projected_pixels_project_onto_their_own_centres():
    intr = CameraIntrinsics(8, 6, 5.0, 7.0, 3.2, 2.4)
    depth = np.random.default_rng(0).uniform(0.5, 2.0, (6, 8))
    points = intr.backproject(depth)
    assert points.shape == (6, 8, 3)
    np.testing.assert_allclose(points[..., 2], depth, atol=0)
    np.testing.assert_allclose(intr.rays()[..., 2], 1.0)
    uv = intr.project(points.reshape(-1, 3))
    vv, uu = np.mgrid[0:6, 0:8]
    np.testing.assert_allclose(uv, np.c_[uu.ravel(), vv.ravel()], atol=1e-12)
    # the principal point is the ray along the optical axis
    np.testing.assert_allclose(intr.project(np.array([[0.0, 0.0, 1.3]])), [[3.2, 2.4]])


def test_bad_intrinsics_and_depth_are_rejected():
    with pytest.raises(InputError, match="size must be positive"):
        CameraIntrinsics(0, 6, 5.0, 5.0, 0.0, 0.0)
    with pytest.raises(InputError, match="fx, fy > 0"):
        CameraIntrinsics(8, 6, -5.0, 5.0, 0.0, 0.0)
    with pytest.raises(InputError, match="fx, fy > 0"):
        CameraIntrinsics(8, 6, 5.0, 5.0, math.nan, 0.0)
    with pytest.raises(InputError, match="field of view"):
        CameraIntrinsics.from_fov(8, 6, 180.0, 60.0)
    with pytest.raises(InputError, match=r"\(6, 8\)"):
        CameraIntrinsics(8, 6, 5.0, 5.0, 3.5, 2.5).backproject(np.ones((8, 6)))
