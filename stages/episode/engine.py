"""One grasp episode on a world whose object has settled (paper §IV-C, §V-D): the phases of
:mod:`stages.episode.phases` in the order of :data:`PHASES` over one
:class:`stages.episode.state.EpisodeState`.

1. **approach**: the arm follows ``arm_path`` to the preshape with the hand at the preshape;
   touching the object on the way is recorded (and by default ends the episode);
2. **tare**: P_DC samples at rest averaged into the BioTac tare;
3. **close** with the controller named in :data:`stages.control.registry.CONTROLLERS`;
4. **squeeze** with the one named in :data:`stages.control.squeezes.SQUEEZES`, kept through
   the lift and the hold;
5. **gate**: the in-hand classifier h_c on the measured joints, when one is given; below
   ``hc_threshold`` the episode ends ``rejected``;
6. **lift** the palm straight up, **hold**, and **judge** the lift
   (:func:`stages.episode.judge.judge_lift`).

The engine knows nothing about files: the stage that calls it (``execute``, ``collect``) builds
the world, the SDF^ and the h_c gate from its own pure-data config and stores what it needs of
the :class:`EpisodeResult`. Units: m, rad, s; frames: world (z up).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from stages.episode import phases
from stages.episode.config import EpisodeConfig
from stages.episode.state import EpisodeState, with_next
from stages.io.episode import EpisodeLog
from stages.sim.protocol import SimWorld

__all__ = [
    "PHASES",
    "EpisodePlan",
    "EpisodeResult",
    "Phase",
    "loss_class",
    "lost_in",
    "run_episode",
    "with_next",
]


@dataclass(frozen=True)
class EpisodePlan:
    """What is executed: ``q_preshape`` (16,) rad, ``arm_path`` (K, 7) rad ending at the
    preshape (K = 1: the arm is placed there), ``q_target`` (16,) rad the contact plan, and
    ``T_world_palm`` (4, 4) the planned palm pose and ``contact_points`` (4, 3) m world the
    planned contact points p_i (None: not compared); ``table_z`` m the perceived table
    plane's height under the hand (None: the closing is not checked against the table, and
    no touch is taken for the table's)."""

    q_preshape: np.ndarray
    arm_path: np.ndarray
    q_target: np.ndarray
    T_world_palm: np.ndarray | None = None
    contact_points: np.ndarray | None = None
    table_z: float | None = None
    perceived_centre: np.ndarray | None = None
    """(3,) m world, the perceived object's centre (the ``sensed`` grip's moment centre)."""
    perceived_volume: float | None = None
    """m^3, the perceived object box's volume (bounds the unknown mass for ``sensed``)."""


@dataclass
class EpisodeResult:
    """``record``: the JSON-ready outcome (keys documented in :mod:`stages.execute`);
    ``log``: the 100 Hz time series; ``tare_counts`` (4,); ``pictures``: name -> (H, W, 3)
    uint8 (with ``snapshots``); ``q_final`` (16,) rad measured after the squeeze."""

    record: dict[str, Any]
    log: EpisodeLog
    tare_counts: np.ndarray
    pictures: dict[str, np.ndarray]
    q_final: np.ndarray

    @property
    def success(self) -> bool:
        return bool(self.record.get("success"))


HOLDING_SKINS = 2
"""Fewer BioTac skins than this on the object cannot pinch it."""


def lost_in(record: dict[str, Any], grip: dict[str, Any]) -> str | None:
    """The phase in which a failed grasp lost the object: ``approach``, ``closing`` or
    ``squeeze`` (fewer than two skins on it at the phase's end), ``lift`` or ``hold`` (the
    skins left it during that phase, or it slipped out there); None for a success, a
    rejection or an unreachable lift."""
    if record.get("success") or record.get("status") in ("rejected", "lift_unreachable"):
        return None
    if record.get("status") == "approach_contact":
        return "approach"
    for phase in ("after_closing", "after_squeeze", "after_lift"):
        if grip.get(phase, {}).get("skins", 0) < HOLDING_SKINS:
            return phase.removeprefix("after_")
    return "hold"


NEVER_FORMED_MG = 1.0
"""A grasp whose true contacts cannot hold the object's weight (in units of m g) at the end of
the squeeze never formed: whatever the lift does, it cannot hold."""


def loss_class(record: dict[str, Any], grip: dict[str, Any]) -> str | None:
    """Why a failed, executed grasp failed, for the report, first that applies:
    ``plan_cannot_hold`` (no forces at the planned contacts balance the weight at all),
    ``strength_limited`` (the joint caps at the planned contacts cannot hold m g:
    :func:`strength_bound_mg`), ``never_formed`` (the true contacts at the end of the squeeze
    hold less than the object's weight, the LP of :func:`holdable_weight_mg`), ``lost_in_lift``
    / ``lost_in_hold`` (formed and strong enough, lost while lifting / holding); None for a
    success, a rejection, an unreachable lift or an approach contact."""
    if record.get("success") or record.get("status") in (
        "rejected",
        "lift_unreachable",
        "approach_contact",
    ):
        return None
    bound = grip.get("strength_bound_mg")
    if bound is not None and bound <= 0.0:
        return "plan_cannot_hold"
    if bound is not None and bound < 1.0:
        return "strength_limited"
    held = (grip.get("after_squeeze") or {}).get("holdable_weight_mg")
    if held is None or held < NEVER_FORMED_MG:
        return "never_formed"
    return "lost_in_hold" if record.get("lost_in") == "hold" else "lost_in_lift"


@dataclass(frozen=True)
class Phase:
    """One phase of the episode: ``run`` (the state -> None) and the ``timing`` key its wall
    time adds to; ``after_end``: it runs even once an earlier phase has ended the grasp (an h_c
    rejection; nothing runs after an approach contact, which abandons the episode)."""

    run: Callable[[EpisodeState], None]
    timing: str
    after_end: bool = False


PHASES: tuple[Phase, ...] = (
    Phase(phases.approach, "approach"),
    Phase(phases.tare, "approach"),
    Phase(phases.close, "close"),
    Phase(phases.squeeze, "squeeze_lift"),
    Phase(phases.gate, "squeeze_lift"),
    Phase(phases.lift, "squeeze_lift"),
    Phase(phases.hold, "squeeze_lift"),
    Phase(phases.judge, "squeeze_lift"),
    Phase(phases.snapshot_lifted, "squeeze_lift", after_end=True),
)
"""The episode, in order."""


def run_episode(
    world: SimWorld,
    spawned: Any,
    plan: EpisodePlan,
    config: EpisodeConfig,
    *,
    sdf: Any = None,
    hc_gate: Callable[[np.ndarray], float] | None = None,
    kinematics: Any = None,
    grip_sdf: Any = None,
) -> EpisodeResult:
    """Execute ``plan`` on ``world`` (a full-robot simulated world) holding the settled object
    ``spawned``: :data:`PHASES` in order.

    ``sdf``: SDF^ (world frame) for a controller that needs it (None: its gradient step is
    skipped); ``hc_gate``: measured hand joints (16,) rad -> h_c probability (None: no gate,
    recorded as null); ``kinematics``: a :class:`stages.robot.kinematics.RobotKinematics` to
    reuse (built when None); ``grip_sdf``: SDF^ (world frame) along whose normals a grip pushes
    (None: ``sdf``; neither: the fingertips' pad normals).
    """
    from stages.robot.kinematics import shared_robot_kinematics

    state = EpisodeState(
        world=world,
        spawned=spawned,
        plan=plan,
        config=config,
        kinematics=kinematics if kinematics is not None else shared_robot_kinematics(),
        sdf=sdf,
        grip_sdf=grip_sdf,
        hc_gate=hc_gate,
    )
    for phase in PHASES:
        if state.ended and not phase.after_end:
            continue
        t0 = time.perf_counter()
        phase.run(state)
        spent = time.perf_counter() - t0
        state.timing[phase.timing] = state.timing.get(phase.timing, 0.0) + spent
        if state.abandoned:
            return _result(state)
    result = state.result
    result["grip"] = state.grip
    result["lost_in"] = lost_in(result, state.grip)
    result["loss_class"] = loss_class(result, state.grip)
    result["object_final_position"] = spawned.pose_world_obj()[:3, 3].tolist()
    result["timing"] = state.timing
    return _result(state)


def _result(state: EpisodeState) -> EpisodeResult:
    state.poses.fill(state.log)
    return EpisodeResult(
        record=state.result,
        log=state.log,
        tare_counts=state.tactile.tare_counts.copy(),
        pictures=state.pictures,
        q_final=state.q_final,
    )
