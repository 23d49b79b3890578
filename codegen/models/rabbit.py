"""rabbit: the five-link planar biped RABBIT (Chevallereau et al. 2003; Westervelt et al. 2007).

Coordinates q = (q_torso, q_left_femur, q_left_tibia, q_right_femur, q_right_tibia, x_hip, z_hip):
absolute angles from the upward vertical, positive clockwise (forward tilt with x forward),
of the segment vectors pointing up the chain (toe->knee, knee->hip, hip->torso top), and
the hip's position.  Standing straight: every angle 0.  The papers use relative angles
with the stance leg first; absolute angles and a floating base keep the mass matrix sparse
and let one spec serve both stances (the walker swaps the legs' roles at impact).
Torques u = (u_left_hip, u_left_knee, u_right_hip, u_right_knee): hip between torso
(parent) and femur, knee between femur and tibia; positive on the child segment.
Point feet: `left_toe`, `right_toe` are the tibias' lower ends; `<side>_ankle` and `<side>_heel`
name the same point (the names every model has, SPEC.md §3).
Mass centres measured from each segment's proximal joint (the hip for torso and femur,
the knee for the tibia): up the torso, down the femur and tibia.
"""

from ..multibody import Body, ConstraintSet, Joint, Parameter, PlanarModel


def _segment(kind, mass, length, com, inertia, what, where):
    return [
        Parameter(f"{kind}_mass", mass, "kg", f"{what} mass", "positive"),
        Parameter(f"{kind}_length", length, "m", f"{what} length", "positive"),
        Parameter(f"{kind}_com", com, "m", f"{what} mass centre, from {where}", "real"),
        Parameter(f"{kind}_inertia", inertia, "kg m^2", f"{what} inertia about its mass centre", "nonnegative"),
    ]


PARAMETERS = (  # Chevallereau et al. (2003), Table 1; Westervelt et al. (2007), Table 6.3
    *_segment("torso", 12.0, 0.625, 0.2, 1.33, "torso", "the hip, upwards"),
    *_segment("femur", 6.8, 0.4, 0.163, 0.47, "femur", "the hip, downwards"),
    *_segment("tibia", 3.2, 0.4, 0.128, 0.2, "tibia", "the knee, downwards"),
    Parameter("gravity", 9.81, "m/s^2", "gravitational acceleration", "nonnegative"),
    Parameter("slope_deg", 0.0, "deg", "ground slope, positive uphill", "real"),
)


def _model() -> PlanarModel:
    s = {p.name: p.symbol for p in PARAMETERS}

    def leg(side):
        # segment vectors point up: going down from a joint is -length along the axis
        return [
            Body(f"{side}_femur", f"q_{side}_femur", "hip", s["femur_mass"], s["femur_inertia"],
                 (-s["femur_com"], 0), {f"{side}_knee": (-s["femur_length"], 0)}),
            Body(f"{side}_tibia", f"q_{side}_tibia", f"{side}_knee", s["tibia_mass"], s["tibia_inertia"],
                 (-s["tibia_com"], 0), {f"{side}_{point}": (-s["tibia_length"], 0)  # a point foot: the
                                        for point in ("toe", "ankle", "heel")}),  # names scripts rely on
        ]

    bodies = (
        Body("torso", "q_torso", "hip", s["torso_mass"], s["torso_inertia"], (s["torso_com"], 0),
             {"torso_top": (s["torso_length"], 0)}),
        *leg("left"),
        *leg("right"),
    )
    joints = tuple(j for side in ("left", "right") for j in (
        Joint(f"u_{side}_hip", "torso", f"{side}_femur"), Joint(f"u_{side}_knee", f"{side}_femur", f"{side}_tibia")))
    return PlanarModel(
        name="rabbit",
        title="RABBIT (Chevallereau et al. 2003): 5 links, 7 coordinates, 4 torques, point feet",
        convention="vertical_cw",
        coordinates=("q_torso", "q_left_femur", "q_left_tibia", "q_right_femur", "q_right_tibia", "x_hip", "z_hip"),
        base=("hip", "x_hip", "z_hip"),
        bodies=bodies,
        joints=joints,
        parameters=PARAMETERS,
        constraint_sets=tuple(ConstraintSet(f"{side}_stance", ((f"{side}_toe", "x"), (f"{side}_toe", "z")))
                              for side in ("left", "right")),
    )


MODEL = _model()
