"""The periodic gait of a case: a fixed point of its stride (step-to-step) map, by Newton's method.

    python -m bipedsim cycle case3 [--set NAME=VALUE ...] [--json FILE]
    bipedsim.cycle("case3", v_gait_d=1.2)

The map P is one stride (two steps, so the section is on the same leg) on a walker's own
Poincare section: the walker's `stride_problem` (bipedsim.walkers) gives it as a StrideProblem,
with its Jacobian (a walker without one: `cycle` says so).  docs/modelling.md, "Studies", says
what each walker's section and Jacobian are.

The start is the run's own: the case walked stride by stride until the stride residual
|P(z) - z| (max norm of the map's state) is below `close` (1e-3) or `settle_strides` strides
have passed; then Newton steps in the tangent coordinates, dz = -B (J - I)^-1 B^T (P(z) - z),
until the residual is below `tol` (1e-6).  The Floquet multipliers are the eigenvalues of J at
the fixed point; a perturbation shrinks by max|multiplier| per stride, so it halves in
ln 2 / -ln max|multiplier| strides (x period_steps steps).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

TOL = 1e-6


@dataclass
class StrideProblem:
    """A walker's stride map in the form Newton needs."""

    z0: np.ndarray  # the run's own start on the section
    step: Callable  # z -> (P(z), period time in s); raises RuntimeError when the stride fails
    basis: Callable  # z -> B (orthonormal columns: the tangent directions)
    jacobian: Callable  # z -> J = B^T dP B
    retract: Callable  # z -> z back on the section (after a Newton step)
    period_steps: int = 2
    jacobian_method: str = ""
    names: list = field(default_factory=list)


@dataclass
class Cycle:
    case: str
    fixed_point: np.ndarray
    period_steps: int
    period_time: float
    multipliers: np.ndarray  # sorted by magnitude, largest first
    jacobian: np.ndarray
    basis: np.ndarray
    residual: float
    status: str  # "converged", "not converged", "fell", "not available"
    reason: str
    iterations: int
    settle_strides: int
    jacobian_method: str
    wall_s: float
    names: list = field(default_factory=list)

    @property
    def max_multiplier(self) -> float:
        return float(np.max(np.abs(self.multipliers))) if self.multipliers.size else float("nan")

    @property
    def halving_steps(self) -> float:
        """Steps for a perturbation along the leading eigenvector to halve (inf if it does not)."""
        m = self.max_multiplier
        if math.isnan(m):
            return m
        if not 0 < m < 1:
            return math.inf if m >= 1 else 0.0
        return self.period_steps * math.log(2) / -math.log(m)

    def to_json(self) -> dict:
        return {
            "case": self.case, "status": self.status, "reason": self.reason,
            "fixed_point": [float(v) for v in self.fixed_point],
            "fixed_point_names": list(self.names),
            "period_steps": self.period_steps, "period_time": self.period_time,
            "multipliers": [[float(v.real), float(v.imag)] for v in self.multipliers],
            "max_multiplier": self.max_multiplier,
            "halving_steps": self.halving_steps if math.isfinite(self.halving_steps) else None,
            "max_multiplier_finite": bool(math.isfinite(self.max_multiplier)),
            "residual": self.residual, "newton_iterations": self.iterations,
            "settle_strides": self.settle_strides, "jacobian": self.jacobian_method, "wall_s": self.wall_s,
        }

    def text(self) -> str:
        if not self.multipliers.size:
            return f"{self.case}: {self.status} ({self.reason})"
        lead = ", ".join(f"{complex(v):.4f}".strip("()") for v in self.multipliers[:4])
        return "\n".join([
            f"{self.case}: {self.status} ({self.reason})",
            f"  period: {self.period_steps} steps, {self.period_time:.4f} s",
            f"  residual |P(z*) - z*|: {self.residual:.2e} after {self.settle_strides} strides walked and "
            f"{self.iterations} Newton steps ({self.jacobian_method})",
            f"  max |multiplier|: {self.max_multiplier:.4f}; a perturbation halves in {self.halving_steps:.2f} steps",
            f"  leading multipliers: {lead}",
            f"  wall time: {self.wall_s:.2f} s",
        ])




# --- Newton --------------------------------------------------------------------------------

def find_cycle(case: str, settings: dict, params: dict, *, tol: float = TOL, close: float = 1e-3,
               settle_strides: int = 40, max_newton: int = 8) -> Cycle:
    from .cases import walker_for

    t_start = time.perf_counter()
    walker = walker_for(case)
    if walker.stride_problem is None:
        return Cycle(case, np.zeros(0), 2, float("nan"), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)),
                     float("nan"), "not available", f"no stride map for {walker.MODEL} yet", 0, 0,
                     "", time.perf_counter() - t_start)
    problem = walker.stride_problem(case, settings, params)
    z = problem.z0
    strides = iterations = 0
    status, reason = "not converged", ""
    try:
        Pz, T = problem.step(z)
        r = float(np.max(np.abs(Pz - z)))
        while r > close and strides < settle_strides:  # walk until close
            z = Pz
            Pz, T = problem.step(z)
            r = float(np.max(np.abs(Pz - z)))
            strides += 1
        J = B = None
        while r > tol and iterations < max_newton:
            B = problem.basis(z)
            J = problem.jacobian(z)
            dz = -B @ np.linalg.solve(J - np.eye(J.shape[0]), B.T @ (Pz - z))
            z = problem.retract(z + dz)
            Pz, T = problem.step(z)
            r = float(np.max(np.abs(Pz - z)))
            iterations += 1
        B = problem.basis(z)
        J = problem.jacobian(z)
        if r <= tol:
            status, reason = "converged", f"residual {r:.1e} <= {tol:.0e}"
        else:
            reason = f"residual {r:.1e} > {tol:.0e} after {iterations} Newton steps"
    except RuntimeError as exc:  # a stride that fell
        return Cycle(case, z, problem.period_steps, float("nan"), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)),
                     float("nan"), "fell", str(exc), iterations, strides, problem.jacobian_method,
                     time.perf_counter() - t_start, problem.names)
    ev = np.linalg.eigvals(J)
    ev = ev[np.argsort(-np.abs(ev), kind="stable")]
    return Cycle(case, z, problem.period_steps, T, ev, J, B, r, status, reason, iterations, strides,
                 problem.jacobian_method, time.perf_counter() - t_start, problem.names)


def cycle(case: str, **settings) -> Cycle:
    """The periodic gait of `case` with `settings` (as `--set`): fixed point, period, multipliers."""
    from .cases import settings_table

    s, params = settings_table(case).resolve(case, settings)
    return find_cycle(case, s, params)
