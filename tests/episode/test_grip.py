"""Grip diagnostics: where an episode lost the object, the friction margin, an approach that
touches the object ending the episode, and pi's gradient step that stops at the surface."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.episode.engine import lost_in
from stages.episode.grip import GRAVITY, grip_margin


def _grip(closing: int, squeeze: int, lift: int | None = None) -> dict:
    grip = {"after_closing": {"skins": closing}, "after_squeeze": {"skins": squeeze}}
    if lift is not None:
        grip["after_lift"] = {"skins": lift}
    return grip


def test_the_phase_that_lost_the_object():
    dropped = {"status": "dropped", "success": False}
    assert lost_in(dropped, _grip(1, 3, 3)) == "closing"
    assert lost_in(dropped, _grip(3, 1, 1)) == "squeeze"
    assert lost_in(dropped, _grip(3, 3, 0)) == "lift"
    assert lost_in(dropped, _grip(3, 3, 3)) == "hold"
    assert lost_in({"status": "approach_contact", "success": False}, {}) == "approach"
    assert lost_in({"status": "lifted", "success": True}, _grip(0, 0, 0)) is None
    assert lost_in({"status": "rejected", "success": False}, _grip(3, 3)) is None


def test_grip_margin_is_coulomb_friction_over_weight():
    # two tips of 2.5 N at mu 0.8 hold 0.4 kg: 0.8 * 5 / (0.4 g)
    assert grip_margin(np.array([2.5, 2.5, 0, 0]), 0.8, 0.4) == pytest.approx(4 / (0.4 * GRAVITY))
    assert grip_margin(np.zeros(4), 0.8, 0.4) == 0.0


class _Plane:
    """SDF^ of the solid half-space x >= x0: the value ``x0 - x`` (m) is positive in front of
    the plane, its gradient is -e_x."""

    def __init__(self, x0: float):
        self.x0 = x0

    def query(self, points):
        from stages.geometry.sdf import DistanceQuery

        points = np.asarray(points, float)
        return DistanceQuery(self.x0 - points[:, 0], np.tile([-1.0, 0.0, 0.0], (len(points), 1)))


@pytest.mark.parametrize("offset", [0.005, 0.02])
def test_the_to_surface_step_brings_a_tip_to_the_surface(offset):
    from stages.control.closing import ClosingConfig, VisualTactileController
    from stages.robot.joints import HAND_OPEN
    from stages.robot.kinematics import HandKinematics

    torch.set_num_threads(1)
    kin = HandKinematics()
    tips = kin.fingertips(torch.as_tensor(HAND_OPEN, dtype=kin.dtype)).points[0].numpy()
    plane = _Plane(float(tips[0, 0]) + offset)  # the index tip `offset` m short of it
    waypoints = np.stack([HAND_OPEN, HAND_OPEN])
    fingers = np.array([True, False, False, False])
    steps = {}
    for rule in ("to-surface", "paper"):
        pi = VisualTactileController(
            waypoints, np.eye(4), plane, kin, ClosingConfig(step=rule, gamma=1.0)
        )
        step, record = pi.sdf_gradient_step(HAND_OPEN, fingers)
        assert np.all(step[4:] == 0)
        moved = kin.fingertips(torch.as_tensor(HAND_OPEN + step, dtype=kin.dtype)).points[0]
        steps[rule] = float(moved[0, 0]) - float(tips[0, 0])
    # to first order onto the plane, never further than the paper's fixed step
    assert steps["to-surface"] == pytest.approx(min(offset, steps["paper"]), rel=0.25)
    assert steps["to-surface"] <= steps["paper"] + 1e-9
    inside = _Plane(float(tips[0, 0]) - 0.003)
    pi = VisualTactileController(waypoints, np.eye(4), inside, kin, ClosingConfig())
    step, _ = pi.sdf_gradient_step(HAND_OPEN, fingers)
    assert np.all(step == 0)  # on or inside the surface: no push


def test_an_approach_that_touches_the_object_ends_the_episode():
    from stages.episode.config import EpisodeConfig
    from stages.episode.engine import EpisodePlan, run_episode
    from stages.episode.scene import place_object
    from stages.objects.registry import get_object
    from stages.robot.description import PALM_LINK
    from stages.robot.joints import ARM_HOME, HAND_OPEN
    from stages.sim.world import World

    torch.set_num_threads(1)
    with World(robot="full", seed=0) as world:
        spawned, _ = place_object(world, get_object("ycb-like", "spam"), 0.0)
        world.reset_joints(HAND_OPEN, ARM_HOME)
        T = spawned.pose_world_obj()
        T[:3, 3] = world.link_pose(PALM_LINK).position  # the object where the palm will be
        spawned.reset_pose(T)
        plan = EpisodePlan(HAND_OPEN, ARM_HOME[None, :], HAND_OPEN)
        result = run_episode(world, spawned, plan, EpisodeConfig(controller="b5"))
    record = result.record
    assert record["status"] == "approach_contact" and record["lost_in"] == "approach"
    assert record["approach_contact"]["step"] == 1 and record["approach_contact"]["links"]
    assert "closing" not in record


def test_table_load_is_the_tables_push_over_the_weight():
    """1 for an object resting on the table, (m g + F) / (m g) while pressed down with F, 0
    once it is lifted off."""
    import pybullet as p

    from stages.episode.grip import object_mass, table_load
    from stages.objects.registry import get_object
    from stages.sim.world import World

    with World(robot=None) as world:
        spawned = world.spawn_object(get_object("ycb-like", "master_chef"), 0.0)
        world.settle(spawned.body_id)
        bodies, c = list(spawned.body_ids), world.client
        mass = object_mass(world, bodies)
        assert table_load(world, bodies, mass) == pytest.approx(1.0, abs=0.02)
        weight = mass * GRAVITY
        centre = spawned.pose_world_obj()[:3, 3]
        for _ in range(60):  # pressed down through its centre with one weight more
            p.applyExternalForce(
                spawned.body_id,
                -1,
                (0, 0, -weight),
                centre.tolist(),
                p.WORLD_FRAME,
                physicsClientId=c,
            )
            world.physics_step()
        assert table_load(world, bodies, mass) == pytest.approx(2.0, abs=0.05)
        T = spawned.pose_world_obj()
        T[2, 3] += 0.1
        spawned.reset_pose(T)
        world.physics_step()
        assert table_load(world, bodies, mass) == 0.0


def test_friction_use_sums_each_skins_friction_vectors(monkeypatch):
    """A skin's friction force is the length of its contact points' summed friction vectors
    (PyBullet: its two lateral forces per point along their directions), and its friction use
    is that over mu times its normal force; fingers not touching have none."""
    import stages.episode.contacts as contacts
    import stages.sim.world as world_module
    from stages.robot.description import SKIN_LINKS
    from stages.sim.world import World

    def point(position, normal_n, f1, d1, f2, d2):
        # getContactPoints' layout: [3] link A, [5] position on A, [9] normal force,
        # [10]-[13] friction
        return (0, 0, 0, 0, 0, position, (0, 0, 0), (0, 0, 1), 0.0, normal_n, f1, d1, f2, d2)

    index_points = [
        point((0, 0, 0), 2.0, 1.0, (1, 0, 0), 1.0, (0, 1, 0)),
        point((0.01, 0, 0), 3.0, -1.0, (1, 0, 0), 0.0, (0, 0, 1)),
    ]

    def fake_contacts(robot, body, linkIndexA=None, physicsClientId=None):
        return index_points if linkIndexA == 0 else []

    monkeypatch.setattr(world_module.p, "getContactPoints", fake_contacts)
    world = World.__new__(World)  # only what contact_points reads
    world.robot, world.client = 1, 0
    world.link_index = {skin: k for k, skin in enumerate(SKIN_LINKS)}
    state = contacts.skin_contact_state(world, [2])
    assert state.touching.tolist() == [True, False, False, False]
    assert state.normal_force[0] == pytest.approx(5.0)
    assert state.friction_force[0] == pytest.approx(1.0)  # (1, 1, 0) + (-1, 0, 0)
    assert state.points[0] == pytest.approx([0.006, 0.0, 0.0])  # force-weighted
    assert state.friction_use(0.8) == [pytest.approx(0.25), None, None, None]
