"""``make curves``' gathering step: classifiers trained on the first N grasps, one row per N."""

from __future__ import annotations

import json

from stages import train_classifiers
from stages.evaluation.learning_curve import main


def test_the_curve_gathers_each_size_on_the_same_unseen_objects(
    tmp_path, synthetic_grasps, tiny_models
):
    for n in (30, 10):
        train_classifiers.run(
            train_classifiers.TrainClassifiersConfig(
                data=synthetic_grasps,
                autoencoder=tiny_models / "autoencoder.pt",
                out=tmp_path / f"n{n}" / "classifiers.pt",
                epochs=1,
                val_fraction=0.25,
                train_grasps=n,
            )
        )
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
