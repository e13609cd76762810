"""MeshSDF and AboveTableSDF: exact values and unit gradients against analytic SDFs, signs on
open meshes and real (non-watertight) YCB scans, frames, input checks, throughput, the table cut."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from stages.errors import InputError
from stages.geometry.sdf import AboveTableSDF, MeshSDF, SignedDistance

log = logging.getLogger(__name__)

SHARED_YCB = Path(__file__).resolve().parents[2].parent / "shared" / "ycb"
YCB_SCANS = sorted(SHARED_YCB.glob("*/textured_simple_reoriented.obj"))
HALF = np.array([0.03, 0.05, 0.08])  # m, half extents of the test box


def box_sdf(points: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Analytic SDF (N,) and gradient (N, 3) of an axis-aligned box with half extents (3,)."""
    p = np.asarray(points, float)
    q = np.abs(p) - half
    outside = np.maximum(q, 0.0)
    out_norm = np.linalg.norm(outside, axis=1)
    values = out_norm + np.minimum(q.max(axis=1), 0.0)
    grad = outside / np.maximum(out_norm, 1e-300)[:, None]
    inner = out_norm == 0.0
    grad[inner] = 0.0
    grad[inner, np.argmax(q[inner], axis=1)] = 1.0
    return values, grad * np.sign(p)


def _central_difference(sdf: MeshSDF, points: np.ndarray, h: float = 1e-6) -> np.ndarray:
    grad = np.zeros_like(points)
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        grad[:, k] = (sdf.query(points + e).values - sdf.query(points - e).values) / (2 * h)
    return grad


def _away_from_medial_axis(points: np.ndarray, half: np.ndarray, margin: float) -> np.ndarray:
    """Mask of box points whose closest feature is unique (gradient defined)."""
    q = np.abs(points) - half
    outside = np.any(q > 0, axis=1)
    top2 = np.sort(q, axis=1)[:, -2:]
    unique_face = (top2[:, 1] - top2[:, 0]) > margin
    return outside | unique_face


@pytest.fixture(scope="module")
def box_mesh() -> trimesh.Trimesh:
    return trimesh.creation.box(2 * HALF)


def test_mesh_sdf_implements_the_protocol(box_mesh):
    assert isinstance(MeshSDF(box_mesh), SignedDistance)


def test_box_values_and_gradients_match_the_analytic_sdf(box_mesh):
    rng = np.random.default_rng(0)
    points = rng.uniform(-2.0 * HALF, 2.0 * HALF, size=(4000, 3))
    sdf = MeshSDF(box_mesh)
    values, grads = sdf.query(points)
    exact, exact_grad = box_sdf(points, HALF)
    assert values.shape == (4000,) and grads.shape == (4000, 3)
    assert np.abs(values - exact).max() < 1e-9  # a box mesh is exact geometry
    assert (values < 0).sum() > 300 and (values > 0).sum() > 300  # both sides were sampled
    np.testing.assert_allclose(np.linalg.norm(grads, axis=1), 1.0, atol=1e-9)
    defined = _away_from_medial_axis(points, HALF, 1e-4)
    assert np.abs(grads[defined] - exact_grad[defined]).max() < 1e-6
    sample = np.flatnonzero(defined)[:200]
    fd = _central_difference(sdf, points[sample])
    assert np.abs(fd - grads[sample]).max() < 1e-5


def test_sphere_values_within_tessellation_error_and_gradients_radial():
    radius = 0.05
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=radius)
    # the mesh lies between the true sphere and the sphere through its face centroids
    inner = np.linalg.norm(mesh.triangles_center, axis=1).min()
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(3000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    r = rng.uniform(0.3 * radius, 2.0 * radius, size=3000)
    points = directions * r[:, None]
    values, grads = MeshSDF(mesh).query(points)
    exact = r - radius
    assert np.all(values >= exact - 1e-12) and np.all(values <= exact + (radius - inner) + 1e-12)
    assert np.all(np.sign(values[np.abs(exact) > 1e-3]) == np.sign(exact[np.abs(exact) > 1e-3]))
    np.testing.assert_allclose(np.linalg.norm(grads, axis=1), 1.0, atol=1e-9)
    # faceted, so radial only up to the facet angle (about 2 degrees at subdivision 5)
    assert np.min(np.sum(grads * directions, axis=1)) > np.cos(np.radians(3.0))
    # the faceted SDF has kinks where two faces are equally close (inside): FD crosses a few
    fd = _central_difference(MeshSDF(mesh), points[:400])
    assert np.mean(np.abs(fd - grads[:400]).max(axis=1) < 1e-6) > 0.98


def test_on_surface_gradient_is_the_face_normal(box_mesh):
    points = np.array([[HALF[0], 0.01, -0.02], [0.0, -HALF[1], 0.03], [0.01, 0.0, HALF[2]]])
    values, grads = MeshSDF(box_mesh).query(points)
    np.testing.assert_allclose(values, 0.0, atol=1e-12)
    np.testing.assert_allclose(grads, [[1, 0, 0], [0, -1, 0], [0, 0, 1]], atol=1e-12)


def test_posed_mesh_is_queried_in_the_world_frame(box_mesh):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("zyx", [0.7, -0.3, 1.1]).as_matrix()
    T[:3, 3] = [0.4, -0.1, 0.8]
    rng = np.random.default_rng(2)
    points_box = rng.uniform(-2.0 * HALF, 2.0 * HALF, size=(500, 3))
    points_world = points_box @ T[:3, :3].T + T[:3, 3]
    values, grads = MeshSDF(box_mesh, T).query(points_world)
    exact, exact_grad = box_sdf(points_box, HALF)
    assert np.abs(values - exact).max() < 1e-9
    defined = _away_from_medial_axis(points_box, HALF, 1e-4)
    assert np.abs(grads[defined] - exact_grad[defined] @ T[:3, :3].T).max() < 1e-6


def test_open_box_keeps_its_signs(box_mesh):
    """A box without its +z face: winding numbers still tell inside from outside."""
    mesh = box_mesh.copy()
    keep = np.ones(len(mesh.faces), dtype=bool)
    keep[np.flatnonzero(mesh.face_normals[:, 2] > 0.9)] = False
    mesh.update_faces(keep)
    mesh.remove_unreferenced_vertices()
    assert not mesh.is_watertight
    rng = np.random.default_rng(3)
    inside = rng.uniform(-0.7 * HALF, 0.7 * HALF, size=(1000, 3))
    outside = rng.uniform(-2.0 * HALF, 2.0 * HALF, size=(4000, 3))
    outside = outside[np.any(np.abs(outside) > 1.3 * HALF, axis=1)]
    # points outside beyond the missing face see no surface there: exclude that cap region
    outside = outside[~((outside[:, 2] > HALF[2]) & np.all(np.abs(outside[:, :2]) < HALF[:2], 1))]
    sdf = MeshSDF(mesh)
    assert np.all(sdf.query(inside).values < 0)
    assert np.all(sdf.query(outside).values > 0)
    exact_inside, _ = box_sdf(inside, HALF)
    below = inside[:, 2] < 0.0  # far from the hole, the open box is the closed box
    np.testing.assert_allclose(sdf.query(inside[below]).values, exact_inside[below], atol=1e-9)
    exact = MeshSDF(mesh, sign="winding_number").query(inside[:100]).values
    np.testing.assert_allclose(exact, sdf.query(inside[:100]).values, atol=1e-12)


@pytest.mark.skipif(not YCB_SCANS, reason="../shared/ycb is absent")
@pytest.mark.parametrize("path", YCB_SCANS, ids=lambda p: p.parent.name)
def test_real_open_scan_signs_on_both_sides_of_the_surface(path):
    mesh = trimesh.load(path, force="mesh")
    assert not mesh.is_watertight
    sdf = MeshSDF(mesh)
    points, faces = trimesh.sample.sample_surface(mesh, 2000, seed=4)
    normals = mesh.face_normals[faces]
    depth = 0.003  # m
    for side, probes in ((-1.0, points - depth * normals), (1.0, points + depth * normals)):
        values = sdf.query(probes).values
        # where a probe is still ~depth from the surface it left (not across a thin wall or a
        # rim, as at the can's bottom), its sign must be the side it was put on
        clean = np.abs(np.abs(values) - depth) < 0.1 * depth
        assert clean.mean() > 0.8
        assert np.mean(np.sign(values[clean]) == side) > 0.995
    centre = mesh.bounds.mean(axis=0)
    assert sdf.query(centre).values[0] < -0.01  # these four objects are solid around the middle
    far = centre + np.array([[0.5, 0.0, 0.0], [0.0, -0.5, 0.0], [0.0, 0.0, 0.5]])
    values, grads = sdf.query(far)
    assert np.all(values > 0.3)
    np.testing.assert_allclose(np.linalg.norm(grads, axis=1), 1.0, atol=1e-9)


@pytest.mark.skipif(not YCB_SCANS, reason="../shared/ycb is absent")
def test_throughput_on_a_16k_face_scan():
    mesh = trimesh.load(YCB_SCANS[0], force="mesh")
    sdf = MeshSDF(mesh)
    rng = np.random.default_rng(5)
    points = rng.uniform(mesh.bounds[0] - 0.05, mesh.bounds[1] + 0.05, size=(20000, 3))
    sdf.query(points[:10])
    start = time.perf_counter()
    values, grads = sdf.query(points)
    elapsed = time.perf_counter() - start
    log.info("MeshSDF: 20,000 queries on %d faces in %.3f s", len(mesh.faces), elapsed)
    assert values.shape == (20000,) and np.all(np.isfinite(grads))
    assert elapsed < 1.0  # about 0.1 s on one core; generous for loaded CI machines


def test_bad_input_raises(box_mesh):
    sdf = MeshSDF(box_mesh)
    with pytest.raises(InputError, match="shape"):
        sdf.query(np.zeros((5, 2)))
    with pytest.raises(InputError, match="finite"):
        sdf.query(np.array([[0.0, np.nan, 0.0]]))
    with pytest.raises(InputError, match="rigid"):
        MeshSDF(box_mesh, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(InputError, match="face"):
        MeshSDF(trimesh.Trimesh())
    with pytest.raises(InputError, match="sign"):
        MeshSDF(box_mesh, sign="pseudonormal")
    assert sdf.query(np.zeros((0, 3))).values.shape == (0,)
    assert sdf.query(np.zeros(3)).values.shape == (1,)


def test_above_table_sdf_cuts_the_object_at_the_clearance():
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.04))
    box.apply_translation([0.0, 0.0, 0.02])  # resting on the table top z = 0
    sdf = AboveTableSDF(MeshSDF(box), table_z=0.0, clearance=0.015)
    points = np.array(
        [
            [0.06, 0.0, 0.005],  # beside the box, low: the plane is nearer than the side face
            [0.06, 0.0, 0.030],  # beside the box, above the cut: the mesh distance
            [0.0, 0.0, 0.030],  # inside, above the cut
            [0.0, 0.0, 0.005],  # inside, below the cut: outside the cut object
        ]
    )
    answer = sdf.query(points)
    assert answer.values == pytest.approx([0.010, 0.010, -0.010, 0.010], abs=1e-9)
    assert answer.gradients[0] == pytest.approx([0.0, 0.0, -1.0])
    assert answer.gradients[1] == pytest.approx([1.0, 0.0, 0.0])
    assert answer.gradients[3] == pytest.approx([0.0, 0.0, -1.0])
    assert isinstance(sdf, SignedDistance)
    with pytest.raises(InputError, match="clearance"):
        AboveTableSDF(MeshSDF(box), 0.0, -0.01)
