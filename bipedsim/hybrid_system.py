"""A model's walking as data: the hybrid system declared in its manifest entry (`walking`).

codegen writes it beside the phases it generates (codegen/walking.py, from the model's control
module); here it is read and checked.  A declaration names

* its phases: each with its constraint set (the contacts held; None: chosen per mode), its
  guards in the order of its compiled guard function, and for each guard that is a transition
  the reset it goes through (`transitions`); a phase may start a step (`starts_step`) and stand
  on a leg (`stance`); a `family` phase stands for the modes a walker makes at run time;
* its resets: `impact` (eq. 6: the points `hold` at rest after it; `strike` the point that
  touched down, `lifts` the points that must leave the ground), `release` (eq. 9: only `hold`
  stay), `contact` (an item's impact or release, the next mode chosen by the walker) and
  `update` (a discrete-state change); each with the next phase (`next`, None: the walker's
  hook chooses);
* its falls: the message of every guard that is not a transition;
* `watch`, the guard whose smallest value over a step is its min normal force, and `measures`,
  the monitors a step is measured with.

`check` refuses a declaration whose names do not meet (a phase naming an unknown guard or reset, a
reset to an unknown phase, a guard that is neither a transition nor a fall), naming the bad one;
bipedsim.walkers runs it when a walker is registered.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from types import MappingProxyType

RESET_KINDS = ("impact", "release", "contact", "update")


class DeclarationError(ValueError):
    """A walking declaration whose names do not meet."""


@dataclass(frozen=True)
class Reset:
    name: str
    kind: str  # impact | release | contact | update
    hold: tuple[str, ...] = ()  # the points held after it (impact: at rest; release: the ones that stay)
    next: str | None = None  # the next phase (None: the walker's hook chooses)
    strike: str | None = None  # impact: the point that touched down
    lifts: tuple[str, ...] = ()  # impact: the points that must leave the ground with it
    ends_step: bool = False
    description: str = ""


@dataclass(frozen=True)
class PhaseSpec:
    name: str
    constraint_set: str | None
    guards: tuple[str, ...]
    transitions: Mapping[str, str]  # guard -> reset
    stance: str | None = None
    starts_step: bool = False
    family: bool = False

    def is_transition(self, guard: str) -> bool:
        return guard in self.transitions


@dataclass(frozen=True)
class HybridSystem:
    model: str
    initial: str
    phases: Mapping[str, PhaseSpec]
    resets: Mapping[str, Reset]
    falls: Mapping[str, str]
    watch: str | None = None
    measures: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def of(cls, model: str, entry: Mapping) -> "HybridSystem":
        """The declaration of `model` from its manifest entry's `walking` (codegen/walking.py)."""
        w = entry["walking"]
        phases = {name: PhaseSpec(name, p["constraint_set"], tuple(p["guards"]),
                                  MappingProxyType(dict(p["transitions"])), p.get("stance"),
                                  bool(p.get("starts_step")), bool(p.get("family")))
                  for name, p in w["phases"].items()}
        resets = {name: Reset(name, r["kind"], tuple(r.get("hold", ())), r.get("next"), r.get("strike"),
                              tuple(r.get("lifts", ())), bool(r.get("ends_step")), r.get("description", ""))
                  for name, r in w["resets"].items()}
        return cls(model, w["initial"], MappingProxyType(phases), MappingProxyType(resets),
                   MappingProxyType(dict(w["falls"])), w.get("watch"), MappingProxyType(dict(w.get("measures", {}))))

    def transition(self, phase: str, guard: str) -> Reset | None:
        """The reset guard `guard` of declared phase `phase` goes through (None: a fall)."""
        name = self.phases[phase].transitions.get(guard)
        return None if name is None else self.resets[name]

    def fall_message(self, guard: str) -> str:
        return self.falls.get(guard, guard)

    def step_phase(self, leg: str) -> str:
        """The phase that starts a step standing on `leg`."""
        for name, p in self.phases.items():
            if p.starts_step and p.stance == leg:
                return name
        raise DeclarationError(f"{self.model}: no phase starts a step on {leg!r}")


def check(system: HybridSystem, points=(), constraint_sets=(), compiled: Mapping | None = None) -> HybridSystem:
    """`system` if its names meet, else DeclarationError naming every bad one.

    points, constraint_sets: the model's; compiled: the model's generated phases (name ->
    metadata with `guards`, `constraint_set`), whose guards a declared phase must list in order."""
    bad = []
    phases, resets = system.phases, system.resets
    if system.initial not in phases:
        bad.append(f"the initial phase {system.initial!r} is not a phase")
    for name, ph in phases.items():
        if ph.constraint_set is not None and ph.constraint_set not in constraint_sets:
            bad.append(f"phase {name!r} holds unknown constraint set {ph.constraint_set!r}")
        if compiled is not None and not ph.family:
            if name not in compiled:
                bad.append(f"phase {name!r} has no compiled phase functions")
            elif tuple(compiled[name]["guards"]) != ph.guards:
                bad.append(f"phase {name!r}: its guards {list(ph.guards)} are not its compiled guards "
                           f"{list(compiled[name]['guards'])}")
        for guard, reset in ph.transitions.items():
            if guard not in ph.guards:
                bad.append(f"phase {name!r} has a transition on unknown guard {guard!r}")
            if reset not in resets:
                bad.append(f"phase {name!r}: guard {guard!r} names unknown reset {reset!r}")
        for guard in ph.guards:
            if guard not in ph.transitions and guard not in system.falls:
                bad.append(f"phase {name!r}: guard {guard!r} is neither a transition nor a fall with a message")
    for name, r in resets.items():
        if r.kind not in RESET_KINDS:
            bad.append(f"reset {name!r} has unknown kind {r.kind!r} (one of {', '.join(RESET_KINDS)})")
        if r.next is not None and r.next not in phases:
            bad.append(f"reset {name!r} leads to unknown phase {r.next!r}")
        if r.kind in ("impact", "release") and r.next is None:
            bad.append(f"reset {name!r} ({r.kind}) names no next phase")
        for p in (*r.hold, *r.lifts, *((r.strike,) if r.strike else ())):
            if p not in points:
                bad.append(f"reset {name!r} names unknown point {p!r}")
    if system.watch is not None and not any(system.watch in p.guards for p in phases.values()):
        bad.append(f"watch names unknown guard {system.watch!r}")
    if bad:
        raise DeclarationError(f"the walking of {system.model}: " + "; ".join(bad))
    return system


@cache
def declared(model: str) -> HybridSystem:
    """The checked declaration of generated model `model` (from its manifest entry; no library loaded).

    A model not generated yet, or generated before its walking was declared, is StaleModelError
    ("run `make codegen`"), as a stale model is everywhere else."""
    from .generated import StaleModelError, manifest

    entry = manifest()["models"].get(model)
    if entry is None or "walking" not in entry:
        why = "is not generated" if entry is None else "was generated without its walking declaration"
        raise StaleModelError(f"the model {model!r} {why}: run `make codegen`")
    return check(HybridSystem.of(model, entry), entry["points"], entry["constraint_sets"], entry.get("phases", {}))
