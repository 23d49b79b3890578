"""olensek8 walking (Olensek & Matjacic 2010): cases case1..case7 of Table 2."""

from __future__ import annotations

from collections.abc import Callable

from ..walking import StepRecord, WalkResult, check_run_length
from . import fidelity
from .cases import CASES, SETTINGS
from .walker import OlensekWalker

MODEL = "olensek8"
DEFAULT_STEPS = 60


def run(case: str, settings: dict, model_params: dict, *, steps: int | None, duration: float | None,
        on_step: Callable[[StepRecord], None] | None = None) -> WalkResult:
    """Walk `case` for `steps` steps (default 60) or `duration` seconds, whichever ends first."""
    check_run_length(steps, duration)
    if steps is None and duration is None:
        steps = DEFAULT_STEPS
    result = OlensekWalker(case, settings, model_params).run(steps=steps, duration=duration, on_step=on_step)
    result.extra["summary"]["fidelity"] = fidelity.targets(result)  # the gait targets, settled cycle
    return result


__all__ = ["CASES", "MODEL", "SETTINGS", "run"]
