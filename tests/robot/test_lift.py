"""The lift: the palm follows a vertical line, or the plan says how far it got."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.robot.joints import ARM_HOME
from stages.robot.kinematics import RobotKinematics
from stages.robot.lift import LIFT_HEIGHT, plan_lift


@pytest.fixture(scope="module")
def kin():
    return RobotKinematics()


def _palm(kin, q):
    return kin.palm_pose(torch.as_tensor(np.asarray(q)), world=False).numpy()


def test_home_lifts_straight_up_keeping_orientation(kin):
    plan = plan_lift(ARM_HOME, LIFT_HEIGHT, kin)
    assert plan.reachable.tolist() == [True]
    assert plan.height[0] == pytest.approx(LIFT_HEIGHT)
    poses = _palm(kin, plan.q_arm[0])  # (S + 1, 4, 4)
    rise = poses[:, :3, 3] - poses[0, :3, 3]
    assert rise[-1] == pytest.approx([0.0, 0.0, LIFT_HEIGHT], abs=1e-3)
    assert np.abs(rise[:, :2]).max() <= 1e-3  # on the line all the way, not just at the end
    assert np.all(np.diff(rise[:, 2]) > 0)
    rotation_change = np.einsum("sij,ij->s", poses[:, :3, :3], poses[0, :3, :3])  # trace R0^T R
    assert rotation_change.min() >= 3.0 - 1e-3
    # a continuous path: no configuration jumps between 5 mm steps
    assert np.abs(np.diff(plan.q_arm[0], axis=0)).max() < 0.1


def test_stretched_arm_cannot_lift_and_says_so(kin):
    # the zero configuration points the arm straight up: the palm can go no higher
    plan = plan_lift(np.zeros(7), LIFT_HEIGHT, kin)
    assert plan.reachable.tolist() == [False]
    assert plan.height[0] < 0.01
    # the path stays where it was reachable (no configuration outside the limits)
    lower, upper = kin.arm_lower.numpy(), kin.arm_upper.numpy()
    assert np.all(plan.q_arm >= lower - 1e-9) and np.all(plan.q_arm <= upper + 1e-9)


def test_batch_is_per_start(kin):
    plan = plan_lift(np.stack([ARM_HOME, np.zeros(7)]), LIFT_HEIGHT, kin)
    assert plan.q_arm.shape[0] == 2 and plan.q_arm.shape[2] == 7
    assert plan.reachable.tolist() == [True, False]
    alone = plan_lift(ARM_HOME, LIFT_HEIGHT, kin)
    np.testing.assert_allclose(plan.q_arm[0], alone.q_arm[0], atol=1e-9)
