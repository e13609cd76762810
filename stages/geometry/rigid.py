"""Rigid transforms as 4x4 homogeneous matrices: checking, inverting, applying, and their
PyBullet form (position, quaternion x-y-z-w).

``T_a_b`` (4, 4) is the pose of frame b in frame a; it maps points expressed in frame b to frame
a: ``p_a = R p_b + t`` (m), as ARCHITECTURE §3.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# the exception tree sits below every floor (it imports nothing); geometry raises its InputError
# so that a bad pose stays a one-line CLI error (exit 2) wherever it is checked
from stages.errors import InputError

Quaternion = tuple[float, float, float, float]
Vector3 = tuple[float, float, float]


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


def to_matrix(position: Sequence[float], quaternion_xyzw: Sequence[float]) -> np.ndarray:
    """(4, 4) transform from a position (3,) in metres and a unit quaternion (x, y, z, w)."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(np.asarray(quaternion_xyzw, float)).as_matrix()
    T[:3, 3] = np.asarray(position, float)
    return T


def from_matrix(T: np.ndarray) -> tuple[Vector3, Quaternion]:
    """(position, quaternion x-y-z-w) of a (4, 4) transform, as PyBullet takes them."""
    from scipy.spatial.transform import Rotation

    position = tuple(float(v) for v in T[:3, 3])
    quaternion = tuple(float(v) for v in Rotation.from_matrix(T[:3, :3]).as_quat())
    return position, quaternion  # type: ignore[return-value]


def yaw_quaternion(yaw: float) -> Quaternion:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` radians about +z."""
    return (0.0, 0.0, float(np.sin(0.5 * yaw)), float(np.cos(0.5 * yaw)))
