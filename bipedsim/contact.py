"""Contact maps shared by both bipeds: plastic impacts and releases.

An impact with the rows J (the contacts held after it) is the M-orthogonal projection
of the velocity onto {J qd = 0}, eq. (6) of Olensek & Matjacic:

    [ M  -J^T ] [qd+]   [M qd-]
    [ J   0   ] [ F ] = [  0  ]

so that M (qd+ - qd-) = J^T F (F: impulses the ground applies), J qd+ = 0, and the
kinetic energy drops by exactly 1/2 (qd+ - qd-)^T M (qd+ - qd-) >= 0.  A release
(take-off, eq. 9) is the same projection with the rows that stay: a velocity that
satisfied the larger set already satisfies them, so it passes unchanged.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs


class SingularContactError(RuntimeError):
    """The contact rows are dependent or M is not positive definite."""


def _cholesky(A: np.ndarray) -> np.ndarray:
    """scipy.linalg.cho_factor(A)'s factor (upper), by its own LAPACK call without its checks: the
    engine stops on a non-finite state, and a reset's non-finite result ends the run too."""
    c, info = dpotrf(A, lower=0, clean=0)
    if info > 0:
        raise np.linalg.LinAlgError(f"{info}-th leading minor of the array is not positive definite")
    return c


def impact_map(M: np.ndarray, J: np.ndarray, qd_minus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(qd_plus, impulses) of a plastic impact that enforces J qd_plus = 0, eq. (6)."""
    try:
        Mc = _cholesky(M)
        MinvJT = dpotrs(Mc, J.T, lower=0)[0]  # scipy.linalg.cho_solve's call
        S = _cholesky(J @ MinvJT)
    except np.linalg.LinAlgError as exc:
        raise SingularContactError(f"impact with {J.shape[0]} contact rows: {exc}") from exc
    impulse = dpotrs(S, -(J @ qd_minus), lower=0)[0]
    return qd_minus + MinvJT @ impulse, impulse


def hold_points(model, x: np.ndarray, points, M: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The state x with its velocity projected (eq. 6) onto the named points held at rest:
    (x_plus, impulses: x and z of each point, in order).  M: the mass matrix at x, when the
    caller has it."""
    n = model.n
    q = x[:n]
    jacobians = model.point_jacobians(q)
    qd_plus, impulse = impact_map(model.mass_matrix(q) if M is None else M,
                                  np.vstack([jacobians[p] for p in points]), x[n:])
    return np.concatenate([q, qd_plus]), impulse


def energy_loss(M: np.ndarray, qd_minus: np.ndarray, qd_plus: np.ndarray) -> float:
    """Kinetic energy lost in a velocity jump, 1/2 qd-^T M qd- - 1/2 qd+^T M qd+."""
    return 0.5 * (qd_minus @ M @ qd_minus - qd_plus @ M @ qd_plus)
