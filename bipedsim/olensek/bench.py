"""olensek8's part of the benchmark (`python -m bipedsim bench`; bipedsim.bench.WalkerBench).

The closed-loop Jacobian and the decoupling matrix of ss_left and ds_left at a settled case3
state (the right phases mirror them), the whole run case3 for 60 steps, and the stride
(Poincare) map's Jacobian at the settled case3 gait: compiled variational sensitivities along
one stride (sensitivity.py) against central differences of whole-stride simulations
(poincare.py); for the integrator comparison, a settled step's single and double support.
"""

from __future__ import annotations

import time
from functools import cache

import numpy as np

from ..bench import WalkerBench
from ..bench.integrators import closed_loop_rhs
from ..bench.jacobians import jacobian_row, lie_derivatives as lie_rows, multiplier_error, rel_err, _leading

PHASES = ("ss_left", "ds_left")


@cache
def settled_states(walk_steps: int = 12) -> dict:
    """{phase: (x, t, c)} at the middle of a settled case3 phase (walked once per process; read only)."""
    from ..cases import settings_table
    from .walker import OlensekWalker

    settings, params = settings_table("case3").resolve("case3", {})
    w = OlensekWalker("case3", settings, params)
    res = w.run(steps=walk_steps)
    out = {}
    for name, c, a, b in w.segments(res):
        if name in PHASES:
            mid = (a + b) // 2
            out[name] = (res.x[mid].copy(), float(res.t[mid]), c.copy())
    return out


def closed_loop(model, exe, quick: bool) -> dict:
    """olensek8: the closed-loop Jacobian in single and double support (settled case3)."""
    n = model.n
    return {phase: jacobian_row(model, exe, f"{phase}_closed_loop", f"{phase}_jacobian",
                                 [x[:n], x[n:], np.array([t]), model.p, c], 2, quick)
            for phase, (x, t, c) in settled_states().items()}


def lie_derivatives(model, quick: bool) -> dict:
    return lie_rows(model, settled_states(), quick)


def stride_map(quick: bool) -> dict:
    """The stride map's Jacobian at the settled case3 gait: compiled sensitivities vs central
    differences of whole-stride simulations (StrideMap.multipliers, eps 1e-6 and 1e-4)."""
    from ..cases import settings_table
    from .poincare import StrideMap
    from .sensitivity import StrideSensitivity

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
    # `cycle case3` (bipedsim.periodic): from the run's start to the fixed point and its multipliers (issue #11: < 2 s)
    from ..periodic import find_cycle

    t0 = time.perf_counter()
    c = find_cycle("case3", settings, params)
    out |= {"cycle_case": "case3", "cycle_s": time.perf_counter() - t0, "cycle_status": c.status,
            "cycle_residual": c.residual, "cycle_max_multiplier": c.max_multiplier}
    if not quick:  # the finite differences' own error: a larger step agrees better at this tolerance
        ev_fd4, J_fd4 = sm.multipliers(z, eps=1e-4)
        out |= {"max_error_fd_eps_1e-4": rel_err(J, J_fd4), "multiplier_error_fd_eps_1e-4":
                multiplier_error(ev, ev_fd4)}
    return out


def stretches(quick: bool = False) -> dict:
    """The integrator comparison's smooth stretches: single and double support of a settled case3
    step (the last but one of each after 30 steps), each from its start to 99 % of its duration."""
    from ..cases import settings_table
    from .walker import OlensekWalker

    settings, params = settings_table("case3").resolve("case3", {})
    walker = OlensekWalker("case3", settings, params)
    res = walker.run(steps=30)
    model = walker.model
    segments = walker.segments(res)
    out = {}
    for kind in ("ss", "ds"):
        name, c, a, b = [s for s in segments if s[0].startswith(kind) and s[3] > s[2] + 1][-2]
        fn = model.workspace().functions[f"{name}_closed_loop"]
        fn.inputs[3][:], fn.inputs[4][:] = model.p, c
        t0, t1 = res.t[a], res.t[b - 1]
        out[f"case3 {name}"] = (closed_loop_rhs(fn, model.n), res.x[a], t0, t0 + 0.99 * (t1 - t0), settings["rtol"],
                                settings["atol"], walker.H_MAX)
    return out


BENCH = WalkerBench(
    states="settled case3", runs=(("case3", "case3", {}, {"steps": 60, "duration": None}, "realtime_factor"),),
    closed_loop=closed_loop, lie_derivatives=lie_derivatives, stride_map=stride_map,
    stride_states="the settled case3 gait", stretches=stretches)
