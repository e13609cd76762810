"""The train set: deterministic per (index, seed), graspable sizes, disjoint from ycb-like."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
import trimesh

from stages.errors import InputError
from stages.objects import get_object, load_object_set
from stages.objects.train_set import (
    DEFAULT_TRAIN,
    PRIMITIVE_KINDS,
    blob_files,
    train_names,
    train_object,
    train_size,
)
from stages.objects.ycb_like import ycb_like_names, ycb_like_specs

N_BLOBS = len(blob_files())


def test_names_count_and_disjoint_from_test_set():
    names = train_names()
    n = N_BLOBS + DEFAULT_TRAIN.primitives + DEFAULT_TRAIN.tall + DEFAULT_TRAIN.low
    assert len(names) == train_size() == n >= 2000
    assert len(set(names)) == len(names)
    assert N_BLOBS == 1000  # pybullet 3.2.7 ships random_urdfs/000..999
    assert names[0] == "blob_000" and names[N_BLOBS] == "box_0000"
    assert names[N_BLOBS + 1 : N_BLOBS + 4] == ["cylinder_0001", "sphere_0002", "capsule_0003"]
    assert not set(names) & set(ycb_like_names())
    assert load_object_set("train") == names


@pytest.mark.parametrize("index", [3, N_BLOBS + 0, N_BLOBS + 1, N_BLOBS + 2, N_BLOBS + 3])
def test_deterministic_for_seed_and_index(index):
    a, b = train_object(index, seed=7), train_object(index, seed=7)
    assert a.name == b.name and a.mass == b.mass and a.meta == b.meta
    np.testing.assert_array_equal(a.surface_mesh().vertices, b.surface_mesh().vertices)
    other = train_object(index, seed=8)
    assert other.mass != a.mass  # the seed draws density (and sizes for primitives)
    by_name = get_object("train", a.name, seed=7)
    assert by_name.mass == a.mass and by_name.meta == a.meta


def test_primitive_sizes_in_range_and_not_test_objects():
    boxes = [np.sort(s.size) for s in ycb_like_specs() if s.shape == "box"]
    cylinders = [
        (s.size["diameter"], s.size["height"]) for s in ycb_like_specs() if s.shape == "cylinder"
    ]
    kinds = []
    for seed in (0, 1):
        for j in range(0, DEFAULT_TRAIN.primitives, 7):
            model = train_object(N_BLOBS + j, seed=seed)
            kind = model.meta["kind"]
            kinds.append(kind)
            assert kind == PRIMITIVE_KINDS[j % 4] and model.name.startswith(kind)
            extents = model.extents
            assert 0.03 - 1e-9 <= extents.min() and extents.max() <= 0.12 + 1e-9
            assert DEFAULT_TRAIN.mass[0] <= model.mass <= DEFAULT_TRAIN.mass[1]
            dims = tuple(float(v) for v in model.meta["dims_m"].split(","))
            tol = DEFAULT_TRAIN.min_difference
            if kind == "box":
                assert all(np.abs(np.sort(dims) - ref).max() >= tol for ref in boxes)
            if kind == "cylinder":
                assert all(max(abs(dims[0] - d), abs(dims[1] - h)) >= tol for d, h in cylinders)
    assert set(kinds) == set(PRIMITIVE_KINDS)


def test_blob_mass_properties_are_physical(world):
    model = train_object(0, seed=0)
    mesh = model.surface_mesh()
    assert mesh.is_watertight and mesh.volume > 0
    # the union of the convex pieces: volume within 2 % of the summed hulls (they barely overlap)
    hull_volume = sum(h.volume for h in model.collision[0].hulls())
    assert mesh.volume == pytest.approx(hull_volume, rel=0.02)
    inertia = model.mass_properties.inertia_obj
    assert np.all(np.linalg.eigvalsh(inertia) > 0.0)
    assert inertia.max() < 1e-3  # the shipped URDF claims 1 kg m^2: a 9 cm blob is far less
    assert 0.09 < model.extents.max() < 0.16
    position = model.resting_position((0.0, 0.0))
    spawned = model.spawn(world, position, visual=False)
    info = p.getDynamicsInfo(spawned.body_id, -1, physicsClientId=world)
    assert info[0] == pytest.approx(model.mass)
    np.testing.assert_allclose(info[2], model.mass_properties.principal()[0], rtol=1e-6)
    # the union surface and the collision hulls span the same box (marching cubes: < 1 voxel)
    pitch = model.extents.max() * DEFAULT_TRAIN.blob_voxel_fraction
    assert np.abs(spawned.bounds_world() - position - mesh.bounds).max() < pitch


def test_blob_collides_as_its_convex_pieces(world):
    """A dynamic mesh body in PyBullet is one hull per OBJ object, not one hull of the blob:
    a grid of vertical rays hits it about where it hits the pieces (the 1 mm hull margin adds a
    rim), far less often than the single convex hull."""
    model = train_object(0, seed=0)
    spawned = model.spawn(world, (0.0, 0.0, 0.0), visual=False)
    p.performCollisionDetection(physicsClientId=world)  # rayTest needs the broadphase updated
    pieces = trimesh.util.concatenate(model.collision[0].hulls())
    (x0, y0, _), (x1, y1, _) = pieces.bounds
    xy = np.array([(x, y) for x in np.linspace(x0, x1, 25) for y in np.linspace(y0, y1, 25)])
    starts = np.column_stack([xy, np.full(len(xy), 0.2)])
    ends = np.column_stack([xy, np.full(len(xy), -0.2)])
    hits = p.rayTestBatch(starts.tolist(), ends.tolist(), physicsClientId=world)
    n_bullet = sum(h[0] == spawned.body_id for h in hits)
    down = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
    n_pieces = pieces.ray.intersects_any(starts, down).sum()
    n_hull = pieces.convex_hull.ray.intersects_any(starts, down).sum()
    assert n_hull > 1.5 * n_pieces
    assert abs(n_bullet - n_pieces) < 0.3 * n_pieces < abs(n_bullet - n_hull)


@pytest.mark.parametrize("index", [7, 42, N_BLOBS + 0, N_BLOBS + 1, N_BLOBS + 2, N_BLOBS + 3])
def test_train_objects_settle(index, world, simulate):
    model = train_object(index, seed=1)
    spawned = model.spawn(world, model.resting_position((0.0, 0.0)), yaw=0.3, visual=False)
    simulate(world, 2.0)
    bounds = spawned.bounds_world()
    assert np.all(np.isfinite(bounds)) and bounds[0, 2] > -2e-3
    assert np.abs(bounds[:, :2]).max() < 0.3  # no explosion: it stays near where it was put
    assert spawned.speed() < 0.02


def test_tall_and_low_shapes_in_their_ranges_and_not_test_objects():
    from stages.objects.train_set import _near_test_object

    c = DEFAULT_TRAIN
    start = N_BLOBS + c.primitives
    for j in list(range(0, c.tall, 37)) + list(range(c.tall, c.tall + c.low, 37)):
        model = train_object(start + j, seed=3)
        family = "tall" if j < c.tall else "low"
        assert model.name == f"{family}_{j if family == 'tall' else j - c.tall:04d}"
        assert model.meta["family"] == family and model.meta["kind"] in ("box", "cylinder")
        width, height = (
            (c.tall_width, c.tall_height) if family == "tall" else (c.low_width, c.low_height)
        )
        sx, sy, sz = model.extents
        assert height[0] - 1e-6 <= sz <= height[1] + 1e-6
        assert width[0] - 1e-6 <= min(sx, sy) and max(sx, sy) <= width[1] + 1e-6
        assert c.large_mass[0] <= model.mass <= c.large_mass[1]
        dims = tuple(float(v) for v in model.meta["dims_m"].split(","))
        assert not _near_test_object(model.meta["kind"], dims, c.min_difference)


def test_bad_train_requests_raise_input_error():
    with pytest.raises(InputError, match="unknown object 'torus_0001'"):
        train_object("torus_0001")
    with pytest.raises(InputError, match="out of range"):
        train_object(train_size())
    with pytest.raises(InputError, match="seed"):
        train_object(0, seed=-1)
