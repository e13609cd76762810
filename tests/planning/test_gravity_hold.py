"""The gravity hold of a contact set against answers known on paper: two contacts pinching
through the centre of mass hold 2 mu (less the pyramid's inscription), a pinch beside it only
what torsion gives, contacts that do not oppose nothing; the centroid of a solid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stages.geometry.friction_cone import FRICTION_EDGES
from stages.geometry.sdf import DistanceQuery
from stages.planning.gravity_hold import liftable_weight, solid_centroid

PINCH = np.array([[-0.03, 0.0, 0.0], [0.03, 0.0, 0.0]])
INWARD = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])


@pytest.mark.parametrize("mu", [0.5, 0.8])
def test_a_pinch_through_the_centre_of_mass_holds_twice_mu(mu):
    weight = liftable_weight(PINCH, INWARD, np.zeros(3), mu)
    inscribed = math.cos(math.pi / FRICTION_EDGES)
    assert 2 * mu * inscribed - 1e-9 <= weight <= 2 * mu + 1e-9


def test_a_pinch_beside_the_centre_of_mass_holds_only_what_torsion_gives():
    beside = np.array([0.0, 0.02, 0.0])  # 2 cm off the pinch axis
    assert liftable_weight(PINCH, INWARD, beside, 0.8) == pytest.approx(0.0, abs=1e-9)
    torsion = 0.003  # m: each contact turns with at most 3 mm x its normal force
    held = liftable_weight(PINCH, INWARD, beside, 0.8, torsion=torsion)
    assert held == pytest.approx(2 * torsion / 0.02, rel=1e-6)  # W d = torsion (N1 + N2)


def test_a_centre_below_the_pinch_axis_hangs_from_it():
    below = np.array([0.0, 0.0, -0.05])  # on the vertical through the axis: no turning
    inscribed = math.cos(math.pi / FRICTION_EDGES)
    assert liftable_weight(PINCH, INWARD, below, 0.8) >= 2 * 0.8 * inscribed - 1e-9


def test_contacts_that_do_not_oppose_hold_nothing_and_a_third_digit_helps():
    side = np.array([[-0.03, 0.0, 0.0], [0.0, -0.03, 0.0]])
    inward = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # 90 deg apart: no balance
    assert liftable_weight(side, inward, np.zeros(3), 0.8) == pytest.approx(0.0, abs=1e-9)
    tripod = np.vstack([side, [[0.021, 0.021, 0.0]]])
    inward3 = np.vstack([inward, [[-1.0, -1.0, 0.0]]])
    assert liftable_weight(tripod, inward3, np.zeros(3), 0.8) > 1.0


class _Ball:
    def __init__(self, centre, radius):
        self.centre, self.radius = np.asarray(centre, float), radius

    def query(self, points):
        d = points - self.centre
        r = np.linalg.norm(d, axis=1)
        return DistanceQuery(r - self.radius, d / np.maximum(r, 1e-12)[:, None])


def test_the_solid_centroid_of_a_ball_is_its_centre():
    ball = _Ball([0.61, -0.02, 0.05], 0.04)
    centre = solid_centroid(ball, np.array([0.5, -0.12, 0.0]), np.array([0.72, 0.1, 0.12]))
    np.testing.assert_allclose(centre, ball.centre, atol=1e-3)
    empty = solid_centroid(ball, np.array([1.0, 1.0, 1.0]), np.array([1.1, 1.1, 1.1]))
    assert np.isnan(empty).all()
    assert liftable_weight(PINCH, INWARD, empty, 0.8) == 0.0


class _Shell(_Ball):
    """A 2 mm spherical shell (thinner than the grid): SDF^ negative only within its wall."""

    def query(self, points):
        ball = super().query(points)
        return DistanceQuery(np.abs(ball.values) - 0.001, ball.gradients)


def test_a_shell_thinner_than_the_grid_has_the_centroid_of_its_wall():
    shell = _Shell([0.6, 0.0, 0.05], 0.04)
    centre = solid_centroid(shell, np.array([0.5, -0.1, 0.0]), np.array([0.7, 0.1, 0.11]), 0.01)
    np.testing.assert_allclose(centre, shell.centre, atol=2e-3)
