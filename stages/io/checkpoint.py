"""Checkpoints: the ``.pt`` files the trainers write and the planners load.

One checkpoint is a dict saved with :func:`torch.save` and read back with
``torch.load(weights_only=True)`` (plain Python values and tensors only, nothing executable):

| key | value |
|---|---|
| ``schema`` | :data:`CHECKPOINT_SCHEMA` |
| ``kind`` | ``autoencoder`` / ``classifiers`` / ``pointsdf`` |
| ``config`` | the trainer's resolved config (JSON-able dict) |
| ``inputs`` | role -> ``{"path", "sha256"}`` of every input file (dataset, encoder) |
| ``seed`` | the training seed |
| ``epoch`` | epochs completed |
| ``complete`` | True once the last epoch is done (optimiser state is then dropped) |
| ``models`` | name -> ``state_dict`` |
| ``model_config`` | name -> constructor arguments |
| ``optimisers`` | name -> optimiser ``state_dict`` (only while training is incomplete) |
| ``history`` | one dict of metrics per completed epoch |
| ``metrics`` | the final validation metrics (empty until complete) |
| ``split`` | ``{"train_objects", "val_objects"}`` counts and the split seed |
| ``vtgrasp_version`` | package version that wrote it |

Before a checkpoint is read, its sha256 is compared with the ``artifact_sha256`` of its
manifest (``<name>.pt.manifest.json``, written when training finishes): a file damaged or
changed since is refused with one line. A checkpoint without a manifest (copied alone, or
still training: saving an unfinished epoch removes the manifest of an earlier run, which no
longer describes the file) is read unverified, with a warning when it claims to be complete.

Loaders refuse a file of another kind or schema, and a consumer that needs the checkpoint to
have been trained on a given input (``classifiers.pt`` on ``autoencoder.pt``) checks the
recorded sha256 with :func:`require_input`; both raise :class:`~stages.errors.InputError`
with one line naming the file and the reason.
"""

from __future__ import annotations

import logging
import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from stages import __version__
from stages.errors import InputError
from stages.io.atomic import atomic_path
from stages.io.manifest import manifest_path, read_manifest, sha256_file

log = logging.getLogger(__name__)

CHECKPOINT_SCHEMA = "vtgrasp.checkpoint/1"
KINDS = ("autoencoder", "classifiers", "pointsdf")
TRAIN_COMMANDS = {
    "autoencoder": "vtgrasp train-autoencoder",
    "classifiers": "vtgrasp train-classifiers",
    "pointsdf": "vtgrasp train-sdf",
}
"""Checkpoint kind -> the command that makes it (named when a file must be remade)."""


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (see the module table) atomically to ``path``; returns ``path``."""
    if payload.get("kind") not in KINDS:
        raise ValueError(f"checkpoint kind must be one of {KINDS}, got {payload.get('kind')!r}")
    record = {"schema": CHECKPOINT_SCHEMA, "vtgrasp_version": __version__, **payload}
    # a manifest describes the file it was written for: once the file changes it is stale
    manifest_path(path).unlink(missing_ok=True)
    with atomic_path(path) as tmp:
        torch.save(record, tmp)
    return Path(path)


def verify_checkpoint(path: str | Path, kind: str | None = None) -> bool:
    """Compare ``path``'s sha256 with its manifest's ``artifact_sha256``.

    Returns whether it was verified (False: no manifest). InputError (one line naming the file
    and the command that remakes it) when they differ.
    """
    path = Path(path)
    manifest = read_manifest(path)
    if manifest is None:
        return False
    expected = manifest.get("artifact_sha256")
    if not isinstance(expected, str):
        raise InputError(f"{manifest_path(path)}: records no artifact_sha256; remove it")
    actual = sha256_file(path)
    if actual != expected:
        remake = TRAIN_COMMANDS.get(kind or "", "the train-* command that made it")
        raise InputError(
            f"{path} is damaged or was changed after training (sha256 {actual[:12]}, its "
            f"manifest records {expected[:12]}); restore it or retrain it with {remake}"
        )
    return True


def load_checkpoint(path: str | Path, kind: str) -> dict[str, Any]:
    """Read a checkpoint of ``kind``; InputError when missing, damaged (sha256 differs from
    its manifest's), unreadable or of another kind."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"checkpoint not found: {path}")
    verified = verify_checkpoint(path, kind)
    try:
        record = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, zipfile.BadZipFile, RuntimeError, EOFError, OSError):
        raise InputError(f"{path}: not a vtgrasp checkpoint (not a readable torch file)") from None
    if not isinstance(record, dict) or record.get("schema") != CHECKPOINT_SCHEMA:
        schema = record.get("schema") if isinstance(record, dict) else type(record).__name__
        raise InputError(
            f"{path}: not a vtgrasp checkpoint (schema {schema!r}, expected {CHECKPOINT_SCHEMA!r})"
        )
    if record.get("kind") != kind:
        raise InputError(f"{path}: a {record.get('kind')!r} checkpoint, expected {kind!r}")
    if not verified and record.get("complete"):
        log.warning("%s has no manifest: its sha256 cannot be verified", path)
    return record


def require_complete(record: dict[str, Any], path: str | Path) -> None:
    """InputError unless the checkpoint finished training."""
    if not record.get("complete"):
        raise InputError(
            f"{path}: training stopped after epoch {record.get('epoch')} of "
            f"{record.get('config', {}).get('epochs')}; resume it before using it"
        )


def require_input(
    record: dict[str, Any], role: str, sha256: str, path: str | Path, other: str | Path
) -> None:
    """InputError unless checkpoint ``path`` was trained on the file ``other`` (by sha256)."""
    recorded = record.get("inputs", {}).get(role, {}).get("sha256")
    if recorded != sha256:
        raise InputError(
            f"{path} was trained on a different {role} than {other} "
            f"(sha256 {str(recorded)[:12]} vs {sha256[:12]})"
        )
