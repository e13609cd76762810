"""Fault injection: ``vtgrasp collect`` SIGKILLed at random moments and resumed at once gives
the same file as an uninterrupted run (timings excluded), and never a lock error."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from stages.io.grasp_dataset import FIELDS

KILLS = 20
ARGS = ["collect", "--objects", "ycb-like", "--grasps", "3", "--seed", "5", "--chunk", "1"]


def _collect(out, *extra: str) -> subprocess.Popen:
    code = "import sys; from vtgrasp_cli.app import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen(
        [sys.executable, "-c", code, *ARGS, "--workers", "0", "--out", str(out), *extra],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _content(path):
    with h5py.File(path, "r") as f:
        arrays = {k: f[k][()] for k in FIELDS if k != "time_total"}
        attrs = {k: f.attrs[k] for k in ("trials_done", "committed", "no_preshape")}
        config = json.loads(f.attrs["config"])
        config.pop("out")  # the file's own path
        attrs["config"] = config
    return arrays, attrs


@pytest.mark.slow
def test_killed_and_resumed_files_equal_the_uninterrupted_one(tmp_path):
    straight = tmp_path / "straight.h5"
    start = time.perf_counter()
    assert _collect(straight).wait(timeout=600) == 0
    duration = time.perf_counter() - start
    expected_arrays, expected_attrs = _content(straight)
    rng = np.random.default_rng(0)
    for k in range(KILLS):
        out = tmp_path / f"killed{k}.h5"
        proc = _collect(out)
        time.sleep(float(rng.uniform(0.5, max(1.0, 0.9 * duration))))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        # resume at once (a kill before the file was created leaves nothing to resume)
        resumed = _collect(out, *(["--resume"] if out.exists() else []))
        _, err = resumed.communicate(timeout=600)
        assert "unable to lock" not in err and "in use by" not in err, err
        assert resumed.returncode == 0, err
        arrays, attrs = _content(out)
        for name, value in expected_arrays.items():
            assert np.array_equal(value, arrays[name]), (k, name)
        assert attrs == expected_attrs, k
        assert not any(p.name.endswith(".lock") for p in tmp_path.iterdir()), k
