"""The position squeezes after making contact (paper §IV-C), their config, and a normal push.

``joints`` (the paper): "+0.7 rad to all but the first joint on non-thumb fingers, and +0.5 rad
to the last two joints of the thumb", clipped to the joint limits and ramped (a step change
slams the fingers). Joint order: index 0-3, middle 4-7, ring 8-11, thumb 12-15.

``normal`` (beyond the paper, the default): each fingertip is commanded ``depth`` further along
its own outward pad normal, i.e. into the object it touches, by least squares through its
finger's Jacobian. In PyBullet's stiff position drive the paper's increments curl the fingers
and squirt objects out of the hand (the squeezes are compared in
docs/experiments/2026-12-14-squeeze.md).

``balanced`` and ``sensed`` (beyond the paper) are not position squeezes: the hand is switched
to torques on its joint PD (:mod:`stages.control.balanced_grip`,
:mod:`stages.control.sensed_grip`, both built on :mod:`stages.control.centroid_grip`). Every
squeeze is named in :data:`stages.control.squeezes.SQUEEZES`, the one table the episode reads.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from stages.geometry.interpolation import ramp
from stages.robot.description import hand_joint_limits

FINGER_SQUEEZE_JOINTS = (1, 2, 3, 5, 6, 7, 9, 10, 11)
THUMB_SQUEEZE_JOINTS = (14, 15)
FORCE_FELT = 0.1
"""N; below this a BioTac's force estimate is taken as no contact (``sensed``: the integral of
its force regulation stops, it cannot regulate a force the skin does not feel). ESTIMATE, set
before any run: under the tactile classifier's threshold (10 counts x 36.5 Pa / 2600 Pa/N =
0.14 N), so every touch the classifier counts is regulated."""


@dataclass(frozen=True)
class SqueezeConfig:
    """The heuristic's increments (rad) and ramp."""

    RETIRED_FIELDS: ClassVar[Mapping[str, object]] = MappingProxyType({"push": 0.3})
    """Removed fields (the ``force`` squeeze's) that records written before the removal still
    hold, with the value a record may keep (:func:`stages.config.config_from_record`)."""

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
    is commanded ``depth`` further along its outward pad normal, into the object; ``balanced``:
    :mod:`stages.control.balanced_grip` (which uses ``force``, ``duration``, ``hold`` and
    ``cap_margin``); ``sensed``:
    :mod:`stages.control.sensed_grip`, the forces that hold the object's bounded weight on the
    contacts the skins sense (``safety_factor``, ``density``, ``payload``, and ``force_gain``
    for its regulation)."""
    depth: float = 0.02
    """m; the ``normal`` mode's push."""
    force: float = 5.0
    """N per finger, the torque grips' mean normal force (ESTIMATE: about 70 % of what the
    0.7 N*m joint cap gives at a 0.1 m lever; mu 0.8 x 4 x 5 N holds 1.6 kg, above every
    object of the sets)."""
    force_gain: float = 4.0
    """1/s, the integral gain on the force error (N of command per N*s of error). ESTIMATE,
    set before any run: a time constant of 0.25 s, slower than the sensor's 50 ms lag and the
    0.5 s ramp's rise; not tuned on an evaluation."""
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
        """Whether the squeeze drives the hand by torques on its joint PD (``balanced``,
        ``sensed``) rather than by position targets."""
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
