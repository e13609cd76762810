"""Ctrl-C (SIGINT) and SIGTERM: the running command stops at once, its files are closed by the
stages' own ``finally`` blocks (every artifact is written atomically, a collection chunk or an
episode either lands whole or not at all), and the process exits 130 / 143 (128 + the signal
number, the shell's convention) with one line saying what was kept and how to go on.

The signals raise :class:`Interrupted`, a ``BaseException`` that is not ``KeyboardInterrupt``:
click turns a ``KeyboardInterrupt`` into a silent return value, and no stage's ``except
Exception`` swallows this one.
"""

from __future__ import annotations

import signal
from types import FrameType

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
    # one interrupt is enough: a second one (a second Ctrl-C, a shell forwarding the signal)
    # must not break the clean-up that the first one started
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    raise Interrupted(signum)


def install() -> None:
    """Route SIGINT and SIGTERM of this (main) process to :class:`Interrupted`."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _raise)
