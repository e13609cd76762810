"""plan-contact: Eq. 5 from a run folder's preshape on the chosen SDF^; statuses; refusals."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from stages import plan_contact
from stages.errors import InputError
from stages.io.run_files import PRESHAPE_SCHEMA, write_json_file


@pytest.fixture(scope="module")
def preshaped_run(tmp_path_factory):
    """A pringles scene with an oracle side preshape (heuristic on the true box + IK)."""
    from stages import scene
    from stages.objects.registry import get_object
    from stages.planning.oracle import OracleConfig, plan_oracle
    from stages.sim.world import World

    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("pringles")
    scene.run(scene.SceneConfig(object="pringles", run=run))
    model = get_object("ycb-like", "pringles")
    with World(robot="full", seed=0) as world:
        world.reset_joints(q_hand=None, q_arm=np.zeros(7))
        spawned = model.spawn(world.client, model.resting_position(world.config.object_xy), 0.0)
        world.settle(spawned.body_id)
        preshape, _ = plan_oracle(world, spawned, model, seed=1, config=OracleConfig())
    assert preshape["status"] == "ok"
    write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, preshape)
    return run


@pytest.mark.parametrize("source", ["true-mesh", "visible-mesh"])
def test_contact_plan_reaches_the_sdf_zero_level(preshaped_run, tmp_path, source):
    run = tmp_path / source
    shutil.copytree(preshaped_run, run)
    record = plan_contact.run(plan_contact.PlanContactConfig(run=run, sdf=source))
    written = json.loads((run / "contact.json").read_text())
    assert written["schema"] == "vtgrasp.contact/1" and written["sdf"] == source
    assert record["status"] in ("converged", "stalled", "infeasible")
    assert np.asarray(record["q_target"]).shape == (16,)
    assert np.asarray(record["contact_points"]).shape == (4, 3)
    if source == "true-mesh":  # the oracle: every tip on the surface
        assert record["status"] == "converged"
        assert np.abs(record["sdf_at_fingertips"]).max() < 5e-3
    assert (run / "contact.json.manifest.json").is_file()


def test_an_unusable_preshape_gives_a_no_preshape_plan(preshaped_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(preshaped_run, run)
    write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, {"status": "no_path", "method": "ours"})
    record = plan_contact.run(plan_contact.PlanContactConfig(run=run, sdf="true-mesh"))
    assert record["status"] == "no_preshape" and "q_target" not in record


def test_bad_inputs_are_refused(preshaped_run, tmp_path):
    with pytest.raises(InputError, match="--sdf"):
        plan_contact.run(plan_contact.PlanContactConfig(run=preshaped_run, sdf="magic"))
    run = tmp_path / "nopreshape"
    shutil.copytree(preshaped_run, run)
    (run / "preshape.json").unlink()
    with pytest.raises(InputError, match="plan-preshape"):
        plan_contact.run(plan_contact.PlanContactConfig(run=run, sdf="true-mesh"))
    run = tmp_path / "nomodel"
    shutil.copytree(preshaped_run, run)
    with pytest.raises(InputError, match="pointsdf.pt"):
        plan_contact.run(plan_contact.PlanContactConfig(run=run, models=tmp_path))


def test_fingertips_are_not_planned_below_the_table_clearance(tmp_path):
    """On a 33 mm tuna can the true-mesh plan keeps its tips 15 mm above the table (the
    preshape: the shipped models); the paper-faithful plan (no cut) is recorded as such."""
    from stages import plan_preshape, scene
    from stages.models.bundle import default_models_dir
    from stages.planning.sdf_sources import TABLE_CLEARANCE
    from stages.sim.world import World

    models = default_models_dir()
    if not (models / "classifiers.pt").is_file():
        pytest.skip("no shipped checkpoints")
    run = tmp_path / "tuna"
    scene.run(scene.SceneConfig(object="tuna_can", run=run))
    pre = plan_preshape.run(plan_preshape.PlanPreshapeConfig(run=run, models=models))
    assert pre["status"] == "ok"
    table_z = World.default_table_top()
    heights = {}
    for name, clearance in (("cut", TABLE_CLEARANCE), ("paper", None)):
        folder = tmp_path / name
        shutil.copytree(run, folder)
        record = plan_contact.run(
            plan_contact.PlanContactConfig(run=folder, sdf="true-mesh", table_clearance=clearance)
        )
        assert record["table_clearance"] == clearance
        heights[name] = np.asarray(record["fingertip_points"])[:, 2] - table_z
    assert heights["cut"].min() >= TABLE_CLEARANCE - 1e-3


def test_a_rerun_from_the_manifest_writes_the_same_contact_plan(preshaped_run, tmp_path):
    from vtgrasp_cli.app import main

    first = tmp_path / "first"
    shutil.copytree(preshaped_run, first)
    args = ["--sdf", "true-mesh", "--seed", "2", "--no-polish", "--table-clearance", "0.02"]
    assert main(["plan-contact", "--run", str(first), *args]) == 0
    copy = tmp_path / "copy"
    shutil.copytree(first, copy)
    (copy / "contact.json").unlink()
    assert main(["plan-contact", "--from", str(copy / "contact.json.manifest.json")]) == 0

    def without_timing(path):
        record = json.loads(path.read_text())
        record.pop("timing")
        return record

    assert without_timing(copy / "contact.json") == without_timing(first / "contact.json")
    config = json.loads((copy / "contact.json.manifest.json").read_text())["config"]
    assert (config["sdf"], config["seed"], config["polish"]) == ("true-mesh", 2, False)
    assert config["table_clearance"] == 0.02 and config["run"] == str(copy)
