"""rabbit walking (Chevallereau et al. 2003; Westervelt et al. 2007): the case `rabbit`, an HZD gait."""

from __future__ import annotations

from collections.abc import Callable

from ..walking import StepRecord, WalkResult, check_run_length, recorded_summary_extras as summary_extras
from .cases import CASES, CHANGEABLE, SETTINGS
from .model_tables import TABLES
from .optimize import OPTIONS as OPTIMIZE_OPTIONS, optimize_case
from .walker import RabbitWalker

BENCH = "bipedsim.rabbit.bench:BENCH"  # its part of `bipedsim bench` (bipedsim.bench.WalkerBench)
MODEL = "rabbit"
WALKER = RabbitWalker  # the hooks of its declared walking (codegen/models/*_control.py)
DOUBLE_SUPPORT_BAND = None
DEFAULT_STEPS = 30
_BODY = "RABBIT: Chevallereau et al. (2003), Table 1; Westervelt et al. (2007), Table 6.3; the gait: "
CASE_SOURCES = {"rabbit": _BODY + "Bezier virtual constraints optimized at 0.75 m/s by `optimize` "
                          "(bipedsim/rabbit/optimized_gait.toml; docs/modelling.md)",
                "rabbit-symmetric": _BODY + "Bezier virtual constraints of our symmetric design (docs/modelling.md)"}
RUN_HELP = f"rabbit: {DEFAULT_STEPS} steps unless --steps or --duration; no --at changes yet"


def figures(result, out):
    from ..plotting.rabbit import figures as rabbit_figures

    return rabbit_figures(result, out)


def clinical(result, side: str = "left"):
    return None  # point feet, no ankle: no clinical angles


def derived_settings(values: dict) -> dict:
    return {}  # no `auto` settings


COMMANDS = ()  # no studies of its own


def stride_problem(case: str, settings: dict, params: dict):
    """The stride map for `cycle` (bipedsim/rabbit/stride.py)."""
    from .stride import stride_problem as problem

    return problem(case, settings, params)


def runtime_libraries() -> tuple:
    return ()  # no C of its own beyond the engine's inner loop


def run(case: str, settings: dict, model_params: dict, *, steps: int | None, duration: float | None,
        on_step: Callable[[StepRecord], None] | None = None, changes=()) -> WalkResult:
    """Walk `case` for `steps` steps (default 30) or `duration` seconds, whichever ends first."""
    check_run_length(steps, duration)
    if changes:
        raise ValueError("rabbit does not take --at changes yet")
    if steps is None and duration is None:
        steps = DEFAULT_STEPS
    walker = RabbitWalker(case, settings, model_params)
    start, source = {}, {"from": "rest"}
    if settings["init_from"] == "cycle":  # the fixed point of `cycle` (stride.py): its impact starts the run
        from .stride import start_on_cycle

        start, source = start_on_cycle(walker, case, settings, model_params)
    result = walker.run(steps=steps, duration=duration, on_step=on_step, **start)
    result.extra["initial_state_source"] = result.extra["summary"]["initial_state_source"] = source
    return result


__all__ = ["BENCH", "CASES", "CASE_SOURCES", "CHANGEABLE", "COMMANDS", "DOUBLE_SUPPORT_BAND", "MODEL",
           "OPTIMIZE_OPTIONS", "RUN_HELP", "SETTINGS", "TABLES", "WALKER", "clinical", "derived_settings", "figures",
           "optimize_case", "run", "runtime_libraries", "stride_problem", "summary_extras"]
