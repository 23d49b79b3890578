"""Compiled symbolic derivatives against numeric ones: time per Jacobian and error.

For the closed-loop state derivative of each olensek8 phase (ss_left, ds_left at a
settled case3 state) and of braun7 with one and with both feet down (braun-nominal):
    compiled AD Jacobian   C loop, Python (ctypes), CasADi's virtual machine
    finite differences     forward and central over the compiled right-hand side, in C
                           and from Python
and the decoupling matrix L_g L_f h with L_f^2 h: compiled, finite differences of the
compiled L_f h, and FROST's way (compiled dh/dq and drift, numeric f and g from the
compiled M, C qd + G and contact Jacobians, numpy solves).  For the unconstrained
dynamics, Pinocchio's computeABADerivatives is the external reference.  Errors are
max|J - J_ref| / max|J_ref| against an extended-precision reference (precision.py).
And the stride (Poincare) map's Jacobian at the settled case3 gait: compiled variational
sensitivities along one stride (olensek/sensitivity.py) against central differences of
whole-stride simulations (olensek/poincare.py).
"""

from __future__ import annotations

from functools import cache

import json
import os
import subprocess
import sys
import time

import numpy as np

from ..backend import DERIVATIVES, load_functions, shared_library
from ..generated import ROOT, model_entry
from .precision import reference_jacobian, reference_value
from .timing import c_loop_ns, median_time

FD_STEPS = {"forward": 1.5e-8, "central": 6e-6}  # ~sqrt(eps) and ~cbrt(eps), for O(1) states
PHASES = ("ss_left", "ds_left")


def rel_err(a, ref) -> float:
    return float(np.max(np.abs(np.asarray(a) - ref)) / max(np.max(np.abs(ref)), 1e-300))


@cache
def settled_states(walk_steps: int = 12) -> dict:
    """{phase: (x, t, c)} at the middle of a settled case3 phase (walked once per process; read only)."""
    from ..cases import settings_table
    from ..olensek.walker import OlensekWalker

    settings, params = settings_table("case3").resolve("case3", {})
    w = OlensekWalker("case3", settings, params)
    res = w.run(steps=walk_steps)
    out = {}
    for name, c, a, b in w.segments(res):
        if name in PHASES:
            mid = (a + b) // 2
            out[name] = (res.x[mid].copy(), float(res.t[mid]), c.copy())
    return out


def _fd_python(f, inputs, n_wrt, step, central):
    """Finite-difference Jacobian of output 0 over the first n_wrt inputs, by ctypes calls."""
    base = np.ravel(f(*inputs)[0], order="F").copy()
    cols = []
    for i in range(n_wrt):
        for j in range(len(inputs[i])):
            x = [np.array(a, dtype=float, copy=True) for a in inputs]
            keep = x[i][j]
            x[i][j] = keep + step
            fp = np.ravel(f(*x)[0], order="F").copy()
            if central:
                x[i][j] = keep - step
                fm = np.ravel(f(*x)[0], order="F").copy()
                cols.append((fp - fm) / (2 * step))
            else:
                cols.append((fp - base) / step)
    return np.column_stack(cols)


def _jacobian_row(model, exe, rhs_name: str, jac_name: str, inputs: list, n_wrt: int, quick: bool) -> dict:
    """Timings and errors of every method for the Jacobian of rhs over its first n_wrt inputs."""
    name = model.name
    _, deriv = load_functions(name, "compiled", DERIVATIVES)
    _, vm = load_functions(name, "casadi", DERIVATIVES)
    _, vm_main = load_functions(name, "casadi")
    lib, dlib = shared_library(name), shared_library(name, library=DERIVATIVES)
    entry = model_entry(name)["functions"]
    reps = 200 if quick else 2000
    rhs, jac = model.functions[rhs_name], deriv[jac_name]
    ref = reference_jacobian(vm_main[rhs_name]._f, inputs, wrt=n_wrt)
    J_ad = jac(*inputs)[0].copy()
    nx = ref.shape[1]
    # from Python every method is called the same way, with its arguments (as the differences do)
    row = {
        "rhs_c_us": c_loop_ns(exe, lib, entry[rhs_name]["symbol"], inputs, reps * 10)[0] / 1e3,
        "rhs_python_us": median_time(lambda: rhs(*inputs), reps * 5) * 1e6,
        "jacobian_c_us": c_loop_ns(exe, dlib, entry[jac_name]["symbol"], inputs, reps)[0] / 1e3,
        "jacobian_python_us": median_time(lambda: jac(*inputs), reps) * 1e6,
        "jacobian_vm_us": median_time(lambda: vm[jac_name](*inputs), max(reps // 20, 10)) * 1e6,
        "jacobian_max_error": rel_err(J_ad, ref),
    }
    for kind, step in FD_STEPS.items():
        central = kind == "central"
        ns, values = c_loop_ns(exe, lib, entry[rhs_name]["symbol"], inputs, reps // 2, fd=(kind, n_wrt, step))
        row[f"jacobian_fd_{kind}_c_us"] = ns / 1e3
        row[f"jacobian_fd_{kind}_max_error"] = rel_err(values.reshape(ref.shape[0], nx, order="F"), ref)
        row[f"jacobian_fd_{kind}_python_us"] = median_time(
            lambda: _fd_python(rhs, inputs, n_wrt, step, central), max(reps // 50, 5)) * 1e6
    row["fd_error_by_step"] = fd_error_sweep(rhs, inputs, ref, n_wrt)
    return row


def closed_loop(model, exe, quick: bool) -> dict:
    """olensek8: the closed-loop Jacobian in single and double support (settled case3)."""
    n = model.n
    return {phase: _jacobian_row(model, exe, f"{phase}_closed_loop", f"{phase}_jacobian",
                                 [x[:n], x[n:], np.array([t]), model.p, c], 2, quick)
            for phase, (x, t, c) in settled_states().items()}


def braun_modes(duration: float = 4.0) -> dict:
    """{"single_support" | "double_support": (x, t, p, c, m)} from a braun-nominal walk."""
    from ..braun import run
    from ..cases import settings_table

    settings, params = settings_table("braun-nominal").resolve("braun-nominal", {})
    result = run("braun-nominal", settings, params, steps=None, duration=duration)
    feet = result.extra["in_contact"].sum(axis=1)
    out = {}
    for label, count in (("single_support", 1), ("double_support", 2)):
        idx = np.flatnonzero(feet == count)
        i = int(idx[len(idx) // 2])
        inputs = result.extra["mode_inputs"][result.phase[i]]
        out[label] = (result.x[i].copy(), float(result.t[i]), inputs["p"], inputs["c"], inputs["m"])
    return out


def braun_closed_loop(model, exe, quick: bool) -> dict:
    """braun7: the Gauss-principle closed loop's Jacobian with one foot and with both feet down."""
    return {mode: _jacobian_row(model, exe, "gauss_closed_loop", "gauss_jacobian",
                                [x, np.array([t]), p, c, m], 1, quick)
            for mode, (x, t, p, c, m) in braun_modes().items()}


def fd_error_sweep(rhs, inputs, ref, n_wrt: int = 2) -> dict:
    """Error of forward and central differences for steps 1e-2 ... 1e-12."""
    steps = [10.0 ** -k for k in range(2, 13)]
    return {kind: {f"{h:.0e}": rel_err(_fd_python(rhs, inputs, n_wrt, h, kind == "central"), ref) for h in steps}
            for kind in FD_STEPS}


def _numeric_f_g(model, phase, q, qd):
    """f, g of q_dd = f + g u under the phase's contacts, from compiled M, h, B, J (numpy)."""
    M, h, B = model.mass_matrix(q), model.bias_forces(q, qd), model.input_matrix(q)
    rows = model.constraint_sets[model_entry(model.name)["phases"][phase]["constraint_set"]]  # as the phase holds
    J = np.array([model.point_jacobian(p, q)["xz".index(a)] for p, a in rows])
    jd = np.array([model.point_jacobian_dot_qd(p, q, qd)["xz".index(a)] for p, a in rows])
    Minv = np.linalg.solve(M, np.column_stack([-h, B, J.T]))
    a_h, a_B, a_J = Minv[:, 0], Minv[:, 1:1 + model.m], Minv[:, 1 + model.m:]
    S = J @ a_J
    lam_h = np.linalg.solve(S, -(jd + J @ a_h))
    lam_B = np.linalg.solve(S, -(J @ a_B))
    return a_h + a_J @ lam_h, a_B + a_J @ lam_B


def lie_derivatives(model, quick: bool) -> dict:
    """L_g L_f h and L_f^2 h: compiled vs finite differences vs FROST's composition."""
    _, deriv = load_functions(model.name, "compiled", DERIVATIVES)
    _, vm = load_functions(model.name, "casadi", DERIVATIVES)
    reps = 200 if quick else 2000
    out = {}
    for phase, (x, t, c) in settled_states().items():
        n = model.n
        q, qd = x[:n], x[n:]
        inputs = [q, qd, np.array([t]), model.p, c]
        lie, terms = deriv[f"{phase}_lie"], deriv[f"{phase}_output_terms"]
        ref_Lf2h = reference_value(vm[f"{phase}_lie"]._f, inputs, 2)
        ref_LgLfh = reference_value(vm[f"{phase}_lie"]._f, inputs, 3).reshape(lie.outputs[3].shape, order="F")
        _, _, Lf2h, LgLfh = (o.copy() for o in lie(*inputs))

        def frost():
            _, H, _, drift = terms(*inputs)
            f, g = _numeric_f_g(model, phase, q, qd)
            return H @ g, H @ f + drift[:, 0]

        def finite_differences():  # of the compiled L_f h = y_dot(q, qd, t)
            step = 6e-6
            dLfh = _fd_python(lambda *a: [lie(*a)[1]], inputs, 3, step, True)  # wrt q, qd, t
            H = dLfh[:, n:2 * n]
            f, g = _numeric_f_g(model, phase, q, qd)
            return H @ g, dLfh[:, :n] @ qd + H @ f + dLfh[:, 2 * n]

        row = {"compiled_python_us": median_time(lambda: lie(*inputs), reps) * 1e6,
               "compiled_LgLfh_error": rel_err(LgLfh, ref_LgLfh), "compiled_Lf2h_error": rel_err(Lf2h[:, 0], ref_Lf2h)}
        for key, method in (("frost", frost), ("fd", finite_differences)):
            A, b = method()
            row[f"{key}_python_us"] = median_time(method, max(reps // 20, 10)) * 1e6
            row[f"{key}_LgLfh_error"] = rel_err(A, ref_LgLfh)
            row[f"{key}_Lf2h_error"] = rel_err(b, ref_Lf2h)
        out[phase] = row
    return out


def pinocchio_aba(model, exe, quick: bool) -> dict | None:
    """The unconstrained dynamics' Jacobian: compiled AD vs Pinocchio's computeABADerivatives."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    from .pinocchio_models import builder

    ref_model = builder(model.name)(dict(model.params), model.coordinates)
    _, vm_main = load_functions(model.name, "casadi")
    rng = np.random.default_rng(3)
    n = model.n
    q = rng.uniform(-0.5, 0.5, n)
    q[[i for i, k in enumerate(model.coordinates) if k in ("zH", "y")]] = 1.0
    qd, u = rng.normal(0, 1, n), rng.normal(0, 10, model.m)
    inputs = [q, qd, u, model.p]
    ref = reference_jacobian(vm_main["forward_dynamics"]._f, inputs)
    Q = model.input_matrix(q) @ u
    J_pin = ref_model.aba_derivatives(q, qd, Q)
    pm, pd = ref_model.model, ref_model.data
    q_pin, v_pin, tau_pin = ref_model.q_pin(q), ref_model.T @ qd, ref_model.generalized_force_pin(Q)

    def aba():  # timed alone: the change to our coordinates is not Pinocchio's cost
        pin.computeABADerivatives(pm, pd, q_pin, v_pin, tau_pin)

    reps = 200 if quick else 2000
    return _compiled_jacobian(model, exe, "forward_dynamics_jacobian", inputs, ref, reps) | {
        "pinocchio_python_us": median_time(aba, reps) * 1e6,
        "pinocchio_max_error": rel_err(J_pin, ref),
    }


def _compiled_jacobian(model, exe, fname: str, inputs: list, ref: np.ndarray, reps: int) -> dict:
    """Time (C loop, Python) and error of a compiled derivatives-library Jacobian."""
    _, deriv = load_functions(model.name, "compiled", DERIVATIVES)
    jac = deriv[fname]
    symbol = model_entry(model.name)["functions"][fname]["symbol"]
    return {
        "compiled_c_us": c_loop_ns(exe, shared_library(model.name, library=DERIVATIVES), symbol, inputs,
                                   reps * 5)[0] / 1e3,
        "compiled_python_us": median_time(lambda: jac(*inputs), reps) * 1e6,
        "compiled_max_error": rel_err(jac(*inputs)[0], ref),
    }


def run_lambdify(name: str, q, qd, p, reps: int) -> dict:
    """codegen.lambdify_bench in its own process (the symbolic side): sympy's lambdify of
    d(C qd + G)/d(q, qd) at (q, qd, p), its value, call time and derivation cost."""
    data = {"q": list(map(float, q)), "qd": list(map(float, qd)), "p": list(map(float, p)), "reps": reps}
    return json.loads(subprocess.run([sys.executable, "-m", "codegen.lambdify_bench", name], cwd=ROOT,
                                     input=json.dumps(data), capture_output=True, text=True, check=True,
                                     env=dict(os.environ, PYTHONHASHSEED="0")).stdout)


def lambdify_comparison(model, exe, quick: bool) -> dict:
    """d(C qd + G)/d(q, qd): compiled AD against sympy lambdify (run on the symbolic side)."""
    rng = np.random.default_rng(4)
    q, qd = rng.uniform(-1, 1, model.n), rng.normal(0, 1, model.n)
    inputs = [q, qd, model.p]
    _, vm_main = load_functions(model.name, "casadi")
    ref = reference_jacobian(vm_main["bias_forces"]._f, inputs)
    reps = 200 if quick else 2000
    out = run_lambdify(model.name, q, qd, model.p, max(reps // 10, 20))
    return _compiled_jacobian(model, exe, "bias_forces_jacobian", inputs, ref, reps) | {
        "lambdify_python_us": out["call_us"],
        "lambdify_setup_s": out["derivation_s"] + out["lambdify_s"],
        "lambdify_max_error": rel_err(np.array(out["value"]), ref),
    }


def _leading(ev: np.ndarray, k: int = 3) -> np.ndarray:
    return ev[np.argsort(-np.abs(ev), kind="stable")[:k]]


def multiplier_error(ev: np.ndarray, ev_ref: np.ndarray, k: int = 3) -> float:
    """max over the k largest multipliers of ev of the distance to the nearest of ev_ref."""
    return float(max(np.min(np.abs(ev_ref - lam)) for lam in _leading(ev, k)))


def stride_map(quick: bool) -> dict:
    """The stride map's Jacobian at the settled case3 gait: compiled sensitivities vs central
    differences of whole-stride simulations (StrideMap.multipliers, eps 1e-6 and 1e-4)."""
    from ..cases import settings_table
    from ..olensek.poincare import StrideMap
    from ..olensek.sensitivity import StrideSensitivity

    settings, params = settings_table("case3").resolve("case3", {})
    sm = StrideMap("case3", settings, params)
    z = sm.settle(10 if quick else 30)
    sens = StrideSensitivity(sm)
    sens.jacobian(z)  # warm-up (loads the derivatives library)
    times = []
    for _ in range(3 if quick else 5):
        t0 = time.perf_counter()
        ev, J = sens.jacobian(z)
        times.append(time.perf_counter() - t0)
    evaluations = sens.n_evaluations // (len(times) + 1)
    t0 = time.perf_counter()
    ev_fd, J_fd = sm.multipliers(z)
    fd_s = time.perf_counter() - t0
    out = {
        "sensitivity_s": float(np.median(times)), "fd_s": fd_s,
        "sensitivity_stage_evaluations": evaluations, "fd_strides": 2 * J.shape[1],
        "max_error": rel_err(J, J_fd), "multiplier_error": multiplier_error(ev, ev_fd),
        "multipliers": {"sensitivity": [[float(v.real), float(v.imag)] for v in _leading(ev, 6)],
                        "fd": [[float(v.real), float(v.imag)] for v in _leading(ev_fd, 6)]},
        "spectral_radius": {"sensitivity": float(np.max(np.abs(ev))), "fd": float(np.max(np.abs(ev_fd)))},
    }
    if not quick:  # the finite differences' own error: a larger step agrees better at this tolerance
        ev_fd4, J_fd4 = sm.multipliers(z, eps=1e-4)
        out |= {"max_error_fd_eps_1e-4": rel_err(J, J_fd4), "multiplier_error_fd_eps_1e-4":
                multiplier_error(ev, ev_fd4)}
    return out
