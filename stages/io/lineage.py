"""Lineage of a run folder's files: a plan is used only with the files it was made from.

Every artifact's manifest (:mod:`stages.io.manifest`) records the sha256 of each input. A stage
that reads an artifact together with its inputs (``plan-contact`` reads ``preshape.json`` and
``scene.json``; ``execute`` reads both plans and the scene) first calls :func:`check_inputs`:
when an input file in the run folder is no longer the one the artifact was made from (a new
scene was written into the folder, a preshape was replanned after its contact plan), the stage
is refused with one line naming the stale file and the command that remakes it. A folder from
before manifests (no sidecar) is accepted with a warning.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping
from pathlib import Path

from stages.errors import InputError
from stages.io.manifest import read_manifest, recorded_input_sha256, sha256_file
from stages.io.run_files import CONTACT_FILE, PRESHAPE_FILE, SCENE_FILE

log = logging.getLogger(__name__)

REMAKE: dict[str, str] = {
    PRESHAPE_FILE: "vtgrasp plan-preshape --run {run}",
    CONTACT_FILE: "vtgrasp plan-contact --run {run}",
    "outcome.json": "vtgrasp execute --run {run} --force",
}
"""Artifact name -> the command that remakes it (``{run}``: the run folder)."""

PLAN_INPUTS: dict[str, dict[str, str]] = {
    PRESHAPE_FILE: {"scene": SCENE_FILE, "voxels": "voxels.npy", "cloud": "cloud.ply"},
    CONTACT_FILE: {"scene": SCENE_FILE, "preshape": PRESHAPE_FILE, "cloud": "cloud.ply"},
}
"""Plan -> its inputs inside the run folder, by the role its manifest records them under
(a role a manifest does not record, such as ``cloud`` of a preshape planned without contact
checks, is not checked)."""


def remake_command(run_dir: str | Path, artifact_name: str) -> str | None:
    """The command that remakes ``artifact_name`` in ``run_dir`` (None when none is known)."""
    template = REMAKE.get(artifact_name)
    return None if template is None else template.format(run=run_dir)


def check_inputs(run_dir: str | Path, artifact_name: str, inputs: Mapping[str, str]) -> None:
    """Refuse ``run_dir/artifact_name`` when it was made from other input files than these.

    Args:
        run_dir: the run folder.
        artifact_name: the artifact whose manifest is read (``"preshape.json"``).
        inputs: role (as the manifest records it: ``"scene"``) -> file name in ``run_dir``.

    Raises:
        InputError: one line naming the stale artifact, the input that changed and the
            command that remakes the artifact; also when a recorded input file is missing.
    """
    run_dir = Path(run_dir)
    artifact = run_dir / artifact_name
    manifest = read_manifest(artifact)
    if manifest is None:
        if artifact.is_file():
            log.warning(
                "%s has no manifest (an older run folder): cannot check it was made from the "
                "current %s",
                artifact,
                ", ".join(inputs.values()),
            )
        return
    for role, name in inputs.items():
        recorded = recorded_input_sha256(manifest, role)
        if recorded is None:
            continue
        path = run_dir / name
        if not path.is_file():
            raise InputError(f"{path} not found ({artifact} was made from it)")
        current = sha256_file(path)
        if current != recorded:
            remake = remake_command(run_dir, artifact_name)
            fix = f"; rerun {remake}" if remake else ""
            raise InputError(
                f"{artifact} is stale: it was made from another {name} "
                f"(sha256 {recorded[:12]}, now {current[:12]}){fix}"
            )


def check_plans(run_dir: str | Path, plans: Iterable[str] = (PRESHAPE_FILE, CONTACT_FILE)) -> None:
    """:func:`check_inputs` of each plan in ``plans`` (pipeline order: the first stale one is
    the one to remake first) against its :data:`PLAN_INPUTS`; a plan not in the folder is
    skipped (its reader names it)."""
    run_dir = Path(run_dir)
    for name in plans:
        if (run_dir / name).is_file():
            check_inputs(run_dir, name, PLAN_INPUTS[name])
