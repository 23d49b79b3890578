"""A controlled phase's compiled functions (codegen/control.py), with its controller vector c.

Generated per phase: `<phase>_step` (one DOPRI5 step of the closed loop, with its guards),
`<phase>_step_fsal`, `<phase>_guards`, `<phase>_closed_loop` (state derivative, torques, contact
forces, outputs, conditioning), `<phase>_monitors` and `<phase>_entry` (the hand-over).  A run
writes its controller vector into its own workspace's buffers (Model.workspace()); its analysis
evaluates the closed loop over all of a phase run's samples in one call (closed_loop_samples).
"""

from __future__ import annotations

import math

import numpy as np

from . import batch, handover
from .backend import CompiledFunction
from .hybrid import Guard, Phase
from .steploop import StepLoop

# A fall guard fires a little past its physical limit (N for forces, m for heights, and
# the conditioning ratio), so that one that starts a phase exactly at the limit (the front
# toe's force at DS start) is armed at once and still fires as soon as it goes beyond.
FALL_MARGIN = 1e-6


class CompiledPhase:
    """The compiled functions of one controlled phase, with its controller vector c."""

    def __init__(self, model, name: str, workspace=None, transitions=(), watch: str | None = None):
        self.name = name
        meta = model.phases[name]
        self.params = tuple(meta["params"])
        self.guard_names = tuple(meta["guards"])
        self.monitor_names = tuple(meta["monitors"])
        self.outputs, self.force_outputs = tuple(meta["outputs"]), tuple(meta["force_outputs"])
        fn = (workspace or model.workspace()).functions  # this run's buffers: c is written into them
        self._step, self._guards = fn[f"{name}_step"], fn[f"{name}_guards"]
        self._step_fsal = fn[f"{name}_step_fsal"]
        self._closed, self._monitors = fn[f"{name}_closed_loop"], fn[f"{name}_monitors"]
        self._entry = fn[f"{name}_entry"]
        n = model.n
        self.n = n
        for f, k in ((self._step, 3), (self._step_fsal, 3), (self._guards, 2), (self._closed, 3),
                     (self._monitors, 2), (self._entry, 3)):
            f.inputs[k][:] = model.p
        self.c = np.zeros(len(self.params))
        self.transitions = tuple(transitions)  # the guards that end the phase through a reset (not falls)
        self.margin = np.array([0.0 if g in self.transitions else FALL_MARGIN for g in self.guard_names])
        self.watched = self.guard_names.index(watch) if watch in self.guard_names else None  # the force guard kept
        self._min_normal_force = math.inf  # over the guard evaluations here since reset_watch()
        self.loop: StepLoop | None = None

    def set_controller(self, c: np.ndarray) -> None:
        self.c = np.array(c, dtype=float)
        for f, k in ((self._step, 4), (self._step_fsal, 4), (self._guards, 3), (self._closed, 4)):
            f.inputs[k][:] = self.c

    def step(self, x, t, h):
        f = self._step
        f.inputs[0][:] = x
        f.inputs[1][0] = t
        f.inputs[2][0] = h
        x_new, err, _, _ = f.call()
        return x_new[:, 0].copy(), err[:, 0].copy()

    def guards(self, x, t):
        f = self._guards
        f.inputs[0][:] = x
        f.inputs[1][0] = t
        g = f.call()[0][:, 0]
        if self.watched is not None:
            self._min_normal_force = min(self._min_normal_force, g[self.watched])
        return g + self.margin

    def reset_watch(self) -> None:
        self._min_normal_force = math.inf
        if self.loop is not None:
            self.loop.watch_min = math.inf

    @property
    def min_normal_force(self) -> float:
        """The watched guard's smallest value (the stance foot's normal force) since reset_watch() (here or in
        the C loop)."""
        return min(self._min_normal_force, self.loop.watch_min if self.loop is not None else math.inf)

    def violated(self, x, t) -> list[str]:
        """The fall guards already past their limit in state x (checked at phase entry)."""
        return [g for g, v in zip(self.guard_names, self.guards(x, t)) if v < 0 and g not in self.transitions]

    def closed_loop(self, x, t) -> dict:
        f = self._closed
        f.inputs[0][:] = x[: self.n]
        f.inputs[1][:] = x[self.n:]
        f.inputs[2][0] = t
        xdot, u, lam, y, dy, cond = (o[:, 0].copy() for o in f.call())
        return {"xdot": xdot, "u": u, "lam": lam, "y": y, "dy": dy, "cond": float(cond[0])}

    def closed_loop_samples(self, x: np.ndarray, t: np.ndarray) -> dict:
        """closed_loop at every row of x (times t) in one compiled call (bipedsim.batch): the same
        keys, one row per sample (cond a vector), bitwise the per-sample calls' numbers."""
        xdot, u, lam, y, dy, cond = batch.evaluate(self._closed, {0: x[:, : self.n], 1: x[:, self.n:], 2: t}, range(6))
        return {"xdot": xdot, "u": u, "lam": lam, "y": y, "dy": dy, "cond": cond[:, 0]}

    def hand_over(self, c: np.ndarray, x, t: float, u_prev: np.ndarray, forces: bool = True) -> np.ndarray:
        """c (plain) with the hand-over entries that make this phase's torques at (x, t) equal u_prev
        (forces=False: the outputs' accelerations under u_prev, the force rows plain)."""
        f = self._entry
        f.inputs[0][:] = x[: self.n]
        f.inputs[1][:] = x[self.n:]
        f.inputs[2][0] = t
        f.inputs[4][:] = c
        f.inputs[5][:] = u_prev
        entry = dict(zip(("y", "dy", "ddy", "force_residual"), (o[:, 0].copy() for o in f.call())))
        return handover.matched(self.params, c, entry, self.outputs, self.force_outputs, forces)

    def torques(self, x, t: float, c: np.ndarray) -> np.ndarray:
        """The torques of this phase at (x, t) under controller vector c (which it keeps)."""
        self.set_controller(c)
        return self.closed_loop(x, t)["u"]

    def monitors(self, x) -> tuple[dict, dict]:
        f = self._monitors
        f.inputs[0][:] = x[: self.n]
        f.inputs[1][:] = x[self.n:]
        m, mdot = f.call()
        return dict(zip(self.monitor_names, m[:, 0])), dict(zip(self.monitor_names, mdot[:, 0]))

    def engine_phase(self, in_c: bool = True) -> Phase:
        loop = None
        if in_c and isinstance(self._step, CompiledFunction):
            loop = StepLoop(self._step, self._step_fsal, self._guards, self.margin,
                            -1 if self.watched is None else self.watched)
            self.loop = loop
        return Phase(self.name, self.step, self.guards, tuple(Guard(g, -1, True) for g in self.guard_names),
                     loop=loop)
