"""PointSDF network and its world-frame field: shapes, gradients, a tiny overfit, throughput."""

from __future__ import annotations

import copy
import logging
import time

import numpy as np
import pytest
import torch
import trimesh

from stages.errors import InputError
from stages.geometry.sdf import SignedDistance
from stages.models.pointsdf import PointSDF, PointSDFConfig, PointSDFField
from stages.models.sdf_labels import make_sdf_labels, sample_surface

log = logging.getLogger(__name__)

EXTENTS = np.array([0.06, 0.10, 0.16])  # m
T_WORLD_MESH = np.array(
    [[0.0, -1.0, 0.0, 0.50], [1.0, 0.0, 0.0, -0.10], [0.0, 0.0, 1.0, 0.08], [0.0, 0.0, 0.0, 1.0]]
)
OVERFIT_STEPS = 400
OVERFIT_CONFIG = PointSDFConfig(
    feature_dim=64, encoder_widths=(32, 64, 128), query_embed_dim=64, decoder_width=64
)
"""A small network so that the overfit takes seconds on one CPU thread."""


@pytest.fixture(scope="module", autouse=True)
def _one_thread():
    """One torch thread: the test machines are small and shared (module scope: before training)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def box_view(seed: int = 1):
    mesh = trimesh.creation.box(extents=EXTENTS)
    world = mesh.copy()
    world.apply_transform(T_WORLD_MESH)
    rng = np.random.default_rng(seed)
    points = sample_surface(world, 6000, rng)
    _, _, face = trimesh.proximity.closest_point(world, points)
    cloud = points[world.face_normals[face] @ np.array([1.0, 0.0, 0.3]) > 0.0][:800]
    return mesh, cloud


@pytest.fixture(scope="module")
def trained():
    """A PointSDF overfit on one box view; returns (model, cloud_world, labels, sign accuracy)."""
    torch.manual_seed(0)
    mesh, cloud = box_view()
    ex = make_sdf_labels(cloud, mesh, np.random.default_rng(3), T_world_mesh=T_WORLD_MESH)
    model = PointSDF(OVERFIT_CONFIG)
    clouds = torch.as_tensor(ex.cloud, dtype=torch.float32)[None]
    queries = torch.as_tensor(ex.queries, dtype=torch.float32)[None]
    labels = torch.as_tensor(ex.labels, dtype=torch.float32)[None]
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, OVERFIT_STEPS)
    t0 = time.perf_counter()
    for _ in range(OVERFIT_STEPS):
        opt.zero_grad()
        loss = torch.nn.functional.l1_loss(model(clouds, queries), labels)
        loss.backward()
        opt.step()
        schedule.step()
    model.eval()
    with torch.no_grad():
        pred = model(clouds, queries)[0].numpy()
    accuracy = float(np.mean(np.sign(pred) == np.sign(ex.labels)))
    log.info(
        "PointSDF overfit: %d steps in %.1f s, L1 %.4f, sign accuracy %.3f",
        OVERFIT_STEPS,
        time.perf_counter() - t0,
        float(loss.detach()),
        accuracy,
    )
    return model, cloud, ex, accuracy


def test_shapes_and_range():
    model = PointSDF()
    clouds = torch.randn(2, 1000, 3) * 0.3
    queries = torch.rand(2, 50, 3) - 0.5
    features = model.encode(clouds)
    assert features.shape == (2, 256)
    out = model.decode(features, queries)
    assert out.shape == (2, 50)
    assert torch.all(out.abs() < 1.0)
    torch.testing.assert_close(model(clouds, queries), out)
    # permutation invariant in the cloud, each query decoded independently
    perm = torch.randperm(1000)
    torch.testing.assert_close(model.encode(clouds[:, perm]), features)
    torch.testing.assert_close(model.decode(features, queries[:, :7]), out[:, :7])
    with pytest.raises(InputError):
        model.encode(torch.zeros(1000, 3))
    with pytest.raises(InputError):
        model.decode(features, torch.zeros(2, 5, 2))


def test_config_round_trip():
    cfg = PointSDFConfig(feature_dim=128, encoder_widths=(32, 64))
    assert PointSDFConfig.from_dict(cfg.to_dict()) == cfg
    assert PointSDF(cfg).encode(torch.zeros(1, 1000, 3)).shape == (1, 128)


def test_overfit_one_box(trained):
    _, _, _, accuracy = trained
    assert accuracy > 0.90


def test_field_is_signed_distance_in_metres(trained):
    model, cloud, ex, _ = trained
    field = PointSDFField(model, cloud)
    assert isinstance(field, SignedDistance)
    np.testing.assert_allclose(field.frame.centre, ex.centre)
    assert field.frame.scale == pytest.approx(ex.scale)
    # the field answers in metres what the network answers in labels
    q_world = ex.frame.to_world(ex.queries[:200])
    values = field.query(q_world).values
    with torch.no_grad():
        feat = model.encode(torch.as_tensor(field.cloud, dtype=torch.float32)[None])
        y = model.decode(feat, torch.as_tensor(ex.queries[:200], dtype=torch.float32)[None])[0]
    np.testing.assert_allclose(np.tanh(values * ex.scale), y.numpy(), atol=1e-5)
    # deep inside the box negative, well outside positive, sizes in metres
    centre = T_WORLD_MESH[:3, 3]
    far = centre + np.array([[0.25, 0.0, 0.0], [0.0, 0.0, 0.25]])
    v = field.query(np.vstack([centre, far])).values
    assert v[0] < -0.01 and np.all(v[1:] > 0.05)


def test_field_gradient_matches_finite_differences(trained):
    model, cloud, ex, _ = trained
    field = PointSDFField(copy.deepcopy(model).double(), cloud)
    rng = np.random.default_rng(5)
    points = ex.frame.to_world(rng.uniform(-0.5, 0.5, size=(30, 3)))
    grads = field.query(points).gradients
    h = 1e-6  # m
    fd = np.empty_like(grads)
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        fd[:, k] = (field.query(points + step).values - field.query(points - step).values) / (2 * h)
    np.testing.assert_allclose(grads, fd, atol=1e-4 * np.abs(fd).max() + 1e-6)
    assert np.median(np.linalg.norm(grads, axis=1)) > 0.1  # a trained field has real slopes


def test_field_rejects_bad_input(trained):
    model, cloud, _, _ = trained
    bad = cloud.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InputError):
        PointSDFField(model, bad)
    field = PointSDFField(model, cloud)
    with pytest.raises(InputError):
        field.query(np.full((2, 3), np.nan))
    with pytest.raises(InputError):
        field.query(np.zeros((4, 2)))


def test_default_sizes_answer_a_large_query(trained):
    """The deployed network sizes decode 20k points in blocks, finite values and gradients
    (speed is measured by ``make bench``, not here)."""
    model, cloud, ex, _ = trained
    full = PointSDF()  # default (deployed) sizes
    field = PointSDFField(full, cloud)
    points = ex.frame.to_world(np.random.default_rng(0).uniform(-0.6, 0.6, size=(20000, 3)))
    answer = field.query(points)
    assert answer.values.shape == (20000,) and answer.gradients.shape == (20000, 3)
    assert np.all(np.isfinite(answer.values)) and np.all(np.isfinite(answer.gradients))


@pytest.mark.parametrize("layers", [2, 3, 4, 5])
def test_fast_query_equals_autograd(trained, layers):
    """The folded-feature decoder with its hand-written backward pass gives autograd's values
    and gradients (float rounding), for any decoder depth (the skip input is split right),
    also far outside the training box where the tanh saturates and the clamp cuts the
    gradient."""
    model, cloud, ex, _ = trained
    if layers != OVERFIT_CONFIG.decoder_layers:
        torch.manual_seed(layers)
        config = PointSDFConfig(**{**OVERFIT_CONFIG.to_dict(), "decoder_layers": layers})
        model = PointSDF(PointSDFConfig.from_dict(config.to_dict())).eval()
    field = PointSDFField(model, cloud, chunk=700)
    # the reference in float64: float32's tanh rounds near +-1, which atanh amplifies
    reference = PointSDFField(copy.deepcopy(model).double(), cloud)
    rng = np.random.default_rng(4)
    points = ex.frame.to_world(rng.uniform(-0.8, 0.8, size=(3000, 3)))
    points = np.vstack([points, ex.frame.to_world(rng.uniform(-30.0, 30.0, size=(50, 3)))])
    fast, slow = field.query(points), reference.query_autograd(points)
    np.testing.assert_allclose(fast.values, slow.values, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(fast.gradients, slow.gradients, rtol=1e-3, atol=1e-4)


def test_outside_the_label_box_the_field_is_at_least_the_distance_to_the_box(trained):
    """The network is trained inside [-0.6, 0.6]^3 (normalised); beyond it, where its
    extrapolation may cross zero, the field returns no less than the distance to that box
    (exactly that where the network says the box's surface is inside the object)."""
    model, cloud, ex, _ = trained
    field = PointSDFField(model, cloud)
    # a network that extrapolates an "inside" everywhere: only the bound can answer outside
    inverted = copy.deepcopy(model)
    with torch.no_grad():
        last = [m for m in inverted.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.weight.zero_()
        last.bias.fill_(-3.0)  # tanh(-3): 5 cm inside, everywhere
    phantom = PointSDFField(inverted, cloud)
    q_norm = np.array([[0.9, 0.0, 0.0], [0.0, -1.1, 0.7], [0.7, 0.7, 0.7], [0.1, 0.2, -0.3]])
    points = ex.frame.to_world(q_norm)
    outside = np.maximum(np.abs(q_norm) - 0.6, 0.0)
    d_box = np.linalg.norm(outside, axis=1) / ex.scale  # m
    for f in (phantom, field):
        for got in (f.query(points), f.query_autograd(points)):
            assert np.all(got.values[:3] >= d_box[:3] - 1e-6)  # float32 queries
    got = phantom.query(points)
    np.testing.assert_allclose(got.values[:3], d_box[:3], rtol=1e-5)
    want = np.sign(q_norm[:3]) * outside[:3] / np.linalg.norm(outside[:3], axis=1)[:, None]
    np.testing.assert_allclose(got.gradients[:3], want, atol=1e-5)  # away from the box
    assert got.values[3] < -0.01  # inside the box the network answers as trained
    np.testing.assert_allclose(
        phantom.query_autograd(points).values, got.values, rtol=1e-4, atol=1e-7
    )


def test_outside_the_label_box_the_field_is_answered_from_the_box_surface(trained):
    """Beyond the label box the field is sqrt(|x - y|^2 + max(SDF(y), 0)^2) with y the
    projection of x on the box: equal to the network at the box's faces, rising along every
    ray out of the box (no phantom minimum beside it), with the derivative of that value."""
    model, cloud, ex, _ = trained
    field = PointSDFField(model, cloud)
    rng = np.random.default_rng(7)
    directions = rng.normal(size=(40, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    # rays from the centre, sampled from inside the box to three times its half-width out
    t = np.linspace(0.3, 1.8, 61)
    q_norm = (t[None, :, None] * directions[:, None, :]).reshape(-1, 3)
    values = field.query(ex.frame.to_world(q_norm)).values.reshape(40, 61) * ex.scale
    outside = np.any(np.abs(q_norm) > 0.6, axis=1).reshape(40, 61)
    for ray, out in zip(values, outside, strict=True):
        beyond = ray[np.argmax(out) - 1 :]  # from the last point inside the box outward
        assert np.all(np.diff(beyond) > 0.0)
    # the value outside is the bound from the projection
    x = q_norm[outside.reshape(-1)][:50]
    y = np.clip(x, -0.6, 0.6)
    at_face = field.query(ex.frame.to_world(y)).values * ex.scale
    want = np.sqrt(np.sum((x - y) ** 2, axis=1) + np.maximum(at_face, 0.0) ** 2)
    got = field.query(ex.frame.to_world(x))
    np.testing.assert_allclose(got.values * ex.scale, want, rtol=1e-5, atol=1e-7)
    # continuous across a face, and the gradient is the value's derivative (central differences)
    face = np.array([[0.6, 0.1, -0.2]])
    inner, outer = (
        field.query(ex.frame.to_world(face - [[1e-6, 0, 0]])),
        field.query(ex.frame.to_world(face + [[1e-6, 0, 0]])),
    )
    assert abs(inner.values[0] - outer.values[0]) < 1e-5
    h = 1e-4  # normalised
    for point in x[:5]:
        numeric = [
            (
                field.query(ex.frame.to_world(point + h * e)).values[0]
                - field.query(ex.frame.to_world(point - h * e)).values[0]
            )
            * ex.scale
            / (2 * h)
            for e in np.eye(3)
        ]
        analytic = field.query(ex.frame.to_world(point[None])).gradients[0]
        np.testing.assert_allclose(analytic, numeric, atol=2e-2)
