"""Named settings of a run (case, controller, initial state), and `--set NAME=VALUE`.

Each walker declares its settings as a table of `Setting`s; a case is a set of
overrides.  Values are checked on the way in: an unknown name or a value outside its
domain is a ValueError that names it and lists what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


DOMAIN_TEXT = {"positive": "> 0", "nonnegative": ">= 0", "real": "finite"}


def check_number(name: str, value, domain: str, unit: str, description: str, physical: bool = False) -> float:
    """float(value) if it lies in `domain` ("positive", "nonnegative", "real"), else a ValueError
    that names it, the value and what is allowed."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number ({unit}), got {value!r}") from None
    if not (math.isfinite(v) and {"positive": v > 0, "nonnegative": v >= 0, "real": True}[domain]):
        verdict = "is not physical: it must be" if physical else "must be"
        raise ValueError(f"{name} = {value!r} {verdict} {DOMAIN_TEXT[domain]} ({unit}: {description})")
    return v


@dataclass(frozen=True)
class Setting:
    name: str
    default: float | str
    unit: str
    description: str
    domain: str = "real"  # "positive", "nonnegative", "real", "a|b|c" for a choice, "positive|auto" for either
    group: str = "controller"

    def check(self, value) -> float | str:
        if "|" in self.domain:
            choices = self.domain.split("|")
            if value in choices and value not in DOMAIN_TEXT:
                return value
            numeric = [c for c in choices if c in DOMAIN_TEXT]
            if not numeric:
                raise ValueError(f"{self.name} = {value!r} is not one of {', '.join(choices)}")
            try:
                return check_number(self.name, value, numeric[0], self.unit, self.description)
            except ValueError:
                words = [c for c in choices if c not in DOMAIN_TEXT]
                raise ValueError(f"{self.name} = {value!r}: use a number {DOMAIN_TEXT[numeric[0]]} ({self.unit}) "
                                 f"or {' or '.join(words)}") from None
        return check_number(self.name, value, self.domain, self.unit, self.description)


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
    """['NAME=VALUE', ...] -> {NAME: VALUE}; a malformed item is a ValueError."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ValueError(f"--set takes NAME=VALUE, got {item!r}")
        out[name.strip()] = value.strip()
    return out
