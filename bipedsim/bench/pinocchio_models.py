"""Both bipeds built independently in Pinocchio, for comparison with the generated code.

Pinocchio uses relative joint angles and 3-D rigid bodies: the olensek8 plane is x-z
with revolute joints about +y (a positive rotation tilts +z towards +x, i.e. the
paper's clockwise-forward angle), the braun7 plane is x-y with joints about +z
(counter-clockwise).  The floating base is two prismatic joints.  Our coordinates map
linearly onto Pinocchio's, q_pin = T q (+ 0), so M = T^T M_pin T, C qd + G = T^T nle,
and J = J_pin T.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass
class PinModel:
    model: pin.Model
    data: pin.Data
    T: np.ndarray  # q_pin = T q
    plane: tuple[int, int]  # world axes of our (horizontal, vertical)
    frames: dict[str, int]

    def q_pin(self, q):
        return self.T @ q

    def mass_matrix(self, q):
        M = pin.crba(self.model, self.data, self.q_pin(q))
        M = np.triu(M) + np.triu(M, 1).T
        return self.T.T @ M @ self.T

    def bias_forces(self, q, qd):
        return self.T.T @ pin.nonLinearEffects(self.model, self.data, self.q_pin(q), self.T @ qd)

    def generalized_force_pin(self, Q):
        """Our generalized force Q as Pinocchio's (the same power: tau_pin = T^-T Q)."""
        return np.linalg.solve(self.T.T, Q)

    def aba_derivatives(self, q, qd, Q):
        """d qdd / d (q, qd) of the unconstrained dynamics under the generalized force Q, by
        Pinocchio's computeABADerivatives, in our coordinates."""
        Tinv = np.linalg.inv(self.T)
        pin.computeABADerivatives(self.model, self.data, self.q_pin(q), self.T @ qd, self.generalized_force_pin(Q))
        return np.hstack([Tinv @ self.data.ddq_dq @ self.T, Tinv @ self.data.ddq_dv @ self.T])

    def point_position(self, name, q):
        pin.framesForwardKinematics(self.model, self.data, self.q_pin(q))
        return self.data.oMf[self.frames[name]].translation[list(self.plane)]

    def point_jacobian(self, name, q):
        J = pin.computeFrameJacobian(self.model, self.data, self.q_pin(q), self.frames[name],
                                     pin.LOCAL_WORLD_ALIGNED)
        return J[list(self.plane)] @ self.T

    def point_jacobian_dot_qd(self, name, q, qd):
        nv = self.model.nv
        pin.forwardKinematics(self.model, self.data, self.q_pin(q), self.T @ qd, np.zeros(nv))
        pin.updateFramePlacements(self.model, self.data)
        a = pin.getFrameClassicalAcceleration(self.model, self.data, self.frames[name], pin.LOCAL_WORLD_ALIGNED)
        return a.linear[list(self.plane)]


def _inertia(mass, com3, I_axis):
    return pin.Inertia(mass, np.asarray(com3, float), np.eye(3) * I_axis)


def _se3(p):
    return pin.SE3(np.eye(3), np.asarray(p, float))


class _Builder:
    def __init__(self, n_ours, plane, gravity3):
        self.model = pin.Model()
        self.model.gravity = pin.Motion(np.asarray(gravity3, float), np.zeros(3))
        self.rows = []  # one row of T per pin joint
        self.n = n_ours
        self.plane = plane
        self.frames = {}

    def joint(self, parent, jmodel, placement, name, row):
        jid = self.model.addJoint(parent, jmodel, _se3(placement), name)
        r = np.zeros(self.n)
        for k, c in row.items():
            r[k] += c
        self.rows.append(r)
        return jid

    def body(self, jid, mass, com3, I_axis):
        self.model.appendBodyToJoint(jid, _inertia(mass, com3, I_axis), pin.SE3.Identity())

    def frame(self, name, jid, p):
        self.frames[name] = self.model.addFrame(pin.Frame(name, jid, _se3(p), pin.FrameType.OP_FRAME))

    def done(self):
        return PinModel(self.model, self.model.createData(), np.array(self.rows), self.plane, self.frames)


def olensek8(params: dict, coordinates) -> PinModel:
    c = {k: i for i, k in enumerate(coordinates)}
    P = params
    a = np.radians(P["slope_deg"])
    g = P["gravity"]
    b = _Builder(len(coordinates), (0, 2), (-g * np.sin(a), 0.0, -g * np.cos(a)))
    jx = b.joint(0, pin.JointModelPX(), [0, 0, 0], "base_x", {c["xH"]: 1})
    b.body(jx, 0.0, [0, 0, 0], 0.0)
    hip = b.joint(jx, pin.JointModelPZ(), [0, 0, 0], "base_z", {c["zH"]: 1})
    b.body(hip, P["hip_mass"], [0, 0, 0], 0.0)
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


def braun7(params: dict, coordinates) -> PinModel:
    c = {k: i for i, k in enumerate(coordinates)}
    P = params
    a = np.radians(P["slope_deg"])
    g = P["gravity"]
    b = _Builder(len(coordinates), (0, 1), (-g * np.sin(a), -g * np.cos(a), 0.0))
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


BUILDERS = {"olensek8": olensek8, "braun7": braun7}
