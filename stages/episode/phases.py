"""The phases of a grasp episode (paper §IV-C, §V-D), each a function of the
:class:`stages.episode.state.EpisodeState`: :func:`approach`, :func:`tare`, :func:`close`,
:func:`squeeze`, :func:`gate`, :func:`lift`, :func:`hold` and :func:`judge`, run in that order
by :func:`stages.episode.engine.run_episode`. A phase that ends the episode (an approach
contact, an h_c rejection) sets ``state.abandoned`` or ``state.ended`` and the status.

Units: m, rad, s; frames: world (z up) unless named.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from stages.episode.contacts import links_touching, skin_contact_state, skin_contacts, touching
from stages.episode.grip import (
    grip_margin,
    holdable_weight_mg,
    object_friction,
    object_mass,
    plan_error_mm,
    strength_bound_mg,
    table_load,
)
from stages.episode.judge import judge_lift
from stages.episode.state import EpisodeState, with_next
from stages.geometry.interpolation import along_arc_length, along_waypoints

MAX_CLOSING_STEPS = 2000
"""Control steps (20 s) after which any closing is stopped."""
REACH_DURATION = 0.5
"""s over which a grip that reaches first moves a digit that closing left off the object along
its pad normal (the squeeze's ramp time)."""


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))
    return math.degrees(math.acos(c))


# ----------------------------------------------------------------------------- approach, tare


def approach(state: EpisodeState) -> None:
    """The robot is put at the first waypoint of ``arm_path`` (K, 7) rad with the hand at the
    preshape and follows the path (smoothstep in arc length) to its end, then stands
    ``arm_settle_time``; a robot link touching the object on the way is recorded, and with
    ``approach_contact = "fail"`` ends the episode (the plan was not collision-free)."""
    world, cfg, plan = state.world, state.config, state.plan
    q_pre = np.asarray(plan.q_preshape, float)
    arm_path = np.asarray(plan.arm_path, float)
    bodies = state.bodies
    world.reset_joints(q_pre, arm_path[0])
    # (PyBullet's contacts are those of the last physics step: checked after each step)
    hit: dict[str, Any] | None = None
    links: list[str] = []
    rows = along_arc_length(arm_path, cfg.arm_speed, state.rate)
    for k, (q_arm, q_next) in enumerate(with_next(rows), start=1):
        state.hold_position("approach", q_pre, q_arm, q_next)
        if hit is None and touching(world, bodies):
            links = links_touching(world, bodies)
            hit = {"step": k, "links": links}
    for _ in range(round(cfg.arm_settle_time * state.rate)):
        state.hold_position("approach", q_pre, arm_path[-1], arm_path[-1])
    state.result["approach_contact"] = hit
    if hit is not None and cfg.approach_contact == "fail":
        state.abandoned = True
        state.result.update(
            status="approach_contact",
            success=False,
            reason="the robot touched the object while approaching: " + ", ".join(links),
            lost_in="approach",
            object_final_position=state.spawned.pose_world_obj()[:3, 3].tolist(),
            timing=state.timing,
        )


def tare(state: EpisodeState) -> None:
    """``tare_samples`` P_DC samples at rest averaged into the BioTac tare; the palm's pose
    measured (and its distance from the plan's)."""
    from stages.robot.description import PALM_LINK

    world, plan = state.world, state.plan
    q_pre, q_arm = np.asarray(plan.q_preshape, float), np.asarray(plan.arm_path, float)[-1]
    samples = [state.hold_position("tare", q_pre, q_arm) for _ in range(state.config.tare_samples)]
    state.tactile.set_tare(np.asarray(samples))
    state.palm_measured = world.link_pose(PALM_LINK).matrix()
    if plan.T_world_palm is not None:
        T_plan = np.asarray(plan.T_world_palm, float)
        error = np.linalg.norm(state.T_world_palm[:3, 3] - T_plan[:3, 3])
        state.result["palm_error_m"] = float(error)
    before = state.result["approach_contact"] is not None or touching(world, state.bodies)
    state.result["touching_before_closing"] = bool(before)


# ----------------------------------------------------------------------------- close


def close(state: EpisodeState) -> None:
    """Close with the controller named in :data:`stages.control.registry.CONTROLLERS`, at the
    control rate, the tactile classifier t(.) fed every step; a touch of the table (told from
    the object's where the table plane and SDF^ are known) is released, not stopped on."""
    from stages.control.loop import run_closing
    from stages.control.registry import get_controller
    from stages.control.setup import ClosingSetup
    from stages.control.table_touch import TableTouchCheck
    from stages.robot.table_clearance import HandTableClearance
    from stages.sim.tactile import ContactClassifier

    world, cfg, plan, kin = state.world, state.config, state.plan, state.kinematics
    spec = get_controller(cfg.controller)
    T_world_palm = state.T_world_palm
    setup = ClosingSetup(
        q_start=np.asarray(plan.q_preshape, float),
        q_target=np.asarray(plan.q_target, float),
        T_world_palm=T_world_palm,
        limits=cfg.limits,
        rate_hz=state.rate,
        sdf=state.sdf if spec.needs_sdf else None,
        kinematics=kin.hand,
        table_z=plan.table_z,
    )
    state.controller = spec.build(setup, spec.make_config(cfg.controller_options))
    classifier = ContactClassifier(config=state.tactile.config)
    state.object_before = state.spawned.pose_world_obj()
    clearance_model = HandTableClearance(kin.hand)  # type: ignore[no-untyped-call]
    if plan.table_z is not None and state.sdf is not None:
        state.table_touch = TableTouchCheck(kin.hand, T_world_palm, plan.table_z, state.sdf)
    true_table = world.config.table.top_z
    state.closing = run_closing(
        world,
        state.controller,
        classifier,
        max_steps=MAX_CLOSING_STEPS,
        on_step=_logger(state, "close"),
        table_touch=state.table_touch,
        # a diagnostic from the simulator's own table and the measured joints
        table_gap=lambda q: float(clearance_model.gaps(q, T_world_palm, true_table)[0]),
    )
    state.object_after = state.spawned.pose_world_obj()
    state.closed = skin_contact_state(world, state.bodies)
    _measure_closed_grip(state)
    _record_closing(state, setup)
    if "closed" in cfg.snapshots:
        from stages.episode.pictures import snapshot

        aim = 0.5 * (state.pose_after[:3, 3] + T_world_palm[:3, 3])
        state.pictures["closed"] = snapshot(world, aim)


def _logger(
    state: EpisodeState, phase: str
) -> Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]:
    """The closing loop's ``on_step``: logs each step it has taken as ``phase``."""

    def log(command: np.ndarray, q: np.ndarray, raw: np.ndarray, flags: np.ndarray) -> None:
        state.tick(phase, None, raw=raw, q_logged=command, contact_flags=flags)

    return log


def _measure_closed_grip(state: EpisodeState) -> None:
    """``grip``: the pair friction, the object's mass, the skins' contacts and the weight they
    hold at the end of closing, and the strength bound at the planned contacts."""
    world, spawned, bodies, closed = state.world, state.spawned, state.bodies, state.closed
    state.friction = world.config.robot_contact.skin_lateral_friction * object_friction(
        world, bodies
    )
    state.mass = mass = object_mass(world, bodies)
    friction = state.friction
    state.grip.update(
        friction=friction,
        mass_kg=mass,
        after_closing={
            "skins": int(closed.touching.sum()),
            "normal_force_n": closed.normal_force.tolist(),
            "friction_use": closed.friction_use(friction),
            "links_touching": links_touching(world, bodies),
            "table_load": table_load(world, bodies, mass),
            "plan_error_mm": plan_error_mm(state.plan.contact_points, closed),
            "skin_contact_points": [
                point.tolist() if hit else None
                for point, hit in zip(closed.points, closed.touching, strict=True)
            ],
            "holdable_weight_mg": holdable_weight_mg(world, spawned, friction, mass),
        },
        strength_bound_mg=strength_bound_mg(
            state.plan,
            state.T_world_palm,
            state.kinematics.hand,
            world,
            spawned,
            friction,
            mass,
            state.sdf,
        ),
    )


def _record_closing(state: EpisodeState, setup: Any) -> None:
    """``result``: the closing's steps, states and table checks; the fingertips in contact;
    the object's tilt and displacement while closing."""
    cfg, closing, controller = state.config, state.closing, state.controller
    planned = controller.planned
    dt = 1.0 / state.rate
    true_tips = state.closed.touching.tolist()
    result = state.result
    result["closing"] = {
        "steps": closing.steps,
        "duration_s": closing.steps * dt,
        "finger_states": closing.states,
        "contact_step": closing.contact_step.tolist(),
        "planned_steps": None if planned is None else planned.steps,
        "planned_duration_s": None if planned is None else planned.duration,
        "gradient_steps": getattr(controller, "gradient_steps", []),
        "compute_time_mean_s": float(closing.compute_time.mean()),
        "compute_time_max_s": float(closing.compute_time.max()),
        "table_check": None if setup.table_check is None else setup.table_check.record(),
        "table_touches": list(closing.table_touches),
        "table_gap_min_m": float(closing.table_gaps.min()) if len(closing.table_gaps) else None,
    }
    result["fingertips_in_contact"] = {
        "tactile": int(closing.contact.sum()),
        "tactile_fingers": closing.contact.tolist(),
        "true": int(sum(true_tips)),
        "true_fingers": true_tips,
    }
    tilt = _angle_deg(state.pose_before[:3, 2], state.pose_after[:3, 2])
    result["object_tilt_deg"] = tilt
    # a ball has no upright: its tilt while closing is rolling, not being knocked over
    result["tilt_applies"] = not state.spawned.rolls
    result["tilted"] = result["tilt_applies"] and tilt > cfg.tilt_threshold_deg
    result["fell"] = result["tilt_applies"] and tilt > cfg.fell_threshold_deg
    moved = np.linalg.norm(state.pose_after[:3, 3] - state.pose_before[:3, 3])
    result["object_displacement_m"] = float(moved)


# ----------------------------------------------------------------------------- squeeze


def squeeze(state: EpisodeState) -> None:
    """The squeeze named in :data:`stages.control.squeezes.SQUEEZES` takes the hand over
    (after a reach, for a grip that reaches first) and runs its ``steps``; it is kept through
    the lift and the hold. Records the grip after it."""
    from stages.control.squeezes import SqueezeStart, squeeze_spec

    world, cfg, plan = state.world, state.config, state.plan
    spec = squeeze_spec(cfg.squeeze.mode)
    touching_now = state.closed.touching  # what the skins sense now (a classifier latched earlier)
    if spec.reaches_first and not touching_now.all() and touching_now.any():
        state.result["reach"] = _reach_missing_digits(state, touching_now)
    start = SqueezeStart(
        world=world,
        bodies=state.bodies,
        q_command=state.controller.command,
        in_contact=state.closing.contact,
        T_world_palm=state.T_world_palm,
        config=cfg.squeeze,
        kinematics=state.kinematics.hand,
        sdf=state.grip_sdf or state.sdf,
        perceived_centre=plan.perceived_centre,
        perceived_volume=plan.perceived_volume,
    )
    state.squeeze = spec.take_over(start)
    state.result.update(state.squeeze.record())
    state.raw = state.log.last_raw()
    for _ in range(state.squeeze.steps):
        state.raw = state.tick("squeeze", state.grip_command())
    _record_squeezed(state)


def _reach_missing_digits(state: EpisodeState, fired: np.ndarray) -> dict[str, Any]:
    """The digits whose skins do not touch the object (``fired`` False: no pressure on them
    now, whatever their classifier latched while closing) move ``squeeze.depth`` along their
    pad normals (:func:`stages.control.squeeze.normal_push`) in :data:`REACH_DURATION`, each
    stopped by its own tactile classifier as in closing; the others hold their commands. A
    grip solved on sensed contacts only would otherwise leave a digit short of the object out
    of it. Returns a record of the reach."""
    from stages.control.closing import ClosingConfig, VisualTactileController
    from stages.control.loop import run_closing
    from stages.control.squeeze import normal_push
    from stages.geometry.interpolation import ramp
    from stages.robot.description import hand_joint_limits
    from stages.sim.tactile import ContactClassifier

    world = state.world
    missing = ~np.asarray(fired, bool)
    q_from = np.asarray(state.controller.command, float)
    lower, upper = hand_joint_limits().T
    push = normal_push(q_from, state.config.squeeze.depth)
    target = np.clip(q_from + np.where(np.repeat(missing, 4), push, 0.0), lower, upper)
    rows = ramp(q_from, target, max(1, round(REACH_DURATION * state.rate)))
    reach = VisualTactileController(
        np.vstack([q_from, rows]),
        state.T_world_palm,
        None,
        state.kinematics.hand,
        ClosingConfig(settle_steps=20),
    )
    run = run_closing(
        world,
        reach,
        ContactClassifier(config=state.tactile.config),
        max_steps=MAX_CLOSING_STEPS,
        on_step=_logger(state, "reach"),
        table_touch=state.table_touch,
    )
    return {
        "fingers": np.flatnonzero(missing).tolist(),
        "touched": [bool(run.contact[f]) for f in np.flatnonzero(missing)],
        "steps": run.steps,
        "table_touches": list(run.table_touches),
    }


def _record_squeezed(state: EpisodeState) -> None:
    """The joints, the skins' contacts, the weight they hold and the object's motion after the
    squeeze."""
    world, spawned, bodies = state.world, state.spawned, state.bodies
    state.q_final = world.hand_joint_positions()
    state.result["q_after_squeeze"] = state.q_final.tolist()
    squeezed = skin_contact_state(world, bodies)
    pose_squeezed = spawned.pose_world_obj()
    friction, mass = state.friction, state.mass
    state.grip["after_squeeze"] = {
        "skins": int(squeezed.touching.sum()),
        "normal_force_n": squeezed.normal_force.tolist(),
        "margin": grip_margin(squeezed.normal_force, friction, mass),
        "friction_use": squeezed.friction_use(friction),
        "table_load": table_load(world, bodies, mass),
        "object_displacement_m": float(
            np.linalg.norm(pose_squeezed[:3, 3] - state.pose_after[:3, 3])
        ),
        "holdable_weight_mg": holdable_weight_mg(world, spawned, friction, mass),
    }
    state.result["fingertips_in_contact"]["after_squeeze_true"] = int(squeezed.touching.sum())
    state.result["object_tilt_after_squeeze_deg"] = _angle_deg(
        state.pose_before[:3, 2], spawned.pose_world_obj()[:3, 2]
    )


# ----------------------------------------------------------------------------- gate, lift, hold


def gate(state: EpisodeState) -> None:
    """The in-hand classifier h_c on the measured joints, when one is given: below
    ``hc_threshold`` the episode ends ``rejected``."""
    cfg = state.config
    gate_fn = state.hc_gate
    probability = None if gate_fn is None else float(gate_fn(state.q_final.copy()))
    state.result["hc_probability"] = probability
    state.result["hc_threshold"] = cfg.hc_threshold
    if probability is not None and probability < cfg.hc_threshold:
        state.ended = True
        state.result.update(
            status="rejected", success=False, reason=f"h_c {probability:.3f} < {cfg.hc_threshold}"
        )


def lift(state: EpisodeState) -> None:
    """The palm straight up ``lift_height`` along a Cartesian line
    (:func:`stages.robot.lift.plan_lift`) in ``lift_time``, the grip kept; the palm's motion
    and the grip's forces sampled at every physics substep (``lift_dynamics``)."""
    from stages.episode.substep_probe import LiftProbe
    from stages.robot.lift import plan_lift

    world, cfg = state.world, state.config
    # from the arm's commanded configuration: starting from the measured one would step the
    # arm's target by however far the hand's contacts have deflected it (a jolt at the lift's
    # first step)
    lift_plan = plan_lift(world.arm_joint_targets(), cfg.lift_height, state.kinematics)
    state.lift_reachable = bool(lift_plan.reachable[0])
    state.lift_waypoints = lift_plan.q_arm[0]
    if lift_plan.height[0] > 0:  # as high as the arm reaches
        probe = LiftProbe(world, state.bodies)
        world.add_substep_hook(probe)
        rows = along_waypoints(state.lift_path, max(1, round(cfg.lift_time * state.rate)))
        for q_arm, q_next in with_next(rows):
            state.raw = state.tick("lift", state.grip_command(), q_arm, q_next)
        world.remove_substep_hook(probe)
        state.result["lift_dynamics"] = probe.record()
    state.grip["after_lift"] = {"skins": int(sum(skin_contacts(world, state.bodies)))}


def hold(state: EpisodeState) -> None:
    """``hold_time`` at the top of the lift, the grip kept."""
    top = state.lift_path[-1]
    for _ in range(round(state.config.hold_time * state.rate)):
        state.raw = state.tick("hold", state.grip_command(), top, top)
    state.grip["after_hold"] = {"skins": int(sum(skin_contacts(state.world, state.bodies)))}


def judge(state: EpisodeState) -> None:
    """Success: the lift was reachable, the object's lowest point is ``success_height`` above
    the table and the robot still touches it (:func:`stages.episode.judge.judge_lift`)."""
    world, spawned, cfg = state.world, state.spawned, state.config
    reachable = state.lift_reachable
    lowest = float(spawned.bounds_world()[0, 2] - world.config.table.top_z)
    held = touching(world, state.bodies)
    status, success = judge_lift(reachable, lowest, held, cfg.success_height)
    state.result["lift"] = {"reachable": reachable, "lowest_point_m": lowest, "touching": held}
    state.result.update(status=status, success=success)


def snapshot_lifted(state: EpisodeState) -> None:
    """The ``lifted`` picture, when asked for: the hand and the object after the hold."""
    if "lifted" not in state.config.snapshots:
        return
    from stages.episode.pictures import snapshot
    from stages.robot.description import PALM_LINK

    palm_now = state.world.link_pose(PALM_LINK).position
    aim = 0.5 * (state.spawned.pose_world_obj()[:3, 3] + palm_now)
    state.pictures["lifted"] = snapshot(state.world, aim)
