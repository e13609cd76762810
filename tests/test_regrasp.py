"""Regrasping: new attempts only after a rejection, each in its own folder, with new seeds."""

from __future__ import annotations

import json
from dataclasses import replace

from stages import execute, plan_contact, plan_preshape
from stages.regrasp import regrasp


def _run_folder(tmp_path, method="ours"):
    """A first attempt's folder: only the preshape's method and the contact plan's SDF^ source
    are read (the stages are fakes), so the plans record no plan ("no_path")."""
    (tmp_path / "scene.json").write_text("{}")
    (tmp_path / "preshape.json").write_text(
        json.dumps({"schema": "vtgrasp.preshape/1", "method": method, "status": "no_path"})
    )
    (tmp_path / "contact.json").write_text(
        json.dumps({"schema": "vtgrasp.contact/1", "sdf": "pointsdf", "status": "no_preshape"})
    )
    return tmp_path


def test_retries_until_an_attempt_is_not_rejected(tmp_path, monkeypatch):
    run = _run_folder(tmp_path)
    seeds = []
    monkeypatch.setattr(plan_preshape, "run", lambda c: seeds.append(c.seed) or {"status": "ok"})

    monkeypatch.setattr(plan_contact, "run", lambda c: {"status": "converged"})
    statuses = iter(["rejected", "lifted", "rejected"])

    def attempt(config):
        assert (config.run / "scene.json").is_file() and config.run.parent == run
        assert config.regrasp == 0 and config.episode.controller == "ours"
        return {"status": next(statuses), "success": True, "hc_probability": 0.4}

    monkeypatch.setattr(execute, "execute_once", attempt)
    config = execute.ExecuteConfig(run=run, seed=10, regrasp=5)
    history = regrasp(config, {"status": "rejected"})
    assert [h["status"] for h in history] == ["rejected", "rejected", "lifted"]
    assert seeds == [11, 12]
    record = json.loads((run / "regrasp.json").read_text())
    assert len(record["attempts"]) == 3 and record["attempts"][2]["run"].endswith("regrasp-2")


def test_no_retry_after_a_lift(tmp_path, monkeypatch):
    run = _run_folder(tmp_path)

    def never(config):
        raise AssertionError("no attempt after a lift")

    monkeypatch.setattr(execute, "execute_once", never)
    history = regrasp(execute.ExecuteConfig(run=run, regrasp=3), {"status": "lifted"})
    assert len(history) == 1


def test_a_regrasp_replans_with_the_first_attempts_method(tmp_path, monkeypatch):
    run = _run_folder(tmp_path, method="heuristic")
    methods = []
    monkeypatch.setattr(
        plan_preshape, "run", lambda c: methods.append(c.method) or {"status": "ok"}
    )
    monkeypatch.setattr(plan_contact, "run", lambda c: {"status": "converged"})
    monkeypatch.setattr(execute, "execute_once", lambda c: {"status": "rejected"})
    history = regrasp(execute.ExecuteConfig(run=run, regrasp=2), {"status": "rejected"})
    assert methods == ["heuristic", "heuristic"] and len(history) == 3


def test_an_oracle_preshape_is_not_replanned(tmp_path, monkeypatch):
    run = _run_folder(tmp_path, method="oracle")

    def never(config):
        raise AssertionError("no plan-preshape method made the oracle's preshape")

    monkeypatch.setattr(plan_preshape, "run", never)
    history = regrasp(execute.ExecuteConfig(run=run, regrasp=2), {"status": "rejected"})
    assert len(history) == 1 and (run / "regrasp.json").is_file()


def test_a_regrasp_plans_contacts_with_every_option_of_the_first_plan(tmp_path, monkeypatch):
    """The first contact plan's manifest records its options (here not the defaults): each new
    attempt plans with them, on its own folder and seed, not with the defaults."""
    from stages.io.manifest import write_manifest

    run = _run_folder(tmp_path)
    first = plan_contact.PlanContactConfig(
        run=run,
        sdf="visible-mesh",
        alpha="zero",
        polish=False,
        table_clearance=None,
        link_clearance=True,
        seed=4,
    )
    write_manifest(run / "contact.json", "plan-contact", first, {}, first.seed)
    configs = []
    monkeypatch.setattr(plan_preshape, "run", lambda c: {"status": "ok"})
    monkeypatch.setattr(plan_contact, "run", lambda c: configs.append(c) or {"status": "converged"})
    monkeypatch.setattr(execute, "execute_once", lambda c: {"status": "rejected"})
    regrasp(execute.ExecuteConfig(run=run, seed=4, regrasp=2), {"status": "rejected"})
    assert configs == [replace(first, run=run / f"regrasp-{k}", seed=4 + k) for k in (1, 2)]


def test_a_first_plan_without_a_manifest_keeps_its_sdf_source(tmp_path, monkeypatch):
    run = _run_folder(tmp_path)
    contact = json.loads((run / "contact.json").read_text())
    (run / "contact.json").write_text(json.dumps({**contact, "sdf": "true-mesh"}))
    configs = []
    monkeypatch.setattr(plan_preshape, "run", lambda c: {"status": "ok"})
    monkeypatch.setattr(plan_contact, "run", lambda c: configs.append(c) or {"status": "converged"})
    monkeypatch.setattr(execute, "execute_once", lambda c: {"status": "lifted"})
    regrasp(execute.ExecuteConfig(run=run, seed=0, regrasp=1), {"status": "rejected"})
    assert configs == [
        plan_contact.PlanContactConfig(run=run / "regrasp-1", sdf="true-mesh", seed=1)
    ]
