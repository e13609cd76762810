"""Importing PyBullet without its banner, and libraries without the pyplot they do not use.

PyBullet's C extension prints "pybullet build time: ..." to the process's stderr (file
descriptor 2, not ``sys.stderr``) when it is first imported. The command line and every pool
worker import it through :func:`import_pybullet_quietly` first, so that a command's output and
its one-line errors stay clean.

pytorch_kinematics' ``ik`` and toppra import ``matplotlib.pyplot`` when they are imported, for
debugging plots this project never draws (about half a second). :func:`defer_pyplot`, called
before importing them, leaves pyplot to the first process that uses it.
"""

from __future__ import annotations

import importlib
import os
import sys
from types import ModuleType

PYPLOT = "matplotlib.pyplot"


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


class _OnFirstUse(ModuleType):
    """Stands in ``sys.modules`` for a module not imported yet; the first attribute asked of it
    imports the real module (which replaces it in ``sys.modules`` and on its parent package),
    and every attribute is then the real module's. A dunder it lacks (``__file__``, asked of
    every module by scans of ``sys.modules`` such as ``inspect.getmodule``) imports nothing."""

    def __getattr__(self, attr: str):
        if attr.startswith("__") and attr.endswith("__"):
            raise AttributeError(attr)
        name = self.__name__
        if sys.modules.get(name) is self:
            del sys.modules[name]
        module = importlib.import_module(name)
        parent, _, child = name.rpartition(".")
        if getattr(sys.modules.get(parent), child, None) is self:
            setattr(sys.modules[parent], child, module)
        return getattr(module, attr)


def defer_pyplot() -> None:
    """Put a stand-in for ``matplotlib.pyplot`` in ``sys.modules`` (and on ``matplotlib``)
    that imports pyplot on its first attribute access, so that a library importing pyplot at
    import time does not load it; a no-op once pyplot (or the stand-in) is there, or when
    matplotlib is not installed."""
    if PYPLOT in sys.modules:
        return
    try:
        import matplotlib
    except ImportError:
        return
    stand_in = _OnFirstUse(PYPLOT)
    sys.modules[PYPLOT] = stand_in
    matplotlib.pyplot = stand_in  # type: ignore[attr-defined]
