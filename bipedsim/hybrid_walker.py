"""The generic walker: it runs a model's declared hybrid system (bipedsim/hybrid_system.py).

It owns what every walk does: entering phases, the engine call (bipedsim.hybrid.simulate),
the resets the declaration names (an impact on its named points, eq. 6; a release, eq. 9),
falls with their declared messages, the step records, the run's status (`walk_status`, one
rule for every model), the per-sample loads and the `WalkResult`.  A model's walker is a
subclass that fills in its hooks, the parts that are really model-specific:

    initial_state()              the state a run starts from (required)
    controller(ph, t, x)         the controller vector c of phase ph entered at (t, x): its
                                 references at phase start (required for compiled phases)
    at_step_start(t) -> dict     called as a step starts: changes due (--at); what it returns
                                 goes into the step's record (push_off_velocity, changes)
    step_done(record)            after each step: between-step adaptation
    summary_extras(loads)        its summary keys
    apply_reset(reset, ...)      resets of kinds `contact` and `update` (the declaration's
                                 `next` None: a contact logic or state machine chooses)
    engine_phases(in_c)          the engine's phases (default: one CompiledPhase per declared
                                 phase; a `family` phase's modes are the walker's)

docs/adding-a-model.md shows a model's walking added in new files only.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .compiled_phase import CompiledPhase
from .contact import energy_loss, hold_points
from .hybrid import INTERRUPTED, Phase, Result, Stop, simulate
from .hybrid_system import HybridSystem, Reset, declared
from .walking import StepRecord, WalkResult, integrator_limit

SIDES = ("left", "right")


def other(side: str) -> str:
    """The other leg."""
    return SIDES[1 - SIDES.index(side)]


def leg_of(point: str) -> str | None:
    """The leg a named point belongs to, by its `left_`/`right_` prefix (None: neither)."""
    return next((side for side in SIDES if point.startswith(f"{side}_")), None)


def walk_status(res: Result, t_end: float) -> tuple[str, str]:
    """The walk's (status, reason) from the engine's, one rule for every walker.

    completed (t_end reached) and walking (the steps done) -> walking; fell, max_steps and
    interrupted as they are; anything else, a non-finite state included, is a numerical
    failure -> error (README, "How a run ends")."""
    if res.status == "completed":
        return "walking", f"walked to t={t_end:g} s"
    if res.status in ("walking", "fell", "max_steps", INTERRUPTED):
        return res.status, res.reason
    if res.status == "error":  # the engine's reason names it (a non-finite state: "non-finite state ...")
        return "error", res.reason
    return "error", f"{res.status}: {res.reason}"


@dataclass
class Loads:
    """What a run's per-sample analysis gives: one shape for every walker."""

    torques: np.ndarray  # (N, m)
    forces: np.ndarray  # (N, 4): ground reaction on the left foot (x, z), the right foot (x, z)
    accelerations: np.ndarray  # (N, n) q_dd
    contact_forces: dict[str, np.ndarray]  # contact point -> (N, 2)
    in_contact: np.ndarray  # (N, 2) bool: left, right foot on the ground
    extra: dict = field(default_factory=dict)  # walker arrays (conditioning, outputs, ...)


class HybridWalker:
    """One walk of a declared hybrid system; see the module docstring for the hooks."""

    H0, H_MAX = 1e-3, 0.01  # the engine's first and largest step, s

    def __init__(self, case: str, settings: dict, model, walking: HybridSystem | None = None):
        self.case, self.s = case, settings
        self.settings0 = settings  # the run's settings at its start (--at changes replace self.s)
        self.model = model
        self.walking = walking if walking is not None else declared(model.name)  # the declaration
        self.workspace = model.workspace()  # this run's buffers
        self.phases: dict[str, CompiledPhase] = {name: self.make_phase(name) for name, spec in
                                                 self.walking.phases.items() if not spec.family}
        self.instances: list[tuple[str, np.ndarray]] = []  # (phase, c) in order of entry
        self.steps: list[StepRecord] = []
        self.impacts: list[dict] = []
        self.strikes: list[dict] = []  # the invariant state at each strike (periodicity)
        self.last_torques: np.ndarray | None = None  # at the latest phase end (the next one's hand-over)
        self.step_start: dict | None = None
        self.on_step: Callable[[StepRecord], None] | None = None
        self.max_steps: int | None = None

    # --- hooks ------------------------------------------------------------------------------
    def controller(self, ph: CompiledPhase, t: float, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError(f"{type(self).__name__} must give controller(ph, t, x)")

    def at_step_start(self, t: float) -> dict:
        return {}

    def step_done(self, record: StepRecord) -> None:
        pass

    def summary_extras(self, loads: Loads) -> dict:
        return {}

    def apply_reset(self, reset: Reset, guard: str, phase: str, t: float, x: np.ndarray):
        raise NotImplementedError(f"{type(self).__name__}: no hook for resets of kind {reset.kind!r}")

    def make_phase(self, name: str) -> CompiledPhase:
        """The phase object of declared phase `name`: its compiled functions on this run's workspace
        (anything with CompiledPhase's methods will do: tests/test_hybrid_walker.py's rimless wheel)."""
        return CompiledPhase(self.model, name, self.workspace, tuple(self.walking.phases[name].transitions),
                             self.walking.watch)

    def declared_phase(self, phase: str) -> str:
        """The declared phase an engine phase belongs to (a family's modes: the family)."""
        return phase

    def step_number(self) -> int:
        """The step the walk is in (from 1)."""
        return len(self.steps) + 1

    # --- phases ------------------------------------------------------------------------------
    def engine_phases(self, in_c: bool = True) -> Mapping[str, Phase]:
        return {k: p.engine_phase(in_c) for k, p in self.phases.items()}

    def entry_controller(self, ph: CompiledPhase, c: np.ndarray, x: np.ndarray, t: float,
                         u_previous: np.ndarray | None) -> np.ndarray:
        """The controller vector of phase `ph` entered at (x, t) after torques u_previous (None: the
        run's start): c with the hand-over of setting `handover`: `torques` continuous, `outputs`
        (the outputs' accelerations continue those of u_previous, the force rows plain) or `none`."""
        if u_previous is None or self.s["handover"] == "none":
            return c
        return ph.hand_over(c, x, t, u_previous, self.s["handover"] == "torques")

    def enter(self, name: str, t: float, x: np.ndarray, u_previous: np.ndarray | None) -> str:
        """Start phase `name` at (t, x): its controller (the hooks), its fall guards checked at once."""
        ph, spec = self.phases[name], self.walking.phases[name]
        k = self.step_number()
        record = self.at_step_start(t) if spec.starts_step else {}
        if spec.starts_step:
            ph.reset_watch()
        try:
            c = self.controller(ph, t, x)
        except ValueError as exc:
            raise Stop("fell", f"t = {t:.4f} s, step {k}: {exc}") from None
        ph.set_controller(self.entry_controller(ph, c, x, t, u_previous))
        self.instances.append((name, ph.c.copy()))
        bad = ph.violated(x, t)
        if bad:
            raise Stop("fell", f"t = {t:.4f} s, step {k} ({name} starts): "
                               + "; ".join(self.walking.fall_message(g) for g in bad), {"guard": bad[0]})
        if spec.starts_step:
            m, _ = ph.monitors(x)
            self.step_start = {"k": k, "leg": spec.stance, "t": t, "phase": name,
                               "x": m[self.walking.measures["position"]]} | record
        return name

    # --- resets ------------------------------------------------------------------------------
    def fall(self, guard: str, phase: str, t: float) -> Stop:
        return Stop("fell", f"t = {t:.4f} s, step {self.step_number()} ({phase}): {self.walking.fall_message(guard)}",
                    {"guard": guard})

    def reset(self, guard: str, phase: str, t: float, x: np.ndarray):
        """The engine's reset map: the declared transition of `guard`, or a fall."""
        reset = self.walking.transition(self.declared_phase(phase), guard)
        if reset is None:
            raise self.fall(guard, phase, t)
        if reset.kind == "impact":
            return self._impact(reset, guard, phase, t, x)
        if reset.kind == "release":
            return self._release(reset, phase, t, x)
        return self.apply_reset(reset, guard, phase, t, x)

    def _impact(self, reset: Reset, guard: str, phase: str, t: float, x: np.ndarray):
        ph, meas = self.phases[phase], self.walking.measures
        m, _ = ph.monitors(x)
        k = self.step_number()
        ahead = m[meas["swing"]] - m[meas["stance"]]
        if reset.strike and ahead <= 0:
            raise Stop("fell", f"t = {t:.4f} s, step {k}: the swing foot ({reset.strike}) touched the ground "
                               f"{-ahead:.3f} m behind the stance foot", {"guard": guard})
        n = self.model.n
        M = self.model.mass_matrix(x[:n])
        x_plus, impulse = hold_points(self.model, x, reset.hold, M)  # eq. (6): x, z of each held point
        impulses = {p: impulse[2 * i: 2 * i + 2] for i, p in enumerate(reset.hold)}
        lift = {p: float(self.model.point_velocity(p, x_plus[:n], x_plus[n:])[1]) for p in reset.lifts}
        if reset.lifts and (any(v[1] <= 0 for v in impulses.values()) or min(lift.values()) <= 0):
            why = (f"pulls {', '.join(p for p, v in impulses.items() if v[1] <= 0)} into the ground"
                   if any(v[1] <= 0 for v in impulses.values()) else
                   f"leaves {', '.join(p for p, v in lift.items() if v <= 0)} on the ground")
            raise Stop("fell", f"t = {t:.4f} s, step {k}: the impact {why} (a double support, not modelled)",
                       {"guard": guard})
        striking = impulses[reset.strike]
        self.impacts.append({
            "t": t, "k": k, "striking": leg_of(reset.strike), "striking_impulse": striking.tolist(),
            "impulses": {p: v.tolist() for p, v in impulses.items()},
            "friction_ratio": abs(striking[0]) / striking[1] if striking[1] > 0 else math.inf,
            "takeoff_velocity": lift, "energy_loss": energy_loss(M, x[n:], x_plus[n:]),
        })
        invariant = x.copy()
        invariant[self.model.coordinates.index(meas["coordinate"])] -= m[meas["swing"]]
        self.strikes.append({"t": t, "k": k, "leg": leg_of(reset.strike), "state": invariant.tolist()})
        self.step_start.update(t_strike=t, step_length=ahead)
        self.last_torques = ph.closed_loop(x, t)["u"]  # the torques at the strike, for the hand-over
        if reset.ends_step:
            self._end_step(m, t)
        return self.enter(reset.next, t, x_plus, self.last_torques), x_plus, {"impulse": impulse.tolist()}

    def _release(self, reset: Reset, phase: str, t: float, x: np.ndarray):
        x_plus, _ = hold_points(self.model, x, reset.hold)  # eq. (9)
        ph = self.phases[phase]
        self.last_torques = ph.closed_loop(x, t)["u"]  # the torques at take-off, for the hand-over
        if reset.ends_step:
            self._end_step(ph.monitors(x)[0], t)
        return self.enter(reset.next, t, x_plus, self.last_torques), x_plus, {}

    def _end_step(self, m: dict, t: float) -> None:
        """Record the step that ends at t (m: the monitors there); the hooks; stop after max_steps."""
        st = self.step_start
        speed = (m[self.walking.measures["position"]] - st["x"]) / (t - st["t"])  # eq. (31)
        record = StepRecord(k=st["k"], leg=st["leg"], t_start=st["t"], t_end=t, speed=speed,
                            step_length=st["step_length"], double_support=t - st["t_strike"],
                            min_normal_force=self.phases[st["phase"]].min_normal_force,
                            push_off_velocity=st.get("push_off_velocity"),
                            extra={"changes": st["changes"]} if st.get("changes") else {})
        self.steps.append(record)
        self.step_done(record)
        if self.on_step is not None:
            self.on_step(record)
        if self.max_steps is not None and len(self.steps) >= self.max_steps:
            raise Stop("walking", f"{len(self.steps)} steps")

    # --- the run -----------------------------------------------------------------------------
    def run(self, steps: int | None = None, duration: float | None = None,
            on_step: Callable[[StepRecord], None] | None = None, start: np.ndarray | None = None,
            leg: str = "left", in_c: bool = True, start_torques: np.ndarray | None = None,
            on_sample: Callable[[str, float, np.ndarray], None] | None = None) -> WalkResult:
        """Walk from the initial state (or `start`, a step-start state with `leg` standing; with
        `start_torques`, the torques the phase before it ended with, for the hand-over).

        in_c: accepted steps in the C inner loop (bipedsim/steploop.c) when the model is
        compiled; False keeps them in Python (the two agree to the integration tolerance).
        on_sample(phase, t, x): sees every recorded state (simulate's observer)."""
        self.on_step, self.max_steps = on_step, steps
        t_end = duration if duration is not None else 1e6
        x0 = self.x0 if start is None else np.asarray(start, dtype=float)
        first = self.walking.step_phase(leg)
        t0 = time.perf_counter()
        try:
            self.enter(first, 0.0, x0, start_torques)
        except Stop as stop:  # the start itself is a fall: report it with the state it started from
            res = Result(np.array([0.0]), x0[None, :], np.array([first]), [], stop.status, stop.reason,
                         entries=[(0, first)])
            if not self.instances:
                self.instances = [(first, self.phases[first].c.copy())]
        else:
            res = self.integrate(self.engine_phases(in_c), first, x0, t_end, integrator_limit(steps, duration),
                                 on_sample=on_sample)
        wall = time.perf_counter() - t0
        loads = self.loads(res)
        return self.result(res, t_end, wall, loads, self.steps,
                           {"impacts": self.impacts, "strikes": self.strikes, "stats": res.stats,
                            "summary": self.summary_extras(loads)})

    def integrate(self, phases: Mapping[str, Phase], first: str, x0: np.ndarray, t_end: float,
                  max_steps: int | None, h_max: float | None = None, **observers) -> Result:
        """The engine run from (0, x0) in phase `first` until t_end or a stop, this walker's resets
        (observers: simulate's on_event, on_sample)."""
        return simulate(phases, self.reset, first, x0, 0.0, t_end, rtol=float(self.s["rtol"]),
                        atol=float(self.s["atol"]), h0=self.H0, h_max=self.H_MAX if h_max is None else h_max,
                        max_steps=max_steps, **observers)

    def result(self, res: Result, t_end: float, wall: float, loads: Loads, steps: list[StepRecord],
               extra: dict) -> WalkResult:
        """The WalkResult of a run: its status by walk_status, the loads, the walker's extras."""
        status, reason = walk_status(res, t_end)
        coordinate = self.walking.measures.get("coordinate", self.model.coordinates[0])
        return WalkResult(
            model=self.model.name, case=self.case, status=status, reason=reason,
            coordinates=self.model.coordinates, inputs=self.model.inputs, t=res.t, x=res.x, phase=res.phase,
            torques=loads.torques, forces=loads.forces, events=res.events, steps=steps,
            settings=dict(self.settings0), params=dict(self.model.params), wall_time=wall,
            setup_time=getattr(self, "setup_time", 0.0), entries=res.entries, accelerations=loads.accelerations,
            contact_forces=loads.contact_forces,
            extra={"reference_x": res.x[:, self.model.coordinates.index(coordinate)], "in_contact": loads.in_contact,
                   "weight": self.model.total_mass() * self.model.params["gravity"]} | loads.extra | extra)

    def segments(self, res) -> list[tuple[str, np.ndarray, int, int]]:
        """The run's phase entries as (phase, controller vector c, first sample, end sample).

        The k-th entry here is the engine's k-th (res.entries); an entry the run stopped in before
        the engine started it (a fall at its first sample, found by enter in the reset) has no
        samples (first = end = the number of samples)."""
        N = len(res.t)
        bounds = [a for a, _ in res.entries] + [N]
        out = [(name, c, bounds[k], bounds[k + 1]) if k < len(res.entries) else (name, c, N, N)
               for k, (name, c) in enumerate(self.instances)]
        assert len(res.entries) <= len(self.instances) and all(
            e == name for (_, e), (name, _) in zip(res.entries, self.instances)), \
            "the engine's phase entries and the walker's differ"
        return out

    def loads(self, res) -> Loads:
        """Torques, ground reactions, accelerations, decoupling conditioning and outputs at every
        sample, from each phase's closed loop under the controller vector it ran with (one
        closed_loop_samples call per phase run)."""
        N, n = len(res.t), self.model.n
        torques, cond, acc = np.zeros((N, self.model.m)), np.ones(N), np.zeros((N, n))
        width = max((len(p.outputs) for p in self.phases.values()), default=0)
        y = np.zeros((N, width))
        held = {name: self.model.constraint_sets[spec.constraint_set] for name, spec in self.walking.phases.items()}
        points = sorted({p for rows in held.values() for p, _ in rows}, key=self.model.points.index)
        contact = {p: np.zeros((N, 2)) for p in points}
        in_contact = np.zeros((N, 2), dtype=bool)
        for name, c, a, b in self.segments(res):
            ph = self.phases[name]
            ph.set_controller(c)
            rows = [(contact[p], "xz".index(axis)) for p, axis in held[name]]
            in_contact[a:b] = [any(leg_of(p) == side for p, _ in held[name]) for side in SIDES]
            if a == b:
                continue
            out = ph.closed_loop_samples(res.x[a:b], res.t[a:b])  # one compiled call over the phase run
            torques[a:b], cond[a:b] = out["u"], out["cond"]
            acc[a:b] = out["xdot"][:, n:]
            y[a:b, :out["y"].shape[1]] = out["y"]
            for (f, axis), value in zip(rows, out["lam"].T):
                f[a:b, axis] = value
        forces = np.zeros((N, 4))
        for p, f in contact.items():
            forces[:, 2 * SIDES.index(leg_of(p)): 2 * SIDES.index(leg_of(p)) + 2] += f
        return Loads(torques, forces, acc, contact, in_contact, {"decoupling_condition": cond, "outputs": y})
