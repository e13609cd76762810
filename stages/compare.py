"""``vtgrasp compare``: two evaluations of the same scenes, method by method.

Two ``results.csv`` tables (e.g. PyBullet against MuJoCo, the default contact plans against
``--link-clearance``, two commits) are paired by method and scene (object, yaw): for each method
in both, the success of each side with its Clopper-Pearson interval, the scenes only one side
lifted, and the exact McNemar test on them (:mod:`stages.evaluation.statistics`). Nothing is
run; the tables are only read.

Bad input (a missing table or folder, a table with missing columns, tables of different
experiments, no method or no scene in common, an unknown method asked for) is an
:class:`~stages.errors.InputError`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stages.errors import InputError
from stages.evaluation.results import RESULTS_FILE, read_results
from stages.evaluation.statistics import (
    format_interval,
    format_p,
    paired_comparison,
    success_interval,
)
from stages.io.atomic import write_text

SCHEMA = "vtgrasp.compare/1"


@dataclass(frozen=True)
class CompareConfig:
    """a, b: evaluation folders or their ``results.csv``; methods: the methods to compare
    (None: every method in both)."""

    a: Path
    b: Path
    methods: tuple[str, ...] | None = None


def _table_path(path: Path) -> Path:
    path = Path(path)
    return path / RESULTS_FILE if path.is_dir() else path


def run(config: CompareConfig) -> list[dict[str, Any]]:
    """One dict per method in both tables: ``method``, ``scenes`` (shared), ``success_a``,
    ``success_b`` (successes on the shared scenes), ``interval_a``, ``interval_b`` (fractions),
    ``both``, ``only_a``, ``only_b``, ``neither``, ``difference`` (a - b, a fraction of the
    scenes) and ``p_value``."""
    rows_a = read_results(_table_path(config.a))
    rows_b = read_results(_table_path(config.b))
    experiments = [{r.get("experiment") for r in rows} for rows in (rows_a, rows_b)]
    if experiments[0] != experiments[1]:
        raise InputError(
            f"{config.a} is a {'/'.join(sorted(map(str, experiments[0])))} evaluation, "
            f"{config.b} a {'/'.join(sorted(map(str, experiments[1])))} one: their scenes differ"
        )
    methods_a = list(dict.fromkeys(r["method"] for r in rows_a))
    methods_b = {r["method"] for r in rows_b}
    common = [m for m in methods_a if m in methods_b]
    if config.methods is not None:
        unknown = [m for m in config.methods if m not in common]
        if unknown:
            raise InputError(
                f"method(s) {', '.join(unknown)} not in both tables (both have: "
                f"{', '.join(common) or 'none'})"
            )
        common = [m for m in common if m in config.methods]
    if not common:
        raise InputError(f"{config.a} and {config.b} have no method in common")
    compared = []
    for method in common:
        mine_a = [r for r in rows_a if r["method"] == method]
        mine_b = [r for r in rows_b if r["method"] == method]
        pair = paired_comparison(mine_a, mine_b, (f"{config.a} {method}", f"{config.b} {method}"))
        if pair.scenes == 0:
            raise InputError(f"{method}: the two tables share no scene (object, yaw)")
        k_a, k_b = pair.both + pair.only_a, pair.both + pair.only_b
        compared.append(
            {
                "method": method,
                "scenes": pair.scenes,
                "success_a": k_a,
                "success_b": k_b,
                "interval_a": success_interval(k_a, pair.scenes),
                "interval_b": success_interval(k_b, pair.scenes),
                "both": pair.both,
                "only_a": pair.only_a,
                "only_b": pair.only_b,
                "neither": pair.neither,
                "difference": pair.difference,
                "p_value": pair.p_value,
            }
        )
    return compared


def render(compared: list[dict[str, Any]]) -> str:
    """A Markdown table of :func:`run`'s answer."""
    header = ["method", "scenes", "a", "b", "only a", "only b", "a - b", "McNemar p"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for c in compared:
        cells = [
            c["method"],
            str(c["scenes"]),
            f"{c['success_a']} ({format_interval(c['interval_a'])})",
            f"{c['success_b']} ({format_interval(c['interval_b'])})",
            str(c["only_a"]),
            str(c["only_b"]),
            f"{100 * c['difference']:+.0f} points",
            format_p(c["p_value"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_json(compared: list[dict[str, Any]], a: Path, b: Path, out: str | Path) -> Path:
    """Write :func:`run`'s answer atomically as JSON (``schema``, ``a``, ``b``, ``methods``:
    its dicts, intervals as [lower, upper] fractions); returns the path."""
    record = {"schema": SCHEMA, "a": str(a), "b": str(b), "methods": compared}
    return write_text(out, json.dumps(record, indent=2) + "\n")
