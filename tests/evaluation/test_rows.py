"""The grip columns of an evaluation's results rows, read from ``outcome.json``."""

from __future__ import annotations

from stages.evaluation.rows import _grip_columns


def test_grip_columns_from_an_outcome():
    outcome = {
        "lost_in": "lift",
        "object_displacement_m": 0.002,
        "grip": {
            "after_closing": {"plan_error_mm": [4.0, None, 2.0, 9.0]},
            "after_squeeze": {
                "object_displacement_m": 0.011,
                "margin": 2.5,
                "table_load": 1.7,
                "friction_use": [0.2, None, 0.9, 0.5],
            },
        },
    }
    row = _grip_columns(outcome)
    assert row["lost_in"] == "lift" and row["plan_error_mm"] == 4.0
    assert row["displacement_closing_mm"] == 2.0 and row["displacement_squeeze_mm"] == 11.0
    assert (row["grip_margin"], row["table_load_after_squeeze"]) == (2.5, 1.7)
    assert row["friction_use_after_squeeze"] == 0.9  # the skin nearest its cone's edge


def test_outcomes_written_before_the_grip_diagnostics_give_empty_columns():
    row = _grip_columns({"status": "lifted"})
    assert row["friction_use_after_squeeze"] is None and row["grip_margin"] is None
    untouched = {"grip": {"after_squeeze": {"friction_use": [None, None, None, None]}}}
    assert _grip_columns(untouched)["friction_use_after_squeeze"] is None
