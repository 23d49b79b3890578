"""Writing a run: the live step table, the summary, and the files of `--out DIR`."""

from __future__ import annotations

import csv
import json
import math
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


def write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_clean(data), indent=1) + "\n")


def write_run(result: WalkResult, summary: dict, out: Path) -> list[Path]:
    """trajectory.npz/.csv, events.csv, summary.json, settings.json in `out`."""
    out.mkdir(parents=True, exist_ok=True)
    n = len(result.coordinates)
    names = ([*result.coordinates] + [f"{c}_dot" for c in result.coordinates] + [f"u_{u}" for u in result.inputs]
             + ["F_left_x", "F_left_z", "F_right_x", "F_right_z"])
    np.savez_compressed(out / "trajectory.npz", t=result.t, q=result.x[:, :n], qd=result.x[:, n:],
                        torques=result.torques, forces=result.forces, phase=result.phase.astype(str),
                        coordinates=np.array(result.coordinates), inputs=np.array(result.inputs))
    with open(out / "trajectory.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "phase", *names])
        for i in range(len(result.t)):
            w.writerow([f"{result.t[i]:.10g}", result.phase[i],
                        *(f"{v:.10g}" for v in np.concatenate([result.x[i], result.torques[i], result.forces[i]]))])
    with open(out / "events.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "event", "phase", "next_phase", "guard_value"])
        for e in result.events:
            w.writerow([f"{e.t:.12g}", e.name, e.phase, e.next_phase or "", f"{e.guard_value:.3g}"])
    write_json(out / "summary.json", summary)
    write_json(out / "settings.json", {"settings": result.settings, "params": result.params})
    return [out / k for k in ("trajectory.npz", "trajectory.csv", "events.csv", "summary.json", "settings.json")]
