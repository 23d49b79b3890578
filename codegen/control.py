"""Input-output linearizing control of a constrained phase, generated symbolically.

A controlled phase is a constraint set (the contacts held) and outputs:

* kinematic outputs y = h(q, t, c) of relative degree two, with their references folded
  in (c: values frozen at phase start, desired values, polynomial coefficients, gains);
* force outputs: a constraint force row lambda_j that must follow a reference r(t, c)
  (relative degree zero: lambda is affine in u).

Under the phase's constraints the accelerations are affine in the torques,
q_dd = f(x) + g(x) u, lambda = lambda_0(x) + Lambda(x) u (Schur complement on the sparse
LDL^T of M).  The Lie derivatives, with the references' time derivatives, are

    L_f h     = dh/dq qd + dh/dt
    L_f^2 h   = dh/dq f + d(L_f h)/dq qd + d(L_f h)/dt
    L_g L_f h = dh/dq g                                     (the decoupling matrix)

dh/dq and the drift terms are derived with sympy; f and g are numeric-form SX.  The
feedback is eq. (26) of Olensek & Matjacic, L_g L_f h u = -(L_f^2 h + K_D L_f h + K_P h),
stacked with the force rows Lambda_j u = r_j - lambda_0j; a square system is solved
by QR (its conditioning reported as min|R_ii| / max|R_ii|), a wide one by the
minimum-norm (right pseudo-) inverse A^T (A A^T)^-1, eq. (27) with the erratum of (28).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs
import sympy as sp

TIME = sp.Symbol("t", real=True)
CONDITION = sp.Symbol("decoupling_condition", real=True)


def force_symbol(row: int) -> sp.Symbol:
    """Placeholder for the phase's constraint force row `row` in guard expressions."""
    return sp.Symbol(f"lambda_{row}", real=True)


@dataclass(frozen=True)
class ControlledPhase:
    name: str
    constraint_set: str
    params: tuple[str, ...]  # names of the controller parameter vector c
    outputs: tuple[tuple[str, sp.Expr], ...]  # (name, h(q, t, c))
    gains: tuple[tuple[sp.Expr, sp.Expr], ...]  # (K_P, K_D) per kinematic output, in c
    force_outputs: tuple[tuple[str, int, sp.Expr], ...] = ()  # (name, lambda row, r(t, c))
    guards: tuple[tuple[str, sp.Expr], ...] = ()  # in q, qd, t, c, lambda_j, CONDITION

    def symbol(self, name: str) -> sp.Symbol:
        if name not in self.params:
            raise KeyError(f"{self.name}: no controller parameter {name!r}")
        return sp.Symbol(name, real=True)


def param_symbols(names) -> dict[str, sp.Symbol]:
    return {k: sp.Symbol(k, real=True) for k in names}


def lie_derivatives(h: sp.Matrix, q: sp.Matrix, qd: sp.Matrix):
    """dh/dq, L_f h (= y_dot) and the drift part of y_ddot (all but dh/dq q_dd)."""
    H = h.jacobian(q)
    dh = H * qd + h.diff(TIME)
    drift = dh.jacobian(q) * qd + dh.diff(TIME)
    return H, dh, drift


def solve_square(A: cs.SX, c: cs.SX):
    """x = A^-1 c by Householder-free QR (Gram-Schmidt in SX) and back substitution."""
    Q, R = cs.qr(A)
    y = Q.T @ c
    n = A.shape[0]
    x = [None] * n
    for i in reversed(range(n)):
        s = y[i]
        for j in range(i + 1, n):
            s = s - R[i, j] * x[j]
        x[i] = s / R[i, i]
    diag = cs.fabs(cs.diag(R))
    return cs.vertcat(*x), cs.mmin(diag) / cs.mmax(diag)


def solve_min_norm(A: cs.SX, c: cs.SX):
    """Minimum-norm x with A x = c for a wide A: x = A^T (A A^T)^-1 c."""
    AAT = cs.sparsify(A @ A.T)
    D, LT, perm = cs.ldl(AAT, True)
    d = cs.fabs(D)
    return A.T @ cs.ldl_solve(c, D, LT, perm), cs.sqrt(cs.mmin(d) / cs.mmax(d))
