"""Keeping the distal links off SDF^ in Eq. 5 (``ContactOptions.link_clearance``): the sampled
points and their clearances, the constraint's Jacobian against finite differences, the dual
step that solves its many redundant rows, top grasps
of a low box and a low cylinder whose unconstrained solutions put a distal link into the
object, starts already inside, and the option's mapping in ``plan-contact``.

The grasps are heuristic top preshapes (:mod:`stages.planning.heuristic_preshape`, palm 6 cm
above the top face) on objects standing on z = 0; the fine check samples the same shapes at
2 mm, far finer than the constraint points (5 mm on the boxes, 2.5 mm on the skin).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import trimesh

from stages.geometry.sdf import MeshSDF
from stages.plan_contact import PlanContactConfig
from stages.planning.contact import ContactOptions, ContactStatus
from stages.planning.contact_objective import (
    EDGE_SPACING,
    LINK_CLEARANCE,
    LINK_POINT_SPACING,
    PAD_RADIUS,
    SKIN_CLEARANCE,
    ContactObjective,
    LinkClearance,
    distal_link_points,
)
from stages.planning.heuristic_preshape import HeuristicConfig, sample_preshape
from stages.planning.least_squares import gauss_newton_step, least_distance_step
from stages.robot.description import FINGERS

TOP = HeuristicConfig(top_probability=1.0)
ALPHA_ZERO = ContactOptions(alpha="zero", link_clearance=True)
PAPER = ContactOptions(alpha="zero", link_clearance=False)


def _standing(mesh: trimesh.Trimesh, height: float) -> tuple[MeshSDF, np.ndarray]:
    """The SDF of ``mesh`` standing on z = 0 at (0.6, 0) and its box pose (4, 4)."""
    T = np.eye(4)
    T[:3, 3] = [0.6, 0.0, height / 2]
    return MeshSDF(mesh, T), T


LOW_OBJECTS = {
    "box_10x7x4": (lambda: trimesh.creation.box((0.10, 0.07, 0.04)), (0.10, 0.07, 0.04)),
    "cylinder_d70_h50": (
        lambda: trimesh.creation.cylinder(radius=0.035, height=0.05, sections=64),
        (0.07, 0.07, 0.05),
    ),
}


@pytest.fixture(scope="module")
def fine(kinematics):
    """The constrained shapes sampled at 2 mm (the skin's pad left out, as in the solver)."""
    return distal_link_points(kinematics, 0.0, 0.0, PAD_RADIUS, 2e-3)[0]


def _depth_per_finger(kinematics, points, q, T_world_palm, sdf) -> np.ndarray:
    """Smallest SDF (4,) m per finger over ``points`` at hand joints ``q``."""
    at = kinematics.link_points(torch.as_tensor(q)[None], points, jacobians=False)
    world = at.points[0].numpy() @ T_world_palm[:3, :3].T + T_world_palm[:3, 3]
    values = sdf.query(world).values
    finger = points.finger.numpy()
    return np.array([values[finger == f].min() for f in range(4)])


# --------------------------------------------------------------------------------------------
# the points


def test_points_sample_every_distal_shape_except_the_pad(kinematics):
    points, clearance = distal_link_points(kinematics)
    names = np.asarray(points.names)
    for finger in FINGERS:
        for link in ("link_2", "link_3"):
            assert np.sum(names == f"{finger}_{link}") >= 100
    assert set(np.unique(clearance)) == {LINK_CLEARANCE, SKIN_CLEARANCE}
    # no constrained point within the pad radius of its fingertip point phi_p
    pads = kinematics.point_set([f"{f}_biotac_surface" for f in FINGERS], np.zeros((4, 3)))
    local, finger = points.local.numpy(), points.finger.numpy()
    distance = np.linalg.norm(local - pads.local.numpy()[finger], axis=1)
    assert distance.min() >= PAD_RADIUS
    # every point of a box face is near a constraint point (spacing <= 2.5 x clearance)
    dense = distal_link_points(kinematics, 0.0, 0.0, PAD_RADIUS, 1e-3)[0]
    spacing = min(LINK_POINT_SPACING, EDGE_SPACING * LINK_CLEARANCE)
    for link in ("index_link_2", "thumb_link_2"):
        mine = local[names == link]
        other = dense.local.numpy()[np.asarray(dense.names) == link]
        nearest = np.linalg.norm(other[:, None] - mine[None], axis=2).min(axis=1)
        assert nearest.max() <= spacing / math.sqrt(2) + 1e-9


def test_constraint_jacobian_matches_finite_differences(kinematics):
    """Rows G = dg/dq of the linearised constraint against central differences of g."""
    sdf, T_box = _standing(LOW_OBJECTS["cylinder_d70_h50"][0](), 0.05)
    start = sample_preshape(T_box, np.array([0.07, 0.07, 0.05]), np.random.default_rng(3), TOP)
    objective = ContactObjective(kinematics, sdf, start.T_world_palm)
    links = LinkClearance(objective, *distal_link_points(kinematics))
    q = start.q_hand + np.repeat([0.0, 0.3, 0.3, 0.2], 4)  # fingers curled towards the top
    index, G, b = links.rows(links.state(q, near=0.05), 0.05, 40, 2e-4)
    assert len(index) > 40 and G.shape == (len(index), 16) and np.all(b <= 0)
    h = 1e-6
    fd = np.zeros_like(G)
    for j in range(16):
        dq = np.zeros(16)
        dq[j] = h
        fd[:, j] = (links.values(q + dq)[index] - links.values(q - dq)[index]) / (2 * h)
    assert np.abs(G - fd).max() < 1e-6
    # each row moves with its own finger's joints only
    for row, k in zip(G, index, strict=True):
        f = links.finger[k]
        assert np.all(np.delete(row, np.s_[4 * f : 4 * f + 4]) == 0)


def test_least_distance_step_solves_redundant_constraint_sets():
    """The dual step (NNLS on the least-distance program) against the KKT conditions on
    problems with many linearly dependent rows (like hundreds of points on four-joint
    fingers), and None where the rows admit no step."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        n, k = 8, int(rng.integers(5, 60))
        J, r = rng.normal(size=(12, n)), rng.normal(size=12)
        base = rng.normal(size=(3, n))
        A = base[rng.integers(0, 3, k)] * rng.uniform(0.5, 2.0, (k, 1))
        b = np.where(rng.uniform(size=k) < 0.3, 0.3, -rng.uniform(0, 0.1, k))
        H = J.T @ J + 1e-3 * np.diag(np.diag(J.T @ J))
        x = least_distance_step(H, J.T @ r, A, b)
        if x is None:
            continue
        slack = A @ x - b
        assert slack.min() > -1e-9
        # stationarity with multipliers >= 0 on the active rows only
        active = slack < 1e-7
        mu, *_ = np.linalg.lstsq(A[active].T, H @ x + J.T @ r, rcond=None)
        assert np.abs(A[active].T @ mu - (H @ x + J.T @ r)).max() < 1e-6
        step = gauss_newton_step(J, r, 1e-3, None, (A, b), scaled=True, method="dual")
        np.testing.assert_allclose(step, x, atol=1e-12)
    # x >= 1 and -x >= 0 together: no step
    H = np.eye(2)
    assert (
        least_distance_step(H, np.zeros(2), np.array([[1.0, 0], [-1.0, 0]]), np.array([1.0, 0]))
        is None
    )


# --------------------------------------------------------------------------------------------
# solving


@pytest.mark.parametrize(("name", "seed"), [("box_10x7x4", 0), ("cylinder_d70_h50", 1)])
def test_top_grasp_keeps_the_distal_links_out(kinematics, solver, checker, fine, name, seed):
    """Unconstrained (the paper), a distal link ends more than 2 mm inside the object; with the
    constraints no point of the finely sampled shapes is inside, every link point keeps its
    clearance, and all four fingertip points still reach the surface within 2 mm."""
    make, size = LOW_OBJECTS[name]
    sdf, T_box = _standing(make(), size[2])
    start = sample_preshape(T_box, np.array(size), np.random.default_rng(seed), TOP)
    paper = solver.solve(start.q_hand, start.T_world_palm, sdf, PAPER)
    assert paper.status is ContactStatus.CONVERGED and math.isnan(paper.link_gap)
    depth = _depth_per_finger(kinematics, fine, paper.q, start.T_world_palm, sdf)
    assert depth.min() < -2e-3
    result = solver.solve(start.q_hand, start.T_world_palm, sdf, ALPHA_ZERO)
    assert result.status is ContactStatus.CONVERGED
    assert np.abs(result.sdf_at_fingertips).max() < 2e-3
    assert result.link_gap >= 0.0
    depth = _depth_per_finger(kinematics, fine, result.q, start.T_world_palm, sdf)
    assert depth.min() >= 0.0
    lower, upper = solver.joint_limits
    assert np.all(result.q >= lower) and np.all(result.q <= upper) and checker.check(result.q).free


def test_paper_alpha_schedule_keeps_the_links_out_too(kinematics, solver, fine):
    make, size = LOW_OBJECTS["box_10x7x4"]
    sdf, T_box = _standing(make(), size[2])
    start = sample_preshape(T_box, np.array(size), np.random.default_rng(1), TOP)
    result = solver.solve(
        start.q_hand, start.T_world_palm, sdf, ContactOptions(link_clearance=True)
    )  # alpha = 1/j^2
    assert np.abs(result.sdf_at_fingertips).max() < 2e-3 and result.link_gap >= 0.0
    assert _depth_per_finger(kinematics, fine, result.q, start.T_world_palm, sdf).min() >= 0.0
    hist = result.objective_history
    assert np.all(np.diff(hist) <= 1e-12 * hist[0])


def test_fingers_that_start_inside_are_left_to_eq5(kinematics, solver):
    """A preshape whose middle and ring links are already in the box: those two fingers are
    not held (they could not be kept off what they are in) and close as in the paper; the
    others keep their clearance."""
    make, size = LOW_OBJECTS["box_10x7x4"]
    sdf, T_box = _standing(make(), size[2])
    start = sample_preshape(T_box, np.array(size), np.random.default_rng(10), TOP)
    links = LinkClearance(
        ContactObjective(kinematics, sdf, start.T_world_palm), *distal_link_points(kinematics)
    )
    links.start(start.q_hand)
    assert links.inactive_fingers == [1, 2]
    result = solver.solve(start.q_hand, start.T_world_palm, sdf, ALPHA_ZERO)
    assert result.status is ContactStatus.CONVERGED and result.link_gap < 0.0
    g = links.values(result.q)
    assert g[links.active].min() >= links.floor[links.active].min()
    assert g[np.isin(links.finger, [0, 3])].min() >= 0.0


def test_link_options_are_validated():
    from stages.errors import InputError

    for bad in (
        {"link_rows": 0},
        {"link_point_spacing": 0.0},
        {"link_box_clearance": -1e-3},
        {"pad_radius": -1.0},
    ):
        with pytest.raises(InputError):
            ContactOptions(**bad).validate()


def test_plan_contact_link_clearance_is_opt_in(tmp_path):
    """plan-contact keeps the paper's Eq. 5 unless ``--link-clearance`` asks for the link term."""
    assert PlanContactConfig(run=tmp_path).contact_options().link_clearance is False
    paper = PlanContactConfig(run=tmp_path, table_clearance=None)
    assert paper.contact_options("zero").link_clearance is False
    assert paper.contact_options("zero").alpha == "zero"
    forced = PlanContactConfig(run=tmp_path, link_clearance=True)
    assert forced.contact_options().link_clearance is True and forced.uses_link_clearance


def test_cylinder_points_lie_on_its_surface_and_cover_it():
    """The BioTac base is a cylinder: its sampled points are on its surface (depth 0) and no
    surface point is farther than the spacing from one of them."""
    from stages.planning.contact_objective import _depth_inside, _shape_surface
    from stages.robot.description import cylinder

    shape = cylinder(0.009, 0.019, (0.001, 0.002, 0.02))
    points = _shape_surface(shape, 0.002)
    assert np.abs(_depth_inside(shape, points)).max() < 1e-12
    rng = np.random.default_rng(0)
    theta, z = rng.uniform(0, 2 * np.pi, 200), rng.uniform(-0.0095, 0.0095, 200)
    side = np.c_[0.009 * np.cos(theta), 0.009 * np.sin(theta), z] + shape.xyz
    nearest = np.linalg.norm(side[:, None] - points[None], axis=2).min(axis=1)
    assert nearest.max() <= 0.002
    inside = np.asarray(shape.xyz)[None] + [[0.0, 0.0, 0.0], [0.0, 0.0, 0.009]]
    assert _depth_inside(shape, inside) == pytest.approx([0.009, 0.0005])
