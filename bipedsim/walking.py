"""What a walking run produces, for every biped: a plain result that analysis, plots and
exporters read.

A walker (a bipedsim.hybrid_walker.HybridWalker running its model's declared hybrid system)
integrates it with bipedsim.hybrid.simulate and returns a `WalkResult` (its status by
hybrid_walker.walk_status).  Status is "walking" (it reached the requested steps or duration with at
least one step), "fell" (a fall guard fired: the reason names time, step and cause),
"stalled" (it ended without completing a single step), "max_steps" (it reached the
integrator step limit, `integrator_limit`), "interrupted" (SIGINT or SIGTERM) or "error"
(a numerical failure); the trajectory up to the end is kept in every case.
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field

import numpy as np

from .hybrid import INTERRUPTED, Event

EXIT_WALKING, EXIT_BAD_INPUT, EXIT_FELL, EXIT_INTERRUPTED = 0, 2, 3, 130
# The integrator step limit of a walk follows what was asked for: this many accepted steps per
# requested step or per simulated second (a settled walk needs about 150 per step and 300 per
# second); reaching it is status "max_steps", not a numerical failure.
STEPS_PER_STEP, STEPS_PER_SECOND = 20_000, 50_000


def integrator_limit(steps, duration) -> int | None:
    """The accepted-step limit of simulate() for a walk of `steps` steps or `duration` seconds
    (the larger of the two budgets when both are given; None when neither is)."""
    budgets = [STEPS_PER_STEP * int(steps)] if steps is not None else []
    if duration is not None:
        budgets.append(int(math.ceil(STEPS_PER_SECOND * max(float(duration), 1.0))))
    return max(budgets) if budgets else None


def check_run_length(steps, duration) -> None:
    """A walk's length: steps a positive integer, duration a positive finite number of seconds
    (either may be None); a ValueError names the bad value."""
    if steps is not None and (int(steps) != steps or steps < 1):
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")


@dataclass
class StepRecord:
    """One step: from the start of a single support to the end of the double support after it."""

    k: int
    leg: str  # the stance leg
    t_start: float
    t_end: float
    speed: float  # mean forward speed over the step (of the walker's reference point, eq. 31)
    step_length: float  # the feet's separation at the contact that ends the step (at the walker's contact points)
    double_support: float  # duration of the double support that ends the step, s
    min_normal_force: float  # the stance foot's smallest normal force in the step's single support, N
    push_off_velocity: float | None = None  # a between-step controller's push-off in this step (None: none)
    extra: dict = field(default_factory=dict)


@dataclass
class WalkResult:
    model: str
    case: str
    status: str
    reason: str
    coordinates: tuple[str, ...]
    inputs: tuple[str, ...]
    t: np.ndarray  # (N,)
    x: np.ndarray  # (N, 2n): q then qd
    phase: np.ndarray  # (N,) phase names
    torques: np.ndarray  # (N, m)
    forces: np.ndarray  # (N, 4): ground reaction on the left foot (x, z), right foot (x, z)
    events: list[Event]
    steps: list[StepRecord]
    settings: dict
    params: dict
    wall_time: float  # the simulation alone, s
    setup_time: float = 0.0  # loading, compiling, initial state, s
    extra: dict = field(default_factory=dict)
    # the engine's phase runs (bipedsim.hybrid.Result.entries): (index of the first sample, phase)
    entries: list[tuple[int, str]] = field(default_factory=list)
    # q_dd at each sample from its phase's dynamics (N, n), and the ground reaction on the robot at
    # each contact point (name -> (N, 2): along, normal to the ground; zero off contact): what
    # exporters (bipedsim/opensim_export.py) and animations read; None / {} when a walker has none
    accelerations: np.ndarray | None = None
    contact_forces: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self):
        if self.status == "walking" and not self.steps:  # reaching t_end without a step is not walking
            self.status, self.reason = "stalled", f"no step completed in {self.simulated_time:.3f} s ({self.reason})"

    @property
    def simulated_time(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    @property
    def q(self) -> np.ndarray:
        return self.x[:, : len(self.coordinates)]

    @property
    def qd(self) -> np.ndarray:
        return self.x[:, len(self.coordinates):]

    def exit_code(self) -> int:
        return {"walking": EXIT_WALKING, INTERRUPTED: EXIT_INTERRUPTED}.get(self.status, EXIT_FELL)


def recorded_summary_extras(result: WalkResult) -> dict:
    """A walker's summary extras as its run recorded them (result.extra["summary"]): the walkers' summary_extras."""
    return dict(result.extra.get("summary", {}))
