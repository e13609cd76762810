"""The speed figures of issue 15, measured on the pipeline's own entry points.

``python tests/benchmarks/figures.py OUT.json [--baseline COMMIT] [--scenes DIR] [--collect N]``
measures, with the stages of this checkout (or of ``--code DIR``) and, with ``--baseline``, first
with those of an older commit (a temporary ``git worktree``, in the same run: ``make bench``
writes both as ``previous`` and ``current``):

- ``plan_preshape_s``: ``plan_preshape.run`` on every survey scene (the grasping experiment's
  18 objects x 3 yaws, built once with ``stages.scene`` and evaluate's scene seeds), wall time
  excluding process start, and how many were feasible (status ``ok``);
- ``plan_contact_solve_s``: ``plan_contact.run`` (PointSDF) on those preshapes, its
  ``timing.solve``, and how many plans put every fingertip within 5 mm of SDF^'s zero level;
- ``gradient_step_ms``: the closing controller's SDF^ gradient step on a scene's PointSDF;
- ``pointsdf_points_per_s``: PointSDF queries with gradients, 32,768 points, one thread;
- ``collect_grasps_per_s`` (with ``--collect N``): ``vtgrasp collect --objects train --grasps N
  --workers 2`` end to end, whole process.

Only stable public entry points are used, so that one script times every implementation. The
planning figures run on one torch thread in this process (plan-preshape's OMPL is seeded once
per process, so repeated plans may differ from evaluate's; their timing does not).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _median(xs):
    """The median of ``xs``, None when empty."""
    return statistics.median(xs) if xs else None


def _scenes(folder: Path) -> list[Path]:
    """The 54 survey scenes under ``folder`` (built when missing)."""
    from stages import scene as scene_stage
    from stages.evaluation.experiments import scene_seed, yaw_label, yaws
    from stages.objects.registry import load_object_set

    runs = []
    for name in load_object_set("ycb-like"):
        for yaw in yaws(3):
            run = folder / name / yaw_label(yaw)
            if not (run / "scene.json").is_file():
                scene_stage.run(
                    scene_stage.SceneConfig(
                        object=name, run=run, yaw_deg=yaw, seed=scene_seed(0, name, yaw)
                    )
                )
            runs.append(run)
    return runs


def planning(scenes: list[Path], models: Path, work: Path) -> dict:
    import numpy as np
    import torch

    from stages import plan_contact, plan_preshape

    torch.set_num_threads(1)
    pre_t, con_t, feasible, within = [], [], 0, 0
    for scene in scenes:
        run = work / scene.parent.name / scene.name
        shutil.rmtree(run, ignore_errors=True)
        shutil.copytree(scene, run)
        for name in ("preshape.json", "contact.json"):
            for f in run.glob(name + "*"):
                f.unlink()
        t0 = time.perf_counter()
        pre = plan_preshape.run(plan_preshape.PlanPreshapeConfig(run=run, models=models))
        pre_t.append(time.perf_counter() - t0)
        if pre["status"] != "ok":
            continue
        feasible += 1
        con = plan_contact.run(plan_contact.PlanContactConfig(run=run, models=models))
        con_t.append(float(con["timing"]["solve"]))
        tips = np.abs(np.asarray(con.get("sdf_at_fingertips", [np.inf] * 4), dtype=float))
        within += bool(tips.max() < 5e-3)
        print(f"{scene.parent.name}/{scene.name}: {pre_t[-1]:.2f} s, {con_t[-1]:.3f} s", flush=True)
    return {
        "scenes": len(scenes),
        "plan_preshape_s": {"median": _median(pre_t), "max": max(pre_t), "feasible": feasible},
        "plan_contact_solve_s": {
            "median": _median(con_t),
            "max": max(con_t) if con_t else None,
            "plans": len(con_t),
            "within_5mm": within,
        },
    }


def controller_and_pointsdf(scene: Path, models: Path) -> dict:
    import numpy as np
    import torch
    import trimesh

    from stages.control.closing import VisualTactileController
    from stages.control.trajectory import plan_finger_trajectories
    from stages.models.pointsdf import PointSDFField, load_pointsdf
    from stages.robot.joints import HAND_OPEN
    from stages.robot.kinematics import HandKinematics

    torch.set_num_threads(1)
    cloud = np.asarray(trimesh.load(scene / "cloud.ply").vertices, dtype=float)
    field = PointSDFField(load_pointsdf(models / "pointsdf.pt"), cloud)
    centre = cloud.mean(axis=0)
    T_world_palm = np.eye(4)
    T_world_palm[:3, 3] = centre + [-0.1, 0.0, 0.05]
    goal = HAND_OPEN.copy()
    goal[[1, 2, 5, 6, 9, 10, 13, 14]] += 0.5
    plan = plan_finger_trajectories(HAND_OPEN, goal)
    pi = VisualTactileController(plan.waypoints, T_world_palm, field, HandKinematics())
    fingers = np.ones(4, dtype=bool)
    for _ in range(10):
        pi.sdf_gradient_step(goal, fingers)
    n = 300
    t0 = time.perf_counter()
    for _ in range(n):
        pi.sdf_gradient_step(goal, fingers)
    step_ms = (time.perf_counter() - t0) / n * 1e3
    points = centre + np.random.default_rng(0).normal(scale=0.04, size=(32768, 3))
    field.query(points[:1024])
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        field.query(points)
        best = min(best, time.perf_counter() - t0)
    return {"gradient_step_ms": step_ms, "pointsdf_points_per_s": len(points) / best}


def collection(code: Path, grasps: int, work: Path) -> dict:
    out = work / "collect.h5"
    out.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "vtgrasp_cli", "collect", "--objects", "train"]
    cmd += ["--grasps", str(grasps), "--workers", "2", "--out", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=code, check=True, env={**os.environ, "PYTHONPATH": str(code)})
    seconds = time.perf_counter() - t0
    rate = grasps / seconds
    return {"collect_grasps": grasps, "collect_s": seconds, "collect_grasps_per_s": rate}


TARGETS = {
    "collect_grasps_per_s": ">= 1.5",
    "plan_contact_solve_s.median": "<= 0.2 (with >= 52/53 plans within 5 mm)",
    "plan_preshape_s.median": "<= 1.0 (with >= 53/54 feasible)",
    "gradient_step_ms": "<= 5",
    "pointsdf_points_per_s": ">= 200000",
}
"""Issue 15's targets, written next to the figures."""


def _commit(code: Path) -> str:
    out = subprocess.run(
        ["git", "-C", str(code), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    )
    return out.stdout.strip() or "unknown"


def _measure(code: Path, scenes: Path, collect: int, limit: int) -> dict:
    """The figures of the checkout ``code``, measured in a fresh process (its own imports)."""
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        cmd = [sys.executable, __file__, out.name, "--code", str(code), "--scenes", str(scenes)]
        cmd += ["--collect", str(collect), "--limit", str(limit)]
        subprocess.run(cmd, check=True)
        return json.loads(Path(out.name).read_text())


def compare(baseline: str, scenes: Path, collect: int, limit: int) -> dict:
    """The figures of commit ``baseline`` (a temporary ``git worktree``) and of this checkout,
    one after the other in this run, on the same scenes."""
    repo = Path(__file__).resolve().parents[2]
    _scenes(scenes)  # built once, by this checkout
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "-C", str(repo), "worktree", "add", "--detach", str(old), baseline],
            check=True,
            capture_output=True,
        )
        try:
            previous = _measure(old, scenes, collect, limit)
        finally:
            subprocess.run(["git", "-C", str(repo), "worktree", "remove", "--force", str(old)])
    current = _measure(repo, scenes, collect, limit)
    previous["commit"], current["commit"] = baseline, _commit(repo)
    return {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "targets": TARGETS,
        "previous": previous,
        "current": current,
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--code", type=Path, default=Path(__file__).resolve().parents[2])
    parser.add_argument("--baseline", default=None, help="also measure this commit, first")
    parser.add_argument("--scenes", type=Path, default=Path("runs/bench/scenes"))
    parser.add_argument("--models", type=Path, default=None)
    parser.add_argument("--collect", type=int, default=0)
    parser.add_argument("--limit", type=int, default=0, help="first N scenes only")
    args = parser.parse_args(argv)
    if args.baseline:
        figures = compare(args.baseline, args.scenes.resolve(), args.collect, args.limit)
    else:
        code = args.code.resolve()
        sys.path.insert(0, str(code))
        for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
            os.environ[name] = "1"  # as the command line sets them (before numpy loads)
        models = (args.models or code / "data" / "checkpoints").resolve()
        scenes = _scenes(args.scenes.resolve())
        if args.limit:
            scenes = scenes[: args.limit]
        figures = {"code": str(code), "date": time.strftime("%Y-%m-%d %H:%M")}
        with tempfile.TemporaryDirectory() as tmp:
            work = Path(tmp)
            figures |= controller_and_pointsdf(scenes[0], models)
            figures |= planning(scenes, models, work)
            if args.collect:
                figures |= collection(code, args.collect, work)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(figures, indent=1))
    print(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
