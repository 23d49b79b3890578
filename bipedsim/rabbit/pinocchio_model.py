"""RABBIT built independently in Pinocchio (relative joints, 3-D bodies), for the tests and the bench.

The plane is x-z with revolute joints about +y (a positive rotation tilts +z towards +x: the
spec's clockwise-forward angles); the floating base is two prismatic joints at the hip, the
torso and both femurs hang from it by their absolute angles, each tibia from its femur by the
knee angle q_tibia - q_femur.  bipedsim.bench.pinocchio_models maps our coordinates.
"""

from __future__ import annotations

import pinocchio as pin

from ..bench.pinocchio_models import Builder, PinModel


def rabbit(params: dict, coordinates) -> PinModel:
    c = {k: i for i, k in enumerate(coordinates)}
    P = params
    b, hip = Builder.floating_base(P, coordinates, "x_hip", "z_hip")
    b.frame("hip", hip, [0, 0, 0])
    tor = b.joint(hip, pin.JointModelRY(), [0, 0, 0], "torso", {c["q_torso"]: 1})
    b.body(tor, P["torso_mass"], [0, 0, P["torso_com"]], P["torso_inertia"])
    b.frame("torso_top", tor, [0, 0, P["torso_length"]])
    b.frame("torso_com", tor, [0, 0, P["torso_com"]])
    for side in ("left", "right"):
        lf, lt = P["femur_length"], P["tibia_length"]
        fe = b.joint(hip, pin.JointModelRY(), [0, 0, 0], f"{side}_hip", {c[f"q_{side}_femur"]: 1})
        b.body(fe, P["femur_mass"], [0, 0, -P["femur_com"]], P["femur_inertia"])
        b.frame(f"{side}_knee", fe, [0, 0, -lf])
        b.frame(f"{side}_femur_com", fe, [0, 0, -P["femur_com"]])
        ti = b.joint(fe, pin.JointModelRY(), [0, 0, -lf], f"{side}_knee_j",
                     {c[f"q_{side}_tibia"]: 1, c[f"q_{side}_femur"]: -1})
        b.body(ti, P["tibia_mass"], [0, 0, -P["tibia_com"]], P["tibia_inertia"])
        for point in ("toe", "ankle", "heel"):  # a point foot: the three coincide
            b.frame(f"{side}_{point}", ti, [0, 0, -lt])
        b.frame(f"{side}_tibia_com", ti, [0, 0, -P["tibia_com"]])
    return b.done()
