"""The thumb against the fingers' virtual finger: Nguyen's two-contact force-closure test."""

import math

import numpy as np
import pytest

from stages.planning.opposition import friction_cone_deg, opposition_angle


def _box_pinch(thumb_normal):
    """Fingers on the box face x = -0.03 (outward -x), the thumb on x = +0.03."""
    points = np.array([[-0.03, -0.02, 0.0], [-0.03, 0.0, 0.0], [-0.03, 0.02, 0.0], [0.03, 0, 0]])
    normals = np.array([[-1.0, 0, 0]] * 3 + [thumb_normal])
    return points, normals


def test_opposite_faces_are_opposed_and_a_side_face_is_not():
    points, normals = _box_pinch([1.0, 0.0, 0.0])
    assert opposition_angle(points, normals) == pytest.approx(0.0, abs=1e-9)
    # the thumb on a face at right angles (the cheezeit plan: fingers on the end, thumb on
    # the broad face): 90 degrees, outside any friction cone
    side = points.copy()
    side[3] = [0.0, -0.03, 0.0]
    normals[3] = [0.0, -1.0, 0.0]
    assert opposition_angle(side, normals) > friction_cone_deg(0.8)


def test_angle_is_the_worse_of_the_two_cones():
    tilt = math.radians(30.0)
    points, normals = _box_pinch([math.cos(tilt), math.sin(tilt), 0.0])
    assert opposition_angle(points, normals) == pytest.approx(30.0, abs=1e-6)
    assert friction_cone_deg(0.8) == pytest.approx(38.66, abs=0.01)


def test_unnormalised_gradients_and_a_degenerate_grasp():
    points, normals = _box_pinch([5.0, 0.0, 0.0])
    assert opposition_angle(points, 3.0 * normals) == pytest.approx(0.0, abs=1e-9)
    same = np.zeros((4, 3))
    assert opposition_angle(same, normals) == 180.0
