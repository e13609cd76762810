"""``vtgrasp compare``: two results tables paired by method and scene."""

from __future__ import annotations

import json

from stages.evaluation.results import write_results
from vtgrasp_cli.app import main


def _table(path, successes_by_method: dict[str, list[bool]], experiment="grasping"):
    rows = []
    for method, successes in successes_by_method.items():
        for i, success in enumerate(successes):
            rows.append(
                {
                    "experiment": experiment,
                    "object": f"obj{i // 3}",
                    "yaw_deg": 120.0 * (i % 3),
                    "method": method,
                    "executed": True,
                    "success": success,
                }
            )
    path.mkdir(parents=True, exist_ok=True)
    write_results(rows, path / "results.csv")
    return path


def test_compare_prints_each_method_paired_by_scene(tmp_path, capsys):
    a = _table(tmp_path / "a", {"ours": [True] * 8 + [False], "b1": [True, False, False]})
    b = _table(tmp_path / "b", {"ours": [False] * 9, "b3": [True] * 3, "b1": [True] * 3})
    assert main(["compare", str(a), str(b / "results.csv"), "--out", str(tmp_path / "c.json")]) == 0
    out = capsys.readouterr().out
    lines = {line.split("|")[1].strip(): line for line in out.splitlines() if line.startswith("| ")}
    assert set(lines) == {"method", "ours", "b1"}  # b3 is only in b
    # ours: 8 scenes only a lifted, none only b: p = 2 / 2^8 = 0.0078
    assert "| ours | 9 | 8 (" in lines["ours"] and "| 8 | 0 | +89 points | 0.008 |" in lines["ours"]
    assert "| b1 | 3 | 1 (" in lines["b1"] and "| 0 | 2 | -67 points | 0.50 |" in lines["b1"]
    record = json.loads((tmp_path / "c.json").read_text())
    assert record["schema"] == "vtgrasp.compare/1" and record["b"] == str(b / "results.csv")
    ours = record["methods"][0]
    assert (ours["method"], ours["only_a"], ours["only_b"]) == ("ours", 8, 0)
    assert ours["p_value"] == 2 / 2**8 and 0 < ours["interval_a"][0] < 8 / 9 < ours["interval_a"][1]


def test_compare_refuses_bad_input_in_one_line(tmp_path, capsys):
    a = _table(tmp_path / "a", {"ours": [True, False, True]})
    other = _table(tmp_path / "c", {"b1": [True, False, True]})
    contact = _table(tmp_path / "d", {"ours": [True, False, True]}, experiment="contact")
    cases = [
        ([str(a), str(tmp_path / "missing")], "results table not found"),
        ([str(a), str(other)], "no method in common"),
        ([str(a), str(contact)], "a grasping evaluation"),
        ([str(a), str(a), "--methods", "ours,b4"], "b4 not in both tables"),
    ]
    for args, message in cases:
        assert main(["compare", *args]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1
