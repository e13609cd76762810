"""Joint vectors: named configurations, parsing and validation against the joint limits.

Hand vectors are (16,) in Allegro order (index 0-3, middle 4-7, ring 8-11, thumb 12-15), arm
vectors (7,) lbr4_j0..j6; radians.
"""

from __future__ import annotations

import numpy as np

from stages.errors import InputError
from stages.robot.description import arm_joint_limits, hand_joint_limits

HAND_OPEN = np.array(
    [
        0.0,
        0.3,
        0.3,
        0.3,  # index: slightly flexed
        0.0,
        0.3,
        0.3,
        0.3,  # middle
        0.0,
        0.3,
        0.3,
        0.3,  # ring
        1.2,
        0.3,
        0.3,
        0.3,
    ],  # thumb: rotated to oppose the fingers
)
"""An open hand with the thumb opposed: collision-free, all four BioTacs in view."""

ARM_HOME = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.9, 0.0])
"""An arm pose with the hand in front of the robot, palm facing down-forward."""

LIMIT_TOLERANCE = 1e-9  # rad

N_FINGERS = 4
"""Fingers of the Allegro hand, in the order index, middle, ring, thumb."""
JOINTS_PER_FINGER = 4
FINGER_NAMES = ("index", "middle", "ring", "thumb")


def finger_slice(f: int) -> slice:
    """Columns of finger ``f`` (0-3) in a (16,) hand vector."""
    return slice(JOINTS_PER_FINGER * f, JOINTS_PER_FINGER * (f + 1))


def check_hand_joints(q, what: str = "hand joints") -> np.ndarray:
    """Validate a hand joint vector (16,); see :func:`check_within_limits`."""
    return check_within_limits(q, hand_joint_limits(), what)


def check_arm_joints(q, what: str = "arm joints") -> np.ndarray:
    """Validate an arm joint vector (7,); see :func:`check_within_limits`."""
    return check_within_limits(q, arm_joint_limits(), what)


def check_within_limits(q, limits: np.ndarray, what: str) -> np.ndarray:
    """Return ``q`` as a float array if it has ``len(limits)`` finite values within ``limits``
    ((n, 2) [lower, upper]); otherwise raise :class:`InputError` naming the problem."""
    q = np.asarray(q, dtype=float).reshape(-1)
    if q.size != len(limits):
        raise InputError(f"{what}: expected {len(limits)} joint values, got {q.size}")
    if not np.all(np.isfinite(q)):
        raise InputError(f"{what}: joint values must be finite, got {q.tolist()}")
    lower, upper = limits.T
    bad = np.flatnonzero((q < lower - LIMIT_TOLERANCE) | (q > upper + LIMIT_TOLERANCE))
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"{what}: joint {i} = {q[i]:.4g} rad is outside its limits "
            f"[{lower[i]:.4g}, {upper[i]:.4g}]"
        )
    return q
