"""Tutorial: where in parameter space do the two bipeds walk, how fast, and how stably?

    python examples/walking_maps.py [--out out/maps] [--workers 2] [--dask ADDRESS|local] [--figures docs]

Both papers tuned their controllers by hand.  A sweep answers the question for a whole region at
once: every point is one run (`bipedsim.sweep` walks them in parallel and returns a pandas
DataFrame, one row a point), and with `cycle=True` each point's periodic gait is found too, so
its largest Floquet multiplier says how quickly a disturbance dies out (below 1: stable).

1. olensek8 (Olensek & Matjacic 2010): the desired gait speed v_gait_d and trunk angle q_T_d
   are the controller's two commands (Table 2 varies exactly these).  Where does it walk?
2. braun7 (Braun & Goldfarb 2009): the paper says the stance-hip spring k_hip_s1 and the
   upper-body equilibrium angle theta_b set the speed (its fast and slow gaits change just these
   two).  Does the speed follow them, and where does the walk stop?

The same from the command line:

    python -m bipedsim sweep case3 --grid v_gait_d=0.6:1.3:8 --grid q_T_d=-0.1:0.3:9 --steps 40 \\
        --cycle --out out/maps/olensek8
    python -m bipedsim sweep braun-nominal --grid k_hip_s1=600:900:7 --grid theta_b=80:90:5 \\
        --duration 10 --cycle --out out/maps/braun7

Each --out directory holds results.parquet (the table; `--resume` continues an interrupted
sweep), sweep.json and a figure per quantity; this script also draws the two maps of docs/.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import bipedsim
from bipedsim.plotting.sweep import maps

OLENSEK = {"case": "case3", "grid": {"v_gait_d": "0.6:1.3:8", "q_T_d": "-0.1:0.3:9"}, "steps": 40}
BRAUN = {"case": "braun-nominal", "grid": {"k_hip_s1": "600:900:7", "theta_b": "80:90:5"}, "duration": 10.0}


def walking_share(df) -> str:
    return f"{(df['status'] == 'walking').sum()} of {len(df)} points walk"


def stability(df) -> list[str]:
    """The second panel: the largest multiplier where the cycle was found, else the cost of transport."""
    if "max_multiplier" in df and df["max_multiplier"].notna().any():
        return ["max_multiplier"]
    return ["cost_of_transport"] if "cost_of_transport" in df else []


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out/maps", help="the sweeps' directories go here (default out/maps)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: the cores)")
    ap.add_argument("--dask", default=None, help="a dask scheduler address, or `local`")
    ap.add_argument("--figures", default="docs", help="where the two maps go (default docs/)")
    ap.add_argument("--resume", action="store_true", help="continue the sweeps in --out")
    args = ap.parse_args(argv)
    out, figs = Path(args.out), Path(args.figures)
    figs.mkdir(parents=True, exist_ok=True)

    # 1. olensek8: the walking region over the two commands, its speed and stability
    spec = OLENSEK
    o8 = bipedsim.sweep(spec["case"], grid=spec["grid"], steps=spec["steps"], cycle=True, workers=args.workers,
                        dask=args.dask, out=out / "olensek8", resume=args.resume)
    print(f"olensek8 {spec['case']}: {walking_share(o8)}")
    walking = o8[o8["status"] == "walking"]
    print(walking[["v_gait_d", "q_T_d", "settled_speed", "max_multiplier"]].describe().loc[["min", "max"]])
    maps(o8, "v_gait_d", "q_T_d", ["settled_speed", *stability(o8)], figs / "sweep-olensek8.png",
         title=f"olensek8 ({spec['case']}, {spec['steps']} steps): settled speed and the cycle's largest "
               "|multiplier|; x: fell")

    # 2. braun7: speed over the stance-hip spring and the upper-body angle
    spec = BRAUN
    b7 = bipedsim.sweep(spec["case"], grid=spec["grid"], duration=spec["duration"], cycle=True,
                        workers=args.workers, dask=args.dask, out=out / "braun7", resume=args.resume)
    print(f"braun7 {spec['case']}: {walking_share(b7)}; cycle: {', '.join(sorted(set(b7['cycle_status'].dropna())))}")
    print(b7.pivot(index="theta_b", columns="k_hip_s1", values="settled_speed").round(3))
    second = stability(b7)
    maps(b7, "k_hip_s1", "theta_b", ["settled_speed", *second], figs / "sweep-braun7.png",
         title=f"braun7 ({spec['case']}, {spec['duration']:g} s from rest): settled speed and "
               f"{second[0].replace('_', ' ') if second else ''}; x: did not walk")
    print(f"wrote {figs / 'sweep-olensek8.png'}, {figs / 'sweep-braun7.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
