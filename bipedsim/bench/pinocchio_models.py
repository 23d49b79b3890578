"""The models built independently in Pinocchio, for comparison with the generated code.

Each model's build lives beside its walker (bipedsim/<walker>/pinocchio_model.py, named by its
TABLES.pinocchio); here is what they share.  Pinocchio uses relative joint angles and 3-D rigid
bodies, the floating base is two prismatic joints.  Our coordinates map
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


class Builder:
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

    @classmethod
    def floating_base(cls, params: dict, coordinates, x: str, z: str, base_mass: float = 0.0):
        """A builder for a planar floating base: prismatic x and z joints on coordinates x, z in
        the x-z plane, gravity tilted by slope_deg; returns (builder, the base's joint id)."""
        c = {k: i for i, k in enumerate(coordinates)}
        a, g = np.radians(params["slope_deg"]), params["gravity"]
        b = cls(len(coordinates), (0, 2), (-g * np.sin(a), 0.0, -g * np.cos(a)))
        jx = b.joint(0, pin.JointModelPX(), [0, 0, 0], "base_x", {c[x]: 1})
        b.body(jx, 0.0, [0, 0, 0], 0.0)
        base = b.joint(jx, pin.JointModelPZ(), [0, 0, 0], "base_z", {c[z]: 1})
        b.body(base, base_mass, [0, 0, 0], 0.0)
        return b, base


def builder(name: str):
    """The independent Pinocchio build of model `name`, kept beside its walker (its TABLES.pinocchio)."""
    from ..walkers import walker_of_model

    return walker_of_model(name).TABLES.pinocchio_builder()
