"""olensek8 within-step control: the outputs of Olensek & Matjacic (2010), eqs. (10)-(24).

Single support (SS, stance toe fixed), eq. (21), with stance leg S and swing leg W:

    y1 = q_st,v + q_sw,v - r1      r1 = sigma0 w(T_sym)                    (symmetry)
    y2 = z_sw - r2                 r2 = L_leg,nom / k1 (q_st,v,d (1 - w) + q_st0 w - q_st,v)
    y3 = q_T - r3                  r3 = q_T0 w + q_T,d (1 - w)
    y4 = q_P - r4                  r4 = 5th-order polynomial of q_st,v, eq. (14)
    y5 = L_st,v - r5               r5 = 4th-order polynomial, eq. (15)
    y6 = L_st,ankle,v - r6         r6 = 4th-order polynomial, eq. (20)
    y7 = L_sw,ankle,v - r7         r7 = linear in q_st,v

with w(T) = exp(-(t - t0)/T), the virtual legs toe->hip of eq. (11) and their ankle
components of eqs. (17)-(18).  The polynomials are in s = q_st,v - q_st0; their
coefficients are computed by the runtime at phase start (bipedsim/olensek/references.py).

Double support (DS, both toes fixed): the paper's eq. (22) outputs less the symmetry
output y1, which is replaced by the rear (stance) toe's share of the ground force,
falling linearly from all to none over T_ds, in both components (a square 7x7 system;
docs/modelling.md says why):

    y2..y6 = (q_T, q_P, L_st,v, L_st,ankle,v, L_sw,ankle,v) - r,
    r_i = y_target + (y0 - y_target + (yd0 + (y0 - y_target)/T) tau) exp(-tau/T),
    lambda_rear = a (lambda_rear + lambda_front),  a = 1 - tau/T_ds,   tau = t - t0, T = T_ds_ref

Each r_i starts at the output's value and rate at DS start (no initial error) and goes
critically damped to its target (the runtime's choice: q_T,d for the torso).

Legs keep their names through the DS that follows their SS: the stance leg is the
rear one there.
"""

from __future__ import annotations

import sympy as sp

from .. import walking as walk
from ..control import CONDITION, TIME, ControlledPhase, blend_decay, force_symbol, param_symbols, phase_functions

SIDES = ("left", "right")
SS_POLY = {"pelvis": 6, "leg": 5, "ankle": 5, "swing_ankle": 2}  # number of coefficients
SS_OUTPUTS = ("symmetry", "clearance", "torso", "pelvis", "leg_length", "stance_ankle", "swing_ankle")
DS_OUTPUTS = ("torso", "pelvis", "leg_length", "stance_ankle", "swing_ankle")


def ss_parameter_names() -> tuple[str, ...]:
    names = ["t0", "sigma0", "T_sym", "q_st0", "q_std", "L_leg_nom", "k1", "T_clear", "qT0", "qT_d", "T_torso",
             "z_fall", "roll_back", "knee_min", "order", "sigma_rate0", "q_target_rate0", "qT_rate0"]
    names += [f"c_{k}{i}" for k, n in SS_POLY.items() for i in range(n)]
    names += [f"kp_{o}" for o in SS_OUTPUTS] + [f"kd_{o}" for o in SS_OUTPUTS] + ["cond_min"]
    return tuple(names)


def ds_parameter_names() -> tuple[str, ...]:
    names = ["t0", "T_ds_ref", "T_ds", "z_fall", "knee_min"]
    names += [f"{k}_{o}" for k in ("y0", "yd0", "ytgt") for o in DS_OUTPUTS]
    names += [f"kp_{o}" for o in DS_OUTPUTS] + [f"kd_{o}" for o in DS_OUTPUTS] + ["cond_min"]
    return tuple(names)


def settling(y0, yd0, target, tau, T, order=1):
    """From y0 (rate yd0) to target with time constant T: order 1, the paper's exponential
    target + (y0 - target) w, w = exp(-tau/T), which ignores yd0; order 2, critically damped,
    starting with the rate yd0:  target + (y0 - target + (yd0 + (y0 - target)/T) tau) w.
    `order` may be a symbol (1 or 2, a run-time setting)."""
    k = order - 1
    return target + (y0 - target + k * (yd0 + (y0 - target) / T) * tau) * sp.exp(-tau / T)


class _Legs:
    """Virtual-leg quantities of eqs. (11), (17), (18) for a stance and a swing side."""

    def __init__(self, d, stance: str):
        swing = SIDES[1 - SIDES.index(stance)]
        pos = lambda name: d.point_positions[:, d.point_index(name)]  # noqa: E731
        self.hip = pos("hip")
        self.toe_st, self.toe_sw = pos(f"{stance}_toe"), pos(f"{swing}_toe")
        self.ankle_st, self.ankle_sw = pos(f"{stance}_ankle"), pos(f"{swing}_ankle")
        self.pos = pos
        coord = dict(zip(d.model.coordinates, d.q))
        self.qT, self.qP = coord["qT"], coord["qP"]
        # eq. (33): knee angle q2 - q3, flexion positive; 0 is the straight (singular) leg
        self.knee_flexion = {side: coord[f"q{tag}2"] - coord[f"q{tag}3"] for side, tag in zip(SIDES, "LR")}

    @staticmethod
    def angle(toe, hip):  # toe->hip from the upward vertical, clockwise positive
        return sp.atan2(hip[0] - toe[0], hip[1] - toe[1])

    @staticmethod
    def length(toe, hip):
        return sp.sqrt((hip[0] - toe[0]) ** 2 + (hip[1] - toe[1]) ** 2)

    @classmethod
    def ankle_component(cls, toe, ankle, hip):
        return ((ankle - toe).T * (hip - toe))[0] / cls.length(toe, hip)

    @property
    def q_st(self):
        return self.angle(self.toe_st, self.hip)

    @property
    def q_sw(self):
        return self.angle(self.toe_sw, self.hip)

    @property
    def L_st(self):
        return self.length(self.toe_st, self.hip)

    @property
    def L_st_ankle(self):
        return self.ankle_component(self.toe_st, self.ankle_st, self.hip)

    @property
    def L_sw_ankle(self):
        return self.ankle_component(self.toe_sw, self.ankle_sw, self.hip)


def _monitors(legs: _Legs) -> tuple[tuple[str, sp.Expr], ...]:
    """What the runtime needs at phase start (its references) and for the step table."""
    return (
        ("q_st_v", legs.q_st), ("q_sw_v", legs.q_sw), ("L_st_v", legs.L_st), ("L_st_ankle_v", legs.L_st_ankle),
        ("L_sw_ankle_v", legs.L_sw_ankle), ("q_T", legs.qT), ("q_P", legs.qP),
        ("x_st_toe", legs.toe_st[0]), ("x_sw_toe", legs.toe_sw[0]), ("x_hip", legs.hip[0]),
    )


def _fall_guards(legs: _Legs, c) -> list[tuple[str, sp.Expr]]:
    """Points that must stay above the ground, the hip above z_fall, and the decoupling."""
    z = lambda name: legs.pos(name)[1]  # noqa: E731
    guards = [("hip_low", legs.hip[1] - c["z_fall"])]
    for side in SIDES:
        guards += [(f"{side}_heel_strike", z(f"{side}_ankle")), (f"{side}_knee_down", z(f"{side}_knee")),
                   (f"{side}_knee_straight", legs.knee_flexion[side] - c["knee_min"])]
    guards += [("torso_down", z("torso_top")), ("singular_decoupling", CONDITION - c["cond_min"])]
    return guards


def single_support(d, stance: str) -> ControlledPhase:
    names = ss_parameter_names()
    c = param_symbols(names)
    legs = _Legs(d, stance)
    tau = TIME - c["t0"]
    q_st = legs.q_st
    s = q_st - c["q_st0"]
    poly = lambda k: sum(c[f"c_{k}{i}"] * s ** i for i in range(SS_POLY[k]))  # noqa: E731
    settle = lambda y0, yd0, target, T: settling(y0, yd0, target, tau, T, c["order"])  # noqa: E731
    q_target = settle(c["q_st0"], c["q_target_rate0"], c["q_std"], c["T_clear"])  # eq. (12): w_ss,2 = 1 - w_ss,3
    outputs = (
        ("symmetry", q_st + legs.q_sw - settle(c["sigma0"], c["sigma_rate0"], 0, c["T_sym"])),
        ("clearance", legs.toe_sw[1] - c["L_leg_nom"] / c["k1"] * (q_target - q_st)),
        ("torso", legs.qT - settle(c["qT0"], c["qT_rate0"], c["qT_d"], c["T_torso"])),
        ("pelvis", legs.qP - poly("pelvis")),
        ("leg_length", legs.L_st - poly("leg")),
        ("stance_ankle", legs.L_st_ankle - poly("ankle")),
        ("swing_ankle", legs.L_sw_ankle - poly("swing_ankle")),
    )
    row_z = 1  # the stance set's rows: toe x, toe z
    guards = [("toe_strike", legs.toe_sw[1]), ("stance_unloaded", force_symbol(row_z)),
              ("rolled_back", q_st - c["q_st0"] + c["roll_back"])]
    guards += _fall_guards(legs, c)
    return ControlledPhase(
        name=f"ss_{stance}", constraint_set=f"{stance}_stance", params=names, outputs=outputs,
        gains=tuple((c[f"kp_{o}"], c[f"kd_{o}"]) for o in SS_OUTPUTS), guards=tuple(guards),
        monitors=_monitors(legs),
    )


def double_support(d, stance: str) -> ControlledPhase:
    names = ds_parameter_names()
    c = param_symbols(names)
    legs = _Legs(d, stance)
    tau, T = TIME - c["t0"], c["T_ds_ref"]
    reference = lambda o: settling(c[f"y0_{o}"], c[f"yd0_{o}"], c[f"ytgt_{o}"], tau, T, 2)  # noqa: E731

    values = {"torso": legs.qT, "pelvis": legs.qP, "leg_length": legs.L_st, "stance_ankle": legs.L_st_ankle,
              "swing_ankle": legs.L_sw_ankle}
    outputs = tuple((o, values[o] - reference(o)) for o in DS_OUTPUTS)
    # double_support rows: left toe x, z, right toe x, z
    rear = 0 if stance == "left" else 2
    front = 2 - rear
    share = 1 - tau / c["T_ds"]  # the rear toe's share: (1 - a) lambda_rear - a lambda_front = 0
    forces = tuple((f"rear_share_{axis}", {rear + k: 1 - share, front + k: -share}, sp.S.Zero)
                   for k, axis in enumerate("xz"))
    guards = [("take_off", force_symbol(rear + 1)), ("front_unloaded", force_symbol(front + 1))]
    guards += _fall_guards(legs, c)
    # the hand-over offset of the share rows ends with the share: the rear toe still leaves unloaded at T_ds
    offset = share * blend_decay(param_symbols(("t0", "T_blend")))
    return ControlledPhase(
        name=f"ds_{stance}", constraint_set="double_support", params=names, outputs=outputs,
        gains=tuple((c[f"kp_{o}"], c[f"kd_{o}"]) for o in DS_OUTPUTS), force_outputs=forces, guards=tuple(guards),
        monitors=_monitors(legs), force_blend=(offset, offset),
    )


def phases(d) -> list[ControlledPhase]:
    return [make(d, side) for make in (single_support, double_support) for side in SIDES]


# the message of each fall guard (the run's reason when it fires)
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


def walking(phase_list) -> dict:
    """The hybrid system (section 2): SS of a leg -> toe strike of the other, eq. (6) -> DS ->
    take-off of the rear toe, eq. (9) -> SS of the front leg; a step from SS start to DS end."""
    other = {"left": "right", "right": "left"}
    phases_, resets = {}, {}
    for ph in phase_list:
        stance = ph.name.split("_")[1]
        guards = [g for g, _ in ph.guards]
        if ph.name.startswith("ss"):
            strike = f"{other[stance]}_toe_strike"
            phases_[ph.name] = walk.phase(ph.constraint_set, guards, {"toe_strike": strike}, stance=stance,
                                          starts_step=True)
            resets[strike] = walk.impact(("left_toe", "right_toe"), f"ds_{stance}", strike=f"{other[stance]}_toe")
        else:
            take_off = f"{stance}_take_off"
            phases_[ph.name] = walk.phase(ph.constraint_set, guards, {"take_off": take_off}, stance=stance)
            resets[take_off] = walk.release((f"{other[stance]}_toe",), f"ss_{other[stance]}", ends_step=True)
    return walk.declare(initial="ss_left", phases=phases_, resets=resets, falls=FALLS, watch="stance_unloaded",
                        measures={"position": "x_hip", "stance": "x_st_toe", "swing": "x_sw_toe",
                                  "coordinate": "xH"})


def export(sxm, fs) -> dict:
    """The closed-loop, step, guard and monitor Functions of the four phases, and the
    benchmark's derivatives of the left-stance ones (the right ones mirror them); the walking."""
    phase_list = phases(sxm.derivation)
    return {"phases": {ph.name: phase_functions(sxm, fs, ph, derivatives=ph.name.endswith("left"))
                       for ph in phase_list}, "walking": walking(phase_list)}
