"""Arm inverse kinematics: a desired palm pose -> 7 LBR4 joints, with a reachability flag.

Damped least squares from several seeded starts (pytorch-kinematics ``PseudoInverseIK``, joint
limits enforced), batched over poses. A pose that no start reaches within tolerance is reported
unreachable; that is a result, not an error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytorch_kinematics as pk
import torch

from stages.robot.kinematics import RobotKinematics, shared_robot_kinematics

POSITION_TOLERANCE = 1e-3  # m
ROTATION_TOLERANCE = math.radians(1.0)  # rad


@dataclass(frozen=True)
class ArmIKResult:
    """``q_arm`` (B, 7) rad (best attempt even when unreachable), ``reachable`` (B,) bool,
    ``position_error`` (B,) m and ``rotation_error`` (B,) rad of the palm at ``q_arm``."""

    q_arm: np.ndarray
    reachable: np.ndarray
    position_error: np.ndarray
    rotation_error: np.ndarray


def pose_errors(T_a: torch.Tensor, T_b: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Position (m) and rotation-angle (rad) differences between pose batches (B, 4, 4)."""
    dp = (T_a[:, :3, 3] - T_b[:, :3, 3]).norm(dim=1)
    R = T_a[:, :3, :3].transpose(1, 2) @ T_b[:, :3, :3]
    cos = ((R.diagonal(dim1=1, dim2=2).sum(-1) - 1) / 2).clamp(-1.0, 1.0)
    return dp, torch.arccos(cos)


class ArmIK:
    """IK for the palm frame in the robot base frame (``lbr4_base_link``)."""

    def __init__(
        self,
        kinematics: RobotKinematics | None = None,
        restarts: int = 24,
        max_iterations: int = 120,
        position_tolerance: float = POSITION_TOLERANCE,
        rotation_tolerance: float = ROTATION_TOLERANCE,
    ):
        self.kin = kinematics or shared_robot_kinematics()
        self.restarts = restarts
        self.max_iterations = max_iterations
        self.position_tolerance = position_tolerance
        self.rotation_tolerance = rotation_tolerance

    def solve(
        self, T_base_palm, seed: int = 0, q_preferred: np.ndarray | None = None
    ) -> ArmIKResult:
        """Solve for palm poses ``T_base_palm`` (B, 4, 4) or (4, 4).

        Starts (shared by the batch) are drawn uniformly within the joint limits from ``seed``
        (deterministic). ``q_preferred`` (7,), e.g. the current arm configuration, is tried
        first, and among the starts that reach the pose the solution closest to it (or to the
        middle of the joint range) is returned.
        """
        kin = self.kin
        T = torch.as_tensor(np.asarray(T_base_palm, dtype=float), dtype=kin.dtype)
        T = T.unsqueeze(0) if T.ndim == 2 else T
        B = T.shape[0]
        lower, upper = kin.arm_lower, kin.arm_upper
        generator = torch.Generator().manual_seed(seed)
        starts = lower + (upper - lower) * torch.rand(
            self.restarts, 7, generator=generator, dtype=kin.dtype
        )  # shared by every pose of the batch
        preferred = (
            (lower + upper) / 2
            if q_preferred is None
            else torch.as_tensor(np.asarray(q_preferred, dtype=float), dtype=kin.dtype)
        )
        starts[0] = preferred
        solver = pk.PseudoInverseIK(
            kin.arm_chain,
            retry_configs=starts,
            max_iterations=self.max_iterations,
            joint_limits=torch.stack([lower, upper], dim=1),
            pos_tolerance=self.position_tolerance / 4,
            rot_tolerance=self.rotation_tolerance / 4,
            early_stopping_no_improvement=None,
            lr=0.5,
        )
        solution = solver.solve(pk.Transform3d(matrix=T))
        q = solution.solutions.reshape(B * self.restarts, 7).clamp(lower, upper)
        T_reached = kin.palm_pose(q, world=False)
        dp, dr = pose_errors(T_reached, T.repeat_interleave(self.restarts, dim=0))
        dp, dr = dp.reshape(B, self.restarts), dr.reshape(B, self.restarts)
        ok = (dp <= self.position_tolerance) & (dr <= self.rotation_tolerance)
        distance = (q.reshape(B, self.restarts, 7) - preferred).norm(dim=-1)
        # reached starts ranked by closeness to the preferred configuration, the rest by error
        score = torch.where(
            ok, distance, 1e3 + dp / self.position_tolerance + dr / self.rotation_tolerance
        )
        best = score.argmin(dim=1)
        rows = torch.arange(B)
        q_best = q.reshape(B, self.restarts, 7)[rows, best]
        return ArmIKResult(
            q_arm=q_best.numpy(),
            reachable=ok[rows, best].numpy(),
            position_error=dp[rows, best].numpy(),
            rotation_error=dr[rows, best].numpy(),
        )
