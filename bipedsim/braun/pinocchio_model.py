"""braun7 built independently in Pinocchio, for comparison with the generated code.

Built from the same tables as the spec but by Pinocchio's rules (relative joint angles, 3-D
rigid bodies; bipedsim/bench/pinocchio_models.py has the shared builder): the plane is x-y with joints about +z (counter-clockwise).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..bench.pinocchio_models import Builder, PinModel


def build(params: dict, coordinates) -> PinModel:
    c = {k: i for i, k in enumerate(coordinates)}
    P = params
    a = np.radians(P["slope_deg"])
    g = P["gravity"]
    b = Builder(len(coordinates), (0, 1), (-g * np.sin(a), -g * np.cos(a), 0.0))
    jx = b.joint(0, pin.JointModelPX(), [0, 0, 0], "base_x", {c["x"]: 1})
    b.body(jx, 0.0, [0, 0, 0], 0.0)
    jy = b.joint(jx, pin.JointModelPY(), [0, 0, 0], "base_y", {c["y"]: 1})
    b.body(jy, 0.0, [0, 0, 0], 0.0)
    ub = b.joint(jy, pin.JointModelRZ(), [0, 0, 0], "upper_body", {c["theta"]: 1})
    b.body(ub, P["upper_body_mass"], [0, 0, 0], P["upper_body_inertia"])
    hip = [-P["upper_body_com"], 0, 0]
    b.frame("hip", ub, hip)
    b.frame("upper_body_com", ub, [0, 0, 0])
    for side, first in (("right", 1), ("left", 4)):
        t1, t2, t3 = (c[f"theta{first + i}"] for i in range(3))
        th = b.joint(ub, pin.JointModelRZ(), hip, f"{side}_hip", {t1: 1, c["theta"]: -1})
        b.body(th, P["thigh_mass"], [-P["thigh_com"], 0, 0], P["thigh_inertia"])
        b.frame(f"{side}_knee", th, [-P["thigh_length"], 0, 0])
        sh = b.joint(th, pin.JointModelRZ(), [-P["thigh_length"], 0, 0], f"{side}_knee_j", {t2: 1, t1: -1})
        b.body(sh, P["shank_mass"], [-P["shank_com"], 0, 0], P["shank_inertia"])
        b.frame(f"{side}_ankle", sh, [-P["shank_length"], 0, 0])
        ft = b.joint(sh, pin.JointModelRZ(), [-P["shank_length"], 0, 0], f"{side}_ankle_j", {t3: 1, t2: -1})
        b.body(ft, P["foot_mass"], [P["foot_com_along"], P["foot_com_normal"], 0], P["foot_inertia"])
        b.frame(f"{side}_toe", ft, [P["foot_toe"], -P["ankle_height"], 0])
        b.frame(f"{side}_heel", ft, [-P["foot_heel"], -P["ankle_height"], 0])
    return b.done()
