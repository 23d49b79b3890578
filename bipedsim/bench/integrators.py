"""Fewer steps for the same accuracy? DOPRI5 at the runs' tolerance against DOP853.

On smooth stretches of the walkers' runs (each walker's WalkerBench names its own: a phase or
mode integrated from its start to just before its end event with its controller vector held,
the compiled closed-loop right-hand side, no event), both pairs run under the
engine's step-size control (bipedsim/hybrid.py: Hairer's scaled RMS norm, safety 0.9, the
factor limited to [0.2, 5], no growth after a rejection, the run's h_max), differing only in
the pair and the exponent of its error estimate (1/5 for DOPRI5's order-4 estimate, 1/8 for
DOP853's, Hairer's DOP853 norm from its 5th- and 3rd-order estimates).  The global error is
max_i |x_i - x_ref,i| / max(1, |x_ref,i|) at the end, x_ref from DOP853 at rtol 1e-13
(its own error: the difference to rtol 1e-12, reported).  DOP853's tolerance is swept in
quarter decades (atol/rtol as the run's) and the loosest whose error does not exceed
DOPRI5's at the run's tolerance is compared: steps, right-hand side evaluations (6 per
DOPRI5 step, 12 per DOP853 step, both first-same-as-last) and error.
The tableaux: DOPRI5 as the engine's (bipedsim.hybrid); DOP853 Hairer's, as scipy ships it.
"""

from __future__ import annotations

import math

import numpy as np

from ..hybrid import _ERR_EXPONENT, _FAC_MAX, _FAC_MIN, _SAFETY, DOPRI5_A, DOPRI5_C, DOPRI5_E


def _dopri5():
    n = len(DOPRI5_C)
    A = np.zeros((n, n))
    for i, row in enumerate(DOPRI5_A):
        A[i, :len(row)] = row
    return A, np.array(DOPRI5_C), np.array(DOPRI5_E)


def integrate(f, x0, t0, t1, rtol, atol, h_max, pair: str, h0: float = 1e-3) -> dict:
    """x(t1) of x' = f(t, x) from (t0, x0) under the engine's step-size control; steps and
    right-hand side evaluations."""
    if pair == "dopri5":
        A, C, E = _dopri5()
        exponent, stages = _ERR_EXPONENT, 7
    else:
        from scipy.integrate._ivp import dop853_coefficients as D

        A, C, B, E3, E5 = D.A, D.C, D.B, D.E3, D.E5
        exponent, stages = -1.0 / 8.0, D.N_STAGES
    x, t, h = np.array(x0, dtype=float), float(t0), h0
    k0 = f(t, x)
    evals, steps, rejected, fac_max = 1, 0, 0, _FAC_MAX
    n = x.size
    K = np.empty((stages + 1, n))
    while t < t1:
        h = min(h, h_max)
        last = t + h >= t1
        if last:
            h = t1 - t
        K[0] = k0
        for s in range(1, stages):
            K[s] = f(t + C[s] * h, x + h * (A[s, :s] @ K[:s]))
        evals += stages - 1
        if pair == "dopri5":
            x_new = x + h * (A[stages - 1, :stages - 1] @ K[:stages - 1])  # the last stage point (FSAL)
            k_new = K[stages - 1]
            scale = atol + rtol * np.maximum(np.abs(x), np.abs(x_new))
            norm = math.sqrt(np.mean((h * (E @ K[:stages]) / scale) ** 2))
        else:
            x_new = x + h * (B @ K[:stages])
            K[stages] = k_new = f(t + h, x_new)
            evals += 1
            scale = atol + rtol * np.maximum(np.abs(x), np.abs(x_new))
            e5 = np.sum(((E5 @ K) / scale) ** 2)
            e3 = np.sum(((E3 @ K) / scale) ** 2)
            norm = abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n) if e5 > 0 else 0.0
        fac = _SAFETY * max(norm, 1e-10) ** exponent  # the engine's controller, its constants
        if norm > 1.0:
            rejected += 1
            h *= max(_FAC_MIN, fac)
            fac_max = 1.0
            continue
        steps += 1
        t = t1 if last else t + h
        x, k0 = x_new, k_new.copy()
        h *= min(fac_max, max(_FAC_MIN, fac))
        fac_max = _FAC_MAX
    return {"x": x, "steps": steps, "rejected": rejected, "rhs_evals": evals}


def global_error(x, ref) -> float:
    return float(np.max(np.abs(x - ref) / np.maximum(1.0, np.abs(ref))))


def compare(f, x0, t0, t1, rtol, atol, h_max, quick: bool = False) -> dict:
    """DOPRI5 at (rtol, atol) against DOP853 at the loosest swept tolerance not less accurate."""
    ratio = atol / rtol
    ref = integrate(f, x0, t0, t1, 1e-13, 1e-13 * ratio, h_max, "dop853")["x"]
    ref_check = integrate(f, x0, t0, t1, 1e-12, 1e-12 * ratio, h_max, "dop853")["x"]
    d5 = integrate(f, x0, t0, t1, rtol, atol, h_max, "dopri5")
    d5_error = global_error(d5["x"], ref)
    sweep = []
    for k in np.arange(4.0, 12.01, 0.5 if quick else 0.25):
        tol = 10.0 ** -k
        r = integrate(f, x0, t0, t1, tol, tol * ratio, h_max, "dop853")
        sweep.append({"rtol": tol, "steps": r["steps"], "rhs_evals": r["rhs_evals"],
                      "error": global_error(r["x"], ref)})
    match = next((s for s in sweep if s["error"] <= d5_error), sweep[-1])
    return {"interval_s": t1 - t0, "h_max": h_max,
            "reference_error": global_error(ref_check, ref),
            "dopri5": {"rtol": rtol, "atol": atol, "steps": d5["steps"], "rejected": d5["rejected"],
                       "rhs_evals": d5["rhs_evals"], "error": d5_error},
            "dop853": match, "dop853_sweep": sweep,
            "rhs_evals_ratio": match["rhs_evals"] / d5["rhs_evals"]}


def stretches(quick: bool = False) -> dict:
    """Every walker's smooth stretches (its WalkerBench's stretches), labelled by the walker."""
    from . import walker_benches

    return {label: stretch for b in walker_benches().values() if b.stretches
            for label, stretch in b.stretches(quick).items()}


def closed_loop_rhs(fn, n: int | None = None):
    """x' = f(t, x) of a generated closed loop whose other inputs (parameters, controller vector,
    mask) are set: its inputs (q, q_dot, t) when n is given, (x, t) otherwise."""
    if n is None:
        def rhs(t, x):
            fn.inputs[0][:] = x
            fn.inputs[1][0] = t
            return fn.call()[0][:, 0].copy()
    else:
        def rhs(t, x):
            fn.inputs[0][:], fn.inputs[1][:], fn.inputs[2][0] = x[:n], x[n:], t
            return fn.call()[0][:, 0].copy()
    return rhs


def comparison(quick: bool = False) -> dict:
    """Each stretch under the run's h_max, and without it (what the pair would give were h_max lifted)."""
    out = {}
    for name, (*args, h_max) in stretches(quick).items():
        out[name] = compare(*args, h_max, quick) | {"without_h_max": compare(*args, math.inf, quick)}
    return out
