"""Planning survey (issue 6): plan-preshape and plan-contact over many scenes, no execution.

``python -m stages.planning_survey SCENES_DIR MODELS_DIR OUT.json`` plans, for every
run folder under SCENES_DIR that holds a ``scene.json``, a preshape with the table-aware
objective (default) and with ``--paper-faithful``, and a contact plan on PointSDF from the
table-aware preshape. Each plan goes into its own copy of the run folder
(``<scene>/survey-<variant>/``). It reports per variant how many scenes got an ``ok`` preshape
(collision-free, reachable, with an arm path), the statuses of the others, how many contact
plans put all four fingertips within 5 mm of SDF^'s zero level, and the median and 90th
percentile planning times.
"""

from __future__ import annotations

import json
import shutil
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from stages.io.run_files import SCENE_FILES


def _copy_scene(scene_dir: Path, name: str) -> Path:
    target = scene_dir / f"survey-{name}"
    target.mkdir(exist_ok=True)
    for f in SCENE_FILES:
        if (scene_dir / f).is_file():
            shutil.copy2(scene_dir / f, target / f)
    return target


def survey(scenes: Path, models: Path) -> dict:
    import torch

    from stages import plan_contact, plan_preshape

    torch.set_num_threads(1)
    rows = []
    for scene_dir in sorted(p.parent for p in Path(scenes).glob("*/scene.json")):
        row = {"scene": scene_dir.name}
        for variant, faithful in (("table-aware", False), ("paper-faithful", True)):
            run = _copy_scene(scene_dir, variant)
            pre = plan_preshape.run(
                plan_preshape.PlanPreshapeConfig(run=run, models=models, paper_faithful=faithful)
            )
            row[variant] = {"status": pre["status"], "time": pre["timing"]["total"]}
            if not faithful:
                con = plan_contact.run(plan_contact.PlanContactConfig(run=run, models=models))
                tips = np.abs(con.get("sdf_at_fingertips", [np.inf] * 4))
                row["contact"] = {
                    "status": con["status"],
                    "within_5mm": bool(tips.max() < 5e-3),
                    "worst_mm": float(tips.max() * 1e3),
                    "time": con["timing"].get("solve", np.nan),
                }
        rows.append(row)
        print(json.dumps(row), flush=True)
    summary: dict = {"scenes": len(rows)}
    for variant in ("table-aware", "paper-faithful"):
        statuses = Counter(r[variant]["status"] for r in rows)
        times = np.array([r[variant]["time"] for r in rows])
        summary[variant] = {
            "ok": statuses["ok"],
            "statuses": dict(statuses),
            "time_median_s": float(np.median(times)),
            "time_p90_s": float(np.percentile(times, 90)),
        }
    planned = [r["contact"] for r in rows if r["contact"]["status"] != "no_preshape"]
    solve = np.array([c["time"] for c in planned]) if planned else np.array([np.nan])
    summary["contact"] = {
        "planned": len(planned),
        "within_5mm": sum(c["within_5mm"] for c in planned),
        "statuses": dict(Counter(c["status"] for c in planned)),
        "solve_median_s": float(np.median(solve)),
        "solve_p90_s": float(np.percentile(solve, 90)),
    }
    return {"summary": summary, "rows": rows}


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__.splitlines()[2], file=sys.stderr)
        return 2
    result = survey(Path(argv[0]), Path(argv[1]))
    Path(argv[2]).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result["summary"], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
