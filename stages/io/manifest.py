"""Manifests: the JSON sidecar next to every artifact (``<artifact>.manifest.json``).

It records the stage, its resolved config, the seed, the package version and git commit, and the
sha256 of every input file, so an artifact can be traced and a stage can refuse foreign inputs.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import hashlib
import json
import subprocess
from functools import cache
from pathlib import Path
from typing import Any

from stages import __version__
from stages.errors import InputError
from stages.io.atomic import write_text

MANIFEST_SUFFIX = ".manifest.json"


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(chunk):
            digest.update(block)
    return digest.hexdigest()


@cache
def git_commit() -> str | None:
    """Commit of the source tree this package runs from, or None outside a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {k: jsonable(v) for k, v in dataclasses.asdict(value).items()}
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


def manifest_path(artifact: str | Path) -> Path:
    artifact = Path(artifact)
    return artifact.with_name(artifact.name + MANIFEST_SUFFIX)


def write_manifest(
    artifact: str | Path,
    stage: str,
    config: Any,
    inputs: dict[str, str | Path] | None = None,
    seed: int | None = None,
    physics: dict | None = None,
) -> Path:
    """Write the sidecar of ``artifact``; ``inputs`` maps a role to an input file path;
    ``physics`` is the simulated world's resolved physics config (``SimConfig.record()``) for
    stages that simulate."""
    record = {
        "stage": stage,
        "artifact": Path(artifact).name,
        "artifact_sha256": sha256_file(artifact),
        "created_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "vtgrasp_version": __version__,
        "git_commit": git_commit(),
        "seed": seed,
        "config": jsonable(config),
        "inputs": {
            role: {"path": str(path), "sha256": sha256_file(path)}
            for role, path in (inputs or {}).items()
        },
    }
    if physics is not None:
        record["physics"] = physics
    return write_text(manifest_path(artifact), json.dumps(record, indent=2) + "\n")


def read_manifest(artifact: str | Path) -> dict[str, Any] | None:
    """The sidecar record of ``artifact``, or None when it has none (a folder older than
    manifests); InputError (one line) when the sidecar is not a JSON object."""
    path = manifest_path(artifact)
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: not a JSON manifest ({err}); remove it") from None
    if not isinstance(record, dict):
        raise InputError(f"{path}: not a manifest (a JSON {type(record).__name__})")
    return record


def recorded_config(artifact: str | Path, stage: str) -> dict[str, Any] | None:
    """The config record of ``artifact``'s manifest when ``stage`` wrote it (None: no
    manifest, one of another stage, or one without a config table)."""
    manifest = read_manifest(artifact)
    if manifest is None or manifest.get("stage") != stage:
        return None
    config = manifest.get("config")
    return config if isinstance(config, dict) else None


def recorded_input_sha256(manifest: dict[str, Any], role: str) -> str | None:
    """The sha256 a manifest records for its input ``role`` (None when it records none)."""
    entry = manifest.get("inputs", {}).get(role)
    return entry.get("sha256") if isinstance(entry, dict) else None
