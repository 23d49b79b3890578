"""The benchmark measures what it claims: the C loop runs the same function as Python."""

import numpy as np
import pytest

import bipedsim
from bipedsim.backend import compiler, shared_library
from bipedsim.bench.timing import build_harness, c_loop_ns, median_time

from .conftest import MODEL_NAMES

pytestmark = pytest.mark.skipif(compiler() is None, reason="needs a C compiler")


@pytest.mark.parametrize("name, fname", [("olensek8", "constrained_dynamics_left_stance"),
                                         ("braun7", "forward_dynamics")])
def test_c_harness_computes_the_python_values(tmp_path, name, fname):
    model = bipedsim.load_model(name)
    rng = np.random.default_rng(0)
    args = {"q": rng.uniform(-1, 1, model.n), "qd": rng.normal(0, 1, model.n), "u": rng.normal(0, 5, model.m),
            "p": model.p}
    f = model.functions[fname]
    from bipedsim.generated import model_entry

    spec = model_entry(name)["functions"][fname]
    inputs = [args[k] for k, _ in spec["inputs"]]
    ns, values = c_loop_ns(build_harness(tmp_path), shared_library(name), spec["symbol"], inputs, 10)
    assert ns > 0
    np.testing.assert_allclose(values, np.ravel(f(*inputs)[0], order="F"), rtol=1e-13, atol=1e-13)


def test_median_time_counts_calls():
    calls = []
    median_time(lambda: calls.append(1), reps=10, batches=3)
    assert len(calls) == 1 + 30


# --- the compared methods are right (so a fast but wrong one cannot look good) ------------

@pytest.fixture(scope="module")
def phase_states():
    from bipedsim.olensek.bench import settled_states

    return settled_states(walk_steps=6)


@pytest.fixture(scope="module")
def derivatives_vm():
    from bipedsim.backend import DERIVATIVES, load_functions

    return load_functions("olensek8", "casadi", DERIVATIVES)[1]


def test_closed_loop_jacobians_agree(phase_states, derivatives_vm):
    """Compiled AD (same Function in the VM), finite differences and the 50-digit reference."""
    from bipedsim.backend import load_functions
    from bipedsim.bench.jacobians import _fd_python, rel_err
    from bipedsim.bench.precision import reference_jacobian

    model = bipedsim.load_model("olensek8")
    _, vm_main = load_functions("olensek8", "casadi")
    for phase, (x, t, c) in phase_states.items():
        inputs = [x[:10], x[10:], np.array([t]), model.p, c]
        ref = reference_jacobian(vm_main[f"{phase}_closed_loop"]._f, inputs)
        ad = derivatives_vm[f"{phase}_jacobian"](*inputs)[0]
        assert rel_err(ad, ref) < 1e-11
        central = _fd_python(model.functions[f"{phase}_closed_loop"], inputs, 2, 6e-6, True)
        assert rel_err(central, ref) < 1e-5
        assert rel_err(central, ref) > 100 * rel_err(ad, ref)  # what the benchmark reports as more accurate


def test_lie_derivative_methods_agree(phase_states, derivatives_vm):
    from bipedsim.bench.jacobians import _fd_python, _numeric_f_g, rel_err

    model = bipedsim.load_model("olensek8")
    for phase, (x, t, c) in phase_states.items():
        q, qd = x[:10], x[10:]
        inputs = [q, qd, np.array([t]), model.p, c]
        _, _, Lf2h, LgLfh = (o.copy() for o in derivatives_vm[f"{phase}_lie"](*inputs))
        _, H, _, drift = derivatives_vm[f"{phase}_output_terms"](*inputs)
        f, g = _numeric_f_g(model, phase, q, qd)
        assert rel_err(H @ g, LgLfh) < 1e-9  # FROST's composition
        assert rel_err(H @ f + drift[:, 0], Lf2h[:, 0]) < 1e-9
        dLfh = _fd_python(lambda *a: [derivatives_vm[f"{phase}_lie"](*a)[1]], inputs, 3, 6e-6, True)
        assert rel_err(dLfh[:, 10:20] @ g, LgLfh) < 1e-5


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_pinocchio_aba_derivatives_agree_with_compiled(name):
    pytest.importorskip("pinocchio")
    from bipedsim.backend import DERIVATIVES, load_functions
    from bipedsim.bench.pinocchio_models import builder

    model = bipedsim.load_model(name)
    ref = builder(name)(dict(model.params), model.coordinates)
    jac = load_functions(name, "casadi", DERIVATIVES)[1]["forward_dynamics_jacobian"]
    rng = np.random.default_rng(5)
    q, qd, u = rng.uniform(-0.5, 0.5, model.n), rng.normal(0, 1, model.n), rng.normal(0, 10, model.m)
    J_pin = ref.aba_derivatives(q, qd, model.input_matrix(q) @ u)
    J = jac(q, qd, u, model.p)[0]
    assert np.max(np.abs(J - J_pin)) < 1e-9 * max(1.0, np.max(np.abs(J_pin)))


def test_c_finite_differences_match_python(tmp_path, phase_states):
    from bipedsim.bench.jacobians import _fd_python
    from bipedsim.generated import model_entry

    model = bipedsim.load_model("olensek8")
    x, t, c = phase_states["ss_left"]
    inputs = [x[:10], x[10:], np.array([t]), model.p, c]
    symbol = model_entry("olensek8")["functions"]["ss_left_closed_loop"]["symbol"]
    _, values = c_loop_ns(build_harness(tmp_path), shared_library("olensek8"), symbol, inputs, 1,
                          fd=("central", 2, 6e-6))
    J_py = _fd_python(model.functions["ss_left_closed_loop"], inputs, 2, 6e-6, True)
    np.testing.assert_allclose(values.reshape(20, 20, order="F"), J_py, rtol=1e-9, atol=1e-9)


def test_braun_closed_loop_jacobians_agree():
    from bipedsim.backend import DERIVATIVES, load_functions
    from bipedsim.bench.jacobians import _fd_python, rel_err
    from bipedsim.braun.bench import braun_modes
    from bipedsim.bench.precision import reference_jacobian

    model = bipedsim.load_model("braun7")
    _, vm_main = load_functions("braun7", "casadi")
    jac = load_functions("braun7", "casadi", DERIVATIVES)[1]["gauss_jacobian"]
    for mode, (x, t, p, c, m) in braun_modes(duration=2.0).items():
        inputs = [x, np.array([t]), p, c, m]
        ref = reference_jacobian(vm_main["gauss_closed_loop"]._f, inputs, wrt=1)
        assert rel_err(jac(*inputs)[0], ref) < 1e-11, mode
        central = _fd_python(model.functions["gauss_closed_loop"], inputs, 1, 6e-6, True)
        assert rel_err(central, ref) < 1e-4, mode


def test_lambdify_agrees_with_compiled():
    from bipedsim.backend import DERIVATIVES, load_functions
    from bipedsim.bench.jacobians import rel_err, run_lambdify

    model = bipedsim.load_model("olensek8")
    rng = np.random.default_rng(2)
    q, qd = rng.uniform(-1, 1, model.n), rng.normal(0, 1, model.n)
    out = run_lambdify("olensek8", q, qd, model.p, 2)
    compiled = load_functions("olensek8", "casadi", DERIVATIVES)[1]["bias_forces_jacobian"](q, qd, model.p)[0]
    assert rel_err(np.array(out["value"]), compiled) < 1e-12


# --- the stride map's Jacobian: compiled sensitivities against whole-stride differences -----

def test_stride_map_sensitivities_agree_with_finite_differences():
    """One stride's variational sensitivities (CasADi VM on the derivatives library's Functions,
    no compilation) against central differences of whole strides (eps 1e-4: at rtol 1e-8 the
    default 1e-6 sees the integration's noise, ~6e-4)."""
    from bipedsim.bench.jacobians import multiplier_error, rel_err
    from bipedsim.cases import settings_table
    from bipedsim.olensek.poincare import StrideMap
    from bipedsim.olensek.sensitivity import StrideSensitivity

    settings, params = settings_table("case3").resolve("case3", {})
    sm = StrideMap("case3", settings, params)
    z = sm.settle(10)
    ev, J = StrideSensitivity(sm, backend="casadi").jacobian(z)
    ev_fd, J_fd = sm.multipliers(z, eps=1e-4)
    assert rel_err(J, J_fd) < 1e-4  # the sharp check: measured 3.1e-6 on the human-like gait
    # eigenvalues amplify J's differences (the map is far from normal): the differences' own
    # multipliers move by 1.0e-2 between eps 1e-4 and 1e-5 (integration noise), the sensitivities'
    # lie within 1.6e-4 of those at 1e-4
    assert multiplier_error(ev, ev_fd) < 1e-3
    assert np.max(np.abs(ev)) < 1  # the settled gait is a stable limit cycle


def test_right_phases_mirror_the_left(phase_states, monkeypatch):
    """The sensitivities of the right phases use the legs' mirror symmetry.

    mirror_error is relative to the closed loop's size (max |F|, at least 1).  A mismatch a
    hundredth of the integration tolerance cannot show in any integrated result, and a real
    asymmetry (a wrong sign, a swapped index, the wrong toe held) is of order one; round-off
    alone is ~1e-12 and moves with harmless reordering, so it is no limit."""
    from bipedsim.cases import settings_table
    from bipedsim.olensek import sensitivity

    model = bipedsim.load_model("olensek8")
    rtol = settings_table("case3").resolve("case3", {})[0]["rtol"]
    x, t, c_ss = phase_states["ss_left"]
    _, _, c_ds = phase_states["ds_left"]
    assert sensitivity.mirror_error(model, x, t, c_ss, c_ds) < 1e-2 * rtol
    # the measure sees an asymmetry: without the mirror the right phases do not match the left
    monkeypatch.setattr(sensitivity, "mirror_matrix", lambda model: np.eye(2 * model.n))
    assert sensitivity.mirror_error(model, x, t, c_ss, c_ds) > 1e-3


@pytest.mark.slow
def test_compiled_derivatives_library_matches_its_serialized_functions():
    """The benchmark times the compiled derivatives library (a minute or two to build): it
    must compute what the CasADi VM computes from the same generated functions."""
    from bipedsim.backend import DERIVATIVES, load_functions
    from bipedsim.generated import model_entry

    rng = np.random.default_rng(9)
    for name in MODEL_NAMES:
        model = bipedsim.load_model(name)
        _, compiled = load_functions(name, "compiled", DERIVATIVES)
        _, vm = load_functions(name, "casadi", DERIVATIVES)
        args = {"q": rng.uniform(-1, 1, model.n), "qd": rng.normal(0, 1, model.n), "u": rng.normal(0, 5, model.m),
                "p": model.p, "t": 0.1, "x": rng.normal(0, 1, 2 * model.n)}
        for fname, f in compiled.items():
            spec = model_entry(name)["functions"][fname]["inputs"]
            inputs = [args[k] if k in args else rng.integers(0, 2, size).astype(float) if k == "m"
                      else rng.uniform(0.5, 1.5, size) for k, size in spec]
            for a, b in zip(f(*inputs), vm[fname](*inputs)):
                finite = np.isfinite(b)
                np.testing.assert_array_equal(np.isfinite(a), finite)
                assert np.max(np.abs(a[finite] - b[finite]), initial=0) <= 1e-12 * max(1.0, np.max(np.abs(b[finite]),
                                                                                         initial=0)), fname


# --- the integrator comparison (bipedsim/bench/integrators.py) ---------------------------------

def _pendulum(t, x):
    return np.array([x[1], -np.sin(x[0]) - 0.1 * x[1] + 0.3 * np.cos(1.3 * t)])


def test_comparison_dopri5_is_the_engines():
    """The comparison's DOPRI5 takes the engine's steps: the same step count and end state as
    bipedsim.hybrid.simulate with the same tolerances, h0 and h_max."""
    from bipedsim.bench.integrators import integrate
    from bipedsim.hybrid import Phase, dopri5_step, simulate

    x0 = np.array([1.0, 0.0])
    res = simulate({"p": Phase("p", dopri5_step(_pendulum), lambda x, t: np.empty(0), ())}, None, "p", x0, 0.0, 5.0,
                   rtol=1e-8, atol=1e-10, h0=1e-3, h_max=0.2)
    got = integrate(_pendulum, x0, 0.0, 5.0, 1e-8, 1e-10, 0.2, "dopri5")
    assert got["steps"] == res.stats["n_steps"] and got["rejected"] == res.stats["n_rejected"]
    assert got["rhs_evals"] == 1 + 6 * (res.stats["n_steps"] + res.stats["n_rejected"])
    np.testing.assert_allclose(got["x"], res.x[-1], rtol=0, atol=1e-15)


def test_dop853_meets_its_tolerance_with_fewer_evaluations():
    """DOP853's global error follows its tolerance (a 50-digit-free reference: scipy's DOP853 at
    rtol 1e-13) and at the same error it needs fewer right-hand sides than DOPRI5 on a smooth
    problem without h_max."""
    from scipy.integrate import solve_ivp

    from bipedsim.bench.integrators import compare, global_error, integrate

    x0 = np.array([1.0, 0.0])
    ref = solve_ivp(_pendulum, (0.0, 10.0), x0, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
    errors = [global_error(integrate(_pendulum, x0, 0.0, 10.0, tol, tol * 1e-2, np.inf, "dop853")["x"], ref)
              for tol in (1e-6, 1e-8, 1e-10)]
    assert errors[0] < 1e-5 and errors[1] < 1e-7 and errors[2] < 1e-9 and errors[2] < errors[0] / 100
    r = compare(_pendulum, x0, 0.0, 10.0, 1e-8, 1e-10, np.inf, quick=True)
    assert r["dop853"]["error"] <= r["dopri5"]["error"] and r["rhs_evals_ratio"] < 0.8
    assert r["reference_error"] < 1e-11


def test_target_rows_mark_each_figure_against_its_target():
    """The issue's table: every run's three figures, each model's slowest right-hand side, the
    Jacobian speed-ups over every phase (the slowest named) and codegen, each ok or MISS."""
    from bipedsim.bench import TARGETS, render_runs, target_rows

    run = {"status": "walking", "simulated_s": 10.0, "wall_s": 0.02, "setup_s": 0.1, "realtime_factor": 500.0,
           "run_wall_s": 0.03, "run_realtime_factor": 333.3, "run_wall_over_simulation": 1.5, "realtime_target": 400.0,
           "steps_per_simulated_s": 250.0, "rhs_evals_per_simulated_s": 1600.0}
    phase = {"rhs_c_us": 1.0, "jacobian_c_us": 10.0, "jacobian_python_us": 12.0, "jacobian_fd_central_c_us": 60.0,
             "jacobian_fd_central_python_us": 300.0}
    slow = dict(phase, jacobian_c_us=20.0, jacobian_python_us=20.0, rhs_c_us=2.0)
    r = {"runs": {"a": run}, "closed_loop": {"m": {"p1": phase, "p2": slow}}, "codegen": {"models": {"x": {}}},
         "codegen_seconds": 19.0}
    rows = {t["figure"]: t for t in target_rows(r)}
    assert rows["a: simulation, x real time"]["ok"] and not rows["a: whole run, x real time"]["ok"]
    assert not rows["a: whole run / simulation"]["ok"] and TARGETS["run_wall_over_simulation"] == 1.25
    rhs = next(t for k, t in rows.items() if k.startswith("m closed-loop RHS"))
    assert "p2" in rhs["figure"] and rhs["value"] == 2.0 and not rhs["ok"]
    c = next(t for k, t in rows.items() if k.startswith("Jacobian") and ", C " in k)
    assert "m p2" in c["figure"] and c["value"] == 3.0 and not c["ok"]  # 60 / 20, the slowest phase
    py = next(t for k, t in rows.items() if k.startswith("Jacobian") and "Python" in k)
    assert py["value"] == 15.0 and not py["ok"]
    assert rows["make codegen + compile, 1 models, s"]["ok"]
    assert "MISS" in render_runs(r["runs"])[2]


def test_the_split_run_is_timed_by_parts_that_add_up_to_no_more_than_its_whole():
    """time_split: the parts are the run's own (the C loop's steps and events, the walker's and the
    engine's Python, the analysis maps), no more than the simulation and the run they are part of;
    the wrapped calls are put back afterwards."""
    from bipedsim import batch, hybrid, steploop
    from bipedsim.bench import render_split, time_split
    from bipedsim.braun.walker import BraunWalk
    from bipedsim.cases import settings_table

    originals = (steploop.library().bipedsim_advance, steploop.library().bipedsim_locate, hybrid._guarded,
                 batch.evaluate, BraunWalk.phase)
    for case, kw, walker_calls in (("case3", {"steps": 2, "duration": None}, ()),
                                   ("braun-nominal", {"steps": None, "duration": 1.0}, ((BraunWalk, "phase"),))):
        settings, params = settings_table(case).resolve(case, {})
        s = time_split(case, settings, params, kw, walker_calls)
        assert s["events"] > 0 and s["c_steps_s"] > 0 and s["c_events_s"] > 0 and s["walker_python_s"] > 0
        assert s["c_loop_s"] == s["c_steps_s"] + s["c_events_s"]
        assert s["c_loop_s"] + s["walker_python_s"] <= s["simulation_s"] and s["engine_python_s"] >= 0
        assert s["simulation_s"] + s["analysis_maps_s"] <= s["run_s"] and 0 < s["analysis_maps_s"]
        assert s["engine_python_us_per_event"] == pytest.approx(s["engine_python_s"] / s["events"] * 1e6)
        assert s["c_loop_realtime_factor"] == pytest.approx(s["simulated_s"] / s["c_loop_s"])
        assert case in render_split({case: {"split": s}})[2]
    assert (steploop.library().bipedsim_advance, steploop.library().bipedsim_locate, hybrid._guarded,
            batch.evaluate, BraunWalk.phase) == originals
    assert "phase" in vars(BraunWalk) and "bipedsim_advance" in vars(steploop.library())
