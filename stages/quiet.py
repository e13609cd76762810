"""Importing PyBullet without its banner.

PyBullet's C extension prints "pybullet build time: ..." to the process's stderr (file
descriptor 2, not ``sys.stderr``) when it is first imported. The command line and every pool
worker import it through :func:`import_pybullet_quietly` first, so that a command's output and
its one-line errors stay clean.
"""

from __future__ import annotations

import os
import sys


def import_pybullet_quietly() -> None:
    """Import ``pybullet`` with file descriptor 2 pointed at /dev/null for the import (a no-op
    once it is imported)."""
    if "pybullet" in sys.modules:
        return
    saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 2)
        import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 2)
        os.close(null)
        os.close(saved)
