"""A collision-free arm path to the preshape: OMPL's RRT-Connect in the 7-D joint space.

As the paper (§V-D), the obstacles are the table and the perceived object's bounding box (the
box of the object frame with the perceived size, slightly inflated); the hand rides along at the
preshape joints. A state is valid when no robot link above the base (which stands on the table)
comes within ``clearance`` of an obstacle and the robot does not touch itself (PyBullet's
self-collision, with the URDF's allowed pairs filtered, as in :class:`~stages.sim.world.World`).
The goal state itself sits next to the object: there the *uninflated* box is the obstacle and
the fingers' distal links (2, 3 and the BioTac) are exempt, since a preshape may already reach
around the box (the contact planner closes them from there); the same rule holds within 0.05
rad of the goal in every joint, the final approach. Elsewhere the inflated box applies to every
link.

OMPL is imported only here, lazily: it prints reference-leak lines at interpreter exit.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import pybullet as p

from stages.robot.description import arm_joint_limits

log = logging.getLogger(__name__)

FINGER_PREFIXES = ("index_", "middle_", "ring_", "thumb_")


@dataclass(frozen=True)
class ArmPathOptions:
    """Settings of :class:`ArmPathPlanner`."""

    timeout: float = 2.0
    """s of RRT-Connect planning time at most."""
    clearance: float = 0.005
    """m the robot keeps from the table and the box along the path."""
    box_inflation: float = 0.01
    """m added to every side of the perceived box for the motion (not for the goal)."""
    resolution: float = 0.01
    """OMPL's longest valid segment, as a fraction of the joint space's extent."""
    waypoints: int = 40
    """States of the returned (interpolated) path."""


@dataclass
class ArmPath:
    """A planned arm motion.

    Attributes:
        status: ``ok`` / ``start_invalid`` / ``goal_invalid`` / ``no_path``.
        q: (K, 7) joint waypoints, rad, start to goal (empty unless ok).
        planning_time: s.
        length: joint-space length, rad.
    """

    status: str
    q: np.ndarray
    planning_time: float
    length: float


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


class ArmPathPlanner:
    """Validity checking in a PyBullet world and RRT-Connect.

    Args:
        world: a :class:`~stages.sim.world.World` with the full robot (its table is used).
        T_world_box: (4, 4) the perceived object frame; size: (3,) m, the box's extents.
        q_hand: (16,) hand joints kept during the motion.
        options: planner settings.
    """

    def __init__(
        self,
        world,
        T_world_box: np.ndarray,
        size: np.ndarray,
        q_hand: np.ndarray,
        options: ArmPathOptions | None = None,
    ):
        from scipy.spatial.transform import Rotation

        self.world, self.options = world, options or ArmPathOptions()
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
        self.checks = 0
        world.reset_joints(self._q_hand, None)  # the hand keeps the preshape; the arm moves

    def close(self) -> None:
        for body in self.boxes.values():
            p.removeBody(body, physicsClientId=self.world.client)
        self.boxes = {}

    def clear_of_table(self, q_arm: np.ndarray) -> bool:
        """True when every robot link above the base keeps ``clearance`` from the table."""
        w, c = self.world, self.world.client
        p.resetJointStatesMultiDof(
            w.robot, w.arm_joints, [[float(v)] for v in q_arm], physicsClientId=c
        )
        return w.robot_clear([w.table], self.options.clearance)

    def valid(self, q_arm: np.ndarray, box: str = "motion") -> bool:
        """True when the robot at ``q_arm`` (7,) rad clears the table, the box and itself."""
        w, c = self.world, self.world.client
        self.checks += 1
        p.resetJointStatesMultiDof(
            w.robot, w.arm_joints, [[float(v)] for v in q_arm], physicsClientId=c
        )
        d = self.options.clearance
        for hit in p.getClosestPoints(w.robot, w.table, d, physicsClientId=c):
            if hit[3] not in self._base_links:
                return False
        ignored = self._finger_links if box == "goal" else set()
        for hit in p.getClosestPoints(w.robot, self.boxes[box], d, physicsClientId=c):
            if hit[3] not in ignored:
                return False
        p.performCollisionDetection(physicsClientId=c)
        return not p.getContactPoints(w.robot, w.robot, physicsClientId=c)

    def plan(self, q_start: np.ndarray, q_goal: np.ndarray, seed: int = 0) -> ArmPath:
        """RRT-Connect from ``q_start`` to ``q_goal`` (7,) rad; the path is simplified and
        interpolated to ``options.waypoints`` states."""
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou

        t0 = time.perf_counter()
        empty = np.zeros((0, 7))
        if not self.valid(q_start):
            return ArmPath("start_invalid", empty, time.perf_counter() - t0, 0.0)
        if not self.valid(q_goal, box="goal"):
            return ArmPath("goal_invalid", empty, time.perf_counter() - t0, 0.0)
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        _seed_ompl(ou, seed)
        space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for i, (lo, hi) in enumerate(arm_joint_limits()):
            bounds.setLow(i, float(lo))
            bounds.setHigh(i, float(hi))
        space.setBounds(bounds)
        space.setLongestValidSegmentFraction(self.options.resolution)
        setup = og.SimpleSetup(space)
        goal = np.asarray(q_goal, dtype=float)

        def is_valid(state) -> bool:
            q = np.array([state[i] for i in range(7)])
            # the last stretch into the goal may touch the inflated box: it is the approach
            near_goal = np.abs(q - goal).max() < 0.05
            return self.valid(q, box="goal" if near_goal else "motion")

        setup.setStateValidityChecker(is_valid)
        start, target = space.allocState(), space.allocState()
        for i in range(7):
            start[i], target[i] = float(q_start[i]), float(goal[i])
        setup.setStartAndGoalStates(start, target)
        setup.setPlanner(og.RRTConnect(setup.getSpaceInformation()))
        solved = setup.solve(self.options.timeout)
        if not (solved and setup.haveExactSolutionPath()):
            return ArmPath("no_path", empty, time.perf_counter() - t0, 0.0)
        setup.simplifySolution(min(0.5, self.options.timeout))
        path = setup.getSolutionPath()
        path.interpolate(self.options.waypoints)
        q = np.array([[path.getState(k)[i] for i in range(7)] for k in range(path.getStateCount())])
        q[0], q[-1] = q_start, goal
        length = float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())
        return ArmPath("ok", q, time.perf_counter() - t0, length)
