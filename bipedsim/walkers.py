"""The walker interface, and the walkers found: what the CLI, analysis, plotting, tests and bench use.

A walker package is a subpackage `bipedsim/<package>/` whose `__init__.py` assigns `MODEL` (the
generated model it walks); the package module itself is the walker and must provide every
member of `Walker` below.  It is checked when it is registered: one missing is refused with a message naming
what is missing.  Nothing here names a model: adding a walker is adding a package
(docs/adding-a-model.md).
"""

from __future__ import annotations

import ast
import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any, Protocol

from .settings import Setting

PACKAGE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class ModelTables:
    """What the tests and the benchmark know of a model by hand, kept beside its walker.

    bodies:   (mass parameter, inertia parameter or None, mass-centre point, absolute-angle coordinate
              or None) of every body; a `left_`/`right_` prefix on the mass is dropped to read it
    angle_sense: +1 when the absolute angles turn counter-clockwise, -1 clockwise
    mirror:   left-leg coordinate -> the right leg's (the left/right swap)
    mirrored_point: a left point whose mirror is the same name with `right_`
    required_points: named points the spec promises besides the legs' toe, heel, ankle, knee, hip, com
    upright(model) -> q: standing upright, feet flat on the ground (the hand checks' state)
    hand_check(model, q): asserts the papers' tables by hand at upright(model) (mass, mass centre, points)
    pinocchio: "module:function" of the independent Pinocchio build (params, coordinates) -> PinModel
    """

    bodies: tuple[tuple[str, str | None, str, str | None], ...]
    angle_sense: float
    mirror: Mapping[str, str]
    mirrored_point: str
    required_points: tuple[str, ...]
    upright: Callable
    hand_check: Callable
    pinocchio: str

    def pinocchio_builder(self) -> Callable:
        module, function = self.pinocchio.split(":")
        return getattr(importlib.import_module(module), function)


@dataclass(frozen=True)
class Command:
    """A subcommand a walker adds to `python -m bipedsim` (a study of its own model)."""

    name: str
    help: str
    arguments: Callable  # (argparse parser) -> None: its options
    run: Callable  # (argparse namespace) -> exit code


class Walker(Protocol):
    """What a walker provides (module attributes of its package)."""

    MODEL: str  # the generated model it walks
    CASES: Mapping[str, dict]  # case name -> its settings
    CASE_SOURCES: Mapping[str, str]  # case name -> where it comes from (paper, table, figure)
    SETTINGS: Sequence[Setting]  # the settings table
    CHANGEABLE: Sequence[str]  # the settings `--at` may change during a run
    RUN_HELP: str  # what `run --help` says of it: default length, when changes apply, its options
    TABLES: ModelTables  # the tests' and bench's per-model tables

    def run(self, case: str, settings: dict, model_params: dict, *, steps: int | None, duration: float | None,
            on_step=None, changes=()) -> Any: ...  # a WalkResult

    def figures(self, result, out: Path) -> list[Path]: ...  # the figures of a run, written into out

    def summary_extras(self, result) -> dict: ...  # the walker's own summary keys beside analysis.CORE_KEYS

    def derived_settings(self, values: dict) -> dict: ...  # what `auto` settings take ({} when none)

    def runtime_libraries(self) -> Sequence[Callable]: ...  # its own C code's builders (`bipedsim build`)

    # a leg's clinical angles (deg) and moments (N m, extensor positive) for bipedsim.human_gait:
    # hip_flexion, knee_flexion, ankle_dorsiflexion, ankle_moment, knee_moment, hip_moment (None: it has none)
    def clinical(self, result, side: str) -> dict | None: ...

    DOUBLE_SUPPORT_BAND: tuple[float, float] | None  # its paper's double support, % of the cycle (None: human)
    WALKER: type  # its bipedsim.hybrid_walker.HybridWalker subclass: the hooks of its declared walking
    COMMANDS: Sequence[Command]  # its own subcommands of `python -m bipedsim` (() when none)
    # its stride map for `cycle`: (case, settings, params) -> bipedsim.periodic.StrideProblem (None: not yet)
    stride_problem: Callable | None
    BENCH: str | None  # "module:attribute" of its bipedsim.bench.WalkerBench (None: no part of its own)
    # `python -m bipedsim optimize CASE --speed V ...` (bipedsim/optimize.py): (case, settings, model_params, *,
    # speed, out, options, vary) -> a report dict, having written the case file `out` (None: no optimizer)
    optimize_case: Callable | None
    OPTIMIZE_OPTIONS: Mapping[str, tuple]  # its optimizer's own --set names: (default, unit, description)


MEMBERS = ("MODEL", "CASES", "CASE_SOURCES", "SETTINGS", "CHANGEABLE", "RUN_HELP", "TABLES",
           "run", "figures", "summary_extras", "derived_settings", "runtime_libraries", "clinical",
           "DOUBLE_SUPPORT_BAND", "WALKER", "COMMANDS", "stride_problem", "BENCH", "OPTIMIZE_OPTIONS", "optimize_case")
CALLABLE = ("run", "figures", "summary_extras", "derived_settings", "runtime_libraries", "clinical")


class WalkerError(TypeError):
    """A walker package that does not provide the whole interface."""


def check_walker(walker: ModuleType) -> ModuleType:
    """`walker` if it provides every member of Walker, else WalkerError naming what is missing."""
    name = getattr(walker, "__name__", repr(walker))
    missing = [m for m in MEMBERS if not hasattr(walker, m)]
    if missing:
        raise WalkerError(f"walker {name} is missing {', '.join(missing)} (a walker provides {', '.join(MEMBERS)}; "
                          "see bipedsim/walkers.py)")
    not_callable = [m for m in CALLABLE if not callable(getattr(walker, m))]
    if not_callable:
        raise WalkerError(f"walker {name}: {', '.join(not_callable)} must be callable")
    if walker.optimize_case is not None and not callable(walker.optimize_case):
        raise WalkerError(f"walker {name}: optimize_case must be callable or None")
    if not isinstance(walker.TABLES, ModelTables):
        raise WalkerError(f"walker {name}: TABLES must be a bipedsim.walkers.ModelTables")
    if not all(isinstance(c, Command) for c in walker.COMMANDS):
        raise WalkerError(f"walker {name}: COMMANDS must be bipedsim.walkers.Command's")
    if walker.stride_problem is not None and not callable(walker.stride_problem):
        raise WalkerError(f"walker {name}: stride_problem must be callable or None")
    unsourced = sorted(set(walker.CASES) - set(walker.CASE_SOURCES))
    if unsourced:
        raise WalkerError(f"walker {name}: no CASE_SOURCES for {', '.join(unsourced)}")
    check_walking(name, walker.MODEL, walker.WALKER)
    return walker


def check_walking(name: str, model: str, walker_class: type, system=None) -> None:
    """The model's declared walking (its manifest's `walking`, bipedsim.hybrid_system) is consistent,
    and walker_class (a HybridWalker) has the hooks it needs; else WalkerError naming what is wrong."""
    from .hybrid_system import DeclarationError, declared
    from .hybrid_walker import HybridWalker

    if not (isinstance(walker_class, type) and issubclass(walker_class, HybridWalker)):
        raise WalkerError(f"walker {name}: WALKER must be a bipedsim.hybrid_walker.HybridWalker subclass, "
                          f"got {walker_class!r}")
    try:
        system = system if system is not None else declared(model)
    except DeclarationError as exc:
        raise WalkerError(f"walker {name}: {exc}") from None
    needs = {"controller": any(not p.family for p in system.phases.values()),
             "apply_reset": any(r.kind in ("contact", "update") for r in system.resets.values())}
    missing = [hook for hook, needed in needs.items()
               if needed and getattr(walker_class, hook) is getattr(HybridWalker, hook)]
    if missing:
        raise WalkerError(f"walker {name}: {walker_class.__name__} lacks the hook(s) {', '.join(missing)} its "
                          f"declared walking needs (see bipedsim/hybrid_walker.py)")


def declares_walker(package: Path) -> bool:
    """True if the package's __init__.py assigns MODEL at top level (read, not imported)."""
    init = package / "__init__.py"
    if not init.is_file():
        return False
    tree = ast.parse(init.read_text())
    return any(isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "MODEL" for t in node.targets)
               for node in tree.body)


@cache
def walkers() -> dict[str, ModuleType]:
    """Every walker package under bipedsim/, checked, by the name of the model it walks."""
    found = {}
    for package in sorted(p for p in PACKAGE.iterdir() if p.is_dir() and declares_walker(p)):
        walker = check_walker(importlib.import_module(f"{__package__}.{package.name}"))
        if walker.MODEL in found:
            raise WalkerError(f"two walkers for model {walker.MODEL}: {found[walker.MODEL].__name__}, {walker.__name__}")
        found[walker.MODEL] = walker
    return found


def optimizer_of(walker: ModuleType) -> ModuleType:
    """`walker` if it has an optimizer (optimize_case), else a ValueError saying which walkers have one."""
    if walker.optimize_case is not None:
        return walker
    have = [w.MODEL for w in walkers().values() if w.optimize_case is not None]
    raise ValueError(f"the {walker.MODEL} walker has no optimizer; walkers with one: {', '.join(have) or 'none'}")


def walker_of_model(model: str) -> ModuleType:
    try:
        return walkers()[model]
    except KeyError:
        raise ValueError(f"no walker for model {model!r}; walkers: {', '.join(walkers())}") from None
