"""Ctrl-C and SIGTERM: exit 130 / 143 with one line saying what was kept and how to resume, and
a resumed run's file equal to an uninterrupted one (fault injection at random moments)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

WALL_CLOCK = ("time_total",)
"""Datasets of ``grasps.h5`` that hold wall time (not compared)."""
RESULT_WALL_CLOCK = ("t_scene_s", "t_preshape_s", "t_contact_s", "t_execute_s")
"""Columns of ``results.csv`` that hold wall time (not compared)."""


def _collect(out: Path, grasps: int, *extra: str) -> subprocess.Popen:
    args = ["collect", "--objects", "train", "--grasps", str(grasps), "--seed", "3"]
    args += ["--workers", "0", "--chunk", "2", "--out", str(out), *extra]
    return subprocess.Popen(
        [sys.executable, "-m", "vtgrasp_cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_file(path: Path, timeout: float = 120.0) -> None:
    start = time.monotonic()
    while not path.exists() and time.monotonic() - start < timeout:
        time.sleep(0.2)
    assert path.exists(), f"{path} never appeared"


def _rows(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in f if isinstance(f[k], h5py.Dataset) and k not in WALL_CLOCK}


def _assert_same_rows(a: Path, b: Path) -> None:
    rows_a, rows_b = _rows(a), _rows(b)
    assert rows_a.keys() == rows_b.keys()
    for key in rows_a:
        np.testing.assert_array_equal(rows_a[key], rows_b[key], err_msg=key)


def _interrupt(run: subprocess.Popen) -> str:
    """SIGINT to ``run`` until it ends (an extension module may swallow one that arrives while
    it runs its own code, e.g. during an import); its stderr."""
    for _ in range(5):
        os.kill(run.pid, signal.SIGINT)
        try:
            return run.communicate(timeout=20)[1]
        except subprocess.TimeoutExpired:
            continue
    return run.communicate(timeout=300)[1]


def _last_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def test_sigterm_stops_collect_with_143_and_one_line_and_it_resumes(tmp_path):
    out = tmp_path / "grasps.h5"
    run = _collect(out, 4)
    _wait_for_file(out)
    time.sleep(1.0)
    run.send_signal(signal.SIGTERM)
    _, stderr = run.communicate(timeout=120)
    assert run.returncode == 143
    line = _last_line(stderr)
    assert line.startswith("interrupted by SIGTERM") and "--resume" in line
    resumed = _collect(out, 4, "--resume")
    _, stderr = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, stderr
    with h5py.File(out, "r") as f:
        assert len(f["label"]) >= 4


@pytest.mark.slow
def test_collect_interrupted_at_ten_random_moments_equals_an_uninterrupted_run(tmp_path):
    grasps = 6
    reference = tmp_path / "reference.h5"
    done = _collect(reference, grasps)
    _, stderr = done.communicate(timeout=900)
    assert done.returncode == 0, stderr
    out = tmp_path / "interrupted.h5"
    rng = np.random.default_rng(0)
    interrupts = 0
    while interrupts < 10:
        run = _collect(out, grasps, *(["--resume"] if out.exists() else []))
        time.sleep(float(rng.uniform(4.0, 12.0)))  # after start-up: in set-up, trials, writes
        if run.poll() is not None:  # finished before the interrupt
            break
        stderr = _interrupt(run)
        if run.returncode == 0:  # the interrupt came as it finished
            break
        assert run.returncode == 130, stderr
        assert _last_line(stderr).startswith("interrupted by SIGINT")
        interrupts += 1
    final = _collect(out, grasps, "--resume")
    _, stderr = final.communicate(timeout=900)
    assert final.returncode == 0, stderr
    assert interrupts >= 5
    _assert_same_rows(reference, out)


def _evaluate(out: Path) -> subprocess.Popen:
    args = ["evaluate", "--out", str(out), "--object", "tuna_can", "--object", "mustard"]
    args += ["--poses", "1", "--methods", "heuristic", "--workers", "1"]
    return subprocess.Popen(
        [sys.executable, "-m", "vtgrasp_cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _results(out: Path) -> list[dict[str, str]]:
    import csv

    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        for column in (*RESULT_WALL_CLOCK, "run"):
            row.pop(column, None)
    return rows


@pytest.mark.slow
def test_evaluate_interrupted_at_ten_random_moments_equals_an_uninterrupted_run(tmp_path):
    reference = tmp_path / "reference"
    started = time.perf_counter()
    done = _evaluate(reference)
    _, stderr = done.communicate(timeout=900)
    assert done.returncode == 0, stderr
    duration = time.perf_counter() - started  # its two scenes, start-up and writing included
    out = tmp_path / "interrupted"
    rng = np.random.default_rng(1)
    interrupts = 0
    while interrupts < 10:
        run = _evaluate(out)
        # a moment in the first 30 % of an uninterrupted run (start-up, the first scene, a
        # write), so that most interrupts come before the run ends, whatever the machine's speed
        time.sleep(float(rng.uniform(0.05, 0.3)) * duration)
        if run.poll() is not None:
            break
        stderr = _interrupt(run)
        if run.returncode == 0:
            break
        assert run.returncode == 130, stderr
        assert _last_line(stderr).startswith("interrupted by SIGINT")
        interrupts += 1
    final = _evaluate(out)
    _, stderr = final.communicate(timeout=900)
    assert final.returncode == 0, stderr
    assert interrupts >= 5
    assert _results(out) == _results(reference)
