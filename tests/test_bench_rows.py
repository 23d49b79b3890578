"""The benchmark's rows (bipedsim/bench/jacobians.py, at the states of each walker's
bench.py) mean what they say.

Each row of `python -m bipedsim bench` is built here with the derivatives library taken
through CasADi's VM (the same expression graphs the compiled library is made from, so nothing
is compiled for minutes) and the timers stubbed to known values: every error is the method's
against the extended-precision reference (the exact method's between 0 and the finite
differences'), every time is in microseconds (or seconds where the name says so).  The main
library's C loop is the real one."""

import numpy as np
import pytest

import bipedsim
from bipedsim.backend import DERIVATIVES, MAIN, compiler, load_functions
from bipedsim.bench import jacobians
from bipedsim.braun import bench as braun_bench
from bipedsim.braun.system import specialization
from bipedsim.olensek import bench as olensek_bench
from bipedsim.bench.precision import reference_jacobian
from bipedsim.bench.timing import build_harness

pytestmark = pytest.mark.skipif(compiler() is None, reason="needs a C compiler")

C_NS, PY_S = 3000.0, 2e-6  # the stubbed timers: ns per call of the C loop, s per call from Python


@pytest.fixture
def vm_bench(monkeypatch):
    """The derivatives library through the VM; its C loop and every Python timer stubbed."""
    real_load, real_lib, real_loop = jacobians.load_functions, jacobians.shared_library, jacobians.c_loop_ns
    monkeypatch.setattr(jacobians, "load_functions",
                        lambda name, kind="compiled", library=MAIN: real_load(name, "casadi" if library == DERIVATIVES
                                                                              else kind, library))
    monkeypatch.setattr(jacobians, "shared_library",
                        lambda name, library=MAIN: None if library == DERIVATIVES else real_lib(name))
    measured = {}  # the real C loop's ns per call, by finite-difference kind (None: the function itself)

    def loop(exe, lib, *a, **k):
        if lib is None:
            return C_NS, None
        out = real_loop(exe, lib, *a, **k)
        measured[(k.get("fd") or (None,))[0]] = out[0]
        return out

    monkeypatch.setattr(jacobians, "c_loop_ns", loop)
    monkeypatch.setattr(jacobians, "measured", measured, raising=False)
    timed = []  # what each timed function returned: the timers time the method the row names
    monkeypatch.setattr(jacobians, "median_time", lambda f, reps: (timed.append(f()), PY_S)[1])
    monkeypatch.setattr(jacobians, "timed", timed, raising=False)
    settled = olensek_bench.settled_states
    monkeypatch.setattr(olensek_bench, "settled_states", lambda: settled(walk_steps=6))  # as test_bench's
    return jacobians


@pytest.fixture(scope="module")
def exe(tmp_path_factory):
    return build_harness(tmp_path_factory.mktemp("harness"))


def check_jacobian_row(row, measured, exact_below=1e-11):
    """A _jacobian_row: the AD Jacobian's error a real, small number below both differences'
    (central below forward), the sweep against the same reference, times in microseconds."""
    err = row["jacobian_max_error"]
    assert 0 < err < exact_below
    assert err < row["jacobian_fd_central_max_error"] < row["jacobian_fd_forward_max_error"] < 1e-2
    sweep = row["fd_error_by_step"]
    assert list(sweep) == ["forward", "central"] and list(sweep["central"]) == [f"1e-{k:02d}" for k in range(2, 13)]
    for kind in ("forward", "central"):
        assert err < min(sweep[kind].values())
        # the benchmark's own step is about the sweep's best (the sweep's steps are decades)
        assert row[f"jacobian_fd_{kind}_max_error"] < 1e3 * min(sweep[kind].values())
    assert min(sweep["central"].values()) < min(sweep["forward"].values())
    assert row["jacobian_c_us"] == pytest.approx(C_NS / 1e3, rel=1e-12)
    for key in ("rhs_python_us", "jacobian_python_us", "jacobian_vm_us", "jacobian_fd_forward_python_us",
                "jacobian_fd_central_python_us"):
        assert row[key] == pytest.approx(PY_S * 1e6, rel=1e-12), key
    for key, kind in (("rhs_c_us", None), ("jacobian_fd_forward_c_us", "forward"), ("jacobian_fd_central_c_us", "central")):
        assert row[key] == pytest.approx(measured[kind] / 1e3, rel=1e-12), key  # the real C loop's ns, in us
        assert 0.005 < row[key] < 1e4, key
    assert row["rhs_c_us"] < row["jacobian_fd_central_c_us"]  # the differences call the right-hand side 2n times


def test_olensek_closed_loop_rows(vm_bench, exe, monkeypatch):
    """olensek8's closed loop in single and double support: a row for each phase, the Jacobian
    over (q, qd) of the settled phase's state."""
    model = bipedsim.load_model("olensek8")
    states = olensek_bench.settled_states()
    for phase in olensek_bench.PHASES:  # one phase at a time: the C loop's measured times are the last row's
        monkeypatch.setattr(olensek_bench, "settled_states", lambda: {phase: states[phase]})
        rows = olensek_bench.closed_loop(model, exe, True)
        assert list(rows) == [phase]
        row = rows[phase]
        check_jacobian_row(row, vm_bench.measured)
        x, t, c = states[phase]
        inputs = [x[:model.n], x[model.n:], np.array([t]), model.p, c]
        ref = reference_jacobian(load_functions("olensek8", "casadi")[1][f"{phase}_closed_loop"]._f, inputs, wrt=2)
        central = jacobians._fd_python(model.functions[f"{phase}_closed_loop"], inputs, 2, 1e-5, True)
        assert row["fd_error_by_step"]["central"]["1e-05"] == pytest.approx(jacobians.rel_err(central, ref), rel=1e-9)
        # the Python timings of the differences time each kind with its own step
        for kind, step in jacobians.FD_STEPS.items():
            want = jacobians._fd_python(model.functions[f"{phase}_closed_loop"], inputs, 2, step, kind == "central")
            assert any(isinstance(v, np.ndarray) and np.array_equal(v, want) for v in vm_bench.timed), (phase, kind)


def test_braun_modes_are_single_and_double_support_states_of_a_walk():
    """braun_modes: a state with exactly one foot down and one with both, each with its mode's
    inputs (the row mask holds that many feet's rows)."""
    from bipedsim.braun.system import ITEM_ROWS

    modes = braun_bench.braun_modes(duration=2.0)
    assert set(modes) == {"single_support", "double_support"}
    for label, feet in (("single_support", 1), ("double_support", 2)):
        x, t, p, c, m = modes[label]
        down = [side for side in ("right", "left")
                if any(m[r] for k in (f"{side}_toe", f"{side}_heel") for r in ITEM_ROWS[k])]
        assert len(down) == feet, label
        assert 0 < t < 2.0 and x.shape == (18,)


def test_braun_closed_loop_rows(vm_bench, exe, monkeypatch):
    modes = braun_bench.braun_modes(duration=2.0)
    model = bipedsim.load_model("braun7")
    for mode in modes:  # one mode at a time: the C loop's measured times are the last row's
        monkeypatch.setattr(braun_bench, "braun_modes", lambda: {mode: modes[mode]})
        row = braun_bench.closed_loop(model, exe, True)[mode]
        check_jacobian_row(row, vm_bench.measured, exact_below=1e-10)  # rhs_c_us: the function the mode calls
        x, t, p, c, m = modes[mode]
        assert row["rhs_function"] == "gauss_closed_loop" + specialization(m, p, c) != "gauss_closed_loop"
        assert 0.005 < row["rhs_masked_c_us"] < 1e4 and row["rhs_masked_python_us"] == pytest.approx(PY_S * 1e6)
        # the mode's Jacobian is its specialization of the masked one: the same numbers, fewer instructions
        assert row["jacobian_max_error"] == row["jacobian_masked_max_error"]
        assert row["jacobian_instructions"] < row["jacobian_masked_instructions"]
        assert row["rhs_instructions"] < row["rhs_masked_instructions"]
        assert 0.005 < row["jacobian_fd_central_masked_c_us"] < 1e4


def test_lie_derivative_rows(vm_bench):
    """L_g L_f h and L_f^2 h of each olensek8 phase: the compiled (here the VM) and FROST's
    composition agree with the reference to round-off, the differences of L_f h to ~1e-7; every
    error is against the reference; times in microseconds."""
    model = bipedsim.load_model("olensek8")
    rows = vm_bench.lie_derivatives(model, olensek_bench.settled_states(), True)
    assert list(rows) == list(olensek_bench.PHASES)
    for row in rows.values():
        for term in ("LgLfh", "Lf2h"):
            compiled, frost, fd = (row[f"{k}_{term}_error"] for k in ("compiled", "frost", "fd"))
            assert 0 <= compiled < 1e-12 and 0 < frost < 1e-9, (term, compiled, frost)
            assert max(compiled, frost) < fd < 1e-4, (term, fd)
        for key in ("compiled_python_us", "frost_python_us", "fd_python_us"):
            assert row[key] == pytest.approx(PY_S * 1e6, rel=1e-12)


@pytest.mark.parametrize("name", ["olensek8", "braun7"])
def test_pinocchio_row(vm_bench, exe, name):
    """The unconstrained dynamics' Jacobian: the compiled one and Pinocchio's computeABADerivatives
    each against the reference (both close: they are the same derivative), times in us."""
    pytest.importorskip("pinocchio")
    row = vm_bench.pinocchio_aba(bipedsim.load_model(name), exe, True)
    assert 0 < row["compiled_max_error"] < 1e-12
    assert 0 < row["pinocchio_max_error"] < 1e-9
    assert row["compiled_c_us"] == pytest.approx(C_NS / 1e3, rel=1e-12)
    assert row["compiled_python_us"] == pytest.approx(PY_S * 1e6, rel=1e-12)
    assert row["pinocchio_python_us"] == pytest.approx(PY_S * 1e6, rel=1e-12)


def test_lambdify_row(vm_bench, exe, monkeypatch):
    """d(C qd + G)/d(q, qd) against sympy's lambdify: the row reports lambdify's value's error
    against the reference, its call time and its derivation plus lambdify time, as measured by
    the symbolic side (stubbed here: a known error in one entry; the real subprocess is
    tests/test_bench.py::test_lambdify_agrees_with_compiled)."""
    model = bipedsim.load_model("olensek8")
    jac = load_functions("olensek8", "casadi", DERIVATIVES)[1]["bias_forces_jacobian"]
    seen = {}

    def lambdify(name, q, qd, p, reps):
        seen.update(name=name, reps=reps, q=q, qd=qd)
        value = jac(q, qd, p)[0].copy()
        value[3, 4] += 1e-6 * np.abs(value).max()
        return {"value": value.tolist(), "call_us": 41.0, "derivation_s": 1.5, "lambdify_s": 0.25}

    monkeypatch.setattr(jacobians, "run_lambdify", lambdify)
    row = vm_bench.lambdify_comparison(model, exe, True)
    q, qd = seen.pop("q"), seen.pop("qd")
    assert seen == {"name": "olensek8", "reps": 20}
    # compared where the velocity terms count: C(q, qd) qd is quadratic in qd, so at qd = 0 its
    # qd-derivative vanishes and the row would compare only gravity's and half the matrix
    J = jac(q, qd, model.p)[0]
    assert np.abs(J[:, model.n:]).max() > 1e-2 * np.abs(J).max() and np.all(qd != 0)
    assert row["lambdify_max_error"] == pytest.approx(1e-6, rel=1e-6)
    assert row["lambdify_python_us"] == 41.0 and row["lambdify_setup_s"] == 1.75
    assert 0 < row["compiled_max_error"] < 1e-12 and row["compiled_c_us"] == pytest.approx(C_NS / 1e3, rel=1e-12)


@pytest.mark.parametrize("quick", [True, False])
def test_stride_map_row(monkeypatch, quick):
    """The stride map's Jacobian: the compiled sensitivities (here through the VM) against
    central differences of whole strides, one pair of strides per tangent direction; the
    leading multipliers largest first, the settled gait stable in both."""
    from bipedsim.olensek import sensitivity

    class Once(sensitivity.StrideSensitivity):
        """Through the VM, each z's Jacobian computed once (the timed repeats are not the point)."""

        def __init__(self, sm):
            super().__init__(sm, backend="casadi")
            self.done = {}
            made.append(self)  # the stride map's first (`cycle case3` makes its own after it)

        def jacobian(self, z):
            key = z.tobytes()
            if key not in self.done:
                before = self.n_evaluations
                self.done[key] = (super().jacobian(z), self.n_evaluations - before)
            else:
                self.n_evaluations += self.done[key][1]
            return self.done[key][0]

    made = []
    monkeypatch.setattr(sensitivity, "StrideSensitivity", Once)
    row = olensek_bench.stride_map(quick)
    # at the differences' step 1e-6 the integration's noise shows (measured 1.1e-4 and 1.9e-2;
    # tests/test_bench.py checks the sensitivities tightly against the step 1e-4)
    assert row["max_error"] < 1e-3 and row["multiplier_error"] < 0.1
    sm = made[0].sm
    assert row["fd_strides"] == 2 * sm.tangent_basis(sm.settle(10)).shape[1]  # a stride each way per direction
    # per Jacobian: the warm-up and the three timed calls evaluate the same stages
    assert row["sensitivity_stage_evaluations"] == next(iter(made[0].done.values()))[1] > 0
    assert made[0].n_evaluations == (4 if quick else 6) * row["sensitivity_stage_evaluations"]
    assert row["sensitivity_s"] > 0 and row["fd_s"] > 0
    for kind in ("sensitivity", "fd"):
        ev = [complex(*v) for v in row["multipliers"][kind]]
        assert len(ev) == 6  # the six leading ones (the map has more dimensions)
        assert np.all(np.diff(np.abs(ev)) <= 1e-15)  # largest first
        assert row["spectral_radius"][kind] == pytest.approx(abs(ev[0]), rel=1e-12) and abs(ev[0]) < 1
    # the row's differences (step 1e-6) are noise-dominated for this non-normal map's leading multiplier
    # (measured 0.690 against the sensitivities' 0.604 after 10 strides); with the step 1e-4 they agree
    # (measured 2e-4), as test_bench checks for the whole Jacobian
    ev_fd4, _ = sm.multipliers(sm.settle(10 if quick else 30), eps=1e-4)
    assert row["spectral_radius"]["sensitivity"] == pytest.approx(np.max(np.abs(ev_fd4)), abs=2e-3)
    if quick:
        assert "max_error_fd_eps_1e-4" not in row  # the quick run leaves the second step out
    else:  # the differences' own error: with the step 1e-4 they agree better (measured 3e-6, tests/test_bench.py)
        assert row["max_error_fd_eps_1e-4"] < min(1e-4, row["max_error"])
        assert row["multiplier_error_fd_eps_1e-4"] < min(1e-3, row["multiplier_error"])


def test_lambdify_side_failure_is_the_processs_error():
    """When the symbolic side fails (here: a model it does not know), the benchmark stops with
    that process's error and its message, not a JSON decoding error on empty output."""
    import subprocess

    model = bipedsim.load_model("olensek8")
    with pytest.raises(subprocess.CalledProcessError) as err:
        jacobians.run_lambdify("no-such-model", np.zeros(model.n), np.zeros(model.n), model.p, 1)
    assert "no-such-model" in err.value.stderr


def test_pinocchio_row_is_absent_without_pinocchio(monkeypatch, exe):
    """Pinocchio is an optional reference: without it the row is None (left out of the report),
    not an error."""
    import sys

    monkeypatch.setitem(sys.modules, "pinocchio", None)  # import pinocchio raises ImportError
    assert jacobians.pinocchio_aba(bipedsim.load_model("olensek8"), exe, True) is None


@pytest.mark.parametrize("name, height", [("olensek8", "zH"), ("braun7", "y"), ("rabbit", "z_hip")])
def test_vertical_base_is_the_coordinate_that_lifts_every_point(name, height):
    """The Pinocchio row lifts the base 1 m (off the ground, as Pinocchio's free flyer sees it):
    the coordinate found is the one that moves every named point straight up, and no other."""
    model = bipedsim.load_model(name)
    q = np.random.default_rng(0).uniform(-0.5, 0.5, model.n)
    assert jacobians.vertical_base(model, q) == [model.coordinates.index(height)]
