"""A lock file next to an artifact, so two processes never write it at once.

``<artifact>.lock`` holds the pid of the process that writes ``<artifact>``. The lock is an
advisory ``flock`` on that file, which the kernel releases when the process dies, however it
dies (SIGKILL included): a lock left behind by a dead process is simply taken over, and a live
holder gives one line naming its pid. Where ``flock`` is not available (some network file
systems) the pid alone decides: alive -> in use, dead -> taken over.

The HDF5 library's own file lock can outlive a killed writer (a stale lock makes the next
``h5py.File`` fail with ``unable to lock file``); a writer that holds this lock knows that no
live vtgrasp process uses the file and may open it with ``locking=False``.
"""

from __future__ import annotations

import errno
import logging
import os
from pathlib import Path
from types import TracebackType

from stages.errors import InputError

try:
    import fcntl
except ImportError:  # not POSIX: the pid decides alone
    fcntl = None

log = logging.getLogger(__name__)

LOCK_SUFFIX = ".lock"
_HELD: set[ArtifactLock] = set()
"""The locks this process holds (released by :func:`release_held_locks` on a hard stop)."""


def lock_path(artifact: str | Path) -> Path:
    """``<artifact>.lock``, next to ``artifact``."""
    artifact = Path(artifact)
    return artifact.with_name(artifact.name + LOCK_SUFFIX)


def pid_alive(pid: int) -> bool:
    """Whether a process with id ``pid`` runs on this machine."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by someone else
        return True
    return True


def lock_holder(artifact: str | Path) -> int | None:
    """The pid recorded in ``artifact``'s lock file, or None (no lock file, or no pid in it)."""
    try:
        text = lock_path(artifact).read_text().strip()
    except (FileNotFoundError, UnicodeDecodeError):
        return None
    return int(text) if text.isdigit() else None


class ArtifactLock:
    """Exclusive lock of one artifact by this process (a context manager).

    Args:
        artifact: the file to protect; the lock is ``<artifact>.lock``.
        what: how the one-line refusal names the artifact (default: its path).

    :meth:`acquire` raises :class:`~stages.errors.InputError` ("``X`` is in use by pid N")
    when a live process holds it. :meth:`release` removes the lock file.
    """

    def __init__(self, artifact: str | Path, what: str | None = None):
        self.artifact = Path(artifact)
        self.path = lock_path(artifact)
        self.what = what or str(self.artifact)
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def acquire(self) -> ArtifactLock:
        if self._fd is not None:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(8):  # the file may be removed by its holder between open and flock
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                if self._try_lock(fd) and self._same_file(fd):
                    self._take(fd)
                    return self
            except BaseException:
                os.close(fd)
                raise
            os.close(fd)
        raise InputError(f"{self.what}: could not lock {self.path} (it keeps being replaced)")

    def _try_lock(self, fd: int) -> bool:
        """Lock ``fd``; InputError when a live process holds it."""
        holder = _read_pid(fd)
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return True
            except BlockingIOError:
                # held: by a live writer, or by a child it forked that outlived it (children
                # share the flock but never write the artifact), which the pid tells apart
                if holder is not None and not pid_alive(holder):
                    return True
                raise InputError(self._in_use(holder)) from None
            except OSError as err:
                if err.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
                    raise
        # no flock here: the recorded pid decides
        if holder is not None and holder != os.getpid() and pid_alive(holder):
            raise InputError(self._in_use(holder))
        return True

    def _same_file(self, fd: int) -> bool:
        """Whether ``fd`` is still the file at :attr:`path` (not one its holder removed)."""
        try:
            return os.fstat(fd).st_ino == os.stat(self.path).st_ino
        except FileNotFoundError:
            return False

    def _take(self, fd: int) -> None:
        previous = _read_pid(fd)
        if previous is not None and previous != os.getpid():
            log.warning(
                "%s: taking over the stale lock of pid %d (no longer running)", self.what, previous
            )
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        os.fsync(fd)
        self._fd = fd
        _HELD.add(self)

    def _in_use(self, holder: int | None) -> str:
        who = f"pid {holder}" if holder is not None else "another process"
        return f"{self.what} is in use by {who} (lock file {self.path}); wait for it or stop it"

    def release(self) -> None:
        """Remove the lock file and unlock (no-op when not held)."""
        if self._fd is None:
            return
        _HELD.discard(self)
        fd, self._fd = self._fd, None
        try:
            if self._same_file(fd):
                self.path.unlink(missing_ok=True)
        finally:
            os.close(fd)  # closing the descriptor releases the flock

    def __enter__(self) -> ArtifactLock:
        return self.acquire()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


def release_held_locks() -> None:
    """Release every lock this process holds (a process stopped without unwinding: a pool
    worker's SIGTERM)."""
    for lock in list(_HELD):
        lock.release()


def _read_pid(fd: int) -> int | None:
    text = os.pread(fd, 64, 0).decode("ascii", errors="replace").strip()
    return int(text) if text.isdigit() else None
