"""rabbit's hybrid zero dynamics control (Westervelt, Grizzle et al. 2007, ch. 5-6).

Single support only (double support is instantaneous), stance leg S, swing leg W.  The
phase variable is the stance leg's absolute angle, toe->hip from the upward vertical
(clockwise: the hip ahead of the toe), exactly the mean of its femur and tibia angles for
equal segment lengths, normalized over the step:

    theta = (q_S_femur + q_S_tibia) / 2,        s = (theta - theta_plus) / (theta_minus - theta_plus)

The virtual constraints are y = H0 q - h_d(s), four outputs for the four torques:

    H0 q = (q_torso, q_S_tibia - q_S_femur, (q_W_femur + q_W_tibia) / 2, q_W_tibia - q_W_femur)
          (torso angle, stance knee flexion, swing leg angle, swing knee flexion)
    h_d,i(s) = sum_k alpha_i,k binom(M, k) s^k (1 - s)^(M - k),          M = 5 (Bezier)

with the Bezier coefficients alpha in the run-time controller vector c: a new gait needs no
codegen.  Their Lie derivatives, the decoupling matrix and the feedback
L_g L_f h u = -(L_f^2 h + K_D L_f h + K_P h) are codegen/control.py's (ControlledPhase).
The hand-over corrections it adds (b0, b1, b2) let the walker start each step on y = 0
(bipedsim/handover.py); with them zero the phase is the plain HZD controller.
"""

from __future__ import annotations

from math import comb

import sympy as sp

from .. import walking as walk
from ..control import CONDITION, ControlledPhase, force_symbol, param_symbols, phase_functions

SIDES = ("left", "right")
OUTPUTS = ("torso", "stance_knee", "swing_leg", "swing_knee")
DEGREE = 5  # Bezier degree M: M + 1 coefficients per output


def alpha_names() -> tuple[str, ...]:
    return tuple(f"alpha_{o}_{k}" for o in OUTPUTS for k in range(DEGREE + 1))


def parameter_names() -> tuple[str, ...]:
    return ("t0", "theta_plus", "theta_minus", *alpha_names(), "kp", "kd", "mu", "z_fall", "roll_back",
            "overrun", "cond_min")


def bezier(alpha, s, degree: int = DEGREE):
    return sum(a * comb(degree, k) * s ** k * (1 - s) ** (degree - k) for k, a in enumerate(alpha))


def single_support(d, stance: str) -> ControlledPhase:
    names = parameter_names()
    c = param_symbols(names)
    swing = SIDES[1 - SIDES.index(stance)]
    q = dict(zip(d.model.coordinates, d.q))
    pos = lambda name: d.point_positions[:, d.point_index(name)]  # noqa: E731
    femur, tibia = (lambda side: q[f"q_{side}_femur"]), (lambda side: q[f"q_{side}_tibia"])  # noqa: E731
    theta = (femur(stance) + tibia(stance)) / 2
    s = (theta - c["theta_plus"]) / (c["theta_minus"] - c["theta_plus"])
    H0q = {"torso": q["q_torso"], "stance_knee": tibia(stance) - femur(stance),
           "swing_leg": (femur(swing) + tibia(swing)) / 2, "swing_knee": tibia(swing) - femur(swing)}
    outputs = tuple((o, H0q[o] - bezier([c[f"alpha_{o}_{k}"] for k in range(DEGREE + 1)], s)) for o in OUTPUTS)
    lam_x, lam_z = force_symbol(0), force_symbol(1)  # the stance set's rows: toe x, toe z
    z = lambda name: pos(name)[1]  # noqa: E731
    guards = (
        ("toe_strike", z(f"{swing}_toe")),
        ("stance_unloaded", lam_z),
        ("slipping", c["mu"] * lam_z - sp.Abs(lam_x)),
        ("rolled_back", theta - c["theta_plus"] + c["roll_back"]),
        ("overran", c["theta_minus"] + c["overrun"] - theta),
        ("hip_low", pos("hip")[1] - c["z_fall"]),
        ("left_knee_down", z("left_knee")), ("right_knee_down", z("right_knee")),
        ("torso_down", z("torso_top")),
        ("singular_decoupling", CONDITION - c["cond_min"]),
    )
    monitors = (("theta", theta), ("x_st_toe", pos(f"{stance}_toe")[0]),
                ("x_sw_toe", pos(f"{swing}_toe")[0]), ("z_sw_toe", z(f"{swing}_toe")), ("x_hip", pos("hip")[0]),
                *((f"H0q_{o}", H0q[o]) for o in OUTPUTS))
    return ControlledPhase(name=f"ss_{stance}", constraint_set=f"{stance}_stance", params=names, outputs=outputs,
                           gains=tuple((c["kp"], c["kd"]) for _ in OUTPUTS), guards=guards, monitors=monitors)


def phases(d) -> list[ControlledPhase]:
    return [single_support(d, side) for side in SIDES]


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


def walking(phase_list) -> dict:
    """Single supports joined by instantaneous double supports: the swing toe strikes (eq. 6 on it
    alone), the old stance toe must lift off, and the legs swap roles (the other stance's phase)."""
    phases_, resets = {}, {}
    for ph in phase_list:
        stance = ph.name.split("_")[1]
        swing = SIDES[1 - SIDES.index(stance)]
        strike = f"{swing}_toe_strike"
        phases_[ph.name] = walk.phase(ph.constraint_set, [g for g, _ in ph.guards], {"toe_strike": strike},
                                      stance=stance, starts_step=True)
        resets[strike] = walk.impact((f"{swing}_toe",), f"ss_{swing}", strike=f"{swing}_toe",
                                     lifts=(f"{stance}_toe",), ends_step=True)
    return walk.declare(initial="ss_left", phases=phases_, resets=resets, falls=FALLS, watch="stance_unloaded",
                        measures={"position": "x_hip", "stance": "x_st_toe", "swing": "x_sw_toe",
                                  "coordinate": "x_hip"})


def export(sxm, fs) -> dict:
    """The closed-loop, step, guard and monitor Functions of both stances (no benchmark derivatives),
    and the walking."""
    phase_list = phases(sxm.derivation)
    return {"phases": {ph.name: phase_functions(sxm, fs, ph) for ph in phase_list}, "walking": walking(phase_list)}
