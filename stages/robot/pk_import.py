"""pytorch_kinematics without the parts of its package that this project does not load.

``import pytorch_kinematics`` runs the package's ``__init__``, which star-imports, in order,
``sdf``, ``urdf``, ``mjcf`` (MuJoCo), ``transforms``, ``chain`` and ``ik`` (which imports
matplotlib's pyplot for a debugging plot). The kinematics here need ``urdf``, ``transforms`` and
``chain`` only: :func:`pytorch_kinematics` makes the package module without running its
``__init__``, imports those three and binds their names on it as the ``__init__`` would, and
leaves ``sdf``, ``mjcf`` and ``ik`` to the first use of a name that only they bind (the
package's ``__getattr__`` then binds all six in the ``__init__``'s order, so every name means
what it would have). :func:`submodule` imports one submodule; for ``ik`` it first defers
``matplotlib.pyplot`` (:func:`stages.quiet.defer_pyplot`), so that pyplot is loaded only by a
process that draws. The code that runs is pytorch_kinematics' own: nothing is computed
differently.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from types import ModuleType

from stages.quiet import defer_pyplot

PACKAGE = "pytorch_kinematics"
EAGER = ("urdf", "transforms", "chain")
"""Submodules bound when the package is made (what forward kinematics from a URDF needs)."""
ORDER = ("sdf", "urdf", "mjcf", "transforms", "chain", "ik")
"""The package ``__init__``'s star-imports, in its order (a later one's name wins)."""


def _public(module: ModuleType) -> dict[str, object]:
    """What ``from module import *`` binds."""
    names = getattr(module, "__all__", None)
    if names is None:
        names = [n for n in vars(module) if not n.startswith("_")]
    return {n: getattr(module, n) for n in names}


def _bind(package: ModuleType, parts: tuple[str, ...]) -> None:
    """Bind the public names of ``parts`` (imported here) on ``package``, in order; a part
    that cannot be imported is skipped where the ``__init__`` skips it (``mjcf``)."""
    for part in parts:
        try:
            module = submodule(part)
        except ImportError:
            if part == "mjcf":
                continue
            raise
        vars(package).update(_public(module))


def submodule(part: str) -> ModuleType:
    """``pytorch_kinematics.<part>`` (the package made by :func:`pytorch_kinematics`); for
    ``ik``, with matplotlib's pyplot left to its first use."""
    pytorch_kinematics()
    if part == "ik":
        defer_pyplot()
    return importlib.import_module(f"{PACKAGE}.{part}")


def pytorch_kinematics() -> ModuleType:
    """The ``pytorch_kinematics`` package (the one already imported, when it is)."""
    if PACKAGE in sys.modules:
        return sys.modules[PACKAGE]
    spec = importlib.util.find_spec(PACKAGE)
    if spec is None or spec.loader is None:
        raise ImportError(f"No module named {PACKAGE!r}")
    package = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = package
    try:
        _bind(package, EAGER)
    except BaseException:
        del sys.modules[PACKAGE]
        raise

    def __getattr__(name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        del vars(package)["__getattr__"]  # once: every name is bound below
        _bind(package, ORDER)
        try:
            return vars(package)[name]
        except KeyError:
            raise AttributeError(f"module {PACKAGE!r} has no attribute {name!r}") from None

    package.__getattr__ = __getattr__  # type: ignore[method-assign]
    return package
