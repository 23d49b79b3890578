"""Physics of the generated models: structure of M and C, energy, masses, symmetry."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from .conftest import MODEL_NAMES, random_state, tables

N_STATES = 50


def test_mass_matrix_symmetric_positive_definite(model):
    rng = np.random.default_rng(2)
    for _ in range(N_STATES):
        q, _ = random_state(model, rng)
        M = model.mass_matrix(q)
        assert np.max(np.abs(M - M.T)) < 1e-12 * np.max(np.abs(M))
        assert np.linalg.eigvalsh(M).min() > 1e-6


def test_mass_matrix_sparsity_of_absolute_angles(model):
    """With absolute angles the two legs do not couple except through the base."""
    rng = np.random.default_rng(3)
    q, _ = random_state(model, rng)
    M = model.mass_matrix(q)
    left = [k for k, c in enumerate(model.coordinates) if c in {"qL1", "qL2", "qL3", "theta4", "theta5", "theta6"}]
    right = [k for k, c in enumerate(model.coordinates) if c in {"qR1", "qR2", "qR3", "theta1", "theta2", "theta3"}]
    assert np.all(M[np.ix_(left, right)] == 0.0)


def test_mdot_minus_2c_is_skew_symmetric(model):
    rng = np.random.default_rng(4)
    eps = 1e-6
    for _ in range(N_STATES):
        q, qd = random_state(model, rng)
        Mdot = (model.mass_matrix(q + eps * qd) - model.mass_matrix(q - eps * qd)) / (2 * eps)
        N = Mdot - 2 * model.coriolis_matrix(q, qd)
        assert np.max(np.abs(N + N.T)) < 1e-6 * max(1.0, np.max(np.abs(Mdot)))


def test_bias_forces_are_c_qd_plus_g(model):
    """h = C q_dot + G with its velocity part quadratic in q_dot (Coriolis and centrifugal forces):
    h(q, s q_dot) - G(q) = s^2 (h(q, q_dot) - G(q)), and C's own q_dot-linearity agrees."""
    rng = np.random.default_rng(5)
    for _ in range(N_STATES):
        q, qd = random_state(model, rng)
        expected = model.coriolis_matrix(q, qd) @ qd + model.gravity_forces(q)
        np.testing.assert_allclose(model.bias_forces(q, qd), expected, rtol=1e-12, atol=1e-10)
        G = model.gravity_forces(q)
        np.testing.assert_allclose(model.bias_forces(q, 3 * qd) - G, 9 * (model.bias_forces(q, qd) - G),
                                   rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(model.bias_forces(q, np.zeros(model.n)), G, atol=1e-12)


def test_gravity_is_gradient_of_potential(model):
    rng = np.random.default_rng(6)
    eps = 1e-6
    for slope in (0.0, 5.0):
        m = model.with_params(slope_deg=slope)
        q, _ = random_state(m, rng)
        grad = [(m.potential_energy(q + eps * e) - m.potential_energy(q - eps * e)) / (2 * eps) for e in np.eye(m.n)]
        np.testing.assert_allclose(m.gravity_forces(q), grad, rtol=1e-7, atol=1e-6)


def test_kinetic_energy_is_that_of_the_bodies(model):
    """T = 1/2 q_dot^T M q_dot equals the sum over the bodies of 1/2 m |v_c|^2 + 1/2 I omega^2,
    computed from the mass-centre velocities and the absolute angle rates (not from M)."""
    rng = np.random.default_rng(7)
    p = model.params
    for _ in range(10):
        q, qd = random_state(model, rng)
        T = 0.0
        for mass, inertia, point, angle in tables(model).bodies:
            m = p[mass.removeprefix("left_").removeprefix("right_")]
            v = model.point_velocity(point, q, qd)
            T += 0.5 * m * v @ v
            if inertia is not None:
                T += 0.5 * p[inertia] * qd[model.coordinates.index(angle)] ** 2
        assert model.kinetic_energy(q, qd) == pytest.approx(T, rel=1e-12)
        assert model.kinetic_energy(q, qd) == pytest.approx(0.5 * qd @ model.mass_matrix(q) @ qd, rel=1e-12)


def test_passive_flight_conserves_energy(model):
    """Zero torque, no contact: total energy drifts < 1e-9 (relative) over 2 s."""
    rng = np.random.default_rng(8)
    q0, qd0 = random_state(model, rng)
    qd0 *= 0.5
    u = np.zeros(model.m)

    def f(t, x):
        return np.concatenate([x[model.n:], model.forward_dynamics(x[:model.n], x[model.n:], u)])

    sol = solve_ivp(f, (0, 2.0), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-13, atol=1e-13,
                    dense_output=False, t_eval=np.linspace(0, 2, 41))
    assert sol.success
    E = np.array([model.kinetic_energy(x[:model.n], x[model.n:]) + model.potential_energy(x[:model.n])
                  for x in sol.y.T])
    scale = model.kinetic_energy(q0, qd0) + abs(model.potential_energy(q0))
    assert np.max(np.abs(E - E[0])) / scale < 1e-9


def test_free_fall_of_the_mass_centre(model):
    """No contact: the whole-body mass centre accelerates at g along the tilted gravity."""
    m = model.with_params(slope_deg=10.0)
    rng = np.random.default_rng(9)
    q, qd = random_state(m, rng)
    qdd = m.forward_dynamics(q, qd, rng.normal(0, 50, m.m))  # internal torques do not move the com
    J = m.point_jacobian("com", q)
    a = J @ qdd + m.point_jacobian_dot_qd("com", q, qd)
    g, s = m.params["gravity"], np.radians(10.0)
    np.testing.assert_allclose(a, [-g * np.sin(s), -g * np.cos(s)], atol=1e-9)


def test_total_mass_and_mass_centre_match_tables(model):
    """The papers' tables by hand, standing upright with the feet flat (each walker's TABLES.hand_check)."""
    tables(model).hand_check(model, tables(model).upright(model))


def _mirror(model):
    """The permutation that swaps the left and right legs."""
    pairs = dict(tables(model).mirror)
    pairs |= {v: k for k, v in pairs.items()}
    idx = [model.coordinates.index(pairs.get(c, c)) for c in model.coordinates]
    return np.eye(model.n)[idx]


def test_left_right_symmetry(model):
    rng = np.random.default_rng(10)
    P = _mirror(model)
    for _ in range(10):
        q, qd = random_state(model, rng)
        np.testing.assert_allclose(model.mass_matrix(P @ q), P @ model.mass_matrix(q) @ P.T, atol=1e-12)
        np.testing.assert_allclose(model.bias_forces(P @ q, P @ qd), P @ model.bias_forces(q, qd), atol=1e-10)
        left = tables(model).mirrored_point
        np.testing.assert_allclose(model.point_position(left, P @ q),
                                   model.point_position(left.replace("left_", "right_", 1), q), atol=1e-13)


def test_input_matrix_maps_joint_torques(model):
    """Joint torques are internal: in flight, at rest and without gravity, they neither move the
    mass centre nor change the angular momentum about it (Newton and Euler for the whole body,
    from the bodies' accelerations, not from B's construction); each column sums to 0."""
    B = model.input_matrix(np.zeros(model.n))
    assert B.shape == (model.n, model.m)
    np.testing.assert_array_equal(B.sum(axis=0), 0.0)
    np.testing.assert_array_equal(np.abs(B).sum(axis=0), 2.0)
    m0 = model.with_params(gravity=0.0)
    p = m0.params
    rng = np.random.default_rng(12)
    for _ in range(10):
        q, _ = random_state(m0, rng)
        u = rng.normal(0, 50, m0.m)
        qdd = m0.forward_dynamics(q, np.zeros(m0.n), u)  # at rest: accelerations are J q_dd
        r_c = m0.point_position("com", q)
        force, moment = np.zeros(2), 0.0
        for mass, inertia, point, angle in tables(m0).bodies:
            m = p[mass.removeprefix("left_").removeprefix("right_")]
            a = m0.point_jacobian(point, q) @ qdd
            r = m0.point_position(point, q) - r_c
            force += m * a
            moment += m * (r[0] * a[1] - r[1] * a[0])
            if inertia is not None:  # counter-clockwise: angle_sense says which way the model's angles turn
                moment += tables(m0).angle_sense * p[inertia] * qdd[m0.coordinates.index(angle)]
        scale = np.abs(u).max()
        assert np.abs(force).max() < 1e-9 * scale and abs(moment) < 1e-9 * scale


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_constrained_dynamics_hold_the_contacts(name):
    import bipedsim

    model = bipedsim.load_model(name)
    rng = np.random.default_rng(11)
    for cset, rows in model.constraint_sets.items():
        q, qd = random_state(model, rng)
        u = rng.normal(0, 20, model.m)
        qdd, lam = model.constrained_dynamics(cset, q, qd, u)
        J = np.array([model.point_jacobian(p, q)["xz".index(a)] for p, a in rows])
        jd = np.array([model.point_jacobian_dot_qd(p, q, qd)["xz".index(a)] for p, a in rows])
        np.testing.assert_allclose(J @ qdd + jd, 0.0, atol=1e-9)
        # Newton's law with the constraint forces: M qdd + h = B u + J^T lam
        residual = model.mass_matrix(q) @ qdd + model.bias_forces(q, qd) - model.input_matrix(q) @ u - J.T @ lam
        assert np.max(np.abs(residual)) < 1e-9 * max(1.0, np.max(np.abs(lam)))
