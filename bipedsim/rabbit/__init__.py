"""rabbit walking (Chevallereau et al. 2003; Westervelt et al. 2007): the case `rabbit`, an HZD gait."""

from __future__ import annotations

from collections.abc import Callable

from ..walking import StepRecord, WalkResult, check_run_length
from .cases import CASES, CHANGEABLE, SETTINGS
from .walker import RabbitWalker

MODEL = "rabbit"
DEFAULT_STEPS = 30


def run(case: str, settings: dict, model_params: dict, *, steps: int | None, duration: float | None,
        on_step: Callable[[StepRecord], None] | None = None, changes=()) -> WalkResult:
    """Walk `case` for `steps` steps (default 30) or `duration` seconds, whichever ends first."""
    check_run_length(steps, duration)
    if changes:
        raise ValueError("rabbit does not take --at changes yet")
    if steps is None and duration is None:
        steps = DEFAULT_STEPS
    return RabbitWalker(case, settings, model_params).run(steps=steps, duration=duration, on_step=on_step)


__all__ = ["CASES", "CHANGEABLE", "MODEL", "SETTINGS", "run"]
