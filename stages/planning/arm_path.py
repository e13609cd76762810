"""A collision-free arm path to the preshape: OMPL's RRT-Connect in the 7-D joint space.

As the paper (§V-D), the obstacles are the table and the perceived object's bounding box (the
box of the object frame with the perceived size, slightly inflated); the hand rides along at the
preshape joints. A state is valid when no robot link above the base (which stands on the table)
comes within ``clearance`` of an obstacle and the robot does not touch itself (PyBullet's
self-collision, with the URDF's allowed pairs filtered, as in :class:`~stages.sim.world.World`).
The goal state itself sits next to the object: there the *uninflated* box is the obstacle and
the fingers' distal links (2, 3 and the BioTac) are exempt, since a preshape may already reach
around the box (the contact planner closes them from there); the same rule holds within
``approach`` rad of the goal in every joint, the final approach. Elsewhere the inflated box
applies to every link (:meth:`ArmPathPlanner.valid_on_path`). Beyond the paper (with a
``hand_clearance``, as plan-preshape gives with ``approach_sdf``): on a planned path, where that
exemption applies and a distal finger link comes within ``sdf_trigger`` of the box, those
fingers must keep ``clearance`` from SDF^, the estimated whole object, or as much as the hand
has at the goal where that is less (the goal itself is never refused for it: the preshape's
nearness to the object is the contact planner's start). The box is a coarse stand-in: the
fingers it exempts can touch the object on the approach (measured: docs/design-measurements.md,
"The arm path's goal box").

The work is counted, not timed: the search stops after ``max_checks`` state-validity checks and
the shortcutting after ``simplify_checks``, so the same seed gives the same path, bit for bit,
on an idle or a loaded machine; a wall-clock ``timeout`` far above normal is only a safety net
(status ``timeout``). A motion is valid when its states every ``resolution`` x the joint space's
extent are; the returned, interpolated path is checked again by that rule (every waypoint and
the states between them), and one that fails is planned again with 4x denser motion checks
(``REPAIR_SEGMENT_FACTOR``); if that one fails too, the status is ``no_path``.

OMPL is imported only here, lazily: it prints reference-leak lines at interpreter exit.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pybullet as p

from stages.robot.description import PALM_LINK, arm_joint_limits

log = logging.getLogger(__name__)

FINGER_PREFIXES = ("index_", "middle_", "ring_", "thumb_")
REPAIR_SEGMENT_FACTOR = 4
"""Motion checks per ``resolution`` step of the plan made again when a path fails its check."""
_BOUNDS_EPS = float(np.finfo(float).eps)  # OMPL's RealVectorBounds test (satisfiesBounds)


@dataclass(frozen=True)
class ArmPathOptions:
    """Settings of :class:`ArmPathPlanner`."""

    max_checks: int = 20_000
    """State-validity checks one RRT-Connect search may spend (its budget, counted in work so
    that the result does not depend on the machine's load; about 3 s on one idle core). It
    looks at the budget between iterations, so it may overrun by one iteration's checks. Set
    well above what successful searches take (measured: docs/design-measurements.md,
    "ArmPathOptions.max_checks")."""
    simplify_checks: int = 20_000
    """State-validity checks the shortcutting of a found path may spend at most; it ends by
    itself, with no shortcut left to find, well before (measured: docs/design-measurements.md,
    "ArmPathOptions.max_checks")."""
    timeout: float = 60.0
    """s of wall time a plan may take at most: a safety net far above what the budgets cost
    (status ``timeout``, no path, as its result would depend on the machine's load)."""
    clearance: float = 0.005
    """m the robot keeps from the table and the box along the path."""
    box_inflation: float = 0.01
    """m added to every side of the perceived box for the motion (not for the goal)."""
    resolution: float = 0.002
    """OMPL's longest valid segment, as a fraction of the joint space's extent (13.4 rad for the
    LBR4: a check every 0.027 rad): fine enough that a planned path breaks the obstacle rule
    between its checks by a few mm at most, for 3x the checks of 0.01 (measured:
    docs/design-measurements.md, "ArmPathOptions.resolution")."""
    waypoints: int = 40
    """States of the returned (interpolated) path."""
    sdf_trigger: float = 0.03
    """m; with a ``hand_clearance``, a state of the final approach whose exempt finger links
    come this close to the goal box is checked against SDF^ (the box from one view may be
    smaller than the object, so the trigger reaches beyond it)."""
    approach: float = 0.15
    """rad; within this of the goal in every joint (the final approach) the goal's obstacle rule
    applies: several motion checks wide, so that a path cannot jump the band between two checks
    and the goal of a tall object is not a pocket the search cannot leave (measured:
    docs/design-measurements.md, "ArmPathOptions.approach")."""


@dataclass
class ArmPath:
    """A planned arm motion.

    Attributes:
        status: ``ok`` / ``start_invalid`` (in collision or beyond the joint limits) /
            ``goal_invalid`` (the same for the goal) / ``no_path`` (none within the budget) /
            ``timeout`` (the wall-clock safety net was hit).
        q: (K, 7) joint waypoints, rad, start to goal (empty unless ok).
        planning_time: s of wall time (informative only: the work is ``checks``).
        length: joint-space length, rad.
        checks: state-validity checks the plan used (search, shortcutting, final check).
        search_checks: of which RRT-Connect's search (the part ``max_checks`` bounds).
    """

    status: str
    q: np.ndarray
    planning_time: float
    length: float
    checks: int = 0
    search_checks: int = 0


_OMPL_SEED: list[int] = []


def _seed_ompl(ou, seed: int) -> None:
    """Seed OMPL's global RNG. OMPL accepts this once per process, before its first sample, so
    a path is reproducible for the first plan of a process (one CLI call; ``evaluate`` runs each
    episode in a fresh worker process); later plans in the same process continue the stream."""
    if _OMPL_SEED:
        if _OMPL_SEED[0] != seed:
            log.info(
                "OMPL was seeded with %d in this process; seed %d is ignored", _OMPL_SEED[0], seed
            )
        return
    ou.RNG.setSeed(int(seed) % (2**31 - 2) + 1)
    _OMPL_SEED.append(seed)


def within_joint_limits(q_arm: np.ndarray) -> bool:
    """True when ``q_arm`` (7,) rad is finite and within the arm's joint limits (OMPL's bounds
    test: the goal of a search must pass it to be sampled at all)."""
    q = np.asarray(q_arm, dtype=float)
    lower, upper = arm_joint_limits().T
    return bool(
        np.all(np.isfinite(q))
        and np.all(q >= lower - _BOUNDS_EPS)
        and np.all(q <= upper + _BOUNDS_EPS)
    )


class _Budget:
    """A planner termination condition that counts work: True (stop) once ``limit`` checks
    were made since it was set, or past the wall-clock ``deadline`` (s, ``perf_counter``)."""

    def __init__(self, planner: ArmPathPlanner, limit: int, deadline: float):
        self.planner, self.limit, self.deadline = planner, limit, deadline
        self.start = planner.checks
        self.timed_out = False

    @property
    def used(self) -> int:
        return self.planner.checks - self.start

    def __call__(self) -> bool:
        if time.perf_counter() > self.deadline:
            self.timed_out = True
        return self.timed_out or self.used >= self.limit


class ArmPathPlanner:
    """Validity checking in a PyBullet world and RRT-Connect.

    Args:
        world: a :class:`~stages.sim.world.World` with the full robot (its table is used).
        T_world_box: (4, 4) the perceived object frame; size: (3,) m, the box's extents.
        q_hand: (16,) hand joints kept during the motion.
        options: planner settings.
        hand_clearance: optional; ``(palm pose (4, 4) world, fingers)`` -> the smallest SDF^
            (m) over those fingers' (0-3: index, middle, ring, thumb) distal link and fingertip
            points at ``q_hand`` (see the module docstring); None: the paper's box rule alone.
    """

    def __init__(
        self,
        world,
        T_world_box: np.ndarray,
        size: np.ndarray,
        q_hand: np.ndarray,
        options: ArmPathOptions | None = None,
        hand_clearance: Callable[[np.ndarray, set[int]], float] | None = None,
    ):
        from scipy.spatial.transform import Rotation

        self.world, self.options = world, options or ArmPathOptions()
        self.hand_clearance = hand_clearance
        self._sdf_floor: float | None = None  # m, the SDF^ clearance the current plan keeps
        self.sdf_checks = 0
        """States checked against SDF^ so far (a part of :attr:`checks`)."""
        c = world.client
        self._q_hand = np.asarray(q_hand, dtype=float)
        quat = Rotation.from_matrix(np.asarray(T_world_box)[:3, :3]).as_quat().tolist()
        pos = np.asarray(T_world_box)[:3, 3].tolist()
        self.boxes = {}
        for key, pad in (("goal", 0.0), ("motion", self.options.box_inflation)):
            half = (0.5 * np.asarray(size, dtype=float) + pad).tolist()
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
            body = p.createMultiBody(0.0, shape, -1, pos, quat, physicsClientId=c)
            # the box is an obstacle for queries only: it must not push anything in simulation
            p.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=c)
            self.boxes[key] = body
        base = {world.link_index[n] for n in ("lbr4_base_link", "lbr4_0_link")}
        self._base_links = base  # they stand on the table
        self._finger_links = {
            i
            for name, i in world.link_index.items()
            if name.startswith(FINGER_PREFIXES)
            and not name.endswith("_1")
            and not name.endswith("_0")
        }
        self._finger_of_link = {
            i: next(f for f, prefix in enumerate(FINGER_PREFIXES) if name.startswith(prefix))
            for name, i in world.link_index.items()
            if i in self._finger_links
        }
        self.checks = 0
        """State-validity checks made so far (:meth:`valid` calls), the planner's unit of work."""
        world.reset_joints(self._q_hand, None)  # the hand keeps the preshape; the arm moves

    def close(self) -> None:
        for body in self.boxes.values():
            p.removeBody(body, physicsClientId=self.world.client)
        self.boxes = {}

    def clear_of_table(self, q_arm: np.ndarray) -> bool:
        """True when every robot link above the base keeps ``clearance`` from the table."""
        self._set_arm(q_arm)
        return self.world.robot_clear([self.world.table], self.options.clearance)

    def _set_arm(self, q_arm: np.ndarray) -> None:
        """Put the arm at ``q_arm`` (7,) rad (no dynamics) for the queries that follow."""
        w = self.world
        p.resetJointStatesMultiDof(
            w.robot, w.arm_joints, [[float(v)] for v in q_arm], physicsClientId=w.client
        )

    def valid(self, q_arm: np.ndarray, box: str = "motion") -> bool:
        """True when the robot at ``q_arm`` (7,) rad clears the table, the box and itself."""
        w, c = self.world, self.world.client
        self.checks += 1
        self._set_arm(q_arm)
        d = self.options.clearance
        for hit in p.getClosestPoints(w.robot, w.table, d, physicsClientId=c):
            if hit[3] not in self._base_links:
                return False
        ignored = self._finger_links if box == "goal" else set()
        sdf_rule = box == "goal" and self._sdf_floor is not None
        # with the SDF^ rule the query reaches further, to find the exempt fingers near the box
        reach = max(d, self.options.sdf_trigger) if sdf_rule else d
        near: set[int] = set()  # fingers whose exempt links come within reach of the box
        for hit in p.getClosestPoints(w.robot, self.boxes[box], reach, physicsClientId=c):
            if hit[3] in ignored:
                near.add(self._finger_of_link[hit[3]])
            elif not sdf_rule or hit[8] < d:
                return False
        if sdf_rule and near and not self._clear_of_sdf(near):
            return False
        p.performCollisionDetection(physicsClientId=c)
        return not p.getContactPoints(w.robot, w.robot, physicsClientId=c)

    def _clear_of_sdf(self, fingers: set[int]) -> bool:
        """The hand's ``fingers`` (0-3), at the arm joints just set, keep ``clearance`` from
        SDF^."""
        self.sdf_checks += 1
        palm = self.world.link_pose(PALM_LINK).matrix()
        return self.hand_clearance(palm, fingers) >= self._sdf_floor

    def valid_on_path(self, q_arm: np.ndarray, q_goal: np.ndarray) -> bool:
        """The rule for a state ``q_arm`` (7,) rad of a path into ``q_goal`` (7,) rad: the goal's
        box (uninflated, distal finger links exempt) within ``options.approach`` of the goal in
        every joint, the inflated box elsewhere."""
        near_goal = np.abs(np.asarray(q_arm) - np.asarray(q_goal)).max() < self.options.approach
        return self.valid(q_arm, box="goal" if near_goal else "motion")

    def plan(self, q_start: np.ndarray, q_goal: np.ndarray, seed: int = 0) -> ArmPath:
        """RRT-Connect from ``q_start`` to ``q_goal`` (7,) rad; the path is simplified,
        interpolated to ``options.waypoints`` states and checked (see the module docstring).
        A start or goal beyond the joint limits or in collision is refused before any search
        (``start_invalid`` / ``goal_invalid``); ``no_path`` when a search spends its
        ``max_checks``, ``timeout`` past ``options.timeout`` s of wall time."""
        t0, c0 = time.perf_counter(), self.checks
        start, goal = (np.asarray(q, dtype=float).reshape(7) for q in (q_start, q_goal))

        def result(status: str, q=None, length: float = 0.0, search: int = 0) -> ArmPath:
            q = np.zeros((0, 7)) if q is None else q
            return ArmPath(status, q, time.perf_counter() - t0, length, self.checks - c0, search)

        if not (within_joint_limits(start) and self.valid(start)):
            return result("start_invalid")
        if not (within_joint_limits(goal) and self.valid(goal, box="goal")):
            return result("goal_invalid")
        self._sdf_floor = self._goal_sdf_floor(goal)
        try:
            return self._plan(start, goal, seed, result, t0)
        finally:
            self._sdf_floor = None

    def _goal_sdf_floor(self, goal: np.ndarray) -> float | None:
        """m, the SDF^ clearance a path into ``goal`` (7,) keeps (None: no SDF^ rule): the
        ``clearance``, or the hand's own at the goal less 1 mm where that is smaller."""
        if self.hand_clearance is None:
            return None
        self._set_arm(goal)
        at_goal = self.hand_clearance(self.world.link_pose(PALM_LINK).matrix(), {0, 1, 2, 3})
        return min(self.options.clearance, at_goal - 1e-3)

    def _plan(self, start, goal, seed: int, result, t0: float) -> ArmPath:
        """The search (and its repair) of :meth:`plan`, for a valid start and goal."""
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        _seed_ompl(ou, seed)
        deadline = t0 + self.options.timeout
        search = 0
        for factor in (1, REPAIR_SEGMENT_FACTOR):
            status, q, used = self._search(start, goal, factor, deadline)
            search += used
            if status != "ok":
                return result(status, search=search)
            if self._follows_rule(q, goal):
                length = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
                return result("ok", q, length, search)
            log.info("arm path: a segment fails the validity rule; planning again, denser checks")
        log.warning("arm path: no path that keeps the validity rule between its checks")
        return result("no_path", search=search)

    def _search(self, start, goal, factor: int, deadline: float) -> tuple[str, np.ndarray, int]:
        """One RRT-Connect search and shortcutting, motion checks ``factor`` times denser than
        ``resolution``; (status, (K, 7) waypoints, search checks)."""
        from ompl import base as ob
        from ompl import geometric as og

        opts = self.options
        space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for i, (lo, hi) in enumerate(arm_joint_limits()):
            bounds.setLow(i, float(lo))
            bounds.setHigh(i, float(hi))
        space.setBounds(bounds)
        space.setLongestValidSegmentFraction(opts.resolution)
        space.setValidSegmentCountFactor(int(factor))
        setup = og.SimpleSetup(space)
        setup.setStateValidityChecker(
            lambda state: self.valid_on_path(np.array([state[i] for i in range(7)]), goal)
        )
        s0, s1 = space.allocState(), space.allocState()
        for i in range(7):
            s0[i], s1[i] = float(start[i]), float(goal[i])
        setup.setStartAndGoalStates(s0, s1)
        si = setup.getSpaceInformation()
        setup.setPlanner(og.RRTConnect(si))
        budget = _Budget(self, opts.max_checks, deadline)
        # no polling period: a PTC with one evaluates the callable in a thread (it deadlocks)
        solved = setup.solve(ob.PlannerTerminationCondition(budget))
        used = budget.used
        if budget.timed_out:
            return "timeout", np.zeros((0, 7)), used
        if not (solved and setup.haveExactSolutionPath()):
            return "no_path", np.zeros((0, 7)), used
        path = og.PathGeometric(setup.getSolutionPath())
        shortcut = _Budget(self, opts.simplify_checks, deadline)
        og.PathSimplifier(si).simplify(path, ob.PlannerTerminationCondition(shortcut))
        if shortcut.timed_out:
            return "timeout", np.zeros((0, 7)), used
        path.interpolate(opts.waypoints)
        q = np.array([[path.getState(k)[i] for i in range(7)] for k in range(path.getStateCount())])
        q[0], q[-1] = start, goal
        return "ok", q, used

    def _follows_rule(self, q: np.ndarray, goal: np.ndarray) -> bool:
        """True when every waypoint of ``q`` (K, 7) rad after the first, and the states between
        consecutive ones every ``resolution`` x the joint space's extent (the states OMPL's
        motion check takes), keep the rule of :meth:`valid_on_path`."""
        lower, upper = arm_joint_limits().T
        step = self.options.resolution * float(np.linalg.norm(upper - lower))
        for a, b in zip(q[:-1], q[1:], strict=True):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
            if not all(self.valid_on_path(a + (b - a) * (j / n), goal) for j in range(1, n + 1)):
                return False
        return True
