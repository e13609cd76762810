"""The simulated world: timing, the robot holding its joints, an object resting on the table, and
the physics config applied at load."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from stages.objects.contact import DEFAULT_CONTACT
from stages.objects.registry import get_object
from stages.robot.joints import ARM_HOME, HAND_OPEN
from stages.sim.config import PhysicsConfig, SimConfig
from stages.sim.world import World

Q_ARM_LOW = np.array([2.8, 0.8, 0.0, -1.2, 0.0, 0.9, 0.0])
"""rad; the open hand's fingers and thumb stand either side of (0.583, -0.165) on the table."""


def test_control_period_is_a_whole_number_of_physics_steps():
    assert SimConfig().steps_per_control == 3  # 10 ms = 3 x 1/300 s
    with pytest.raises(ValueError, match="divide"):
        _ = SimConfig(physics=PhysicsConfig(time_step=1 / 240)).steps_per_control


def test_robot_holds_its_joints_and_reports_tactile_samples():
    with World(robot="full") as world:
        world.reset_joints(HAND_OPEN, ARM_HOME)
        samples = [world.control_step() for _ in range(100)]  # 1 s
        assert world.time == pytest.approx(1.0)
        np.testing.assert_allclose(world.arm_joint_positions(), ARM_HOME, atol=5e-3)
        np.testing.assert_allclose(world.hand_joint_positions(), HAND_OPEN, atol=5e-3)
        samples = np.array(samples)
        assert samples.shape == (100, 4)
        # nothing touches the skins: raw counts stay at their baselines (noise of 0.5 count)
        assert np.abs(samples - samples.mean(axis=0)).max() <= 3


def test_object_settles_on_the_table_at_the_test_location():
    model = get_object("ycb-like", "master_chef")
    with World(robot="full") as world:
        xy, top = world.config.object_xy, world.config.table.top_z
        spawned = world.spawn_object(model, 0.0)
        world.settle(spawned.body_id)
        bounds = spawned.bounds_world()
        assert abs(bounds[0, 2] - top) < 2e-3  # resting on the table top
        centre = bounds.mean(axis=0)
        np.testing.assert_allclose(centre[:2], xy, atol=5e-3)
        assert spawned.speed() < 1e-2


def test_world_applies_the_former_urdf_damping_and_effort_caps():
    """The URDFs no longer carry them; the default config gives the values they carried."""
    for robot, n_arm in (("full", 7), ("hand", 0)):
        with World(robot=robot) as world:
            c = world.client
            damping = [
                p.getJointInfo(world.robot, j, physicsClientId=c)[6]
                for j in range(p.getNumJoints(world.robot, physicsClientId=c))
            ]
            hand = [damping[j] for j in world.hand_joints]
            arm = [damping[j] for j in world.arm_joints]
            assert hand == [0.05] * 16 and arm == [0.5] * n_arm
            assert sum(d != 0.0 for d in damping) == 16 + n_arm  # fixed joints undamped
            assert world.hand_efforts.tolist() == [0.7] * 16
            assert world.arm_efforts.tolist() == [176, 176, 100, 100, 100, 38, 38][:n_arm]
            skin = p.getDynamicsInfo(
                world.robot, world.link_index["index_biotac_skin"], physicsClientId=c
            )
            assert (skin[1], skin[6], skin[7]) == (0.8, 0.0, 0.003)  # lateral, rolling, spinning


def _closing_run(world: World, spawned) -> np.ndarray:
    """Settle, then close the flexion joints by 0.6 rad over 100 control steps; returns (100, n)
    object base poses, hand and arm joint positions and raw P_DC samples, step by step."""
    delta = np.zeros(16)
    delta[[1, 2, 3, 5, 6, 7, 9, 10, 11, 13, 14, 15]] = 0.6
    world.settle(spawned.body_id)
    rows = []
    for k in range(1, 101):
        world.command_positions(HAND_OPEN + delta * k / 100, Q_ARM_LOW)
        sample = world.control_step()
        rows.append(
            np.concatenate(
                [
                    spawned.T_world_com().ravel(),
                    world.hand_joint_positions(),
                    world.arm_joint_positions(),
                    sample,
                ]
            )
        )
    return np.array(rows)


def test_spawn_object_equals_spawning_with_the_default_contact_bit_for_bit():
    """The world's spawn (contact from its config) and the model's own spawn (the default
    config's contact) give the same simulation, to the last bit, for a rigid and a soft
    object; the closing hand really touches the can."""
    for name in ("master_chef", "squishy_brick"):
        model = get_object("ycb-like", name)
        runs = []
        for route in ("world", "model"):
            with World(robot="full") as world:
                world.reset_joints(HAND_OPEN, Q_ARM_LOW)
                if route == "world":
                    spawned = world.spawn_object(model, 0.3, xy=(0.583, -0.165))
                else:
                    position = model.resting_position((0.583, -0.165), world.config.table.top_z)
                    spawned = model.spawn(world.client, position, 0.3)
                runs.append(_closing_run(world, spawned))
        np.testing.assert_array_equal(runs[0], runs[1])
        if name == "master_chef":
            tactile = runs[0][:, -4:]
            assert np.ptp(tactile[:, 0]) > 50  # the index BioTac pressed on the can


def test_spawn_object_uses_the_world_config_and_an_explicit_contact_wins():
    brick = get_object("ycb-like", "squishy_brick")
    with World(robot=None) as world:
        soft = world.spawn_object(brick, 0.0)
        info = p.getDynamicsInfo(soft.body_id, -1, physicsClientId=world.client)
        assert info[9] == 3.0e3 and info[8] == pytest.approx(2.0 * np.sqrt(3.0e3 * brick.mass))
        np.testing.assert_allclose(soft.pose_world_obj()[:2, 3], world.config.object_xy, atol=1e-12)
        rigid = brick.spawn(world.client, (0.3, 0.3, 0.1), contact=DEFAULT_CONTACT)
        assert p.getDynamicsInfo(rigid.body_id, -1, physicsClientId=world.client)[9] < 0
