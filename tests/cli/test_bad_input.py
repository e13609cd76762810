"""Files you can trust, at the command line: each bad input below is one line on stderr and exit
code 2, never a traceback, and no file is changed (contents and mtimes)."""

from __future__ import annotations

import hashlib
import logging
import re
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest

from stages.io.manifest import write_manifest
from stages.io.run_files import CONTACT_SCHEMA, PRESHAPE_SCHEMA, SCENE_SCHEMA, write_json_file
from tests.conftest import write_synthetic_grasps
from tests.io.test_checkpoint_verify import write_tiny_pointsdf, zero_middle
from vtgrasp_cli.app import main

REPO = Path(__file__).resolve().parents[2]


def _scene(run: Path, name: str) -> None:
    run.mkdir(parents=True, exist_ok=True)
    write_json_file(run / "scene.json", SCENE_SCHEMA, {"object": {"set": "ycb-like", "name": name}})


def _preshape(run: Path, tag: int = 0) -> None:
    T_world_palm = np.eye(4)
    T_world_palm[:3, 3] = [0.5, 0.0, 0.2]
    record = {"status": "ok", "q_hand": [0.1] * 16, "T_world_palm": T_world_palm.tolist()}
    path = write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, {**record, "tag": tag})
    write_manifest(path, "plan-preshape", {"tag": tag}, {"scene": run / "scene.json"}, seed=0)


def _contact(run: Path) -> None:
    path = write_json_file(
        run / "contact.json", CONTACT_SCHEMA, {"status": "converged", "q_target": [0.3] * 16}
    )
    inputs = {"scene": run / "scene.json", "preshape": run / "preshape.json"}
    write_manifest(path, "plan-contact", {}, inputs, seed=0)


def _collect(out: Path, resume: bool = True) -> list[str]:
    argv = ["collect", "--objects", "ycb-like", "--grasps", "1", "--workers", "1"]
    return [*argv, "--out", str(out), *(["--resume"] if resume else [])]


# ------------------------------------------------------------------------------- the cases


def stale_preshape(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    """A banana scene written over the tomato can the preshape was planned for."""
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    _scene(run, "banana")
    argv = ["plan-contact", "--run", str(run), "--sdf", "true-mesh"]
    return argv, f"preshape.json is stale.*rerun vtgrasp plan-preshape --run {run}$"


def stale_contact(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    """The preshape was replanned after the contact plan was made from the old one."""
    import stages.execute

    def must_not_run(*args, **kwargs):
        raise AssertionError("a stale contact plan was executed")

    monkeypatch.setattr(stages.execute, "_execute", must_not_run)
    run = tmp / "run"
    _scene(run, "tomato_can")
    _preshape(run)
    _contact(run)
    _preshape(run, tag=1)
    argv = ["execute", "--run", str(run), "--no-pictures"]
    return argv, f"contact.json is stale.*rerun vtgrasp plan-contact --run {run}$"


def damaged_grasps(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = tmp / "grasps.h5"
    out.write_bytes(b"\x00garbage" * 512)
    return _collect(out), "not an HDF5 file; cannot resume"


def truncated_grasps(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = write_synthetic_grasps(tmp / "grasps.h5", n_objects=2, per_object=2)
    data = out.read_bytes()
    out.write_bytes(data[: len(data) // 3])
    return _collect(out), r"truncated \(\d+ bytes"


def foreign_file_resume(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = tmp / "grasps.h5"
    with h5py.File(out, "w") as f:
        f.attrs["schema"] = "vtgrasp.episode/1"
        f["q"] = np.zeros((5, 16))
    return _collect(out), "not a vtgrasp grasp dataset"


def foreign_file_no_resume(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    out = tmp / "episode.h5"
    with h5py.File(out, "w") as f:
        f.attrs["schema"] = "vtgrasp.episode/1"
    return _collect(out, resume=False), "^(?!.*--resume).*not a vtgrasp grasp dataset"


def corrupt_checkpoint(tmp: Path, monkeypatch) -> tuple[list[str], str]:
    run, models = tmp / "run", tmp / "models"
    _scene(run, "tomato_can")
    _preshape(run)
    write_tiny_pointsdf(models / "pointsdf.pt")
    zero_middle(models / "pointsdf.pt")
    argv = ["plan-contact", "--run", str(run), "--sdf", "pointsdf", "--models", str(models)]
    return argv, r"pointsdf\.pt is damaged or was changed after training"


CASES: list[Callable] = [
    stale_preshape,
    stale_contact,
    damaged_grasps,
    truncated_grasps,
    foreign_file_resume,
    foreign_file_no_resume,
    corrupt_checkpoint,
]


def _snapshot(folder: Path) -> dict[str, tuple[int, str]]:
    return {
        str(p.relative_to(folder)): (
            p.stat().st_mtime_ns,
            hashlib.sha256(p.read_bytes()).hexdigest(),
        )
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_line_exit_2_and_changes_nothing(
    case, tmp_path, monkeypatch, capsys, caplog
):
    argv, pattern = case(tmp_path, monkeypatch)
    before = _snapshot(tmp_path)
    capsys.readouterr()
    with caplog.at_level(logging.WARNING):
        code = main(argv)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in out + err
    assert re.search(pattern, lines[0]), lines[0]
    # a warning would be a second line in a real terminal (the CLI logs WARNING and up)
    assert [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING] == []
    assert _snapshot(tmp_path) == before
