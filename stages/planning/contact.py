"""In-contact grasp synthesis (paper §IV-B, Eq. 5): Gauss-Newton on the 16 hand joints.

With the palm fixed at ``T_world_palm``, :func:`solve_contact` minimises Eq. 5
(:mod:`stages.planning.contact_objective`) over the hand joints ``q`` (16,) rad and one auxiliary
point ``p_i`` (3,) m per finger (index, middle, ring, thumb). Each ``p_i`` starts halfway between
fingertip ``i`` and its closest point on the surface; the alignment weight is
``alpha = alpha_scale / j^2`` at iteration ``j`` (``alpha = 0`` for data collection, paper §V-A).

The solver is damped Gauss-Newton (:mod:`stages.planning.least_squares`) on the stacked residual
(20,) over x = [q (16), p (4 x 3)] (28,), with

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
- beyond the paper (``link_clearance``, opt-in): the distal links (``link_2``,
  ``link_3``), the BioTac base box and the skin outside its pad kept off SDF^ by inequality
  constraints ``SDF^(x_k(q)) >= c_k`` on points sampled on those shapes
  (:class:`~stages.planning.contact_objective.LinkClearance`). The points near their bound
  are linearised at each iterate through their Jacobians and added to the step as
  ``A dx >= b`` rows (solved as a least-distance problem; a row never asks a point for more
  room than it has, so the step still descends), and a finger's trial step is accepted only
  where all its points keep their bound. A point that starts within its clearance keeps the
  room it starts with; a finger that starts inside SDF^ is left to the paper's Eq. 5;
- stopping rules: contact tolerance (converged); step below ``step_tol``, relative decrease
  below ``stall_rtol`` over ``stall_window`` iterations, no acceptable step, ``max_iters``
  (stalled).

Every ``q`` a solve returns (converged or stalled) is within the joint limits and, with
``check_self_collision`` (default), free of self-collision; with ``link_clearance``,
its link points keep their clearance unless they started without it. An expected failure (a start in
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
import trimesh

from stages.errors import InputError
from stages.geometry.sdf import MeshSDF, SignedDistance
from stages.planning.contact_objective import (
    CONTACT_ROWS,
    DEFAULT_ANGLE_FADE,
    LINK_CLEARANCE,
    LINK_POINT_SPACING,
    N_FINGERS,
    N_JOINTS,
    N_RESIDUALS,
    N_VARS,
    PAD_RADIUS,
    SKIN_CLEARANCE,
    ContactObjective,
    Iterate,
    LinkClearance,
    LinkState,
    distal_link_points,
    expand_per_finger,
    finger_columns,
    finger_objectives,
    pack,
)
from stages.planning.least_squares import (
    GaussNewtonSettings,
    Termination,
    backtracking_lengths,
    blockwise_armijo,
    bound_free_mask,
    gauss_newton_step,
    levenberg_marquardt,
    merge_coupled_blocks,
    next_acceptable,
    project_trials,
)
from stages.robot.description import FINGERS
from stages.robot.kinematics import HandKinematics, LinkPointSet, shared_hand_kinematics
from stages.robot.self_collision import HandSelfCollision, SelfCollision

log = logging.getLogger(__name__)

__all__ = [
    "N_FINGERS",
    "N_JOINTS",
    "N_RESIDUALS",
    "N_VARS",
    "ContactObjective",
    "ContactOptions",
    "ContactResult",
    "ContactSolver",
    "ContactStatus",
    "gauss_newton_step",
    "pack",
    "shared_kinematics",
    "solve_contact",
    "solve_on_mesh",
]
"""Public names; the objective's and the generic step's are re-exported from their modules."""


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
    """Self-collision cuts per iteration (see :meth:`_ContactProblem.step`)."""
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
    angle_fade: float = DEFAULT_ANGLE_FADE
    """m; gap over which the alignment residual fades out
    (see :mod:`stages.planning.contact_objective`)."""
    clearance_margin: float = 5e-4
    """m; clearance the projected step aims to keep between the hand's links."""
    clearance_step: float = 1e-3
    """rad; forward-difference step of a self-collision cut's clearance gradient: Bullet's
    distance of the closest pair over its fingers' joints, one query per joint."""
    check_self_collision: bool = True
    """Project the line search out of self-collision (paper); False skips the checks."""
    link_clearance: bool = False
    """Beyond the paper (opt-in): keep the distal links, the BioTac base and the skin (except
    its pad) at least their clearance off SDF^ (see the module docstring); False: the paper's
    Eq. 5."""
    link_box_clearance: float = LINK_CLEARANCE
    """m; clearance of the points on the boxes of link 2, link 3 and the BioTac base."""
    skin_clearance: float = SKIN_CLEARANCE
    """m; clearance of the skin points outside the pad."""
    pad_radius: float = PAD_RADIUS
    """m; skin points this close to the fingertip point (and the skin beyond it towards the
    tip, palmar side) carry no clearance
    (:func:`~stages.planning.contact_objective.skin_pad_mask`)."""
    link_point_spacing: float = LINK_POINT_SPACING
    """m; spacing of the sampled link points."""
    link_margin: float = 2e-4
    """m; a point with more room than this keeps at least this much in the linearised step
    (slack for the curvature of SDF^ and of the finger's motion)."""
    link_activation: float = 0.01
    """m; only points closer than this to their clearance enter the step's constraints (and
    only those are queried at each iterate, see
    :class:`~stages.planning.contact_objective.LinkClearance`)."""
    link_rows: int = 32
    """Most constraint rows per finger in a step (the points with the least room first; a
    finger's four joints leave at most four of them independent)."""
    clamp_start: bool = True
    """Clamp a start outside the joint limits onto them; False reports it infeasible."""

    def alpha_at(self, j: int) -> float:
        """The alignment weight at iteration ``j`` (1-based)."""
        if self.alpha == "zero":
            return 0.0
        return self.alpha_scale / float(j * j)

    def gauss_newton(self) -> GaussNewtonSettings:
        """The outer-loop settings of :func:`~stages.planning.least_squares.levenberg_marquardt`."""
        return GaussNewtonSettings(
            max_iters=self.max_iters,
            damping=self.damping,
            min_damping=self.min_damping,
            damping_growth=self.damping_growth,
            step_tol=self.step_tol,
            stall_window=self.stall_window,
            stall_rtol=self.stall_rtol,
        )

    def validate(self) -> ContactOptions:
        """Return self, or raise :class:`InputError` for an option out of range."""
        if self.alpha not in ("inverse_square", "zero"):
            raise InputError(f"unknown alpha schedule {self.alpha!r}")
        positive = {
            "max_iters": self.max_iters,
            "contact_tol": self.contact_tol,
            "max_backtracks": self.max_backtracks,
            "link_rows": self.link_rows,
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
            self.link_box_clearance,
            self.skin_clearance,
            self.pad_radius,
            self.link_margin,
            self.link_activation,
        )
        if min(non_negative) < 0 or not self.clearance_step > 0:
            raise InputError("contact options: tolerances, damping and counts must be >= 0")
        if not self.link_point_spacing > 0:
            raise InputError("contact option link_point_spacing must be positive")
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
    link_gap: float = math.nan
    """m, the smallest ``SDF(x_k) - c_k`` over the constrained link points at ``q`` (>= 0: every
    link point keeps its clearance; beyond ``link_activation`` a lower bound); nan when
    ``link_clearance`` is off."""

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
            "link_gap": None if math.isnan(self.link_gap) else float(self.link_gap),
        }


def _finger_of(link: str) -> int | None:
    for i, name in enumerate(FINGERS):
        if link.startswith(name + "_"):
            return i
    return None


def _colliding_fingers(collision: SelfCollision) -> set[int]:
    """Fingers (0-3) with a link in one of the colliding pairs (palm and base links excluded)."""
    return {f for pair in collision.pairs for f in map(_finger_of, pair)} - {None}


@dataclass
class _Search:
    """Outcome of one line search: the accepted iterate (or None), its objective, and the first
    trial that decreased the objective but put the hand in self-collision (joints, check)."""

    accepted: Iterate | None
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

    def link_points(self, options: ContactOptions) -> tuple[LinkPointSet, np.ndarray]:
        """The constrained link points and their clearances (K,) m for ``options`` (built once
        per hand model and set of clearances)."""
        key = (
            options.link_box_clearance,
            options.skin_clearance,
            options.pad_radius,
            options.link_point_spacing,
        )
        return _distal_link_points(self.kinematics, *key)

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
        started = self._start(objective, q0, opts, start)
        if isinstance(started, ContactResult):
            return started
        q, it = started
        checker = self.self_collision if opts.check_self_collision else None
        links = LinkClearance(objective, *self.link_points(opts)) if opts.link_clearance else None
        problem = _ContactProblem(objective, opts, self._lower, self._upper, checker, links)
        if links is not None:
            at = problem.start_links(q)
            if not np.all(np.isfinite(at.g)):
                return _infeasible(
                    objective, q, "SDF is not finite at the start link points", start
                )
            if at.g.min() < 0:
                log.debug(
                    "start link points lack clearance by up to %.2g m; fingers %s start in "
                    "SDF^ and are not kept off it",
                    -at.g.min(),
                    links.inactive_fingers,
                )
        run = levenberg_marquardt(problem, it, opts.gauss_newton())
        return _solved(objective, problem, links, run, start)

    def _start(
        self, objective: ContactObjective, q0: np.ndarray, opts: ContactOptions, start: float
    ) -> tuple[np.ndarray, Iterate] | ContactResult:
        """``(q, iterate)``: the start joints ``q0`` (16,) rad clamped onto the joint limits
        (with ``opts.clamp_start``) and the first iterate, each auxiliary point halfway
        between its fingertip and the fingertip's closest surface point (exact for a true SDF,
        whose gradient is unit). An infeasible :class:`ContactResult` instead where the joints
        are not finite, outside the limits (without ``clamp_start``), in self-collision (with
        ``opts.check_self_collision``), or the SDF is not finite at the tips or the points."""
        if not np.all(np.isfinite(q0)):
            return _infeasible(objective, q0, "start joints are not finite", start)
        q = np.clip(q0, self._lower, self._upper)
        if np.any(q != q0):
            if not opts.clamp_start:
                return _infeasible(
                    objective, q0, "start joints are outside the joint limits", start
                )
            log.debug("start clamped onto the joint limits by up to %.3g rad", np.abs(q - q0).max())
        if opts.check_self_collision:
            collision = self.self_collision.check(q)
            if not collision.free:
                message = f"start is in self-collision: {list(collision.pairs)}"
                return _infeasible(objective, q, message, start)
        tips, _ = objective.fingertips(q)
        values, grads = objective.query_sdf(tips)
        if not (np.all(np.isfinite(values)) and np.all(np.isfinite(grads))):
            return _infeasible(objective, q, "SDF is not finite at the start fingertips", start)
        # halfway to the closest surface point (exact for a true SDF, whose gradient is unit)
        unit = grads / np.maximum(np.linalg.norm(grads, axis=1, keepdims=True), 1e-12)
        p0 = tips - 0.5 * values[:, None] * unit
        it = objective.iterate(pack(q, p0))
        if not (np.all(np.isfinite(it.sdf)) and np.all(np.isfinite(it.sdf_grad))):
            return _infeasible(
                objective, q, "SDF is not finite at the start auxiliary points", start
            )
        return q, it


def _infeasible(objective: ContactObjective, q: np.ndarray, message: str, start: float):
    """The :class:`ContactResult` of a start that cannot be solved from (joints ``q`` (16,),
    ``message`` why; ``start``: the solve's ``perf_counter`` at its start): the fingertips,
    their normals and SDF where ``q`` is finite, NaN otherwise."""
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


def _solved(objective: ContactObjective, problem, links, run, start: float) -> ContactResult:
    """The :class:`ContactResult` of a finished Gauss-Newton ``run`` (converged or stalled):
    the final iterate in the world, its fingertips' SDF, the paper's residual (alpha = 0), the
    histories, and the link gap when ``links`` kept the links off SDF^."""
    it, j = run.point, run.iterations
    if run.termination is Termination.CONVERGED:
        status, message = ContactStatus.CONVERGED, "contact tolerance reached"
    else:
        status, message = ContactStatus.STALLED, run.message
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
        objective_history=np.asarray(run.objective_history),
        contact_history=np.asarray(
            [float(r[CONTACT_ROWS] @ r[CONTACT_ROWS]) for r in run.residual_history]
        ),
        solve_time=time.perf_counter() - start,
        link_gap=math.nan if links is None else problem.link_gap(it.q),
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


class _ContactProblem:
    """One solve's Eq. 5 as a :class:`~stages.planning.least_squares.LeastSquaresProblem`: the
    residual under the alpha schedule, the contact-tolerance test, and the step with its
    per-finger line search projected out of self-collision.

    Args:
        objective: Eq. 5 for this palm pose and SDF.
        opts: validated solver settings.
        lower, upper: (16,) rad, hand joint limits.
        checker: the self-collision checker; None when ``opts.check_self_collision`` is off.
        links: the link clearance constraints; None when ``opts.link_clearance`` is off.
    """

    def __init__(
        self,
        objective: ContactObjective,
        opts: ContactOptions,
        lower: np.ndarray,
        upper: np.ndarray,
        checker: HandSelfCollision | None,
        links: LinkClearance | None = None,
    ):
        self.objective = objective
        self.opts = opts
        self._lower = lower
        self._upper = upper
        self.checker = checker
        self.links = links
        self._at: LinkState | None = None

    def residual(self, it: Iterate, iteration: int) -> np.ndarray:
        """(20,) at ``it`` under the alpha of step ``iteration + 1``."""
        return self.objective.residual_of(it, self.opts.alpha_at(iteration + 1))

    def jacobian(self, it: Iterate, iteration: int) -> np.ndarray:
        """(20, 28) at ``it`` under the alpha of step ``iteration + 1``."""
        return self.objective.jacobian_of(it, self.opts.alpha_at(iteration + 1))

    def converged(self, it: Iterate) -> bool:
        """Every |SDF(p_i)| and every |phi_p^i(q) - p_i| within ``contact_tol``."""
        gaps = np.linalg.norm(it.tips - it.p, axis=1)
        tol = self.opts.contact_tol
        return bool(np.abs(it.sdf).max() <= tol and gaps.max() <= tol)

    def step(
        self, it: Iterate, J: np.ndarray, r: np.ndarray, f: float, iteration: int, damping: float
    ) -> tuple[Iterate | None, float, float]:
        """One Gauss-Newton iteration: step, line search, and the retries after a failure.
        Returns the accepted iterate (None when the line search failed), its objective, and
        the damping it ended with.

        Self-collision projection: when a trial point that decreases the objective puts the hand
        in self-collision, the linearisation of the hand's clearance ``c`` at that point is
        added as a cut ``c(q_c) + a . (q - q_c) >= margin`` (``a`` by forward differences over
        the colliding fingers' joints) and the step is recomputed on the remaining feasible
        set, the fingers a cut couples sharing one step length; up to ``max_cuts`` cuts per
        iteration, after which trials in collision are shrunk towards the current,
        collision-free iterate. When no step is accepted, the damping grows and the step is
        tried again.
        """
        opts = self.opts
        alpha = opts.alpha_at(iteration + 1)
        grad = J.T @ r
        free = np.ones(N_VARS, dtype=bool)
        free[:N_JOINTS] = bound_free_mask(it.q, grad[:N_JOINTS], self._lower, self._upper)
        link_A, link_b = self._link_rows(it.q)
        cuts_A: list[np.ndarray] = []
        cuts_b: list[float] = []
        search = _Search(None, f)
        for _ in range(opts.max_retries + 1):
            while True:
                rows_A, rows_b = [*link_A, *cuts_A], [*link_b, *cuts_b]
                cons = (np.array(rows_A), np.array(rows_b)) if rows_A else None
                # hundreds of link rows, four independent directions per finger: the dual
                method = "dual" if link_A else "active_set"
                dx = gauss_newton_step(J, r, damping, free, cons, scaled=True, method=method)
                cutting = len(cuts_A) < opts.max_cuts
                # with the cuts used up, fingers shrink their steps one by one again
                group = _finger_groups(cuts_A) if cutting else np.arange(N_FINGERS)
                dx = _cap_steps(dx, group, opts.max_joint_step, opts.max_point_step)
                search = self._line_search(it, dx, grad, alpha, group, cutting)
                if search.accepted is not None or search.colliding_q is None or not cutting:
                    break
                cut = self._clearance_cut(it.q, search.colliding_q, search.collision)
                if cut is None:
                    break
                cuts_A.append(cut[0])
                cuts_b.append(cut[1])
            if search.accepted is not None:
                return search.accepted, search.f, damping
            damping *= opts.damping_growth
        return search.accepted, search.f, damping

    def start_links(self, q: np.ndarray) -> LinkState:
        """The link state at the start ``q`` (16,) (:meth:`LinkClearance.start`)."""
        self._at = self.links.start(q, self.opts.link_activation)
        return self._at

    def link_gap(self, q: np.ndarray) -> float:
        """m, the smallest ``g`` at ``q`` (16,) (exact when below ``link_activation``; above,
        a lower bound)."""
        return float(self._link_state(q).g.min())

    def _link_rows(self, q: np.ndarray) -> tuple[list[np.ndarray], list[float]]:
        """The link clearance at ``q`` (16,) as rows ``a . dx >= b`` of the step (28,): the
        points within ``link_activation`` of their bound (at most ``link_rows`` per finger)
        keep ``link_margin`` of room or, with less, lose none (``b <= 0``: the zero step is
        feasible, so the constrained step still descends; :meth:`LinkClearance.rows`). The
        state is kept for the line search and the next iterate."""
        if self.links is None:
            return [], []
        self._at = self._link_state(q)
        opts = self.opts
        _, G, b = self.links.rows(self._at, opts.link_activation, opts.link_rows, opts.link_margin)
        rows = np.zeros((len(b), N_VARS))
        rows[:, :N_JOINTS] = G
        keep = np.abs(G).sum(axis=1) > 0
        return list(rows[keep]), list(b[keep])

    def _link_state(self, q: np.ndarray) -> LinkState:
        """The link state at ``q``, from the previous one (queries only the near points)."""
        at = self._at
        if at is not None and np.array_equal(at.q, q):
            return at
        return self.links.state(q, at, self.opts.link_activation)

    def _link_aware(self, it: Iterate, X: np.ndarray, acceptable: np.ndarray, index: np.ndarray):
        """``next_level(g, after)``: the first trial after ``after`` (rows of ``X`` (K, 28))
        that ``acceptable`` (K, G) accepts for group ``g`` and, with the link constraints on,
        where every finger of the group keeps its links clear
        (:meth:`LinkClearance.feasible` from ``it``, one trial at a time and only where asked:
        mostly the full step alone), or -1. Trials found infeasible are struck from
        ``acceptable``."""
        if self.links is None:
            return lambda g, after: next_acceptable(acceptable, g, after)
        self._at = self._link_state(it.q)
        clear: dict[int, np.ndarray] = {}

        def next_level(g: int, after: int) -> int:
            while True:
                k = next_acceptable(acceptable, g, after)
                if k < 0:
                    return k
                if k not in clear:
                    clear[k] = self.links.feasible(X[k : k + 1, :N_JOINTS], self._at)[0]
                if clear[k][index == g].all():
                    return k
                acceptable[k, g] = False
                after = k

        return next_level

    def _clearance_cut(
        self, q: np.ndarray, q_c: np.ndarray, collision: SelfCollision
    ) -> tuple[np.ndarray, float] | None:
        """Linearised clearance at a colliding trial ``q_c`` as a cut ``a . dx >= b`` on the step
        ``dx`` (28,) from ``q``: ``c(q_c) + a . (q + dq - q_c) >= margin``, with ``c`` Bullet's
        smallest pair distance and ``a`` its gradient: the gradient of that closest pair's
        distance, by forward differences of Bullet's distance of that one pair over the joints
        of the fingers its two links ride on, one query each (they linearise the geometry the
        check itself uses). None when the pair involves no finger or the gradient vanishes."""
        pair = collision.closest
        if pair is None:
            return None
        fingers = sorted({_finger_of(link) for link in pair} - {None})
        if not fingers:
            return None
        c0 = collision.min_distance
        a = np.zeros(N_VARS)
        h = self.opts.clearance_step
        for finger in fingers:
            for k in range(4 * finger, 4 * finger + 4):
                qk = q_c.copy()
                qk[k] = qk[k] + h if qk[k] + h <= self._upper[k] else qk[k] - h
                a[k] = (self.checker.pair_distance(qk, pair) - c0) / (qk[k] - q_c[k])
        if not np.any(a):
            return None
        return a, self.opts.clearance_margin - c0 + float(a[:N_JOINTS] @ (q_c - q))

    def _line_search(
        self,
        it: Iterate,
        dx: np.ndarray,
        grad: np.ndarray,
        alpha: float,
        group: np.ndarray,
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
        opts, objective = self.opts, self.objective
        t = backtracking_lengths(opts.backtrack, opts.max_backtracks)
        X = project_trials(it.x, dx, t, self._lower, self._upper, slice(0, N_JOINTS))
        trials = objective.iterates(X)
        per_finger = objective.finger_objectives_of(trials, alpha)  # (K, 4)
        moves = grad * (X - it.x)  # (K, 28): finger_sums of every row at once
        slopes = 2.0 * (
            moves[:, :N_JOINTS].reshape(-1, N_FINGERS, 4).sum(axis=2)
            + moves[:, N_JOINTS:].reshape(-1, N_FINGERS, 3).sum(axis=2)
        )  # (K, 4)
        f0 = finger_objectives(objective.residual_of(it, alpha))
        # acceptable[k, g]: step length t[k] satisfies Armijo for group g
        index, acceptable = blockwise_armijo(per_finger, slopes, f0, group, opts.armijo)
        n_groups = acceptable.shape[1]
        next_level = self._link_aware(it, X, acceptable, index)
        level = np.array([next_level(g, -1) for g in range(n_groups)])

        def combine() -> tuple[Iterate, float]:
            """The point whose finger i sits at its group's chosen level (current if none)."""
            x, tips, normals = it.x.copy(), it.tips.copy(), it.normals.copy()
            sdf, sdf_grad, f = it.sdf.copy(), it.sdf_grad.copy(), 0.0
            for i in range(N_FINGERS):
                k = level[index[i]]
                if k < 0:
                    f += f0[i]
                    continue
                tr, cols = trials[k], finger_columns(i)
                x[cols] = tr.x[cols]
                tips[i], normals[i] = tr.tips[i], tr.normals[i]
                sdf[i], sdf_grad[i] = tr.sdf[i], tr.sdf_grad[i]
                f += per_finger[k, i]
            return Iterate(x, tips, normals, sdf, sdf_grad), f

        if np.all(level < 0):
            return _Search(None, float(f0.sum()))
        trial, f_t = combine()
        if not opts.check_self_collision:
            return _Search(trial, f_t)
        first: tuple[np.ndarray, SelfCollision] | None = None
        while np.any(level >= 0):
            collision = self.checker.check(trial.q)
            if collision.free:
                return _Search(trial, f_t)
            if first is None:
                first = (trial.q.copy(), collision)
                if stop_on_collision:
                    break
            involved = {int(index[f]) for f in _colliding_fingers(collision)}
            for g in involved or range(n_groups):
                if level[g] >= 0:
                    level[g] = next_level(g, level[g])
            trial, f_t = combine()
        if first is None:
            return _Search(None, float(f0.sum()))
        return _Search(None, float(f0.sum()), first[0], first[1])


def _finger_groups(cuts: list[np.ndarray]) -> np.ndarray:
    """Group labels (4,) of the fingers: fingers whose joints share a cut (28,) are one group."""
    couplings = [
        np.flatnonzero(np.abs(a[:N_JOINTS]).reshape(N_FINGERS, 4).sum(axis=1) > 0) for a in cuts
    ]
    return merge_coupled_blocks(N_FINGERS, couplings)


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
    return dx * expand_per_finger(scale)


@functools.lru_cache(maxsize=8)
def _distal_link_points(kinematics: HandKinematics, *key: float):
    """:func:`distal_link_points`, cached (the point sets are read-only)."""
    return distal_link_points(kinematics, *key)


def shared_kinematics() -> HandKinematics:
    """One hand model per process, shared by solvers built without one (it is read-only)."""
    return shared_hand_kinematics()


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
