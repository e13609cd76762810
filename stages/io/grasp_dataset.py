"""``grasps.h5``: the grasp dataset written by ``vtgrasp collect`` (schema ``vtgrasp.grasps/1``).

One row per executed grasp (trials that found no reachable preshape are counted in the file's
attributes, not stored). Arrays, all along axis 0 = grasp:

| name | shape | dtype | unit / frame |
|---|---|---|---|
| ``trial_index`` | (N,) | int64 | index of the trial that made the grasp (seeds derive from it) |
| ``object_name`` | (N,) | str | object within ``attrs["object_set"]`` |
| ``yaw`` | (N,) | float64 | rad, object yaw on the table |
| ``T_world_object_true`` | (N, 4, 4) | float64 | settled true object pose, world |
| ``T_world_object`` | (N, 4, 4) | float64 | perceived object frame (PCA), world |
| ``size`` | (N, 3) | float32 | m, perceived object extents along the object frame |
| ``cloud`` | (N, 1000, 3) | float32 | m, partial object cloud, world frame |
| ``voxels`` | (N, 32, 32, 32) | uint8 | partial-view occupancy, object frame |
| ``voxels_full`` | (N, 32, 32, 32) | uint8 | occupancy of the true mesh, same grid |
| ``T_object_palm`` | (N, 4, 4) | float64 | palm pose in the perceived object frame |
| ``palm_pose`` | (N, 6) | float32 | the same as xyz (m) + rpy (rad, URDF convention) |
| ``q_preshape`` | (N, 16) | float32 | rad, hand joints of the preshape |
| ``preshape_joints`` | (N, 8) | float32 | rad, joints 0 and 1 of each finger (the preshape's 8) |
| ``q_contact`` | (N, 16) | float32 | rad, the Eq. 5 solution |
| ``q_final`` | (N, 16) | float32 | rad, measured hand joints after the squeeze |
| ``q_arm`` | (N, 7) | float32 | rad, arm joints of the preshape |
| ``label`` | (N,) | int8 | 1 = lifted and held, 0 = not |
| ``solver_status`` | (N,) | str | converged / stalled / infeasible |
| ``status`` | (N,) | str | ok / lift_unreachable |
| ``lifted_height`` | (N,) | float32 | m, lowest object point above the table after the hold |
| ``solver_iterations`` | (N,) | int32 | Gauss-Newton iterations |
| ``time_total`` | (N,) | float32 | s, wall time of the trial |

Attributes: ``schema``, ``object_set``, ``seed``, ``config`` (JSON), ``trials_done`` (trials
processed, executed or not), ``no_preshape`` (trials without a usable preshape), ``no_object``
(trials whose depth image showed no object), ``errors`` (trials whose object could not be
built, e.g. a broken mesh; their messages are logged), ``committed``
(rows that are complete; rows beyond it are discarded on resume).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import h5py
import numpy as np
from scipy.spatial.transform import Rotation

from stages.errors import InputError

GRASPS_SCHEMA = "vtgrasp.grasps/1"
CLOUD_POINTS = 1000

_STR = h5py.string_dtype()
FIELDS: dict[str, tuple[tuple[int, ...], object]] = {
    "trial_index": ((), np.int64),
    "object_name": ((), _STR),
    "yaw": ((), np.float64),
    "T_world_object_true": ((4, 4), np.float64),
    "T_world_object": ((4, 4), np.float64),
    "size": ((3,), np.float32),
    "cloud": ((CLOUD_POINTS, 3), np.float32),
    "voxels": ((32, 32, 32), np.uint8),
    "voxels_full": ((32, 32, 32), np.uint8),
    "T_object_palm": ((4, 4), np.float64),
    "palm_pose": ((6,), np.float32),
    "q_preshape": ((16,), np.float32),
    "preshape_joints": ((8,), np.float32),
    "q_contact": ((16,), np.float32),
    "q_final": ((16,), np.float32),
    "q_arm": ((7,), np.float32),
    "label": ((), np.int8),
    "solver_status": ((), _STR),
    "status": ((), _STR),
    "lifted_height": ((), np.float32),
    "solver_iterations": ((), np.int32),
    "time_total": ((), np.float32),
}
PRESHAPE_JOINT_INDICES = (0, 1, 4, 5, 8, 9, 12, 13)
_STR_FIELDS = {name for name, (_, dtype) in FIELDS.items() if dtype is _STR}


def palm_pose_vector(T_object_palm: np.ndarray) -> np.ndarray:
    """(6,) xyz (m) + URDF rpy (rad) of a (4, 4) pose.

    Top grasps sit exactly at pitch -pi/2 (gimbal lock); scipy then puts the whole rotation
    into roll and yaw = 0, which is still a unique encoding, so its warning is silenced.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        rpy = Rotation.from_matrix(T_object_palm[:3, :3]).as_euler("xyz")
    return np.concatenate([T_object_palm[:3, 3], rpy])


def row_from_trial(record: dict) -> dict[str, np.ndarray]:
    """The dataset row of one executed trial record (see ``stages.collection.trial.run_trial``)."""
    q_pre = np.asarray(record["q_preshape"])
    return {
        "trial_index": record["trial_index"],
        "object_name": record["object_name"],
        "yaw": record["yaw"],
        "T_world_object_true": record["T_world_object_true"],
        "T_world_object": record["T_world_object"],
        "size": record["size"],
        "cloud": record["cloud"],
        "voxels": record["voxels"],
        "voxels_full": record["voxels_full"],
        "T_object_palm": record["T_object_palm"],
        "palm_pose": palm_pose_vector(record["T_object_palm"]),
        "q_preshape": q_pre,
        "preshape_joints": q_pre[list(PRESHAPE_JOINT_INDICES)],
        "q_contact": record["q_contact"],
        "q_final": record["q_final"],
        "q_arm": record["q_arm"],
        "label": record["label"],
        "solver_status": record["solver_status"],
        "status": record["status"],
        "lifted_height": record["lifted_height"],
        "solver_iterations": record["solver_iterations"],
        "time_total": record["timing"]["total"],
    }


class GraspWriter:
    """Appends rows to ``grasps.h5`` in chunks; reopening an existing file resumes it.

    Rows are first written, then ``committed`` is raised and the file flushed, so a file cut
    short mid-chunk is truncated back to its last committed row on the next open.
    """

    def __init__(self, path: str | Path, object_set: str, seed: int, config: dict, resume: bool):
        self.path = Path(path)
        exists = self.path.exists()
        if exists and not resume:
            raise InputError(f"{self.path} exists; pass --resume to continue it or remove it")
        if exists:
            self.file = h5py.File(self.path, "a")
            check_schema(self.file, self.path)
            for key, value in (("object_set", object_set), ("seed", seed)):
                if self.file.attrs[key] != value:
                    raise InputError(
                        f"{self.path} was collected with {key}="
                        f"{self.file.attrs[key]!r}, not {value!r}; cannot resume"
                    )
            committed = int(self.file.attrs["committed"])
            for name in FIELDS:
                self.file[name].resize(committed, axis=0)
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.file = h5py.File(self.path, "w")
            self.file.attrs.update(
                schema=GRASPS_SCHEMA,
                object_set=object_set,
                seed=seed,
                config=json.dumps(config),
                trials_done=0,
                no_preshape=0,
                no_object=0,
                committed=0,
            )
            for name, (shape, dtype) in FIELDS.items():
                compression = "gzip" if name in ("voxels", "voxels_full", "cloud") else None
                self.file.create_dataset(
                    name,
                    shape=(0, *shape),
                    maxshape=(None, *shape),
                    dtype=dtype,
                    chunks=(64, *shape),
                    compression=compression,
                )
            self.file.flush()

    @property
    def trials_done(self) -> int:
        return int(self.file.attrs["trials_done"])

    @property
    def n_grasps(self) -> int:
        return int(self.file.attrs["committed"])

    def n_successes(self) -> int:
        return int(np.sum(self.file["label"][: self.n_grasps]))

    def append(self, records: list[dict]) -> None:
        """Append one chunk of trial records (executed or not), in trial order."""
        rows = [row_from_trial(r) for r in records if "q_contact" in r]
        n0 = self.n_grasps
        n1 = n0 + len(rows)
        for name in FIELDS:
            dataset = self.file[name]
            dataset.resize(n1, axis=0)
            if rows:
                dataset[n0:n1] = np.asarray(
                    [row[name] for row in rows], dtype=object if name in _STR_FIELDS else None
                )
        self.file.attrs["trials_done"] = self.trials_done + len(records)
        self.file.attrs["no_preshape"] = int(self.file.attrs["no_preshape"]) + sum(
            r["status"] == "no_preshape" for r in records
        )
        for status in ("no_object", "error"):
            key = "no_object" if status == "no_object" else "errors"
            self.file.attrs[key] = int(self.file.attrs.get(key, 0)) + sum(
                r["status"] == status for r in records
            )
        self.file.attrs["committed"] = n1
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def check_schema(file: h5py.File, path: Path) -> None:
    schema = file.attrs.get("schema")
    if schema != GRASPS_SCHEMA:
        raise InputError(
            f"{path}: not a vtgrasp grasp dataset (schema {schema!r}, expected {GRASPS_SCHEMA!r})"
        )


def open_grasps(path: str | Path) -> h5py.File:
    """Open a ``grasps.h5`` for reading; InputError if missing or of another schema."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"grasp dataset not found: {path}")
    try:
        file = h5py.File(path, "r")
    except OSError as err:
        raise InputError(f"{path}: not an HDF5 file ({err})") from None
    check_schema(file, path)
    return file
