"""The hand's sphere model against PyBullet (the oracle), finite differences and brute force.

Flag agreement is measured per checked link pair over *decisive* cases, those where Bullet's
distance d_b (GJK/EPA, capped at the 2 cm query radius) lies outside +-1 mm: the model flags a
collision when its clearance d_m < 0, Bullet when d_b < 0. A *false free* is d_b < -1 mm with
d_m > 0 (a penetration deeper than a millimetre that the model calls free); there must be none.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
import torch
import trimesh

from stages.errors import InputError
from stages.geometry.sdf import DistanceQuery, MeshSDF
from stages.resources import data_path
from stages.robot.description import HAND_URDF, PALM_LINK
from stages.robot.hand_spheres import (
    BULLET_MARGIN,
    COVER_TOLERANCE,
    PROTRUSION,
    PRUNE_DISTANCE,
    PRUNE_SAFETY,
    SEED,
    HandSpheres,
    collision_digest,
    fit_link,
    hand_primitives,
    load_sphere_model,
    sample_joints,
)
from stages.robot.self_collision import HandSelfCollision

BAND = 1e-3  # m; Bullet distances within +-BAND are not decisive
VALIDATION_SEED = 2024  # independent of the pruning samples (SEED)


@pytest.fixture(scope="module")
def spheres() -> HandSpheres:
    return HandSpheres()


class BulletPairs:
    """Bullet's per-pair GJK/EPA distances (:meth:`HandSelfCollision.pair_distances`) in the
    sphere model's pair order."""

    def __init__(self, pairs):
        self.checker = HandSelfCollision(cull=False)
        names = self.checker.link_names
        assert [(names[a], names[b]) for a, b in self.checker.pairs] == [tuple(x) for x in pairs]

    def distances(self, Q: np.ndarray) -> np.ndarray:
        """(N, P) m signed distances of every pair, capped at QUERY_DISTANCE."""
        return np.stack([self.checker.pair_distances(q) for q in Q])

    def close(self):
        self.checker.close()


@pytest.fixture(scope="module")
def bullet(spheres):
    pairs = BulletPairs(spheres.pairs)
    yield pairs
    pairs.close()


def _samples(spheres: HandSpheres, n: int, seed: int) -> np.ndarray:
    lower, upper = spheres.kinematics.lower.numpy(), spheres.kinematics.upper.numpy()
    return sample_joints(n, np.random.default_rng(seed), lower, upper)


def _model_clearances(spheres: HandSpheres, Q: np.ndarray, chunk: int = 500) -> np.ndarray:
    with torch.no_grad():
        return np.concatenate(
            [
                spheres.self_collision(
                    torch.as_tensor(Q[i : i + chunk]), jacobians=False
                ).pair_clearance.numpy()
                for i in range(0, len(Q), chunk)
            ]
        )


def flag_statistics(d_bullet: np.ndarray, d_model: np.ndarray) -> dict:
    """Agreement numbers of model clearances (N, P) against Bullet distances (N, P), m."""
    decisive = np.abs(d_bullet) > BAND
    agree = (d_bullet < 0) == (d_model < 0)
    per_pair = (agree & decisive).sum(0) / np.maximum(decisive.sum(0), 1)
    false_free = (d_bullet < -BAND) & (d_model > 0)
    false_collision = (d_bullet > BAND) & (d_model < 0)
    near = decisive & (np.abs(d_bullet) < 0.005)
    apart = (d_bullet > BAND) & (d_bullet < PRUNE_DISTANCE - 0.005)
    error = (d_model - d_bullet)[apart]
    return {
        "configs": len(d_bullet),
        "colliding_configs": int((d_bullet < -BAND).any(1).sum()),
        "colliding_cases": int((d_bullet < -BAND).sum()),
        "agreement_min_pair": float(per_pair.min()),
        "agreement_overall": float((agree & decisive).sum() / decisive.sum()),
        "agreement_near": float((agree & near).sum() / near.sum()),
        "false_free": int(false_free.sum()),
        "worst_false_free_depth": float(-d_bullet[false_free].min()) if false_free.any() else 0.0,
        "false_collisions": int(false_collision.sum()),
        "worst_false_collision_distance": float(d_bullet[false_collision].max())
        if false_collision.any()
        else 0.0,
        "error_apart": (float(error.min()), float(error.max())),
        "pruning_misses": int(
            ((d_bullet < PRUNE_DISTANCE - 0.002) & (d_model >= PRUNE_DISTANCE)).sum()
        ),
    }


def _check_statistics(stats: dict, min_pair_agreement: float) -> None:
    assert stats["false_free"] == 0
    assert stats["agreement_min_pair"] >= min_pair_agreement
    assert stats["agreement_overall"] >= 0.995
    assert stats["pruning_misses"] == 0
    # apart, the model sits within [d - PROTRUSION, d + COVER_TOLERANCE] of Bullet's distance
    # (+ Bullet's 32-gon cylinders and GJK tolerance)
    low, high = stats["error_apart"]
    assert low >= -PROTRUSION - 2e-4 and high <= COVER_TOLERANCE + 2e-4


# ------------------------------------------------------------------------------------------
# the data file and the fit


def test_data_file_is_up_to_date(spheres):
    params = spheres.model.parameters
    assert params["urdf_collision_sha256"] == collision_digest()
    assert params["protrusion"] == PROTRUSION and params["cover_tolerance"] == COVER_TOLERANCE
    assert params["bullet_margin"] == BULLET_MARGIN and params["seed"] == SEED
    assert params["prune_distance"] == PRUNE_DISTANCE and params["prune_safety"] == PRUNE_SAFETY
    with HandSelfCollision() as checker:
        names = tuple((checker.link_names[a], checker.link_names[b]) for a, b in checker.pairs)
    assert spheres.pairs == names
    assert len(spheres.pairs) == 189


@pytest.mark.parametrize("link", ["index_biotac_skin", "thumb_link_1"])
def test_fit_is_deterministic_and_matches_the_file(spheres, link):
    centres, radii = fit_link([p for p in hand_primitives() if p.link == link])
    mine = np.array([name == link for name in spheres.links])
    np.testing.assert_allclose(np.round(centres, 7), spheres.model.centres[mine], atol=1e-9)
    np.testing.assert_allclose(np.round(radii, 7), spheres.model.radii[mine], atol=1e-9)


def _surface_points(prim, level: float, n: int, rng) -> np.ndarray:
    """``n`` random points (link frame) on ``prim.sdf == level``, by projection."""
    lower, upper = prim.bounds()
    points = rng.uniform(lower - 0.003, upper + 0.003, size=(n, 3))
    h = 1e-7
    for _ in range(4):
        grad = np.stack(
            [(prim.sdf(points + h * e) - prim.sdf(points - h * e)) / (2 * h) for e in np.eye(3)],
            axis=1,
        )
        grad /= np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
        points = points - (prim.sdf(points) - level)[:, None] * grad
    return points[np.abs(prim.sdf(points) - level) < 1e-9]


def test_spheres_cover_the_shrunk_links_and_stay_inside_the_grown_ones(spheres):
    rng = np.random.default_rng(0)
    prims = hand_primitives()
    model = spheres.model
    worst_gap = 0.0
    for link in dict.fromkeys(prim.link for prim in prims):
        mine = [prim for prim in prims if prim.link == link]
        c = model.centres[[name == link for name in model.links]]
        r = model.radii[[name == link for name in model.links]]
        depth = -np.min([prim.sdf(c) for prim in mine], axis=0)
        assert np.all(r <= depth + PROTRUSION + 1e-6), link  # inside the link grown by it
        for prim in mine:
            points = _surface_points(prim, -COVER_TOLERANCE, 4000, rng)
            inside_other = np.min([q.sdf(points) for q in mine], axis=0) < -COVER_TOLERANCE - 1e-4
            points = points[~inside_other]
            gap = (np.linalg.norm(points[:, None] - c[None], axis=2) - r[None]).min(1)
            worst_gap = max(worst_gap, float(gap.max()))
    # the fit covers 1 mm-spaced targets with 0.2 mm to spare; holes remain only at the
    # 0.4 mm-radius rounded box edges, and they are shallow
    assert worst_gap < 1.5e-4


def test_primitives_are_bullets_geometry():
    """A probe sphere's Bullet distance to each link matches the primitives' signed distance."""
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(
            str(data_path("robots", HAND_URDF)), useFixedBase=True, physicsClientId=client
        )
        n = p.getNumJoints(body, physicsClientId=client)
        index = {PALM_LINK: -1} | {
            p.getJointInfo(body, i, physicsClientId=client)[12].decode(): i for i in range(n)
        }
        radius = 5e-4
        probe_shape = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=client)
        probe = p.createMultiBody(0, probe_shape, physicsClientId=client)
        kin = HandSpheres().kinematics
        poses = {k: v[0].numpy() for k, v in kin.link_poses(torch.zeros(1, 16)).items()}
        poses[PALM_LINK] = np.eye(4)
        prims = hand_primitives()
        rng = np.random.default_rng(1)
        errors = []
        for link in dict.fromkeys(q.link for q in prims):
            mine = [q for q in prims if q.link == link]
            lower = np.min([q.bounds()[0] for q in mine], axis=0) - 0.004
            upper = np.max([q.bounds()[1] for q in mine], axis=0) + 0.004
            points = rng.uniform(lower, upper, size=(60, 3))
            expected = np.min([q.sdf(points) for q in mine], axis=0)
            points, expected = points[expected > 2e-4], expected[expected > 2e-4]
            T = poses[link]
            for point, d in zip(points @ T[:3, :3].T + T[:3, 3], expected, strict=True):
                p.resetBasePositionAndOrientation(
                    probe, point, [0, 0, 0, 1], physicsClientId=client
                )
                found = p.getClosestPoints(
                    body, probe, 0.05, linkIndexA=index[link], physicsClientId=client
                )
                errors.append(min(pt[8] for pt in found) + radius - d)
        errors = np.abs(errors)
        assert len(errors) > 500
        assert errors.max() < 1e-4  # m; Bullet builds cylinders as 32-gons (<= 0.05 mm inside)
    finally:
        p.disconnect(client)


def test_sphere_centres_are_link_points(spheres):
    """Finger sphere centres are HandKinematics link points; palm spheres stay put."""
    q = torch.as_tensor(_samples(spheres, 5, 1))
    centres = spheres.sphere_centres(q)
    palm = np.array([name == PALM_LINK for name in spheres.links])
    fingers = spheres.kinematics.point_set(
        [n for n in spheres.links if n != PALM_LINK], spheres.model.centres[~palm]
    )
    expected = spheres.kinematics.link_points(q, fingers, jacobians=False).points
    torch.testing.assert_close(centres[:, ~palm], expected, atol=1e-12, rtol=0)
    palm_centres = torch.as_tensor(spheres.model.centres[palm]).expand(len(q), -1, -1)
    torch.testing.assert_close(centres[:, palm], palm_centres, atol=0, rtol=0)


# ------------------------------------------------------------------------------------------
# self-collision against Bullet


def test_self_collision_agrees_with_bullet_on_300_configurations(spheres, bullet):
    Q = _samples(spheres, 300, VALIDATION_SEED)
    stats = flag_statistics(bullet.distances(Q), _model_clearances(spheres, Q))
    assert stats["colliding_configs"] > 150  # the biased sampler makes collisions common
    # ~300 decisive cases per pair: one disagreement is 0.3 %; the 99 % per pair is the slow test's
    _check_statistics(stats, min_pair_agreement=0.98)


@pytest.mark.slow
def test_self_collision_agrees_with_bullet_on_10000_configurations(spheres, bullet):
    Q = _samples(spheres, 10_000, VALIDATION_SEED + 1)
    stats = flag_statistics(bullet.distances(Q), _model_clearances(spheres, Q))
    print("\nsphere model vs Bullet:", stats)
    assert stats["colliding_configs"] > 5000
    _check_statistics(stats, min_pair_agreement=0.99)


def test_known_collisions_and_the_open_hand(spheres):
    from stages.robot.joints import HAND_OPEN

    result = spheres.self_collision(HAND_OPEN)
    assert not result.in_collision[0] and result.n_links[0] == 0
    assert result.min_clearance[0] > 0.004
    crossed = HAND_OPEN.copy()
    crossed[[0, 1, 4, 5]] = [-0.5, 1.0, 0.5, 1.0]  # index and middle fingers cross
    result = spheres.self_collision(crossed)
    k = spheres.pairs.index(("index_link_2", "middle_link_2"))
    assert result.colliding[0, k] and result.n_links[0] >= 2
    assert result.pair_clearance[0, k] < -1e-3


def test_culled_evaluation_equals_all_tests(spheres):
    """Cluster culling skips only tests that cannot come within the query distance."""
    q = torch.as_tensor(_samples(spheres, 200, 5))
    with torch.no_grad():
        values = spheres._test_values(spheres._bodies(q))
        P = len(spheres.pairs)
        dense = torch.full((len(q), P), PRUNE_DISTANCE, dtype=values.dtype).scatter_reduce(
            1, spheres._t_pair.expand(len(q), -1), values, reduce="amin"
        )
        culled = spheres.self_collision(q, jacobians=False).pair_clearance
        assert torch.equal(dense, culled)
        small = spheres.self_collision(q, jacobians=False, max_distance=0.005).pair_clearance
        assert torch.equal(small, dense.clamp(max=0.005))


# ------------------------------------------------------------------------------------------
# gradients


def test_self_collision_jacobians_match_finite_differences_and_autograd(spheres):
    q = torch.as_tensor(_samples(spheres, 12, 9))
    result = spheres.self_collision(q)
    active = torch.nonzero(result.pair_clearance < PRUNE_DISTANCE).tolist()
    assert len(active) > 100
    h = 1e-6
    eye = torch.eye(16, dtype=q.dtype) * h
    errors = []
    for b in range(len(q)):
        plus = spheres.self_collision(q[b] + eye, jacobians=False).pair_clearance
        minus = spheres.self_collision(q[b] - eye, jacobians=False).pair_clearance
        fd = ((plus - minus) / (2 * h)).T  # (P, 16)
        rows = [k for bb, k in active if bb == b]
        errors.append((fd[rows] - result.pair_jacobians[b, rows]).abs().max())
    assert max(errors) < 1e-6  # m/rad
    # autograd through the values gives the same rows
    q_grad = q.clone().requires_grad_(True)
    values = spheres.self_collision(q_grad, jacobians=False)
    (g,) = torch.autograd.grad(values.min_clearance.sum(), q_grad)
    torch.testing.assert_close(g, result.min_jacobian, atol=1e-7, rtol=0)
    capped = result.pair_clearance >= PRUNE_DISTANCE
    assert torch.all(result.pair_jacobians[capped] == 0)


# ------------------------------------------------------------------------------------------
# environment: table plane and SDF, against brute-force sampled primitives


def _random_pose(rng) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    T[:3, 3] = [0.5, 0.0, 0.15]
    return T


@pytest.fixture(scope="module")
def surface_samples():
    """Points (N, 3) on every primitive's surface (link frame) and their link names."""
    rng = np.random.default_rng(3)
    points, links = [], []
    for prim in hand_primitives():
        pts = _surface_points(prim, 0.0, 6000, rng)
        points.append(pts)
        links += [prim.link] * len(pts)
    return np.concatenate(points), links


def _world_surface(spheres, surface_samples, q, T_world_palm) -> np.ndarray:
    points, links = surface_samples
    poses = {k: v[0].numpy() for k, v in spheres.kinematics.link_poses(q[None]).items()}
    poses[PALM_LINK] = np.eye(4)
    out = np.empty_like(points)
    for link in dict.fromkeys(links):
        mine = np.array([name == link for name in links])
        T = T_world_palm @ poses[link]
        out[mine] = points[mine] @ T[:3, :3].T + T[:3, 3]
    return out


def test_plane_clearance_against_sampled_primitives(spheres, surface_samples):
    rng = np.random.default_rng(4)
    Q = torch.as_tensor(_samples(spheres, 8, 11))
    for q in Q:
        T = _random_pose(rng)
        height = float(rng.uniform(0.0, 0.12))
        lowest = _world_surface(spheres, surface_samples, q, T)[:, 2].min() - height
        result = spheres.plane_clearance(q, T, height)
        value = float(result.values[0])
        # the spheres lie within the grown primitives and cover the shrunk ones; sampling the
        # surface overestimates its lowest point by a little
        assert lowest - PROTRUSION - 1e-6 <= value <= lowest + COVER_TOLERANCE + 2e-4
        q_grad = q.clone().requires_grad_(True)
        (g,) = torch.autograd.grad(spheres.plane_clearance(q_grad, T, height).values.sum(), q_grad)
        torch.testing.assert_close(g, result.jacobians[0], atol=1e-7, rtol=0)
    # batched poses, and finite differences
    T = torch.as_tensor(np.stack([_random_pose(rng) for _ in Q]))
    result = spheres.plane_clearance(Q, T, 0.02)
    h = 1e-6
    for j in range(16):
        e = torch.zeros(16, dtype=Q.dtype)
        e[j] = h
        fd = (
            spheres.plane_clearance(Q + e, T, 0.02).values
            - spheres.plane_clearance(Q - e, T, 0.02).values
        ) / (2 * h)
        torch.testing.assert_close(fd, result.jacobians[:, j], atol=1e-6, rtol=0)


class BallSDF:
    """Exact signed distance of a ball (world frame), for finite differences."""

    def __init__(self, centre, radius):
        self.centre, self.radius = np.asarray(centre, float), float(radius)

    def query(self, points):
        d = points - self.centre
        norm = np.linalg.norm(d, axis=1)
        return DistanceQuery(norm - self.radius, d / norm[:, None])


def test_sdf_clearance_against_sampled_primitives(spheres, surface_samples):
    rng = np.random.default_rng(6)
    T = np.eye(4)
    Q = torch.as_tensor(_samples(spheres, 6, 12))
    box = trimesh.creation.box(extents=(0.05, 0.07, 0.09))
    for q in Q:
        surface = _world_surface(spheres, surface_samples, q, T)
        # an object beside the fingers at a random offset: apart or penetrating
        T_box = np.eye(4)
        T_box[:3, 3] = surface.mean(0) + rng.normal(scale=0.03, size=3)
        sdf = MeshSDF(box, T_box)
        true = sdf.query(surface).values.min()
        value = float(spheres.sdf_clearance(q, T, sdf, jacobians=False).values[0])
        if true > 0:
            assert true - PROTRUSION - 1e-6 <= value <= true + COVER_TOLERANCE + 2e-4
        elif true < -COVER_TOLERANCE:
            assert value < 0
    # gradients: an exact ball SDF, finite differences and autograd
    sdf = BallSDF([0.08, 0.0, 0.12], 0.03)
    result = spheres.sdf_clearance(Q, T, sdf)
    q_grad = Q.clone().requires_grad_(True)
    (g,) = torch.autograd.grad(spheres.sdf_clearance(q_grad, T, sdf).values.sum(), q_grad)
    torch.testing.assert_close(g, result.jacobians, atol=1e-7, rtol=0)
    h = 1e-6
    for j in range(16):
        e = torch.zeros(16, dtype=Q.dtype)
        e[j] = h
        fd = (
            spheres.sdf_clearance(Q + e, T, sdf).values
            - spheres.sdf_clearance(Q - e, T, sdf).values
        ) / (2 * h)
        torch.testing.assert_close(fd, result.jacobians[:, j], atol=1e-6, rtol=0)


# ------------------------------------------------------------------------------------------
# inputs


def test_bad_inputs_raise(spheres):
    with pytest.raises(InputError):
        spheres.self_collision(torch.zeros(3, 15))
    with pytest.raises(InputError):
        spheres.self_collision(torch.zeros(16), max_distance=2 * PRUNE_DISTANCE)
    with pytest.raises(InputError):
        spheres.plane_clearance(torch.zeros(2, 16), torch.eye(4).expand(3, 4, 4))


def test_model_loads_from_a_path(tmp_path, spheres):
    path = tmp_path / "spheres.json"
    path.write_text(spheres.model.to_json())
    model = load_sphere_model(path)
    assert model.links == spheres.model.links and model.tests == spheres.model.tests
    np.testing.assert_array_equal(model.centres, spheres.model.centres)
