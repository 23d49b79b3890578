"""bipedsim.qp: the exact small QP behind the braun7 feasible-torque reading, checked by the
KKT conditions (sufficient for a convex problem), not against another solver."""

import numpy as np
import pytest

from bipedsim.qp import solve_qp


def kkt_residuals(H, f, C, d, r):
    """Stationarity, primal and dual feasibility and complementarity of a QPResult."""
    W = list(r.active)
    grad = H @ r.u - f - C[W].T @ r.multipliers
    slack = C @ r.u - d
    return (np.abs(grad).max() / (1 + np.abs(f).max()), -slack.min(initial=0.0),
            -r.multipliers.min(initial=0.0), np.abs(slack[W]).max(initial=0.0))


@pytest.mark.parametrize("seed", range(6))
def test_random_problems_satisfy_the_kkt_conditions(seed):
    rng = np.random.default_rng(seed)
    n_binding = 0
    for _ in range(100):
        n, m = 6, int(rng.integers(0, 8))
        A = rng.normal(size=(n, n))
        H = A @ A.T + 1e-3 * np.eye(n)  # conditioning up to ~1e5, as the torque problem's
        f, C = rng.normal(size=n), rng.normal(size=(m, n)) * rng.uniform(0.1, 100, size=(m, 1))
        d = C @ rng.normal(size=n) - np.abs(rng.normal(size=m))  # feasible: that random point satisfies all
        r = solve_qp(H, f, C, d)
        assert r.exact and r.violation < 1e-8
        stat, primal, dual, comp = kkt_residuals(H, f, C, d, r)
        assert stat < 1e-8 and primal < 1e-8 and dual < 1e-9 and comp < 1e-8
        n_binding += bool(r.active)
    assert n_binding > 20  # the bounds do bind in many of them


def test_unconstrained_minimum_when_it_is_feasible():
    H, f = np.diag([2.0, 4.0]), np.array([2.0, 4.0])
    r = solve_qp(H, f, np.array([[1.0, 0.0]]), np.array([-5.0]))
    np.testing.assert_allclose(r.u, [1.0, 1.0], atol=1e-15)
    assert r.active == () and r.exact


def test_a_binding_bound_by_hand():
    # min (u1 - 1)^2 + (u2 - 1)^2 subject to u1 + u2 <= 1: u = (1/2, 1/2), multiplier 1
    H, f = 2 * np.eye(2), np.array([2.0, 2.0])
    r = solve_qp(H, f, np.array([[-1.0, -1.0]]), np.array([-1.0]))
    np.testing.assert_allclose(r.u, [0.5, 0.5], atol=1e-14)
    np.testing.assert_allclose(r.multipliers, [1.0], atol=1e-14)


def test_infeasible_constraints_give_the_least_violation_and_say_so():
    # u >= 1 and u <= 0 cannot both hold
    r = solve_qp(np.eye(1), np.zeros(1), np.array([[1.0], [-1.0]]), np.array([1.0, 0.0]))
    assert not r.exact
    assert r.violation == pytest.approx(0.5, abs=1e-6) and abs(r.u[0] - 0.5) < 1e-6


def test_a_warm_start_changes_nothing_but_the_iterations():
    rng = np.random.default_rng(7)
    for _ in range(50):
        A = rng.normal(size=(6, 6))
        H, f, C = A @ A.T + 1e-2 * np.eye(6), rng.normal(size=6), rng.normal(size=(5, 6))
        d = C @ rng.normal(size=6) - np.abs(rng.normal(size=5))
        cold = solve_qp(H, f, C, d)
        for start in ((), cold.active, tuple(rng.choice(5, size=3, replace=False))):
            warm = solve_qp(H, f, C, d, start=start)
            np.testing.assert_allclose(warm.u, cold.u, rtol=1e-10, atol=1e-10)
            assert warm.active == cold.active
