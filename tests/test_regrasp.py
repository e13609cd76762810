"""Regrasping: new attempts only after a rejection, each in its own folder, with new seeds."""

from __future__ import annotations

import json

from stages import plan_contact, plan_preshape
from stages.regrasp import regrasp


def test_retries_until_an_attempt_is_not_rejected(tmp_path, monkeypatch):
    (tmp_path / "scene.json").write_text("{}")
    seeds = []
    monkeypatch.setattr(plan_preshape, "run", lambda c: seeds.append(c.seed) or {"status": "ok"})
    monkeypatch.setattr(plan_contact, "run", lambda c: {"status": "converged"})
    statuses = iter(["rejected", "lifted", "rejected"])

    def attempt(folder, seed):
        assert (folder / "scene.json").is_file() and folder.parent == tmp_path
        return {"status": next(statuses), "success": True, "hc_probability": 0.4}

    history = regrasp(tmp_path, {"status": "rejected"}, 5, 10, None, "pointsdf", attempt)
    assert [h["status"] for h in history] == ["rejected", "rejected", "lifted"]
    assert seeds == [11, 12]
    record = json.loads((tmp_path / "regrasp.json").read_text())
    assert len(record["attempts"]) == 3 and record["attempts"][2]["run"].endswith("regrasp-2")


def test_no_retry_after_a_lift(tmp_path):
    history = regrasp(
        tmp_path,
        {"status": "lifted", "success": True},
        3,
        0,
        None,
        "pointsdf",
        lambda folder, seed: (_ for _ in ()).throw(AssertionError),
    )
    assert len(history) == 1
