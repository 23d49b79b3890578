"""What braun7's row masks cost: its closed loop specialized to a visited mode against the masked one.

The generated braun7 closed loop `gauss_closed_loop` takes the contact mode's 0/1 row mask m as
an input, so one function serves every mode: eq. (4)'s Schur complement is the full 10 x 10
S~ = D S D + (I - D), and eq. (7)'s null-space terms are built for every row (and eq. (7)'s M, A
and solves once more for the controller's model p_c).  The library also holds the closed loop
specialized to each listed mask and to p_c = p (`gauss_closed_loop_m<mask>`,
codegen/models/braun7_control.py: CasADi folds the 0/1 products, the solves shrink to the active
rows, the controller's M, A and solves are the plant's), which the runs call
(bipedsim.braun.system.specialization).  Here both are timed in C (bipedsim.batch, interleaved
batches) on braun-nominal's (10 s) samples of each mode it visits, with the modes' time shares
and the specialized functions' largest difference from the masked ones.  A section of braun7's
WalkerBench (bench.py).
"""

from __future__ import annotations

import collections
import time
from pathlib import Path

import numpy as np


def mask_costs(tmp: Path, quick: bool = False) -> dict:
    """{mask: time share, instructions, µs masked and specialized (None: no specialization), max diff}."""
    from .. import batch
    from ..backend import serialized_functions
    from ..cases import settings_table, walker_for
    from ..model import load_model
    from .system import specialization

    settings, params = settings_table("braun-nominal").resolve("braun-nominal", {})
    r = walker_for("braun-nominal").run("braun-nominal", settings, params, steps=None, duration=10.0)
    inputs = r.extra["mode_inputs"]
    share = collections.Counter()
    for (a, name), b in zip(r.entries, [e[0] for e in r.entries[1:]] + [len(r.t)]):
        share[inputs[name]["m"].tobytes()] += r.t[b - 1] - r.t[a]
    functions = load_model("braun7", **r.params).workspace().functions
    symbolic = serialized_functions("braun7")
    rng = np.random.default_rng(0)
    repeats = 3 if quick else 7
    rows = {}
    for key, seconds in share.most_common():
        m = np.frombuffer(key)
        mode = next(v for v in inputs.values() if v["m"].tobytes() == key)
        on = np.array([inputs[name]["m"].tobytes() == key for name in r.phase])
        X = r.x[on][rng.integers(0, on.sum(), 2000)]
        T = np.zeros(len(X))
        suffix = specialization(m, mode["p"], mode["c"])
        names = {"masked": "gauss_closed_loop"} | ({"specialized": "gauss_closed_loop" + suffix} if suffix else {})
        times, out = {k: [] for k in names}, {}
        for _ in range(repeats):
            for k, name in names.items():
                f = functions[name]
                f.inputs[2][:], f.inputs[3][:], f.inputs[4][:] = mode["p"], mode["c"], m
                t0 = time.perf_counter()
                out[k] = batch.evaluate(f, {0: X, 1: T}, [0])[0]
                times[k].append((time.perf_counter() - t0) / len(X))
        us = {k: float(np.median(v) * 1e6) for k, v in times.items()}
        rows["".join(str(int(v)) for v in m)] = {
            "time_share": float(seconds / r.simulated_time), "specialized": bool(suffix),
            "masked_instructions": symbolic["gauss_closed_loop"].n_instructions(),
            "specialized_instructions": symbolic[names["specialized"]].n_instructions() if suffix else None,
            "masked_us": us["masked"], "specialized_us": us.get("specialized"),
            "max_difference": float(np.max(np.abs(out["specialized"] - out["masked"]))) if suffix else None}
    return rows


def render(rows: dict) -> list[str]:
    """The section's lines (its heading first)."""
    L = ["braun7's row masks: its closed loop specialized to a visited mode's mask and p_c = p against the masked "
         "one (C)",
         f"{'mask':<12} {'time share':>10} {'instructions':>18} {'µs masked':>10} {'specialized':>12} {'x':>5} "
         f"{'max diff':>9}"]
    for m, row in rows.items():
        if row["specialized"]:
            L.append(f"{m:<12} {row['time_share']:>10.1%} {row['masked_instructions']:>8} -> "
                     f"{row['specialized_instructions']:<7} {row['masked_us']:>10.2f} {row['specialized_us']:>12.2f} "
                     f"{row['masked_us'] / row['specialized_us']:>5.1f} {row['max_difference']:>9.1e}")
        else:
            L.append(f"{m:<12} {row['time_share']:>10.1%} {row['masked_instructions']:>8} {'(masked)':<10} "
                     f"{row['masked_us']:>10.2f} {'-':>12}")
    masked = sum(row["time_share"] * row["masked_us"] for row in rows.values())
    run = sum(row["time_share"] * (row["specialized_us"] or row["masked_us"]) for row in rows.values())
    L.append(f"{'over the run':<12} {sum(row['time_share'] for row in rows.values()):>10.1%} {'':>18} {masked:>10.2f} "
             f"{run:>12.2f} {masked / run:>5.1f}")
    return L
