"""Checks of ``make smoke``'s outputs: the evaluation folder is complete and its numbers sane.

``python -m stages.evaluation.smoke_check EVAL_DIR METHOD [METHOD ...]`` exits 0 when
``results.csv`` has at least one row per method with no ``error`` rows, every success and
fingertip count is in range, ``report.md`` names every method, and the plots exist; otherwise it
prints one line per problem and exits 1.
"""

from __future__ import annotations

import sys
from pathlib import Path

from stages.evaluation.results import read_results


def problems(folder: Path, methods: list[str]) -> list[str]:
    """Every check that fails, one line each (empty when all pass)."""
    out: list[str] = []
    csv_path, report = folder / "results.csv", folder / "report.md"
    if not csv_path.is_file() or not report.is_file():
        return [f"{folder}: results.csv or report.md missing"]
    rows = read_results(csv_path)
    text = report.read_text()
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        if not mine:
            out.append(f"no rows for method {method}")
        if method not in text:
            out.append(f"report.md does not mention {method}")
    for r in rows:
        where = f"{r['object']} yaw {r['yaw_deg']} {r['method']}"
        if r["outcome_status"] == "error":
            out.append(f"{where}: error: {r['reason']}")
        if r["success"] not in (True, False):
            out.append(f"{where}: success is {r['success']!r}")
        for key in ("tips_tactile", "tips_true"):
            value = r[key]
            if value is not None and not 0 <= value <= 4:
                out.append(f"{where}: {key} = {value} not in 0..4")
        p = r["hc_probability"]
        if p is not None and not 0.0 <= p <= 1.0:
            out.append(f"{where}: h_c probability {p} not in [0, 1]")
    if not list(folder.glob("*.png")):
        out.append("no plots (*.png) written")
    return out


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(
            "usage: python -m stages.evaluation.smoke_check EVAL_DIR METHOD [METHOD ...]",
            file=sys.stderr,
        )
        return 2
    found = problems(Path(argv[0]), argv[1:])
    for line in found:
        print(f"smoke check: {line}")
    if not found:
        print(f"smoke check: {argv[0]} complete ({', '.join(argv[1:])})")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
