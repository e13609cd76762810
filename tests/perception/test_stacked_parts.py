"""A tall object whose middle the camera cannot see is perceived whole (the power-drill case):
a primitive stack like a drill (battery base, thin handle, long body on top) comes out of
segmentation as two clusters stacked on one footprint, which are joined."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from stages import scene
from stages.perception.perceive import FLOATING_HEIGHT, view_warnings
from stages.perception.segmentation import SegmentationConfig, segment_object


def _drill_folder(tmp_path: Path) -> Path:
    """A mesh folder (YCB google_16k layout) holding the stack, 16 x 7 x 19 cm."""
    base = trimesh.creation.box((0.11, 0.07, 0.04))
    base.apply_translation((0.0, 0.0, 0.02))
    handle = trimesh.creation.box((0.035, 0.03, 0.10))
    handle.apply_translation((0.0, 0.0, 0.09))
    body = trimesh.creation.box((0.16, 0.055, 0.055))
    body.apply_translation((0.035, 0.0, 0.1625))
    folder = tmp_path / "meshes" / "power_drill" / "google_16k"
    folder.mkdir(parents=True)
    trimesh.util.concatenate([base, handle, body]).export(folder / "nontextured.ply")
    return tmp_path / "meshes"


@pytest.mark.parametrize("yaw", [0.0, 90.0])
def test_the_drill_stack_is_seen_over_its_whole_height(tmp_path, yaw):
    meshes = _drill_folder(tmp_path)
    run = tmp_path / f"run{yaw:.0f}"
    scene.run(scene.SceneConfig(object="power_drill", objects=str(meshes), yaw_deg=yaw, run=run))
    record = json.loads((run / "scene.json").read_text())
    z = np.asarray(trimesh.load(run / "cloud.ply").vertices)[:, 2]
    assert z.max() - z.min() >= 0.9 * 0.19
    assert record["perception"]["size"][2] == pytest.approx(0.19, abs=0.01)
    assert record["perception"]["warnings"] == []


def _slab(rng, centre, size, n):
    return np.asarray(centre) + (rng.random((n, 3)) - 0.5) * np.asarray(size)


def test_stacked_clusters_join_and_a_neighbour_does_not():
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(0.3, 0.9, (4000, 2)) - [0, 0.3], np.zeros(4000)]
    body = _slab(rng, (0.62, 0.0, 0.165), (0.16, 0.05, 0.05), 1500)  # seen from above
    base = _slab(rng, (0.60, 0.0, 0.025), (0.10, 0.06, 0.03), 400)  # under it, cut off
    neighbour = _slab(rng, (0.62, 0.15, 0.03), (0.04, 0.04, 0.05), 300)  # 15 cm aside
    cloud = np.concatenate([table, body, base, neighbour])
    first_base, first_neighbour = len(table) + 1500, len(table) + 1900
    joined = segment_object(cloud, SegmentationConfig(), (0.62, 0.0, 0.1)).object_indices
    assert np.sum(joined >= first_base) > 0.95 * 400  # the base joined the body
    assert joined.max() < first_neighbour  # the neighbour did not
    alone = segment_object(cloud, SegmentationConfig(stack_overlap=None), (0.62, 0.0, 0.1))
    assert alone.object_indices.max() < first_base  # the body only


def test_a_floating_cloud_is_called_implausible():
    plane = np.array([0.0, 0.0, 1.0, 0.0])
    seen = np.array([[0.6, 0.0, 0.135], [0.62, 0.01, 0.19]])
    (line,) = view_warnings(seen, plane)
    assert "13.5 cm above the table" in line
    assert view_warnings(seen - [0, 0, 0.135 - FLOATING_HEIGHT + 0.001], plane) == []
