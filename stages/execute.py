"""``vtgrasp execute``: run a planned grasp in simulation (paper §IV-C, §V-D) and record it.

Reads the run folder's ``scene.json``, ``preshape.json`` and ``contact.json``
(:mod:`stages.io.run_files`), rebuilds the scene exactly as ``vtgrasp scene`` did
(:func:`stages.episode.scene.rebuild_scene`, checked against ``scene.json``'s truth; an optional
``object_offset`` then moves the object for pose-error experiments), builds what the controller
needs (SDF^ from the plan's source when the controller uses it, the h_c gate when it is on) and
runs the one episode engine (:func:`stages.episode.engine.run_episode`): approach along
``arm_path``, tare, close with the named controller (:data:`stages.control.registry.
CONTROLLERS`: ``ours`` pi of Eq. 6, ``b1``, ``b2``, ``b5``), squeeze (by default every
fingertip 2 cm along its pad normal; ``joints``: the paper's +0.7 / +0.5 rad), the optional
h_c gate, lift 15 cm, hold 1 s, judge (Lu's rule). ``regrasp > 0`` replans and retries after an
h_c rejection (:mod:`stages.regrasp`).

Writes ``episode.h5`` (:mod:`stages.io.episode`), ``outcome.json`` (schema
:data:`OUTCOME_SCHEMA`), ``grasp.png`` (the hand on the object at the end of closing; below it,
after the lift and hold), ``tactile.png`` (tared P_DC of the four tips over time) and
``episode.png`` (:mod:`stages.show`'s figure of the whole run), each with a manifest. A plan
that cannot be executed (preshape or contact status not usable) gives outcome status
``not_executed``, written, without an exception.

``outcome.json`` keys: ``status`` (``lifted`` / ``dropped`` / ``rejected`` / ``not_executed`` /
``lift_unreachable`` / ``approach_contact``), ``success``, ``reason``, ``lost_in`` (the phase
that lost the object, :func:`stages.episode.engine.lost_in`), ``approach_contact`` (the first
approach step at which the robot touched the object, and the links), ``grip``
(:mod:`stages.episode.grip`: after closing the skins on the object, their normal forces, the
links touching it, the table load (:func:`stages.episode.grip.table_load`) and each
planned-to-actual contact distance mm; after the squeeze the skins, forces, grip margin, table
load and the object's displacement; the skins after lift and hold),
``controller``, ``config`` (the resolved config,
the sha256 of the three input files and the physics: a rerun with the same key returns the
stored outcome unless ``force``), ``physics`` (the resolved :class:`stages.sim.config.
SimConfig`), ``scene_check`` (settled-pose error vs scene.json, m / deg), ``closing`` (steps,
seconds, finger states, classifier fire steps, planned K and duration, gradient steps),
``fingertips_in_contact`` (after closing: ``tactile`` count and flags from the classifier,
``true`` count and flags from PyBullet contacts of the BioTac skin links with the object;
``after_squeeze_true``), ``object_tilt_deg`` (angle between the object's z axis before and
after closing), ``tilted`` (> ``tilt_threshold_deg``), ``fell`` (> ``fell_threshold_deg``),
``object_displacement_m`` (object origin moved during closing), ``hc_probability`` (null when
no gate), ``lift`` (reachable, lowest point above the table m, touching), ``timing`` (s).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from stages.control.registry import CONTROLLERS
from stages.control.squeeze import SqueezeConfig
from stages.control.squeezes import SQUEEZE_MODES, SQUEEZES
from stages.episode.config import EpisodeConfig
from stages.errors import InputError

__all__ = [
    "CONTROLLERS",
    "OUTCOME_FILE",
    "OUTCOME_SCHEMA",
    "SDF_CHOICES",
    "SQUEEZES",
    "SQUEEZE_MODES",
    "EpisodeConfig",
    "ExecuteConfig",
    "SqueezeConfig",
    "execute_once",
    "run",
]

log = logging.getLogger(__name__)

OUTCOME_SCHEMA = "vtgrasp.outcome/1"
OUTCOME_FILE = "outcome.json"
USABLE_PRESHAPE = ("ok",)
USABLE_CONTACT = ("converged", "stalled")
"""Contact-solver statuses whose ``q_target`` is executed (stalled: the best iterate found)."""
SDF_CHOICES = ("plan", "pointsdf", "visible-mesh", "true-mesh", "none")
"""SDF^ of a controller that uses one: ``plan`` is the source ``contact.json`` was planned on."""
INPUT_FILES = ("scene.json", "preshape.json", "contact.json")


@dataclass(frozen=True)
class ExecuteConfig:
    """One execution of a run folder's plan: names, numbers and paths only."""

    run: Path
    """Run folder with scene.json, preshape.json, contact.json; outputs go here."""
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    """Controller, squeeze, h_c threshold, lift and hold (:class:`EpisodeConfig`)."""
    seed: int = 0
    """Seeds the BioTac noise (and the lift IK restarts)."""
    sdf: str = "plan"
    """SDF^ of a controller that uses one (:data:`SDF_CHOICES`; ``none``: no gradient step)."""
    models: Path | None = None
    """Learned models folder (PointSDF, h_c); None: the shipped checkpoints."""
    hc: bool | None = None
    """Gate the lift with h_c; None: the controller's default (on for ours)."""
    object_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """m, world; moves the settled object before execution (the plan does not know)."""
    physics: Path | None = None
    """Physics config file (TOML / YAML, :func:`stages.sim.config.load_sim_config`); None:
    the defaults."""
    regrasp: int = 0
    """After an h_c rejection, replan and retry up to this many times."""
    pictures: bool = True
    """Write grasp.png (the hand at the end of closing, above it after the lift and hold),
    tactile.png and episode.png."""
    force: bool = False
    """Run even if outcome.json exists for the same config and inputs."""

    @property
    def controller(self) -> str:
        return self.episode.controller

    def validate(self) -> ExecuteConfig:
        self.episode.validate()
        if self.sdf not in SDF_CHOICES:
            raise InputError(f"sdf must be one of {', '.join(SDF_CHOICES)}, got {self.sdf!r}")
        offset = np.asarray(self.object_offset, float)
        if offset.shape != (3,) or not np.isfinite(offset).all():
            raise InputError(f"object_offset must be 3 finite numbers, got {self.object_offset}")
        if self.regrasp < 0:
            raise InputError(f"--regrasp must be 0 or more, got {self.regrasp}")
        if self.models is not None and not Path(self.models).is_dir():
            raise InputError(f"models folder not found: {self.models}")
        return self

    def gate_on(self) -> bool:
        """Whether h_c gates the lift (the controller's default unless ``hc`` says)."""
        from stages.control.registry import get_controller

        return get_controller(self.controller).hc_default if self.hc is None else self.hc


def _record(value: Any) -> Any:
    """JSON-ready copy (tuples -> lists, paths -> strings)."""
    return json.loads(json.dumps(value, default=str))


def outcome_key(cfg: ExecuteConfig, run_dir: Path, physics: dict) -> dict[str, Any]:
    """What identifies an outcome: the config (without the folder and ``force``), the sha256
    of each input file and the physics."""
    from stages.io.manifest import sha256_file

    config = {k: v for k, v in asdict(cfg).items() if k not in ("run", "force")}
    config["inputs"] = {
        name: sha256_file(run_dir / name) for name in INPUT_FILES if (run_dir / name).is_file()
    }
    config["physics"] = physics
    return _record(config)


# ------------------------------------------------------------------------------------ helpers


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


def _stored_outcome(path: Path, key: dict) -> dict | None:
    if not path.is_file():
        return None
    try:
        existing = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    if (
        isinstance(existing, dict)
        and existing.get("schema") == OUTCOME_SCHEMA
        and existing.get("config") == key
    ):
        from stages.io.records import record_problem

        problem = record_problem(existing, OUTCOME_SCHEMA)
        if problem is None:
            return existing
        log.warning("%s is invalid (%s): executing again", path, problem)
    return None


def _controller_sdf(cfg: ExecuteConfig, run_dir: Path, scene: dict, contact: dict):
    """SDF^ for a controller that needs one, or for the ``balanced`` grip's normals (which every
    controller's episode gets: the grip is the same for all): ``(field or None, source name or
    None)``."""
    from stages.control.registry import get_controller

    if not (get_controller(cfg.controller).needs_sdf or cfg.episode.squeeze.needs_sdf):
        return None, None
    source = contact.get("sdf", "none") if cfg.sdf == "plan" else cfg.sdf
    if source in (None, "none"):
        return None, None
    from stages.planning.sdf_sources import controller_sdf

    field_, _ = controller_sdf(source, contact, scene, run_dir, cfg.models, cfg.seed)
    return field_, source


# ------------------------------------------------------------------------------------ stage


def run(config: ExecuteConfig) -> dict[str, Any]:
    """Execute the run folder's plan; returns the outcome (also written to outcome.json).

    With ``regrasp`` > 0, a rejected first attempt is followed by new attempts
    (:func:`stages.regrasp.regrasp`); the first attempt's outcome is returned with the
    attempts listed under ``regrasp``.
    """
    cfg = config.validate()
    outcome = execute_once(cfg)
    if cfg.regrasp and outcome["status"] == "rejected":
        from stages.regrasp import regrasp

        outcome = {**outcome, "regrasp": regrasp(cfg, outcome)}
    return outcome


def execute_once(cfg: ExecuteConfig) -> dict[str, Any]:
    """One attempt on ``cfg.run`` (no regrasp); the folder's outcome is locked meanwhile (a
    second ``execute`` on it is refused with the pid)."""
    from stages.io.lock import ArtifactLock
    from stages.io.run_files import read_scene

    read_scene(cfg.run)  # a missing or foreign folder: one line, before anything is written
    with ArtifactLock(Path(cfg.run) / OUTCOME_FILE, what=f"run folder {cfg.run}"):
        return _execute_once(cfg)


def _execute_once(cfg: ExecuteConfig) -> dict[str, Any]:
    from stages.io.lineage import check_plans
    from stages.io.run_files import read_contact, read_preshape, read_scene, write_json_file
    from stages.objects.checks import check_physics
    from stages.sim.config import load_sim_config

    t_read = time.perf_counter()  # the stage's own time: from reading its inputs (as the planners)
    run_dir = Path(cfg.run)
    scene, preshape, contact = read_scene(run_dir), read_preshape(run_dir), read_contact(run_dir)
    check_plans(run_dir)  # the plans were made from this scene (a stale one: one line, exit 2)
    sim = load_sim_config(cfg.physics)
    check_physics(sim, scene["object"]["set"], cfg.physics)
    physics = sim.record()
    key = outcome_key(cfg, run_dir, physics)
    outcome_path = run_dir / OUTCOME_FILE
    if not cfg.force and (existing := _stored_outcome(outcome_path, key)) is not None:
        log.info("outcome exists for this config and these inputs: %s", outcome_path)
        return existing
    outcome: dict[str, Any] = {
        "status": None,
        "success": False,
        "reason": None,
        "controller": cfg.controller,
        "seed": cfg.seed,
        "object": scene.get("object"),
        "config": key,
        "physics": physics,
    }
    reason = _not_usable(preshape, contact)
    if reason is not None:
        outcome.update(status="not_executed", reason=reason)
    else:
        outcome.update(_execute(cfg, sim, run_dir, scene, preshape, contact, t_read))
    write_json_file(outcome_path, OUTCOME_SCHEMA, outcome)
    from stages.show import SHOW_FILE

    if SHOW_FILE in outcome.get("files", []):
        from stages import show

        show.run(show.ShowConfig(run=run_dir, out=run_dir / SHOW_FILE))
    _write_manifests(cfg, run_dir, outcome, physics)
    log.info("%s %s: %s", run_dir, cfg.controller, outcome["status"])
    return {"schema": OUTCOME_SCHEMA, **outcome}


def _write_manifests(cfg: ExecuteConfig, run_dir: Path, outcome: dict, physics: dict) -> None:
    from stages.io.manifest import write_manifest

    inputs = {Path(n).stem: run_dir / n for n in INPUT_FILES if (run_dir / n).is_file()}
    for name in [OUTCOME_FILE, *outcome.get("files", [])]:
        write_manifest(run_dir / name, "execute", cfg, inputs, seed=cfg.seed, physics=physics)


def _perceived_box(scene: dict) -> dict:
    """The perceived object's centre (3,) m world and box volume m^3 from ``scene.json``'s
    ``perception`` (``T_world_object``, ``size``), as :class:`EpisodePlan` fields (empty when
    not finite)."""
    perception = scene.get("perception") or {}
    try:
        centre = np.asarray(perception["T_world_object"], float)[:3, 3]
        volume = float(np.prod(np.asarray(perception["size"], float)))
    except (KeyError, TypeError, ValueError, IndexError):
        return {}
    if not (np.isfinite(centre).all() and np.isfinite(volume) and volume > 0):
        return {}
    return {"perceived_centre": centre, "perceived_volume": volume}


def _table_height(scene: dict, preshape: dict) -> float | None:
    """m, the perceived table plane's height (``scene.json``'s ``perception.table_plane``
    (a, b, c, d), unit normal up) under the planned palm; None when the scene has no plane or
    the preshape no palm pose."""
    plane = (scene.get("perception") or {}).get("table_plane")
    palm = preshape.get("T_world_palm")
    try:
        a, b, c, d = (float(v) for v in plane)
        x, y = float(palm[0][3]), float(palm[1][3])
    except (TypeError, ValueError, IndexError):
        return None
    if not (np.isfinite([a, b, c, d, x, y]).all() and c > 0.5):
        return None
    return -(a * x + b * y + d) / c


def _episode_plan(run_dir: Path, scene: dict, preshape: dict, contact: dict):
    """The :class:`~stages.episode.engine.EpisodePlan` of the run folder's plans (InputError,
    one line, for a missing or malformed array)."""
    from stages.episode.engine import EpisodePlan

    pre_path, con_path = str(run_dir / "preshape.json"), str(run_dir / "contact.json")
    return EpisodePlan(
        q_preshape=_array(preshape, "q_hand", (16,), pre_path),
        arm_path=_array(preshape, "arm_path", (-1, 7), pre_path),
        q_target=_array(contact, "q_target", (16,), con_path),
        T_world_palm=(
            np.asarray(preshape["T_world_palm"], float) if "T_world_palm" in preshape else None
        ),
        contact_points=(
            _array(contact, "contact_points", (4, 3), con_path)
            if "contact_points" in contact
            else None
        ),
        table_z=_table_height(scene, preshape),
        **_perceived_box(scene),
    )


def _hc_gate(cfg: ExecuteConfig, run_dir: Path):
    """h_c as the lift's gate (``q -> probability``), or None when the gate is off."""
    if not cfg.gate_on():
        return None
    from stages.models.bundle import hc_gate_for_run

    return hc_gate_for_run(run_dir, cfg.models)


def _run_in_world(
    cfg: ExecuteConfig, sim, run_dir: Path, scene: dict, plan, episode_cfg, sdf, gate
):
    """Rebuild the scene (moved by ``object_offset``) and run the episode:
    ``(episode, scene check, BioTac config)``."""
    from stages.episode.engine import run_episode
    from stages.episode.scene import SETTLE_TIME, rebuild_scene
    from stages.robot.kinematics import shared_robot_kinematics
    from stages.sim.worlds import make_world

    kinematics = shared_robot_kinematics()
    with make_world(sim, robot="full", seed=cfg.seed) as world:
        _, spawned, check = rebuild_scene(world, scene, where=str(run_dir / "scene.json"))
        if not check.matches:
            log.warning("settled object differs from scene.json's truth: %s", check)
        offset = np.asarray(cfg.object_offset, float)
        if np.any(offset != 0):
            T_moved = spawned.pose_world_obj()
            T_moved[:3, 3] += offset
            spawned.reset_pose(T_moved)
            world.settle(spawned.body_id, max_time=SETTLE_TIME)
        episode = run_episode(
            world, spawned, plan, episode_cfg, sdf=sdf, hc_gate=gate, kinematics=kinematics
        )
        biotac = world.tactile.config
    return episode, check, biotac


def _write_pictures(
    cfg: ExecuteConfig, run_dir: Path, scene: dict, episode, result, arrays, biotac
):
    """grasp.png (the hand at the end of closing, above it after the hold) and tactile.png;
    the names written."""
    from stages.episode.pictures import png_bytes, tactile_png
    from stages.io.atomic import write_bytes

    if "closed" not in episode.pictures:
        return []
    views = [episode.pictures[k] for k in ("closed", "lifted") if k in episode.pictures]
    write_bytes(run_dir / "grasp.png", png_bytes(np.concatenate(views, axis=0)))
    tips = result["fingertips_in_contact"]["tactile"]
    title = (
        f"{scene['object'].get('name')} / {cfg.controller}: {result['status']}, "
        f"tips in contact (tactile) {tips}"
    )
    write_bytes(
        run_dir / "tactile.png",
        tactile_png(arrays, biotac.pascal_per_count, biotac.threshold_counts, title),
    )
    return ["grasp.png", "tactile.png"]


def _execute(
    cfg: ExecuteConfig,
    sim,
    run_dir: Path,
    scene: dict,
    preshape: dict,
    contact: dict,
    t_read: float,
) -> dict[str, Any]:
    """The episode of a usable plan and its files; ``t_read``: ``perf_counter`` when the stage
    began reading its inputs (``timing.inputs``: reading and checking them; ``timing.total``:
    everything from there to the pictures)."""
    from stages.io.episode import EPISODE_FILE, write_episode

    t_start = time.perf_counter()
    plan = _episode_plan(run_dir, scene, preshape, contact)
    sdf, sdf_source = _controller_sdf(cfg, run_dir, scene, contact)
    gate = _hc_gate(cfg, run_dir)
    # only PyBullet renders: a MuJoCo episode draws no grasp.png / tactile.png
    pictures = cfg.pictures and sim.engine == "pybullet"
    episode_cfg = replace(cfg.episode, snapshots=("closed", "lifted") if pictures else ())
    episode, check, biotac = _run_in_world(cfg, sim, run_dir, scene, plan, episode_cfg, sdf, gate)
    result = {"scene_check": asdict(check), **episode.record}
    result["sdf"] = sdf_source
    result["hc_gate"] = gate is not None
    arrays = episode.log.arrays(episode.tare_counts)
    write_episode(
        run_dir / EPISODE_FILE,
        arrays,
        {
            "controller": cfg.controller,
            "seed": cfg.seed,
            "tare_counts": episode.tare_counts,
            "threshold_counts": biotac.threshold_counts,
            "pascal_per_count": biotac.pascal_per_count,
            "control_rate_hz": sim.control_rate_hz,
        },
    )
    files = [EPISODE_FILE]
    if pictures:
        files += _write_pictures(cfg, run_dir, scene, episode, result, arrays, biotac)
    result["files"] = files
    if pictures:
        from stages.show import SHOW_FILE

        files.append(SHOW_FILE)  # drawn once outcome.json is written (_execute_once)
    result["timing"]["inputs"] = t_start - t_read
    result["timing"]["total"] = time.perf_counter() - t_read
    return result
