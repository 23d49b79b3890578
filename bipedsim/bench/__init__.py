"""`make bench` (`python -m bipedsim bench [--quick] [--json FILE]`): measured here, in one run.

1. Jacobians, compiled against numeric (jacobians.py): each walker's closed-loop state
   derivative at its states, its controlled phases' decoupling matrix and L_f^2 h, and every
   model's unconstrained dynamics against Pinocchio's analytical derivatives; errors against an
   extended-precision reference (precision.py), finite-difference errors over steps.
2. Per-call costs of the main compiled functions, in a C loop (harness.c) and from
   Python (ctypes, the checked API, casadi.external, CasADi's virtual machine).
3. Whole runs: each walker's, the simulation alone and the whole run (with its analysis); one
   more run of each timed by parts (time_split): the C loop's steps and events, the engine's and
   the walker's Python per event, the analysis maps.
4. Codegen: derivation, SX/CSE, writing and compilation per model, C size, and the
   derivation time of a generic planar chain of 3..15 links with its fitted exponent.
5. A walker's stride (Poincare) map: its Jacobian and multipliers from compiled variational
   sensitivities along one stride against central differences of whole-stride simulations.
6. Integrators: steps, right-hand side evaluations and global error of DOPRI5 at the runs'
   tolerance against DOP853 at the tolerance giving the same error, on the walkers' smooth
   stretches (integrators.py).
7. A walker's own measurements (its WalkerBench's sections).
Then the performance issue's table: each figure against its target, ok or MISS.
What a walker adds (its states, runs, stretches, stride map, sections) is its WalkerBench,
`BENCH` of its walker package ("module:attribute", e.g. bipedsim/olensek/bench.py): nothing
here names a model.

Timings are medians over batches after a warm-up; compare them as ratios within one
run (the machine drifts).  Figures and the JSON go to build/bench/ unless --json says
otherwise.  docs/benchmarks.md says how to read the table.
"""

from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..backend import (CFLAGS, DERIVATIVES, GENERATED_CFLAGS, compiler, generated_source, library_path,
                       load_functions, shared_library)
from ..generated import ROOT, model_entry, model_names
from ..hybrid import interrupt_requested
from ..walking import EXIT_INTERRUPTED
from . import integrators, jacobians
from .timing import build_harness, c_loop_ns, median_time

OUT = ROOT / "build" / "bench"


@dataclass(frozen=True)
class WalkerBench:
    """A walker's part of the benchmark (its walker package's BENCH names it, "module:attribute").

    states: what its closed-loop Jacobians are evaluated at (for the table's heading)
    runs: (label, case, settings, run length, target) of its whole runs; target: the TARGETS key
          of its real-time factor
    closed_loop(model, exe, quick) -> {phase or mode: jacobians.jacobian_row(...)}
    lie_derivatives(model, quick) -> {phase: row} of its controlled phases (jacobians.lie_derivatives)
    stride_map(quick) -> its stride map's Jacobian, compiled sensitivities against differences
    stretches(quick) -> {label: (rhs(t, x), x0, t0, t1, rtol, atol, h_max)}: smooth stretches of its
          runs for the integrator comparison (integrators.py)
    sections: (key, measure(tmp, quick) -> rows, render(rows) -> lines) of its own measurements;
          the JSON keeps rows under key, the first line rendered is the section's heading
    walker_calls: (owner, attribute) of its own Python that the engine calls other than through
          its reset map, observers and phase functions (time_split counts them as the walker's)
    """

    states: str = ""
    runs: tuple = ()
    closed_loop: Callable | None = None
    lie_derivatives: Callable | None = None
    stride_map: Callable | None = None
    stride_states: str = ""
    stretches: Callable | None = None
    sections: tuple = ()
    walker_calls: tuple = ()


def walker_benches() -> dict[str, WalkerBench]:
    """Every registered walker's WalkerBench, by model (walkers without one left out)."""
    import importlib

    from ..walkers import walkers

    out = {}
    for model, w in walkers().items():
        if w.BENCH is not None:
            module, attribute = w.BENCH.split(":")
            out[model] = getattr(importlib.import_module(module), attribute)
    return out


def walker_sections() -> dict[str, Callable]:
    """The walkers' own sections in order: JSON key -> render(rows) -> lines."""
    return {key: render for b in walker_benches().values() for key, _, render in b.sections}


TARGETS = {  # the issues' aims, checked in the table (no test asserts a time)
    "rhs_c_us": 1.2, "rhs_python_us": 5.0, "speedup_c": 5.0, "speedup_python": 20.0, "accuracy_gain": 1000.0,
    "realtime_factor": 400.0, "realtime_factor_feasible": 250.0, "run_wall_over_simulation": 1.25,
    "codegen_seconds": 20.0,
}


def _children_cpu() -> float:
    """CPU seconds (user + system) of this process's finished child processes: what a job costs
    whatever else loads the machine."""
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def codegen_costs(tmp: Path, chain_max: int) -> dict:
    """A fresh `python -m codegen` into tmp, compiled; and the chain's scaling."""
    out = tmp / "generated"
    env = dict(os.environ, PYTHONHASHSEED="0")
    cpu0 = _children_cpu()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "codegen", "--out", str(out), "--timings", str(tmp / "timings.json")],
                   cwd=ROOT, check=True, capture_output=True, env=env)
    codegen_wall = time.perf_counter() - t0
    codegen_cpu, cpu0 = _children_cpu() - cpu0, _children_cpu()
    per_model = json.loads((tmp / "timings.json").read_text())

    manifest = json.loads((out / "manifest.json").read_text())["models"]
    pieces = {name: [out / f["path"] for kind, f in sorted(manifest[name]["files"].items(), key=lambda kv: kv[0])
                     if kind.split("_")[0] == "c"] for name in per_model}
    flags = [f for f in GENERATED_CFLAGS if f != "-shared"]  # as the runtime builds them

    def compile_piece(src):
        t0 = time.perf_counter()
        subprocess.run([compiler(), *flags, "-c", "-o", str(src.with_suffix(".o")), str(src)], check=True)
        return time.perf_counter() - t0

    t0 = time.perf_counter()
    every = [src for name in per_model for src in pieces[name]]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:  # every piece of every model, as `make build`
        seconds = dict(zip(every, pool.map(compile_piece, every)))
        links = {name: pool.submit(subprocess.run, [compiler(), *GENERATED_CFLAGS, "-o", str(tmp / f"{name}.so"),
                                                    *[str(p.with_suffix(".o")) for p in pieces[name]], "-lm"],
                                   check=True) for name in per_model}
        for job in links.values():
            job.result()
    compile_wall = time.perf_counter() - t0
    compile_cpu = _children_cpu() - cpu0
    for name, entry in per_model.items():
        entry["compile_s"] = sum(seconds[p] for p in pieces[name])  # its pieces one after another
        entry["compile_pieces_s"] = [seconds[p] for p in pieces[name]]
        deriv = out / f"{name}_derivatives.c"
        entry["derivatives_c_bytes"] = sum(p.stat().st_size for p in out.glob(f"{name}_derivatives*.c")) \
            if deriv.exists() else 0
    chain = json.loads(subprocess.run([sys.executable, "-m", "codegen.chain", "3", str(chain_max)], cwd=ROOT,
                                      check=True, capture_output=True, text=True, env=env).stdout)
    n = np.array([int(k) for k in chain])
    t = np.array([v["derivation_s"] + v["sx_s"] for v in chain.values()])
    exponent = float(np.polyfit(np.log(n), np.log(t), 1)[0])
    return {"codegen_wall_s": codegen_wall, "compile_wall_s": compile_wall, "models": per_model,
            "codegen_cpu_s": codegen_cpu, "compile_cpu_s": compile_cpu, "largest_piece_s": max(seconds.values()),
            "chain": chain, "chain_exponent": exponent}


def per_call_costs(name: str, exe: Path, quick: bool) -> dict:
    from ..model import load_model
    import casadi

    model = load_model(name)
    rng = np.random.default_rng(0)
    q, qd, u = rng.uniform(-1, 1, model.n), rng.normal(0, 1, model.n), rng.normal(0, 10, model.m)
    args = {"q": q, "qd": qd, "u": u, "p": model.p}
    entry = model_entry(name)
    _, vm = load_functions(name, "casadi")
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
    rows = {}
    for fname, call_api in api.items():
        spec = entry["functions"][fname]
        inputs = [args[k] for k, _ in spec["inputs"]]
        f = model.functions[fname]
        f(*inputs)
        ext = casadi.external(spec["symbol"], str(lib))
        ns, first = c_loop_ns(exe, lib, spec["symbol"], inputs, reps * 10)
        rows[fname] = {
            "c_loop_us": ns / 1e3,
            "python_ctypes_us": median_time(f.call, reps) * 1e6,
            "python_api_us": median_time(call_api, reps) * 1e6,
            "casadi_external_numpy_us": median_time(lambda: ext(*inputs), max(reps // 20, 50)) * 1e6,
            "casadi_vm_us": median_time(lambda: vm[fname](*inputs), max(reps // 20, 50)) * 1e6,
            "c_matches_python": bool(np.allclose(first, np.ravel(f.call()[0], order="F"), rtol=1e-12, atol=1e-12)),
        }
    return rows


class _PartTimer:
    """Wall time spent in wrapped calls, by part: each call's own time, less that of the timed
    calls inside it (which count to their own parts)."""

    def __init__(self):
        self.seconds: dict[str, float] = {}
        self._inner = [0.0]  # the time of the timed calls inside each running one, innermost last

    def wrap(self, fn: Callable, part: str) -> Callable:
        def timed(*args, **kwargs):
            self._inner.append(0.0)
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - t0
                self.seconds[part] = self.seconds.get(part, 0.0) + elapsed - self._inner.pop()
                self._inner[-1] += elapsed

        return timed

    @contextmanager
    def around(self, calls):
        """calls: (owner, attribute, part): each attribute wrapped while the block runs, then put back."""
        saved = []
        try:
            for owner, name, part in calls:
                saved.append((owner, name, vars(owner).get(name), name in vars(owner)))
                setattr(owner, name, self.wrap(getattr(owner, name), part))
            yield self
        finally:
            for owner, name, own, had in reversed(saved):
                if had:
                    setattr(owner, name, own)
                else:
                    delattr(owner, name)


def time_split(case: str, settings: dict, params: dict, kw: dict, walker_calls=()) -> dict:
    """One run of `case` timed by parts (time.perf_counter around the existing calls): the C loop's
    steps (bipedsim_advance) and events (bipedsim_locate); the walker's Python the engine calls (its
    reset map, observers and phase functions through hybrid._guarded, and its walker_calls); the
    engine's Python, the rest of the simulation (simulate itself, the C loop's Python side); per
    event, and the analysis maps (bipedsim.batch.evaluate) within the rest of the run.  Made after
    runs of the same case (whole_runs' repeats): an init_from=cycle start's orbit is searched once
    and kept, and that search's walks, start-up outside the simulation, would count here."""
    from .. import batch, hybrid, steploop
    from ..cases import walker_for

    lib = steploop.library()
    calls = [(lib, "bipedsim_advance", "c_steps_s"), (lib, "bipedsim_locate", "c_events_s"),
             (hybrid, "_guarded", "walker_python_s"), (batch, "evaluate", "analysis_maps_s")]
    calls += [(owner, name, "walker_python_s") for owner, name in walker_calls]
    with _PartTimer().around(calls) as timer:
        t0 = time.perf_counter()
        result = walker_for(case).run(case, settings, params, **kw)
        run_s = time.perf_counter() - t0 - result.setup_time
    part = {k: timer.seconds.get(k, 0.0) for k in ("c_steps_s", "c_events_s", "walker_python_s", "analysis_maps_s")}
    sim, T, events = result.wall_time, result.simulated_time, len(result.events)
    c_loop = part["c_steps_s"] + part["c_events_s"]
    engine = sim - c_loop - part["walker_python_s"]
    return part | {
        "simulated_s": T, "simulation_s": sim, "realtime_factor": T / sim, "c_loop_s": c_loop,
        "c_loop_realtime_factor": T / c_loop if c_loop > 0 else math.inf, "engine_python_s": engine, "events": events,
        "engine_python_us_per_event": engine / max(events, 1) * 1e6,
        "walker_python_us_per_event": part["walker_python_s"] / max(events, 1) * 1e6,
        "run_s": run_s, "analysis_s": run_s - sim, "analysis_other_s": run_s - sim - part["analysis_maps_s"]}


def whole_runs(quick: bool = False) -> dict:
    """Each walker's runs (its WalkerBench's), each `repeats` times: the median wall time of its simulation (the engine) and of the whole
    walker run (simulation and analysis: torques, forces, monitors, summary; start-up apart); then
    one more run timed by parts (`split`, time_split)."""
    from ..cases import settings_table, walker_for

    repeats = 1 if quick else 3
    out = {}
    for bench, (name, case, over, kw, target) in ((b, run) for b in walker_benches().values() for run in b.runs):
        settings, params = settings_table(case).resolve(case, over)
        sim, whole = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            result = walker_for(case).run(case, settings, params, **kw)
            whole.append(time.perf_counter() - t0 - result.setup_time)
            sim.append(result.wall_time)
        wall, run_wall = float(np.median(sim)), float(np.median(whole))
        stats = result.extra.get("stats") or result.extra.get("engine_stats") or {}
        T = result.simulated_time
        out[name] = {"status": result.status, "simulated_s": T, "wall_s": wall, "setup_s": result.setup_time,
                     "realtime_factor": T / wall, "run_wall_s": run_wall, "run_realtime_factor": T / run_wall,
                     "run_wall_over_simulation": run_wall / wall, "repeats": repeats, "samples": len(result.t),
                     "steps": stats.get("n_steps"), "rejected": stats.get("n_rejected"),
                     "rhs_evals": stats.get("n_rhs_evals"),
                     "steps_per_simulated_s": stats.get("n_steps", math.nan) / T,
                     "rhs_evals_per_simulated_s": stats.get("n_rhs_evals", math.nan) / T,
                     "realtime_target": TARGETS[target],
                     "numeric_jacobian": "not used: the integrator is explicit (DOPRI5), no run uses a Jacobian",
                     "split": time_split(case, settings, params, kw, bench.walker_calls)}
    return out


def figures(result: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for model, rows in result["closed_loop"].items():
        for phase, row in rows.items():
            for kind, errors in row["fd_error_by_step"].items():
                h = [float(k) for k in errors]
                ax.loglog(h, list(errors.values()), "o-", ms=3, label=f"{model} {phase} {kind} differences")
            ax.axhline(row["jacobian_max_error"] or 1e-17, ls="--", lw=0.8, color="k")
    ax.set_xlabel("finite-difference step")
    ax.set_ylabel("max |J - J_ref| / max |J_ref|")
    ax.set_title("closed-loop Jacobians:\nfinite differences vs compiled (dashed)", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "fd_error.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    chain = result["codegen"]["chain"]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    n = [int(k) for k in chain]
    ax.loglog(n, [v["derivation_s"] + v["sx_s"] for v in chain.values()], "o-")
    ax.set_xlabel("links")
    ax.set_ylabel("derivation + SX translation [s]")
    ax.set_title(f"planar chain: time ~ n^{result['codegen']['chain_exponent']:.2f}")
    fig.tight_layout()
    paths.append(out / "chain_scaling.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def _by(result_rows: dict, key: str) -> dict:
    return {model: {phase: row[key] for phase, row in rows.items()} for model, rows in result_rows.items()}


def build_derivatives_library() -> float | None:
    """Compile the benchmark's derivatives library; its build time, or None when it was cached."""
    cached = all(library_path(generated_source(name, DERIVATIVES)).exists() for name in model_names())
    t0 = time.perf_counter()
    for name in model_names():
        shared_library(name, library=DERIVATIVES)
    return None if cached else time.perf_counter() - t0


class _Interrupted(Exception):
    def __init__(self, section: str):
        super().__init__(section)
        self.section = section


def main(quick: bool = False, json_path: str | None = None) -> int:
    if compiler() is None:
        print("bench: needs a C compiler", file=sys.stderr)
        return 2
    from ..model import load_model

    OUT.mkdir(parents=True, exist_ok=True)
    path = Path(json_path) if json_path else OUT / "bench.json"
    path.parent.mkdir(parents=True, exist_ok=True)  # the interrupted path writes here too
    done: dict = {}

    def section(key: str, compute):
        """One section of the benchmark; after a Ctrl-C (the first one asks, it does not abort)
        the sections finished so far are written, marked incomplete."""
        if interrupt_requested():
            raise _Interrupted(key)
        done[key] = compute()
        return done[key]

    try:
        with tempfile.TemporaryDirectory() as tmpdir:
            tmp = Path(tmpdir)
            exe = build_harness(tmp)
            costs = section("codegen", lambda: codegen_costs(tmp, chain_max=9 if quick else 15))
            # the benchmark's derivatives library: its build time only when this run built it
            derivatives_build = section("derivatives_library_build_s", build_derivatives_library)
            benches = walker_benches()
            closed = section("closed_loop", lambda: {
                model: b.closed_loop(load_model(model), exe, quick) for model, b in benches.items() if b.closed_loop})
            lie = section("lie_derivatives", lambda: {
                model: b.lie_derivatives(load_model(model), quick) for model, b in benches.items() if b.lie_derivatives})
            aba = section("unconstrained_vs_pinocchio", lambda: {
                name: jacobians.pinocchio_aba(load_model(name), exe, quick) for name in model_names()})
            lambdified = section("bias_jacobian_vs_lambdify", lambda: {
                name: jacobians.lambdify_comparison(load_model(name), exe, quick) for name in model_names()})
            calls = section("per_call", lambda: {name: per_call_costs(name, exe, quick) for name in model_names()})
            sections = {key: section(key, lambda measure=measure: measure(tmp, quick))
                        for b in benches.values() for key, measure, _ in b.sections}
        runs = section("runs", lambda: whole_runs(quick))
        # the first walker's stride map with compiled sensitivities (the JSON's `poincare`)
        stride = next((b for b in benches.values() if b.stride_map), None)
        poincare = section("poincare", lambda: stride.stride_map(quick) | {"states": stride.stride_states})
        integrator = section("integrators", lambda: integrators.comparison(quick))
    except _Interrupted as stop:
        from ..output import atomic_write

        partial = {"complete": False, "interrupted_before": stop.section, "quick": quick} | done
        atomic_write(path, lambda f: f.write(json.dumps(partial, indent=1, default=float)))
        print(f"bench: interrupted before {stop.section}; wrote the finished sections "
              f"({', '.join(done) or 'none'}) to {path}", file=sys.stderr)
        return EXIT_INTERRUPTED
    result = {
        "machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "python": sys.version.split()[0]},
        "versions": _versions(),
        "cflags": list(CFLAGS),
        "generated_cflags": list(GENERATED_CFLAGS),
        "quick": quick,
        "codegen_seconds": costs["codegen_wall_s"] + costs["compile_wall_s"],
        "codegen": costs,
        "derivatives_library_build_s": derivatives_build,
        "closed_loop": closed,
        "lie_derivatives": lie,
        "unconstrained_vs_pinocchio": aba,
        "bias_jacobian_vs_lambdify": lambdified,
        "per_call": calls,
        "runs": runs,
        "realtime_factor": {case: r["realtime_factor"] for case, r in runs.items()},
        "run_wall_over_simulation": {case: r["run_wall_over_simulation"] for case, r in runs.items()},
        "poincare": poincare,
        "poincare_sensitivity_s": poincare["sensitivity_s"],
        "poincare_fd_s": poincare["fd_s"],
        "poincare_max_error": poincare["max_error"],
        "poincare_multipliers": poincare["multipliers"],
        "integrators": integrator,
    } | sections
    for key in ("rhs_c_us", "rhs_python_us", "jacobian_c_us", "jacobian_python_us", "jacobian_max_error"):
        result[key] = _by(closed, key)
    for src, dst in (("jacobian_fd_central_c_us", "jacobian_fd_c_us"),
                     ("jacobian_fd_central_python_us", "jacobian_fd_python_us"),
                     ("jacobian_fd_central_max_error", "jacobian_fd_max_error")):
        result[dst] = _by(closed, src)
    result["targets"] = target_rows(result)
    result["figures"] = [str(p) for p in figures(result, OUT)]
    print(render(result))
    path.parent.mkdir(parents=True, exist_ok=True)
    from ..output import atomic_write

    atomic_write(path, lambda f: f.write(json.dumps(result | {"complete": True}, indent=1, default=float)))
    print(f"\nwrote {path} and {', '.join(result['figures'])}")
    return 0


def _versions() -> dict:
    import casadi
    import scipy

    versions = {"numpy": np.__version__, "scipy": scipy.__version__, "casadi": casadi.__version__}
    try:
        import pinocchio

        versions["pinocchio"] = pinocchio.__version__
    except ImportError:
        pass
    return versions


def _mark(ok: bool) -> str:
    return "ok " if ok else "MISS"


def target_rows(r: dict) -> list[dict]:
    """The performance issue's table: each figure of this run against its target."""
    T = TARGETS
    rows = []

    def row(figure: str, value: float, target: float, at_least: bool, text: str):
        rows.append({"figure": figure, "value": value, "target": target, "at_least": at_least,
                     "ok": bool(value >= target if at_least else value <= target), "text": text})

    for case, run in r["runs"].items():
        goal = run["realtime_target"]
        row(f"{case}: simulation, x real time", run["realtime_factor"], goal, True, f"{run['realtime_factor']:.0f}x")
        row(f"{case}: whole run, x real time", run["run_realtime_factor"], goal, True,
            f"{run['run_realtime_factor']:.0f}x")
        row(f"{case}: whole run / simulation", run["run_wall_over_simulation"], T["run_wall_over_simulation"], False,
            f"{run['run_wall_over_simulation']:.2f}")
    closed = r["closed_loop"]
    for model, phases in closed.items():
        worst = max(phases, key=lambda k: phases[k]["rhs_c_us"])
        masked = phases[worst].get("rhs_masked_c_us")  # braun7: the mode's specialized RHS, the masked one beside it
        row(f"{model} closed-loop RHS in C (slowest phase, {worst}), µs", phases[worst]["rhs_c_us"], T["rhs_c_us"],
            False, f"{phases[worst]['rhs_c_us']:.2f}" + (f" (masked {masked:.2f})" if masked is not None else ""))
    for where, key, goal in (("C", "c", T["speedup_c"]), ("Python", "python", T["speedup_python"])):
        speed = {f"{m} {p}": row_[f"jacobian_fd_central_{key}_us"] / row_[f"jacobian_{key}_us"]
                 for m, ph in closed.items() for p, row_ in ph.items()}
        worst = min(speed, key=speed.get)
        row(f"Jacobian: compiled vs central differences, {where} (every phase; slowest {worst})", speed[worst], goal,
            True, f"{min(speed.values()):.1f}-{max(speed.values()):.1f}x")
    n = len(r["codegen"]["models"])
    row(f"make codegen + compile, {n} models, s", r["codegen_seconds"], T["codegen_seconds"], False,
        f"{r['codegen_seconds']:.1f}")
    return rows


def render_integrators(rows: dict) -> list[str]:
    """Section 6's lines."""
    L = ["6. integrators on smooth stretches (one phase, controller held): DOPRI5 at the run's tolerance against "
         "DOP853 at the loosest swept tolerance with no larger global error",
         f"{'stretch':<34} {'h_max':>6} {'pair':<7} {'rtol':>8} {'steps':>6} {'RHS':>6} {'error':>9}  DOP853/DOPRI5 RHS"]
    for name, row in rows.items():
        for label, r in (("", row), ("", row["without_h_max"])):
            d5, d8 = r["dopri5"], r["dop853"]
            h = f"{r['h_max']:g}" if math.isfinite(r["h_max"]) else "none"
            L.append(f"{name:<34} {h:>6} {'DOPRI5':<7} {d5['rtol']:>8.1e} {d5['steps']:>6} {d5['rhs_evals']:>6} "
                     f"{d5['error']:>9.1e}")
            L.append(f"{'':<34} {'':>6} {'DOP853':<7} {d8['rtol']:>8.1e} {d8['steps']:>6} {d8['rhs_evals']:>6} "
                     f"{d8['error']:>9.1e}  {r['rhs_evals_ratio']:.2f}")
    return L


def render_runs(runs: dict) -> list[str]:
    """Section 3's lines."""
    T = TARGETS
    L = []
    L.append("3. whole runs: the simulation alone and the whole walker run (simulation and analysis), wall-time "
             "medians; start-up apart")
    L.append(f"{'run':<23} {'status':<8} {'sim. s':>6} {'sim wall':>8} {'x real':>6} {'':<12} {'run wall':>8} "
             f"{'x real':>6} {'':<12} {'run/sim':>7} {'':<10} {'steps/s':>7} {'RHS/s':>7}")
    for case, row in runs.items():
        goal, ratio = row["realtime_target"], row["run_wall_over_simulation"]
        L.append(f"{case:<23} {row['status']:<8} {row['simulated_s']:>6.2f} {row['wall_s']:>8.3f} "
                 f"{row['realtime_factor']:>6.0f} {_mark(row['realtime_factor'] >= goal)} >= {goal:<4.0f} "
                 f"{row['run_wall_s']:>8.3f} {row['run_realtime_factor']:>6.0f} "
                 f"{_mark(row['run_realtime_factor'] >= goal)} >= {goal:<4.0f} {ratio:>7.2f} "
                 f"{_mark(ratio <= T['run_wall_over_simulation'])} <= {T['run_wall_over_simulation']:<4} "
                 f"{row['steps_per_simulated_s']:>7.0f} {row['rhs_evals_per_simulated_s']:>7.0f}")
    L.append("")
    return L


def render_split(runs: dict) -> list[str]:
    """Section 3's split: one more run of each timed by parts."""
    L = ["   by parts (one more run each, time_split): the simulation's C loop (steps, events), the engine's and the "
         "walker's Python (µs per event), and the analysis",
         f"{'run':<23} {'sim s':>6} {'C steps':>7} {'C events':>8} {'C x real':>8} {'events':>6} "
         f"{'engine µs/ev':>12} {'walker µs/ev':>12} {'analysis s':>10} {'maps s':>7}"]
    for case, row in runs.items():
        s = row["split"]
        L.append(f"{case:<23} {s['simulation_s']:>6.3f} {s['c_steps_s']:>7.3f} {s['c_events_s']:>8.4f} "
                 f"{s['c_loop_realtime_factor']:>8.0f} {s['events']:>6} {s['engine_python_us_per_event']:>12.0f} "
                 f"{s['walker_python_us_per_event']:>12.0f} {s['analysis_s']:>10.3f} {s['analysis_maps_s']:>7.3f}")
    L.append("")
    return L


def render(r: dict) -> str:
    T = TARGETS
    L = []
    states = "; ".join(f"{m}: {b.states}" for m, b in walker_benches().items() if b.closed_loop)
    L.append(f"1. Jacobian of the closed-loop state derivative ({states})")
    L.append(f"{'phase':<24} {'method':<26} {'C µs':>9} {'Python µs':>10} {'error':>9}")
    for phase, row in [(f"{m} {p}", row) for m, rows in r["closed_loop"].items() for p, row in rows.items()]:
        L.append(f"{phase:<24} {'right-hand side':<26} {row['rhs_c_us']:>9.2f} {row['rhs_python_us']:>10.2f} {'':>9}"
                 f"  {_mark(row['rhs_c_us'] <= T['rhs_c_us'])} C<={T['rhs_c_us']}"
                 f" {_mark(row['rhs_python_us'] <= T['rhs_python_us'])} Py<={T['rhs_python_us']}")
        L.append(f"{'':<24} {'compiled, by the equations':<26} {row['jacobian_c_us']:>9.2f} "
                 f"{row['jacobian_python_us']:>10.2f} {row['jacobian_max_error']:>9.1e}  "
                 f"= {row['jacobian_c_us'] / row['rhs_c_us']:.1f} RHS; instructions {row['jacobian_instructions']} "
                 f"(the RHS {row['rhs_instructions']})")
        L.append(f"{'':<24} {'CasADi VM (same Function)':<26} {'':>9} {row['jacobian_vm_us']:>10.1f}")
        for kind in ("forward", "central"):
            L.append(f"{'':<24} {kind + ' differences':<26} {row[f'jacobian_fd_{kind}_c_us']:>9.2f} "
                     f"{row[f'jacobian_fd_{kind}_python_us']:>10.1f} {row[f'jacobian_fd_{kind}_max_error']:>9.1e}")
        if "rhs_masked_c_us" in row:  # braun7: the masked functions, for every mode
            L.append(f"{'':<24} {'masked: RHS, Jacobian':<26} {row['rhs_masked_c_us']:>9.2f} "
                     f"{row['rhs_masked_python_us']:>10.2f}  ; {row['jacobian_masked_c_us']:.2f} C, "
                     f"{row['jacobian_masked_python_us']:.2f} Py ({row['jacobian_masked_instructions']} instructions), "
                     f"central differences {row['jacobian_fd_central_masked_c_us']:.2f} C: "
                     f"{row['jacobian_fd_central_masked_c_us'] / row['jacobian_masked_c_us']:.1f}x in C, "
                     f"{row['jacobian_fd_central_masked_python_us'] / row['jacobian_masked_python_us']:.1f}x from Python")
        sc = row["jacobian_fd_central_c_us"] / row["jacobian_c_us"]
        sp = row["jacobian_fd_central_python_us"] / row["jacobian_python_us"]
        acc = row["jacobian_fd_central_max_error"] / max(row["jacobian_max_error"], 1e-300)
        L.append(f"{'':<24} compiled vs central: {sc:.1f}x faster in C ({_mark(sc >= T['speedup_c'])}), {sp:.1f}x from "
                 f"Python ({_mark(sp >= T['speedup_python'])}), {acc:.1e}x more accurate "
                 f"({_mark(acc >= T['accuracy_gain'])})")
    L.append("")
    L.append("   decoupling matrix L_g L_f h and L_f^2 h (Python µs; errors of LgLfh / Lf2h)")
    for phase, row in [(f"{m} {p}", row) for m, rows in r["lie_derivatives"].items() for p, row in rows.items()]:
        for key, label in (("compiled", "compiled"), ("frost", "FROST: compiled dh/dq + numpy f, g"),
                           ("fd", "finite differences of L_f h")):
            L.append(f"{phase:<18} {label:<36} {row[f'{key}_python_us']:>9.1f}   "
                     f"{row[f'{key}_LgLfh_error']:.1e} / {row[f'{key}_Lf2h_error']:.1e}")
    L.append("")
    L.append("   unconstrained dynamics d qdd / d (q, qd): compiled AD vs Pinocchio computeABADerivatives")
    for name, row in r["unconstrained_vs_pinocchio"].items():
        if row:
            L.append(f"{name:<9} compiled C {row['compiled_c_us']:.2f} µs, Python {row['compiled_python_us']:.2f} µs "
                     f"(error {row['compiled_max_error']:.1e}); Pinocchio Python {row['pinocchio_python_us']:.2f} µs "
                     f"(error {row['pinocchio_max_error']:.1e}) "
                     f"{_mark(row['compiled_python_us'] < row['pinocchio_python_us'])}")
    L.append("")
    L.append("   d (C qd + G) / d (q, qd): compiled AD vs sympy lambdify (numpy, with CSE)")
    for name, row in r["bias_jacobian_vs_lambdify"].items():
        L.append(f"{name:<9} compiled C {row['compiled_c_us']:.2f} µs, Python {row['compiled_python_us']:.2f} µs "
                 f"(error {row['compiled_max_error']:.1e}); lambdify {row['lambdify_python_us']:.1f} µs "
                 f"(error {row['lambdify_max_error']:.1e}, {row['lambdify_setup_s']:.1f} s to derive and lambdify)")
    L.append("")
    L.append(f"2. per call, µs (median)          {'C loop':>7} {'ctypes':>7} {'API':>6} {'external':>9} {'VM':>7}")
    for name, rows in r["per_call"].items():
        for fname, row in rows.items():
            L.append(f"{name:<8} {fname:<32.32} {row['c_loop_us']:>7.2f} {row['python_ctypes_us']:>7.2f} "
                     f"{row['python_api_us']:>6.1f} {row['casadi_external_numpy_us']:>9.1f} {row['casadi_vm_us']:>7.1f}"
                     + ("" if row["c_matches_python"] else "  C/PYTHON MISMATCH"))
    L.append("")
    L += render_runs(r["runs"])
    L += render_split(r["runs"])
    c = r["codegen"]
    L.append(f"4. codegen from a clean tree: {c['codegen_wall_s']:.1f} s (CPU {c['codegen_cpu_s']:.1f} s) + compiling "
             f"(every piece in parallel; CPU {c['compile_cpu_s']:.1f} s, the largest piece {c['largest_piece_s']:.1f} s) "
             f"{c['compile_wall_s']:.1f} s = "
             f"{r['codegen_seconds']:.1f} s ({_mark(r['codegen_seconds'] <= T['codegen_seconds'])} <= "
             f"{T['codegen_seconds']:.0f} s); benchmark derivatives library: "
             + (f"{r['derivatives_library_build_s']:.1f} s" if r["derivatives_library_build_s"] is not None
                else "already built (build/lib), not timed"))
    L.append(f"{'model':<10} {'derive s':>9} {'SX+CSE s':>9} {'write s':>8} {'compile s':>10} {'C kB':>7} "
             f"{'deriv. C kB':>12}  pieces (compile s)")
    for name, m in c["models"].items():
        L.append(f"{name:<10} {m['derivation_s']:>9.2f} {m['export_s']:>9.2f} {m['write_s']:>8.2f} "
                 f"{m['compile_s']:>10.2f} {m['c_bytes'] / 1e3:>7.0f} {m['derivatives_c_bytes'] / 1e3:>12.0f}  "
                 + " ".join(f"{v:.1f}" for v in m.get("compile_pieces_s", [])))
    L.append(f"planar chain 3..{max(int(k) for k in c['chain'])} links: derivation time ~ n^{c['chain_exponent']:.2f}")
    L.append("")
    p = r["poincare"]
    L.append(f"5. stride map of {p.get('states', '')} (Jacobian in the tangent coordinates: the state on the contact, "
             "the between-step memory, the hand-over torques)")
    L.append(f"{'method':<44} {'wall s':>8} {'|lambda|max':>12}")
    L.append(f"{'compiled sensitivities along one stride':<44} {p['sensitivity_s']:>8.3f} "
             f"{p['spectral_radius']['sensitivity']:>12.6f}  ({p['sensitivity_stage_evaluations']} stage evaluations)")
    L.append(f"{'central differences, eps 1e-6':<44} {p['fd_s']:>8.3f} {p['spectral_radius']['fd']:>12.6f}  "
             f"({p['fd_strides']} strides)")
    L.append(f"{'':<44} sensitivities {p['fd_s'] / p['sensitivity_s']:.1f}x faster; Jacobian difference "
             f"{p['max_error']:.1e}, leading multipliers {p['multiplier_error']:.1e}")
    if "max_error_fd_eps_1e-4" in p:
        L.append(f"{'':<44} against central differences with eps 1e-4: {p['max_error_fd_eps_1e-4']:.1e}, "
                 f"multipliers {p['multiplier_error_fd_eps_1e-4']:.1e}")
    lead = ", ".join(f"{complex(*v):.4f}".strip("()") for v in p["multipliers"]["sensitivity"][:3])
    L.append(f"{'':<44} leading multipliers: {lead}")
    if "cycle_s" in p:  # `cycle` of the same case: the walk to the fixed point, Newton, the multipliers
        L.append(f"{'cycle ' + p['cycle_case'] + ' (target < 2 s)':<44} {p['cycle_s']:>8.3f} "
                 f"{p['cycle_max_multiplier']:>12.6f}  ({p['cycle_status']}, residual {p['cycle_residual']:.1e})")
    L.append("")
    L += render_integrators(r["integrators"])
    for k, (key, render_rows) in enumerate(walker_sections().items()):
        if key in r:
            L.append("")
            lines = render_rows(r[key])
            L += [f"{7 + k}. {lines[0]}", *lines[1:]]
    L.append("")
    L.append("Targets (the performance issue's table, this run)")
    for t in r["targets"]:
        L.append(f"  {t['figure']:<78} {t['text']:>10}  {_mark(t['ok'])} {'>=' if t['at_least'] else '<='} "
                 f"{t['target']:g}")
    return "\n".join(L)

