"""The closed-loop Jacobians by differentiating the equations (codegen/control.py ClosedLoopEquations,
codegen/models/braun7_control.py closed_loop_jacobian) equal forward AD through the solves.

The generated Functions are evaluated in CasADi's virtual machine (the serialized ones the
compiled library is made from; test_bench checks the compiled library computes the same and
holds these Jacobians to the 50-digit reference); forward AD is CasADi's, of the runtime's own
serialized closed loop, made here.
"""

from __future__ import annotations

import casadi as cs
import numpy as np
import pytest

import bipedsim
from bipedsim.backend import DERIVATIVES, load_functions

TOL = 1e-12  # relative to the Jacobian's largest entry: rounding only


def rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b)))


def forward_ad(f, n_wrt: int) -> cs.Function:
    """d(output 0)/d(the first n_wrt inputs) of a serialized Function, by CasADi's forward AD."""
    ins = f.mx_in()
    return cs.Function("ad", ins, [cs.jacobian(f.call(ins)[0], cs.vertcat(*ins[:n_wrt]))])


@pytest.fixture(scope="module")
def olensek_states():
    """Settled case3 states of ss_left and ds_left, and perturbations of each (states and controller)."""
    from bipedsim.olensek.bench import settled_states

    rng = np.random.default_rng(3)
    out = []
    for phase, (x, t, c) in settled_states(walk_steps=6).items():
        out.append((phase, x, t, c))
        for _ in range(2):
            out.append((phase, x + rng.normal(0, 0.02, x.shape), t + 0.01, c * rng.uniform(0.98, 1.02, c.shape)))
    return out


def test_olensek8_jacobian_by_the_equations_equals_forward_ad(olensek_states):
    model = bipedsim.load_model("olensek8")
    _, vm = load_functions("olensek8", "casadi", DERIVATIVES)
    _, vm_main = load_functions("olensek8", "casadi")
    n = model.n
    ad = {phase: forward_ad(vm_main[f"{phase}_closed_loop"]._f, 2) for phase in ("ss_left", "ds_left")}
    for phase, x, t, c in olensek_states:
        inputs = [x[:n], x[n:], np.array([t]), model.p, c]
        J, J_ad = vm[f"{phase}_jacobian"](*inputs)[0], np.array(ad[phase](*inputs))
        assert np.all(np.isfinite(J))
        assert rel(J, J_ad) < TOL, phase
        np.testing.assert_array_equal(J[:n], np.hstack([np.zeros((n, n)), np.eye(n)]))  # d qd / dx


def test_olensek8_sensitivities_by_the_equations_equal_ad_of_the_closed_loop(olensek_states):
    """<phase>_jacobian_tc: d xdot/d(t, c) and d(w . lam)/d(q, qd, t, c) against the VM's AD of
    the runtime's own closed loop."""
    model = bipedsim.load_model("olensek8")
    _, vm = load_functions("olensek8", "casadi", DERIVATIVES)
    _, vm_main = load_functions("olensek8", "casadi")
    n = model.n
    for phase, x, t, c in olensek_states:
        f = vm_main[f"{phase}_closed_loop"]._f
        q, qd, tt, p, cc = (cs.MX.sym(k, f.size1_in(i)) for i, k in enumerate(("q", "qd", "t", "p", "c")))
        out = f(q, qd, tt, p, cc)
        xdot, lam = out[0], out[2]
        w = cs.MX.sym("w", lam.shape[0])
        ad = cs.Function("ad", [q, qd, tt, p, cc, w],
                         [cs.jacobian(xdot, cs.vertcat(tt, cc)),
                          cs.jtimes(lam, cs.vertcat(q, qd, tt, cc), w, True).T])
        inputs = [x[:n], x[n:], np.array([t]), model.p, c]
        weights = np.linspace(-1.0, 1.0, lam.shape[0])
        tc = vm[f"{phase}_jacobian_tc"]
        got = tc(*inputs, weights) if tc._f.n_in() == 6 else tc(*inputs)
        dtc, dwlam = (np.array(v) for v in ad(*inputs, weights))
        assert rel(got[2], dtc) < TOL, phase
        if tc._f.n_in() == 6:  # double support: the take-off guard's force
            assert rel(got[3], dwlam) < TOL, phase


@pytest.fixture(scope="module")
def braun_states():
    """braun7 walking states: the middle of every contact mode of a braun-nominal and a braun-slow walk."""
    from bipedsim.cases import settings_table, walker_for

    out = {}
    for case in ("braun-nominal", "braun-slow"):
        settings, params = settings_table(case).resolve(case, {})
        r = walker_for(case).run(case, settings, params, steps=None, duration=3.0)
        bounds = [a for a, _ in r.entries] + [len(r.t)]
        for k, (a, name) in enumerate(r.entries):
            inputs = r.extra["mode_inputs"][name]
            key = inputs["m"].tobytes()
            if key not in out and bounds[k + 1] > a:
                i = (a + bounds[k + 1] - 1) // 2
                out[key] = (r.x[i].copy(), float(r.t[i]), inputs["p"], inputs["c"], inputs["m"])
    return list(out.values())


def test_braun7_jacobian_by_the_equations_equals_forward_ad(braun_states):
    """Every contact set the gaits visit, with the single-model loop and with the controller's model
    5 % off the plant's (eq. 7 on p_c, eq. 4 on p)."""
    _, vm = load_functions("braun7", "casadi", DERIVATIVES)
    _, vm_main = load_functions("braun7", "casadi")
    ad = forward_ad(vm_main["gauss_closed_loop"]._f, 1)
    assert len(braun_states) >= 5  # several contact sets: one foot, both, heel or toe only
    n_params = len(bipedsim.load_model("braun7").p)
    for x, t, p, c, m in braun_states:
        for scale in (1.0, 1.05):
            cc = c.copy()
            cc[-n_params:] *= scale
            inputs = [x, np.array([t]), p, cc, m]
            J, J_ad = vm["gauss_jacobian"](*inputs)[0], np.array(ad(*inputs))
            assert np.all(np.isfinite(J))
            assert rel(J, J_ad) < TOL, (m, scale)


def test_square_solver_applies_one_factorization_to_every_column():
    """The output rows' solve used for the value and the derivatives' columns (codegen/control.py)."""
    from codegen.control import square_solver

    rng = np.random.default_rng(0)
    A_num, C_num = rng.normal(size=(5, 5)), rng.normal(size=(5, 7))
    A, C = cs.SX.sym("A", 5, 5), cs.SX.sym("C", 5, 7)
    solve, cond = square_solver(A)
    f = cs.Function("f", [A, C], [solve(C), cond])
    X, k = f(A_num, C_num)
    np.testing.assert_allclose(np.array(X), np.linalg.solve(A_num, C_num), rtol=1e-12, atol=1e-12)
    R = np.linalg.qr(A_num, mode="r")
    assert float(k) == pytest.approx(np.min(np.abs(np.diag(R))) / np.max(np.abs(np.diag(R))), rel=1e-12)


def test_braun7_torque_derivative_by_the_equations_equals_forward_ad(braun_states):
    """eq. (7)'s du/dx, built on the symbolic side as gauss_jacobian is: in double support its
    tie-break term d(Z Z^T)/dx u (the null space of self-equilibrated contact forces turning with
    the legs) is part of du, though not of the plant's q_dd (it lies in null(P E))."""
    from codegen.__main__ import derive, discover
    from codegen.export import SXModel
    from codegen.models import braun7_control

    sxm = SXModel(derive(discover()["braun7"].model.MODEL))
    c = cs.SX.sym("c", len(braun7_control.CONTROL_PARAMS) + sxm.p.shape[0])
    m = cs.SX.sym("m", len(braun7_control.ROWS))
    out, equations = braun7_control.gauss_dynamics(sxm, c, m)
    x = cs.vertcat(sxm.q, sxm.qd)
    _, du = braun7_control.closed_loop_jacobian(sxm, c, m, out, equations)
    f = cs.Function("du", [x, sxm.p, c, m], [du, cs.jacobian(out["u"], x), out["null_penalty"]])
    n_params = sxm.p.shape[0]
    tie_break = 0
    for x0, _, p, c0, m0 in braun_states:
        for scale in (1.0, 1.05):
            cc = c0.copy()
            cc[-n_params:] *= scale
            got, ad, ZZ = (np.array(v) for v in f(x0, p, cc, m0))
            assert rel(got, ad) < TOL, (m0, scale)
            tie_break += np.linalg.matrix_rank(ZZ, tol=1e-9) > int(m0[8] + m0[9])  # contact internal forces
    assert tie_break > 0  # some visited set has the contact part of the null space


def test_braun7_specialized_jacobians_equal_the_masked_one(braun_states):
    """gauss_jacobian_m<mask> (the mask and p_c = p substituted, CasADi's folding) gives the masked
    Jacobian's numbers at the visited states of its mask, bit for bit (x 1 and x + 0 are exact)."""
    from bipedsim.braun.system import specialization

    _, vm = load_functions("braun7", "casadi", DERIVATIVES)
    checked = 0
    for x, t, p, c, m in braun_states:
        suffix = specialization(m, p, c)
        if suffix:
            inputs = [x, np.array([t]), p, c, m]
            np.testing.assert_array_equal(vm["gauss_jacobian" + suffix](*inputs)[0], vm["gauss_jacobian"](*inputs)[0])
            checked += 1
    assert checked >= 5
