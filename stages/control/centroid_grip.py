"""The centroid grip (beyond the paper; the base of the ``balanced`` and ``sensed`` grips and their
fallback): fingertip forces towards the centroid of the contacts, as torques on the Allegro's
joint PD.

After closing, the hand is driven as the real Allegro is, by its joint PD
(:meth:`stages.sim.world.World.use_hand_joint_pd`, motor inertia modelled), holding the joints
measured at the switch, plus the joint torques of fingertip forces pulling every gripping
fingertip towards the centroid of the gripping fingertips:

    tau = sum_i J_i(q)^T f_i,   f_i = s (c - p_i),   c = mean_i p_i   (i: gripping fingertips)

with ``p_i`` (3,) m the fingertip points phi_p^i(q) and ``J_i`` (3, 16) their Jacobians (palm
frame, measured joints, recomputed at every control step) and one stiffness ``s`` N/m for all.
This is the grasp of the Allegro's own grasp library, BHand (Bae, Park, Kim, Baeg & Oh, "A
grasp strategy with the geometric centroid of a groped object shape derived from contact
spots", ICRA 2012), and the internal forces of the intrinsically passive grasp controller
(Wimboeck, Ott, Albu-Schaeffer & Hirzinger, IJRR 2012). Because one ``s`` pulls every tip, the
forces sum to zero, and so do their moments about any point
(``sum_i p_i x s (c - p_i) = s (sum_i p_i) x c = 0``): the grip squeezes the object without
pushing or turning it, whatever the contacts' layout. A finger's force follows the contact
(not a joint cap's sign pattern, :mod:`stages.control.squeeze`), and it keeps pressing as the
object moves: a stopped finger presses with its torque, not with a position error.

``s`` is fixed at the switch so that the gripping tips' mean force is ``force`` N, lowered
until every joint's torque fits ``cap_margin`` of its cap (the rest is the PD's). The torques
ramp in (smoothstep, ``duration`` s) from those the position servos applied at the switch, so
the fingers do not let go when the drive changes, and stay on through the lift and the hold.
The episode grips with all four digits, touching or not, as BHand's four-finger grasp: a
finger that closing left short of the object is pulled towards the others until it touches
(gripping with the touching tips only lifted fewer grasps; measured:
docs/experiments/2026-12-24-torque-grips.md). With fewer than two gripping digits there is
nothing to squeeze between: the torques ramp to zero and the PD holds the joints.
"""

from __future__ import annotations

import numpy as np

from stages.geometry.interpolation import smoothstep
from stages.robot.joints import N_FINGERS, finger_slice

MIN_DIGITS = 2
"""Touching fingertips a grip needs: one tip alone has nothing to squeeze against."""
TANGENT_STIFFNESS = 1000.0
"""N/m, each gripping tip's stiffness across its grip direction. ESTIMATE, set before any run:
a 0.6 kg object (the sets' heaviest) shared by two tips sags 3 mm on it, and the explicit torque
loop stays stable at the 1/300 s step with the modelled motor inertia (omega dt ~ 0.6)."""
TANGENT_DAMPING = 20.0
"""N*s/m, each gripping tip's damping (every direction): about critical for the tangential
spring on a tip's ~0.1 kg effective mass (the motor inertia over a ~0.1 m lever squared)."""


class CentroidGrip:
    """The centroid grip's command at every control step.

    Args:
        q_measured: (16,) rad, the joints measured at the switch (the PD's hold target).
        digits: (4,) bool, the fingertips that grip (the episode grips with all four, as
            BHand's four-finger grasp: a finger that closing left short of the object closes
            towards the others until it touches).
        servo_torque: (16,) N*m, the torques the position servos applied at the switch (the
            ramp's start).
        rate_hz: control rate.
        config: a :class:`stages.control.squeeze.SqueezeConfig` (``force``, ``duration``,
            ``hold``, ``cap_margin``).
        kinematics: a :class:`stages.robot.kinematics.HandKinematics` (built when None).
        effort_cap: N*m, the hand motors' torque cap.

    :meth:`command` (step k = 1, 2, ...: the squeeze's ``steps`` first, then the lift and the
    hold) gives ``(q (16,) rad, torque (16,) N*m, (stiffness, damping) (16, 16) each)``: the PD's
    targets, the feedforward torque and the PD's gains. A subclass changes the forces by
    :meth:`unit_forces`, and may fix them at the switch in :meth:`_at_switch`.
    """

    def __init__(
        self,
        q_measured,
        digits,
        servo_torque,
        rate_hz: float,
        config,
        kinematics=None,
        effort_cap: float = 0.7,
        joint_gains: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        from stages.robot.kinematics import shared_hand_kinematics

        self.config = cfg = config
        kp, kd = joint_gains if joint_gains is not None else (np.zeros(16), np.zeros(16))
        self.kp, self.kd = np.asarray(kp, float), np.asarray(kd, float)
        self.kinematics = kinematics or shared_hand_kinematics()
        self.q_hold = np.asarray(q_measured, float).copy()
        self.gripping = np.asarray(digits, bool).copy()
        if self.gripping.sum() < MIN_DIGITS:
            self.gripping[:] = False
        self.start_torque = np.clip(np.asarray(servo_torque, float), -effort_cap, effort_cap)
        self.ramp_steps = max(1, round(cfg.duration * rate_hz))
        self.steps = self.ramp_steps + round(cfg.hold * rate_hz)
        self.stiffness = 0.0
        self._at_switch(self._points(self.q_hold))
        if self.gripping.any():
            forces, torque, _ = self._forces(self.q_hold, 1.0)
            mean_force = float(np.linalg.norm(forces[self.gripping], axis=1).mean())
            largest = float(np.abs(torque).max())
            self.stiffness = min(
                cfg.force / max(mean_force, 1e-9),
                cfg.cap_margin * effort_cap / max(largest, 1e-12),
            )

    def _at_switch(self, points: np.ndarray) -> None:
        """Called once with the fingertip points (4, 3) m palm at the switch, before the forces
        are sized (nothing to do here: the centroid pull follows the tips)."""

    def _points(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) m, the fingertip points at joints ``q``, palm frame."""
        import torch

        q_t = torch.as_tensor(np.asarray(q, float), dtype=self.kinematics.dtype)
        return self.kinematics.fingertips(q_t).points[0].numpy()

    def _forces(self, q: np.ndarray, stiffness: float):
        """(4, 3) N fingertip forces (palm frame; zero rows for tips that do not grip), the
        (16,) N*m joint torques ``sum_i J_i^T f_i`` at joints ``q`` for spring ``stiffness``,
        and the (16, 16) joint stiffness and damping."""
        import torch

        kin = self.kinematics
        q_t = torch.as_tensor(q, dtype=kin.dtype)
        points = kin.fingertips(q_t).points[0].numpy()  # (4, 3) palm
        J = kin.fingertip_jacobians(q_t)[0][0].numpy()  # (4, 3, 16) palm
        torque = np.zeros(16)
        K, D = np.diag(self.kp), np.diag(self.kd)
        forces = stiffness * self.unit_forces(points)
        if self.gripping.any():
            for f in np.flatnonzero(self.gripping):
                s = finger_slice(f)
                Jf = J[f, :, s]
                torque[s] = Jf.T @ forces[f]
                d = forces[f] / max(np.linalg.norm(forces[f]), 1e-12)
                across = TANGENT_STIFFNESS * (np.eye(3) - np.outer(d, d))
                K[s, s] += Jf.T @ across @ Jf
                D[s, s] += TANGENT_DAMPING * Jf.T @ Jf
        return forces, torque, (K, D)

    def unit_forces(self, points: np.ndarray) -> np.ndarray:
        """(4, 3) fingertip forces (palm frame) at unit scale for fingertip points ``points``
        (4, 3) m palm: ``c - p_i`` for the gripping tips (N/m x m), zero rows for the others."""
        forces = np.zeros((N_FINGERS, 3))
        if self.gripping.any():
            centre = points[self.gripping].mean(axis=0)
            forces[self.gripping] = centre - points[self.gripping]
        return forces

    def forces(self, q_measured) -> np.ndarray:
        """(4, 3) N, the grip's fingertip forces (palm frame) at the measured joints."""
        return self._forces(np.asarray(q_measured, float), self.stiffness)[0]

    def command(self, k: int, q_measured, force_estimate=None):
        """``(q (16,) rad, torque (16,) N*m, (stiffness, damping) (16, 16) each)`` for control
        step ``k`` >= 1 from the joints measured at its start (the BioTacs' force estimates
        ``force_estimate`` (4,) N are not used: the centroid pull is not regulated)."""
        s = smoothstep(min(k, self.ramp_steps) / self.ramp_steps)
        _, grip, gains = self._forces(np.asarray(q_measured, float), self.stiffness)
        return self.q_hold.copy(), (1.0 - s) * self.start_torque + s * grip, gains
