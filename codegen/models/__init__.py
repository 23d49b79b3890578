"""The model specs: one short file per paper defining MODEL, and optionally its control.

A control module defines `export(sxm, function_set) -> dict`: it adds its Functions
(generated and compiled with the model) and returns metadata for the manifest.
"""

from dataclasses import dataclass
from types import ModuleType

from . import braun7, braun7_control, olensek8, olensek8_control, rabbit, rabbit_control


@dataclass(frozen=True)
class Spec:
    model: ModuleType
    control: ModuleType | None = None

    @property
    def modules(self) -> tuple[ModuleType, ...]:
        return tuple(m for m in (self.model, self.control) if m is not None)


MODELS = {"olensek8": Spec(olensek8, olensek8_control), "braun7": Spec(braun7, braun7_control),
          "rabbit": Spec(rabbit, rabbit_control)}
