"""sympy lambdify of d(C qd + G)/d(q, qd), for the benchmark (the symbolic side's own tool).

`python -m codegen.lambdify_bench MODEL < inputs.json` reads {"q": [...], "qd": [...],
"p": [...]} and prints JSON: the seconds to differentiate and lambdify, the median
microseconds per call of the lambdified function, and its value (row-major).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import sympy as sp

from .lagrangian import derive
from .models import discover


def main() -> int:
    name = sys.argv[1]
    data = json.load(sys.stdin)
    t0 = time.perf_counter()
    d = derive(discover()[name].model.MODEL)
    t1 = time.perf_counter()
    x = sp.Matrix.vstack(d.q, d.qd)
    J = d.bias_forces.jacobian(x)
    f = sp.lambdify([list(d.q), list(d.qd), list(d.p)], J, modules="numpy", cse=True)
    t2 = time.perf_counter()
    args = [np.array(data[k], dtype=float) for k in ("q", "qd", "p")]
    value = np.asarray(f(*args), dtype=float)
    reps = int(data.get("reps", 200))
    times = []
    for _ in range(5):
        s = time.perf_counter()
        for _ in range(reps):
            f(*args)
        times.append((time.perf_counter() - s) / reps)
    print(json.dumps({"derivation_s": t1 - t0, "lambdify_s": t2 - t1, "call_us": float(np.median(times)) * 1e6,
                      "value": value.tolist()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
