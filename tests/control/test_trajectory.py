"""Equal-duration toppra finger trajectories (paper §IV-C)."""

from __future__ import annotations

import numpy as np
import pytest

from stages.control.trajectory import FingerLimits, plan_finger_trajectories
from stages.errors import InputError
from stages.robot.joints import HAND_OPEN

RATE = 100.0


@pytest.fixture(scope="module")
def goal() -> np.ndarray:
    q = HAND_OPEN.copy()
    q[[1, 2, 3]] += [0.6, 0.5, 0.4]  # index: the longest motion
    q[[5, 6]] += [0.2, 0.1]
    q[9] += 0.05
    q[[13, 14]] += [0.3, 0.2]
    return q


def _finger_end_steps(waypoints: np.ndarray, goal: np.ndarray) -> list[int]:
    """First step from which each finger stays at its goal."""
    ends = []
    for f in range(4):
        s = slice(4 * f, 4 * f + 4)
        off = np.flatnonzero(np.abs(waypoints[:, s] - goal[s]).max(axis=1) > 1e-9)
        ends.append(int(off[-1]) + 1 if off.size else 0)
    return ends


def test_fingers_end_together_at_the_goal(goal):
    plan = plan_finger_trajectories(HAND_OPEN, goal, FingerLimits(0.6, 3.0), RATE)
    np.testing.assert_allclose(plan.waypoints[0], HAND_OPEN)
    np.testing.assert_allclose(plan.waypoints[-1], goal)
    assert plan.waypoints.shape == (plan.steps + 1, 16)
    ends = _finger_end_steps(plan.waypoints, goal)
    assert max(ends) - min(ends) <= 1, ends  # all arrive within one control step
    assert plan.duration == pytest.approx(plan.steps / RATE)
    assert plan.finger_durations.max() <= plan.duration < plan.finger_durations.max() + 1 / RATE
    # index: 0.6 rad at 0.6 rad/s, 3 rad/s^2 -> trapezoid of 1.0 + 0.2 s
    assert plan.finger_durations[0] == pytest.approx(1.2, abs=0.02)


def test_limits_hold_after_stretching(goal):
    limits = FingerLimits(velocity=0.8, acceleration=2.0)
    plan = plan_finger_trajectories(HAND_OPEN, goal, limits, RATE)
    v = np.diff(plan.waypoints, axis=0) * RATE
    a = np.diff(v, axis=0) * RATE
    assert np.abs(v).max() <= limits.velocity * 1.02
    assert np.abs(a).max() <= limits.acceleration * 1.1  # finite differences of a trapezoid


def test_each_finger_moves_on_its_line(goal):
    plan = plan_finger_trajectories(HAND_OPEN, goal)
    for f in range(4):
        s = slice(4 * f, 4 * f + 4)
        delta = goal[s] - HAND_OPEN[s]
        rel = plan.waypoints[:, s] - HAND_OPEN[s]
        if np.abs(delta).max() == 0:
            assert np.abs(rel).max() == 0
            continue
        u = delta / np.linalg.norm(delta)
        off_line = rel - np.outer(rel @ u, u)
        assert np.abs(off_line).max() < 1e-6
        assert np.all(np.diff(rel @ u) >= -1e-9)  # monotone progress


def test_still_hand_and_bad_input():
    plan = plan_finger_trajectories(HAND_OPEN, HAND_OPEN)
    assert plan.steps == 1 and np.allclose(plan.waypoints, HAND_OPEN)
    with pytest.raises(InputError):
        plan_finger_trajectories(HAND_OPEN[:8], HAND_OPEN)
    with pytest.raises(InputError):
        plan_finger_trajectories(HAND_OPEN, np.full(16, np.nan))
    with pytest.raises(InputError):
        plan_finger_trajectories(HAND_OPEN, HAND_OPEN, FingerLimits(velocity=0.0))
