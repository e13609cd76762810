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


def reference_plan_lift(q_start, height, kin, step=0.005):
    """The straightforward loop (one FK for the palm after every step's Newton iterations),
    which :func:`plan_lift` must equal bit for bit."""
    from stages.robot.arm_ik import POSITION_TOLERANCE, ROTATION_TOLERANCE
    from stages.robot.lift import NEWTON_ITERATIONS, _damped_step, _rotation_error

    q = torch.as_tensor(np.atleast_2d(np.asarray(q_start, dtype=float)), dtype=kin.dtype)
    lower, upper = kin.arm_lower, kin.arm_upper
    T0 = kin.palm_pose(q, world=False)
    p0, R0 = T0[:, :3, 3].clone(), T0[:, :3, :3].clone()
    steps = max(1, int(np.ceil(height / step - 1e-9)))
    path, alive = [q.clone()], torch.ones(q.shape[0], dtype=torch.bool)
    reached = torch.zeros(q.shape[0], dtype=kin.dtype)
    eye = torch.eye(6, dtype=kin.dtype)
    for k in range(1, steps + 1):
        target = p0.clone()
        target[:, 2] += height * k / steps
        q_step = q.clone()
        for _ in range(NEWTON_ITERATIONS):
            J, T = kin.arm_chain.jacobian(q_step, ret_eef_pose=True)
            error = torch.cat([target - T[:, :3, 3], _rotation_error(R0, T[:, :3, :3])], dim=1)
            dq = _damped_step(J, error, eye)
            blocked = ((q_step <= lower + 1e-9) & (dq < 0)) | ((q_step >= upper - 1e-9) & (dq > 0))
            if blocked.any():
                dq = _damped_step(J * (~blocked)[:, None, :], error, eye)
            q_step = torch.minimum(torch.maximum(q_step + dq, lower), upper)
        T = kin.palm_pose(q_step, world=False)
        ok = ((T[:, :3, 3] - target).norm(dim=1) <= POSITION_TOLERANCE) & (
            _rotation_error(R0, T[:, :3, :3]).norm(dim=1) <= ROTATION_TOLERANCE
        )
        alive &= ok
        q = torch.where(alive[:, None], q_step, q)
        reached = torch.where(alive, torch.full_like(reached, height * k / steps), reached)
        path.append(q.clone())
    return torch.stack(path, dim=1).numpy(), alive.numpy(), reached.numpy()


def test_plan_equals_the_straightforward_loop_bit_for_bit(kin):
    rng = np.random.default_rng(3)
    lower, upper = kin.arm_lower.numpy(), kin.arm_upper.numpy()
    starts = np.concatenate(
        [
            [ARM_HOME, np.zeros(7)],
            rng.uniform(lower, upper, (6, 7)),
            np.clip(ARM_HOME + rng.normal(0, 0.2, (3, 7)), lower, upper),
            [np.where(np.arange(7) % 2, upper, ARM_HOME)],  # joints at their limits
        ]
    )
    plan = plan_lift(starts, LIFT_HEIGHT, kin)
    q_ref, reachable_ref, height_ref = reference_plan_lift(starts, LIFT_HEIGHT, kin)
    assert 0 < plan.reachable.sum() < len(starts)
    np.testing.assert_array_equal(plan.q_arm, q_ref)
    np.testing.assert_array_equal(plan.reachable, reachable_ref)
    np.testing.assert_array_equal(plan.height, height_ref)
    for k in (0, 4, len(starts) - 1):  # each start on its own rows
        np.testing.assert_array_equal(plan_lift(starts[k], LIFT_HEIGHT, kin).q_arm[0], q_ref[k])
