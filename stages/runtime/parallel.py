"""One parallel executor for ``collect`` (trials, in order) and ``evaluate`` (scenes, as they
finish): a function of one picklable task, run in this process, in a ``spawn`` process pool or
on Ray.

``fresh_process=True`` gives every task its own worker process (pool ``max_tasks_per_child=1``,
Ray ``max_calls=1``): OMPL can be seeded once per process, so ``evaluate`` needs it for
reproducible arm paths. A worker that dies breaks a process pool; :meth:`TaskRunner.as_completed`
reruns the unfinished tasks once in a new pool and then reports them as failed.

Pool workers die with the process that started them (Linux ``PR_SET_PDEATHSIG``): a killed
``collect`` or ``evaluate`` leaves no worker writing on into its files. Workers ignore SIGINT (a
terminal's Ctrl-C reaches the whole process group): the parent alone handles it, and a pool
left by an exception or an interrupt is stopped at once, its unstarted tasks cancelled and its
workers ended (:func:`stop_pool`), instead of computing results nobody will keep.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from stages.errors import InputError

log = logging.getLogger(__name__)

EXECUTORS = ("local", "ray")
_PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> None:
    """Pool initializer: ask the kernel to SIGKILL this worker when its parent dies (Linux;
    elsewhere nothing), exit at once if the parent is already gone, leave SIGINT to the parent,
    and import PyBullet without its banner."""
    import ctypes
    import signal

    from stages.quiet import import_pybullet_quietly

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _exit_on_terminate)

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the parent check below still runs
            pass
    if os.getppid() != parent:
        os._exit(1)
    import_pybullet_quietly()


def _exit_on_terminate(signum: int, frame: Any) -> None:
    """A pool worker's SIGTERM (:func:`stop_pool`): release its locks, remove the temporaries
    of its atomic writes, and end at once. (Unwinding instead would hand the pool a result and
    let it start the next task.)"""
    from stages.io.atomic import remove_pending_temporaries
    from stages.io.lock import release_held_locks

    release_held_locks()
    remove_pending_temporaries()
    os._exit(128 + signum)


WORKER_STOP_S = 5.0
"""s a stopped worker is given to end (it ends at once; this only bounds a stuck one)."""


def stop_pool(pool: Any) -> None:
    """Stop a ``ProcessPoolExecutor`` now: end its workers (their tasks' results would be
    discarded; ``shutdown(wait=True)`` would compute them), then shut the broken pool down,
    which cancels the tasks not started."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # CPython's pool
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(WORKER_STOP_S)
    pool.shutdown(wait=True, cancel_futures=True)


class TaskRunner:
    """Runs ``fn`` over tasks.

    Args:
        fn: a module-level function ``task -> result`` (importable by workers).
        workers: worker processes; 0 runs every task in this process, one after the other.
        executor: ``local`` (process pool) or ``ray``.
        ray_address: Ray cluster to join (None: start a local one with ``workers`` CPUs).
        fresh_process: a new worker process for every task.
    """

    def __init__(
        self,
        fn: Callable[[Any], Any],
        workers: int,
        executor: str = "local",
        ray_address: str | None = None,
        fresh_process: bool = False,
    ):
        if executor not in EXECUTORS:
            raise InputError(f"--executor must be one of {', '.join(EXECUTORS)}, not {executor!r}")
        if workers < 0:
            raise InputError(f"--workers must be 0 or more, got {workers}")
        self.fn, self.workers, self.executor = fn, workers, executor
        self.ray_address, self.fresh_process = ray_address, fresh_process
        self._pool = None
        self._remote = None
        if executor == "ray":
            self._start_ray()

    # ----------------------------------------------------------------------------- backends

    def _start_ray(self) -> None:
        try:
            import ray
        except ImportError:
            raise InputError("--executor ray needs Ray: pip install 'ray[default]'") from None
        if not ray.is_initialized():
            ray.init(
                address=self.ray_address,
                num_cpus=None if self.ray_address else max(self.workers, 1),
                include_dashboard=False,
                log_to_driver=False,
            )
        self._remote = (
            ray.remote(max_calls=1)(self.fn) if self.fresh_process else ray.remote(self.fn)
        )

    def _new_pool(self):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(
            self.workers,
            mp_context=mp.get_context("spawn"),
            max_tasks_per_child=1 if self.fresh_process else None,
            initializer=die_with_parent,
            initargs=(os.getpid(),),
        )

    # ----------------------------------------------------------------------------- running

    def map(self, tasks: Sequence[Any]) -> list[Any]:
        """Results in task order; an exception in a task propagates."""
        if self.executor == "ray":
            import ray

            return ray.get([self._remote.remote(t) for t in tasks])
        if self.workers == 0:
            return [self.fn(t) for t in tasks]
        if self._pool is None or self.fresh_process:
            self.close()
            self._pool = self._new_pool()
        # not ``pool.map``: on an interrupt its iterator cancels the unstarted futures from
        # this thread, and when the workers are then stopped (:meth:`close`) CPython 3.11's
        # manager thread sets an exception on those cancelled futures (InvalidStateError,
        # printed as a traceback); left alone, they are cancelled by the pool's own shutdown
        futures = [self._pool.submit(self.fn, task) for task in tasks]
        return [future.result() for future in futures]

    def as_completed(self, tasks: Sequence[Any]) -> Iterator[tuple[int, Any, str | None]]:
        """``(index, result, None)`` as tasks finish, or ``(index, None, message)`` for a task
        that raised or whose worker died twice."""
        if not tasks:
            return
        if self.executor == "ray":
            yield from self._ray_as_completed(tasks)
        elif self.workers == 0:
            for i, task in enumerate(tasks):
                try:
                    result = self.fn(task)
                except Exception as err:  # as a worker's failure would be reported
                    yield i, None, f"{type(err).__name__}: {err}"
                else:
                    yield i, result, None
        else:
            yield from self._pool_as_completed(tasks)

    def _pool_as_completed(self, tasks):
        from concurrent.futures import as_completed
        from concurrent.futures.process import BrokenProcessPool

        pending = list(range(len(tasks)))
        for attempt in range(2):  # a crashed worker breaks the pool: one fresh pool for the rest
            broken: list[int] = []
            pool = self._new_pool()
            try:
                futures = {pool.submit(self.fn, tasks[i]): i for i in pending}
                for future in as_completed(futures):
                    i = futures[future]
                    try:
                        yield i, future.result(), None
                    except BrokenProcessPool as err:
                        if attempt == 0:
                            broken.append(i)
                        else:
                            yield i, None, f"worker died: {err}"
                    except Exception as err:
                        yield i, None, f"{type(err).__name__}: {err}"
            except BaseException:  # an interrupt, or the consumer stopped early (GeneratorExit)
                stop_pool(pool)
                raise
            pool.shutdown()
            if not broken:
                return
            log.warning("a worker died; running %d unfinished tasks in a new pool", len(broken))
            pending = sorted(broken)

    def _ray_as_completed(self, tasks):
        import ray

        futures = {self._remote.remote(task): i for i, task in enumerate(tasks)}
        pending = list(futures)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                i = futures[ref]
                try:
                    yield i, ray.get(ref), None
                except Exception as err:  # a worker crash or a task error
                    yield i, None, f"{type(err).__name__}: {err}"

    def close(self) -> None:
        """Shut the pool down (when an exception or an interrupt is on its way, at once:
        :func:`stop_pool`)."""
        if self._pool is not None:
            if sys.exc_info()[0] is not None:
                stop_pool(self._pool)
            else:
                self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> TaskRunner:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
