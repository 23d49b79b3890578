"""braun7's part of the benchmark (`python -m bipedsim bench`; bipedsim.bench.WalkerBench).

The Gauss-principle closed loop's Jacobian with one foot and with both feet down (a
braun-nominal walk), and the whole runs braun-nominal for 10 s, also under its feasible
reading from the walking cycle (its QP on the C loop when compiled).
"""

from __future__ import annotations

import numpy as np

from ..bench import WalkerBench
from ..bench.jacobians import jacobian_row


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
    """braun7: the Gauss-principle closed loop's Jacobian with one foot and with both feet down."""
    return {mode: jacobian_row(model, exe, "gauss_closed_loop", "gauss_jacobian",
                                [x, np.array([t]), p, c, m], 1, quick)
            for mode, (x, t, p, c, m) in braun_modes().items()}


FEASIBLE = {"contact_release": "feasible", "init_from": "cycle"}
BENCH = WalkerBench(
    states="braun-nominal",
    runs=(("braun-nominal", "braun-nominal", {}, {"steps": None, "duration": 10.0}),
          ("braun-nominal/feasible", "braun-nominal", FEASIBLE, {"steps": None, "duration": 10.0})),
    closed_loop=closed_loop)
