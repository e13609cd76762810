"""`vtgrasp collect`: schema, determinism, resume, Ray, bad input."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from stages.collect import CollectConfig, run
from stages.io.grasp_dataset import FIELDS, GRASPS_SCHEMA
from vtgrasp_cli.app import main


def _arrays(path):
    with h5py.File(path, "r") as f:
        return {k: f[k][()] for k in FIELDS}, dict(f.attrs)


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """Three grasps in one go, written one trial per chunk."""
    out = tmp_path_factory.mktemp("straight") / "grasps.h5"
    run(CollectConfig(objects="ycb-like", grasps=3, out=out, seed=5, workers=0, chunk=1))
    return out


def test_file_has_the_documented_schema(straight):
    arrays, attrs = _arrays(straight)
    assert attrs["schema"] == GRASPS_SCHEMA and attrs["committed"] == 3
    assert attrs["trials_done"] >= 3
    for name, (shape, _) in FIELDS.items():
        assert arrays[name].shape == (3, *shape), name
    assert set(np.unique(arrays["label"])) <= {0, 1}
    assert np.all(np.isfinite(arrays["cloud"]))
    # palm pose in the object frame agrees with its 6-vector
    np.testing.assert_allclose(
        arrays["palm_pose"][:, :3], arrays["T_object_palm"][:, :3, 3], atol=1e-6
    )
    # the stored preshape joints are joints 0 and 1 of each finger
    np.testing.assert_allclose(
        arrays["preshape_joints"], arrays["q_preshape"][:, [0, 1, 4, 5, 8, 9, 12, 13]]
    )
    assert arrays["voxels_full"].sum() > arrays["voxels"].sum() > 0


def test_interrupted_then_resumed_equals_straight(straight, tmp_path):
    out = tmp_path / "grasps.h5"
    run(CollectConfig(objects="ycb-like", grasps=2, out=out, seed=5, workers=0, chunk=1))
    run(
        CollectConfig(
            objects="ycb-like", grasps=3, out=out, seed=5, workers=0, chunk=1, resume=True
        )
    )
    a, attrs_a = _arrays(straight)
    b, attrs_b = _arrays(out)
    for name in FIELDS:
        if name == "time_total":
            continue
        assert np.array_equal(a[name], b[name]), name
    assert attrs_a["trials_done"] == attrs_b["trials_done"]


def test_ray_executor_gives_the_same_grasps(straight, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "grasps.h5"
    run(
        CollectConfig(
            objects="ycb-like", grasps=2, out=out, seed=5, workers=2, chunk=2, executor="ray"
        )
    )
    import ray

    ray.shutdown()
    a, _ = _arrays(straight)
    b, _ = _arrays(out)
    for name in ("trial_index", "q_contact", "label", "cloud"):
        assert np.array_equal(a[name][:2], b[name]), name


def test_existing_file_without_resume_is_refused(straight, capsys):
    assert main(["collect", "--objects", "ycb-like", "--grasps", "1", "--out", str(straight)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume" in err[0]


def test_resume_with_another_seed_is_refused(straight, capsys):
    argv = [
        "collect",
        "--objects",
        "ycb-like",
        "--grasps",
        "4",
        "--out",
        str(straight),
        "--seed",
        "6",
        "--resume",
    ]
    assert main(argv) == 2
    assert "seed" in capsys.readouterr().err


def test_back_offs_are_recorded_only_when_given_and_bad_ones_refused(tmp_path, capsys):
    from stages.collect import CollectConfig, _file_settings

    plain = _file_settings(CollectConfig("train", 10, tmp_path / "a.h5"))
    assert "back_offs" not in plain  # files collected before the option resume
    backed = _file_settings(CollectConfig("train", 10, tmp_path / "a.h5", back_offs=(0.0, 0.03)))
    assert backed["back_offs"] == "(0.0, 0.03)"
    for bad in ("0,x", "0,-0.01", "0,nan"):
        argv = ["collect", "--objects", "train", "--grasps", "1", "--out", str(tmp_path / "b.h5")]
        assert main([*argv, "--back-offs", bad]) == 2
        assert "--back-offs" in capsys.readouterr().err
    assert not (tmp_path / "b.h5").exists()


def test_collection_on_mujoco_is_refused(tmp_path, capsys):
    from stages.resources import data_path

    out = tmp_path / "m.h5"
    argv = ["collect", "--objects", "train", "--grasps", "1", "--out", str(out)]
    assert main([*argv, "--physics", str(data_path("physics", "mujoco.toml"))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "PyBullet" in err[0]
    assert not out.exists()


def test_a_side_draw_backed_off_clears_the_object(monkeypatch):
    """A side draw whose distal links are in the object at Lu's standoff: without back-offs
    the trial takes a later draw, with them it keeps the side approach, backed off."""
    import stages.collection.trial as trial
    from stages.planning.heuristic_preshape import HeuristicConfig

    side_only = HeuristicConfig(top_probability=0.0)
    records = {}
    for backs in ((0.0,), (0.0, 0.015, 0.03, 0.045)):
        cfg = trial.TrialConfig(heuristic=side_only, back_offs=backs)
        records[backs] = trial.run_trial("ycb-like", "cheezeit", 0.0, seed=0, config=cfg)
    plain, backed = records.values()
    assert plain["status"] == "no_preshape"
    assert backed["status"] == "ok" and backed["approach"] == "side"


def test_a_trial_that_sees_no_object_is_recorded_not_raised(monkeypatch, tmp_path):
    import stages.perception.perceive as perceive_module
    from stages.errors import PerceptionFailure

    def blind(*args, **kwargs):
        raise PerceptionFailure("no object on the table: only 0 points above the table plane")

    monkeypatch.setattr(perceive_module, "perceive", blind)
    from stages.collection.trial import run_trial

    record = run_trial("ycb-like", "mustard", 0.0, seed=1)
    assert record["status"] == "no_object" and record["label"] == 0
    assert "q_contact" not in record  # not a grasp: never stored as a row


def test_a_trial_whose_object_cannot_be_built_is_counted_not_raised(tmp_path):
    from stages.collect import TrialSpec, run_spec
    from stages.io.grasp_dataset import GraspWriter

    # pybullet_data's random_urdfs/168 has NaN vertices: its train object cannot be built
    record = run_spec(TrialSpec(0, "train", "blob_168", 0.0, 1))
    assert record["status"] == "error" and "non-finite" in record["message"]
    writer = GraspWriter(tmp_path / "g.h5", "train", 0, {}, resume=False)
    writer.append([record])
    assert writer.n_grasps == 0 and writer.trials_done == 1
    assert int(writer.file.attrs["errors"]) == 1
    writer.close()


def test_a_file_collected_before_a_field_was_removed_still_resumes(tmp_path):
    """A file whose recorded episode settings hold a field removed since (the ``force``
    squeeze's ``push``) at its old default resumes; at another value it is refused."""
    import json

    import h5py

    from stages.collect import _canonical_execution, _execution_record, _file_settings
    from stages.errors import InputError
    from stages.io.grasp_dataset import GraspWriter

    config = CollectConfig(objects="train", grasps=4, out=tmp_path / "g.h5", chunk=2)
    execution, settings = _execution_record(config), _file_settings(config, 10)

    def file_with(push: float):
        out = tmp_path / f"push{push}.h5"
        GraspWriter(out, "train", 0, settings, False, execution=execution).close()
        old = json.loads(json.dumps(execution))
        old["episode"]["squeeze"]["push"] = push  # as the code before the removal wrote it
        with h5py.File(out, "a") as f:
            f.attrs["execution"] = json.dumps(old)
        return out

    def resume(out):
        GraspWriter(
            out, "train", 0, settings, True, execution=execution, canonical=_canonical_execution
        ).close()

    resume(file_with(0.3))
    with pytest.raises(InputError, match="other episode settings"):
        resume(file_with(0.5))
