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

Loaders refuse a file of another kind or schema, and a consumer that needs the checkpoint to
have been trained on a given input (``classifiers.pt`` on ``autoencoder.pt``) checks the
recorded sha256 with :func:`require_input`; both raise :class:`~stages.errors.InputError`
with one line naming the file and the reason.
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import torch

from stages import __version__
from stages.errors import InputError
from stages.io.atomic import atomic_path

CHECKPOINT_SCHEMA = "vtgrasp.checkpoint/1"
KINDS = ("autoencoder", "classifiers", "pointsdf")


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (see the module table) atomically to ``path``; returns ``path``."""
    if payload.get("kind") not in KINDS:
        raise ValueError(f"checkpoint kind must be one of {KINDS}, got {payload.get('kind')!r}")
    record = {"schema": CHECKPOINT_SCHEMA, "vtgrasp_version": __version__, **payload}
    with atomic_path(path) as tmp:
        torch.save(record, tmp)
    return Path(path)


def load_checkpoint(path: str | Path, kind: str) -> dict[str, Any]:
    """Read a checkpoint of ``kind``; InputError when missing, unreadable or of another kind."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"checkpoint not found: {path}")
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
