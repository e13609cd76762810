"""The position squeezes after making contact (paper §IV-C), their config, and a normal push.

``joints`` (the paper): "+0.7 rad to all but the first joint on non-thumb fingers, and +0.5 rad
to the last two joints of the thumb", clipped to the joint limits and ramped (a step change
slams the fingers). Joint order: index 0-3, middle 4-7, ring 8-11, thumb 12-15.

``normal`` (beyond the paper, the default): each fingertip is commanded ``depth`` further along
its own outward pad normal, i.e. into the object it touches, by least squares through its
finger's Jacobian. In PyBullet's stiff position drive the paper's increments curl the fingers
and squirt objects out of the hand (the squeezes are compared in the README's results).

``force`` (beyond the paper): a grip regulated by touch. Every finger whose tactile classifier
fired pushes with one joint only, its *flexor* (the joint whose motion drives the pad most
directly along its outward normal), the other joints holding the angles measured at contact
(``shared/reference/grasp_physics_anchors.md``: a pinch squeezed by the proximal flexor alone,
the other joints held, held 0.6 kg in PyBullet; every joint pushed at its cap squirted it
out). The flexor's motor is commanded ``push`` rad past contact with its torque capped at
``F * lever``, so the pad presses with about F newtons; F follows a target through an integral
law on the normal force the finger's own BioTac reports (tared P_DC / gain, the tactile model's
inverse). The target is ramped in from the force each skin feels when the squeeze takes over
(ramping from zero released the fingers that closing had left pressing), and the integral
stands still while a skin feels nothing (it cannot regulate a force that is not there).
Targets are balanced: the thumb is given the normal force that cancels the fingers' along its
own normal, and the fingers' target is lowered until the thumb's fits its torque cap.
The grip is kept, and regulated, through the lift and the hold.

``centroid``, ``balanced`` and ``sensed`` (beyond the paper) are not position squeezes: the hand
is switched to torques on its joint PD (:mod:`stages.control.centroid_grip`,
:mod:`stages.control.balanced_grip`, :mod:`stages.control.sensed_grip`). Every squeeze is
named in :data:`stages.control.squeezes.SQUEEZES`, the one table the episode reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.geometry.interpolation import ramp, smoothstep
from stages.robot.description import hand_joint_limits

FINGER_SQUEEZE_JOINTS = (1, 2, 3, 5, 6, 7, 9, 10, 11)
THUMB_SQUEEZE_JOINTS = (14, 15)
FORCE_FELT = 0.1
"""N; below this a BioTac's force estimate is taken as no contact (``force``: the integral
stops, it cannot regulate a force the skin does not feel). ESTIMATE, set before any run: under
the tactile classifier's threshold (10 counts x 36.5 Pa / 2600 Pa/N = 0.14 N), so every touch
the classifier counts is regulated."""
FLEXOR_CANDIDATES = ((1, 2, 3), (5, 6, 7), (9, 10, 11), (13, 14, 15))
"""Per finger, the joints that may push the pad (abduction of the fingers, joint 0, and the
thumb's rotation, joint 12, move it sideways)."""


@dataclass(frozen=True)
class SqueezeConfig:
    """The heuristic's increments (rad) and ramp."""

    finger: float = 0.7
    """rad on joints 1-3 of index, middle and ring."""
    thumb: float = 0.5
    """rad on thumb joints 2 and 3."""
    duration: float = 0.5
    """s over which the increments are ramped in (smoothstep)."""
    hold: float = 0.3
    """s held before the lift."""
    mode: str = "normal"
    """``joints``: the paper's fixed increments; ``normal`` (beyond the paper): every fingertip
    is commanded ``depth`` further along its outward pad normal, into the object; ``force``: the
    flexor push regulated by touch; ``centroid`` / ``balanced``:
    :mod:`stages.control.centroid_grip` / :mod:`stages.control.balanced_grip` (which use
    ``force``, ``duration``, ``hold`` and ``cap_margin``); ``sensed``:
    :mod:`stages.control.sensed_grip`, the forces that hold the object's bounded weight on the
    contacts the skins sense (``safety_factor``, ``density``, ``payload``, and ``force_gain``
    for its regulation)."""
    depth: float = 0.02
    """m; the ``normal`` mode's push."""
    force: float = 5.0
    """N per finger, the ``force`` mode's target normal force (ESTIMATE: about 70 % of what the
    0.7 N*m joint cap gives at a 0.1 m lever; mu 0.8 x 4 x 5 N holds 1.6 kg, above every
    object of the sets)."""
    force_gain: float = 4.0
    """1/s, the integral gain on the force error (N of command per N*s of error). ESTIMATE,
    set before any run: a time constant of 0.25 s, slower than the sensor's 50 ms lag and the
    0.5 s ramp's rise; not tuned on an evaluation."""
    push: float = 0.3
    """rad past the contact angle of the flexor's position target (the torque cap, not this
    angle, sets the force: the anchors' 0.3 rad)."""
    cap_margin: float = 0.8
    """Share of a joint's torque cap a target may use (ESTIMATE, set before any run: 20 % of
    the cap left for the integral correction; not tuned on an evaluation)."""
    safety_factor: float = 2.0
    """``sensed``: the grip's forces are solved in friction pyramids of the planning friction
    (0.8) over this. Argued, not tuned: the pair friction is the BioTac skin's FE-calibrated
    0.78 (``shared/reference/biotac_ycb_contact_facts.md`` [S5]) times the object's own, which
    the robot does not know; the YCB objects' PyBullet models give 0.5 (facts §3 [S16]) where
    the physics config assumes 1.0, so 2 keeps the forces inside the cone of an object half as
    grippy as assumed (the reserve of 1.5-2 of grasp-force optimisation practice)."""
    density: float = 1000.0
    """kg/m^3, ``sensed``: the density that bounds the unknown mass from the perceived volume:
    water's. An upper bound for the sets' household objects: the YCB objects' envelope
    densities (mass over bounding primitive) are 83-930 kg/m^3 (facts §2), all under it."""
    payload: float = 1.5
    """kg, ``sensed``: the cap on the mass bound, the Allegro hand's rated hold: "capable of
    holding over 1.5kg" (Wonik Robotics / SimLab, ``allegro_hand_ros`` README). Above the sets'
    heaviest object (soft scrub, 1.131 kg, facts §2)."""

    @property
    def torque_grip(self) -> bool:
        """Whether the squeeze drives the hand by torques on its joint PD (``centroid``,
        ``balanced``, ``sensed``) rather than by position targets."""
        from stages.control.squeezes import squeeze_spec

        return squeeze_spec(self.mode).torque_drive

    @property
    def needs_sdf(self) -> bool:
        """Whether the squeeze pushes along SDF^'s normals (``balanced``)."""
        from stages.control.squeezes import squeeze_spec

        return squeeze_spec(self.mode).needs_sdf


def squeeze_offsets(config: SqueezeConfig | None = None) -> np.ndarray:
    """(16,) rad increments of the paper's heuristic."""
    cfg = config or SqueezeConfig()
    offsets = np.zeros(16)
    offsets[list(FINGER_SQUEEZE_JOINTS)] = cfg.finger
    offsets[list(THUMB_SQUEEZE_JOINTS)] = cfg.thumb
    return offsets


def joint_increment_target(q: np.ndarray, config: SqueezeConfig) -> np.ndarray:
    """(16,) rad, the ``joints`` squeeze's target: ``q`` (16,) plus the paper's increments,
    clipped to the joint limits."""
    lower, upper = hand_joint_limits().T
    return np.clip(np.asarray(q, dtype=float) + squeeze_offsets(config), lower, upper)


def normal_push_target(q: np.ndarray, config: SqueezeConfig) -> np.ndarray:
    """(16,) rad, the ``normal`` squeeze's target: every fingertip of ``q`` (16,) moved
    ``config.depth`` along its outward pad normal, clipped to the joint limits."""
    lower, upper = hand_joint_limits().T
    q = np.asarray(q, dtype=float)
    return np.clip(q + normal_push(q, config.depth), lower, upper)


def normal_push(q: np.ndarray, depth: float) -> np.ndarray:
    """(16,) rad moving each fingertip ``depth`` m along its outward pad normal (least squares
    per finger through its 3 x 4 fingertip Jacobian, palm frame)."""
    import torch

    from stages.robot.kinematics import shared_hand_kinematics

    kin = shared_hand_kinematics()
    q_t = torch.as_tensor(q, dtype=kin.dtype)
    normals = kin.fingertips(q_t).normals[0].numpy()  # (4, 3) palm
    J = kin.fingertip_jacobians(q_t)[0][0].numpy()  # (4, 3, 16) palm
    step = np.zeros(16)
    for f in range(4):
        cols = slice(4 * f, 4 * f + 4)
        step[cols] = np.linalg.lstsq(J[f][:, cols], depth * normals[f], rcond=None)[0]
    return step


def squeeze_steps(rate_hz: float, config: SqueezeConfig) -> tuple[int, int]:
    """``(ramp steps, total steps)`` of a squeeze at ``rate_hz``: ``duration`` s of ramp (at
    least one step), then ``hold`` s held before the lift."""
    ramp_steps = max(1, round(config.duration * rate_hz))
    return ramp_steps, ramp_steps + round(config.hold * rate_hz)


class PositionSqueeze:
    """A squeeze by position targets alone (``normal``, ``joints``): from the closing
    controller's last command ``q_command`` (16,) rad to ``target(q_command, config)`` (16,)
    rad over ``config.duration`` s (smoothstep), held there through the lift and the hold.

    :meth:`command` gives, for control step k = 1, 2, ..., the (16,) rad targets."""

    def __init__(self, q_command, target, rate_hz: float, config: SqueezeConfig):
        self.config = config
        q_command = np.asarray(q_command, dtype=float)
        self.ramp_steps, self.steps = squeeze_steps(rate_hz, config)
        self.rows = ramp(q_command, target(q_command, config), self.ramp_steps)

    def command(self, k: int) -> np.ndarray:
        """(16,) rad, the target of step ``k`` >= 1."""
        return self.rows[min(k, self.ramp_steps) - 1]


class ForceSqueeze:
    """The ``force`` squeeze: each touching finger's flexor pushes with a torque cap that an
    integral law on its BioTac's force estimate regulates (the module's docstring).

    Args:
        q_command: (16,) rad, the closing controller's last command.
        q_measured: (16,) rad, the joints measured at the end of closing.
        in_contact: (4,) bool, the tactile classifier's flags at the end of closing.
        rate_hz: control rate.
        config: the squeeze.
        kinematics: a :class:`stages.robot.kinematics.HandKinematics` (built when None).
        effort_cap: N*m, the hand motors' torque cap (the physics config's).

    :meth:`command` gives, for control step k = 1, 2, ... (the squeeze's ``steps`` first, then
    the lift and the hold), the (16,) rad targets and the (16,) N*m effort caps from the
    (4,) N force the BioTacs report at that step.
    """

    def __init__(
        self,
        q_command,
        q_measured,
        in_contact,
        rate_hz: float,
        config: SqueezeConfig,
        kinematics=None,
        effort_cap: float = 0.7,
    ):
        self.config = config
        self.effort_cap = effort_cap
        self.dt = 1.0 / rate_hz
        self.ramp_steps, self.steps = squeeze_steps(rate_hz, config)
        self._choose_flexors(
            np.asarray(q_command, dtype=float),
            np.asarray(q_measured, float),
            np.asarray(in_contact, bool),
            kinematics,
        )

    def _choose_flexors(self, q_command, q_measured, in_contact, kinematics) -> None:
        """Per touching finger, the flexor that pushes and its lever (m/rad); the other joints
        hold their contact angles."""
        import torch

        from stages.robot.kinematics import shared_hand_kinematics

        cfg = self.config
        kin = kinematics or shared_hand_kinematics()
        q_t = torch.as_tensor(q_measured, dtype=kin.dtype)
        normals = kin.fingertips(q_t).normals[0].numpy()  # (4, 3) palm, outward
        J = kin.fingertip_jacobians(q_t)[0][0].numpy()  # (4, 3, 16) palm
        lower, upper = hand_joint_limits().T
        self.target_q = q_command.copy()
        self.flexor = np.full(4, -1)
        self.lever = np.zeros(4)
        for f in range(4):
            if not in_contact[f]:
                continue
            reach = np.array([normals[f] @ J[f, :, j] for j in FLEXOR_CANDIDATES[f]])  # m/rad
            best = int(np.argmax(np.abs(reach)))
            if abs(reach[best]) < 1e-3:  # no joint moves this pad into the object
                continue
            j = FLEXOR_CANDIDATES[f][best]
            cols = slice(4 * f, 4 * f + 4)
            self.target_q[cols] = q_measured[cols]  # hold the contact angles ...
            direction = np.sign(reach[best])
            self.target_q[j] = np.clip(q_measured[j] + direction * cfg.push, lower[j], upper[j])
            self.flexor[f], self.lever[f] = j, abs(reach[best])  # ... and push with the flexor
        self.target_force = self._balanced_targets(normals)
        self.force_command = np.zeros(4)
        self.integral = np.zeros(4)
        self.start_force = None
        self._q_from = q_command

    def _balanced_targets(self, normals: np.ndarray) -> np.ndarray:
        """(4,) N: the fingers' target, and the thumb's that cancels their normal forces along
        its normal; both lowered so that the thumb's fits ``cap_margin`` of its cap."""
        cfg = self.config
        cap = cfg.cap_margin * self.effort_cap
        active = self.flexor >= 0
        target = np.where(active, cfg.force, 0.0)
        target = np.minimum(target, np.where(active, cap / np.maximum(self.lever, 1e-9), 0.0))
        if active[3] and active[:3].any():
            opposing = -normals[:3][active[:3]] @ normals[3]  # (n,) cosines against the thumb
            share = float(np.clip(opposing, 0.0, None).sum())
            thumb_max = cap / self.lever[3]
            if share > 0:
                fingers = min(cfg.force, thumb_max / share)
                target[:3] = np.where(active[:3], np.minimum(target[:3], fingers), 0.0)
                target[3] = min(thumb_max, max(cfg.force, fingers * share))
        return target

    def command(self, k: int, force_estimate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(q (16,) rad, efforts (16,) N*m)`` for step ``k`` >= 1 from the BioTacs' force
        estimates ``force_estimate`` (4,) N."""
        cfg = self.config
        s = smoothstep(min(k, self.ramp_steps) / self.ramp_steps)
        active = self.flexor >= 0
        estimate = np.asarray(force_estimate, float)
        if self.start_force is None:  # take over from the force the skins feel at the switch
            self.start_force = np.where(active, estimate, 0.0)
        wanted = self.start_force + s * (self.target_force - self.start_force)
        error = np.where(active, wanted - estimate, 0.0)
        feels = estimate > FORCE_FELT  # no wind-up while a skin feels nothing
        self.integral = self.integral + np.where(feels, cfg.force_gain * error * self.dt, 0.0)
        self.force_command = np.clip(wanted + self.integral, 0.0, None)
        efforts = np.full(16, np.inf)
        for f in np.flatnonzero(active):
            efforts[self.flexor[f]] = self.force_command[f] * self.lever[f]
        rows = self._q_from + s * (self.target_q - self._q_from)
        for f in np.flatnonzero(active):  # the flexor goes to its push target at once; its cap
            rows[self.flexor[f]] = self.target_q[self.flexor[f]]  # ramps the force in
        return rows, efforts
