"""Parameter sweeps: every point of a grid or a random sample walked in parallel, into a table that
grows as points finish and resumes where an interrupted sweep stopped.  (The module is `sweeps`:
`bipedsim.sweep` is the function.)

    python -m bipedsim sweep case3 --grid v_gait_d=0.8:1.2:5 --grid q_T_d=0,0.05 --out out/sweep
    bipedsim.sweep("case3", grid={"v_gait_d": "0.8:1.2:5"}, workers=2, out="out/sweep")   # a DataFrame

Points.  `--grid NAME=START:STOP:N` is N evenly spaced values from START to STOP (both included),
`--grid NAME=V1,V2,...` the values given; the grid is the Cartesian product of its axes (the last
varies fastest).  `--random N --range NAME=LO:HI ...` draws N points uniformly in the box
(numpy's default_rng(seed), so one seed gives the same points); with a grid too, every grid point
is walked with every draw.  Every point's settings (the swept ones over the `--set` ones) are
resolved and checked by the walker's settings table before anything runs.

Engines (none of our own): `concurrent.futures.ProcessPoolExecutor` for `--workers N` (1: in this
process), dask.distributed's Client for `--dask ADDRESS`, a LocalCluster of N worker processes
for `--dask local`.  The libraries are compiled before the sweep starts (bipedsim/libraries.py);
workers never compile (BIPEDSIM_NO_COMPILE), and a dask worker that cannot load them is refused
before any point runs.

Store (--out DIR), docs/sweeps.md: `sweep.json` (the case, the `--set` settings, run length and
`--cycle`: what a `--resume` must repeat; and each session), `parts/<key>.parquet` (one row, written
atomically when its point finishes), `results.parquet` (every row, sorted by the swept settings,
consolidated atomically at the end, on Ctrl-C and every CONSOLIDATE parts, after which those parts
are removed) and the figures.  A point's key is a hash of its complete resolved settings and
model parameters: `--resume` runs only the points whose key has no row (and those whose worker
died: status "crashed").
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import signal
import socket
import threading
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .hybrid import INTERRUPTED, interrupt_requested, interruptible

GRID_SYNTAX = "NAME=START:STOP:N or NAME=V1,V2,..."
RANGE_SYNTAX = "NAME=LO:HI"
CONSOLIDATE = 200  # part files consolidated into results.parquet during a sweep
CRASHED = "crashed"  # status of a point whose worker process died while running it
FAILED = ("error", CRASHED)
# columns that differ between two sweeps of the same points (times, where a point ran): leave them
# out to compare two sweeps' tables
TIMING_COLUMNS = ("worker", "point_wall_time", "point_cpu_time", "wall_time", "setup_time", "realtime_factor",
                  "session", "cycle_wall_time")
# summary keys not in a row: constant over a sweep (sweep.json has them) or per step
SKIPPED_KEYS = ("model", "case", "per_step", "human_comparison", "bipedsim")
FIRST_COLUMNS = ("status", "reason", "fall_cause", "steps", "simulated_time", "mean_speed", "settled_speed",
                 "settled_step_length", "settled_cadence", "settled_double_support_fraction",
                 "settled_periodicity_residual", "cost_of_transport", "max_multiplier", "cycle_status",
                 "cycle_residual", "wall_time", "point_wall_time", "point_cpu_time")
LAST_COLUMNS = ("warnings", "worker", "session", "key")


def _require(module: str, what: str):
    try:
        return __import__(module)
    except ModuleNotFoundError:
        raise ValueError(f"{what} needs {module}: pip install 'bipedsim[studies]'") from None


# --- points ---------------------------------------------------------------------------------

def axis_values(name: str, spec) -> tuple:
    """A grid axis: "START:STOP:N" (N >= 2 evenly spaced, both ends included), "V1,V2,..." or a sequence."""
    if isinstance(spec, str):
        spec = spec.strip()
        if ":" in spec:
            parts = spec.split(":")
            try:
                start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
                if len(parts) != 3 or not (math.isfinite(start) and math.isfinite(stop)):
                    raise ValueError
            except (ValueError, IndexError):
                raise ValueError(f"--grid {name}={spec}: START:STOP:N takes two numbers and a whole number N "
                                 f"(e.g. {name}=0.8:1.2:5)") from None
            if n < 2:
                raise ValueError(f"--grid {name}={spec}: N = {n} values, need at least 2 (one value: --set {name}=V)")
            return tuple(float(v) for v in np.linspace(start, stop, n))
        values = tuple(v.strip() for v in spec.split(","))
    elif isinstance(spec, (list, tuple, np.ndarray)):
        values = tuple(v.item() if isinstance(v, np.generic) else v for v in spec)
    else:
        values = (spec,)
    if not values or any(isinstance(v, str) and not v for v in values):
        raise ValueError(f"--grid {name}={spec!r}: give {GRID_SYNTAX}")
    return values


def parse_grid(items) -> dict[str, tuple]:
    """--grid items ("NAME=...") -> {NAME: values}; a name given twice is an error."""
    out = {}
    for item in items:
        name, sep, spec = item.partition("=")
        if not sep or not name.strip() or not spec.strip():
            raise ValueError(f"--grid takes {GRID_SYNTAX}, got {item!r}")
        if name.strip() in out:
            raise ValueError(f"--grid {name.strip()} given twice")
        out[name.strip()] = axis_values(name.strip(), spec)
    return out


def range_bounds(name: str, spec) -> tuple[float, float]:
    """A random range: "LO:HI" or (LO, HI), finite with LO < HI."""
    try:
        lo, hi = (spec.split(":") if isinstance(spec, str) else spec)
        lo, hi = float(lo), float(hi)
    except (TypeError, ValueError):
        raise ValueError(f"--range {name}={spec!r}: give {RANGE_SYNTAX} (two numbers)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"--range {name}={spec!r}: need finite LO < HI")
    return lo, hi


def parse_ranges(items) -> dict[str, tuple[float, float]]:
    out = {}
    for item in items:
        name, sep, spec = item.partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--range takes {RANGE_SYNTAX}, got {item!r}")
        if name.strip() in out:
            raise ValueError(f"--range {name.strip()} given twice")
        out[name.strip()] = range_bounds(name.strip(), spec)
    return out


def points(grid: dict, ranges: dict | None = None, n_random: int | None = None, seed: int = 0) -> list[dict]:
    """The sweep's points (NAME -> value): the grid's Cartesian product (last axis fastest), each with
    every one of n_random uniform draws in `ranges` (numpy default_rng(seed): reproducible)."""
    ranges = ranges or {}
    both = sorted(set(grid) & set(ranges))
    if both:
        raise ValueError(f"{', '.join(both)}: both a --grid and a --range; sweep each setting one way")
    if ranges and not n_random:
        raise ValueError("--range needs --random N (how many points to draw)")
    if n_random is not None and (isinstance(n_random, bool) or int(n_random) != n_random or n_random < 1):
        raise ValueError(f"--random N takes a whole number of points >= 1, got {n_random!r}")
    if n_random and not ranges:
        raise ValueError("--random N needs at least one --range NAME=LO:HI")
    if not grid and not ranges:
        raise ValueError(f"nothing to sweep: give --grid {GRID_SYNTAX}, or --random N with --range {RANGE_SYNTAX}")
    grid_points = [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())]
    draws = [{}]
    if ranges:
        lo, hi = np.array([r[0] for r in ranges.values()]), np.array([r[1] for r in ranges.values()])
        sample = np.random.default_rng(seed).uniform(lo, hi, size=(int(n_random), len(ranges)))
        draws = [dict(zip(ranges, map(float, row))) for row in sample]
    return [g | d for g in grid_points or [{}] for d in draws]


def point_key(settings: dict, params: dict) -> str:
    """A point's identity: a hash of its complete resolved settings and model parameters."""
    text = json.dumps({"settings": settings, "params": params}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass
class Sweep:
    """A checked sweep: its points' tasks and what defines it (sweep.json)."""

    case: str
    model: str
    fixed: dict  # the --set settings, resolved
    swept: list  # the swept names (grid, then ranges)
    tasks: list  # one per point: {"case", "key", "swept", "overrides", "steps", "duration", "cycle"}
    steps: int | None
    duration: float | None
    cycle: bool
    definition: dict = field(default_factory=dict)  # what --resume must repeat

    @classmethod
    def make(cls, case: str, grid=None, ranges=None, n_random=None, seed=0, fixed=None, steps=None,
             duration=None, cycle=False) -> "Sweep":
        from .cases import settings_table, walker_for
        from .walking import check_run_length

        walker = walker_for(case)  # an unknown case names the known ones
        check_run_length(steps, duration)
        grid = {k: axis_values(k, v) for k, v in (grid or {}).items()}
        ranges = {k: range_bounds(k, v) for k, v in (ranges or {}).items()}
        if seed is None or isinstance(seed, bool) or int(seed) != seed or seed < 0:
            raise ValueError(f"--seed takes a whole number >= 0, got {seed!r}")
        pts = points(grid, ranges, n_random, int(seed))
        fixed = dict(fixed or {})
        table = settings_table(case)
        swept = [*grid, *ranges]
        unknown = [k for k in swept if k not in table.settings and k not in table.model_parameters]
        if unknown:
            raise ValueError(f"cannot sweep {', '.join(map(repr, unknown))}: not a setting of {case}; "
                             f"settings: {', '.join(table.names())}")
        clash = sorted(set(fixed) & set(swept))
        if clash:
            raise ValueError(f"{', '.join(clash)}: both swept and --set; give each setting one way")
        tasks, seen, shown = [], {}, set()
        for p in pts:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    settings, params = table.resolve(case, fixed | p)
                except ValueError as exc:
                    raise ValueError(f"sweep point {_text(p)}: {exc}") from None
            for w in caught:  # once for the sweep, not once a point
                if str(w.message) not in shown:
                    shown.add(str(w.message))
                    warnings.warn(str(w.message), w.category, stacklevel=2)
            key = point_key(settings, params)
            if key in seen:
                raise ValueError(f"sweep points {_text(seen[key])} and {_text(p)} are the same point")
            seen[key] = p
            resolved = {k: settings[k] if k in settings else params[k] for k in p}
            tasks.append({"case": case, "key": key, "swept": resolved,
                          "overrides": {k: settings[k] if k in settings else params[k] for k in fixed} | resolved,
                          "steps": steps, "duration": duration, "cycle": bool(cycle)})
        resolved_fixed = {k: v for k, v in tasks[0]["overrides"].items() if k in fixed}
        definition = _jsonable({"case": case, "model": walker.MODEL, "fixed": resolved_fixed, "steps": steps,
                                "duration": duration, "cycle": bool(cycle)})
        return cls(case, walker.MODEL, resolved_fixed, swept, tasks, steps, duration, bool(cycle), definition)


def _text(point: dict) -> str:
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in point.items())


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=str))


# --- one point ------------------------------------------------------------------------------

def _value(v):
    """A table cell: plain Python, a non-finite number null (as the JSON summaries)."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def flatten(summary: dict, prefix: str = "") -> dict:
    """A run's summary as one row: nested keys joined by '_' (settled.speed -> settled_speed); lists,
    and the keys constant over a sweep (SKIPPED_KEYS), left out."""
    out = {}
    for k, v in summary.items():
        if not prefix and k in SKIPPED_KEYS:
            continue
        if isinstance(v, dict):
            out |= flatten(v, f"{prefix}{k}_")
        elif v is None or isinstance(v, (bool, int, float, str, np.generic)):
            out[f"{prefix}{k}"] = _value(v)
    return out


def fall_cause(status: str, reason: str) -> str | None:
    """What ended a fall: the reason after its time and step ("t = 1.68 s, step 3 (ss_left): CAUSE")."""
    return (reason.partition(": ")[2] or reason) if status == "fell" else None


def cycle_row(case: str, overrides: dict) -> dict:
    """--cycle: the periodic gait's status, largest multiplier, residual (bipedsim.periodic.cycle)."""
    from .periodic import cycle

    try:
        c = cycle(case, **overrides)
    except Exception as exc:  # noqa: BLE001 - the run's row is kept, the cycle's failure recorded
        return {"cycle_status": "error", "cycle_reason": f"{type(exc).__name__}: {exc}", "max_multiplier": None}
    halving = c.halving_steps
    return {"cycle_status": c.status, "cycle_reason": c.reason, "max_multiplier": _value(c.max_multiplier),
            "cycle_residual": _value(c.residual), "cycle_period_time": _value(c.period_time),
            "cycle_halving_steps": _value(halving), "cycle_wall_time": c.wall_s}


def run_point(task: dict) -> dict:
    """Walk one point (and with task["cycle"] find its cycle): its row.  Any failure is the row's
    status "error" with its reason; a run ended by an interrupt has status "interrupted" (not kept)."""
    from .api import plan

    t0, cpu0 = time.perf_counter(), time.process_time()
    row = dict(task["swept"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            walk = plan(task["case"], task["overrides"]).run(task["steps"], task["duration"])
            row |= flatten(walk.summary)
            row["fall_cause"] = fall_cause(walk.status, walk.reason)
            if task["cycle"] and walk.status != INTERRUPTED and not interrupt_requested():
                row |= cycle_row(task["case"], task["overrides"])
        except Exception as exc:  # noqa: BLE001 - a failed point is a row with its reason
            row |= {"status": "error", "reason": f"{type(exc).__name__}: {exc}"}
    if interrupt_requested():
        row["status"] = INTERRUPTED
    messages = list(dict.fromkeys(str(w.message) for w in caught))
    # the point's wall and CPU time in its worker: their ratio shows how much CPU the machine gave it
    return row | {"point_wall_time": time.perf_counter() - t0, "point_cpu_time": time.process_time() - cpu0,
                  "warnings": "; ".join(messages) or None,
                  "worker": f"{socket.gethostname()}:{os.getpid()}", "key": task["key"]}


def crashed_row(task: dict, why: str) -> dict:
    return dict(task["swept"]) | {"status": CRASHED, "reason": why, "key": task["key"]}


def _pool_init() -> None:
    """A pool worker: Ctrl-C between points is the sweep's to handle; never compile."""
    from .backend import NO_COMPILE

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ[NO_COMPILE] = "1"


def _pool_task(task: dict) -> dict:
    with interruptible():  # a Ctrl-C reaching the worker stops its run: the point is not kept
        return run_point(task)


def _dask_task(task: dict) -> dict:
    from .backend import NO_COMPILE

    os.environ[NO_COMPILE] = "1"  # in this worker process: bipedsim never compiles there
    return run_point(task)


def worker_check(model: str, derivatives: bool = False) -> dict:
    """On a worker, before any point: load `model` (with `derivatives`, its derivatives library too),
    the engine's loop and the walker's own C without compiling; {"error": why} or {"provenance": the
    generated model's digests}."""
    from .backend import DERIVATIVES, NO_COMPILE, load_functions
    from .generated import provenance
    from .model import load_model
    from .steploop import library
    from .walkers import walker_of_model

    os.environ[NO_COMPILE] = "1"
    try:
        load_model(model)
        if derivatives:
            load_functions(model, None, DERIVATIVES)
        library()
        for build in walker_of_model(model).runtime_libraries():
            build()
    except Exception as exc:  # noqa: BLE001 - reported to the client
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"provenance": provenance(model)}


# --- engines ----------------------------------------------------------------------------------

class _Local:
    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        pass


class Serial(_Local):
    """Every point in this process, in turn."""

    name = "serial (this process)"

    def run(self, tasks, on_row) -> None:
        for task in tasks:
            if interrupt_requested():
                return
            on_row(run_point(task))


class Pool(_Local):
    """A concurrent.futures.ProcessPoolExecutor of `workers` processes (fork where there is one: the
    workers start with this process's loaded libraries).  At most `workers` points are in flight, so a
    worker that dies (a crash breaks the whole pool) leaves few suspects: each is run again alone, and
    one that kills its worker alone is a row with status "crashed"."""

    def __init__(self, workers: int, task=_pool_task):
        self.workers, self.task = workers, task
        self.name = f"process pool ({workers} workers)"

    def _executor(self, workers):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else None
        return ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context(method), initializer=_pool_init)

    def run(self, tasks, on_row) -> None:
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pending = list(reversed(tasks))
        while pending:
            suspects, broken = [], False
            pool = self._executor(self.workers)
            try:
                running = {}
                while pending or running:
                    while pending and len(running) < self.workers and not broken and not interrupt_requested():
                        task = pending.pop()
                        try:
                            running[pool.submit(self.task, task)] = task
                        except BrokenProcessPool:
                            pending.append(task)
                            broken = True
                    if not running:
                        break
                    done, _ = wait(running, timeout=0.2, return_when=FIRST_COMPLETED)
                    for f in done:
                        task = running.pop(f)
                        try:
                            row = f.result()
                        except BrokenProcessPool:
                            suspects.append(task)
                            broken = True
                            continue
                        on_row(row)
            except BaseException:  # a second Ctrl-C, a bug: leave now, the workers end with their point
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown(wait=True)
            if interrupt_requested():
                return
            for task in suspects:  # each alone: which one kills its worker
                alone = self._executor(1)
                try:
                    row = alone.submit(self.task, task).result()
                except BrokenProcessPool:
                    row = crashed_row(task, "the worker process died running this point (a crash, out of "
                                            "memory or killed)")
                finally:
                    alone.shutdown(wait=True)
                on_row(row)
                if interrupt_requested():
                    return


@contextmanager
def _sigint_ignored():
    """SIGINT ignored while the LocalCluster starts its processes: they keep ignoring it (an ignored
    signal survives exec), so a Ctrl-C on the terminal is the sweep's to handle, not a traceback in
    each worker.  (A Ctrl-C in these few seconds is lost.)"""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)


class Dask:
    """A dask.distributed cluster through its concurrent.futures-style Client: an existing one at
    `address`, or (address "local") a LocalCluster of `workers` single-threaded worker processes."""

    def __init__(self, address: str, workers: int, model: str, task=None, derivatives: bool = False):
        _require("distributed", "--dask")
        self.address, self.workers, self.model, self.task = address, workers, model, task or _dask_task
        self.derivatives = derivatives  # the workers need the derivatives library too (--cycle)
        self.name = (f"dask LocalCluster ({workers} worker processes)" if address == "local"
                     else f"dask cluster at {address}")

    def __enter__(self):
        """Connect (or start the LocalCluster) and check every worker: before the sweep writes anything."""
        import logging

        from distributed import Client, LocalCluster

        import dask

        self.cluster = None
        if self.address == "local":
            # one point a worker at a time (no point queued behind a running one): a worker that dies
            # takes only its own point with it (the scheduler retries it, then calls it KilledWorker)
            with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}), _sigint_ignored():
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(self.address, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"--dask {self.address}: cannot connect ({exc})") from None
        try:
            self._check(self.client)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def run(self, tasks, on_row) -> None:
        from distributed import wait
        from distributed.scheduler import KilledWorker

        client = self.client
        futures = {client.submit(self.task, t, key=f"bipedsim-sweep-{t['key']}", pure=False): t for t in tasks}
        while futures:
            if interrupt_requested():
                client.cancel(list(futures))
                return
            try:
                done, _ = wait(list(futures), timeout=0.2, return_when="FIRST_COMPLETED")
            except TimeoutError:
                continue
            for f in done:
                task = futures.pop(f)
                if f.status == "finished":
                    on_row(f.result())
                elif f.status == "error":  # run_point catches the run's errors: this is the worker's
                    exc = f.exception()
                    if isinstance(exc, KilledWorker):  # it died each time the scheduler retried the point
                        on_row(crashed_row(task, f"the worker process died running this point ({exc})"))
                    else:
                        on_row(dict(task["swept"]) | {"status": "error", "reason": f"{type(exc).__name__}: {exc}",
                                                      "key": task["key"]})

    def _check(self, client) -> None:
        """Every worker loads the libraries without compiling, with the generated model we have."""
        from .generated import provenance

        ours = _jsonable(provenance(self.model))
        for worker, answer in client.run(worker_check, self.model, self.derivatives).items():
            if "error" in answer:
                raise ValueError(f"dask worker {worker} cannot run {self.model}: {answer['error']} (README: a "
                                 "cluster's workers)")
            theirs = _jsonable(answer["provenance"])
            if theirs.get("manifest_sha256") != ours.get("manifest_sha256"):
                raise ValueError(f"dask worker {worker} has another bipedsim or generated model "
                                 f"({theirs.get('version')}, manifest {str(theirs.get('manifest_sha256'))[:12]}) "
                                 f"than this one ({ours.get('version')}, {str(ours.get('manifest_sha256'))[:12]})")


def engine(workers: int | None, dask: str | None, model: str, cycle: bool = False):
    """The engine for --workers / --dask (checked)."""
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers or workers < 1):
        raise ValueError(f"--workers takes a whole number >= 1, got {workers!r}")
    if dask is not None:
        if not str(dask).strip():
            raise ValueError("--dask takes a scheduler address (tcp://host:8786) or `local`")
        if dask != "local" and workers is not None:
            raise ValueError("--workers is for a local engine; a dask cluster at an address has its own workers")
        return Dask(str(dask), int(workers or os.cpu_count() or 1), model, derivatives=cycle)
    workers = int(workers or os.cpu_count() or 1)
    return Serial() if workers == 1 else Pool(workers)


# --- the store --------------------------------------------------------------------------------

class SweepDir:
    """--out DIR of a sweep: checked and locked before it starts; rows stored as points finish."""

    MANIFEST, RESULTS, PARTS = "sweep.json", "results.parquet", "parts"

    def __init__(self, path: Path, fd: int, manifest: dict):
        self.path, self._fd, self.manifest = path, fd, manifest
        self.parts = path / self.PARTS
        self._new_parts = 0

    @classmethod
    def check(cls, arg, definition: dict, resume: bool) -> None:
        """--out DIR checked, nothing made or locked (before the engine starts)."""
        if not str(arg).strip():
            raise ValueError("--out '' names no directory: give one, e.g. --out out/sweep")
        path = Path(arg)
        if path.exists() and not path.is_dir():
            raise ValueError(f"--out {arg}: an existing file, not a directory")
        cls._manifest(arg, path, definition, resume)

    @classmethod
    def open(cls, arg, definition: dict, resume: bool) -> "SweepDir":
        """--out DIR checked, made and locked; its sweep.json to continue, or a new one."""
        from .output import _check_writable_dir, lock_directory

        cls.check(arg, definition, resume)
        path = Path(arg)
        _check_writable_dir(path, f"--out {arg}")
        fd = lock_directory(path, f"--out {arg}")
        try:
            manifest = cls._manifest(arg, path, definition, resume)  # again, now that it is ours
        except BaseException:
            os.close(fd)
            raise
        return cls(path, fd, manifest)

    @classmethod
    def _manifest(cls, arg, path: Path, definition: dict, resume: bool) -> dict:
        """The sweep.json of DIR to continue (--resume, the same definition) or a new one (a new or empty
        DIR, with or without --resume)."""
        manifest_path = path / cls.MANIFEST
        entries = [e for e in os.listdir(path) if not e.startswith(".")] if path.is_dir() else []
        if manifest_path.is_file():
            try:
                manifest = json.loads(manifest_path.read_text())
            except ValueError as exc:
                raise ValueError(f"--out {arg}: its {cls.MANIFEST} is not readable ({exc})") from None
            if not resume:
                raise ValueError(f"--out {arg} holds a sweep already: --resume continues it, or give a new directory")
            diff = [k for k in definition if manifest.get("definition", {}).get(k) != definition[k]]
            if diff:
                old = manifest.get("definition", {})
                raise ValueError(f"--resume {arg}: that sweep has other " + "; ".join(
                    f"{k} ({old.get(k)!r}, not {definition[k]!r})" for k in diff) + ": resume it with the same "
                    "case, --set, --steps/--duration and --cycle, or give a new directory")
        elif entries:
            raise ValueError(f"--out {arg} is a non-empty directory that is not a sweep's: give a new or empty one")
        else:
            manifest = {"definition": definition, "sessions": []}
        return manifest

    def start_session(self, info: dict) -> int:
        from . import __version__
        from .output import write_json

        self.manifest["sessions"].append({"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "bipedsim": __version__,
                                          **info})
        write_json(self.path / self.MANIFEST, self.manifest)
        return len(self.manifest["sessions"]) - 1

    def end_session(self, info: dict) -> None:
        from .output import write_json

        self.manifest["sessions"][-1] |= {"ended": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **info}
        write_json(self.path / self.MANIFEST, self.manifest)

    def rows(self) -> dict[str, dict]:
        """Every stored row by key: results.parquet's, then the parts' (newer) over them."""
        import pyarrow.parquet as pq

        out = {}
        if (self.path / self.RESULTS).is_file():
            out = {r["key"]: r for r in pq.read_table(self.path / self.RESULTS).to_pylist()}
        for part in sorted(self.parts.glob("*.parquet")) if self.parts.is_dir() else ():
            out |= {r["key"]: r for r in pq.read_table(part).to_pylist()}
        return out

    def add(self, row: dict) -> None:
        """One finished point, atomically: parts/<key>.parquet."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from .output import atomic_path

        with atomic_path(self.parts / f"{row['key']}.parquet") as tmp:
            pq.write_table(pa.Table.from_pylist([row]), tmp)
        self._new_parts += 1

    def consolidate(self, order: list[str]):
        """results.parquet from every row (atomically), then the parts it holds removed; the DataFrame."""
        from .output import atomic_path

        parts = sorted(self.parts.glob("*.parquet")) if self.parts.is_dir() else []
        df = frame(list(self.rows().values()), order)
        with atomic_path(self.path / self.RESULTS) as tmp:
            df.to_parquet(tmp, index=False)
        for p in parts:
            p.unlink(missing_ok=True)
        self._new_parts = 0
        return df

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def frame(rows: list[dict], swept: list[str]):
    """The rows as a DataFrame: swept settings, then FIRST_COLUMNS, the rest, LAST_COLUMNS; sorted by
    the swept settings (so the table does not depend on which point finished first)."""
    import pandas as pd

    df = pd.DataFrame.from_records(rows) if rows else pd.DataFrame(columns=[*swept, "status", "reason", "key"])
    for c in df.columns:  # a column of mixed kinds (a number here, a word there) is kept as text
        kinds = {type(v) for v in df[c] if v is not None and not (isinstance(v, float) and math.isnan(v))}
        if len(kinds - {int, float}) and len(kinds) > 1:
            df[c] = [None if v is None or (isinstance(v, float) and math.isnan(v)) else str(v) for v in df[c]]
    first = [c for c in (*swept, *FIRST_COLUMNS) if c in df.columns]
    last = [c for c in LAST_COLUMNS if c in df.columns and c not in first]
    df = df[first + [c for c in df.columns if c not in first and c not in last] + last]
    by = [c for c in (*swept, "key") if c in df.columns]
    return df.sort_values(by, kind="stable", na_position="last").reset_index(drop=True)


# --- the sweep --------------------------------------------------------------------------------

def run_sweep(spec: Sweep, workers=None, dask=None, out=None, resume=False, plot=None, show_progress=True):
    """Run the points of `spec` without a row yet (all without --out); the table (a DataFrame) of every
    row, with attrs "ran" (points run now), "skipped" (rows found), "interrupted", "engine", "figures"."""
    from .libraries import build

    _require("pandas", "sweep")
    _require("pyarrow", "sweep")
    if resume and out is None:
        raise ValueError("--resume continues the sweep in --out DIR: give it")
    if out is not None:
        SweepDir.check(out, spec.definition, resume)
    runner = engine(workers, dask, spec.model, spec.cycle)
    build([spec.model], derivatives=spec.cycle)  # before the sweep: the workers only load the libraries
    with runner:  # a cluster connected and its workers checked before anything is written
        return _run(spec, runner, out, resume, plot, show_progress)


def _run(spec: Sweep, runner, out, resume, plot, show_progress):
    from .output import progress

    store = SweepDir.open(out, spec.definition, resume) if out is not None else None
    rows, to_run = {}, spec.tasks
    try:
        if store is not None:
            rows = {k: r for k, r in store.rows().items() if r.get("status") != CRASHED}
            to_run = [t for t in spec.tasks if t["key"] not in rows]
        skipped = len(spec.tasks) - len(to_run)
        session = store.start_session({"engine": runner.name, "points": len(spec.tasks), "skipped": skipped,
                                       "swept": spec.swept}) if store is not None else 0
        counts = {"fell": 0, "failed": 0}
        ran = 0
        if show_progress:  # on a terminal (stderr): count, falls, failures, time left
            bar = progress(total=len(to_run), desc=f"sweep {spec.case}", unit=" points")
        else:
            from tqdm import tqdm

            bar = tqdm(total=len(to_run), disable=True)

        def on_row(row):
            nonlocal ran
            if row.get("status") == INTERRUPTED:
                return  # not finished: a --resume runs it
            row["session"] = session
            if store is not None:
                store.add(row)
                if store._new_parts >= CONSOLIDATE:
                    store.consolidate(spec.swept)
            rows[row["key"]] = row
            ran += 1
            counts["fell"] += row.get("status") == "fell"
            counts["failed"] += row.get("status") in FAILED
            bar.set_postfix(counts, refresh=False)
            bar.update(1)

        try:
            with bar:
                runner.run(to_run, on_row)
        finally:  # whatever ended it (Ctrl-C, a bug): what finished is in the table
            if store is not None:
                df = store.consolidate(spec.swept)
                store.end_session({"ran": ran, "interrupted": bool(interrupt_requested())})
            else:
                df = frame(list(rows.values()), spec.swept)
        df.attrs["case"] = spec.case
        figures = []
        if store is not None and len(df):
            from .plotting.sweep import figures as sweep_figures

            try:
                figures = sweep_figures(df, [s for s in spec.swept if s in df.columns], quantities(df, plot),
                                        store.path)
            except Exception as exc:  # noqa: BLE001 - a figure never costs the table
                warnings.warn(f"sweep figures failed ({type(exc).__name__}: {exc}); the table is written")
        df.attrs |= {"ran": ran, "skipped": skipped, "interrupted": bool(interrupt_requested()),
                     "engine": runner.name, "figures": [str(p) for p in figures]}
        return df
    finally:
        if store is not None:
            store.close()


DEFAULT_QUANTITIES = ("settled_speed", "settled_step_length", "settled_cadence", "cost_of_transport",
                      "max_multiplier")


def quantities(df, chosen=None) -> list[str]:
    """The summary quantities drawn: `chosen` (checked against the table's columns), else those of
    DEFAULT_QUANTITIES the table has."""
    if chosen:
        chosen = [chosen] if isinstance(chosen, str) else list(chosen)
        missing = [q for q in chosen if q not in df.columns or df[q].dtype.kind not in "fiub"]
        if missing:
            numeric = [c for c in df.columns if df[c].dtype.kind in "fi"]
            warnings.warn(f"--plot {', '.join(missing)}: not a numeric column of the table, not drawn; "
                          f"columns: {', '.join(numeric)}")
        return [q for q in chosen if q not in missing]
    return [q for q in DEFAULT_QUANTITIES if q in df.columns and df[q].notna().any()]


def sweep(case: str, grid: dict | None = None, *, random: int | None = None, ranges: dict | None = None,
          seed: int = 0, steps: int | None = None, duration: float | None = None, cycle: bool = False,
          workers: int | None = None, dask: str | None = None, out=None, resume: bool = False, plot=None,
          progress: bool = True, **settings):
    """Walk `case` at every point of `grid` ({NAME: "START:STOP:N" | "V1,V2" | [values]}) and/or `random`
    points in `ranges` ({NAME: (LO, HI)}), the other settings as `settings`; a pandas.DataFrame, one
    row a point (`python -m bipedsim sweep`).  With `out` the rows are stored there as they finish,
    and `resume=True` runs only the points without a row."""
    spec = Sweep.make(case, grid, ranges, random, seed, settings, steps, duration, cycle)
    return run_sweep(spec, workers, dask, out, resume, plot, progress)


def report(df, out=None) -> str:
    """What a sweep did, in a few lines (the CLI's)."""
    a = df.attrs
    status = df["status"].value_counts().to_dict() if len(df) else {}
    counts = ", ".join(f"{n} {k}" for k, n in sorted(status.items(), key=lambda kv: -kv[1])) or "no rows"
    lines = [f"sweep {a.get('case', '')}: {len(df)} points in the table ({counts}); {a.get('ran', 0)} run now on "
             f"{a.get('engine', '')}, {a.get('skipped', 0)} found from before"]
    if a.get("interrupted"):
        lines.append("  interrupted: the points finished are kept; --resume runs the others")
    failed = df[df["status"].isin(FAILED)] if len(df) else df
    for _, r in failed.head(5).iterrows():
        lines.append(f"  failed {r['key']}: {r['reason']}")
    if out is not None:
        lines.append(f"  wrote {Path(out) / SweepDir.RESULTS}" + "".join(f", {p}" for p in a.get("figures", [])))
    return "\n".join(lines)
