"""Bounded, inequality-constrained, damped Gauss-Newton (Levenberg-Marquardt) least squares.

Minimises ``f(x) = |r(x)|^2`` over x (n,) for a residual r (m,) with Jacobian J (m, n):

- :func:`gauss_newton_step`: the damped step ``min |J dx + r|^2 + lambda dx^T D dx`` on the
  free variables, optionally under linear inequalities ``A dx >= b`` (a small active-set loop
  for a few constraints, or the dual as non-negative least squares for many redundant ones);
- :func:`bound_free_mask` and :func:`project_trials`: box bounds by an active set (a variable at
  a bound whose descent direction points out of the box is frozen for the step) and projection
  of every trial point onto the box;
- :func:`blockwise_armijo` and :func:`next_acceptable`: a backtracking Armijo line search with
  one step length per block of variables, for objectives that are sums of per-block terms;
- :func:`gain_ratio` and :func:`adapt_damping`: Levenberg-Marquardt damping adapted from the
  ratio of actual to predicted decrease;
- :func:`levenberg_marquardt`: the outer loop (stopping rules: convergence, small step, stalled
  relative decrease, no acceptable step, iteration cap) around a problem's own step, and
  :func:`solve_bounded`, a complete solver for a residual function on a box with optional
  linear inequalities on x.

Nothing here knows what the variables mean; the contact solver
(:mod:`stages.planning.contact`) is built from these parts.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Generic, Literal, Protocol, TypeVar

import numpy as np
from scipy.linalg import cho_factor, solve_triangular
from scipy.optimize import nnls

from stages.errors import InputError


def gauss_newton_step(
    J: np.ndarray,
    r: np.ndarray,
    damping: float = 0.0,
    free: np.ndarray | None = None,
    constraints: tuple[np.ndarray, np.ndarray] | None = None,
    scaled: bool = False,
    method: Literal["active_set", "dual"] = "active_set",
) -> np.ndarray:
    """Damped Gauss-Newton step on the free variables.

    Minimises ``|J dx + r|^2 + damping dx^T D dx`` over ``dx`` (n,) with the variables not in
    ``free`` (n,) bool held at 0, subject to linear constraints ``A dx >= b`` when
    ``constraints = (A (k, n), b (k,))`` is given; without constraints this is
    ``(J^T J + damping D) dx = -J^T r``. ``D`` is the identity, or ``diag(J^T J)`` (floored at
    1e-12) when ``scaled``. ``J`` (m, n), ``r`` (m,).

    ``method`` picks the constrained solver: ``"active_set"`` adds the worst violated
    constraint at a time (fine for a few cuts), ``"dual"`` solves the problem as a
    least-distance program by non-negative least squares (:func:`least_distance_step`),
    which is exact and fast for hundreds of linearly dependent constraints (points on one
    rigid link); it falls back to the active set where the dual finds no feasible step.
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
    if method == "dual":
        step = least_distance_step(H, g, A, b)
        if step is not None:
            dx[free] = step
            return dx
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


def least_distance_step(
    H: np.ndarray, g: np.ndarray, A: np.ndarray, b: np.ndarray
) -> np.ndarray | None:
    """``argmin 0.5 x^T H x + g^T x`` subject to ``A x >= b``, for ``H`` (n, n) positive
    definite, ``g`` (n,), ``A`` (k, n), ``b`` (k,); None when the constraints admit no ``x``
    (or ``H`` is not positive definite).

    With ``H = L L^T`` and ``z = L^T x + L^-1 g`` this is the least-distance program
    ``min |z|`` subject to ``G z >= h``, ``G = A L^-T``, ``h = b + A H^-1 g``, solved through
    the non-negative least-squares problem ``min |E u - e|, u >= 0`` with ``E = [G^T; h^T]``
    (n + 1, k) and ``e`` the last unit vector (Lawson & Hanson, Solving Least Squares
    Problems, 1974, ch. 23): then ``z = -(E u - e)[:n] / (E u - e)[n]``. Redundant and
    linearly dependent constraints need no special care.
    """
    n = len(g)
    try:
        L, _ = cho_factor(H, lower=True)
    except np.linalg.LinAlgError:
        return None
    L = np.tril(L)
    w = solve_triangular(L, g, lower=True)  # L^-1 g
    G = solve_triangular(L, A.T, lower=True).T  # A L^-T, (k, n)
    h = b + G @ w
    E = np.vstack([G.T, h[None, :]])
    e = np.zeros(n + 1)
    e[n] = 1.0
    u, _ = nnls(E, e, maxiter=50 * (n + len(b)))
    res = E @ u - e
    if not res[n] < -1e-12:  # |res| = 0: no feasible z
        return None
    z = -res[:n] / res[n]
    return solve_triangular(L.T, z - w, lower=False)


def _solve(H: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(H, rhs)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(H, rhs, rcond=None)[0]


# ------------------------------------------------------------------------------------------
# bounds


def bound_free_mask(
    x: np.ndarray, grad: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float = 1e-9
) -> np.ndarray:
    """Active set of box bounds: (n,) bool, False for the variables of ``x`` (n,) at a bound
    (within ``tol``) whose gradient ``grad`` (n,) of f points out of the box there, so that a
    descent step would leave it. ``lower``, ``upper`` (n,)."""
    at_lower = (x <= lower + tol) & (grad > 0.0)
    at_upper = (x >= upper - tol) & (grad < 0.0)
    return ~(at_lower | at_upper)


def project_trials(
    x: np.ndarray,
    dx: np.ndarray,
    step_lengths: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    bounded: slice = slice(None),
) -> np.ndarray:
    """Trial points (K, n) ``x + t_k dx`` for the step lengths ``t`` (K,), with the variables
    ``bounded`` (a slice of the n) projected onto ``[lower, upper]``."""
    X = x + step_lengths[:, None] * dx
    X[:, bounded] = np.clip(X[:, bounded], lower, upper)
    return X


# ------------------------------------------------------------------------------------------
# line search


def backtracking_lengths(backtrack: float, count: int) -> np.ndarray:
    """Step lengths (count,) ``backtrack^k``, k = 0 .. count - 1."""
    return backtrack ** np.arange(count)


def blockwise_armijo(
    f_trials: np.ndarray,
    slopes: np.ndarray,
    f0: np.ndarray,
    group: np.ndarray,
    armijo: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Armijo sufficient decrease, tested per group of blocks.

    For an objective that is a sum of B per-block terms, with ``f_trials`` (K, B) the block
    terms at K trial points, ``slopes`` (K, B) the directional derivatives of the block terms
    towards each trial (``grad_block . (x_k - x)``, summed over the block), ``f0`` (B,) the
    block terms at the current point and ``group`` (B,) int labels (blocks sharing a label share
    a step length): returns ``index`` (B,), the group of each block as 0 .. G - 1, and
    ``acceptable`` (K, G) bool, trial k satisfies Armijo for group g and descends for it
    (a group whose step does not descend is never acceptable; it stays put). Non-finite trial
    values are not acceptable.
    """
    labels, index = np.unique(group, return_inverse=True)
    K = len(f_trials)
    acceptable = np.zeros((K, len(labels)), dtype=bool)
    moves = np.zeros((K, len(labels)), dtype=bool)
    for g in range(len(labels)):
        members = index == g
        f_g, s_g = f_trials[:, members].sum(axis=1), slopes[:, members].sum(axis=1)
        acceptable[:, g] = np.isfinite(f_g) & (
            f_g <= f0[members].sum() + armijo * np.minimum(s_g, 0.0)
        )
        moves[:, g] = s_g < 0.0
    acceptable &= moves
    return index, acceptable


def next_acceptable(acceptable: np.ndarray, g: int, after: int) -> int:
    """The first trial index after ``after`` that ``acceptable`` (K, G) accepts for group
    ``g`` (-1 to start from the longest step), or -1 if none."""
    found = np.flatnonzero(acceptable[after + 1 :, g])
    return int(after + 1 + found[0]) if len(found) else -1


def merge_coupled_blocks(n_blocks: int, couplings: Iterable[np.ndarray]) -> np.ndarray:
    """Group labels (n_blocks,) int: blocks named together in one of ``couplings`` (each an
    array of block indices, e.g. the blocks one inequality constraint involves) share a label,
    transitively; the label of a group is its smallest block index."""
    group = np.arange(n_blocks)
    for blocks in couplings:
        if len(blocks) > 1:
            merged = np.isin(group, group[blocks])
            group[merged] = group[blocks].min()
    return group


# ------------------------------------------------------------------------------------------
# damping


def gain_ratio(f: float, f_new: float, r: np.ndarray, J: np.ndarray, s: np.ndarray) -> float:
    """Actual over predicted decrease of a step ``s`` (n,) from a point with objective ``f``,
    residual ``r`` (m,) and Jacobian ``J`` (m, n) to one with objective ``f_new``; 0 when the
    linear model predicts no decrease."""
    predicted = f - float(np.sum((r + J @ s) ** 2))
    return (f - f_new) / predicted if predicted > 0 else 0.0


def adapt_damping(damping: float, gain: float, growth: float, floor: float) -> float:
    """Levenberg-Marquardt update: divide by ``growth`` (not below ``floor``) after a well
    predicted step (gain > 0.75), multiply by it after a poorly predicted one (gain < 0.25)."""
    if gain > 0.75:
        return max(damping / growth, floor)
    if gain < 0.25:
        return damping * growth
    return damping


# ------------------------------------------------------------------------------------------
# the outer loop


class Termination(StrEnum):
    """Why :func:`levenberg_marquardt` stopped."""

    CONVERGED = "converged"
    """The problem's own convergence test passed."""
    MAX_ITERS = "max_iters"
    NO_STEP = "no_step"
    """The problem's step found no acceptable point."""
    SMALL_STEP = "small_step"
    NO_DECREASE = "no_decrease"
    """The relative decrease over the stall window fell below its tolerance."""


@dataclass(frozen=True)
class GaussNewtonSettings:
    """Settings of the outer loop of :func:`levenberg_marquardt`."""

    max_iters: int = 60
    """Accepted steps at most."""
    damping: float = 1e-4
    """Initial damping lambda."""
    min_damping: float = 1e-7
    """Floor of lambda."""
    damping_growth: float = 10.0
    """Factor on lambda after a poorly predicted step (see :func:`adapt_damping`)."""
    step_tol: float = 1e-8
    """Stop when the accepted step's largest component is below this (units of x)."""
    stall_window: int = 5
    """Accepted steps over which the relative decrease of f is summed."""
    stall_rtol: float = 1e-3
    """Stop when that summed relative decrease is below this."""


class HasX(Protocol):
    @property
    def x(self) -> np.ndarray: ...


P = TypeVar("P", bound=HasX)


class LeastSquaresProblem(Protocol[P]):
    """What :func:`levenberg_marquardt` needs of a problem whose evaluated points are ``P``
    (anything with the variables as ``x`` (n,), plus whatever the problem caches there).
    ``iteration`` is the number of steps accepted so far (a problem may reweight its residual
    with it)."""

    def residual(self, point: P, iteration: int) -> np.ndarray:
        """(m,) at ``point``."""
        ...

    def jacobian(self, point: P, iteration: int) -> np.ndarray:
        """(m, n) at ``point``."""
        ...

    def converged(self, point: P) -> bool: ...

    def step(
        self, point: P, J: np.ndarray, r: np.ndarray, f: float, iteration: int, damping: float
    ) -> tuple[P | None, float, float]:
        """One step from ``point`` (residual ``r``, Jacobian ``J``, f = |r|^2) with damping
        ``damping``: ``(accepted point or None, its objective, the damping it ended with)``."""
        ...


@dataclass(frozen=True)
class LeastSquaresRun(Generic[P]):
    """The end of :func:`levenberg_marquardt`: the last point, the steps accepted, why it
    stopped, and per point visited (iterations + 1) its objective and residual."""

    point: P
    iterations: int
    termination: Termination
    message: str
    objective_history: list[float] = field(default_factory=list)
    residual_history: list[np.ndarray] = field(default_factory=list)


def levenberg_marquardt(
    problem: LeastSquaresProblem[P], start: P, settings: GaussNewtonSettings
) -> LeastSquaresRun[P]:
    """Iterate ``problem.step`` from ``start`` until it converges or stalls.

    At each point: evaluate r and f = |r|^2; stop if ``problem.converged``, if the previous step
    triggered a stopping rule (step below ``step_tol``, summed relative decrease over
    ``stall_window`` steps below ``stall_rtol``), or after ``max_iters`` steps; otherwise take a
    step and adapt the damping from its gain ratio.
    """
    objective_hist: list[float] = []
    residual_hist: list[np.ndarray] = []
    decreases: list[float] = []
    pending: tuple[Termination, str] | None = None
    damping = settings.damping
    point, j = start, 0
    while True:
        r = problem.residual(point, j)
        f = float(r @ r)
        objective_hist.append(f)
        residual_hist.append(r)
        if problem.converged(point):
            termination, message = Termination.CONVERGED, "converged"
            break
        if pending is not None:
            termination, message = pending
            break
        if j >= settings.max_iters:
            termination, message = Termination.MAX_ITERS, "maximum iterations reached"
            break
        J = problem.jacobian(point, j)
        trial, f_trial, damping = problem.step(point, J, r, f, j, damping)
        if trial is None:
            termination, message = Termination.NO_STEP, "line search found no acceptable step"
            break
        s = trial.x - point.x
        gain = gain_ratio(f, f_trial, r, J, s)
        damping = adapt_damping(damping, gain, settings.damping_growth, settings.min_damping)
        decreases.append((f - f_trial) / max(f, 1e-300))
        point, j = trial, j + 1
        if np.abs(s).max() < settings.step_tol:
            pending = Termination.SMALL_STEP, f"step below {settings.step_tol:g}"
        elif (
            len(decreases) >= settings.stall_window
            and sum(decreases[-settings.stall_window :]) < settings.stall_rtol
        ):
            pending = Termination.NO_DECREASE, "objective no longer decreases"
    return LeastSquaresRun(point, j, termination, message, objective_hist, residual_hist)


# ------------------------------------------------------------------------------------------
# a complete solver for plain residual functions


@dataclass(frozen=True)
class _Point:
    x: np.ndarray
    r: np.ndarray


@dataclass(frozen=True)
class BoundedSolution:
    """The end of :func:`solve_bounded`: ``x`` (n,), ``residual`` r(x) (m,), ``cost`` |r|^2."""

    x: np.ndarray
    residual: np.ndarray
    cost: float
    iterations: int
    termination: Termination
    message: str
    objective_history: np.ndarray


@dataclass
class _BoundedProblem:
    """:class:`LeastSquaresProblem` of a residual function on a box with linear inequalities
    ``A x >= b``; one step length for all variables."""

    residual_fn: Callable[[np.ndarray], np.ndarray]
    jacobian_fn: Callable[[np.ndarray], np.ndarray]
    lower: np.ndarray
    upper: np.ndarray
    inequalities: tuple[np.ndarray, np.ndarray] | None
    tol: float
    armijo: float
    backtrack: float
    max_backtracks: int
    max_retries: int
    damping_growth: float

    def point(self, x: np.ndarray) -> _Point:
        return _Point(x, np.asarray(self.residual_fn(x), dtype=float))

    def residual(self, point: _Point, iteration: int) -> np.ndarray:
        return point.r

    def jacobian(self, point: _Point, iteration: int) -> np.ndarray:
        return np.asarray(self.jacobian_fn(point.x), dtype=float)

    def converged(self, point: _Point) -> bool:
        return bool(np.abs(point.r).max(initial=0.0) <= self.tol)

    def _feasible(self, x: np.ndarray) -> bool:
        if self.inequalities is None:
            return True
        A, b = self.inequalities
        return bool(np.all(A @ x >= b - 1e-12))

    def step(self, point, J, r, f, iteration, damping):
        grad = J.T @ r
        free = bound_free_mask(point.x, grad, self.lower, self.upper)
        cons = None
        if self.inequalities is not None:
            A, b = self.inequalities
            cons = (A, b - A @ point.x)
        t = backtracking_lengths(self.backtrack, self.max_backtracks)
        for _ in range(self.max_retries + 1):
            dx = gauss_newton_step(J, r, damping, free, cons, scaled=True)
            X = project_trials(point.x, dx, t, self.lower, self.upper)
            for x in X:
                slope = 2.0 * float(grad @ (x - point.x))
                if slope >= 0.0 or not self._feasible(x):
                    continue
                trial = self.point(x)
                f_t = float(trial.r @ trial.r)
                if np.isfinite(f_t) and f_t <= f + self.armijo * slope:
                    return trial, f_t, damping
            damping *= self.damping_growth
        return None, f, damping


def solve_bounded(
    residual: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], np.ndarray],
    x0: np.ndarray,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    inequalities: tuple[np.ndarray, np.ndarray] | None = None,
    *,
    tol: float = 0.0,
    settings: GaussNewtonSettings | None = None,
    armijo: float = 1e-4,
    backtrack: float = 0.5,
    max_backtracks: int = 20,
    max_retries: int = 3,
) -> BoundedSolution:
    """Minimise ``|residual(x)|^2`` over x (n,) within ``[lower, upper]`` (n,) (unbounded where
    None) and, when given, ``A x >= b`` for ``inequalities = (A (k, n), b (k,))``.

    Damped, scaled Gauss-Newton steps (:func:`gauss_newton_step`, the inequalities linear in the
    step), the active set of the bounds, projection onto the box, backtracking Armijo (trials
    outside the inequalities rejected), and the stopping rules of :func:`levenberg_marquardt`
    (converged when every |r_i| <= ``tol``). ``x0`` is clipped onto the box and must satisfy
    the inequalities. ``jacobian(x)`` is (m, n).
    """
    x0 = np.asarray(x0, dtype=float)
    n = len(x0)
    lo = np.full(n, -np.inf) if lower is None else np.asarray(lower, dtype=float)
    hi = np.full(n, np.inf) if upper is None else np.asarray(upper, dtype=float)
    if inequalities is not None:
        inequalities = (np.atleast_2d(inequalities[0]), np.asarray(inequalities[1], float))
    settings = settings or GaussNewtonSettings()
    problem = _BoundedProblem(
        residual_fn=residual,
        jacobian_fn=jacobian,
        lower=lo,
        upper=hi,
        inequalities=inequalities,
        tol=tol,
        armijo=armijo,
        backtrack=backtrack,
        max_backtracks=max_backtracks,
        max_retries=max_retries,
        damping_growth=settings.damping_growth,
    )
    start = problem.point(np.clip(x0, lo, hi))
    if not problem._feasible(start.x):
        raise InputError("x0 violates the inequality constraints")
    run = levenberg_marquardt(problem, start, settings)
    return BoundedSolution(
        run.point.x,
        run.point.r,
        float(run.point.r @ run.point.r),
        run.iterations,
        run.termination,
        run.message,
        np.asarray(run.objective_history),
    )
