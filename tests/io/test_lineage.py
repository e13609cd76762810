"""Lineage of a run folder: a plan made from other files than the folder's is refused with one
line naming the stale file and the command that remakes it; a new scene removes the plans and
results of the old one."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from stages.errors import InputError
from stages.io.lineage import PLAN_INPUTS, check_inputs, check_plans
from stages.io.manifest import manifest_path, write_manifest
from stages.io.run_files import (
    CONTACT_SCHEMA,
    PRESHAPE_SCHEMA,
    SCENE_SCHEMA,
    write_json_file,
)
from tests.conftest import valid_scene_record


def _scene(run: Path, name: str) -> None:
    write_json_file(run / "scene.json", SCENE_SCHEMA, valid_scene_record(name))


def _preshape(run: Path, tag: int = 0) -> None:
    from stages.robot.joints import HAND_OPEN

    record = {
        "status": "ok",
        "method": "ours",
        "tag": tag,
        "T_world_palm": np.eye(4).tolist(),
        "q_hand": HAND_OPEN.tolist(),
        "q_arm": [0.0] * 7,
        "arm_path": [[0.0] * 7],
    }
    path = write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, record)
    inputs = {"scene": run / "scene.json", "voxels": run / "voxels.npy"}
    write_manifest(path, "plan-preshape", {"tag": tag}, inputs, seed=0)


def _contact(run: Path) -> None:
    path = write_json_file(run / "contact.json", CONTACT_SCHEMA, {"status": "converged"})
    inputs = {"scene": run / "scene.json", "preshape": run / "preshape.json"}
    write_manifest(path, "plan-contact", {}, inputs, seed=0)


@pytest.fixture
def planned(tmp_path) -> Path:
    """A run folder whose two plans were made from its scene: scene -> preshape -> contact."""
    run = tmp_path / "run"
    run.mkdir()
    _scene(run, "tomato_can")
    np.save(run / "voxels.npy", np.zeros((32, 32, 32), np.uint8))
    _preshape(run)
    _contact(run)
    return run


def _one_line(err: pytest.ExceptionInfo) -> str:
    message = str(err.value)
    assert "\n" not in message
    return message


def test_plans_made_from_the_folders_files_pass(planned):
    check_plans(planned)
    check_inputs(planned, "preshape.json", PLAN_INPUTS["preshape.json"])
    check_inputs(planned, "contact.json", PLAN_INPUTS["contact.json"])


def test_a_new_scene_makes_the_preshape_stale(planned):
    _scene(planned, "banana")
    with pytest.raises(InputError) as err:
        check_inputs(planned, "preshape.json", {"scene": "scene.json"})
    message = _one_line(err)
    assert message.startswith(f"{planned / 'preshape.json'} is stale")
    assert "another scene.json" in message
    assert message.endswith(f"rerun vtgrasp plan-preshape --run {planned}")
    # the folder as a whole: the preshape (first in the pipeline) is the one named
    with pytest.raises(InputError, match="preshape.json is stale"):
        check_plans(planned)


def test_a_replanned_preshape_makes_the_contact_plan_stale(planned):
    _preshape(planned, tag=1)  # the preshape itself is consistent with the scene
    check_inputs(planned, "preshape.json", PLAN_INPUTS["preshape.json"])
    with pytest.raises(InputError) as err:
        check_plans(planned)
    message = _one_line(err)
    assert "contact.json is stale" in message and "another preshape.json" in message
    assert message.endswith(f"rerun vtgrasp plan-contact --run {planned}")


def test_changed_voxels_make_the_preshape_stale(planned):
    np.save(planned / "voxels.npy", np.ones((32, 32, 32), np.uint8))
    with pytest.raises(InputError, match="another voxels.npy"):
        check_inputs(planned, "preshape.json", PLAN_INPUTS["preshape.json"])


def test_a_role_the_manifest_does_not_record_is_not_checked(planned):
    # the preshape was planned without contact checks: its manifest records no cloud
    check_inputs(planned, "preshape.json", {"cloud": "cloud.ply", "scene": "scene.json"})


def test_a_missing_manifest_is_accepted_with_a_warning(planned, caplog):
    manifest_path(planned / "preshape.json").unlink()
    _scene(planned, "banana")
    with caplog.at_level(logging.WARNING, logger="stages.io.lineage"):
        check_inputs(planned, "preshape.json", {"scene": "scene.json"})
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "no manifest" in warnings[0].getMessage()


def test_a_recorded_input_that_is_gone_is_refused(planned):
    (planned / "voxels.npy").unlink()
    with pytest.raises(InputError, match=r"voxels.npy not found \(.*preshape.json was made"):
        check_inputs(planned, "preshape.json", PLAN_INPUTS["preshape.json"])


def test_a_manifest_that_is_not_json_is_refused(planned):
    manifest_path(planned / "contact.json").write_text("{not json")
    with pytest.raises(InputError, match="not a JSON manifest") as err:
        check_inputs(planned, "contact.json", PLAN_INPUTS["contact.json"])
    _one_line(err)


def test_plan_contact_refuses_a_preshape_of_another_scene(planned):
    from stages import plan_contact

    _scene(planned, "banana")
    before = (planned / "contact.json").read_bytes()
    with pytest.raises(InputError, match="preshape.json is stale"):
        plan_contact.run(plan_contact.PlanContactConfig(run=planned, sdf="true-mesh"))
    assert (planned / "contact.json").read_bytes() == before


# ------------------------------------------------------------------- a new scene in a folder

DOWNSTREAM = ("preshape.json", "contact.json", "outcome.json", "episode.h5", "grasp.png")


def _plant_downstream(run: Path) -> list[str]:
    """Plans, results and a regrasp attempt as the later stages leave them."""
    names = [*DOWNSTREAM, "tactile.png", "regrasp.json"]
    for name in names:
        (run / name).write_bytes(b"old " + name.encode())
        manifest_path(run / name).write_text("{}")
    (run / "regrasp-1").mkdir()
    (run / "regrasp-1" / "preshape.json").write_text("{}")
    return names


def test_a_different_scene_removes_what_was_made_from_the_old_one(tmp_path, caplog):
    from stages.scene import _remove_downstream

    run = tmp_path / "run"
    run.mkdir()
    _scene(run, "tomato_can")
    (run / "rgb.png").write_bytes(b"png")
    planted = _plant_downstream(run)
    new_scene = json.dumps({"schema": SCENE_SCHEMA, "object": {"name": "banana"}}).encode()
    with caplog.at_level(logging.WARNING, logger="stages.scene"):
        removed = _remove_downstream(run, new_scene)
    assert sorted(removed) == sorted([*planted, "regrasp-1"])
    left = sorted(p.name for p in run.iterdir())
    assert left == ["rgb.png", "scene.json"]  # the scene stage's own files stay (rewritten)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "preshape.json" in warnings[0] and "regrasp-1" in warnings[0]


def test_an_identical_scene_keeps_them_and_a_folder_without_one_loses_them(tmp_path):
    from stages.scene import _remove_downstream

    run = tmp_path / "run"
    run.mkdir()
    _scene(run, "tomato_can")
    planted = _plant_downstream(run)
    assert _remove_downstream(run, (run / "scene.json").read_bytes()) == []
    assert all((run / n).is_file() for n in planted) and (run / "regrasp-1").is_dir()
    (run / "scene.json").unlink()  # plans of a scene nobody knows any more
    assert "preshape.json" in _remove_downstream(run, b"{}")
    assert sorted(p.name for p in run.iterdir()) == []


def test_rerunning_the_same_scene_keeps_the_plans(tmp_path):
    """The scene stage is deterministic, so the same command leaves the plans in place."""
    from stages import scene

    run = tmp_path / "run"
    config = scene.SceneConfig(object="domino", run=run, settle_time=1.0)
    scene.run(config)
    (run / "preshape.json").write_text("{}")
    scene.run(config)
    assert (run / "preshape.json").is_file()
