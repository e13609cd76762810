"""The depth camera: intrinsics vs FOV, projection vs PyBullet's raster, metric depth, noise."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as p
import pytest

from stages.errors import InputError
from stages.geometry.pinhole import CameraIntrinsics
from stages.geometry.rigid import transform_points
from stages.sim.camera import (
    CameraConfig,
    DepthNoiseModel,
    default_camera_pose,
    depth_buffer_to_metric,
    incidence_angles,
    look_at,
    projection_matrix,
    render,
    surface_normals,
    view_matrix,
)


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def add_box(cid: int, half_extents, position, yaw: float = 0.0) -> int:
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half_extents), physicsClientId=cid)
    orn = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    return p.createMultiBody(0, shape, -1, list(position), orn, physicsClientId=cid)


def add_ground(cid: int, top_z: float = 0.0) -> int:
    """A 6 x 6 m slab whose top face is the plane z = top_z."""
    return add_box(cid, (3.0, 3.0, 0.01), (0.0, 0.0, top_z - 0.01))


def overhead(height: float, **kwargs) -> CameraConfig:
    """A camera ``height`` m above the origin looking straight down (image up = world +y)."""
    return CameraConfig(
        eye=(0.0, 0.0, height), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), **kwargs
    )


def test_intrinsics_reproduce_the_azure_kinect_nfov_field_of_view():
    intr = CameraConfig().intrinsics
    assert (intr.width, intr.height) == (640, 576)
    h, v = intr.fov_deg
    assert h == pytest.approx(75.0, abs=1e-9)
    assert v == pytest.approx(65.0, abs=1e-9)
    # recomputed from first principles, not through the property
    assert 2 * math.degrees(math.atan(640 / (2 * intr.fx))) == pytest.approx(75.0, abs=1e-9)
    assert 2 * math.degrees(math.atan(576 / (2 * intr.fy))) == pytest.approx(65.0, abs=1e-9)
    assert intr.fx == pytest.approx(417.03, abs=0.01)
    assert intr.fy == pytest.approx(452.07, abs=0.01)  # non-square pixels: both FOVs hold
    assert (intr.cx, intr.cy) == (319.5, 287.5)


@pytest.mark.parametrize("principal_point", [None, (300.0, 262.0)])
def test_projected_points_land_where_pybullet_draws_them(client, principal_point):
    """Small spheres all over the image: the centroid of each sphere's pixels in the
    segmentation mask is the intrinsics projection of its centre, to a fraction of a pixel."""
    intr = CameraConfig().intrinsics
    if principal_point is not None:
        intr = CameraIntrinsics(intr.width, intr.height, intr.fx, intr.fy, *principal_point)
    T = look_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    sphere = p.createCollisionShape(p.GEOM_SPHERE, radius=0.008, physicsClientId=client)
    rng = np.random.default_rng(7)
    centres, bodies = [], []
    for x in np.linspace(-0.6, 0.6, 5):
        for y in np.linspace(-0.45, 0.45, 4):
            c = np.array([x, y, 0.0]) + rng.uniform(-0.02, 0.02, 3)
            bodies.append(p.createMultiBody(0, sphere, -1, c.tolist(), physicsClientId=client))
            centres.append(c)
    _, _, _, _, seg = p.getCameraImage(
        intr.width,
        intr.height,
        viewMatrix=view_matrix(T),
        projectionMatrix=projection_matrix(intr),
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    seg = np.asarray(seg).reshape(intr.height, intr.width)
    expected = intr.project(transform_points(np.linalg.inv(T), np.array(centres)))
    errors = []
    for body, uv in zip(bodies, expected, strict=True):
        rows, cols = np.nonzero(seg == body)
        on_border = rows.min() == 0 or cols.min() == 0
        on_border |= rows.max() == intr.height - 1 or cols.max() == intr.width - 1
        if len(rows) < 20 or on_border:
            continue
        errors.append([cols.mean() - uv[0], rows.mean() - uv[1]])
    errors = np.array(errors)
    assert len(errors) >= 15  # spheres reach all corners of the image
    assert np.abs(errors).max() < 0.35  # pixels
    assert np.abs(errors.mean(axis=0)).max() < 0.1  # no systematic offset


@pytest.mark.parametrize("distance", [0.8, 1.0, 2.0])
def test_metric_depth_of_a_plane_facing_the_camera_is_exact(client, distance):
    add_ground(client)
    frame = render(client, overhead(distance, noise=False))
    valid = frame.depth > 0
    assert valid.all()  # the slab fills the view
    assert np.abs(frame.depth[valid] - distance).max() < 1e-3


def test_oblique_view_back_projects_onto_the_plane(client):
    """Looking at the plane z = 0.75 from 1.2 m at 45 deg: every back-projected pixel lies on it."""
    add_ground(client, top_z=0.75)
    frame = render(client, CameraConfig.looking_at((0.6, 0.0, 0.75), noise=False))
    pts = frame.intrinsics.backproject(frame.depth).reshape(-1, 3)[frame.depth.reshape(-1) > 0]
    world = transform_points(frame.T_world_camera, pts)
    assert len(world) > 0.95 * frame.depth.size
    assert np.abs(world[:, 2] - 0.75).max() < 1e-3


def test_depth_outside_the_operating_range_is_missing(client):
    add_ground(client)
    assert not render(client, overhead(0.45, noise=False)).depth.any()  # below 0.5 m
    assert not render(client, overhead(4.0, noise=False)).depth.any()  # beyond 3.86 m
    assert render(client, overhead(3.8, noise=False)).depth.all()


def test_depth_buffer_conversion_inverts_the_opengl_depth():
    near, far = 0.02, 6.0
    z = np.array([0.5, 1.0, 2.5, 3.86])
    d = (far + near) / (2 * (far - near)) - far * near / ((far - near) * z) + 0.5  # window depth
    assert np.allclose(depth_buffer_to_metric(d, near, far), z, rtol=1e-12)


@pytest.mark.parametrize("distance", [1.0, 2.5])
def test_noise_sigma_grows_with_range_as_configured(client, distance):
    model = DepthNoiseModel(sigma_base=0.0005, sigma_quad=0.0010, quantization=0.0)
    add_ground(client)
    clean = render(client, overhead(distance, noise=False))
    noisy = render(client, overhead(distance, noise_model=model, seed=3))
    both = (clean.depth > 0) & (noisy.depth > 0)
    assert both.mean() > 0.99  # facing the plane: nothing at grazing incidence
    err = (noisy.depth - clean.depth)[both].astype(float)
    expected = 0.0005 + 0.0010 * distance**2  # 1.5 mm at 1 m, 6.75 mm at 2.5 m
    assert err.std() == pytest.approx(expected, rel=0.03)
    assert abs(err.mean()) < 0.05 * expected


def test_default_noise_is_millimetre_level_at_one_metre_and_quantised(client):
    add_ground(client)
    clean = render(client, overhead(1.0, noise=False))
    noisy = render(client, overhead(1.0, seed=5))
    err = (noisy.depth - clean.depth)[noisy.depth > 0].astype(float)
    sigma = DepthNoiseModel().sigma(1.0)
    assert float(sigma) == pytest.approx(0.0015)
    assert err.std() == pytest.approx(math.sqrt(sigma**2 + 0.001**2 / 12), rel=0.03)
    mm = noisy.depth[noisy.depth > 0].astype(float) * 1000
    assert np.abs(mm - np.round(mm)).max() < 1e-3  # whole millimetres, like the SDK


def _plane_view(client: int, eye, target):
    """Clean and noisy frames of the plane z = 0, the analytic incidence (deg) of each pixel,
    and a mask of interior pixels that see the plane."""
    cfg = CameraConfig(eye=eye, target=target)
    clean = render(client, dataclasses.replace(cfg, noise=False))
    noisy = render(client, cfg)
    rays = clean.intrinsics.rays() @ clean.T_world_camera[:3, :3].T
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    exact = np.degrees(np.arccos(np.clip(-rays[..., 2], -1, 1)))  # angle between ray and up
    interior = clean.depth > 0
    interior[[0, -1], :] = interior[:, [0, -1]] = False
    return clean, noisy, exact, interior


def test_grazing_pixels_go_missing_and_incidence_is_estimated(client):
    add_ground(client)
    # steep view (1.0 m high, 45 deg down): incidence ~12-78 deg; grazing view (0.2 m high,
    # 6 deg down): up to 90 deg
    for eye, target, band in (
        ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), "low"),
        ((0.0, 0.0, 0.2), (2.0, 0.0, 0.0), "high"),
    ):
        clean, noisy, exact, interior = _plane_view(client, eye, target)
        theta = np.degrees(incidence_angles(clean.depth, clean.intrinsics))
        assert np.nanmax(np.abs(theta - exact)[interior]) < 0.5
        lost = (clean.depth > 0) & (noisy.depth == 0)
        if band == "low":
            # pixels within noise of the 0.5 m minimum range are left out
            sel = interior & (exact < 65) & (clean.depth > 0.52)
            assert sel.sum() > 10_000
            assert lost[sel].mean() < 0.01
        else:
            sel = interior & (exact > 85)
            assert sel.sum() > 1000
            assert lost[sel].mean() > 0.95


def test_edge_dropout_removes_rim_pixels_only_when_enabled(client):
    add_ground(client)
    box = add_box(client, (0.1, 0.1, 0.1), (0.0, 0.0, 0.1))
    clean = render(client, overhead(1.2, noise=False))
    off = render(client, overhead(1.2, seed=1))
    on = render(client, overhead(1.2, seed=1, noise_model=DepthNoiseModel(edge_dropout=1.0)))
    top = clean.segmentation == box
    rim = top & ~np.pad(
        top[1:-1, 1:-1] & top[2:, 1:-1] & top[:-2, 1:-1] & top[1:-1, 2:] & top[1:-1, :-2], 1
    )
    assert rim.sum() > 200
    assert (on.depth[rim] == 0).mean() > 0.95
    assert (off.depth[rim] == 0).mean() < 0.01
    inner = top & ~rim
    assert (on.depth[inner] == 0).mean() < 0.01


def test_noise_is_deterministic_given_the_seed(client):
    add_ground(client, top_z=0.75)
    add_box(client, (0.03, 0.03, 0.06), (0.6, 0.0, 0.81), yaw=0.3)
    cfg = CameraConfig.looking_at((0.6, 0.0, 0.75), seed=11)
    a, b = render(client, cfg), render(client, cfg)
    c = render(client, cfg, rng=np.random.default_rng(12))
    assert np.array_equal(a.depth, b.depth)
    assert not np.array_equal(a.depth, c.depth)
    assert a.depth.dtype == np.float32 and a.rgb.shape == (576, 640, 3)


def test_segmentation_and_rgb_show_the_object(client):
    ground = add_ground(client, top_z=0.75)
    box = add_box(client, (0.03, 0.03, 0.06), (0.6, 0.0, 0.81))
    frame = render(client, CameraConfig.looking_at((0.6, 0.0, 0.75), noise=False))
    assert {ground, box} <= set(np.unique(frame.segmentation)) <= {-1, ground, box}
    # the box is seen near the image centre: the camera looks at its base
    rows, cols = np.nonzero(frame.segmentation == box)
    assert abs(cols.mean() - 319.5) < 5 and 200 < rows.mean() < 290
    assert frame.rgb.dtype == np.uint8 and frame.rgb.shape == (576, 640, 3)


def test_default_pose_looks_down_at_the_target_from_across_the_table():
    target = np.array([0.6, 0.1, 0.75])
    T = default_camera_pose(target)
    eye, z_axis, y_axis = T[:3, 3], T[:3, 2], T[:3, 1]
    assert np.linalg.norm(eye - target) == pytest.approx(1.2)
    assert math.degrees(math.asin((eye - target)[2] / 1.2)) == pytest.approx(45.0)
    assert eye[0] > target[0] and eye[1] == pytest.approx(target[1])  # across the table (+x)
    assert np.allclose(z_axis, (target - eye) / 1.2)
    assert y_axis[2] < 0  # image rows run downwards in the world
    assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3)) and np.linalg.det(T[:3, :3]) > 0
    intr = CameraConfig().intrinsics
    assert np.allclose(
        intr.project(transform_points(np.linalg.inv(T), target[None])), [[intr.cx, intr.cy]]
    )


def test_config_without_pose_or_with_bad_values_is_rejected():
    with pytest.raises(InputError, match="pose missing"):
        CameraConfig().pose()
    with pytest.raises(InputError):
        CameraConfig(min_range=2.0, max_range=1.0)
    with pytest.raises(InputError):
        CameraConfig(T_world_camera=((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 2))).pose()
    with pytest.raises(InputError):
        CameraIntrinsics.from_fov(640, 576, 190.0, 65.0)


# ------------------------------------------- the noise model equals its whole-image formula


def reference_normals(depth, intr):
    """Surface normals by the straightforward whole-image formula (each pixel and its four
    neighbours as (H, W, 3) arrays), which the per-valid-pixel version must equal bit for bit."""
    pts = intr.backproject(depth)
    pts[np.asarray(depth) <= 0] = np.nan
    pad = np.pad(pts, ((1, 1), (1, 1), (0, 0)), constant_values=np.nan)
    centre = pad[1:-1, 1:-1]

    def tangent(forward, backward):
        d_fwd, d_bwd = forward - centre, centre - backward
        use_bwd = np.isnan(np.abs(d_fwd[..., 2])) | (np.abs(d_bwd[..., 2]) < np.abs(d_fwd[..., 2]))
        return np.where(use_bwd[..., None], d_bwd, d_fwd)

    n = np.cross(tangent(pad[1:-1, 2:], pad[1:-1, :-2]), tangent(pad[2:, 1:-1], pad[:-2, 1:-1]))
    with np.errstate(invalid="ignore", divide="ignore"):
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        flip = np.sum(n * centre, axis=-1) > 0
    n[flip] *= -1.0
    return n


def reference_noise(model: DepthNoiseModel, depth, intr, rng):
    """``DepthNoiseModel.apply`` as the whole-image formula of its docstring."""
    from stages.sim.camera import _discontinuities

    depth = np.asarray(depth, float)
    u_grazing, u_edge = rng.random(depth.shape), rng.random(depth.shape)
    gauss = rng.standard_normal(depth.shape)
    rays = intr.rays()
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", over="ignore"):
        cos = np.clip(-np.sum(reference_normals(depth, intr) * rays, axis=-1), -1.0, 1.0)
        theta = np.degrees(np.arccos(cos))
        if model.grazing_width_deg > 0:
            p_drop = 1.0 / (
                1.0 + np.exp(-(theta - model.grazing_angle_deg) / model.grazing_width_deg)
            )
        else:
            p_drop = (theta > model.grazing_angle_deg).astype(float)
    keep = (depth > 0) & (u_grazing >= np.where(np.isfinite(p_drop), p_drop, 0.0))
    if model.edge_dropout > 0:
        edge = _discontinuities(depth, model.edge_jump, model.edge_jump_per_metre)
        keep &= ~(edge & (u_edge < model.edge_dropout))
    noisy = depth + gauss * model.sigma(depth)
    if model.quantization > 0:
        noisy = np.round(noisy / model.quantization) * model.quantization
    return np.where(keep & (noisy > 0), noisy, 0.0).astype(np.float32)


def test_noise_and_normals_equal_the_whole_image_formula(client):
    add_ground(client, top_z=0.75)
    add_box(client, (0.03, 0.03, 0.06), (0.6, 0.0, 0.81), yaw=0.3)
    p.createMultiBody(
        0,
        p.createCollisionShape(p.GEOM_SPHERE, radius=0.04, physicsClientId=client),
        -1,
        [0.6, 0.12, 0.79],
        physicsClientId=client,
    )
    clean = render(client, CameraConfig.looking_at((0.6, 0.0, 0.75), noise=False))
    depth = clean.depth.astype(float)
    depth[:120] = 0.0  # a missing band (as the background beyond the range)
    depth[::7, ::5] = 0.0  # and scattered missing pixels, next to valid ones
    intr = clean.intrinsics
    assert 0.3 < (depth > 0).mean() < 0.9
    assert np.array_equal(
        surface_normals(depth, intr), reference_normals(depth, intr), equal_nan=True
    )
    for model in (
        DepthNoiseModel(),
        DepthNoiseModel(edge_dropout=0.5, grazing_width_deg=0.0, quantization=0.0),
    ):
        got = model.apply(depth, intr, np.random.default_rng(5))
        want = reference_noise(model, depth, intr, np.random.default_rng(5))
        assert np.array_equal(got, want)
        assert ((got == 0) & (depth > 0)).sum() > 100  # some pixels were dropped
