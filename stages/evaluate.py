"""``vtgrasp evaluate``: the paper's experiments (§V-C, §V-D) with our method and B1-B5 (§V-B).

An experiment is a list of scenes (object x yaw) and of methods. Every scene is one task for the
process pool (or Ray): it builds the scene once, plans ours' preshape and contact plan once
where methods share them, and runs every method's pipeline in its own run folder
(the layout and the scene lists: :mod:`stages.evaluation.experiments`; the methods as stages,
ours and B1-B5: :data:`stages.evaluation.methods.METHODS`; the rows:
:mod:`stages.evaluation.rows`).

B1 and B2 close every finger along the line from its preshape through its *planned contact
target* (``contact.json``'s ``q_target``; :class:`stages.control.baselines.
VelocityClosingController`) and beyond it: they share ours' contact plan, so they are not
executed when that plan failed, like ours and B5. ``contact_sdf`` replaces PointSDF in every
row of the table above but B4's (e.g. ``true-mesh``: an oracle, or a models folder without
``pointsdf.pt``).

h_c. By default (``hc_threshold = 0``) h_c is evaluated on every grasp of ours, B3 and B4 and
recorded, but never stops a lift: the paper built its precision-recall curve that way ("we
didn't filter out any grasps based on the estimated probability of success", §V-D). A positive
threshold makes it a gate (rejected grasps: status ``rejected``). With ``regrasp = N`` a
rejected grasp is replanned and tried again up to N times (:mod:`stages.regrasp`; only with a
gate), and its row is the last attempt's (``attempts`` counts them).

Seeds. Scene ``(object, yaw)`` gets ``scene_seed`` from ``(seed, crc32(object), yaw in
millidegrees)``, so it does not depend on which other scenes are evaluated; all its stages and
methods use it. OMPL can be seeded once per process, so each scene runs in a fresh worker
(``max_tasks_per_child=1`` / Ray ``max_calls=1``); ``workers = 0`` runs in this process
(debugging, tests: reproducible for the first scene only).

Resume. Every stage file that exists is reused; a scene whose method folders all hold
``outcome.json`` is not sent to a worker. ``OUT/evaluation.json`` records the settings that
change the files (seed, models, object set, ``paper_faithful``, ``contact_sdf``,
``hc_threshold``); another evaluation into the same folder must match them. Failures of the
method are rows (``not_executed`` with the reason, ``rejected``, ``dropped``); an unexpected
exception in one episode is logged, kept in the method folder's ``error.json`` and becomes a
row with status ``error`` (retried by the next run).

Outputs in OUT: ``results.csv`` (:mod:`stages.evaluation.results`, rewritten after every scene),
``report.md`` and the plots (:mod:`stages.evaluation.report`), ``evaluation.json``.
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import shutil
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from stages.episode.config import EpisodeConfig
from stages.errors import InputError
from stages.evaluation.experiments import (
    CONTACT_OBJECTS,
    DEFAULT_METHODS,
    DEFAULT_POSES,
    ERROR_FILE,
    EXPERIMENTS,
    SHARED,
    TIMING_FILE,
    SceneTask,
    category_of,
    episode_done,
    scene_seed,
    yaw_label,
    yaws,
)
from stages.evaluation.methods import METHODS
from stages.evaluation.report import write_report
from stages.evaluation.results import RESULTS_FILE, write_results
from stages.evaluation.rows import episode_row, error_rows
from stages.execute import ExecuteConfig
from stages.io.atomic import atomic_path, write_text
from stages.io.run_files import SCENE_FILES
from stages.plan_contact import PlanContactConfig
from stages.plan_preshape import PlanPreshapeConfig
from stages.planning.sdf_sources import TABLE_CLEARANCE
from stages.runtime.parallel import EXECUTORS

log = logging.getLogger(__name__)

REPORT_FILE = "report.md"
SETTINGS_FILE = "evaluation.json"
SETTINGS_SCHEMA = "vtgrasp.evaluation/1"


def _preshape_template() -> PlanPreshapeConfig:
    return PlanPreshapeConfig(run=Path())


def _contact_template() -> PlanContactConfig:
    return PlanContactConfig(run=Path())


def _execute_template() -> ExecuteConfig:
    # h_c recorded on every grasp, never gating: the paper's experiments (execute gates at 0.5)
    return ExecuteConfig(run=Path(), episode=EpisodeConfig(hc_threshold=0.0))


@dataclass(frozen=True)
class EvaluateConfig:
    """One evaluation: the scenes and methods, and the config of each stage they run.

    ``preshape``, ``contact`` and ``execute`` are templates of the stages' own configs: every
    method's stage gets its template with the run folder, the scene's seed, the models and
    physics, and the method's choice (plan-preshape's method, plan-contact's SDF^ source,
    execute's controller) replaced; every other field (e.g. ``preshape.prefer_opposed``,
    ``execute.episode.squeeze``) reaches the stage as it is here."""

    out: Path
    """Evaluation folder (created): runs/, results.csv, report.md, plots."""
    experiment: str = "grasping"
    """``grasping`` (18 objects x 3 yaws; ours, B1-B4) or ``contact`` (5 objects x 5 poses;
    ours, B1, B5)."""
    methods: tuple[str, ...] | None = None
    """None: the experiment's methods."""
    objects: str = "ycb-like"
    """Object set name or folder of meshes."""
    object_names: tuple[str, ...] | None = None
    """Objects of the set to evaluate; None: the experiment's (grasping: the whole set)."""
    poses: int | None = None
    """Yaws per object, evenly spaced in [0, 360) deg; None: 3 (grasping) / 5 (contact)."""
    models: Path | None = None
    """Models folder of every stage; None: the shipped checkpoints."""
    seed: int = 0
    """Seeds every scene: a scene's own seed (scene noise, planners, BioTac noise) is drawn
    from it, the object's name and the yaw (:func:`stages.evaluation.experiments.scene_seed`)."""
    workers: int = 1
    """Scenes at once, each in a fresh process; 0 = one after the other in this process."""
    executor: str = "local"
    """``local`` (process pool) or ``ray``."""
    ray_address: str | None = None
    """Ray cluster to join with ``executor = "ray"`` (None: start a local one)."""
    paper_faithful: bool = False
    """The paper's planners: plan-preshape's objective (``preshape.paper_faithful``) and Eq. 5
    on SDF^ alone (:meth:`stages.plan_contact.PlanContactConfig.paper_faithful`)."""
    contact_sdf: str = "pointsdf"
    """SDF^ of the contact plans and controller of every method but B4."""
    physics: Path | None = None
    """Physics config file of every scene and episode (None: the defaults)."""
    preshape: PlanPreshapeConfig = field(default_factory=_preshape_template)
    """plan-preshape's config of every method that plans one (its ``run``, ``models``,
    ``method`` and ``seed`` are set per scene and method)."""
    contact: PlanContactConfig = field(default_factory=_contact_template)
    """plan-contact's config (its ``run``, ``sdf``, ``models`` and ``seed`` set per scene)."""
    execute: ExecuteConfig = field(default_factory=_execute_template)
    """execute's config (its ``run``, controller, ``seed``, ``models`` and ``physics`` set per
    scene and method): the h_c threshold (0: recorded, never gating), ``regrasp``, the squeeze,
    ``pictures``."""
    command: str | None = None
    """The command line, for report.md."""


@dataclass(frozen=True)
class EvaluateResult:
    out: Path
    rows: list[dict[str, Any]]
    files: list[Path]
    ran: int
    """Scenes sent to workers (the others were complete already)."""


Progress = Callable[[int, int, int, int], None]
"""``progress(episodes_done, episodes_total, successes, executed)``."""


# ------------------------------------------------------------------------------------ plan


def _models_dir(config: EvaluateConfig, methods: tuple[str, ...]) -> Path:
    from stages.models.bundle import (
        AUTOENCODER_FILE,
        CLASSIFIERS_FILE,
        POINTSDF_FILE,
        default_models_dir,
    )

    folder = Path(config.models) if config.models is not None else default_models_dir()
    if not folder.is_dir():
        raise InputError(f"models folder not found: {folder}")
    needed = [AUTOENCODER_FILE, CLASSIFIERS_FILE]
    if config.contact_sdf == "pointsdf" and any(m != "b4" for m in methods):
        needed.append(POINTSDF_FILE)
    missing = [name for name in needed if not (folder / name).is_file()]
    if missing:
        hint = (
            ' (or contact_sdf = "true-mesh" / "visible-mesh" in a --config file)'
            if POINTSDF_FILE in missing
            else ""
        )
        raise InputError(f"models folder {folder} lacks {', '.join(missing)}{hint}")
    return folder.resolve()


def _settings(config: EvaluateConfig, models: Path) -> dict[str, Any]:
    """What ``evaluation.json`` records: the settings that change the files."""
    preshape, episode = config.preshape, config.execute.episode
    return {
        "seed": config.seed,
        "models": str(models),
        "objects": str(config.objects),
        "paper_faithful": config.paper_faithful,
        "contact_sdf": config.contact_sdf,
        "hc_threshold": episode.hc_threshold,
        "squeeze": episode.squeeze.mode,
        "physics": _physics_record(config.physics),
        "prefer_opposed": preshape.prefer_opposed,
        **({"approach_sdf": True} if preshape.approach_sdf else {}),
        **({"regrasp": config.execute.regrasp} if config.execute.regrasp else {}),
        "checkpoints": checkpoint_hashes(models),
    }


def checkpoint_hashes(models: Path) -> dict[str, str]:
    """sha256 of every checkpoint of the models folder (the files' own bytes: a checkpoint
    replaced in the same folder changes the plans)."""
    from stages.io.manifest import sha256_file
    from stages.models.bundle import AUTOENCODER_FILE, CLASSIFIERS_FILE, POINTSDF_FILE

    hashes = {}
    for name in (AUTOENCODER_FILE, CLASSIFIERS_FILE, POINTSDF_FILE):
        path = Path(models) / name
        if path.is_file():
            hashes[name] = sha256_file(path)
    return hashes


def _physics_record(path: Path | None) -> dict[str, Any]:
    from stages.sim.config import load_sim_config

    return load_sim_config(path).record()


def _one_of(value: str, choices, option: str) -> None:
    """InputError unless ``value`` is one of ``choices`` (``option`` names it)."""
    if value not in choices:
        raise InputError(f"{option} must be one of {', '.join(choices)}, got {value!r}")


def _check_methods(config: EvaluateConfig) -> tuple[str, ...]:
    """The experiment's methods (or those named), each once; InputError for an unknown one."""
    _one_of(config.experiment, EXPERIMENTS, "--experiment")
    methods = tuple(dict.fromkeys(config.methods or DEFAULT_METHODS[config.experiment]))
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise InputError(
            f"--methods must be a comma list of {', '.join(METHODS)}, got "
            f"{', '.join(unknown) or 'none'}"
        )
    return methods


def _check_stage_options(config: EvaluateConfig) -> None:
    """InputError (one line) for a bad count, executor, SDF^ source, squeeze, h_c
    threshold or regrasp count."""
    from stages.control.squeezes import SQUEEZE_MODES
    from stages.planning.sdf_sources import SDF_SOURCES

    if config.workers < 0:
        raise InputError(f"--workers must be 0 or more, got {config.workers}")
    _one_of(config.executor, EXECUTORS, "executor")
    if config.preshape.prefer_opposed < 1:
        raise InputError(
            f"preshape.prefer_opposed must be at least 1, got {config.preshape.prefer_opposed}"
        )
    _one_of(config.contact_sdf, SDF_SOURCES, "contact_sdf")
    episode, regrasp = config.execute.episode, config.execute.regrasp
    _one_of(episode.squeeze.mode, SQUEEZE_MODES, "execute.episode.squeeze.mode")
    threshold = episode.hc_threshold
    if not (isinstance(threshold, int | float) and 0.0 <= threshold <= 1.0):
        raise InputError(f"execute.episode.hc_threshold must be in [0, 1], got {threshold}")
    if not (isinstance(regrasp, int) and regrasp >= 0):
        raise InputError(f"execute.regrasp must be 0 or more, got {regrasp}")
    if regrasp and threshold == 0.0:
        raise InputError(
            "execute.regrasp needs the h_c gate: set execute.episode.hc_threshold above 0 "
            "(e.g. --config data/configs/evaluate/hc-gate.toml)"
        )


def _object_names(config: EvaluateConfig) -> list[str]:
    """The objects named, else the experiment's."""
    from stages.objects.registry import load_object_set

    if config.object_names:
        return list(config.object_names)
    if config.experiment == "contact":
        return list(CONTACT_OBJECTS)
    return load_object_set(config.objects)


def _stage_templates(config: EvaluateConfig, models_dir: Path, physics: str | None):
    """The stage configs every scene starts from: models and physics set, the paper-faithful
    preset applied (``(preshape, contact, execute)``)."""
    models = Path(models_dir)
    preshape = replace(config.preshape, models=models)
    contact = replace(config.contact, models=models)
    if config.paper_faithful:
        preshape = replace(preshape, paper_faithful=True)
        contact = contact.paper_faithful()
    execute = replace(
        config.execute,
        models=models,
        physics=None if physics is None else Path(physics),
        episode=replace(
            config.execute.episode, hc_threshold=float(config.execute.episode.hc_threshold)
        ),
    )
    return preshape, contact, execute


def object_provenance(config: EvaluateConfig, tasks: list[SceneTask]) -> list[str]:
    """One line per mesh-folder object of ``tasks`` saying where its mass and category came
    from (:func:`stages.objects.mesh_folder.provenance`); none for the built-in sets."""
    from stages.objects.mesh_folder import provenance
    from stages.objects.registry import get_object

    lines = []
    for name in dict.fromkeys(task.object_name for task in tasks):
        line = provenance(get_object(config.objects, name))
        if line is not None:
            lines.append(line)
    return lines


def resolve(config: EvaluateConfig) -> tuple[list[SceneTask], dict[str, Any]]:
    """Validate ``config``; the scenes in table order and the settings. InputError (one line)
    for an unknown experiment, method or object, or a bad number."""
    from stages.objects.registry import get_object

    methods = _check_methods(config)
    poses = config.poses if config.poses is not None else DEFAULT_POSES[config.experiment]
    if poses < 1:
        raise InputError(f"--poses must be at least 1, got {poses}")
    _check_stage_options(config)
    names = _object_names(config)
    models_dir = _models_dir(config, methods)
    out = Path(config.out).resolve()
    physics = None if config.physics is None else str(Path(config.physics).resolve())
    preshape, contact, execute = _stage_templates(config, models_dir, physics)
    tasks, seen = [], set()
    for name in names:
        try:
            model = get_object(config.objects, name)
        except InputError as err:
            hint = " (name the objects with --object)" if config.experiment == "contact" else ""
            raise InputError(f"{err}{hint}") from None
        if model.name in seen:
            continue
        seen.add(model.name)
        for yaw in yaws(poses):
            tasks.append(
                SceneTask(
                    experiment=config.experiment,
                    object_set=str(config.objects),
                    object_name=model.name,
                    display_name=getattr(model, "display_name", model.name),
                    category=category_of(model),
                    yaw_deg=yaw,
                    seed=config.seed,
                    scene_seed=scene_seed(config.seed, model.name, yaw),
                    methods=methods,
                    folder=str(out / "runs" / model.name / yaw_label(yaw)),
                    out=str(out),
                    models=str(models_dir),
                    contact_sdf=config.contact_sdf,
                    preshape=preshape,
                    contact=contact,
                    execute=execute,
                    physics=physics,
                )
            )
    return tasks, _settings(config, models_dir)


def _check_checkpoints(out: Path, old: dict[str, str] | None, now: dict[str, str]) -> None:
    """InputError naming the first checkpoint whose sha256 differs from the one the evaluation
    in ``out`` began with (None: not recorded, an older evaluation)."""
    if old is None:
        return
    for name in sorted(set(old) | set(now)):
        if old.get(name) != now.get(name):
            was, new = (old.get(name) or "none")[:12], (now.get(name) or "none")[:12]
            raise InputError(
                f"{out} holds an evaluation planned with another {name} (sha256 {was}..., now "
                f"{new}...); use the same models or another --out"
            )


def _check_settings(out: Path, settings: dict[str, Any]) -> None:
    path = out / SETTINGS_FILE
    if path.is_file():
        try:
            stored = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise InputError(f"{path}: not JSON; remove it or use another --out") from None
        if stored.get("schema") != SETTINGS_SCHEMA:
            raise InputError(
                f"{path}: schema {stored.get('schema')!r}, expected {SETTINGS_SCHEMA!r}"
            )
        old = stored.get("settings", {})
        _check_checkpoints(out, old.get("checkpoints"), settings["checkpoints"])
        if "checkpoints" not in old:  # an evaluation begun before they were recorded
            log.warning(
                "%s records no checkpoint hashes (an older evaluation); recording them", path
            )
            old = {**old, "checkpoints": settings["checkpoints"]}
            write_text(path, json.dumps({**stored, "settings": old}, indent=2) + "\n")
        # both ways: an opt-in setting is recorded only when on (``approach_sdf``)
        keys = list(settings) + [k for k in old if k not in settings]
        diff = [k for k in keys if old.get(k) != settings.get(k)]
        if diff:
            parts = ", ".join(f"{k} {old.get(k)!r} -> {settings.get(k)!r}" for k in diff)
            raise InputError(
                f"{out} holds an evaluation with other settings ({parts}); use another --out"
            )
        return
    write_text(path, json.dumps({"schema": SETTINGS_SCHEMA, "settings": settings}, indent=2) + "\n")


# ------------------------------------------------------------------------------------ worker


def _copy(source: Path, target: Path, names: tuple[str, ...]) -> None:
    """Copy the files ``names`` that exist in ``source`` to ``target``, each atomically."""
    target.mkdir(parents=True, exist_ok=True)
    for name in names:
        if (source / name).is_file() and not (target / name).is_file():
            with atomic_path(target / name) as tmp:
                shutil.copyfile(source / name, tmp)


def _with_manifest(name: str) -> tuple[str, str]:
    return name, name + ".manifest.json"


def _ensure_scene(task: SceneTask) -> Path:
    from stages import scene as scene_stage

    shared = Path(task.folder) / SHARED
    if not (shared / "scene.json").is_file():
        t0 = time.perf_counter()
        scene_stage.run(
            scene_stage.SceneConfig(
                object=task.object_name,
                run=shared,
                objects=task.object_set,
                yaw_deg=task.yaw_deg,
                seed=task.scene_seed,
                extra={"evaluate": {"experiment": task.experiment, "seed": task.seed}},
                physics=None if task.physics is None else Path(task.physics),
            )
        )
        write_text(shared / TIMING_FILE, json.dumps({"scene": time.perf_counter() - t0}) + "\n")
    return shared


def _plan_preshape(run: Path, task: SceneTask, method: str) -> None:
    from stages import plan_preshape

    if not (run / "preshape.json").is_file():
        plan_preshape.run(replace(task.preshape, run=run, method=method, seed=task.scene_seed))


def _plan_contact(run: Path, task: SceneTask, sdf: str) -> None:
    from stages import plan_contact

    if not (run / "contact.json").is_file():
        plan_contact.run(replace(task.contact, run=run, sdf=sdf, seed=task.scene_seed))


ORACLE = {
    "choose": 8,
    "attempts": 512,
    "ik_batch": 64,
    "link_clearance": True,
    "table_clearance": TABLE_CLEARANCE,
    "back_offs": (0.0, 0.015, 0.03, 0.045),
}
"""The ``oracle`` method's :class:`stages.planning.oracle.OracleConfig`: of up to ``attempts``
heuristic preshapes, those clear of the table and of self-collision go to the arm IK until
``ik_batch`` are drawn (a draw's back-offs stay together, so a few more may go), and of the
feasible ones the first ``choose`` get contact plans, the one that holds the most weight kept
(set before any run: twice the contact-check budget of plan-preshape, and enough draws that most
tall scenes have eight); Eq. 5 with the links kept off the true mesh and the mesh cut 15 mm
above the table, as plan-contact cuts SDF^ (``TABLE_CLEARANCE``): without them, closings
often ended with fewer than two skins on the object and distal links on it instead (measured:
docs/design-measurements.md, "The oracle's Eq. 5"). Each draw is also tried backed off 1.5,
3 and 4.5 cm along its approach (set before any run): without it side approaches had their
distal links in the object, and the tuna can, the jellos and the chain had no preshape at
all."""


def _plan_oracle(run: Path, task: SceneTask) -> None:
    """``preshape.json`` and ``contact.json`` of the oracle: heuristic preshapes on the true
    object of the run's scene, the best-holding of its true-mesh plans (:data:`ORACLE`)."""
    from stages.episode.scene import rebuild_scene
    from stages.io.manifest import write_manifest
    from stages.io.run_files import (
        CONTACT_SCHEMA,
        PRESHAPE_SCHEMA,
        read_scene,
        write_json_file,
    )
    from stages.planning.oracle import OracleConfig, plan_oracle
    from stages.sim.config import load_sim_config
    from stages.sim.world import World

    if (run / "preshape.json").is_file() and (run / "contact.json").is_file():
        return
    scene = read_scene(run)
    sim = load_sim_config(task.physics)
    with World(sim, robot="full", seed=task.scene_seed) as world:
        model, spawned, _ = rebuild_scene(world, scene, where=str(run / "scene.json"))
        preshape, contact = plan_oracle(
            world, spawned, model, task.scene_seed, OracleConfig(**ORACLE)
        )
    if preshape["status"] == "ok":  # h_c reads the palm in the perceived object frame
        import numpy as np

        from stages.io.grasp_dataset import palm_pose_vector

        T_world_seen = np.asarray(scene["perception"]["T_world_object"], float)
        T_seen_palm = np.linalg.inv(T_world_seen) @ np.asarray(preshape["T_world_palm"], float)
        preshape["palm_pose"] = palm_pose_vector(T_seen_palm).tolist()
    config = {"oracle": ORACLE, "seed": task.scene_seed}
    path = write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, preshape)
    write_manifest(path, "evaluate-oracle", config, {"scene": run / "scene.json"}, task.scene_seed)
    path = write_json_file(run / "contact.json", CONTACT_SCHEMA, contact)
    inputs = {"scene": run / "scene.json", "preshape": run / "preshape.json"}
    write_manifest(path, "evaluate-oracle", config, inputs, task.scene_seed)


def _execute(run: Path, task: SceneTask, method: str) -> None:
    from stages import execute

    if episode_done(run, task.regrasp):
        return
    episode = replace(task.execute.episode, controller=METHODS[method].controller)
    config = replace(task.execute, run=run, episode=episode, seed=task.scene_seed)
    if not (run / "outcome.json").is_file():
        execute.run(config)
    else:  # the first attempt was rejected and its regrasps did not finish (interrupted)
        from stages.regrasp import regrasp

        regrasp(config.validate(), json.loads((run / "outcome.json").read_text()))


def run_method(task: SceneTask, method: str) -> None:
    """Run one method's pipeline on the scene (every stage whose file exists is skipped)."""
    pipeline = METHODS[method]
    shared = _ensure_scene(task)
    run = task.method_dir(method)
    _copy(shared, run, tuple(n for name in SCENE_FILES for n in _with_manifest(name)))
    if pipeline.preshape == "oracle":
        _plan_oracle(run, task)
    elif pipeline.preshape == "shared":
        _plan_preshape(shared, task, "ours")
        _copy(shared, run, _with_manifest("preshape.json"))
    else:
        _plan_preshape(run, task, pipeline.preshape)
    if pipeline.contact == "oracle":
        pass  # planned with the preshape
    elif pipeline.contact == "shared":
        _plan_contact(shared, task, task.contact_sdf)
        _copy(shared, run, _with_manifest("contact.json"))
    else:
        _plan_contact(
            run, task, task.contact_sdf if pipeline.contact == "main" else pipeline.contact
        )
    _execute(run, task, method)


def run_scene(task: SceneTask) -> list[dict[str, Any]]:
    """Run every method of one scene; its results rows (in the task's method order).

    Importable by pool workers and Ray. Never raises for one episode's failure: an exception
    is logged and stored in the method folder's ``error.json``; its row has status ``error``.
    """
    import torch

    torch.set_num_threads(1)  # small batched problems; threads of parallel workers compete
    rows = []
    for method in task.methods:
        run = task.method_dir(method)
        if not episode_done(run, task.regrasp):
            try:
                run_method(task, method)
                (run / ERROR_FILE).unlink(missing_ok=True)
            except Exception as err:  # one episode must not end the evaluation
                log.exception("%s %s yaw %g: %s", method, task.object_name, task.yaw_deg, err)
                message = f"{type(err).__name__}: {err}"
                write_text(
                    run / ERROR_FILE,
                    json.dumps({"message": message, "traceback": traceback.format_exc()}, indent=2)
                    + "\n",
                )
        rows.append(episode_row(task, method))
    return rows


# ------------------------------------------------------------------------------------ stage


def _dirty() -> str:
    """`` (+ local changes)`` when the source tree differs from its commit, else ``""``."""
    import subprocess

    try:
        out = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    return " (+ local changes)" if out.stdout.strip() else ""


def _commit_line(at_start: str | None, at_end: str | None) -> str | None:
    """The report's commit: the source tree's when the evaluation started, and its state at the
    end as well when the tree moved meanwhile."""
    if at_start == at_end:
        return at_start
    return f"{at_start} at the start, {at_end} at the end"


def _source_state(commit: str | None) -> str | None:
    """The source tree's ``commit`` (:func:`~stages.io.manifest.git_commit`), with
    `` (+ local changes)`` when the tree differs from it; None outside a git checkout."""
    return f"{commit}{_dirty()}" if commit else None


def episode_commits(out: Path, rows: list[dict]) -> Counter:
    """How many executed episodes each commit ran (the ``git_commit`` in the manifest of each
    row's ``outcome.json``; ``unknown`` where there is none): an evaluation resumed, or run while
    the tree moved on, may mix commits."""
    from stages.io.manifest import read_manifest

    commits: Counter = Counter()
    for row in rows:
        if not row.get("executed") or not row.get("run"):
            continue
        manifest = read_manifest(out / row["run"] / "outcome.json")
        commits[(manifest or {}).get("git_commit") or "unknown"] += 1
    return commits


def run(config: EvaluateConfig, progress: Progress | None = None) -> EvaluateResult:
    """Evaluate: run (or resume) every scene, write results.csv after each, then the report.

    ``progress(episodes_done, episodes_total, successes, executed)`` is called once with the
    finished episodes of a resumed folder and after every scene. The folder is locked
    meanwhile: a second evaluation into it is refused with the pid.
    """
    from stages.io.lock import ArtifactLock
    from stages.objects.checks import check_physics
    from stages.sim.config import load_sim_config

    tasks, settings = resolve(config)
    check_physics(load_sim_config(config.physics), config.objects, config.physics)
    out = Path(config.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out} is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    with ArtifactLock(out / SETTINGS_FILE, what=f"evaluation folder {out}"):
        return _run(config, tasks, settings, out, progress)


def _run(config, tasks, settings, out: Path, progress) -> EvaluateResult:
    from stages.io.manifest import git_commit, write_manifest

    commit_at_start = git_commit()
    source_at_start = _source_state(commit_at_start)
    _check_settings(out, settings)
    rows_by_task: dict[int, list[dict]] = {}
    todo = []
    for i, task in enumerate(tasks):
        if task.done():
            rows_by_task[i] = [episode_row(task, m) for m in task.methods]
        else:
            todo.append(i)
    total = sum(len(t.methods) for t in tasks)

    def ordered() -> list[dict]:
        return [row for i in sorted(rows_by_task) for row in rows_by_task[i]]

    def report_progress() -> None:
        if progress is not None:
            rows = ordered()
            progress(
                len(rows),
                total,
                sum(bool(r["success"]) for r in rows),
                sum(bool(r["executed"]) for r in rows),
            )

    report_progress()
    log.info("%d scenes, %d to run", len(tasks), len(todo))
    results = out / RESULTS_FILE
    from stages.runtime.parallel import TaskRunner

    # every scene in a fresh worker process: OMPL can be seeded once per process
    runner = TaskRunner(
        run_scene, config.workers, config.executor, config.ray_address, fresh_process=True
    )
    pending = [tasks[i] for i in todo]
    if config.workers == 0 and sum(len(t.methods) for t in pending) > 1:
        log.warning(
            "--workers 0 plans every scene in this process: OMPL is seeded once per process, so "
            "the arm paths after the first plan differ from a run with workers (debugging only)"
        )
    for j, rows, error in runner.as_completed(pending):
        rows = rows if error is None else error_rows(pending[j], error)
        rows_by_task[todo[j]] = rows
        for row in rows:
            if row["outcome_status"] == "error":
                log.error(
                    "%s %s yaw %g: %s", row["method"], row["object"], row["yaw_deg"], row["reason"]
                )
        write_results(ordered(), results)
        report_progress()
    rows = ordered()
    write_results(rows, results)
    write_manifest(results, "evaluate", config, seed=config.seed)
    meta = {
        "experiment": config.experiment,
        "command": config.command,
        "commit": _commit_line(source_at_start, _source_state(git_commit())),
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "settings": {
            **settings,
            "methods": ",".join(tasks[0].methods) if tasks else "",
            "poses": len({t.yaw_deg for t in tasks}),
            "objects evaluated": len({t.object_name for t in tasks}),
        },
    }
    commits = episode_commits(out, rows)
    if set(commits) - {commit_at_start}:
        meta["settings"]["episodes by commit"] = ", ".join(
            f"{commit[:12]} {n}" for commit, n in commits.most_common()
        )
    files = [results] + write_report(rows, out, meta)
    return EvaluateResult(out, rows, files, ran=len(todo))
