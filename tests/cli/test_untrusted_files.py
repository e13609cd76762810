"""Files you can trust, second round: every case is one line on stderr, exit code 2, no
traceback and no changed or partial file.

- a resume that would mix data (other collection settings, other checkpoints) is refused,
  naming the first difference in plain values;
- records are validated where they are read (:mod:`stages.io.records`);
- seeds are range-checked alike on every stage (command line and ``--config`` files);
- an output the file system refuses;
- physics that names an unknown object or puts the object off the table;
- bad meshes and URDFs reach no stage (the cases of
  ``tests/objects/test_geometry_checks.py``, here through ``vtgrasp demo``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from stages.errors import InputError
from stages.io.run_files import CONTACT_SCHEMA, PRESHAPE_SCHEMA, SCENE_SCHEMA, write_json_file
from tests.cli.test_bad_input import _forbid, _perceived_run, _planned_run, assert_refused
from tests.objects.test_geometry_checks import CASES as GEOMETRY_CASES
from vtgrasp_cli.app import main

REPO = Path(__file__).resolve().parents[2]
SEED_PATTERN = r"--seed must be an integer from 0 to 2\*\*63 - 1, got "
HUGE = "99999999999999999999999"


def _edit(path: Path, schema: str, change) -> None:
    """Rewrite the record at ``path`` with ``change(record)`` applied (its manifest kept)."""
    record = json.loads(path.read_text())
    record.pop("schema")
    change(record)
    write_json_file(path, schema, record)


def _set(path: tuple, value):
    def change(record):
        target = record
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return change


# ----------------------------------------------------------------------------- seeds

SEED_COMMANDS = {
    "scene": lambda t: ["scene", "--object", "mustard", "--run", str(t / "run")],
    "collect": lambda t: [
        "collect",
        "--objects",
        "train",
        "--grasps",
        "1",
        "--out",
        str(t / "g.h5"),
    ],
    "plan-preshape": lambda t: ["plan-preshape", "--run", str(_perceived_run(t))],
    "plan-contact": lambda t: ["plan-contact", "--run", str(_planned_run(t))],
    "execute": lambda t: ["execute", "--run", str(_planned_run(t))],
    "evaluate": lambda t: ["evaluate", "--out", str(t / "eval"), "--object", "mustard"],
    "train-autoencoder": lambda t: [
        "train-autoencoder",
        "--data",
        "g.h5",
        "--out",
        str(t / "a.pt"),
    ],
    "train-classifiers": lambda t: [
        "train-classifiers",
        *("--data", "g.h5", "--autoencoder", "a.pt", "--out", str(t / "c.pt")),
    ],
    "train-sdf": lambda t: ["train-sdf", "--data", "g.h5", "--out", str(t / "s.pt")],
    "demo": lambda t: ["demo", "--out", str(t / "demo")],
    "eval-sdf": lambda t: ["eval-sdf", "--model", "s.pt", "--objects", "ycb", "--out", "e.json"],
}


def _seed_case(command: str, seed: str):
    def case(tmp: Path, monkeypatch):
        return [*SEED_COMMANDS[command](tmp), "--seed", seed], SEED_PATTERN + re.escape(seed)

    case.__name__ = f"{command}_seed_{'huge' if seed == HUGE else 'negative'}"
    return case


def config_file_seed_negative(tmp: Path, monkeypatch):
    run = _perceived_run(tmp)
    config = tmp / "plan.toml"
    config.write_text("seed = -5\n")
    return ["plan-preshape", "--run", str(run), "--config", str(config)], SEED_PATTERN + "-5"


# ----------------------------------------------------------------------------- resumes


def _collect_file(tmp: Path, **settings) -> Path:
    """An empty ``grasps.h5`` as ``vtgrasp collect`` creates it with ``settings``."""
    from stages.collect import CollectConfig, _execution_record, _file_settings
    from stages.io.grasp_dataset import GraspWriter
    from stages.objects.registry import load_object_set

    out = tmp / "grasps.h5"
    config = CollectConfig(**{"objects": "train", "grasps": 8, "out": out, "chunk": 4, **settings})
    names = list(load_object_set(config.objects))
    GraspWriter(
        out,
        config.objects,
        config.seed,
        _file_settings(config, len(names)),
        False,
        execution=_execution_record(config),
    ).close()
    return out


def _resume(out: Path, *extra: str) -> list[str]:
    argv = ["collect", "--objects", "train", "--grasps", "10", "--workers", "0"]
    return [*argv, "--out", str(out), "--resume", *extra]


def collect_resume_other_back_offs(tmp: Path, monkeypatch):
    out = _collect_file(tmp)
    pattern = r"back_offs \(the default\), this run asks for \(0\.045,\); cannot resume"
    return _resume(out, "--back-offs", "0.045"), pattern


def collect_resume_other_back_offs_list(tmp: Path, monkeypatch):
    out = _collect_file(tmp, back_offs=(0.0, 0.015))
    return _resume(out, "--back-offs", "0,0.03"), r"back_offs \(0\.0, 0\.015\), this run asks"


def collect_resume_other_seed(tmp: Path, monkeypatch):
    out = _collect_file(tmp)
    return _resume(out, "--seed", "1"), r"collected with seed 0, not 1; cannot resume"


def collect_resume_other_objects(tmp: Path, monkeypatch):
    out = _collect_file(tmp)
    argv = _resume(out)
    argv[argv.index("train")] = "ycb-like"
    return argv, r"collected with object_set train, not ycb-like"


def collect_resume_other_physics(tmp: Path, monkeypatch):
    out = _collect_file(tmp)
    physics = tmp / "physics.toml"
    physics.write_text("[physics]\nsolver_iterations = 150\n")
    return _resume(out, "--physics", str(physics)), r"physics None, this run asks for .*physics"


def evaluate_resume_other_checkpoint(tmp: Path, monkeypatch):
    """An evaluation begun with one pointsdf.pt, resumed after it was replaced."""
    import stages.evaluate

    out = tmp / "eval"
    argv = ["evaluate", "--out", str(out), "--object", "mustard", "--methods", "ours"]
    real = stages.evaluate._check_settings

    def settings_only(config, tasks, settings, out, progress):
        real(out, settings)  # what a first run records, before its scenes
        raise InputError("stopped after the settings")

    monkeypatch.setattr(stages.evaluate, "_run", settings_only)
    assert main(argv) == 2
    monkeypatch.undo()
    path = out / "evaluation.json"
    stored = json.loads(path.read_text())
    stored["settings"]["checkpoints"]["pointsdf.pt"] = "0" * 64
    path.write_text(json.dumps(stored))
    _forbid(monkeypatch, "stages.runtime.parallel", "TaskRunner")
    return argv, r"planned with another pointsdf\.pt \(sha256 000000000000\.\.\., now "


# ----------------------------------------------------------------------------- records


def execute_contact_q_target_50_rad(tmp: Path, monkeypatch):
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    _edit(run / "contact.json", CONTACT_SCHEMA, _set(("q_target", 0), 50.0))
    return ["execute", "--run", str(run)], r"invalid contact\.json: q_target: hand joint 0 is 50"


def execute_contact_unknown_sdf(tmp: Path, monkeypatch):
    """A bad ``sdf`` inside contact.json names the file's field, not the --sdf option."""
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    _edit(run / "contact.json", CONTACT_SCHEMA, _set(("sdf",), "bogus"))
    return ["execute", "--run", str(run)], r"contact\.json: invalid contact\.json: sdf: Input"


def execute_scene_negative_size(tmp: Path, monkeypatch):
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    _edit(run / "scene.json", SCENE_SCHEMA, _set(("perception", "size", 1), -0.06))
    return ["execute", "--run", str(run)], r"scene\.json: perception\.size: must be positive"


def preshape_scene_negative_size(tmp: Path, monkeypatch):
    run = _perceived_run(tmp)
    _edit(run / "scene.json", SCENE_SCHEMA, _set(("perception", "size", 0), -0.06))
    return ["plan-preshape", "--run", str(run)], r"perception\.size: must be positive"


def contact_scene_nan_pose(tmp: Path, monkeypatch):
    run = _planned_run(tmp)
    _edit(run / "scene.json", SCENE_SCHEMA, _set(("truth", "T_world_object", 0, 3), float("nan")))
    pattern = r"truth\.T_world_object\.0\.3: Input should be a finite number"
    return ["plan-contact", "--run", str(run), "--sdf", "true-mesh"], pattern


def contact_preshape_unknown_status(tmp: Path, monkeypatch):
    """An unknown status is refused, not read as no_preshape."""
    run = _planned_run(tmp)
    _edit(run / "preshape.json", PRESHAPE_SCHEMA, _set(("status",), "maybe"))
    return ["plan-contact", "--run", str(run), "--sdf", "true-mesh"], r"preshape\.json: status"


def execute_preshape_arm_path_outside_limits(tmp: Path, monkeypatch):
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    _edit(run / "preshape.json", PRESHAPE_SCHEMA, _set(("arm_path", 0, 3), 9.0))
    return ["execute", "--run", str(run)], r"arm_path\.0: arm joint 3 is 9 rad, outside"


def execute_preshape_truncated(tmp: Path, monkeypatch):
    run = _planned_run(tmp)
    text = (run / "preshape.json").read_text()
    (run / "preshape.json").write_text(text[: len(text) // 2])
    return ["execute", "--run", str(run)], r"preshape\.json: not JSON"


def execute_scene_seed_a_string(tmp: Path, monkeypatch):
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    _edit(run / "scene.json", SCENE_SCHEMA, _set(("seed",), "7"))
    return ["execute", "--run", str(run)], r"scene\.json: seed: Input should be a valid integer"


def show_outcome_success_a_string(tmp: Path, monkeypatch):
    from stages.io.run_files import OUTCOME_SCHEMA

    run = _planned_run(tmp)
    record = {"status": "lifted", "success": "yes", "controller": "ours", "seed": 0, "config": {}}
    write_json_file(run / "outcome.json", OUTCOME_SCHEMA, record)
    argv = ["show", "--run", str(run), "--out", str(tmp / "show.png")]
    return argv, r"invalid outcome\.json: success: Input should be a valid boolean"


# ----------------------------------------------------------------------------- file system


def compare_out_is_a_folder(tmp: Path, monkeypatch):
    (tmp / "report").mkdir()
    results = REPO / "docs" / "results"
    argv = ["compare", str(results / "grasping"), str(results / "grasping_9poses")]
    return [*argv, "--out", str(tmp / "report")], r"report: Is a directory$"


def collect_out_under_a_file(tmp: Path, monkeypatch):
    (tmp / "afile").write_text("x")
    argv = ["collect", "--objects", "train", "--grasps", "1", "--workers", "0"]
    return [
        *argv,
        "--out",
        str(tmp / "afile" / "g.h5"),
    ], r"afile: File exists \(a file where a folder is needed\)$"


def scene_run_under_a_file(tmp: Path, monkeypatch):
    (tmp / "afile").write_text("x")
    argv = ["scene", "--object", "mustard", "--run", str(tmp / "afile" / "run")]
    return argv, r"afile/run: Not a directory$"


def scene_run_read_only(tmp: Path, monkeypatch):
    """A folder the process may not write to (simulated: the tests may run as root)."""
    import tempfile

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(Path(kwargs["dir"]) / ".x.tmp"))

    monkeypatch.setattr(tempfile, "mkstemp", refused)
    argv = ["scene", "--object", "mustard", "--run", str(tmp / "run"), "--no-noise"]
    return argv, r"run/(scene\.json|rgb\.png|depth\.png|[a-z_.]+): Permission denied$"


# ----------------------------------------------------------------------------- physics


def _override(tmp: Path) -> Path:
    physics = tmp / "physics.toml"
    physics.write_text("[object_contact.overrides.mustrad]\nlateral_friction = 0.7\n")
    return physics


def collect_physics_unknown_object(tmp: Path, monkeypatch):
    argv = ["collect", "--objects", "train", "--grasps", "1", "--workers", "0"]
    argv += ["--out", str(tmp / "g.h5"), "--physics", str(_override(tmp))]
    return argv, r"overrides names unknown object 'mustrad'"


def execute_physics_unknown_object(tmp: Path, monkeypatch):
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    argv = ["execute", "--run", str(run), "--physics", str(_override(tmp))]
    return argv, r"overrides names unknown object 'mustrad'"


def scene_physics_unknown_object(tmp: Path, monkeypatch):
    argv = ["scene", "--object", "mustard", "--run", str(tmp / "run")]
    return [*argv, "--physics", str(_override(tmp))], r"overrides names unknown object 'mustrad'"


def evaluate_physics_unknown_object(tmp: Path, monkeypatch):
    argv = ["evaluate", "--out", str(tmp / "eval"), "--object", "mustard"]
    return [*argv, "--physics", str(_override(tmp))], r"overrides names unknown object 'mustrad'"


def scene_object_off_the_table(tmp: Path, monkeypatch):
    physics = tmp / "physics.toml"
    physics.write_text("object_xy = [2.0, 0.0]\n")
    argv = ["scene", "--object", "mustard", "--run", str(tmp / "run"), "--physics", str(physics)]
    return argv, r"object placed off the table"


def _geometry_case(name: str):
    build, pattern = GEOMETRY_CASES[name]

    def case(tmp: Path, monkeypatch):
        meshes = tmp / "meshes"
        meshes.mkdir()
        obj = build(meshes)
        argv = ["demo", "--objects", str(meshes), "--object", obj, "--out", str(tmp / "demo")]
        return argv, pattern

    case.__name__ = f"demo_{name}"
    return case


CASES = [
    *(_seed_case(c, HUGE) for c in SEED_COMMANDS),
    *(_seed_case(c, "-1") for c in ("scene", "collect", "execute", "evaluate")),
    config_file_seed_negative,
    collect_resume_other_back_offs,
    collect_resume_other_back_offs_list,
    collect_resume_other_seed,
    collect_resume_other_objects,
    collect_resume_other_physics,
    evaluate_resume_other_checkpoint,
    execute_contact_q_target_50_rad,
    execute_contact_unknown_sdf,
    execute_scene_negative_size,
    preshape_scene_negative_size,
    contact_scene_nan_pose,
    contact_preshape_unknown_status,
    execute_preshape_arm_path_outside_limits,
    execute_preshape_truncated,
    execute_scene_seed_a_string,
    show_outcome_success_a_string,
    compare_out_is_a_folder,
    collect_out_under_a_file,
    scene_run_under_a_file,
    scene_run_read_only,
    collect_physics_unknown_object,
    execute_physics_unknown_object,
    scene_physics_unknown_object,
    evaluate_physics_unknown_object,
    scene_object_off_the_table,
    *(_geometry_case(name) for name in GEOMETRY_CASES),
]


@pytest.mark.parametrize("case", CASES, ids=[c.__name__ for c in CASES])
def test_untrusted_input_is_one_line_exit_2_and_changes_nothing(
    case, tmp_path, monkeypatch, capsys, caplog
):
    monkeypatch.chdir(tmp_path)
    assert_refused(case, tmp_path, monkeypatch, capsys, caplog)


def test_the_table_holds_every_case():
    assert len(CASES) >= 45
