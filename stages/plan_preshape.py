"""``vtgrasp plan-preshape``: a grasp preshape from the learned models, and an arm path to it.

Paper §IV-A: from the run folder's perceived scene only (``voxels.npy``, the perceived object
frame and size in ``scene.json``; never the true mesh or pose), draw preshapes from the MDN prior
g, maximise ``log h_p + 0.5 log g`` over the 14-number preshape with bound-constrained L-BFGS-B
(:mod:`stages.planning.preshape_optimiser`), and rank the results. The best candidate that is
free of self-collision, reachable by the arm (batched IK) and clear of the obstacles gets a
collision-free arm path from ``ARM_HOME`` by RRT-Connect (:mod:`stages.planning.arm_path`;
table and perceived bounding box as obstacles); the checks are the filter chain of
:mod:`stages.planning.preshape_candidates`, which gives every candidate tried one rejection
reason (``preshape.json``'s ``candidates``). Methods:

- ``ours`` (default): as above, with vtgrasp's table-aware objective term and the table among
  the candidate checks; ``paper_faithful`` drops both (the paper's objective), and a chosen
  preshape whose robot then touches the table is recorded as ``table_collision``: the paper's
  "could not be executed";
- ``b3`` (baseline B3): samples of the positives-only MDN g_pos, in draw order, no optimisation;
- ``heuristic`` (beyond the paper's baselines, issue 16): Lu et al.'s geometric preshape of data
  collection (:mod:`stages.planning.heuristic_preshape`: top or side of the perceived bounding
  box, random offsets, spin and proximal joints), each draw also backed off along its approach
  as ``make dataset`` collects (:data:`HEURISTIC_BACK_OFFS`); those whose hand stays above the
  table (as collection pre-filters them) are tried in draw order. The models only score the
  draws for the record (h_p, g); they choose nothing. This is the preshape the learned models
  were trained to improve on.

Expected failures are statuses in ``preshape.json`` (exit 0): ``no_preshape`` (no candidate
passed), ``no_path`` (no arm path to any passing candidate), ``table_collision``.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from stages.episode.config import LIFT_HEIGHT
from stages.errors import InputError
from stages.io.manifest import write_manifest
from stages.io.run_files import (
    PRESHAPE_FILE,
    PRESHAPE_SCHEMA,
    perceived_box,
    read_scene,
    read_voxels,
    write_json_file,
)
from stages.planning.preshape_candidates import PRESHAPE_CLEARANCE

log = logging.getLogger(__name__)

METHODS = ("ours", "b3", "heuristic")

HEURISTIC_DRAWS = 64
"""Draws of ``heuristic`` (data collection's ``preshape_attempts``)."""
HEURISTIC_CANDIDATES = 64
"""Candidates of ``heuristic`` tried for IK and the other checks, in place of ``candidates``:
data collection's ``ik_batch`` (16 draws) times its 4 back-offs."""
HEURISTIC_BACK_OFFS = (0.0, 0.015, 0.03, 0.045)
"""m; each heuristic draw is tried at these distances back along its approach, nearest first:
the back-offs of ``make dataset`` (``collect --back-offs``), so ``heuristic`` plans the
preshapes the training labels come from."""


@dataclass(frozen=True)
class PlanPreshapeConfig:
    """One preshape plan."""

    RETIRED_FIELDS: ClassVar[Mapping[str, object]] = MappingProxyType(
        {"opposition": False, "pool_score": "opposition"}
    )
    """Removed options (measured no better; docs/experiments/README.md) that records written
    before the removal still hold, with the value a record may keep
    (:func:`stages.config.config_from_record`)."""

    run: Path
    """Run folder with ``scene.json`` and ``voxels.npy``."""
    models: Path | None = None
    """Folder with ``autoencoder.pt`` and ``classifiers.pt``; None: the shipped checkpoints."""
    method: str = "ours"
    """A name of :data:`METHODS`: ``ours`` (MDN draws optimised with L-BFGS-B), ``b3``
    (draws of g_pos, not optimised) or ``heuristic`` (Lu's bounding-box preshapes)."""
    seed: int = 0
    """Seeds the MDN draws, the IK restarts and the arm path planner."""
    samples: int = 32
    """Preshapes drawn from the MDN (starts of the optimiser for ``ours``; ``heuristic`` draws
    :data:`HEURISTIC_DRAWS`, as collection does). Tall objects' best-scored preshapes are
    often out of the arm's reach, so fewer draws and candidates leave scenes with none
    (measured: docs/design-measurements.md, "PlanPreshapeConfig.samples")."""
    max_iterations: int = 60
    """L-BFGS-B iterations (all starts together)."""
    prior_weight: float = 0.5
    """Weight of log g (the MDN prior) against log h_p in the preshape objective."""
    classifier_weight: float = 1.0
    """Weight of log h_p in the preshape objective (the paper's 1); 0 turns h_p's term off
    (an ablation: the candidates are then ranked by the prior and the table terms alone)."""
    paper_faithful: bool = False
    """Drop the table-aware term and check (the paper's objective)."""
    candidates: int = 32
    """Best-ranked preshapes tried for IK, collisions and an arm path (one batched IK)."""
    clearance: float = PRESHAPE_CLEARANCE
    """m the preshape's robot keeps from the table (and the hand's palm from the box)."""
    path_timeout: float = 60.0
    """s of wall time per candidate's arm path: a safety net only. The planner's budget is
    counted in validity checks (:class:`stages.planning.arm_path.ArmPathOptions.max_checks`),
    so the same seed gives the same path under any load."""
    contact_checks: int = 4
    """Beyond the paper (``ours`` only, off with ``paper_faithful``): feasible candidates (a
    valid arm goal included) are checked by solving Eq. 5 with alpha = 0 on PointSDF from their
    hand joints, and one whose four fingertips do not all reach SDF^'s zero level within
    ``contact_tolerance`` is passed over. After this many such failures the next feasible
    candidate is taken unchecked; if there is none, the best-ranked checked one is. Without
    it, contact plans stalled with the thumb out of its reach from the chosen palm pose
    (measured: docs/design-measurements.md, "PlanPreshapeConfig.contact_checks"). 0 turns the
    check off."""
    contact_tolerance: float = 0.005
    """m; the worst fingertip |SDF^| the check accepts (issue 6's 5 mm)."""
    prefer_opposed: int = 4
    """Beyond the paper (``--prefer-opposed N``; off with ``paper_faithful`` or without the
    contact check, which measures the opposition: ``ours`` only): draw up to N
    candidates that pass every filter and take the one whose checked contacts oppose best
    (smallest ``contact_check_opposition_deg``, :mod:`stages.planning.opposition`; an
    unchecked one scores 180); 1: the first that passes (the paper's order). N = 4 was set
    before any run, equal to the contact-check budget, not swept; it is the default because
    ours lifted about twice as many grasps with it on the grasping evaluation, for about 2 s
    more of plan-preshape (more arm paths; measured: docs/design-measurements.md,
    "PlanPreshapeConfig.prefer_opposed")."""
    approach_sdf: bool = False
    """Beyond the paper, opt-in (``--approach-sdf``; off with ``paper_faithful``): a candidate
    whose hand at the preshape comes within ``clearance`` of SDF^ (PointSDF) is passed over
    (``preshape_touches``, deferred, before the contact check;
    :class:`~stages.planning.preshape_candidates.ApproachClearanceFilter`), and its arm path's
    final approach keeps that clearance where the box rule exempts the distal finger links
    (:mod:`stages.planning.arm_path`; the 3 cm trigger and the clearance were set before any
    run). It gives fewer approaches that touch the object, but other preshapes, whose Eq. 5
    plans end within 5 mm less often, and plan-preshape takes longer, so it is not the default
    (measured: docs/experiments/2026-12-24-approach-sdf.md)."""
    lift_height: float = LIFT_HEIGHT
    """m; a candidate whose arm cannot then lift the palm this far straight up is rejected
    (``lift_unreachable``); 0 skips the check."""


@dataclass
class _Ranked:
    """The optimiser's (or B3's) preshapes and their ranking.

    ``x`` (N, 14): palm pose (6, object frame) and preshape joints (8); ``total`` (N,) the
    objective; ``terms`` its parts, each (N,); ``order`` (N,) sample indices, best first;
    ``optimiser`` the optimiser's summary for ``preshape.json`` (None for B3).
    """

    x: np.ndarray
    total: np.ndarray
    terms: dict
    order: np.ndarray
    optimiser: dict | None


def heuristic_draws(
    T_world_object: np.ndarray,
    size: np.ndarray,
    seed: int,
    hand_kin,
    table_floor: float,
    draws: int = HEURISTIC_DRAWS,
) -> np.ndarray:
    """(M, 14) preshapes of Lu's geometric sampler on the perceived box ``(T_world_object,
    size)`` (world frame, m), as data collection draws them (:mod:`stages.collection.trial`):
    ``draws`` draws, each followed by its back-offs (:data:`HEURISTIC_BACK_OFFS`), of which the
    M whose lowest hand link origin (``hand_kin``: :class:`~stages.robot.kinematics.
    HandKinematics`) stays above ``table_floor`` (m, world z) are kept, in draw order. Rows:
    palm pose in the perceived object frame (xyz m + URDF rpy rad) and the 8 proximal joints
    (rad; the distal joints are filled in as for every method)."""
    from stages.io.grasp_dataset import PRESHAPE_JOINT_INDICES, palm_pose_vector
    from stages.planning.heuristic_preshape import draws_backed_off

    rng = np.random.default_rng(seed)
    drawn = draws_backed_off(T_world_object, size, rng, draws, HEURISTIC_BACK_OFFS)
    lowest = hand_kin.lowest_link_origins(
        np.stack([c.q_hand for c in drawn]), np.stack([c.T_world_palm for c in drawn])
    )
    T_object_world = np.linalg.inv(T_world_object)
    rows = [
        np.concatenate(
            [
                palm_pose_vector(T_object_world @ c.T_world_palm),
                c.q_hand[list(PRESHAPE_JOINT_INDICES)],
            ]
        )
        for c, z in zip(drawn, lowest, strict=True)
        if z >= table_floor
    ]
    return np.asarray(rows).reshape(-1, 14)


def _rank_preshapes(config: PlanPreshapeConfig, models, voxels, size, T_world_object, kin):
    """Step 1: draw from the prior (g for ours, g_pos for B3; Lu's geometric sampler for the
    heuristic) and optimise (ours)."""
    import torch

    from stages.planning import preshape_optimiser as po
    from stages.sim.world import World

    latent = models.encode(voxels)
    size_t = torch.as_tensor(size, dtype=torch.float32)[None]
    lower, upper = po.within_joint_limits(models.lower, models.upper)
    table_z = World.default_table_top()
    if config.method == "heuristic":
        x0 = heuristic_draws(
            T_world_object, size, config.seed, kin.hand, table_z + config.clearance
        )
    else:
        prior = models.g if config.method == "ours" else models.g_pos
        generator = torch.Generator().manual_seed(config.seed)
        x0 = (
            prior.sample(
                latent,
                size_t,
                config.samples,
                generator=generator,
                lower=torch.as_tensor(lower, dtype=torch.float32),
                upper=torch.as_tensor(upper, dtype=torch.float32),
            )[0]
            .double()
            .numpy()
        )
    weights = po.ObjectiveWeights(
        prior=config.prior_weight,
        classifier=config.classifier_weight,
        table_aware=not config.paper_faithful,
    )
    objective = po.PreshapeObjective(
        models.h_p,
        models.g,
        kin.hand,
        po.ObjectContext(latent, size_t, T_world_object, table_z),
        weights,
    )
    if config.method == "ours":
        result = po.optimise(objective, x0, lower, upper, config.max_iterations)
        optimiser = {
            "iterations": result.iterations,
            "evaluations": result.evaluations,
            "message": result.message,
            "total_start": result.total0.tolist(),
        }
        order = np.argsort(-result.total, kind="stable")
        return _Ranked(result.x, result.total, result.terms, order, optimiser)
    terms = po.evaluate(objective, x0)  # B3, heuristic: the draws as they come, no optimising
    return _Ranked(x0, terms["total"], terms, np.arange(len(x0)), None)


def _objective_terms(ranked: _Ranked, k: int) -> dict:
    """The objective's parts of sample ``k``, as ``preshape.json`` names them."""
    terms = ranked.terms
    return {
        "total": float(ranked.total[k]),
        "log_hp": float(terms["log_hp"][k]),
        "log_g": float(terms["log_g"][k]),
        "table_penalty": float(terms["table"][k]),
        "box_penalty": float(terms["box"][k]),
    }


def _contact_budget(config: PlanPreshapeConfig, models_dir: Path) -> int:
    """Failed contact checks allowed: ``contact_checks`` for ``ours`` with PointSDF, else 0."""
    from stages.models.bundle import POINTSDF_FILE

    budget = config.contact_checks if config.method == "ours" and not config.paper_faithful else 0
    if budget and not (models_dir / POINTSDF_FILE).is_file():
        log.warning("plan-preshape: no %s in %s, contact check off", POINTSDF_FILE, models_dir)
        budget = 0
    return budget


def _opposition_score(candidate) -> float:
    """The pool's ranking score of a candidate (lower is better): the opposition angle (deg) of
    its checked contacts; an unchecked candidate scores worst (180)."""
    return float(candidate.entry.get("contact_check_opposition_deg", 180.0))


def _approach_sdf(config: PlanPreshapeConfig, models_dir: Path) -> bool:
    """Whether the arm paths' final approach is checked against SDF^: ``approach_sdf``, not
    ``paper_faithful``, and a PointSDF in the models folder."""
    from stages.models.bundle import POINTSDF_FILE

    if not config.approach_sdf or config.paper_faithful:
        return False
    if not (models_dir / POINTSDF_FILE).is_file():
        log.warning("plan-preshape: no %s in %s, approach check off", POINTSDF_FILE, models_dir)
        return False
    return True


def _chosen_record(chosen, ranked: _Ranked, T_object_palm, T_world_palm, q_arms) -> dict:
    """``preshape.json``'s fields of the chosen candidate: its status, palm pose (object and
    world frame), joints (rad), arm path (W, 7) from ``ARM_HOME`` and objective terms.
    ``T_object_palm``, ``T_world_palm`` (C, 4, 4) and ``q_arms`` (C, 7) are over the ranks."""
    from stages.io.grasp_dataset import palm_pose_vector

    rank, k = chosen.rank, chosen.sample
    terms = _objective_terms(ranked, k)
    return {
        "status": "table_collision" if chosen.table_hit else "ok",
        "T_world_palm": T_world_palm[rank].tolist(),
        "T_object_palm": T_object_palm[rank].tolist(),
        "palm_pose": palm_pose_vector(T_object_palm[rank]).tolist(),
        "preshape_joints": ranked.x[k, 6:].tolist(),
        "q_hand": chosen.q_hand.tolist(),
        "q_arm": q_arms[rank].tolist(),
        "arm_path": chosen.path.q.tolist(),
        "path_length": chosen.path.length,
        "objective": {
            "log_hp": terms["log_hp"],
            "log_g": terms["log_g"],
            "table_penalty": terms["table_penalty"],
            "box_penalty": terms["box_penalty"],
            "total": terms["total"],
            "h_p": math.exp(terms["log_hp"]),
        },
    }


def replan_config(
    record: dict, run: Path, models: Path | None, seed: int, recorded: dict | None = None
) -> PlanPreshapeConfig:
    """The config that plans another preshape as ``record`` (a ``preshape.json``) was planned,
    into run folder ``run`` with ``seed``: ``recorded``, the config its manifest records, with
    every plan-preshape option kept (``models`` replaces the recorded folder when given); for a
    preshape without a manifest (a folder older than manifests), the settings ``record``
    itself holds."""
    if recorded is not None:
        from stages.config import config_from_record

        config = config_from_record(PlanPreshapeConfig, recorded, where="preshape manifest")
        changes: dict = {"run": run, "seed": seed}
        if models is not None:
            changes["models"] = models
        return replace(config, **changes)
    return PlanPreshapeConfig(
        run=run,
        models=models,
        method=record.get("method", "ours"),
        seed=seed,
        paper_faithful=bool(record.get("paper_faithful", False)),
        contact_checks=int(record.get("contact_checks", PlanPreshapeConfig.contact_checks)),
        prefer_opposed=int(record.get("prefer_opposed", PlanPreshapeConfig.prefer_opposed)),
        approach_sdf=bool(record.get("approach_sdf", False)),
    )


def recorded_config(run_dir: Path) -> dict | None:
    """The config record of ``run_dir``'s ``preshape.json`` manifest, when plan-preshape
    wrote one (None: no manifest, or another stage's, e.g. the oracle's)."""
    from stages.io.manifest import recorded_config as manifest_config

    return manifest_config(Path(run_dir) / PRESHAPE_FILE, "plan-preshape")


def _validate(config: PlanPreshapeConfig) -> None:
    """InputError (one line) for an unknown method or a bad count."""
    if config.method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got {config.method!r}")
    if config.samples < 1 or config.candidates < 1:
        raise InputError("--samples and --candidates must be at least 1")
    if config.contact_checks < 0:
        raise InputError("--contact-checks must be 0 or more")
    for name in ("prior_weight", "classifier_weight"):
        weight = getattr(config, name)
        if not (math.isfinite(weight) and weight >= 0.0):
            raise InputError(f"{name} must be a finite number >= 0, got {weight}")
    if config.prefer_opposed < 1:
        raise InputError(f"--prefer-opposed must be at least 1, got {config.prefer_opposed}")


@dataclass
class _Inputs:
    """What a plan reads: the run folder's scene, voxels and perceived box, and the models."""

    run_dir: Path
    scene: dict
    voxels: np.ndarray
    T_world_object: np.ndarray
    size: np.ndarray
    models_dir: Path
    models: object


def _read_inputs(config: PlanPreshapeConfig) -> _Inputs:
    """The run folder's scene, voxels and perceived box, and the planning models."""
    from stages.models.bundle import default_models_dir, load_planning_models

    run_dir = Path(config.run)
    scene = read_scene(run_dir)
    voxels = read_voxels(run_dir)
    T_world_object, size = perceived_box(scene, run_dir)
    models_dir = Path(config.models) if config.models is not None else default_models_dir()
    models = load_planning_models(models_dir)
    return _Inputs(run_dir, scene, voxels, T_world_object, size, models_dir, models)


@dataclass
class _Poses:
    """The ranked preshapes tried, over the ranks: ``order`` (C,) sample indices,
    ``T_object_palm`` / ``T_world_palm`` (C, 4, 4), ``q_hands`` (C, 16), the batched arm IK
    ``ik`` and the lift plan ``lift`` (None when not checked)."""

    order: np.ndarray
    T_object_palm: np.ndarray
    T_world_palm: np.ndarray
    q_hands: np.ndarray
    ik: object
    lift: object


def _candidate_poses(config: PlanPreshapeConfig, ranked: _Ranked, T_world_object, kin) -> _Poses:
    """The best-ranked preshapes' palm poses and hand joints, one batched arm IK of them and
    the lift from each IK solution."""
    from stages.planning.preshape_candidates import candidate_poses

    limit = HEURISTIC_CANDIDATES if config.method == "heuristic" else config.candidates
    order = ranked.order[:limit]
    T_object_palm, T_world_palm, q_hands, ik, lift = candidate_poses(
        ranked.x[order], T_world_object, kin, config.seed, config.lift_height
    )
    return _Poses(order, T_object_palm, T_world_palm, q_hands, ik, lift)


def _start_record(config: PlanPreshapeConfig, models_dir: Path) -> dict:
    """``preshape.json``'s settings before any candidate is tried (status ``no_preshape``)."""
    record: dict = {
        "status": "no_preshape",
        "method": config.method,
        "paper_faithful": config.paper_faithful,
        "seed": config.seed,
        "models": str(models_dir),
        "candidates": [],
    }
    record["contact_checks"] = budget = _contact_budget(config, models_dir)
    record["approach_sdf"] = _approach_sdf(config, models_dir)
    record["prefer_opposed"] = config.prefer_opposed if budget else 1
    return record


def _select(config: PlanPreshapeConfig, inputs: _Inputs, ranked: _Ranked, poses: _Poses, record):
    """Try the candidates in rank order through the filter chain
    (:mod:`stages.planning.preshape_candidates`); ``(selection, contact filter)``."""
    from stages.planning import preshape_candidates as pc
    from stages.planning.arm_path import ArmPathOptions, ArmPathPlanner
    from stages.robot.joints import ARM_HOME
    from stages.robot.self_collision import HandSelfCollision
    from stages.sim.world import World

    budget, approach_sdf = record["contact_checks"], record["approach_sdf"]
    q_hands = poses.q_hands
    with HandSelfCollision() as self_collision, World(robot="full", seed=config.seed) as world:

        @functools.cache
        def reach_check() -> pc.ContactReachCheck:
            return pc.ContactReachCheck(
                inputs.run_dir,
                inputs.scene,
                inputs.models_dir,
                config.seed,
                self_collision,
            )

        def make_planner(rank: int) -> ArmPathPlanner:
            options = ArmPathOptions(timeout=config.path_timeout, clearance=config.clearance)
            clearance = (
                functools.partial(reach_check().hand_clearance, q_hands[rank])
                if approach_sdf
                else None
            )
            return ArmPathPlanner(
                world, inputs.T_world_object, inputs.size, q_hands[rank], options, clearance
            )

        def candidates():
            for rank, k in enumerate(poses.order):
                yield pc.Candidate(
                    rank=rank,
                    sample=int(k),
                    q_hand=q_hands[rank],
                    T_world_palm=poses.T_world_palm[rank],
                    q_arm=poses.ik.q_arm[rank],
                    entry={"rank": rank, "sample": int(k), **_objective_terms(ranked, k)},
                    make_planner=functools.partial(make_planner, rank),
                )

        contact_filter = pc.ContactReachFilter(reach_check, budget, config.contact_tolerance)
        filters = [
            pc.SelfCollisionFilter(self_collision),
            pc.ArmReachFilter(poses.ik.reachable),
            *([pc.LiftFilter(poses.lift)] if poses.lift is not None else []),
            pc.TableFilter(reject=not config.paper_faithful),
            pc.ArmGoalFilter(),
            *([pc.ApproachClearanceFilter(reach_check, config.clearance)] if approach_sdf else []),
            contact_filter,
            pc.ArmPathFilter(ARM_HOME, config.seed),
        ]
        selection = pc.select_candidate(
            candidates(),
            filters,
            pool=config.prefer_opposed if budget else 1,  # scores come from the check
            score=_opposition_score,
            after_ranking=1,  # the arm path: planned for the pool's best first, not for all
        )
    return selection, contact_filter


def _record_selection(record: dict, selection, ranked: _Ranked, poses: _Poses) -> None:
    """The candidates tried and the chosen one (or why none) into ``record``."""
    from stages.planning import preshape_candidates as pc

    record["candidates"] = [c.entry for c in selection.tried]
    chosen = selection.chosen
    if chosen is not None:
        record.update(
            _chosen_record(chosen, ranked, poses.T_object_palm, poses.T_world_palm, poses.ik.q_arm)
        )
    elif any(v.rejected in pc.PATH_FAILURES for v in selection.verdicts):
        record["status"] = "no_path"


def _write(config: PlanPreshapeConfig, inputs: _Inputs, record: dict, contact_used: bool) -> None:
    """``preshape.json`` and its manifest (the PointSDF and cloud among the inputs when the
    contact or approach check read them)."""
    from stages.models.bundle import POINTSDF_FILE

    run_dir, models_dir = inputs.run_dir, inputs.models_dir
    path_out = write_json_file(run_dir / PRESHAPE_FILE, PRESHAPE_SCHEMA, record)
    manifest_inputs = {
        "scene": run_dir / "scene.json",
        "voxels": run_dir / "voxels.npy",
        **{name: models_dir / name for name in inputs.models.checksums},
    }
    if contact_used or record["approach_sdf"]:
        manifest_inputs.update(
            {"pointsdf": models_dir / POINTSDF_FILE, "cloud": run_dir / "cloud.ply"}
        )
    write_manifest(path_out, "plan-preshape", config, manifest_inputs, config.seed)


def run(config: PlanPreshapeConfig) -> dict:
    """Plan and write ``preshape.json`` into the run folder; returns its record."""
    _validate(config)
    t0 = time.perf_counter()
    timing: dict[str, float] = {}
    inputs = _read_inputs(config)
    timing["load"] = time.perf_counter() - t0

    # 1. draw from the prior (g for ours, g_pos for B3); optimise (ours)
    t1 = time.perf_counter()
    from stages.robot.kinematics import shared_robot_kinematics  # torch's kinematics: timed

    kin = shared_robot_kinematics()
    ranked = _rank_preshapes(
        config, inputs.models, inputs.voxels, inputs.size, inputs.T_world_object, kin
    )
    timing["optimise"] = time.perf_counter() - t1

    # 2. the first candidate that passes every check (preshape_candidates) and has an arm path
    t2 = time.perf_counter()
    poses = _candidate_poses(config, ranked, inputs.T_world_object, kin)
    record = _start_record(config, inputs.models_dir)
    selection, contact_filter = _select(config, inputs, ranked, poses, record)
    timing["arm"] = time.perf_counter() - t2
    _record_selection(record, selection, ranked, poses)
    record["optimiser"] = ranked.optimiser
    timing["total"] = time.perf_counter() - t0
    record["timing"] = timing
    _write(config, inputs, record, contact_filter.used)
    return record
