"""PointSDF training labels: counts, noise levels, signs, normalisation and determinism."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from stages.errors import InputError
from stages.geometry.sdf import MeshSDF
from stages.models.sdf_labels import (
    CLOUD_POINTS,
    EXTENT_MARGIN,
    QUERIES_PER_VIEW,
    SDF_TANH_GAIN,
    SURFACE_SAMPLES,
    SURFACE_VARIANCE_A,
    SURFACE_VARIANCE_B,
    UNIFORM_HALF_EXTENT,
    cloud_frame,
    make_sdf_labels,
    sample_surface,
)

EXTENTS = np.array([0.06, 0.10, 0.16])  # m, a box about the size of a YCB food box
T_WORLD_MESH = np.array(
    [[0.0, -1.0, 0.0, 0.50], [1.0, 0.0, 0.0, -0.10], [0.0, 0.0, 1.0, 0.08], [0.0, 0.0, 0.0, 1.0]]
)


def visible_cloud(mesh: trimesh.Trimesh, T_world_mesh: np.ndarray, n: int, seed: int) -> np.ndarray:
    """A partial view: surface points whose faces look towards +x of the world (the camera)."""
    rng = np.random.default_rng(seed)
    world = mesh.copy()
    world.apply_transform(T_world_mesh)
    points = sample_surface(world, 8 * n, rng)
    _, _, face = trimesh.proximity.closest_point(world, points)
    visible = world.face_normals[face] @ np.array([1.0, 0.0, 0.3]) > 0.0
    return points[visible][:n]


@pytest.fixture(scope="module")
def box_example():
    mesh = trimesh.creation.box(extents=EXTENTS)
    cloud = visible_cloud(mesh, T_WORLD_MESH, 700, seed=1)
    labels = make_sdf_labels(cloud, mesh, np.random.default_rng(7), T_world_mesh=T_WORLD_MESH)
    return mesh, cloud, labels


def test_counts_and_shapes(box_example):
    _, _, ex = box_example
    assert ex.cloud.shape == (CLOUD_POINTS, 3)
    assert ex.queries.shape == (QUERIES_PER_VIEW, 3) == (3072, 3)
    assert ex.labels.shape == (3072,)
    assert ex.surface.shape == (SURFACE_SAMPLES, 3)
    assert ex.centre.shape == (3,)
    assert np.all(np.abs(ex.labels) < 1.0)
    uniform = ex.queries[2 * SURFACE_SAMPLES :]
    assert np.all(np.abs(uniform) <= UNIFORM_HALF_EXTENT)
    assert np.abs(uniform).max() > 0.95 * UNIFORM_HALF_EXTENT  # spread over the whole box


def test_normalisation_fits_cloud(box_example):
    _, cloud, ex = box_example
    extent = ex.cloud.max(axis=0) - ex.cloud.min(axis=0)
    assert extent.max() == pytest.approx(1.0 / EXTENT_MARGIN, rel=1e-9)
    centre_n = 0.5 * (ex.cloud.max(axis=0) + ex.cloud.min(axis=0))
    np.testing.assert_allclose(centre_n, 0.0, atol=0.02)  # resampled cloud: bbox almost kept
    # back to metres: the normalised cloud points are points of the original cloud
    back = ex.frame.to_world(ex.cloud)
    d = np.min(np.linalg.norm(back[:, None] - cloud[None], axis=-1), axis=1)
    assert d.max() < 1e-12


@pytest.mark.parametrize(("block", "variance"), [(0, SURFACE_VARIANCE_A), (1, SURFACE_VARIANCE_B)])
def test_surface_noise_levels(box_example, block, variance):
    _, _, ex = box_example
    noisy = ex.queries[block * SURFACE_SAMPLES : (block + 1) * SURFACE_SAMPLES]
    offsets = noisy - ex.surface
    assert offsets.std() == pytest.approx(np.sqrt(variance), rel=0.10)
    np.testing.assert_allclose(offsets.mean(axis=0), 0.0, atol=0.15 * np.sqrt(variance))


def test_surface_samples_lie_on_true_mesh(box_example):
    mesh, _, ex = box_example
    d = MeshSDF(mesh, T_WORLD_MESH).query(ex.frame.to_world(ex.surface)).values
    assert np.abs(d).max() < 1e-9


def test_labels_match_exact_sdf_and_signs(box_example):
    mesh, _, ex = box_example
    sdf_m = MeshSDF(mesh, T_WORLD_MESH).query(ex.frame.to_world(ex.queries)).values
    np.testing.assert_allclose(ex.labels, np.tanh(SDF_TANH_GAIN * sdf_m * ex.scale), atol=1e-12)
    # far inside (near the box centre) negative; far outside (beyond the box) positive
    centre_n = ex.frame.to_normalised(T_WORLD_MESH[:3, 3][None])[0]
    half_n = 0.5 * EXTENTS.min() * ex.scale
    r = np.linalg.norm(ex.queries - centre_n, axis=1)
    deep = r < 0.5 * half_n
    far = r > 0.6 * np.linalg.norm(EXTENTS) * ex.scale
    assert deep.sum() > 0 and far.sum() > 50
    assert np.all(ex.labels[deep] < 0.0)
    assert np.all(ex.labels[far] > 0.0)
    # a point at the centre is exactly half the smallest extent inside
    centre_label = np.tanh(
        SDF_TANH_GAIN * MeshSDF(mesh, T_WORLD_MESH).query(T_WORLD_MESH[:3, 3]).values[0] * ex.scale
    )
    assert centre_label == pytest.approx(np.tanh(-SDF_TANH_GAIN * half_n), rel=1e-9)


def test_deterministic(box_example):
    mesh, cloud, ex = box_example
    again = make_sdf_labels(cloud, mesh, np.random.default_rng(7), T_world_mesh=T_WORLD_MESH)
    other = make_sdf_labels(cloud, mesh, np.random.default_rng(8), T_world_mesh=T_WORLD_MESH)
    for name in ("cloud", "queries", "labels", "surface", "centre"):
        np.testing.assert_array_equal(getattr(again, name), getattr(ex, name))
    assert again.scale == ex.scale
    assert not np.allclose(other.queries, ex.queries)


def test_bad_input():
    mesh = trimesh.creation.box(extents=EXTENTS)
    rng = np.random.default_rng(0)
    cloud = visible_cloud(mesh, np.eye(4), 100, seed=0)
    bad = cloud.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InputError):
        make_sdf_labels(bad, mesh, rng)
    with pytest.raises(InputError):
        make_sdf_labels(cloud[:, :2], mesh, rng)
    with pytest.raises(InputError):
        cloud_frame(np.zeros((10, 3)))
    with pytest.raises(InputError):
        make_sdf_labels(cloud, "not a mesh", rng)
