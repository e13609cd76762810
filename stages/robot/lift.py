"""The lift: the palm straight up by a height, orientation kept, as one joint path of the arm.

The paper lifts the grasped object 15 cm straight up (§V-D). A single IK jump to the lifted
pose (or a few seeded IK pieces) can land in another arm configuration, or fail, from a grasp
configuration with a joint near its limit. Here the straight line is followed in small Cartesian
steps by damped least squares from the grasp configuration itself (batched over starts), joints
that sit at a limit and are pushed outwards are frozen for the step, and the path is reachable
only if every step ends within tolerance of the line. A hand-written loop: pytorch-kinematics'
``PseudoInverseIK`` shares its starts across a batch, and each lift needs its own start.

Frames: the arm base frame (``lbr4_base_link``), whose z axis is world z (the base is only
translated). Units m, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:  # pytorch-kinematics costs ~1 s to import; only the planner needs it
    from stages.robot.kinematics import RobotKinematics

LIFT_HEIGHT = 0.15
"""m, the paper's lift (§V-D)."""
LIFT_STEP = 0.005
"""m of palm travel per Cartesian step."""
NEWTON_ITERATIONS = 3
"""Damped least-squares corrections per step."""
DAMPING = 1e-4
"""lambda^2 of the damped pseudo-inverse J^T (J J^T + lambda^2 I)^-1."""


@dataclass(frozen=True)
class LiftPlan:
    """Straight-up lifts of a batch of arm configurations.

    ``q_arm`` (B, S + 1, 7) rad: row 0 the start, row S the top (rows after a failure repeat
    the last good configuration); ``reachable`` (B,) bool, True when the whole line was
    followed; ``height`` (B,) m, the height reached within tolerance.
    """

    q_arm: np.ndarray
    reachable: np.ndarray
    height: np.ndarray


def _rotation_error(R_target: torch.Tensor, R: torch.Tensor) -> torch.Tensor:
    """(B, 3) axis * angle of ``R_target @ R^T`` (rad; small-angle vector of the skew part)."""
    E = R_target @ R.transpose(1, 2)
    skew = (
        torch.stack(
            [E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1]], dim=1
        )
        / 2
    )
    sin = skew.norm(dim=1, keepdim=True).clamp(max=1.0)
    cos = ((E.diagonal(dim1=1, dim2=2).sum(-1, keepdim=True) - 1) / 2).clamp(-1.0, 1.0)
    angle = torch.atan2(sin, cos)
    return torch.where(sin > 1e-9, skew * angle / sin.clamp(min=1e-9), skew)


def plan_lift(
    q_start: np.ndarray,
    height: float,
    kinematics: RobotKinematics | None = None,
    step: float = LIFT_STEP,
    position_tolerance: float | None = None,
    rotation_tolerance: float | None = None,
) -> LiftPlan:
    """Follow the palm's vertical line up by ``height`` m from each of ``q_start`` (B, 7) or (7,).

    Deterministic (no random starts). A start whose joints cannot follow the line stops at the
    last step that ended within ``position_tolerance`` m and ``rotation_tolerance`` rad (default:
    the arm IK's tolerances).
    """
    from stages.robot.arm_ik import POSITION_TOLERANCE, ROTATION_TOLERANCE, serial_jacobian
    from stages.robot.kinematics import shared_robot_kinematics

    position_tolerance = POSITION_TOLERANCE if position_tolerance is None else position_tolerance
    rotation_tolerance = ROTATION_TOLERANCE if rotation_tolerance is None else rotation_tolerance
    kin = kinematics or shared_robot_kinematics()
    q = torch.as_tensor(np.atleast_2d(np.asarray(q_start, dtype=float)), dtype=kin.dtype)
    B = q.shape[0]
    lower, upper = kin.arm_lower, kin.arm_upper
    # one FK pass per Newton iteration: the Jacobian comes with the palm pose, and the pass that
    # checks a step's end also starts the next step from there (rows that failed keep their
    # last good configuration in the path and are never read again, so whatever they compute
    # afterwards does not matter; the rows are independent)
    J, T = serial_jacobian(kin.arm_chain, q)  # (B, 6, 7), (B, 4, 4)
    p0, R0 = T[:, :3, 3].clone(), T[:, :3, :3].clone()
    rotation_error = _rotation_error(R0, T[:, :3, :3])
    steps = max(1, math.ceil(height / step - 1e-9))
    path = [q.clone()]
    alive = torch.ones(B, dtype=torch.bool)
    reached = torch.zeros(B, dtype=kin.dtype)
    eye = torch.eye(6, dtype=kin.dtype)
    for k in range(1, steps + 1):
        target = p0.clone()
        target[:, 2] += height * k / steps
        q_step = q.clone()
        for iteration in range(NEWTON_ITERATIONS):
            if iteration > 0:
                J, T = serial_jacobian(kin.arm_chain, q_step)
                rotation_error = _rotation_error(R0, T[:, :3, :3])
            error = torch.cat([target - T[:, :3, 3], rotation_error], dim=1)
            dq = _damped_step(J, error, eye)
            # joints at a limit pushed further out are frozen and the step re-solved without them
            blocked = ((q_step <= lower + 1e-9) & (dq < 0)) | ((q_step >= upper - 1e-9) & (dq > 0))
            if blocked.any():
                dq = _damped_step(J * (~blocked)[:, None, :], error, eye)
            q_step = torch.minimum(torch.maximum(q_step + dq, lower), upper)
        J, T = serial_jacobian(kin.arm_chain, q_step)
        rotation_error = _rotation_error(R0, T[:, :3, :3])
        ok = ((T[:, :3, 3] - target).norm(dim=1) <= position_tolerance) & (
            rotation_error.norm(dim=1) <= rotation_tolerance
        )
        alive &= ok
        q = torch.where(alive[:, None], q_step, q)
        reached = torch.where(alive, torch.full_like(reached, height * k / steps), reached)
        path.append(q.clone())
    return LiftPlan(
        q_arm=torch.stack(path, dim=1).numpy(),
        reachable=alive.numpy(),
        height=reached.numpy(),
    )


def _damped_step(J: torch.Tensor, error: torch.Tensor, eye: torch.Tensor) -> torch.Tensor:
    """(B, 7) joint step J^T (J J^T + lambda^2 I)^-1 e for J (B, 6, 7), e (B, 6)."""
    JJt = J @ J.transpose(1, 2) + DAMPING * eye
    return (J.transpose(1, 2) @ torch.linalg.solve(JJt, error[:, :, None]))[:, :, 0]
