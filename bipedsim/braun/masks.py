"""What braun7's row masks cost: its closed loop specialized to a visited mode against the masked one.

The generated braun7 closed loop (`gauss_closed_loop`) takes the contact mode's 0/1 row mask m
as an input, so one library serves every mode: eq. (4)'s Schur complement is the full 10 x 10
S~ = D S D + (I - D), and eq. (7)'s null-space terms are built for every row.  Here the same
SX Function is called with a visited mode's mask as a constant (CasADi folds the 0/1 products
and the solves shrink to the active rows), generated and compiled beside the masked one,
and both are timed in C (bipedsim.batch) on the run's samples; the time share is that of the
modes with the mask in braun-nominal (10 s).  The specialized functions give the masked ones'
numbers (the largest difference is reported).  A section of braun7's WalkerBench (bench.py).
"""

from __future__ import annotations

import collections
import ctypes
import subprocess
import time
from pathlib import Path

import numpy as np

from ..backend import CFLAGS, CompiledFunction, compiler
from ..generated import generated_dir


def _spec(f) -> dict:
    return {"inputs": [[f.name_in(i), f.size1_in(i)] for i in range(f.n_in())],
            "outputs": [[f.name_out(i), f.size1_out(i), f.size2_out(i)] for i in range(f.n_out())]}


def mask_costs(tmp: Path, quick: bool = False, n_masks: int = 3) -> dict:
    import casadi as cs

    from .. import batch
    from ..cases import settings_table, walker_for

    settings, params = settings_table("braun-nominal").resolve("braun-nominal", {})
    r = walker_for("braun-nominal").run("braun-nominal", settings, params, steps=None, duration=10.0)
    share = collections.Counter()
    for (a, name), b in zip(r.entries, [e[0] for e in r.entries[1:]] + [len(r.t)]):
        share[r.extra["mode_inputs"][name]["m"].tobytes()] += r.t[b - 1] - r.t[a]
    masks = [(np.frombuffer(k), v / r.simulated_time) for k, v in share.most_common(n_masks)]
    fs = {f.name(): f for f in cs.StringDeserializer((generated_dir() / "braun7.casadi").read_text()).unpack()}
    g = fs["braun7_gauss_closed_loop"]
    x, t, p, c = cs.SX.sym("x", g.size1_in(0)), cs.SX.sym("t"), cs.SX.sym("p", g.size1_in(2)), cs.SX.sym("c", g.size1_in(3))
    special = [cs.Function(f"bench_mask{k}", [x, t, p, c], [g(x, t, p, c, cs.DM(m))], {"cse": True})
               for k, (m, _) in enumerate(masks)]
    cg = cs.CodeGenerator("masks.c", {"with_header": False, "verbose": False})
    for f in (*special, g):
        cg.add(f)
    cg.generate(str(tmp) + "/")
    lib_path = tmp / "masks.so"
    subprocess.run([compiler(), *CFLAGS, "-o", str(lib_path), str(tmp / "masks.c"), "-lm"], check=True)
    lib = ctypes.CDLL(str(lib_path))
    general = CompiledFunction(lib, g.name(), _spec(g))
    inputs = r.extra["mode_inputs"]
    rng = np.random.default_rng(0)
    rows = {}
    repeats = 3 if quick else 7
    for k, (m, frac) in enumerate(masks):
        mode = next(v for v in inputs.values() if v["m"].tobytes() == m.tobytes())
        on = np.array([inputs[name]["m"].tobytes() == m.tobytes() for name in r.phase])
        X = r.x[on][rng.integers(0, on.sum(), 2000)]
        T = np.zeros(len(X))
        sp = CompiledFunction(lib, special[k].name(), _spec(special[k]))
        sp.inputs[2][:], sp.inputs[3][:] = mode["p"], mode["c"]
        general.inputs[2][:], general.inputs[3][:], general.inputs[4][:] = mode["p"], mode["c"], m
        times = {"masked": [], "specialized": []}
        for _ in range(repeats):
            for key, f in (("masked", general), ("specialized", sp)):
                t0 = time.perf_counter()
                out = batch.evaluate(f, {0: X, 1: T}, [0])[0]
                times[key].append((time.perf_counter() - t0) / len(X))
                if key == "masked":
                    ref = out
        rows["".join(str(int(v)) for v in m)] = {
            "time_share": float(frac), "masked_instructions": g.n_instructions(),
            "specialized_instructions": special[k].n_instructions(),
            "masked_us": float(np.median(times["masked"]) * 1e6),
            "specialized_us": float(np.median(times["specialized"]) * 1e6),
            "max_difference": float(np.max(np.abs(out - ref)))}
    return rows


def render(rows: dict) -> list[str]:
    """The section's lines (its heading first)."""
    L = ["braun7's row masks: its closed loop specialized to a visited mode's mask against the masked one (C)",
         f"{'mask':<12} {'time share':>10} {'instructions':>18} {'µs masked':>10} {'specialized':>12} {'x':>5} "
         f"{'max diff':>9}"]
    for m, row in rows.items():
        L.append(f"{m:<12} {row['time_share']:>10.0%} {row['masked_instructions']:>8} -> "
                 f"{row['specialized_instructions']:<7} {row['masked_us']:>10.2f} {row['specialized_us']:>12.2f} "
                 f"{row['masked_us'] / row['specialized_us']:>5.1f} {row['max_difference']:>9.1e}")
    return L
