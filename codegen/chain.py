"""A generic planar chain of N links on a floating base, to measure how derivation scales.

`python -m codegen.chain 3 15` derives chains of 3..15 links (absolute angles, each
link with its own mass, length, mass centre and inertia) and prints, as JSON, the
seconds of the Lagrangian derivation and of the SX translation of each.
"""

from __future__ import annotations

import json
import sys
import time

from .export import SXModel, model_functions
from .lagrangian import derive
from .multibody import Body, Joint, Parameter, PlanarModel


def chain_model(n: int) -> PlanarModel:
    params = [Parameter("gravity", 9.81, "m/s^2", "gravity", "nonnegative"),
              Parameter("slope_deg", 0.0, "deg", "slope")]
    bodies, joints = [], []
    for i in range(n):
        p = {k: Parameter(f"{k}{i}", v, u, f"link {i} {k}", d) for k, v, u, d in (
            ("m", 1.0, "kg", "positive"), ("l", 0.5, "m", "positive"), ("c", 0.25, "m", "real"),
            ("I", 0.02, "kg m^2", "nonnegative"))}
        params += p.values()
        s = {k: v.symbol for k, v in p.items()}
        bodies.append(Body(f"link{i}", f"th{i}", "base" if i == 0 else f"end{i - 1}", s["m"], s["I"], (s["c"], 0),
                           {f"end{i}": (s["l"], 0)}))
        if i:
            joints.append(Joint(f"u{i}", f"link{i - 1}", f"link{i}"))
    return PlanarModel(name=f"chain{n}", title=f"planar chain of {n} links", convention="horizontal_ccw",
                       coordinates=("x", "z", *[f"th{i}" for i in range(n)]), base=("base", "x", "z"),
                       bodies=tuple(bodies), joints=tuple(joints), parameters=tuple(params))


def main(argv=None) -> int:
    lo, hi = (int(a) for a in (argv or sys.argv[1:] or ["3", "15"]))
    out = {}
    for n in range(lo, hi + 1):
        t0 = time.perf_counter()
        d = derive(chain_model(n))
        t1 = time.perf_counter()
        model_functions(SXModel(d))
        out[n] = {"derivation_s": t1 - t0, "sx_s": time.perf_counter() - t1}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
