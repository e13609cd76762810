"""Shared test set-up: every RNG seeded; paths to optional external fixtures."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
SHARED_YCB = REPO.parent / "shared" / "ycb"


torch.set_num_threads(1)  # as the CLI: small problems on 2 cores only lose to thread contention


def _pose(xyz) -> list[list[float]]:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T.tolist()


def valid_scene_record(
    name: str = "spam",
    xyz=(0.62, 0.0, 0.1),
    size=(0.08, 0.06, 0.19),
    truth: bool = False,
) -> dict:
    """A complete ``scene.json`` record that its reader accepts (:mod:`stages.io.records`), of
    ycb-like object ``name`` perceived (and, with ``truth``, lying) at ``xyz`` m upright, with
    round numbers for the camera: for run folders whose scene is never rendered."""
    record = {
        "object": {"set": "ycb-like", "name": name, "yaw_deg": 0.0},
        "seed": 0,
        "camera": {
            "width": 640,
            "height": 576,
            "fx": 417.0,
            "fy": 452.0,
            "cx": 319.5,
            "cy": 287.5,
            "T_world_camera": _pose((1.4, 0.0, 0.9)),
        },
        "perception": {
            "T_world_object": _pose(xyz),
            "size": list(size),
            "voxel_size": 0.0075,
            "table_plane": [0.0, 0.0, 1.0, 0.0],
        },
    }
    if truth:
        record["truth"] = {"T_world_object": _pose(xyz), "extents": list(size), "mass": 0.6}
    return record


def mid_hand_joints() -> list[float]:
    """(16,) rad, the middle of every hand joint's range: the joints of a valid plan."""
    from stages.robot.description import hand_joint_limits

    return hand_joint_limits().mean(axis=1).tolist()


@pytest.fixture(autouse=True)
def _seed_everything():
    random.seed(0)
    np.random.seed(0)  # noqa: NPY002 - legacy global RNG seeded for any library that uses it
    torch.manual_seed(0)
    yield


def synthetic_box(rng: np.random.Generator):
    """A box of random size standing on the table: ``(size (3,) m, partial grid, full grid,
    T_world_object (4, 4))``; the grids (32, 32, 32) uint8, the partial one the camera-facing
    half of the full one."""
    size = rng.uniform([0.04, 0.04, 0.04], [0.10, 0.10, 0.22])
    full = np.zeros((32, 32, 32), np.uint8)
    half = np.round(size / size.max() * 13).astype(int)
    lo, hi = 16 - half, 16 + half
    full[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = 1
    partial = full.copy()
    partial[16:] = 0
    T_wo = np.eye(4)
    T_wo[:3, 3] = [0.62, 0.0, size[2] / 2]
    return size, partial, full, T_wo


def synthetic_record(index, name, T_wo, size, grids, T_op, q, label, rng) -> dict:
    """One collection record of a synthetic grasp (``grids``: partial and full voxels; ``q``
    (16,) rad the preshape; the cloud drawn from ``rng`` inside the box)."""
    partial, full = grids
    return {
        "trial_index": index,
        "object_name": name,
        "yaw": 0.0,
        "T_world_object_true": T_wo,
        "T_world_object": T_wo,
        "size": size,
        "cloud": rng.uniform(-0.5, 0.5, (1000, 3)) * size + T_wo[:3, 3],
        "voxels": partial,
        "voxels_full": full,
        "T_object_palm": T_op,
        "q_preshape": q,
        "q_contact": q + 0.3,
        "q_final": q + 0.4 * label,
        "q_arm": np.zeros(7),
        "label": label,
        "solver_status": "converged",
        "status": "ok",
        "lifted_height": 0.1 * label,
        "solver_iterations": 3,
        "timing": {"total": 1.0},
    }


def write_synthetic_grasps(path: Path, n_objects: int = 10, per_object: int = 6, seed: int = 0):
    """A small ``grasps.h5`` of synthetic boxes with a separable label, for trainer tests.

    Each object is a box of random size; its partial grid is the camera-facing half of the
    box, the full grid the whole box. Palm poses are top or side grasps around it; the label is
    1 for top grasps (separable by the palm pose alone).
    """
    from stages.io.grasp_dataset import GraspWriter

    rng = np.random.default_rng(seed)
    writer = GraspWriter(path, "synthetic", seed, {"synthetic": True}, resume=False)
    records, index = [], 0
    for o in range(n_objects):
        size, partial, full, T_wo = synthetic_box(rng)
        for _ in range(per_object):
            top = rng.random() < 0.5
            T_op = np.eye(4)
            if top:
                T_op[:3, :3] = np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0.0]])  # palm faces down
                T_op[:3, 3] = [0.0, 0.0, size[2] / 2 + 0.06 + rng.normal(0, 0.01)]
            else:
                T_op[:3, 3] = [-(size[0] / 2 + 0.03 + rng.normal(0, 0.01)), 0.0, 0.0]
            label = int(top)
            q = rng.uniform(0.0, 0.5, 16)
            records.append(
                synthetic_record(
                    index, f"box_{o:03d}", T_wo, size, (partial, full), T_op, q, label, rng
                )
            )
            index += 1
    writer.append(records)
    writer.close()
    return path


@pytest.fixture(scope="session")
def synthetic_grasps(tmp_path_factory) -> Path:
    """Path of a synthetic ``grasps.h5`` (60 grasps on 10 boxes)."""
    return write_synthetic_grasps(tmp_path_factory.mktemp("grasps") / "grasps.h5")


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory, synthetic_grasps) -> Path:
    """A models folder with an autoencoder (2 epochs) and classifiers (40 epochs) trained on
    the synthetic grasps: enough for the planners' plumbing, not for good grasps."""
    from stages import train_autoencoder, train_classifiers

    folder = tmp_path_factory.mktemp("models")
    train_autoencoder.run(
        train_autoencoder.TrainAutoencoderConfig(
            data=synthetic_grasps, out=folder / "autoencoder.pt", epochs=2, val_fraction=0.25
        )
    )
    train_classifiers.run(
        train_classifiers.TrainClassifiersConfig(
            data=synthetic_grasps,
            autoencoder=folder / "autoencoder.pt",
            out=folder / "classifiers.pt",
            epochs=40,
            classifier_batch=16,
            mdn_batch=16,
            val_fraction=0.25,
        )
    )
    return folder


@pytest.fixture(scope="session")
def pringles_oracle_run(tmp_path_factory) -> Path:
    """A run folder: a pringles scene with an oracle top grasp (heuristic preshape, IK, Eq. 5 on
    the true mesh); tests copy it before executing."""
    from stages import scene
    from stages.io.run_files import CONTACT_SCHEMA, PRESHAPE_SCHEMA, write_json_file
    from stages.objects.registry import get_object
    from stages.planning.oracle import OracleConfig, plan_oracle
    from stages.sim.world import World

    run = tmp_path_factory.mktemp("pringles")
    scene.run(scene.SceneConfig(object="pringles", run=run, noise=False))
    model = get_object("ycb-like", "pringles")
    with World(robot="full", seed=0) as world:
        world.reset_joints(q_hand=None, q_arm=np.zeros(7))
        spawned = model.spawn(world.client, model.resting_position(world.config.object_xy), 0.0)
        world.settle(spawned.body_id)
        preshape, contact = plan_oracle(
            world, spawned, model, seed=1, config=OracleConfig(approach="top")
        )
    assert preshape["status"] == "ok" and contact["status"] == "converged"
    write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, preshape)
    write_json_file(run / "contact.json", CONTACT_SCHEMA, contact)
    return run
