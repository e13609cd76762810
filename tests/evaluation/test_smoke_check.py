"""The smoke check passes a complete evaluation folder and names each problem of a broken one."""

from __future__ import annotations

from stages.evaluation.results import COLUMNS, write_results
from stages.evaluation.smoke_check import main, problems


def _row(method: str, **values) -> dict:
    row = {name: None for name, _ in COLUMNS}
    row.update(
        object="mustard",
        yaw_deg=0.0,
        method=method,
        outcome_status="dropped",
        success=False,
        tips_tactile=2,
        tips_true=1,
        hc_probability=0.4,
    )
    row.update(values)
    return row


def _folder(tmp_path, rows, report="ours b1"):
    write_results(rows, tmp_path / "results.csv")
    (tmp_path / "report.md").write_text(report)
    (tmp_path / "plot.png").write_bytes(b"png")
    return tmp_path


def test_a_complete_folder_passes(tmp_path):
    folder = _folder(tmp_path, [_row("ours"), _row("b1", success=True)])
    assert problems(folder, ["ours", "b1"]) == []
    assert main([str(folder), "ours", "b1"]) == 0


def test_each_problem_is_named(tmp_path):
    rows = [
        _row("ours", tips_true=5),
        _row("ours", outcome_status="error", reason="boom"),
        _row("ours", hc_probability=1.5),
    ]
    found = problems(_folder(tmp_path, rows, report="ours"), ["ours", "b1"])
    text = "\n".join(found)
    assert "no rows for method b1" in text and "does not mention b1" in text
    assert "tips_true = 5" in text and "error: boom" in text and "1.5" in text
    assert main([str(tmp_path), "ours", "b1"]) == 1


def test_a_missing_folder_fails(tmp_path):
    assert problems(tmp_path / "none", ["ours"]) != []
