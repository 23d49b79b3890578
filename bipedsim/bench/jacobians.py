"""Compiled symbolic derivatives against numeric ones: time per Jacobian and error (the methods).

For a closed-loop state derivative at a walker's states (`jacobian_row`; which states: each
walker's bench, bipedsim/<walker>/bench.py):
    compiled Jacobian      (the generated one: by the equations) C loop, Python (ctypes), CasADi's VM
    finite differences     forward and central over the compiled right-hand side, in C
                           and from Python
and a controlled phase's decoupling matrix L_g L_f h with L_f^2 h (`lie_derivative_row`):
compiled, finite differences of the compiled L_f h, and FROST's way (compiled dh/dq and drift,
numeric f and g from the compiled M, C qd + G and contact Jacobians, numpy solves).  For the
unconstrained dynamics, Pinocchio's computeABADerivatives is the external reference.  Errors
are max|J - J_ref| / max|J_ref| against an extended-precision reference (precision.py).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

from ..backend import DERIVATIVES, load_functions, shared_library
from ..generated import ROOT, model_entry
from .precision import reference_jacobian, reference_value
from .timing import c_loop_ns, median_time

FD_STEPS = {"forward": 1.5e-8, "central": 6e-6}  # ~sqrt(eps) and ~cbrt(eps), for O(1) states


def rel_err(a, ref) -> float:
    return float(np.max(np.abs(np.asarray(a) - ref)) / max(np.max(np.abs(ref)), 1e-300))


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


def jacobian_row(model, exe, rhs_name: str, jac_name: str, inputs: list, n_wrt: int, quick: bool) -> dict:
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
    J = jac(*inputs)[0].copy()
    nx = ref.shape[1]
    # from Python every method is called the same way, with its arguments (as the differences do)
    row = {
        "rhs_c_us": c_loop_ns(exe, lib, entry[rhs_name]["symbol"], inputs, reps * 10)[0] / 1e3,
        "rhs_python_us": median_time(lambda: rhs(*inputs), reps * 5) * 1e6,
        "jacobian_c_us": c_loop_ns(exe, dlib, entry[jac_name]["symbol"], inputs, reps)[0] / 1e3,
        "jacobian_python_us": median_time(lambda: jac(*inputs), reps) * 1e6,
        "jacobian_vm_us": median_time(lambda: vm[jac_name](*inputs), max(reps // 20, 10)) * 1e6,
        "jacobian_max_error": rel_err(J, ref),
    }
    row |= {"jacobian_instructions": vm[jac_name]._f.n_instructions(),
            "rhs_instructions": vm_main[rhs_name]._f.n_instructions()}
    for kind, step in FD_STEPS.items():
        central = kind == "central"
        ns, values = c_loop_ns(exe, lib, entry[rhs_name]["symbol"], inputs, reps // 2, fd=(kind, n_wrt, step))
        row[f"jacobian_fd_{kind}_c_us"] = ns / 1e3
        row[f"jacobian_fd_{kind}_max_error"] = rel_err(values.reshape(ref.shape[0], nx, order="F"), ref)
        row[f"jacobian_fd_{kind}_python_us"] = median_time(
            lambda: _fd_python(rhs, inputs, n_wrt, step, central), max(reps // 50, 5)) * 1e6
    row["fd_error_by_step"] = fd_error_sweep(rhs, inputs, ref, n_wrt)
    return row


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


def lie_derivatives(model, states: dict, quick: bool) -> dict:
    """L_g L_f h and L_f^2 h of each controlled phase at states {phase: (x, t, c)}: compiled vs finite
    differences vs FROST's composition."""
    _, deriv = load_functions(model.name, "compiled", DERIVATIVES)
    _, vm = load_functions(model.name, "casadi", DERIVATIVES)
    reps = 200 if quick else 2000
    out = {}
    for phase, (x, t, c) in states.items():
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
    q[vertical_base(model, q)] = 1.0  # the base 1 m up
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


def vertical_base(model, q) -> list[int]:
    """The coordinates that move every named point straight up (the base's height)."""
    J = np.array([model.point_jacobian(p, q) for p in model.points])  # (points, 2, n)
    return [i for i in range(model.n) if np.allclose(J[:, 0, i], 0.0) and np.allclose(J[:, 1, i], 1.0)]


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
