"""The Makefile's training targets, read with ``make -n`` (nothing runs)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TRAINERS = ("train-autoencoder", "train-classifiers", "train-sdf")


def _train_commands(*variables: str) -> list[str]:
    """The train commands ``make checkpoints`` would run, one string each."""
    out = subprocess.run(
        [
            "make",
            "-n",
            "checkpoints-classifiers",
            "checkpoints-sdf",
            "DATA=d.h5",
            "CKPT=c",
            *variables,
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    joined = out.replace("\\\n", " ")  # the recipes continue lines with backslashes
    return [line for line in joined.splitlines() if any(t in line for t in TRAINERS)]


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_checkpoints_resume_by_default_and_restart_with_restart_1():
    """``make checkpoints`` resumes (no ``--restart``); ``RESTART=1`` passes ``--restart`` to
    each of the three trainers, as the trainers' refusal to resume other data tells."""
    plain, restarted = _train_commands(), _train_commands("RESTART=1")
    assert len(plain) == len(restarted) == 3
    assert not any("--restart" in line for line in plain)
    assert all("--restart" in line for line in restarted)
