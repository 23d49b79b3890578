"""olensek8 walking (Olensek & Matjacic 2010): cases case1..case7 of Table 2.

The walker plugged into `python -m bipedsim run` (the members of bipedsim.walkers.Walker).
"""

from __future__ import annotations

from collections.abc import Callable

from ..walking import StepRecord, WalkResult, check_run_length, recorded_summary_extras as summary_extras
from ..settings import ChangeSchedule
from ..walkers import Command
from . import fidelity
from .cases import CASES, CHANGEABLE, SETTINGS
from .cases import start as derived_settings
from .model_tables import TABLES
from .optimize import OPTIONS as OPTIMIZE_OPTIONS, optimize_case
from .walker import OlensekWalker
from .clinical import clinical

BENCH = "bipedsim.olensek.bench:BENCH"  # its part of `bipedsim bench` (bipedsim.bench.WalkerBench)
MODEL = "olensek8"
WALKER = OlensekWalker  # the hooks of its declared walking (codegen/models/*_control.py)
DOUBLE_SUPPORT_BAND = (5.0, 5.0)  # Fig. 10 of the paper
DEFAULT_STEPS = 60
CASE_SOURCES = {case: f"Olensek & Matjacic (2010), Table 2, {case.replace('case', 'case ')} (v_gait_d {c['v_gait_d']} "
                      f"m/s, q_T_d {c['q_T_d']} rad, Ldot_st_ankle_v_d {c['Ldot_st_ankle_v_d']} m/s)"
                for case, c in CASES.items()}
RUN_HELP = (f"olensek8: {DEFAULT_STEPS} steps unless --steps or --duration; --at changes apply at the first "
            "single-support start at or after TIME")


def figures(result, out):
    """Figs. 7-12 of the paper from a run (bipedsim/plotting/olensek.py)."""
    from ..plotting import olensek

    return olensek.figures(result, out)


def _trends_arguments(p) -> None:
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--json", metavar="FILE")


def _trends(args) -> int:
    from .trends import command

    return command(args)


COMMANDS = (Command("trends", "the paper's trends across case1..case7 on settled cycles", _trends_arguments, _trends),)


def stride_problem(case: str, settings: dict, params: dict):
    """The stride map for `cycle` (bipedsim/olensek/poincare.py)."""
    from .poincare import stride_problem as problem

    return problem(case, settings, params)


def runtime_libraries() -> tuple:
    return ()  # no C of its own beyond the engine's inner loop


def run(case: str, settings: dict, model_params: dict, *, steps: int | None, duration: float | None,
        on_step: Callable[[StepRecord], None] | None = None, changes=()) -> WalkResult:
    """Walk `case` for `steps` steps (default 60) or `duration` seconds, whichever ends first.

    changes: [(TIME, NAME, VALUE)] of CHANGEABLE settings, each applied at the first single-support
    start (take-off) at or after TIME."""
    check_run_length(steps, duration)
    schedule = ChangeSchedule(changes, SETTINGS, CHANGEABLE)
    if steps is None and duration is None:
        steps = DEFAULT_STEPS
    walker = OlensekWalker(case, settings, model_params)
    walker.schedule = schedule
    start, source = {}, {"from": "rest"}
    if settings["init_from"] == "cycle":  # the fixed point of `cycle` (poincare.py), its memory in the walker
        from .poincare import start_on_cycle

        start, source = start_on_cycle(walker, case, settings, model_params)
    result = walker.run(steps=steps, duration=duration, on_step=on_step, **start)
    result.extra["initial_state_source"] = result.extra["summary"]["initial_state_source"] = source
    result.extra["summary"]["fidelity"] = fidelity.targets(result)  # the gait targets, settled cycle
    return result


__all__ = ["BENCH", "CASES", "CASE_SOURCES", "CHANGEABLE", "COMMANDS", "DOUBLE_SUPPORT_BAND", "MODEL",
           "OPTIMIZE_OPTIONS", "RUN_HELP", "SETTINGS", "TABLES", "WALKER", "clinical", "derived_settings", "figures",
           "optimize_case", "run", "runtime_libraries", "stride_problem", "summary_extras"]
