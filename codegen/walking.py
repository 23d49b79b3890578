"""A model's walking as data: the hybrid system its walker runs, exported to the manifest.

A model's control module declares it beside the phases it generates (`declare(...)` in its
`export`): the phases (each with its constraint set and its guards), which guard of a phase
is a transition and through which reset, the message of every other guard (a fall), the
resets (an impact holding named points at rest, a release keeping named points, a contact
change chosen by the walker, a discrete-state update) and the phase each leads to.  The
runtime reads it from the manifest (`Model.walking`, bipedsim/hybrid_system.py) and its one
generic walker runs it (bipedsim/hybrid_walker.py); what is really model-specific stays in
small hooks of the walker package (docs/adding-a-model.md).

    walking = declare(
        initial="ss_left",
        phases={"ss_left": phase("left_stance", guards, {"toe_strike": "right_strike"}, stance="left",
                                 starts_step=True)},
        resets={"right_strike": impact(("left_toe", "right_toe"), "ds_left", strike="right_toe")},
        falls={"hip_low": "the hip fell below z_fall"})

The names are checked when the walker is registered (bipedsim/hybrid_system.py: the runtime
never imports codegen): a phase naming an unknown reset, a reset to an unknown phase, a guard
that is neither a transition nor a fall is refused, naming it.
"""

from __future__ import annotations

RESET_KINDS = ("impact", "release", "contact", "update")


def phase(constraint_set: str | None, guards, transitions: dict[str, str], *, stance: str | None = None,
          starts_step: bool = False, family: bool = False) -> dict:
    """One phase: its constraint set (None: chosen per mode), its guards in order, guard -> reset.

    stance: the leg it stands on; starts_step: entering it starts a step; family: the engine's
    phases of this declared phase are made at run time, one per mode (braun7's contact modes)."""
    return {"constraint_set": constraint_set, "guards": list(guards), "transitions": dict(transitions),
            "stance": stance, "starts_step": starts_step, "family": family}


def impact(hold, next_phase: str | None, *, strike: str | None = None, lifts=(), ends_step: bool = False) -> dict:
    """A plastic impact, eq. (6): the points `hold` at rest after it.

    strike: the point that touched down (the step's length and the invariant state are measured
    there); lifts: points that must leave the ground with it (their normal velocity > 0, the held
    points' normal impulses > 0); ends_step: the impact ends a step."""
    return {"kind": "impact", "hold": list(hold), "next": next_phase, "strike": strike, "lifts": list(lifts),
            "ends_step": ends_step}


def release(hold, next_phase: str | None, *, ends_step: bool = False) -> dict:
    """A release (take-off), eq. (9): only the points `hold` stay; the velocity passes unchanged."""
    return {"kind": "release", "hold": list(hold), "next": next_phase, "strike": None, "lifts": [],
            "ends_step": ends_step}


def contact(description: str) -> dict:
    """An impact or release of the guard's own contact item, the next mode chosen by the walker's
    contact logic (braun7)."""
    return {"kind": "contact", "hold": [], "next": None, "strike": None, "lifts": [], "ends_step": False,
            "description": description}


def update(description: str) -> dict:
    """A discrete-state update: the state passes, the walker's hook changes its discrete state."""
    return {"kind": "update", "hold": [], "next": None, "strike": None, "lifts": [], "ends_step": False,
            "description": description}


def declare(*, initial: str, phases: dict[str, dict], resets: dict[str, dict], falls: dict[str, str],
            watch: str | None = None, measures: dict[str, str] | None = None) -> dict:
    """The manifest's `walking` entry (its names are checked by the runtime when the walker is
    registered: bipedsim.hybrid_system.check).

    watch: the guard whose smallest value in a step is the step table's min normal force;
    measures: the phase monitors a step is measured with (position: the forward position whose
    rate is the speed, eq. 31; stance, swing: the feet's forward positions) and the coordinate
    the invariant state is taken relative to (coordinate)."""
    return {"initial": initial, "phases": phases, "resets": resets, "falls": falls, "watch": watch,
            "measures": dict(measures or {})}

