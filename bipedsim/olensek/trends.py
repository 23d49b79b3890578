"""The paper's trends across Table 2 (Figs. 10-12), measured in the paper's own windows.

Fig. 10's caption divides the left leg's gait cycle (left toe strike to left toe strike) by
its events: double support 0-5 %, left single support 5-50 % (ending at the right toe
strike), double support 50-55 % (ending at the left take-off), left swing 55-100 %; and
names the windows: early stance 0-10 %, midstance 10-40 %, push off 40-50 %, terminal stance
50-55 %.  `paper_windows` maps those percentages onto a run's own events, piecewise
linearly between them (so 40 % is 35/45 of the way through the left single support
whatever its length), on the last full cycle of a 60-step run.  The measures:

* ankle range of motion: max - min of the eq. (33) ankle angle over the whole cycle
  ("the range of ankle joint movement ... increased when gait was faster");
* peak push-off vertical ground force: the left foot's largest vertical force in push off,
  left single-support samples only (the text: "vertical ground reaction forces at push off");
* midstance knee flexion: the time mean of the eq. (33) knee angle over midstance
  ("increasing knee flexion pattern in midstance");
* push-off ankle range of motion: max - min of the ankle angle over push off and terminal
  stance, 40-55 % ("increased range of motion in ankle joint during push off and terminal
  phase").

The claims: ankle ROM and peak push-off GRF grow from case1 to case3 (speed); midstance
knee flexion grows from case2 to case4 to case5 (torso lean); push-off ankle ROM grows
from case6 to case2 to case7 (ankle share of the propulsion).
"""

from __future__ import annotations

import numpy as np

from ..analysis import last_cycle
from .clinical import clinical_angles
from ..cases import settings_table
from ..human_gait import cycle_percent
from ..hybrid import interrupt_requested
from . import run

CLAIMS = (
    ("ankle_rom", ("case1", "case2", "case3"), "ankle range of motion grows with speed"),
    ("push_off_peak_grf", ("case1", "case2", "case3"), "peak push-off vertical GRF grows with speed"),
    ("midstance_knee_flexion", ("case2", "case4", "case5"), "midstance knee flexion grows with torso lean"),
    ("push_off_ankle_rom", ("case6", "case2", "case7"), "push-off ankle range of motion grows with Ldot_ankle"),
)
# Fig. 10's caption: the events (percent of the cycle) and the windows between them
PAPER_EVENTS = {"left_strike": 0.0, "right_take_off": 5.0, "right_strike": 50.0, "left_take_off": 55.0,
                "next_left_strike": 100.0}
PAPER_WINDOWS = {"early_stance": (0.0, 10.0), "midstance": (10.0, 40.0), "push_off": (40.0, 50.0),
                 "terminal_stance": (50.0, 55.0)}


def cycle_events(phase: np.ndarray, percent: np.ndarray) -> dict[str, float]:
    """The run's percent of each PAPER_EVENTS event in a cycle's phase record (a phase starts at its event)."""
    def start(name, after=0):
        i = after + int(np.argmax(phase[after:] == name))
        if phase[i] != name:
            raise ValueError(f"the cycle has no {name} phase")
        return i

    ss_left = start("ss_left")
    ds_left = start("ds_left", ss_left)
    ss_right = start("ss_right", ds_left)
    return {"left_strike": 0.0, "right_take_off": float(percent[ss_left]), "right_strike": float(percent[ds_left]),
            "left_take_off": float(percent[ss_right]), "next_left_strike": 100.0}


def paper_windows(events: dict[str, float]) -> dict[str, tuple[float, float]]:
    """PAPER_WINDOWS in the run's percent: the paper's percentages warped piecewise linearly
    from the paper's event percents to the run's."""
    xp = [PAPER_EVENTS[k] for k in PAPER_EVENTS]
    fp = [events[k] for k in PAPER_EVENTS]
    return {k: (float(np.interp(a, xp, fp)), float(np.interp(b, xp, fp))) for k, (a, b) in PAPER_WINDOWS.items()}


def _time_mean(percent, values):
    w = np.diff(percent)
    return float(np.sum(w * (values[1:] + values[:-1]) / 2) / np.sum(w))


def cycle_measures(result) -> dict[str, float]:
    cyc = last_cycle(result)
    ang = {k: v[cyc] for k, v in clinical_angles(result, "L").items()}
    phase = result.phase[cyc]
    pct = cycle_percent(result.t[cyc])
    win = paper_windows(cycle_events(phase, pct))

    def inside(name, phases=None):
        a, b = win[name]
        sel = (pct >= a) & (pct <= b)
        return sel if phases is None else sel & np.isin(phase, phases)

    mid = inside("midstance")
    push = inside("push_off", ["ss_left"])
    push_term = (pct >= win["push_off"][0]) & (pct <= win["terminal_stance"][1]) & np.isin(phase, ["ss_left",
                                                                                                      "ds_left"])
    return {
        "ankle_rom": float(np.ptp(ang["ankle_angle"])),
        "push_off_peak_grf": float(np.max(result.forces[cyc][push, 1])),
        "midstance_knee_flexion": _time_mean(pct[mid], ang["knee_angle"][mid]),
        "push_off_ankle_rom": float(np.ptp(ang["ankle_angle"][push_term])),
        "windows_percent": win,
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


def command(args) -> int:
    """`python -m bipedsim trends [--steps N] [--json FILE]`: the measures, the claims, their JSON."""
    from ..output import check_json_path, progress, write_json
    from ..walking import EXIT_INTERRUPTED

    json_path = check_json_path(args.json) if args.json is not None else None
    with progress(total=7, desc="trends", unit=" cases") as bar:
        measures = measure(steps=args.steps, on_run=lambda case: bar.update(1))
    print(report(measures))
    if json_path is not None:
        write_json(json_path, {"measures": measures, "complete": not interrupt_requested(), "claims": [
            {"claim": t, "order": o, "holds": ok, "values": v} for t, o, ok, v in check(measures)]})
    return EXIT_INTERRUPTED if interrupt_requested() else 0
