"""The grasp-force heuristic after making contact (paper §IV-C), and a normal push.

``joints`` (the paper): "+0.7 rad to all but the first joint on non-thumb fingers, and +0.5 rad
to the last two joints of the thumb", clipped to the joint limits and ramped (a step change
slams the fingers). Joint order: index 0-3, middle 4-7, ring 8-11, thumb 12-15.

``normal`` (beyond the paper, the default): each fingertip is commanded ``depth`` further along
its own outward pad normal, i.e. into the object it touches, by least squares through its
finger's Jacobian. In PyBullet's stiff position drive the paper's increments curl the fingers
and squirt objects out of the hand: re-executing the 54 plans of one full grasping evaluation,
the paper's squeeze left no skin on the object in 32 and lifted 9; the 2 cm normal push left
none in 6 and lifted 14 (1 cm: 7 and 12).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.geometry.interpolation import ramp
from stages.robot.description import hand_joint_limits

FINGER_SQUEEZE_JOINTS = (1, 2, 3, 5, 6, 7, 9, 10, 11)
THUMB_SQUEEZE_JOINTS = (14, 15)
SQUEEZE_MODES = ("normal", "joints")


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
    is commanded ``depth`` further along its outward pad normal, into the object."""
    depth: float = 0.02
    """m; the ``normal`` mode's push."""


def squeeze_offsets(config: SqueezeConfig | None = None) -> np.ndarray:
    """(16,) rad increments of the heuristic."""
    cfg = config or SqueezeConfig()
    offsets = np.zeros(16)
    offsets[list(FINGER_SQUEEZE_JOINTS)] = cfg.finger
    offsets[list(THUMB_SQUEEZE_JOINTS)] = cfg.thumb
    return offsets


def squeeze_target(q: np.ndarray, config: SqueezeConfig | None = None) -> np.ndarray:
    """(16,) rad: ``q`` (16,) plus the increments (or the normal push), clipped to the limits."""
    cfg = config or SqueezeConfig()
    lower, upper = hand_joint_limits().T
    q = np.asarray(q, dtype=float)
    if cfg.mode == "normal":
        return np.clip(q + _normal_push(q, cfg.depth), lower, upper)
    return np.clip(q + squeeze_offsets(cfg), lower, upper)


def _normal_push(q: np.ndarray, depth: float) -> np.ndarray:
    """(16,) rad moving each fingertip ``depth`` m along its outward pad normal (least squares
    per finger through its 3 x 4 fingertip Jacobian, palm frame)."""
    import torch

    from stages.robot.kinematics import HandKinematics

    kin = HandKinematics()
    q_t = torch.as_tensor(q, dtype=kin.dtype)
    normals = kin.fingertips(q_t).normals[0].numpy()  # (4, 3) palm
    J = kin.fingertip_jacobians(q_t)[0][0].numpy()  # (4, 3, 16) palm
    step = np.zeros(16)
    for f in range(4):
        cols = slice(4 * f, 4 * f + 4)
        step[cols] = np.linalg.lstsq(J[f][:, cols], depth * normals[f], rcond=None)[0]
    return step


def squeeze_ramp(q: np.ndarray, rate_hz: float, config: SqueezeConfig | None = None) -> np.ndarray:
    """(S, 16) rad commands from ``q`` to :func:`squeeze_target` over ``config.duration`` s at
    ``rate_hz`` (row S-1 is the target; smoothstep timing, zero speed at both ends)."""
    cfg = config or SqueezeConfig()
    q = np.asarray(q, dtype=float)
    return ramp(q, squeeze_target(q, cfg), round(cfg.duration * rate_hz))
