"""Lagrangian derivation of a planar multibody model with sympy.

With absolute angles every body's angular velocity is one coordinate rate, so

    T = sum_b (1/2 m_b |v_b|^2 + 1/2 I_b theta_b_dot^2) + sum_pm 1/2 m |v|^2
    M = d^2 T / dqd^2 = sum_b (m_b Jc_b^T Jc_b + I_b e_b e_b^T) + ...
    C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k   (Christoffel)
    G = dV/dq,   V = sum m g (sin(alpha) x + cos(alpha) z)

so that M qdd + C qd + G = B u + J^T lambda.  The ground slope alpha tilts gravity in
the ground-aligned world frame (x along the ground, z normal to it); alpha > 0 is
uphill.  No entry is simplified with trigsimp and M is never inverted: the generated
code keeps the mass-matrix form and solves it numerically (see export.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .multibody import PlanarModel, body_frames, symbols_of


@dataclass
class Derivation:
    model: PlanarModel
    q: sp.Matrix
    qd: sp.Matrix
    u: sp.Matrix
    p: sp.Matrix
    mass_matrix: sp.Matrix
    coriolis_matrix: sp.Matrix
    gravity_forces: sp.Matrix
    input_matrix: sp.Matrix
    kinetic_energy: sp.Expr
    potential_energy: sp.Expr
    total_mass: sp.Expr
    point_names: tuple[str, ...]
    point_positions: sp.Matrix  # 2 x n_points
    point_jacobians: tuple[sp.Matrix, ...]  # one 2 x n per point

    @property
    def bias_forces(self) -> sp.Matrix:
        return self.coriolis_matrix * self.qd + self.gravity_forces

    def point_index(self, name: str) -> int:
        return self.point_names.index(name)


def derive(model: PlanarModel) -> Derivation:
    q, qd, p, coord = symbols_of(model)
    n = model.n
    u = sp.Matrix([sp.Symbol(j.name, real=True) for j in model.joints])
    points, coms = body_frames(model, coord)
    g = model.parameter("gravity")
    alpha = model.parameter("slope_deg") * sp.pi / 180
    up = sp.Matrix([sp.sin(alpha), sp.cos(alpha)])  # minus the unit gravity direction

    masses = [(body.mass, coms[body.name]) for body in model.bodies]
    masses += [(pm.mass, points[pm.point]) for pm in model.point_masses]
    total_mass = sp.Add(*[m for m, _ in masses])
    com = sum((m * r for m, r in masses), sp.zeros(2, 1)) / total_mass

    M = sp.zeros(n, n)
    T = sp.S.Zero
    V = sp.S.Zero
    for m, r in masses:
        J = r.jacobian(q)
        M += m * (J.T * J)
        V += m * g * (up.T * r)[0]
    for body in model.bodies:
        k = model.coordinates.index(body.angle)
        M[k, k] += body.inertia
    M = M.applyfunc(sp.expand)
    T = sp.expand((qd.T * M * qd)[0] / 2)

    dM = [M.diff(q[k]) for k in range(n)]
    C = sp.zeros(n, n)
    for i in range(n):
        for j in range(n):
            C[i, j] = sp.Add(*[
                (dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * qd[k] / 2 for k in range(n)
            ])
    G = sp.Matrix([V]).jacobian(q).T

    B = sp.zeros(n, len(model.joints))
    bodies = {b.name: b for b in model.bodies}
    for c, joint in enumerate(model.joints):
        B[model.coordinates.index(bodies[joint.child].angle), c] += 1
        B[model.coordinates.index(bodies[joint.parent].angle), c] -= 1

    named = dict(points)
    named.update({f"{name}_com": r for name, r in coms.items() if f"{name}_com" not in named})
    named["com"] = com
    names = tuple(named)
    P = sp.Matrix.hstack(*[named[k] for k in names])
    Js = tuple(named[k].jacobian(q) for k in names)
    return Derivation(model, q, qd, u, p, M, C, G, B, T, V, total_mass, names, P, Js)


def velocities(d: Derivation) -> sp.Matrix:
    """Velocity of every named point, 2 x n_points."""
    return sp.Matrix.hstack(*[J * d.qd for J in d.point_jacobians])


def jacobian_dot_qd(d: Derivation) -> sp.Matrix:
    """J_dot qd of every named point, 2 x n_points: d(J qd)/dq qd."""
    return sp.Matrix.hstack(*[(J * d.qd).jacobian(d.q) * d.qd for J in d.point_jacobians])
