"""In-contact grasp synthesis (paper §IV-B, Eq. 5): Gauss-Newton on the 16 hand joints.

With the palm fixed at ``T_world_palm``, the solver minimises over the hand joints ``q`` (16,)
and one auxiliary point ``p_i`` (3,) per finger (index, middle, ring, thumb)

    f(q, p) = sum_i SDF(p_i)^2 + |phi_p^i(q) - p_i|^2 + alpha (1 - cos theta_i)^2

where ``phi_p^i(q)`` is the BioTac central surface point in the world frame and ``theta_i`` the
angle between the fingertip's outward normal ``n_i(q)`` and the approach vector
``v_i = p_i - phi_p^i(q)``. Each ``p_i`` starts halfway between fingertip ``i`` and its closest
point on the surface; ``alpha = 1 / j^2`` at iteration ``j`` (``alpha = 0`` for data collection,
paper §V-A). Distances are in metres, so alpha carries units of m^2 (``alpha_scale``).

Gauss-Newton runs on the stacked residual (20,) = [SDF(p_i) (4), phi_p^i(q) - p_i (4 x 3),
sqrt(alpha) (1 - cos theta_i) (4)] over x = [q (16), p (4 x 3)] (28,), with

- Levenberg-Marquardt damping ``lambda diag(J^T J)``, lambda adapted from the gain ratio of
  each step (and raised when a line search fails);
- joint bounds by an active set (joints at a bound whose descent direction points out of the
  box are frozen for the step) and projection of every trial point onto [lower, upper];
- a backtracking Armijo line search with one step length per finger (Eq. 5 is a sum of
  per-finger terms), all step lengths evaluated in one batched FK call;
- the line search projected out of self-collision
  (:class:`~stages.robot.self_collision.HandSelfCollision`): when the chosen point collides,
  the hand's clearance is linearised there (finite differences over the colliding fingers'
  joints) and added as a cut ``c(q) >= margin`` to the step's least-squares problem, which is
  solved again (the fingers a cut couples then share a step length); after ``max_cuts`` cuts
  the colliding fingers' steps are shrunk towards the current, collision-free iterate;
- stopping rules: contact tolerance (converged); step below ``step_tol``, relative decrease
  below ``stall_rtol`` over ``stall_window`` iterations, no acceptable step, ``max_iters``
  (stalled).

Because ``cos theta`` is undefined at zero gap (``v_i = 0``, which is where a converged solution
sits), the alignment residual is faded out over the last ``angle_fade`` metres of the gap by the
smooth factor ``|v|^2 / (|v|^2 + angle_fade^2)``; beyond a few ``angle_fade`` it is Eq. 5 as
written. Set ``angle_fade = 0`` for the bare term.

Every ``q`` a solve returns (converged or stalled) is within the joint limits and, with
``check_self_collision`` (default), free of self-collision. An expected failure (a start in
self-collision, non-finite joints, a stalled solve) is a :class:`ContactResult` with a status;
bad input (wrong shapes, an invalid transform or options) raises
:class:`~stages.errors.InputError`.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Literal

import numpy as np
import torch
import trimesh

from stages.errors import InputError
from stages.planning.sdf import MeshSDF, SignedDistance, as_rigid_transform
from stages.robot.description import FINGERS
from stages.robot.kinematics import HandKinematics
from stages.robot.self_collision import HandSelfCollision, SelfCollision

log = logging.getLogger(__name__)

N_FINGERS = 4
N_JOINTS = 16
N_VARS = N_JOINTS + 3 * N_FINGERS
"""Decision variables: 16 hand joints (rad) and 4 auxiliary points (m)."""
N_RESIDUALS = 5 * N_FINGERS
"""Residuals: 4 SDF values, 4 x 3 gap components, 4 alignment terms."""
_SDF_ROWS = slice(0, N_FINGERS)
_GAP_ROWS = slice(N_FINGERS, 4 * N_FINGERS)
_ANGLE_ROWS = slice(4 * N_FINGERS, 5 * N_FINGERS)
_ZERO_GAP = 1e-12
"""m; below this gap the alignment residual and its Jacobian are zero."""


class ContactStatus(StrEnum):
    """Outcome of a contact solve."""

    CONVERGED = "converged"
    """Every auxiliary point on the surface and every fingertip on its point, within tolerance."""
    STALLED = "stalled"
    """No further progress (step or decrease too small, line search failed, max iterations)."""
    INFEASIBLE = "infeasible"
    """The start cannot be used (non-finite, outside the joint limits, in self-collision)."""


@dataclass(frozen=True)
class ContactOptions:
    """Settings of the contact solver; defaults follow paper §IV-B where it gives them."""

    max_iters: int = 60
    """Gauss-Newton iterations at most."""
    alpha: Literal["inverse_square", "zero"] = "inverse_square"
    """Schedule of the alignment weight: ``alpha_scale / j^2`` at iteration j = 1, 2, ...
    (paper §IV-B), or 0 (data collection, paper §V-A)."""
    alpha_scale: float = 1.0
    """Numerator of the alpha schedule (1 in the paper; alpha has units of m^2 here)."""
    contact_tol: float = 2.5e-4
    """m; converged when every |SDF(p_i)| and every |phi_p^i(q) - p_i| is below this."""
    step_tol: float = 1e-8
    """Stalled when the accepted step's largest component (rad or m) is below this."""
    stall_window: int = 5
    """Iterations over which the relative decrease of the objective is summed."""
    stall_rtol: float = 1e-3
    """Stalled when the relative decrease over ``stall_window`` iterations is below this."""
    damping: float = 1e-4
    """Initial Levenberg-Marquardt damping lambda of ``(J^T J + lambda D) dx = -J^T r``,
    ``D = diag(J^T J)`` (Marquardt's scaling: joints in rad and points in m are damped alike)."""
    min_damping: float = 1e-7
    """Floor of lambda; lambda shrinks after well-predicted steps, grows after poor ones."""
    damping_growth: float = 10.0
    """Factor on lambda after a poorly predicted step or a failed line search."""
    max_retries: int = 3
    """Step recomputations with more damping per iteration, after a failed line search."""
    max_cuts: int = 3
    """Self-collision cuts per iteration (see :meth:`ContactSolver._step`)."""
    armijo: float = 1e-4
    """Sufficient-decrease constant of the line search."""
    backtrack: float = 0.5
    """Step shrink factor of the line search."""
    max_backtracks: int = 10
    """Trial steps per line search."""
    max_joint_step: float = 0.3
    """rad; a Gauss-Newton step is scaled down so no joint moves more than this."""
    max_point_step: float = 0.03
    """m; ... and no auxiliary point moves more than this."""
    angle_fade: float = 2e-3
    """m; gap over which the alignment residual fades out (see the module docstring)."""
    clearance_margin: float = 5e-4
    """m; clearance the projected step aims to keep between the hand's links."""
    clearance_step: float = 1e-3
    """rad; finite-difference step of the clearance gradient."""
    check_self_collision: bool = True
    """Project the line search out of self-collision (paper); False skips the checks."""
    clamp_start: bool = True
    """Clamp a start outside the joint limits onto them; False reports it infeasible."""

    def alpha_at(self, j: int) -> float:
        """The alignment weight at iteration ``j`` (1-based)."""
        if self.alpha == "zero":
            return 0.0
        return self.alpha_scale / float(j * j)

    def validate(self) -> ContactOptions:
        """Return self, or raise :class:`InputError` for an option out of range."""
        if self.alpha not in ("inverse_square", "zero"):
            raise InputError(f"unknown alpha schedule {self.alpha!r}")
        positive = {
            "max_iters": self.max_iters,
            "contact_tol": self.contact_tol,
            "max_backtracks": self.max_backtracks,
            "max_joint_step": self.max_joint_step,
            "max_point_step": self.max_point_step,
            "stall_window": self.stall_window,
            "damping_growth": self.damping_growth - 1.0,
        }
        for name, value in positive.items():
            if not value > 0:
                raise InputError(f"contact option {name} must be positive, got {value}")
        if not 0.0 < self.backtrack < 1.0:
            raise InputError(f"contact option backtrack must be in (0, 1), got {self.backtrack}")
        non_negative = (
            self.damping,
            self.min_damping,
            self.alpha_scale,
            self.angle_fade,
            self.step_tol,
            self.stall_rtol,
            self.armijo,
            self.max_retries,
            self.max_cuts,
            self.clearance_margin,
        )
        if min(non_negative) < 0 or not self.clearance_step > 0:
            raise InputError("contact options: tolerances, damping and counts must be >= 0")
        return self


@dataclass(frozen=True)
class ContactResult:
    """A contact solve, world frame. Fingers in order index, middle, ring, thumb.

    ``residual`` is the root of the alpha-free part of Eq. 5,
    ``sqrt(sum_i SDF(p_i)^2 + |phi_p^i(q) - p_i|^2)`` (m). ``objective_history`` (iterations + 1,)
    holds f at each iterate under the alpha of the step taken from it (the last entry under the
    last alpha), which the line search makes non-increasing; ``contact_history`` the same
    iterates' alpha-free part.
    """

    q: np.ndarray
    """(16,) rad, hand joints."""
    points: np.ndarray
    """(4, 3) m, auxiliary points p_i."""
    fingertip_points: np.ndarray
    """(4, 3) m, phi_p^i(q)."""
    fingertip_normals: np.ndarray
    """(4, 3) outward BioTac normals n_i(q)."""
    sdf_at_fingertips: np.ndarray
    """(4,) m, SDF(phi_p^i(q))."""
    residual: float
    iterations: int
    status: ContactStatus
    message: str = ""
    objective_history: np.ndarray = field(default_factory=lambda: np.zeros(0))
    contact_history: np.ndarray = field(default_factory=lambda: np.zeros(0))
    solve_time: float = 0.0
    """s, wall time of the solve."""

    def in_contact(self, tol: float = 2e-3) -> np.ndarray:
        """(4,) bool: fingertip within ``tol`` m of the surface."""
        return np.abs(self.sdf_at_fingertips) <= tol

    def as_dict(self) -> dict:
        """JSON-ready summary (lists and plain numbers; m, rad)."""
        return {
            "q": self.q.tolist(),
            "points": self.points.tolist(),
            "fingertip_points": self.fingertip_points.tolist(),
            "fingertip_normals": self.fingertip_normals.tolist(),
            "sdf_at_fingertips": self.sdf_at_fingertips.tolist(),
            "residual": float(self.residual),
            "iterations": int(self.iterations),
            "status": str(self.status),
            "message": self.message,
            "solve_time": float(self.solve_time),
        }


@dataclass(frozen=True)
class _Iterate:
    """One point x = [q, p] with what the residual needs: fingertip points and normals (4, 3)
    world, SDF values (4,) and gradients (4, 3) at the auxiliary points."""

    x: np.ndarray
    tips: np.ndarray
    normals: np.ndarray
    sdf: np.ndarray
    sdf_grad: np.ndarray

    @property
    def q(self) -> np.ndarray:
        return self.x[:N_JOINTS]

    @property
    def p(self) -> np.ndarray:
        return self.x[N_JOINTS:].reshape(N_FINGERS, 3)


def pack(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """x (28,) from joints ``q`` (16,) and auxiliary points ``p`` (4, 3)."""
    return np.concatenate([np.asarray(q, float).reshape(N_JOINTS), np.asarray(p).reshape(-1)])


def _fade(gap: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Fade factor g(|v|) = |v|^2 / (|v|^2 + eps^2) and its derivative, per finger."""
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
        angle_fade: m, see :class:`ContactOptions`.
    """

    def __init__(
        self,
        kinematics: HandKinematics,
        sdf: SignedDistance,
        T_world_palm: np.ndarray,
        angle_fade: float = ContactOptions.angle_fade,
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
        """d(points)/dq and d(normals)/dq, each (4, 3, 16), palm frame."""
        J_points, J_normals = self.kinematics.fingertip_jacobians(self._torch(q))
        return J_points[0].numpy(), J_normals[0].numpy()

    def iterate(self, x: np.ndarray) -> _Iterate:
        """Evaluate FK and the SDF at x (28,)."""
        return self.iterates(np.asarray(x, dtype=np.float64).reshape(1, N_VARS))[0]

    def iterates(self, X: np.ndarray) -> list[_Iterate]:
        """Evaluate FK and the SDF at the rows of X (K, 28), in one batched call each."""
        X = np.array(X, dtype=np.float64).reshape(-1, N_VARS)
        K = len(X)
        tips = self.kinematics.fingertips(self._torch(X[:, :N_JOINTS]))
        points, normals = tips.points.numpy(), tips.normals.numpy()
        values, grads = self.query_sdf(X[:, N_JOINTS:].reshape(K * N_FINGERS, 3))
        values = values.reshape(K, N_FINGERS)
        grads = grads.reshape(K, N_FINGERS, 3)
        return [_Iterate(X[k], points[k], normals[k], values[k], grads[k]) for k in range(K)]

    def _angle_terms(self, it: _Iterate):
        v = it.p - it.tips
        gap = np.linalg.norm(v, axis=1)
        live = gap > _ZERO_GAP
        u = np.where(live[:, None], v / np.where(live, gap, 1.0)[:, None], 0.0)
        cos = np.sum(it.normals * u, axis=1)
        g, dg = _fade(gap, self.angle_fade)
        return v, gap, live, u, cos, g, dg

    def residual_of(self, it: _Iterate, alpha: float) -> np.ndarray:
        """Residual vector (20,) at an evaluated iterate."""
        r = np.empty(N_RESIDUALS)
        r[_SDF_ROWS] = it.sdf
        r[_GAP_ROWS] = (it.tips - it.p).reshape(-1)
        _, _, live, _, cos, g, _ = self._angle_terms(it)
        r[_ANGLE_ROWS] = np.where(live, math.sqrt(alpha) * g * (1.0 - cos), 0.0)
        return r

    def jacobian_of(self, it: _Iterate, alpha: float) -> np.ndarray:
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


def gauss_newton_step(
    J: np.ndarray,
    r: np.ndarray,
    damping: float = 0.0,
    free: np.ndarray | None = None,
    constraints: tuple[np.ndarray, np.ndarray] | None = None,
    scaled: bool = False,
) -> np.ndarray:
    """Damped Gauss-Newton step on the free variables.

    Minimises ``|J dx + r|^2 + damping dx^T D dx`` over ``dx`` (n,) with the variables not in
    ``free`` (n,) bool held at 0, subject to linear constraints ``A dx >= b`` when
    ``constraints = (A (k, n), b (k,))`` is given (a small active-set loop); without
    constraints this is ``(J^T J + damping D) dx = -J^T r``. ``D`` is the identity, or
    ``diag(J^T J)`` (floored at 1e-12) when ``scaled``. ``J`` (m, n), ``r`` (m,).
    """
    n = J.shape[1]
    free = np.ones(n, dtype=bool) if free is None else np.asarray(free, dtype=bool)
    dx = np.zeros(n)
    if not free.any():
        return dx
    Jf = J[:, free]
    H = Jf.T @ Jf
    D = np.maximum(np.diag(H), 1e-12) if scaled else np.ones(Jf.shape[1])
    H = H + damping * np.diag(D)
    g = Jf.T @ r
    if constraints is None or len(constraints[1]) == 0:
        dx[free] = _solve(H, -g)
        return dx
    A, b = np.asarray(constraints[0])[:, free], np.asarray(constraints[1], dtype=float)
    active: list[int] = []
    step = _solve(H, -g)
    for _ in range(2 * len(b) + 1):
        violation = b - A @ step
        violation[active] = 0.0
        worst = int(np.argmax(violation))
        if violation[worst] <= 1e-12:
            break
        active.append(worst)
        while active:
            Aw = A[active]
            k = len(active)
            kkt = np.block([[H, -Aw.T], [Aw, np.zeros((k, k))]])
            sol = _solve(kkt, np.concatenate([-g, b[active]]))
            step, mu = sol[: len(g)], sol[len(g) :]
            if np.all(mu >= -1e-12):
                break
            active.pop(int(np.argmin(mu)))  # a constraint that pulls the wrong way is not active
    dx[free] = step
    return dx


def _solve(H: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(H, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(H, rhs, rcond=None)[0]


def _finger_of(link: str) -> int | None:
    for i, name in enumerate(FINGERS):
        if link.startswith(name + "_"):
            return i
    return None


@dataclass
class _Search:
    """Outcome of one line search: the accepted iterate (or None), its objective, and the first
    trial that decreased the objective but put the hand in self-collision (joints, check)."""

    accepted: _Iterate | None
    f: float
    colliding_q: np.ndarray | None = None
    collision: SelfCollision | None = None


class ContactSolver:
    """Gauss-Newton solver of Eq. 5 (see the module docstring). Holds the hand model and a
    self-collision checker with its own PyBullet client: reuse one solver for many solves, and
    close it (or use it as a context manager) when done.

    Args:
        options: solver settings.
        kinematics: a :class:`HandKinematics` to share; built when None.
        self_collision: a :class:`HandSelfCollision` to share (not closed by this solver);
            built lazily when None and ``options.check_self_collision``.
    """

    def __init__(
        self,
        options: ContactOptions | None = None,
        kinematics: HandKinematics | None = None,
        self_collision: HandSelfCollision | None = None,
    ):
        self.options = (options or ContactOptions()).validate()
        self.kinematics = kinematics or shared_kinematics()
        self._lower = self.kinematics.lower.numpy().astype(np.float64)
        self._upper = self.kinematics.upper.numpy().astype(np.float64)
        self._collision = self_collision
        self._owns_collision = False

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Hand joint limits ``(lower (16,), upper (16,))``, rad."""
        return self._lower.copy(), self._upper.copy()

    @property
    def self_collision(self) -> HandSelfCollision:
        """The self-collision checker (built on first use when none was given)."""
        if self._collision is None:
            self._collision = HandSelfCollision()
            self._owns_collision = True
        return self._collision

    def close(self) -> None:
        """Disconnect the self-collision client if this solver made it."""
        if self._owns_collision and self._collision is not None:
            self._collision.close()
        self._collision = None
        self._owns_collision = False

    def __enter__(self) -> ContactSolver:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------------------------------

    def solve(
        self,
        q0: np.ndarray,
        T_world_palm: np.ndarray,
        sdf: SignedDistance,
        options: ContactOptions | None = None,
    ) -> ContactResult:
        """Solve Eq. 5 from hand joints ``q0`` (16,) rad with the palm at ``T_world_palm``
        (4, 4) world, against ``sdf`` (world frame). ``options`` overrides the solver's own.

        Returns a :class:`ContactResult`; raises :class:`InputError` only for malformed input.
        """
        start = time.perf_counter()
        opts = self.options if options is None else options.validate()
        q0 = np.asarray(q0, dtype=np.float64)
        if q0.shape != (N_JOINTS,):
            raise InputError(f"q0 must have shape (16,), got {q0.shape}")
        if not callable(getattr(sdf, "query", None)):
            raise InputError(f"sdf must have a query(points) method, got {type(sdf).__name__}")
        objective = ContactObjective(self.kinematics, sdf, T_world_palm, opts.angle_fade)

        def infeasible(q: np.ndarray, message: str) -> ContactResult:
            log.info("contact solve infeasible: %s", message)
            nan = np.full((N_FINGERS, 3), np.nan)
            tips, normals, values = nan, nan, np.full(N_FINGERS, np.nan)
            if np.all(np.isfinite(q)):
                tips_palm, normals_palm = objective.fingertips(q)
                tips, normals = (
                    objective.to_world(tips_palm),
                    objective.directions_to_world(normals_palm),
                )
                values = objective.query_sdf(tips_palm)[0]
            return ContactResult(
                q.copy(),
                tips.copy(),
                tips,
                normals,
                values,
                math.nan,
                0,
                ContactStatus.INFEASIBLE,
                message,
                solve_time=time.perf_counter() - start,
            )

        if not np.all(np.isfinite(q0)):
            return infeasible(q0, "start joints are not finite")
        q = np.clip(q0, self._lower, self._upper)
        if np.any(q != q0):
            if not opts.clamp_start:
                return infeasible(q0, "start joints are outside the joint limits")
            log.debug("start clamped onto the joint limits by up to %.3g rad", np.abs(q - q0).max())
        if opts.check_self_collision:
            collision = self.self_collision.check(q)
            if not collision.free:
                return infeasible(q, f"start is in self-collision: {list(collision.pairs)}")
        tips, _ = objective.fingertips(q)
        values, grads = objective.query_sdf(tips)
        if not (np.all(np.isfinite(values)) and np.all(np.isfinite(grads))):
            return infeasible(q, "SDF is not finite at the start fingertips")
        # halfway to the closest surface point (exact for a true SDF, whose gradient is unit)
        unit = grads / np.maximum(np.linalg.norm(grads, axis=1, keepdims=True), 1e-12)
        p0 = tips - 0.5 * values[:, None] * unit
        it = objective.iterate(pack(q, p0))
        if not (np.all(np.isfinite(it.sdf)) and np.all(np.isfinite(it.sdf_grad))):
            return infeasible(q, "SDF is not finite at the start auxiliary points")
        return self._iterate(objective, it, opts, start)

    def _converged(self, it: _Iterate, tol: float) -> bool:
        gaps = np.linalg.norm(it.tips - it.p, axis=1)
        return bool(np.abs(it.sdf).max() <= tol and gaps.max() <= tol)

    def _iterate(
        self, objective: ContactObjective, it: _Iterate, opts: ContactOptions, start: float
    ) -> ContactResult:
        objective_hist: list[float] = []
        contact_hist: list[float] = []
        decreases: list[float] = []
        pending: tuple[ContactStatus, str] | None = None
        damping = opts.damping
        j = 0  # accepted steps
        while True:
            alpha = opts.alpha_at(j + 1)
            r = objective.residual_of(it, alpha)
            f = float(r @ r)
            objective_hist.append(f)
            contact_hist.append(float(r[: 4 * N_FINGERS] @ r[: 4 * N_FINGERS]))
            if self._converged(it, opts.contact_tol):
                status, message = ContactStatus.CONVERGED, "contact tolerance reached"
                break
            if pending is not None:
                status, message = pending
                break
            if j >= opts.max_iters:
                status, message = ContactStatus.STALLED, "maximum iterations reached"
                break
            J = objective.jacobian_of(it, alpha)
            search, damping = self._step(objective, it, J, r, f, alpha, damping, opts)
            if search.accepted is None:
                status, message = ContactStatus.STALLED, "line search found no acceptable step"
                break
            s = search.accepted.x - it.x
            predicted = f - float(np.sum((r + J @ s) ** 2))
            gain = (f - search.f) / predicted if predicted > 0 else 0.0
            if gain > 0.75:
                damping = max(damping / opts.damping_growth, opts.min_damping)
            elif gain < 0.25:
                damping *= opts.damping_growth
            decreases.append((f - search.f) / max(f, 1e-300))
            it, j = search.accepted, j + 1
            if np.abs(s).max() < opts.step_tol:
                pending = ContactStatus.STALLED, f"step below {opts.step_tol:g}"
            elif (
                len(decreases) >= opts.stall_window
                and sum(decreases[-opts.stall_window :]) < opts.stall_rtol
            ):
                pending = ContactStatus.STALLED, "objective no longer decreases"
        sdf_tips = objective.query_sdf(it.tips)[0]
        r0 = objective.residual_of(it, 0.0)
        result = ContactResult(
            q=it.q.copy(),
            points=objective.to_world(it.p),
            fingertip_points=objective.to_world(it.tips),
            fingertip_normals=objective.directions_to_world(it.normals),
            sdf_at_fingertips=sdf_tips,
            residual=float(np.linalg.norm(r0)),
            iterations=j,
            status=status,
            message=message,
            objective_history=np.asarray(objective_hist),
            contact_history=np.asarray(contact_hist),
            solve_time=time.perf_counter() - start,
        )
        log.debug(
            "contact solve %s after %d iterations (%s): max |SDF(tip)| %.2e m, %.3f s",
            status,
            j,
            message,
            np.abs(sdf_tips).max(),
            result.solve_time,
        )
        return result

    def _free_mask(self, it: _Iterate, grad: np.ndarray) -> np.ndarray:
        """Variables the step may move: joints off their bounds or moving inwards (the active
        set of the bound constraints); auxiliary points always."""
        q, tol = it.q, 1e-9
        g = grad[:N_JOINTS]
        at_lower = (q <= self._lower + tol) & (g > 0.0)
        at_upper = (q >= self._upper - tol) & (g < 0.0)
        free = np.ones(N_VARS, dtype=bool)
        free[:N_JOINTS] = ~(at_lower | at_upper)
        return free

    def _step(
        self,
        objective: ContactObjective,
        it: _Iterate,
        J: np.ndarray,
        r: np.ndarray,
        f: float,
        alpha: float,
        damping: float,
        opts: ContactOptions,
    ) -> tuple[_Search, float]:
        """One Gauss-Newton iteration: step, line search, and the retries after a failure.
        Returns the search and the damping it ended with.

        Self-collision projection: when a trial point that decreases the objective puts the hand
        in self-collision, the linearisation of the hand's clearance ``c`` at that point is
        added as a cut ``c(q_c) + a . (q - q_c) >= margin`` (``a`` by forward differences over
        the colliding fingers' joints) and the step is recomputed on the remaining feasible
        set, the fingers a cut couples sharing one step length; up to ``max_cuts`` cuts per
        iteration, after which trials in collision are shrunk towards the current,
        collision-free iterate. When no step is accepted, the damping grows and the step is
        tried again.
        """
        grad = J.T @ r
        free = self._free_mask(it, grad)
        cuts_A: list[np.ndarray] = []
        cuts_b: list[float] = []
        search = _Search(None, f)
        for _ in range(opts.max_retries + 1):
            while True:
                cons = (np.array(cuts_A), np.array(cuts_b)) if cuts_A else None
                dx = gauss_newton_step(J, r, damping, free, cons, scaled=True)
                cutting = len(cuts_A) < opts.max_cuts
                # with the cuts used up, fingers shrink their steps one by one again
                group = _finger_groups(cuts_A) if cutting else np.arange(N_FINGERS)
                dx = _cap_steps(dx, group, opts.max_joint_step, opts.max_point_step)
                search = self._line_search(objective, it, dx, grad, alpha, group, opts, cutting)
                if search.accepted is not None or search.colliding_q is None or not cutting:
                    break
                cut = self._clearance_cut(it.q, search.colliding_q, search.collision, opts)
                if cut is None:
                    break
                cuts_A.append(cut[0])
                cuts_b.append(cut[1])
            if search.accepted is not None:
                return search, damping
            damping *= opts.damping_growth
        return search, damping

    def _clearance_cut(
        self, q: np.ndarray, q_c: np.ndarray, collision: SelfCollision, opts: ContactOptions
    ) -> tuple[np.ndarray, float] | None:
        """Linearised clearance at a colliding trial ``q_c`` as a cut ``a . dx >= b`` on the step
        ``dx`` (28,) from ``q``: ``c(q_c) + a . (q + dq - q_c) >= margin``, with ``a`` the
        forward-difference gradient of the smallest pair distance over the joints of the
        fingers in collision. None when no finger is involved or the gradient vanishes."""
        fingers = sorted({f for pair in collision.pairs for f in map(_finger_of, pair)} - {None})
        if not fingers:
            return None
        checker = self.self_collision
        c0 = collision.min_distance
        a = np.zeros(N_VARS)
        h = opts.clearance_step
        for finger in fingers:
            for k in range(4 * finger, 4 * finger + 4):
                qk = q_c.copy()
                qk[k] = qk[k] + h if qk[k] + h <= self._upper[k] else qk[k] - h
                a[k] = (checker.check(qk).min_distance - c0) / (qk[k] - q_c[k])
        if not np.any(a):
            return None
        return a, opts.clearance_margin - c0 + float(a[:N_JOINTS] @ (q_c - q))

    def _line_search(
        self,
        objective: ContactObjective,
        it: _Iterate,
        dx: np.ndarray,
        grad: np.ndarray,
        alpha: float,
        group: np.ndarray,
        opts: ContactOptions,
        stop_on_collision: bool = False,
    ) -> _Search:
        """Backtracking Armijo search along the box-projected path, one step length per group
        of fingers (``group`` (4,) int labels; a finger alone unless a cut couples it).

        Eq. 5 is a sum over fingers of terms in that finger's joints and point only, so each
        group backtracks on its own terms (Armijo per group implies Armijo for the sum); a
        group without an acceptable step stays put. All step lengths ``backtrack^k`` are
        evaluated in one batch. The combined point is then checked for self-collision: a
        collision ends the search (``stop_on_collision``, to cut it away) or the groups
        involved take their next shorter acceptable step until the hand is collision-free
        (the current iterate is, so this ends).
        """
        K = opts.max_backtracks
        t = opts.backtrack ** np.arange(K)
        X = it.x + t[:, None] * dx
        X[:, :N_JOINTS] = np.clip(X[:, :N_JOINTS], self._lower, self._upper)
        trials = objective.iterates(X)
        per_finger = np.array(
            [_finger_objectives(objective.residual_of(tr, alpha)) for tr in trials]
        )
        slopes = np.array([2.0 * _finger_sums(grad * (x - it.x)) for x in X])  # (K, 4)
        labels, index = np.unique(group, return_inverse=True)
        f0 = _finger_objectives(objective.residual_of(it, alpha))
        # acceptable[k, g]: step length t[k] satisfies Armijo for group g
        acceptable = np.zeros((K, len(labels)), dtype=bool)
        moves = np.zeros((K, len(labels)), dtype=bool)
        for g in range(len(labels)):
            members = index == g
            f_g, s_g = per_finger[:, members].sum(axis=1), slopes[:, members].sum(axis=1)
            acceptable[:, g] = np.isfinite(f_g) & (
                f_g <= f0[members].sum() + opts.armijo * np.minimum(s_g, 0.0)
            )
            moves[:, g] = s_g < 0.0
        acceptable &= moves  # a group whose step does not descend stays put

        def next_level(g: int, after: int) -> int:
            found = np.flatnonzero(acceptable[after + 1 :, g])
            return int(after + 1 + found[0]) if len(found) else -1

        level = np.array([next_level(g, -1) for g in range(len(labels))])

        def combine() -> tuple[_Iterate, float]:
            """The point whose finger i sits at its group's chosen level (current if none)."""
            x, tips, normals = it.x.copy(), it.tips.copy(), it.normals.copy()
            sdf, sdf_grad, f = it.sdf.copy(), it.sdf_grad.copy(), 0.0
            for i in range(N_FINGERS):
                k = level[index[i]]
                if k < 0:
                    f += f0[i]
                    continue
                tr, cols = trials[k], _finger_columns(i)
                x[cols] = tr.x[cols]
                tips[i], normals[i] = tr.tips[i], tr.normals[i]
                sdf[i], sdf_grad[i] = tr.sdf[i], tr.sdf_grad[i]
                f += per_finger[k, i]
            return _Iterate(x, tips, normals, sdf, sdf_grad), f

        if np.all(level < 0):
            return _Search(None, float(f0.sum()))
        trial, f_t = combine()
        if not opts.check_self_collision:
            return _Search(trial, f_t)
        first: tuple[np.ndarray, SelfCollision] | None = None
        while np.any(level >= 0):
            collision = self.self_collision.check(trial.q)
            if collision.free:
                return _Search(trial, f_t)
            if first is None:
                first = (trial.q.copy(), collision)
                if stop_on_collision:
                    break
            fingers = {f for pair in collision.pairs for f in map(_finger_of, pair)} - {None}
            involved = {int(index[f]) for f in fingers}
            for g in involved or range(len(labels)):
                if level[g] >= 0:
                    level[g] = next_level(g, level[g])
            trial, f_t = combine()
        if first is None:
            return _Search(None, float(f0.sum()))
        return _Search(None, float(f0.sum()), first[0], first[1])


def _finger_columns(i: int) -> np.ndarray:
    """Indices into x (28,) of finger i's four joints and its auxiliary point."""
    return np.r_[4 * i : 4 * i + 4, N_JOINTS + 3 * i : N_JOINTS + 3 * i + 3]


def _finger_objectives(r: np.ndarray) -> np.ndarray:
    """Per-finger share (4,) of |r|^2 for a residual vector r (20,)."""
    gap = r[_GAP_ROWS].reshape(N_FINGERS, 3)
    return r[_SDF_ROWS] ** 2 + np.sum(gap * gap, axis=1) + r[_ANGLE_ROWS] ** 2


def _finger_sums(v: np.ndarray) -> np.ndarray:
    """Per-finger sums (4,) of a per-variable vector v (28,): 4 joints + 3 point coordinates."""
    q = v[:N_JOINTS].reshape(N_FINGERS, 4).sum(axis=1)
    return q + v[N_JOINTS:].reshape(N_FINGERS, 3).sum(axis=1)


def _expand(t: np.ndarray) -> np.ndarray:
    """Per-variable vector (28,) from per-finger values t (4,)."""
    return np.concatenate([np.repeat(t, 4), np.repeat(t, 3)])


def _finger_groups(cuts: list[np.ndarray]) -> np.ndarray:
    """Group labels (4,) of the fingers: fingers whose joints share a cut are one group."""
    group = np.arange(N_FINGERS)
    for a in cuts:
        fingers = np.flatnonzero(np.abs(a[:N_JOINTS]).reshape(N_FINGERS, 4).sum(axis=1) > 0)
        if len(fingers) > 1:
            merged = np.isin(group, group[fingers])
            group[merged] = group[fingers].min()
    return group


def _cap_steps(dx: np.ndarray, group: np.ndarray, max_joint: float, max_point: float) -> np.ndarray:
    """Scale each finger group's block of ``dx`` (28,) so no joint moves more than ``max_joint``
    rad and no auxiliary point more than ``max_point`` m."""
    dq = np.abs(dx[:N_JOINTS]).reshape(N_FINGERS, 4).max(axis=1)
    dp = np.abs(dx[N_JOINTS:]).reshape(N_FINGERS, 3).max(axis=1)
    scale = np.minimum(
        1.0, np.minimum(max_joint / np.maximum(dq, 1e-300), max_point / np.maximum(dp, 1e-300))
    )
    for label in np.unique(group):
        scale[group == label] = scale[group == label].min()
    return dx * _expand(scale)


@functools.cache
def shared_kinematics() -> HandKinematics:
    """One hand model per process, shared by solvers built without one (it is read-only)."""
    return HandKinematics()


def solve_contact(
    q0: np.ndarray,
    T_world_palm: np.ndarray,
    sdf: SignedDistance,
    options: ContactOptions | None = None,
    *,
    solver: ContactSolver | None = None,
    self_collision: HandSelfCollision | None = None,
) -> ContactResult:
    """Solve Eq. 5 once: hand joints ``q0`` (16,) rad, palm pose ``T_world_palm`` (4, 4) world,
    ``sdf`` a :class:`SignedDistance` in the world frame.

    Pass a ``solver`` to reuse its hand model and self-collision client across calls, or a
    ``self_collision`` checker to share (not closed here).
    """
    if solver is not None:
        return solver.solve(q0, T_world_palm, sdf, options)
    with ContactSolver(options, shared_kinematics(), self_collision) as own:
        return own.solve(q0, T_world_palm, sdf)


def solve_on_mesh(
    mesh: trimesh.Trimesh,
    T_world_palm: np.ndarray,
    q0: np.ndarray,
    T_world_mesh: np.ndarray | None = None,
    options: ContactOptions | None = None,
    *,
    solver: ContactSolver | None = None,
    self_collision: HandSelfCollision | None = None,
) -> ContactResult:
    """Close the hand on a mesh: Eq. 5 against the exact :class:`MeshSDF` of ``mesh`` posed at
    ``T_world_mesh`` (4, 4; identity when None), palm at ``T_world_palm`` (4, 4), from hand
    joints ``q0`` (16,) rad. ``solver`` / ``self_collision`` as in :func:`solve_contact`."""
    sdf = MeshSDF(mesh, T_world_mesh)
    return solve_contact(
        q0, T_world_palm, sdf, options, solver=solver, self_collision=self_collision
    )
