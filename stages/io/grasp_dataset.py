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
import logging
import os
import warnings
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
from scipy.spatial.transform import Rotation

from stages.errors import InputError
from stages.io.lock import ArtifactLock, lock_holder, pid_alive

log = logging.getLogger(__name__)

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
    short mid-chunk is truncated back to its last committed row on the next open (with a
    warning saying how many rows were dropped). While open, the writer holds
    ``grasps.h5.lock`` (:class:`stages.io.lock.ArtifactLock`): a second writer is refused with
    the pid of the first, and the lock of a killed writer is taken over.

    Everything that can refuse a resume (not HDF5, truncated, another schema, another object
    set, seed or execution, damaged committed rows) is checked read-only first, so a refused
    file is left exactly as it was.

    Args:
        path: the ``grasps.h5``.
        object_set, seed, config: recorded in a new file; a resumed file must have the same
            object set and seed.
        resume: continue an existing file (else an existing file is refused).
        execution: how the trials execute (episode settings and physics, JSON-able); recorded
            in a new file, and a resumed file that records other settings is refused.
        canonical: reads a file's recorded execution as this code writes it (e.g. without the
            fields removed since, at their old defaults), before the comparison; None: as is.
    """

    def __init__(
        self,
        path: str | Path,
        object_set: str,
        seed: int,
        config: dict,
        resume: bool,
        execution: dict | None = None,
        canonical: Callable[[dict], dict] | None = None,
    ):
        self.path = Path(path)
        self._canonical = canonical
        if self.path.exists() and not resume:
            raise InputError(_exists_message(self.path))
        self._lock = ArtifactLock(self.path).acquire()
        try:
            if self.path.exists() and not resume:  # made while we waited for the lock
                raise InputError(_exists_message(self.path))
            if self.path.exists():
                self.file = self._resume(object_set, seed, execution, config)
            else:
                self.file = self._create(object_set, seed, config, execution)
        except BaseException:
            self._lock.release()
            raise

    def _create(
        self, object_set: str, seed: int, config: dict, execution: dict | None
    ) -> h5py.File:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        file = h5py.File(self.path, "w")
        file.attrs.update(
            schema=GRASPS_SCHEMA,
            object_set=object_set,
            seed=seed,
            config=json.dumps(config),
            trials_done=0,
            no_preshape=0,
            no_object=0,
            committed=0,
        )
        if execution is not None:
            file.attrs["execution"] = json.dumps(execution)
        for name, (shape, dtype) in FIELDS.items():
            compression = "gzip" if name in ("voxels", "voxels_full", "cloud") else None
            file.create_dataset(
                name,
                shape=(0, *shape),
                maxshape=(None, *shape),
                dtype=dtype,
                chunks=(64, *shape),
                compression=compression,
            )
        file.flush()
        return file

    def _resume(
        self, object_set: str, seed: int, execution: dict | None, config: dict
    ) -> h5py.File:
        resume_fix = "cannot resume (remove it or use another --out)"
        with _open_h5(self.path, "r", resume_fix) as file:
            check_schema(file, self.path)
            for key, value in (("object_set", object_set), ("seed", seed)):
                if file.attrs.get(key) != value:
                    raise InputError(
                        f"{self.path} was collected with {key} "
                        f"{_plain(file.attrs.get(key))}, not {_plain(value)}; cannot resume"
                    )
            _check_settings(self.path, file.attrs.get("config"), config)
            stored = file.attrs.get("execution")
            if execution is not None and stored is not None:
                _check_execution(self.path, stored, execution, self._canonical)
            committed, extra = _check_rows(file, self.path)
            trials_done = int(file.attrs.get("trials_done", 0))
        # validated: from here on the file is changed
        file = _open_h5(self.path, "a", resume_fix)
        try:
            if extra:
                log.warning(
                    "%s: dropped %d uncommitted rows of an interrupted chunk; resuming after "
                    "its %d committed rows",
                    self.path,
                    extra,
                    committed,
                )
            for name in FIELDS:
                if file[name].shape[0] != committed:
                    file[name].resize(committed, axis=0)
            if execution is not None and stored is None:
                if trials_done:
                    log.warning(
                        "%s records no execution settings (older file); resuming", self.path
                    )
                file.attrs["execution"] = json.dumps(execution)
            file.flush()
        except BaseException:
            file.close()
            raise
        return file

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
        try:
            self.file.close()
        finally:
            self._lock.release()


def check_schema(file: h5py.File, path: Path) -> None:
    """InputError (one line) unless ``file`` is a grasp dataset of :data:`GRASPS_SCHEMA`."""
    schema = file.attrs.get("schema")
    if schema != GRASPS_SCHEMA:
        raise InputError(
            f"{path}: not a vtgrasp grasp dataset (schema {schema!r}, expected {GRASPS_SCHEMA!r})"
        )


RESUME_MAY_CHANGE = ("grasps", "out", "chunk")
"""Recorded settings a resume may change: the target count (a file can be extended), where
the file lies, and the chunk size (trials are indexed by their number, not their chunk)."""


def _plain(value) -> str:
    """A recorded value as a reader writes it (``0``, not ``np.int64(0)``)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bytes):
        value = value.decode()
    return str(value)


def _check_settings(path: Path, stored, config: dict) -> None:
    """InputError naming the first setting of the collection ``config`` (what a new file would
    record) that differs from the file's recorded ``config`` attribute ``stored`` (JSON), but
    for :data:`RESUME_MAY_CHANGE`; a setting recorded on one side only differs too (a default
    is recorded by leaving it out)."""
    try:
        old = json.loads(stored) if stored is not None else {}
    except (json.JSONDecodeError, TypeError):
        old = None
    if not isinstance(old, dict):
        raise InputError(f"{path} is damaged: its config attribute is not a JSON object")
    for key in sorted(set(old) | set(config)):
        if key in RESUME_MAY_CHANGE or old.get(key) == config.get(key):
            continue
        was = old.get(key, "(the default)")
        now = config.get(key, "(the default)")
        raise InputError(
            f"{path} was collected with {key} {_plain(was)}, this run asks for {_plain(now)}; "
            "cannot resume (use the same settings, or another --out)"
        )


def _check_execution(
    path: Path, stored: str, execution: dict, canonical: Callable[[dict], dict] | None = None
) -> None:
    """InputError unless the ``execution`` attribute ``stored`` (JSON), read through
    ``canonical`` when given, equals ``execution``."""
    try:
        old = json.loads(stored)
    except (json.JSONDecodeError, TypeError):
        old = None
    if not isinstance(old, dict):
        raise InputError(f"{path} is damaged: its execution attribute is not a JSON object")
    if canonical is not None:
        old = canonical(old)
    changed = [k for k in execution if old.get(k) != execution[k]]
    if changed:
        raise InputError(
            f"{path} was collected with other {' and '.join(changed)} settings; "
            "cannot resume (use another --out)"
        )


def _check_rows(file: h5py.File, path: Path) -> tuple[int, int]:
    """``(committed, uncommitted)`` row counts of a grasp dataset opened read-only.

    Rows beyond ``committed`` belong to a chunk whose write was interrupted (they are dropped
    on resume, whatever state they are in). The last chunk of committed rows of every array is
    read back, since an interrupted write may have damaged the chunk it shares with them.
    InputError when an array is missing, shorter than ``committed`` or unreadable there.
    """
    damaged = f"{path} is damaged"
    fix = "cannot resume (remove it or restore it)"
    try:
        committed = int(file.attrs["committed"])
    except (KeyError, TypeError, ValueError):
        raise InputError(f"{damaged}: no committed row count; {fix}") from None
    extra = 0
    for name in FIELDS:
        try:
            dataset = file[name]
            rows = dataset.shape[0]
            if rows < committed:
                raise InputError(
                    f"{damaged}: {name!r} holds {rows} rows, {committed} are committed; {fix}"
                )
            chunk = (dataset.chunks or (64,))[0]
            first = (max(committed - 1, 0) // chunk) * chunk
            if committed:
                _ = dataset[first:committed]  # decompresses the chunk: raises if damaged
        except InputError:
            raise
        except (KeyError, OSError, RuntimeError, ValueError) as err:
            raise InputError(
                f"{damaged}: {name!r} is unreadable ({_first_line(err)}); {fix}"
            ) from None
        extra = max(extra, rows - committed)
    return committed, extra


HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _h5_problem(path: Path, err: Exception) -> str:
    """What is wrong with a file that h5py could not open, in a few words."""
    message = _first_line(err)
    if "unable to lock" in message.lower():
        return "locked by another process (HDF5 file lock)"
    try:
        with open(path, "rb") as handle:
            head = handle.read(2048 + len(HDF5_SIGNATURE))
    except OSError as read_err:  # a folder, no permission
        return f"unreadable ({read_err.strerror or message})"
    # the superblock sits at 0 or after a user block of 512, 1024, 2048 ... bytes
    if not any(head[o : o + 8] == HDF5_SIGNATURE for o in (0, 512, 1024, 2048)):
        return "not an HDF5 file"
    if "truncated file" in message:
        return f"truncated ({path.stat().st_size} bytes; its HDF5 superblock records more)"
    return f"a damaged HDF5 file ({message})"


def _first_line(err: Exception) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _open_h5(path: Path, mode: str, fix: str = "") -> h5py.File:
    """``h5py.File(path, mode)``; InputError (one line: the problem, then ``fix``) otherwise.

    Called once no live vtgrasp process writes ``path`` (a writer holds its
    :class:`~stages.io.lock.ArtifactLock`; a reader checked it): an HDF5 file lock found then
    is one left behind (e.g. by a child of a killed writer), so the file is opened without it.
    """
    try:
        return h5py.File(path, mode)
    except (OSError, ValueError) as err:
        if "unable to lock" not in str(err).lower():
            raise InputError(
                f"{path}: {_h5_problem(path, err)}{'; ' + fix if fix else ''}"
            ) from None
    log.warning("%s: HDF5 file lock held but no vtgrasp process writes it; opening without", path)
    try:
        return h5py.File(path, mode, locking=False)
    except (OSError, ValueError) as err:
        raise InputError(f"{path}: {_h5_problem(path, err)}{'; ' + fix if fix else ''}") from None


def _exists_message(path: Path) -> str:
    """The refusal for an existing ``path`` without ``--resume``: resume it if it is a grasp
    dataset, otherwise say what it is."""
    elsewhere = "remove it or choose another --out"
    if not path.is_file():
        return f"{path} exists and is not a file; {elsewhere}"
    try:
        file = h5py.File(path, "r", locking=False)
    except (OSError, ValueError) as err:
        return f"{path} exists and is not a grasp dataset ({_h5_problem(path, err)}); {elsewhere}"
    with file:
        schema = file.attrs.get("schema")
    if schema != GRASPS_SCHEMA:
        return f"{path} exists and is not a vtgrasp grasp dataset (schema {schema!r}); {elsewhere}"
    return f"{path} exists; pass --resume to continue it or remove it"


def open_grasps(path: str | Path) -> h5py.File:
    """Open a ``grasps.h5`` for reading; InputError if missing, unreadable or of another schema.

    A file that ``vtgrasp collect`` is writing (its lock held by a live process) is refused
    with that pid: its last chunk may be half written.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"grasp dataset not found: {path}")
    holder = lock_holder(path)
    if holder is not None and holder != os.getpid() and pid_alive(holder):
        raise InputError(
            f"{path} is being written by pid {holder} (vtgrasp collect); wait for it to finish"
        )
    file = _open_h5(path, "r")
    try:
        check_schema(file, path)
    except InputError:
        file.close()
        raise
    return file
