"""The generic constrained Gauss-Newton solver on small problems with known answers: the step
against the normal equations and SLSQP, box bounds, a linear inequality, Rosenbrock with and
without a bound, and the line-search and damping parts the contact solver is built from."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from stages.errors import InputError
from stages.planning.least_squares import (
    GaussNewtonSettings,
    Termination,
    adapt_damping,
    blockwise_armijo,
    bound_free_mask,
    gain_ratio,
    gauss_newton_step,
    merge_coupled_blocks,
    next_acceptable,
    project_trials,
    solve_bounded,
)


def _rosenbrock(x):
    return np.array([10.0 * (x[1] - x[0] ** 2), 1.0 - x[0]])


def _rosenbrock_jacobian(x):
    return np.array([[-20.0 * x[0], 10.0], [-1.0, 0.0]])


def test_undamped_step_solves_the_normal_equations():
    rng = np.random.default_rng(0)
    J, r = rng.normal(size=(9, 4)), rng.normal(size=9)
    dx = gauss_newton_step(J, r)
    np.testing.assert_allclose(dx, -np.linalg.lstsq(J, r, rcond=None)[0], atol=1e-12)
    damped = gauss_newton_step(J, r, 0.5)
    np.testing.assert_allclose((J.T @ J + 0.5 * np.eye(4)) @ damped, -J.T @ r, atol=1e-12)
    frozen = gauss_newton_step(J, r, 0.0, np.array([True, False, True, True]))
    assert frozen[1] == 0.0


def test_step_under_an_inequality_is_the_projection():
    """min |dx - c|^2 s.t. a . dx >= b: the projection of c onto the half-space."""
    c, a, b = np.array([1.0, -2.0, 0.5]), np.array([1.0, 1.0, 0.0]), 1.0
    dx = gauss_newton_step(np.eye(3), -c, constraints=(a[None], np.array([b])))
    expected = c + (b - a @ c) / (a @ a) * a
    np.testing.assert_allclose(dx, expected, atol=1e-12)
    assert a @ dx == pytest.approx(b, abs=1e-12)
    # an inactive constraint leaves the unconstrained step
    loose = gauss_newton_step(np.eye(3), -c, constraints=(a[None], np.array([-5.0])))
    np.testing.assert_allclose(loose, c, atol=1e-12)


def test_constrained_step_is_the_qp_optimum():
    rng = np.random.default_rng(2)
    J, r = rng.normal(size=(12, 8)), rng.normal(size=12)
    free = np.ones(8, dtype=bool)
    free[5] = False
    unconstrained = gauss_newton_step(J, r, 1e-3, free)
    A = rng.normal(size=(2, 8))
    b = A @ unconstrained + np.array([0.5, -0.2])  # the first cut is violated, the second not
    dx = gauss_newton_step(J, r, 1e-3, free, (A, b))
    assert dx[5] == 0.0
    assert np.all(A @ dx >= b - 1e-9)

    def cost(z):
        y = np.insert(z, 5, 0.0)
        return np.sum((J @ y + r) ** 2) + 1e-3 * y @ y

    cons = [
        {"type": "ineq", "fun": lambda z, k=k: A[k] @ np.insert(z, 5, 0.0) - b[k]} for k in range(2)
    ]
    ref = minimize(
        cost,
        np.delete(unconstrained, 5),
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    np.testing.assert_allclose(np.delete(dx, 5), ref.x, atol=1e-6)


def test_linear_residual_in_a_box_converges_to_the_clipped_point():
    c = np.array([2.0, -1.0, 0.5])
    sol = solve_bounded(lambda x: x - c, lambda x: np.eye(3), np.full(3, 0.5), 0.0, 1.0)
    np.testing.assert_allclose(sol.x, [1.0, 0.0, 0.5], atol=1e-9)
    assert sol.cost == pytest.approx(2.0, abs=1e-9)
    assert np.all(np.diff(sol.objective_history) <= 1e-15)  # the line search only goes down


def test_linear_residual_under_an_inequality_converges_to_the_projection():
    c, a, b = np.array([1.0, -2.0, 0.5]), np.array([1.0, 1.0, 0.0]), 1.0
    sol = solve_bounded(
        lambda x: x - c, lambda x: np.eye(3), np.array([2.0, 0.0, 0.0]), inequalities=(a, [b])
    )
    np.testing.assert_allclose(sol.x, c + (b - a @ c) / (a @ a) * a, atol=1e-7)
    assert a @ sol.x >= b - 1e-12
    with pytest.raises(InputError, match="inequality"):
        solve_bounded(lambda x: x - c, lambda x: np.eye(3), np.zeros(3), inequalities=(a, [b]))


def test_rosenbrock_converges_to_its_minimum():
    sol = solve_bounded(_rosenbrock, _rosenbrock_jacobian, np.array([-1.2, 1.0]), tol=1e-10)
    assert sol.termination is Termination.CONVERGED
    np.testing.assert_allclose(sol.x, [1.0, 1.0], atol=1e-9)
    assert sol.iterations < 60


def test_rosenbrock_with_an_upper_bound_stops_on_it():
    """With x0 <= 0.5, the minimum is at x = (0.5, 0.25), f = 0.25 (x1 = x0^2 along the bound)."""
    settings = GaussNewtonSettings(max_iters=200)
    sol = solve_bounded(
        _rosenbrock,
        _rosenbrock_jacobian,
        np.array([-1.2, 1.0]),
        upper=np.array([0.5, np.inf]),
        settings=settings,
    )
    np.testing.assert_allclose(sol.x, [0.5, 0.25], atol=1e-6)
    assert sol.cost == pytest.approx(0.25, abs=1e-9)
    assert sol.termination in (Termination.SMALL_STEP, Termination.NO_DECREASE)


def test_iteration_cap_is_a_termination():
    sol = solve_bounded(
        _rosenbrock,
        _rosenbrock_jacobian,
        np.array([-1.2, 1.0]),
        settings=GaussNewtonSettings(max_iters=2),
    )
    assert sol.termination is Termination.MAX_ITERS and sol.iterations == 2
    assert sol.message == "maximum iterations reached" and len(sol.objective_history) == 3


def test_bound_active_set_and_projection():
    x = np.array([0.0, 0.0, 0.5, 1.0, 1.0])
    grad = np.array([1.0, -1.0, 1.0, -1.0, 1.0])  # descent is -grad
    free = bound_free_mask(x, grad, np.zeros(5), np.ones(5))
    np.testing.assert_array_equal(free, [False, True, True, False, True])
    lo, hi = np.zeros(2), np.ones(2)
    X = project_trials(
        np.zeros(3), np.array([2.0, -2.0, 5.0]), np.array([1.0, 0.25]), lo, hi, slice(0, 2)
    )
    np.testing.assert_array_equal(X, [[1.0, 0.0, 5.0], [0.5, 0.0, 1.25]])


def test_blockwise_armijo_accepts_per_group():
    # two trial lengths, three blocks; blocks 1 and 2 share a step length
    f0 = np.array([1.0, 1.0, 1.0])
    f_trials = np.array([[0.5, 2.0, 0.1], [0.9, 0.8, 0.9]])
    slopes = np.array([[-1.0, -1.0, -1.0], [-0.5, -0.5, -0.5]])
    index, ok = blockwise_armijo(f_trials, slopes, f0, np.array([0, 1, 1]), 1e-4)
    np.testing.assert_array_equal(index, [0, 1, 1])
    # group 1 at the long step: 2.1 > 2 - 2e-4, rejected; at the short one 1.7 passes
    np.testing.assert_array_equal(ok, [[True, False], [True, True]])
    assert next_acceptable(ok, 1, -1) == 1 and next_acceptable(ok, 0, 0) == 1
    assert next_acceptable(ok, 0, 1) == -1
    # a block whose step does not descend never moves
    _, flat = blockwise_armijo(f_trials, np.zeros((2, 3)), f0, np.arange(3), 1e-4)
    assert not flat.any()


def test_coupled_blocks_merge_transitively():
    group = merge_coupled_blocks(5, [np.array([3, 4]), np.array([1]), np.array([2, 3])])
    np.testing.assert_array_equal(group, [0, 1, 2, 2, 2])


def test_gain_ratio_and_damping():
    J, r = np.eye(2), np.array([1.0, 1.0])
    s = np.array([-1.0, -1.0])  # the model predicts f -> 0
    assert gain_ratio(2.0, 0.0, r, J, s) == pytest.approx(1.0)
    assert gain_ratio(2.0, 1.0, r, J, np.zeros(2)) == 0.0  # no predicted decrease
    assert adapt_damping(1e-3, 0.9, 10.0, 1e-7) == pytest.approx(1e-4)
    assert adapt_damping(1e-7, 0.9, 10.0, 1e-7) == 1e-7
    assert adapt_damping(1e-3, 0.1, 10.0, 1e-7) == pytest.approx(1e-2)
    assert adapt_damping(1e-3, 0.5, 10.0, 1e-7) == 1e-3
