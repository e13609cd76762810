"""A damaged, truncated or foreign ``grasps.h5`` is refused with one line and left as it was;
rows of an interrupted (or damaged) last chunk are dropped on resume; a writer killed with
SIGKILL can be resumed at once; a live writer is named by its pid."""

from __future__ import annotations

import hashlib
import logging
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from stages.errors import InputError
from stages.io.grasp_dataset import FIELDS, GraspWriter, open_grasps
from stages.io.lock import lock_path
from tests.conftest import write_synthetic_grasps

REPO = Path(__file__).resolve().parents[2]
SET, SEED = "synthetic", 0
SETTINGS = {"synthetic": True}
"""What the synthetic files record as their collection config (tests/conftest.py)."""


def _state(path: Path) -> tuple[int, str, list[str]]:
    """mtime, sha256 and the folder's listing (lock file included): what a refused open must
    not change."""
    return (
        path.stat().st_mtime_ns,
        hashlib.sha256(path.read_bytes()).hexdigest(),
        sorted(p.name for p in path.parent.iterdir()),
    )


def _refused(path: Path, resume: bool = True) -> str:
    before = _state(path)
    with pytest.raises(InputError) as err:
        GraspWriter(path, SET, SEED, SETTINGS, resume=resume)
    assert _state(path) == before
    message = str(err.value)
    assert "\n" not in message
    return message


@pytest.fixture
def grasps(tmp_path) -> Path:
    """8 committed grasps (one chunk of 64 rows holds them)."""
    return write_synthetic_grasps(tmp_path / "grasps.h5", n_objects=2, per_object=4)


@pytest.fixture
def full_chunk(tmp_path) -> Path:
    """64 committed grasps (exactly one full chunk) and 6 uncommitted rows in a second chunk,
    as a collection killed in the middle of writing its next chunk leaves them."""
    path = write_synthetic_grasps(tmp_path / "grasps.h5", n_objects=8, per_object=8)
    with h5py.File(path, "a") as f:
        assert int(f.attrs["committed"]) == 64
        for name in FIELDS:
            f[name].resize(70, axis=0)
            f[name][64:70] = f[name][0:6]
    return path


def _zero_chunk(path: Path, dataset: str, index: int) -> None:
    """Overwrite chunk ``index`` of ``dataset`` with zeros (a damaged, half-written chunk)."""
    with h5py.File(path, "r") as f:
        info = f[dataset].id.get_chunk_info(index)
    with open(path, "r+b") as handle:
        handle.seek(info.byte_offset)
        handle.write(b"\0" * info.size)


def test_a_file_that_is_not_hdf5_is_refused(tmp_path):
    path = tmp_path / "grasps.h5"
    path.write_bytes(b"trial,label\n0,1\n" * 100)
    message = _refused(path)
    assert message == f"{path}: not an HDF5 file; cannot resume (remove it or use another --out)"
    with pytest.raises(InputError, match="not an HDF5 file$"):
        open_grasps(path)


def test_a_truncated_file_is_refused(grasps):
    data = grasps.read_bytes()
    grasps.write_bytes(data[: len(data) // 2])
    message = _refused(grasps)
    assert message.startswith(f"{grasps}: truncated ({len(data) // 2} bytes")
    assert message.endswith("cannot resume (remove it or use another --out)")


def test_a_foreign_hdf5_file_is_refused_and_not_offered_a_resume(tmp_path):
    path = tmp_path / "grasps.h5"
    with h5py.File(path, "w") as f:
        f.attrs["schema"] = "vtgrasp.episode/1"
        f["t"] = np.arange(10.0)
    assert "not a vtgrasp grasp dataset (schema 'vtgrasp.episode/1'" in _refused(path)
    message = _refused(path, resume=False)
    assert "--resume" not in message and "remove it or choose another --out" in message
    text = tmp_path / "notes.h5"
    text.write_text("hello\n")
    message = _refused(text, resume=False)
    assert "--resume" not in message and "not an HDF5 file" in message


def test_an_existing_grasps_file_without_resume_is_offered_one(grasps):
    assert "pass --resume" in _refused(grasps, resume=False)


def test_another_object_set_or_seed_is_refused_unchanged(grasps):
    before = _state(grasps)
    for object_set, seed in (("ycb-like", SEED), (SET, 1)):
        with pytest.raises(InputError, match="cannot resume"):
            GraspWriter(grasps, object_set, seed, SETTINGS, resume=True)
    assert _state(grasps) == before


def test_other_execution_settings_are_refused_before_anything_changes(grasps):
    writer = GraspWriter(grasps, SET, SEED, SETTINGS, resume=True, execution={"physics": {"dt": 1}})
    writer.close()  # an older file: the settings are recorded now
    before = _state(grasps)
    with pytest.raises(InputError, match="other physics settings"):
        GraspWriter(grasps, SET, SEED, SETTINGS, resume=True, execution={"physics": {"dt": 2}})
    assert _state(grasps) == before


def test_other_collection_settings_are_refused_naming_the_first(grasps):
    """A resume with other back-offs (or any recorded setting) is refused in plain values;
    the target count, the file's place and the chunk size may change."""
    before = _state(grasps)
    other = {**SETTINGS, "back_offs": "(0.045,)"}
    with pytest.raises(InputError) as err:
        GraspWriter(grasps, SET, SEED, other, resume=True)
    message = str(err.value)
    assert "back_offs (the default), this run asks for (0.045,)" in message
    assert "\n" not in message and _state(grasps) == before
    with pytest.raises(InputError, match="synthetic True, this run asks for False"):
        GraspWriter(grasps, SET, SEED, {"synthetic": False}, resume=True)
    with pytest.raises(InputError, match="seed 0, not 1; cannot resume"):  # not np.int64(0)
        GraspWriter(grasps, SET, 1, SETTINGS, resume=True)
    moved = {**SETTINGS, "grasps": "99", "out": "elsewhere.h5", "chunk": "3"}
    GraspWriter(grasps, SET, SEED, moved, resume=True).close()


def test_uncommitted_rows_of_a_damaged_last_chunk_are_dropped(full_chunk, caplog):
    _zero_chunk(full_chunk, "cloud", 1)
    with h5py.File(full_chunk, "r") as f, pytest.raises(OSError):
        f["cloud"][64:70]  # the damage is real: that chunk cannot be read
    with caplog.at_level(logging.WARNING, logger="stages.io.grasp_dataset"):
        writer = GraspWriter(full_chunk, SET, SEED, SETTINGS, resume=True)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "dropped 6 uncommitted rows" in warnings[0]
    assert "64 committed rows" in warnings[0]
    assert writer.n_grasps == 64
    assert all(writer.file[name].shape[0] == 64 for name in FIELDS)
    writer.close()
    with open_grasps(full_chunk) as f:
        cloud = f["cloud"][()]
    assert cloud.shape == (64, 1000, 3) and np.isfinite(cloud).all()


def test_damaged_committed_rows_are_refused(grasps):
    _zero_chunk(grasps, "voxels", 0)
    message = _refused(grasps)
    assert message.startswith(f"{grasps} is damaged: 'voxels' is unreadable")


def test_a_killed_writer_can_be_resumed_at_once(grasps):
    code = textwrap.dedent(
        f"""
        import time
        from stages.io.grasp_dataset import GraspWriter
        writer = GraspWriter({str(grasps)!r}, {SET!r}, {SEED}, {SETTINGS!r}, resume=True)
        print("writing", flush=True)
        time.sleep(60)
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], cwd=REPO, stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "writing"
        message = _refused(grasps)  # while it runs: its pid, one line
        assert message.startswith(f"{grasps} is in use by pid {proc.pid} ")
        with pytest.raises(InputError, match=f"being written by pid {proc.pid}"):
            open_grasps(grasps)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    assert lock_path(grasps).exists()  # left behind by the killed writer
    writer = GraspWriter(grasps, SET, SEED, SETTINGS, resume=True)
    assert writer.n_grasps == 8
    writer.close()
    assert not lock_path(grasps).exists()
    with open_grasps(grasps) as f:
        assert int(f.attrs["committed"]) == 8
