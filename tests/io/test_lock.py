"""The lock file next to an artifact: a live holder is named by its pid, the lock of a dead or
killed one is taken over, releasing removes it."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from stages.errors import InputError
from stages.io.lock import ArtifactLock, lock_holder, lock_path, pid_alive

REPO = Path(__file__).resolve().parents[2]


def _holder(artifact: Path) -> subprocess.Popen:
    """Another process that takes the lock of ``artifact``, says so and waits."""
    code = textwrap.dedent(
        f"""
        import sys, time
        from stages.io.lock import ArtifactLock
        ArtifactLock({str(artifact)!r}).acquire()
        print("locked", flush=True)
        time.sleep(60)
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], cwd=REPO, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "locked"
    return proc


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_acquire_writes_the_pid_and_release_removes_the_file(tmp_path):
    artifact = tmp_path / "grasps.h5"
    with ArtifactLock(artifact) as lock:
        assert lock.held and lock.path == lock_path(artifact) == tmp_path / "grasps.h5.lock"
        assert lock_holder(artifact) == os.getpid()
    assert not lock.held and not lock_path(artifact).exists()
    lock.release()  # twice: a no-op


def test_a_live_holder_is_refused_with_its_pid(tmp_path):
    artifact = tmp_path / "grasps.h5"
    proc = _holder(artifact)
    try:
        with pytest.raises(InputError) as err:
            ArtifactLock(artifact).acquire()
        message = str(err.value)
        assert "\n" not in message
        assert message.startswith(f"{artifact} is in use by pid {proc.pid} ")
    finally:
        proc.kill()
        proc.wait()


def test_the_lock_of_a_killed_holder_is_taken_over(tmp_path, caplog):
    artifact = tmp_path / "grasps.h5"
    proc = _holder(artifact)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert lock_holder(artifact) == proc.pid  # its lock file is still there
    with caplog.at_level(logging.WARNING, logger="stages.io.lock"):
        with ArtifactLock(artifact):
            assert lock_holder(artifact) == os.getpid()
    assert any(f"pid {proc.pid}" in r.getMessage() for r in caplog.records)
    assert not lock_path(artifact).exists()


def test_a_lock_file_of_a_dead_pid_is_taken_over(tmp_path):
    artifact = tmp_path / "grasps.h5"
    dead = _dead_pid()
    assert not pid_alive(dead)
    lock_path(artifact).write_text(f"{dead}\n")
    with ArtifactLock(artifact):
        assert lock_holder(artifact) == os.getpid()


def test_without_flock_a_live_pid_still_holds_it(tmp_path, monkeypatch):
    import stages.io.lock as lock_module

    monkeypatch.setattr(lock_module, "fcntl", None)
    artifact = tmp_path / "grasps.h5"
    lock_path(artifact).write_text(f"{os.getppid()}\n")  # a live process that is not us
    with pytest.raises(InputError, match=f"in use by pid {os.getppid()}"):
        ArtifactLock(artifact).acquire()
    lock_path(artifact).write_text(f"{_dead_pid()}\n")
    with ArtifactLock(artifact):
        assert lock_holder(artifact) == os.getpid()


def test_a_second_lock_in_the_same_process_is_refused(tmp_path):
    artifact = tmp_path / "grasps.h5"
    with ArtifactLock(artifact), pytest.raises(InputError, match=f"pid {os.getpid()}"):
        ArtifactLock(artifact).acquire()
