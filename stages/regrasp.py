"""Regrasping after an h_c rejection (beyond the paper; ``vtgrasp execute --regrasp N``).

The paper's controller rejects a grasp whose closed hand h_c scores below the threshold and
stops there. With ``regrasp = N``, a rejected attempt is followed by up to N new attempts,
each in its own run folder ``DIR/regrasp-k/`` holding a copy of the scene: a new preshape
(``plan-preshape`` with seed ``seed + k``: new MDN draws, so a different optimum), a new contact
plan on the same SDF^ source, and a fresh execution (the world is rebuilt from the scene, as if
the hand had opened and backed off). It stops at the first attempt that is not rejected.
``DIR/regrasp.json`` lists the attempts; ``DIR/outcome.json`` stays the first attempt's.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

from stages.io.atomic import write_text

SCENE_FILES = ("scene.json", "rgb.png", "depth.png", "cloud.ply", "voxels.npy", "voxels_full.npy")


def regrasp(
    run: Path,
    first_outcome: dict,
    attempts: int,
    seed: int,
    models: Path | None,
    sdf_source: str,
    execute_attempt: Callable[[Path, int], dict],
) -> list[dict]:
    """Run up to ``attempts`` new attempts after a rejected ``first_outcome``.

    Args:
        run: the first attempt's run folder (with scene and plans).
        first_outcome: its ``outcome.json`` record.
        attempts: N, the most new attempts.
        seed: the first attempt's seed; attempt k plans with ``seed + k``.
        models: checkpoints folder (None: shipped).
        sdf_source: SDF^ source of the contact plans (``pointsdf``, ``visible-mesh``, ...).
        execute_attempt: ``(run_folder, seed) -> outcome`` executes one planned attempt.

    Returns:
        one summary per attempt, the first included.
    """
    from stages import plan_contact, plan_preshape

    run = Path(run)
    history = [
        {
            "attempt": 0,
            "run": str(run),
            "status": first_outcome["status"],
            "success": bool(first_outcome.get("success")),
            "hc_probability": first_outcome.get("hc_probability"),
        }
    ]
    outcome = first_outcome
    for k in range(1, attempts + 1):
        if outcome["status"] != "rejected":
            break
        folder = run / f"regrasp-{k}"
        folder.mkdir(exist_ok=True)
        for name in SCENE_FILES:
            if (run / name).is_file():
                shutil.copy2(run / name, folder / name)
        pre = plan_preshape.run(
            plan_preshape.PlanPreshapeConfig(run=folder, models=models, seed=seed + k)
        )
        con = plan_contact.run(
            plan_contact.PlanContactConfig(run=folder, sdf=sdf_source, models=models, seed=seed + k)
        )
        outcome = execute_attempt(folder, seed + k)
        history.append(
            {
                "attempt": k,
                "run": str(folder),
                "preshape_status": pre["status"],
                "contact_status": con["status"],
                "status": outcome["status"],
                "success": bool(outcome.get("success")),
                "hc_probability": outcome.get("hc_probability"),
            }
        )
    write_text(run / "regrasp.json", json.dumps({"attempts": history}, indent=2) + "\n")
    return history
