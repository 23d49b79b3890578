"""braun7: the compiled eqs. (4), (7), (8) against numpy's SVD pseudoinverse, the physics of
the masked model (energy, constraints, impacts, the torque map), the contact logic and the
walker's interface.  Bounds are stated next to what was measured."""

import itertools

import re

import numpy as np
import pytest

import bipedsim
from bipedsim.braun import CASES, SETTINGS, run
from bipedsim.braun.system import ITEM_ROW, ITEMS, BraunSystem, independent_rows, row_mask
from bipedsim.braun.walker import Mode
from bipedsim.contact import energy_loss, impact_map
from bipedsim.settings import SettingsTable

# Table II, state 1 for the right leg and state 3 for the left (radians), no push; then the
# controller's model p_c: the plant's own (no model error)
C_TABLE = np.r_[400, 50, np.radians(85), 750, 300, np.radians(68), 30, 5, 20, 15, 0, 0,
                70, 1, np.radians(122), 0, 1, 5, 1, np.radians(10), 0, 0.0, bipedsim.load_model("braun7").p]
NO_GAINS = np.where(np.arange(len(C_TABLE)) < len(C_TABLE) - bipedsim.load_model("braun7").p.size, 0.0, C_TABLE)
MODES = {  # rows of eq. (3) held: 0-3 right toe x, z, heel x, z; 4-7 left; 8, 9 knees
    "flight": [], "right_toe": [0, 1], "right_heel": [2, 3], "right_flat": [0, 1, 2, 3],
    "right_flat_knee": [0, 1, 2, 3, 8], "right_toe_left_heel": [0, 1, 6, 7], "both_flat": list(range(8)),
    "both_flat_knees": list(range(10)), "right_toe_knee": [0, 1, 8], "knees": [8, 9],
    "right_flat_left_toe_knee": [0, 1, 2, 3, 4, 5, 9],
}
FULLY_ACTUATED = ("right_flat", "right_flat_knee", "both_flat", "both_flat_knees", "right_flat_left_toe_knee",
                  "right_toe_left_heel")


@pytest.fixture(scope="module")
def model():
    return bipedsim.load_model("braun7")


def gauss(model, q, qd, rows, c=C_TABLE):
    m = np.zeros(10)
    m[rows] = 1
    out = [o.copy() for o in model.functions["gauss_dynamics"](q, qd, model.p, c, m)]
    keys = ("qdd", "u", "lam", "qdd_d", "lam_d", "row_acc", "row_acc_d", "rows", "row_rates", "Qd")
    d = {k: out[i][:, 0] for i, k in enumerate(keys)}
    d["A"], d["b"] = out[10], out[11][:, 0]
    return d


def state_in_mode(model, rng, rows, sigma_min=0.05):
    """A random state, with a flat foot flat and not turning where both its points are held,
    away from singular configurations (the held independent rows' smallest singular value
    >= sigma_min: both feet flat with locked knees close a near-singular loop at random)."""
    while True:
        q = rng.uniform(-np.pi, np.pi, 9)
        q[1] = rng.uniform(0.5, 1.5)
        qd = rng.normal(0, 2, 9)
        for foot, (toe, heel) in ((5, (1, 3)), (8, (5, 7))):
            if toe in rows and heel in rows:
                q[foot] = qd[foot] = 0.0
        if not rows:
            return q, qd
        A = model.functions["gauss_dynamics"](q, qd, model.p, C_TABLE, np.ones(10))[10]
        indep = [r for r in rows if not (r in (0, 4) and r + 2 in rows)]
        if np.linalg.svd(A[indep], compute_uv=False)[-1] >= sigma_min:
            return q, qd


def reference(model, q, qd, rows, d):
    """Eqs. (4) and (7) as printed, with numpy's SVD pinv on the rows held (all of them)."""
    M, h, E = model.mass_matrix(q), model.bias_forces(q, qd), model.input_matrix(q)
    R = np.linalg.cholesky(M).T  # M = R^T R, R upper triangular
    Ri = np.linalg.inv(R)
    A, b = d["A"][rows], d["b"][rows]
    C = A @ Ri
    Cp = np.linalg.pinv(C, rcond=1e-9)
    N = np.eye(9) - Cp @ C
    W = N @ Ri.T @ E
    u = np.linalg.pinv(W, rcond=1e-9) @ N @ Ri.T @ d["Qd"]  # eq. (7)

    def eq4(Q):
        a = np.linalg.solve(M, Q - h)
        return a + Ri @ Cp @ (b - A @ a)

    return u, eq4(E @ u), eq4(d["Qd"])


@pytest.mark.parametrize("mode", MODES)
def test_eq4_and_eq7_match_the_svd_pseudoinverse(model, mode):
    """Masked Schur form of eq. (4) and the null-space-completed normal equations of eq. (7)
    against numpy's SVD pinv, 20 random states per mode (measured <= 2e-12 relative)."""
    rng = np.random.default_rng(hash(mode) % 2**32)
    rows = MODES[mode]
    for _ in range(20):
        q, qd = state_in_mode(model, rng, rows)
        d = gauss(model, q, qd, rows)
        ref_rows = independent_rows([k for k in ITEMS if set(
            {"right_toe": (0, 1), "right_heel": (2, 3), "left_toe": (4, 5), "left_heel": (6, 7),
             "right_knee": (8,), "left_knee": (9,)}[k]) <= set(rows)]) if mode == "both_flat_knees" else rows
        u, qdd, qdd_d = reference(model, q, qd, ref_rows, d)
        scale = lambda v: max(1.0, np.abs(v).max())  # noqa: E731
        assert np.abs(d["u"] - u).max() / scale(u) < 1e-7  # both feet flat, knees locked: 2e-9
        assert np.abs(d["qdd"] - qdd).max() / scale(qdd) < 1e-9
        assert np.abs(d["qdd_d"] - qdd_d).max() / scale(qdd_d) < 1e-9
        inactive = [i for i in range(10) if i not in rows]
        assert np.all(d["lam"][inactive] == 0) and np.all(d["lam_d"][inactive] == 0)  # eq. (3): rows zeroed


def test_flat_foot_redundant_rows_give_the_motion_of_an_independent_subset(model):
    """Four rows on a flat foot (three independent): the same accelerations, normal forces and
    summed tangential force as either independent subset (measured 1e-13)."""
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, qd = state_in_mode(model, rng, [0, 1, 2, 3])
        full = gauss(model, q, qd, [0, 1, 2, 3])
        for subset in ([1, 2, 3], [0, 1, 3]):
            d = gauss(model, q, qd, subset)
            np.testing.assert_allclose(d["qdd"], full["qdd"], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(d["lam"][[1, 3]], full["lam"][[1, 3]], rtol=1e-9, atol=1e-7)
            assert abs(d["lam"][0] + d["lam"][2] - full["lam"][0] - full["lam"][2]) < 1e-7


@pytest.mark.parametrize("mode", FULLY_ACTUATED)
def test_torque_map_reproduces_the_desired_motion_when_fully_actuated(model, mode):
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, qd = state_in_mode(model, rng, MODES[mode])
        d = gauss(model, q, qd, MODES[mode])
        assert np.abs(d["qdd"] - d["qdd_d"]).max() < 1e-9 * max(1.0, np.abs(d["qdd_d"]).max())


@pytest.mark.parametrize("mode", ["flight", "right_toe", "right_heel", "right_toe_knee"])
def test_torque_map_minimizes_the_weighted_acceleration_error_when_underactuated(model, mode):
    """Eq. (5): (qdd(u) - qdd_d)^T M (qdd(u) - qdd_d) is stationary at eq. (7)'s u and grows
    along every perturbation; and it is not zero (the mode is underactuated)."""
    rng = np.random.default_rng(11)
    rows = MODES[mode]
    for _ in range(5):
        q, qd = state_in_mode(model, rng, rows)
        d = gauss(model, q, qd, rows)
        M, h, E = model.mass_matrix(q), model.bias_forces(q, qd), model.input_matrix(q)
        A, b = d["A"][rows], d["b"][rows]

        def cost(u):
            a = np.linalg.solve(M, E @ u - h)
            if rows:
                Minv_AT = np.linalg.solve(M, A.T)
                a = a + Minv_AT @ np.linalg.solve(A @ Minv_AT, b - A @ a)
            e = a - d["qdd_d"]
            return e @ M @ e

        J0 = cost(d["u"])
        assert J0 > 1e-6  # underactuated: the desired motion is out of reach
        for _ in range(20):
            du = rng.normal(0, 1, 6)
            assert cost(d["u"] + 1e-3 * du) >= J0 - 1e-9 * max(1, J0)
            # quadratic: the first-order change vanishes
            assert abs(cost(d["u"] + 1e-4 * du) - cost(d["u"] - 1e-4 * du)) < 1e-6 * max(1, J0)


FEASIBLE_SETS = {  # contact sets for the feasible-torque reading's tests (items, as the walker holds them)
    "right_flat": ("right_toe", "right_heel"), "right_flat_knee": ("right_toe", "right_heel", "right_knee"),
    "right_heel_knee": ("right_heel", "right_knee"),
    "right_toe": ("right_toe",), "right_toe_left_heel": ("right_toe", "left_heel", "right_knee"),
    "both_flat_knees": ("right_toe", "right_heel", "left_toe", "left_heel", "right_knee", "left_knee"),
}


def _items_rows(items):
    return sorted({r for k in items for r in {"right_toe": (0, 1), "right_heel": (2, 3), "left_toe": (4, 5),
                                               "left_heel": (6, 7), "right_knee": (8,), "left_knee": (9,)}[k]})


def test_affine_maps_reproduce_the_eq7_motion(model):
    """gauss_affine (the real motion as a function of u) gives gauss_dynamics' q_dd, lambda and
    row accelerations at eq. (7)'s u, and eq. (7)'s u solves its normal equations G u = rhs."""
    rng = np.random.default_rng(21)
    for items in FEASIBLE_SETS.values():
        rows = _items_rows(items)
        for _ in range(5):
            q, qd = state_in_mode(model, rng, rows)
            m = row_mask(items)
            d = gauss(model, q, qd, rows)
            G, _, rhs, qdd0, qdd_u, lam0, lam_u, acc0, acc_u, _, _, lam0_real, lam_u_real = (
                o.copy() for o in model.functions["gauss_affine"](q, qd, model.p, C_TABLE, m))
            u = d["u"]
            for got, want in ((qdd0[:, 0] + qdd_u @ u, d["qdd"]), (lam0[:, 0] + lam_u @ u, d["lam"]),
                              (lam0_real[:, 0] + lam_u_real @ u, d["lam"]),
                              (acc0[:, 0] + acc_u @ u, d["row_acc"]), (G @ u, rhs[:, 0])):
                np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(want).max()))


def _feasible_system(model):
    system, _ = _system(model, contact_release="feasible")
    return system


def test_feasible_torques_are_eq7_where_its_forces_push(model):
    """Eq. (7) is the feasible reading's QP without its bounds: where eq. (7)'s real forces all
    push, the feasible torques are eq. (7)'s."""
    system, rng, checked = _feasible_system(model), np.random.default_rng(22), 0
    for items in FEASIBLE_SETS.values():
        rows = _items_rows(items)
        for _ in range(40):
            q, qd = state_in_mode(model, rng, rows)
            d = gauss(model, q, qd, rows)
            if min(d["lam"][ITEM_ROW[k]] for k in items) <= 1.0:
                continue
            f = system.feasible_motion(q, qd, model.p, C_TABLE, frozenset(items))
            np.testing.assert_allclose(f["u"], d["u"], rtol=1e-7, atol=1e-7 * np.abs(d["u"]).max())
            checked += 1
    assert checked >= 10


def test_feasible_torques_never_pull_and_minimize_the_weighted_error(model):
    """Where eq. (7) would pull: the feasible torques' real forces (recomputed here with numpy, not
    the compiled maps) push on every active item, and no torque with pushing forces gets closer
    to the desired acceleration in eq. (5)'s M-weighted error (random feasible perturbations);
    the QP's KKT conditions hold; with friction_limit each foot's force stays in its cone."""
    system, rng, binding, coned = _feasible_system(model), np.random.default_rng(23), 0, 0
    for name, items in FEASIBLE_SETS.items():
        rows = _items_rows(items)
        indep = independent_rows(items)
        for _ in range(8):
            q, qd = state_in_mode(model, rng, rows)
            d = gauss(model, q, qd, rows)
            M, h, E = model.mass_matrix(q), model.bias_forces(q, qd), model.input_matrix(q)
            A, b = d["A"][indep], d["b"][indep]
            Minv_AT = np.linalg.solve(M, A.T)
            uni = [indep.index(ITEM_ROW[k]) for k in items]

            def motion(u):
                a = np.linalg.solve(M, E @ u - h)
                lam = np.linalg.solve(A @ Minv_AT, b - A @ a)
                return a + Minv_AT @ lam, lam[uni]

            def cost(u):
                e = motion(u)[0] - d["qdd_d"]
                return e @ M @ e

            f = system.feasible_motion(q, qd, model.p, C_TABLE, frozenset(items))
            qdd, lam = motion(f["u"])
            system.friction_limit = 0.5  # and with a Coulomb cone on each foot
            fc = system.feasible_motion(q, qd, model.p, C_TABLE, frozenset(items))
            system.friction_limit = 0.0
            lam_c = fc["lam"]
            if fc["qp"].exact:  # at a random state the cone and the bounds may admit no torque at all
                coned += 1
                for side, (tx, tz, hx, hz) in (("right", (0, 1, 2, 3)), ("left", (4, 5, 6, 7))):
                    Fx, Fz = lam_c[tx] + lam_c[hx], lam_c[tz] + lam_c[hz]
                    assert abs(Fx) <= 0.5 * Fz + 1e-7 * max(1.0, abs(Fz)), (name, Fx, Fz)
                assert min(lam_c[ITEM_ROW[k]] for k in items) >= -1e-7 * max(1, np.abs(lam_c).max())
            np.testing.assert_allclose(qdd, f["qdd"], atol=1e-8 * max(1, np.abs(qdd).max()))
            assert lam.min() >= -1e-8 * max(1, np.abs(lam).max()), (name, lam)
            if f["qp"].active:
                binding += 1
            J, scale = cost(f["u"]), cost(np.zeros(6))  # the error without torques sets the scale
            for _ in range(200):
                u = f["u"] + rng.normal(0, 1, 6) * rng.choice([1e-3, 1e-1, 10.0])
                if motion(u)[1].min() >= 0:  # up to the tie-break's 1e-6 weight on G's null space
                    assert cost(u) >= J - 1e-8 * scale, name
            H, rhs, C, dd = f["qp_problem"]
            W = list(f["qp"].active)
            grad = H @ f["u"] - rhs - C[W].T @ f["qp"].multipliers
            assert np.abs(grad).max() < 1e-8 * max(1.0, np.abs(rhs).max())
            assert f["qp"].multipliers.min(initial=0.0) >= 0
    assert binding >= 10  # eq. (7) pulls in many random states, so the bounds bind there
    assert coned >= 20


def _integrate(model, x, c, rows, T, h=1e-3):
    m = np.zeros(10)
    m[rows] = 1
    xs = [x.copy()]
    for k in range(int(round(T / h))):
        x = model.functions["gauss_step"](x, k * h, h, model.p, c, m)[0][:, 0].copy()
        xs.append(x)
    return np.array(xs)


def test_zero_torque_free_flight_conserves_energy(model):
    """No springs, no constraints: u = 0 and T + V is conserved (1 s, h = 1 ms: measured 3e-12 J)."""
    rng = np.random.default_rng(5)
    q, qd = rng.uniform(-np.pi, np.pi, 9), rng.normal(0, 1, 9)
    c = NO_GAINS.copy()
    assert np.abs(gauss(model, q, qd, [], c)["u"]).max() == 0
    xs = _integrate(model, np.r_[q, qd], c, [], 1.0)
    E = [model.kinetic_energy(x[:9], x[9:]) + model.potential_energy(x[:9]) for x in xs]
    assert np.ptp(E) < 1e-8 * (abs(E[0]) + 1)


def test_active_rows_hold_to_1e9(model):
    """Right foot flat with its knee at the stop, Table II springs, 0.5 s at h = 1 ms: the held
    rows' values and rates stay within 1e-9 (measured 2e-12)."""
    walk_settings, _ = SettingsTable(SETTINGS, CASES, model.parameter_info).resolve("braun-nominal", {})
    system = BraunSystem(model, walk_settings)
    from bipedsim.braun.walker import initial_state

    _, q0, _ = initial_state(system, walk_settings)
    rows = [0, 1, 2, 3, 8]
    xs = _integrate(model, np.r_[q0, np.zeros(9)], C_TABLE, rows, 0.5)
    r0 = gauss(model, xs[0, :9], xs[0, 9:], rows)["rows"][rows]
    for x in xs[::25]:
        d = gauss(model, x[:9], x[9:], rows)
        assert np.abs(d["rows"][rows] - r0).max() < 1e-9
        assert np.abs(d["row_rates"][rows]).max() < 1e-9


def test_impacts_never_raise_kinetic_energy(model):
    """Plastic impacts onto every set of contact items from random states: energy lost >= 0."""
    rng = np.random.default_rng(9)
    sets = [s for k in range(1, 4) for s in itertools.combinations(ITEMS, k)]
    for items in sets:
        q, qd = state_in_mode(model, rng, [r for k in items for r in {"right_toe": (0, 1), "right_heel": (2, 3),
                                                                     "left_toe": (4, 5), "left_heel": (6, 7),
                                                                     "right_knee": (8,), "left_knee": (9,)}[k]])
        A = gauss(model, q, qd, [])["A"]
        M = model.mass_matrix(q)
        qd_plus, _ = impact_map(M, A[independent_rows(items)], qd)
        assert energy_loss(M, qd, qd_plus) >= -1e-10
        assert np.abs(A[independent_rows(items)] @ qd_plus).max() < 1e-9


def _system(model, **over):
    s, _ = SettingsTable(SETTINGS, CASES, model.parameter_info).resolve("braun-nominal", over)
    return BraunSystem(model, s), s


def test_active_set_is_consistent():
    """At the nominal start the chosen set has no pulling force on an active item and no
    penetrating acceleration on an inactive touching one (complementarity, desired reading)."""
    from bipedsim.braun.walker import initial_state

    reading = "desired"
    model = bipedsim.load_model("braun7")
    system, s = _system(model, contact_release=reading)
    _, q, _ = initial_state(system, s)
    qd = np.zeros(9)
    touch, _, _ = system.touching(q, qd)
    states = (1, 3)
    chosen, viol = system.active_set(q, qd, frozenset(touch), lambda sub: states,
                                     lambda sub: system.control_vector(states, 0.0))
    assert viol == 0.0
    d = system.dynamics(q, qd, system.control_vector(states, 0.0), chosen)
    lam = d["lam_d"] if reading == "desired" else d["lam"]
    for k in touch:
        if k in chosen and k not in system.locked(states):
            assert lam[ITEM_ROW[k]] >= 0
        elif k not in chosen:
            assert d["row_acc"][ITEM_ROW[k]] >= -1e-9


def test_physical_reading_has_no_consistent_set_at_the_nominal_start(model):
    """SPEC's prototype finding (3): eq. (7) makes the real forces depend on the set; at the
    nominal start every subset of the touching items violates a condition (measured: the
    least violation is ~100 N), and the fallback is counted."""
    from bipedsim.braun.walker import initial_state

    system, s = _system(model, contact_release="physical")
    _, q, _ = initial_state(system, s)
    touch, _, _ = system.touching(q, np.zeros(9))
    _, viol = system.active_set(q, np.zeros(9), frozenset(touch), lambda sub: (1, 3),
                                lambda sub: system.control_vector((1, 3), 0.0))
    assert viol > 1.0 and system.inconsistent_events == 1


def test_guards_are_gaps_when_inactive_and_forces_when_active(model):
    from bipedsim.braun.walker import GUARD_NAMES

    system, s = _system(model)
    from bipedsim.braun.walker import initial_state

    _, q, _ = initial_state(system, s)
    x = np.r_[q, np.zeros(9)]
    items = {"right_toe", "right_heel", "right_knee"}
    c = system.control_vector((1, 3), 0.0)
    d = system.dynamics(q, np.zeros(9), c, items)
    thresholds = np.array([0.0, 25.0, 0.0, 0.0, 0.0, 0.0])  # release_force_heel = 25 N on the right heel
    for thr in (np.zeros(6), thresholds):
        o = np.array([1.0] * 6 + [0.0, 0.9, 1e9, 1e9, 1e-6, *thr, 3.0])  # stall deadline at 3 s
        g = model.functions["gauss_guards"](x, 0.5, model.p, c, row_mask(items), o)[0][:, 0]
        for i, k in enumerate(ITEMS):
            expect = d["lam"][ITEM_ROW[k]] - thr[i] if k in items else d["rows"][ITEM_ROW[k]] + 1e-6
            assert g[i] == pytest.approx(expect, abs=1e-9)
        assert g[GUARD_NAMES.index("stalled")] == pytest.approx(2.5)  # deadline - t


def _resolve(case, **over):
    model = bipedsim.load_model("braun7")
    return SettingsTable(SETTINGS, CASES, model.parameter_info).resolve(case, over)


def test_nominal_walks_ten_seconds_and_reports_its_reading():
    s, mp = _resolve("braun-nominal")
    r = run("braun-nominal", s, mp, steps=None, duration=10.0)
    assert r.status == "walking", r.reason
    assert r.extra["contact_release"] == "desired"
    assert 0 < r.extra["pulling_force_share"] < 1  # the desired reading's physical cost, reported
    assert 0.6 < r.extra["mean_speed"] < 1.0 and 0.1 < r.extra["cost_of_transport"] < 0.3
    assert len(r.steps) >= 10 and r.torques.shape == (len(r.t), 6) and r.forces.shape == (len(r.t), 4)
    assert np.isfinite(r.torques).all() and np.isfinite(r.forces).all()
    # ground reaction = sum over the foot's toe and heel; a flying foot carries none
    lam = r.extra["lambda"]
    np.testing.assert_allclose(r.forces[:, 3], lam[:, 1] + lam[:, 3])


@pytest.mark.xfail(reason="measured 0.793 m/s over 10 s (paper 0.88, -9.9%): none of the readings tried "
                   "(SPEED_READINGS, docs/modelling.md 'Speed') brings all three gaits within 5%", strict=True)
def test_nominal_mean_speed_within_five_percent_of_the_paper():
    s, mp = _resolve("braun-nominal")
    r = run("braun-nominal", s, mp, steps=None, duration=10.0)
    assert abs(r.extra["mean_speed"] / 0.88 - 1) < 0.05


@pytest.mark.parametrize("case,speed", [("braun-nominal", 0.793), ("braun-fast", 0.844), ("braun-slow", 0.695)])
def test_each_gait_walks_thirty_seconds_on_a_period_one_cycle(case, speed):
    """From rest to 30 s with no stall: speed over the first 10 s as measured (paper 0.88,
    0.96, 0.60), upper body settled (per-step means within 1 deg of the last) after <= 6
    steps, and the heel-strike state repeats (period 1) in the last steps (measured 2e-5 to
    4e-3 in rad/s, largest for nominal, still contracting)."""
    s, mp = _resolve(case)
    r = run(case, s, mp, steps=None, duration=30.0)
    assert r.status == "walking", r.reason
    i10 = np.searchsorted(r.t, 10.0)
    assert abs((r.x[i10, 0] - r.x[0, 0]) / r.t[i10] - speed) < 0.01
    th = r.extra["upper_body_angle_deg"]
    assert th["settled_after_steps"] is not None and th["settled_after_steps"] <= 6
    strikes = [np.array(k["state"]) for k in r.extra["strikes"]]
    assert np.abs(strikes[-1] - strikes[-3]).max() < 1e-2  # same leg two steps apart
    assert 0.14 < r.extra["cost_of_transport"] < 0.2  # positive work (paper: 0.2)
    assert all(st.step_length > 0.4 for st in r.steps)


def test_foot_mass_centre_reading_decides_longevity():
    """With the foot mass centre at the ankle (foot_com_reading=model) the nominal gait stalls
    in a standing deadlock (measured at 11.8 s); at the foot's centroid (default) it walks."""
    s, mp = _resolve("braun-nominal", foot_com_reading="model")
    r = run("braun-nominal", s, mp, steps=None, duration=16.0)
    assert r.status == "fell" and "standing deadlock" in r.reason
    last_strike = max(step.t_end for step in r.steps)  # the stall is a located event, stall_time after it
    assert r.t[-1] == pytest.approx(last_strike + float(s["stall_time"]), abs=1e-6)
    s, mp = _resolve("braun-nominal")
    model = run("braun-nominal", s, mp, steps=1, duration=None).params
    assert model["foot_com_along"] == pytest.approx((0.2052 - 0.0684) / 3)
    assert model["foot_com_normal"] == pytest.approx(-2 * 0.0702 / 3)


ROBUSTNESS = {  # what the paper claims; measured on the default reading (docs/modelling.md)
    "push +200 N": dict(push_force=200, push_start=5.0),
    "push -200 N": dict(push_force=-200, push_start=5.0),
    "push +200 N late": dict(push_force=200, push_start=5.3),
    "push -200 N late": dict(push_force=-200, push_start=5.3),
    "slope -5": dict(slope_deg=-5), "mass +10%": dict(mass_scale=1.1), "mass -10%": dict(mass_scale=0.9),
    "length +10%": dict(length_scale=1.1), "length -10%": dict(length_scale=0.9),
}


@pytest.mark.parametrize("case", ["braun-nominal", "braun-fast", "braun-slow"])
@pytest.mark.parametrize("what", ROBUSTNESS)
def test_keeps_walking_ten_seconds_after_a_disturbance(case, what):
    over = ROBUSTNESS[what]
    s, mp = _resolve(case, **{k: str(v) for k, v in over.items()})
    end = (over["push_start"] + 0.2 if "push_start" in over else 0.0) + 10.0
    r = run(case, s, mp, steps=None, duration=end)
    assert r.status == "walking", r.reason
    assert r.steps[-1].t_end > end - 1.5  # still stepping at the end


FEASIBLE_ROBUSTNESS = {  # docs/modelling.md, the feasible reading's robustness: None walks, else the fall time
    "push +200 N at 3 s": (dict(push_force=200, push_start=3.0), (None, None, None)),
    "push +200 N at 5.3 s": (dict(push_force=200, push_start=5.3), (None, None, 9.17)),
    "push -200 N at 3 s": (dict(push_force=-200, push_start=3.0), (6.24, None, 6.97)),
    "push -200 N at 5.3 s": (dict(push_force=-200, push_start=5.3), (8.14, None, 6.50)),
    "slope +5": (dict(slope_deg=5), (1.82, 3.43, 3.05)), "slope -5": (dict(slope_deg=-5), (None, None, None)),
    "mass +10%": (dict(mass_scale=1.1), (None, None, None)),
    "mass -10%": (dict(mass_scale=0.9), (None, None, None)),
    "length +10%": (dict(length_scale=1.1), (None, None, None)),
    "length -10%": (dict(length_scale=0.9), (None, None, None)),
}


@pytest.mark.parametrize("what", [pytest.param(w, marks=pytest.mark.slow) if w.startswith(("mass", "length")) else w
                                  for w in FEASIBLE_ROBUSTNESS])  # a scaled robot: its own orbit searched, 15 s
def test_feasible_reading_robustness_as_reported(what):
    """The feasible reading from the walking cycle: each gait walks to 15 s after a push (9.5 s
    or more after it) or 10 s on a slope or a scaled model, or falls when the table says
    (to 0.01 s), and never pulls."""
    over, outcomes = FEASIBLE_ROBUSTNESS[what]
    for case, fall in zip(("braun-nominal", "braun-fast", "braun-slow"), outcomes):
        s, mp = _resolve(case, contact_release="feasible", init_from="cycle", **{k: str(v) for k, v in over.items()})
        end = 15.0 if "push_start" in over else 10.0
        r = run(case, s, mp, steps=None, duration=end)
        if fall is None:
            assert r.status == "walking", (case, r.reason)
        else:
            assert r.status == "fell" and abs(r.t[-1] - fall) < 0.01, (case, r.reason)
        assert r.extra["pulling_force_share"] == 0.0


@pytest.mark.parametrize("case,walks", [("braun-nominal", False), ("braun-fast", False), ("braun-slow", True)])
def test_uphill_five_degrees_from_rest(case, walks):
    """+5 deg: only the slow gait walks 10 s from rest (nominal falls at 3.9 s, fast at 4.5 s;
    nominal walks +3 deg).  Reported as measured, docs/modelling.md."""
    s, mp = _resolve(case, slope_deg="5")
    r = run(case, s, mp, steps=None, duration=10.0)
    assert (r.status == "walking") == walks, r.reason


@pytest.mark.parametrize("case,walks", [("braun-nominal", True), ("braun-fast", False)])
def test_uphill_five_degrees_from_steady_walking(case, walks):
    """Flat to +5 deg at the first heel strike after 10 s (slope_start=10): nominal walks on
    (to 40 s measured), fast falls 5.9 s after the change (15.9 s).  Reported as measured."""
    s, mp = _resolve(case, slope_deg="5", slope_start="10")
    r = run(case, s, mp, steps=None, duration=21.0)
    assert (r.status == "walking") == walks, r.reason
    if walks:
        assert r.steps[-1].t_end > 19.5


def test_slope_change_grows_at_heel_strikes():
    """slope_start > 0: the ground is flat before the change, then the slope grows by one share
    per heel strike (slope_steps) to slope_deg."""
    from bipedsim.braun.walker import BraunWalk, Mode

    s, mp = _resolve("braun-nominal", slope_deg="5", slope_start="10", slope_steps="4")
    walk = BraunWalk(s, mp)
    slopes = [np.degrees(walk.slope_of(Mode(frozenset(), (1, 3), 0, k))) for k in range(6)]
    np.testing.assert_allclose(slopes, [0, 1.25, 2.5, 3.75, 5, 5])
    i = list(walk.model.parameter_info).index("slope_deg")
    assert walk.p_of(Mode(frozenset(), (1, 3), 0, 2))[i] == pytest.approx(2.5)
    s0, _ = _resolve("braun-nominal", slope_deg="5")  # slope_start = 0: the slope from the start
    assert np.degrees(BraunWalk(s0, mp).slope_of(Mode(frozenset(), (1, 3), 0))) == pytest.approx(5)


def test_hip_spring_in_the_upper_body_frame_acts_on_the_hip_joint_angle(model):
    """hip_rel = 1: turning the upper body and the right thigh together leaves the right hip
    spring's generalized force unchanged; hip_rel = 0 (the paper's inertial frame) does not."""
    from bipedsim.braun.system import C_INDEX

    q = np.array([0, 1.24, 1.4, 1.86, 1.86, 0, 1.23, 1.23, 0.0])
    dq = np.zeros(9)
    dq[[2, 3]] = 0.1
    for rel, same in ((1.0, True), (0.0, False)):
        c = NO_GAINS.copy()
        c[C_INDEX["right_k_hip"]], c[C_INDEX["right_theta_l"]] = 750, np.radians(68)
        c[C_INDEX["right_hip_rel"]] = rel
        a, b = gauss(model, q, np.zeros(9), [], c)["Qd"], gauss(model, q + dq, np.zeros(9), [], c)["Qd"]
        assert np.allclose(a, b, atol=1e-9) == same


SPEED_READINGS = {  # docs/modelling.md, "Readings tried": 10 s mean speeds N / F / S (None: does not walk 10 s)
    "R1": ({}, (0.793, 0.844, 0.695)),
    "heel release at 20 N": (dict(release_force_heel=20), (0.778, 0.823, 0.694)),
    "b_hip_s1 = 250": (dict(b_hip_s1=250), (0.903, 0.946, 0.806)),
    "ankle mid-foot a = b = l4/2": (dict(foot_toe=0.1368, foot_heel=0.1368), (0.863, 0.915, 0.762)),
    "swing hip on the upper body (states 3, 4)": (dict(hip_rel_s3=1, hip_rel_s4=1), (None, None, 0.691)),
}


@pytest.mark.parametrize("reading", SPEED_READINGS)
def test_speed_readings_as_tabulated(reading):
    over, speeds = SPEED_READINGS[reading]
    for case, v in zip(("braun-nominal", "braun-fast", "braun-slow"), speeds):
        s, mp = _resolve(case, **{k: str(x) for k, x in over.items()})
        r = run(case, s, mp, steps=None, duration=10.0)
        assert (r.status == "walking") == (v is not None), (case, r.reason)
        if v is not None:
            assert r.extra["mean_speed"] == pytest.approx(v, abs=0.003), case


def test_live_steps_equal_the_final_ones_and_partial_steps_are_left_out():
    """on_step is called as each heel strike ends a step, with the record the finished run
    gives; the partial step at the end is not a step (reported apart)."""
    s, mp = _resolve("braun-fast")
    live = []
    r = run("braun-fast", s, mp, steps=None, duration=4.0, on_step=live.append)
    assert live == r.steps and len(live) >= 4
    assert [st.t_end for st in r.steps[:-1]] == [k["t"] for k in r.extra["strikes"]]
    assert r.steps[-1].t_end < 4.0 and all(st.step_length > 0 for st in r.steps)
    part = r.extra["partial_step"]
    assert part["t_start"] == r.steps[-1].t_end and part["t_end"] == 4.0


@pytest.mark.parametrize("reading", ["desired", "feasible"])
def test_same_inputs_give_the_same_numbers(reading):
    s, mp = _resolve("braun-slow", contact_release=reading, init_from="rest" if reading == "desired" else "cycle")
    a = run("braun-slow", s, mp, steps=None, duration=1.5)
    b = run("braun-slow", s, mp, steps=None, duration=1.5)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.torques, b.torques)


def test_feasible_reading_walks_from_the_cycle_without_a_pulling_force():
    """The physically consistent variant: started on the walking cycle it walks, and no real
    normal force, knee-stop moment or normal impulse pulls (measured: 0 over 30 s in all three
    gaits), here with a friction cone of 0.6 on each foot; the stance-knee latch's impulses at
    impacts are reported (-0.13 N m s measured)."""
    s, mp = _resolve("braun-nominal", contact_release="feasible", init_from="cycle", friction_limit=0.6)
    r = run("braun-nominal", s, mp, steps=None, duration=4.0)
    e = r.extra
    assert r.status == "walking", r.reason
    Fx, Fz = r.forces[:, [0, 2]], r.forces[:, [1, 3]]
    assert np.all(np.abs(Fx) <= 0.6 * Fz + 1e-6)  # a foot in the air carries nothing: 0 <= 0
    assert e["initial_state_source"]["from"] == "cycle" and e["initial_state_source"]["residual"] < 1e-6
    assert e["pulling_force_share"] == 0.0 and e["worst_pulling_force"] >= -1e-6
    assert e["worst_pulling_knee_moment"] >= -1e-6 and e["worst_pulling_normal_impulse"] >= -1e-9
    assert -1.0 < e["worst_pulling_knee_impulse"] <= 0.0
    assert e["qp_infeasible_calls"] == 0 and e["inconsistent_contact_events"] == 0
    assert len(r.steps) >= 4 and 0.6 < e["mean_speed"] < 1.0
    # the reported torques are the feasible ones: the real forces they give push at every sample,
    # and the active items stay on their constraints (the numpy integration of the QP's motion)
    lam, active = e["lambda"], e["active"]
    model = bipedsim.load_model("braun7", **r.params)
    for k in ITEMS:
        on = active[:, ITEMS.index(k)]
        assert lam[on, ITEM_ROW[k]].min(initial=0.0) >= -1e-6
        side, part = k.split("_")
        if part == "knee":
            i = 3 if side == "right" else 6
            gaps = r.x[on, i] - r.x[on, i + 1]
        else:
            gaps = np.array([model.point_position(k, x[:9])[1] for x in r.x[on][::10]])
        # an impact takes place gap_allowance (1e-6 m) below the ground; the rows then hold there
        assert np.abs(gaps).max(initial=0.0) < float(s["gap_allowance"]) + 1e-9, k


@pytest.mark.parametrize("mu", [0.0, 0.6])
def test_feasible_c_step_solves_the_same_qp_as_numpy(mu):
    """feasible.c (the QP, the null-space split, the bounds in C) gives the numpy path's state
    derivative, torques, forces and binding bounds at the states of a feasible walk (measured
    8e-14 relative)."""
    from bipedsim.braun.feasible_loop import FeasibleSteps
    from bipedsim.braun.walker import BraunWalk

    s, mp = _resolve("braun-nominal", contact_release="feasible", init_from="cycle", friction_limit=mu)
    r = run("braun-nominal", s, mp, steps=None, duration=2.0, in_c=False)
    walk = BraunWalk(s, mp)
    steps = FeasibleSteps(walk.model, float(s["watch_omega"]), mu)
    modes = {}
    for name in set(r.phase):  # the modes by name, as the run made them
        bits, states = name[1:7], (int(name[9]), int(name[11]))
        watch = name.split("-w")[1] if "-w" in name else "000000"
        modes[name] = Mode(frozenset(k for k, b in zip(ITEMS, bits) if b == "1"), states, 0, 0,
                           frozenset(k for k, b in zip(ITEMS, watch) if b == "1"))
        assert modes[name].name == name
    worst = 0.0
    for i in range(0, len(r.t), 3):
        mode, x = modes[r.phase[i]], r.x[i]
        p, c = walk.p_of(mode), walk.control_vector(mode)
        ref = walk.system.feasible_motion(x[:9], x[9:], p, c, mode.items, mode.watch)
        got = steps.outputs(x, p, c, row_mask(mode.items), steps.spec(mode.items, mode.watch))
        np.testing.assert_array_equal(got["xdot"][:9], x[9:])
        for a, b in ((got["xdot"][9:], ref["qdd"]), (got["u"], ref["u"]), (got["lam"], ref["lam"])):
            worst = max(worst, np.abs(a - b).max() / max(1.0, np.abs(b).max()))
        assert got["qp_binding"] == bool(ref["qp"].active)
    assert worst < 1e-11
    # a non-finite state gives a non-finite derivative (the engine then stops with "non-finite
    # state"), never a finite guess
    mode = next(iter(modes.values()))
    bad = steps.rhs(np.full(18, np.nan), walk.p_of(mode), walk.control_vector(mode), row_mask(mode.items),
                    steps.spec(mode.items, mode.watch))
    assert np.isnan(bad).all() and steps.infeasible_calls >= 1


@pytest.mark.parametrize("reading", ["desired", "feasible"])
def test_c_inner_loop_agrees_with_the_python_engine(reading):
    """The C inner loop (and, under the feasible reading, its C step) against every step in
    Python: the same events at the same times and states (measured: 2e-10 s, 3e-9 at the end).
    The feasible torques are piecewise smooth (the QP's working set changes), so round-off
    can move a step size at a kink: sample times may drift apart by ~4e-7 s between events."""
    s, mp = _resolve("braun-nominal", contact_release=reading, init_from="rest" if reading == "desired" else "cycle")
    a = run("braun-nominal", s, mp, steps=None, duration=2.0, in_c=True)
    b = run("braun-nominal", s, mp, steps=None, duration=2.0, in_c=False)
    assert a.status == b.status == "walking" and len(a.events) == len(b.events)
    assert [e.name for e in a.events] == [e.name for e in b.events]
    assert max(abs(ea.t - eb.t) for ea, eb in zip(a.events, b.events)) < 1e-8
    assert max(np.abs(ea.x_plus - eb.x_plus).max() for ea, eb in zip(a.events, b.events)) < 1e-6
    assert np.abs(a.x[-1] - b.x[-1]).max() < 1e-6


@pytest.mark.parametrize("case", ["braun-nominal", "braun-fast", "braun-slow"])
def test_feasible_reading_falls_backwards_from_rest(case):
    """From the printed rest states the mass centre lies behind the stance foot, and forces that
    only push cannot carry it forward: the feasible reading falls backwards (measured 0.8-2.0 s)."""
    s, mp = _resolve(case, contact_release="feasible")
    r = run(case, s, mp, steps=None, duration=4.0)
    assert r.status == "fell" and r.t[-1] < 2.5
    assert r.x[-1, 0] < r.x[0, 0] - 0.1  # the upper body went backwards
    assert r.extra["pulling_force_share"] == 0.0


def test_readings_command_compares_every_reading_on_every_gait(tmp_path):
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "bipedsim", "readings", "--duration", "1.5", "--json",
                          str(tmp_path / "r.json")], capture_output=True, text=True, check=True)
    rows = json.loads((tmp_path / "r.json").read_text())["runs"]
    assert len(rows) == 15 and {r["reading"] for r in rows} >= {"desired", "physical", "feasible, from the cycle"}
    by = {(r["case"], r["reading"]): r for r in rows}
    for case in CASES:
        assert by[case, "desired"]["status"] == "walking" and by[case, "desired"]["pulling_force_share"] > 0.3
        assert by[case, "physical"]["status"] == "fell"
        assert by[case, "feasible, from the cycle"]["status"] == "walking"
        assert by[case, "feasible, from the cycle"]["pulling_force_share"] == 0.0
        assert case in out.stdout


def test_physical_reading_reports_its_fall_with_time_and_cause():
    s, mp = _resolve("braun-nominal", contact_release="physical")
    r = run("braun-nominal", s, mp, steps=None, duration=10.0)
    # the generic walker's fall reason: time, step, mode and the guard's declared message
    assert r.status == "fell" and re.match(r"t = \d+\.\d{4} s, step 1 \(c[01]+-R\dL\d-p\d\): the upper body", r.reason)
    assert r.events[-1].info == {"guard": "upper_body_low"} and r.events[-1].next_phase is None
    assert r.extra["contact_release"] == "physical"


def test_steps_stop_the_run():
    s, mp = _resolve("braun-nominal")
    r = run("braun-nominal", s, mp, steps=3, duration=None)
    assert r.status == "walking" and "3 steps" in r.reason


def test_bad_input_names_the_value():
    with pytest.raises(ValueError, match="contact_release"):
        _resolve("braun-nominal", contact_release="sticky")
    with pytest.raises(ValueError, match="unknown case"):
        _resolve("braun-walk")
    with pytest.raises(ValueError, match="mass_scale"):
        _resolve("braun-nominal", mass_scale="-1")
    s, mp = _resolve("braun-nominal")
    with pytest.raises(ValueError, match="steps"):
        run("braun-nominal", s, mp, steps=0, duration=None)
    with pytest.raises(ValueError, match="duration"):
        run("braun-nominal", s, mp, steps=None, duration=float("nan"))
    with pytest.raises(ValueError, match=r"start\['x'\] must be 18 finite numbers"):
        run("braun-nominal", s, mp, duration=1.0, start={"x": [0.0] * 9, "states": (1, 3)})
    with pytest.raises(ValueError, match=r"start\['states'\]"):
        run("braun-nominal", s, mp, duration=1.0, start={"x": np.zeros(18), "states": (1, 5)})
    with pytest.raises(ValueError, match="init_from"):
        _resolve("braun-nominal", init_from="standing")
    s, mp = _resolve("braun-nominal", init_from="cycle", contact_release="physical")  # it falls: no gait to start on
    with pytest.raises(ValueError, match="init_from=cycle: no periodic gait of braun-nominal"):
        run("braun-nominal", s, mp, duration=1.0)


def test_initial_state_correction_is_small_and_consistent(model):
    from bipedsim.braun.walker import initial_state

    for case in CASES:
        system, s = _system(model)
        s = dict(s) | CASES[case]
        printed, q, eq = initial_state(BraunSystem(model, s), s)
        assert np.abs(q - printed).max() < 5e-3  # the printed values are rounded to 0.01
        rows, _, _ = system.rows(q, np.zeros(9))
        assert max(abs(rows[ITEM_ROW[k]]) for k in eq) < 1e-12
        assert min(rows[ITEM_ROW[k]] for k in ITEMS) > -1e-9


def test_figures_are_written(tmp_path):
    from bipedsim.plotting.braun import figures

    s, mp = _resolve("braun-nominal")
    r = run("braun-nominal", s, mp, steps=None, duration=1.0)
    paths = figures(r, tmp_path)
    assert len(paths) == 4 and all(p.exists() and p.stat().st_size > 1000 for p in paths)


def test_model_error_controller_computes_with_its_model_plant_moves_with_its_own(model):
    """Model error (controller_mass_scale, controller_length_scale; p_c at the end of c): eq. (7)'s
    torques and the desired motion (eq. 4 driven by Q_d) are those of the controller's model (the
    same functions evaluated on that model alone), the real motion is the plant's eq. (4) under those
    torques, the gaps are the plant's.  Uniform scales leave eq. (7)'s u unchanged (G = E'PE and
    E'PQ_d scale alike: dimensional invariance, and eq. (7) has no gravity term) but change the
    desired motion; a non-uniform error (the upper body's mass alone) changes u too."""
    from bipedsim.braun.walker import scaled

    rng = np.random.default_rng(31)
    n_gains = len(C_TABLE) - model.p.size
    uniform = model.with_params(**scaled(dict(model.params), 1.1, 0.9))
    heavy_body = model.with_params(upper_body_mass=1.1 * model.params["upper_body_mass"])
    for ctrl, u_changes in ((uniform, False), (heavy_body, True)):
        c_err = np.r_[C_TABLE[:n_gains], ctrl.p]
        for name in ("right_toe", "right_heel", "right_toe_knee", "knees"):  # underactuated modes
            rows = MODES[name]
            for _ in range(3):
                q, qd = state_in_mode(model, rng, rows)
                d, own, exact = (gauss(model, q, qd, rows, c_err), gauss(ctrl, q, qd, rows, c_err),
                                 gauss(model, q, qd, rows))
                for k in ("u", "qdd_d", "lam_d"):
                    np.testing.assert_allclose(d[k], own[k], rtol=1e-10, atol=1e-8)
                assert np.abs(d["qdd_d"] - exact["qdd_d"]).max() > 1e-5 * np.abs(exact["qdd_d"]).max()
                change = np.abs(d["u"] - exact["u"]).max() / np.abs(exact["u"]).max()
                assert change > 1e-4 if u_changes else change < 1e-11
                _, _, _, qdd0, qdd_u, *_, lam0_real, lam_u_real = (o.copy() for o in model.functions["gauss_affine"](
                    q, qd, model.p, C_TABLE, np.isin(np.arange(10), rows).astype(float)))
                np.testing.assert_allclose(d["qdd"], qdd0[:, 0] + qdd_u @ d["u"], rtol=1e-9, atol=1e-8)
                np.testing.assert_allclose(d["lam"], lam0_real[:, 0] + lam_u_real @ d["u"], rtol=1e-9, atol=1e-7)
                np.testing.assert_allclose(d["rows"], exact["rows"], atol=1e-14)


def _walk(case, duration, changes=(), **overrides):
    settings, params = SettingsTable(SETTINGS, CASES, bipedsim.load_model("braun7").parameter_info).resolve(
        case, overrides)
    return run(case, settings, params, duration=duration, changes=changes)


def test_at_changes_are_checked_before_the_run(capsys):
    """--at as --set: an unknown or not-changeable name (initial state, model, tolerance, fall
    threshold), a bad value or a negative time is a ValueError naming it, exit 2 on the command line."""
    from bipedsim.cli import main

    for change, message in (((1, "init_theta", 1.4), "cannot change during a run"),
                            ((1, "mass_scale", 1.1), "cannot change during a run"),
                            ((1, "rtol", 1e-6), "cannot change during a run"),
                            ((1, "nope", 1), "unknown setting"), ((1, "k_hip_s1", "x"), "'x'"),
                            ((-1, "theta_b", 80), "time of theta_b = -1 must be >= 0"), ((float("nan"), "theta_b", 80), "nan"),
                            ((1, "contact_release", "nope"), "cannot change")):
        with pytest.raises(ValueError, match=message):
            _walk("braun-nominal", 1.0, [change])
    assert main(["run", "braun-nominal", "--at", "2", "y_fall=0.5"]) == 2
    err = capsys.readouterr()
    assert "y_fall" in err.err and "k_hip_s1" in err.err and "theta_b" in err.err and err.out == ""
    assert main(["run", "braun-nominal", "--at", "2", "theta_b"]) == 2
    assert "TIME NAME=VALUE" in capsys.readouterr().err


def test_at_applies_at_the_first_heel_strike_after_its_time_and_is_recorded():
    """A change requested at 2 s acts from the first heel strike at or after 2 s: the run is the
    unchanged one until then (same samples) and differs after; the JSON's changes and the step that
    starts there say so."""
    from bipedsim import analysis

    base = _walk("braun-nominal", 4.0)
    changed = _walk("braun-nominal", 4.0, [(2.0, "k_hip_s1", 800.0), (2.0, "theta_b", 82.5)])
    starts = [s.t_start for s in base.steps]
    k = next(i for i, t in enumerate(starts) if t >= 2.0)
    changes = analysis.summary(changed)["changes"]
    assert [(c["name"], c["value"], c["step"]) for c in changes] == [("k_hip_s1", 800.0, k + 1),
                                                                       ("theta_b", 82.5, k + 1)]  # steps from 1
    assert all(c["t_applied"] == pytest.approx(starts[k], abs=1e-9) and c["t_requested"] == 2.0 for c in changes)
    before = base.t <= starts[k]
    n = before.sum()
    np.testing.assert_array_equal(changed.t[:n], base.t[:n])
    np.testing.assert_array_equal(changed.x[:n], base.x[:n])
    unchanged_end = np.array([np.interp(changed.t[-1], base.t, col) for col in base.x.T])
    assert np.abs(changed.x[-1] - unchanged_end).max() > 1e-3  # the change changed the walk
    marked = [s.k for s in changed.steps if s.extra.get("changes")]
    assert marked == [k + 1] and changed.steps[k].extra["changes"] == ["k_hip_s1=800", "theta_b=82.5"]
    assert analysis.summary(base)["changes"] == []


@pytest.mark.parametrize("target, k_hip, theta_b", [("braun-fast", 800.0, 82.5), ("braun-slow", 655.0, 87.5)])
def test_gait_transition_settles_at_the_target_gaits_speed(target, k_hip, theta_b):
    """§IV: "by changing k_d2 and theta_b one can obtain safe and smooth transitions": nominal, then
    the target gait's k_d2 (state 1) and theta_b from the first heel strike after 10 s, walks to 25 s
    and its 20-25 s speed is the target gait's own to 1% (measured 0.1% / 0.2%), 4% away from nominal."""
    def v(r, a, b):
        return (np.interp(b, r.t, r.x[:, 0]) - np.interp(a, r.t, r.x[:, 0])) / (b - a)

    own, nominal = _walk(target, 25.0), _walk("braun-nominal", 25.0)
    switched = _walk("braun-nominal", 25.0, [(10.0, "k_hip_s1", k_hip), (10.0, "theta_b", theta_b)])
    assert switched.status == "walking" and switched.t[-1] == pytest.approx(25.0)
    assert v(switched, 20, 25) == pytest.approx(v(own, 20, 25), rel=0.01)
    assert abs(v(switched, 20, 25) / v(nominal, 20, 25) - 1) > 0.04


@pytest.mark.parametrize("theta0", [0.8, 1.3, 1.8])
def test_upper_body_converges_from_other_initial_angles(theta0):
    """Fig. 8: from upper-body angles theta(0) away from the printed 1.5 rad the nominal gait walks
    10 s and the upper body settles (per-step mean within 1 deg of the last step's) within 9 steps
    (measured 3-9 over 0.5-2.5 rad) on the angle it settles on from 1.5 rad (81.8 deg) to 0.5 deg."""
    r = _walk("braun-nominal", 10.0, init_theta=theta0)
    body = r.extra["upper_body_angle_deg"]
    assert r.status == "walking" and r.t[-1] == pytest.approx(10.0)
    assert body["settled_after_steps"] is not None and body["settled_after_steps"] <= 9
    assert body["final_mean"] == pytest.approx(81.8, abs=0.5)
    assert abs(np.degrees(r.x[0, 2]) - body["final_mean"]) > 5  # it starts away from the settled posture
