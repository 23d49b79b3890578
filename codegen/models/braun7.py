"""braun7: the seven-link biped of Braun & Goldfarb (IROS 2009), Table I (Winter).

Coordinates q = [x, y, theta, theta1..theta6]: (x, y) the upper body's mass centre,
which sits on the upper-body axis at l_c1 from the hip; theta the upper body;
theta1..theta3 right thigh, shank, foot; theta4..theta6 left.  Angles are absolute,
counter-clockwise from the forward horizontal, of the vectors hip->body, knee->hip,
ankle->knee and the sole heel->toe: standing upright is theta = theta_thigh =
theta_shank = 90 deg, foot 0.  Torques u = [u1..u6] (right hip, knee, ankle, left hip,
knee, ankle) are positive in the direction of their joint angle (child minus parent).
Parameters are the segment values for body height L = 1.8 m and mass M = 75 kg;
inertias I = m r^2.
"""

from ..multibody import Body, ConstraintSet, Joint, Parameter, PlanarModel

HEIGHT, MASS = 1.8, 75.0
#            l/L    lc/l   m/M     r/l
TABLE_I = {
    "upper_body": (0.288, 0.626, 0.6780, 0.496),
    "thigh": (0.245, 0.433, 0.1000, 0.323),
    "shank": (0.246, 0.433, 0.0465, 0.302),
    "foot": (0.152, 0.250, 0.0145, 0.475),
}
FOOT_TOE, FOOT_HEEL, ANKLE_HEIGHT = 0.75, 0.25, 0.039  # a/l4, b/l4, h/L


def _segment(kind, what):
    l_L, lc_l, m_M, r_l = TABLE_I[kind]
    length, mass = l_L * HEIGHT, m_M * MASS
    return [
        Parameter(f"{kind}_mass", mass, "kg", f"{what} mass", "positive"),
        Parameter(f"{kind}_length", length, "m", f"{what} length", "positive"),
        Parameter(f"{kind}_com", lc_l * length, "m", f"{what} mass centre, from its proximal joint", "real"),
        Parameter(f"{kind}_inertia", mass * (r_l * length) ** 2, "kg m^2",
                  f"{what} inertia about its mass centre", "nonnegative"),
    ]


def _foot():
    l_L, lc_l, m_M, r_l = TABLE_I["foot"]
    length, mass = l_L * HEIGHT, m_M * MASS
    return [
        Parameter("foot_mass", mass, "kg", "foot mass", "positive"),
        Parameter("foot_inertia", mass * (r_l * length) ** 2, "kg m^2",
                  "foot inertia about its mass centre", "nonnegative"),
        Parameter("foot_toe", FOOT_TOE * length, "m", "toe ahead of the ankle, along the sole (a)", "positive"),
        Parameter("foot_heel", FOOT_HEEL * length, "m", "heel behind the ankle, along the sole (b)", "positive"),
        Parameter("ankle_height", ANKLE_HEIGHT * HEIGHT, "m", "ankle above the sole (h)", "positive"),
        # l_c4 = 0.25 l4 from the heel puts the mass centre right above the heel-to-ankle
        # offset b = 0.25 l4, i.e. under the ankle; we keep it at ankle height (docs/).
        Parameter("foot_com_along", lc_l * length - FOOT_HEEL * length, "m",
                  "foot mass centre from the ankle, along the sole", "real", ("foot_com", 0)),
        Parameter("foot_com_normal", 0.0, "m",
                  "foot mass centre from the ankle, along the sole's normal", "real", ("foot_com", 1)),
    ]


PARAMETERS = (
    *_segment("upper_body", "upper body (hip to head)"),
    *_segment("thigh", "thigh"),
    *_segment("shank", "shank"),
    *_foot(),
    Parameter("gravity", 9.81, "m/s^2", "gravitational acceleration", "nonnegative"),
    Parameter("slope_deg", 0.0, "deg", "ground slope, positive uphill", "real"),
)


def _model() -> PlanarModel:
    s = {p.name: p.symbol for p in PARAMETERS}

    def leg(side, first):
        t = [f"theta{first + i}" for i in range(3)]
        sole = -s["ankle_height"]
        return [
            Body(f"{side}_thigh", t[0], "hip", s["thigh_mass"], s["thigh_inertia"],
                 (-s["thigh_com"], 0), {f"{side}_knee": (-s["thigh_length"], 0)}),
            Body(f"{side}_shank", t[1], f"{side}_knee", s["shank_mass"], s["shank_inertia"],
                 (-s["shank_com"], 0), {f"{side}_ankle": (-s["shank_length"], 0)}),
            Body(f"{side}_foot", t[2], f"{side}_ankle", s["foot_mass"], s["foot_inertia"],
                 (s["foot_com_along"], s["foot_com_normal"]),
                 {f"{side}_toe": (s["foot_toe"], sole), f"{side}_heel": (-s["foot_heel"], sole)}),
        ]

    bodies = (
        Body("upper_body", "theta", "upper_body_com", s["upper_body_mass"], s["upper_body_inertia"], (0, 0),
             {"hip": (-s["upper_body_com"], 0),
              "upper_body_top": (s["upper_body_length"] - s["upper_body_com"], 0)}),
        *leg("right", 1),
        *leg("left", 4),
    )
    joints = tuple(
        Joint(f"u{3 * k + i + 1}", parent, child)
        for k, side in enumerate(("right", "left"))
        for i, (parent, child) in enumerate(
            (("upper_body", f"{side}_thigh"), (f"{side}_thigh", f"{side}_shank"), (f"{side}_shank", f"{side}_foot")))
    )
    flat = lambda side: ((f"{side}_heel", "x"), (f"{side}_heel", "z"), (f"{side}_toe", "z"))  # noqa: E731
    return PlanarModel(
        name="braun7",
        title="Braun & Goldfarb (2009): 7 links, 9 coordinates, 6 torques",
        convention="horizontal_ccw",
        coordinates=("x", "y", "theta", "theta1", "theta2", "theta3", "theta4", "theta5", "theta6"),
        base=("upper_body_com", "x", "y"),
        bodies=bodies,
        joints=joints,
        parameters=PARAMETERS,
        constraint_sets=(
            ConstraintSet("right_flat", flat("right")),
            ConstraintSet("left_flat", flat("left")),
            ConstraintSet("double_flat", flat("right") + flat("left")),
        ),
    )


MODEL = _model()
