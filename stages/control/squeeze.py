"""The grasp-force heuristic after making contact (paper §IV-C).

"+0.7 rad to all but the first joint on non-thumb fingers, and +0.5 rad to the last two joints
of the thumb", clipped to the joint limits and ramped (a step change slams the fingers).
Joint order: index 0-3, middle 4-7, ring 8-11, thumb 12-15.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.robot.description import hand_joint_limits

FINGER_SQUEEZE_JOINTS = (1, 2, 3, 5, 6, 7, 9, 10, 11)
THUMB_SQUEEZE_JOINTS = (14, 15)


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


def squeeze_offsets(config: SqueezeConfig | None = None) -> np.ndarray:
    """(16,) rad increments of the heuristic."""
    cfg = config or SqueezeConfig()
    offsets = np.zeros(16)
    offsets[list(FINGER_SQUEEZE_JOINTS)] = cfg.finger
    offsets[list(THUMB_SQUEEZE_JOINTS)] = cfg.thumb
    return offsets


def squeeze_target(q: np.ndarray, config: SqueezeConfig | None = None) -> np.ndarray:
    """(16,) rad: ``q`` (16,) plus the increments, clipped to the joint limits."""
    lower, upper = hand_joint_limits().T
    return np.clip(np.asarray(q, dtype=float) + squeeze_offsets(config), lower, upper)


def squeeze_ramp(q: np.ndarray, rate_hz: float, config: SqueezeConfig | None = None) -> np.ndarray:
    """(S, 16) rad commands from ``q`` to :func:`squeeze_target` over ``config.duration`` s at
    ``rate_hz`` (row S-1 is the target; smoothstep timing, zero speed at both ends)."""
    cfg = config or SqueezeConfig()
    q = np.asarray(q, dtype=float)
    target = squeeze_target(q, cfg)
    steps = max(1, round(cfg.duration * rate_hz))
    s = np.arange(1, steps + 1) / steps
    s = s * s * (3 - 2 * s)
    return q + s[:, None] * (target - q)
