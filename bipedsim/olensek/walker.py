"""olensek8 walking: the hybrid system of Olensek & Matjacic (2010), section 2-3, on the generic walker.

The hybrid system is declared with the model (codegen/models/olensek8_control.py, the
manifest's `walking`) and run by bipedsim.hybrid_walker.HybridWalker:
    ss_left, ss_right   single support, stance toe fixed, eqs. (1)-(2), control (21), (26)
    ds_left, ds_right   double support after that leg's SS, both toes fixed, eqs. (7)-(8)
    toe_strike          swing toe reaches the ground -> plastic impact, eq. (6) -> DS
    take_off            rear toe's normal force reaches zero -> eq. (9) -> SS of the other leg
    any other guard     a fall: the run stops with its message, time and step
The hooks here: the references at each phase start (bipedsim/olensek/references.py), the
push-off adaptation after each step, eqs. (30)-(31), and --at changes at each step start.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..compiled_phase import CompiledPhase
from ..hybrid_walker import HybridWalker, Loads
from ..model import load_model
from ..settings import ChangeSchedule
from ..walking import StepRecord
from . import cases, references
from .between_step import PushOffAdaptation
from .cases import CHANGEABLE, SETTINGS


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


class OlensekWalker(HybridWalker):
    """One walking run of olensek8: the declared hybrid system with its references, between-step
    control and --at changes (the hooks of bipedsim.hybrid_walker.HybridWalker)."""

    def __init__(self, case: str, settings: dict, model_params: dict, model=None):
        """model: a loaded Model to walk on (its parameters then win over model_params); the run takes
        its own workspace of it, so that runs may share one Model."""
        t0 = time.perf_counter()
        super().__init__(case, settings, model if model is not None else load_model("olensek8", **model_params))
        self.adaptation = PushOffAdaptation(settings["v_gait_d"], settings["kp_step"], settings["kd_step"],
                                            settings["Ldot_init"])
        self.x0 = initial_state(self.model, settings)
        self.schedule = ChangeSchedule((), SETTINGS, CHANGEABLE)  # --at changes, applied at SS starts
        self.setup_time = time.perf_counter() - t0

    def at_step_start(self, t: float) -> dict:
        """At a step start (SS start): the changes due (--at), in the settings the references read
        from here on and in the between-step adaptation (its target v_d and gains, eq. 30)."""
        due = self.schedule.due(t, len(self.steps) + 1)
        if due:
            self.s = self.s | due
            a = self.adaptation
            a.v_d, a.kp, a.kd = self.s["v_gait_d"], self.s["kp_step"], self.s["kd_step"]
        return {"push_off_velocity": self.adaptation.Ldot, "changes": self.schedule.at_step(len(self.steps) + 1)}

    def controller(self, ph: CompiledPhase, t: float, x: np.ndarray) -> np.ndarray:
        """The references at the phase start: SS (the push-off Ldot of eq. 30) or DS."""
        m, mdot = ph.monitors(x)
        if ph.name.startswith("ss"):
            return references.single_support(ph.params, m, mdot, t, self.s, self.adaptation.Ldot)
        return references.double_support(ph.params, m, mdot, t, self.s)

    def step_done(self, record: StepRecord) -> None:
        self.adaptation.step_done(record.speed)  # eq. (30), with v of eq. (31)

    def summary_extras(self, loads: Loads) -> dict:
        striking = [i["striking_impulse"][1] for i in self.impacts]
        rear = [v[1] for i in self.impacts for p, v in i["impulses"].items() if not p.startswith(i["striking"])]
        return {
            "min_striking_normal_impulse": min(striking) if striking else math.nan,
            "min_rear_normal_impulse": min(rear) if rear else math.nan,
            "max_impact_energy_loss": max((i["energy_loss"] for i in self.impacts), default=math.nan),
            "min_decoupling_condition": float(np.min(loads.extra["decoupling_condition"])),
            "ds_design": "load_share_ramp",
            "changes": self.schedule.record(),
        }

    def run(self, steps: int | None = 60, duration: float | None = None, **kwargs):
        return super().run(steps, duration, **kwargs)
