"""``train-sdf``: one epoch writes its artifacts, resume is exact, bad inputs are refused."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
import typer
from typer.testing import CliRunner

from stages.errors import InputError
from stages.io.checkpoint import load_checkpoint, save_checkpoint
from stages.io.grasp_dataset import GRASPS_SCHEMA
from stages.io.manifest import sha256_file
from stages.models.pointsdf import PointSDF, PointSDFConfig, PointSDFField, load_pointsdf
from stages.models.sdf_labels import make_sdf_labels
from stages.objects.registry import get_object
from stages.train_sdf import (
    TrainSDFConfig,
    ViewSet,
    evaluate_objects,
    labels_cache_path,
    run,
    sdf_metrics,
)
from vtgrasp_cli.train_sdf_cmd import train_sdf_command

NAMES = ["box_0000", "cylinder_0001", "sphere_0002", "capsule_0003", "box_0004", "cylinder_0005"]
"""Cheap primitive objects of the ``train`` set; sphere_0002 and capsule_0003 fall in the 30 %
validation share for seed 0, the rest in training."""
TINY = PointSDFConfig(
    feature_dim=32, encoder_widths=(16, 32), query_embed_dim=16, decoder_width=32, decoder_layers=2
)


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _pose(i: int) -> np.ndarray:
    yaw = 0.7 * i
    T = np.eye(4)
    T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0, 0, 1]]
    T[:3, 3] = [0.55 + 0.01 * i, -0.05, 0.0]
    return T


def _view(name: str, T: np.ndarray, seed: int) -> np.ndarray:
    """(1000, 3) world cloud of the surface facing the camera direction (+x, +z), resampled."""
    world = get_object("train", name).surface_mesh().apply_transform(T)
    rng = np.random.default_rng(seed)
    points, face = world.sample(6000, return_index=True, seed=seed)
    visible = points[world.face_normals[face] @ np.array([-1.0, 0.0, 0.5]) > 0.0]
    return visible[rng.choice(len(visible), 1000)].astype(np.float32)


def write_dataset(path: Path, names: list[str], seed: int = 0) -> Path:
    """A minimal ``grasps.h5`` (the fields train-sdf reads) of synthetic views of ``names``."""
    with h5py.File(path, "w") as f:
        f.attrs.update(schema=GRASPS_SCHEMA, object_set="train", committed=len(names), seed=seed)
        f.create_dataset(
            "object_name", data=np.array(names, dtype=object), dtype=h5py.string_dtype()
        )
        poses = np.stack([_pose(i) for i in range(len(names))])
        f.create_dataset("T_world_object_true", data=poses)
        clouds = [_view(n, T, seed + i) for i, (n, T) in enumerate(zip(names, poses, strict=True))]
        f.create_dataset("cloud", data=np.stack(clouds))
    return path


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("sdfdata") / "grasps.h5", NAMES)


def _config(data: Path, out: Path, **kw) -> TrainSDFConfig:
    base = dict(
        data=data, out=out, epochs=1, batch_size=2, queries=32, val_fraction=0.3, network=TINY
    )
    return TrainSDFConfig(**{**base, **kw})


def test_one_epoch_writes_checkpoint_metrics_and_curves(dataset, tmp_path):
    rows = []
    out = run(_config(dataset, tmp_path / "pointsdf.pt"), lambda e, n, r: rows.append((e, n, r)))
    assert out.is_file()
    assert (tmp_path / "pointsdf.metrics.json").is_file()
    assert (tmp_path / "pointsdf.curves.png").stat().st_size > 1000
    assert (tmp_path / "pointsdf.pt.manifest.json").is_file()
    assert labels_cache_path(out).is_file()
    assert [(e, n) for e, n, _ in rows] == [(1, 1)]
    record = json.loads((tmp_path / "pointsdf.metrics.json").read_text())
    val = record["metrics"]["validation"]
    for key in ("mae_m", "near_mae_m", "sign_acc", "near_sign_acc", "loss"):
        assert np.isfinite(val[key])
    assert 0.0 <= val["sign_acc"] <= 1.0 and val["mae_m"] > 0.0
    assert record["split"]["val_objects"] == 2 and record["split"]["train_objects"] == 4
    assert np.isfinite(record["history"][0]["train_loss"])


def test_resume_after_interrupt_matches_uninterrupted(dataset, tmp_path):
    whole = run(_config(dataset, tmp_path / "whole.pt", epochs=3))

    def stop_after_first(epoch, epochs, row):
        if epoch == 1:
            raise KeyboardInterrupt

    cut = tmp_path / "cut.pt"
    with pytest.raises(KeyboardInterrupt):
        run(_config(dataset, cut, epochs=3), stop_after_first)
    assert load_checkpoint(cut, "pointsdf")["epoch"] == 1
    with pytest.raises(InputError, match="resume it"):
        load_pointsdf(cut)  # an unfinished checkpoint is not usable
    seen = []
    run(_config(dataset, cut, epochs=3), lambda e, n, r: seen.append(e))
    assert seen == [2, 3]
    a, b = load_pointsdf(whole).state_dict(), load_pointsdf(cut).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    ha = load_checkpoint(whole, "pointsdf")["history"]
    hb = load_checkpoint(cut, "pointsdf")["history"]
    assert [r["train_loss"] for r in ha] == [r["train_loss"] for r in hb]


def test_other_dataset_or_settings_refused_unless_restart(dataset, tmp_path):
    out = run(_config(dataset, tmp_path / "p.pt"))
    other = write_dataset(tmp_path / "other.h5", NAMES, seed=5)
    with pytest.raises(InputError, match="another data"):
        run(_config(other, out))
    with pytest.raises(InputError, match="other settings"):
        run(_config(dataset, out, lr=3e-4))
    run(_config(other, out, restart=True))
    assert load_checkpoint(out, "pointsdf")["inputs"]["data"]["path"] == str(other)


def test_load_pointsdf_round_trip_and_field(dataset, tmp_path):
    out = run(_config(dataset, tmp_path / "p.pt"))
    model = load_pointsdf(out)
    assert isinstance(model, PointSDF) and model.config == TINY and not model.training
    record = load_checkpoint(out, "pointsdf")
    for key, value in record["models"]["pointsdf"].items():
        assert torch.equal(model.state_dict()[key], value)
    with h5py.File(dataset, "r") as f:
        cloud = f["cloud"][0]
    field = PointSDFField(model, cloud)
    answer = field.query(cloud[:5].astype(np.float64))
    assert answer.values.shape == (5,) and np.isfinite(answer.gradients).all()


def test_wrong_kind_and_broken_checkpoints_refused(tmp_path):
    wrong = save_checkpoint(tmp_path / "ae.pt", {"kind": "autoencoder", "complete": True})
    with pytest.raises(InputError, match="expected 'pointsdf'"):
        load_pointsdf(wrong)
    bad = save_checkpoint(
        tmp_path / "bad.pt",
        {"kind": "pointsdf", "complete": True, "model_config": {}, "models": {}},
    )
    with pytest.raises(InputError, match="not a usable PointSDF"):
        load_pointsdf(bad)
    with pytest.raises(InputError, match="not found"):
        load_pointsdf(tmp_path / "missing.pt")


def test_bad_dataset_refused(dataset, tmp_path):
    with pytest.raises(InputError, match="unknown object set"):
        run(_config(dataset, tmp_path / "p.pt", eval_objects="no-such-set"))
    assert not (tmp_path / "p.pt").exists()  # refused before any training
    with pytest.raises(InputError, match="not found"):
        run(_config(tmp_path / "missing.h5", tmp_path / "p.pt"))
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["schema"] = "something/else"
    with pytest.raises(InputError, match="schema"):
        run(_config(other, tmp_path / "p.pt"))
    with h5py.File(other, "w") as f:
        f.attrs.update(schema=GRASPS_SCHEMA, object_set="train", committed=0)
    with pytest.raises(InputError, match="lacks cloud"):
        run(_config(other, tmp_path / "p.pt"))
    with pytest.raises(InputError, match="--queries"):
        run(_config(other, tmp_path / "p.pt", queries=0))


def test_cli_command_reports_bad_input_as_input_error(tmp_path):
    app = typer.Typer()
    app.command()(train_sdf_command)
    result = CliRunner().invoke(
        app, ["--data", str(tmp_path / "none.h5"), "--out", str(tmp_path / "p.pt")]
    )
    assert isinstance(result.exception, InputError)
    assert "grasp dataset not found" in str(result.exception)


def test_cli_network_sizes_reach_the_checkpoint(dataset, tmp_path):
    app = typer.Typer()
    app.command()(train_sdf_command)
    out = tmp_path / "p.pt"
    argv = ["--data", str(dataset), "--out", str(out), "--epochs", "1", "--batch-size", "2"]
    argv += ["--queries", "16", "--val-fraction", "0.3"]
    sizes = ["--decoder-width", "12", "--decoder-layers", "3", "--query-embed", "6"]
    result = CliRunner().invoke(app, argv + sizes)
    assert result.exit_code == 0, result.output
    config = load_pointsdf(out).config
    assert (config.decoder_width, config.decoder_layers, config.query_embed_dim) == (12, 3, 6)
    assert config.feature_dim == PointSDFConfig().feature_dim  # not given: the default


def test_metrics_are_in_metres():
    scale = np.array([10.0])  # 10 normalised units per metre
    d_true = np.array([[0.001, -0.004, 0.02, 0.5]]) * scale[:, None]  # normalised
    d_pred = d_true + np.array([[0.002, 0.005, 0.0, 0.0]]) * scale[:, None]
    m = sdf_metrics(np.tanh(d_pred), np.tanh(d_true), scale, gain=1.0)
    assert m["near_mae_m"] == pytest.approx(0.0035)
    assert m["mae_m"] == pytest.approx(0.007 / 4)
    assert m["near_sign_acc"] == pytest.approx(0.5)  # -4 mm predicted as +1 mm
    assert m["sign_acc"] == pytest.approx(0.75)
    assert m["far_sign_acc"] == pytest.approx(1.0)
    assert m["near_fraction"] == pytest.approx(0.5)
    assert m["zero_near_mae_m"] == pytest.approx(0.0025)  # predicting the surface everywhere


def test_uniform_block_metrics_follow_the_recipe_columns():
    scale = np.array([1.0])
    d_true = np.array([[-0.1, 0.2, -0.3, 0.4]])
    d_pred = np.array([[0.1, 0.2, -0.3, -0.4]])  # wrong signs at columns 0 and 3
    # columns 0-1 are surface samples, 2-3 uniform queries (recipe indices 2048+)
    columns = np.array([0, 1, 2048, 3000])
    m = sdf_metrics(np.tanh(d_pred), np.tanh(d_true), scale, gain=1.0, columns=columns)
    assert m["sign_acc"] == pytest.approx(0.5)
    assert m["uniform_sign_acc"] == pytest.approx(0.5)  # column 3 wrong, column 2 right
    # inside sets among uniform queries: true {2}, predicted {2, 3}
    assert m["uniform_inside_iou"] == pytest.approx(0.5)
    views = ViewSet(
        np.zeros((1, 4, 3), np.float32),
        np.zeros((1, 3072, 3), np.float32),
        np.zeros((1, 3072), np.float32),
        scale,
        ["a"],
    )
    assert views.thinned(3).recipe_columns().tolist() == list(range(0, 3072, 3))


def test_evaluate_objects_per_object_and_mean():
    mesh = get_object("train", "box_0000").surface_mesh()
    T = _pose(0)
    views = {}
    for k, name in enumerate(["a", "b"]):
        cloud = _view("box_0000", T, k)
        ex = make_sdf_labels(cloud, mesh, np.random.default_rng(k), T)
        views[name] = ViewSet.from_labels([ex], [name])
    torch.manual_seed(0)
    result = evaluate_objects(PointSDF(TINY), views)
    assert set(result["per_object"]) == {"a", "b"}
    per = [result["per_object"][n]["near_mae_m"] for n in "ab"]
    assert result["mean"]["near_mae_m"] == pytest.approx(np.mean(per))


def test_eval_sdf_measures_a_finished_checkpoint_on_real_meshes(dataset, tmp_path):
    from tests.conftest import SHARED_YCB
    from vtgrasp_cli.app import main

    if not (SHARED_YCB / "YcbMasterChefCan" / "model.urdf").is_file():
        pytest.skip(f"real YCB meshes not found at {SHARED_YCB}")
    model = run(_config(dataset, tmp_path / "p.pt"))
    out = tmp_path / "ycb.json"
    args = [
        "eval-sdf",
        "--model",
        str(model),
        "--objects",
        str(SHARED_YCB),
        "--yaws",
        "0",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    result = json.loads(out.read_text())
    assert len(result["per_object"]) == 4 and result["views_per_object"]["YcbMasterChefCan"] == 1
    for metrics in result["per_object"].values():
        assert 0.0 <= metrics["uniform_sign_acc"] <= 1.0 and metrics["zero_near_mae_m"] > 0.0
    assert result["checkpoint_sha256"] == sha256_file(model)


def test_eval_sdf_bad_input_exits_2_with_one_line(tmp_path, capsys):
    from vtgrasp_cli.app import main

    args = [
        "eval-sdf",
        "--model",
        str(tmp_path / "none.pt"),
        "--objects",
        "ycb-like",
        "--out",
        str(tmp_path / "x.json"),
    ]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "none.pt" in err[0]
    assert not (tmp_path / "x.json").exists()
