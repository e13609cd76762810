"""The objective of in-contact grasp synthesis (paper §IV-B, Eq. 5): residuals and Jacobians.

With the palm fixed at ``T_world_palm``, Eq. 5 is a function of the hand joints ``q`` (16,) rad
and one auxiliary point ``p_i`` (3,) m per finger (index, middle, ring, thumb)

    f(q, p) = sum_i SDF(p_i)^2 + |phi_p^i(q) - p_i|^2 + alpha (1 - cos theta_i)^2

where ``phi_p^i(q)`` is the BioTac central surface point and ``theta_i`` the angle between the
fingertip's outward normal ``n_i(q)`` and the approach vector ``v_i = p_i - phi_p^i(q)``.
Distances are in metres, so alpha carries units of m^2.

As a least-squares problem, f = |r|^2 with the stacked residual r (20,) = [SDF(p_i) (4),
phi_p^i(q) - p_i (4 x 3), sqrt(alpha) (1 - cos theta_i) (4)] over x = [q (16), p (4 x 3)] (28,)
(:data:`N_RESIDUALS`, :data:`N_VARS`). f is a sum of per-finger terms, each in that finger's
four joints and its point only (:func:`finger_columns`, :func:`finger_objectives`).

Because ``cos theta`` is undefined at zero gap (``v_i = 0``, which is where a converged solution
sits), the alignment residual is faded out over the last ``angle_fade`` metres of the gap by the
smooth factor ``|v|^2 / (|v|^2 + angle_fade^2)``; beyond a few ``angle_fade`` it is Eq. 5 as
written. ``angle_fade = 0`` gives the bare term.

The solver that minimises f is :mod:`stages.planning.contact`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from stages.geometry.rigid import as_rigid_transform
from stages.geometry.sdf import SignedDistance
from stages.robot.joints import N_FINGERS
from stages.robot.kinematics import HandKinematics

N_JOINTS = 16
N_VARS = N_JOINTS + 3 * N_FINGERS
"""Decision variables: 16 hand joints (rad) and 4 auxiliary points (m)."""
N_RESIDUALS = 5 * N_FINGERS
"""Residuals: 4 SDF values, 4 x 3 gap components, 4 alignment terms."""
SDF_ROWS = slice(0, N_FINGERS)
"""Rows of r (20,) holding SDF(p_i), m."""
GAP_ROWS = slice(N_FINGERS, 4 * N_FINGERS)
"""Rows of r (20,) holding phi_p^i(q) - p_i, finger-major (4 x 3), m."""
ANGLE_ROWS = slice(4 * N_FINGERS, 5 * N_FINGERS)
"""Rows of r (20,) holding the alignment terms sqrt(alpha) g (1 - cos theta_i)."""
CONTACT_ROWS = slice(0, 4 * N_FINGERS)
"""Rows of r (20,) of the alpha-free part of Eq. 5 (SDF and gap rows)."""
DEFAULT_ANGLE_FADE = 2e-3
"""m; gap over which the alignment residual fades out (see the module docstring)."""
_ZERO_GAP = 1e-12
"""m; below this gap the alignment residual and its Jacobian are zero."""


@dataclass(frozen=True)
class Iterate:
    """One point x = [q, p] (28,) with what the residual needs, all in the palm frame:
    fingertip points ``tips`` (4, 3) m and outward normals ``normals`` (4, 3), SDF values
    ``sdf`` (4,) m and gradients ``sdf_grad`` (4, 3) at the auxiliary points."""

    x: np.ndarray
    tips: np.ndarray
    normals: np.ndarray
    sdf: np.ndarray
    sdf_grad: np.ndarray

    @property
    def q(self) -> np.ndarray:
        """(16,) rad, hand joints (a view into ``x``)."""
        return self.x[:N_JOINTS]

    @property
    def p(self) -> np.ndarray:
        """(4, 3) m, auxiliary points, palm frame (a view into ``x``)."""
        return self.x[N_JOINTS:].reshape(N_FINGERS, 3)


def pack(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """x (28,) from joints ``q`` (16,) rad and auxiliary points ``p`` (4, 3) m."""
    return np.concatenate([np.asarray(q, float).reshape(N_JOINTS), np.asarray(p).reshape(-1)])


def finger_columns(i: int) -> np.ndarray:
    """Indices (7,) into x (28,) of finger i's four joints and its auxiliary point."""
    return np.r_[4 * i : 4 * i + 4, N_JOINTS + 3 * i : N_JOINTS + 3 * i + 3]


def finger_objectives(r: np.ndarray) -> np.ndarray:
    """Per-finger share (4,) of |r|^2 for a residual vector r (20,)."""
    gap = r[GAP_ROWS].reshape(N_FINGERS, 3)
    return r[SDF_ROWS] ** 2 + np.sum(gap * gap, axis=1) + r[ANGLE_ROWS] ** 2


def finger_sums(v: np.ndarray) -> np.ndarray:
    """Per-finger sums (4,) of a per-variable vector v (28,): 4 joints + 3 point coordinates."""
    q = v[:N_JOINTS].reshape(N_FINGERS, 4).sum(axis=1)
    return q + v[N_JOINTS:].reshape(N_FINGERS, 3).sum(axis=1)


def expand_per_finger(t: np.ndarray) -> np.ndarray:
    """Per-variable vector (28,) from per-finger values t (4,)."""
    return np.concatenate([np.repeat(t, 4), np.repeat(t, 3)])


def _fade(gap: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Fade factor g(|v|) = |v|^2 / (|v|^2 + eps^2) and its derivative, per finger (4,)."""
    if eps == 0.0:
        return np.ones_like(gap), np.zeros_like(gap)
    s = gap * gap + eps * eps
    return gap * gap / s, 2.0 * gap * eps * eps / (s * s)


class ContactObjective:
    """Residuals and Jacobian of Eq. 5 for one palm pose and one SDF source.

    The decision variables x = [q (16,) rad, p (4 x 3) m] hold the auxiliary points in the palm
    frame, so that the solver's damping, step caps and tolerances do not depend on where the
    palm is in the world (the SDF is queried at ``T_world_palm p``; Eq. 5 is unchanged, as
    distances and angles are frame-invariant). Evaluated iterates carry palm-frame fingertip
    points and normals, SDF values and palm-frame SDF gradients.

    Args:
        kinematics: hand FK and Jacobians (palm frame).
        sdf: signed distance source, world frame.
        T_world_palm: (4, 4) palm pose, fixed during the solve.
        angle_fade: m, see the module docstring.
    """

    def __init__(
        self,
        kinematics: HandKinematics,
        sdf: SignedDistance,
        T_world_palm: np.ndarray,
        angle_fade: float = DEFAULT_ANGLE_FADE,
    ):
        self.kinematics = kinematics
        self.sdf = sdf
        self.T_world_palm = as_rigid_transform(T_world_palm, "T_world_palm")
        self._R = self.T_world_palm[:3, :3]
        self._t = self.T_world_palm[:3, 3]
        self.angle_fade = float(angle_fade)

    def to_world(self, points_palm: np.ndarray) -> np.ndarray:
        """Points (..., 3) from the palm frame to the world frame."""
        return points_palm @ self._R.T + self._t

    def directions_to_world(self, vectors_palm: np.ndarray) -> np.ndarray:
        """Directions (..., 3) from the palm frame to the world frame (rotation only)."""
        return vectors_palm @ self._R.T

    def to_palm(self, points_world: np.ndarray) -> np.ndarray:
        """Points (..., 3) from the world frame to the palm frame."""
        return (points_world - self._t) @ self._R

    def _torch(self, q: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(q, dtype=self.kinematics.dtype).reshape(-1, N_JOINTS)

    def fingertips(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertip points (4, 3) m and outward normals (4, 3), palm frame, for ``q`` (16,)."""
        tips = self.kinematics.fingertips(self._torch(q))
        return tips.points[0].numpy(), tips.normals[0].numpy()

    def query_sdf(self, points_palm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """SDF values (N,) m and palm-frame gradients (N, 3) at palm-frame points (N, 3)."""
        values, grads = self.sdf.query(self.to_world(np.asarray(points_palm, float)))
        return np.asarray(values, float), np.asarray(grads, float) @ self._R

    def fingertip_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d(points)/dq and d(normals)/dq, each (4, 3, 16), palm frame, at ``q`` (16,)."""
        J_points, J_normals = self.kinematics.fingertip_jacobians(self._torch(q))
        return J_points[0].numpy(), J_normals[0].numpy()

    def iterate(self, x: np.ndarray) -> Iterate:
        """Evaluate FK and the SDF at x (28,)."""
        return self.iterates(np.asarray(x, dtype=np.float64).reshape(1, N_VARS))[0]

    def iterates(self, X: np.ndarray) -> list[Iterate]:
        """Evaluate FK and the SDF at the rows of X (K, 28), in one batched call each."""
        X = np.array(X, dtype=np.float64).reshape(-1, N_VARS)
        K = len(X)
        tips = self.kinematics.fingertips(self._torch(X[:, :N_JOINTS]))
        points, normals = tips.points.numpy(), tips.normals.numpy()
        values, grads = self.query_sdf(X[:, N_JOINTS:].reshape(K * N_FINGERS, 3))
        values = values.reshape(K, N_FINGERS)
        grads = grads.reshape(K, N_FINGERS, 3)
        return [Iterate(X[k], points[k], normals[k], values[k], grads[k]) for k in range(K)]

    def _angle_terms(self, it: Iterate):
        v = it.p - it.tips
        gap = np.linalg.norm(v, axis=1)
        live = gap > _ZERO_GAP
        u = np.where(live[:, None], v / np.where(live, gap, 1.0)[:, None], 0.0)
        cos = np.sum(it.normals * u, axis=1)
        g, dg = _fade(gap, self.angle_fade)
        return v, gap, live, u, cos, g, dg

    def residual_of(self, it: Iterate, alpha: float) -> np.ndarray:
        """Residual vector (20,) at an evaluated iterate, alignment weight ``alpha`` (m^2)."""
        r = np.empty(N_RESIDUALS)
        r[SDF_ROWS] = it.sdf
        r[GAP_ROWS] = (it.tips - it.p).reshape(-1)
        _, _, live, _, cos, g, _ = self._angle_terms(it)
        r[ANGLE_ROWS] = np.where(live, math.sqrt(alpha) * g * (1.0 - cos), 0.0)
        return r

    def jacobian_of(self, it: Iterate, alpha: float) -> np.ndarray:
        """Jacobian (20, 28) of the residual at an evaluated iterate, w.r.t. x = [q, p]."""
        J_points, J_normals = self.fingertip_jacobians(it.q)
        J = np.zeros((N_RESIDUALS, N_VARS))
        _, gap, live, u, cos, g, dg = self._angle_terms(it)
        w = math.sqrt(alpha)
        for i in range(N_FINGERS):
            cols_p = slice(N_JOINTS + 3 * i, N_JOINTS + 3 * i + 3)
            rows_gap = slice(N_FINGERS + 3 * i, N_FINGERS + 3 * i + 3)
            J[i, cols_p] = it.sdf_grad[i]
            J[rows_gap, :N_JOINTS] = J_points[i]
            J[rows_gap, cols_p] = -np.eye(3)
            if not live[i] or w == 0.0:
                continue
            # h = g(|v|) (1 - n.u), v = p - phi(q), u = v/|v|; d(n.u)/dv = (n - (n.u) u)/|v|
            dcos_dv = (it.normals[i] - cos[i] * u[i]) / gap[i]
            dh_dv = (1.0 - cos[i]) * dg[i] * u[i] - g[i] * dcos_dv
            dh_dn = -g[i] * u[i]
            row = 4 * N_FINGERS + i
            J[row, :N_JOINTS] = w * (-dh_dv @ J_points[i] + dh_dn @ J_normals[i])
            J[row, cols_p] = w * dh_dv
        return J

    def residual(self, x: np.ndarray, alpha: float) -> np.ndarray:
        """Residual vector (20,) at x (28,) = [q (16,) rad, p (4 x 3) m]."""
        return self.residual_of(self.iterate(x), alpha)

    def jacobian(self, x: np.ndarray, alpha: float) -> np.ndarray:
        """Jacobian (20, 28) of :meth:`residual` at x (28,)."""
        return self.jacobian_of(self.iterate(x), alpha)
