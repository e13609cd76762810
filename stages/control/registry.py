"""The closing controllers by name: the one table that ``execute``, ``collect``, ``evaluate``
and the report read.

A controller is a :class:`~stages.control.base.HandController` subclass with a frozen config
dataclass and a class method ``from_setup(setup: ClosingSetup, config) -> controller``. Adding
one means writing its module and one line in :data:`CONTROLLERS` (or one :func:`register` call,
e.g. from a plug-in or a test).

``needs_sdf``: the controller uses SDF^ (the stage builds it from the plan's source and hands it
over in the setup); ``hc_default``: whether the in-hand classifier h_c gates the lift unless the
user says otherwise (paper §V-B: ours and its variants use h_c, the closing baselines do not).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from stages.control.base import HandController
from stages.control.baselines import (
    OpenLoopConfig,
    OpenLoopController,
    VelocityClosingConfig,
    VelocityClosingController,
)
from stages.control.closing import ClosingConfig, VisualTactileController
from stages.control.setup import ClosingSetup
from stages.errors import InputError


@dataclass(frozen=True)
class ControllerSpec:
    """One registered closing controller."""

    build: Callable[[ClosingSetup, Any], HandController]
    """``(setup, config) -> controller``, usually the class's ``from_setup``."""
    config: type
    """Its frozen config dataclass (defaults: the paper's values)."""
    needs_sdf: bool
    hc_default: bool
    summary: str

    def make_config(self, options: dict[str, Any] | None = None):
        """The config with ``options`` (field name -> value) over the defaults; an unknown
        field is an InputError."""
        options = dict(options or {})
        known = {f.name for f in fields(self.config)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise InputError(
                f"unknown controller option(s) {', '.join(unknown)}; "
                f"known: {', '.join(sorted(known))}"
            )
        return self.config(**options)


CONTROLLERS: dict[str, ControllerSpec] = {
    "ours": ControllerSpec(
        VisualTactileController.from_setup,
        ClosingConfig,
        True,
        True,
        "pi (Eq. 6): planned trajectories, tactile stop, SDF^ gradient step",
    ),
    "b1": ControllerSpec(
        VelocityClosingController.stall_stop,
        VelocityClosingConfig,
        False,
        False,
        "constant joint velocity, stops a finger when it stalls",
    ),
    "b2": ControllerSpec(
        VelocityClosingController.tactile_stop,
        VelocityClosingConfig,
        False,
        False,
        "constant joint velocity, tactile stop",
    ),
    "b5": ControllerSpec(
        OpenLoopController.from_setup,
        OpenLoopConfig,
        False,
        False,
        "our planned trajectories open loop, touch ignored",
    ),
}


def register(name: str, spec: ControllerSpec) -> None:
    """Add (or replace) controller ``name``."""
    CONTROLLERS[name] = spec


def controller_names() -> tuple[str, ...]:
    return tuple(CONTROLLERS)


def get_controller(name: str) -> ControllerSpec:
    """The spec of ``name``; InputError naming the known ones otherwise."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise InputError(f"unknown controller {name!r}; one of {', '.join(CONTROLLERS)}") from None
