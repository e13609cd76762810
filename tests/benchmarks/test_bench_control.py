"""Controller compute per 10 ms control step (no physics) and the wall time of one episode."""

from __future__ import annotations

import numpy as np
import pytest

from stages.control.base import Observation
from stages.control.baselines import VelocityClosingController
from stages.control.closing import VisualTactileController
from stages.control.trajectory import plan_finger_trajectories
from stages.geometry.sdf import DistanceQuery
from stages.robot.joints import HAND_OPEN
from stages.robot.kinematics import HandKinematics

pytestmark = pytest.mark.bench


class _Plane:
    def query(self, points):
        return DistanceQuery(points[:, 2] - 0.1, np.tile([0.0, 0.0, 1.0], (len(points), 1)))


def _goal():
    q = HAND_OPEN.copy()
    q[[1, 2, 5, 6, 9, 10, 13, 14]] += 0.5
    return q


def test_pi_closing_compute_per_step(benchmark):
    """All K + k_bar + settle steps of pi, divided by their count (incl. the gradient step)."""
    plan = plan_finger_trajectories(HAND_OPEN, _goal())
    pi = VisualTactileController(plan.waypoints, np.eye(4), _Plane(), HandKinematics())
    none = np.zeros(4, dtype=bool)

    def closing():
        pi.reset(HAND_OPEN)
        k = 0
        while not pi.finished:
            k += 1
            pi.step(Observation(k, plan.waypoints[min(k, plan.steps)], none))
        return k

    steps = benchmark(closing)
    benchmark.extra_info["steps"] = steps
    benchmark.extra_info["per_step_s"] = benchmark.stats.stats.mean / steps
    assert benchmark.stats.stats.mean / steps < 1e-3


def test_b1_compute_per_step(benchmark):
    b1 = VelocityClosingController(HAND_OPEN, _goal(), "stall")
    b1.reset(HAND_OPEN)
    obs = Observation(20, HAND_OPEN, np.zeros(4, dtype=bool))
    benchmark(b1.step, obs)


def test_trajectory_planning(benchmark):
    benchmark(plan_finger_trajectories, HAND_OPEN, _goal())


@pytest.mark.slow
def test_one_episode_wall_time(benchmark, tmp_path):
    """Scene + oracle plan once, then one `ours` episode (approach to hold), pictures off."""
    from stages import execute, scene
    from stages.io.run_files import CONTACT_SCHEMA, PRESHAPE_SCHEMA, write_json_file
    from stages.objects.registry import get_object
    from stages.planning.oracle import OracleConfig, plan_oracle
    from stages.sim.world import World

    scene.run(scene.SceneConfig(object="pringles", run=tmp_path, noise=False))
    model = get_object("ycb-like", "pringles")
    with World(robot="full") as world:
        world.reset_joints(q_hand=None, q_arm=np.zeros(7))
        spawned = model.spawn(world.client, model.resting_position(world.config.object_xy), 0.0)
        world.settle(spawned.body_id)
        preshape, contact = plan_oracle(world, spawned, model, 1, OracleConfig(approach="top"))
    write_json_file(tmp_path / "preshape.json", PRESHAPE_SCHEMA, preshape)
    write_json_file(tmp_path / "contact.json", CONTACT_SCHEMA, contact)
    config = execute.ExecuteConfig(
        run=tmp_path,
        episode=execute.EpisodeConfig(controller="ours"),
        hc=False,
        pictures=False,
        force=True,
    )
    benchmark.pedantic(execute.run, args=(config,), rounds=1, iterations=1)
