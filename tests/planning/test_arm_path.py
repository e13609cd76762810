"""RRT-Connect arm paths (``ArmPathPlanner``) in the full robot's world: around a box, into an
approach goal, and the refused start and goal states.

The scene: an 8 x 8 x 16 cm box on the table at (0.62, 0, 0.08) m; the arm at ``MID`` has the
open hand in the box, and turning joint 0 by +-0.6 rad from there swings it clear on either
side, so the straight joint-space line between the two sides is blocked.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from stages.planning.arm_path import ArmPathOptions, ArmPathPlanner
from stages.robot.description import arm_joint_limits
from stages.robot.joints import HAND_OPEN
from stages.sim.world import World

BOX_SIZE = np.array([0.08, 0.08, 0.16])
MID = np.array([0.0, -0.7, 0.0, 1.4, 0.0, -1.0, 0.0])  # rad: the open hand inside the box
E0 = np.eye(7)[0]
LEFT, RIGHT = MID - 0.6 * E0, MID + 0.6 * E0  # clear of the box, table and self
APPROACH = MID + 0.185 * E0  # fingertips inside the inflated box, clear of the real one
# OMPL checks a motion every `resolution` x the joint space's extent (13.4 rad): the default
# 0.01 (0.13 rad) lets ~5 % of paths graze the clearance between checks (not tested: random);
# 0.002 keeps the test's waypoints valid in every run tried (0 of 100).
FINE = ArmPathOptions(resolution=0.002)


def _box_pose() -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [0.62, 0.0, 0.08]
    return T


@pytest.fixture(scope="module")
def world():
    with World(robot="full") as w:
        yield w


@pytest.fixture(scope="module")
def planner(world):
    planner = ArmPathPlanner(world, _box_pose(), BOX_SIZE, HAND_OPEN, FINE)
    yield planner
    planner.close()


def _valid_as_planned(planner: ArmPathPlanner, q: np.ndarray, goal: np.ndarray) -> bool:
    """The planner's own rule: the goal's (uninflated, fingertips exempt) box within 0.05 rad
    of the goal in every joint, the inflated box elsewhere."""
    near_goal = np.abs(q - goal).max() < 0.05
    return planner.valid(q, box="goal" if near_goal else "motion")


def test_the_scene_blocks_the_straight_line(planner):
    assert planner.valid(LEFT) and planner.valid(RIGHT, box="goal")
    assert not planner.valid(MID) and not planner.valid(MID, box="goal")
    line = np.linspace(LEFT, RIGHT, 61)
    assert sum(not planner.valid(q) for q in line) >= 5


def test_path_goes_around_the_box_from_start_to_goal(planner):
    path = planner.plan(LEFT, RIGHT, seed=0)
    assert path.status == "ok"
    assert path.q.shape == (FINE.waypoints, 7)
    np.testing.assert_array_equal(path.q[0], LEFT)
    np.testing.assert_array_equal(path.q[-1], RIGHT)
    lower, upper = arm_joint_limits().T
    assert np.all(path.q >= lower) and np.all(path.q <= upper)
    bad = [k for k, q in enumerate(path.q) if not _valid_as_planned(planner, q, RIGHT)]
    assert bad == []
    steps = np.linalg.norm(np.diff(path.q, axis=0), axis=1)
    assert path.length == pytest.approx(steps.sum(), rel=1e-12)
    assert path.length > 1.2 + 0.05  # a detour: the straight line (1.2 rad) is blocked
    assert steps.max() < 0.5 * path.length  # interpolated, not two long jumps
    assert 0.0 < path.planning_time < 5.0  # solve (2 s at most) + simplify (0.5 s)


def test_an_approach_goal_next_to_the_object_is_reached(planner):
    # the goal rule: fingertips may be inside the inflated box at and near the goal
    assert not planner.valid(APPROACH) and planner.valid(APPROACH, box="goal")
    path = planner.plan(RIGHT, APPROACH, seed=0)
    assert path.status == "ok"
    np.testing.assert_array_equal(path.q[[0, -1]], [RIGHT, APPROACH])
    assert all(_valid_as_planned(planner, q, APPROACH) for q in path.q)
    # from the free side the straight line is valid: simplification finds it
    assert path.length == pytest.approx(np.linalg.norm(APPROACH - RIGHT), rel=1e-6)


@pytest.mark.parametrize(
    ("start", "goal", "status"),
    [
        (LEFT, MID, "goal_invalid"),  # the hand in the box
        (LEFT, MID + np.array([0.0, -0.8, 0.0, 0.0, 0.0, 0.0, 0.0]), "goal_invalid"),  # table
        (MID, RIGHT, "start_invalid"),
    ],
    ids=["goal-in-box", "goal-in-table", "start-in-box"],
)
def test_invalid_start_or_goal_is_reported_not_raised(planner, start, goal, status):
    checks = planner.checks
    path = planner.plan(start, goal, seed=0)
    assert path.status == status
    assert path.q.shape == (0, 7) and path.length == 0.0
    assert planner.checks - checks <= 2  # refused before any search
    assert path.planning_time < 0.5


def test_a_goal_beyond_the_joint_limits_gets_no_path(world):
    planner = ArmPathPlanner(
        world, _box_pose(), BOX_SIZE, HAND_OPEN, ArmPathOptions(timeout=0.2, resolution=0.002)
    )
    try:
        upper = arm_joint_limits()[:, 1]
        goal = RIGHT.copy()
        goal[6] = upper[6] + 0.3
        path = planner.plan(LEFT, goal, seed=0)
    finally:
        planner.close()
    assert path.status != "ok"  # today "no_path", after the whole timeout
    assert path.q.shape == (0, 7)


def test_close_removes_the_obstacle_boxes(world):
    before = p.getNumBodies(physicsClientId=world.client)
    planner = ArmPathPlanner(world, _box_pose(), BOX_SIZE, HAND_OPEN)
    assert p.getNumBodies(physicsClientId=world.client) == before + 2  # goal and motion box
    planner.close()
    assert p.getNumBodies(physicsClientId=world.client) == before
