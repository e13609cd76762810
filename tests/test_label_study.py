"""The label study: how a collection's outcomes depend on the preshape."""

from __future__ import annotations

import numpy as np
import pytest

from stages.collection import label_study


def _arrays(rule: str, seed: int = 0) -> dict[str, np.ndarray]:
    """200 grasps on 40 objects; top grasps at the four standoffs; labels by ``rule``."""
    rng = np.random.default_rng(seed)
    n = 200
    names = np.array([f"{'box' if i // 5 % 2 else 'low'}_{i // 5}" for i in range(n)])
    size = np.tile([0.08, 0.06, 0.1], (n, 1)).astype(np.float32)
    T = np.tile(np.eye(4), (n, 1, 1))
    top = rng.random(n) < 0.7
    down = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # palm +x = -z
    T[top, :3, :3] = down
    standoff = rng.choice([0.06, 0.075, 0.09, 0.105], n)
    # the grasp centre (palm x 1.13 cm, z 5.5 cm) at the standoff above the top face
    centre_z = size[:, 2] / 2 + standoff
    T[top, 2, 3] = centre_z[top] + 0.0113  # palm +x down: the centre lies 1.13 cm below
    T[top, 0, 3] = -0.055  # palm +z = world +x: the centre 5.5 cm along it
    T[~top, 0, 3] = -0.1
    joints = rng.uniform(0.0, 1.0, (n, 8)).astype(np.float32)
    if rule == "thumb":
        label = (joints[:, 6] < 0.5).astype(np.int8)
    else:  # the object alone decides
        label = np.array([int(name.split("_")[1]) // 2 % 2 for name in names], np.int8)
    return {
        "label": label,
        "T_object_palm": T,
        "size": size,
        "preshape_joints": joints,
        "object_name": names,
        "trials_done": np.array(210),
        "no_preshape": np.array(10),
    }


def test_a_preshape_that_decides_shows_in_every_measure():
    result = label_study.study(_arrays("thumb"))
    assert result["grasps"] == 200 and result["objects"] == 40
    low, _, high = result["by_thumb_rotation_thirds"]
    assert low["rate"] == 1.0 and high["rate"] == 0.0
    assert result["mixed_objects"]["share"] > 0.8
    assert result["preshape_auc"] > 0.9
    heights = result["top_by_centre_height_m"]
    assert sum(v["n"] for v in heights.values()) == result["by_approach"]["top"]["n"]
    assert min(v["n"] for v in heights.values()) > 10  # every standoff lands in its own bin
    assert set(result["by_family"]) == {"box", "low"}


def test_an_object_that_decides_leaves_the_preshape_nothing():
    result = label_study.study(_arrays("object"))
    assert result["mixed_objects"]["share"] == 0.0
    assert result["preshape_auc"] < 0.65  # unseen objects: the preshape says nothing


def test_a_label_decided_by_the_hidden_mass_shows_only_with_the_mass():
    """Labels set by each object's mass (which no sensor sees): the preshape's trees cannot
    tell them on unseen objects, the same trees given the mass can."""
    arrays = _arrays("object")
    names = arrays["object_name"]
    mass = np.array([0.05 + 0.01 * int(name.split("_")[1]) for name in names])
    arrays["label"] = (mass < np.median(mass)).astype(np.int8)
    arrays["mass"] = mass
    result = label_study.study(arrays)
    assert result["preshape_auc"] < 0.65 and result["preshape_and_mass_auc"] > 0.9
    assert "true mass" in label_study.summary_lines(result)[-1]
    assert "preshape_and_mass_auc" not in label_study.study(_arrays("object"))


def test_true_masses_are_the_registrys_once_per_object(monkeypatch):
    from types import SimpleNamespace

    from stages.objects import registry

    asked = []

    def get_object(object_set, name):
        asked.append((object_set, name))
        return SimpleNamespace(mass=len(name))

    monkeypatch.setattr(registry, "get_object", get_object)
    names = np.array(["ab", "abc", "ab"])
    assert label_study.true_masses(names, "train").tolist() == [2, 3, 2]
    assert sorted(asked) == [("train", "ab"), ("train", "abc")]


def test_the_command_prints_writes_and_refuses_bad_input(synthetic_grasps, tmp_path, capsys):
    out = tmp_path / "study.json"
    assert label_study.main([str(synthetic_grasps), "--out", str(out)]) == 0
    assert "grasps on" in capsys.readouterr().out and out.is_file()
    assert label_study.main([str(tmp_path / "missing.h5")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not found" in err[0]


@pytest.mark.parametrize("argv", [[], ["a.h5", "b.h5"], ["a.h5", "--out"]])
def test_usage_errors_exit_2(argv, capsys):
    assert label_study.main(argv) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
