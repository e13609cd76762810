"""Atomic file writes: write to a temporary file in the same folder, then rename over the target.

A reader never sees a half-written artifact, and an interrupted stage leaves the previous file
(or none) in place.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _process_umask() -> int:
    """The process's umask (read once: setting it to read it is not thread-safe)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _process_umask()
_PENDING: set[Path] = set()
"""Temporaries of atomic writes under way (removed by :func:`remove_pending_temporaries`)."""


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it is renamed to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except PermissionError as err:  # a read-only folder: name the artifact, not the temporary
        raise PermissionError(err.errno, err.strerror, str(path)) from None
    os.close(fd)
    tmp_path = Path(tmp)
    _PENDING.add(tmp_path)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # as a plain open() would (mkstemp gives 0600)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        tmp_path.unlink(missing_ok=True)
        _PENDING.discard(tmp_path)


def remove_pending_temporaries() -> None:
    """Remove the temporaries of atomic writes under way (a process stopped without
    unwinding: a pool worker's SIGTERM); their artifacts stay as they were."""
    for tmp_path in list(_PENDING):
        tmp_path.unlink(missing_ok=True)
        _PENDING.discard(tmp_path)


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    return write_bytes(path, text.encode("utf-8"))
