"""Feasibility of ranked preshape candidates: a chain of named filters (``plan-preshape``).

Each candidate (a ranked preshape with its batched IK solution) goes through the filters in
order; the first filter that rejects it gives its one rejection reason, and the first candidate
that passes every filter is chosen. The filters ``plan-preshape`` uses, in its order:

================================  =========================================================
filter                            rejection reason (``preshape.json`` ``rejected``)
================================  =========================================================
:class:`SelfCollisionFilter`      ``self_collision``: the hand collides with itself
:class:`ArmReachFilter`           ``unreachable``: no IK solution for the palm pose
:class:`LiftFilter`               ``lift_unreachable``: the arm cannot then lift the palm
:class:`TableFilter`              ``table``: the robot at the goal touches the table
:class:`ArmGoalFilter`            ``goal_invalid``: the arm goal is in collision
:class:`ApproachClearanceFilter`  ``preshape_touches``: the hand at the preshape is within
                                  the clearance of SDF^ (``approach_sdf``; deferred)
:class:`ContactReachFilter`       ``contact_out_of_reach``: Eq. 5 (alpha = 0) on PointSDF
                                  leaves a fingertip off the surface (deferred, see below)
:class:`ArmPathFilter`            the arm path status: ``no_path``, ``start_invalid``, ...
================================  =========================================================

A filter may *defer* its rejection: when no candidate passes, the first deferred candidate is
tried again through the filters after the one that deferred it, and taken (``fallback``) if it
passes them. When a pool of feasible candidates is ranked (``--prefer-opposed``), the arm path
comes after the ranking: it is planned for the pool's best first and only for as many as it
takes (a path for every member of a pool is costly and one is seldom missing; measured:
docs/design-measurements.md, "The arm path after the ranking"). Each candidate's record
(``entry``) gets ``rejected`` (absent when chosen, None when chosen as the fallback) and what
the filters measured (``lift_height_reached``, ``contact_check_worst_sdf_m``, ``path_status``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from stages.planning.arm_path import ArmPath, ArmPathPlanner
    from stages.robot.lift import LiftPlan
    from stages.robot.self_collision import HandSelfCollision

log = logging.getLogger(__name__)

PATH_FAILURES = ("no_path", "goal_invalid", "start_invalid", "timeout")
"""Rejection reasons that make a plan without a chosen candidate a ``no_path`` (not a
``no_preshape``)."""


@dataclass
class Candidate:
    """One ranked preshape under test. Frames: world.

    ``entry`` is the candidate's record in ``preshape.json`` (the filters and the chain add to
    it); ``planner`` is an arm path planner for this candidate's hand joints, made on first use
    and closed by the chain when the candidate's filters are done.
    """

    rank: int
    """Position in the ranking (0 = best); indexes the batched IK and lift results."""
    sample: int
    """Index of the preshape among the optimiser's results."""
    q_hand: np.ndarray
    """(16,) rad, hand joints of the preshape."""
    T_world_palm: np.ndarray
    """(4, 4) palm pose."""
    q_arm: np.ndarray
    """(7,) rad, the IK solution for ``T_world_palm`` (meaningless when unreachable)."""
    entry: dict
    make_planner: Callable[[], ArmPathPlanner]
    table_hit: bool = False
    """The robot at ``q_arm`` touches the table (set by :class:`TableFilter`)."""
    path: ArmPath | None = None
    """The arm path to ``q_arm`` (set by :class:`ArmPathFilter`)."""
    _planner: ArmPathPlanner | None = field(default=None, repr=False)

    @property
    def planner(self) -> ArmPathPlanner:
        """The candidate's arm path planner (made on first use)."""
        if self._planner is None:
            self._planner = self.make_planner()
        return self._planner

    def close(self) -> None:
        """Close the planner if one was made (a later use makes a fresh one)."""
        if self._planner is not None:
            self._planner.close()
            self._planner = None


@dataclass(frozen=True)
class Rejection:
    """Why a filter rejected a candidate: ``reason`` (the ``rejected`` string), ``details``
    added to the candidate's record after it, and whether the candidate may still be taken as
    the fallback (``deferred``)."""

    reason: str
    details: dict = field(default_factory=dict)
    deferred: bool = False


class CandidateFilter(Protocol):
    """A feasibility check: None when the candidate passes, else a :class:`Rejection`."""

    name: str

    def __call__(self, candidate: Candidate) -> Rejection | None: ...


@dataclass(frozen=True)
class Verdict:
    """The outcome for one tried candidate: ``rejected`` is None when it was chosen; ``by``
    names the filter that rejected it."""

    rank: int
    sample: int
    rejected: str | None
    by: str | None = None
    fallback: bool = False


@dataclass
class Selection:
    """The result of :func:`select_candidate`: the chosen candidate (or None), every candidate
    tried (in rank order, up to the chosen one) and one :class:`Verdict` per tried candidate."""

    chosen: Candidate | None
    tried: list[Candidate]
    verdicts: list[Verdict]


# ------------------------------------------------------------------------------------------
# the filters


class SelfCollisionFilter:
    """Rejects a preshape whose hand joints put the hand in self-collision."""

    name = "self_collision"

    def __init__(self, checker: HandSelfCollision):
        self.checker = checker

    def __call__(self, candidate: Candidate) -> Rejection | None:
        if not self.checker.check(candidate.q_hand).free:
            return Rejection("self_collision")
        return None


class ArmReachFilter:
    """Rejects a palm pose without an IK solution (``reachable`` (N,) bool over the ranks)."""

    name = "arm_reach"

    def __init__(self, reachable: np.ndarray):
        self.reachable = reachable

    def __call__(self, candidate: Candidate) -> Rejection | None:
        if not self.reachable[candidate.rank]:
            return Rejection("unreachable")
        return None


class LiftFilter:
    """Rejects a grasp configuration from which the arm cannot lift the palm straight up by the
    planned height (``lift``: batched over the ranks; records the height reached, m)."""

    name = "lift"

    def __init__(self, lift: LiftPlan):
        self.lift = lift

    def __call__(self, candidate: Candidate) -> Rejection | None:
        if not self.lift.reachable[candidate.rank]:
            height = float(self.lift.height[candidate.rank])
            return Rejection("lift_unreachable", {"lift_height_reached": height})
        return None


class TableFilter:
    """Notes whether the robot at the arm goal touches the table (``candidate.table_hit``) and,
    with ``reject``, rejects it (``ours``; the paper's planner keeps it, and its grasp is later
    recorded as a table collision)."""

    name = "table"

    def __init__(self, reject: bool = True):
        self.reject = reject

    def __call__(self, candidate: Candidate) -> Rejection | None:
        candidate.table_hit = not candidate.planner.clear_of_table(candidate.q_arm)
        if candidate.table_hit and self.reject:
            return Rejection("table")
        return None


class ArmGoalFilter:
    """Rejects an arm goal in collision (with the goal's box inflation), as the path planner
    would, before a contact check or a path is spent on it."""

    name = "arm_goal"

    def __call__(self, candidate: Candidate) -> Rejection | None:
        if not candidate.planner.valid(candidate.q_arm, box="goal"):
            return Rejection("goal_invalid", {"path_status": "goal_invalid"})
        return None


class ApproachClearanceFilter:
    """Beyond the paper (plan-preshape's ``approach_sdf``): passes over a candidate whose hand
    at the preshape (distal links and fingertips) comes closer than ``clearance`` to SDF^
    (``preshape_touches``, deferred: taken as the fallback if no candidate keeps it), before a
    contact check is spent on it; its arm path's final approach then keeps that clearance too
    (:mod:`stages.planning.arm_path`). ``make_check`` gives the PointSDF check
    (:meth:`ContactReachCheck.hand_clearance`), built on first use."""

    name = "approach_clearance"

    def __init__(self, make_check: Callable[[], ContactReachCheck], clearance: float):
        self.make_check = make_check
        self.clearance = clearance

    def __call__(self, candidate: Candidate) -> Rejection | None:
        measured = self.make_check().hand_clearance(candidate.q_hand, candidate.T_world_palm)
        candidate.entry["preshape_sdf_clearance_m"] = measured
        if measured < self.clearance:
            return Rejection("preshape_touches", deferred=True)
        return None


@dataclass(frozen=True)
class ContactCheckResult:
    """What one contact check measured: ``worst_sdf`` m, the largest fingertip |SDF^| after
    Eq. 5; ``opposition_deg`` deg, :func:`stages.planning.opposition.opposition_angle` of the
    solved fingertip points on SDF^ (None: not measured)."""

    worst_sdf: float
    opposition_deg: float | None = None


class ContactCheck(Protocol):
    def check(self, q_hand: np.ndarray, T_world_palm: np.ndarray) -> ContactCheckResult: ...


class ContactReachFilter:
    """Rejects (deferred) a preshape whose contacts would not reach: Eq. 5 with alpha = 0 from
    its hand joints, then ``contact_out_of_reach`` when the worst fingertip |SDF^| (m,
    recorded) is above ``tolerance`` m; the solved contacts' opposition angle (deg) is
    recorded for the pool's ranking. Only failed checks use up the ``budget``; once it is
    spent, or with a budget of 0, every candidate passes unchecked. ``make_check`` builds the
    check (PointSDF) on first use."""

    name = "contact_reach"

    def __init__(
        self,
        make_check: Callable[[], ContactCheck],
        budget: int,
        tolerance: float,
    ):
        self.make_check = make_check
        self.budget = budget
        self.tolerance = tolerance
        self.check: ContactCheck | None = None

    @property
    def used(self) -> bool:
        """Whether the check was built (so its inputs were read)."""
        return self.check is not None

    def __call__(self, candidate: Candidate) -> Rejection | None:
        if self.budget <= 0:
            return None
        if self.check is None:
            self.check = self.make_check()
        measured = self.check.check(candidate.q_hand, candidate.T_world_palm)
        candidate.entry["contact_check_worst_sdf_m"] = measured.worst_sdf
        if measured.opposition_deg is not None:
            candidate.entry["contact_check_opposition_deg"] = measured.opposition_deg
        if measured.worst_sdf <= self.tolerance:
            return None
        self.budget -= 1
        return Rejection("contact_out_of_reach", deferred=True)


class ArmPathFilter:
    """Plans the arm path from ``q_start`` (7,) rad to the candidate's arm goal (RRT-Connect,
    ``seed``); rejects with the path status unless it is ``ok`` (recorded as ``path_status``)."""

    name = "arm_path"

    def __init__(self, q_start: np.ndarray, seed: int):
        self.q_start = q_start
        self.seed = seed

    def __call__(self, candidate: Candidate) -> Rejection | None:
        path = candidate.planner.plan(self.q_start, candidate.q_arm, seed=self.seed)
        candidate.path = path
        candidate.entry["path_status"] = path.status
        if candidate.planner.hand_clearance is not None:
            candidate.entry["path_sdf_checks"] = candidate.planner.sdf_checks
        if path.status != "ok":
            return Rejection(path.status)
        return None


class ContactReachCheck:
    """Eq. 5 with alpha = 0 on PointSDF from a candidate's hand joints, and the opposition of
    the solved fingertip points on SDF^ (the check of :class:`ContactReachFilter`); PointSDF is
    loaded from ``models_dir`` and the run folder's ``cloud.ply`` when this is made.

    Args:
        run_dir: run folder (``cloud.ply``, ``scene.json``'s perception).
        scene: the parsed ``scene.json``.
        models_dir: folder with ``pointsdf.pt``.
        seed: seeds PointSDF's resampling of the cloud.
        self_collision: checker shared with the solves (not closed here).
    """

    def __init__(
        self,
        run_dir: Path,
        scene: dict,
        models_dir: Path,
        seed: int,
        self_collision,
    ):
        from stages.planning.sdf_sources import build_sdf

        self.sdf, _ = build_sdf("pointsdf", scene, run_dir, models_dir, seed)
        self.self_collision = self_collision
        self.run_dir = run_dir
        self._hand_points = None
        self._palm_cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def check(self, q_hand: np.ndarray, T_world_palm: np.ndarray) -> ContactCheckResult:
        """The largest |SDF^| (m) over the four fingertips after the solve from ``q_hand`` (16,)
        rad with the palm at ``T_world_palm`` (4, 4) world, and the opposition angle (deg) of
        the solved fingertip points with SDF^'s gradients there as the outward normals."""
        from stages.planning.contact import ContactOptions, solve_contact
        from stages.planning.opposition import opposition_angle

        result = solve_contact(
            q_hand,
            T_world_palm,
            self.sdf,
            ContactOptions(alpha="zero"),
            self_collision=self.self_collision,
        )
        tips = np.asarray(result.fingertip_points, dtype=float)
        normals = self.sdf.query(tips).gradients
        return ContactCheckResult(
            worst_sdf=float(np.abs(result.sdf_at_fingertips).max()),
            opposition_deg=opposition_angle(tips, normals),
        )

    def hand_clearance(
        self, q_hand: np.ndarray, T_world_palm: np.ndarray, fingers: Iterable[int] | None = None
    ) -> float:
        """m; the smallest SDF^ over the hand's distal link and fingertip points
        (:func:`~stages.planning.contact_objective.distal_link_points`, about 2,900) at hand
        joints ``q_hand`` (16,) rad with the palm at ``T_world_palm`` (4, 4) world; with
        ``fingers`` (0-3: index, middle, ring, thumb), over those fingers' points only (inf for
        none). The points' palm-frame positions are computed once per ``q_hand``."""
        points, finger = self._palm_points(q_hand)
        if fingers is not None:
            points = points[np.isin(finger, list(fingers))]
            if not len(points):
                return math.inf
        R, t = np.asarray(T_world_palm, float)[:3, :3], np.asarray(T_world_palm, float)[:3, 3]
        return float(self.sdf.query(points @ R.T + t).values.min())

    def _palm_points(self, q_hand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The hand points of :meth:`hand_clearance` at ``q_hand``: (K, 3) palm frame, m, and
        (K,) the finger (0-3) each rides on."""
        import torch

        from stages.planning.contact import shared_kinematics
        from stages.planning.contact_objective import distal_link_points

        q_hand = np.asarray(q_hand, float)
        key = q_hand.tobytes()
        if key not in self._palm_cache:
            kinematics = shared_kinematics()
            if self._hand_points is None:
                self._hand_points = distal_link_points(kinematics)[0]
            q = torch.as_tensor(q_hand, dtype=kinematics.dtype)[None]
            points = kinematics.link_points(q, self._hand_points, False).points[0].numpy()
            tips = kinematics.fingertips(q).points[0].numpy()
            self._palm_cache[key] = (
                np.concatenate([points, tips]),
                np.concatenate([self._hand_points.finger.cpu().numpy(), np.arange(4)]),
            )
        return self._palm_cache[key]


# ------------------------------------------------------------------------------------------
# the chain


def _apply(candidate: Candidate, filters: Sequence[CandidateFilter]) -> tuple[int, Rejection]:
    """Run ``filters`` in order on ``candidate``; the index and rejection of the first that
    rejects it, or (-1, None). The candidate's planner is closed afterwards."""
    try:
        for i, check in enumerate(filters):
            rejection = check(candidate)
            if rejection is not None:
                return i, rejection
        return -1, None
    finally:
        candidate.close()


def _reject(candidate: Candidate, rejection: Rejection) -> None:
    candidate.entry["rejected"] = rejection.reason
    candidate.entry.update(rejection.details)


def select_candidate(
    candidates: Iterable[Candidate],
    filters: Sequence[CandidateFilter],
    pool: int = 1,
    score: Callable[[Candidate], float] | None = None,
    after_ranking: int = 0,
) -> Selection:
    """The first of ``candidates`` (in order, drawn lazily) that passes every filter, or the
    fallback (see the module docstring). Every candidate drawn is tried and gets exactly one
    verdict; none after the chosen one is drawn.

    With ``pool`` > 1 and a ``score``, up to ``pool`` candidates that pass the filters are
    drawn and the one of lowest ``score`` (the first on a tie) is chosen; the others get the
    rejection ``outscored``. The last ``after_ranking`` filters (the costly arm path) then run
    only on the pool, best score first, until one passes: the others of the pool are
    ``outscored`` unscreened, a pool member they reject gets their rejection, and when they
    reject the whole pool, the candidates after it are drawn one at a time through every
    filter."""
    ranked = score is not None and pool > 1
    split = len(filters) - (after_ranking if ranked else 0)
    screening = _Screening(candidates, filters)
    chosen: Candidate | None = None
    passed = screening.draw(filters[:split], pool if ranked else 1)
    if passed and ranked:
        chosen = screening.best_of_pool(passed, score, split)
        if chosen is None:  # the costly filters rejected the whole pool: one at a time on
            chosen = next(iter(screening.draw(filters, 1)), None)
    elif passed:
        chosen = passed[0]
    if chosen is None and screening.deferred is not None:
        chosen = screening.fallback()
    return Selection(chosen, screening.tried, [screening.verdicts[id(c)] for c in screening.tried])


class _Screening:
    """One :func:`select_candidate`: the candidates drawn so far (``tried``), each one's
    :class:`Verdict` (by ``id``), and the first deferred rejection with the filter to resume
    at (``deferred``)."""

    def __init__(self, candidates: Iterable[Candidate], filters: Sequence[CandidateFilter]):
        self.filters = filters
        self.drawn = iter(candidates)
        self.tried: list[Candidate] = []
        self.verdicts: dict[int, Verdict] = {}
        self.deferred: tuple[Candidate, int] | None = None  # the candidate, the filter to resume at

    def reject(self, candidate: Candidate, at: int, rejection: Rejection) -> None:
        """Record ``rejection`` by ``filters[at]``; the first deferred one is kept."""
        _reject(candidate, rejection)
        name = self.filters[at].name
        self.verdicts[id(candidate)] = Verdict(
            candidate.rank, candidate.sample, rejection.reason, name
        )
        if rejection.deferred and self.deferred is None:
            self.deferred = (candidate, at + 1)

    def draw(self, chain: Sequence[CandidateFilter], wanted: int) -> list[Candidate]:
        """Draw candidates through ``chain`` (a prefix of ``filters``) until ``wanted`` pass."""
        passed: list[Candidate] = []
        for candidate in self.drawn:
            self.tried.append(candidate)
            at, rejection = _apply(candidate, chain)
            if rejection is None:
                passed.append(candidate)
                self.verdicts[id(candidate)] = Verdict(candidate.rank, candidate.sample, None)
                if len(passed) >= wanted:
                    break
                continue
            self.reject(candidate, at, rejection)
        return passed

    def best_of_pool(
        self, pool: list[Candidate], score: Callable[[Candidate], float], split: int
    ) -> Candidate | None:
        """The pool member of lowest ``score`` (the first on a tie) that passes the filters
        from ``filters[split]`` on, tried best score first; the members after it are
        ``outscored`` unscreened. None when those filters reject the whole pool."""
        tail = self.filters[split:]
        chosen = None
        for candidate in pool:
            candidate.entry["score"] = float(score(candidate))
        for candidate in sorted(pool, key=lambda c: c.entry["score"]):  # stable: first on a tie
            if chosen is not None:
                _reject(candidate, Rejection("outscored"))
                self.verdicts[id(candidate)] = Verdict(
                    candidate.rank, candidate.sample, "outscored", "score"
                )
                continue
            at, rejection = _apply(candidate, tail)
            if rejection is None:
                chosen = candidate
            else:
                self.reject(candidate, split + at, rejection)
        return chosen

    def fallback(self) -> Candidate | None:
        """The deferred candidate, when it passes the filters after the one that deferred it
        (its entry marked ``fallback``); None, with its rejection recorded, when it does not."""
        candidate, resume = self.deferred
        rest = self.filters[resume:]
        at, rejection = _apply(candidate, rest)
        chosen = None
        if rejection is None:
            candidate.entry["rejected"] = None
            candidate.entry["fallback"] = True
            chosen = candidate
            verdict = Verdict(candidate.rank, candidate.sample, None, fallback=True)
        else:
            _reject(candidate, rejection)
            verdict = Verdict(candidate.rank, candidate.sample, rejection.reason, rest[at].name)
        self.verdicts[id(candidate)] = verdict
        log.debug("no candidate passed every check; fallback rank %d: %s", candidate.rank, verdict)
        return chosen


ARM_IK_RESTARTS = 12
"""Starts of the one batched arm IK over a plan's candidate palm poses."""
PRESHAPE_CLEARANCE = 0.004
"""m a preshape's robot keeps from the table (and the hand's palm from the box): the default
of ``plan-preshape``'s ``clearance``."""


def candidate_poses(x: np.ndarray, T_world_object: np.ndarray, kin, seed: int, lift_height: float):
    """The candidates of (C, 14) preshapes ``x`` (palm pose in the object frame, m and rad,
    then 8 hand joints, rad): ``(T_object_palm, T_world_palm, q_hands, ik, lift)``, the palm
    poses (C, 4, 4), the hand joints (C, 16) rad, one batched arm IK of the palm poses
    (``seed``) and the lift of ``lift_height`` m from each IK solution (None when 0).
    ``T_world_object`` (4, 4) the perceived box; ``kin`` a
    :class:`stages.robot.kinematics.RobotKinematics`."""
    import torch

    from stages.planning import preshape_optimiser as po
    from stages.robot.arm_ik import ArmIK
    from stages.robot.lift import plan_lift

    T_object_palm = po.pose_matrix(torch.as_tensor(x[:, :6])).numpy()
    T_world_palm = T_world_object @ T_object_palm
    q_hands = po.hand_joints(torch.as_tensor(x[:, 6:])).numpy()
    ik = ArmIK(kin, restarts=ARM_IK_RESTARTS).solve(
        T_world_palm, seed=seed, q_preferred=np.zeros(7)
    )
    # the lift must be executable from the grasp configuration too (beyond the paper: 11 of 54
    # executed grasps of the first full evaluation could not lift, a joint at its limit)
    lift = plan_lift(ik.q_arm, lift_height, kin) if lift_height > 0 else None
    return T_object_palm, T_world_palm, q_hands, ik, lift
