"""Start-up overhead of the stages (``make bench``): ``vtgrasp plan-preshape``, ``plan-contact``
and ``execute`` run as processes on a prepared mustard run folder, a few times each.

Per stage, ``extra_info`` records every round's process wall time, the stage's own timing
(``timing.total`` of preshape.json / contact.json / outcome.json), their difference (the
overhead: interpreter, imports before the work, writing), the medians, the target of the
start-up goal (overhead <= 1.0 s for plan-contact and execute, <= 1.5 s for plan-preshape, on
an idle 2-core machine), whether the median met it, and the load average while measuring (the
targets hold on an idle machine only). Nothing is asserted about speed: the figures are
recorded, and printed.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from stages.models.bundle import AUTOENCODER_FILE, CLASSIFIERS_FILE, POINTSDF_FILE

pytestmark = pytest.mark.bench

ROUNDS = 3

STAGES = {
    # stage: (arguments after --run, artifact, overhead target s)
    "plan-preshape": ((), "preshape.json", 1.5),
    "plan-contact": ((), "contact.json", 1.0),
    "execute": (("--no-pictures", "--force"), "outcome.json", 1.0),
}


def _command() -> list[str]:
    """The ``vtgrasp`` console script next to this interpreter (``python -m vtgrasp_cli``
    without one)."""
    script = Path(sys.executable).with_name("vtgrasp")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "vtgrasp_cli"]


def _vtgrasp(*args: str) -> float:
    """Run ``vtgrasp ARGS`` to completion (failing the test on a non-zero exit); its wall time
    s, process start to exit."""
    t0 = time.perf_counter()
    done = subprocess.run([*_command(), *args], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    assert done.returncode == 0, done.stderr[-2000:]
    return wall


@pytest.fixture(scope="module")
def planned_run(tmp_path_factory):
    """A mustard run folder with scene, preshape and contact (each stage run once, so that
    every file a stage reads is warm in the page cache)."""
    from stages.resources import data_root

    folder = data_root() / "checkpoints"
    if not all((folder / f).is_file() for f in (AUTOENCODER_FILE, CLASSIFIERS_FILE, POINTSDF_FILE)):
        pytest.skip("no shipped checkpoints in data/checkpoints (make checkpoints)")
    run = tmp_path_factory.mktemp("startup") / "mustard"
    _vtgrasp("scene", "--object", "mustard", "--run", str(run), "--no-noise")
    for stage in STAGES:
        extra, _, _ = STAGES[stage]
        _vtgrasp(stage, "--run", str(run), *extra)
    return run


@pytest.mark.parametrize("stage", list(STAGES))
def test_stage_startup_overhead(benchmark, planned_run, tmp_path, stage):
    extra, artifact, target = STAGES[stage]
    run = tmp_path / "run"
    shutil.copytree(planned_run, run)  # the stage rewrites its artifact: a copy per test
    rounds: list[dict[str, float]] = []

    def once():
        wall = _vtgrasp(stage, "--run", str(run), *extra)
        own = json.loads((run / artifact).read_text())["timing"]["total"]
        rounds.append({"wall_s": wall, "own_s": own, "overhead_s": wall - own})

    load_before = os.getloadavg()[0]
    benchmark.pedantic(once, rounds=ROUNDS, iterations=1)
    overhead = statistics.median(r["overhead_s"] for r in rounds)
    info = {
        "stage": stage,
        "rounds": [{k: round(v, 3) for k, v in r.items()} for r in rounds],
        "median_wall_s": round(statistics.median(r["wall_s"] for r in rounds), 3),
        "median_own_s": round(statistics.median(r["own_s"] for r in rounds), 3),
        "median_overhead_s": round(overhead, 3),
        "target_overhead_s": target,
        "target_met": overhead <= target,
        "load_average_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "cpus": os.cpu_count(),
    }
    benchmark.extra_info.update(info)
    verdict = "met" if info["target_met"] else "NOT met"
    print(
        f"\n{stage}: wall {info['median_wall_s']:.2f} s, own {info['median_own_s']:.2f} s, "
        f"overhead {overhead:.2f} s (target {target} s: {verdict}"
        f"; load {info['load_average_1min']})"
    )
