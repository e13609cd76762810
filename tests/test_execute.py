"""``execute``: rebuild the scene, close with a controller, squeeze, gate, lift; files."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from stages import execute
from stages.episode.config import EpisodeConfig
from stages.errors import InputError
from stages.io.episode import PHASES, read_episode
from stages.io.run_files import (
    CONTACT_SCHEMA,
    PRESHAPE_SCHEMA,
    SCENE_SCHEMA,
    write_json_file,
)
from stages.robot.joints import HAND_OPEN
from tests.conftest import valid_scene_record

OFFSET = (0.0, 0.01, 0.0)  # the object 1 cm from where the plan expects it


def _config(run, controller="ours", **kwargs) -> execute.ExecuteConfig:
    return execute.ExecuteConfig(run=run, episode=EpisodeConfig(controller=controller), **kwargs)


def _gate(monkeypatch, probability: float) -> None:
    """h_c replaced by a constant (the stage builds its gate with ``hc_gate_for_run``)."""
    from stages.models import bundle

    monkeypatch.setattr(bundle, "hc_gate_for_run", lambda run, models: lambda q: probability)


IDENTITY = np.eye(4).tolist()
MINIMAL_SCENE = valid_scene_record("spam")


def _minimal_run(tmp_path, preshape_status="ok", contact_status="converged"):
    """A run folder whose plan is never simulated (an unusable status, or a test that stops
    first): valid records with the statuses given."""
    write_json_file(tmp_path / "scene.json", SCENE_SCHEMA, MINIMAL_SCENE)
    preshape = {"status": preshape_status, "method": "ours"}
    if preshape_status in ("ok", "table_collision"):
        preshape.update(
            T_world_palm=IDENTITY,
            q_hand=HAND_OPEN.tolist(),
            q_arm=[0.0] * 7,
            arm_path=[[0.0] * 7],
        )
    write_json_file(tmp_path / "preshape.json", PRESHAPE_SCHEMA, preshape)
    contact = {"status": contact_status, "q_target": HAND_OPEN.tolist()}
    if contact_status in ("converged", "stalled"):
        contact.update(
            sdf="true-mesh", q_preshape=HAND_OPEN.tolist(), contact_points=[[0.0] * 3] * 4
        )
    write_json_file(tmp_path / "contact.json", CONTACT_SCHEMA, contact)
    return tmp_path


def test_unusable_plan_is_not_executed(tmp_path):
    run = _minimal_run(tmp_path, preshape_status="no_path")
    outcome = execute.run(execute.ExecuteConfig(run=run))
    assert outcome["status"] == "not_executed" and outcome["success"] is False
    assert "no_path" in outcome["reason"]
    stored = json.loads((run / "outcome.json").read_text())
    assert stored["schema"] == execute.OUTCOME_SCHEMA and stored["status"] == "not_executed"
    assert not (run / "episode.h5").exists()
    run2 = _minimal_run(tmp_path / "b", contact_status="infeasible")
    assert execute.run(execute.ExecuteConfig(run=run2))["status"] == "not_executed"


def test_missing_or_foreign_inputs_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="scene"):
        execute.run(execute.ExecuteConfig(run=tmp_path))
    run = _minimal_run(tmp_path)
    (run / "contact.json").write_text(json.dumps({"schema": "other/1"}))
    with pytest.raises(InputError, match="schema"):
        execute.run(execute.ExecuteConfig(run=run))
    with pytest.raises(InputError, match="controller"):
        execute.run(_config(run, controller="b9"))


@pytest.fixture
def planned_run(pringles_oracle_run):
    return pringles_oracle_run


def _copy(run, tmp_path, name):
    target = tmp_path / name
    shutil.copytree(run, target)
    return target


@pytest.mark.slow
def test_ours_stops_fingers_on_contact_and_steps_the_others(planned_run, tmp_path, monkeypatch):
    _gate(monkeypatch, 0.9)
    outcomes = {}
    for controller in ("ours", "b5"):
        run = _copy(planned_run, tmp_path, controller)
        outcomes[controller] = execute.run(
            _config(run, controller, object_offset=OFFSET, sdf="true-mesh", hc=True)
        )
        for name in ("episode.h5", "outcome.json", "grasp.png", "tactile.png", "episode.png"):
            assert (run / name).is_file()
            assert (run / f"{name}.manifest.json").is_file()
    ours, b5 = outcomes["ours"], outcomes["b5"]
    assert ours["scene_check"]["position_error_m"] < 1e-3
    assert ours["status"] in ("lifted", "dropped") and ours["hc_probability"] == 0.9
    # every finger the classifier flagged stopped there and held its joints afterwards
    arrays, attrs = read_episode(tmp_path / "ours" / "episode.h5")
    assert attrs["controller"] == "ours"
    close = arrays["phase"] == PHASES.index("close")
    commands = arrays["q_command"][close]
    fired = ours["closing"]["contact_step"]
    for f, k in enumerate(fired):
        if k > 0:
            assert ours["closing"]["finger_states"][f] == "contact"
            held = commands[k:, 4 * f : 4 * f + 4]  # commands from step k + 1 on
            assert np.abs(held - held[0]).max() < 1e-12
    assert ours["fingertips_in_contact"]["tactile"] == sum(k > 0 for k in fired)
    # fingers that met nothing took the SDF^ gradient step (k_bar = 1)
    missed = [f for f, k in enumerate(fired) if k < 0 or k > ours["closing"]["planned_steps"]]
    if missed:
        assert ours["closing"]["gradient_steps"][0]["fingers"] == missed
    assert b5["closing"]["gradient_steps"] == []


@pytest.mark.slow
def test_tactile_stop_pushes_no_more_than_open_loop(planned_run, tmp_path):
    # pi without SDF^ (the tactile stop alone) against B5. With the true-mesh gradient step the
    # oracle plans here push MORE than B5 (the step drives fingers whose distal links, not
    # their BioTacs, already touch further in): measured 9.8 vs 5.2 mm, see the report.
    moved = {}
    for controller in ("ours", "b5"):
        run = _copy(planned_run, tmp_path, controller)
        outcome = execute.run(
            _config(run, controller, object_offset=OFFSET, sdf="none", hc=False, pictures=False)
        )
        moved[controller] = (outcome["object_displacement_m"], outcome["object_tilt_deg"])
    assert moved["ours"][0] <= moved["b5"][0] + 2e-3
    assert moved["ours"][1] <= moved["b5"][1] + 2.0


@pytest.mark.slow
def test_episodes_are_deterministic_and_reruns_skip(planned_run, tmp_path):
    results = []
    for name in ("a", "b"):
        run = _copy(planned_run, tmp_path, name)
        config = _config(run, "b1", seed=3, pictures=False)
        results.append((execute.run(config), read_episode(run / "episode.h5")[0]))
    (o1, e1), (o2, e2) = results
    for key in e1:
        np.testing.assert_array_equal(e1[key], e2[key])
    assert o1["fingertips_in_contact"] == o2["fingertips_in_contact"]
    assert o1["status"] == o2["status"]
    # same config again: the stored outcome comes back without running
    stamp = (tmp_path / "a" / "episode.h5").stat().st_mtime_ns
    again = execute.run(_config(tmp_path / "a", "b1", seed=3, pictures=False))
    assert again["timing"] == o1["timing"]
    assert (tmp_path / "a" / "episode.h5").stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_the_gate_rejects(planned_run, tmp_path, monkeypatch):
    _gate(monkeypatch, 0.1)
    run = _copy(planned_run, tmp_path, "gate")
    outcome = execute.run(_config(run, "b2", hc=True, pictures=False))
    assert outcome["status"] == "rejected" and outcome["hc_probability"] == 0.1
    assert "lift" not in outcome


def test_the_physics_file_is_recorded_and_keys_the_outcome(tmp_path):
    run = _minimal_run(tmp_path, preshape_status="no_path")
    physics = tmp_path / "physics.toml"
    physics.write_text("[robot_contact]\nskin_lateral_friction = 1.5\n")
    first = execute.run(execute.ExecuteConfig(run=run, physics=physics))
    assert first["physics"]["robot_contact"]["skin_lateral_friction"] == 1.5
    stored = json.loads((run / "outcome.json").read_text())
    assert stored["physics"]["robot_contact"]["skin_lateral_friction"] == 1.5
    manifest = json.loads((run / "outcome.json.manifest.json").read_text())
    assert manifest["physics"] == stored["physics"]
    assert set(stored["config"]["inputs"]) == {"scene.json", "preshape.json", "contact.json"}
    # other physics: another key, so the stored outcome is not reused
    default = execute.run(execute.ExecuteConfig(run=run))
    assert default["physics"]["robot_contact"]["skin_lateral_friction"] == 0.8
    assert default["config"] != first["config"]
    physics.write_text("[robot_contact]\nskin_lateral_fiction = 1.5\n")
    with pytest.raises(InputError, match="skin_lateral_fiction"):
        execute.run(execute.ExecuteConfig(run=run, physics=physics))


@pytest.mark.slow
def test_a_changed_friction_changes_the_episode(planned_run, tmp_path):
    outcomes = []
    for name, friction in (("mu08", None), ("mu01", 0.1)):
        run = _copy(planned_run, tmp_path, name)
        physics = None
        if friction is not None:
            physics = tmp_path / f"{name}.toml"
            physics.write_text(f"[robot_contact]\nskin_lateral_friction = {friction}\n")
        outcomes.append(
            execute.run(_config(run, "b5", sdf="none", physics=physics, pictures=False))
        )
    a, b = outcomes
    assert b["physics"]["robot_contact"]["skin_lateral_friction"] == 0.1
    assert a["object_final_position"] != b["object_final_position"]


WALL_CLOCK_KEYS = ("timing", "compute_time_mean_s", "compute_time_max_s")


def _strip_wall_clock(value):
    if isinstance(value, dict):
        return {k: _strip_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK_KEYS}
    if isinstance(value, list):
        return [_strip_wall_clock(v) for v in value]
    return value


def _without_timing(path):
    """The JSON at ``path`` without its wall-clock fields (tests/tools/behaviour_snapshot.py)."""
    return _strip_wall_clock(json.loads(path.read_text()))


def _rerun_from_manifest(first, tmp_path):
    from vtgrasp_cli.app import main

    copy = tmp_path / "copy"
    shutil.copytree(first, copy)
    for name in ("outcome.json", "episode.h5"):
        (copy / name).unlink(missing_ok=True)
    assert main(["execute", "--from", str(copy / "outcome.json.manifest.json")]) == 0
    return copy


def test_a_rerun_from_the_manifest_keeps_every_option(planned_run, tmp_path):
    from vtgrasp_cli.app import main

    first = _copy(planned_run, tmp_path, "first")  # a plan not executed: the config, quickly
    preshape = json.loads((first / "preshape.json").read_text())
    (first / "preshape.json").write_text(json.dumps({**preshape, "status": "no_path"}))
    toml = tmp_path / "variant.toml"
    toml.write_text("object_offset = [0.0, 0.01, 0.0]\n[episode]\nhc_threshold = 0.7\n")
    args = ["--controller", "b1", "--seed", "3", "--squeeze", "joints", "--no-pictures"]
    args += ["--config", str(toml), "--no-hc"]
    assert main(["execute", "--run", str(first), *args]) == 0
    copy = _rerun_from_manifest(first, tmp_path)
    assert _without_timing(copy / "outcome.json") == _without_timing(first / "outcome.json")
    config = json.loads((copy / "outcome.json.manifest.json").read_text())["config"]
    assert config["episode"]["squeeze"]["mode"] == "joints" and config["hc"] is False
    assert config["object_offset"] == [0.0, 0.01, 0.0] and config["run"] == str(copy)


@pytest.mark.slow
def test_a_rerun_from_the_manifest_gives_the_same_episode(planned_run, tmp_path):
    first = _copy(planned_run, tmp_path, "first")
    execute.run(_config(first, "b5", seed=2, pictures=False))
    copy = _rerun_from_manifest(first, tmp_path)
    assert _without_timing(copy / "outcome.json") == _without_timing(first / "outcome.json")
    a, b = read_episode(first / "episode.h5")[0], read_episode(copy / "episode.h5")[0]
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
