"""Rigid transforms as 4x4 homogeneous matrices: checking, inverting, applying.

``T_a_b`` (4, 4) maps points expressed in frame b to frame a: ``p_a = R p_b + t`` (m).
"""

from __future__ import annotations

import numpy as np

# the exception tree sits below every floor (it imports nothing); geometry raises its InputError
# so that a bad pose stays a one-line CLI error (exit 2) wherever it is checked
from stages.errors import InputError

__all__ = ["as_rigid_transform", "invert", "transform_points"]


def as_rigid_transform(T, what: str = "T") -> np.ndarray:
    """The pose ``T`` as (4, 4) float64 after checking it is a finite proper rigid transform.

    Args:
        T: array-like (4, 4): an orthonormal rotation with det +1, a translation (m) and the
            last row ``0 0 0 1``.
        what: how to name the pose in the error message (``"T_world_camera"``).

    Raises :class:`InputError` (one line naming ``what``) for a wrong shape, non-finite values,
    a rotation part that is not a proper rotation, or a wrong last row.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputError(f"{what} must have shape (4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputError(f"{what} must be finite")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError(
            f"{what} is not a rigid transform: its rotation part is not a proper rotation"
        )
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise InputError(f"{what} is not a rigid transform: its last row must be [0, 0, 0, 1]")
    return T


def invert(T_a_b: np.ndarray) -> np.ndarray:
    """T_b_a (4, 4), the inverse of a rigid transform T_a_b (4, 4)."""
    T = np.asarray(T_a_b, dtype=float)
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inv


def transform_points(T_a_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """Points (N, 3) in frame a from points (N, 3) in frame b and the pose T_a_b (4, 4)."""
    T = np.asarray(T_a_b, dtype=float)
    return np.asarray(p_b, dtype=float) @ T[:3, :3].T + T[:3, 3]
