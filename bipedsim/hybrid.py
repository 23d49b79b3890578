"""Hybrid simulation engine: continuous phases, guards located by root-finding, reset maps.

A hybrid system alternates continuous *phases* and *events*.  A phase supplies a step
function (one whole embedded Runge-Kutta step, so that it can be a single compiled call),
the values of its guard (witness) functions and optionally a projection onto its
constraint manifold.  The engine owns step-size control and event location, in the
spirit of Drake's witness functions: a guard fires when its value changes sign in its
direction, the crossing time is found by root-finding on the step function to within
`event_tol`, and a terminal guard ends the phase through the reset map, which names the
next phase and its initial state.  It knows nothing about the system it integrates.

    flight = Phase("flight", dopri5_step(lambda t, x: np.array([x[1], -9.81])),
                   guards=lambda x, t: x[:1], guard_specs=(Guard("ground"),))
    bounce = lambda guard, phase, t, x: ("flight", np.array([x[0], -0.8 * x[1]]), {})
    res = simulate({"flight": flight}, bounce, "flight", [1.0, 0.0], 0.0, 5.0, h_max=0.05)

Zero crossings.  A guard is armed on a side once its value has been farther than
`guard_tol` from zero on that side at an accepted point; it fires when it then reaches
zero or the other side, provided its direction allows leaving that side.  So a guard that
sits on zero (within guard_tol) when a phase starts, or right after it fired, does not
fire again until it has left zero, and a guard that starts on its triggered side must
first come back.  Signs are only compared at accepted step ends: a guard that leaves zero
and returns within one step goes unnoticed; bound the step with `h_max` where guards can
turn around faster than the accuracy-controlled step.

Accuracy.  The step-size controller keeps each step's scaled error estimate below 1
(Hairer's norm, `_error_norm`), and the global error is proportional to the tolerance:
tests/test_hybrid.py measures 4 * rtol (3.8e-10 at rtol=1e-10) after five periods of a
harmonic oscillator and a relative error of 1.4 * rtol on x' = x^2 up to x = 10.  Event
times are located to within event_tol of the crossing of the integrated solution
(bouncing-ball impacts within 1.4e-10 s of the exact times with the defaults).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

# Dormand-Prince 5(4) tableau (Hairer, Norsett & Wanner, Solving ODEs I, table II.5.2).
# Row i of A gives stage i's weights on stages 0..i-1; the last row equals B5 (FSAL), so
# the last stage is evaluated at the 5th-order solution.
DOPRI5_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
DOPRI5_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
DOPRI5_B5 = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0)
DOPRI5_B4 = (5179 / 57600, 0.0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40)
# Error weights B5 - B4 (exact, then rounded): y5 - y4 = h * sum_i DOPRI5_E[i] * k_i.
DOPRI5_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)
STAGES = len(DOPRI5_C)  # right-hand side evaluations of one step

# Step-size controller for an error estimate of order 4: h_new = h * 0.9 * norm^(-1/5),
# the factor limited to [0.2, 5] (and to at most 1 right after a rejection).
_SAFETY, _FAC_MIN, _FAC_MAX, _ERR_EXPONENT = 0.9, 0.2, 5.0, -1 / 5


def dopri5_step(f: Callable[[float, np.ndarray], np.ndarray]):
    """Step function of the Dormand-Prince 5(4) pair for x' = f(t, x) (numpy reference).

    The returned step(x, t, h) gives (y5, y5 - y4): the 5th-order solution and the
    difference of the two embedded solutions.  It evaluates all seven stages.
    """
    a = [np.array(row) for row in DOPRI5_A]
    c = DOPRI5_C
    e = np.array(DOPRI5_E)

    def step(x: np.ndarray, t: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        k = np.empty((7, x.size))
        k[0] = f(t, x)
        for i in range(1, 7):
            xi = x + h * (a[i] @ k[:i])
            k[i] = f(t + c[i] * h, xi)
        return xi, h * (e @ k)  # the last stage point xi is y5

    return step


@dataclass(frozen=True)
class Guard:
    """A guard (witness) function's properties; its value comes from Phase.guards."""

    name: str
    direction: int = -1  # -1: fires crossing from + to -, +1: from - to +, 0: either way
    terminal: bool = True  # terminal: ends the phase through the reset map; else only recorded

    def __post_init__(self):
        if self.direction not in (-1, 0, 1):
            raise ValueError(f"guard {self.name!r}: direction must be -1, 0 or +1, got {self.direction!r}")


@dataclass
class Phase:
    """A continuous phase: its step function, guards and optional drift projection.

    step(x, t, h) -> (x_new, err): one embedded RK step of size h from (t, x), err the
    difference of the two orders.
    guards(x, t) -> 1-D array of the guard values, in the order of guard_specs.
    Both must return fresh arrays (the engine keeps them) and leave x unchanged.
    project(x, t) -> x on the phase's constraint manifold, applied after every step.
    loop: optionally the same steps and guards as one compiled inner loop
    (bipedsim.steploop.StepLoop): accepted steps then run in C until a guard crosses,
    with the same step-size control, error norm and arming (agreeing to the integration
    tolerance), and the crossing is located in C by the same iterations on the same step and
    guards as _Simulation._locate (to the last bit); the reset stays here.
    """

    name: str
    step: Callable[[np.ndarray, float, float], tuple[np.ndarray, np.ndarray]]
    guards: Callable[[np.ndarray, float], np.ndarray]
    guard_specs: tuple[Guard, ...]
    project: Callable[[np.ndarray, float], np.ndarray] | None = None
    loop: object | None = None


@dataclass(frozen=True, eq=False)
class Event:
    """A guard crossing: the state just before (on the guard) and after the reset.

    next_phase is None when the reset map stopped the simulation (then x_plus is x_minus).
    A non-terminal event keeps the phase, with x_plus = x_minus.
    """

    t: float
    name: str
    phase: str
    next_phase: str | None
    x_minus: np.ndarray
    x_plus: np.ndarray
    guard_value: float
    info: dict


NON_FINITE = {"cause": "non_finite"}  # Result.info of a run stopped by a non-finite state or guard
INTERRUPTED = "interrupted"  # Result.status of a run ended by SIGINT or SIGTERM (see interruptible)


class _Interrupts:
    """The process's interrupt requests (SIGINT, SIGTERM) while `interruptible()` is active, and an
    optional progress callback: the engine looks at both between steps (`poll`)."""

    def __init__(self):
        self.signal: str | None = None  # the name of the first signal received
        self.progress: Callable[[float], None] | None = None  # progress(t), at most every `every` s of wall time
        self.every = 0.2
        self._last = 0.0

    def poll(self, t: float) -> None:
        if self.signal is not None:
            raise Stop(INTERRUPTED, f"interrupted by {self.signal} at t={t:.6g} s")
        if self.progress is not None:
            now = time.monotonic()
            if now - self._last >= self.every:
                self._last = now
                self.progress(t)


INTERRUPTS = _Interrupts()


def interrupt_requested() -> str | None:
    """The signal (\"SIGINT\", \"SIGTERM\") that asked the running work to stop, or None."""
    return INTERRUPTS.signal


@contextmanager
def interruptible():
    """Turn SIGINT and SIGTERM into a request: a running simulate() then ends with status
    "interrupted" and everything integrated so far, and loops over runs can stop early
    (`interrupt_requested()`).  A second signal aborts at once (KeyboardInterrupt).  Outside
    the main thread it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        if INTERRUPTS.signal is not None:  # the second one: abort now
            raise KeyboardInterrupt
        INTERRUPTS.signal = signal.Signals(signum).name

    INTERRUPTS.signal = None  # before the handlers: a signal from here on is kept
    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        INTERRUPTS.signal = None  # a later run in this process (a notebook, the tests) is not interrupted


class Stop(Exception):
    """Raised by a reset map, an on_event handler, a step or a guard function to end the run."""

    def __init__(self, status: str, reason: str, info: dict | None = None):
        super().__init__(f"{status}: {reason}")
        self.status = status
        self.reason = reason
        self.info = {} if info is None else dict(info)


@dataclass
class Result:
    """A simulated trajectory.

    t, x: accepted step ends; an event appears twice at the same t (pre-event and
    post-reset state).  phase: the phase name of each sample.  status: "completed"
    (reached t_end), "max_events", "max_steps", "error" or a Stop's status, explained
    by reason; info is the Stop's info.  stats: n_steps (accepted), n_rejected,
    n_step_calls (including root-finding), n_guard_evals, n_rhs_evals (stages: seven per step call,
    six when the compiled loop passes the first, first same as last).  entries: the phase runs in order,
    (index of the first sample, phase name), one per start (the initial phase, then each reset
    that started a phase): the samples of entry k are entries[k][0] to entries[k + 1][0].  A
    reset that stops the run starts no entry, so a walker's own record of the phases it entered
    may hold one more (entered by its reset map, stopped at its first sample) than this.
    """

    t: np.ndarray
    x: np.ndarray
    phase: np.ndarray
    events: list[Event]
    status: str
    reason: str
    info: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    entries: list[tuple[int, str]] = field(default_factory=list)


def simulate(phases: Mapping[str, Phase],
             reset: Callable[[str, str, float, np.ndarray], tuple[str, np.ndarray, dict]] | None,
             phase: str, x0, t0: float, t_end: float, *,
             rtol: float = 1e-8, atol=1e-10, h0: float = 1e-3, h_max: float = math.inf,
             h_min: float = 1e-12, event_tol: float = 1e-10, guard_tol: float = 1e-9,
             max_events: int | None = None, max_steps: int | None = None,
             on_event: Callable[[Event], None] | None = None,
             on_sample: Callable[[str, float, np.ndarray], None] | None = None) -> Result:
    """Integrate the hybrid system from (t0, x0) in `phase` until t_end or a stop.

    reset(guard_name, phase_name, t, x_minus) -> (next_phase, x_plus, info) is called at
    each terminal crossing (it may be None if no guard is terminal) and may raise Stop.
    on_event(event) is called after each event and may raise Stop.  on_sample(phase, t, x)
    sees every state as it is recorded (accepted step ends, the located pre-event state,
    the state after a reset) and may raise Stop.  atol may be a vector.  max_steps bounds the
    accepted integrator steps (None: no bound; reaching it ends the run with status "max_steps").
    Between steps (in C: every few thousand) it polls for an interrupt (see interruptible):
    then the run ends with status "interrupted" and everything so far.
    A failed run returns with status "error" and everything integrated so far; only
    invalid arguments (unknown phase names, wrong shapes) raise ValueError.
    """
    for key, ph in phases.items():
        if key != ph.name:
            raise ValueError(f"phase registered as {key!r} is named {ph.name!r}")
    _check_phase(phases, phase, "initial phase")
    if reset is None and any(g.terminal for ph in phases.values() for g in ph.guard_specs):
        raise ValueError("reset is None but some phase has a terminal guard")
    x = np.array(x0, dtype=float)
    if x.ndim != 1 or not np.isfinite(x).all():
        raise ValueError(f"x0 must be a finite 1-D state vector, got {x0!r}")
    if not (t_end >= t0 and h0 > 0 and h_max > 0 and event_tol > 0 and guard_tol >= 0):
        raise ValueError(f"need t_end >= t0 and positive h0, h_max, event_tol (got t0={t0}, t_end={t_end}, "
                         f"h0={h0}, h_max={h_max}, event_tol={event_tol}, guard_tol={guard_tol})")
    if np.shape(atol) not in ((), x.shape) or not np.all(np.greater(atol, 0)) or not rtol >= 0:
        raise ValueError(f"need rtol >= 0 and atol > 0, a number or a vector of {x.size} values "
                         f"(got rtol={rtol!r}, atol={atol!r})")
    sim = _Simulation(phases, reset, on_event, on_sample, t_end=float(t_end), rtol=rtol, atol=atol, h_max=h_max,
                      h_min=h_min, event_tol=event_tol, guard_tol=guard_tol, max_events=max_events,
                      max_steps=max_steps)
    return sim.run(phase, x, float(t0), min(h0, h_max))


_C_CHUNK = 20_000  # accepted steps per call of the C inner loop between two interrupt polls


def _check_phase(phases: Mapping[str, Phase], name, what: str):
    if name not in phases:
        raise ValueError(f"{what} {name!r} is not a phase; known phases: {', '.join(map(repr, phases))}")


def _error_norm(err, x, x_new, atol, rtol, w1, w2) -> float:
    """Hairer's scaled RMS norm sqrt(mean((err_i / (atol + rtol * max(|x_i|, |x_new_i|)))^2)).

    w1, w2 are work buffers shaped like x.
    """
    np.abs(x, out=w1)
    np.abs(x_new, out=w2)
    np.maximum(w1, w2, out=w1)
    w1 *= rtol
    w1 += atol
    np.divide(err, w1, out=w1)
    return math.sqrt(w1.dot(w1) / w1.size)


def _guarded(fn, what: str, t: float, *args):
    """fn(*args) for a phase's step, guards or projection, a reset or a callback: an exception
    other than Stop ends the run with status "error" naming it (the trajectory so far is kept)
    instead of escaping simulate."""
    try:
        return fn(*args)
    except Stop:
        raise
    except Exception as exc:
        raise Stop("error", f"{what} failed at t={t:.10g}: {type(exc).__name__}: {exc}") from exc


def _non_finite_guards(ph: Phase, g: np.ndarray, t: float) -> Stop:
    """The Stop of guard values g at t that are not all finite, naming the guards."""
    bad = [s.name for s, v in zip(ph.guard_specs, g) if not np.isfinite(v)]
    return Stop("error", f"non-finite value of guard(s) {', '.join(bad)} in phase {ph.name!r} at t={t:.10g}",
                NON_FINITE)


class _Arming:
    """Zero-crossing bookkeeping of the guards of one phase run.

    ref[i] is the sign of guard i's last value outside +-tol at an accepted point (0: it has
    not left zero yet).  Guard i is live when ref[i] != 0 and its direction allows leaving
    that side; it has crossed when live and ref[i] * g[i] <= 0.
    """

    def __init__(self, specs: tuple[Guard, ...], g: np.ndarray, tol: float):
        self.dirs = np.array([s.direction for s in specs], dtype=float)
        self._tol = tol
        self.ref = np.zeros(len(specs))
        self.update(g)

    def refresh(self):
        """live from ref (after ref changed: here, or in place by the C inner loop)."""
        self.live = (self.ref != 0) & (self.dirs != self.ref)

    def update(self, g: np.ndarray):
        """Take the guard values g of an accepted point as the new references."""
        away = np.abs(g) > self._tol
        self.ref[away] = np.sign(g[away])
        self.refresh()

    def disarm(self, idx):
        """Guards idx are on zero: they must leave it before they can fire again."""
        self.ref[idx] = 0.0
        self.refresh()

    def check(self, g: np.ndarray) -> bool:
        """True if a live guard has crossed at g; otherwise update the references to g."""
        if not self.ref.size:
            return False
        rel = self.ref * g
        if rel.min() > self._tol:  # every guard clearly on its reference side
            return False
        if (self.live & (rel <= 0)).any():
            return True
        self.update(g)
        return False

    def crossed(self, g: np.ndarray) -> np.ndarray:
        """Indices of the live guards that have crossed at g."""
        return np.flatnonzero(self.live & (self.ref * g <= 0))

    def phi(self, g: np.ndarray) -> float:
        """min over live guards of ref * g: > 0 before the first crossing, <= 0 after it."""
        return float(np.min(self.ref * g, where=self.live, initial=math.inf))


class _Simulation:
    """State of one simulate() call: options, the recorded trajectory, events and counters."""

    def __init__(self, phases, reset, on_event, on_sample, *, t_end, rtol, atol, h_max, h_min, event_tol,
                 guard_tol, max_events, max_steps):
        self.phases, self.reset, self.on_event, self.on_sample = phases, reset, on_event, on_sample
        self.t_end, self.rtol, self.atol, self.h_max, self.h_min = t_end, rtol, atol, h_max, h_min
        self.event_tol, self.guard_tol = event_tol, guard_tol
        self.max_events, self.max_steps = max_events, max_steps
        self.events: list[Event] = []
        self._t: list[float] = []
        self._x: list[np.ndarray] = []  # states (rows) and blocks of them (the C loop's samples), in order
        self._segments: list[tuple[int, str]] = []  # (index of first sample, phase name)
        self.n_steps = self.n_rejected = self.n_step_calls = self.n_guard_evals = self.n_fsal_calls = 0

    def run(self, name: str, x: np.ndarray, t: float, h: float) -> Result:
        """Alternate phases and resets until t_end or a Stop."""
        self.atol_vector = np.broadcast_to(np.asarray(self.atol, dtype=float), x.shape)  # the C loop's
        self._start_phase(name, t, x)
        try:
            while True:
                t, x, h, fired, g = self._run_phase(name, x, t, h)
                if fired is None:
                    return self._result("completed", f"reached t_end={self.t_end:g}")
                name, x = self._reset(name, fired, t, x, g)
        except Stop as stop:
            return self._result(stop.status, stop.reason, stop.info)

    def _run_phase(self, name: str, x: np.ndarray, t: float, h: float):
        """Integrate phase `name` from (t, x) until t_end or a terminal crossing.

        Returns (t, x, h_next, fired, g): fired is the index of the terminal guard that
        crossed at (t, x), or None at t_end; g the guard values there.
        """
        ph = self.phases[name]
        if ph.loop is not None and ph.project is None:
            return self._run_phase_in_c(name, ph, x, t, h)
        step, project = ph.step, ph.project
        t_end, h_max, h_min, rtol, atol = self.t_end, self.h_max, self.h_min, self.rtol, self.atol
        record = self._record
        g = self._guards(ph, x, t, check_shape=True)
        arm = _Arming(ph.guard_specs, g, self.guard_tol)
        w1, w2 = np.empty_like(x), np.empty_like(x)
        fac_max = _FAC_MAX
        poll = INTERRUPTS.poll
        while t < t_end:
            poll(t)
            if self.max_steps is not None and self.n_steps >= self.max_steps:
                raise Stop("max_steps", f"reached max_steps={self.max_steps} at t={t:.10g} in phase {name!r}")
            h = min(h, h_max)
            last = t + h >= t_end
            if last:
                h = t_end - t
            x_new, err = _guarded(step, f"the step of phase {name!r}", t, x, t, h)
            self.n_step_calls += 1
            norm = _error_norm(err, x, x_new, atol, rtol, w1, w2)
            if not (math.isfinite(norm) and math.isfinite(x_new.dot(x_new))):  # one call; flags |x| > 1e154 too
                raise Stop("error", f"non-finite state in phase {name!r} in the step from t={t:.10g} (h={h:.3g})",
                           NON_FINITE)
            fac = _SAFETY * max(norm, 1e-10) ** _ERR_EXPONENT  # the floor avoids 0 ** -0.2; fac is capped at 5
            if norm > 1.0:
                self.n_rejected += 1
                h *= max(_FAC_MIN, fac)
                fac_max = 1.0
                if h < h_min:
                    raise Stop("error", f"step size {h:.3g} below h_min={h_min:g} in phase {name!r} "
                                        f"at t={t:.10g}")
                continue
            self.n_steps += 1
            h_next = h * min(fac_max, max(_FAC_MIN, fac))
            fac_max = _FAC_MAX
            t_new = t_end if last else t + h
            if project is not None:
                x_new = _guarded(project, f"the projection of phase {name!r}", t_new, x_new, t_new)
            g_new = self._guards(ph, x_new, t_new)
            if arm.check(g_new):
                tau, x_new, g_new = self._locate(ph, arm, x, t, g, h, x_new, g_new)
                if tau < h:
                    t_new = t + tau
                record(name, t_new, x_new)
                fired = self._crossings(ph, arm, t_new, x_new, g_new)
                if fired is not None:
                    return t_new, x_new, h_next, fired, g_new
            else:
                record(name, t_new, x_new)
            t, x, g, h = t_new, x_new, g_new, h_next
        return t, x, h, None, g

    def _run_phase_in_c(self, name: str, ph: Phase, x: np.ndarray, t: float, h: float):
        """_run_phase with the accepted steps taken by ph.loop in C (the same to the tolerance) and their
        crossings located there (the same as _locate to the last bit)."""
        g = self._guards(ph, x, t, check_shape=True)
        arm = _Arming(ph.guard_specs, g, self.guard_tol)
        fac_max = _FAC_MAX
        while True:
            INTERRUPTS.poll(t)
            code, st, ts, xs = ph.loop.advance(
                x, t, h, fac_max, g, arm.ref, arm.dirs, t_end=self.t_end, h_max=self.h_max, h_min=self.h_min, rtol=self.rtol,
                atol=self.atol_vector, guard_tol=self.guard_tol,
                max_steps=_C_CHUNK if self.max_steps is None else min(_C_CHUNK, self.max_steps - self.n_steps))
            self.n_steps += st.n_steps
            self.n_rejected += st.n_rejected
            self.n_step_calls += st.n_step_calls
            self.n_fsal_calls += st.n_fsal_calls
            self.n_guard_evals += st.n_guard_evals
            if self.on_sample is None:
                self._t.extend(ts.tolist())
                self._x.append(xs)
            else:
                for t_k, x_k in zip(ts, xs):
                    self._record(name, float(t_k), x_k)
            t, h, fac_max = st.t, st.h, st.fac_max
            arm.refresh()
            if code == "crossed":
                code, st = ph.loop.locate(self.event_tol)
                self.n_step_calls += st.n_step_calls
                self.n_guard_evals += st.n_guard_evals
                t = st.t
                if code == "guard_nonfinite":
                    raise _non_finite_guards(ph, ph.loop.g, t)
            x, g = ph.loop.x.copy(), ph.loop.g.copy()
            if code == "located":
                self._record(name, t, x)
                fired = self._crossings(ph, arm, t, x, g)
                if fired is not None:
                    return t, x, h, fired, g
                continue
            if code == "done":
                return t, x, h, None, g
            if code == "full":
                continue
            if code == "max_steps":
                if self.max_steps is None or self.n_steps < self.max_steps:  # a chunk ended: poll, go on
                    continue
                raise Stop("max_steps", f"reached max_steps={self.max_steps} at t={t:.10g} in phase {name!r}")
            if code == "too_small":
                raise Stop("error", f"step size {h:.3g} below h_min={self.h_min:g} in phase {name!r} at t={t:.10g}")
            if code in ("step_failed", "guards_failed"):
                what = "step" if code == "step_failed" else "guards"
                raise Stop("error", f"the compiled {what} of phase {name!r} failed at t={t:.10g}")
            what = "guard value" if code == "guard_nonfinite" else "state"
            raise Stop("error", f"non-finite {what} in phase {name!r} in the step from t={t:.10g} (h={h:.3g})",
                       NON_FINITE)

    def _guards(self, ph: Phase, x: np.ndarray, t: float, check_shape: bool = False) -> np.ndarray:
        """Guard values at (t, x); Stop("error") if one is not finite."""
        g = _guarded(ph.guards, f"the guards of phase {ph.name!r}", t, x, t)
        self.n_guard_evals += 1
        if check_shape and (not isinstance(g, np.ndarray) or g.shape != (len(ph.guard_specs),)):
            raise ValueError(f"phase {ph.name!r}: guards must return a 1-D numpy array of {len(ph.guard_specs)} "
                             f"values (one per guard spec), got {g!r}")
        if not math.isfinite(g.dot(g)):
            raise _non_finite_guards(ph, g, t)
        return g

    def _locate(self, ph: Phase, arm: _Arming, x, t, g0, h, x_h, g_h):
        """Crossing time tau in (0, h] of the live guards in the step from (t, x), within event_tol.

        Illinois (modified regula falsi) on phi(tau) = arm.phi(guards(x(tau))), x(tau) =
        step(x, t, tau) projected, bracketed by phi(0) > 0 >= phi(h); its root is the earliest
        crossing when each guard crosses at most once in the step.  Trial points stay
        event_tol/2 inside the bracket, and a bisection is taken whenever two iterations
        narrowed it by less than 10%.  Returns the crossed end of the final bracket, (tau, x(tau), g).
        """
        tol = self.event_tol
        a, fa = 0.0, arm.phi(g0)
        b, fb, xb, gb = h, arm.phi(g_h), x_h, g_h
        side, widths = 0, (math.inf, math.inf)  # side: which end moved last; widths: the last two
        while b - a > tol:
            width = b - a
            if width > 0.9 * widths[0]:
                m = 0.5 * (a + b)
            else:
                m = min(max(b - fb * width / (fb - fa), a + 0.5 * tol), b - 0.5 * tol)
            widths = (widths[1], width)
            xm = _guarded(ph.step, f"the step of phase {ph.name!r}", t, x, t, m)[0]
            self.n_step_calls += 1
            if ph.project is not None:
                xm = _guarded(ph.project, f"the projection of phase {ph.name!r}", t + m, xm, t + m)
            gm = self._guards(ph, xm, t + m)
            fm = arm.phi(gm)
            if fm <= 0:
                b, fb, xb, gb = m, fm, xm, gm
                if side == 1:
                    fa *= 0.5
                side = 1
            else:
                a, fa = m, fm
                if side == -1:
                    fb *= 0.5
                side = -1
        return b, xb, gb

    def _crossings(self, ph: Phase, arm: _Arming, t, x, g) -> int | None:
        """Record the non-terminal guards crossed at (t, x); return the first terminal one, if any.

        Guards crossing within the same event_tol are simultaneous: all non-terminal ones are
        recorded (in guard order) and the first terminal one ends the phase.
        """
        crossed = arm.crossed(g)
        for i in crossed:
            spec = ph.guard_specs[i]
            if not spec.terminal:
                self._event(Event(t, spec.name, ph.name, ph.name, x, x, float(g[i]), {}))
        terminal = [i for i in crossed if ph.guard_specs[i].terminal]
        if terminal:
            return int(terminal[0])
        arm.update(g)
        arm.disarm(crossed)
        return None

    def _reset(self, name: str, fired: int, t: float, x_minus: np.ndarray, g: np.ndarray):
        """Apply the reset map of guard `fired` of phase `name`; start the next phase."""
        guard = self.phases[name].guard_specs[fired].name
        try:
            next_name, x_plus, info = _guarded(self.reset, f"the reset of guard {guard!r} of phase {name!r}", t,
                                               guard, name, t, x_minus.copy())
            x_plus = np.array(x_plus, dtype=float)
            _check_phase(self.phases, next_name, f"reset of guard {guard!r} of phase {name!r} returned")
            if x_plus.shape != x_minus.shape:
                raise ValueError(f"reset of guard {guard!r} of phase {name!r} returned a state of shape "
                                 f"{x_plus.shape}, expected {x_minus.shape}")
            if not np.isfinite(x_plus).all():
                raise Stop("error", f"non-finite state from the reset of guard {guard!r} of phase {name!r} "
                                    f"at t={t:.10g}", NON_FINITE)
        except Stop as stop:
            self.events.append(Event(t, guard, name, None, x_minus, x_minus, float(g[fired]), stop.info))
            raise
        self._start_phase(next_name, t, x_plus)
        self._event(Event(t, guard, name, next_name, x_minus, x_plus, float(g[fired]), dict(info or {})))
        return next_name, x_plus

    def _event(self, event: Event):
        """Record an event, tell on_event, and enforce max_events."""
        self.events.append(event)
        if self.on_event is not None:
            _guarded(self.on_event, f"on_event after {event.name!r}", event.t, event)
        if self.max_events is not None and len(self.events) >= self.max_events:
            raise Stop("max_events", f"reached max_events={self.max_events} at t={event.t:.10g}")

    def _record(self, name: str, t: float, x: np.ndarray) -> None:
        self._t.append(t)
        self._x.append(x)
        if self.on_sample is not None:
            _guarded(self.on_sample, "on_sample", t, name, t, x)

    def _start_phase(self, name: str, t: float, x: np.ndarray):
        self._segments.append((len(self._t), name))
        self._record(name, t, x)

    def _result(self, status: str, reason: str, info: dict | None = None) -> Result:
        starts, names = zip(*self._segments)
        phase = np.repeat(np.array(names), np.diff([*starts, len(self._t)]))
        stats = {"n_steps": self.n_steps, "n_rejected": self.n_rejected,
                 "n_step_calls": self.n_step_calls, "n_guard_evals": self.n_guard_evals,
                 # right-hand side evaluations: every stage of a step, less the first of a step given it
                 "n_rhs_evals": STAGES * self.n_step_calls - self.n_fsal_calls}
        return Result(np.array(self._t), np.vstack(self._x), phase, self.events, status, reason,
                      dict(info or {}), stats, list(self._segments))
