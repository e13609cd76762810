"""train-autoencoder and train-classifiers: outputs, resume, refusals, a learnable toy set."""

from __future__ import annotations

import json
import shutil

import pytest
import torch

from stages import train_autoencoder, train_classifiers
from stages.errors import InputError
from stages.io.checkpoint import load_checkpoint
from stages.models.bundle import load_planning_models


def _ae(data, out, **kw):
    cfg = dict(data=data, out=out, epochs=2, val_fraction=0.25)
    cfg.update(kw)
    return train_autoencoder.TrainAutoencoderConfig(**cfg)


def test_autoencoder_writes_checkpoint_metrics_and_curves(tiny_models):
    record = load_checkpoint(tiny_models / "autoencoder.pt", "autoencoder")
    assert record["complete"] and record["epoch"] == 2 and record["optimisers"] == {}
    metrics = json.loads((tiny_models / "autoencoder.metrics.json").read_text())
    assert 0.0 <= metrics["metrics"]["iou"] <= 1.0
    assert metrics["split"]["val_objects"] > 0 and metrics["split"]["train_objects"] > 0
    assert (tiny_models / "autoencoder.curves.png").stat().st_size > 1000
    assert (tiny_models / "autoencoder.pt.manifest.json").is_file()


def test_autoencoder_resume_matches_uninterrupted_run(tmp_path, synthetic_grasps):
    full = train_autoencoder.run(_ae(synthetic_grasps, tmp_path / "a.pt"))

    class Stop(Exception):
        pass

    def stop_after_first(epoch, epochs, row):
        if epoch == 1:
            raise Stop

    with pytest.raises(Stop):
        train_autoencoder.run(_ae(synthetic_grasps, tmp_path / "b.pt"), progress=stop_after_first)
    assert not load_checkpoint(tmp_path / "b.pt", "autoencoder")["complete"]
    resumed = train_autoencoder.run(_ae(synthetic_grasps, tmp_path / "b.pt"))
    a = load_checkpoint(full, "autoencoder")["models"]["autoencoder"]
    b = load_checkpoint(resumed, "autoencoder")["models"]["autoencoder"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_autoencoder_refuses_other_dataset_and_settings(tmp_path, synthetic_grasps, tiny_models):

    other = tmp_path / "other.h5"
    shutil.copy(synthetic_grasps, other)
    with open(other, "ab") as handle:  # same content + trailing bytes: another sha256
        handle.write(b"\0")
    out = tmp_path / "ae.pt"
    shutil.copy(tiny_models / "autoencoder.pt", out)
    with pytest.raises(InputError, match="another data"):
        train_autoencoder.run(_ae(other, out))
    with pytest.raises(InputError, match="other settings"):
        train_autoencoder.run(_ae(synthetic_grasps, out, epochs=3))


def test_classifiers_learn_the_separable_toy_set(tiny_models):
    metrics = json.loads((tiny_models / "classifiers.metrics.json").read_text())["metrics"]
    for name in ("h_p", "h_c"):
        assert metrics[name]["train_accuracy"] >= 0.9, (name, metrics[name])
        assert metrics[name]["roc_auc"] is not None
    record = load_checkpoint(tiny_models / "classifiers.pt", "classifiers")
    bounds = record["model_config"]["bounds"]
    lower, upper = bounds["lower"], bounds["upper"]
    assert len(lower) == 14 and all(lo <= hi for lo, hi in zip(lower, upper, strict=True))


def test_a_learning_curve_point_trains_on_the_first_grasps_and_keeps_the_validation(
    tmp_path, synthetic_grasps, tiny_models
):
    """--train-grasps N: the first N training rows, the same validation objects and rows."""
    import torch

    from stages import train_classifiers

    def split(n):
        cfg = train_classifiers.TrainClassifiersConfig(
            data=synthetic_grasps,
            autoencoder=tiny_models / "autoencoder.pt",
            out=tmp_path / f"c{n}.pt",
            epochs=1,
            val_fraction=0.25,
            train_grasps=n,
        )
        train_classifiers.run(cfg)
        return torch.load(tmp_path / f"c{n}.pt", weights_only=False)

    full, part = split(None), split(10)
    assert part["config"]["train_grasps"] == 10 and "train_grasps" not in full["config"]
    a, b = full["split"], part["split"]
    assert b["g_rows"][0] == 10 and b["g_rows"][1] == a["g_rows"][1]
    assert b["val_objects"] == a["val_objects"] and b["train_objects"] <= a["train_objects"]
    with pytest.raises(InputError, match="--train-grasps"):
        train_classifiers.run(
            train_classifiers.TrainClassifiersConfig(
                data=synthetic_grasps,
                autoencoder=tiny_models / "autoencoder.pt",
                out=tmp_path / "bad.pt",
                train_grasps=0,
            )
        )


def test_classifiers_refuse_unfinished_autoencoder(tmp_path, synthetic_grasps):
    class Stop(Exception):
        pass

    def stop(epoch, epochs, row):
        raise Stop

    with pytest.raises(Stop):
        train_autoencoder.run(_ae(synthetic_grasps, tmp_path / "ae.pt"), progress=stop)
    cfg = train_classifiers.TrainClassifiersConfig(
        data=synthetic_grasps,
        autoencoder=tmp_path / "ae.pt",
        out=tmp_path / "c.pt",
        epochs=1,
        val_fraction=0.25,
    )
    with pytest.raises(InputError, match="resume it"):
        train_classifiers.run(cfg)


def test_bundle_refuses_classifiers_of_another_autoencoder(tmp_path, synthetic_grasps, tiny_models):
    folder = tmp_path / "models"
    shutil.copytree(tiny_models, folder)
    train_autoencoder.run(_ae(synthetic_grasps, folder / "autoencoder.pt", seed=1, restart=True))
    with pytest.raises(InputError, match="different autoencoder"):
        load_planning_models(folder)
    models = load_planning_models(tiny_models)
    assert models.encode(torch.zeros(32, 32, 32).numpy()).shape == (1, 100)


def test_wrong_kind_and_garbage_checkpoints_are_refused(tmp_path, tiny_models):
    with pytest.raises(InputError, match="expected 'classifiers'"):
        load_checkpoint(tiny_models / "autoencoder.pt", "classifiers")
    garbage = tmp_path / "x.pt"
    garbage.write_bytes(b"not a checkpoint")
    with pytest.raises(InputError, match="not a vtgrasp checkpoint"):
        load_checkpoint(garbage, "autoencoder")


def test_object_dropout_is_the_default_and_zero_is_lus_network(
    tmp_path, synthetic_grasps, tiny_models
):
    """The default trains with the object-branch dropout and records it in the checkpoint's
    config and model config (the bundle loads it); 0 is recorded as 0 and loads Lu's network;
    1 is refused."""
    import torch

    from stages import train_classifiers
    from stages.models.bundle import load_planning_models

    def train(folder, **kw):
        folder.mkdir()
        for name in ("autoencoder.pt", "autoencoder.pt.manifest.json"):
            if (tiny_models / name).is_file():
                (folder / name).write_bytes((tiny_models / name).read_bytes())
        cfg = train_classifiers.TrainClassifiersConfig(
            data=synthetic_grasps,
            autoencoder=folder / "autoencoder.pt",
            out=folder / "classifiers.pt",
            epochs=1,
            val_fraction=0.25,
            **kw,
        )
        train_classifiers.run(cfg)
        return torch.load(folder / "classifiers.pt", weights_only=False)

    default, lu = train(tmp_path / "default"), train(tmp_path / "lu", object_dropout=0.0)
    assert default["config"]["object_dropout"] == default["model_config"]["object_dropout"] == 0.3
    assert load_planning_models(tmp_path / "default").h_p.object_dropout == 0.3
    assert lu["config"]["object_dropout"] == lu["model_config"]["object_dropout"] == 0.0
    assert load_planning_models(tmp_path / "lu").h_p.object_dropout == 0.0
    with pytest.raises(InputError, match="object_dropout"):
        train(tmp_path / "bad", object_dropout=1.0)
