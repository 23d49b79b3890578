"""braun7 walking (Braun & Goldfarb 2009): the walker plugged into `python -m bipedsim run`
(the members of bipedsim.walkers.Walker).

    SETTINGS, CASES            the settings table and the three gaits (bipedsim/braun/cases.py)
    run(case, settings, model_params, *, steps, duration, on_step, changes) -> WalkResult
    CHANGEABLE                 the settings `changes` (`--at`) may change, at a heel strike

The default contact-release reading is CONTACT_RELEASE_DEFAULT ("desired": the one that
reproduces the paper's gaits; docs/modelling.md).
"""

from ..walkers import Command
from ..walking import recorded_summary_extras as summary_extras
from .cases import CASES, CHANGEABLE, DEFAULT_RELEASE as CONTACT_RELEASE_DEFAULT, PAPER_SPEED, RELEASE_READINGS, SETTINGS
from .analysis import clinical
from .model_tables import TABLES
from .walker import BraunWalk, run

BENCH = "bipedsim.braun.bench:BENCH"  # its part of `bipedsim bench` (bipedsim.bench.WalkerBench)


def stride_problem(case: str, settings: dict, model_params: dict):
    """The stride map of `cycle` (bipedsim/braun/stride.py: a left heel strike's section)."""
    from .stride import stride_problem as problem

    return problem(case, settings, model_params)


MODEL = "braun7"
WALKER = BraunWalk  # the hooks of its declared walking (codegen/models/braun7_control.py): modes, contact logic
DOUBLE_SUPPORT_BAND = None  # compared with human walking's
CASE_SOURCES = {"braun-nominal": "Braun & Goldfarb (2009), Table II, Fig. 4 (nominal gait, 0.88 m/s)",
                "braun-fast": "Braun & Goldfarb (2009), Table II, Fig. 5 (fast gait, 0.96 m/s)",
                "braun-slow": "Braun & Goldfarb (2009), Table II, Fig. 6 (slow gait, 0.6 m/s)"}
RUN_HELP = (
    "braun7: 10 s unless --steps or --duration; --at changes apply at a heel strike at or after TIME.\n"
    f"braun7 contact release (--set contact_release=..., one of {', '.join(RELEASE_READINGS)}):\n"
    f"  {CONTACT_RELEASE_DEFAULT} (default) reproduces the paper's gaits best: release judged on the forces of\n"
    "    the desired motion; its real contact forces would pull about 56-59% of the contact time\n"
    "    (pulling_force_share in the JSON)\n"
    "  feasible: the physically consistent variant (no pulling force): eq. (7) torques bounded by a\n"
    "    QP; it falls from rest, so start it on the walking cycle: --set init_from=cycle\n"
    "  physical, physical_locked: release on the real forces of eq. (7); they fall in the first step")


def derived_settings(values: dict) -> dict:
    return {}  # no `auto` settings


def figures(result, out):
    """Figs. 4-6 of the paper from a run (bipedsim/plotting/braun.py)."""
    from ..plotting import braun

    return braun.figures(result, out)


def _readings_arguments(p) -> None:
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run (default 10)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a setting for every run (repeatable), e.g. friction_limit=0.6")
    p.add_argument("--json", metavar="FILE")


def _readings(args) -> int:
    from .readings import command

    return command(args)


COMMANDS = (Command("readings", "every contact-release reading on every gait, side by side", _readings_arguments,
                    _readings),)
optimize_case, OPTIMIZE_OPTIONS = None, {}  # no optimizer yet (`optimize`)


def runtime_libraries() -> tuple:
    """The feasible reading's C step (feasible.c)."""
    from .feasible_loop import library

    return (library,)


__all__ = ["BENCH", "CASES", "CASE_SOURCES", "CHANGEABLE", "COMMANDS", "CONTACT_RELEASE_DEFAULT",
           "DOUBLE_SUPPORT_BAND", "MODEL", "OPTIMIZE_OPTIONS", "PAPER_SPEED", "RUN_HELP", "SETTINGS", "TABLES", "WALKER",
           "clinical", "derived_settings", "figures", "optimize_case", "run", "runtime_libraries", "stride_problem",
           "summary_extras"]
