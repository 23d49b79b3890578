"""rabbit walking: single supports joined by instantaneous double supports (Westervelt et al. 2007).

The hybrid system is declared with the model (codegen/models/rabbit_control.py, the manifest's
`walking`) and run by bipedsim.hybrid_walker.HybridWalker:
    ss_left, ss_right   the stance toe fixed under the HZD virtual constraints
    toe_strike          the swing toe reaches the ground ahead of the stance toe: a plastic impact
                        on it (eq. 6, the new stance toe at rest), the old stance toe must leave the
                        ground with the impulse, and the legs swap roles (the relabelling: the other
                        stance's phase, whose outputs are this one's mirrored)
    any other guard     a fall, named
The hooks here: the HZD controller vector at each step start (Bezier coefficients from the
settings) and the summary.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import handover
from ..compiled_phase import CompiledPhase
from ..hybrid_walker import HybridWalker, Loads, other
from ..model import load_model
from . import cases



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
        "t0": t0, "theta_plus": cases.theta_plus(s), "theta_minus": s["theta_minus"],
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


class RabbitWalker(HybridWalker):
    """One walking run of rabbit: the declared two stances and their impact, with the HZD controller
    (the hook of bipedsim.hybrid_walker.HybridWalker)."""

    def __init__(self, case: str, settings: dict, model_params: dict, model=None):
        """model: a loaded Model to walk on (its parameters then win over model_params); the run takes
        its own workspace of it, so that runs may share one Model."""
        t0 = time.perf_counter()
        super().__init__(case, settings, model if model is not None else load_model("rabbit", **model_params))
        ph = self.phases["ss_left"]
        self.x0 = initial_state(self.model, ph, controller(ph, settings, 0.0), settings["init_theta_dot"])
        self.setup_time = time.perf_counter() - t0

    def controller(self, ph: CompiledPhase, t: float, x: np.ndarray) -> np.ndarray:
        return controller(ph, self.s, t)

    def summary_extras(self, loads: Loads) -> dict:
        torques, cond, y = loads.torques, loads.extra["decoupling_condition"], loads.extra["outputs"]
        return {
            "max_torque": float(np.max(np.abs(torques))) if torques.size else math.nan,
            "max_torques": dict(zip(self.model.inputs, np.max(np.abs(torques), axis=0).tolist()))
            if torques.size else {},
            "max_output_error": float(np.max(np.abs(y))) if y.size else math.nan,
            "min_decoupling_condition": float(np.min(cond)) if cond.size else math.nan,
            "max_impact_friction_ratio": max((i["friction_ratio"] for i in self.impacts), default=math.nan),
            "max_impact_energy_loss": max((i["energy_loss"] for i in self.impacts), default=math.nan),
        }

    def run(self, steps: int | None = 30, duration: float | None = None, **kwargs):
        return super().run(steps, duration, **kwargs)
