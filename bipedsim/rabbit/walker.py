"""rabbit walking: single supports joined by instantaneous double supports (Westervelt et al. 2007).

Phases (compiled, codegen/models/rabbit_control.py): ss_left, ss_right, the stance toe fixed
under the HZD virtual constraints.  Events:
    toe_strike  the swing toe reaches the ground ahead of the stance toe: a plastic impact on it
                (bipedsim.contact's M-orthogonal projection, the new stance toe at rest), the old
                stance toe leaves the ground with the impulse, and the legs swap roles (the
                relabelling: the other stance's phase, whose outputs are this one's mirrored)
    any other   a fall, named
The controlled phase and its compiled functions are olensek8's generic CompiledPhase.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from .. import handover
from ..contact import energy_loss, hold_points
from ..hybrid import NON_FINITE, Result, Stop, simulate
from ..model import load_model
from ..olensek.walker import CompiledPhase, other
from ..walking import KEPT_STATUSES, StepRecord, WalkResult, integrator_limit
from . import cases

SIDES = ("left", "right")
FALLS = {
    "stance_unloaded": "the stance toe's normal force reached zero (it would leave the ground)",
    "slipping": "the stance toe's friction ratio |F_T / F_N| reached mu",
    "rolled_back": "the body fell back: the stance leg rotated back past theta_plus by roll_back",
    "overran": "the stance leg passed theta_minus by overrun without a toe strike",
    "hip_low": "the hip fell below z_fall",
    "left_knee_down": "the left knee touched the ground",
    "right_knee_down": "the right knee touched the ground",
    "torso_down": "the torso touched the ground",
    "singular_decoupling": "the decoupling matrix became singular (conditioning below cond_min)",
}


def relabel(model, x: np.ndarray) -> np.ndarray:
    """The state with the legs' names swapped (left <-> right), the relabelling of the impact map."""
    names = model.coordinates
    swap = [names.index(k.replace("left", "#").replace("right", "left").replace("#", "right")) for k in names]
    n = model.n
    return np.concatenate([x[:n][swap], x[n:][swap]])


def relabel_torques(model, u: np.ndarray) -> np.ndarray:
    names = model.inputs
    return u[[names.index(k.replace("left", "#").replace("right", "left").replace("#", "right")) for k in names]]


def controller(ph: CompiledPhase, s: dict, t0: float) -> np.ndarray:
    """The plain controller vector c of phase ph (no hand-over) from settings s, the step starting at t0."""
    values = cases.alphas(s) | {
        "t0": t0, "theta_plus": -s["theta_minus"], "theta_minus": s["theta_minus"],
        "kp": s["omega"] ** 2, "kd": 2 * s["zeta"] * s["omega"], "T_blend": s["T_blend"],
    } | {k: s[k] for k in ("mu", "z_fall", "roll_back", "overrun", "cond_min")} | handover.plain(ph.params, s["T_blend"])
    return np.array([values[k] for k in ph.params])  # a parameter nobody set is a KeyError, not a silent 0


def initial_state(model, ph: CompiledPhase, c: np.ndarray, theta_dot: float) -> np.ndarray:
    """On the gait at s = 0 (stance toe at the origin, every output zero) with the stance leg turning
    at theta_dot: the rates with the toe at rest, the outputs' rates zero (dy is linear in qd)."""
    s = dict(zip(ph.params, c))
    P, n = model.params, model.n
    stance = ph.name.split("_")[1]
    a0 = lambda o: s[f"alpha_{o}_0"]  # noqa: E731  (a Bezier polynomial starts at its first coefficient)
    idx = {k: i for i, k in enumerate(model.coordinates)}
    q = np.zeros(n)
    e = lambda a: np.array([math.sin(a), math.cos(a)])  # noqa: E731
    for side, leg, knee in ((stance, s["theta_plus"], a0("stance_knee")),
                            (other(stance), a0("swing_leg"), a0("swing_knee"))):
        q[idx[f"q_{side}_femur"]], q[idx[f"q_{side}_tibia"]] = leg - knee / 2, leg + knee / 2
    q[idx["q_torso"]] = a0("torso")
    femur, tibia = q[idx[f"q_{stance}_femur"]], q[idx[f"q_{stance}_tibia"]]
    q[idx["x_hip"]], q[idx["z_hip"]] = P["tibia_length"] * e(tibia) + P["femur_length"] * e(femur)
    ph.set_controller(c)
    dy = np.array([ph.closed_loop(np.concatenate([q, row]), 0.0)["dy"] for row in np.eye(n)]).T
    grad = np.array([ph.monitors(np.concatenate([q, row]))[1]["theta"] for row in np.eye(n)])
    A = np.vstack([model.point_jacobian(f"{stance}_toe", q), dy, grad])
    b = np.zeros(n)
    b[-1] = theta_dot
    return np.concatenate([q, np.linalg.solve(A, b)])


class RabbitWalker:
    """One walking run of rabbit: the two stances, the impact map with the relabelling, the record."""

    def __init__(self, case: str, settings: dict, model_params: dict):
        t0 = time.perf_counter()
        self.case, self.s = case, settings
        self.model = load_model("rabbit", **model_params)
        self.phases = {name: CompiledPhase(self.model, name) for name in self.model.phases}
        ph = self.phases["ss_left"]
        self.x0 = initial_state(self.model, ph, controller(ph, settings, 0.0), settings["init_theta_dot"])
        self.instances: list[tuple[str, np.ndarray]] = []
        self.steps: list[StepRecord] = []
        self.impacts: list[dict] = []
        self.strikes: list[dict] = []
        self.step_start: dict | None = None
        self.on_step: Callable[[StepRecord], None] | None = None
        self.max_steps: int | None = None
        self.setup_time = time.perf_counter() - t0

    def _enter(self, stance: str, t: float, x: np.ndarray, u_previous: np.ndarray | None) -> str:
        ph = self.phases[f"ss_{stance}"]
        ph.reset_watch()
        c = controller(ph, self.s, t)
        if u_previous is not None and self.s["handover"] == "torques":
            c = ph.hand_over(c, x, t, u_previous)
        ph.set_controller(c)
        self.instances.append((ph.name, ph.c.copy()))
        bad = ph.violated(x, t)
        if bad:
            raise Stop("fell", f"t = {t:.4f} s, step {len(self.steps) + 1} ({ph.name} starts): "
                               + "; ".join(FALLS.get(g, g) for g in bad), {"guard": bad[0]})
        m, _ = ph.monitors(x)
        self.step_start = {"k": len(self.steps) + 1, "leg": stance, "t": t, "x_hip": m["x_hip"]}
        return ph.name

    def reset(self, guard: str, phase: str, t: float, x: np.ndarray):
        stance = phase.split("_")[1]
        k = len(self.steps) + 1
        if guard != "toe_strike":
            raise Stop("fell", f"t = {t:.4f} s, step {k} ({phase}): {FALLS.get(guard, guard)}", {"guard": guard})
        ph = self.phases[phase]
        m, _ = ph.monitors(x)
        if m["x_sw_toe"] <= m["x_st_toe"]:
            raise Stop("fell", f"t = {t:.4f} s, step {k}: the swing toe touched the ground "
                               f"{m['x_st_toe'] - m['x_sw_toe']:.3f} m behind the stance toe", {"guard": guard})
        new = other(stance)
        n = self.model.n
        x_plus, impulse = hold_points(self.model, x, (f"{new}_toe",))
        lift = self.model.point_velocity(f"{stance}_toe", x_plus[:n], x_plus[n:])[1]
        if impulse[1] <= 0 or lift <= 0:
            why = "pulls the toe into the ground" if impulse[1] <= 0 else "leaves the old stance toe on the ground"
            raise Stop("fell", f"t = {t:.4f} s, step {k}: the impact {why} (a double support, not modelled)",
                       {"guard": guard})
        self.impacts.append({"t": t, "k": k, "striking": new, "impulse": impulse.tolist(),
                             "friction_ratio": abs(impulse[0]) / impulse[1], "takeoff_velocity": lift,
                             "energy_loss": energy_loss(self.model.mass_matrix(x[:n]), x[n:], x_plus[n:])})
        invariant = x.copy()
        invariant[self.model.coordinates.index("x_hip")] -= m["x_sw_toe"]
        self.strikes.append({"t": t, "k": k, "leg": new, "state": invariant.tolist()})
        st = self.step_start
        record = StepRecord(k=k, leg=stance, t_start=st["t"], t_end=t, speed=(m["x_hip"] - st["x_hip"]) / (t - st["t"]),
                            step_length=m["x_sw_toe"] - m["x_st_toe"], double_support=0.0,
                            min_normal_force=ph.min_normal_force)
        self.steps.append(record)
        u_minus = ph.closed_loop(x, t)["u"]
        if self.on_step is not None:
            self.on_step(record)
        if self.max_steps is not None and len(self.steps) >= self.max_steps:
            raise Stop("walking", f"{len(self.steps)} steps")
        return self._enter(new, t, x_plus, u_minus), x_plus, {"impulse": impulse.tolist()}

    def run(self, steps: int | None = 30, duration: float | None = None,
            on_step: Callable[[StepRecord], None] | None = None, start: np.ndarray | None = None,
            leg: str = "left", in_c: bool = True, start_torques: np.ndarray | None = None) -> WalkResult:
        """Walk from the initial state (or `start`, a step-start state with `leg` standing)."""
        self.on_step, self.max_steps = on_step, steps
        x0 = self.x0 if start is None else np.asarray(start, dtype=float)
        t0 = time.perf_counter()
        try:
            first = self._enter(leg, 0.0, x0, start_torques)
        except Stop as stop:
            res = Result(np.array([0.0]), x0[None, :], np.array([f"ss_{leg}"]), [], stop.status, stop.reason,
                         entries=[(0, f"ss_{leg}")])
        else:
            res = simulate({k: p.engine_phase(in_c) for k, p in self.phases.items()}, self.reset, first, x0, 0.0,
                           duration if duration is not None else 1e6, rtol=self.s["rtol"], atol=self.s["atol"],
                           h0=1e-3, h_max=0.01, max_steps=integrator_limit(steps, duration))
        wall = time.perf_counter() - t0
        status, reason = res.status, res.reason
        if status == "completed":
            status, reason = "walking", f"{duration} s"
        elif status == "error" and res.info.get("cause") == NON_FINITE["cause"]:
            status = "fell"
        elif status not in ("walking", "fell", *KEPT_STATUSES):
            status = "error"
        torques, forces, cond, y = self._loads(res)
        in_contact = np.column_stack([res.phase == f"ss_{side}" for side in SIDES])
        weight = self.model.total_mass() * self.model.params["gravity"]
        return WalkResult(
            model="rabbit", case=self.case, status=status, reason=reason, coordinates=self.model.coordinates,
            inputs=self.model.inputs, t=res.t, x=res.x, phase=res.phase, torques=torques, forces=forces,
            events=res.events, steps=self.steps, settings=dict(self.s), params=dict(self.model.params),
            wall_time=wall, setup_time=self.setup_time, entries=res.entries,
            extra={"impacts": self.impacts, "strikes": self.strikes, "decoupling_condition": cond, "outputs": y,
                   "reference_x": res.x[:, self.model.coordinates.index("x_hip")], "in_contact": in_contact,
                   "weight": weight, "stats": res.stats, "human_comparison": False,
                   "summary": self._summary_extras(torques, cond, y)},
        )

    def _summary_extras(self, torques, cond, y) -> dict:
        return {
            "max_torque": float(np.max(np.abs(torques))) if torques.size else math.nan,
            "max_torques": dict(zip(self.model.inputs, np.max(np.abs(torques), axis=0).tolist()))
            if torques.size else {},
            "max_output_error": float(np.max(np.abs(y))) if y.size else math.nan,
            "min_decoupling_condition": float(np.min(cond)) if cond.size else math.nan,
            "max_impact_friction_ratio": max((i["friction_ratio"] for i in self.impacts), default=math.nan),
            "max_impact_energy_loss": max((i["energy_loss"] for i in self.impacts), default=math.nan),
        }

    def _loads(self, res):
        """Torques, ground forces (left x, z, right x, z), conditioning and outputs at every sample."""
        N = len(res.t)
        torques, forces, cond, y = np.zeros((N, self.model.m)), np.zeros((N, 4)), np.ones(N), np.zeros((N, 4))
        bounds = [a for a, _ in res.entries] + [N]
        for k, (start, name) in enumerate(res.entries):
            ph = self.phases[name]
            ph.set_controller(self.instances[k][1])
            a, b = start, bounds[k + 1]
            if a == b:
                continue
            out = ph.closed_loop_samples(res.x[a:b], res.t[a:b])
            torques[a:b], cond[a:b], y[a:b] = out["u"], out["cond"], out["y"]
            forces[a:b, [0, 1] if name.endswith("left") else [2, 3]] = out["lam"]
        return torques, forces, cond, y
