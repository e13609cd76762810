"""The physics config: defaults, TOML/YAML files, records, one-line errors, and values reaching
PyBullet."""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace
from pathlib import Path

import pybullet as p
import pytest
import yaml

from stages.errors import InputError
from stages.objects.registry import get_object
from stages.resources import data_path
from stages.sim.config import (
    ContactOverride,
    ContactParams,
    DriveConfig,
    JointConfig,
    MujocoConfig,
    ObjectContactConfig,
    PhysicsConfig,
    RobotContactConfig,
    SimConfig,
    TableConfig,
    load_sim_config,
)
from stages.sim.world import World


def _changed() -> SimConfig:
    """A config with a changed value in every group (overrides replaced as a whole)."""
    base = SimConfig()
    return replace(
        base,
        physics=PhysicsConfig(time_step=1.0 / 500.0, solver_iterations=80, gravity=-9.8),
        control_rate_hz=50.0,
        robot_contact=RobotContactConfig(skin_lateral_friction=1.0, skin_friction_anchor=False),
        joints=JointConfig(hand_damping=0.1),
        drive=DriveConfig(hand_effort=0.5, arm_effort=(150.0, 150.0, 90.0, 90.0, 90.0, 30.0, 30.0)),
        table=TableConfig(top_z=0.02, lateral_friction=0.4),
        object_contact=ObjectContactConfig(
            default=ContactParams(lateral_friction=0.9, contact_stiffness=5e4, contact_damping=1e3),
            overrides={"mustard": ContactOverride(lateral_friction=0.6)},
        ),
        object_xy=(0.6, 0.05),
    )


def _toml(record: dict, prefix: str = "") -> str:
    """TOML text of a record (tables for mappings; ``None`` values left out)."""

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    plain = [f"{k} = {value(v)}" for k, v in record.items() if not isinstance(v, dict | type(None))]
    lines = ([f"[{prefix}]"] if prefix else []) + plain
    for k, v in record.items():
        if isinstance(v, dict):
            lines.append(_toml(v, f"{prefix}.{k}" if prefix else k))
    return "\n".join(lines) + "\n"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_defaults_are_the_reference_values():
    c = SimConfig()
    assert c.physics.time_step == 1.0 / 300.0 and c.steps_per_control == 3
    assert (c.joints.hand_damping, c.joints.arm_damping) == (0.05, 0.5)
    assert c.drive.hand_effort == 0.7 and c.drive.arm_effort == (176, 176, 100, 100, 100, 38, 38)
    assert c.object_contact.default == ContactParams(1.0, 0.001, 0.001, 0.0, 0.04, 0.04)
    brick = c.object_contact.for_object("squishy_brick", 0.028)
    assert brick.contact_stiffness == 3.0e3
    assert brick.contact_damping == 2.0 * math.sqrt(3.0e3 * 0.028)  # critical for 28 g
    assert c.object_contact.for_object("mustard", 0.603) is c.object_contact.default
    assert hash(c) == hash(SimConfig()) and c != _changed()  # frozen, compared by value


def test_the_example_file_is_the_defaults_with_every_key():
    path = data_path("physics", "default.toml")
    assert load_sim_config(path) == SimConfig()
    assert load_sim_config(None) == SimConfig()

    def keys(tree: dict, prefix: str = "") -> set[str]:
        out = set()
        for k, v in tree.items():
            if isinstance(v, dict):
                out |= keys(v, f"{prefix}{k}.")
            elif v is not None:  # None (rigid contact) has no TOML spelling: left out
                out.add(f"{prefix}{k}")
        return out

    import tomllib

    assert keys(tomllib.loads(path.read_text())) == keys(SimConfig().record())


@pytest.mark.parametrize("config", [SimConfig(), _changed()], ids=["default", "changed"])
def test_record_round_trips_exactly_through_json(config):
    record = json.loads(json.dumps(config.record()))
    assert SimConfig.from_record(record) == config
    assert SimConfig.from_record(record).record() == record


@pytest.mark.parametrize("config", [SimConfig(), _changed()], ids=["default", "changed"])
def test_toml_and_yaml_files_round_trip(tmp_path, config):
    record = config.record()
    # a file's overrides add to the built-in ones (the foam brick keeps its soft contact)
    expected = replace(
        config,
        object_contact=replace(
            config.object_contact,
            overrides={**SimConfig().object_contact.overrides, **config.object_contact.overrides},
        ),
    )
    from_toml = load_sim_config(_write(tmp_path, "c.toml", _toml(record)))
    from_yaml = load_sim_config(_write(tmp_path, "c.yaml", yaml.safe_dump(record)))
    assert from_toml == expected and from_yaml == expected
    assert from_toml.physics.time_step == config.physics.time_step  # exact float


def test_a_partial_file_changes_only_its_keys(tmp_path):
    text = (
        "[physics]\nsolver_iterations = 80\n"
        "[drive]\nhand_effort = 1\n"  # an integer where a float is expected is fine
        "[object_contact.overrides.mustard]\nlateral_friction = 0.7\n"
    )
    config = load_sim_config(_write(tmp_path, "partial.toml", text))
    default = SimConfig()
    assert config.physics == replace(default.physics, solver_iterations=80)
    assert config.drive == replace(default.drive, hand_effort=1.0)
    assert isinstance(config.drive.hand_effort, float)
    assert config.table == default.table and config.joints == default.joints
    overrides = config.object_contact.overrides
    assert set(overrides) == {"squishy_brick", "mustard"}
    mustard = config.object_contact.for_object("mustard", 0.603)
    assert mustard == replace(default.object_contact.default, lateral_friction=0.7)
    yaml_text = "object_contact:\n  overrides:\n    squishy_brick: {}\n"  # the brick made rigid
    rigid = load_sim_config(_write(tmp_path, "rigid.yml", yaml_text))
    assert rigid.object_contact.for_object("squishy_brick", 0.028).contact_stiffness is None
    assert load_sim_config(_write(tmp_path, "empty.yaml", "")) == default


@pytest.mark.parametrize(
    ("name", "text", "key"),
    [
        ("c.toml", "[physics]\ntime_stp = 0.01\n", "physics.time_stp"),
        ("c.toml", "colour = 1\n", "colour"),
        (
            "c.yaml",
            "object_contact:\n  default:\n    friction: 1.0\n",
            "object_contact.default.friction",
        ),
        ("c.toml", "[physics]\ntime_step = -0.01\n", "physics.time_step"),
        ("c.toml", "[physics]\ntime_step = 0.004\n", "physics.time_step"),  # not 10 ms / n
        ("c.toml", "[physics]\nsolver_iterations = 2.5\n", "physics.solver_iterations"),
        ("c.toml", "[physics]\ngravity = nan\n", "physics.gravity"),
        ("c.toml", '[table]\nlateral_friction = "high"\n', "table.lateral_friction"),
        ("c.yaml", "drive:\n  hand_effort: 3e3\n", "drive.hand_effort"),  # YAML 1.1: text
        ("c.toml", "[drive]\narm_effort = [1.0, 2.0]\n", "drive.arm_effort"),
        ("c.toml", "[table]\nrgba = [0.5, 0.5, 0.5, 2.0]\n", "table.rgba[3]"),
        (
            "c.toml",
            "[robot_contact]\nskin_friction_anchor = 1\n",
            "robot_contact.skin_friction_anchor",
        ),
        ("c.toml", "physics = 3\n", "physics"),
        ("c.toml", "[object_contact.default]\ncontact_stiffness = 1e4\n", "object_contact.default"),
        (
            "c.toml",
            "[object_contact.overrides.mug]\ncontact_damping = 5.0\n",
            "object_contact.overrides.mug",
        ),
        (
            "c.toml",
            "[object_contact.overrides.mug]\nlateral_friction = -1.0\n",
            "object_contact.overrides.mug.lateral_friction",
        ),
    ],
)
def test_a_bad_file_gives_one_line_naming_the_file_and_the_key(tmp_path, name, text, key):
    path = _write(tmp_path, name, text)
    with pytest.raises(InputError) as err:
        load_sim_config(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"{path}: ") and key in message, message


@pytest.mark.parametrize(
    ("name", "text", "expected"),
    [
        ("missing.toml", None, "cannot read"),
        ("c.json", "{}", ".toml, .yaml or .yml"),
        ("c.toml", "[physics\ntime_step = 1\n", "not valid TOML"),
        ("c.yaml", "physics: [1, 2\n", "not valid YAML"),
        ("c.yaml", "- 1\n- 2\n", "expected a table"),
    ],
)
def test_an_unreadable_file_gives_one_line(tmp_path, name, text, expected):
    path = tmp_path / name if text is None else _write(tmp_path, name, text)
    with pytest.raises(InputError) as err:
        load_sim_config(path)
    message = str(err.value)
    assert "\n" not in message and str(path) in message and expected in message, message


def test_a_bad_record_names_the_key():
    record = SimConfig().record()
    record["drive"]["hand_effort"] = None
    with pytest.raises(InputError, match=r"^manifest: drive\.hand_effort: expected a number"):
        SimConfig.from_record(record, source="manifest")


def test_changed_values_reach_pybullet(tmp_path):
    text = (
        "[robot_contact]\nskin_lateral_friction = 0.9\nlink_lateral_friction = 0.6\n"
        "[joints]\nhand_damping = 0.07\narm_damping = 0.4\n"
        "[drive]\nhand_effort = 0.5\n"
        "[table]\nlateral_friction = 0.3\n"
        "[object_contact.default]\nlateral_friction = 0.75\nrolling_friction = 0.002\n"
        "[object_contact.overrides.squishy_brick]\ncontact_stiffness = 5000.0\n"
        "damping_ratio = 0.5\n"
    )
    config = load_sim_config(_write(tmp_path, "changed.toml", text))
    can, brick = get_object("ycb-like", "master_chef"), get_object("ycb-like", "squishy_brick")
    with World(config, robot="full") as world:
        c = world.client

        def dynamics(body, link=-1):
            return p.getDynamicsInfo(body, link, physicsClientId=c)

        assert dynamics(world.robot, world.link_index["thumb_biotac_skin"])[1] == 0.9
        assert dynamics(world.robot, world.link_index["palm_link"])[1] == 0.6
        assert dynamics(world.table)[1] == 0.3

        def damping(joints):
            return {p.getJointInfo(world.robot, j, physicsClientId=c)[6] for j in joints}

        assert damping(world.hand_joints) == {0.07} and damping(world.arm_joints) == {0.4}
        assert world.hand_efforts.tolist() == [0.5] * 16
        can_info = dynamics(world.spawn_object(can, 0.0).body_id)
        assert (can_info[1], can_info[6], can_info[9]) == (0.75, 0.002, -1.0)  # rigid
        brick_info = dynamics(world.spawn_object(brick, 0.0, xy=(0.4, 0.2)).body_id)
        assert brick_info[1] == 0.75 and brick_info[9] == 5000.0
        assert brick_info[8] == pytest.approx(0.5 * 2.0 * math.sqrt(5000.0 * brick.mass))


def test_the_record_holds_every_field():
    record = SimConfig().record()
    # a PyBullet record leaves out the engine and MuJoCo's group (records as before them)
    assert set(record) == {f.name for f in fields(SimConfig)} - {"engine", "mujoco"}
    mujoco = replace(SimConfig(), engine="mujoco").record()
    assert set(mujoco["mujoco"]) == {f.name for f in fields(MujocoConfig)}
    record = {**record, "engine": mujoco["engine"], "mujoco": mujoco["mujoco"]}
    groups = {
        "physics": PhysicsConfig,
        "robot_contact": RobotContactConfig,
        "joints": JointConfig,
        "drive": DriveConfig,
        "table": TableConfig,
    }
    assert set(record) == {f.name for f in fields(SimConfig)}
    for name, group in groups.items():
        assert set(record[name]) == {f.name for f in fields(group)}
    assert set(record["object_contact"]["default"]) == {f.name for f in fields(ContactParams)}
    brick = record["object_contact"]["overrides"]["squishy_brick"]
    assert set(brick) == {f.name for f in fields(ContactOverride)}
