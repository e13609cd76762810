"""A resumed evaluation counts only valid outcomes: a malformed or truncated ``outcome.json``
is run again (one warning line), never counted."""

from __future__ import annotations

import json
import logging

from stages.evaluation.experiments import episode_done
from stages.io.run_files import OUTCOME_SCHEMA, write_json_file

VALID = {
    "status": "lifted",
    "success": True,
    "reason": None,
    "controller": "ours",
    "seed": 0,
    "config": {"episode": {"controller": "ours"}},
}


def test_a_valid_outcome_is_done(tmp_path):
    write_json_file(tmp_path / "outcome.json", OUTCOME_SCHEMA, VALID)
    assert episode_done(tmp_path)
    assert not episode_done(tmp_path / "elsewhere")


def test_a_malformed_outcome_is_run_again_with_one_warning(tmp_path, caplog):
    malformed = {"status": "lifted", "success": "yes"}  # the case that once counted as a lift
    write_json_file(tmp_path / "outcome.json", OUTCOME_SCHEMA, malformed)
    with caplog.at_level(logging.WARNING):
        assert not episode_done(tmp_path)
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1 and "outcome.json" in warnings[0] and "again" in warnings[0]


def test_a_truncated_outcome_is_run_again(tmp_path):
    text = json.dumps({"schema": OUTCOME_SCHEMA, **VALID})
    (tmp_path / "outcome.json").write_text(text[: len(text) // 2])
    assert not episode_done(tmp_path)


def test_a_rejected_outcome_waits_for_its_regrasps(tmp_path):
    rejected = {**VALID, "status": "rejected", "success": False, "reason": "h_c 0.2 < 0.5"}
    write_json_file(tmp_path / "outcome.json", OUTCOME_SCHEMA, rejected)
    assert episode_done(tmp_path) and not episode_done(tmp_path, regrasp=2)
    (tmp_path / "regrasp.json").write_text("{}")
    assert episode_done(tmp_path, regrasp=2)
