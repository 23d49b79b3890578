"""olensek8 built independently in Pinocchio, for comparison with the generated code.

Built from the same tables as the spec but by Pinocchio's rules (relative joint angles, 3-D
rigid bodies; bipedsim/bench/pinocchio_models.py has the shared builder): the plane is x-z with revolute joints about +y (a positive rotation tilts +z towards +x, i.e. the paper's clockwise-forward angle).
"""

from __future__ import annotations

import pinocchio as pin

from ..bench.pinocchio_models import Builder, PinModel


def build(params: dict, coordinates) -> PinModel:
    c = {k: i for i, k in enumerate(coordinates)}
    P = params
    b, hip = Builder.floating_base(P, coordinates, "xH", "zH", P["hip_mass"])
    b.frame("hip", hip, [0, 0, 0])
    pel = b.joint(hip, pin.JointModelRY(), [0, 0, 0], "hip_pelvis", {c["qP"]: 1})
    b.body(pel, P["pelvis_mass"], [0, 0, P["pelvis_com"]], P["pelvis_inertia"])
    b.frame("lumbar", pel, [0, 0, P["pelvis_length"]])
    tor = b.joint(pel, pin.JointModelRY(), [0, 0, P["pelvis_length"]], "lumbar", {c["qT"]: 1, c["qP"]: -1})
    b.body(tor, P["torso_mass"], [0, 0, P["torso_com"]], P["torso_inertia"])
    b.frame("torso_top", tor, [0, 0, P["torso_length"]])
    for side, s in (("left", "L"), ("right", "R")):
        l3, l2, l1 = P["thigh_length"], P["shank_length"], P["foot_length"]
        th = b.joint(hip, pin.JointModelRY(), [0, 0, 0], f"{side}_hip", {c[f"q{s}3"]: 1})
        b.body(th, P["thigh_mass"], [0, 0, P["thigh_com"] - l3], P["thigh_inertia"])
        b.frame(f"{side}_knee", th, [0, 0, -l3])
        sh = b.joint(th, pin.JointModelRY(), [0, 0, -l3], f"{side}_knee_j", {c[f"q{s}2"]: 1, c[f"q{s}3"]: -1})
        b.body(sh, P["shank_mass"], [0, 0, P["shank_com"] - l2], P["shank_inertia"])
        b.frame(f"{side}_ankle", sh, [0, 0, -l2])
        ft = b.joint(sh, pin.JointModelRY(), [0, 0, -l2], f"{side}_ankle_j", {c[f"q{s}1"]: 1, c[f"q{s}2"]: -1})
        b.body(ft, P["foot_mass"], [0, 0, P["foot_com"] - l1], P["foot_inertia"])
        b.frame(f"{side}_toe", ft, [0, 0, -l1])
    return b.done()
