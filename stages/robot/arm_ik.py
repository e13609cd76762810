"""Arm inverse kinematics: a desired palm pose -> 7 LBR4 joints, with a reachability flag.

Damped least squares from several seeded starts (pytorch-kinematics ``PseudoInverseIK``, joint
limits enforced), batched over poses. A pose that no start reaches within tolerance is reported
unreachable; that is a result, not an error.

:func:`pseudo_inverse_ik` runs ``PseudoInverseIK``'s iterations (the library's own step kernel
and Jacobian) with two savings that leave every number as it was: a start that has converged is
no longer iterated (the library keeps iterating it but keeps its converged configuration; so a
batch whose starts all converge stops early), and the arm's forward kinematics accumulate the
serial chain link by link instead of through the library's general tree traversal (the same
matrix products). On 14 IK problems of collection trials: 4.6 s -> 2.7 s, identical answers.
Both lean on pytorch-kinematics internals (its step kernel and the chain's frame tables);
``ArmIK.solve(..., reference=True)`` runs the library's solver, and the tests hold the two to
the same bits, so a library upgrade that changes them shows.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from stages.robot.kinematics import RobotKinematics, shared_robot_kinematics
from stages.robot.pk_import import pytorch_kinematics

if TYPE_CHECKING:
    import pytorch_kinematics as pk
else:  # without the package's MJCF, SDF and IK parts (and pyplot): stages.robot.pk_import
    pk = pytorch_kinematics()

POSITION_TOLERANCE = 1e-3  # m
ROTATION_TOLERANCE = math.radians(1.0)  # rad
IK_STEP = 0.5
"""Fraction of the damped least-squares step taken per iteration (``PseudoInverseIK``'s lr)."""
# PseudoInverseIK's defaults, which pseudo_inverse_ik reproduces
_REGULARISATION = 1e-9
_LM_DAMPING = 0.1
_LIMIT_REFINEMENTS = 10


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
        self,
        T_base_palm,
        seed: int = 0,
        q_preferred: np.ndarray | None = None,
        reference: bool = False,
    ) -> ArmIKResult:
        """Solve for palm poses ``T_base_palm`` (B, 4, 4) or (4, 4).

        Starts (shared by the batch) are drawn uniformly within the joint limits from ``seed``
        (deterministic). ``q_preferred`` (7,), e.g. the current arm configuration, is tried
        first, and among the starts that reach the pose the solution closest to it (or to the
        middle of the joint range) is returned. Each pose is solved on its own rows: a pose's
        answer does not depend on the others in the batch. ``reference``: iterate with
        pytorch-kinematics' ``PseudoInverseIK`` itself (slower; the same answers).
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
        if reference:
            solver = pk.PseudoInverseIK(
                kin.arm_chain,
                retry_configs=starts,
                max_iterations=self.max_iterations,
                joint_limits=torch.stack([lower, upper], dim=1),
                pos_tolerance=self.position_tolerance / 4,
                rot_tolerance=self.rotation_tolerance / 4,
                early_stopping_no_improvement=None,
                lr=IK_STEP,
            )
            q = solver.solve(pk.Transform3d(matrix=T)).solutions
        else:
            q = pseudo_inverse_ik(
                kin.arm_chain,
                T,
                starts,
                self.max_iterations,
                self.position_tolerance / 4,
                self.rotation_tolerance / 4,
            )
        q = q.reshape(B * self.restarts, 7).clamp(lower, upper)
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


def _serial_transforms(chain: pk.SerialChain, q: torch.Tensor) -> torch.Tensor:
    """(F, N, 4, 4) poses of the F frames of the serial ``chain`` for joints ``q`` (N, DOF),
    as ``chain.forward_kinematics_tensor``: the same joint transforms and products, each frame
    posed as its parent's pose times its local transform, but a plain loop over the chain's
    frames (which are in order, each the child of the one before) instead of the library's
    indexed level-by-level tree traversal."""
    from pytorch_kinematics.transforms.rotation_conversions import axis_and_angle_to_matrix_44

    N = q.shape[0]
    rev = axis_and_angle_to_matrix_44(chain.axes.unsqueeze(0).expand(N, -1, -1), q)
    per_frame = rev[:, chain._joint_indices_clamped].permute(1, 0, 2, 3)
    is_rev = (chain.joint_type_indices == 1).reshape(-1, 1, 1, 1)
    eye = torch.eye(4, dtype=q.dtype, device=q.device).reshape(1, 1, 4, 4)
    joint = torch.where(is_rev, per_frame, eye.expand(chain._num_frames, N, 4, 4))
    local = chain._static_offsets.unsqueeze(1) @ joint
    poses = [local[0]]
    for f in range(1, chain._num_frames):
        poses.append(poses[-1] @ local[f])
    return torch.stack(poses)


def serial_jacobian(chain: pk.SerialChain, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``chain.jacobian(q, ret_eef_pose=True)`` bit for bit, from :func:`_serial_transforms`:
    the geometric Jacobian (N, 6, DOF) in the base frame and the end frame's pose (N, 4, 4) for
    joints ``q`` (N, DOF) rad of a serial chain of revolute and fixed joints."""
    _check_serial(chain)
    return chain.jacobian_tensor(q, True, all_transforms=_serial_transforms(chain, q))


_SERIAL_CHAINS: weakref.WeakSet = weakref.WeakSet()
"""Chains :func:`_check_serial` has passed (checked once each)."""


def _check_serial(chain: pk.SerialChain) -> None:
    if chain in _SERIAL_CHAINS:
        return
    parents = chain._direct_parent_idx.tolist()
    levels = [level.tolist() for level in chain._bfs_levels]
    serial = parents == [-1, *range(chain._num_frames - 1)] and levels == [
        [f] for f in range(chain._num_frames)
    ]
    if not serial or chain._has_prismatic:
        raise ValueError("serial_jacobian needs a chain of revolute and fixed joints in order")
    _SERIAL_CHAINS.add(chain)


def pseudo_inverse_ik(
    chain: pk.SerialChain,
    T_target: torch.Tensor,
    starts: torch.Tensor,
    max_iterations: int,
    position_tolerance: float,
    rotation_tolerance: float,
) -> torch.Tensor:
    """The solutions (P, R, DOF) rad of ``pk.PseudoInverseIK(chain, retry_configs=starts,
    max_iterations, joint_limits, pos_tolerance, rot_tolerance, early_stopping_no_improvement=
    None, lr=IK_STEP).solve(T_target).solutions``, bit for bit, for target poses ``T_target``
    (P, 4, 4) (base frame) and starts (R, DOF) shared by every pose.

    As the library does: every start takes damped least-squares steps until its pose error is
    within the tolerances (m, rad; then its configuration at that iteration is its solution)
    or ``max_iterations`` have passed (then its last configuration is); revolute joints are then
    wrapped by 2 pi towards the middle of their range, clamped to the limits and refined by
    ten clamped steps. Unlike the library, a converged start is dropped from the batch.
    """
    from pytorch_kinematics.transforms import rotation_conversions

    from stages.robot.pk_import import submodule

    _ik_step_kernel = submodule("ik")._ik_step_kernel  # pyplot, which ik imports, left lazy

    P, R = T_target.shape[0], starts.shape[0]
    dtype, device = starts.dtype, starts.device
    reg = _REGULARISATION * torch.eye(6, dtype=dtype, device=device)
    weight = torch.ones(6, dtype=dtype, device=device)

    def step(q: torch.Tensor, target_pos, target_wxyz) -> tuple[torch.Tensor, torch.Tensor]:
        """(dq (N, DOF), error (N, 6)) of one step from ``q`` (N, DOF) (one target per row)."""
        J, m = serial_jacobian(chain, q)
        dq, dx = _ik_step_kernel(m, target_pos, target_wxyz, J, reg, 1, _LM_DAMPING, weight)
        return dq.squeeze(2), dx.squeeze(2)

    target = T_target.to(dtype)
    row_pos = target[:, :3, 3].repeat_interleave(R, dim=0)  # (P R, 3): pose p, start r
    row_wxyz = rotation_conversions.matrix_to_quaternion(target[:, :3, :3]).repeat_interleave(
        R, dim=0
    )
    q = starts.repeat(P, 1)  # (P R, DOF)
    solutions = q.clone()
    active = torch.arange(P * R, device=device)  # rows still iterating
    pos, wxyz = row_pos, row_wxyz  # their targets
    for _ in range(max_iterations):
        if len(active) == 0:
            break
        dq, error = step(q, pos, wxyz)
        converged = (error[:, :3].norm(dim=-1) < position_tolerance) & (
            error[:, 3:].norm(dim=-1) < rotation_tolerance
        )
        if converged.any():
            solutions[active[converged]] = q[converged]
            keep = ~converged
            active, q, dq, pos, wxyz = active[keep], q[keep], dq[keep], pos[keep], wxyz[keep]
        q = q.add(dq, alpha=IK_STEP)
    solutions[active] = q
    # joint limits (PseudoInverseIK._enforce_limits): wrap revolute joints, clamp, refine
    low, high = chain.low, chain.high
    turns = torch.round(((low + high) / 2 - solutions) / (2 * math.pi))
    q = torch.clamp(solutions + turns * 2 * math.pi, low, high)
    for _ in range(_LIMIT_REFINEMENTS):
        dq, _ = step(q, row_pos, row_wxyz)
        q = torch.clamp(q + IK_STEP * dq, low, high)
    return q.reshape(P, R, -1)
