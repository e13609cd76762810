"""RRT-Connect arm paths (``ArmPathPlanner``) in the full robot's world: around a box, into an
approach goal, the refused start and goal states, the work budget and the wall-clock safety
net, the final check of the returned path, and the same path from the same seed in two
processes, one of them on a loaded machine.

The scene: an 8 x 8 x 16 cm box on the table at (0.62, 0, 0.08) m; the arm at ``MID`` has the
open hand in the box, and turning joint 0 by +-0.6 rad from there swings it clear on either
side, so the straight joint-space line between the two sides is blocked.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from stages.planning import arm_path
from stages.planning.arm_path import ArmPathOptions, ArmPathPlanner, within_joint_limits
from stages.robot.description import arm_joint_limits
from stages.robot.joints import HAND_OPEN
from stages.sim.world import World

REPO = Path(__file__).resolve().parents[2]
BOX_SIZE = np.array([0.08, 0.08, 0.16])
MID = np.array([0.0, -0.7, 0.0, 1.4, 0.0, -1.0, 0.0])  # rad: the open hand inside the box
E0 = np.eye(7)[0]
LEFT, RIGHT = MID - 0.6 * E0, MID + 0.6 * E0  # clear of the box, table and self
APPROACH = MID + 0.185 * E0  # fingertips inside the inflated box, clear of the real one
COARSE = ArmPathOptions(resolution=0.01)  # the old default: ~6 % of its raw paths broke the rule
LOWER, UPPER = arm_joint_limits().T
STEP = ArmPathOptions().resolution * float(np.linalg.norm(UPPER - LOWER))  # rad between checks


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
    planner = ArmPathPlanner(world, _box_pose(), BOX_SIZE, HAND_OPEN)
    yield planner
    planner.close()


@pytest.fixture
def make_planner(world):
    made = []

    def make(options: ArmPathOptions) -> ArmPathPlanner:
        made.append(ArmPathPlanner(world, _box_pose(), BOX_SIZE, HAND_OPEN, options))
        return made[-1]

    yield make
    for planner in made:
        planner.close()


def _bad_states(planner: ArmPathPlanner, q: np.ndarray, goal: np.ndarray, step: float) -> int:
    """States of the path ``q`` (K, 7) rad, its waypoints and the states between them every
    ``step`` rad at most, that break the planner's rule (:meth:`valid_on_path`)."""
    bad = sum(not planner.valid_on_path(x, goal) for x in q)
    for a, b in zip(q[:-1], q[1:], strict=True):
        n = int(np.ceil(np.linalg.norm(b - a) / step))
        bad += sum(not planner.valid_on_path(a + (b - a) * (j / n), goal) for j in range(1, n))
    return bad


def test_the_scene_blocks_the_straight_line(planner):
    assert planner.valid(LEFT) and planner.valid(RIGHT, box="goal")
    assert not planner.valid(MID) and not planner.valid(MID, box="goal")
    line = np.linspace(LEFT, RIGHT, 61)
    assert sum(not planner.valid(q) for q in line) >= 5


def test_path_goes_around_the_box_from_start_to_goal(planner):
    checks = planner.checks
    path = planner.plan(LEFT, RIGHT, seed=0)
    used = planner.checks - checks
    assert path.status == "ok"
    assert path.q.shape == (ArmPathOptions().waypoints, 7)
    np.testing.assert_array_equal(path.q[0], LEFT)
    np.testing.assert_array_equal(path.q[-1], RIGHT)
    assert np.all(path.q >= LOWER) and np.all(path.q <= UPPER)
    assert _bad_states(planner, path.q, RIGHT, STEP) == 0  # the rule, between waypoints too
    steps = np.linalg.norm(np.diff(path.q, axis=0), axis=1)
    assert path.length == pytest.approx(steps.sum(), rel=1e-12)
    assert path.length > 1.2 + 0.05  # a detour: the straight line (1.2 rad) is blocked
    assert steps.max() < 0.5 * path.length  # interpolated, not two long jumps
    # the work: every check of the plan is counted, the search's within its budget; the final
    # check alone takes at least one check per waypoint after the start
    assert path.checks == used
    assert 0 < path.search_checks <= ArmPathOptions().max_checks
    assert path.checks - path.search_checks >= ArmPathOptions().waypoints - 1
    assert 0.0 < path.planning_time < 10.0  # informative only; ~0.2 s on an idle core


def test_an_approach_goal_next_to_the_object_is_reached(planner):
    # the goal rule: fingertips may be inside the inflated box at and near the goal
    assert not planner.valid(APPROACH) and planner.valid(APPROACH, box="goal")
    assert planner.valid_on_path(APPROACH, APPROACH) and not planner.valid_on_path(APPROACH, RIGHT)
    path = planner.plan(RIGHT, APPROACH, seed=0)
    assert path.status == "ok"
    np.testing.assert_array_equal(path.q[[0, -1]], [RIGHT, APPROACH])
    assert _bad_states(planner, path.q, APPROACH, STEP) == 0
    # from the free side the straight line is valid: simplification finds it
    assert path.length == pytest.approx(np.linalg.norm(APPROACH - RIGHT), rel=1e-6)


def test_the_final_approach_keeps_the_exempt_fingers_off_sdf(world):
    """With a ``hand_clearance`` (SDF^ of the hand at a palm pose), a planned path's final
    approach must keep the fingers the box rule exempts ``clearance`` off SDF^, or as much as
    the hand has at the goal where that is less; the goal itself is never refused for it; away
    from the box SDF^ is not asked. The palm pose given is the palm link's world pose."""
    from stages.robot.description import PALM_LINK

    asked = []

    def inside(T, fingers):
        asked.append((T, fingers))
        return -0.01

    into = ArmPathPlanner(world, _box_pose(), BOX_SIZE, HAND_OPEN, hand_clearance=inside)
    try:
        assert into.valid(APPROACH, box="goal") and into.sdf_checks == 0  # not while planning
        into._sdf_floor = ArmPathOptions().clearance  # as a plan into a clear goal sets it
        assert not into.valid(APPROACH, box="goal") and into.sdf_checks == 1
        np.testing.assert_allclose(
            asked[-1][0][:3, 3], world.link_pose(PALM_LINK).position, atol=1e-9
        )
        assert asked[-1][1] and asked[-1][1] <= {0, 1, 2, 3}  # the fingers near the box
        assert into.valid(RIGHT, box="goal") and into.sdf_checks == 1  # away from the box
        assert not into.valid(APPROACH) and into.sdf_checks == 1  # the motion rule: the box
        into._sdf_floor = None
        # the goal has the hand 1 cm inside SDF^: paths keep that much (less 1 mm), not 4 mm
        assert into._goal_sdf_floor(APPROACH) == pytest.approx(-0.011)
        path = into.plan(RIGHT, APPROACH, seed=0)
        assert path.status == "ok" and into.sdf_checks > 1 and into._sdf_floor is None
    finally:
        into.close()
    clear = ArmPathPlanner(
        world, _box_pose(), BOX_SIZE, HAND_OPEN, hand_clearance=lambda T, fingers: 0.02
    )
    try:
        assert clear._goal_sdf_floor(APPROACH) == ArmPathOptions().clearance
    finally:
        clear.close()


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
    assert planner.checks - checks <= 2 and path.checks == planner.checks - checks
    assert path.search_checks == 0  # refused before any search
    assert path.planning_time < 0.5


@pytest.mark.parametrize(
    ("joint", "beyond", "which"),
    [(6, +0.3, "goal"), (0, -0.01, "goal"), (3, +1e-6, "start"), (1, np.nan, "goal")],
    ids=["goal-joint6-above", "goal-joint0-below", "start-joint3-above", "goal-nan"],
)
def test_a_state_beyond_the_joint_limits_is_refused_up_front(planner, joint, beyond, which):
    q = (RIGHT if which == "goal" else LEFT).copy()
    q[joint] = np.nan if np.isnan(beyond) else (UPPER if beyond > 0 else LOWER)[joint] + beyond
    assert not within_joint_limits(q)
    checks = planner.checks
    path = planner.plan(q, RIGHT, seed=0) if which == "start" else planner.plan(LEFT, q, seed=0)
    assert path.status == f"{which}_invalid"
    assert path.q.shape == (0, 7) and path.search_checks == 0
    assert planner.checks - checks == (1 if which == "goal" else 0)  # the start's check only
    assert path.planning_time < 0.5  # not a search until the budget is spent


def test_the_joint_limits_themselves_are_within():
    assert within_joint_limits(LOWER) and within_joint_limits(UPPER)
    assert within_joint_limits(np.zeros(7))


def test_the_search_stops_when_its_budget_of_checks_is_spent(make_planner):
    # with the box inflated by 0.3 m every state just outside a 0.05 rad approach box is in
    # collision: the goal is a pocket no search can enter
    planner = make_planner(ArmPathOptions(box_inflation=0.3, approach=0.05, max_checks=3000))
    back = MID - 2.0 * E0  # the hand behind the robot, clear of the inflated box
    assert planner.valid(back) and planner.valid(RIGHT, box="goal") and not planner.valid(RIGHT)
    path = planner.plan(back, RIGHT, seed=0)
    assert path.status == "no_path" and path.q.shape == (0, 7)
    # RRT-Connect looks at its budget between iterations: it may overrun by one iteration (one
    # extension of at most its range, 2.7 rad, and a connection attempt)
    assert 3000 <= path.search_checks < 3000 + 600
    assert path.checks == path.search_checks + 2  # start and goal; nothing to shortcut


def test_the_wall_clock_safety_net_is_a_distinct_status(make_planner):
    planner = make_planner(ArmPathOptions(timeout=0.0))
    path = planner.plan(LEFT, RIGHT, seed=0)
    assert path.status == "timeout" and path.q.shape == (0, 7)
    assert path.search_checks < 600  # stopped at the first look at the budget


def test_the_returned_path_keeps_the_rule_at_a_coarse_resolution(make_planner):
    # at 0.01 (a check every 0.13 rad) some paths come out of the shortcutting with states
    # between checks inside the inflated box; the final check plans those again, denser
    planner = make_planner(COARSE)
    coarse_step = COARSE.resolution * float(np.linalg.norm(UPPER - LOWER))
    paths = [planner.plan(LEFT, RIGHT, seed=0) for _ in range(8)]
    assert [path.status for path in paths] == ["ok"] * 8
    assert [_bad_states(planner, path.q, RIGHT, coarse_step) for path in paths] == [0] * 8


def test_a_path_that_fails_the_final_check_is_planned_again(make_planner, monkeypatch):
    planner = make_planner(ArmPathOptions())
    factors = []
    search = ArmPathPlanner._search

    def spy(self, start, goal, factor, deadline):
        factors.append(factor)
        return search(self, start, goal, factor, deadline)

    verdicts = iter([False, True])
    monkeypatch.setattr(ArmPathPlanner, "_search", spy)
    monkeypatch.setattr(ArmPathPlanner, "_follows_rule", lambda self, q, goal: next(verdicts))
    path = planner.plan(LEFT, RIGHT, seed=0)
    assert path.status == "ok" and path.q.shape == (ArmPathOptions().waypoints, 7)
    assert factors == [1, arm_path.REPAIR_SEGMENT_FACTOR]  # again, motion checks 4x as dense
    assert next(verdicts, "spent") == "spent"  # both paths were checked

    monkeypatch.setattr(ArmPathPlanner, "_follows_rule", lambda self, q, goal: False)
    path = planner.plan(LEFT, RIGHT, seed=0)
    assert path.status == "no_path" and path.q.shape == (0, 7)
    assert factors == [1, arm_path.REPAIR_SEGMENT_FACTOR] * 2


def test_the_final_check_rejects_a_path_through_the_box(planner):
    through = np.linspace(LEFT, RIGHT, 5)  # waypoints 0.3 rad apart, the middle one in the box
    assert not planner._follows_rule(through, RIGHT)
    around = np.array([RIGHT, APPROACH])
    checks = planner.checks
    assert planner._follows_rule(around, APPROACH)
    assert planner.checks - checks == int(np.ceil(np.linalg.norm(APPROACH - RIGHT) / STEP))


_PLAN_ONCE = """
import hashlib, json, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_arm_path import BOX_SIZE, LEFT, RIGHT, _box_pose
from stages.planning.arm_path import ArmPathPlanner
from stages.robot.joints import HAND_OPEN
from stages.sim.world import World
with World(robot="full") as world:
    planner = ArmPathPlanner(world, _box_pose(), BOX_SIZE, HAND_OPEN)
    path = planner.plan(LEFT, RIGHT, seed={seed})
print(json.dumps({{"status": path.status, "checks": path.checks, "time": path.planning_time,
                  "sha": hashlib.sha256(np.ascontiguousarray(path.q).tobytes()).hexdigest()}}))
"""


def _plan_in_a_process(seed: int) -> dict:
    code = _PLAN_ONCE.format(tests=str(Path(__file__).parent), seed=seed)
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_same_seed_gives_the_same_path_in_another_process_under_load():
    idle = _plan_in_a_process(seed=3)
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.2)
        loaded = _plan_in_a_process(seed=3)
    finally:
        burner.kill()
        burner.wait()
    assert idle["status"] == loaded["status"] == "ok"
    assert idle["checks"] == loaded["checks"]
    assert idle["sha"] == loaded["sha"]  # bit for bit
    other = _plan_in_a_process(seed=4)
    assert other["sha"] != idle["sha"]  # the seed does matter


def test_close_removes_the_obstacle_boxes(world):
    before = p.getNumBodies(physicsClientId=world.client)
    planner = ArmPathPlanner(world, _box_pose(), BOX_SIZE, HAND_OPEN)
    assert p.getNumBodies(physicsClientId=world.client) == before + 2  # goal and motion box
    planner.close()
    assert p.getNumBodies(physicsClientId=world.client) == before
