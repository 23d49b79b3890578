"""The Python API, mirroring the command line: `bipedsim.run`, `bipedsim.cycle`, `bipedsim.sweep`.

    import bipedsim
    walk = bipedsim.run("case3", steps=20, v_gait_d=1.1)     # as `run case3 --steps 20 --set v_gait_d=1.1`
    walk.summary["settled"]["speed"], walk.t, walk.q, walk.events
    walk.plot("out/figures")                                 # the run's figures
    walk.save("out/case3")                                   # what `run --out out/case3` writes

A run is planned first (`plan`: the case's settings resolved and checked, the `--at` changes
checked, nothing simulated), then walked (`Plan.run`); `python -m bipedsim run` and every point of
a sweep go through these two calls.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import numpy as np

from .walking import WalkResult, check_run_length


@dataclass
class Walk:
    """A finished run: the result (trajectories, events, steps) and its summary (as summary.json)."""

    result: WalkResult
    summary: dict

    status = property(lambda self: self.result.status)
    reason = property(lambda self: self.result.reason)
    t = property(lambda self: self.result.t)
    x = property(lambda self: self.result.x)
    q = property(lambda self: self.result.q)
    qd = property(lambda self: self.result.qd)
    events = property(lambda self: self.result.events)
    steps = property(lambda self: self.result.steps)
    settings = property(lambda self: self.result.settings)
    params = property(lambda self: self.result.params)

    def trajectories(self) -> dict[str, np.ndarray]:
        """Time, states, torques and ground reaction forces by name, as trajectory.csv's columns."""
        r = self.result
        out = {"t": r.t}
        out |= {c: r.q[:, i] for i, c in enumerate(r.coordinates)}
        out |= {f"{c}_dot": r.qd[:, i] for i, c in enumerate(r.coordinates)}
        out |= {f"u_{u}": r.torques[:, i] for i, u in enumerate(r.inputs)}
        out |= {k: r.forces[:, i] for i, k in enumerate(("F_left_x", "F_left_z", "F_right_x", "F_right_z"))}
        return out

    def plot(self, out) -> list[Path]:
        """The run's figures (its walker's, as `run --out` draws them) written into directory `out`."""
        from .plotting import figures

        return figures(self.result, Path(out))

    def save(self, out) -> list[Path]:
        """Everything `run --out DIR` writes (trajectory, events, summary, settings, figures), atomically."""
        from .output import RunDir
        from .plotting import figures

        run_dir = RunDir.open(str(out))
        try:
            return run_dir.write(self.result, self.summary, [figures])
        finally:
            run_dir.close()

    def __repr__(self) -> str:
        return f"<Walk {self.result.model} {self.result.case}: {self.status} ({self.reason})>"


@dataclass
class Plan:
    """A checked run request: the case's walker, its resolved settings and model parameters, the changes."""

    case: str
    walker: ModuleType
    settings: dict
    params: dict
    changes: list = field(default_factory=list)

    def run(self, steps: int | None = None, duration: float | None = None, on_step=None) -> Walk:
        """Walk it (the walker's default length when neither is given) and summarise it."""
        from . import analysis
        from .config import run_record

        result = self.walker.run(self.case, self.settings, self.params, steps=steps, duration=duration,
                                 on_step=on_step, changes=self.changes)
        result.extra["run"] = run_record(self.case, steps, duration, self.changes)
        return Walk(result, analysis.summary(result))


def plan(case: str, overrides: dict | None = None, changes=()) -> Plan:
    """Resolve and check `case` with `overrides` (NAME -> value, as --set) and `changes`
    ([(TIME, NAME, VALUE)], as --at): a ValueError names a bad one; nothing is simulated."""
    from .cases import settings_table, walker_for
    from .settings import ChangeSchedule

    walker = walker_for(case)
    settings, params = settings_table(case).resolve(case, dict(overrides or {}))
    changes = list(changes)
    ChangeSchedule(changes, walker.SETTINGS, walker.CHANGEABLE)  # checked before any work
    return Plan(case, walker, settings, params, changes)


def run(case: str, steps: int | None = None, duration: float | None = None, *, changes=(), on_step=None,
        **settings) -> Walk:
    """Walk `case` (settings by name, as `--set`; changes as `--at`: [(TIME, NAME, VALUE)]).
    Whichever of steps and duration is reached first ends it; a run that does not end walking is
    returned too (its status and reason say why), bad input is a ValueError before any simulation."""
    check_run_length(steps, duration)
    return plan(case, settings, changes).run(steps, duration, on_step=on_step)
