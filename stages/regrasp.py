"""Regrasping after an h_c rejection (beyond the paper; ``vtgrasp execute --regrasp N``).

The paper's controller rejects a grasp whose closed hand h_c scores below the threshold and
stops there. With ``regrasp = N``, a rejected attempt is followed by up to N new attempts,
each in its own run folder ``DIR/regrasp-k/`` holding a copy of the scene: a new preshape
(``plan-preshape`` with seed ``seed + k`` and every other option of the first attempt's
plan, as its ``preshape.json`` manifest records them: new draws, so a different optimum), a
new contact plan with every option of the first one (its ``contact.json`` manifest), and a
fresh execution with the same settings (the world is rebuilt from the scene, as if the hand
had opened and backed off). It stops at the first attempt that is not rejected.
``DIR/regrasp.json`` lists the attempts; ``DIR/outcome.json`` stays the first attempt's. A
first preshape that no plan-preshape method made (the oracle's) is not replanned.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path

from stages.io.atomic import write_text
from stages.io.run_files import REGRASP_FILE, SCENE_FILES, read_preshape


def regrasp(config, first_outcome: dict) -> list[dict]:
    """Run up to ``config.regrasp`` new attempts after a rejected ``first_outcome``.

    Args:
        config: the first attempt's :class:`stages.execute.ExecuteConfig` (its run folder
            holds the scene and the plans); attempt k plans and executes with ``seed + k``.
        first_outcome: its ``outcome.json`` record.

    Returns:
        one summary per attempt, the first included (also written to ``regrasp.json``).
    """
    from stages import execute, plan_contact, plan_preshape

    run = Path(config.run)
    first_preshape = read_preshape(run)
    recorded = plan_preshape.recorded_config(run)  # every plan-preshape option of the first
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
    replannable = first_preshape.get("method", "ours") in plan_preshape.METHODS
    for k in range(1, config.regrasp + 1 if replannable else 1):
        if outcome["status"] != "rejected":
            break
        folder = run / f"regrasp-{k}"
        folder.mkdir(exist_ok=True)
        for name in SCENE_FILES:
            if (run / name).is_file():
                shutil.copy2(run / name, folder / name)
        seed = config.seed + k
        pre = plan_preshape.run(
            plan_preshape.replan_config(first_preshape, folder, config.models, seed, recorded)
        )
        con = plan_contact.run(plan_contact.replan_config(run, folder, config.models, seed))
        outcome = execute.execute_once(replace(config, run=folder, seed=seed, regrasp=0))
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
    write_text(run / REGRASP_FILE, json.dumps({"attempts": history}, indent=2) + "\n")
    return history
