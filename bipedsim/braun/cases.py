"""braun7 settings: Table II's gains per leg state, the three gaits, disturbances, the start.

Every value can be changed with `--set NAME=VALUE`; `python -m bipedsim params
braun-nominal` lists them.  Gains are per radian (k in N m/rad, b in N m s/rad),
angles in degrees; docs/modelling.md gives the reason for each default.
"""

from __future__ import annotations

from ..settings import SLOPE, TOLERANCE, Setting, init_from_setting

CTRL = "controller (eq. 8, Table II)"
CONTACT = "contact logic"
DIST = "disturbances and model changes"
INIT = "initial state"
SIM = "simulation"

STATES = (1, 2, 3, 4)
# Table II, per leg state: hip (thigh, inertial), knee, ankle; theta_l in state 4 is
# printed "-": its hip spring and damper are zero there, so the value never acts.
TABLE_II = {
    "k_hip": (750, 70, 70, 0), "k_knee": (30, 30, 0, 30), "k_ankle": (20, 20, 5, 5),
    "b_hip": (300, 1, 1, 0), "b_knee": (5, 5, 1, 5), "b_ankle": (15, 15, 1, 1),
    "theta_l": (68, 122, 122, 122), "theta_a": (0, 0, 10, 0),
}
_UNITS = {"k": ("N m/rad", "stiffness"), "b": ("N m s/rad", "damping"), "t": ("deg", "equilibrium angle")}
_JOINT = {"hip": "hip (absolute thigh angle)", "knee": "knee", "ankle": "ankle", "l": "thigh (theta_l)",
          "a": "ankle (theta_a, + toe up)"}

RELEASE_READINGS = ("desired", "physical", "physical_locked", "feasible")
DEFAULT_RELEASE = "desired"
INIT_CONTACTS = ("right_flat", "right_heel+left_toe", "both_flat", "right_flat+left_toe")
STATE_CHOICES = "1|2|3|4"
FEASIBLE_ONLY = ("contact_release", ("feasible",))


def _table_settings():
    out = []
    for key, values in TABLE_II.items():
        kind, joint = key.split("_", 1)
        unit, what = _UNITS[kind[0]]
        for s, v in zip(STATES, values):
            out.append(Setting(f"{key}_s{s}", float(v), unit, f"{_JOINT[joint]} {what}, leg state {s}", "real", CTRL))
    return out


SETTINGS = [
    Setting("k_body", 400.0, "N m/rad", "upper-body stiffness k_d1 (inertial frame)", "real", CTRL),
    Setting("b_body", 50.0, "N m s/rad", "upper-body damping b_d1", "real", CTRL),
    Setting("theta_b", 85.0, "deg", "upper-body equilibrium angle (90 = upright)", "real", CTRL),
    *_table_settings(),
    *[Setting(f"hip_rel_s{k}", 0.0, "-", f"hip spring frame in leg state {k}: 0 inertial (the paper), 1 the upper "
              "body's (on the hip joint angle, theta_l with the torso upright)", "real", CTRL) for k in STATES],
    Setting("contact_release", DEFAULT_RELEASE, "-",
            "when an active contact or knee stop releases: 'desired' (default: the reading that reproduces "
            "the paper, on the forces of the Q_d-driven motion, stance knee locked in state 1), 'physical' "
            "(its real force would pull), 'physical_locked' (real forces, stance knee locked in state 1), "
            "'feasible' (release as 'desired', torques of eq. (7) made physically feasible: the least eq. (5) error "
            "with no pulling real force and no sinking of a just-released item, a QP)",
            "|".join(RELEASE_READINGS), CONTACT),
    Setting("knee_latch", "1", "-", "under contact_release=feasible, '1': the stance knee's lock (knee_lock_states) "
            "holds through impacts, a mechanical latch that takes the impulse (reported: worst_pulling_knee_impulse); "
            "'0': in an impact the knee stop is unilateral like the ground", "1|0", CONTACT,
            only_under=FEASIBLE_ONLY),
    Setting("friction_limit", 0.0, "-", "under contact_release=feasible, a Coulomb friction coefficient the "
            "torques respect on each foot (|F_x| <= mu F_z); 0: none (the paper's no-slip contacts)", "nonnegative",
            CONTACT, only_under=FEASIBLE_ONLY),
    Setting("watch_omega", 50.0, "1/s", "under contact_release=feasible, an item released at rest may not come "
            "back faster than gap acceleration >= -w^2 gap - 2 w rate (>= 0 at zero gap: no sinking)", "positive",
            CONTACT, only_under=FEASIBLE_ONLY),
    Setting("inactive_check", "real", "-", "under contact_release=desired, which motion must not accelerate an "
            "inactive touching item into its gap: the real one or the Q_d-driven one", "real|desired", CONTACT,
            only_under=("contact_release", ("desired",))),
    Setting("knee_lock_states", "1", "-", "leg states in which the knee at its stop is a bilateral lock under "
            "the locked readings (desired, physical_locked)", "1|1,4|1,2|1,2,4", CONTACT),
    Setting("heel_strike_from", "3", "-", "a heel touching down returns the leg to state 1 from states 3 and 4 "
            "(Fig. 3: '3') or also from state 2 ('2': a heel re-touch after heel-off)", "3|2", CONTACT),
    Setting("release_force_heel", 0.0, "N", "an active heel releases when its normal force (real or desired, by "
            "contact_release) falls to this (0 as printed; > 0 an earlier heel-off, < 0 tolerates a pull)", "real",
            CONTACT),
    Setting("release_force_toe", 0.0, "N", "the same for an active toe", "real", CONTACT),
    Setting("gap_allowance", 1e-6, "m|rad", "an inactive item released at zero gap may sink this far before "
            "it counts as an impact", "positive", CONTACT),
    Setting("gap_tol", 2e-6, "m|rad", "an item within this gap counts as touching at an event", "positive", CONTACT),
    Setting("foot_com_reading", "centroid", "-", "where the foot's mass centre is (Table I leaves it open): "
            "'centroid' (default: of the triangle heel-toe-ankle, 4.6 cm ahead of and 4.7 cm below the ankle) or "
            "'model' (the braun7 model's foot_com, at the ankle); an explicit --set foot_com_along/_normal wins",
            "centroid|model", "model"),
    Setting("push_force", 0.0, "N", "horizontal push at the upper body's mass centre (+ forward)", "real", DIST),
    Setting("push_start", 5.0, "s", "push start time", "nonnegative", DIST),
    Setting("push_duration", 0.2, "s", "push duration", "nonnegative", DIST),
    Setting("slope_deg", 0.0, "deg", "ground slope, + uphill", "real", DIST, SLOPE),
    Setting("slope_start", 0.0, "s", "0: the slope from t = 0 (from rest on it); > 0: flat ground until the first "
            "heel strike after this time, then the slope grows to slope_deg over slope_steps heel strikes (the state "
            "kept relative to the ground)", "nonnegative", DIST),
    Setting("slope_steps", 1, "-", "heel strikes over which a slope change (slope_start > 0) grows in", "positive",
            DIST),
    Setting("mass_scale", 1.0, "-", "factor on every segment mass (and inertia)", "positive", DIST),
    Setting("length_scale", 1.0, "-", "factor on every length and offset (inertia by its square)", "positive", DIST),
    Setting("controller_mass_scale", 1.0, "-", "model error: the controller's model (eq. 7's M and A, the desired "
            "motion) has every segment mass (and inertia) of the plant times this; the plant keeps its own",
            "positive", DIST),
    Setting("controller_length_scale", 1.0, "-", "model error: the controller's model has every length and offset "
            "of the plant times this (inertia by its square)", "positive", DIST),
    *[Setting(f"init_{name}", 0.0, unit, f"printed q(0): {name}", "real", INIT)
      for name, unit in (("x", "m"), ("y", "m"), ("theta", "rad"), ("theta1", "rad"), ("theta2", "rad"),
                         ("theta3", "rad"), ("theta4", "rad"), ("theta5", "rad"), ("theta6", "rad"))],
    init_from_setting("the printed q(0) at rest (the paper)", INIT, "without the push and the slope, which then act "
                      "from t = 0 (from rest the feasible reading falls backwards, see docs/modelling.md)"),
    Setting("init_contacts", "right_flat", "-", "the contacts the printed q(0) is corrected onto",
            "|".join(INIT_CONTACTS), INIT),
    Setting("init_state_right", "1", "-", "right leg's state at t = 0 (Fig. 3)", STATE_CHOICES, INIT),
    Setting("init_state_left", "3", "-", "left leg's state at t = 0 (Fig. 3)", STATE_CHOICES, INIT),
    Setting("y_fall", 0.9, "m", "the upper body's mass centre below this height is a fall", "positive", SIM),
    Setting("stall_time", 3.0, "s", "no heel strike for this long ends a walking run as not walking", "positive",
            SIM),
    Setting("rtol", 1e-8, "-", "integrator relative tolerance", "positive", SIM, TOLERANCE),
    Setting("atol", 1e-9, "-", "integrator absolute tolerance", "positive", SIM, TOLERANCE),
    Setting("h_max", 0.01, "s", "largest integration step", "positive", SIM),
]

# what `--at` may change during a run (at a heel strike): the controller of eq. (8), Table II
# (the paper: "by changing k_d2 and theta_b ... transitions between different walking gaits")
CHANGEABLE = tuple(s.name for s in SETTINGS if s.group == CTRL)

# SPEC.md table (Figs. 4-6): k_d2 in state 1, theta_b and q(0) (rounded, q_dot(0) = 0).
_Q0 = {
    "braun-nominal": (0, 1.24, 1.5, 1.86, 1.86, 0, 1.23, 1.23, 0),
    "braun-fast": (0, 1.27, 1.57, 1.82, 1.78, 0.2, 1.31, 1.04, -0.35),
    "braun-slow": (0, 1.25, 1.3, 1.75, 1.75, 0, 1.2, 1.2, 0),
}
_NAMES = ("x", "y", "theta", "theta1", "theta2", "theta3", "theta4", "theta5", "theta6")
PAPER_SPEED = {"braun-nominal": 0.88, "braun-fast": 0.96, "braun-slow": 0.6}


def _case(q0, k_hip, theta_b, contacts, right, left):
    return {"k_hip_s1": float(k_hip), "theta_b": float(theta_b), "init_contacts": contacts,
            "init_state_right": right, "init_state_left": left,
            **{f"init_{k}": float(v) for k, v in zip(_NAMES, q0)}}


CASES = {
    # Fig. 4: "double support with both feet flat"; printed, the left foot is 1.3 cm up:
    # we keep it raised, in swing state 3 (both feet flat in state 1 stands still).
    "braun-nominal": _case(_Q0["braun-nominal"], 750, 85.0, "right_flat", "1", "3"),
    # Fig. 5: forward (right) heel and backward (left) toe on the ground.
    "braun-fast": _case(_Q0["braun-fast"], 800, 82.5, "right_heel+left_toe", "1", "2"),
    # Fig. 6: single support on the forward (right) foot, flat.
    "braun-slow": _case(_Q0["braun-slow"], 655, 87.5, "right_flat", "1", "3"),
}
