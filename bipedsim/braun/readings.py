"""`python -m bipedsim readings`: every contact-release reading on every braun7 gait, side by side.

Each gait is walked for `duration` seconds under each reading: `desired`, `physical` and
`physical_locked` from the paper's rest states, `feasible` from rest and from the walking
cycle (init_from=cycle).  Per run: how it ended, the mean forward speed against the paper's,
the mechanical cost of transport, and the physical cost (the share of contact time in which a
real normal force or knee-stop moment pulls, and the worst pulling force).
"""

from __future__ import annotations

from ..cases import settings_table
from ..hybrid import interrupt_requested
from .cases import CASES, PAPER_SPEED
from .walker import run

READINGS = (
    ("desired", {"contact_release": "desired"}),
    ("physical", {"contact_release": "physical"}),
    ("physical_locked", {"contact_release": "physical_locked"}),
    ("feasible", {"contact_release": "feasible"}),
    ("feasible, from the cycle", {"contact_release": "feasible", "init_from": "cycle"}),
)


def measure(duration: float = 10.0, overrides: dict | None = None, on_run=None) -> list[dict]:
    """One row per (gait, reading); `overrides` (--set) apply to every run.  After an interrupt,
    the rows finished before it (the interrupted run's too, status "interrupted"); on_run(row)
    is called after each run."""
    rows = []
    for case in CASES:
        for reading, over in READINGS:
            if interrupt_requested():
                return rows
            settings, params = settings_table(case).resolve(case, dict(overrides or {}) | over)
            r = run(case, settings, params, duration=duration)
            e = r.extra
            rows.append({"case": case, "reading": reading, "status": r.status, "reason": r.reason,
                         "end_s": float(r.t[-1]), "mean_speed": e["mean_speed"], "paper_mean_speed": PAPER_SPEED[case],
                         "cost_of_transport": e["cost_of_transport"], "pulling_force_share": e["pulling_force_share"],
                         "worst_pulling_force": e["worst_pulling_force"],
                         "worst_pulling_knee_moment": e["worst_pulling_knee_moment"], "wall_s": r.wall_time})
            if on_run is not None:
                on_run(rows[-1])
    return rows


def report(rows: list[dict], duration: float) -> str:
    lines = [f"braun7: every contact-release reading, {duration:g} s per run "
             "(speed: mean forward speed of the upper body over the run; paper's in brackets)",
             f"{'gait':<14} {'reading':<25} {'ends':<16} {'speed':>14} {'c_mt':>6} {'pulls':>6} "
             f"{'worst F_N':>10} {'wall':>6}"]
    for row in rows:
        ends = "walks" if row["status"] == "walking" else f"{row['status']} {row['end_s']:.2f} s"
        cot = row["cost_of_transport"]
        cot = f"{cot:6.3f}" if cot == cot and abs(cot) != float("inf") else f"{'-':>6}"
        worst = row["worst_pulling_force"] if abs(row["worst_pulling_force"]) >= 0.5 else 0.0  # no "-0 N"
        lines.append(f"{row['case']:<14} {row['reading']:<25} {ends:<16} "
                     f"{row['mean_speed']:>6.3f} ({row['paper_mean_speed']:.2f}) {cot} "
                     f"{row['pulling_force_share']:>6.2f} {worst:>8.0f} N {row['wall_s']:>5.2f}s")
    return "\n".join(lines)


def command(args) -> int:
    """`python -m bipedsim readings [--duration S] [--set NAME=VALUE ...] [--json FILE]`."""
    from ..output import check_json_path, progress, write_json
    from ..settings import parse_assignments
    from ..walking import EXIT_INTERRUPTED

    json_path = check_json_path(args.json) if args.json is not None else None
    overrides = parse_assignments(args.set)
    with progress(total=len(CASES) * len(READINGS), desc="readings", unit=" runs") as bar:
        rows = measure(duration=args.duration, overrides=overrides, on_run=lambda row: bar.update(1))
    print(report(rows, args.duration))
    if json_path is not None:
        write_json(json_path, {"duration_s": args.duration, "complete": not interrupt_requested(), "runs": rows})
    return EXIT_INTERRUPTED if interrupt_requested() else 0
