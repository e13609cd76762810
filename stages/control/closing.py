"""The visual-tactile controller pi of Eq. 6 (paper §IV-C).

At step k a finger

- stops (holds the joints measured when it fired) once its tactile classifier fires,
  ``t(tau[k]) >= p_c`` (the classifier latches, so the finger stays stopped);
- otherwise, for ``k <= K``, follows the equal-duration plan ``Delta q[k]``
  (:func:`stages.control.trajectory.plan_finger_trajectories`, K steps);
- for ``K < k <= K + k_bar``, moves by ``-gamma grad_q SDF^(phi_p(q))``;
- after that stands still (``0``), but still stops on a late contact.

The gradient step, per finger i with hand joints q (its own four columns only):
``grad_q SDF^(phi_p^i(q)) = J_i(q)^T R_world_palm^T g_i``, with ``J_i`` (3, 16) the palm-frame
fingertip Jacobian (m/rad, :meth:`HandKinematics.fingertip_jacobians`) and ``g_i`` (3,) the SDF^
gradient at the world fingertip point (unitless, m/m). ``gamma`` (rad^2/m) makes the step
``-gamma J_i^T g_i`` rad; with the paper's gamma = 1 a 10 cm finger lever gives about 0.1 rad,
i.e. about 1 cm towards the surface. q is the controller's own joint state (the last command),
the configuration the plan says the finger is at. The target stays commanded after the
gradient steps, so the finger keeps moving to it while the classifier is watched for
``settle_steps`` more steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stages.control.base import FingerState, HandController, Observation
from stages.robot.joints import N_FINGERS, finger_slice

if TYPE_CHECKING:
    from stages.geometry.sdf import SignedDistance


@dataclass(frozen=True)
class ClosingConfig:
    """Settings of pi (defaults: the paper's, but for ``step``)."""

    gamma: float = 1.0
    """rad^2/m; step size of the SDF^ gradient step (paper: 1.0)."""
    step: str = "to-surface"
    """``paper``: the fixed step ``-gamma grad_q SDF^`` of Eq. 6, whatever SDF^ is at the tip
    (a finger already on the surface is pushed ~1 cm further in); ``to-surface`` (beyond the
    paper): the same direction, scaled to bring the tip to SDF^'s zero level to first order,
    ``-min(SDF^ / |grad|^2, gamma) grad`` — never longer than the paper's step, none for a tip
    on or inside the surface."""

    def __post_init__(self) -> None:
        if self.step not in ("paper", "to-surface"):
            from stages.errors import InputError

            raise InputError(f"closing step must be 'paper' or 'to-surface', got {self.step!r}")

    k_bar: int = 1
    """Gradient steps after the plan's K steps (paper: 1)."""
    settle_steps: int = 40
    """Control steps after K + k_bar during which fingers may still arrive and the classifier
    may still fire (10 samples + the 50 ms sensor lag need >= 15)."""


class VisualTactileController(HandController):
    """pi: the planned trajectory with a tactile stop, then the SDF^ gradient (Eq. 6).

    Args:
        waypoints: (K + 1, 16) rad, the equal-duration plan sampled at the control rate
            (row 0 the start, row K the contact target).
        T_world_palm: (4, 4) palm pose in the world during closing (the arm stands still).
        sdf: the shape estimate SDF^ (world frame); None skips the gradient steps.
        kinematics: a :class:`stages.robot.kinematics.HandKinematics` (built when None).
        config: gamma, k_bar, settle steps.
    """

    name = "ours"

    def __init__(
        self,
        waypoints: np.ndarray,
        T_world_palm: np.ndarray,
        sdf: SignedDistance | None = None,
        kinematics=None,
        config: ClosingConfig | None = None,
    ):
        super().__init__()
        self.waypoints = np.asarray(waypoints, dtype=float)
        if self.waypoints.ndim != 2 or self.waypoints.shape[1] != 16 or len(self.waypoints) < 2:
            raise ValueError(f"waypoints must be (K + 1, 16), got {self.waypoints.shape}")
        self.K = len(self.waypoints) - 1
        self.T_world_palm = np.asarray(T_world_palm, dtype=float)
        self.sdf = sdf
        self.config = config or ClosingConfig()
        if kinematics is None and sdf is not None:
            from stages.robot.kinematics import shared_hand_kinematics

            kinematics = shared_hand_kinematics()
        self.kinematics = kinematics
        self.gradient_steps: list[dict] = []
        """One record per gradient step: k, fingers moved, their SDF^ values and steps."""

    @classmethod
    def from_setup(cls, setup, config: ClosingConfig) -> VisualTactileController:
        """pi on the setup's equal-duration trajectories and SDF^ (its gradient step is skipped
        when the setup has none)."""
        planned = setup.finger_trajectories()
        controller = cls(planned.waypoints, setup.T_world_palm, setup.sdf, setup.kinematics, config)
        controller.planned = planned
        return controller

    def reset(self, q_measured: np.ndarray) -> None:
        self.k = 0
        self.command = self.waypoints[0].copy()
        self.states[:] = FingerState.MOVING
        self.gradient_steps = []

    def sdf_gradient_step(self, q: np.ndarray, fingers: np.ndarray) -> tuple[np.ndarray, dict]:
        """``-gamma grad_q SDF^(phi_p(q))`` (16,) rad for the ``fingers`` (4,) bool mask (other
        columns zero), and a record of the SDF^ values (m) at their fingertips."""
        import torch

        step = np.zeros(16)
        if self.sdf is None or not fingers.any():
            return step, {}
        q_t = torch.as_tensor(q, dtype=self.kinematics.dtype)
        tips = self.kinematics.fingertips(q_t).points[0].numpy()  # (4, 3) palm
        J = self.kinematics.fingertip_jacobians(q_t)[0][0].numpy()  # (4, 3, 16) palm
        R, t = self.T_world_palm[:3, :3], self.T_world_palm[:3, 3]
        answer = self.sdf.query(tips @ R.T + t)
        g_palm = answer.gradients @ R  # (4, 3): R^T g per row
        for f in np.flatnonzero(fingers):
            s = finger_slice(f)
            grad = J[f, :, s].T @ g_palm[f]  # (4,) m/rad: d SDF^ / d q of finger f
            scale = self.config.gamma
            if self.config.step == "to-surface":
                norm2 = float(grad @ grad)
                scale = float(np.clip(answer.values[f] / norm2, 0.0, scale)) if norm2 > 0 else 0.0
            step[s] = -scale * grad
        record = {
            "fingers": np.flatnonzero(fingers).tolist(),
            "sdf": answer.values[fingers].tolist(),
            "step_norm": [
                float(np.linalg.norm(step[finger_slice(f)])) for f in np.flatnonzero(fingers)
            ],
        }
        return step, record

    def step(self, obs: Observation) -> np.ndarray:
        self.k = k = obs.k
        for f in range(N_FINGERS):  # t(tau[k]) >= p_c: stop and hold
            if obs.contact[f] and self.states[f] != FingerState.CONTACT:
                self._hold_measured(f, obs.q, FingerState.CONTACT)
        free = self.states != FingerState.CONTACT
        if k <= self.K:
            for f in np.flatnonzero(free):
                s = finger_slice(f)
                self.command[s] = self.waypoints[k, s]
        elif k <= self.K + self.config.k_bar:
            moving = free & (self.states != FingerState.DONE)
            self.states[moving] = FingerState.GRADIENT
            if self.sdf is None:
                self.states[moving] = FingerState.DONE
            else:
                step, record = self.sdf_gradient_step(self.command, moving)
                self.command = np.clip(self.command + step, self.lower, self.upper)
                if record:
                    self.gradient_steps.append({"k": k, **record})
        else:
            self.states[self.states == FingerState.GRADIENT] = FingerState.DONE
            self.states[self.states == FingerState.MOVING] = FingerState.DONE
        return self.command.copy()

    @property
    def finished(self) -> bool:
        all_contact = bool(np.all(self.states == FingerState.CONTACT))
        return all_contact or self.k >= self.K + self.config.k_bar + self.config.settle_steps
