"""Fault injection: ``vtgrasp evaluate`` SIGKILLed mid-run leaves no worker behind, and the rerun
gives the rows of an uninterrupted evaluation (no duplicates)."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

KILLS = 5
ARGS = ["evaluate", "--experiment", "grasping", "--object", "spam", "--object", "tuna_can"]
ARGS += ["--poses", "1", "--methods", "ours,b1", "--workers", "1", "--no-pictures"]
COMPARED = ("object", "yaw_deg", "method", "outcome_status", "success", "tips_true", "lost_in")


def _evaluate(out: Path) -> subprocess.Popen:
    code = "import sys; from vtgrasp_cli.app import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen(
        [sys.executable, "-c", code, *ARGS, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (Linux /proc)."""
    found, todo = set(), [pid]
    while todo:
        parent = todo.pop()
        for task in Path(f"/proc/{parent}/task").glob("*"):
            try:
                children = (task / "children").read_text().split()
            except OSError:
                continue
            for child in map(int, children):
                if child not in found:
                    found.add(child)
                    todo.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"


def _rows(out: Path) -> list[tuple]:
    with open(out / "results.csv") as f:
        return [tuple(row[c] for c in COMPARED) for row in csv.DictReader(f)]


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
@pytest.mark.slow
def test_killed_evaluations_leave_no_worker_and_resume_to_the_same_rows(tmp_path):
    straight = tmp_path / "straight"
    start = time.perf_counter()
    proc = _evaluate(straight)
    assert proc.wait(timeout=900) == 0, proc.stderr.read()
    duration = time.perf_counter() - start
    expected = _rows(straight)
    assert len(expected) == 4 and len(set(expected)) == 4
    rng = np.random.default_rng(1)
    for k in range(KILLS):
        out = tmp_path / f"killed{k}"
        proc = _evaluate(out)
        deadline = time.perf_counter() + float(rng.uniform(2.0, max(3.0, 0.8 * duration)))
        workers: set[int] = set()
        while time.perf_counter() < deadline and proc.poll() is None:
            workers |= _descendants(proc.pid)
            time.sleep(0.1)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        for _ in range(100):  # workers die with their parent
            if not any(_alive(w) for w in workers):
                break
            time.sleep(0.05)
        orphans = [w for w in workers if _alive(w)]
        for w in orphans:
            os.kill(w, signal.SIGKILL)
        assert not orphans, f"kill {k}: workers {orphans} outlived evaluate"
        rerun = _evaluate(out)
        _, err = rerun.communicate(timeout=900)
        assert rerun.returncode == 0, err
        assert _rows(out) == expected, k
