"""``vtgrasp demo``: the whole pipeline on one object with the shipped checkpoints.

scene (settle, render, perceive) -> plan-preshape (MDN + h_p, L-BFGS-B, RRT-Connect) ->
plan-contact (Eq. 5 on PointSDF) -> execute (controller pi, squeeze, h_c gate, lift), all in
one run folder, each stage through its own files exactly as the separate commands do. Returns
the outcome and the pictures written (rgb.png of the scene, grasp.png, tactile.png, episode.png).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from stages.errors import InputError


@dataclass(frozen=True)
class DemoConfig:
    """One demo run."""

    out: Path = Path("runs/demo")
    """Folder to write into (the run folder is ``out/<object>``)."""
    object: str = "mustard"
    """Object name within the set."""
    objects: str = "ycb-like"
    """Object set (``ycb-like``, ``train``) or a folder of meshes."""
    yaw_deg: float = 30.0
    """Object yaw about world z, degrees."""
    seed: int = 0
    """Seed of every stage of the run (scene noise, planners, BioTac noise)."""
    models: Path | None = None
    """Checkpoints folder; None: the shipped ``data/checkpoints``."""
    physics: Path | None = None
    """Physics config file (TOML / YAML); None: the defaults."""


def _validate(config: DemoConfig) -> None:
    """InputError (one line) for an unknown object, a bad number, physics file or models."""
    from stages.models.bundle import (
        AUTOENCODER_FILE,
        CLASSIFIERS_FILE,
        POINTSDF_FILE,
        default_models_dir,
    )
    from stages.objects.checks import check_physics
    from stages.objects.registry import get_object
    from stages.sim.config import load_sim_config

    if not math.isfinite(config.yaw_deg):
        raise InputError(f"--yaw must be a finite number of degrees, got {config.yaw_deg}")
    if config.seed < 0:
        raise InputError(f"--seed must be 0 or more, got {config.seed}")
    model = get_object(config.objects, config.object)
    check_physics(load_sim_config(config.physics), config.objects, config.physics, model)
    folder = Path(config.models) if config.models is not None else default_models_dir()
    if not folder.is_dir():
        raise InputError(f"models folder not found: {folder}")
    needed = (AUTOENCODER_FILE, CLASSIFIERS_FILE, POINTSDF_FILE)
    missing = [name for name in needed if not (folder / name).is_file()]
    if missing:
        raise InputError(f"models folder {folder} lacks {', '.join(missing)}")


def run(config: DemoConfig, progress: Callable[[str, dict], None] | None = None) -> dict:
    """Run every stage; ``progress(stage, summary)`` is called after each. Returns a summary."""
    from stages import execute, plan_contact, plan_preshape, scene

    _validate(config)  # bad input: one line, before the run folder is cleared or written
    run_dir = Path(config.out) / config.object
    if run_dir.exists():  # a demo always starts from a clean run folder
        for name in ("preshape.json", "contact.json", "outcome.json", "episode.h5"):
            (run_dir / name).unlink(missing_ok=True)
    times: dict[str, float] = {}
    report = progress or (lambda stage, summary: None)

    t = time.perf_counter()
    made = scene.run(
        scene.SceneConfig(
            object=config.object,
            run=run_dir,
            objects=config.objects,
            yaw_deg=config.yaw_deg,
            seed=config.seed,
            physics=config.physics,
        )
    )
    times["scene"] = time.perf_counter() - t
    report("scene", {"points": made.scene["perception"]["n_object_points"]})
    if made.provenance is not None:
        report("object", {"": made.provenance})

    t = time.perf_counter()
    pre = plan_preshape.run(
        plan_preshape.PlanPreshapeConfig(run=run_dir, models=config.models, seed=config.seed)
    )
    times["plan-preshape"] = time.perf_counter() - t
    report("plan-preshape", {"status": pre["status"]})

    t = time.perf_counter()
    con = plan_contact.run(
        plan_contact.PlanContactConfig(run=run_dir, models=config.models, seed=config.seed)
    )
    times["plan-contact"] = time.perf_counter() - t
    report("plan-contact", {"status": con["status"]})

    t = time.perf_counter()
    outcome = execute.run(
        execute.ExecuteConfig(
            run=run_dir, seed=config.seed, models=config.models, physics=config.physics, force=True
        )
    )
    times["execute"] = time.perf_counter() - t
    report("execute", {"status": outcome["status"]})
    names = ("rgb.png", "grasp.png", "tactile.png", "episode.png")
    pictures = [run_dir / n for n in names if (run_dir / n).is_file()]
    return {
        "run": run_dir,
        "preshape": pre,
        "contact": con,
        "outcome": outcome,
        "pictures": pictures,
        "times": times,
    }
