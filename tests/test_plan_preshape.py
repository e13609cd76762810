"""plan-preshape: the optimiser improves its objective within bounds; B3 never optimises;
table-aware vs paper-faithful; bad input is refused; the file is written and deterministic."""

from __future__ import annotations

import dataclasses
import json
import shutil

import numpy as np
import pytest
import torch

from stages import plan_preshape
from stages.errors import InputError
from stages.models.bundle import load_planning_models
from stages.planning import preshape_candidates
from stages.planning import preshape_optimiser as po


@pytest.fixture(scope="module")
def scene_run(tmp_path_factory):
    from stages.scene import SceneConfig
    from stages.scene import run as scene

    run = tmp_path_factory.mktemp("scene") / "cheezeit"
    scene(SceneConfig(object="cheezeit", run=run))
    return run


def _objective(models, scene_run, table_aware=True, **weights):
    from stages.io.run_files import read_scene, read_voxels
    from stages.robot.kinematics import HandKinematics

    scene = read_scene(scene_run)
    latent = models.encode(read_voxels(scene_run))
    size = torch.tensor([scene["perception"]["size"]], dtype=torch.float32)
    ctx = po.ObjectContext(latent, size, np.array(scene["perception"]["T_world_object"]), 0.0)
    weights = po.ObjectiveWeights(table_aware=table_aware, **weights)
    return po.PreshapeObjective(models.h_p, models.g, HandKinematics(), ctx, weights)


def test_optimiser_improves_every_start_and_respects_bounds(tiny_models, scene_run):
    models = load_planning_models(tiny_models)
    objective = _objective(models, scene_run)
    rng = np.random.default_rng(0)
    x0 = rng.uniform(models.lower, models.upper, (6, 14))
    result = po.optimise(objective, x0, models.lower, models.upper, max_iterations=30)
    assert result.total.sum() > result.total0.sum()
    assert (result.total >= result.total0 - 1e-6).all()
    assert (result.x >= models.lower - 1e-12).all() and (result.x <= models.upper + 1e-12).all()


def test_the_classifier_weight_scales_h_ps_term_and_zero_drops_it(tiny_models, scene_run):
    models = load_planning_models(tiny_models)
    rng = np.random.default_rng(1)
    x = torch.as_tensor(rng.uniform(models.lower, models.upper, (5, 14)))
    paper = _objective(models, scene_run, table_aware=False).terms(x)
    expected = paper["log_hp"] + 0.5 * paper["log_g"]  # the paper's log h_p + 0.5 log g
    torch.testing.assert_close(paper["total"], expected, rtol=0, atol=0)
    without = _objective(models, scene_run, table_aware=False, classifier=0.0).terms(x)
    torch.testing.assert_close(without["total"], 0.5 * paper["log_g"], rtol=0, atol=0)
    assert not torch.equal(without["total"], paper["total"])


def test_table_term_penalises_a_hand_below_the_table(tiny_models, scene_run):
    models = load_planning_models(tiny_models)
    objective = _objective(models, scene_run)
    x = torch.as_tensor(0.5 * (models.lower + models.upper))[None].clone()
    T_wo = objective.ctx.T_world_object
    high, low = x.clone(), x.clone()
    # palm 30 cm above / 30 cm below the object's centre, in the object frame
    high[0, :3] = torch.as_tensor(T_wo[:3, :3].T @ np.array([0, 0, 0.3]))
    low[0, :3] = torch.as_tensor(T_wo[:3, :3].T @ np.array([0, 0, -0.3]))
    assert float(objective.terms(high)["table"][0]) == 0.0
    assert float(objective.terms(low)["table"][0]) > 10.0
    faithful = _objective(models, scene_run, table_aware=False)
    assert float(faithful.terms(low)["table"][0]) == 0.0


def test_plan_writes_preshape_json_and_is_deterministic(tiny_models, scene_run, tmp_path):
    runs = []
    for name in ("a", "b"):
        run = tmp_path / name
        shutil.copytree(scene_run, run)
        plan_preshape.run(
            plan_preshape.PlanPreshapeConfig(run=run, models=tiny_models, samples=6, candidates=3)
        )
        runs.append(json.loads((run / "preshape.json").read_text()))
    a, b = runs
    assert a["schema"] == "vtgrasp.preshape/1"
    assert a["status"] in ("ok", "no_preshape", "no_path")
    assert a["candidates"] == b["candidates"] and a["status"] == b["status"]
    if a["status"] == "ok":
        assert np.asarray(a["arm_path"]).shape[1] == 7 and np.allclose(a["q_arm"], b["q_arm"])
    assert a["optimiser"]["iterations"] >= 1


def test_b3_samples_without_optimising(tiny_models, scene_run, tmp_path, monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("B3 must not optimise")

    monkeypatch.setattr(po, "optimise", forbidden)
    run = tmp_path / "b3"
    shutil.copytree(scene_run, run)
    record = plan_preshape.run(
        plan_preshape.PlanPreshapeConfig(
            run=run, models=tiny_models, method="b3", samples=4, candidates=2
        )
    )
    assert record["method"] == "b3" and record["optimiser"] is None


def test_heuristic_draws_are_lus_bounding_box_preshapes_with_the_datasets_back_offs(scene_run):
    from stages.io.run_files import read_scene
    from stages.planning.heuristic_preshape import SIDE_STANDOFF, TOP_STANDOFF
    from stages.robot.kinematics import shared_robot_kinematics

    hand = shared_robot_kinematics().hand
    perception = read_scene(scene_run)["perception"]
    T, size = np.array(perception["T_world_object"]), np.array(perception["size"])
    backs = plan_preshape.HEURISTIC_BACK_OFFS
    every = plan_preshape.heuristic_draws(T, size, 3, hand, -np.inf, draws=20)
    assert every.shape == (20 * len(backs), 14)
    assert np.array_equal(every, plan_preshape.heuristic_draws(T, size, 3, hand, -np.inf, 20))
    assert not np.array_equal(every, plan_preshape.heuristic_draws(T, size, 4, hand, -np.inf, 20))
    T_object_palm = po.pose_matrix(torch.as_tensor(every[:, :6])).numpy()
    approach = T_object_palm[:, :3, 0]  # palm +x, in the object frame
    for k in range(20):  # each draw, then the same palm further back along its approach
        rows = slice(k * len(backs), (k + 1) * len(backs))
        steps = np.linalg.norm(np.diff(T_object_palm[rows, :3, 3], axis=0), axis=1)
        assert np.allclose(steps, np.diff(backs), atol=1e-9)
        assert np.allclose(every[rows, 6:], every[k * len(backs), 6:])
    # the nearest of each draw: the palm face about its standoff from the box's top or side face
    first = T_object_palm[:: len(backs)]
    top = approach[:: len(backs), 2] < -0.99
    assert top.any() and (~top).any()
    gap_top = first[top, 2, 3] - size[2] / 2
    assert (np.abs(gap_top - TOP_STANDOFF - 0.0113) < 0.011).all()
    lateral = np.abs(first[~top][:, :2, 3]).max(axis=1)
    assert (lateral >= size[:2].min() / 2 + SIDE_STANDOFF - 0.01).all()
    # the table pre-filter keeps, in order, the rows whose hand stays above the floor
    T_world_palm = T @ T_object_palm
    q = po.hand_joints(torch.as_tensor(every[:, 6:])).numpy()
    floor = float(np.median(hand.lowest_link_origins(q, T_world_palm)))
    kept = plan_preshape.heuristic_draws(T, size, 3, hand, floor, draws=20)
    assert 0 < len(kept) < len(every)
    assert all(any(np.allclose(row, e, atol=1e-9) for e in every) for row in kept)


def test_heuristic_plans_in_draw_order_without_optimising(
    tiny_models, scene_run, tmp_path, monkeypatch
):
    def forbidden(*args, **kwargs):
        raise AssertionError("the heuristic must not optimise")

    monkeypatch.setattr(po, "optimise", forbidden)
    run = tmp_path / "heuristic"
    shutil.copytree(scene_run, run)
    record = plan_preshape.run(
        plan_preshape.PlanPreshapeConfig(run=run, models=tiny_models, method="heuristic")
    )
    assert record["method"] == "heuristic" and record["optimiser"] is None
    assert [c["sample"] for c in record["candidates"]] == list(range(len(record["candidates"])))
    assert record["contact_checks"] == 0 and record["prefer_opposed"] == 1
    assert record["status"] == "ok"  # the cheezeit box: a top or side preshape in reach


def test_replanning_repeats_the_records_method_and_settings(tmp_path):
    record = {
        "method": "b3",
        "paper_faithful": True,
        "contact_checks": 0,
        "prefer_opposed": 1,
        "approach_sdf": True,
    }
    config = plan_preshape.replan_config(record, tmp_path, None, 7)
    assert (config.method, config.seed, config.paper_faithful) == ("b3", 7, True)
    assert (config.contact_checks, config.prefer_opposed) == (0, 1)
    assert config.approach_sdf
    older = plan_preshape.replan_config({"method": "ours"}, tmp_path, None, 1)
    assert older.prefer_opposed == plan_preshape.PlanPreshapeConfig.prefer_opposed


def test_a_record_of_a_removed_option_loads_only_with_its_old_default(tmp_path):
    """Manifests written before ``--opposition`` and ``--pool-score`` were removed hold them:
    at their old defaults (the behaviour kept) they load; any other value is refused."""
    recorded = {"run": str(tmp_path), "opposition": False, "pool_score": "opposition"}
    config = plan_preshape.replan_config({}, tmp_path, None, 3, recorded)
    assert config == plan_preshape.PlanPreshapeConfig(run=tmp_path, seed=3)
    for key, value in (("pool_score", "weight"), ("opposition", True)):
        with pytest.raises(InputError, match=f"{key} = .* was removed"):
            plan_preshape.replan_config({}, tmp_path, None, 3, {**recorded, key: value})


def test_the_planners_box_keeps_the_joints_within_the_hands_limits():
    from stages.robot.description import hand_joint_limits

    limits = hand_joint_limits()[[0, 1, 4, 5, 8, 9, 12, 13]]
    lower, upper = np.full(14, -5.0), np.full(14, 5.0)
    narrowed = po.within_joint_limits(lower, upper)
    np.testing.assert_array_equal(narrowed[0][6:], limits[:, 0])
    np.testing.assert_array_equal(narrowed[1][6:], limits[:, 1])
    np.testing.assert_array_equal(narrowed[0][:6], lower[:6])  # the palm pose is not a joint
    inside = (limits[:, 0] + 0.1, limits[:, 1] - 0.1)
    box = (np.r_[lower[:6], inside[0]], np.r_[upper[:6], inside[1]])
    for kept, given in zip(po.within_joint_limits(*box), box, strict=True):
        np.testing.assert_array_equal(kept, given)  # a box inside the limits, value for value


def test_bad_inputs_are_refused(tiny_models, scene_run, tmp_path):
    with pytest.raises(InputError, match="scene"):
        plan_preshape.run(
            plan_preshape.PlanPreshapeConfig(run=tmp_path / "none", models=tiny_models)
        )
    with pytest.raises(InputError, match="--method"):
        plan_preshape.run(
            plan_preshape.PlanPreshapeConfig(run=scene_run, models=tiny_models, method="magic")
        )
    with pytest.raises(InputError, match="models folder not found"):
        missing = tmp_path / "nomodels"
        plan_preshape.run(plan_preshape.PlanPreshapeConfig(run=scene_run, models=missing))
    broken = tmp_path / "broken"
    shutil.copytree(scene_run, broken)
    scene = json.loads((broken / "scene.json").read_text())
    scene["perception"]["size"] = [float("nan")] * 3
    (broken / "scene.json").write_text(json.dumps(scene))
    with pytest.raises(InputError, match="size"):
        plan_preshape.run(plan_preshape.PlanPreshapeConfig(run=broken, models=tiny_models))


class _FakeCheck:
    """Stands in for the PointSDF contact check: candidate ranks in ``bad`` cannot reach."""

    bad: set[int] = set()
    crossed: set[int] = set()
    calls: list[int] = []

    def hand_clearance(self, q_hand, T_world_palm, fingers=None):
        return 1.0  # the approach is clear of SDF^

    def __init__(self, *args, **kwargs):
        pass

    def check(self, q_hand, T_world_palm):
        rank = len(_FakeCheck.calls)
        _FakeCheck.calls.append(rank)
        return preshape_candidates.ContactCheckResult(
            0.05 if rank in _FakeCheck.bad else 0.001,
            80.0 if rank in _FakeCheck.crossed else 10.0,
        )


def _shipped_models_with_fake_check(monkeypatch, bad):
    from stages.models.bundle import default_models_dir

    monkeypatch.setattr(preshape_candidates, "ContactReachCheck", _FakeCheck)
    _FakeCheck.bad, _FakeCheck.calls = set(bad), []
    return default_models_dir()


def test_contact_check_skips_candidates_whose_tips_cannot_reach(scene_run, tmp_path, monkeypatch):
    models = _shipped_models_with_fake_check(monkeypatch, bad={0})
    run = tmp_path / "checked"
    shutil.copytree(scene_run, run)
    record = plan_preshape.run(
        plan_preshape.PlanPreshapeConfig(run=run, models=models, prefer_opposed=1)
    )
    checked = [c for c in record["candidates"] if "contact_check_worst_sdf_m" in c]
    assert record["status"] == "ok" and len(checked) == 2
    assert checked[0]["rejected"] == "contact_out_of_reach"
    chosen = checked[1]
    assert "rejected" not in chosen and chosen["path_status"] == "ok"
    assert record["q_hand"] is not None and record["contact_checks"] == 4


def test_contact_check_budget_then_fallback(scene_run, tmp_path, monkeypatch):
    models = _shipped_models_with_fake_check(monkeypatch, bad=set(range(100)))
    run = tmp_path / "fallback"
    shutil.copytree(scene_run, run)
    # two checks fail: the next feasible candidate is taken unchecked
    record = plan_preshape.run(
        plan_preshape.PlanPreshapeConfig(run=run, models=models, contact_checks=2, prefer_opposed=1)
    )
    checked = [c for c in record["candidates"] if "contact_check_worst_sdf_m" in c]
    assert len(checked) == 2 and len(_FakeCheck.calls) == 2
    chosen = record["candidates"][-1]
    assert record["status"] == "ok" and "contact_check_worst_sdf_m" not in chosen
    assert chosen["path_status"] == "ok" and chosen["rank"] > checked[1]["rank"]
    # every candidate checked and none reaches: the best-ranked feasible one
    _FakeCheck.calls = []
    every = plan_preshape.run(
        plan_preshape.PlanPreshapeConfig(
            run=run, models=models, contact_checks=100, prefer_opposed=1
        )
    )
    first = next(c for c in every["candidates"] if "contact_check_worst_sdf_m" in c)
    assert every["status"] == "ok" and first.get("fallback") is True
    off = plan_preshape.run(
        plan_preshape.PlanPreshapeConfig(run=run, models=models, contact_checks=0, prefer_opposed=1)
    )
    assert off["contact_checks"] == 0
    assert np.allclose(off["T_world_palm"], every["T_world_palm"])  # the same first feasible
    faithful = plan_preshape.run(
        plan_preshape.PlanPreshapeConfig(run=run, models=models, paper_faithful=True)
    )
    assert faithful["contact_checks"] == 0


def test_cli_defaults_are_the_configs():
    """plan_cmd reads its defaults from the config (tests/cli/test_config_options.py checks
    every option of every command)."""
    import inspect

    from vtgrasp_cli.plan_cmd import plan_preshape_command

    params = inspect.signature(plan_preshape_command).parameters
    for name in (
        "contact_checks",
        "prefer_opposed",
        "samples",
        "seed",
        "method",
    ):
        assert params[name].default.default == getattr(plan_preshape.PlanPreshapeConfig, name)


def test_prefer_opposed_takes_the_best_of_the_feasible_pool(scene_run, tmp_path, monkeypatch):
    """The default: of the first 4 feasible candidates, the one whose checked contacts oppose
    best (the fake: the first two 80 deg, the rest 10 deg)."""
    models = _shipped_models_with_fake_check(monkeypatch, bad=set())
    _FakeCheck.crossed = {0, 1}
    try:
        run = tmp_path / "preferred"
        shutil.copytree(scene_run, run)
        record = plan_preshape.run(plan_preshape.PlanPreshapeConfig(run=run, models=models))
        feasible = [c for c in record["candidates"] if "score" in c]
        assert len(feasible) == 4 and record["status"] == "ok"
        assert [c["score"] for c in feasible[:3]] == [80.0, 80.0, 10.0]
        reasons = [c.get("rejected") for c in feasible]
        assert reasons == ["outscored", "outscored", None, "outscored"]
        assert record["objective"]["total"] == pytest.approx(feasible[2]["total"])
    finally:
        _FakeCheck.crossed = set()


def test_the_approach_check_needs_pointsdf_and_is_off_when_paper_faithful(tmp_path):
    from stages.plan_preshape import PlanPreshapeConfig, _approach_sdf

    (tmp_path / "pointsdf.pt").write_bytes(b"")
    empty = tmp_path / "empty"
    empty.mkdir()
    asked = PlanPreshapeConfig(run=tmp_path, approach_sdf=True)
    assert _approach_sdf(asked, tmp_path)
    assert not _approach_sdf(PlanPreshapeConfig(run=tmp_path), tmp_path)  # opt-in
    assert not _approach_sdf(dataclasses.replace(asked, paper_faithful=True), tmp_path)
    assert not _approach_sdf(asked, empty)  # no PointSDF there


def _cli(*args):
    """``vtgrasp`` in a fresh process (OMPL is seeded once per process)."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-m", "vtgrasp_cli", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    return out


def _without_timing(path):
    record = json.loads(path.read_text())
    record.pop("timing", None)
    return record


def test_a_rerun_from_the_manifest_writes_the_same_preshape(tiny_models, scene_run, tmp_path):
    first = tmp_path / "first"
    shutil.copytree(scene_run, first)
    _cli("plan-preshape", "--run", first, "--models", tiny_models, "--samples", 5)
    _cli("plan-preshape", "--run", first, "--models", tiny_models, "--samples", 5, "--seed", 1)
    copy = tmp_path / "copy"
    shutil.copytree(first, copy)
    (copy / "preshape.json").unlink()
    _cli("plan-preshape", "--from", copy / "preshape.json.manifest.json")
    assert _without_timing(copy / "preshape.json") == _without_timing(first / "preshape.json")
    manifests = [json.loads((d / "preshape.json.manifest.json").read_text()) for d in (first, copy)]
    assert manifests[1]["config"] == {**manifests[0]["config"], "run": str(copy)}
    assert manifests[1]["config"]["samples"] == 5 and manifests[1]["config"]["seed"] == 1


def test_a_regrasp_keeps_every_plan_preshape_option(tiny_models, scene_run, tmp_path, monkeypatch):
    from stages import execute, plan_contact
    from stages.io.manifest import jsonable
    from stages.regrasp import regrasp

    run = tmp_path / "run"
    shutil.copytree(scene_run, run)
    _cli(
        "plan-preshape", "--run", run, "--models", tiny_models, "--samples", 7,
        "--contact-checks", 2, "--no-approach-sdf",
    )  # fmt: skip
    from stages.io.run_files import write_json_file

    write_json_file(run / "contact.json", "vtgrasp.contact/1", {"status": "no_preshape"})
    planned = []
    monkeypatch.setattr(plan_preshape, "run", lambda c: planned.append(c) or {"status": "ok"})
    monkeypatch.setattr(plan_contact, "run", lambda c: {"status": "converged"})
    monkeypatch.setattr(execute, "execute_once", lambda c: {"status": "rejected"})
    regrasp(execute.ExecuteConfig(run=run, seed=3, regrasp=1), {"status": "rejected"})
    (config,) = planned
    recorded = json.loads((run / "preshape.json.manifest.json").read_text())["config"]
    assert config.samples == 7 and config.contact_checks == 2
    assert config.seed == 4 and config.run == run / "regrasp-1"
    expected = {**recorded, "run": str(run / "regrasp-1"), "seed": 4}
    assert jsonable(config) == expected
