"""``vtgrasp plan-preshape``: a grasp preshape from the learned models, and an arm path to it.

Paper §IV-A: from the run folder's perceived scene only (``voxels.npy``, the perceived object
frame and size in ``scene.json``; never the true mesh or pose), draw preshapes from the MDN prior
g, maximise ``log h_p + 0.5 log g`` over the 14-number preshape with bound-constrained L-BFGS-B
(:mod:`stages.planning.preshape_optimiser`), and rank the results. The best candidate that is
free of self-collision, reachable by the arm (batched IK) and clear of the obstacles gets a
collision-free arm path from ``ARM_HOME`` by RRT-Connect (:mod:`stages.planning.arm_path`;
table and perceived bounding box as obstacles). Methods:

- ``ours`` (default): as above, with vtgrasp's table-aware objective term and the table among
  the candidate checks; ``paper_faithful`` drops both (the paper's objective), and a chosen
  preshape whose robot then touches the table is recorded as ``table_collision``: the paper's
  "could not be executed";
- ``b3`` (baseline B3): samples of the positives-only MDN g_pos, in draw order, no optimisation.

Expected failures are statuses in ``preshape.json`` (exit 0): ``no_preshape`` (no candidate
passed), ``no_path`` (no arm path to any passing candidate), ``table_collision``.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from stages.errors import InputError
from stages.io.grasp_dataset import palm_pose_vector
from stages.io.manifest import write_manifest
from stages.io.run_files import (
    PRESHAPE_FILE,
    PRESHAPE_SCHEMA,
    read_scene,
    read_voxels,
    write_json_file,
)
from stages.robot.lift import LIFT_HEIGHT

log = logging.getLogger(__name__)

METHODS = ("ours", "b3")


@dataclass
class PlanPreshapeConfig:
    """One preshape plan."""

    run: Path
    """Run folder with ``scene.json`` and ``voxels.npy``."""
    models: Path | None = None
    """Folder with ``autoencoder.pt`` and ``classifiers.pt``; None: the shipped checkpoints."""
    method: str = "ours"
    seed: int = 0
    samples: int = 32
    """Preshapes drawn from the MDN (starts of the optimiser for ``ours``). With 16 draws and 8
    candidates, 8 of 54 ycb-like survey scenes (all tall objects, whose best-scored preshapes
    are often out of the arm's reach) got none; 32 and 32 planned 7 of those 8."""
    max_iterations: int = 60
    """L-BFGS-B iterations (all starts together)."""
    prior_weight: float = 0.5
    paper_faithful: bool = False
    """Drop the table-aware term and check (the paper's objective)."""
    candidates: int = 32
    """Best-ranked preshapes tried for IK, collisions and an arm path (one batched IK)."""
    clearance: float = 0.004
    """m the preshape's robot keeps from the table (and the hand's palm from the box)."""
    path_timeout: float = 2.0
    """s of RRT-Connect per candidate."""
    contact_checks: int = 4
    """Beyond the paper (``ours`` only, off with ``paper_faithful``): feasible candidates (a
    valid arm goal included) are checked by solving Eq. 5 with alpha = 0 on PointSDF from their
    hand joints, and one whose four fingertips do not all reach SDF^'s zero level within
    ``contact_tolerance`` is passed over. After this many such failures the next feasible
    candidate is taken unchecked; if there is none, the best-ranked checked one is. In the
    first full evaluation 20 of 54 contact plans stalled, most with the thumb 4-15 cm short
    (out of its reach from the chosen palm pose). 0 turns the check off."""
    contact_tolerance: float = 0.005
    """m; the worst fingertip |SDF^| the check accepts (issue 6's 5 mm)."""
    lift_height: float = LIFT_HEIGHT
    """m; a candidate whose arm cannot then lift the palm this far straight up is rejected
    (``lift_unreachable``); 0 skips the check."""


def _check_scene(scene: dict, run: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        T = np.asarray(scene["perception"]["T_world_object"], dtype=float)
        size = np.asarray(scene["perception"]["size"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{run}/scene.json: no perceived object frame and size") from None
    if (
        T.shape != (4, 4)
        or size.shape != (3,)
        or not (np.isfinite(T).all() and np.isfinite(size).all())
    ):
        raise InputError(f"{run}/scene.json: perceived object frame or size is malformed")
    return T, size


class _ContactCheck:
    """Eq. 5 with alpha = 0 on PointSDF from a candidate's hand joints (see
    :attr:`PlanPreshapeConfig.contact_checks`); PointSDF is loaded once, on first use."""

    def __init__(self, run_dir: Path, scene: dict, models_dir: Path, seed: int, self_collision):
        from stages.planning.sdf_sources import build_sdf

        self.sdf, _ = build_sdf("pointsdf", scene, run_dir, models_dir, seed)
        self.self_collision = self_collision

    def worst_tip_sdf(self, q_hand: np.ndarray, T_world_palm: np.ndarray) -> float:
        """m; the largest |SDF^| over the four fingertips after the solve."""
        from stages.planning.contact import ContactOptions, solve_contact

        result = solve_contact(
            q_hand,
            T_world_palm,
            self.sdf,
            ContactOptions(alpha="zero"),
            self_collision=self.self_collision,
        )
        return float(np.abs(result.sdf_at_fingertips).max())


def run(config: PlanPreshapeConfig) -> dict:
    """Plan and write ``preshape.json`` into the run folder; returns its record."""
    from stages.models.bundle import POINTSDF_FILE, default_models_dir, load_planning_models
    from stages.planning import preshape_optimiser as po
    from stages.planning.arm_path import ArmPathOptions, ArmPathPlanner
    from stages.robot.arm_ik import ArmIK
    from stages.robot.joints import ARM_HOME
    from stages.robot.kinematics import RobotKinematics
    from stages.robot.lift import plan_lift
    from stages.robot.self_collision import HandSelfCollision
    from stages.sim.world import World

    if config.method not in METHODS:
        raise InputError(f"--method must be one of {', '.join(METHODS)}, got {config.method!r}")
    if config.samples < 1 or config.candidates < 1:
        raise InputError("--samples and --candidates must be at least 1")
    if config.contact_checks < 0:
        raise InputError("--contact-checks must be 0 or more")
    run_dir = Path(config.run)
    t0 = time.perf_counter()
    timing: dict[str, float] = {}
    scene = read_scene(run_dir)
    voxels = read_voxels(run_dir)
    T_world_object, size = _check_scene(scene, run_dir)
    models_dir = Path(config.models) if config.models is not None else default_models_dir()
    models = load_planning_models(models_dir)
    timing["load"] = time.perf_counter() - t0

    # 1. draw from the prior (g for ours, g_pos for B3); optimise (ours)
    t1 = time.perf_counter()
    latent = models.encode(voxels)
    size_t = torch.as_tensor(size, dtype=torch.float32)[None]
    lower, upper = models.lower, models.upper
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
    kin = RobotKinematics()
    table_z = World.default_table_top()
    weights = po.ObjectiveWeights(prior=config.prior_weight, table_aware=not config.paper_faithful)
    objective = po.PreshapeObjective(
        models.h_p,
        models.g,
        kin.hand,
        po.ObjectContext(latent, size_t, T_world_object, table_z),
        weights,
    )
    if config.method == "ours":
        result = po.optimise(objective, x0, lower, upper, config.max_iterations)
        x, total, terms = result.x, result.total, result.terms
        order = np.argsort(-total, kind="stable")
        optimiser = {
            "iterations": result.iterations,
            "evaluations": result.evaluations,
            "message": result.message,
            "total_start": result.total0.tolist(),
        }
    else:  # B3: the draws as they come, no optimisation
        x, terms = x0, po.evaluate(objective, x0)
        total = terms["total"]
        order = np.arange(len(x))
        optimiser = None
    timing["optimise"] = time.perf_counter() - t1

    # 2. the first candidate that is collision-free, reachable and has an arm path
    t2 = time.perf_counter()
    order = order[: config.candidates]
    T_object_palm = po.pose_matrix(torch.as_tensor(x[order, :6])).numpy()
    T_world_palm = T_world_object @ T_object_palm
    q_hands = po.hand_joints(torch.as_tensor(x[order, 6:])).numpy()
    ik = ArmIK(kin, restarts=12).solve(T_world_palm, seed=config.seed, q_preferred=np.zeros(7))
    # the lift must be executable from the grasp configuration too (beyond the paper: 11 of 54
    # executed grasps of the first full evaluation could not lift, a joint at its limit)
    lift = plan_lift(ik.q_arm, config.lift_height, kin) if config.lift_height > 0 else None
    record: dict = {
        "status": "no_preshape",
        "method": config.method,
        "paper_faithful": config.paper_faithful,
        "seed": config.seed,
        "models": str(models_dir),
        "candidates": [],
    }
    chosen = fallback = contact_check = None
    checks_left = (
        config.contact_checks if config.method == "ours" and not config.paper_faithful else 0
    )
    if checks_left and not (models_dir / POINTSDF_FILE).is_file():
        log.warning("plan-preshape: no %s in %s, contact check off", POINTSDF_FILE, models_dir)
        checks_left = 0
    record["contact_checks"] = checks_left
    with HandSelfCollision() as self_collision, World(robot="full", seed=config.seed) as world:

        def make_planner(rank: int) -> ArmPathPlanner:
            options = ArmPathOptions(timeout=config.path_timeout, clearance=config.clearance)
            return ArmPathPlanner(world, T_world_object, size, q_hands[rank], options)

        for rank, k in enumerate(order):
            entry = {
                "rank": rank,
                "sample": int(k),
                "total": float(total[k]),
                "log_hp": float(terms["log_hp"][k]),
                "log_g": float(terms["log_g"][k]),
                "table_penalty": float(terms["table"][k]),
                "box_penalty": float(terms["box"][k]),
            }
            record["candidates"].append(entry)
            if not self_collision.check(q_hands[rank]).free:
                entry["rejected"] = "self_collision"
                continue
            if not ik.reachable[rank]:
                entry["rejected"] = "unreachable"
                continue
            if lift is not None and not lift.reachable[rank]:
                entry["rejected"] = "lift_unreachable"
                entry["lift_height_reached"] = float(lift.height[rank])
                continue
            planner = make_planner(rank)
            table_hit = not planner.clear_of_table(ik.q_arm[rank])
            if table_hit and not config.paper_faithful:
                entry["rejected"] = "table"
                planner.close()
                continue
            if not planner.valid(ik.q_arm[rank], box="goal"):  # as plan() would, but first
                entry["rejected"] = entry["path_status"] = "goal_invalid"
                planner.close()
                continue
            reachable_contact = None
            if checks_left > 0:
                if contact_check is None:
                    contact_check = _ContactCheck(
                        run_dir, scene, models_dir, config.seed, self_collision
                    )
                worst = contact_check.worst_tip_sdf(q_hands[rank], T_world_palm[rank])
                entry["contact_check_worst_sdf_m"] = worst
                reachable_contact = worst <= config.contact_tolerance
                if not reachable_contact:  # only failed checks use up the budget
                    checks_left -= 1
                    entry["rejected"] = "contact_out_of_reach"
            if reachable_contact is False:
                planner.close()
                if fallback is None:
                    fallback = (rank, k, table_hit)
                continue
            path = planner.plan(ARM_HOME, ik.q_arm[rank], seed=config.seed)
            planner.close()
            entry["path_status"] = path.status
            if path.status != "ok":
                entry["rejected"] = path.status
                continue
            chosen = (rank, k, path, table_hit)
            break
        if chosen is None and fallback is not None:  # no candidate passed the contact check
            rank, k, table_hit = fallback
            planner = make_planner(rank)
            path = planner.plan(ARM_HOME, ik.q_arm[rank], seed=config.seed)
            planner.close()
            entry = record["candidates"][rank]
            entry["path_status"] = path.status
            if path.status == "ok":
                entry["rejected"] = None
                entry["fallback"] = True
                chosen = (rank, k, path, table_hit)
            else:
                entry["rejected"] = path.status
    timing["arm"] = time.perf_counter() - t2
    if chosen is not None:
        rank, k, path, table_hit = chosen
        status = "table_collision" if table_hit else "ok"
        record.update(
            status=status,
            T_world_palm=T_world_palm[rank].tolist(),
            T_object_palm=T_object_palm[rank].tolist(),
            palm_pose=palm_pose_vector(T_object_palm[rank]).tolist(),
            preshape_joints=x[k, 6:].tolist(),
            q_hand=q_hands[rank].tolist(),
            q_arm=ik.q_arm[rank].tolist(),
            arm_path=path.q.tolist(),
            path_length=path.length,
            objective={
                "log_hp": float(terms["log_hp"][k]),
                "log_g": float(terms["log_g"][k]),
                "table_penalty": float(terms["table"][k]),
                "box_penalty": float(terms["box"][k]),
                "total": float(total[k]),
                "h_p": math.exp(float(terms["log_hp"][k])),
            },
        )
    elif any(
        c.get("rejected") in ("no_path", "goal_invalid", "start_invalid")
        for c in record["candidates"]
    ):
        record["status"] = "no_path"
    record["optimiser"] = optimiser
    timing["total"] = time.perf_counter() - t0
    record["timing"] = timing
    path_out = write_json_file(run_dir / PRESHAPE_FILE, PRESHAPE_SCHEMA, record)
    inputs = {
        "scene": run_dir / "scene.json",
        "voxels": run_dir / "voxels.npy",
        **{name: models_dir / name for name in models.checksums},
    }
    if contact_check is not None:
        inputs.update({"pointsdf": models_dir / POINTSDF_FILE, "cloud": run_dir / "cloud.ply"})
    write_manifest(path_out, "plan-preshape", config, inputs, config.seed)
    return record
