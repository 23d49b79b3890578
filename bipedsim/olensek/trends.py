"""The paper's trends across Table 2 (Figs. 10-12), measured on settled gait cycles.

Over the last full left-leg cycle (left toe strike to left toe strike) of a 60-step run:

* ankle range of motion: max - min of the eq. (33) ankle angle over the cycle;
* push-off: from the left leg's midstance (the hip passing over the left toe) to its
  take-off; its peak vertical ground reaction force and its ankle range of motion;
* midstance knee flexion: the eq. (33) knee angle at that midstance instant.

The claims: ankle ROM and peak push-off GRF grow from case1 to case3 (speed); midstance
knee flexion grows from case2 to case4 to case5 (torso lean); push-off ankle ROM grows
from case6 to case2 to case7 (ankle share of the propulsion).
"""

from __future__ import annotations

import numpy as np

from ..analysis import clinical_angles, last_cycle
from ..cases import settings_table
from ..hybrid import interrupt_requested
from ..model import load_model
from . import run

CLAIMS = (
    ("ankle_rom", ("case1", "case2", "case3"), "ankle range of motion grows with speed"),
    ("push_off_peak_grf", ("case1", "case2", "case3"), "peak push-off vertical GRF grows with speed"),
    ("midstance_knee_flexion", ("case2", "case4", "case5"), "midstance knee flexion grows with torso lean"),
    ("push_off_ankle_rom", ("case6", "case2", "case7"), "push-off ankle range of motion grows with Ldot_ankle"),
)


def cycle_measures(result) -> dict[str, float]:
    cyc = last_cycle(result)
    ang = {k: v[cyc] for k, v in clinical_angles(result, "L").items()}
    phase, t = result.phase[cyc], result.t[cyc]
    c = {k: i for i, k in enumerate(result.coordinates)}
    stance = np.flatnonzero(phase == "ss_left")
    hip_x = result.q[cyc, c["xH"]]
    # the left toe stands still through ss_left: its x at the stance's first sample
    toe_x = load_model("olensek8", **result.params).point_position("left_toe", result.q[cyc][stance[0]])[0]
    mid = stance[np.argmin(np.abs(hip_x[stance] - toe_x))]
    rear_ds = np.flatnonzero(phase == "ds_left")
    push = np.arange(mid, (rear_ds[-1] if rear_ds.size else stance[-1]) + 1)
    return {
        "ankle_rom": float(np.ptp(ang["ankle_angle"])),
        "push_off_peak_grf": float(np.max(result.forces[cyc][push, 1])),
        "midstance_knee_flexion": float(ang["knee_angle"][mid]),
        "push_off_ankle_rom": float(np.ptp(ang["ankle_angle"][push])),
        "midstance_time": float(t[mid] - t[0]),
    }


def measure(cases=None, steps: int = 60, overrides: dict | None = None, on_run=None) -> dict[str, dict]:
    """The measures of each case; after an interrupt, those of the cases finished before it.
    on_run(case) is called after each case."""
    out = {}
    for case in cases or [f"case{i}" for i in range(1, 8)]:
        settings, params = settings_table(case).resolve(case, overrides or {})
        result = run(case, settings, params, steps=steps, duration=None)
        if interrupt_requested():
            break
        if on_run is not None:
            on_run(case)
        if result.status != "walking":
            raise RuntimeError(f"{case} did not walk: {result.reason}")
        out[case] = cycle_measures(result)
    return out


def check(measures: dict[str, dict]) -> list[tuple[str, str, bool, list[float]]]:
    rows = []
    for key, order, text in CLAIMS:
        if not all(c in measures for c in order):  # an interrupted measure: the claims it can check
            continue
        values = [measures[c][key] for c in order]
        rows.append((text, " < ".join(order), bool(np.all(np.diff(values) > 0)), values))
    return rows


def report(measures: dict[str, dict]) -> str:
    keys = ("ankle_rom", "push_off_peak_grf", "midstance_knee_flexion", "push_off_ankle_rom")
    lines = [f"{'case':<6} " + " ".join(f"{k:>23}" for k in keys)]
    for case, m in measures.items():
        lines.append(f"{case:<6} " + " ".join(f"{m[k]:>23.2f}" for k in keys))
    lines.append("")
    for text, order, ok, values in check(measures):
        lines.append(f"{'yes' if ok else 'NO ':<4} {text}: {order} ({', '.join(f'{v:.2f}' for v in values)})")
    return "\n".join(lines)
