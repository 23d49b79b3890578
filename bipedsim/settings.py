"""Named settings of a run (case, controller, initial state), and `--set NAME=VALUE`.

Each walker declares its settings as a table of `Setting`s; a case is a set of
overrides.  Values are checked on the way in: an unknown name or a value outside its
domain is a ValueError that names it and lists what is allowed.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np


TOLERANCE = (0.0, 1e-2)  # the limits of an integration tolerance (with domain "positive": (0, 1e-2])
SLOPE = (-45.0, 45.0)  # the limits of a ground slope, degrees
DOMAIN_TEXT = {"positive": "> 0", "nonnegative": ">= 0", "real": "finite"}


def check_number(name: str, value, domain: str, unit: str, description: str, physical: bool = False) -> float:
    """float(value) if it lies in `domain` ("positive", "nonnegative", "real"), else a ValueError
    that names it, the value and what is allowed.  Booleans and complex numbers are refused (a
    number is meant, not True or 1+0j)."""
    if isinstance(value, (bool, np.bool_, complex, np.complexfloating)):
        raise ValueError(f"{name} must be a real number ({unit}), got {value!r} ({type(value).__name__})")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number ({unit}), got {value!r}") from None
    if not (math.isfinite(v) and {"positive": v > 0, "nonnegative": v >= 0, "real": True}[domain]):
        verdict = "is not physical: it must be" if physical else "must be"
        raise ValueError(f"{name} = {value!r} {verdict} {DOMAIN_TEXT[domain]} ({unit}: {description})")
    return v


def check_limits(name: str, v: float, limits: tuple[float, float] | None, unit: str, why: str = "") -> float:
    """v if it lies in the closed interval `limits` (None: no limits), else a ValueError."""
    if limits is not None and not limits[0] <= v <= limits[1]:
        raise ValueError(f"{name} = {v:g} is outside [{limits[0]:g}, {limits[1]:g}] {unit}{why}")
    return v


@dataclass(frozen=True)
class Setting:
    name: str
    default: float | str
    unit: str
    description: str
    domain: str = "real"  # "positive", "nonnegative", "real", "a|b|c" for a choice, "positive|auto" for either
    group: str = "controller"
    limits: tuple[float, float] | None = None  # a closed interval the value must lie in, besides the domain
    only_under: tuple[str, tuple[str, ...]] | None = None  # (setting, values) under which it acts at all

    def check(self, value) -> float | str:
        if "|" in self.domain:
            choices = self.domain.split("|")
            if value in choices and value not in DOMAIN_TEXT:
                return value
            numeric = [c for c in choices if c in DOMAIN_TEXT]
            if not numeric:
                raise ValueError(f"{self.name} = {value!r} is not one of {', '.join(choices)}")
            try:
                v = check_number(self.name, value, numeric[0], self.unit, self.description)
            except ValueError:
                words = [c for c in choices if c not in DOMAIN_TEXT]
                raise ValueError(f"{self.name} = {value!r}: use a number {DOMAIN_TEXT[numeric[0]]} ({self.unit}) "
                                 f"or {' or '.join(words)}") from None
            return check_limits(self.name, v, self.limits, self.unit, f" ({self.description})")
        v = check_number(self.name, value, self.domain, self.unit, self.description)
        return check_limits(self.name, v, self.limits, self.unit, f" ({self.description})")


def init_from_setting(rest: str, group: str, orbit: str = "") -> Setting:
    """The start of a run, the same for every walker with a stride map: `rest` says what
    init_from=rest starts from; `orbit` what the cycle's settings leave out, if anything."""
    return Setting("init_from", "rest", "-", f"'rest': {rest}; 'cycle': on the periodic gait, the fixed point "
                   "that `python -m bipedsim cycle` finds with the same settings" + (f" {orbit}" if orbit else "")
                   + " (time 0 on its Poincare section; docs/modelling.md, Studies)", "rest|cycle", group)


class SettingsTable:
    """The settings of a walker: defaults, cases, and the model's physical parameters."""

    def __init__(self, settings: list[Setting], cases: dict[str, dict], model_parameters: dict):
        self.settings = {s.name: s for s in settings}
        self.cases = cases
        self.model_parameters = model_parameters  # name -> bipedsim.model.ParameterInfo

    def names(self) -> list[str]:
        return sorted(self.settings) + sorted(self.model_parameters)

    def resolve(self, case: str, overrides: dict) -> tuple[dict, dict]:
        """(settings, model parameters) of `case` with `overrides` (NAME -> value)."""
        if case not in self.cases:
            raise ValueError(f"unknown case {case!r}; cases: {', '.join(self.cases)}")
        values = {k: s.default for k, s in self.settings.items()} | self.cases[case]
        model = {}
        groups = {info.group[0] for info in self.model_parameters.values() if getattr(info, "group", None)}
        for key, raw in overrides.items():
            if key in self.settings:
                values[key] = self.settings[key].check(raw)
            elif key in self.model_parameters:
                model[key] = self.model_parameters[key].check(raw)
            elif key in groups:  # a vector parameter, e.g. foot_com=0.02,0.01 (checked by load_model)
                model[key] = tuple(raw.split(",")) if isinstance(raw, str) else raw
            else:
                raise ValueError(f"unknown setting {key!r}; allowed: {', '.join(self.names() + sorted(groups))}")
        for key in overrides:
            cond = self.settings[key].only_under if key in self.settings else None
            if cond is not None and values[cond[0]] not in cond[1]:
                warnings.warn(f"{key}={overrides[key]} does nothing under {cond[0]}={values[cond[0]]} "
                              f"(it acts under {cond[0]}={' or '.join(cond[1])})", stacklevel=2)
        return values, model

    def listing(self, case: str, derive=None) -> str:
        """The settings of `case`; derive(values) gives the values that `auto` settings take."""
        values, _ = self.resolve(case, {})
        derived = derive(values) if derive else {}
        lines = [f"{'name':<22} {'value':<12} {'unit':<10} description"]
        groups: dict[str, list[Setting]] = {}
        for s in self.settings.values():
            groups.setdefault(s.group, []).append(s)
        for group, items in groups.items():
            lines.append(f"# {group}")
            for s in items:
                v = values[s.name]
                shown = f"{v:<12.6g}" if isinstance(v, float) else f"{v!s:<12}"
                if v == "auto" and s.name in derived:
                    shown = f"{'auto=' + format(derived[s.name], '.4g'):<12}"
                lines.append(f"{s.name:<22} {shown} {s.unit:<10} {s.description}")
        lines.append("# model (physical parameters)")
        for k, info in self.model_parameters.items():
            lines.append(f"{k:<22} {info.default:<12.6g} {info.unit:<10} {info.description}")
        return "\n".join(lines)


def parse_assignments(items: list[str]) -> dict[str, str]:
    """['NAME=VALUE', ...] -> {NAME: VALUE}; a malformed item is a ValueError, a name given
    twice a warning (the last value wins)."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ValueError(f"--set takes NAME=VALUE, got {item!r}")
        name = name.strip()
        if name in out and out[name] != value.strip():
            warnings.warn(f"--set {name} given twice ({out[name]}, then {value.strip()}): using {value.strip()}",
                          stacklevel=2)
        out[name] = value.strip()
    return out


def parse_changes(items: list[list[str]]) -> list[tuple[str, str, str]]:
    """`--at TIME NAME=VALUE` pairs -> [(TIME, NAME, VALUE)] (strings; ChangeSchedule checks them)."""
    out = []
    for t, assignment in items:
        name, sep, value = assignment.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ValueError(f"--at takes TIME NAME=VALUE, got {t!r} {assignment!r}")
        out.append((t, name.strip(), value.strip()))
    return out


class ChangeSchedule:
    """Settings changed during a run (`--at TIME NAME=VALUE`, a walker's `changes=`): each applied at
    the first step start at or after TIME (the walker says where its steps start).

    Checked when made, before any simulation: TIME a number >= 0, NAME one of `allowed` (the
    settings that can meaningfully change mid-run), VALUE by its Setting as `--set` checks it."""

    def __init__(self, changes, settings: list[Setting], allowed: tuple[str, ...]):
        table = {s.name: s for s in settings}
        self.pending: list[tuple[float, str, float | str]] = []
        for change in changes or ():
            try:
                t, name, value = change
            except (TypeError, ValueError):
                raise ValueError(f"a change is (TIME, NAME, VALUE), got {change!r}") from None
            t = check_number(f"--at time of {name}", t, "nonnegative", "s", "when the change is applied")
            if name not in allowed:
                what = "unknown setting" if name not in table else "cannot change during a run"
                raise ValueError(f"--at {name}: {what}; settings that can change during a run: {', '.join(allowed)}")
            self.pending.append((t, name, table[name].check(value)))
        self.pending.sort(key=lambda c: c[0])  # stable: changes at one time apply in the given order
        self.applied: list[dict] = []

    def due(self, t: float, step: int) -> dict:
        """The changes due at a step start at time t (NAME -> VALUE, later ones win), recorded."""
        out = {}
        while self.pending and self.pending[0][0] <= t:
            t_req, name, value = self.pending.pop(0)
            self.applied.append({"t_requested": t_req, "t_applied": t, "step": step, "name": name, "value": value})
            out[name] = value
        return out

    def at_step(self, step: int) -> list[str]:
        """The changes applied at the start of `step`, as NAME=VALUE (the step table's marker)."""
        return [f"{c['name']}={c['value']:g}" if isinstance(c["value"], float) else f"{c['name']}={c['value']}"
                for c in self.applied if c["step"] == step]

    def record(self) -> list[dict]:
        """Every change: the applied ones, then those the run ended before (t_applied, step None)."""
        return self.applied + [{"t_requested": t, "t_applied": None, "step": None, "name": n, "value": v}
                               for t, n, v in self.pending]
