"""``make curves``' gathering step: classifiers trained on the first N grasps, one row per N."""

from __future__ import annotations

import json

import numpy as np

from stages import train_classifiers
from stages.evaluation.learning_curve import main


def _train_points(folder, data, models, epochs=1, sizes=(30, 10)):
    """``make curves``' trainings: the first N grasps of ``data`` into ``folder/nN``."""
    for n in sizes:
        train_classifiers.run(
            train_classifiers.TrainClassifiersConfig(
                data=data,
                autoencoder=models / "autoencoder.pt",
                out=folder / f"n{n}" / "classifiers.pt",
                epochs=epochs,
                val_fraction=0.25,
                train_grasps=n,
            )
        )


def test_the_curve_gathers_each_size_on_the_same_unseen_objects(
    tmp_path, synthetic_grasps, tiny_models
):
    _train_points(tmp_path, synthetic_grasps, tiny_models)
    assert main([str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "curves.json").read_text())
    assert [r["grasps"] for r in rows] == [10, 30]
    assert rows[0]["train_rows"] <= 10 < rows[1]["train_rows"] <= 30
    assert (
        rows[0]["val_rows"] == rows[1]["val_rows"]
        and rows[0]["val_objects"] == rows[1]["val_objects"]
    )
    for r in rows:
        assert 0.0 <= r["h_p"]["roc_auc"] <= 1.0 and 0.0 <= r["h_c"]["accuracy"] <= 1.0


def test_a_folder_without_points_is_one_line_and_exit_2(tmp_path, capsys):
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "make curves" in err[0]


def test_each_step_has_its_gain_and_a_paired_interval(tmp_path, synthetic_grasps, tiny_models):
    _train_points(tmp_path, synthetic_grasps, tiny_models, epochs=2)
    metrics = json.loads((tmp_path / "n10" / "classifiers.metrics.json").read_text())["metrics"]
    validation = metrics["validation"]
    assert len(validation["rows"]) == len(validation["h_p"]) == len(validation["objects"])
    assert main([str(tmp_path)]) == 0
    first, second = json.loads((tmp_path / "curves.json").read_text())
    assert "vs_previous" not in first
    for name in ("h_p", "h_c"):
        step = second["vs_previous"][name]
        if step["gain"] is not None:
            want = second[name]["roc_auc"] - first[name]["roc_auc"]
            assert abs(step["gain"] - want) < 1e-9
            assert step["ci95"][0] <= step["gain"] <= step["ci95"][1]


def _validation(p, objects=12, per_object=5, seed=0):
    rng = np.random.default_rng(seed)
    label = rng.integers(0, 2, objects * per_object)
    return {
        "rows": list(range(len(label))),
        "objects": [f"o{i // per_object}" for i in range(len(label))],
        "label": label.tolist(),
        "h_p": p(label, rng).tolist(),
    }


def test_a_step_to_a_perfect_classifier_rises_and_no_change_does_not():
    from stages.evaluation.learning_curve import step_gain

    chance = _validation(lambda y, rng: rng.random(len(y)))
    perfect = {**chance, "h_p": [float(v) for v in chance["label"]]}
    up = step_gain(chance, perfect, "h_p")
    assert up["rising"] and up["ci95"][0] > 0.2 and 0.0 < up["gain"] <= 0.6
    same = step_gain(chance, chance, "h_p")
    assert same == {"gain": 0.0, "ci95": [0.0, 0.0], "rising": False}
