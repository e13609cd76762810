"""Ctrl-C (SIGINT) and SIGTERM: the running command stops at once, its files are closed by the
stages' own ``finally`` blocks (every artifact is written atomically, a collection chunk or an
episode either lands whole or not at all), and the process exits 130 / 143 (128 + the signal
number, the shell's convention) with one line saying what was kept and how to go on.

The signals raise :class:`Interrupted`, a ``BaseException`` that is not ``KeyboardInterrupt``:
click turns a ``KeyboardInterrupt`` into a silent return value, and no stage's ``except
Exception`` swallows this one.
"""

from __future__ import annotations

import os
import signal
import sys
from types import FrameType
from typing import NoReturn

KEPT = {
    "collect": "the grasps of every finished chunk are kept in --out; rerun the same command "
    "with --resume to continue",
    "evaluate": "every finished episode is kept under --out; rerun the same command to continue",
    "train-autoencoder": "the last saved epoch is kept; rerun the same command to resume",
    "train-classifiers": "the last saved epoch is kept; rerun the same command to resume",
    "train-sdf": "the last saved epoch is kept; rerun the same command to resume",
}
"""What an interrupted long command keeps, and how to go on."""
NOTHING_HALF_WRITTEN = "no artifact is half-written; rerun the same command"


def command_of(args: list[str]) -> str | None:
    """The command a command line runs (its first word that is not an option), for the
    interrupt's line."""
    return next((a for a in args if not a.startswith("-")), None)


class Interrupted(BaseException):
    """Raised in the main thread by SIGINT or SIGTERM."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        """128 + the signal number: 130 for SIGINT, 143 for SIGTERM."""
        return 128 + self.signum

    def message(self, command: str | None) -> str:
        """One line: which signal stopped ``command`` and what it kept."""
        name = signal.Signals(self.signum).name
        kept = KEPT.get(command or "", NOTHING_HALF_WRITTEN)
        return f"interrupted by {name}: {kept}"


def _raise(signum: int, frame: FrameType | None) -> None:
    # every signal raises, not only the first: an extension module may swallow the exception
    # raised while it runs its own code (seen while a command imports), and a second Ctrl-C
    # must then still stop the command; :func:`leave` ignores them once it has begun
    raise Interrupted(signum)


def install() -> None:
    """Route SIGINT and SIGTERM of this (main) process to :class:`Interrupted`."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _raise)


def found_in(err: BaseException) -> Interrupted | None:
    """The :class:`Interrupted` behind ``err``, if one caused it: an extension module
    interrupted while it initialises re-raises it as its own error (open3d: ``ImportError:
    initialization failed``), chained to the interrupt."""
    seen: set[int] = set()
    current: BaseException | None = err
    while current is not None and id(current) not in seen:
        if isinstance(current, Interrupted):
            return current
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    return None


def leave(interrupted: Interrupted, command: str | None) -> NoReturn:
    """Print the one line and end the process with the interrupt's exit code, now.

    The interpreter's finalisation is skipped (``os._exit``): the stages' ``finally`` blocks
    have closed every file and lock by the time this runs, and an extension module whose
    initialisation the interrupt cut short can exit 1 while it is finalised (open3d prints a
    leak report and exits 1: measured by interrupting ``import open3d``)."""
    for sig in (signal.SIGINT, signal.SIGTERM):  # the clean-up below is not interrupted
        signal.signal(sig, signal.SIG_IGN)
    print(interrupted.message(command), file=sys.stderr)
    _release_pools(interrupted)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(interrupted.exit_code)


def _release_pools(interrupted: BaseException) -> None:
    """Let go of what the interrupted frames still hold, so that a process pool left open in a
    suspended generator is stopped (its ``finally``), then run multiprocessing's finalisers:
    the pool's semaphores are released, and the resource tracker (a process of its own) has
    no leak to warn about on stderr."""
    import gc

    seen: set[int] = set()
    current: BaseException | None = interrupted
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        current.__traceback__ = None
        current = current.__cause__ or current.__context__
    gc.collect()
    if "multiprocessing" in sys.modules:
        from multiprocessing import util

        util._run_finalizers(0)  # what its atexit hook runs first (no joins of children)
