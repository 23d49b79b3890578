"""olensek8: the eight-segment biped of Olensek & Matjacic (2010), Table 1.

Coordinates q = (qL1, qL2, qL3, qR1, qR2, qR3, qP, qT, xH, zH): absolute angles from
the upward vertical, positive clockwise (forward tilt), of the segment vectors that
point up the chain (toe->ankle, ankle->knee, knee->hip, hip->lumbar, lumbar->torso
top); (xH, zH) the hip.  Standing upright with the foot flat: q1 = -90 deg, the rest 0.
Torques u = (TL1, TL2, TL3, TR1, TR2, TR3, TT): ankle, knee, hip, lumbar; T_i acts
positively on segment i (foot, shank, thigh, torso) and negatively on the one above.
Mass centres at the segment midpoints (the paper's point masses), exposed as
`<segment>_com` (metres from the lower end along the segment).
"""

from ..multibody import Body, ConstraintSet, Joint, Parameter, PlanarModel, PointMass


def _segment(kind, mass, length, inertia, what):
    return [
        Parameter(f"{kind}_mass", mass, "kg", f"{what} mass", "positive"),
        Parameter(f"{kind}_length", length, "m", f"{what} length", "positive"),
        Parameter(f"{kind}_inertia", inertia, "kg m^2", f"{what} inertia about its mass centre", "nonnegative"),
        Parameter(f"{kind}_com", length / 2, "m", f"{what} mass centre, from its lower end", "real"),
    ]


PARAMETERS = (
    *_segment("foot", 1.0, 0.15, 0.2, "foot (toe to ankle)"),
    *_segment("shank", 5.0, 0.5, 0.6, "shank"),
    *_segment("thigh", 7.0, 0.5, 0.8, "thigh"),
    Parameter("hip_mass", 10.0, "kg", "point mass at the hip joint", "positive"),
    *_segment("pelvis", 7.0, 0.15, 0.8, "pelvis (hip to lumbar)"),
    *_segment("torso", 35.0, 0.4, 3.0, "torso (lumbar to top)"),
    Parameter("gravity", 9.81, "m/s^2", "gravitational acceleration", "nonnegative"),
    Parameter("slope_deg", 0.0, "deg", "ground slope, positive uphill", "real"),
)


def _model() -> PlanarModel:
    s = {p.name: p.symbol for p in PARAMETERS}

    def leg(side, tag):
        # Each segment vector points up the chain, so going down from the hip the
        # lower joint sits at -length along the axis; the mass centre at com - length.
        return [
            Body(f"{side}_thigh", f"q{tag}3", "hip", s["thigh_mass"], s["thigh_inertia"],
                 (s["thigh_com"] - s["thigh_length"], 0), {f"{side}_knee": (-s["thigh_length"], 0)}),
            Body(f"{side}_shank", f"q{tag}2", f"{side}_knee", s["shank_mass"], s["shank_inertia"],
                 (s["shank_com"] - s["shank_length"], 0), {f"{side}_ankle": (-s["shank_length"], 0)}),
            Body(f"{side}_foot", f"q{tag}1", f"{side}_ankle", s["foot_mass"], s["foot_inertia"],
                 (s["foot_com"] - s["foot_length"], 0), {f"{side}_toe": (-s["foot_length"], 0)}),
        ]

    bodies = (
        *leg("left", "L"),
        *leg("right", "R"),
        Body("pelvis", "qP", "hip", s["pelvis_mass"], s["pelvis_inertia"], (s["pelvis_com"], 0),
             {"lumbar": (s["pelvis_length"], 0)}),
        Body("torso", "qT", "lumbar", s["torso_mass"], s["torso_inertia"], (s["torso_com"], 0),
             {"torso_top": (s["torso_length"], 0)}),
    )
    joints = (
        Joint("TL1", "left_shank", "left_foot"),
        Joint("TL2", "left_thigh", "left_shank"),
        Joint("TL3", "pelvis", "left_thigh"),
        Joint("TR1", "right_shank", "right_foot"),
        Joint("TR2", "right_thigh", "right_shank"),
        Joint("TR3", "pelvis", "right_thigh"),
        Joint("TT", "pelvis", "torso"),
    )
    toe = lambda side: ((f"{side}_toe", "x"), (f"{side}_toe", "z"))  # noqa: E731
    return PlanarModel(
        name="olensek8",
        title="Olensek & Matjacic (2010): 8 segments, 10 coordinates, 7 torques",
        convention="vertical_cw",
        coordinates=("qL1", "qL2", "qL3", "qR1", "qR2", "qR3", "qP", "qT", "xH", "zH"),
        base=("hip", "xH", "zH"),
        bodies=bodies,
        joints=joints,
        parameters=PARAMETERS,
        point_masses=(PointMass("hip_mass", "hip", s["hip_mass"]),),
        # The foot is a rod from ankle to toe: its heel is the ankle end.
        aliases={"left_heel": "left_ankle", "right_heel": "right_ankle"},
        constraint_sets=(
            ConstraintSet("left_stance", toe("left")),
            ConstraintSet("right_stance", toe("right")),
            ConstraintSet("double_support", toe("left") + toe("right")),
        ),
    )


MODEL = _model()
