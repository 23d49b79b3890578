"""The periodic gait of a case: a fixed point of its stride (step-to-step) map, by Newton's method.

    python -m bipedsim cycle case3 [--set NAME=VALUE ...] [--json FILE]
    bipedsim.cycle("case3", v_gait_d=1.2)

The map P is one stride (two steps, so the section is on the same leg) on a walker's own
Poincare section:

* olensek8 (olensek/poincare.py): the start of a left single support, the state with the stance
  toe at x = 0 and the controller's memory (Ldot, the last speed, the hand-over torques).  Its
  Jacobian from one stride's compiled variational sensitivities (olensek/sensitivity.py).
* rabbit (rabbit/stride.py): just before the left toe strikes, the state with the stance toe at
  x = 0.  Its Jacobian by central differences of whole strides (step 1e-6), in the coordinates
  tangent to the section (the swing toe's height zero) without the horizontal translation.
* braun7: not yet (its contact modes); `cycle` says so.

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


# --- the walkers' stride maps --------------------------------------------------------------

def _olensek_problem(case: str, settings: dict, params: dict) -> StrideProblem:
    from .olensek.poincare import StrideMap
    from .olensek.sensitivity import StrideSensitivity

    sm = StrideMap(case, settings, params)
    sens = StrideSensitivity(sm)
    z0 = sm.settle(1)

    def step(z):
        w, res = sm.walk(z)
        if res.status != "walking":
            raise RuntimeError(res.reason)
        return sm.section(w, res), float(res.t[-1] - res.t[0])

    n = sm.n
    toe0 = sm.model.point_position("left_toe", z0[:n])  # where the section holds the stance toe

    def retract(z):  # the configuration back on the toe's contact, the velocities consistent with it
        z = z.copy()
        for _ in range(3):
            z[:n] -= np.linalg.pinv(sm.model.point_jacobian("left_toe", z[:n])) @ (
                sm.model.point_position("left_toe", z[:n]) - toe0)
        z[:2 * n] = sm.consistent(z[:2 * n])
        return z

    names = [*sm.model.coordinates, *(f"d{c}" for c in sm.model.coordinates), "Ldot", "v_prev"]
    names += [f"u{i}" for i in range(z0.size - len(names))]
    return StrideProblem(z0=z0, step=step, basis=sm.tangent_basis, jacobian=lambda z: sens.jacobian(z)[1],
                         retract=retract, jacobian_method="compiled variational sensitivities (StrideSensitivity)",
                         names=names[: z0.size])


def _rabbit_problem(case: str, settings: dict, params: dict) -> StrideProblem:
    from scipy.linalg import null_space

    from .contact import hold_points
    from .rabbit import stride
    from .rabbit.walker import RabbitWalker, controller

    walker = RabbitWalker(case, settings, params)
    model = walker.model
    n = model.n
    ix = model.coordinates.index("x_hip")
    res = walker.run(steps=2)
    if res.status != "walking":
        raise RuntimeError(res.reason)
    z0 = stride._relative(walker, next(e.x_minus for e in reversed(res.events) if e.phase == "ss_right"), "right")

    def step(z):  # stride.stride_map, keeping the run's time
        w = RabbitWalker(case, settings, params)
        ph = w.phases["ss_right"]
        ph.set_controller(controller(ph, w.s, -1e3))
        u = ph.closed_loop(z, 0.0)["u"]
        x_plus, _ = hold_points(model, z, ("left_toe",))
        r = w.run(steps=2, start=x_plus, leg="left", start_torques=u)
        if r.status != "walking":
            raise RuntimeError(f"the stride did not complete: {r.reason}")
        return stride._relative(w, r.events[-1].x_minus, "right"), float(r.events[-1].t - r.t[0])

    def height(z):
        return model.point_position("left_toe", z[:n])[1]

    def basis(z):
        g = np.zeros((2, 2 * n))
        g[0, :n] = model.point_jacobian("left_toe", z[:n])[1]  # the section: the swing toe's height
        g[1, ix] = 1.0  # the translation (the map does not see it)
        return null_space(g)

    def jacobian(z, eps=1e-6):
        B = basis(z)
        cols = []
        for j in range(B.shape[1]):
            plus, _ = step(z + eps * B[:, j])
            minus, _ = step(z - eps * B[:, j])
            cols.append(B.T @ (plus - minus) / (2 * eps))
        return np.column_stack(cols)

    def retract(z):  # back onto the section (toe height zero) and the stance toe at x = 0
        z = z.copy()
        for _ in range(3):
            J = model.point_jacobian("left_toe", z[:n])[1]
            z[:n] -= J * height(z) / (J @ J)
        return stride._relative(walker, z, "right")

    names = [*model.coordinates, *(f"d{c}" for c in model.coordinates)]
    return StrideProblem(z0=z0, step=step, basis=basis, jacobian=jacobian, retract=retract,
                         jacobian_method="central differences of whole strides (step 1e-6)", names=names)


PROBLEMS = {"olensek8": _olensek_problem, "rabbit": _rabbit_problem}


# --- Newton --------------------------------------------------------------------------------

def find_cycle(case: str, settings: dict, params: dict, *, tol: float = TOL, close: float = 1e-3,
               settle_strides: int = 40, max_newton: int = 8) -> Cycle:
    from .cases import walker_for

    t_start = time.perf_counter()
    model = walker_for(case).MODEL
    if model not in PROBLEMS:
        return Cycle(case, np.zeros(0), 2, float("nan"), np.zeros(0), np.zeros((0, 0)), np.zeros((0, 0)),
                     float("nan"), "not available", f"no stride map for {model} yet (its contact modes)", 0, 0,
                     "", time.perf_counter() - t_start)
    problem = PROBLEMS[model](case, settings, params)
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
