"""The sweep's engines timed against each other (issue #11's targets), in one go:

    python -m bipedsim.bench.sweeps [--points-per-axis 10] [--steps 60] [--workers 2] [--rounds 1] [--json FILE]

A grid of olensek8 case3 points (v_gait_d x q_T_d, points-per-axis squared), each walked for
`steps` steps, swept whole (bipedsim.sweep, into a fresh --out each time: what a user waits for,
the store and a LocalCluster's start included) serially in this process, on a process pool of
`workers` and on a dask LocalCluster of `workers` processes; `rounds` > 1 repeats the three in
turn (the machine drifts: compare within a round).  Targets: pool <= 0.6 x serial, LocalCluster
<= 1.3 x pool.  Every engine's table is checked equal to the serial one.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

TARGETS = {"pool_over_serial": 0.6, "dask_over_pool": 1.3}


def measure(points_per_axis: int = 10, steps: int = 60, workers: int = 2, rounds: int = 1) -> dict:
    import bipedsim
    from bipedsim.sweeps import TIMING_COLUMNS

    n = points_per_axis
    grid = {"v_gait_d": f"0.8:1.15:{n}", "q_T_d": f"0:0.09:{n}"}
    engines = {"serial": {"workers": 1}, "pool": {"workers": workers},
               "dask_local": {"workers": workers, "dask": "local"}}
    out = {"points": n * n, "steps": steps, "workers": workers, "cpus": os.cpu_count(), "rounds": []}
    reference = None
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            times = {"load_before": os.getloadavg()[0]}
            for name, kw in engines.items():
                t0 = time.perf_counter()
                df = bipedsim.sweep("case3", grid=grid, steps=steps, out=Path(tmp) / f"{name}{r}", progress=False,
                                    **kw)
                times[name] = time.perf_counter() - t0
                cols = [c for c in df.columns if c not in TIMING_COLUMNS]
                if reference is None:
                    reference = df[cols]
                elif not df[cols].equals(reference):
                    raise AssertionError(f"the {name} table differs from the serial one")
                times[f"{name}_walking"] = int((df["status"] == "walking").sum())
                times[f"{name}_point_wall_sum"] = float(df["point_wall_time"].sum())
                times[f"{name}_point_cpu_sum"] = float(df["point_cpu_time"].sum())
            times["load_after"] = os.getloadavg()[0]
            times["pool_over_serial"] = times["pool"] / times["serial"]
            times["dask_over_pool"] = times["dask_local"] / times["pool"]
            out["rounds"].append(times)
    return out


def render(m: dict) -> str:
    lines = [f"sweep engines: {m['points']} olensek8 case3 points of {m['steps']} steps, {m['workers']} workers, "
             f"{m['cpus']} cores"]
    for k, t in enumerate(m["rounds"]):
        lines.append(f"  round {k + 1} (load {t['load_before']:.1f} -> {t['load_after']:.1f}): serial "
                     f"{t['serial']:.1f} s, pool {t['pool']:.1f} s, dask LocalCluster {t['dask_local']:.1f} s; "
                     f"pool/serial {t['pool_over_serial']:.2f} (target <= {TARGETS['pool_over_serial']}), "
                     f"dask/pool {t['dask_over_pool']:.2f} (target <= {TARGETS['dask_over_pool']}); "
                     f"{t['serial_walking']} of {m['points']} walking; the points' own wall (CPU) time summed: "
                     + ", ".join(f"{e} {t[e + '_point_wall_sum']:.1f} ({t[e + '_point_cpu_sum']:.1f}) s"
                                 for e in ("serial", "pool", "dask_local")))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bipedsim.bench.sweeps", description=__doc__.split("\n\n")[0])
    ap.add_argument("--points-per-axis", type=int, default=10)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)
    m = measure(args.points_per_axis, args.steps, args.workers, args.rounds)
    print(render(m))
    if args.json:
        from ..output import write_json

        write_json(Path(args.json), m)
    return 0


if __name__ == "__main__":
    sys.exit(main())
