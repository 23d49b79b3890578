"""olensek8 settings: Table 2's cases, the constants the paper leaves open, the start.

Every value here can be changed with `--set NAME=VALUE`; `python -m bipedsim params
case3` lists them.  docs/modelling.md gives the reason for each default.
"""

from __future__ import annotations

import math

from ..settings import TOLERANCE, Setting, init_from_setting

CASE = "case (Table 2)"
CTRL = "within-step control"
DS = "double support"
BETWEEN = "between-step control"
SIM = "simulation"
INIT = "initial state"

SETTINGS = [
    Setting("v_gait_d", 1.0, "m/s", "desired gait velocity", "positive", CASE),
    Setting("q_T_d", 0.0, "rad", "desired torso angle (forward lean > 0)", "real", CASE),
    Setting("cad_gait_d", 110.0, "steps/min", "desired cadence", "positive", CASE),
    Setting("Ldot_st_ankle_v_d", 0.2, "m/s", "desired ankle-component lengthening at SS end", "real", CASE),
    Setting("L_leg_nominal", 1.0308, "m", "nominal virtual leg length (eqs. 12, 13)", "positive", CTRL),
    Setting("L_st_v_nominal", 1.012, "m", "virtual stance leg length at midstance (eq. 15)", "positive", CTRL),
    Setting("L_st_nominal", 1.0584, "m", "virtual stance leg length at SS end (eq. 15)", "positive", CTRL),
    Setting("k1", 6.8231, "-", "foot clearance divisor of r2 (eq. 12)", "positive", CTRL),
    Setting("k2", 0.0, "-", "pelvis midstance fraction of q_P,nominal (eq. 14)", "real", CTRL),
    Setting("q_P_nominal", 0.0, "rad", "pelvis angle at SS end (eq. 14)", "real", CTRL),
    Setting("kM", 0.9464, "-", "ankle component at midstance / ankle_ref (eq. 20)", "positive", CTRL),
    Setting("kE", 0.9708, "-", "ankle component at SS end / ankle_ref (eq. 20)", "positive", CTRL),
    Setting("ankle_ref", 0.079, "m", "reference ankle component, L_st,ankle,v|t=0 of eq. (20)", "positive", CTRL),
    Setting("T_sym", 0.1248, "s", "time constant of the symmetry reference w_ss,1", "positive", CTRL),
    Setting("T_clear", 0.03, "s", "time constant of the clearance reference w_ss,2/3", "positive", CTRL),
    Setting("T_torso", 0.05, "s", "time constant of the torso reference w_ss,4/5", "positive", CTRL),
    Setting("omega_ss", 23.3552, "rad/s", "SS output bandwidth: K_P = omega^2, K_D = 2 zeta omega", "positive", CTRL),
    Setting("zeta_ss", 0.7291, "-", "SS output damping ratio", "positive", CTRL),
    Setting("qdot_st_min", 0.3, "rad/s", "floor on the stance-leg rate that scales the polynomials' slopes",
            "positive", CTRL),
    Setting("cond_min", 1e-3, "-", "smallest allowed min|R_ii|/max|R_ii| of the decoupling matrix",
            "positive", CTRL),
    Setting("ss_time_references", "exponential", "-", "SS time references (eq. 12, torso): the paper's "
            "exponentials or critically damped from the outputs' rates", "exponential|settling", CTRL),
    Setting("handover", "outputs", "-", "at a phase entry: torques continuous, the outputs' accelerations "
            "continuous (force rows plain), or the plain references", "torques|outputs|none", CTRL),
    Setting("T_blend", 0.0421, "s", "time constant of the hand-over at each phase entry", "positive", CTRL),
    Setting("T_blend_swing", 0.0632, "s", "the same for the swing leg's outputs (symmetry, clearance) in SS",
            "positive", CTRL),
    Setting("T_ds", 0.055, "s", "rear-toe unloading time: the DS duration", "positive", DS),
    Setting("T_ds_ref", 0.03, "s", "time constant of the DS references", "positive", DS),
    Setting("omega_ds", 25.0, "rad/s", "DS output bandwidth", "positive", DS),
    Setting("zeta_ds", 1.0, "-", "DS output damping ratio", "positive", DS),
    Setting("kp_step", 0.3, "-", "between-step gain kp of eq. (30)", "real", BETWEEN),
    Setting("kd_step", 0.9, "-", "between-step gain kd of eq. (30)", "real", BETWEEN),
    Setting("Ldot_init", -0.05, "m/s", "push-off velocity of the first step", "real", BETWEEN),
    Setting("step_rule", "desired", "-", "eq. (13) separation: desired step or measured", "desired|measured", BETWEEN),
    Setting("z_fall", 0.6, "m", "the hip below this height is a fall", "positive", SIM),
    Setting("knee_min", 0.05, "rad", "a knee flexed less than this is a fall (the straight leg is singular)",
            "positive", SIM),
    Setting("roll_back", 0.1, "rad", "the stance leg rotating back this far from its SS-start angle is a fall",
            "positive", SIM),
    Setting("rtol", 1e-8, "-", "integrator relative tolerance", "positive", SIM, TOLERANCE),
    Setting("atol", 1e-10, "-", "integrator absolute tolerance", "positive", SIM, TOLERANCE),
    Setting("init_separation", "auto", "m", "front (left) toe ahead of the rear (right) toe; auto: the desired "
            "step, v_gait_d / cadence", "positive|auto", INIT),
    Setting("init_hip_ahead", 0.08, "m", "hip ahead of the toes' midpoint", "real", INIT),
    Setting("init_hip_z", "auto", "m", "hip height; auto: the rear toe 0.99 L_leg_nominal from the hip",
            "positive|auto", INIT),
    Setting("init_front_foot", -1.25, "rad", "front foot angle q_L1 (-pi/2: flat)", "real", INIT),
    Setting("init_rear_foot", -0.8, "rad", "rear foot angle q_R1", "real", INIT),
    Setting("init_torso", 0.0, "rad", "torso angle q_T", "real", INIT),
    Setting("init_pelvis", 0.0, "rad", "pelvis angle q_P", "real", INIT),
    Setting("init_vx", "auto", "m/s", "hip forward velocity; auto: v_gait_d", "real|auto", INIT),
    Setting("init_vz", 0.0, "m/s", "hip vertical velocity", "real", INIT),
    init_from_setting("the initial state of the settings above", INIT),
]

# Table 2 (cadence 110 steps/min throughout).
# what `--at` may change during a run (at a single-support start): the case's targets, the within-step
# and double-support controller constants and the between-step gains; not the initial state, the
# fall thresholds (cond_min among them) or the tolerances
CHANGEABLE = tuple(s.name for s in SETTINGS if s.group in (CASE, CTRL, DS) and s.name != "cond_min"
                   ) + ("kp_step", "kd_step")

CASES = {
    "case1": {"v_gait_d": 0.8, "q_T_d": 0.0, "Ldot_st_ankle_v_d": 0.2},
    "case2": {"v_gait_d": 0.9, "q_T_d": 0.0, "Ldot_st_ankle_v_d": 0.2},
    "case3": {"v_gait_d": 1.0, "q_T_d": 0.0, "Ldot_st_ankle_v_d": 0.2},
    "case4": {"v_gait_d": 0.9, "q_T_d": 0.1, "Ldot_st_ankle_v_d": 0.2},
    "case5": {"v_gait_d": 0.9, "q_T_d": 0.2, "Ldot_st_ankle_v_d": 0.2},
    "case6": {"v_gait_d": 0.9, "q_T_d": 0.0, "Ldot_st_ankle_v_d": 0.1},
    "case7": {"v_gait_d": 0.9, "q_T_d": 0.0, "Ldot_st_ankle_v_d": 0.3},
}
assert all(math.isfinite(v) for case in CASES.values() for v in case.values())


def start(s: dict) -> dict:
    """The initial state's settings with `auto` resolved: the toes a desired step apart, the hip
    moving forward at the desired gait velocity (so that the start follows the gait's settings)."""
    separation = s["v_gait_d"] / (s["cad_gait_d"] / 60.0) if s["init_separation"] == "auto" else s["init_separation"]
    rear = separation / 2 + s["init_hip_ahead"]  # the rear toe's distance behind the hip
    auto = {"init_separation": separation, "init_vx": s["v_gait_d"],
            "init_hip_z": math.sqrt(max((0.99 * s["L_leg_nominal"]) ** 2 - rear ** 2, 0.0))}
    return {k: (auto[k] if v == "auto" else v) for k, v in s.items() if k.startswith("init_")}
