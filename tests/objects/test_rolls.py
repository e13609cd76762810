"""A ball has no upright: its tilt while closing is not counted as being knocked over."""

import numpy as np
import pytest
import trimesh

from stages.objects.model import SpawnedObject


def _spawned(mesh) -> SpawnedObject:
    hull = mesh.convex_hull.vertices - mesh.center_mass
    return SpawnedObject("x", 0, 0, (0,), (), (np.eye(4),), (np.asarray(hull),))


@pytest.mark.parametrize(
    "mesh, rolls",
    [
        (trimesh.creation.icosphere(1, 0.033), True),
        (trimesh.creation.icosphere(3, 0.033), True),
        (trimesh.creation.box((0.05, 0.05, 0.05)), False),  # equidistant corners, not a ball
        (trimesh.creation.cylinder(0.03, 0.06, sections=24), False),
        (trimesh.creation.capsule(0.06, 0.03), False),
    ],
)
def test_only_balls_roll(mesh, rolls):
    assert _spawned(mesh).rolls == rolls
