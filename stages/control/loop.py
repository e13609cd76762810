"""Run a closing controller on the simulated world at the control rate."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from stages.control.base import HandController, Observation
from stages.sim.tactile import ContactClassifier


@dataclass(frozen=True)
class ClosingRun:
    """What a closing did: ``steps`` control steps; ``states`` the (4,) final finger states;
    ``contact`` (4,) bool final classifier flags; ``contact_step`` (4,) the step at which each
    finger's classifier fired (-1: never); ``compute_time`` (steps,) s of controller compute
    per step (the controller's :meth:`step` only, no physics); ``table_touches``: the touches
    that :class:`stages.control.table_touch.TableTouchCheck` found on the table (each with its
    control step), released and not passed to the controller; ``table_gaps`` (steps,) m, the
    hand's smallest link height above the table plane after each step (empty without a
    ``table_gap`` probe)."""

    steps: int
    states: list[str]
    contact: np.ndarray
    contact_step: np.ndarray
    compute_time: np.ndarray
    table_touches: tuple[dict, ...] = ()
    table_gaps: np.ndarray = field(default_factory=lambda: np.zeros(0))


StepCallback = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]
"""Called after every control step with ``(command (16,), q_measured (16,), raw P_DC (4,) int,
contact flags (4,) bool)``."""


def run_closing(
    world,
    controller: HandController,
    classifier: ContactClassifier,
    max_steps: int = 1000,
    on_step: StepCallback | None = None,
    table_touch=None,
    table_gap: Callable[[np.ndarray], float] | None = None,
) -> ClosingRun:
    """Step ``controller`` on ``world`` (a :class:`stages.sim.protocol.SimWorld` with a robot whose
    BioTacs are tared) until it is finished or ``max_steps`` control steps pass.

    The classifier is reset first and fed the tared P_DC at every step; the arm keeps its
    current targets. ``table_touch`` (a :class:`stages.control.table_touch.TableTouchCheck`,
    or None): each new touch is checked, and one on the table is recorded and released instead
    of stopping the finger. ``table_gap``: measured hand joints (16,) rad -> the hand's
    smallest link height above the table (m), recorded after every step.
    """
    classifier.reset()
    dt = 1.0 / world.config.control_rate_hz
    q = world.hand_joint_positions()
    controller.reset(q)
    contact = np.zeros(4, dtype=bool)
    contact_step = np.full(4, -1)
    compute = []
    touches: list[dict] = []
    gaps: list[float] = []
    k = 0
    while not controller.finished and k < max_steps:
        k += 1
        t0 = time.perf_counter()
        command = controller.step(Observation(k, q, contact.copy(), dt))
        compute.append(time.perf_counter() - t0)
        world.command_positions(command)
        raw = world.control_step()
        fired = contact.copy()
        contact = classifier.update(world.tactile.tared(raw))
        q = world.hand_joint_positions()
        if table_touch is not None:
            for f in np.flatnonzero(contact & ~fired):
                touch = table_touch.check(int(f), q)
                if touch is not None:
                    touches.append({"step": k, **touch})
                    classifier.release(int(f))
                    contact[f] = False
        contact_step[(contact_step < 0) & contact] = k
        if table_gap is not None:
            gaps.append(table_gap(q))
        if on_step is not None:
            on_step(command, q, raw, contact)
    return ClosingRun(
        k,
        controller.finger_states(),
        contact.copy(),
        contact_step,
        np.asarray(compute),
        tuple(touches),
        np.asarray(gaps, float),
    )
