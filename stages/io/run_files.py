"""The planning files of a run folder: ``preshape.json`` and ``contact.json``.

A run folder holds one episode (ARCHITECTURE §2b): ``vtgrasp scene`` writes ``scene.json``,
``plan-preshape`` adds ``preshape.json``, ``plan-contact`` adds ``contact.json``, ``execute``
adds ``episode.h5`` and ``outcome.json``. Every file carries a ``schema`` key; readers refuse
anything else with one line (exit code 2 at the CLI), and every record is validated against
its schema's model (:mod:`stages.io.records`: types, finite values, rigid poses, joint limits,
positive sizes, known statuses). Poses are 4x4 lists (m), joints rad.

``preshape.json`` (schema :data:`PRESHAPE_SCHEMA`):

| key | value |
|---|---|
| ``status`` | ``ok`` / ``no_preshape`` (no candidate passed) / ``unreachable`` (no arm IK) / |
| | ``no_path`` (no collision-free arm path) |
| ``method`` | ``ours`` (MDN + L-BFGS-B) / ``b3`` (positives-only MDN, no optimisation) |
| ``T_world_palm``, ``T_object_palm`` | palm pose, world and perceived object frame |
| ``palm_pose`` | (6,) the same in the object frame: xyz m + URDF rpy rad (the classifier's input) |
| ``preshape_joints`` | (8,) joints 0 and 1 of each finger, rad |
| ``q_hand`` | (16,) all hand joints of the preshape (the 8 above; joints 2, 3 as planned) |
| ``q_arm`` | (7,) arm joints at the preshape |
| ``arm_path`` | (K, 7) collision-free arm waypoints from ``ARM_HOME`` to ``q_arm`` |
| ``objective`` | ``log_hp``, ``log_g``, ``total`` at the chosen preshape (and at its start) |
| ``timing`` | seconds per phase |

``contact.json`` (schema :data:`CONTACT_SCHEMA`):

| key | value |
|---|---|
| ``status`` | the solver's ``converged`` / ``stalled`` / ``infeasible``, or ``no_preshape`` |
| ``sdf`` | ``pointsdf`` / ``visible-mesh`` / ``true-mesh`` |
| ``q_preshape`` | (16,) the start, copied from ``preshape.json`` |
| ``q_target`` | (16,) hand joints of the planned contact configuration, rad |
| ``contact_points`` | (4, 3) the solver's surface points p_i, world, m |
| ``fingertip_points`` | (4, 3) fingertip points phi_p^i(q_target), world, m |
| ``sdf_at_fingertips`` | (4,) SDF^ at those points, m |
| ``iterations``, ``timing`` | solver iterations; seconds |
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from stages.errors import InputError
from stages.io.atomic import write_text

SCENE_SCHEMA = "vtgrasp.scene/1"
PRESHAPE_SCHEMA = "vtgrasp.preshape/1"
CONTACT_SCHEMA = "vtgrasp.contact/1"
OUTCOME_SCHEMA = "vtgrasp.outcome/1"
SCENE_FILE = "scene.json"
PRESHAPE_FILE = "preshape.json"
CONTACT_FILE = "contact.json"
OUTCOME_FILE = "outcome.json"
REGRASP_FILE = "regrasp.json"
"""The attempts of an h_c-rejected grasp and its regrasps (:mod:`stages.regrasp`)."""
SCENE_FILES = (SCENE_FILE, "rgb.png", "depth.png", "cloud.ply", "voxels.npy", "voxels_full.npy")
"""What ``vtgrasp scene`` writes into a run folder (each with its manifest where it has one)."""
PLAN_FILES = (PRESHAPE_FILE, CONTACT_FILE)
"""The plans the planning stages add."""


def read_json_file(path: str | Path, schema: str, what: str) -> dict[str, Any]:
    """Read a run-folder JSON file of ``schema``; InputError (one line) otherwise.

    Args:
        path: the file.
        schema: the expected ``schema`` value.
        what: how to name the file in the error (``"preshape"``; the command that makes it).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} not found: {path}")
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: not JSON ({err})") from None
    if not isinstance(record, dict) or record.get("schema") != schema:
        found = record.get("schema") if isinstance(record, dict) else type(record).__name__
        raise InputError(f"{path}: schema {found!r}, expected {schema!r}")
    from stages.io.records import validate_record

    return validate_record(record, schema, path)


def write_json_file(path: str | Path, schema: str, record: dict[str, Any]) -> Path:
    """Write ``record`` with its ``schema`` key first, atomically."""
    return write_text(path, json.dumps({"schema": schema, **record}, indent=2) + "\n")


def read_outcome(run: str | Path) -> dict[str, Any]:
    """``outcome.json`` of a run folder (written by ``vtgrasp execute``)."""
    path = Path(run) / OUTCOME_FILE
    return read_json_file(path, OUTCOME_SCHEMA, "outcome (run vtgrasp execute)")


def perceived_box(scene: dict, where: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(T_world_object (4, 4), size (3,) m)``, the perceived box of a ``scene.json`` read from
    run folder ``where``; InputError (one line) when it is missing or malformed."""
    try:
        T = np.asarray(scene["perception"]["T_world_object"], dtype=float)
        size = np.asarray(scene["perception"]["size"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{where}/scene.json: no perceived object frame and size") from None
    if (
        T.shape != (4, 4)
        or size.shape != (3,)
        or not (np.isfinite(T).all() and np.isfinite(size).all())
    ):
        raise InputError(f"{where}/scene.json: perceived object frame or size is malformed")
    return T, size


def read_scene(run: str | Path) -> dict[str, Any]:
    """``scene.json`` of a run folder (written by ``vtgrasp scene``)."""
    return read_json_file(Path(run) / SCENE_FILE, SCENE_SCHEMA, "scene (run vtgrasp scene)")


def read_cloud(run: str | Path) -> np.ndarray:
    """(N, 3) float64 perceived object cloud, world frame, m, from ``cloud.ply``.

    InputError when missing, unreadable, empty or not finite.
    """
    import trimesh

    path = Path(run) / "cloud.ply"
    if not path.is_file():
        raise InputError(f"object cloud not found: {path} (run vtgrasp scene)")
    try:
        points = np.asarray(trimesh.load(path, file_type="ply").vertices, dtype=np.float64)
    except Exception as err:  # trimesh raises many types for a corrupt file
        raise InputError(f"{path}: not a readable PLY point cloud ({err})") from None
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise InputError(f"{path}: expected an (N, 3) cloud, got shape {points.shape}")
    if not np.isfinite(points).all():
        raise InputError(f"{path}: the cloud has NaN or infinite points")
    return points


def read_voxels(run: str | Path, name: str = "voxels.npy") -> np.ndarray:
    """(32, 32, 32) uint8 occupancy grid of a run folder; InputError when missing or malformed."""
    path = Path(run) / name
    if not path.is_file():
        raise InputError(f"voxel grid not found: {path} (run vtgrasp scene)")
    try:
        grid = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as err:
        raise InputError(f"{path}: not a .npy array ({err})") from None
    if grid.shape != (32, 32, 32):
        raise InputError(f"{path}: expected a (32, 32, 32) grid, got {grid.shape}")
    if grid.dtype.kind not in "biuf" or not np.isin(grid, (0, 1)).all():
        raise InputError(f"{path}: an occupancy grid holds only 0 and 1 (NaN or other values)")
    return grid.astype(np.uint8)


def read_preshape(run: str | Path) -> dict[str, Any]:
    """``preshape.json`` of a run folder (written by ``vtgrasp plan-preshape``)."""
    path = Path(run) / PRESHAPE_FILE
    return read_json_file(path, PRESHAPE_SCHEMA, "preshape (run plan-preshape)")


def read_contact(run: str | Path) -> dict[str, Any]:
    """``contact.json`` of a run folder (written by ``vtgrasp plan-contact``)."""
    path = Path(run) / CONTACT_FILE
    return read_json_file(path, CONTACT_SCHEMA, "contact plan (run plan-contact)")
