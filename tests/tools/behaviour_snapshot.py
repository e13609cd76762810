"""Fingerprints of what the stages write, for a refactor that must keep behaviour bit for bit.

Reruns ``plan-preshape`` and ``plan-contact`` on stored scenes and ``execute`` on stored run
folders (PyBullet and MuJoCo, every squeeze and controller), each through the command line in
a fresh process, and writes one JSON of sha256 fingerprints per artifact. Wall-clock fields
(``timing``, ``compute_time_*``) and manifests (dates, commits, paths) are left out of the
fingerprint, and a path into the checkout (the shipped models folder) reads ``<repo>``;
everything else of ``preshape.json``, ``contact.json``, ``outcome.json`` and every dataset of
``episode.h5`` is in it.

    python tests/tools/behaviour_snapshot.py --source runs/s14/grasping_9poses/runs \\
        --work /tmp/before --out before.json
    python tests/tools/behaviour_snapshot.py ... --out after.json
    python tests/tools/behaviour_snapshot.py --compare before.json after.json

``--pythonpath`` runs the stages from another checkout (a ``git worktree`` of the old commit)
with this environment's packages.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

WALL_CLOCK_KEYS = ("timing", "compute_time_mean_s", "compute_time_max_s")
INPUTS = (
    "scene.json",
    "cloud.ply",
    "voxels.npy",
    "voxels_full.npy",
    "preshape.json",
    "contact.json",
)
PLAN_METHODS = ("ours", "b3", "heuristic")
EXECUTIONS = (
    # (label, extra execute options, physics file or None); --no-hc: the lift always runs
    ("normal", [], None),
    ("normal-nohc", ["--no-hc"], None),
    ("joints", ["--squeeze", "joints", "--no-hc"], None),
    ("balanced", ["--squeeze", "balanced", "--no-hc"], None),
    ("sensed", ["--squeeze", "sensed", "--no-hc"], None),
    ("b1", ["--controller", "b1"], None),
    ("b5", ["--controller", "b5"], None),
    ("mujoco-normal", ["--no-hc"], "data/physics/mujoco.toml"),
    ("mujoco-b2", ["--controller", "b2"], "data/physics/mujoco.toml"),
    ("mujoco-sensed", ["--squeeze", "sensed", "--no-hc"], "data/physics/mujoco.toml"),
)


def _strip(value, repo: str):
    if isinstance(value, dict):
        return {k: _strip(v, repo) for k, v in value.items() if k not in WALL_CLOCK_KEYS}
    if isinstance(value, list):
        return [_strip(v, repo) for v in value]
    if isinstance(value, str):  # a path into the checkout (the shipped models) is its own
        return value.replace(repo, "<repo>")
    return value


def json_fingerprint(path: Path, repo: Path) -> str:
    record = _strip(json.loads(path.read_text()), str(repo))
    text = json.dumps(record, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def h5_fingerprint(path: Path) -> str:
    import h5py

    digest = hashlib.sha256()

    def visit(name, item):
        if isinstance(item, h5py.Dataset):
            digest.update(name.encode())
            digest.update(item[()].tobytes() if item.shape != () else repr(item[()]).encode())
        for key in sorted(item.attrs):
            if "time" not in key:
                digest.update(f"{name}@{key}={item.attrs[key]!r}".encode())

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return digest.hexdigest()


def _vtgrasp(args: list[str], pythonpath: str | None, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    return subprocess.run(
        [sys.executable, "-m", "vtgrasp_cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )


def _copy_inputs(src: Path, dst: Path, names=INPUTS) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for name in names:
        if (src / name).exists():
            shutil.copy2(src / name, dst / name)
            manifest = src / f"{name}.manifest.json"
            if manifest.exists():
                shutil.copy2(manifest, dst / manifest.name)


def _reached_the_hand(folder: Path) -> bool:
    """Whether the stored episode of ``folder`` got past the approach (so that a rerun
    exercises closing, the squeeze and the lift)."""
    outcome = folder / "outcome.json"
    return outcome.exists() and json.loads(outcome.read_text()).get("status") not in (
        "approach_contact",
        "lift_unreachable",
    )


def snapshot(
    source: Path, work: Path, pythonpath: str | None, plans: int, repo: Path, parts: set[str]
) -> dict:
    scenes = sorted(p.parent for p in source.glob("*/yaw*/shared/scene.json"))[:plans]
    ours = sorted(p.parent for p in source.glob("*/yaw*/ours/contact.json"))
    ours = [folder for folder in ours if _reached_the_hand(folder)]
    if len(scenes) < plans or len(ours) < len(EXECUTIONS):
        raise SystemExit(f"{source}: too few stored scenes or run folders")
    prints: dict[str, str] = {}
    for k, scene in enumerate(scenes if "plan" in parts else []):
        method = PLAN_METHODS[k % len(PLAN_METHODS)]
        name = f"plan/{scene.parent.parent.name}-{scene.parent.name}-{method}"
        run = work / name
        shutil.rmtree(run, ignore_errors=True)
        _copy_inputs(scene, run, ("scene.json", "cloud.ply", "voxels.npy", "voxels_full.npy"))
        for stage, extra in (("plan-preshape", ["--method", method]), ("plan-contact", [])):
            done = _vtgrasp([stage, "--run", str(run), "--seed", "0", *extra], pythonpath, repo)
            prints[f"{name}/{stage}/rc"] = str(done.returncode)
            if done.returncode != 0:
                prints[f"{name}/{stage}/stderr"] = done.stderr.strip().splitlines()[-1:][0]
                break
        for artifact in ("preshape.json", "contact.json"):
            if (run / artifact).exists():
                prints[f"{name}/{artifact}"] = json_fingerprint(run / artifact, repo)
    spread = ours[:: max(1, len(ours) // len(EXECUTIONS))]
    for (label, extra, physics), folder in zip(
        EXECUTIONS if "execute" in parts else (), spread, strict=False
    ):
        name = f"execute/{label}-{folder.parent.parent.name}-{folder.parent.name}"
        run = work / name
        shutil.rmtree(run, ignore_errors=True)
        _copy_inputs(folder, run)
        args = ["execute", "--run", str(run), "--seed", "0", "--no-pictures", "--force", *extra]
        if physics:
            args += ["--physics", str(repo / physics)]
        done = _vtgrasp(args, pythonpath, repo)
        prints[f"{name}/rc"] = str(done.returncode)
        if done.returncode != 0:
            prints[f"{name}/stderr"] = (done.stderr.strip().splitlines() or [""])[-1]
            continue
        prints[f"{name}/outcome.json"] = json_fingerprint(run / "outcome.json", repo)
        prints[f"{name}/episode.h5"] = h5_fingerprint(run / "episode.h5")
        print(name, json.loads((run / "outcome.json").read_text()).get("status"), flush=True)
    return prints


def compare(before: Path, after: Path) -> int:
    a, b = json.loads(before.read_text()), json.loads(after.read_text())
    differ = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    for key in differ:
        print(f"differs: {key}: {a.get(key)} -> {b.get(key)}")
    print(f"{len(set(a) | set(b)) - len(differ)} of {len(set(a) | set(b))} fingerprints equal")
    return 1 if differ else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source", type=Path, help="an evaluation's runs/ folder")
    parser.add_argument("--work", type=Path, help="scratch folder for the reruns")
    parser.add_argument("--out", type=Path, help="fingerprints JSON to write")
    parser.add_argument("--pythonpath", help="run the stages from this checkout")
    parser.add_argument("--plans", type=int, default=20)
    parser.add_argument("--parts", default="plan,execute", help="plan and/or execute")
    parser.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    args = parser.parse_args()
    if args.compare:
        return compare(*args.compare)
    repo = Path(args.pythonpath or Path(__file__).resolve().parents[2])
    prints = snapshot(
        args.source.resolve(),
        args.work.resolve(),
        args.pythonpath,
        args.plans,
        repo,
        set(args.parts.split(",")),
    )
    args.out.write_text(json.dumps(prints, indent=1, sort_keys=True) + "\n")
    print(f"{len(prints)} fingerprints -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
