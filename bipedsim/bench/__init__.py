"""`make bench`: what the generated code costs, measured on this machine in one run.

* codegen: derivation, SX/CSE and C writing per model (a fresh `python -m codegen`
  into a temporary folder), compile time and generated C size;
* per call of the main functions: in a C loop (harness.c, dlopen on the same library),
  from Python through ctypes with preallocated buffers (`CompiledFunction.call`), the
  checked Model API, `casadi.external` with numpy arguments, and CasADi's virtual
  machine on the serialized functions.

Each timing is a median over batches after a warm-up.  Compare ratios within one run:
the machine's speed drifts.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..backend import CFLAGS, compiler, load_functions, shared_library
from ..generated import ROOT, generated_dir, model_entry, model_names

HARNESS = Path(__file__).with_name("harness.c")


def median_time(fn, reps: int, batches: int = 7) -> float:
    """Median seconds per call of fn() over `batches` batches of `reps` calls."""
    for _ in range(max(1, reps // 10)):
        fn()
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        times.append((time.perf_counter() - t0) / reps)
    return float(np.median(times))


def _harness(tmp: Path) -> Path:
    exe = tmp / "harness"
    subprocess.run([compiler(), "-O2", "-o", str(exe), str(HARNESS), "-ldl"], check=True)
    return exe


def c_loop_ns(exe: Path, lib: Path, symbol: str, inputs: list[np.ndarray], reps: int) -> tuple[float, np.ndarray]:
    stdin = " ".join(f"{v:.17g}" for a in inputs for v in np.ravel(a))
    out = subprocess.run([str(exe), str(lib), symbol, str(reps)], input=stdin, capture_output=True, text=True,
                         check=True).stdout.split("\n")
    return float(out[0]), np.array([float(v) for v in out[1].split()])


def codegen_costs(tmp: Path) -> dict:
    out = tmp / "generated"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "codegen", "--out", str(out)], cwd=ROOT, check=True, capture_output=True,
                   env=dict(os.environ, PYTHONHASHSEED="0"))
    total = time.perf_counter() - t0
    per_model = json.loads((ROOT / "build" / "codegen_timings.json").read_text())
    for name, entry in per_model.items():
        t0 = time.perf_counter()
        subprocess.run([compiler(), *CFLAGS, "-o", str(tmp / f"{name}.so"), str(out / f"{name}.c"), "-lm"],
                       check=True)
        entry["compile_s"] = time.perf_counter() - t0
    return {"codegen_wall_s": total, "models": per_model}


def per_call_costs(name: str, exe: Path | None, quick: bool) -> dict:
    from ..model import load_model

    model = load_model(name)
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, model.n)
    qd = rng.normal(0, 1, model.n)
    u = rng.normal(0, 10, model.m)
    args = {"q": q, "qd": qd, "u": u, "p": model.p}
    entry = model_entry(name)
    _, vm = load_functions(name, "casadi")
    import casadi

    lib = shared_library(name)
    reps = 2000 if quick else 20000
    api = {
        "mass_matrix": lambda: model.mass_matrix(q),
        "bias_forces": lambda: model.bias_forces(q, qd),
        "point_jacobians": lambda: model.point_jacobian("left_toe", q),
        "forward_dynamics": lambda: model.forward_dynamics(q, qd, u),
    }
    for cset in model.constraint_sets:
        api[f"constrained_dynamics_{cset}"] = lambda c=cset: model.constrained_dynamics(c, q, qd, u)
    timed = list(api)
    rows = {}
    for fname in timed:
        spec = entry["functions"][fname]
        inputs = [args[k] for k, _ in spec["inputs"]]
        f = model.functions[fname]
        f(*inputs)
        ext = casadi.external(spec["symbol"], str(lib))
        row = {
            "python_ctypes_us": median_time(f.call, reps) * 1e6,
            "python_api_us": median_time(api[fname], reps) * 1e6,
            "casadi_external_numpy_us": median_time(lambda: ext(*inputs), max(reps // 20, 50)) * 1e6,
            "casadi_vm_us": median_time(lambda: vm[fname](*inputs), max(reps // 20, 50)) * 1e6,
        }
        if exe is not None:
            ns, first = c_loop_ns(exe, lib, spec["symbol"], inputs, reps * 10)
            row["c_loop_us"] = ns / 1e3
            row["c_matches_python"] = bool(np.allclose(first, np.ravel(f.call()[0], order="F"), rtol=1e-12,
                                                       atol=1e-12))
        rows[fname] = row
    return rows


def main(quick: bool = False, json_path: str | None = None) -> int:
    if compiler() is None:
        print("bench: needs a C compiler", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        exe = _harness(tmp)
        costs = codegen_costs(tmp)
        calls = {name: per_call_costs(name, exe, quick) for name in model_names()}
    result = {
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "python": sys.version.split()[0]},
        "versions": _versions(),
        "cflags": list(CFLAGS),
        "codegen_seconds": costs["codegen_wall_s"],
        "codegen": costs["models"],
        "per_call": calls,
    }
    print(render(result))
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(result, indent=1))
        print(f"\nwrote {json_path}")
    return 0


def _versions() -> dict:
    import casadi
    import scipy

    return {"numpy": np.__version__, "scipy": scipy.__version__, "casadi": casadi.__version__}


def render(r: dict) -> str:
    lines = [f"codegen, both models from a clean tree: {r['codegen_seconds']:.2f} s (wall, incl. start-up)",
             f"{'model':<10} {'derive s':>9} {'SX+CSE s':>9} {'write s':>8} {'compile s':>10} {'C kB':>7}"]
    for name, c in r["codegen"].items():
        lines.append(f"{name:<10} {c['derivation_s']:>9.2f} {c['export_s']:>9.2f} {c['write_s']:>8.2f} "
                     f"{c['compile_s']:>10.2f} {c['c_bytes'] / 1e3:>7.0f}")
    lines.append("")
    lines.append(f"{'per call, µs (median)':<40} {'C loop':>6} {'ctypes':>6} {'API':>5} {'external':>8} "
                 f"{'VM':>6} {'ctypes/C':>9}")
    for name, rows in r["per_call"].items():
        for fname, row in rows.items():
            c = row.get("c_loop_us", float("nan"))
            lines.append(f"{name:<8} {fname:<31} {c:>6.2f} {row['python_ctypes_us']:>6.2f} "
                         f"{row['python_api_us']:>5.1f} {row['casadi_external_numpy_us']:>8.1f} "
                         f"{row['casadi_vm_us']:>6.1f} {row['python_ctypes_us'] / c:>8.1f}x"
                         + ("" if row.get("c_matches_python", True) else "  C/PYTHON MISMATCH"))
    return "\n".join(lines)
