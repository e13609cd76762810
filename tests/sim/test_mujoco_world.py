"""The MuJoCo world (``engine = "mujoco"``): the same world as PyBullet's, checked against
mechanics with answers known on paper, and the episode engine running on it through
``execute``."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from stages.episode.grip import GRAVITY, object_mass, table_load  # noqa: E402
from stages.episode.scene import place_object  # noqa: E402
from stages.errors import InputError  # noqa: E402
from stages.objects.registry import get_object  # noqa: E402
from stages.resources import data_path  # noqa: E402
from stages.robot.joints import HAND_OPEN  # noqa: E402
from stages.sim.config import SimConfig, load_sim_config  # noqa: E402
from stages.sim.mujoco_world import MujocoWorld  # noqa: E402
from stages.sim.world import World  # noqa: E402
from stages.sim.worlds import make_world  # noqa: E402

MUJOCO = replace(SimConfig(), engine="mujoco")


def test_the_physics_file_picks_the_engine_and_records_it():
    config = load_sim_config(data_path("physics", "mujoco.toml"))
    assert config.engine == "mujoco" and config.mujoco == MUJOCO.mujoco
    assert config.record()["engine"] == "mujoco" and "mujoco" in config.record()
    assert SimConfig.from_record(config.record()) == config
    # a PyBullet record names neither, as before the MuJoCo backend existed
    assert "engine" not in SimConfig().record() and "mujoco" not in SimConfig().record()
    with make_world(config, robot=None) as world:
        assert isinstance(world, MujocoWorld)
    with make_world(SimConfig(), robot=None) as world:
        assert isinstance(world, World)


def test_an_unknown_engine_is_one_line(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('engine = "bullet"\n')
    with pytest.raises(InputError, match="engine must be one of pybullet, mujoco"):
        load_sim_config(path)
    path.write_text("engine = 3\n")
    with pytest.raises(InputError, match="engine"):
        load_sim_config(path)


@pytest.mark.parametrize("name", ["mustard", "tuna_can", "chain", "squishy_brick"])
def test_a_resting_object_is_carried_by_the_table(name):
    """At rest the table pushes with the object's weight and the object sits on its top."""
    with MujocoWorld(MUJOCO, robot="full") as world:
        spawned, settle = place_object(world, get_object("ycb-like", name), 0.3)
        world.control_step()
        mass = object_mass(world, spawned.body_ids)
        assert mass == pytest.approx(get_object("ycb-like", name).mass)
        assert settle < 1.0
        assert table_load(world, spawned.body_ids, mass) == pytest.approx(1.0, abs=0.02)
        assert abs(spawned.bounds_world()[0, 2] - world.config.table.top_z) < 5e-4


def test_a_removed_object_makes_room_for_another():
    with MujocoWorld(MUJOCO, robot="full") as world:
        chain, _ = place_object(world, get_object("ycb-like", "chain"), 0.0)
        chain.remove()
        assert world.spawned is None
        assert not any(
            world.model.body(i).name.startswith("object") for i in range(world.model.nbody)
        )
        spawned, _ = place_object(world, get_object("ycb-like", "tuna_can"), 0.0)
        world.control_step()
        mass = object_mass(world, spawned.body_ids)
        assert table_load(world, spawned.body_ids, mass) == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("ratio, slides", [(0.8, False), (1.2, True)])
def test_a_pushed_box_slides_only_past_coulomb(ratio, slides):
    """Table 0.5 x object 1.0: a sideways push below mu m g leaves the box resting, 20 % above
    it slides (the pair's friction is the product of the two, as PyBullet's)."""
    with MujocoWorld(MUJOCO, robot="full") as world:
        spawned, _ = place_object(world, get_object("ycb-like", "wooden_block"), 0.0)
        mu = world.config.table.lateral_friction * world.object_friction(spawned.body_ids)
        weight = object_mass(world, spawned.body_ids) * GRAVITY
        start = spawned.pose_world_obj()[:3, 3].copy()
        # pushed at the centre of mass, low enough not to tip it
        world.data.xfrc_applied[spawned.body_id, 0] = ratio * mu * weight
        for _ in range(50):
            world.control_step()
        moved = np.linalg.norm(spawned.pose_world_obj()[:2, 3] - start[:2])
        assert (moved > 0.05) if slides else (moved < 1e-3)


def test_the_hand_servo_holds_a_preshape_and_the_pd_switch_holds_the_pose():
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.4)
    with MujocoWorld(MUJOCO, robot="hand", T_world_palm=T) as world:
        q = HAND_OPEN.copy()
        world.reset_joints(q_hand=q)
        for _ in range(100):
            world.control_step()
        assert np.abs(world.hand_joint_positions() - q).max() < 0.03  # 0.7 N*m at 20 N*m/rad
        world.use_hand_joint_pd()
        held = world.hand_joint_positions()
        for _ in range(100):
            world.control_step()
        assert np.abs(world.hand_joint_positions() - held).max() < 5e-3
        with pytest.raises(ValueError, match="joint PD"):
            MujocoWorld(MUJOCO, robot="hand").command_torques(q, np.zeros(16))


def test_the_arm_follows_its_commands_exactly():
    with MujocoWorld(MUJOCO, robot="full") as world:
        world.reset_joints(q_hand=HAND_OPEN, q_arm=np.zeros(7))
        target = np.array([0.3, 0.5, -0.2, -1.0, 0.1, 0.4, 0.0])
        for k in range(1, 51):
            world.command_positions(HAND_OPEN, target * k / 50)
            world.control_step()
        assert np.abs(world.arm_joint_positions() - target).max() < 1e-6  # rad: < 1 um at the hand


def test_a_skin_pressed_on_the_table_is_felt_by_its_biotac():
    """The hand alone, fingers pointing down, lowered 1 mm at a time until the index skin
    presses on the table with 0.2 N or more: its BioTac feels the skin's contact force, its
    pressure gain x that force (the lag settled)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # palm z (along the fingers) down
    for height in np.arange(0.30, 0.05, -0.001):
        T[:3, 3] = (0.5, 0.0, MUJOCO.table.top_z + height)
        with MujocoWorld(MUJOCO, robot="hand", T_world_palm=T) as world:
            world.reset_joints(q_hand=HAND_OPEN)
            for _ in range(30):
                world.control_step()
            hits = world.contact_points([world.table], link="index_biotac_skin")
            force = sum(h.normal_force for h in hits)
            if force < 0.2:  # N; not pressed yet
                continue
            assert world._skin_normal_forces()[0] == pytest.approx(force)
            expected = world.tactile.config.gain_pa_per_newton * force
            assert world.tactile.pressure[0] == pytest.approx(expected, rel=0.05)
            assert {h.link for h in world.contact_points([world.table])} >= {"index_biotac_skin"}
            return
    pytest.fail("the index skin never reached the table")


def test_execute_runs_the_episode_on_mujoco(pringles_oracle_run, tmp_path):
    """The same plan, on MuJoCo: the good top grasp of the 205 g can holds, the engine is
    recorded, no picture is drawn (only PyBullet renders), and a rerun is bit for bit the same."""
    from stages import execute
    from stages.episode.config import EpisodeConfig

    physics = data_path("physics", "mujoco.toml")
    outcomes = []
    for name in ("a", "b"):
        run = tmp_path / name
        shutil.copytree(pringles_oracle_run, run)
        cfg = execute.ExecuteConfig(
            run=run, episode=EpisodeConfig(controller="ours"), hc=False, physics=physics
        )
        outcomes.append(execute.run(cfg))
        assert not (run / "grasp.png").exists()
    a, b = outcomes
    assert a["physics"]["engine"] == "mujoco"
    assert a["status"] == "lifted", a["reason"]
    assert a["object_final_position"] == b["object_final_position"]
    stored = json.loads((tmp_path / "a" / "outcome.json").read_text())
    assert stored["config"]["physics"]["engine"] == "mujoco"
    assert math.isfinite(stored["grip"]["after_squeeze"]["margin"])
