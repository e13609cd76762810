"""Planning and training speed (``make bench``): plan-preshape and plan-contact on the shipped
checkpoints, one epoch of the classifiers' training. Skipped when no checkpoints are shipped."""

from __future__ import annotations

import shutil

import pytest

from stages.models.bundle import AUTOENCODER_FILE, CLASSIFIERS_FILE, POINTSDF_FILE

pytestmark = pytest.mark.bench


@pytest.fixture(scope="module")
def models():
    from stages.resources import data_root

    folder = data_root() / "checkpoints"
    if not all((folder / f).is_file() for f in (AUTOENCODER_FILE, CLASSIFIERS_FILE, POINTSDF_FILE)):
        pytest.skip("no shipped checkpoints in data/checkpoints (make checkpoints)")
    return folder


@pytest.fixture(scope="module")
def scene_run(tmp_path_factory):
    from stages.scene import SceneConfig
    from stages.scene import run as scene

    run = tmp_path_factory.mktemp("bench") / "mustard"
    scene(SceneConfig(object="mustard", run=run, yaw_deg=30.0))
    return run


def test_plan_preshape_mustard(benchmark, models, scene_run):
    from stages import plan_preshape

    config = plan_preshape.PlanPreshapeConfig(run=scene_run, models=models)
    record = benchmark.pedantic(plan_preshape.run, args=(config,), rounds=3, iterations=1)
    benchmark.extra_info.update({k: round(v, 3) for k, v in record["timing"].items()})


def test_plan_contact_pointsdf_mustard(benchmark, models, scene_run, tmp_path):
    from stages import plan_contact, plan_preshape

    run = tmp_path / "run"
    shutil.copytree(scene_run, run)
    plan_preshape.run(plan_preshape.PlanPreshapeConfig(run=run, models=models))
    config = plan_contact.PlanContactConfig(run=run, models=models)
    record = benchmark.pedantic(plan_contact.run, args=(config,), rounds=3, iterations=1)
    benchmark.extra_info.update({k: round(v, 3) for k, v in record["timing"].items()})


def test_train_classifiers_epoch(benchmark, tmp_path, synthetic_grasps, tiny_models):
    from stages import train_classifiers

    def one_epoch():
        out = tmp_path / "c.pt"
        out.unlink(missing_ok=True)
        train_classifiers.run(
            train_classifiers.TrainClassifiersConfig(
                data=synthetic_grasps,
                autoencoder=tiny_models / AUTOENCODER_FILE,
                out=out,
                epochs=1,
                val_fraction=0.25,
            )
        )

    benchmark.pedantic(one_epoch, rounds=3, iterations=1)


def test_train_autoencoder_epoch(benchmark, tmp_path, synthetic_grasps):
    from stages import train_autoencoder

    def one_epoch():
        out = tmp_path / "a.pt"
        out.unlink(missing_ok=True)
        train_autoencoder.run(
            train_autoencoder.TrainAutoencoderConfig(
                data=synthetic_grasps, out=out, epochs=1, val_fraction=0.25
            )
        )

    benchmark.pedantic(one_epoch, rounds=2, iterations=1)
    benchmark.extra_info["grids"] = 60
