"""braun7 walking: the hybrid system of one model for all phases, on the shared engine.

A *mode* is (active items, leg states, push stage, slope stage; under the feasible reading
also the watched items).  Each mode is one engine Phase whose step is one compiled DOPRI5
step of the closed loop (eqs. 4, 7, 8 with the mode's row mask and controller vector; under
the feasible reading the QP torques of feasible.c) and whose guards are compiled too: an
inactive item's gap, an active item's force (release), the fall conditions and the push's
start and end.  A mode calls the functions specialized to its row mask when there are
some and the controller's model is the plant's (system.specialization), else the masked ones.
Modes are made on first use.  A reset applies the impact map and the contact logic of
bipedsim/braun/system.py, then the per-leg state machine of Fig. 3:

    state 1 (stance, from heel strike) -> 2 at heel-off (the heel releases)
    -> 3 at toe-off (the foot leaves the ground entirely) -> 4 at full knee extension
    (the knee stop engages) -> 1 at heel strike (from 3 or 4).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import numpy as np

from .. import batch
from ..backend import CompiledFunction
from ..hybrid import Guard, Phase, Stop, dopri5_step
from ..hybrid_system import Reset
from ..hybrid_walker import HybridWalker
from ..model import load_model
from ..settings import ChangeSchedule
from ..steploop import StepLoop
from ..walking import StepRecord, WalkResult, check_run_length, integrator_limit
from .cases import CHANGEABLE, PAPER_SPEED, SETTINGS
from .system import C_INDEX, GUARD_NAMES, GUARD_OPTIONS, ITEM_ROW, ITEMS, SIDES, BraunSystem, row_mask, specialization

GUARD_SPECS = tuple(Guard(name, +1 if name.startswith("push") else -1) for name in GUARD_NAMES)
STALL_DEADLINE = GUARD_OPTIONS.index("stall_deadline")
COORDS = ("x", "y", "theta", "theta1", "theta2", "theta3", "theta4", "theta5", "theta6")
SEGMENT_MASSES = ("upper_body_mass", "thigh_mass", "shank_mass", "foot_mass")
SEGMENT_INERTIAS = ("upper_body_inertia", "thigh_inertia", "shank_inertia", "foot_inertia")
SEGMENT_LENGTHS = ("upper_body_length", "upper_body_com", "thigh_length", "thigh_com", "shank_length", "shank_com",
                   "foot_toe", "foot_heel", "ankle_height", "foot_com_along", "foot_com_normal")


@dataclass(frozen=True)
class Mode:
    items: frozenset
    states: tuple[int, int]  # right, left
    push: int  # 0 before, 1 during, 2 after the push
    slope: int = 0  # slope stage (slope_start > 0: 0 flat, then one more share per heel strike)
    # feasible reading: inactive items resting on their constraint at the mode's start (they may not sink)
    watch: frozenset = frozenset()
    stage: int = 0  # controller stage: the settings after the run's first `stage` change times (--at)

    @property
    def name(self) -> str:
        bits = "".join("1" if k in self.items else "0" for k in ITEMS)
        watch = "".join("1" if k in self.watch else "0" for k in ITEMS)
        return (f"c{bits}-R{self.states[0]}L{self.states[1]}-p{self.push}" + (f"-s{self.slope}" if self.slope else "")
                + (f"-w{watch}" if self.watch else "") + (f"-g{self.stage}" if self.stage else ""))

    def state(self, side: str) -> int:
        return self.states[SIDES.index(side)]


def leg_transition(state: int, side: str, before, after, strike_from=(3, 4)) -> int:
    """Fig. 3 for one leg from the change of its items (before -> after).

    strike_from: the states a heel strike returns to state 1 from (Fig. 3: 3 and 4; the
    reading heel_strike_from=2 also counts a heel re-touch in state 2)."""
    toe, heel, knee = f"{side}_toe", f"{side}_heel", f"{side}_knee"
    if heel in after and heel not in before and state in strike_from:
        return 1  # heel strike
    if state == 1 and heel not in after and heel in before:
        state = 2  # heel-off
    if state in (1, 2) and toe not in after and heel not in after and (toe in before or heel in before):
        state = 3  # toe-off
    if state == 3 and knee in after and knee not in before:
        state = 4  # full knee extension
    return state


def transition(states, before, after, strike_from=(3, 4)) -> tuple[int, int]:
    return tuple(leg_transition(s, side, before, after, strike_from) for s, side in zip(states, SIDES))


def model_parameters(settings: dict, model_params: dict) -> dict:
    """--set model parameters, then mass_scale, length_scale and slope_deg applied."""
    base = load_model("braun7")
    values = dict(base.params) | dict(model_params)
    if settings["foot_com_reading"] == "centroid":
        # the centroid of the foot's triangle heel-toe-ankle, from the ankle (docs/modelling.md),
        # of the foot geometry in use; an explicit foot_com_along / foot_com_normal wins
        centroid = {"foot_com_along": (values["foot_toe"] - values["foot_heel"]) / 3.0,
                    "foot_com_normal": -2.0 * values["ankle_height"] / 3.0}
        values |= {k: v for k, v in centroid.items() if k not in model_params}
    values = scaled(values, float(settings["mass_scale"]), float(settings["length_scale"]))
    values["slope_deg"] = float(settings["slope_deg"])
    return values


def scaled(values: dict, mass_scale: float, length_scale: float) -> dict:
    """Model parameters with every segment mass and length scaled (inertia by m l^2)."""
    values = dict(values)
    for k in SEGMENT_MASSES:
        values[k] *= mass_scale
    for k in SEGMENT_LENGTHS:
        values[k] *= length_scale
    for k in SEGMENT_INERTIAS:
        values[k] *= mass_scale * length_scale**2  # I = m r^2, r proportional to length
    return values


def controller_parameters(settings: dict, plant: dict) -> dict:
    """The controller's model (the paper's "variation with respect to model parameters, M and A"):
    the plant's parameters with masses and lengths scaled by controller_mass_scale and
    controller_length_scale (1: the controller knows the plant)."""
    return scaled(plant, float(settings["controller_mass_scale"]), float(settings["controller_length_scale"]))


def initial_state(system: BraunSystem, settings: dict) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The printed q(0), made constraint-consistent (docs/modelling.md).

    On a slope the printed posture is taken relative to the ground (the robot starts
    tilted by the slope against gravity; turning the posture upright instead puts the rear
    foot into a -5 deg slope).  Then the smallest change of
    (y, theta1..theta6) (Euclidean, metres and radians; x and the upper-body angle are
    kept) that puts the declared contact points on the ground and keeps straight knees
    at their stop, by Gauss-Newton minimum-norm steps to 1e-13.
    """
    q_printed = np.array([float(settings[f"init_{k}"]) for k in COORDS])
    q = q_printed.copy()
    declared = {"right_flat": ["right_toe", "right_heel"], "both_flat": ["right_toe", "right_heel", "left_toe",
                                                                          "left_heel"],
                "right_heel+left_toe": ["right_heel", "left_toe"],
                "right_flat+left_toe": ["right_toe", "right_heel", "left_toe"]}[settings["init_contacts"]]
    rows0, _, _ = system.rows(q, np.zeros(9))
    knees = [k for k in ("right_knee", "left_knee") if abs(rows0[ITEM_ROW[k]]) < 1e-3]
    eq_items = declared + knees
    free = [1, 3, 4, 5, 6, 7, 8]
    for _ in range(50):
        rows, _, A = system.rows(q, np.zeros(9))
        r = np.array([rows[ITEM_ROW[k]] for k in eq_items])
        if np.abs(r).max() < 1e-13:
            break
        J = np.array([A[ITEM_ROW[k], free] for k in eq_items])
        q[free] -= np.linalg.lstsq(J, r, rcond=None)[0]
    else:
        raise ValueError(f"initial state: cannot put {eq_items} on their constraints from q(0) = {q_printed}")
    rows, _, _ = system.rows(q, np.zeros(9))
    for k in ITEMS:
        if k not in eq_items and rows[ITEM_ROW[k]] < -1e-9:
            raise ValueError(f"initial state: {k} penetrates ({rows[ITEM_ROW[k]]:.3g}) after the correction "
                             f"onto {settings['init_contacts']}; choose another init_contacts")
    return q_printed, q, eq_items


class _Modes(Mapping):
    """Engine phases made on first use, one per registered mode."""

    def __init__(self, make: Callable[[str], Phase], known: dict):
        self._make, self._known, self._phases = make, known, {}

    def __getitem__(self, name):
        if name not in self._phases:
            self._phases[name] = self._make(name)
        return self._phases[name]

    def __contains__(self, name):
        return name in self._known

    def __iter__(self):
        return iter(self._phases)

    def __len__(self):
        return len(self._phases)


class ModeLoop:
    """The C inner loop (bipedsim.steploop) for one contact mode: the step functions are
    shared by the modes of one specialization, so the mode's inputs (p, c, m, o) are set before
    each call (`select()`, when given, points feasible.c at the mode's functions; located: the
    locator's own functions, as (function, first input, values))."""

    def __init__(self, loop: StepLoop, functions, inputs, located=(), select: Callable[[], None] | None = None):
        self.loop, self.functions, self.inputs, self.located, self.select = loop, functions, inputs, located, select

    def advance(self, *args, **kwargs):
        if self.select is not None:
            self.select()
        for f in self.functions:
            for k, value in enumerate(self.inputs, start=3):
                f.inputs[k][:] = value
        return self.loop.advance(*args, **kwargs)

    def locate(self, event_tol: float):
        for f, first, values in self.located:
            for k, value in enumerate(values, start=first):
                f.inputs[k][:] = value
        return self.loop.locate(event_tol)

    def __getattr__(self, name):  # the loop's state buffers: x, g, x_prev, g_prev
        return getattr(self.loop, name)


class BraunWalk(HybridWalker):
    """One run: the model, its system, its modes and their contact logic and state machine (the
    hooks of the generic walker: its declared walking is one phase family, the modes)."""

    def __init__(self, settings: dict, model_params: dict, in_c: bool = True, case: str = ""):
        self.settings = settings
        self.in_c = in_c  # False: every step in Python (the reference for the C paths)
        self.params = model_parameters(settings, model_params)
        super().__init__(case, settings, load_model("braun7", **self.params))  # its workspace: this run's buffers
        self.controller_params = controller_parameters(settings, self.params)
        self.system = BraunSystem(self.model, settings,
                                  [self.controller_params[k] for k in self.model.parameter_info])
        self.n = self.model.n
        t_on = float(settings["push_start"])
        self.push_window = (t_on, t_on + float(settings["push_duration"]))
        self.push_force = float(settings["push_force"])
        self.alpha = math.radians(float(settings["slope_deg"]))  # the final slope
        # slope_start > 0: flat until the first heel strike after slope_start, then the slope
        # grows by 1/slope_steps of its value at each heel strike (stage k of slope_steps)
        self.slope_start = float(settings["slope_start"])
        self.slope_steps = int(settings["slope_steps"]) if self.slope_start > 0 else 0
        self.slope_index = list(self.model.parameter_info).index("slope_deg")
        self.modes: dict[str, Mode] = {}
        self.transitions: list[dict] = []
        self.strike_from = (2, 3, 4) if settings["heel_strike_from"] == "2" else (3, 4)
        self._loops: dict[str, StepLoop] = {}  # the C inner loop of each specialization (its suffix), shared by its modes
        self._feasible_steps = None  # the feasible reading's C step (feasible_loop.FeasibleSteps) and its loops
        self._feasible_loops: dict[str, StepLoop] = {}  # by specialization, as _loops
        self._outputs: dict = {}  # the feasible reading's outputs by (mode, state) the live step table asked for
        self.heel_strikes: list[float] = []  # times of the heel strikes so far (one per step)
        self.stall_time = float(settings["stall_time"])
        self.stall_deadline = self.stall_time  # the "stalled" guard fires at this time
        self.options: list[np.ndarray] = []  # every mode's guard options (the phases keep them)
        # the controller's settings of each stage; a change (--at) at a heel strike starts a new stage
        self.stages: list[dict] = [settings]
        self.schedule = ChangeSchedule((), SETTINGS, CHANGEABLE)

    def heel_strike(self, t: float) -> None:
        """Record a step; the stall deadline moves to stall_time after it, in every mode."""
        self.heel_strikes.append(t)
        self.stall_deadline = t + self.stall_time
        for o in self.options:
            o[STALL_DEADLINE] = self.stall_deadline

    def transition(self, states, before, after) -> tuple[int, int]:
        return transition(states, before, after, self.strike_from)

    # --- modes ------------------------------------------------------------------------
    def slope_of(self, mode: Mode) -> float:
        """The ground slope (rad) in a mode: the final one, or its stage's share."""
        if not self.slope_steps:
            return self.alpha
        return self.alpha * min(mode.slope, self.slope_steps) / self.slope_steps

    def p_of(self, mode: Mode) -> np.ndarray:
        p = np.array(self.model.p)
        p[self.slope_index] = math.degrees(self.slope_of(mode))
        return p

    def control_vector(self, mode: Mode) -> np.ndarray:
        c = self.system.control_vector(mode.states, self.push_force if mode.push == 1 else 0.0,
                                       self.stages[mode.stage])
        # inertial-frame springs (upper body, thighs) in the ground-aligned frame; a hip spring
        # in the upper body's frame (hip_rel = 1) is on a joint angle and does not turn
        alpha = self.slope_of(mode)
        c[C_INDEX["model_slope_deg"]] = math.degrees(alpha)  # the controller's model knows the ground
        c[C_INDEX["theta_b"]] -= alpha
        for side in SIDES:
            c[C_INDEX[f"{side}_theta_l"]] -= alpha * (1.0 - c[C_INDEX[f"{side}_hip_rel"]])
        return c

    def register(self, mode: Mode) -> str:
        self.modes[mode.name] = mode
        return mode.name

    def phase(self, name: str) -> Phase:
        mode = self.modes[name]
        p, c, m = self.p_of(mode), self.control_vector(mode), row_mask(mode.items)
        suffix = specialization(m, p, c)
        f_step, f_guard = self.workspace.functions["gauss_step" + suffix], self.workspace.functions["gauss_guards" + suffix]
        lock = self.system.locked(mode.states)
        big = 1e9
        window = {0: self.push_window, 1: (-big, self.push_window[1]), 2: (-big, -big)}[mode.push]
        if self.push_force == 0.0:
            window = (big, big)
        options = {"use_desired": self.system.use_desired, "y_fall": float(self.settings["y_fall"]),
                   "push_start": window[0], "push_end": window[1],
                   "gap_allowance": float(self.settings["gap_allowance"]), "stall_deadline": self.stall_deadline}
        for k in ITEMS:
            options[f"release_{k}"] = 0.0 if k in lock else 1.0
            options[f"threshold_{k}"] = self.system.threshold[k]
        o = np.array([options[name] for name in GUARD_OPTIONS])
        self.options.append(o)  # its stall deadline moves with every heel strike

        def guards(x, t):
            return f_guard(x, t, p, c, m, o)[0][:, 0].copy()

        if self.system.feasible:
            return self._feasible_phase(name, mode, (p, c, m, o), guards, suffix)

        def step(x, t, h):
            x_new, err = f_step(x, t, h, p, c, m)
            return x_new[:, 0].copy(), err[:, 0].copy()

        return Phase(name, step, guards, GUARD_SPECS, loop=self._mode_loop((p, c, m, o), suffix, f_step, f_guard))

    def outputs(self, name: str, x: np.ndarray, remember: bool = False) -> dict:
        """What a run reports at the states x (one per row) of the mode `name`, one row each: the
        reading's torques u (and eq. (7)'s, u_eq7), the real lambda, lambda_d, q_dd and whether the
        feasible QP holds a bound; eq. (7)'s in one compiled call over the rows (bipedsim.batch).

        Under the feasible reading the torques come from feasible.c when it is built (the numpy QP,
        sample by sample, is the reference).  The QP's warm start carries from one call to the
        next: remember=True (the live step table) keeps these states' numbers, and a state asked
        again (by the summary) gets the numbers it got first."""
        mode, n = self.modes[name], self.n
        self.system.p = p = self.p_of(mode)
        c, m = self.control_vector(mode), row_mask(mode.items)
        suffix = specialization(m, p, c)
        x = np.asarray(x, dtype=float).reshape(-1, 2 * n)
        if self.system.feasible and self._feasible_steps is None:
            rows = [self.system.dynamics(xi[:n], xi[n:], c, mode.items, mode.watch, feasible=True) for xi in x]
            out = {k: np.array([d[k] for d in rows]).reshape(len(x), -1) for k in ("u", "u_eq7", "lam", "lam_d", "qdd")}
            return out | {"qp_binding": np.array([bool(d["qp"].active) for d in rows], dtype=bool)}
        f = self.system.f["gauss_dynamics" + suffix]
        f.inputs[2][:], f.inputs[3][:], f.inputs[4][:] = p, c, m
        qdd, u, lam, lam_d = batch.evaluate(f, {0: x[:, :n], 1: x[:, n:]}, (0, 1, 2, 4))
        out = {"u": u, "u_eq7": u, "lam": lam, "lam_d": lam_d, "qdd": qdd, "qp_binding": np.zeros(len(x), dtype=bool)}
        if self._feasible_steps is not None:
            out |= self._feasible_outputs(mode, x, p, c, m, remember, suffix)
        return out

    def _feasible_outputs(self, mode: Mode, x: np.ndarray, p, c, m, remember: bool, suffix: str) -> dict:
        """feasible.c's u, lambda, q_dd and bound flag at the rows x of a mode, in one call over
        the states not asked before (in order); remember: keep them for a later call."""
        steps, n = self._feasible_steps, self.n
        steps.use(suffix)
        f = steps.sample
        f.inputs[0][:], f.inputs[1][:], f.inputs[2][:] = p, c, m
        f.inputs[3][:] = steps.spec(mode.items, mode.watch)
        if not (remember or self._outputs):  # no state asked before
            xdot, u, lam, held = batch.evaluate(f, {4: x}, range(4))
            return {"u": u, "lam": lam, "qdd": xdot[:, n:], "qp_binding": held[:, 0] > 0}
        keys = [(mode, xi.tobytes()) for xi in x]
        new = sorted({k: i for i, k in reversed(list(enumerate(keys))) if k not in self._outputs}.values())
        fresh = {}  # asked now; kept for a later call only when `remember`
        if new:
            xdot, u, lam, held = batch.evaluate(f, {4: x[new]}, range(4))
            for j, i in enumerate(new):
                fresh[keys[i]] = (u[j], lam[j], xdot[j, n:], held[j, 0] > 0)
            if remember:
                self._outputs.update(fresh)
        rows = [self._outputs[k] if k in self._outputs else fresh[k] for k in keys]
        return {"u": np.array([r[0] for r in rows]).reshape(len(x), -1),
                "lam": np.array([r[1] for r in rows]).reshape(len(x), -1),
                "qdd": np.array([r[2] for r in rows]).reshape(len(x), -1),
                "qp_binding": np.array([r[3] for r in rows], dtype=bool)}

    def _feasible_phase(self, name: str, mode: Mode, inputs, guards, suffix: str) -> Phase:
        """A mode under the feasible reading: its steps in C (feasible.c, on the functions named with
        `suffix`) on the C inner loop, or, without a compiler (or in_c=False), numpy stages of
        BraunSystem.feasible_motion (the reference)."""
        loop = self._feasible_mode_loop(mode, inputs, suffix)
        if loop is None:
            n, system, (p, c, _, _) = self.n, self.system, inputs

            def rhs(t, x):
                motion = system.feasible_motion(x[:n], x[n:], p, c, mode.items, mode.watch)
                return np.concatenate([x[n:], motion["qdd"]])

            return Phase(name, dopri5_step(rhs), guards, GUARD_SPECS)
        steps, loop_inputs = self._feasible_steps, loop.inputs

        def step(x, t, h):  # one step from Python: for locating events
            steps.use(suffix)
            return steps.step_once(x, t, h, loop_inputs)

        return Phase(name, step, guards, GUARD_SPECS, loop=loop)

    def _feasible_mode_loop(self, mode: Mode, inputs, suffix: str) -> "ModeLoop | None":
        """The C inner loop on the feasible reading's C step, when the model is compiled: one feasible.c
        context and QP warm start for every mode (`use` points it at the mode's functions), one loop per
        specialization, its crossings located on that step and the specialization's compiled guards."""
        affine, guards = self.workspace.functions["gauss_affine" + suffix], self.workspace.functions["gauss_guards" + suffix]
        if not self.in_c or not all(isinstance(f, CompiledFunction) for f in (affine, guards)):
            return None
        if self._feasible_steps is None:
            from .feasible_loop import FeasibleSteps

            self._feasible_steps = FeasibleSteps(self.workspace, self.system.watch_omega, self.system.friction_limit)
        steps = self._feasible_steps
        if suffix not in self._feasible_loops:
            self._feasible_loops[suffix] = StepLoop(steps.step, steps.fsal, guards, margin=np.zeros(len(GUARD_SPECS)))
        return ModeLoop(self._feasible_loops[suffix], (steps.step, steps.fsal),
                        (*inputs, steps.spec(mode.items, mode.watch)), ((guards, 2, inputs),), lambda: steps.use(suffix))

    def _mode_loop(self, inputs, suffix: str, step, guards) -> "ModeLoop | None":
        """The engine's C inner loop for a mode on the step functions named with `suffix`, when the model
        is compiled; its crossings located on the mode's compiled step and guards (step(x, t, h, p, c, m),
        guards(x, t, p, c, m, o), named with the same suffix)."""
        fns = (self.workspace.functions["gauss_loop_step" + suffix],
               self.workspace.functions["gauss_loop_step_fsal" + suffix])
        if not self.in_c or not all(isinstance(f, CompiledFunction) for f in (*fns, step, guards)):
            return None
        if suffix not in self._loops:  # shared by the specialization's modes: each steps, and locates, on its functions
            self._loops[suffix] = StepLoop(*fns, guards, margin=np.zeros(len(GUARD_SPECS)), locate_step=step)
        return ModeLoop(self._loops[suffix], fns, inputs, ((step, 3, inputs[:3]), (guards, 2, inputs)))

    # --- events -----------------------------------------------------------------------
    def settle(self, q, qd, mode: Mode, items, t: float, cause: str) -> Mode:
        """The consistent set and the leg states after a change to `items`."""
        states = self.transition(mode.states, mode.items, items)

        def states_for(sub):
            return self.transition(states, items, sub)

        def control(sub):
            st = states_for(sub)
            return self.control_vector(Mode(frozenset(sub), st, mode.push, mode.slope, stage=mode.stage))

        released = [cause] if cause in mode.items and cause not in items else []
        chosen, viol = self.system.active_set(q, qd, frozenset(items), states_for, control, released)
        watch = frozenset()
        if self.system.feasible:
            watch = frozenset(self.system.resting(q, qd)) - chosen
        new = Mode(frozenset(chosen), self.transition(states, items, chosen), mode.push, mode.slope, watch,
                   mode.stage)
        self.transitions.append({"t": t, "cause": cause, "from": mode.name, "to": new.name,
                                 "violation": float(viol)})
        return new

    def declared_phase(self, phase: str) -> str:
        return "mode"  # every engine phase is a mode of the declared family

    def step_number(self) -> int:
        return len(self.heel_strikes) + 1  # step 1 runs from t = 0 to the first heel strike

    def apply_reset(self, reset: Reset, guard: str, phase: str, t: float, x: np.ndarray):
        """The declared `push` (the push's stage) and `contact` resets: an inactive item's impact or an
        active one's release, then the consistent set and the legs' states (settle, Fig. 3)."""
        mode = self.modes[phase]
        self.system.p = self.p_of(mode)
        n = self.n
        q, qd = x[:n], x[n:].copy()
        info: dict = {}
        if reset.name == "push":
            mode = Mode(mode.items, mode.states, 1 if guard == "push_on" else 2, mode.slope, stage=mode.stage)
            items = mode.items
        elif guard in mode.items:  # release
            items = mode.items - {guard}
            info["release"] = guard
        else:  # impact
            states_after = self.transition(mode.states, mode.items, mode.items | {guard})
            strike = any(a == 1 and b != 1 for a, b in zip(states_after, mode.states))
            if strike and self.slope_steps and t >= self.slope_start and mode.slope < self.slope_steps:
                mode = replace(mode, slope=mode.slope + 1)  # the slope grows
            if strike:
                mode = self.apply_changes(mode, t)
            lock = self.system.locked(states_after)
            qd, items, imp = self.system.impact(q, qd, mode.items, [guard], lock)
            info.update(imp)
            info["impact"] = guard
            self.system.p = self.p_of(mode)
        new = self.settle(q, qd, mode, items, t, guard)
        info["items"] = sorted(new.items)
        info["states"] = new.states
        info["heel_strike"] = [side for side in SIDES if new.state(side) == 1 and mode.state(side) != 1]
        return self.register(new), np.concatenate([q, qd]), info

    def step_count(self) -> int:
        return len(self.heel_strikes)

    def apply_changes(self, mode: Mode, t: float) -> Mode:
        """At a heel strike (a step start): the changes due (--at) start a new controller stage."""
        due = self.schedule.due(t, self.step_count() + 2)  # the step this heel strike starts (from 1)
        if not due:
            return mode
        self.stages.append(self.stages[mode.stage] | due)
        return replace(mode, stage=len(self.stages) - 1)


def run(case: str, settings: dict, model_params: dict, *, steps: int | None = None, duration: float | None = None,
        on_step: Callable[[StepRecord], None] | None = None, start: dict | None = None,
        in_c: bool = True, changes=(), raw: bool = False) -> WalkResult:
    """Simulate braun7 walking: the case's settings (resolved), physical parameters by name.

    start: {"x": state, "states": (right, left)} to start from a state of a walk (a heel
    strike of another run, say) instead of the case's q(0) at rest; its contacts are the
    items touching there.  in_c=False runs every step in Python (the reference the C inner
    loop and the feasible reading's C step are tested against).  changes: [(TIME, NAME, VALUE)] of
    CHANGEABLE settings, each applied at the first heel strike at or after TIME (at TIME 0: from
    the start, step 1).  raw=True returns the engine's bipedsim.hybrid.Result alone, without the
    analysis (for the stride map's many short walks, stride.py)."""
    t_setup = time.perf_counter()
    check_run_length(steps, duration)
    schedule = ChangeSchedule(changes, SETTINGS, CHANGEABLE)
    t_end = float(duration) if duration is not None else (1e6 if steps is not None else 10.0)
    source = {"from": "rest"}
    if start is None and settings["init_from"] == "cycle":  # the fixed point of `cycle` (stride.py)
        from .stride import start_on_cycle

        start, source = start_on_cycle(case, settings, model_params)
    elif start is not None:
        source = {"from": "given state"}
    walk = BraunWalk(settings, model_params, in_c, case)
    walk.schedule = schedule
    walk.stages[0] = settings | schedule.due(0.0, 1)  # changes at TIME 0 act from the start (step 1)
    system = walk.system
    system.p = walk.p_of(Mode(frozenset(), (1, 1), 0))  # the ground at the start (flat before a slope change)
    if start is None:
        q_printed, q0, eq_items = initial_state(system, settings)
        qd0 = np.zeros(walk.n)
        states0 = (int(settings["init_state_right"]), int(settings["init_state_left"]))
    else:
        x_start = np.asarray(start["x"], dtype=float)
        if x_start.shape != (2 * walk.n,) or not np.isfinite(x_start).all():
            raise ValueError(f"start['x'] must be {2 * walk.n} finite numbers (q, q_dot), got {start['x']!r}")
        q0, qd0 = x_start[:walk.n].copy(), x_start[walk.n:].copy()
        q_printed, eq_items = q0.copy(), []
        states0 = tuple(int(k) for k in start["states"])
        if len(states0) != 2 or not set(states0) <= {1, 2, 3, 4}:
            raise ValueError(f"start['states'] must be two leg states of 1..4, got {start['states']!r}")
    push0 = 1 if (walk.push_force != 0 and walk.push_window[0] <= 0.0 < walk.push_window[1]) else 0
    touch, _, _ = system.touching(q0, qd0)
    mode0 = walk.settle(q0, qd0, Mode(frozenset(touch), states0, push0), frozenset(touch), 0.0, "start")
    mode0 = Mode(mode0.items, states0, push0, 0, mode0.watch)  # the case's states, whatever the contacts imply
    walk.transitions[-1]["to"] = mode0.name
    phases = _Modes(walk.phase, walk.modes)
    walk.register(mode0)
    heel_strikes = walk.heel_strikes
    live = None
    if on_step is not None:
        from .analysis import LiveSteps

        live = LiveSteps(walk, on_step, 0.0, "right" if states0[0] == 1 else "left")

    def on_event(ev):
        strike = None
        if ev.next_phase is not None and ev.next_phase != ev.phase:
            a, b = walk.modes[ev.phase], walk.modes[ev.next_phase]
            for side in SIDES:
                if b.state(side) == 1 and a.state(side) != 1:
                    strike = side
        if live is not None:
            live.event(ev, strike)
        if strike is not None:
            walk.heel_strike(ev.t)
            if steps is not None and len(heel_strikes) >= steps:
                raise Stop("walking", f"completed {steps} steps at t={ev.t:.3f} s")

    walk.setup_time = time.perf_counter() - t_setup
    t0 = time.perf_counter()
    res = walk.integrate(phases, mode0.name, np.concatenate([q0, qd0]), t_end,
                         integrator_limit(steps, t_end if duration is None and steps is None else duration),
                         h_max=float(settings["h_max"]), on_event=on_event,
                         on_sample=live.sample if live is not None else None)
    wall = time.perf_counter() - t0
    if raw:
        return res
    if walk._feasible_steps is not None:  # the QPs solved in C count too
        system.qp_infeasible_calls += walk._feasible_steps.infeasible_calls
        system.qp_worst_violation = max(system.qp_worst_violation, walk._feasible_steps.worst_violation)
    from .analysis import summarize

    result = summarize(walk, res, t_end, wall, q_printed, q0, eq_items, PAPER_SPEED.get(case))
    result.extra["initial_state_source"] = source
    result.extra["summary"]["initial_state_source"] = source
    result.extra["summary"]["changes"] = schedule.record()
    return result

