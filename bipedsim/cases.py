"""Which walker runs which case: case1..case7 (olensek8), braun-* (braun7)."""

from __future__ import annotations

from functools import cache
from types import ModuleType

from .settings import SettingsTable


@cache
def walkers() -> dict[str, ModuleType]:
    from . import braun, olensek, rabbit

    return {"olensek8": olensek, "braun7": braun, "rabbit": rabbit}


def all_cases() -> list[str]:
    return [c for w in walkers().values() for c in w.CASES]


def walker_for(case: str) -> ModuleType:
    for w in walkers().values():
        if case in w.CASES:
            return w
    raise ValueError(f"unknown case {case!r}; cases: {', '.join(all_cases())}")


def settings_table(case: str) -> SettingsTable:
    from .model import load_model

    w = walker_for(case)
    return SettingsTable(w.SETTINGS, w.CASES, load_model(w.MODEL).parameter_info)
