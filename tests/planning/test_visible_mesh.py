"""VisibleMeshSDF (baseline B4): the marching-cubes shell of a partial view of a box and a
cylinder hugs the visible points, reads true distances in front and knows nothing of the hidden
back; the trimesh backend agrees with libigl; bad clouds raise; a real YCB scan's rendered view."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import pytest

from stages.errors import InputError
from stages.geometry.sdf import SignedDistance
from stages.planning.visible_mesh import VisibleMeshSDF

log = logging.getLogger(__name__)

SHARED_YCB = Path(__file__).resolve().parents[2].parent / "shared" / "ycb"
CENTRE = np.array([0.6, 0.0, 0.05])  # m, world centre of the synthetic objects
VIEW = np.array([-1.0, -0.6, 0.8]) / np.linalg.norm([-1.0, -0.6, 0.8])  # object -> camera
SPACING = 0.0028  # m, about the simulated Kinect's pixel spacing on the object
NOISE = 0.0005  # m, noise along the viewing direction


def _jittered_grid(u_len: float, v_len: float, rng) -> np.ndarray:
    """(M, 2) points on [0, u_len] x [0, v_len] at SPACING with jitter (m)."""
    u = np.arange(0.5, u_len / SPACING) * SPACING
    v = np.arange(0.5, v_len / SPACING) * SPACING
    uv = np.stack(np.meshgrid(u, v, indexing="ij"), axis=-1).reshape(-1, 2)
    return uv + rng.uniform(-0.3, 0.3, uv.shape) * SPACING


def box_view(half: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) world and outward normals (N, 3) of the box faces facing VIEW."""
    points, normals = [], []
    for axis in range(3):
        sign = np.sign(VIEW[axis])
        a, b = [i for i in range(3) if i != axis]
        uv = _jittered_grid(2 * half[a], 2 * half[b], rng)
        p = np.zeros((len(uv), 3))
        p[:, a], p[:, b] = uv[:, 0] - half[a], uv[:, 1] - half[b]
        p[:, axis] = sign * half[axis]
        n = np.zeros(3)
        n[axis] = sign
        points.append(p)
        normals.append(np.tile(n, (len(p), 1)))
    points, normals = np.concatenate(points), np.concatenate(normals)
    return CENTRE + points + rng.normal(0.0, NOISE, (len(points), 1)) * VIEW, normals


def cylinder_view(radius: float, height: float, rng) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) world and outward normals (N, 3) of a z-axis cylinder's visible side and
    top (the side where the normal faces VIEW's horizontal part)."""
    uv = _jittered_grid(2 * np.pi * radius, height, rng)
    phi = uv[:, 0] / radius
    n_side = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    keep = n_side @ VIEW > 0.0
    side = np.c_[radius * n_side[keep, :2], uv[keep, 1] - height / 2]
    disc = _jittered_grid(2 * radius, 2 * radius, rng) - radius
    disc = disc[np.linalg.norm(disc, axis=1) < radius]
    top = np.c_[disc, np.full(len(disc), height / 2)]
    points = np.concatenate([side, top])
    normals = np.concatenate([n_side[keep], np.tile([0.0, 0.0, 1.0], (len(top), 1))])
    return CENTRE + points + rng.normal(0.0, NOISE, (len(points), 1)) * VIEW, normals


@pytest.fixture(scope="module", params=["box", "cylinder"])
def view(request):
    """(shape name, cloud (N, 3) world, normals (N, 3), VisibleMeshSDF)."""
    rng = np.random.default_rng(3)
    if request.param == "box":
        cloud, normals = box_view(np.array([0.02, 0.03, 0.05]), rng)
    else:
        cloud, normals = cylinder_view(0.03, 0.1, rng)
    return request.param, cloud, normals, VisibleMeshSDF.from_cloud(cloud)


def _interior(name: str, cloud: np.ndarray, normals: np.ndarray, margin: float) -> np.ndarray:
    """(N,) bool: the visible points at least ``margin`` (m) inside the edges of their face."""
    local = cloud - CENTRE
    lo, hi = local.min(axis=0) + margin, local.max(axis=0) - margin
    if name == "box":
        tangential = np.abs(normals) < 0.5
        return np.all(((local > lo) & (local < hi)) | ~tangential, axis=1)
    side = normals[:, 2] == 0.0
    side_ok = (local[:, 2] > lo[2]) & (local[:, 2] < hi[2]) & (normals @ VIEW > 0.3)
    top_ok = np.linalg.norm(local[:, :2], axis=1) < 0.03 - margin
    return np.where(side, side_ok, top_ok)


def test_the_shell_is_a_closed_signed_distance(view):
    _, _, _, sdf = view
    assert isinstance(sdf, SignedDistance)
    assert sdf.mesh.is_watertight and sdf.mesh.volume > 0.0  # closed, outward faces
    assert sdf.backend == "igl" and 0.5 * sdf.grid_step < sdf.shell


def test_visible_points_lie_on_the_surface(view):
    name, cloud, _, sdf = view
    values, grads = sdf.query(cloud)
    log.info(
        "%s: |SDF| at the visible points p50/p99 %s mm",
        name,
        np.round(np.percentile(np.abs(values), [50, 99]) * 1e3, 2).tolist(),
    )
    assert np.all(np.abs(values) < 0.003)
    np.testing.assert_allclose(np.linalg.norm(grads, axis=1), 1.0, atol=1e-9)


def test_points_in_front_read_their_distance_with_outward_gradients(view):
    name, cloud, normals, sdf = view
    inner = _interior(name, cloud, normals, 0.008)
    assert inner.sum() > 50
    front = cloud[inner] + 0.02 * normals[inner]
    values, grads = sdf.query(front)
    np.testing.assert_allclose(values, 0.02, atol=0.003)  # 2 cm less the 1 mm shell, +- noise
    assert np.all(np.einsum("ij,ij->i", grads, normals[inner]) > 0.95)
    # at the surface itself the gradient is still about the outward normal (front side)
    near = cloud[inner] + 0.002 * normals[inner]
    assert np.mean(np.einsum("ij,ij->i", sdf.query(near).gradients, normals[inner]) > 0.9) > 0.95


def test_the_hidden_back_is_free_space(view):
    """The baseline's blind spot: inside the real object, behind the sheet, reads positive."""
    _, _, _, sdf = view
    values, grads = sdf.query(np.stack([CENTRE, CENTRE - 0.015 * VIEW]))
    assert np.all(values > 0.005)
    assert np.all(grads @ VIEW < 0.0)  # pointing away from the visible side, backwards


def test_trimesh_backend_agrees_with_igl(view):
    _, cloud, _, sdf = view
    slow = VisibleMeshSDF(sdf.mesh, sdf.grid_step, sdf.shell, backend="trimesh")
    rng = np.random.default_rng(1)
    points = np.concatenate([cloud[::200], CENTRE + rng.uniform(-0.06, 0.06, (10, 3))])
    fast, ref = sdf.query(points), slow.query(points)
    # same signs; trimesh's closest point on these sub-millimetre triangles (in metres) is off
    # by up to ~0.05 mm (its tolerances; a brute-force check agrees with libigl), so near the
    # shell its distances and directions differ a little
    np.testing.assert_allclose(ref.values, fast.values, atol=1e-4)
    far = np.abs(fast.values) > 0.002
    np.testing.assert_allclose(ref.gradients[far], fast.gradients[far], atol=0.05)


def test_bad_clouds_raise():
    rng = np.random.default_rng(0)
    good = CENTRE + rng.uniform(-0.02, 0.02, (200, 3)) * [1.0, 1.0, 0.0]
    with pytest.raises(InputError, match="shape"):
        VisibleMeshSDF.from_cloud(good[:, :2])
    with pytest.raises(InputError, match="NaN"):
        VisibleMeshSDF.from_cloud(np.where(np.arange(200)[:, None] == 7, np.nan, good))
    with pytest.raises(InputError, match="points"):
        VisibleMeshSDF.from_cloud(good[:5])
    with pytest.raises(InputError, match="degenerate"):
        VisibleMeshSDF.from_cloud(np.tile(CENTRE, (100, 1)))
    with pytest.raises(InputError, match="degenerate"):
        VisibleMeshSDF.from_cloud(CENTRE + np.linspace(0, 0.1, 100)[:, None] * [1.0, 0.0, 0.0])
    with pytest.raises(InputError, match="shell"):
        VisibleMeshSDF.from_cloud(good, shell=1e-5)
    with pytest.raises(InputError, match="voxel size"):
        VisibleMeshSDF.from_cloud(good, voxel_size=-1.0)
    with pytest.raises(InputError, match="too large"):
        VisibleMeshSDF.from_cloud(np.concatenate([good, [[50.0, 50.0, 50.0]]]), voxel_size=0.005)
    with pytest.raises(InputError, match="backend"):
        VisibleMeshSDF.from_cloud(good, backend="pointsdf")
    sdf = VisibleMeshSDF.from_cloud(good)  # a flat patch is fine: a thin plate
    with pytest.raises(InputError, match="finite"):
        sdf.query(np.array([[0.0, np.inf, 0.0]]))


@pytest.mark.skipif(not SHARED_YCB.is_dir(), reason="../shared/ycb is absent")
def test_real_scan_rendered_view(tmp_path):
    from stages.io.run_files import read_cloud
    from stages.scene import SceneConfig, run

    run(SceneConfig(object="YcbMustardBottle", objects=str(SHARED_YCB), run=tmp_path))
    cloud = read_cloud(tmp_path)
    start = time.perf_counter()
    sdf = VisibleMeshSDF.from_cloud(cloud)
    built = time.perf_counter() - start
    values, _ = sdf.query(cloud)
    on_surface = np.mean(np.abs(values) < 0.003)
    rng = np.random.default_rng(2)
    probes = rng.uniform(cloud.min(axis=0) - 0.03, cloud.max(axis=0) + 0.03, (1000, 3))
    sdf.query(probes[:10])
    start = time.perf_counter()
    result = sdf.query(probes)
    elapsed = time.perf_counter() - start
    log.info(
        "mustard view: %d points, %d faces, built in %.2f s, %.1f %% |SDF| < 3 mm, "
        "1000 queries in %.1f ms",
        len(cloud),
        len(sdf.mesh.faces),
        built,
        100 * on_surface,
        1e3 * elapsed,
    )
    assert sdf.mesh.is_watertight
    assert on_surface >= 0.9
    assert np.all(np.isfinite(result.values)) and np.all(np.isfinite(result.gradients))
    assert elapsed < 1.0  # about 30 ms on one loaded core
