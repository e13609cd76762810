"""How well the learned preshape priors g and g_pos cover the preshapes they were trained on.

g and g_pos are the mixture density networks over the 14-number preshape (palm pose in the
perceived object frame, xyz m + URDF roll, pitch, yaw rad, then joints 0 and 1 of each finger,
rad; :mod:`stages.models.mdn`, palm orientation ``euler`` or ``von_mises``:
:mod:`stages.models.palm_orientation`). For each models folder, on the validation split of a
``grasps.h5`` (:func:`stages.io.splits.split_by_object`, the split ``train-classifiers`` uses:
unseen objects), g is scored on every validation row and g_pos on the successful ones
(``label == 1``). For each prior the report holds:

- ``nll_nats``: per-sample negative log-likelihood (nats; a density in m and rad, the von Mises
  angles per rad on the circle, so both representations compare directly): median, p95, max,
  mean; ``nll_trainer_unit``: the same minus the preshape normaliser's log-scale (the unit of the
  trainer's ``val_nll``, whose mean it is): median, p95, mean, ``p95_over_median`` (null unless
  the median is positive) and that ``log_scale``; ``nll_position_joints_nats``: the exact
  11-dim marginal of position and joints (all Gaussian), and ``nll_orientation_part_nats``, the
  14-dim NLL minus it;
- ``components``: per mixture component its mean weight, the median over rows of each
  coordinate's std over its floor (``log_std_floors()``, the model's own floors) and the share
  of rows at the floor (under :data:`FLOOR_MARGIN` times it); ``floor_rad``: the floors of roll,
  pitch and yaw (rad);
- ``coverage_deg``: the geodesic angle (deg) from each row's palm rotation to the nearest of
  ``--draws`` box-bounded draws of the prior for its object (``sample`` within the models'
  training box, a generator seeded with ``--seed``): median, p95, max;
- ``tilt_nll_increase_nats``: the NLL increase (median, p95, max) when every row's preshape is
  moved by pitch -0.5 deg, yaw +0.5 deg or roll +0.5 deg (half the arm IK's 1 deg rotation
  tolerance: a move the robot cannot tell apart), and ``yaw_seam_flip``: the increase when the
  yaw of the rows with ``|yaw| > 3`` rad is negated (the same rotation written across the
  seam when the yaw is +-pi exactly, as collection's side grasps have it);
- with ``--scenes`` (run folders holding ``scene.json`` and ``voxels.npy``, as ``vtgrasp scene``
  writes them), ``scene_filters``: ``--scene-draws`` draws of the prior per scene, as
  ``plan-preshape --method b3`` draws them (seeded with ``--seed``, within the training box and
  the joint limits, in draw order, no optimisation; g drawn in g_pos' place), each put through
  plan-preshape's cheap filters in its order (self-collision, arm reach by the batched IK, lift,
  table, arm goal: the chain before the SDF checks and the arm path), the first rejecting
  filter's reason counted: the pass share and the reasons, over all scenes and per scene.

The JSON: ``schema``; ``data`` (path, sha256, committed rows, the split's fraction and seed,
validation rows, objects and successful rows); ``settings`` (seed, draws, tilt, floor margin);
``scenes`` (the run folders as given); ``models``, one entry per ``--models`` in the order
given: ``folder``, ``checksums`` (sha256 of the loaded checkpoints), ``g`` and ``g_pos`` (each
with ``rows``, ``orientation`` and the entries above; ``rows`` alone when it has none) and
``scene_filters`` (null without ``--scenes``).

The numbers and what they showed: docs/experiments/2026-12-25-g-orientation.md. A part package
does not import the stage modules, so the draw of ``plan-preshape``'s B3 path is rebuilt here
from the same parts (:func:`draw_preshapes`), and its candidate poses come from the function
plan-preshape calls (:func:`stages.planning.preshape_candidates.candidate_poses`); the tests
compare both with ``stages.plan_preshape``'s.

Run ``python -m stages.evaluation.prior_coverage --data GRASPS.h5 --models DIR [--models DIR
...] [--scenes RUN_DIR,RUN_DIR,...] [--val-fraction 0.1] [--split-seed 0] [--seed 0]
[--draws 64] [--scene-draws 32] --out REPORT.json``: it writes the report as JSON (sorted keys,
floats to 6 significant digits, null where not finite; the same inputs give the same file) and
prints a summary table. Bad input (a missing file, a models folder without the priors, a bad
option) is one line on stderr and exit 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stages.errors import InputError

if TYPE_CHECKING:
    import torch

    from stages.models.bundle import PlanningModels
    from stages.models.mdn import MixtureDensityNetwork

SCHEMA = "vtgrasp.prior_coverage/1"
DIMS = (
    "x", "y", "z", "roll", "pitch", "yaw",
    "joint0", "joint1", "joint4", "joint5", "joint8", "joint9", "joint12", "joint13",
)  # fmt: skip
"""Names of the preshape's 14 coordinates (joints by their index in the 16 hand joints)."""
ROLL, PITCH, YAW = 3, 4, 5
POSITION_JOINT_DIMS = (0, 1, 2, *range(6, 14))
"""Coordinates Gaussian under either orientation model: position (m) and joints (rad)."""
FLOOR_MARGIN = 1.05
"""A component's std counts as at its floor below this multiple of it."""
TILT_DEG = 0.5
"""deg; the preshape moves of the tilt test (half the arm IK's rotation tolerance)."""
TILTS = (("pitch_-0.5deg", PITCH, -1.0), ("yaw_+0.5deg", YAW, 1.0), ("roll_+0.5deg", ROLL, 1.0))
"""(name, coordinate, sign of the move) of the tilt test."""
SEAM_YAW = 3.0
"""rad; rows whose |yaw| exceeds it get the yaw-seam flip."""
COVERAGE_DRAWS = 64
SCENE_DRAWS = 32
FILTER_REASONS = ("self_collision", "unreachable", "lift_unreachable", "table", "goal_invalid")
"""The rejection reasons of the cheap filters, in the chain's order."""
PRIORS = ("g", "g_pos")


@dataclass
class Validation:
    """The validation rows of a ``grasps.h5``: ``rows`` (V,) their indices in the file,
    ``voxels`` (V, 32, 32, 32) uint8 partial-view grids, ``size`` (V, 3) m, ``preshape``
    (V, 14) m / rad, ``label`` (V,) {0, 1}; ``committed`` rows in the file, ``objects`` the
    validation objects."""

    path: Path
    rows: np.ndarray
    voxels: np.ndarray
    size: np.ndarray
    preshape: np.ndarray
    label: np.ndarray
    committed: int
    objects: int


def _num(value: float) -> float | None:
    """A float for the JSON: 6 significant digits, None when not finite."""
    value = float(value)
    return float(f"{value:.6g}") if math.isfinite(value) else None


def _stats(values: np.ndarray, keys: tuple[str, ...]) -> dict[str, float | None]:
    """``median``, ``p95``, ``max``, ``mean`` (those of ``keys``) of (N,) values; None if empty."""
    values = np.asarray(values, dtype=float)
    make = {
        "median": lambda a: np.percentile(a, 50),
        "p95": lambda a: np.percentile(a, 95),
        "max": np.max,
        "mean": np.mean,
    }
    return {k: _num(make[k](values)) if len(values) else None for k in keys}


def load_validation(path: Path, val_fraction: float = 0.1, split_seed: int = 0) -> Validation:
    """The validation rows of ``path``'s committed grasps (read in blocks, kept if validation);
    InputError when the file is missing, not a grasp dataset, empty or the split is empty."""
    from stages.io.grasp_dataset import open_grasps
    from stages.io.splits import split_by_object

    with open_grasps(path) as f:
        try:
            n = int(f.attrs["committed"])
            if n == 0:
                raise InputError(f"{path}: the dataset holds no grasps")
            names = np.asarray(f["object_name"].asstr()[:n])
            _, val = split_by_object(names, val_fraction, split_seed)
            parts: dict[str, list[np.ndarray]] = {k: [] for k in ("voxels", "size", "pose", "q")}
            columns = {"voxels": "voxels", "size": "size", "pose": "palm_pose"}
            columns["q"] = "preshape_joints"
            for start in range(0, n, 256):
                keep = val[(val >= start) & (val < start + 256)] - start
                for key, column in columns.items():
                    parts[key].append(f[column][start : min(start + 256, n)][keep])
            label = f["label"][:n][val].astype(np.int64)
        except (KeyError, OSError) as err:
            raise InputError(f"{path}: not a readable grasp dataset ({err})") from None
    joined = {k: np.concatenate(v) for k, v in parts.items()}
    preshape = np.concatenate([joined["pose"], joined["q"]], axis=1).astype(np.float32)
    return Validation(
        Path(path),
        val,
        joined["voxels"],
        joined["size"].astype(np.float32),
        preshape,
        label,
        n,
        len(set(names[val].tolist())),
    )


def load_models(folder: Path) -> PlanningModels:
    """The planning models of ``folder``; InputError (one line) when it has no loadable
    ``autoencoder.pt`` and ``classifiers.pt`` with g and g_pos."""
    from stages.models.bundle import load_planning_models

    try:
        return load_planning_models(folder)
    except (KeyError, RuntimeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise InputError(f"{folder}: no loadable priors g and g_pos ({first})") from None


def encode(encoder, voxels: np.ndarray, batch: int = 256) -> torch.Tensor:
    """(V, 100) latents of (V, 32, 32, 32) grids, in batches."""
    import torch

    with torch.no_grad():
        parts = [
            encoder.encode(torch.as_tensor(voxels[s : s + batch], dtype=torch.float32)[:, None])
            for s in range(0, len(voxels), batch)
        ]
    return torch.cat(parts) if parts else torch.zeros((0, encoder.latent_dim))


def marginal_nll(
    prior: MixtureDensityNetwork, latent, size, x, dims: tuple[int, ...] = POSITION_JOINT_DIMS
) -> torch.Tensor:
    """(B,) NLL (nats) of the Gaussian coordinates ``dims`` of (B, 14) preshapes alone: the
    mixture's exact marginal (latent (B, 100), size (B, 3) m)."""
    import torch

    from stages.models.palm_orientation import LOG_2PI

    d = list(dims)
    logits, means, log_stds = prior(latent, size)
    z = (x[:, None, d] - means[..., d]) * torch.exp(-log_stds[..., d])
    per_component = (-0.5 * z**2 - log_stds[..., d] - 0.5 * LOG_2PI).sum(dim=-1)
    return -torch.logsumexp(torch.log_softmax(logits, dim=1) + per_component, dim=1)


def nll_report(prior: MixtureDensityNetwork, latent, size, x) -> dict[str, Any]:
    """The NLL entries of one prior's report (module docstring) for (B, 14) preshapes ``x``."""
    import torch

    with torch.no_grad():
        nll = -prior.log_prob(latent, size, x).double().numpy()
        rest = marginal_nll(prior, latent, size, x).double().numpy()
    log_scale = float(prior.preshape_normaliser.log_scale())
    trainer = nll - log_scale
    median, p95 = np.percentile(trainer, 50), np.percentile(trainer, 95)
    return {
        "nll_nats": _stats(nll, ("median", "p95", "max", "mean")),
        "nll_trainer_unit": {
            **_stats(trainer, ("median", "p95", "mean")),
            "p95_over_median": _num(p95 / median) if median > 0 else None,
            "log_scale": _num(log_scale),
        },
        "nll_position_joints_nats": _stats(rest, ("median", "p95", "mean")),
        "nll_orientation_part_nats": _stats(nll - rest, ("median", "p95")),
    }


def component_report(prior: MixtureDensityNetwork, latent, size) -> dict[str, Any]:
    """``components`` (per component: ``mean_weight``, ``median_std_over_floor`` and
    ``share_at_floor`` per coordinate) and ``floor_rad`` (roll, pitch, yaw) of one prior."""
    import torch

    with torch.no_grad():
        logits, _, log_stds = prior(latent, size)
        floors = prior.log_std_floors()
    weight = torch.softmax(logits, dim=1).double().numpy()
    ratio = (log_stds - floors).exp().double().numpy()  # (B, K, 14) std / floor
    components = []
    for k in range(prior.n_components):
        components.append(
            {
                "index": k,
                "mean_weight": _num(weight[:, k].mean()),
                "median_std_over_floor": {
                    d: _num(np.median(ratio[:, k, i])) for i, d in enumerate(DIMS)
                },
                "share_at_floor": {
                    d: _num((ratio[:, k, i] < FLOOR_MARGIN).mean()) for i, d in enumerate(DIMS)
                },
            }
        )
    angles = ((ROLL, "roll"), (PITCH, "pitch"), (YAW, "yaw"))
    floor_rad = {d: _num(math.exp(float(floors[i]))) for i, d in angles}
    return {"components": components, "floor_rad": floor_rad}


def coverage_angles(
    prior: MixtureDensityNetwork, latent, size, x, lower, upper, draws: int, seed: int
) -> np.ndarray:
    """(B,) rad: the geodesic angle from each row's palm rotation (URDF rpy of (B, 14) ``x``)
    to the nearest of ``draws`` draws of ``prior`` within ``[lower, upper]`` (14,) for its
    object, drawn with a generator seeded with ``seed``."""
    import torch
    from scipy.spatial.transform import Rotation

    generator = torch.Generator().manual_seed(seed)
    bounds = [torch.as_tensor(np.asarray(b), dtype=torch.float32) for b in (lower, upper)]
    drawn = prior.sample(latent, size, draws, generator, *bounds)  # (B, draws, 14)
    rpy_drawn = drawn[..., 3:6].double().numpy().reshape(-1, 3)
    rpy_rows = np.repeat(x[:, 3:6].double().numpy(), draws, axis=0)
    relative = Rotation.from_euler("xyz", rpy_drawn) * Rotation.from_euler("xyz", rpy_rows).inv()
    return relative.magnitude().reshape(len(x), draws).min(axis=1)


def tilt_report(prior: MixtureDensityNetwork, latent, size, x) -> dict[str, Any]:
    """NLL increases (nats) of (B, 14) preshapes ``x`` moved by :data:`TILTS`, and of the yaw
    flipped across the seam for the rows with ``|yaw| >`` :data:`SEAM_YAW`."""
    import torch

    out: dict[str, Any] = {}
    with torch.no_grad():
        base = -prior.log_prob(latent, size, x)
        for name, dim, sign in TILTS:
            moved = x.clone()
            moved[:, dim] += sign * math.radians(TILT_DEG)
            increase = (-prior.log_prob(latent, size, moved) - base).double().numpy()
            out[name] = _stats(increase, ("median", "p95", "max"))
        seam = x[:, YAW].abs() > SEAM_YAW
        flipped = x[seam].clone()
        flipped[:, YAW] = -flipped[:, YAW]
        increase = np.zeros(0)
        if bool(seam.any()):
            moved_nll = -prior.log_prob(latent[seam], size[seam], flipped)
            increase = (moved_nll - base[seam]).double().numpy()
    out["yaw_seam_flip"] = {"rows": int(seam.sum()), **_stats(increase, ("median", "max"))}
    return out


def prior_report(
    prior: MixtureDensityNetwork,
    latent,
    size,
    x,
    lower: np.ndarray,
    upper: np.ndarray,
    draws: int = COVERAGE_DRAWS,
    seed: int = 0,
) -> dict[str, Any]:
    """One prior's report (module docstring) on latent (B, 100), size (B, 3) m and preshapes
    (B, 14) m / rad; ``lower`` / ``upper`` (14,) the box of the coverage draws."""
    report: dict[str, Any] = {"rows": len(x), "orientation": prior.orientation}
    if len(x) == 0:
        return report
    report.update(nll_report(prior, latent, size, x))
    report.update(component_report(prior, latent, size))
    cover = np.degrees(coverage_angles(prior, latent, size, x, lower, upper, draws, seed))
    report["coverage_deg"] = _stats(cover, ("median", "p95", "max"))
    report["tilt_nll_increase_nats"] = tilt_report(prior, latent, size, x)
    return report


# ------------------------------------------------------------------------------------------
# plan-preshape's cheap filters on the draws of a prior


def draw_preshapes(
    models: PlanningModels, prior: MixtureDensityNetwork, voxels, size, draws: int, seed: int
) -> np.ndarray:
    """(draws, 14) preshapes of ``prior`` for one scene (voxels (32, 32, 32), size (3,) m), as
    ``plan-preshape --method b3`` draws them: within the training box and the joint limits,
    a generator seeded with ``seed``, in draw order."""
    import torch

    from stages.planning import preshape_optimiser as po

    latent = models.encode(voxels)
    size_t = torch.as_tensor(size, dtype=torch.float32)[None]
    lower, upper = po.within_joint_limits(models.lower, models.upper)
    generator = torch.Generator().manual_seed(seed)
    drawn = prior.sample(
        latent,
        size_t,
        draws,
        generator=generator,
        lower=torch.as_tensor(lower, dtype=torch.float32),
        upper=torch.as_tensor(upper, dtype=torch.float32),
    )
    return drawn[0].double().numpy()


@dataclass
class Poses:
    """Candidate poses of (C, 14) preshapes in draw order: ``T_world_palm`` (C, 4, 4),
    ``q_hands`` (C, 16) rad, the batched arm IK ``ik`` and the lift plan ``lift``."""

    T_world_palm: np.ndarray
    q_hands: np.ndarray
    ik: Any
    lift: Any


def candidate_poses(x: np.ndarray, T_world_object: np.ndarray, kin, seed: int) -> Poses:
    """The palm poses and hand joints of (C, 14) preshapes ``x``, one batched arm IK of them
    and the lift from each IK solution, as ``plan-preshape`` makes them
    (:func:`stages.planning.preshape_candidates.candidate_poses`)."""
    from stages.episode.config import LIFT_HEIGHT
    from stages.planning.preshape_candidates import candidate_poses as plan_candidate_poses

    _, T_world_palm, q_hands, ik, lift = plan_candidate_poses(
        x, T_world_object, kin, seed, LIFT_HEIGHT
    )
    return Poses(T_world_palm, q_hands, ik, lift)


def screen(poses: Poses, T_world_object, size, seed: int) -> dict[str, int]:
    """Counts of ``pass`` and of each first rejecting reason over the candidates of ``poses``
    through self-collision, arm reach, lift, table and arm goal (plan-preshape's order)."""
    import functools

    from stages.planning import preshape_candidates as pc
    from stages.planning.arm_path import ArmPathOptions, ArmPathPlanner
    from stages.robot.self_collision import HandSelfCollision
    from stages.sim.world import World

    counts = dict.fromkeys(("pass", *FILTER_REASONS), 0)
    with HandSelfCollision() as self_collision, World(robot="full", seed=seed) as world:

        def make_planner(rank: int) -> ArmPathPlanner:
            options = ArmPathOptions(clearance=pc.PRESHAPE_CLEARANCE)
            return ArmPathPlanner(world, T_world_object, size, poses.q_hands[rank], options, None)

        filters = [
            pc.SelfCollisionFilter(self_collision),
            pc.ArmReachFilter(poses.ik.reachable),
            pc.LiftFilter(poses.lift),
            pc.TableFilter(reject=True),
            pc.ArmGoalFilter(),
        ]
        for rank in range(len(poses.q_hands)):
            candidate = pc.Candidate(
                rank=rank,
                sample=rank,
                q_hand=poses.q_hands[rank],
                T_world_palm=poses.T_world_palm[rank],
                q_arm=poses.ik.q_arm[rank],
                entry={},
                make_planner=functools.partial(make_planner, rank),
            )
            _, rejection = pc._apply(candidate, filters)
            reason = "pass" if rejection is None else rejection.reason
            counts[reason] = counts.get(reason, 0) + 1
    return counts


@dataclass
class Scene:
    """A run folder's perceived scene: ``voxels`` (32, 32, 32), the box ``T_world_object``
    (4, 4) and ``size`` (3,) m."""

    folder: Path
    voxels: np.ndarray
    T_world_object: np.ndarray
    size: np.ndarray


def read_scene_folder(folder: Path) -> Scene:
    """The perceived scene of a run folder; InputError when a file is missing or malformed."""
    from stages.io.run_files import read_scene, read_voxels

    folder = Path(folder)
    scene = read_scene(folder)
    from stages.io.run_files import perceived_box

    T_world_object, size = perceived_box(scene, folder)
    return Scene(folder, read_voxels(folder), T_world_object, size)


def _share(counts: dict[str, int]) -> dict[str, Any]:
    total = sum(counts.values())
    return {
        "draws": total,
        "passed": counts.get("pass", 0),
        "pass_share": _num(counts.get("pass", 0) / total) if total else None,
        "reasons": {k: v for k, v in counts.items() if k != "pass"},
    }


def scene_filters(
    models: PlanningModels, scenes: list[Scene], draws: int = SCENE_DRAWS, seed: int = 0
) -> dict[str, Any]:
    """Per prior, the pass share and the reasons of its draws through the cheap filters, over
    all ``scenes`` and per scene (keyed by the folder as given)."""
    from stages.robot.kinematics import shared_robot_kinematics

    kin = shared_robot_kinematics()
    out: dict[str, Any] = {}
    for name in PRIORS:
        total = dict.fromkeys(("pass", *FILTER_REASONS), 0)
        per_scene = {}
        for scene in scenes:
            x = draw_preshapes(models, getattr(models, name), scene.voxels, scene.size, draws, seed)
            poses = candidate_poses(x, scene.T_world_object, kin, seed)
            counts = screen(poses, scene.T_world_object, scene.size, seed)
            per_scene[str(scene.folder)] = _share(counts)
            for k, v in counts.items():
                total[k] = total.get(k, 0) + v
        out[name] = {**_share(total), "per_scene": per_scene}
    return out


# ------------------------------------------------------------------------------------------
# the report and the command


def models_report(
    folder: Path, models: PlanningModels, val: Validation, draws: int, seed: int
) -> dict[str, Any]:
    """Both priors' reports (g on every validation row, g_pos on the successful ones)."""
    import torch

    latent = encode(models.encoder, val.voxels)
    size, x = torch.as_tensor(val.size), torch.as_tensor(val.preshape)
    out: dict[str, Any] = {"folder": str(folder), "checksums": dict(models.checksums)}
    for name, keep in (("g", np.ones(len(x), bool)), ("g_pos", val.label == 1)):
        k = torch.as_tensor(keep)
        prior = getattr(models, name)
        out[name] = prior_report(
            prior, latent[k], size[k], x[k], models.lower, models.upper, draws, seed
        )
    return out


def build_report(
    data: Path,
    models_dirs: list[Path],
    scene_dirs: list[Path] | None = None,
    val_fraction: float = 0.1,
    split_seed: int = 0,
    seed: int = 0,
    draws: int = COVERAGE_DRAWS,
    scene_draws: int = SCENE_DRAWS,
) -> dict[str, Any]:
    """The whole report (module docstring); every input is read before anything is computed,
    so bad input fails at once (InputError)."""
    from stages.io.manifest import sha256_file

    if draws < 1 or scene_draws < 1:
        raise InputError("--draws and --scene-draws must be at least 1")
    val = load_validation(Path(data), val_fraction, split_seed)
    loaded = [(Path(d), load_models(Path(d))) for d in models_dirs]
    scenes = [read_scene_folder(Path(s)) for s in scene_dirs or []]
    if len({str(s.folder) for s in scenes}) < len(scenes):
        raise InputError("--scenes names a run folder twice")
    report: dict[str, Any] = {
        "schema": SCHEMA,
        "data": {
            "path": str(data),
            "sha256": sha256_file(data),
            "committed_rows": val.committed,
            "val_fraction": val_fraction,
            "split_seed": split_seed,
            "val_rows": len(val.rows),
            "val_objects": val.objects,
            "val_positive_rows": int((val.label == 1).sum()),
        },
        "settings": {
            "seed": seed,
            "coverage_draws": draws,
            "scene_draws": scene_draws,
            "tilt_deg": TILT_DEG,
            "floor_margin": FLOOR_MARGIN,
            "seam_yaw_rad": SEAM_YAW,
        },
        "scenes": [str(s.folder) for s in scenes],
        "models": [],
    }
    for folder, models in loaded:
        entry = models_report(folder, models, val, draws, seed)
        entry["scene_filters"] = (
            scene_filters(models, scenes, scene_draws, seed) if scenes else None
        )
        report["models"].append(entry)
    return report


def _fmt(value, spec: str, width: int) -> str:
    """``value`` in ``spec`` right-aligned in ``width`` (3 significant digits when it would not
    fit; ``-`` for None)."""
    if value is None:
        return f"{'-':>{width}}"
    text = f"{value:{width}{spec}}"
    return text if len(text) <= width else f"{value:{width}.3g}"


def _dominant(prior: dict) -> dict:
    return max(prior["components"], key=lambda c: (c["mean_weight"] or 0.0, -c["index"]))


def summary_lines(report: dict[str, Any]) -> list[str]:
    """A plain-text table of the report: one row per models folder and prior."""
    d = report["data"]
    lines = [
        f"{d['path']}: {d['committed_rows']} grasps; validation {d['val_rows']} rows on "
        f"{d['val_objects']} objects ({d['val_positive_rows']} successful), split seed "
        f"{d['split_seed']}",
        "NLL in nats (trainer's unit: minus the normaliser's log-scale); coverage: deg to the "
        f"nearest of {report['settings']['coverage_draws']} draws; tilt: median NLL increase "
        "(nats) at 0.5 deg; dominant component's std / floor",
        f"{'prior':<6} {'orient.':<9} {'rows':>5} {'NLL med':>8} {'p95':>8} {'max':>8} "
        f"{'unit med':>8} {'p95':>8} {'ratio':>6} {'cov med':>7} {'p95':>6} {'pitch':>9} "
        f"{'yaw':>9} {'roll':>7} {'weight':>6} {'pitch':>6} {'yaw':>6}",
    ]
    for entry in report["models"]:
        lines.append(f"models {entry['folder']}")
        for name in PRIORS:
            p = entry[name]
            if not p["rows"]:
                lines.append(f"{name:<6} {p['orientation']:<9} {0:>5}  (no rows)")
                continue
            nll, unit, cov = p["nll_nats"], p["nll_trainer_unit"], p["coverage_deg"]
            tilt, comp = p["tilt_nll_increase_nats"], _dominant(p)
            ratio = comp["median_std_over_floor"]
            lines.append(
                f"{name:<6} {p['orientation']:<9} {p['rows']:>5} {_fmt(nll['median'], '.2f', 8)} "
                f"{_fmt(nll['p95'], '.2f', 8)} {_fmt(nll['max'], '.2f', 8)} "
                f"{_fmt(unit['median'], '.2f', 8)} {_fmt(unit['p95'], '.2f', 8)} "
                f"{_fmt(unit['p95_over_median'], '.2f', 6)} {_fmt(cov['median'], '.2f', 7)} "
                f"{_fmt(cov['p95'], '.2f', 6)} {_fmt(tilt['pitch_-0.5deg']['median'], '.3g', 9)} "
                f"{_fmt(tilt['yaw_+0.5deg']['median'], '.3g', 9)} "
                f"{_fmt(tilt['roll_+0.5deg']['median'], '.2g', 7)} "
                f"{_fmt(comp['mean_weight'], '.3f', 6)} {_fmt(ratio['pitch'], '.2f', 6)} "
                f"{_fmt(ratio['yaw'], '.2f', 6)}"
            )
        lines.extend(_filter_lines(entry.get("scene_filters"), len(report["scenes"])))
    return lines


def _filter_lines(filters: dict | None, scenes: int) -> list[str]:
    if not filters:
        return []
    lines = []
    for name in PRIORS:
        f = filters[name]
        share = f"{100 * f['pass_share']:.1f} %" if f["pass_share"] is not None else "-"
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(f["reasons"].items()))
        lines.append(
            f"  filters, {name} ({scenes} scenes, {f['draws']} draws): pass {share} "
            f"({f['passed']}); {reasons}"
        )
    return lines


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are InputErrors (one line, exit 2)."""

    def error(self, message: str):  # type: ignore[override]
        usage = " ".join(self.format_usage().split()[1:])
        raise InputError(f"{message} (usage: {usage})")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m stages.evaluation.prior_coverage", description=__doc__.split("\n")[0]
    )
    p.add_argument("--data", type=Path, required=True, help="grasps.h5")
    p.add_argument("--models", type=Path, action="append", required=True, help="models folder")
    p.add_argument("--scenes", default=None, help="run folders, comma-separated")
    p.add_argument("--val-fraction", type=float, default=0.1)
    p.add_argument("--split-seed", type=int, default=0)
    p.add_argument("--seed", type=int, default=0, help="seeds the draws")
    p.add_argument("--draws", type=int, default=COVERAGE_DRAWS, help="coverage draws per row")
    p.add_argument("--scene-draws", type=int, default=SCENE_DRAWS, help="draws per scene")
    p.add_argument("--out", type=Path, required=True, help="the report (JSON)")
    return p


def main(argv: list[str]) -> int:
    import torch

    from stages.io.atomic import write_text
    from stages.quiet import import_pybullet_quietly

    torch.set_num_threads(1)
    try:
        args = _parser().parse_args(argv)
        if args.out.is_dir():
            raise InputError(f"--out {args.out} is a folder")
        scenes = [Path(s) for s in args.scenes.split(",") if s] if args.scenes else None
        if scenes:
            import_pybullet_quietly()  # its banner would go to stderr
        report = build_report(
            args.data,
            args.models,
            scenes,
            args.val_fraction,
            args.split_seed,
            args.seed,
            args.draws,
            args.scene_draws,
        )
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    try:
        write_text(args.out, json.dumps(report, indent=2, sort_keys=True) + "\n")
    except OSError as err:  # a folder the file system refuses: nothing is half-written
        print(f"error: cannot write {args.out}: {err.strerror or err}", file=sys.stderr)
        return 2
    print("\n".join(summary_lines(report)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
