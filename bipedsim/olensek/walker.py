"""olensek8 walking: the hybrid system of Olensek & Matjacic (2010), section 2-3.

Phases (compiled, generated in codegen/models/olensek8_control.py):
    ss_left, ss_right   single support, stance toe fixed, eqs. (1)-(2), control (21), (26)
    ds_left, ds_right   double support after that leg's SS, both toes fixed, eqs. (7)-(8)
Events:
    toe_strike  swing toe reaches the ground -> plastic impact, eq. (6) -> DS
    take_off    rear toe's normal force reaches zero -> eq. (9) -> SS of the other leg
    any other   a fall: the run stops with the guard's name, time and step
After each step (at take-off) the push-off velocity is adapted, eqs. (30)-(31).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from .. import batch, handover
from ..contact import energy_loss, hold_points
from ..hybrid import NON_FINITE, Guard, Phase, Result, Stop, simulate
from ..backend import CompiledFunction
from ..model import load_model
from ..settings import ChangeSchedule
from ..steploop import StepLoop
from ..walking import KEPT_STATUSES, StepRecord, WalkResult, integrator_limit
from . import cases, references
from .between_step import PushOffAdaptation, gait_speed
from .cases import CHANGEABLE, SETTINGS

SIDES = ("left", "right")
TRANSITIONS = ("toe_strike", "take_off")
NORMAL_FORCES = ("stance_unloaded",)  # the stance toe's normal force in SS (the step table's min F_N)
# A fall guard fires a little past its physical limit (N for forces, m for heights, and
# the conditioning ratio), so that one that starts a phase exactly at the limit (the front
# toe's force at DS start) is armed at once and still fires as soon as it goes beyond.
FALL_MARGIN = 1e-6
FALLS = {
    "stance_unloaded": "the stance toe's normal force reached zero",
    "rolled_back": "the body fell back: the stance leg rotated backwards by roll_back",
    "front_unloaded": "the front toe's normal force reached zero in double support",
    "hip_low": "the hip fell below z_fall",
    "left_heel_strike": "the left heel (ankle) touched the ground",
    "right_heel_strike": "the right heel (ankle) touched the ground",
    "left_knee_down": "the left knee touched the ground",
    "left_knee_straight": "the left knee reached full extension (knee_min), where the leg outputs are singular",
    "right_knee_straight": "the right knee reached full extension (knee_min), where the leg outputs are singular",
    "right_knee_down": "the right knee touched the ground",
    "torso_down": "the torso touched the ground",
    "singular_decoupling": "the decoupling matrix became singular (conditioning below cond_min)",
}


def other(side: str) -> str:
    return SIDES[1 - SIDES.index(side)]


class CompiledPhase:
    """The compiled functions of one controlled phase, with its controller vector c."""

    def __init__(self, model, name: str, workspace=None):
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
        self.margin = np.array([0.0 if g in TRANSITIONS else FALL_MARGIN for g in self.guard_names])
        self.force_guards = [i for i, g in enumerate(self.guard_names) if g in NORMAL_FORCES]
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
        if self.force_guards:
            self._min_normal_force = min(self._min_normal_force, g[self.force_guards].min())
        return g + self.margin

    def reset_watch(self) -> None:
        self._min_normal_force = math.inf
        if self.loop is not None:
            self.loop.watch_min = math.inf

    @property
    def min_normal_force(self) -> float:
        """The stance toe's smallest normal force seen since reset_watch() (here or in the C loop)."""
        return min(self._min_normal_force, self.loop.watch_min if self.loop is not None else math.inf)

    def violated(self, x, t) -> list[str]:
        """The fall guards already past their limit in state x (checked at phase entry)."""
        return [g for g, v in zip(self.guard_names, self.guards(x, t)) if v < 0 and g not in TRANSITIONS]

    def closed_loop(self, x, t) -> dict:
        f = self._closed
        f.inputs[0][:] = x[: self.n]
        f.inputs[1][:] = x[self.n:]
        f.inputs[2][0] = t
        xdot, u, lam, y, dy, cond = (o[:, 0].copy() for o in f.call())
        return {"xdot": xdot, "u": u, "lam": lam, "y": y, "dy": dy, "cond": float(cond[0])}

    def closed_loop_samples(self, x: np.ndarray, t: np.ndarray) -> dict:
        """closed_loop at every row of x (times t) in one compiled call: the same keys, one row per
        sample (cond a vector)."""
        f = self._closed
        xdot, u, lam, y, dy, cond = batch.evaluate(f, {0: x[:, : self.n], 1: x[:, self.n:], 2: t}, range(6))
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
            loop = StepLoop(self._step, self._step_fsal, self.margin, self.force_guards[0] if self.force_guards else -1)
            self.loop = loop
        return Phase(self.name, self.step, self.guards, tuple(Guard(g, -1, True) for g in self.guard_names),
                     loop=loop)


def initial_state(model, s: dict) -> np.ndarray:
    """A take-off state: both toes on the ground at rest, the left (front) leg about to stand.

    The configuration follows from the hip position, the foot, torso and pelvis angles
    (knees forward); the velocity from the hip's, with both toes, both feet, the torso
    and the pelvis at rest (10 equations for the 10 rates).
    """
    s = s | cases.start(s)
    c = {k: i for i, k in enumerate(model.coordinates)}
    P = model.params
    l1, l2, l3 = P["foot_length"], P["shank_length"], P["thigh_length"]
    rear_toe = np.array([0.0, 0.0])
    front_toe = np.array([s["init_separation"], 0.0])
    hip = np.array([s["init_separation"] / 2 + s["init_hip_ahead"], s["init_hip_z"]])
    q = np.zeros(model.n)
    q[c["xH"]], q[c["zH"]] = hip
    q[c["qT"]], q[c["qP"]] = s["init_torso"], s["init_pelvis"]
    for tag, toe, foot in (("L", front_toe, s["init_front_foot"]), ("R", rear_toe, s["init_rear_foot"])):
        if not -math.pi < foot < 0:  # the toe->ankle vector must point back: toe ahead of the ankle
            raise ValueError(f"initial state: foot angle {foot:.3f} rad puts the toe behind the ankle (inverted "
                             f"foot); use a value in (-pi, 0), -pi/2 being flat")
        ankle = toe + l1 * np.array([math.sin(foot), math.cos(foot)])
        d = hip - ankle
        D = float(np.hypot(*d))
        if not abs(l2 - l3) < D < l2 + l3:
            raise ValueError(f"initial state: the {'left' if tag == 'L' else 'right'} hip-ankle distance {D:.3f} m "
                             f"is out of the leg's reach ({abs(l2 - l3):.3f}, {l2 + l3:.3f}) m")
        phi = math.atan2(d[0], d[1])
        alpha = math.acos((l2 * l2 + D * D - l3 * l3) / (2 * l2 * D))  # knee forward of the ankle-hip line
        knee = ankle + l2 * np.array([math.sin(phi + alpha), math.cos(phi + alpha)])
        q[c[f"q{tag}1"]] = foot
        q[c[f"q{tag}2"]] = phi + alpha
        q[c[f"q{tag}3"]] = math.atan2(hip[0] - knee[0], hip[1] - knee[1])
    rows = [model.point_jacobian("left_toe", q), model.point_jacobian("right_toe", q)]
    E = np.eye(model.n)
    rows += [E[[c["qL1"], c["qR1"], c["qP"], c["qT"], c["xH"], c["zH"]]]]
    A = np.vstack(rows)
    b = np.zeros(model.n)
    b[-2:] = s["init_vx"], s["init_vz"]
    qd = np.linalg.solve(A, b)
    return np.concatenate([q, qd])


class OlensekWalker:
    """One walking run of olensek8: phases, maps, between-step control and its record."""

    def __init__(self, case: str, settings: dict, model_params: dict):
        t0 = time.perf_counter()
        self.case, self.s = case, settings
        self.settings0 = settings  # the run's settings at its start (--at changes replace self.s)
        self.model = load_model("olensek8", **model_params)
        workspace = self.model.workspace()
        self.phases = {name: CompiledPhase(self.model, name, workspace) for name in self.model.phases}
        self.adaptation = PushOffAdaptation(settings["v_gait_d"], settings["kp_step"], settings["kd_step"],
                                            settings["Ldot_init"])
        self.x0 = initial_state(self.model, settings)
        self.instances: list[tuple[str, np.ndarray]] = []  # (phase, c) in order of entry
        self.steps: list[StepRecord] = []
        self.impacts: list[dict] = []
        self.strikes: list[dict] = []  # invariant state at each toe strike (periodicity)
        self.last_torques: np.ndarray | None = None  # at the latest phase end (the next one's hand-over)
        self.step_start = None
        self.on_step: Callable[[StepRecord], None] | None = None
        self.max_steps: int | None = None
        self.schedule = ChangeSchedule((), SETTINGS, CHANGEABLE)  # --at changes, applied at SS starts
        self.setup_time = time.perf_counter() - t0

    # --- phase entries ---------------------------------------------------------------
    def _enter(self, name: str, c: np.ndarray, t: float, x: np.ndarray) -> None:
        ph = self.phases[name]
        ph.set_controller(c)
        self.instances.append((name, ph.c.copy()))
        bad = ph.violated(x, t)
        if bad:
            raise Stop("fell", f"t = {t:.4f} s, step {len(self.steps) + 1} ({name} starts): "
                               + "; ".join(FALLS.get(g, g) for g in bad), {"guard": bad[0]})

    def entry_controller(self, ph: CompiledPhase, c: np.ndarray, x: np.ndarray, t: float,
                         u_previous: np.ndarray | None) -> np.ndarray:
        """The controller vector of phase `ph` entered at (x, t) after torques u_previous (None: the
        run's start): the references c with the hand-over of setting `handover`: `torques`
        continuous, `outputs` (the outputs' accelerations continue those of u_previous, the force rows
        plain: the front toe lands unloaded) or `none`."""
        if u_previous is None or self.s["handover"] == "none":
            return c
        return ph.hand_over(c, x, t, u_previous, self.s["handover"] == "torques")

    def _apply_changes(self, t: float) -> list[str]:
        """At a step start (SS start): the changes due (--at), in the settings the references read
        from here on and in the between-step adaptation (its target v_d and gains, eq. 30)."""
        due = self.schedule.due(t, len(self.steps) + 1)
        if due:
            self.s = self.s | due
            a = self.adaptation
            a.v_d, a.kp, a.kd = self.s["v_gait_d"], self.s["kp_step"], self.s["kd_step"]
        return self.schedule.at_step(len(self.steps) + 1)

    def _enter_single_support(self, stance: str, t: float, x: np.ndarray, u_previous: np.ndarray | None) -> str:
        changes = self._apply_changes(t)
        ph = self.phases[f"ss_{stance}"]
        ph.reset_watch()
        m, mdot = ph.monitors(x)
        try:
            c = references.single_support(ph.params, m, mdot, t, self.s, self.adaptation.Ldot)
        except ValueError as exc:
            raise Stop("fell", f"t = {t:.4f} s, step {len(self.steps) + 1}: {exc}") from None
        self._enter(ph.name, self.entry_controller(ph, c, x, t, u_previous), t, x)
        self.step_start = {"k": len(self.steps) + 1, "leg": stance, "t": t, "x_hip": m["x_hip"],
                           "Ldot": self.adaptation.Ldot, "changes": changes}
        return ph.name

    # --- events --------------------------------------------------------------------
    def reset(self, guard: str, phase: str, t: float, x: np.ndarray):
        stance = phase.split("_")[1]
        if phase.startswith("ss") and guard == "toe_strike":
            return self._toe_strike(stance, t, x)
        if phase.startswith("ds") and guard == "take_off":
            return self._take_off(stance, t, x)
        raise Stop("fell", f"t = {t:.4f} s, step {len(self.steps) + 1} ({phase}): {FALLS.get(guard, guard)}",
                   {"guard": guard})

    def _toe_strike(self, stance: str, t: float, x: np.ndarray):
        ss = self.phases[f"ss_{stance}"]
        m, _ = ss.monitors(x)
        k = len(self.steps) + 1
        if m["x_sw_toe"] <= m["x_st_toe"]:
            raise Stop("fell", f"t = {t:.4f} s, step {k}: the swing toe touched the ground "
                               f"{m['x_st_toe'] - m['x_sw_toe']:.3f} m behind the stance toe")
        n = self.model.n
        x_plus, impulse = hold_points(self.model, x, ("left_toe", "right_toe"))  # eq. (6); left x, z, right x, z
        side = {"left": slice(0, 2), "right": slice(2, 4)}
        self.impacts.append({
            "t": t, "k": k, "striking": other(stance), "striking_impulse": impulse[side[other(stance)]].tolist(),
            "rear_impulse": impulse[side[stance]].tolist(),
            "energy_loss": energy_loss(self.model.mass_matrix(x[:n]), x[n:], x_plus[n:]),
        })
        invariant = x.copy()
        invariant[self.model.coordinates.index("xH")] -= m["x_sw_toe"]
        self.strikes.append({"t": t, "k": k, "leg": other(stance), "state": invariant.tolist()})
        ds = self.phases[f"ds_{stance}"]
        m_ds, mdot_ds = ds.monitors(x_plus)
        self.last_torques = ss.closed_loop(x, t)["u"]  # the SS torques at the strike, for the hand-over
        c = self.entry_controller(ds, references.double_support(ds.params, m_ds, mdot_ds, t, self.s), x_plus, t,
                                  self.last_torques)
        self._enter(ds.name, c, t, x_plus)
        self.step_start.update(t_strike=t, step_length=m["x_sw_toe"] - m["x_st_toe"])
        return ds.name, x_plus, {"impulse": impulse.tolist()}

    def _take_off(self, stance: str, t: float, x: np.ndarray):
        new_stance = other(stance)  # the front leg
        x_plus, _ = hold_points(self.model, x, (f"{new_stance}_toe",))  # eq. (9)
        st = self.step_start
        ds = self.phases[f"ds_{stance}"]
        min_force = self.phases[f"ss_{stance}"].min_normal_force
        m, _ = ds.monitors(x)
        v = gait_speed(st["x_hip"], m["x_hip"], st["t"], t)  # eq. (31)
        record = StepRecord(k=st["k"], leg=stance, t_start=st["t"], t_end=t, speed=v,
                            step_length=st["step_length"], double_support=t - st["t_strike"],
                            min_normal_force=min_force, push_off_velocity=st["Ldot"],
                            extra={"changes": st["changes"]} if st["changes"] else {})
        self.steps.append(record)
        self.adaptation.step_done(v)  # eq. (30)
        self.last_torques = ds.closed_loop(x, t)["u"]  # the DS torques at take-off, for the hand-over
        if self.on_step is not None:
            self.on_step(record)
        if self.max_steps is not None and len(self.steps) >= self.max_steps:
            raise Stop("walking", f"{len(self.steps)} steps")
        return self._enter_single_support(new_stance, t, x_plus, self.last_torques), x_plus, {}

    # --- the run -----------------------------------------------------------------------
    def run(self, steps: int | None = 60, duration: float | None = None,
            on_step: Callable[[StepRecord], None] | None = None, start: np.ndarray | None = None,
            leg: str = "left", in_c: bool = True, start_torques: np.ndarray | None = None) -> WalkResult:
        """Walk from the initial state (or `start`, an SS-start state with `leg` standing; with
        `start_torques`, the torques the phase before it ended with, for the hand-over).

        in_c: accepted steps in the C inner loop (bipedsim/steploop.c) when the model is
        compiled; False keeps them in Python (the two agree to the integration tolerance).
        """
        self.on_step, self.max_steps = on_step, steps
        t_end = duration if duration is not None else 1e6
        x0 = self.x0 if start is None else np.asarray(start, dtype=float)
        t0 = time.perf_counter()
        s = self.s
        try:
            first = self._enter_single_support(leg, 0.0, x0, start_torques)
        except Stop as stop:  # the start itself is a fall: report it with the state it started from
            res = Result(np.array([0.0]), x0[None, :], np.array([f"ss_{leg}"]), [], stop.status, stop.reason,
                         entries=[(0, f"ss_{leg}")])
            self.instances = [(f"ss_{leg}", self.phases[f"ss_{leg}"].c.copy())]
        else:
            res = simulate({k: p.engine_phase(in_c) for k, p in self.phases.items()}, self.reset, first, x0, 0.0,
                           t_end, rtol=s["rtol"], atol=s["atol"], h0=1e-3, h_max=0.01,
                           max_steps=integrator_limit(steps, duration))
        wall = time.perf_counter() - t0
        status, reason = res.status, res.reason
        if status == "completed":
            status, reason = "walking", f"{duration} s"
        elif status == "error" and res.info.get("cause") == NON_FINITE["cause"]:  # a blown-up state is a fall
            status = "fell"
        elif status not in ("walking", "fell", *KEPT_STATUSES):
            status = "error"
        torques, forces, cond = self._loads(res)
        double = (res.phase == "ds_left") | (res.phase == "ds_right")
        in_contact = np.column_stack([double | (res.phase == f"ss_{side}") for side in SIDES])
        weight = self.model.total_mass() * self.model.params["gravity"]
        xH = res.x[:, self.model.coordinates.index("xH")]
        return WalkResult(
            model="olensek8", case=self.case, status=status, reason=reason, coordinates=self.model.coordinates,
            inputs=self.model.inputs, t=res.t, x=res.x, phase=res.phase, torques=torques, forces=forces,
            events=res.events, steps=self.steps, settings=dict(self.settings0), params=dict(self.model.params),
            wall_time=wall, setup_time=self.setup_time, entries=res.entries, accelerations=self.accelerations,
            contact_forces={"left_toe": forces[:, :2], "right_toe": forces[:, 2:]},
            extra={"impacts": self.impacts, "decoupling_condition": cond, "stats": res.stats,
                   "strikes": self.strikes, "reference_x": xH, "in_contact": in_contact, "weight": weight,
                   "summary": self._summary_extras(cond)},
        )

    def _summary_extras(self, cond) -> dict:
        striking = [i["striking_impulse"][1] for i in self.impacts]
        rear = [i["rear_impulse"][1] for i in self.impacts]
        return {
            "min_striking_normal_impulse": min(striking) if striking else math.nan,
            "min_rear_normal_impulse": min(rear) if rear else math.nan,
            "max_impact_energy_loss": max((i["energy_loss"] for i in self.impacts), default=math.nan),
            "min_decoupling_condition": float(np.min(cond)),
            "ds_design": "load_share_ramp",
            "changes": self.schedule.record(),
        }

    def segments(self, res) -> list[tuple[str, np.ndarray, int, int]]:
        """The run's phase entries as (phase, controller vector c, first sample, end sample).

        The k-th entry here is the engine's k-th (res.entries); an entry the run stopped in before
        the engine started it (a fall at its first sample, found by _enter in the reset) has no
        samples (first = end = the number of samples)."""
        N = len(res.t)
        bounds = [a for a, _ in res.entries] + [N]
        out = [(name, c, bounds[k], bounds[k + 1]) if k < len(res.entries) else (name, c, N, N)
               for k, (name, c) in enumerate(self.instances)]
        assert len(res.entries) <= len(self.instances) and all(
            e == name for (_, e), (name, _) in zip(res.entries, self.instances)), \
            "the engine's phase entries and the walker's differ"
        return out

    def _loads(self, res):
        """Torques, ground reaction forces and decoupling conditioning at every sample."""
        N = len(res.t)
        torques, forces, cond = np.zeros((N, self.model.m)), np.zeros((N, 4)), np.ones(N)
        self.accelerations = np.zeros((N, self.model.n))
        for name, c, a, b in self.segments(res):
            self.phases[name].set_controller(c)
            if a == b:
                continue
            out = self.phases[name].closed_loop_samples(res.x[a:b], res.t[a:b])
            torques[a:b], cond[a:b] = out["u"], out["cond"]
            self.accelerations[a:b] = out["xdot"][:, self.model.n:]
            if name.startswith("ss"):
                forces[a:b, [0, 1] if name.endswith("left") else [2, 3]] = out["lam"]
            else:
                forces[a:b] = out["lam"]
        return torques, forces, cond
