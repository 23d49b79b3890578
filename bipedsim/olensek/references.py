"""The references' frozen values, computed at each phase start (eqs. 12-15, 19-20, 23).

The generated outputs take a controller vector c (names in the manifest); this module
fills it from the state at phase start (the monitored virtual-leg quantities), the
settings and the between-step value of the push-off velocity.  The polynomials of
eqs. (14), (15), (20) are in s = q_st,v - q_st0 over [0, S], S = q_st,v,d - q_st0;
their boundary conditions on time derivatives become derivatives in q_st,v by dividing
by the virtual stance-leg rate, taken as the rate at phase start (at least
`qdot_st_min`) at both ends.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from .. import handover


def polynomial(n: int, conditions: list[tuple[int, float, float]]) -> np.ndarray:
    """Coefficients c_0..c_{n-1} of sum c_i s^i meeting (derivative order, s, value) x n."""
    A = [[0.0] * order + [math.perm(i, order) * s ** (i - order) for i in range(order, n)]
         for order, s, _ in conditions]
    return np.linalg.solve(np.array(A, dtype=float), np.array([value for _, _, value in conditions], dtype=float))


@cache
def _gain_outputs(names: tuple[str, ...]) -> tuple[str, ...]:
    """The outputs with a gain kp_<output> in controller vector `names`."""
    return tuple(k.removeprefix("kp_") for k in names if k.startswith("kp_"))


def step_angle(settings: dict, separation: float) -> float:
    """q_st,v,d from eq. (13): L_step,d = 2 v_d / cad_d (a stride) = separation + 2 L sin(q)."""
    stride = 2 * settings["v_gait_d"] / (settings["cad_gait_d"] / 60.0)
    rest = stride / 2 if settings["step_rule"] == "desired" else stride - separation
    ratio = rest / (2 * settings["L_leg_nominal"])
    if not -1 < ratio < 1:
        raise ValueError(f"eq. (13) has no step angle: (L_step,d - separation) / (2 L_leg,nominal) = {ratio:.3f}")
    return math.asin(ratio)


REFERENCE_ORDER = {"exponential": 1, "settling": 2}


def single_support(names, m: dict, mdot: dict, t0: float, settings: dict, Ldot_end: float) -> np.ndarray:
    """The SS controller vector at SS start; m, mdot: monitored values and rates."""
    s_ = settings
    q0, qd0 = m["q_st_v"], max(mdot["q_st_v"], s_["qdot_st_min"])
    q_d = step_angle(s_, m["x_st_toe"] - m["x_sw_toe"])
    S = q_d - q0
    if S <= 0:
        raise ValueError(f"the stance leg starts at q_st,v = {q0:.3f} rad, past its end value {q_d:.3f} rad")
    c = {
        "t0": t0, "sigma0": m["q_st_v"] + m["q_sw_v"], "T_sym": s_["T_sym"], "q_st0": q0, "q_std": q_d,
        "L_leg_nom": s_["L_leg_nominal"], "k1": s_["k1"], "T_clear": s_["T_clear"],
        "qT0": m["q_T"], "qT_d": s_["q_T_d"], "T_torso": s_["T_torso"], "z_fall": s_["z_fall"],
        "roll_back": s_["roll_back"], "knee_min": s_["knee_min"],
        "cond_min": s_["cond_min"],
        # the time references (eq. 12, the torso's): the paper's exponentials, or critically damped from
        # the outputs' own rates; the swing toe leaves the ground at rest, so r2 starts with its rate zero
        "order": REFERENCE_ORDER[s_["ss_time_references"]], "sigma_rate0": mdot["q_st_v"] + mdot["q_sw_v"],
        "q_target_rate0": mdot["q_st_v"], "qT_rate0": mdot["q_T"],
    } | handover.plain(names, s_["T_blend"], {"symmetry": s_["T_blend_swing"], "clearance": s_["T_blend_swing"]})
    pelvis = polynomial(6, [(0, 0, m["q_P"]), (0, S / 2, s_["k2"] * s_["q_P_nominal"]), (0, S, s_["q_P_nominal"]),
                            (1, S / 2, 0.0), (1, 0, mdot["q_P"] / qd0), (1, S, 0.0)])  # eq. (14)
    leg = polynomial(5, [(0, 0, m["L_st_v"]), (0, S / 2, s_["L_st_v_nominal"]), (0, S, s_["L_st_nominal"]),
                         (1, 0, mdot["L_st_v"] / qd0), (1, S, Ldot_end / qd0)])  # eq. (15)
    ankle = polynomial(5, [(0, 0, m["L_st_ankle_v"]), (0, S / 2, s_["kM"] * s_["ankle_ref"]),
                           (0, S, s_["kE"] * s_["ankle_ref"]), (1, 0, mdot["L_st_ankle_v"] / qd0),
                           (1, S, s_["Ldot_st_ankle_v_d"] / qd0)])  # eq. (20)
    swing = polynomial(2, [(0, 0, m["L_sw_ankle_v"]), (0, S, s_["ankle_ref"])])  # linear, r7
    for key, coefs in (("pelvis", pelvis), ("leg", leg), ("ankle", ankle), ("swing_ankle", swing)):
        c.update({f"c_{key}{i}": v for i, v in enumerate(coefs)})
    w, z = s_["omega_ss"], s_["zeta_ss"]
    for o in _gain_outputs(tuple(names)):  # every output of the phase
        c[f"kp_{o}"], c[f"kd_{o}"] = w * w, 2 * z * w
    return np.array([c[k] for k in names])


DS_VALUES = {"torso": "q_T", "pelvis": "q_P", "leg_length": "L_st_v", "stance_ankle": "L_st_ankle_v",
             "swing_ankle": "L_sw_ankle_v"}


def double_support(names, m: dict, mdot: dict, t0: float, settings: dict) -> np.ndarray:
    """The DS controller vector at DS start (after the impact).

    Each kinematic reference starts at the output's value and rate and settles towards
    its target: the torso to q_T,d, the rest to where their DS-start rate would take
    them in T_ds_ref.  The rear toe's share of the ground force falls from one to zero
    over T_ds.
    """
    s_ = settings
    T = s_["T_ds_ref"]
    c = {"t0": t0, "T_ds_ref": T, "T_ds": s_["T_ds"], "z_fall": s_["z_fall"], "cond_min": s_["cond_min"],
         "knee_min": s_["knee_min"]} | handover.plain(names, s_["T_blend"])
    w, z = s_["omega_ds"], s_["zeta_ds"]
    for o, key in DS_VALUES.items():
        c[f"y0_{o}"], c[f"yd0_{o}"] = m[key], mdot[key]
        c[f"ytgt_{o}"] = s_["q_T_d"] if o == "torso" else m[key] + mdot[key] * T
        c[f"kp_{o}"], c[f"kd_{o}"] = w * w, 2 * z * w
    return np.array([c[k] for k in names])
