"""``vtgrasp execute``: run a planned grasp in simulation (paper §IV-C, §V-D) and record it.

Reads the run folder's ``scene.json``, ``preshape.json`` and ``contact.json``
(:mod:`stages.io.run_files`) and

1. rebuilds the scene exactly as ``vtgrasp scene`` did (same world, object, yaw, settling with
   the arm straight up) and checks the settled pose against ``scene.json``'s truth; an optional
   ``object_offset`` then moves the object (pose-error experiments);
2. puts the robot at the first waypoint of ``arm_path`` with the hand at the preshape and
   follows the path (ramped) to the preshape; tares the BioTacs;
3. closes the hand with the chosen controller (:mod:`stages.control`): ``ours`` (pi, Eq. 6, on
   equal-duration toppra trajectories), ``b1`` (constant velocity, stall stop), ``b2`` (the
   same, tactile stop), ``b5`` (the plan open loop);
4. squeezes (+0.7 / +0.5 rad heuristic), evaluates the optional in-contact gate h_c on the
   measured joints (rejects below ``hc_threshold``), lifts 15 cm and holds 1 s; success when the
   object's lowest point is >= 5 cm above the table and it still touches the hand (Lu's rule).

Writes ``episode.h5`` (:mod:`stages.io.episode`), ``outcome.json`` (schema
:data:`OUTCOME_SCHEMA`), ``grasp.png`` (the hand on the object at the end of closing) and
``tactile.png`` (tared P_DC of the four tips over time, with the classifier threshold). A plan
that cannot be executed (preshape or contact status not usable) gives outcome status
``not_executed``, written, without an exception.

``outcome.json`` keys: ``status`` (``lifted`` / ``dropped`` / ``rejected`` / ``not_executed`` /
``lift_unreachable``), ``success``, ``reason``, ``controller``, ``config`` (the resolved config;
a rerun with the same one returns the stored outcome unless ``force``), ``scene_check``
(settled-pose error vs scene.json, m / deg), ``closing`` (steps, seconds, finger states,
classifier fire steps, planned K and duration, gradient steps), ``fingertips_in_contact``
(after closing: ``tactile`` count and flags from the classifier, ``true`` count and flags from
PyBullet contacts of the BioTac skin links with the object; ``after_squeeze_true``),
``object_tilt_deg`` (angle between the object's z axis before and after closing), ``tilted``
(> ``tilt_threshold_deg``), ``fell`` (> ``fell_threshold_deg``), ``object_displacement_m``
(object origin moved during closing), ``hc_probability`` (null when no gate), ``lift``
(reachable, lowest point above the table m, touching), ``timing`` (s).
"""

from __future__ import annotations

import io
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stages.control.baselines import VelocityClosingConfig
from stages.control.closing import ClosingConfig
from stages.control.squeeze import SqueezeConfig
from stages.errors import InputError
from stages.io.atomic import write_bytes
from stages.io.episode import EPISODE_FILE, EpisodeLog, write_episode
from stages.io.run_files import read_contact, read_preshape, read_scene, write_json_file
from stages.planning.sdf import SignedDistance
from stages.planning.trajectory import FingerLimits
from stages.robot.lift import LIFT_HEIGHT, plan_lift, smoothstep_along

log = logging.getLogger(__name__)

OUTCOME_SCHEMA = "vtgrasp.outcome/1"
OUTCOME_FILE = "outcome.json"
CONTROLLERS = ("ours", "b1", "b2", "b5")
USABLE_PRESHAPE = ("ok",)
USABLE_CONTACT = ("converged", "stalled")
"""Contact-solver statuses whose ``q_target`` is executed (stalled: the best iterate found)."""


@dataclass
class ExecuteConfig:
    """One execution of a run folder's plan."""

    run: Path
    """Run folder with scene.json, preshape.json, contact.json; outputs go here."""
    controller: str = "ours"
    """``ours`` (pi, Eq. 6), ``b1``, ``b2`` or ``b5`` (paper §V-B)."""
    seed: int = 0
    """Seeds the BioTac noise (and the lift IK restarts)."""
    hc_threshold: float = 0.5
    """Lift only if h_c(q) >= this (when a gate is given)."""
    lift_height: float = LIFT_HEIGHT
    """m, straight up (paper §V-D)."""
    lift_time: float = 1.5
    hold_time: float = 1.0
    success_height: float = 0.05
    """m; success if the object's lowest point is this far above the table after the hold."""
    tilt_threshold_deg: float = 10.0
    fell_threshold_deg: float = 45.0
    """An object tilted more than this during closing counts as knocked over."""
    object_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """m, world; moves the settled object before execution (the plan does not know)."""
    limits: FingerLimits = field(default_factory=FingerLimits)
    closing: ClosingConfig = field(default_factory=ClosingConfig)
    velocity_closing: VelocityClosingConfig = field(default_factory=VelocityClosingConfig)
    squeeze: SqueezeConfig = field(default_factory=SqueezeConfig)
    arm_speed: float = 0.5
    """rad/s, mean speed of the fastest arm joint along ``arm_path``."""
    arm_settle_time: float = 0.3
    """s held at the preshape before taring."""
    tare_samples: int = 20
    """P_DC samples (100 Hz) averaged for the tare before closing."""
    settle_time: float = 3.0
    """Most simulated seconds for the object to come to rest (as vtgrasp scene)."""
    sdf: SignedDistance | None = None
    """SDF^ for pi's gradient step (the CLI passes PointSDF); None skips that step."""
    sdf_name: str | None = None
    """How ``sdf`` was made (recorded, compared for the skip), e.g. ``true-mesh``."""
    hc_gate: Callable[[np.ndarray], float] | None = None
    """h_c: measured hand joints (16,) rad after the squeeze -> success probability; None
    skips the gate (recorded as null)."""
    hc_name: str | None = None
    pictures: bool = True
    """Write grasp.png and tactile.png."""
    force: bool = False
    """Run even if outcome.json exists for the same config."""

    def validate(self) -> ExecuteConfig:
        from stages.control.squeeze import SQUEEZE_MODES

        if self.squeeze.mode not in SQUEEZE_MODES:
            raise InputError(
                f"--squeeze must be one of {', '.join(SQUEEZE_MODES)}, got {self.squeeze.mode!r}"
            )
        if self.controller not in CONTROLLERS:
            raise InputError(f"unknown controller {self.controller!r}; one of {CONTROLLERS}")
        if not 0.0 <= self.hc_threshold <= 1.0:
            raise InputError(f"hc threshold must be in [0, 1], got {self.hc_threshold}")
        offset = np.asarray(self.object_offset, float)
        if offset.shape != (3,) or not np.isfinite(offset).all():
            raise InputError(f"object offset must be 3 finite numbers, got {self.object_offset}")
        if not (self.lift_height >= 0 and self.lift_time > 0 and self.hold_time >= 0):
            raise InputError("lift height, lift and hold times must be non-negative")
        self.limits.validate()
        return self

    def record(self) -> dict[str, Any]:
        """The JSON-ready config that identifies an outcome (callables by name only)."""
        out = {}
        for f in fields(self):
            if f.name in ("run", "force", "sdf", "hc_gate"):
                continue
            value = getattr(self, f.name)
            value = asdict(value) if is_dataclass(value) else value
            out[f.name] = list(value) if isinstance(value, tuple) else value
        out["sdf"] = self.sdf_name if self.sdf is not None else None
        out["hc_gate"] = (self.hc_name or "callable") if self.hc_gate is not None else None
        out.pop("sdf_name")
        out.pop("hc_name")
        return json.loads(json.dumps(out))


# ------------------------------------------------------------------------------------ helpers


def _plan(run: Path) -> tuple[dict, dict, dict]:
    return read_scene(run), read_preshape(run), read_contact(run)


def _array(record: dict, key: str, shape: tuple, path: str) -> np.ndarray:
    if key not in record:
        raise InputError(f"{path}: missing {key!r}")
    try:
        value = np.asarray(record[key], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{path}: {key!r} is not numeric") from None
    if (shape[0] == -1 and (value.ndim != 2 or value.shape[1] != shape[1] or len(value) == 0)) or (
        shape[0] != -1 and value.shape != shape
    ):
        raise InputError(f"{path}: {key!r} has shape {value.shape}, expected {shape}")
    if not np.isfinite(value).all():
        raise InputError(f"{path}: {key!r} is not finite")
    return value


def _not_usable(preshape: dict, contact: dict) -> str | None:
    if preshape.get("status") not in USABLE_PRESHAPE:
        return f"preshape status {preshape.get('status')!r}"
    if contact.get("status") not in USABLE_CONTACT:
        return f"contact status {contact.get('status')!r}"
    return None


def _pose7(spawned) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = spawned.pose_world_obj()
    return np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat()])


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))
    return math.degrees(math.acos(c))


def _true_tip_contacts(world, bodies) -> list[bool]:
    import pybullet as p

    from stages.robot.description import SKIN_LINKS

    return [
        any(
            p.getContactPoints(
                world.robot, body, linkIndexA=world.link_index[skin], physicsClientId=world.client
            )
            for body in bodies
        )
        for skin in SKIN_LINKS
    ]


def _touching(world, bodies) -> bool:
    import pybullet as p

    return any(p.getContactPoints(world.robot, b, physicsClientId=world.client) for b in bodies)


def _arm_schedule(path: np.ndarray, speed: float, rate_hz: float) -> np.ndarray:
    """(S, 7) arm commands along the piecewise-linear ``path`` (K, 7): smoothstep in the
    path's arc length (max-joint metric), mean speed ``speed`` rad/s."""
    seg = np.abs(np.diff(path, axis=0)).max(axis=1) if len(path) > 1 else np.zeros(0)
    total = float(seg.sum())
    if total < 1e-9:
        return path[-1:].copy()
    steps = max(2, round(total / speed * rate_hz))
    s = np.arange(1, steps + 1) / steps
    s = total * s * s * (3 - 2 * s)
    knots = np.concatenate([[0.0], np.cumsum(seg)])
    return np.stack([np.interp(s, knots, path[:, j]) for j in range(7)], axis=1)


def _snapshot(world, aim: np.ndarray) -> np.ndarray:
    """(240, 640, 3) uint8: two views of the grasp region around ``aim`` (3,) world."""
    from stages.sim.camera import CameraConfig, look_at, render

    views = []
    for eye in ((0.22, 0.22, 0.12), (0.22, -0.22, 0.12)):
        T = look_at(aim + np.array(eye), aim)
        config = CameraConfig(
            width=320, height=240, T_world_camera=tuple(map(tuple, T)), noise=False
        )
        views.append(render(world.client, config).rgb)
    return np.concatenate(views, axis=1)


def _png(array: np.ndarray) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format="PNG")
    return buffer.getvalue()


def _tactile_png(arrays: dict, pascal_per_count: float, threshold_counts: int, title: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stages.control.base import FINGER_NAMES
    from stages.io.episode import PHASES

    t, pa = arrays["t"], arrays["pdc_tared"] * pascal_per_count
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=100)
    for f, name in enumerate(FINGER_NAMES):
        (line,) = ax.plot(t, pa[:, f], lw=1.0, label=name)
        fired = np.flatnonzero(arrays["contact"][:, f])
        if fired.size:
            ax.axvline(t[fired[0]], color=line.get_color(), ls=":", lw=0.8)
    ax.axhline(
        threshold_counts * pascal_per_count,
        color="k",
        ls="--",
        lw=0.8,
        label=f"p_c = {threshold_counts * pascal_per_count:.0f} Pa",
    )
    phases = arrays["phase"]
    for i in np.flatnonzero(np.diff(phases)) + 1:
        ax.axvline(t[i], color="0.7", lw=0.6)
        ax.text(t[i], ax.get_ylim()[1], PHASES[phases[i]], fontsize=7, va="top", color="0.4")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tared P_DC [Pa]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def _make_controller(cfg: ExecuteConfig, q_pre, q_target, T_world_palm, kinematics):
    from stages.control.baselines import OpenLoopController, VelocityClosingController
    from stages.control.closing import VisualTactileController
    from stages.planning.trajectory import plan_finger_trajectories

    if cfg.controller in ("b1", "b2"):
        stop = "stall" if cfg.controller == "b1" else "tactile"
        return VelocityClosingController(q_pre, q_target, stop, cfg.velocity_closing), None
    plan = plan_finger_trajectories(q_pre, q_target, cfg.limits)
    if cfg.controller == "b5":
        return OpenLoopController(plan.waypoints, cfg.closing.settle_steps), plan
    return VisualTactileController(
        plan.waypoints, T_world_palm, cfg.sdf, kinematics, cfg.closing
    ), plan


# ------------------------------------------------------------------------------------ stage


def run(config: ExecuteConfig) -> dict[str, Any]:
    """Execute the run folder's plan; returns the outcome (also written to outcome.json)."""
    cfg = config.validate()
    run_dir = Path(cfg.run)
    scene, preshape, contact = _plan(run_dir)
    config_record = cfg.record()
    outcome_path = run_dir / OUTCOME_FILE
    if outcome_path.is_file() and not cfg.force:
        try:
            existing = json.loads(outcome_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            existing = None
        if (
            isinstance(existing, dict)
            and existing.get("schema") == OUTCOME_SCHEMA
            and existing.get("config") == config_record
        ):
            log.info("outcome exists for this config: %s", outcome_path)
            return existing
    outcome: dict[str, Any] = {
        "status": None,
        "success": False,
        "reason": None,
        "controller": cfg.controller,
        "seed": cfg.seed,
        "object": scene.get("object"),
        "config": config_record,
    }
    reason = _not_usable(preshape, contact)
    if reason is not None:
        outcome.update(status="not_executed", reason=reason)
        write_json_file(outcome_path, OUTCOME_SCHEMA, outcome)
        return {"schema": OUTCOME_SCHEMA, **outcome}
    outcome.update(_execute(cfg, run_dir, scene, preshape, contact))
    write_json_file(outcome_path, OUTCOME_SCHEMA, outcome)
    log.info("%s %s: %s", run_dir, cfg.controller, outcome["status"])
    return {"schema": OUTCOME_SCHEMA, **outcome}


def _execute(
    cfg: ExecuteConfig, run_dir: Path, scene: dict, preshape: dict, contact: dict
) -> dict[str, Any]:
    from stages.control.loop import run_closing
    from stages.control.squeeze import squeeze_ramp
    from stages.objects.registry import get_object
    from stages.robot.description import PALM_LINK
    from stages.robot.kinematics import RobotKinematics
    from stages.sim.tactile import ContactClassifier
    from stages.sim.world import World

    t_start = time.perf_counter()
    timing: dict[str, float] = {}
    pre_path, con_path = str(run_dir / "preshape.json"), str(run_dir / "contact.json")
    q_pre = _array(preshape, "q_hand", (16,), pre_path)
    arm_path = _array(preshape, "arm_path", (-1, 7), pre_path)
    q_target = _array(contact, "q_target", (16,), con_path)
    try:
        obj = scene["object"]
        model = get_object(obj["set"], obj["name"])
        yaw = math.radians(float(obj.get("yaw_deg", 0.0)))
        T_truth = np.asarray(scene["truth"]["T_world_object"], float)
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(f"{run_dir / 'scene.json'}: malformed object or truth ({err})") from None
    result: dict[str, Any] = {}
    episode = EpisodeLog()
    kin = RobotKinematics()
    with World(robot="full", seed=cfg.seed) as world:
        sim, c = world.config, world.client
        rate = sim.control_rate_hz
        dt = 1.0 / rate
        # 1. the scene, as vtgrasp scene built it
        world.reset_joints(q_hand=None, q_arm=np.zeros(7))
        spawned = model.spawn(c, model.resting_position(sim.object_xy, sim.table.top_z), yaw)
        world.settle(spawned.body_id, max_time=cfg.settle_time)
        T_settled = spawned.pose_world_obj()
        R_err = T_truth[:3, :3].T @ T_settled[:3, :3]
        rot_err = math.degrees(math.acos(float(np.clip((np.trace(R_err) - 1) / 2, -1, 1))))
        result["scene_check"] = {
            "position_error_m": float(np.linalg.norm(T_settled[:3, 3] - T_truth[:3, 3])),
            "rotation_error_deg": rot_err,
        }
        if result["scene_check"]["position_error_m"] > 1e-3 or rot_err > 0.5:
            log.warning("settled object differs from scene.json's truth: %s", result["scene_check"])
        offset = np.asarray(cfg.object_offset, float)
        if np.any(offset != 0):
            T_moved = T_settled.copy()
            T_moved[:3, 3] += offset
            spawned.reset_pose(T_moved)
            world.settle(spawned.body_id, max_time=cfg.settle_time)
        bodies = list(spawned.body_ids)

        def tick(phase: str, q_hand_cmd, q_arm_cmd=None, raw=None, contact_flags=None):
            if raw is None:
                world.command(q_hand_cmd, q_arm_cmd)
                raw = world.control_step()
            episode.append(
                world.time,
                phase,
                q_hand_cmd,
                world.hand_joint_positions(),
                world.arm_joint_positions(),
                raw,
                np.zeros(4, bool) if contact_flags is None else contact_flags,
                _pose7(spawned),
            )
            return raw

        # 2. the arm along its path, the hand at the preshape
        t0 = time.perf_counter()
        world.reset_joints(q_pre, arm_path[0])
        start_touch = _touching(world, bodies)
        for q_arm in _arm_schedule(arm_path, cfg.arm_speed, rate):
            tick("approach", q_pre, q_arm)
        for _ in range(round(cfg.arm_settle_time * rate)):
            tick("approach", q_pre, arm_path[-1])
        samples = [tick("tare", q_pre, arm_path[-1]) for _ in range(cfg.tare_samples)]
        world.tactile.set_tare(np.asarray(samples))
        T_world_palm = world.link_pose(PALM_LINK).matrix()
        if "T_world_palm" in preshape:
            T_plan = np.asarray(preshape["T_world_palm"], float)
            result["palm_error_m"] = float(np.linalg.norm(T_world_palm[:3, 3] - T_plan[:3, 3]))
        result["touching_before_closing"] = bool(start_touch or _touching(world, bodies))
        timing["approach"] = time.perf_counter() - t0

        # 3. close
        t0 = time.perf_counter()
        controller, plan = _make_controller(cfg, q_pre, q_target, T_world_palm, kin.hand)
        classifier = ContactClassifier(config=world.tactile.config)
        pose_before = spawned.pose_world_obj()
        closing = run_closing(
            world,
            controller,
            classifier,
            max_steps=2000,
            on_step=lambda cmd, q, raw, flags: tick("close", cmd, raw=raw, contact_flags=flags),
        )
        pose_after = spawned.pose_world_obj()
        true_tips = _true_tip_contacts(world, bodies)
        tilt = _angle_deg(pose_before[:3, 2], pose_after[:3, 2])
        result["closing"] = {
            "steps": closing.steps,
            "duration_s": closing.steps * dt,
            "finger_states": closing.states,
            "contact_step": closing.contact_step.tolist(),
            "planned_steps": None if plan is None else plan.steps,
            "planned_duration_s": None if plan is None else plan.duration,
            "gradient_steps": getattr(controller, "gradient_steps", []),
            "compute_time_mean_s": float(closing.compute_time.mean()),
            "compute_time_max_s": float(closing.compute_time.max()),
        }
        result["fingertips_in_contact"] = {
            "tactile": int(closing.contact.sum()),
            "tactile_fingers": closing.contact.tolist(),
            "true": int(sum(true_tips)),
            "true_fingers": true_tips,
        }
        result["object_tilt_deg"] = tilt
        result["tilted"] = tilt > cfg.tilt_threshold_deg
        result["fell"] = tilt > cfg.fell_threshold_deg
        result["object_displacement_m"] = float(
            np.linalg.norm(pose_after[:3, 3] - pose_before[:3, 3])
        )
        aim = 0.5 * (pose_after[:3, 3] + T_world_palm[:3, 3])
        grasp_picture = _snapshot(world, aim) if cfg.pictures else None
        timing["close"] = time.perf_counter() - t0

        # 4. squeeze, gate, lift, hold
        t0 = time.perf_counter()
        q_closed = controller.command.copy()
        ramp = squeeze_ramp(q_closed, rate, cfg.squeeze)
        for q_cmd in ramp:
            tick("squeeze", q_cmd, raw=None)
        q_squeezed = ramp[-1]
        for _ in range(round(cfg.squeeze.hold * rate)):
            tick("squeeze", q_squeezed)
        q_measured = world.hand_joint_positions()
        result["q_after_squeeze"] = q_measured.tolist()
        result["fingertips_in_contact"]["after_squeeze_true"] = int(
            sum(_true_tip_contacts(world, bodies))
        )
        result["object_tilt_after_squeeze_deg"] = _angle_deg(
            pose_before[:3, 2], spawned.pose_world_obj()[:3, 2]
        )
        probability = None
        if cfg.hc_gate is not None:
            probability = float(cfg.hc_gate(q_measured.copy()))
        result["hc_probability"] = probability
        result["hc_threshold"] = cfg.hc_threshold
        if probability is not None and probability < cfg.hc_threshold:
            result.update(
                status="rejected",
                success=False,
                reason=f"h_c {probability:.3f} < {cfg.hc_threshold}",
            )
        else:
            # the palm straight up along a Cartesian line from the measured configuration
            lift_plan = plan_lift(world.arm_joint_positions(), cfg.lift_height, kin)
            reachable = bool(lift_plan.reachable[0])
            lift_path = lift_plan.q_arm[0]
            if lift_plan.height[0] > 0:  # as high as the arm reaches
                for q_arm in smoothstep_along(lift_path, max(1, round(cfg.lift_time * rate))):
                    tick("lift", q_squeezed, q_arm)
            for _ in range(round(cfg.hold_time * rate)):
                tick("hold", q_squeezed, lift_path[-1])
            lowest = float(spawned.bounds_world()[0, 2] - sim.table.top_z)
            touching = _touching(world, bodies)
            success = reachable and lowest >= cfg.success_height and touching
            result["lift"] = {
                "reachable": reachable,
                "lowest_point_m": lowest,
                "touching": touching,
            }
            status = "lifted" if success else ("dropped" if reachable else "lift_unreachable")
            result.update(status=status, success=bool(success))
        timing["squeeze_lift"] = time.perf_counter() - t0
        final_pose = spawned.pose_world_obj()
        result["object_final_position"] = final_pose[:3, 3].tolist()
        tare = world.tactile.tare_counts.copy()
        biotac = world.tactile.config

    arrays = episode.arrays(tare)
    write_episode(
        run_dir / EPISODE_FILE,
        arrays,
        {
            "controller": cfg.controller,
            "seed": cfg.seed,
            "tare_counts": tare,
            "threshold_counts": biotac.threshold_counts,
            "pascal_per_count": biotac.pascal_per_count,
            "control_rate_hz": rate,
        },
    )
    files = [EPISODE_FILE]
    if cfg.pictures:
        write_bytes(run_dir / "grasp.png", _png(grasp_picture))
        tips = result["fingertips_in_contact"]["tactile"]
        title = (
            f"{scene['object'].get('name')} / {cfg.controller}: {result['status']}, "
            f"tips in contact (tactile) {tips}"
        )
        write_bytes(
            run_dir / "tactile.png",
            _tactile_png(arrays, biotac.pascal_per_count, biotac.threshold_counts, title),
        )
        files += ["grasp.png", "tactile.png"]
    result["files"] = files
    timing["total"] = time.perf_counter() - t_start
    result["timing"] = timing
    return result
