"""``python -m stages.evaluation.prior_coverage``: how well g and g_pos cover the validation
preshapes (NLL, std against floor, coverage of draws, 0.5 deg tilts, plan-preshape's filters).

The priors under test are made by hand: both components' means sit at the normaliser's mean
(the data's constant palm orientation) and their log-stds are set per coordinate, so the floor,
the tilt cost and the coverage have known values; one folder is trained by the trainer to check
that the NLL in the trainer's unit is its ``val_nll`` on the same split.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from stages.evaluation import prior_coverage as pcov
from stages.planning import preshape_candidates as pc
from tests.conftest import synthetic_box, synthetic_record

RPY = (0.3, 0.2, -0.4)
"""rad, the palm orientation of every grasp of the fabricated dataset (no gimbal lock)."""
POSITION = (0.0, 0.0, 0.1)
JOINT = 0.3
STD = np.array([0.01] * 3 + [0.1, 0.2, 0.05] + [0.05] * 8, np.float32)
"""The normaliser's std of the hand-made priors: position m, roll / pitch / yaw rad (each its
own, so that a mixed-up angle shows), joints rad."""
EULER_FLOORS = 1e-3 * STD[3:6].astype(float)
"""rad, the euler priors' roll, pitch and yaw floors (``min_std`` 1e-3 of the normaliser's)."""
AT_FLOOR, DATA_STD, BROAD = -30.0, 0.0, math.log(20.0)
"""Raw log-std outputs: at the floor; about the normaliser's std; 20x it (2 rad on angles)."""
SHARP = {"angles": AT_FLOOR, "rest": DATA_STD}
"""Orientation at its floor, position and joints as wide as the normaliser's std."""


def _grasps(path, rpy=RPY, n_objects: int = 12, per_object: int = 4, seed: int = 0):
    """A ``grasps.h5`` of boxes, every palm at orientation ``rpy`` (position and joints
    scattered, 1 cm and 0.05 rad), every other grasp successful."""
    from stages.io.grasp_dataset import GraspWriter

    rng = np.random.default_rng(seed)
    writer = GraspWriter(path, "synthetic", seed, {"synthetic": True}, resume=False)
    records = []
    R = Rotation.from_euler("xyz", rpy).as_matrix()
    for o in range(n_objects):
        size, partial, full, T_wo = synthetic_box(rng)
        for _ in range(per_object):
            T_op = np.eye(4)
            T_op[:3, :3] = R
            T_op[:3, 3] = np.asarray(POSITION) + rng.normal(0, 0.01, 3)
            q = JOINT + rng.normal(0, 0.05, 16)
            label = int(len(records) % 2 == 0)
            grids = (partial, full)
            records.append(
                synthetic_record(
                    len(records), f"box_{o:03d}", T_wo, size, grids, T_op, q, label, rng
                )
            )
    writer.append(records)
    writer.close()
    return path


@pytest.fixture(scope="module")
def grasps(tmp_path_factory):
    return _grasps(tmp_path_factory.mktemp("grasps") / "grasps.h5")


def _autoencoder(folder):
    """An untrained, finished ``autoencoder.pt`` (with its manifest) in ``folder``."""
    from stages.io.checkpoint import save_checkpoint
    from stages.io.manifest import write_manifest
    from stages.models.voxel_autoencoder import VoxelAutoencoder

    torch.manual_seed(0)
    path = folder / "autoencoder.pt"
    record = {
        "kind": "autoencoder",
        "complete": True,
        "epoch": 1,
        "models": {"autoencoder": VoxelAutoencoder().state_dict()},
        "model_config": {"autoencoder": {"latent_dim": 100}},
    }
    save_checkpoint(path, record)
    write_manifest(path, "train-autoencoder", {}, seed=0)
    return path


def _data_mean(grasps) -> torch.Tensor:
    """(14,) the preshape all grasps share (orientation exact, position and joints nominal)."""
    from stages.io.grasp_dataset import open_grasps

    with open_grasps(grasps) as f:
        rpy = f["palm_pose"][0, 3:6]
    return torch.tensor([*POSITION, *rpy.tolist(), *[JOINT] * 8], dtype=torch.float32)


def _models(
    folder,
    grasps,
    orientation: str,
    raw: dict[str, float] | list[dict[str, float]],
    record_mdn: bool = True,
    logits=(0.0, 0.0),
    offset=(0.0, 0.0, 0.0),
):
    """A models folder whose g and g_pos put both components at the data's preshape (its
    orientation moved by ``offset`` rpy rad), mixed by ``logits``, with raw log-std outputs
    ``raw`` (``"angles"`` for roll, pitch and yaw, ``"rest"`` for the others; one dict per
    component or one for both); without ``record_mdn`` the checkpoint records no MDN model (as
    the checkpoints older than the von Mises one)."""
    from stages.io.checkpoint import save_checkpoint
    from stages.io.manifest import sha256_file, write_manifest
    from stages.models import palm_orientation as po
    from stages.train_classifiers import build_models, mdn_config

    folder.mkdir(parents=True, exist_ok=True)
    ae = _autoencoder(folder)
    mdn = mdn_config(orientation)
    nets = build_models(100, "rpy", mdn)
    bias = []
    for r in raw if isinstance(raw, list) else [raw, raw]:
        b = torch.full((14,), r["rest"])
        b[3:6] = r["angles"]
        bias.append(b)
    std = torch.as_tensor(STD).clone()
    if orientation == "von_mises":
        std[list(po.CIRCULAR)] = 1.0  # as fit_normaliser sets them
    mean = _data_mean(grasps)
    mean[3:6] += torch.as_tensor(offset, dtype=torch.float32)
    with torch.no_grad():
        for name in ("g", "g_pos"):
            g = nets[name]
            g.preshape_normaliser.mean.copy_(mean)
            g.preshape_normaliser.std.copy_(std)
            for head in (g.logits_head, g.mean_head, g.log_std_head):
                head.weight.zero_()
                head.bias.zero_()
            g.log_std_head.bias.copy_(torch.cat(bias))
            g.logits_head.bias.copy_(torch.as_tensor(logits))
    wide = np.array([1.0] * 3 + [math.pi] * 3 + [2.0] * 8)
    model_config = {
        "latent_dim": 100,
        "pose_encoding": "rpy",
        "bounds": {"lower": (-wide).tolist(), "upper": wide.tolist()},
        **({"mdn": mdn} if record_mdn else {}),
    }
    path = folder / "classifiers.pt"
    save_checkpoint(
        path,
        {
            "kind": "classifiers",
            "complete": True,
            "epoch": 1,
            "inputs": {"autoencoder": {"path": str(ae), "sha256": sha256_file(ae)}},
            "models": {k: m.state_dict() for k, m in nets.items()},
            "model_config": model_config,
        },
    )
    write_manifest(path, "train-classifiers", {}, seed=0)
    return folder


def _run(tmp_path, grasps, folders, *extra: str) -> dict:
    out = tmp_path / "report.json"
    argv = ["--data", str(grasps), *[a for f in folders for a in ("--models", str(f))]]
    assert pcov.main([*argv, "--val-fraction", "0.25", *extra, "--out", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("orientation", ["euler", "von_mises"])
def test_a_component_at_its_floor_is_reported_at_the_models_own_floors(
    tmp_path, grasps, orientation, capsys
):
    raw = [{"angles": AT_FLOOR, "rest": AT_FLOOR}, {"angles": BROAD, "rest": BROAD}]
    folder = _models(tmp_path / "m", grasps, orientation, raw, logits=(0.0, math.log(3.0)))
    (entry,) = _run(tmp_path, grasps, [folder])["models"]
    expected = [math.radians(1.0)] * 3 if orientation == "von_mises" else EULER_FLOORS
    for prior in ("g", "g_pos"):
        p = entry[prior]
        assert p["orientation"] == orientation
        assert [p["floor_rad"][d] for d in ("roll", "pitch", "yaw")] == pytest.approx(expected)
        floor, broad = p["components"]
        assert (floor["index"], floor["mean_weight"]) == (0, pytest.approx(0.25))
        assert (broad["index"], broad["mean_weight"]) == (1, pytest.approx(0.75))
        assert set(floor["median_std_over_floor"]) == set(pcov.DIMS)
        assert all(
            v == pytest.approx(1.0, abs=1e-4) for v in floor["median_std_over_floor"].values()
        )
        assert set(floor["share_at_floor"].values()) == {1.0}
        assert min(broad["median_std_over_floor"].values()) > 2.0
        assert set(broad["share_at_floor"].values()) == {0.0}
    assert 0 < entry["g_pos"]["rows"] < entry["g"]["rows"]  # g_pos: the successful rows only
    # the summary's component columns are the dominant (broad) one's
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("g "))
    assert row.split()[-3:-2] == ["0.750"]


def test_a_tilt_costs_a_sharp_prior_its_analytic_nats_and_a_broad_one_almost_nothing(
    tmp_path, grasps
):
    sharp_e, sharp_vm, broad = (
        _models(tmp_path / "e", grasps, "euler", SHARP),
        _models(tmp_path / "vm", grasps, "von_mises", SHARP),
        _models(tmp_path / "b", grasps, "euler", {"angles": BROAD, "rest": DATA_STD}),
    )
    report = _run(tmp_path, grasps, [sharp_e, sharp_vm, broad])
    d, vm_floor = math.radians(0.5), math.radians(1.0)
    tilts = [m["g"]["tilt_nll_increase_nats"] for m in report["models"]]
    names = ("roll_+0.5deg", "pitch_-0.5deg", "yaw_+0.5deg")
    for name, euler_floor in zip(names, EULER_FLOORS, strict=True):
        euler = 0.5 * (d / euler_floor) ** 2  # (d / floor)^2 / 2
        assert tilts[0][name]["median"] == pytest.approx(euler, rel=1e-3)
        assert tilts[0][name]["max"] == pytest.approx(euler, rel=1e-3)
        if name.startswith("pitch"):  # Gaussian at the 1 deg floor
            vm = 0.5 * (d / vm_floor) ** 2
        else:  # von Mises: kappa (1 - cos d), kappa = floor^-2
            vm = (1.0 - math.cos(d)) / vm_floor**2
        assert tilts[1][name]["median"] == pytest.approx(vm, rel=1e-2)
        assert abs(tilts[2][name]["median"]) < 1e-3 < tilts[1][name]["median"] < euler
    assert tilts[0]["yaw_seam_flip"] == {"rows": 0, "median": None, "max": None}
    # the sharp orientation costs nats in the orientation part only, not in position and joints
    e, b = report["models"][0]["g"], report["models"][2]["g"]
    assert e["nll_position_joints_nats"] == b["nll_position_joints_nats"]
    assert e["nll_orientation_part_nats"]["median"] < b["nll_orientation_part_nats"]["median"]
    assert e["nll_nats"]["median"] == pytest.approx(
        e["nll_position_joints_nats"]["median"] + e["nll_orientation_part_nats"]["median"],
        abs=1e-3,
    )  # every row has the same orientation part


def test_the_yaw_seam_flip_costs_euler_a_turn_and_von_mises_nothing(tmp_path):
    seam = _grasps(tmp_path / "seam.h5", rpy=(0.3, 0.2, math.pi))
    euler = _models(tmp_path / "e", seam, "euler", SHARP)
    von_mises = _models(tmp_path / "vm", seam, "von_mises", SHARP)
    report = _run(tmp_path, seam, [euler, von_mises], "--draws", "4")
    flips = [m["g"]["tilt_nll_increase_nats"]["yaw_seam_flip"] for m in report["models"]]
    assert flips[0]["rows"] == flips[1]["rows"] == report["data"]["val_rows"] > 0
    assert flips[0]["median"] > 1e6  # (2 pi / 5e-5 rad)^2 / 2
    assert abs(flips[1]["median"]) < 1e-3 and abs(flips[1]["max"]) < 1e-3


def _urdf_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll), written out."""
    c, s = np.cos, np.sin
    Rx = np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]])
    Ry = np.array([[c(pitch), 0, s(pitch)], [0, 1, 0], [-s(pitch), 0, c(pitch)]])
    Rz = np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def test_draws_at_the_data_cover_it_and_draws_off_it_by_their_angle(tmp_path, grasps, capsys):
    offset = (0.2, 0.0, 0.3)  # rad, roll and yaw: the angle depends on the convention
    at, off, broad = (
        _models(tmp_path / "at", grasps, "euler", SHARP),
        _models(tmp_path / "off", grasps, "euler", SHARP, offset=offset),
        _models(tmp_path / "b", grasps, "euler", {"angles": BROAD, "rest": DATA_STD}),
    )
    report = _run(tmp_path, grasps, [at, off, broad], "--draws", "16")
    assert report["settings"]["coverage_draws"] == 16
    a, o, b = (m["g"]["coverage_deg"] for m in report["models"])
    assert a["max"] < 0.05  # within a few floors (1e-4 rad) of the data
    R, moved = _urdf_rotation(*RPY), _urdf_rotation(*np.add(RPY, offset))
    angle = math.degrees(math.acos((np.trace(moved @ R.T) - 1.0) / 2.0))
    Ri, movedi = (_urdf_rotation(*rpy).T for rpy in (-np.asarray(RPY), -np.add(RPY, offset)))
    intrinsic = math.degrees(math.acos((np.trace(movedi @ Ri.T) - 1.0) / 2.0))  # Rx Ry Rz
    assert abs(angle - intrinsic) > 1.0  # the offset tells the conventions apart
    assert o["median"] == pytest.approx(angle, abs=0.05) and o["max"] == pytest.approx(
        angle, abs=0.05
    )
    assert b["median"] > 5.0 and b["max"] < 180.0
    out = capsys.readouterr().out
    assert "cov med" in out and out.count("\ng ") == 3 and out.count("\ng_pos ") == 3


def test_the_report_is_deterministic_and_its_old_checkpoints_load_as_euler(tmp_path, grasps):
    folder = _models(
        tmp_path / "old", grasps, "euler", {"angles": BROAD, "rest": DATA_STD}, record_mdn=False
    )
    args = ["--data", str(grasps), "--models", str(folder), "--split-seed", "1", "--draws", "8"]
    texts = []
    for k in range(2):
        assert pcov.main([*args, "--out", str(tmp_path / f"r{k}.json")]) == 0
        texts.append((tmp_path / f"r{k}.json").read_text())
    assert texts[0] == texts[1]
    report = json.loads(texts[0])
    assert report["models"][0]["g"]["orientation"] == "euler"
    assert report["data"]["split_seed"] == 1 and report["scenes"] == []
    assert report["models"][0]["scene_filters"] is None
    assert list(json.loads(texts[0])) == sorted(report)  # keys written sorted


@pytest.mark.parametrize("orientation", ["euler", "von_mises"])
def test_the_nll_in_the_trainers_unit_is_its_val_nll_on_the_same_split(
    tmp_path, grasps, orientation
):
    from stages import train_classifiers

    folder = tmp_path / "trained"
    folder.mkdir()
    ae = _autoencoder(folder)
    train_classifiers.run(
        train_classifiers.TrainClassifiersConfig(
            data=grasps,
            autoencoder=ae,
            out=folder / "classifiers.pt",
            epochs=1,
            val_fraction=0.25,
            split_seed=2,
            g_orientation=orientation,
        )
    )
    metrics = json.loads((folder / "classifiers.metrics.json").read_text())
    report = _run(tmp_path, grasps, [folder], "--split-seed", "2", "--draws", "4")
    split = metrics["split"]
    assert report["data"]["val_objects"] == split["val_objects"]
    assert report["data"]["val_rows"] == split["g_rows"][1]
    assert report["models"][0]["g_pos"]["rows"] == split["g_pos_rows"][1]
    for prior in ("g", "g_pos"):
        p = report["models"][0][prior]
        assert p["orientation"] == orientation
        assert p["nll_trainer_unit"]["mean"] == pytest.approx(
            metrics["metrics"][prior]["val_nll"], rel=1e-4, abs=1e-4
        )
        n = p["nll_nats"]
        assert n["median"] <= n["p95"] <= n["max"]
        assert p["nll_trainer_unit"]["median"] == pytest.approx(
            n["median"] - p["nll_trainer_unit"]["log_scale"], rel=1e-4, abs=1e-4
        )


def _bad_models(tmp_path):
    folder = tmp_path / "no_priors"
    folder.mkdir()
    _autoencoder(folder)
    return folder


@pytest.mark.parametrize(
    "case, needle",
    [
        ("missing data", "not found"),
        ("models without priors", "checkpoint not found"),
        ("missing scene", "scene.json"),
        ("no --out", "--out"),
        ("zero draws", "--draws"),
        ("bad split", "validation fraction"),
        ("out under a file", "cannot write"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, grasps, capsys, case, needle):
    good = _models(tmp_path / "m", grasps, "euler", {"angles": BROAD, "rest": BROAD})
    (tmp_path / "file").write_text("")
    out = tmp_path / ("file/r.json" if case == "out under a file" else "r.json")
    argv = {
        "missing data": ["--data", str(tmp_path / "none.h5"), "--models", str(good)],
        "models without priors": ["--data", str(grasps), "--models", str(_bad_models(tmp_path))],
        "missing scene": ["--data", str(grasps), "--models", str(good), "--scenes", str(tmp_path)],
        "no --out": ["--data", str(grasps), "--models", str(good)],
        "zero draws": ["--data", str(grasps), "--models", str(good), "--draws", "0"],
        "bad split": ["--data", str(grasps), "--models", str(good), "--val-fraction", "1.5"],
        "out under a file": ["--data", str(grasps), "--models", str(good), "--draws", "2"],
    }[case]
    if case != "no --out":
        argv += ["--out", str(out)]
    capsys.readouterr()
    assert pcov.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and needle in err[0]
    assert not out.exists()


# ------------------------------------------------------------------------------ --scenes


@pytest.fixture(scope="module")
def pringles_scene(tmp_path_factory):
    """A rendered pringles scene (no depth noise) and the shipped models."""
    from stages import scene
    from stages.models.bundle import default_models_dir, load_planning_models

    run = tmp_path_factory.mktemp("pringles")
    scene.run(scene.SceneConfig(object="pringles", run=run, noise=False))
    return run, default_models_dir(), load_planning_models(default_models_dir())


def test_the_draws_and_poses_are_plan_preshapes_b3_draws_and_poses(pringles_scene):
    from stages import plan_preshape as pp
    from stages.episode.config import LIFT_HEIGHT
    from stages.robot.kinematics import shared_robot_kinematics

    run, models_dir, models = pringles_scene
    config = pp.PlanPreshapeConfig(
        run=run, models=models_dir, method="b3", samples=6, candidates=6, seed=3
    )
    assert pc.PRESHAPE_CLEARANCE == config.clearance and LIFT_HEIGHT == config.lift_height
    scene = pcov.read_scene_folder(run)
    kin = shared_robot_kinematics()
    ranked = pp._rank_preshapes(config, models, scene.voxels, scene.size, scene.T_world_object, kin)
    x = pcov.draw_preshapes(models, models.g_pos, scene.voxels, scene.size, 6, 3)
    np.testing.assert_array_equal(x, ranked.x)
    theirs = pp._candidate_poses(config, ranked, scene.T_world_object, kin)
    ours = pcov.candidate_poses(x, scene.T_world_object, kin, 3)
    np.testing.assert_array_equal(theirs.order, np.arange(6))
    np.testing.assert_allclose(ours.T_world_palm, theirs.T_world_palm, atol=1e-12)
    np.testing.assert_array_equal(ours.q_hands, theirs.q_hands)
    np.testing.assert_array_equal(ours.ik.q_arm, theirs.ik.q_arm)
    np.testing.assert_array_equal(ours.ik.reachable, theirs.ik.reachable)
    np.testing.assert_array_equal(ours.lift.reachable, theirs.lift.reachable)
    np.testing.assert_array_equal(ours.lift.height, theirs.lift.height)


def test_the_scene_filters_count_every_draw_once(tmp_path, grasps, pringles_scene):
    run, models_dir, _ = pringles_scene
    report = _run(
        tmp_path, grasps, [models_dir], "--scenes", f"{run},", "--scene-draws", "4", "--draws", "4"
    )
    assert report["scenes"] == [str(run)]
    filters = report["models"][0]["scene_filters"]
    for prior in ("g", "g_pos"):
        f = filters[prior]
        assert set(pcov.FILTER_REASONS) <= set(f["reasons"])
        assert f["draws"] == 4 == f["passed"] + sum(f["reasons"].values())
        assert f["pass_share"] == pytest.approx(f["passed"] / 4)
        per = f["per_scene"][str(run)]
        assert per["passed"] == f["passed"] and per["reasons"] == f["reasons"]


def test_each_draw_counts_under_the_first_cheap_check_it_fails(pringles_scene):
    from stages.planning.arm_path import ArmPathOptions, ArmPathPlanner
    from stages.robot.kinematics import shared_robot_kinematics
    from stages.robot.self_collision import HandSelfCollision
    from stages.sim.world import World

    run, _, models = pringles_scene
    scene = pcov.read_scene_folder(run)
    T, size = scene.T_world_object, scene.size
    x = pcov.draw_preshapes(models, models.g, scene.voxels, size, 16, 0)
    poses = pcov.candidate_poses(x, T, shared_robot_kinematics(), 0)
    counts = pcov.screen(poses, T, size, 0)
    expected = dict.fromkeys(counts, 0)
    rows = zip(poses.q_hands, poses.ik.q_arm, poses.ik.reachable, poses.lift.reachable, strict=True)
    with HandSelfCollision() as self_collision, World(robot="full", seed=0) as world:
        for q_hand, q_arm, reachable, lifts in rows:
            planner = ArmPathPlanner(world, T, size, q_hand, ArmPathOptions(clearance=0.004), None)
            if not self_collision.check(q_hand).free:
                reason = "self_collision"
            elif not reachable:
                reason = "unreachable"
            elif not lifts:
                reason = "lift_unreachable"
            elif not planner.clear_of_table(q_arm):
                reason = "table"
            elif not planner.valid(q_arm, box="goal"):
                reason = "goal_invalid"
            else:
                reason = "pass"
            planner.close()
            expected[reason] += 1
    assert counts == expected
    assert expected["table"] and expected["goal_invalid"] and expected["pass"]  # all checked
