"""The balanced grip's forces: internal (no net force or moment), inside each contact's
friction pyramid, as little friction as the contacts allow (an opposed pinch needs none), and
none when the contacts cannot squeeze the object without sliding; the grip then falls back to
the centroid grip's forces."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.control.balanced_grip import BalancedGrip, balanced_forces, least_friction_forces
from stages.control.squeeze import SqueezeConfig
from stages.robot.joints import HAND_OPEN

# a thumb against three fingers on the faces of a 6 cm box (palm frame, m), inward normals
POINTS = np.array([[0.03, -0.02, 0.1], [0.03, 0.0, 0.1], [0.03, 0.02, 0.1], [-0.03, 0.0, 0.1]])
INWARD = np.array([[-1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]])


def _normal_and_tangent(force, normal):
    n = force @ normal
    return n, np.linalg.norm(force - n * normal)


def test_an_opposed_grasp_is_squeezed_along_the_normals():
    forces, mu = least_friction_forces(POINTS, INWARD, np.ones(4, bool))
    assert mu < 0.02  # no friction needed
    assert np.abs(forces.sum(axis=0)).max() < 1e-9
    centre = POINTS.mean(axis=0)
    assert np.abs(np.cross(POINTS - centre, forces).sum(axis=0)).max() < 1e-9
    for f in range(4):
        n, t = _normal_and_tangent(forces[f], INWARD[f])
        assert n >= 1.0 - 1e-9 and t <= 0.02 * n + 1e-9
    assert forces[3] @ INWARD[3] == pytest.approx(3.0, rel=1e-6)  # the thumb takes all three


def test_tilted_contacts_need_friction_and_get_no_more_than_that():
    tilt = np.radians(20.0)  # every finger face turned 20 deg about z
    inward = INWARD.copy()
    inward[:3] = [-np.cos(tilt), np.sin(tilt), 0.0]
    forces, mu = least_friction_forces(POINTS, inward, np.ones(4, bool))
    # the turn is shared: fingers and thumb each lean half of it, tan 10 deg (the pyramid is
    # inscribed in the cone, the bisection stops within 0.0125)
    half = np.tan(tilt / 2)
    assert 0.95 * half < mu < half / np.cos(np.pi / 8) + 0.0125
    for f in range(4):
        n, t = _normal_and_tangent(forces[f], inward[f])
        assert t <= mu * n + 1e-6  # inside the narrowed cone
    assert np.abs(forces.sum(axis=0)).max() < 1e-9


def test_contacts_on_one_side_cannot_be_squeezed():
    same = np.tile([-1.0, 0.0, 0.0], (4, 1))
    assert balanced_forces(POINTS, same, np.ones(4, bool), 0.8) is None
    assert least_friction_forces(POINTS, same, np.ones(4, bool)) is None
    assert balanced_forces(POINTS, INWARD, np.array([True, False, False, False]), 0.8) is None


@pytest.fixture(scope="module")
def kinematics():
    from stages.robot.kinematics import HandKinematics

    torch.set_num_threads(1)
    return HandKinematics()


def test_the_grip_keeps_its_forces_fixed_and_falls_back_to_the_centroid(kinematics):
    cfg = SqueezeConfig(mode="balanced")
    gains = (np.full(16, 0.5), np.full(16, 0.0125))
    tips = kinematics.fingertips(torch.as_tensor(HAND_OPEN, dtype=kinematics.dtype))
    pads = tips.normals[0].numpy()
    args = (np.zeros(16), 100.0, cfg, kinematics, 0.7, gains)
    fixed = BalancedGrip(HAND_OPEN, np.ones(4, bool), *args, inward=-pads)
    moved = HAND_OPEN + 0.05
    if fixed.balanced:
        np.testing.assert_allclose(fixed.forces(moved), fixed.forces(HAND_OPEN))
    one_side = np.tile(pads[0], (4, 1))
    fallback = BalancedGrip(HAND_OPEN, np.ones(4, bool), *args, inward=one_side)
    assert not fallback.balanced and fallback.friction_used is None
    points = tips.points[0].numpy()
    centroid = points.mean(axis=0) - points
    forces = fallback.forces(HAND_OPEN)
    for f in range(4):  # along the centroid directions
        cos = forces[f] @ centroid[f] / np.linalg.norm(forces[f]) / np.linalg.norm(centroid[f])
        assert cos == pytest.approx(1.0)
