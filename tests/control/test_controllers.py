"""Controllers on synthetic observations (no physics): pi (Eq. 6), B1, B2, B5, squeeze."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.control.base import FingerState, Observation
from stages.control.baselines import (
    OpenLoopController,
    VelocityClosingConfig,
    VelocityClosingController,
)
from stages.control.closing import ClosingConfig, VisualTactileController
from stages.control.squeeze import (
    SqueezeConfig,
    joint_increment_target,
    normal_push_target,
    squeeze_offsets,
)
from stages.control.trajectory import plan_finger_trajectories
from stages.geometry.sdf import DistanceQuery
from stages.robot.description import hand_joint_limits
from stages.robot.joints import HAND_OPEN
from stages.robot.kinematics import HandKinematics

NO_CONTACT = np.zeros(4, dtype=bool)


class PlaneSDF:
    """SDF of the half-space below the plane ``n . x = d`` (outside above), world frame."""

    def __init__(self, normal, offset):
        self.n = np.asarray(normal, float) / np.linalg.norm(normal)
        self.d = float(offset)

    def query(self, points):
        points = np.atleast_2d(points)
        return DistanceQuery(points @ self.n - self.d, np.tile(self.n, (len(points), 1)))


@pytest.fixture(scope="module")
def hand() -> HandKinematics:
    torch.set_num_threads(1)
    return HandKinematics()


@pytest.fixture(scope="module")
def goal() -> np.ndarray:
    q = HAND_OPEN.copy()
    q[[1, 2, 5, 6, 9, 10, 13, 14]] += 0.4
    return q


def _T_world_palm() -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float)  # a rotated palm
    T[:3, 3] = [0.5, 0.1, 0.3]
    return T


def test_pi_follows_the_plan_and_stops_a_finger_on_contact(hand, goal):
    plan = plan_finger_trajectories(HAND_OPEN, goal)
    pi = VisualTactileController(plan.waypoints, _T_world_palm(), None, hand)
    pi.reset(HAND_OPEN)
    fire = plan.steps // 2
    held = None
    for k in range(1, plan.steps + 1):
        contact = NO_CONTACT.copy()
        contact[1] = k >= fire  # the middle finger touches halfway
        q_measured = plan.waypoints[k - 1] - 0.01  # lagging a little
        command = pi.step(Observation(k, q_measured, contact))
        if k == fire:
            held = q_measured[4:8].copy()
        if k >= fire:
            np.testing.assert_allclose(command[4:8], held)  # holds the measured joints
        others = np.r_[0:4, 8:16]
        np.testing.assert_allclose(command[others], plan.waypoints[k, others])
    assert pi.states[1] == FingerState.CONTACT
    assert list(pi.states[[0, 2, 3]]) == [FingerState.MOVING] * 3


def test_pi_gradient_step_is_minus_gamma_JT_g(hand, goal):
    plan = plan_finger_trajectories(HAND_OPEN, goal)
    T = _T_world_palm()
    sdf = PlaneSDF([0.3, -0.2, 1.0], 0.0)
    gamma = 0.7
    pi = VisualTactileController(plan.waypoints, T, sdf, hand, ClosingConfig(gamma=gamma))
    pi.reset(HAND_OPEN)
    contact = np.array([False, False, True, False])  # the ring finger already touches
    for k in range(1, plan.steps + 1):
        pi.step(Observation(k, plan.waypoints[k - 1], contact))
    before = pi.command.copy()
    after = pi.step(Observation(plan.steps + 1, goal, contact))
    J = hand.fingertip_jacobians(torch.as_tensor(before))[0][0].numpy()  # (4, 3, 16) palm
    g_palm = T[:3, :3].T @ sdf.n
    for f in (0, 1, 3):
        s = slice(4 * f, 4 * f + 4)
        expected = np.clip(before[s] - gamma * J[f, :, s].T @ g_palm, *hand_joint_limits()[s].T)
        np.testing.assert_allclose(after[s], expected, atol=1e-9)
        assert np.abs(after[s] - before[s]).max() > 1e-3  # it moved
        assert pi.states[f] == FingerState.GRADIENT
    np.testing.assert_allclose(after[8:12], before[8:12])  # the finger in contact does not
    assert [r["fingers"] for r in pi.gradient_steps] == [[0, 1, 3]]
    # the step goes down the SDF: the fingertips come closer to the plane
    tips = lambda q: hand.fingertips(torch.as_tensor(q), torch.as_tensor(T)).points[0].numpy()  # noqa: E731
    d_before, d_after = sdf.query(tips(before)).values, sdf.query(tips(after)).values
    assert np.all(d_after[[0, 1, 3]] < d_before[[0, 1, 3]])
    # k_bar = 1: afterwards pi commands nothing new, and finishes after the settle steps
    for k in range(plan.steps + 2, plan.steps + 2 + pi.config.settle_steps):
        np.testing.assert_allclose(pi.step(Observation(k, goal, contact)), after)
    assert pi.finished
    assert list(pi.finger_states()) == ["done", "done", "contact", "done"]


def test_pi_without_sdf_skips_the_gradient(hand, goal):
    plan = plan_finger_trajectories(HAND_OPEN, goal)
    pi = VisualTactileController(plan.waypoints, _T_world_palm(), None, hand)
    pi.reset(HAND_OPEN)
    for k in range(1, plan.steps + 3):
        command = pi.step(Observation(k, goal, NO_CONTACT))
    np.testing.assert_allclose(command, goal)
    assert pi.gradient_steps == []


def test_pi_finishes_when_every_finger_touches(hand, goal):
    plan = plan_finger_trajectories(HAND_OPEN, goal)
    pi = VisualTactileController(plan.waypoints, _T_world_palm(), None, hand)
    pi.reset(HAND_OPEN)
    pi.step(Observation(1, HAND_OPEN, np.ones(4, bool)))
    assert pi.finished


def test_b1_stops_a_stalled_finger_and_b2_a_touching_one(goal):
    cfg = VelocityClosingConfig(velocity=0.5, stall_steps=3, grace_steps=2)
    b1 = VelocityClosingController(HAND_OPEN, goal, "stall", cfg)
    b1.reset(HAND_OPEN)
    q = HAND_OPEN.copy()
    for k in range(1, 30):
        command = b1.step(Observation(k, q.copy(), np.ones(4, bool)))  # touch is ignored
        q[4:] = command[4:]  # every finger but the index follows; the index is blocked
    assert b1.states[0] == FingerState.STALLED
    assert list(b1.states[1:]) == [FingerState.MOVING] * 3
    np.testing.assert_allclose(b1.command[:4], HAND_OPEN[:4])
    # constant speed of the fastest joint: 0.5 rad/s -> 0.005 rad per step
    assert np.abs(b1.command[4:8] - HAND_OPEN[4:8]).max() == pytest.approx(29 * 0.005)

    b2 = VelocityClosingController(HAND_OPEN, goal, "tactile", cfg)
    b2.reset(HAND_OPEN)
    q = HAND_OPEN.copy()
    for k in range(1, 30):
        contact = np.array([False, k >= 10, False, False])
        command = b2.step(Observation(k, q.copy(), contact))  # nothing moves: no stall stop
    assert b2.states[1] == FingerState.CONTACT
    assert list(b2.states[[0, 2, 3]]) == [FingerState.MOVING] * 3
    assert b2.name == "b2" and b1.name == "b1"


def test_b1_closes_past_the_target(goal):
    cfg = VelocityClosingConfig(overshoot=1.5, settle_steps=2)
    b1 = VelocityClosingController(HAND_OPEN, goal, "stall", cfg)
    b1.reset(HAND_OPEN)
    k = 0
    while not b1.finished:
        k += 1
        b1.step(Observation(k, b1.command.copy() + 0.01 * (k % 2), NO_CONTACT))
    lower, upper = hand_joint_limits().T
    expected = np.clip(HAND_OPEN + 1.5 * (goal - HAND_OPEN), lower, upper)
    assert np.all(np.abs(b1.command - expected) < 1e-9)
    assert all(s == "done" for s in b1.finger_states())


def test_b5_ignores_touch(goal):
    plan = plan_finger_trajectories(HAND_OPEN, goal)
    b5 = OpenLoopController(plan.waypoints, settle_steps=5)
    b5.reset(HAND_OPEN)
    k = 0
    while not b5.finished:
        k += 1
        command = b5.step(Observation(k, HAND_OPEN, np.ones(4, bool)))
        np.testing.assert_allclose(command, plan.waypoints[min(k, plan.steps)])
    assert k == plan.steps + 5


def test_squeeze_heuristic():
    offsets = squeeze_offsets()
    assert offsets[[1, 2, 3, 5, 6, 7, 9, 10, 11]].tolist() == [0.7] * 9
    assert offsets[[14, 15]].tolist() == [0.5, 0.5]
    assert offsets[[0, 4, 8, 12, 13]].tolist() == [0.0] * 5
    upper = hand_joint_limits()[:, 1]
    q = joint_increment_target(upper - 0.1, SqueezeConfig(mode="joints"))
    assert np.all(q <= upper)
    assert np.allclose(
        joint_increment_target(HAND_OPEN, SqueezeConfig(mode="joints")), HAND_OPEN + offsets
    )


def test_normal_squeeze_pushes_every_tip_along_its_pad_normal():
    kin = HandKinematics()
    before = kin.fingertips(torch.as_tensor(HAND_OPEN))
    q = normal_push_target(HAND_OPEN, SqueezeConfig(mode="normal", depth=0.01))
    after = kin.fingertips(torch.as_tensor(q))
    moved = (after.points - before.points)[0].numpy()  # (4, 3) palm, m
    normals = before.normals[0].numpy()
    along = np.sum(moved * normals, axis=1)
    assert along == pytest.approx([0.01] * 4, abs=1.5e-3)  # first order in the 1 cm step
    sideways = np.linalg.norm(moved - along[:, None] * normals, axis=1)
    assert sideways.max() < 2e-3
    assert SqueezeConfig().mode == "normal"  # the default; "joints" is the paper's
