"""Files you can trust, at the command line: each bad input below is one line on stderr and exit
code 2, never a traceback, and no file is changed (contents and mtimes)."""

from __future__ import annotations

import hashlib
import json
import logging
import re
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from stages.io.manifest import write_manifest
from stages.io.run_files import CONTACT_SCHEMA, PRESHAPE_SCHEMA, SCENE_SCHEMA, write_json_file
from tests.conftest import mid_hand_joints, valid_scene_record, write_synthetic_grasps
from tests.io.test_checkpoint_verify import write_tiny_pointsdf, zero_middle
from vtgrasp_cli.app import main

REPO = Path(__file__).resolve().parents[2]


def _pose(xyz=(0.62, 0.0, 0.1)) -> list[list[float]]:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T.tolist()


def _scene(run: Path, name: str, truth: bool = True) -> None:
    run.mkdir(parents=True, exist_ok=True)
    write_json_file(run / "scene.json", SCENE_SCHEMA, valid_scene_record(name, truth=truth))


def _preshape(run: Path, tag: int = 0) -> None:
    record = {
        "status": "ok",
        "method": "ours",
        "q_hand": mid_hand_joints(),
        "q_arm": [0.0] * 7,
        "arm_path": [[0.0] * 7],
        "T_world_palm": _pose((0.5, 0.0, 0.2)),
    }
    path = write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, {**record, "tag": tag})
    write_manifest(path, "plan-preshape", {"tag": tag}, {"scene": run / "scene.json"}, seed=0)


def _contact(run: Path) -> None:
    record = {
        "status": "converged",
        "sdf": "true-mesh",
        "q_preshape": mid_hand_joints(),
        "q_target": mid_hand_joints(),
        "contact_points": [[0.6, 0.0, 0.1]] * 4,
    }
    path = write_json_file(run / "contact.json", CONTACT_SCHEMA, record)
    inputs = {"scene": run / "scene.json", "preshape": run / "preshape.json"}
    write_manifest(path, "plan-contact", {}, inputs, seed=0)


def _collect(out: Path, resume: bool = True) -> list[str]:
    argv = ["collect", "--objects", "ycb-like", "--grasps", "1", "--workers", "0"]
    return [*argv, "--out", str(out), *(["--resume"] if resume else [])]


# ------------------------------------------------------------------------------- the cases


def stale_preshape(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    """A banana scene written over the tomato can the preshape was planned for."""
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    _scene(run, "banana")
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh"]
    return argv, f"preshape.json is stale.*rerun vtgrasp plan-preshape --run {run}$"


def stale_contact(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    """The preshape was replanned after the contact plan was made from the old one."""
    import stages.execute

    def must_not_run(*args, **kwargs):
        raise AssertionError("a stale contact plan was executed")

    monkeypatch.setattr(stages.execute, "_execute", must_not_run)
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    _contact(run)
    _preshape(run, tag=1)
    argv = ["execute", "--run", str(run), "--no-pictures"]
    return argv, f"contact.json is stale.*rerun vtgrasp plan-contact --run {run}$"


def damaged_grasps(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = tmp / "grasps.h5"
    out.write_bytes(b"\x00garbage" * 512)
    return _collect(out), "not an HDF5 file; cannot resume"


def truncated_grasps(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = write_synthetic_grasps(tmp / "grasps.h5", n_objects=2, per_object=2)
    data = out.read_bytes()
    out.write_bytes(data[: len(data) // 3])
    return _collect(out), r"truncated \(\d+ bytes"


def foreign_file_resume(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = tmp / "grasps.h5"
    with h5py.File(out, "w") as f:
        f.attrs["schema"] = "vtgrasp.episode/1"
        f["q"] = np.zeros((5, 16))
    return _collect(out), "not a vtgrasp grasp dataset"


def foreign_file_no_resume(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = tmp / "episode.h5"
    with h5py.File(out, "w") as f:
        f.attrs["schema"] = "vtgrasp.episode/1"
    return _collect(out, resume=False), "^(?!.*--resume).*not a vtgrasp grasp dataset"


def corrupt_checkpoint(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run, models = tmp / "run", tmp / "models"
    _scene(run, "tomato_can")
    _preshape(run)
    write_tiny_pointsdf(models / "pointsdf.pt")
    zero_middle(models / "pointsdf.pt")
    argv = ["plan-contact", "--run", str(run), "--sdf", "pointsdf", "--models", str(models)]
    return argv, r"pointsdf\.pt is damaged or was changed after training"


# ---------------------------------------------------------------- helpers of the cases below


def _physics(tmp: Path, text: str, name: str = "physics.toml") -> Path:
    path = tmp / name
    path.write_text(text)
    return path


def _mesh_folder(tmp: Path, mesh_bytes: bytes | None) -> Path:
    """A folder of meshes with one object, ``thing``; ``None``: a subfolder but no mesh."""
    folder = tmp / "meshes"
    (folder / "thing" / "google_16k").mkdir(parents=True)
    if mesh_bytes is not None:
        (folder / "thing" / "google_16k" / "textured.obj").write_bytes(mesh_bytes)
    return folder


def _scene_argv(run: Path, *extra: str) -> list[str]:
    return ["scene", "--object", "mustard", "--run", str(run), *extra]


def _perceived_run(tmp: Path) -> Path:
    """A run folder with a scene.json that names its perceived object frame and size, and a
    valid voxel grid and cloud (what plan-preshape and plan-contact read)."""
    import trimesh

    run = tmp / "run"
    _scene(run, "mustard")
    grid = np.zeros((32, 32, 32), np.uint8)
    grid[10:20, 10:20, 5:25] = 1
    np.save(run / "voxels.npy", grid)
    np.save(run / "voxels_full.npy", grid)
    points = np.random.default_rng(0).uniform([0.58, -0.03, 0.02], [0.66, 0.03, 0.2], (200, 3))
    trimesh.PointCloud(points).export(run / "cloud.ply")
    return run


def _planned_run(tmp: Path) -> Path:
    """A run folder with a scene, a preshape and a contact plan made from them."""
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    _contact(run)
    return run


def _forbid(monkeypatch, module: str, name: str) -> None:
    """Make ``module.name`` fail the test if called: the bad input must stop before it."""
    import importlib

    def must_not_run(*args, **kwargs):
        raise AssertionError(f"{module}.{name} ran on bad input")

    monkeypatch.setattr(importlib.import_module(module), name, must_not_run)


def _grasps(tmp: Path) -> Path:
    return write_synthetic_grasps(tmp / "grasps.h5", n_objects=2, per_object=2)


# ---------------------------------------------------------------------------------- scene


def scene_unknown_object(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return ["scene", "--object", "teapot", "--run", str(tmp / "run")], "unknown object 'teapot'"


def scene_unknown_set(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = _scene_argv(tmp / "run", "--objects", "kitchen")
    return argv, "unknown object set 'kitchen'"


def scene_missing_object_folder(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = _scene_argv(tmp / "run", "--objects", str(tmp / "nowhere"))
    return argv, "object folder not found: .*nowhere"


def scene_folder_without_meshes(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    folder = _mesh_folder(tmp, None)
    argv = ["scene", "--object", "thing", "--objects", str(folder), "--run", str(tmp / "run")]
    return argv, "no usable meshes in"


def scene_mesh_not_a_mesh(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    folder = _mesh_folder(tmp, b"this is not an OBJ file\n\x00\x01")
    argv = ["scene", "--object", "thing", "--objects", str(folder), "--run", str(tmp / "run")]
    return argv, r"mesh .*textured\.obj"


def scene_unknown_object_in_folder(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    folder = _mesh_folder(tmp, b"v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n")
    argv = ["scene", "--object", "teapot", "--objects", str(folder), "--run", str(tmp / "run")]
    return argv, "unknown object 'teapot' in .*expected one of: thing"


def scene_nan_yaw(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _scene_argv(tmp / "run", "--yaw", "nan"), "--yaw must be a finite number"


def scene_infinite_yaw(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _scene_argv(tmp / "run", "--yaw", "inf"), "--yaw must be a finite number"


def scene_negative_seed(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _scene_argv(
        tmp / "run", "--seed", "-1"
    ), r"--seed must be an integer from 0 to 2\*\*63 - 1, got -1"


def scene_run_is_a_file(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    run.write_text("not a folder\n")
    return _scene_argv(run), "--run .*run is a file, not a folder"


def scene_physics_missing(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = _scene_argv(tmp / "run", "--physics", str(tmp / "nope.toml"))
    return argv, r"nope\.toml: cannot read the physics config"


def scene_physics_bad_toml(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, "[physics\ntime_step = = 3\n")
    return _scene_argv(tmp / "run", "--physics", str(path)), "not valid TOML"


def scene_physics_unknown_key(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, "[physics]\ntime_stepp = 0.01\n")
    return _scene_argv(tmp / "run", "--physics", str(path)), "unknown key 'physics.time_stepp'"


def scene_physics_negative_value(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, "[physics]\ntime_step = -0.01\n")
    return _scene_argv(tmp / "run", "--physics", str(path)), "time_step: must be"


def scene_physics_wrong_suffix(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, "time_step = 0.01\n", name="physics.ini")
    argv = _scene_argv(tmp / "run", "--physics", str(path))
    return argv, "must be .toml, .yaml or .yml"


def scene_physics_bad_yaml(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, "physics: [unclosed\n", name="physics.yaml")
    return _scene_argv(tmp / "run", "--physics", str(path)), "not valid YAML"


def scene_physics_wrong_type(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, '[physics]\nsolver_iterations = "many"\n')
    argv = _scene_argv(tmp / "run", "--physics", str(path))
    return argv, "solver_iterations: expected an integer"


def scene_physics_nan(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, "[physics]\ngravity = nan\n")
    return _scene_argv(tmp / "run", "--physics", str(path)), "gravity: must be finite"


# -------------------------------------------------------------------------------- collect


def collect_zero_grasps(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["collect", "--objects", "train", "--grasps", "0", "--out", str(tmp / "g.h5")]
    return argv, "--grasps must be at least 1, got 0"


def collect_negative_workers(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = _collect(tmp / "g.h5", resume=False)
    argv[argv.index("--workers") + 1] = "-1"
    return argv, "--workers"


def collect_unknown_executor(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = [*_collect(tmp / "g.h5", resume=False), "--executor", "slurm"]
    return argv, "--executor.*'slurm' is not one of 'local', 'ray'"


def collect_unknown_set(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["collect", "--objects", "kitchen", "--grasps", "1", "--out", str(tmp / "g.h5")]
    return argv, "unknown object set 'kitchen'"


def collect_out_is_a_folder(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = tmp / "grasps.h5"
    out.mkdir()
    return _collect(out, resume=False), "grasps.h5 exists and is not a file"


def collect_physics_unknown_key(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, "nonsense = 1\n")
    argv = [*_collect(tmp / "g.h5", resume=False), "--physics", str(path)]
    return argv, "unknown key 'nonsense'"


# ----------------------------------------------------------------------------- training


def train_autoencoder_missing_data(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-autoencoder", "--data", str(tmp / "none.h5"), "--out", str(tmp / "ae.pt")]
    return argv, r"none\.h5.*not found|not found.*none\.h5"


def train_autoencoder_garbage_data(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    data = tmp / "grasps.h5"
    data.write_bytes(b"\x00garbage" * 64)
    argv = ["train-autoencoder", "--data", str(data), "--out", str(tmp / "ae.pt")]
    return argv, "not an HDF5 file"


def train_autoencoder_bad_val_fraction(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-autoencoder", "--data", str(_grasps(tmp)), "--out", str(tmp / "ae.pt")]
    return [*argv, "--val-fraction", "1.5"], r"validation fraction must be in \(0, 1\), got 1.5"


def train_autoencoder_corrupt_resume(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = tmp / "ae.pt"
    out.write_bytes(b"\x00not a checkpoint" * 64)
    argv = ["train-autoencoder", "--data", str(_grasps(tmp)), "--out", str(out)]
    return [*argv, "--val-fraction", "0.5"], r"ae\.pt"


def train_classifiers_missing_autoencoder(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-classifiers", "--data", str(_grasps(tmp))]
    argv += ["--autoencoder", str(tmp / "ae.pt"), "--out", str(tmp / "cls.pt")]
    return argv, r"ae\.pt"


def train_classifiers_corrupt_autoencoder(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    ae = tmp / "ae.pt"
    ae.write_bytes(b"\x00not a checkpoint" * 64)
    argv = ["train-classifiers", "--data", str(_grasps(tmp))]
    argv += ["--autoencoder", str(ae), "--out", str(tmp / "cls.pt")]
    return argv, r"ae\.pt"


def train_classifiers_foreign_data(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    data = tmp / "episode.h5"
    with h5py.File(data, "w") as f:
        f.attrs["schema"] = "vtgrasp.episode/1"
    ae = REPO / "data" / "checkpoints" / "autoencoder.pt"
    argv = ["train-classifiers", "--data", str(data), "--autoencoder", str(ae)]
    return [*argv, "--out", str(tmp / "cls.pt")], "not a vtgrasp grasp dataset"


def train_sdf_missing_data(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-sdf", "--data", str(tmp / "none.h5"), "--out", str(tmp / "sdf.pt")]
    return argv, r"none\.h5"


def train_sdf_zero_epochs(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-sdf", "--data", str(_grasps(tmp)), "--out", str(tmp / "sdf.pt")]
    return [*argv, "--epochs", "0"], "--epochs"


def train_sdf_unknown_loss(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-sdf", "--data", str(_grasps(tmp)), "--out", str(tmp / "sdf.pt")]
    return [*argv, "--loss", "huber"], "--loss.*huber"


def train_sdf_bad_eval_yaws(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-sdf", "--data", str(_grasps(tmp)), "--out", str(tmp / "sdf.pt")]
    return [*argv, "--eval-objects", "ycb-like", "--eval-yaws", "0,north"], "--eval-yaws"


def train_sdf_negative_lr(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-sdf", "--data", str(_grasps(tmp)), "--out", str(tmp / "sdf.pt")]
    return [*argv, "--lr", "-0.1"], "--lr"


def train_sdf_zero_batch(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-sdf", "--data", str(_grasps(tmp)), "--out", str(tmp / "sdf.pt")]
    return [*argv, "--batch-size", "0"], "--batch-size"


def train_sdf_zero_decoder_width(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-sdf", "--data", str(_grasps(tmp)), "--out", str(tmp / "sdf.pt")]
    return [*argv, "--decoder-width", "0"], "--decoder-width"


def train_sdf_one_decoder_layer(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["train-sdf", "--data", str(_grasps(tmp)), "--out", str(tmp / "sdf.pt")]
    return [*argv, "--decoder-layers", "1"], "--decoder-layers"


def eval_sdf_missing_model(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["eval-sdf", "--model", str(tmp / "sdf.pt"), "--objects", "ycb-like"]
    return [*argv, "--out", str(tmp / "m.json")], r"sdf\.pt"


def eval_sdf_corrupt_model(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    model = write_tiny_pointsdf(tmp / "pointsdf.pt")
    zero_middle(model)
    argv = ["eval-sdf", "--model", str(model), "--objects", "ycb-like"]
    return [*argv, "--out", str(tmp / "m.json")], r"pointsdf\.pt is damaged"


def eval_sdf_unknown_set(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    model = REPO / "data" / "checkpoints" / "pointsdf.pt"
    argv = ["eval-sdf", "--model", str(model), "--objects", "kitchen"]
    return [*argv, "--out", str(tmp / "m.json")], "unknown object set 'kitchen'"


def eval_sdf_bad_yaws(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    model = REPO / "data" / "checkpoints" / "pointsdf.pt"
    argv = ["eval-sdf", "--model", str(model), "--objects", "ycb-like", "--yaws", "a,b"]
    return [*argv, "--out", str(tmp / "m.json")], "--yaws"


# -------------------------------------------------------------------------- plan-preshape


def preshape_missing_run(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return ["plan-preshape", "--run", str(tmp / "nowhere")], "scene .*not found"


def preshape_run_without_scene(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "run").mkdir()
    return ["plan-preshape", "--run", str(tmp / "run")], r"not found: .*scene\.json"


def preshape_run_is_a_file(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "run").write_text("{}\n")
    return ["plan-preshape", "--run", str(tmp / "run")], "run"


def preshape_scene_not_json(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "run").mkdir()
    (tmp / "run" / "scene.json").write_text("{not json")
    return ["plan-preshape", "--run", str(tmp / "run")], r"scene\.json: not JSON"


def preshape_scene_wrong_schema(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "run").mkdir()
    write_json_file(tmp / "run" / "scene.json", "vtgrasp.episode/1", {})
    argv = ["plan-preshape", "--run", str(tmp / "run")]
    return argv, r"scene\.json: schema 'vtgrasp.episode/1', expected 'vtgrasp.scene/1'"


def preshape_scene_missing_keys(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = _perceived_run(tmp)
    write_json_file(run / "scene.json", SCENE_SCHEMA, {"object": {"set": "ycb-like"}})
    return [
        "plan-preshape",
        "--run",
        str(run),
    ], r"invalid scene\.json: object\.name: Field required"


def preshape_voxels_missing(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = _perceived_run(tmp)
    (run / "voxels.npy").unlink()
    return ["plan-preshape", "--run", str(run)], "voxel grid not found"


def preshape_voxels_nan(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = _perceived_run(tmp)
    np.save(run / "voxels.npy", np.full((32, 32, 32), np.nan))
    return ["plan-preshape", "--run", str(run)], r"voxels\.npy.*(NaN|finite|0 or 1|occupancy)"


def preshape_voxels_wrong_shape(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = _perceived_run(tmp)
    np.save(run / "voxels.npy", np.zeros((16, 16, 16), np.uint8))
    return ["plan-preshape", "--run", str(run)], r"expected a \(32, 32, 32\) grid"


def preshape_voxels_damaged(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = _perceived_run(tmp)
    (run / "voxels.npy").write_bytes(b"\x93NUMPY garbage")
    return ["plan-preshape", "--run", str(run)], r"voxels\.npy: not a \.npy array"


def preshape_unknown_method(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = _perceived_run(tmp)
    return ["plan-preshape", "--run", str(run), "--method", "b9"], "--method.*'b9' is not one of"


def preshape_missing_models(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = _perceived_run(tmp)
    argv = ["plan-preshape", "--run", str(run), "--models", str(tmp / "nowhere")]
    return argv, "nowhere"


def preshape_models_lacking_checkpoint(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = _perceived_run(tmp)
    (tmp / "models").mkdir()
    argv = ["plan-preshape", "--run", str(run), "--models", str(tmp / "models")]
    return argv, r"models.*(classifiers|autoencoder)"


def preshape_corrupt_checkpoint(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    import shutil

    run = _perceived_run(tmp)
    models = tmp / "models"
    shutil.copytree(REPO / "data" / "checkpoints", models)
    zero_middle(models / "classifiers.pt")
    argv = ["plan-preshape", "--run", str(run), "--models", str(models)]
    return argv, r"classifiers\.pt is damaged"


# --------------------------------------------------------------------------- plan-contact


def contact_unknown_sdf(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    return ["plan-contact", "--run", str(run), "--sdf", "oracle"], "--sdf.*'oracle' is not one of"


def contact_unknown_alpha(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh", "--alpha", "linear"]
    return argv, "--alpha.*'linear' is not one of 'inverse_square', 'zero'"


def contact_preshape_missing(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can")
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh"]
    return argv, "preshape .*not found"


def contact_preshape_wrong_schema(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can")
    write_json_file(run / "preshape.json", CONTACT_SCHEMA, {"status": "ok"})
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh"]
    return argv, r"preshape\.json: schema 'vtgrasp.contact/1'"


def contact_preshape_malformed(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    record = json.loads((run / "preshape.json").read_text())
    path = write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, {**record, "q_hand": 3})
    write_manifest(path, "plan-preshape", {}, {"scene": run / "scene.json"}, seed=0)
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh"]
    return argv, r"invalid preshape\.json: q_hand: Input should be a valid list \(got 3\)"


def contact_unknown_object(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "teapot")
    _preshape(run)
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh"]
    return argv, "unknown object 'teapot'"


def contact_scene_without_truth(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can", truth=False)
    _preshape(run)
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh"]
    return argv, r"scene\.json: no object set, name and true pose"


def contact_preshape_without_status(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can")
    path = write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, {"q_hand": [0.0] * 16})
    write_manifest(path, "plan-preshape", {}, {"scene": run / "scene.json"}, seed=0)
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh"]
    return argv, r"invalid preshape\.json: status: Field required"


def contact_cloud_nan(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    import trimesh

    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    points = np.full((50, 3), 0.1)
    points[3] = np.nan
    trimesh.PointCloud(points).export(run / "cloud.ply")
    argv = ["plan-contact", "--run", str(run), "--sdf", "visible-mesh"]
    return argv, "the cloud has NaN or infinite points"


def contact_cloud_missing(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    argv = ["plan-contact", "--run", str(run), "--sdf", "pointsdf"]
    return argv, "object cloud not found"


def contact_cloud_damaged(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    (run / "cloud.ply").write_bytes(b"ply\nformat nonsense\n\x00\x01")
    argv = ["plan-contact", "--run", str(run), "--sdf", "pointsdf"]
    return argv, r"cloud\.ply: not a readable PLY"


def contact_missing_models(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = _perceived_run(tmp)
    _preshape(run)
    argv = ["plan-contact", "--run", str(run), "--sdf", "pointsdf", "--models", str(tmp / "no")]
    return argv, "no"


def contact_negative_clearance(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh"]
    return [*argv, "--table-clearance", "-0.01"], "--table-clearance"


# -------------------------------------------------------------------------------- execute


def execute_unknown_controller(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    return [
        "execute",
        "--run",
        str(run),
        "--controller",
        "b7",
    ], "--controller.*'b7' is not one of 'ours'"


def execute_unknown_sdf(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    path = _physics(tmp, 'sdf = "oracle"\n', "execute.toml")
    return ["execute", "--run", str(run), "--config", str(path)], "sdf must be one of"


def execute_unknown_squeeze(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    return ["execute", "--run", str(run), "--squeeze", "hard"], "--squeeze.*hard"


def execute_hc_threshold_out_of_range(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    path = _physics(tmp, "[episode]\nhc_threshold = 1.5\n", "execute.toml")
    return ["execute", "--run", str(run), "--config", str(path)], "hc_threshold must be in"


def execute_bad_object_offset(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    path = _physics(tmp, "object_offset = [0.1, 0.2]\n", "execute.toml")
    return ["execute", "--run", str(run), "--config", str(path)], "object_offset"


def execute_nan_object_offset(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    path = _physics(tmp, "object_offset = [0.0, nan, 0.0]\n", "execute.toml")
    argv = ["execute", "--run", str(run), "--config", str(path)]
    return argv, "object_offset must be 3 finite numbers"


def execute_negative_lift(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    path = _physics(tmp, "[episode]\nlift_height = -0.1\n", "execute.toml")
    argv = ["execute", "--run", str(run), "--config", str(path)]
    return argv, "lift height, lift and hold times must be non-negative"


def execute_contact_missing(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    return ["execute", "--run", str(run)], "contact plan .*not found"


def execute_missing_run(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return ["execute", "--run", str(tmp / "nowhere")], "scene .*not found"


def execute_physics_negative(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    path = _physics(tmp, "control_rate_hz = -100.0\n")
    return ["execute", "--run", str(run), "--physics", str(path)], "control_rate_hz: must be"


def execute_missing_models(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    run = _planned_run(tmp)
    return ["execute", "--run", str(run), "--models", str(tmp / "nowhere")], "nowhere"


# ------------------------------------------------------------------------------- evaluate


def _evaluate(tmp: Path, *extra: str) -> list[str]:
    return ["evaluate", "--out", str(tmp / "eval"), *extra]


def evaluate_unknown_experiment(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _evaluate(tmp, "--experiment", "juggling"), "--experiment.*juggling"


def evaluate_unknown_method(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _evaluate(tmp, "--methods", "ours,b9"), "--methods.*b9"


def evaluate_zero_poses(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _evaluate(tmp, "--poses", "0"), "--poses must be at least 1, got 0"


def evaluate_negative_workers(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _evaluate(tmp, "--workers", "-2"), "--workers"


def evaluate_hc_threshold_negative(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, "[execute.episode]\nhc_threshold = -0.5\n", "evaluate.toml")
    return _evaluate(tmp, "--config", str(path)), "hc_threshold must be in"


def evaluate_unknown_contact_sdf(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, 'contact_sdf = "oracle"\n', "evaluate.toml")
    return _evaluate(tmp, "--config", str(path)), "contact_sdf must be one of.*oracle"


def evaluate_unknown_squeeze(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, '[execute.episode.squeeze]\nmode = "hard"\n', "evaluate.toml")
    return _evaluate(tmp, "--config", str(path)), "squeeze.*must be one of.*hard"


def evaluate_unknown_object(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _evaluate(tmp, "--object", "teapot"), "teapot"


def evaluate_out_is_a_file(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "eval").write_text("a file\n")
    return _evaluate(tmp), "eval.*(not a folder|is a file)"


def evaluate_missing_models(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _evaluate(tmp, "--models", str(tmp / "nowhere")), "models folder not found"


def evaluate_models_lacking(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "models").mkdir()
    return _evaluate(tmp, "--models", str(tmp / "models")), "models folder .* lacks"


def evaluate_unknown_executor(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, 'executor = "slurm"\n', "evaluate.toml")
    return _evaluate(tmp, "--config", str(path)), "executor must be one of.*slurm"


def evaluate_settings_not_json(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "eval").mkdir()
    (tmp / "eval" / "evaluation.json").write_text("{oops")
    return _evaluate(tmp), "not JSON; remove it or use another --out"


def evaluate_physics_bad(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    path = _physics(tmp, "[physics\n")
    return _evaluate(tmp, "--physics", str(path)), "not valid TOML"


# ---------------------------------------------------------------------------- demo, robot


def demo_unknown_object(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return ["demo", "--out", str(tmp / "demo"), "--object", "teapot"], "unknown object 'teapot'"


def demo_nan_yaw(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["demo", "--out", str(tmp / "demo"), "--yaw", "nan"]
    return argv, "--yaw must be a finite number"


def demo_missing_models(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["demo", "--out", str(tmp / "demo"), "--models", str(tmp / "nowhere")]
    return argv, "nowhere"


def demo_physics_missing(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["demo", "--out", str(tmp / "demo"), "--physics", str(tmp / "nope.toml")]
    return argv, "cannot read the physics config"


def robot_show_too_few_joints(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["robot", "show", "--out", str(tmp / "r.png"), "--joints", "0.1,0.2"]
    return argv, "--joints \\(hand\\): expected 16 joint values, got 2"


def robot_show_bad_arm(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    argv = ["robot", "show", "--out", str(tmp / "r.png"), "--arm", "0,0,x,0,0,0,0"]
    return argv, "--arm: could not read"


def robot_show_nan_joints(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    joints = ",".join(["0"] * 15 + ["nan"])
    return ["robot", "show", "--out", str(tmp / "r.png"), "--joints", joints], "--joints"


def demo_keeps_the_old_run(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    """A bad --physics must not clear the plans of an earlier demo before it is refused."""
    _planned_run(tmp / "demo" / "mustard")
    argv = ["demo", "--out", str(tmp / "demo"), "--physics", str(tmp / "nope.toml")]
    return argv, "cannot read the physics config"


def robot_show_out_not_png(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return ["robot", "show", "--out", str(tmp / "r.txt")], r"r\.txt: robot show writes a PNG"


def robot_show_out_is_a_folder(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "r.png").mkdir()
    (tmp / "r.png" / "keep.txt").write_text("kept\n")
    return ["robot", "show", "--out", str(tmp / "r.png")], r"r\.png is a folder, not a PNG file"


def execute_run_is_a_file(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "run").write_text("a file\n")
    return ["execute", "--run", str(tmp / "run")], "scene .*not found"


def contact_run_without_scene(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    (tmp / "run").mkdir()
    return ["plan-contact", "--run", str(tmp / "run"), "--sdf", "true-mesh"], "scene .*not found"


# ------------------------------- out-of-range and malformed option values (click usage errors)


def evaluate_poses_not_a_number(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return _evaluate(tmp, "--poses", "three"), "--poses"


def collect_zero_chunk(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return [*_collect(tmp / "g.h5", resume=False), "--chunk", "0"], "--chunk"


def robot_show_tiny_width(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return ["robot", "show", "--out", str(tmp / "r.png"), "--width", "8"], "--width"


def preshape_zero_samples(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    return ["plan-preshape", "--run", str(_perceived_run(tmp)), "--samples", "0"], "--samples"


def execute_negative_regrasp(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    _forbid(monkeypatch, "stages.execute", "_execute")
    return ["execute", "--run", str(_planned_run(tmp)), "--regrasp", "-1"], "--regrasp"


USAGE_CASES: list[Callable] = [
    collect_negative_workers,
    contact_negative_clearance,
    evaluate_negative_workers,
    evaluate_poses_not_a_number,
    collect_zero_chunk,
    robot_show_tiny_width,
    preshape_zero_samples,
    execute_negative_regrasp,
]
"""Values the option's own type or range refuses (typer/click): exit 2 with click's usage
block, whose last line names the option; the one-line form needs ``vtgrasp_cli.app`` to print
only that line."""


CASES: list[Callable] = [
    stale_preshape,
    stale_contact,
    damaged_grasps,
    truncated_grasps,
    foreign_file_resume,
    foreign_file_no_resume,
    corrupt_checkpoint,
    demo_keeps_the_old_run,
    scene_unknown_object,
    scene_unknown_set,
    scene_missing_object_folder,
    scene_folder_without_meshes,
    scene_mesh_not_a_mesh,
    scene_unknown_object_in_folder,
    scene_nan_yaw,
    scene_infinite_yaw,
    scene_negative_seed,
    scene_run_is_a_file,
    scene_physics_missing,
    scene_physics_bad_toml,
    scene_physics_unknown_key,
    scene_physics_negative_value,
    scene_physics_wrong_suffix,
    scene_physics_bad_yaml,
    scene_physics_wrong_type,
    scene_physics_nan,
    collect_zero_grasps,
    collect_unknown_executor,
    collect_unknown_set,
    collect_out_is_a_folder,
    collect_physics_unknown_key,
    train_autoencoder_missing_data,
    train_autoencoder_garbage_data,
    train_autoencoder_bad_val_fraction,
    train_autoencoder_corrupt_resume,
    train_classifiers_missing_autoencoder,
    train_classifiers_corrupt_autoencoder,
    train_classifiers_foreign_data,
    train_sdf_missing_data,
    train_sdf_zero_epochs,
    train_sdf_unknown_loss,
    train_sdf_bad_eval_yaws,
    train_sdf_negative_lr,
    train_sdf_zero_batch,
    train_sdf_zero_decoder_width,
    train_sdf_one_decoder_layer,
    eval_sdf_missing_model,
    eval_sdf_corrupt_model,
    eval_sdf_unknown_set,
    eval_sdf_bad_yaws,
    preshape_missing_run,
    preshape_run_without_scene,
    preshape_run_is_a_file,
    preshape_scene_not_json,
    preshape_scene_wrong_schema,
    preshape_scene_missing_keys,
    preshape_voxels_missing,
    preshape_voxels_nan,
    preshape_voxels_wrong_shape,
    preshape_voxels_damaged,
    preshape_unknown_method,
    preshape_missing_models,
    preshape_models_lacking_checkpoint,
    preshape_corrupt_checkpoint,
    contact_unknown_sdf,
    contact_unknown_alpha,
    contact_preshape_missing,
    contact_preshape_wrong_schema,
    contact_preshape_malformed,
    contact_unknown_object,
    contact_scene_without_truth,
    contact_preshape_without_status,
    contact_cloud_nan,
    contact_cloud_missing,
    contact_cloud_damaged,
    contact_missing_models,
    execute_unknown_controller,
    execute_unknown_sdf,
    execute_unknown_squeeze,
    execute_hc_threshold_out_of_range,
    execute_bad_object_offset,
    execute_nan_object_offset,
    execute_negative_lift,
    execute_contact_missing,
    execute_missing_run,
    execute_physics_negative,
    execute_missing_models,
    evaluate_unknown_experiment,
    evaluate_unknown_method,
    evaluate_zero_poses,
    evaluate_unknown_contact_sdf,
    evaluate_unknown_squeeze,
    evaluate_hc_threshold_negative,
    evaluate_unknown_object,
    evaluate_out_is_a_file,
    evaluate_missing_models,
    evaluate_models_lacking,
    evaluate_unknown_executor,
    evaluate_settings_not_json,
    evaluate_physics_bad,
    demo_unknown_object,
    demo_nan_yaw,
    demo_missing_models,
    demo_physics_missing,
    robot_show_too_few_joints,
    robot_show_bad_arm,
    robot_show_nan_joints,
    robot_show_out_not_png,
    robot_show_out_is_a_folder,
    execute_run_is_a_file,
    contact_run_without_scene,
]


def _snapshot(folder: Path) -> dict[str, tuple[int, str]]:
    return {
        str(p.relative_to(folder)): (
            p.stat().st_mtime_ns,
            hashlib.sha256(p.read_bytes()).hexdigest(),
        )
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def assert_refused(case, tmp_path, monkeypatch, capsys, caplog) -> None:
    """Run ``case``'s command line: exit code 2, one ``error:`` line matching its pattern, no
    traceback, no warning, and no file in ``tmp_path`` changed or added."""
    argv, pattern = case(tmp_path, monkeypatch)
    before = _snapshot(tmp_path)
    capsys.readouterr()
    with caplog.at_level(logging.WARNING):
        code = main(argv)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in out + err
    assert re.search(pattern, lines[0]), lines[0]
    # a warning would be a second line in a real terminal (the CLI logs WARNING and up)
    assert [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING] == []
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_line_exit_2_and_changes_nothing(
    case, tmp_path, monkeypatch, capsys, caplog
):
    assert_refused(case, tmp_path, monkeypatch, capsys, caplog)


@pytest.mark.parametrize("case", USAGE_CASES)
def test_option_value_out_of_range_is_a_usage_error(case, tmp_path, monkeypatch, capsys):
    argv, option = case(tmp_path, monkeypatch)
    before = _snapshot(tmp_path)
    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert code == 2, err
    assert "Traceback" not in out + err
    assert len(lines) == 1 and lines[0].startswith(f"error: Invalid value for '{option}'"), err
    assert _snapshot(tmp_path) == before
