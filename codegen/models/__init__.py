"""The model specs, found rather than listed: every module here that defines MODEL is a model.

A model `NAME` is the module `NAME.py` (its PlanarModel as MODEL) and, if present, its control
module `NAME_control.py` beside it, which defines `export(sxm, function_set) -> dict`: it adds
its Functions (generated and compiled with the model) and returns metadata for the manifest.
Modules whose name starts with `_` are shared helpers, not models.

Adding a model is adding files: nothing here names a model, so discovery (this file, hashed
into every model's staleness check) does not change, and a model's spec files are hashed into
its own manifest entry only (SPEC_DIR: the directory whose non-helper modules are per-model).
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import ModuleType

SPEC_DIR = Path(__file__).resolve().parent
CONTROL_SUFFIX = "_control"


@dataclass(frozen=True)
class Spec:
    model: ModuleType
    control: ModuleType | None = None

    @property
    def modules(self) -> tuple[ModuleType, ...]:
        return tuple(m for m in (self.model, self.control) if m is not None)


def is_spec_file(path: Path) -> bool:
    """A per-model file (a model or its control), not this package's own or a shared helper."""
    return path.parent == SPEC_DIR and path.suffix == ".py" and not path.name.startswith("_")


@cache
def discover() -> dict[str, Spec]:
    """Every model spec under codegen/models/, by name (the module's name), sorted."""
    names = sorted(m.name for m in pkgutil.iter_modules([str(SPEC_DIR)])
                   if not m.name.startswith("_") and not m.name.endswith(CONTROL_SUFFIX))
    specs = {}
    for name in names:
        module = importlib.import_module(f"{__name__}.{name}")
        if not hasattr(module, "MODEL"):
            continue
        if module.MODEL.name != name:
            raise ValueError(f"codegen/models/{name}.py defines MODEL named {module.MODEL.name!r}: "
                             f"a model's module is named after it")
        control = (importlib.import_module(f"{__name__}.{name}{CONTROL_SUFFIX}")
                   if (SPEC_DIR / f"{name}{CONTROL_SUFFIX}.py").exists() else None)
        specs[name] = Spec(module, control)
    return specs
