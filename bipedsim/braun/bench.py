"""braun7's part of the benchmark (`python -m bipedsim bench`; bipedsim.bench.WalkerBench).

The Gauss-principle closed loop's Jacobian with one foot and with both feet down (a
braun-nominal walk; its right-hand side the mode's specialized one, the masked one beside it),
and the whole runs braun-nominal for 10 s, also under its feasible
reading from the walking cycle (its QP on the C loop when compiled); for the integrator
comparison, braun-nominal's longest mode after 5 s; and what its row masks cost (masks.py).
"""

from __future__ import annotations

import numpy as np

from ..bench import WalkerBench, jacobians
from ..bench.integrators import closed_loop_rhs
from . import masks
from .system import specialization
from .walker import BraunWalk


def braun_modes(duration: float = 4.0) -> dict:
    """{"single_support" | "double_support": (x, t, p, c, m)} from a braun-nominal walk."""
    from ..cases import settings_table
    from .walker import run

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


def closed_loop(model, exe, quick: bool) -> dict:
    """braun7: the Gauss-principle closed loop's Jacobian with one foot and with both feet down, on the
    functions the run calls (specialized to the mode's mask when it has one: system.specialization),
    and the masked ones' right-hand side, Jacobian and central differences beside them (*_masked_*)."""
    rows = {}
    for mode, (x, t, p, c, m) in braun_modes().items():
        inputs = [x, np.array([t]), p, c, m]
        suffix = specialization(m, p, c)
        masked = jacobians.jacobian_row(model, exe, "gauss_closed_loop", "gauss_jacobian", inputs, 1, quick) \
            if suffix else None
        row = rows[mode] = jacobians.jacobian_row(model, exe, "gauss_closed_loop" + suffix, "gauss_jacobian" + suffix,
                                                  inputs, 1, quick)
        row["rhs_function"] = "gauss_closed_loop" + suffix
        if masked is not None:
            row |= {f"{k}_masked{rest}": masked[f"{k}{rest}"] for k, rest in (
                ("rhs", "_c_us"), ("rhs", "_python_us"), ("jacobian", "_c_us"), ("jacobian", "_python_us"),
                ("jacobian", "_max_error"), ("jacobian", "_instructions"), ("rhs", "_instructions"),
                ("jacobian_fd_central", "_c_us"), ("jacobian_fd_central", "_python_us"))}
    return rows


def stretches(quick: bool = False) -> dict:
    """The integrator comparison's smooth stretch: braun-nominal's longest mode run after 5 s (of an
    8 s walk), from its start to 99 % of its duration."""
    from ..cases import settings_table
    from ..model import load_model
    from .walker import run

    settings, params = settings_table("braun-nominal").resolve("braun-nominal", {})
    r = run("braun-nominal", settings, params, steps=None, duration=8.0)
    bounds = [a for a, _ in r.entries] + [len(r.t)]
    runs = [(bounds[k + 1] - a, a, bounds[k + 1], name) for k, (a, name) in enumerate(r.entries) if r.t[a] > 5.0]
    _, a, b, name = max(runs)
    inputs = r.extra["mode_inputs"][name]
    fn = load_model("braun7", **r.params).workspace().functions[
        "gauss_closed_loop" + specialization(inputs["m"], inputs["p"], inputs["c"])]  # what the run calls
    fn.inputs[2][:], fn.inputs[3][:], fn.inputs[4][:] = inputs["p"], inputs["c"], inputs["m"]
    t0, t1 = r.t[a], r.t[b - 1]
    return {"braun-nominal " + name: (closed_loop_rhs(fn), r.x[a], t0, t0 + 0.99 * (t1 - t0), float(settings["rtol"]),
                                      float(settings["atol"]), float(settings["h_max"]))}


FEASIBLE = {"contact_release": "feasible", "init_from": "cycle"}
BENCH = WalkerBench(
    states="braun-nominal",
    runs=(("braun-nominal", "braun-nominal", {}, {"steps": None, "duration": 10.0}, "realtime_factor"),
          ("braun-nominal/feasible", "braun-nominal", FEASIBLE, {"steps": None, "duration": 10.0},
           "realtime_factor_feasible")),
    closed_loop=closed_loop, stretches=stretches, sections=(("braun7_masks", masks.mask_costs, masks.render),),
    walker_calls=((BraunWalk, "phase"),))  # a mode's phase, made on its first use
