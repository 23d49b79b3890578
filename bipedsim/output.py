"""Writing a run: the live step table, the summary, and the files of `--out DIR`.

Every file is written atomically (`atomic_write`: a temporary name in the same directory,
then a rename), so a reader never sees half a file.  `--out` and `--json` are checked before
any simulation (`check_json_path`, `RunDir.open`), and a run directory holds one run only:
`RunDir` refuses a non-empty directory that is not a bipedsim run directory, holds a lock on
it for the whole run (a second run into it at the same time is refused), and replaces the
previous run's files completely (none of them survives unless written again).
"""

from __future__ import annotations

import csv
import fcntl
import json
import math
import os
import shutil
import sys
import tempfile
import threading
import warnings
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .analysis import CORE_KEYS
from .walking import StepRecord, WalkResult

TABLE_HEADER = (f"{'step':>4} {'leg':<5} {'t [s]':>8} {'v [m/s]':>8} {'step [m]':>8} {'push-off [m/s]':>14} "
                f"{'DS [s]':>7} {'min F_N [N]':>11}")


def table_row(r: StepRecord) -> str:
    push = "-" if r.push_off_velocity is None else f"{r.push_off_velocity:.4f}"
    return (f"{r.k:>4} {r.leg:<5} {r.t_end:>8.3f} {r.speed:>8.4f} {r.step_length:>8.4f} {push:>14} "
            f"{r.double_support:>7.3f} {r.min_normal_force:>11.1f}"
            + (f"  <- {', '.join(r.extra['changes'])}" if r.extra.get("changes") else ""))  # --at, from this step


def summary_text(s: dict) -> str:
    st = s["settled"]
    lines = [
        f"{s['model']} {s['case']}: {s['status']} ({s['reason']})",
        f"  {s['steps']} steps in {s['simulated_time']:.3f} s simulated; mean speed {s['mean_speed']:.4f} m/s",
        f"  settled (last steps): speed {st['speed']:.4f} m/s, step {st['step_length']:.4f} m, "
        f"cadence {st['cadence']:.1f} steps/min, DS {100 * st['double_support_fraction']:.1f}% of the gait cycle, "
        f"periodicity residual {st['periodicity_residual']:.2e}, friction ratio {st['max_friction_ratio']:.3f}",
        f"  whole run: min normal force {s['min_normal_force']:.1f} N, max friction ratio {s['max_friction_ratio']:.3f}",
        f"  simulation {s['wall_time']:.3f} s wall ({s['realtime_factor']:.0f}x real time), "
        f"start-up {s['setup_time']:.3f} s",
    ]
    extra = {k: v for k, v in s.items() if k not in CORE_KEYS}
    if extra:
        lines.append("  " + ", ".join(f"{k} {_fmt(v)}" for k, v in extra.items()))
    return "\n".join(lines)


def _fmt(v):
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} {_fmt(x)}" for k, x in v.items()) + "}"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _clean(obj):
    """JSON-safe: NaN and infinities become null, numpy scalars plain numbers."""
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    """The process's umask, read without changing it where the system tells it (Linux's
    /proc/self/status): setting it to read it back would, for that instant, give files that other
    threads create the wrong permissions.  Elsewhere set and restored under a lock."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:
        mask = os.umask(0)
        os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: Path, mode: int = 0o666):
    """A temporary path beside `path` to write to; renamed into place when the block ends
    without an exception (removed otherwise): `path` is either its old content or the whole
    new one, never half of it.  mode: the permissions (less the umask) of the result."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, mode & ~_umask())  # mkstemp makes it private; a written file is as any other
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write(path: Path, write: Callable, binary: bool = False) -> Path:
    """Write `path` through write(file), atomically (atomic_path)."""
    with atomic_path(path) as tmp, open(tmp, "wb" if binary else "w", **({} if binary else {"newline": ""})) as f:
        write(f)
    return Path(path)


def write_json(path: Path, data: dict) -> None:
    text = json.dumps(_clean(data), indent=1) + "\n"
    atomic_write(path, lambda f: f.write(text))


def check_json_path(arg: str) -> Path:
    """--json FILE checked before a run: a file name (not a directory) in a directory that is,
    or can be made, writable; a ValueError names the problem."""
    if not arg.strip():
        raise ValueError("--json '' names no file: give a file name, e.g. --json out/run.json")
    path = Path(arg)
    if path.is_dir():
        raise ValueError(f"--json {arg!r} is a directory: give a file name inside it, e.g. {path / 'summary.json'}")
    _check_writable_dir(path.parent, f"--json {arg!r}")
    return path


def _check_writable_dir(d: Path, what: str) -> None:
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=d, prefix=".bipedsim-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{what}: cannot write in {str(d) or '.'} ({exc.strerror or exc})") from None


# units of the columns of trajectory.csv / the arrays of trajectory.npz
LENGTH_COORDINATES = {"x", "y", "xH", "zH"}  # the floating base's translations; the other coordinates are angles


def units(result: WalkResult) -> dict[str, str]:
    """Column name -> unit for trajectory.csv (and the npz's `units`)."""
    out = {"t": "s", "phase": "-"}
    for c in result.coordinates:
        length = c in LENGTH_COORDINATES
        out[c], out[f"{c}_dot"] = ("m", "m/s") if length else ("rad", "rad/s")
    out |= {f"u_{u}": "N m" for u in result.inputs}
    out |= {k: "N" for k in ("F_left_x", "F_left_z", "F_right_x", "F_right_z")}
    return out


RUN_FILES = ("trajectory.npz", "trajectory.csv", "events.csv", "summary.json", "settings.json")


def write_run(result: WalkResult, summary: dict, out: Path) -> list[Path]:
    """trajectory.npz/.csv, events.csv, summary.json, settings.json in `out` (each atomically)."""
    n = len(result.coordinates)
    unit = units(result)
    names = ([*result.coordinates] + [f"{c}_dot" for c in result.coordinates] + [f"u_{u}" for u in result.inputs]
             + ["F_left_x", "F_left_z", "F_right_x", "F_right_z"])
    atomic_write(out / "trajectory.npz", lambda f: np.savez_compressed(
        f, t=result.t, q=result.x[:, :n], qd=result.x[:, n:], torques=result.torques, forces=result.forces,
        phase=result.phase.astype(str), coordinates=np.array(result.coordinates), inputs=np.array(result.inputs),
        units=np.array([[k, unit[k]] for k in ("t", *names)]),
        array_units=np.array([["t", "s"], ["q", "rad or m (see units)"], ["qd", "rad/s or m/s (see units)"],
                              ["torques", "N m"], ["forces", "N"]])), binary=True)

    def trajectory(f):
        w = csv.writer(f)
        w.writerow([f"{k} [{unit[k]}]" for k in ("t", "phase", *names)])
        for i in range(len(result.t)):
            w.writerow([f"{result.t[i]:.10g}", result.phase[i],
                        *(f"{v:.10g}" for v in np.concatenate([result.x[i], result.torques[i], result.forces[i]]))])

    def events(f):
        w = csv.writer(f)
        w.writerow(["t [s]", "event", "phase", "next_phase", "guard_value"])
        for e in result.events:
            w.writerow([f"{e.t:.12g}", e.name, e.phase, e.next_phase or "", f"{e.guard_value:.3g}"])

    atomic_write(out / "trajectory.csv", trajectory)
    atomic_write(out / "events.csv", events)
    write_json(out / "summary.json", summary)
    # with the case, run length and --at changes (bipedsim/config.py): `run --config settings.json` repeats it
    write_json(out / "settings.json", {"model": result.model, "case": result.case, **result.extra.get("run", {}),
                                       "settings": result.settings, "params": result.params})
    return [out / k for k in RUN_FILES]


def lock_directory(path: Path, what: str) -> int:
    """An exclusive lock on directory `path`, held until os.close(fd) (or the process ends); a
    ValueError if another bipedsim process holds it."""
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise ValueError(f"{what} is in use by another bipedsim run: wait for it or give another directory") from None
    return fd


class RunDir:
    """An --out directory for one run: checked and locked before the run, replaced after it."""

    MARKER = ".bipedsim-run"  # JSON: the files the last run wrote here

    def __init__(self, path: Path, fd: int):
        self.path, self._fd = path, fd

    @classmethod
    def open(cls, arg: str) -> "RunDir":
        """Check --out DIR and lock it; a ValueError names the problem."""
        if not arg.strip():
            raise ValueError("--out '' names no directory: give a directory, e.g. --out out/case3")
        path = Path(arg)
        if path.exists() and not path.is_dir():
            raise ValueError(f"--out {arg!r} is an existing file, not a directory")
        _check_writable_dir(path, f"--out {arg!r}")
        entries = [e for e in sorted(os.listdir(path)) if not e.startswith(".")]  # hidden ones do not count
        if entries and cls._previous(path) is None:
            raise ValueError(f"--out {arg!r} is a non-empty directory that is not a bipedsim run directory "
                             f"(it holds {', '.join(entries[:3])}{', ...' if len(entries) > 3 else ''}): "
                             "give a new or empty directory, or a previous run's")
        fd = lock_directory(path, f"--out {arg!r}")
        for e in os.listdir(path):  # what a killed run left behind
            if e.startswith(".staging-"):
                shutil.rmtree(path / e, ignore_errors=True)
        return cls(path, fd)

    @classmethod
    def _previous(cls, path: Path) -> list[str] | None:
        """The files of the run directory's previous run (None: not a run directory).  Without a
        marker, a directory holding summary.json and trajectory.npz is an older bipedsim's run."""
        try:
            return [str(f) for f in json.loads((path / cls.MARKER).read_text())["files"]]
        except (OSError, ValueError, KeyError, TypeError):
            pass
        if (path / "summary.json").is_file() and (path / "trajectory.npz").is_file():
            return [e for e in os.listdir(path) if e in RUN_FILES or e.endswith(".png")]
        return None

    def write(self, result: WalkResult, summary: dict,
              extras: Sequence[Callable[[WalkResult, Path], list[Path]]] = ()) -> list[Path]:
        """The run's data files and its extras (figures, exports, videos), written into a staging
        directory, then renamed into place; the previous run's files that this one did not write
        again are removed.  An extra that fails is reported (a warning naming it and why) and
        leaves out only its own files: the data is never lost to a figure."""
        staging = Path(tempfile.mkdtemp(dir=self.path, prefix=".staging-"))
        try:
            names = [p.name for p in write_run(result, summary, staging)]
            for extra in extras:
                before = set(os.listdir(staging))
                try:
                    names += [p.name for p in extra(result, staging)]
                except Exception as exc:  # noqa: BLE001 - any failure of an extra spares the data
                    for partial in set(os.listdir(staging)) - before:
                        path = staging / partial
                        shutil.rmtree(path) if path.is_dir() else path.unlink()
                    warnings.warn(f"{getattr(extra, '__name__', extra)} failed ({exc.__class__.__name__}: {exc}); "
                                  f"its files are left out, the run's data is written")
            old = set(self._previous(self.path) or ())
            # first the marker lists old and new: an abort from here on leaves nothing a later run keeps
            write_json(self.path / self.MARKER, {"model": result.model, "case": result.case,
                                                 "files": sorted(old | set(names)), "complete": False})
            for name in names:
                os.replace(staging / name, self.path / name)
            for name in sorted(old - set(names)):
                if "/" not in name and not name.startswith("."):
                    (self.path / name).unlink(missing_ok=True)
            write_json(self.path / self.MARKER, {"model": result.model, "case": result.case, "files": names,
                                                 "complete": True})
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return [self.path / name for name in names]

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)  # releases the lock
            self._fd = -1


def progress(**kwargs):
    """A progress bar on stderr (tqdm), shown only when stderr is a terminal."""
    from tqdm import tqdm

    return tqdm(file=sys.stderr, disable=None, leave=False, dynamic_ncols=True, **kwargs)
