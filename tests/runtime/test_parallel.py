"""The one parallel executor: results in task order, failures as messages, all backends alike."""

from __future__ import annotations

import os

import pytest

from stages.errors import InputError
from stages.runtime.parallel import TaskRunner


def square_or_fail(x: int) -> int:
    if x == 3:
        raise ValueError("three")
    return x * x


def pid_of(_: int) -> int:
    return os.getpid()


def test_map_keeps_the_order_in_process_and_in_a_pool():
    tasks = [5, 1, 4, 2]
    with TaskRunner(square_or_fail, 0) as here, TaskRunner(square_or_fail, 2) as pool:
        assert here.map(tasks) == pool.map(tasks) == [25, 1, 16, 4]


def test_as_completed_reports_each_task_once_and_failures_as_messages():
    tasks = [1, 2, 3, 4]
    for workers in (0, 2):
        seen = {
            i: (result, error)
            for i, result, error in TaskRunner(square_or_fail, workers).as_completed(tasks)
        }
        assert sorted(seen) == [0, 1, 2, 3]
        assert seen[0] == (1, None) and seen[3] == (16, None)
        result, error = seen[2]
        assert result is None and error == "ValueError: three"


def test_fresh_process_gives_every_task_its_own_worker():
    pids = [pid for _, pid, _ in TaskRunner(pid_of, 1, fresh_process=True).as_completed([0, 1, 2])]
    assert len(set(pids)) == 3 and os.getpid() not in pids


def test_bad_settings_are_input_errors():
    with pytest.raises(InputError, match="--executor"):
        TaskRunner(square_or_fail, 1, executor="slurm")
    with pytest.raises(InputError, match="--workers"):
        TaskRunner(square_or_fail, -1)


def test_pool_workers_die_with_their_parent(tmp_path):
    """SIGKILL a process that runs a pool: its worker is gone within seconds (no orphan)."""
    import signal
    import subprocess
    import sys
    import time

    pid_file = tmp_path / "worker.pid"
    script = (
        "import os, time\n"
        "from stages.runtime.parallel import TaskRunner\n"
        "def work(path):\n"
        "    open(path, 'w').write(str(os.getpid()))\n"
        "    time.sleep(60)\n"
        "if __name__ == '__main__':\n"
        f"    TaskRunner(work, 1).map([{str(pid_file)!r}])\n"
    )
    (tmp_path / "parent.py").write_text(script)
    parent = subprocess.Popen([sys.executable, str(tmp_path / "parent.py")])
    for _ in range(200):
        if pid_file.is_file() and pid_file.read_text():
            break
        time.sleep(0.05)
    worker = int(pid_file.read_text())
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    for _ in range(100):
        try:
            os.kill(worker, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.kill(worker, signal.SIGKILL)
    raise AssertionError(f"worker {worker} outlived its killed parent")


def pybullet_connects(_: int) -> bool:
    import pybullet as p

    client = p.connect(p.DIRECT)
    p.disconnect(client)
    return True


def test_pool_workers_import_pybullet_without_its_banner():
    """The worker initializer imports PyBullet with fd 2 silenced: the "pybullet build time"
    banner, printed by its C extension, would otherwise interleave with the command's output."""
    import subprocess
    import sys

    code = (
        "from stages.runtime.parallel import TaskRunner\n"
        "from tests.runtime.test_parallel import pybullet_connects\n"
        "with TaskRunner(pybullet_connects, 1) as pool:\n"
        "    assert pool.map([0]) == [True]\n"
    )
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=repo, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "pybullet build time" not in done.stderr


def test_a_map_stopped_while_tasks_wait_ends_without_a_traceback(monkeypatch):
    """Ctrl-C while ``map`` waits, with tasks not yet started: the pool stops at once, and its
    manager thread raises nothing (``Executor.map`` cancelled the unstarted futures itself,
    then the stopped workers' broken pool set an exception on them: an InvalidStateError
    traceback from CPython 3.11's ``terminate_broken``)."""
    import signal
    import threading
    import time

    raised = []
    monkeypatch.setattr(threading, "excepthook", lambda args: raised.append(args.exc_value))

    class Stop(BaseException):
        pass

    def stop(signum, frame):
        raise Stop

    previous = signal.signal(signal.SIGALRM, stop)
    runner = TaskRunner(time.sleep, 1)
    try:
        runner.map([0.0])  # the pool is up
        signal.setitimer(signal.ITIMER_REAL, 0.3)
        try:
            runner.map([5.0] * 6)  # one running, one queued, four not started
        except Stop:
            started = time.perf_counter()
            runner.close()  # as the stages' ``finally`` does while the interrupt unwinds
            assert time.perf_counter() - started < 4.0  # stopped, not computed
        else:
            raise AssertionError("the map was not interrupted")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        runner.close()
    time.sleep(0.5)  # the manager thread has ended
    assert raised == []
