"""A small dense convex quadratic program, solved exactly by active sets.

    minimize  1/2 u^T H u - f^T u   subject to   C u >= d,

H symmetric positive definite (a few variables, a few constraints: the torques of a
walker and its contact forces).  The solution is unique; it is found by a primal-dual
active-set iteration from the unconstrained minimum, each iterate an exact solve of the
equality-constrained KKT system, and, should that iteration fail to settle, by
enumerating the working sets (at most 2^m for m constraints), so the result is the exact
optimum whenever the constraints are feasible.  When they are not (no u satisfies them
all), the least-violation answer of a quadratic penalty is returned and the violation
reported: the caller decides what an infeasible step means.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class QPResult:
    u: np.ndarray
    active: tuple[int, ...]  # constraints held with equality (the working set)
    multipliers: np.ndarray  # of the working set, >= 0 at the optimum
    violation: float  # max(d - C u, 0) over the constraints: 0 when feasible (up to round-off)
    exact: bool  # False: infeasible, the penalty's least-violation answer


def _kkt(H, f, C, d, W):
    """Minimizer of the quadratic with C_W u = d_W, and the multipliers (None if singular)."""
    n, k = H.shape[0], len(W)
    if k == 0:
        return np.linalg.solve(H, f), np.zeros(0)
    if k > n:
        return None
    Cw = C[list(W)]
    # H is positive definite, so K is nonsingular exactly when the rows C_W are independent
    if k > 1 and np.linalg.cond(Cw @ Cw.T) > 1e12:
        return None
    K = np.zeros((n + k, n + k))
    K[:n, :n], K[:n, n:], K[n:, :n] = H, -Cw.T, Cw
    try:
        sol = np.linalg.solve(K, np.concatenate([f, d[list(W)]]))
    except np.linalg.LinAlgError:
        return None
    return sol[:n], sol[n:]


def solve_qp(H, f, C, d, tol: float = 1e-9, max_iter: int = 50, start: tuple[int, ...] = ()) -> QPResult:
    """The exact minimizer of 1/2 u'Hu - f'u subject to C u >= d (see the module doc).

    Constraint rows are normalized, so `tol` is in the units of d / |C_i|.  `start`: a first
    working set (the previous solution's, in a sequence of nearby problems); the optimum does
    not depend on it, only the number of iterations does."""
    H, f = np.asarray(H, float), np.asarray(f, float)
    C, d = np.asarray(C, float).reshape(-1, H.shape[0]), np.asarray(d, float).ravel()
    m = C.shape[0]
    scale = np.linalg.norm(C, axis=1)
    scale[scale == 0] = 1.0
    Cn, dn = C / scale[:, None], d / scale

    def optimal(sol):
        if sol is None:
            return False
        u, mu = sol
        return bool((mu >= -tol).all() and (Cn @ u - dn >= -tol).all())

    W: list[int] = [i for i in start if 0 <= i < m]
    for _ in range(max_iter):  # primal-dual active set from the unconstrained minimum
        sol = _kkt(H, f, Cn, dn, W)
        if sol is None:
            break
        u, mu = sol
        if mu.size and mu.min() < -tol:
            W.pop(int(np.argmin(mu)))
            continue
        r = Cn @ u - dn
        worst = int(np.argmin(r)) if m else 0
        if m and r[worst] < -tol and worst not in W:
            W.append(worst)
            continue
        return _result(u, W, mu, Cn, dn, scale, True)
    for size in range(m + 1):  # enumeration: the unique optimum's working set is among these
        for Wt in itertools.combinations(range(m), size):
            sol = _kkt(H, f, Cn, dn, list(Wt))
            if optimal(sol):
                return _result(sol[0], list(Wt), sol[1], Cn, dn, scale, True)
    return _penalty(H, f, Cn, dn, scale)


def _result(u, W, mu, Cn, dn, scale, exact):
    viol = float(np.max(np.maximum(dn - Cn @ u, 0.0) * scale, initial=0.0))
    order = np.argsort(W).astype(int)
    W = np.asarray(W, int)[order]
    return QPResult(u=u, active=tuple(int(i) for i in W), multipliers=np.asarray(mu)[order] / scale[W],
                    violation=viol, exact=exact)


def _penalty(H, f, Cn, dn, scale, weight: float = 1e8):
    """Least violation when no u satisfies C u >= d: 1/2 u'Hu - f'u + rho/2 |max(d - C u, 0)|^2,
    rho = weight x the largest diagonal entry of H, by semismooth Newton (finite steps)."""
    rho = weight * float(np.max(np.diag(H)))
    u = np.linalg.solve(H, f)
    for _ in range(100):
        viol = dn - Cn @ u > 0
        Cv = Cn[viol]
        u_new = np.linalg.solve(H + rho * Cv.T @ Cv, f + rho * Cv.T @ dn[viol])
        if np.array_equal(dn - Cn @ u_new > 0, viol):
            u = u_new
            break
        u = u_new
    W = [int(i) for i in np.flatnonzero(dn - Cn @ u > 0)]
    mu = rho * (dn - Cn @ u)[W]
    return _result(u, W, mu, Cn, dn, scale, False)
