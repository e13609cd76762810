"""Arm IK: reaches random reachable palm poses, flags unreachable ones."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from stages.robot.arm_ik import ArmIK, serial_jacobian
from stages.robot.kinematics import RobotKinematics


@pytest.fixture(scope="module")
def ik():
    return ArmIK(RobotKinematics())


def _reachable_poses(kin, n, seed):
    g = torch.Generator().manual_seed(seed)
    q = kin.arm_lower + (kin.arm_upper - kin.arm_lower) * torch.rand(
        n, 7, generator=g, dtype=kin.dtype
    )
    return kin.palm_pose(q, world=False).numpy()


def test_reaches_95_percent_of_random_reachable_poses(ik):
    poses = _reachable_poses(ik.kin, 100, seed=11)
    result = ik.solve(poses, seed=0)
    assert result.q_arm.shape == (100, 7)
    assert result.reachable.mean() >= 0.95
    reached = result.reachable
    assert result.position_error[reached].max() <= 1e-3
    assert result.rotation_error[reached].max() <= math.radians(1.0)
    # solutions respect the joint limits
    lower, upper = ik.kin.arm_lower.numpy(), ik.kin.arm_upper.numpy()
    assert np.all(result.q_arm >= lower - 1e-9) and np.all(result.q_arm <= upper + 1e-9)
    # and really put the palm there
    T = ik.kin.palm_pose(torch.as_tensor(result.q_arm[reached]), world=False).numpy()
    assert np.abs(T[:, :3, 3] - poses[reached][:, :3, 3]).max() <= 1e-3


def test_unreachable_poses_are_reported_not_raised(ik):
    poses = _reachable_poses(ik.kin, 4, seed=12)
    poses[:, 0, 3] += 2.5  # 2.5 m further out than the arm can reach (~1.2 m)
    result = ik.solve(poses, seed=0)
    assert not result.reachable.any()
    assert np.all(result.position_error > 0.5)


def test_same_seed_same_solution(ik):
    poses = _reachable_poses(ik.kin, 3, seed=13)
    a, b = ik.solve(poses, seed=7), ik.solve(poses, seed=7)
    np.testing.assert_array_equal(a.q_arm, b.q_arm)


def test_prefers_the_solution_closest_to_the_current_configuration(ik):
    q_now = np.array([0.3, 0.6, -0.2, -1.0, 0.4, 0.8, 0.1])
    T = ik.kin.palm_pose(torch.as_tensor(q_now), world=False).numpy()
    result = ik.solve(T, seed=0, q_preferred=q_now)
    assert result.reachable[0]
    np.testing.assert_allclose(result.q_arm[0], q_now, atol=1e-2)


def test_solver_equals_pytorch_kinematics_pseudo_inverse_ik_bit_for_bit(ik):
    """The iteration that drops converged starts gives exactly the library's answers, on poses
    that converge, that never do, and at the joint limits."""
    kin = ik.kin
    poses = _reachable_poses(kin, 9, seed=21)
    poses[6:, :3, 3] += np.array([0.6, -0.4, 0.3])  # out of reach or at the limits
    limits = np.stack([kin.arm_lower.numpy(), kin.arm_upper.numpy()])
    at_limit = kin.palm_pose(torch.as_tensor(limits[[0, 1]] * 0.999), world=False).numpy()
    poses = np.concatenate([poses, at_limit])
    small = ArmIK(kin, restarts=6)
    for seed, preferred in ((0, None), (3, np.zeros(7))):
        fast = small.solve(poses, seed=seed, q_preferred=preferred)
        slow = small.solve(poses, seed=seed, q_preferred=preferred, reference=True)
        assert 0 < fast.reachable.sum() < len(poses)
        for field in ("q_arm", "reachable", "position_error", "rotation_error"):
            np.testing.assert_array_equal(getattr(fast, field), getattr(slow, field))


def test_each_pose_is_solved_on_its_own(ik):
    poses = _reachable_poses(ik.kin, 6, seed=22)
    whole = ik.solve(poses, seed=4)
    for part in (slice(0, 1), slice(1, 4), slice(4, 6)):
        alone = ik.solve(poses[part], seed=4)
        np.testing.assert_array_equal(alone.q_arm, whole.q_arm[part])
        np.testing.assert_array_equal(alone.reachable, whole.reachable[part])


def test_serial_jacobian_equals_the_library_jacobian_bit_for_bit(ik):
    chain = ik.kin.arm_chain
    q = torch.rand(17, 7, generator=torch.Generator().manual_seed(1), dtype=ik.kin.dtype) * 6 - 3
    J, T = serial_jacobian(chain, q)
    J_lib, T_lib = chain.jacobian(q, ret_eef_pose=True)
    assert torch.equal(J, J_lib) and torch.equal(T, T_lib)
    assert torch.equal(T, ik.kin.palm_pose(q, world=False))
