"""The Eq. 5 contact solver: Jacobian and Gauss-Newton step against finite differences, success
rates on simple objects, bounds, self-collision, monotone objective, frames, determinism,
infeasible starts and bad input (the generic constrained step: test_least_squares.py; the
link clearance term on its own: test_contact_links.py).

The success rates are those of the paper's Eq. 5 (``link_clearance=False``) and, with their
own numbers, of the default solver, which keeps the distal links off the object: where a pad
cannot face the surface (a thumb at its joint limits poking at a box face) it stops short
instead of driving the link in.

The objects sit between the fingers and the opposed thumb, 9 cm out of the palm (+x) and
5.5 cm along the fingers (+z), long axes across the fingers (palm y). To rerun the success-rate
tests on other shapes (e.g. the ycb-like set of ``stages.objects``), add entries to
:data:`OBJECTS`: a name, a mesh factory and the object's pose in the palm frame.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from stages.errors import InputError
from stages.geometry.sdf import DistanceQuery, MeshSDF
from stages.planning import contact
from stages.planning.contact import (
    ContactOptions,
    ContactResult,
    ContactSolver,
    ContactStatus,
    solve_contact,
    solve_on_mesh,
)
from stages.planning.contact_objective import N_JOINTS, N_VARS, ContactObjective, pack
from stages.planning.least_squares import gauss_newton_step
from stages.robot.joints import HAND_OPEN

log = logging.getLogger(__name__)

CONTACT_TOL = 2e-3  # m, a fingertip "on the surface"
MIN_SUCCESS = 0.8  # of the random starts, every object
N_STARTS = 50

GRASP_CENTRE_PALM = np.array([0.09, 0.0, 0.055])
"""m, palm frame: between the finger pads and the opposed thumb."""
ACROSS_FINGERS = Rotation.from_euler("x", 90, degrees=True).as_matrix()
"""Takes a primitive's z axis onto palm y (across the fingers)."""

T_WORLD_PALM = np.eye(4)
"""A palm pose away from the identity, so the world-frame handling is exercised."""
T_WORLD_PALM[:3, :3] = Rotation.from_euler("xyz", [0.4, -0.7, 1.9]).as_matrix()
T_WORLD_PALM[:3, 3] = [0.55, -0.2, 0.9]


class SphereSDF:
    """Analytic SDF of a sphere (``centre`` (3,) m world, ``radius`` m)."""

    def __init__(self, centre, radius: float):
        self.centre, self.radius = np.asarray(centre, float), float(radius)

    def query(self, points) -> DistanceQuery:
        d = np.asarray(points, float).reshape(-1, 3) - self.centre
        n = np.linalg.norm(d, axis=1)
        return DistanceQuery(n - self.radius, d / n[:, None])


@dataclass(frozen=True)
class GraspObject:
    """A mesh factory (mesh frame, m) and the object's pose in the palm frame (4, 4)."""

    make: Callable[[], trimesh.Trimesh]
    T_palm_object: np.ndarray


def _in_grasp(R: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, GRASP_CENTRE_PALM
    return T


OBJECTS: dict[str, GraspObject] = {
    "box_6x6x12": GraspObject(
        lambda: trimesh.creation.box((0.06, 0.06, 0.12)), _in_grasp(ACROSS_FINGERS)
    ),
    "cylinder_d75_h250": GraspObject(
        lambda: trimesh.creation.cylinder(radius=0.0375, height=0.25, sections=64),
        _in_grasp(ACROSS_FINGERS),
    ),
    "sphere_d70": GraspObject(
        lambda: trimesh.creation.icosphere(subdivisions=4, radius=0.035), _in_grasp(np.eye(3))
    ),
}


def random_starts(
    rng: np.random.Generator,
    n: int,
    lower: np.ndarray,
    upper: np.ndarray,
    joint_jitter: float = 0.2,
    palm_offset: float = 0.02,
):
    """``n`` starts ``(q0 (16,), T_world_palm (4, 4))``: the two proximal joints of every finger
    uniform within +- ``joint_jitter`` rad of ``HAND_OPEN``; the palm shifted uniformly within
    +- ``palm_offset`` m per axis of its own frame from :data:`T_WORLD_PALM`."""
    starts = []
    for _ in range(n):
        q0 = HAND_OPEN.copy()
        for finger in range(4):
            q0[4 * finger : 4 * finger + 2] += rng.uniform(-joint_jitter, joint_jitter, 2)
        shift = np.eye(4)
        shift[:3, 3] = rng.uniform(-palm_offset, palm_offset, 3)
        starts.append((np.clip(q0, lower, upper), T_WORLD_PALM @ shift))
    return starts


def run_starts(solver: ContactSolver, name: str, n: int, options: ContactOptions, seed: int):
    """Solve from ``n`` random starts on object ``name``; returns the results."""
    obj = OBJECTS[name]
    sdf = MeshSDF(obj.make(), T_WORLD_PALM @ obj.T_palm_object)
    rng = np.random.default_rng(seed)
    starts = random_starts(rng, n, *solver.joint_limits)
    return [solver.solve(q0, T, sdf, options) for q0, T in starts]


PAPER = ContactOptions(link_clearance=False)
"""The paper's Eq. 5 under its alpha schedule (no link clearance term)."""
PAPER_ALPHA_ZERO = ContactOptions(alpha="zero", link_clearance=False)
"""... with alpha = 0 (data collection, paper §V-A)."""


def check_results(
    results: list[ContactResult], solver: ContactSolver, checker, tol: float = CONTACT_TOL
) -> float:
    """Assert the invariants every solve keeps; return the fraction with every fingertip within
    ``tol`` m of the surface."""
    lower, upper = solver.joint_limits
    for res in results:
        assert res.status is not ContactStatus.INFEASIBLE
        assert np.all(res.q >= lower) and np.all(res.q <= upper)
        assert checker.check(res.q).free
        hist = res.objective_history
        assert len(hist) == res.iterations + 1
        assert np.all(np.diff(hist) <= 1e-12 * hist[0])  # the line search only goes down
        assert res.contact_history[-1] <= res.contact_history[0]
    return float(np.mean([np.all(r.in_contact(tol)) for r in results]))


def _summary(
    name: str, results: list[ContactResult], rate: float, label: str, tol: float = CONTACT_TOL
) -> None:
    its = np.array([r.iterations for r in results])
    times = np.array([r.solve_time for r in results])
    log.info(
        "%s %s: %.0f %% within %.0f mm, iterations median %d max %d, solve %.3f s mean",
        label,
        name,
        100 * rate,
        1e3 * tol,
        np.median(its),
        its.max(),
        times.mean(),
    )


# --------------------------------------------------------------------------------------------
# derivatives and the step


def _random_point(kinematics, rng):
    sdf = SphereSDF(T_WORLD_PALM[:3, :3] @ GRASP_CENTRE_PALM + T_WORLD_PALM[:3, 3], 0.035)
    objective = ContactObjective(kinematics, sdf, T_WORLD_PALM)
    q = HAND_OPEN + rng.uniform(-0.15, 0.15, N_JOINTS)
    tips, _ = objective.fingertips(q)
    p = tips + rng.normal(0.0, 0.01, size=(4, 3))
    return objective, pack(q, p)


def _fd_jacobian(objective: ContactObjective, x: np.ndarray, alpha: float, h: float = 1e-6):
    J = np.zeros((20, N_VARS))
    for k in range(N_VARS):
        e = np.zeros(N_VARS)
        e[k] = h
        J[:, k] = (objective.residual(x + e, alpha) - objective.residual(x - e, alpha)) / (2 * h)
    return J


@pytest.mark.parametrize("alpha", [0.0, 0.3, 1.0])
def test_jacobian_matches_central_differences(kinematics, alpha):
    objective, x = _random_point(kinematics, np.random.default_rng(0))
    J = objective.jacobian(x, alpha)
    J_fd = _fd_jacobian(objective, x, alpha)
    assert J.shape == (20, N_VARS)
    assert np.abs(J - J_fd).max() < 1e-6 * max(1.0, np.abs(J).max())


def test_gauss_newton_step_matches_the_finite_difference_step(kinematics):
    objective, x = _random_point(kinematics, np.random.default_rng(1))
    alpha = 0.25
    r = objective.residual(x, alpha)
    for damping, scaled in ((1e-6, False), (1e-3, True)):
        dx = gauss_newton_step(objective.jacobian(x, alpha), r, damping, scaled=scaled)
        dx_fd = gauss_newton_step(_fd_jacobian(objective, x, alpha), r, damping, scaled=scaled)
        assert np.linalg.norm(dx - dx_fd) < 1e-5 * np.linalg.norm(dx_fd)
        # a descent direction that the linear model says reduces the residual
        J = objective.jacobian(x, alpha)
        assert np.sum((r + J @ dx) ** 2) < np.sum(r**2)


def test_names_stay_importable_from_contact():
    """Other modules import the objective's and the generic step's names from here."""
    assert contact.ContactObjective is ContactObjective and contact.pack is pack
    assert contact.gauss_newton_step is gauss_newton_step
    assert (contact.N_JOINTS, contact.N_VARS, contact.N_RESIDUALS) == (16, 28, 20)


# --------------------------------------------------------------------------------------------
# solving


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_alpha_zero_closes_on_simple_objects(solver, checker, name):
    """Data-collection setting (alpha = 0), the paper's Eq. 5: all four tips within 2 mm in
    >= 80 % of starts."""
    results = run_starts(solver, name, N_STARTS, PAPER_ALPHA_ZERO, seed=10)
    rate = check_results(results, solver, checker)
    _summary(name, results, rate, "alpha=0")
    assert rate >= MIN_SUCCESS


def test_paper_alpha_schedule_closes_on_the_box(solver, checker):
    """alpha = 1/j^2 (paper), a few starts (the full run is the slow test below)."""
    results = run_starts(solver, "box_6x6x12", 10, PAPER, seed=11)
    rate = check_results(results, solver, checker)
    _summary("box_6x6x12", results, rate, "alpha=1/j^2")
    assert rate >= 0.7


LINK_CLEARANCE_MIN_WITHIN_5MM = {"box_6x6x12": 0.65, "cylinder_d75_h250": 0.85, "sphere_d70": 0.75}
"""With the link clearance (default), alpha = 0, 50 starts: all four tips within 5 mm
(measured 76 / 94 / 84 %; the paper's Eq. 5 has 98 / 98 / 88 % within 2 mm). On the box nearly
every miss is a thumb at its joint limits whose pad cannot face the surface: the paper's
solution drives its tip cap 5-12 mm into the box, this one stops 4-10 mm short of it."""


def _link_rates(solver, checker, name: str, n: int) -> tuple[float, list[ContactResult]]:
    results = run_starts(
        solver, name, n, ContactOptions(alpha="zero", link_clearance=True), seed=10
    )
    rate = check_results(results, solver, checker, tol=5e-3)
    _summary(name, results, rate, "alpha=0 + link clearance", tol=5e-3)
    return rate, results


def test_link_clearance_closes_on_the_box(solver, checker):
    """The default solver (links kept off), 10 starts (the full run is the slow test below);
    a start whose links are clear of the box ends with them clear."""
    rate, results = _link_rates(solver, checker, "box_6x6x12", 10)
    assert rate >= 0.6
    assert sum(r.link_gap >= 0 for r in results) >= 6


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_link_clearance_closes_on_simple_objects(solver, checker, name):
    rate, _ = _link_rates(solver, checker, name, N_STARTS)
    assert rate >= LINK_CLEARANCE_MIN_WITHIN_5MM[name]


PAPER_ALPHA_MIN_SUCCESS = {"box_6x6x12": 0.8, "cylinder_d75_h250": 0.8, "sphere_d70": 0.6}
"""With alpha = 1/j^2 the alignment term steers the three fingers onto the small sphere's top,
where they jam against each other (self-collision) in about a quarter of the starts (measured
70 % over 50 starts; 88 % with alpha = 0)."""


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_paper_alpha_schedule_closes_on_simple_objects(solver, checker, name):
    results = run_starts(solver, name, N_STARTS, PAPER, seed=12)
    rate = check_results(results, solver, checker)
    _summary(name, results, rate, "alpha=1/j^2")
    assert rate >= PAPER_ALPHA_MIN_SUCCESS[name]


@pytest.mark.parametrize("links", [False, True])
def test_solution_does_not_depend_on_the_world_frame(solver, links):
    obj = OBJECTS["box_6x6x12"]
    mesh = obj.make()
    q0 = HAND_OPEN.copy()
    opts = ContactOptions(link_clearance=links)
    in_palm = solver.solve(q0, np.eye(4), MeshSDF(mesh, obj.T_palm_object), opts)
    in_world = solver.solve(q0, T_WORLD_PALM, MeshSDF(mesh, T_WORLD_PALM @ obj.T_palm_object), opts)
    if not links:
        assert in_palm.status is ContactStatus.CONVERGED
    assert in_world.status is in_palm.status
    np.testing.assert_allclose(in_world.q, in_palm.q, atol=1e-6)
    R, t = T_WORLD_PALM[:3, :3], T_WORLD_PALM[:3, 3]
    np.testing.assert_allclose(
        in_world.fingertip_points, in_palm.fingertip_points @ R.T + t, atol=1e-6
    )


def test_solves_are_deterministic(solver):
    first = run_starts(solver, "sphere_d70", 2, ContactOptions(), seed=13)
    again = run_starts(solver, "sphere_d70", 2, ContactOptions(), seed=13)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.q, b.q)
        assert a.iterations == b.iterations and a.status == b.status


def test_wrappers_match_the_solver(solver, checker):
    obj = OBJECTS["cylinder_d75_h250"]
    mesh, T_world_obj = obj.make(), T_WORLD_PALM @ obj.T_palm_object
    opts = ContactOptions(alpha="zero")
    direct = solver.solve(HAND_OPEN, T_WORLD_PALM, MeshSDF(mesh, T_world_obj), opts)
    on_mesh = solve_on_mesh(
        mesh, T_WORLD_PALM, HAND_OPEN, T_world_obj, opts, self_collision=checker
    )
    own = solve_contact(HAND_OPEN, T_WORLD_PALM, MeshSDF(mesh, T_world_obj), opts)
    np.testing.assert_array_equal(on_mesh.q, direct.q)
    np.testing.assert_array_equal(own.q, direct.q)
    summary = json.loads(json.dumps(direct.as_dict()))
    assert summary["status"] == "converged" and len(summary["q"]) == 16


# --------------------------------------------------------------------------------------------
# infeasible starts and bad input


@pytest.fixture(scope="module")
def sphere_sdf():
    return SphereSDF(T_WORLD_PALM[:3, :3] @ GRASP_CENTRE_PALM + T_WORLD_PALM[:3, 3], 0.035)


def test_infeasible_starts_are_results(solver, sphere_sdf):
    curled = HAND_OPEN.copy()
    curled[1:4] = [1.71, 1.809, 1.718]  # index curled into the palm
    result = solver.solve(curled, T_WORLD_PALM, sphere_sdf)
    assert result.status is ContactStatus.INFEASIBLE and "self-collision" in result.message
    assert result.iterations == 0 and np.all(np.isfinite(result.sdf_at_fingertips))

    nan = HAND_OPEN.copy()
    nan[5] = np.nan
    result = solver.solve(nan, T_WORLD_PALM, sphere_sdf)
    assert result.status is ContactStatus.INFEASIBLE and "finite" in result.message

    lower, upper = solver.joint_limits
    outside = HAND_OPEN.copy()
    outside[12] = upper[12] + 0.3
    strict = ContactOptions(clamp_start=False)
    result = solver.solve(outside, T_WORLD_PALM, sphere_sdf, strict)
    assert result.status is ContactStatus.INFEASIBLE and "limits" in result.message
    clamped = solver.solve(outside, T_WORLD_PALM, sphere_sdf)
    assert clamped.status is not ContactStatus.INFEASIBLE
    assert np.all(clamped.q <= upper) and np.all(clamped.q >= lower)


def test_bad_input_raises(solver, sphere_sdf):
    with pytest.raises(InputError, match="q0"):
        solver.solve(np.zeros(15), T_WORLD_PALM, sphere_sdf)
    with pytest.raises(InputError, match="T_world_palm"):
        solver.solve(HAND_OPEN, np.eye(3), sphere_sdf)
    with pytest.raises(InputError, match="rigid"):
        solver.solve(HAND_OPEN, 2.0 * np.eye(4), sphere_sdf)
    with pytest.raises(InputError, match="query"):
        solver.solve(HAND_OPEN, T_WORLD_PALM, object())
    with pytest.raises(InputError, match="alpha"):
        solver.solve(HAND_OPEN, T_WORLD_PALM, sphere_sdf, ContactOptions(alpha="cubic"))
    with pytest.raises(InputError, match="max_iters"):
        ContactOptions(max_iters=0).validate()


def test_batched_finger_objectives_equal_the_residuals_row_by_row():
    """The line search's batched per-finger objectives equal finger_objectives(residual_of)
    of every trial exactly (same arithmetic element by element)."""
    from stages.planning.contact_objective import finger_objectives

    box = trimesh.creation.box(extents=(0.05, 0.05, 0.12))
    objective = ContactObjective(contact.shared_kinematics(), MeshSDF(box), np.eye(4))
    rng = np.random.default_rng(2)
    X = np.hstack([HAND_OPEN + 0.3 * rng.random((9, 16)), 0.05 * rng.normal(size=(9, 12))])
    X[3, N_JOINTS:] = objective.iterates(X)[3].tips.ravel()  # tips on their points: no angle
    trials = objective.iterates(X)
    for alpha in (0.0, 0.25):
        rows = np.array([finger_objectives(objective.residual_of(t, alpha)) for t in trials])
        np.testing.assert_array_equal(objective.finger_objectives_of(trials, alpha), rows)


def test_clearance_cut_linearises_the_closest_pairs_bullet_distance():
    """The default cut: forward differences of the closest pair's Bullet distance over its two
    fingers' joints (other fingers get no gradient); a small step along the cut's gradient
    changes that distance as the cut predicts."""
    from stages.robot.description import hand_joint_limits
    from stages.robot.self_collision import HandSelfCollision

    q_c = HAND_OPEN.copy()
    q_c[[0, 1, 4, 5]] = [-0.5, 1.0, 0.5, 1.0]  # index and middle crossed
    limits = hand_joint_limits()
    with HandSelfCollision() as checker:
        hit = checker.check(q_c)
        assert not hit.free and hit.closest == ("index_link_2", "middle_link_2")
        problem = contact._ContactProblem(
            None, ContactOptions(), limits[:, 0], limits[:, 1], checker
        )
        a, b = problem._clearance_cut(HAND_OPEN, q_c, hit)
        assert np.all(a[8:] == 0.0) and np.any(a[:8] != 0.0)  # index and middle joints only
        # the cut on dx from HAND_OPEN: c(q_c) + a . (HAND_OPEN + dq - q_c) >= margin
        assert b == pytest.approx(5e-4 - hit.min_distance + a[:16] @ (q_c - HAND_OPEN))
        dq = 2e-3 * a[:16] / np.linalg.norm(a[:16])
        predicted = hit.min_distance + a[:16] @ dq
        assert checker.pair_distance(q_c + dq, hit.closest) == pytest.approx(predicted, abs=2e-4)
        assert checker.pair_distance(q_c + dq, hit.closest) > hit.min_distance
