"""``evaluate``: scenes x methods as pipelines of run folders, results.csv, report, resume.

The fast tests replace the four stages by fakes that write minimal files (and count their
calls), so they check the orchestration without simulating; one slow test runs the real
stages on one scene (an oracle preshape stands in for the learned planner, whose tiny test
models find no preshape).
"""

from __future__ import annotations

import json
import shutil
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from stages import evaluate, execute
from stages.errors import InputError
from stages.evaluation.report import FIGURES, render_report, write_report
from stages.evaluation.results import COLUMN_NAMES, read_results, write_results
from stages.io.run_files import (
    CONTACT_FILE,
    CONTACT_SCHEMA,
    PRESHAPE_FILE,
    PRESHAPE_SCHEMA,
    SCENE_SCHEMA,
    write_json_file,
)
from stages.robot.joints import HAND_OPEN

# ------------------------------------------------------------------------------------ fakes

EXECUTE_RUN = execute.run
TRUE_MESH = Path(__file__).parents[1] / "data" / "configs" / "evaluate" / "true-mesh.toml"
"""The shipped preset that plans every method's contacts on the true mesh."""
"""The real ``execute.run`` (validate, one attempt, regrasps), before a fake replaces it."""


@pytest.fixture
def dummy_models(tmp_path) -> Path:
    """A models folder that passes evaluate's file check (the fakes never load it)."""
    folder = tmp_path / "models"
    folder.mkdir()
    for name in ("autoencoder.pt", "classifiers.pt"):
        (folder / name).write_bytes(b"")
    return folder


@pytest.fixture
def fake_stages(monkeypatch):
    """Replace scene / plan-preshape / plan-contact / execute by file-writing fakes.

    Returns the Counter of calls, keyed ``scene``, ``preshape:<method>``, ``contact:<sdf>``,
    ``execute:<controller>``. ``calls.fail`` (a set of controllers) makes execute raise.
    """
    from stages import execute, plan_contact, plan_preshape, scene
    from stages.models import bundle
    from stages.planning import sdf_sources

    calls: Counter = Counter()
    calls.fail = set()

    def fake_scene(config):
        calls["scene"] += 1
        run = Path(config.run)
        run.mkdir(parents=True, exist_ok=True)
        write_json_file(
            run / "scene.json",
            SCENE_SCHEMA,
            {
                "object": {"set": config.objects, "name": config.object, "yaw_deg": config.yaw_deg},
                "seed": config.seed,
                "perception": {"size": [0.1, 0.1, 0.2]},
            },
        )
        np.save(run / "voxels.npy", np.zeros((32, 32, 32), np.uint8))

    def fake_preshape(config):
        calls[f"preshape:{config.method}"] += 1
        status = "ok" if config.method == "ours" else "no_preshape"  # B3 never finds one here
        record = {
            "status": status,
            "method": config.method,
            "seed": config.seed,
            "palm_pose": [0.0] * 6,
            "timing": {"total": 1.5},
        }
        if status == "ok":  # what its reader requires of a plan (stages.io.records)
            record.update(
                T_world_palm=np.eye(4).tolist(),
                q_hand=HAND_OPEN.tolist(),
                q_arm=[0.0] * 7,
                arm_path=[[0.0] * 7],
            )
        write_json_file(Path(config.run) / PRESHAPE_FILE, PRESHAPE_SCHEMA, record)
        return record

    def fake_contact(config):
        calls[f"contact:{config.sdf}"] += 1
        record = {
            "status": "converged",
            "sdf": config.sdf,
            "q_preshape": HAND_OPEN.tolist(),
            "q_target": HAND_OPEN.tolist(),
            "contact_points": [[0.0] * 3] * 4,
            "timing": {"total": 0.5},
        }
        write_json_file(Path(config.run) / CONTACT_FILE, CONTACT_SCHEMA, record)
        return record

    def fake_execute(config):
        calls[f"execute:{config.controller}"] += 1
        if config.controller in calls.fail:
            raise RuntimeError(f"simulated crash of {config.controller}")
        run = Path(config.run)
        pre = json.loads((run / PRESHAPE_FILE).read_text())
        if pre["status"] != "ok":
            outcome = {
                "status": "not_executed",
                "success": False,
                "reason": f"preshape status {pre['status']!r}",
            }
        else:
            p = 0.8 if config.gate_on() else None
            contact = json.loads((run / CONTACT_FILE).read_text())
            win = config.controller == "ours"
            outcome = {
                "status": "lifted" if win else "dropped",
                "success": win,
                "reason": None,
                "controller": config.controller,
                "seed": config.seed,
                "config": {"episode": {"controller": config.controller}},
                "fingertips_in_contact": {
                    "tactile": 4 if win else 2,
                    "true": 3,
                    "after_squeeze_true": 3,
                },
                "object_tilt_deg": 2.0 if win else 30.0,
                "tilted": not win,
                "fell": False,
                "hc_probability": p,
                "hc_threshold": config.episode.hc_threshold,
                "timing": {"total": 9.0},
                "sdf": contact["sdf"] if config.controller == "ours" else None,
            }
        write_json_file(run / "outcome.json", execute.OUTCOME_SCHEMA, outcome)
        return outcome

    monkeypatch.setattr(scene, "run", fake_scene)
    monkeypatch.setattr(plan_preshape, "run", fake_preshape)
    monkeypatch.setattr(plan_contact, "run", fake_contact)
    monkeypatch.setattr(execute, "run", fake_execute)
    monkeypatch.setattr(sdf_sources, "build_sdf", lambda *a, **k: ("sdf", {}))
    monkeypatch.setattr(bundle, "hc_gate_for_run", lambda run, models: lambda q: 0.8)
    return calls


def _config(out, models, **kw):
    base = dict(
        out=out,
        object_names=("spam",),
        poses=1,
        models=models,
        workers=0,
        contact_sdf="true-mesh",
        methods=("ours", "b1"),
    )
    return _evaluate_config(**{**base, **kw})


STAGE_OPTIONS = {
    "prefer_opposed": "preshape.prefer_opposed",
    "approach_sdf": "preshape.approach_sdf",
    "hc_threshold": "execute.episode.hc_threshold",
    "regrasp": "execute.regrasp",
    "squeeze": "execute.episode.squeeze.mode",
    "pictures": "execute.pictures",
}
"""Short names of the stage config fields the tests set (their TOML keys on the right)."""


def _evaluate_config(**kw):
    """An EvaluateConfig from evaluate's option names (the stage options into their configs)."""
    from stages.config import config_from_record, nest

    flat = {STAGE_OPTIONS.get(k, k): v for k, v in kw.items()}
    return config_from_record(evaluate.EvaluateConfig, nest(flat))


# ------------------------------------------------------------------------------------ tests


def test_one_scene_two_methods_rows_report_and_shared_plans(tmp_path, dummy_models, fake_stages):
    out = tmp_path / "eval"
    seen = []
    result = evaluate.run(_config(out, dummy_models), progress=lambda *a: seen.append(a))
    rows = read_results(out / "results.csv")
    assert [r["method"] for r in rows] == ["ours", "b1"] and len(result.rows) == 2
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == COLUMN_NAMES
    ours, b1 = rows
    assert ours["object"] == "spam" and ours["category"] == "low_profile"
    assert ours["yaw_deg"] == 0.0 and ours["run"] == "runs/spam/yaw000/ours"
    assert ours["success"] is True and ours["executed"] is True and b1["success"] is False
    assert ours["hc_probability"] == 0.8 and b1["hc_probability"] is None  # h_c off for B1
    assert ours["hc_threshold"] == 0.0 and b1["hc_threshold"] is None
    assert ours["tips_tactile"] == 4 and b1["tilted"] is True
    assert ours["scene_seed"] == b1["scene_seed"] == evaluate.scene_seed(0, "spam", 0.0)
    assert ours["t_preshape_s"] == 1.5 and ours["t_execute_s"] == 9.0
    assert ours["t_scene_s"] is not None
    # the scene, ours' preshape and its contact plan are made once and shared by B1
    assert fake_stages == Counter(
        {"scene": 1, "preshape:ours": 1, "contact:true-mesh": 1, "execute:ours": 1, "execute:b1": 1}
    )
    for method in ("ours", "b1"):
        run = out / "runs" / "spam" / "yaw000" / method
        for name in ("scene.json", "voxels.npy", "preshape.json", "contact.json", "outcome.json"):
            assert (run / name).is_file(), (method, name)
    report = (out / "report.md").read_text()
    assert "| ours |" in report and "| B1 |" in report
    assert "episodes: 2" in report and "commit:" in report and "date:" in report
    assert "75 %" in report and "40 %" in report  # the paper's ours: tall, low profile
    assert (out / FIGURES["success"]).stat().st_size > 1000
    assert (out / FIGURES["tips"]).is_file()
    assert seen[0] == (0, 2, 0, 0) and seen[-1] == (2, 2, 1, 2)


def test_the_oracle_plans_its_own_preshape_and_contacts(
    tmp_path, dummy_models, fake_stages, monkeypatch
):
    def fake_oracle(run, task):
        fake_stages["oracle"] += 1
        for name, schema, record in (
            (PRESHAPE_FILE, PRESHAPE_SCHEMA, {"status": "ok", "palm_pose": [0.0] * 6}),
            (CONTACT_FILE, CONTACT_SCHEMA, {"status": "converged", "sdf": "true-mesh"}),
        ):
            write_json_file(run / name, schema, {**record, "timing": {"total": 1.0}})

    monkeypatch.setattr(evaluate, "_plan_oracle", fake_oracle)
    out = tmp_path / "eval"
    evaluate.run(_config(out, dummy_models, methods=("ours", "oracle")))
    rows = {r["method"]: r for r in read_results(out / "results.csv")}
    assert rows["oracle"]["executed"] is True and rows["oracle"]["preshape_method"] == "oracle"
    assert fake_stages["oracle"] == 1 and fake_stages["preshape:ours"] == 1
    assert fake_stages["contact:true-mesh"] == 1  # ours' plan only: the oracle planned its own
    assert "| ORACLE |" in (out / "report.md").read_text()


def test_resume_skips_finished_episodes_and_retries_errors(tmp_path, dummy_models, fake_stages):
    out = tmp_path / "eval"
    fake_stages.fail = {"b1"}
    first = evaluate.run(_config(out, dummy_models))
    status = {r["method"]: r["outcome_status"] for r in first.rows}
    assert status == {"ours": "lifted", "b1": "error"}  # the crash is a row, not an exception
    b1 = next(r for r in first.rows if r["method"] == "b1")
    assert "simulated crash" in b1["reason"] and b1["executed"] is False
    assert (out / "runs" / "spam" / "yaw000" / "b1" / evaluate.ERROR_FILE).is_file()
    assert read_results(out / "results.csv")[1]["outcome_status"] == "error"

    # rerun: ours is not run again, B1 is retried from its stored plans
    fake_stages.fail = set()
    fake_stages.clear()
    second = evaluate.run(_config(out, dummy_models))
    assert fake_stages == Counter({"execute:b1": 1})
    assert [r["outcome_status"] for r in second.rows] == ["lifted", "dropped"]
    assert not (out / "runs" / "spam" / "yaw000" / "b1" / evaluate.ERROR_FILE).exists()

    # a finished scene is not sent to a worker at all; adding a method runs only that one
    fake_stages.clear()
    assert evaluate.run(_config(out, dummy_models)).ran == 0 and not fake_stages
    third = evaluate.run(_config(out, dummy_models, methods=("ours", "b1", "b3", "b4")))
    assert fake_stages == Counter(
        {"preshape:b3": 1, "contact:true-mesh": 1, "contact:visible-mesh": 1, "execute:ours": 2}
    )
    by_method = {r["method"]: r for r in third.rows}
    assert by_method["b3"]["preshape_method"] == "b3"
    assert by_method["b3"]["outcome_status"] == "not_executed"
    assert by_method["b4"]["contact_sdf"] == "visible-mesh"
    assert "| B3 |" in (out / "report.md").read_text()


def test_the_report_names_the_commits_its_episodes_ran(tmp_path, dummy_models, fake_stages):
    from stages.io.manifest import manifest_path

    out = tmp_path / "eval"
    evaluate.run(_config(out, dummy_models))
    # as if ours ran at one commit and b1 at another (a resumed evaluation)
    for method, commit in (("ours", "a" * 40), ("b1", "b" * 40)):
        outcome = out / "runs" / "spam" / "yaw000" / method / "outcome.json"
        manifest_path(outcome).write_text(json.dumps({"git_commit": commit}))
    assert evaluate.run(_config(out, dummy_models)).ran == 0
    report = (out / "report.md").read_text()
    assert "- episodes by commit: `aaaaaaaaaaaa 1, bbbbbbbbbbbb 1`" in report
    # the report's commit is the tree's at the start, and at the end too when it moved
    assert evaluate._commit_line("c1", "c1") == "c1"
    assert evaluate._commit_line("c1", "c2") == "c1 at the start, c2 at the end"


def test_the_heuristic_plans_its_own_preshape_and_contacts(tmp_path, dummy_models, fake_stages):
    out = tmp_path / "eval"
    evaluate.run(_config(out, dummy_models, methods=("ours", "heuristic")))
    rows = {r["method"]: r for r in read_results(out / "results.csv")}
    assert rows["heuristic"]["preshape_method"] == "heuristic"
    assert rows["heuristic"]["controller"] == "ours" and rows["heuristic"]["attempts"] == 1
    assert fake_stages["preshape:heuristic"] == 1 and fake_stages["contact:true-mesh"] == 2
    assert "| HEURISTIC |" in (out / "report.md").read_text()


def test_regrasp_rows_are_the_last_attempts_and_resume_an_interrupted_regrasp(
    tmp_path, dummy_models, fake_stages, monkeypatch
):
    monkeypatch.setattr(execute, "run", EXECUTE_RUN)  # the real one: it calls the regrasps
    attempts = []

    def attempt(config):  # rejected first, lifted on the second replanned attempt
        attempts.append(config.run.name)
        status = "lifted" if config.run.name == "regrasp-2" else "rejected"
        outcome = {
            "status": status,
            "success": status == "lifted",
            "hc_probability": 0.3,
            "controller": config.controller,
            "seed": config.seed,
            "config": {},
        }
        write_json_file(config.run / "outcome.json", execute.OUTCOME_SCHEMA, outcome)
        return outcome

    monkeypatch.setattr(execute, "execute_once", attempt)
    out = tmp_path / "eval"
    with pytest.raises(InputError, match="needs the h_c gate"):
        evaluate.run(_config(out, dummy_models, methods=("ours",), regrasp=2))
    config = _config(out, dummy_models, methods=("ours",), regrasp=2, hc_threshold=0.5)
    (row,) = evaluate.run(config).rows
    assert attempts == ["ours", "regrasp-1", "regrasp-2"]
    assert row["attempts"] == 3 and row["success"] and row["outcome_status"] == "lifted"
    assert row["run"] == "runs/spam/yaw000/ours/regrasp-2"
    assert fake_stages["preshape:ours"] == 3  # the shared plan, then one per regrasp
    report = (out / "report.md").read_text()
    assert "## Regrasps after an h_c rejection" in report and "| ours | 1 | 1 | 1/1" in report
    assert json.loads((out / "evaluation.json").read_text())["settings"]["regrasp"] == 2

    # killed after the first attempt: the rerun does the regrasps, not the first attempt again
    ours = out / "runs" / "spam" / "yaw000" / "ours"
    for name in ("regrasp.json", "regrasp-1", "regrasp-2"):
        path = ours / name
        path.unlink() if path.is_file() else shutil.rmtree(path)
    attempts.clear()
    (row,) = evaluate.run(config).rows
    assert attempts == ["regrasp-1", "regrasp-2"] and row["attempts"] == 3


def test_other_settings_in_the_same_folder_are_refused(tmp_path, dummy_models, fake_stages):
    out = tmp_path / "eval"
    evaluate.run(_config(out, dummy_models))
    with pytest.raises(InputError, match="other settings"):
        evaluate.run(_config(out, dummy_models, seed=1))
    # an opt-in setting recorded only when on is compared too, in both directions
    opted = tmp_path / "opted"
    evaluate.run(_config(opted, dummy_models, approach_sdf=True))
    with pytest.raises(InputError, match="approach_sdf True -> None"):
        evaluate.run(_config(opted, dummy_models))
    with pytest.raises(InputError, match="regrasp None -> 1"):
        evaluate.run(_config(out, dummy_models, regrasp=1, hc_threshold=0.5))


@pytest.mark.parametrize(
    "change, message",
    [
        ({"experiment": "juggling"}, "--experiment"),
        ({"methods": ("ours", "b9")}, "--methods"),
        ({"object_names": ("teapot",)}, "unknown object"),
        ({"objects": "no-such-set"}, "object set"),
        ({"poses": 0}, "--poses"),
        ({"contact_sdf": "magic"}, "contact_sdf must be one of"),
        ({"hc_threshold": 1.5}, "hc_threshold must be in"),
        ({"squeeze": "hard"}, "squeeze.mode must be one of"),
        ({"executor": "slurm"}, "executor must be one of"),
        ({"regrasp": 1}, "regrasp needs the h_c gate"),
        ({"contact_sdf": "pointsdf"}, "pointsdf.pt"),
    ],
)
def test_bad_input_is_refused(tmp_path, dummy_models, change, message):
    with pytest.raises(InputError, match=message):
        evaluate.resolve(_config(tmp_path / "eval", dummy_models, **change))


def test_experiments_default_objects_methods_and_poses(tmp_path, dummy_models):
    tasks, _ = evaluate.resolve(
        evaluate.EvaluateConfig(out=tmp_path, models=dummy_models, contact_sdf="true-mesh")
    )
    assert len(tasks) == 18 * 3 and tasks[0].methods == ("ours", "b1", "b2", "b3", "b4")
    assert [t.yaw_deg for t in tasks[:3]] == [0.0, 120.0, 240.0]
    assert Counter(t.category for t in tasks) == {"tall": 24, "low_profile": 30}
    tasks, _ = evaluate.resolve(
        evaluate.EvaluateConfig(
            out=tmp_path, experiment="contact", models=dummy_models, contact_sdf="true-mesh"
        )
    )
    assert sorted({t.object_name for t in tasks}) == sorted(evaluate.CONTACT_OBJECTS)
    assert len(tasks) == 25 and tasks[0].methods == ("ours", "b1", "b5")
    # a scene's seed does not depend on which other scenes are evaluated
    assert tasks[0].scene_seed == evaluate.scene_seed(0, tasks[0].object_name, 0.0)
    assert evaluate.yaw_label(51.428571) == "yaw051.43"


def _row(obj, category, method, success, executed=True, tips=4, p=None, tilted=False, **kw):
    row = {
        "experiment": "contact",
        "object": obj,
        "display_name": obj.replace("_", " "),
        "category": category,
        "yaw_deg": 0.0,
        "method": method,
        "seed": 0,
        "scene_seed": 1,
        "preshape_status": "ok" if executed else "table_collision",
        "contact_status": "converged",
        "outcome_status": ("lifted" if success else "dropped") if executed else "not_executed",
        "executed": executed,
        "success": success,
        "tips_tactile": tips if executed else None,
        "tips_true": tips if executed else None,
        "tilted": tilted,
        "fell": False,
        "hc_probability": p,
        "t_execute_s": 10.0,
    }
    return {**row, **kw}


def test_report_from_a_hand_made_table(tmp_path):
    rows = [
        _row("mustard", "tall", "ours", True, p=0.9),
        _row("mustard", "tall", "ours", False, p=0.2),
        _row("mustard", "tall", "b1", False, tips=1, tilted=True),
        _row("mustard", "tall", "b5", True, tips=3),
        _row("spam", "low_profile", "ours", False, executed=False),
        _row("spam", "low_profile", "b1", False, executed=False),
        _row(
            "spam",
            "low_profile",
            "b5",
            False,
            outcome_status="error",
            executed=False,
            reason="RuntimeError: boom",
        ),
    ]
    write_results(rows, tmp_path / "results.csv")
    rows = read_results(tmp_path / "results.csv")
    assert rows[0]["success"] is True and rows[0]["hc_probability"] == 0.9
    files = write_report(
        rows,
        tmp_path,
        {"experiment": "contact", "command": "vtgrasp x", "commit": "abc", "date": "today"},
    )
    names = {f.name for f in files}
    assert {"report.md", FIGURES["success"], FIGURES["tips"], FIGURES["hc"]} <= names
    report = (tmp_path / "report.md").read_text()
    for method in ("ours", "B1", "B5"):
        assert f"| {method} |" in report
    assert "episodes: 7" in report and "`abc`" in report and "`vtgrasp x`" in report
    assert "| mustard | tall | 1/2 (50 %) | 0/1 (0 %) | 1/1 (100 %) |" in report
    # fingertips in contact: ours' two executed grasps had 4 tips, B1's one had 1
    assert "| ours | 0 / 0 | 0 / 0 | 0 / 0 | 0 / 0 | 2 / 2 |" in report
    assert "| B1 | 1 | 1 | 0 | 21 | 3 |" in report  # tilted 1 of 1; paper 21 and 3 of 25
    assert "preshape table_collision 1" in report and "error 1" in report
    assert "RuntimeError: boom" in report
    assert "Low-profile attempts not executed, all methods: 3 of 3 (paper: 72 of 150" in report
    assert "| ours | 2 | 1 | 1.00 |" in report  # h_c separates ours' two grasps: AP 1
    # Clopper-Pearson: 1 of 3 for ours (0.8-91 %); two ours episodes of one scene: no pairing
    assert "| ours | 1/3 (33 %) | 1–91 % | – | – | – | – |" in report
    assert "| B5 | 1/2 (50 %) | 1–99 % | – | – | – | – |" in report


def test_report_pairs_each_method_with_ours_scene_by_scene(tmp_path):
    rows = [_row(f"obj{i}", "tall", "ours", True) for i in range(7)]
    rows += [_row(f"obj{i}", "tall", "b1", i == 0) for i in range(7)]
    report = render_report(rows, {"experiment": "grasping"})
    # B1 lifts 1 of the 7 scenes ours lifts: 6 discordant, all for ours: p = 2 / 2^6
    assert "| B1 | 1/7 (14 %) | 0–58 % | 7 | 6 | 0 | 0.03 |" in report
    assert "| ours | 7/7 (100 %) | 59–100 % | – | – | – | – |" in report


def test_report_of_nothing(tmp_path):
    assert "No episodes" in render_report([], {"experiment": "grasping"})


def test_cli_command_runs_and_refuses_bad_input(tmp_path, dummy_models, fake_stages):
    import typer
    from typer.testing import CliRunner

    from vtgrasp_cli.evaluate_cmd import evaluate_command

    app = typer.Typer()
    app.command()(evaluate_command)
    out = tmp_path / "eval"
    args = [
        "--out",
        str(out),
        "--object",
        "spam",
        "--poses",
        "1",
        "--methods",
        "ours,b2",
        "--models",
        str(dummy_models),
        "--workers",
        "0",
        "--config",
        str(TRUE_MESH),
    ]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "2 episodes" in result.output
    assert [r["method"] for r in read_results(out / "results.csv")] == ["ours", "b2"]
    report = (out / "report.md").read_text()
    # the options given, in the command's order (the config's own options, no hand-built line)
    assert f"`vtgrasp evaluate --out {out} --methods ours,b2 --object spam --poses 1" in report
    assert f"--workers 0 --config {TRUE_MESH}`" in report
    result = CliRunner().invoke(app, [*args, "--methods", "x"])
    assert result.exit_code == 2 and "'x': not one of ours" in result.output


def test_vtgrasp_evaluate_exits_2_on_bad_input(tmp_path):
    from vtgrasp_cli.app import app, main

    if "evaluate" not in {c.name for c in app.registered_commands}:
        pytest.skip("vtgrasp evaluate is not registered in vtgrasp_cli/app.py yet")
    assert main(["evaluate", "--experiment", "juggling", "--out", str(tmp_path)]) == 2


# ------------------------------------------------------------------------------------ slow


@pytest.fixture
def oracle_preshape(monkeypatch):
    """plan-preshape replaced by the oracle top grasp on the true object (tiny test models find
    no preshape), written with the palm pose in the perceived frame as h_c needs it."""
    from stages import plan_preshape

    def plan(config):
        from stages.io.grasp_dataset import palm_pose_vector
        from stages.io.run_files import read_scene
        from stages.objects.registry import get_object
        from stages.planning.oracle import OracleConfig, plan_oracle
        from stages.sim.world import World

        scene = read_scene(config.run)
        model = get_object(scene["object"]["set"], scene["object"]["name"])
        with World(robot="full", seed=0) as world:
            world.reset_joints(q_hand=None, q_arm=np.zeros(7))
            spawned = model.spawn(
                world.client,
                model.resting_position(world.config.object_xy),
                np.radians(scene["object"]["yaw_deg"]),
            )
            world.settle(spawned.body_id)
            preshape, _ = plan_oracle(
                world, spawned, model, seed=1, config=OracleConfig(approach="top")
            )
        T_perceived = np.asarray(scene["perception"]["T_world_object"])
        if preshape["status"] == "ok":
            T = np.linalg.inv(T_perceived) @ np.asarray(preshape["T_world_palm"])
            preshape["palm_pose"] = palm_pose_vector(T).tolist()
        preshape["timing"] = {"total": 0.0}
        write_json_file(Path(config.run) / PRESHAPE_FILE, PRESHAPE_SCHEMA, preshape)
        return preshape

    monkeypatch.setattr(plan_preshape, "run", plan)


@pytest.mark.slow
def test_real_stages_one_scene(tmp_path, tiny_models, oracle_preshape):
    out = tmp_path / "eval"
    config = _evaluate_config(
        out=out,
        object_names=("pringles",),
        poses=1,
        models=tiny_models,
        workers=0,
        contact_sdf="true-mesh",
        methods=("ours", "b1"),
        pictures=False,
    )
    result = evaluate.run(config)
    ours, b1 = result.rows
    assert ours["preshape_status"] == "ok" and ours["contact_status"] in ("converged", "stalled")
    for row in (ours, b1):
        assert row["executed"]
        assert row["outcome_status"] in ("lifted", "dropped", "lift_unreachable")
        assert 0 <= row["tips_true"] <= 4 and row["t_execute_s"] > 0
        assert (out / row["run"] / "episode.h5").is_file()
    assert 0.0 <= ours["hc_probability"] <= 1.0 and b1["hc_probability"] is None
    assert read_results(out / "results.csv")[0]["method"] == "ours"
    assert evaluate.run(config).ran == 0  # resumed: nothing to do


@pytest.mark.slow
def test_process_pool_runs_scenes_in_fresh_workers(tmp_path, tiny_models):
    out = tmp_path / "eval"
    config = _evaluate_config(
        out=out,
        object_names=("domino",),
        poses=2,
        models=tiny_models,
        workers=1,
        contact_sdf="true-mesh",
        methods=("ours", "b3"),
        pictures=False,
    )
    result = evaluate.run(config)
    assert result.ran == 2 and len(result.rows) == 4
    assert [r["yaw_deg"] for r in result.rows] == [0.0, 0.0, 180.0, 180.0]
    assert all(r["outcome_status"] != "error" for r in result.rows), result.rows
    for row in result.rows:
        assert (out / row["run"] / "outcome.json").is_file()


@pytest.mark.parametrize("paper_faithful", [False, True])
def test_paper_faithful_reaches_plan_contact(tmp_path, dummy_models, monkeypatch, paper_faithful):
    """--paper-faithful plans contacts with the paper's Eq. 5 on SDF^ alone (no table cut)."""
    from stages import plan_contact

    seen = []
    monkeypatch.setattr(plan_contact, "run", lambda config: seen.append(config))
    config = _evaluate_config(
        out=tmp_path,
        paper_faithful=paper_faithful,
        contact_sdf="true-mesh",
        object_names=("domino",),
    )
    task = evaluate.resolve(replace(config, models=dummy_models))[0][0]
    evaluate._plan_contact(tmp_path, task, "pointsdf")
    (config,) = seen
    assert (config.table_clearance is None) == paper_faithful
    assert not config.link_clearance


def test_scenes_carry_the_stage_configs_whole(tmp_path, dummy_models):
    """Every field of the stage configs reaches the scene's stages (no option re-threaded):
    the defaults are the stages' own (prefer_opposed 4), any field can be set."""
    from stages.plan_preshape import PlanPreshapeConfig

    (task,) = evaluate.resolve(_config(tmp_path, dummy_models))[0]
    assert task.preshape.prefer_opposed == PlanPreshapeConfig.prefer_opposed == 4
    config = _config(tmp_path, dummy_models)
    config = replace(
        config,
        preshape=replace(config.preshape, samples=7, candidates=5),
        execute=replace(config.execute, episode=replace(config.execute.episode, hold_time=2.0)),
    )
    (task,) = evaluate.resolve(config)[0]
    assert (task.preshape.samples, task.preshape.candidates) == (7, 5)
    assert task.preshape.models == dummy_models.resolve()
    assert task.execute.episode.hold_time == 2.0 and task.execute.episode.hc_threshold == 0.0


def test_a_rerun_from_the_results_manifest_repeats_the_evaluation(
    tmp_path, dummy_models, fake_stages
):
    """``--from OUT/results.csv.manifest.json``: the recorded config, nested stage configs and
    all (into another folder with ``--out``), gives the same settings and rows."""
    from vtgrasp_cli.app import main

    first, second = tmp_path / "first", tmp_path / "second"
    args = ["--object", "spam", "--poses", "1", "--methods", "ours,b1", "--workers", "0"]
    toml = tmp_path / "variant.toml"
    toml.write_text(
        'contact_sdf = "true-mesh"\n[preshape]\nprefer_opposed = 2\n'
        '[execute.episode]\nhc_threshold = 0.4\n[execute.episode.squeeze]\nmode = "joints"\n'
    )
    args += ["--models", str(dummy_models), "--config", str(toml)]
    assert main(["evaluate", "--out", str(first), *args]) == 0
    manifest = first / "results.csv.manifest.json"
    assert main(["evaluate", "--from", str(manifest), "--out", str(second)]) == 0
    settings = [json.loads((d / "evaluation.json").read_text()) for d in (first, second)]
    assert settings[0] == settings[1]
    assert settings[0]["settings"]["squeeze"] == "joints"
    assert settings[0]["settings"]["prefer_opposed"] == 2
    rows = [read_results(d / "results.csv") for d in (first, second)]
    assert [r["outcome_status"] for r in rows[0]] == [r["outcome_status"] for r in rows[1]]
    configs = [
        json.loads((d / "results.csv.manifest.json").read_text())["config"] for d in (first, second)
    ]
    for config in configs:
        config.pop("out"), config.pop("command")
    assert configs[0] == configs[1] and configs[0]["preshape"]["prefer_opposed"] == 2


def test_in_process_plans_say_their_arm_paths_differ_from_a_run_with_workers(
    tmp_path, dummy_models, fake_stages, caplog
):
    """OMPL seeds once per process: ``--workers 0`` over more than one plan warns, once."""
    with caplog.at_level("WARNING", logger="stages.evaluate"):
        evaluate.run(_config(tmp_path / "two", dummy_models))
        evaluate.run(_config(tmp_path / "one", dummy_models, methods=("ours",)))
    warned = [r for r in caplog.records if "OMPL is seeded once per process" in r.getMessage()]
    assert len(warned) == 1
