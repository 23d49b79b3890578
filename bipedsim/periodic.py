"""The periodic gait of a case: a fixed point of its stride (step-to-step) map, by Newton's method.

    python -m bipedsim cycle case3 [--set NAME=VALUE ...] [--json FILE]
    bipedsim.cycle("case3", v_gait_d=1.2)
    python -m bipedsim run case3 --set init_from=cycle     (a run started on the orbit: `orbit`)

The map P is one stride (two steps, so the section is on the same leg) on a walker's own
Poincare section; a walker that has one provides `stride_problem(case, settings, params)` (a
member of bipedsim.walkers.Walker, None without one) returning a `StrideProblem`: the section's state
z0 where the run's own start reaches it, the stride z -> P(z), the section's tangent basis,
the retraction onto the section and, optionally, its own Jacobian (docs/modelling.md,
"Studies", gives each walker's section).  Without one, the Jacobian is taken by central
differences of whole strides along the tangent basis, each perturbed stride checked to visit
the same sequence of modes (contact modes, phases) as the unperturbed one (`difference_jacobian`).

From z0 the case is walked stride by stride until the stride residual |P(z) - z| (max norm of
the map's state) is below `close` (1e-3) or `settle_strides` strides have passed; then Newton
steps in the tangent coordinates, dz = -B (J - I)^-1 B^T (P(z) - z), until the residual is below
`tol` (1e-6).  The Floquet multipliers are the eigenvalues of J at the fixed point; a
perturbation shrinks by max|multiplier| per stride, so it halves in ln 2 / -ln max|multiplier|
strides (x period_steps steps).  An interrupt (Ctrl-C) ends the search with status
"interrupted" and the best point so far.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .hybrid import interrupt_requested

TOL = 1e-6
STATUSES = ("converged", "not converged", "fell", "mode change", "interrupted", "not available")


@dataclass
class Stride:
    """One application of the stride map."""

    z: np.ndarray  # P(z), on the section
    period: float  # its time, s
    modes: tuple = ()  # the modes (contact modes, phases) it visited, in order


class ModeChange(RuntimeError):
    """A perturbed stride visited another sequence of modes than the stride it perturbs."""


@dataclass
class StrideProblem:
    """A walker's stride map in the form Newton needs."""

    z0: np.ndarray  # the run's own start, walked onto the section
    stride: Callable  # z -> Stride; raises RuntimeError when the stride does not complete
    basis: Callable  # z -> B (orthonormal columns: the section's tangent directions)
    retract: Callable  # z -> z back on the section (after a Newton step)
    jacobian: Callable | None = None  # z -> J = B^T dP B; None: difference_jacobian
    period_steps: int = 2
    jacobian_method: str = ""
    section: str = ""  # what the section is (for the JSON and the text)
    names: list = field(default_factory=list)
    eps: float = 1e-6  # the step of difference_jacobian

    def step(self, z: np.ndarray) -> tuple[np.ndarray, float]:
        s = self.stride(z)
        return s.z, s.period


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
    status: str  # one of STATUSES
    reason: str
    iterations: int
    settle_strides: int
    jacobian_method: str
    wall_s: float
    names: list = field(default_factory=list)
    section: str = ""
    modes: tuple = ()  # the modes one stride of the fixed point visits
    mode_check: str = ""  # how the perturbed strides of the Jacobian kept the mode sequence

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
        finite = lambda v: v if math.isfinite(v) else None  # noqa: E731  (JSON has no NaN)
        return {
            "case": self.case, "status": self.status, "reason": self.reason, "section": self.section,
            "fixed_point": [float(v) for v in self.fixed_point],
            "fixed_point_names": list(self.names),
            "period_steps": self.period_steps, "period_time": finite(self.period_time),
            "multipliers": [[float(v.real), float(v.imag)] for v in self.multipliers],
            "max_multiplier": finite(self.max_multiplier),
            "max_multiplier_finite": bool(math.isfinite(self.max_multiplier)),
            "halving_steps": finite(self.halving_steps),
            "residual": finite(self.residual), "newton_iterations": self.iterations,
            "settle_strides": self.settle_strides, "jacobian": self.jacobian_method, "mode_check": self.mode_check,
            "modes": list(self.modes), "wall_s": self.wall_s,
        }

    def text(self) -> str:
        if not self.multipliers.size:
            return f"{self.case}: {self.status} ({self.reason})"
        lead = ", ".join(f"{complex(v):.4f}".strip("()") for v in self.multipliers[:4])
        return "\n".join([
            f"{self.case}: {self.status} ({self.reason})",
            f"  section: {self.section}",
            f"  period: {self.period_steps} steps, {self.period_time:.4f} s ({len(self.modes)} modes)",
            f"  residual |P(z*) - z*|: {self.residual:.2e} after {self.settle_strides} strides walked and "
            f"{self.iterations} Newton steps ({self.jacobian_method}{'; ' + self.mode_check if self.mode_check else ''})",
            f"  max |multiplier|: {self.max_multiplier:.4f}; a perturbation halves in {self.halving_steps:.2f} steps",
            f"  leading multipliers: {lead}",
            f"  wall time: {self.wall_s:.2f} s",
        ])


# --- pieces the walkers' stride problems share ------------------------------------------------

def section_basis(consistent: Callable, x: np.ndarray, Nq: np.ndarray, Nv: np.ndarray,
                  eps: float = 1e-6) -> np.ndarray:
    """An orthonormal basis of a section's (q, qd) tangent space at x.

    Nq: configuration directions along the section's position constraints, Nv: velocity
    directions along its velocity constraints (both null spaces); consistent(x): x with its
    velocity made consistent with the constraints at its configuration.  The tangent space is
    the image of Nq x Nv under the derivative of `consistent` (central differences): a
    configuration direction moves the velocity constraint, and only with its velocity correction
    are the input chart w -> consistent(x + B w) and the output coordinates B^T (x' - x) inverse
    to first order (the plain null-space directions give a sheared map, other eigenvalues)."""
    n = x.size // 2
    kq, kv = Nq.shape[1], Nv.shape[1]
    N = np.zeros((2 * n, kq + kv))
    N[:n, :kq] = Nq
    N[n:, kq:] = Nv
    D = np.zeros((2 * n, 2 * n))
    for j in range(2 * n):
        d = np.zeros(2 * n)
        d[j] = eps * max(1.0, abs(x[j]))
        D[:, j] = (consistent(x + d) - consistent(x - d)) / (2 * d[j])
    B, _ = np.linalg.qr(D @ N)
    return B


def difference_jacobian(problem: StrideProblem, z: np.ndarray, ref: Stride) -> tuple[np.ndarray, str]:
    """J = B^T dP B by central differences of whole strides (step problem.eps), and a note.

    Every perturbed stride must visit ref's modes in the same order (the map is smooth only
    within one mode sequence).  One that does not is retried with the step / 10 and / 100;
    then a one-sided difference on the side that keeps the sequence is taken (first order);
    with neither, ModeChange names the direction and the modes."""
    B = problem.basis(z)
    cols, retried, one_sided = [], 0, 0
    for j in range(B.shape[1]):
        b = B[:, j]
        for k, eps in enumerate(problem.eps * np.array([1.0, 0.1, 0.01])):
            plus, minus = problem.stride(z + eps * b), problem.stride(z - eps * b)
            keep = plus.modes == ref.modes, minus.modes == ref.modes
            if all(keep):
                cols.append(B.T @ (plus.z - minus.z) / (2 * eps))
                retried += k > 0
                break
        else:
            if not any(keep):
                other = plus.modes if plus.modes != ref.modes else minus.modes
                first = next((i for i, (a, c) in enumerate(zip(ref.modes, other)) if a != c),
                             min(len(ref.modes), len(other)))
                raise ModeChange(f"a perturbation {eps:.0e} along tangent direction {j} changes the stride's mode "
                                 f"sequence at mode {first} ({' -> '.join(ref.modes[first:first + 2])} becomes "
                                 f"{' -> '.join(other[first:first + 2])}): the stride map is not smooth here")
            side = plus if keep[0] else minus
            cols.append((1 if keep[0] else -1) * B.T @ (side.z - ref.z) / eps)
            one_sided += 1
        if interrupt_requested():
            raise RuntimeError("interrupted")
    n = 2 * B.shape[1]
    note = (f"all {n} perturbed strides visit the same {len(ref.modes)} modes" if not one_sided else
            f"{n - one_sided} of {n} perturbed strides visit the same {len(ref.modes)} modes ({one_sided} one-sided)")
    if retried:
        note += f"; {retried} directions with a smaller step"
    return np.column_stack(cols), note


# --- Newton --------------------------------------------------------------------------------

def stride_problem(case: str, settings: dict, params: dict) -> StrideProblem | None:
    """The walker's stride problem for `case`, or None when its walker has none."""
    from .cases import walker_for

    build = getattr(walker_for(case), "stride_problem", None)
    return None if build is None else build(case, settings, params)


def find_cycle(case: str, settings: dict, params: dict, *, tol: float = TOL, close: float = 1e-3,
               settle_strides: int = 40, max_newton: int = 8, problem: StrideProblem | None = None) -> Cycle:
    """The fixed point of `case`'s stride map (settings and params resolved, as settings_table gives)."""
    from .cases import walker_for

    t_start = time.perf_counter()
    empty = np.zeros((0, 0))
    try:  # bad settings raise ValueError here, before any walking
        problem = problem or stride_problem(case, settings, params)
    except RuntimeError as exc:  # the start does not walk onto the section
        return Cycle(case, np.zeros(0), 2, float("nan"), np.zeros(0), empty, empty, float("nan"),
                     "interrupted" if interrupt_requested() else "fell", str(exc), 0, 0, "",
                     time.perf_counter() - t_start)
    if problem is None:
        return Cycle(case, np.zeros(0), 2, float("nan"), np.zeros(0), empty, empty, float("nan"), "not available",
                     f"no stride map for {walker_for(case).MODEL} (its walker has no stride_problem)", 0, 0, "",
                     time.perf_counter() - t_start)
    z = problem.z0
    strides = iterations = 0
    r, T, ref, note, stalled = float("nan"), float("nan"), None, "", ""

    def ended(status, reason):  # an early end keeps the best point walked (its own residual and period)
        z_end, ref_end, r_end = best if best is not None else (z, ref, r)
        T_end = ref_end.period if ref_end is not None else T
        return Cycle(case, z_end, problem.period_steps, T_end, np.zeros(0), empty, empty, r_end, status, reason,
                     iterations, strides, problem.jacobian_method, time.perf_counter() - t_start, problem.names,
                     problem.section, ref_end.modes if ref_end is not None else ())

    best = None
    try:
        ref = problem.stride(z)
        r, T = float(np.max(np.abs(ref.z - z))), ref.period
        while r > close and strides < settle_strides:  # walk until close
            if interrupt_requested():
                return ended("interrupted", f"interrupted while walking to the cycle (residual {r:.1e})")
            ref_new = problem.stride(ref.z)  # walked first, as in the Newton steps below
            z, ref = ref.z, ref_new
            r, T = float(np.max(np.abs(ref.z - z))), ref.period
            strides += 1

        def linearize(z, ref):  # the tangent basis at z and J there
            if problem.jacobian is not None:
                return problem.basis(z), problem.jacobian(z), ""
            return problem.basis(z), *difference_jacobian(problem, z, ref)

        B, J, note = linearize(z, ref)
        at, fresh, stalls, best = z, True, 0, (z, ref, r)
        while r > tol and iterations < max_newton:  # chord Newton: J kept while it contracts by 4 a step
            if interrupt_requested():
                return ended("interrupted", f"interrupted in Newton step {iterations + 1} (residual {r:.1e})")
            dz = -B @ np.linalg.solve(J - np.eye(J.shape[0]), B.T @ (ref.z - z))
            z_new = problem.retract(z + dz)
            ref_new = problem.stride(z_new)  # walked first: a stride that fails leaves (z, ref, r) a checked point
            z, ref, r_before = z_new, ref_new, r
            r, T = float(np.max(np.abs(ref.z - z))), ref.period
            iterations += 1
            if r < best[2]:
                best = (z, ref, r)
            stalls = stalls + 1 if fresh and r > 0.5 * r_before else 0
            if stalls == 3:  # three times a fresh J did not halve the residual: not smooth here, or no fixed point near
                stalled = f"; Newton stalls ({r_before:.1e} -> {r:.1e} with a fresh Jacobian)"
                break
            fresh = tol < r and r > 0.25 * r_before and iterations < max_newton
            if fresh:
                B, J, note = linearize(z, ref)
                at = z
        if r > best[2]:  # the chord steps went astray: the best point reached
            z, ref, r = best
            T = ref.period
        if at is not z:  # the multipliers at the point reached
            B, J, note = linearize(z, ref)
    except ModeChange as exc:
        return ended("mode change", str(exc))
    except np.linalg.LinAlgError as exc:  # J - I singular: a multiplier at 1 (a ValueError, but not bad input)
        return ended("not converged", f"Newton step {iterations + 1}: J - I is singular ({exc})")
    except RuntimeError as exc:  # a stride that fell, or an interrupt during one
        if interrupt_requested():
            return ended("interrupted", f"interrupted (residual so far {r:.1e})")
        return ended("fell", str(exc))
    ev = np.linalg.eigvals(J)
    ev = ev[np.argsort(-np.abs(ev), kind="stable")]
    if r <= tol:
        status, reason = "converged", f"residual {r:.1e} <= {tol:.0e}"
    else:  # the multipliers are those of the last point (an unstable orbit has one outside the unit circle)
        status, reason = "not converged", (f"residual {r:.1e} > {tol:.0e} after {iterations} Newton steps{stalled}; "
                                           f"max |multiplier| {np.abs(ev[0]):.3g} at the last point")
    return Cycle(case, z, problem.period_steps, T, ev, J, B, r, status, reason, iterations, strides,
                 problem.jacobian_method, time.perf_counter() - t_start, problem.names, problem.section, ref.modes,
                 note)


def cycle(case: str, **settings) -> Cycle:
    """The periodic gait of `case` with `settings` (as `--set`): fixed point, period, multipliers."""
    from .cases import settings_table

    s, params = settings_table(case).resolve(case, settings)
    return find_cycle(case, s, params)


# --- runs started on the orbit (init_from=cycle) ---------------------------------------------

_ORBITS: dict = {}  # the last few orbits by their settings: a run and its repeats share one search


def orbit(case: str, settings: dict, params: dict) -> tuple[Cycle, StrideProblem]:
    """The converged cycle of `case` (settings resolved; init_from is ignored: the search starts from
    the case's own start) and its problem; a ValueError says why there is none.  Interrupted, the
    cycle as far as it got (status "interrupted", not kept)."""
    settings = dict(settings) | {"init_from": "rest"}
    key = json.dumps([case, settings, params], sort_keys=True, default=str)
    if key not in _ORBITS:
        try:
            problem = stride_problem(case, settings, params)
        except RuntimeError as exc:  # the start does not walk onto the section
            if interrupt_requested():  # nothing to start from
                raise KeyboardInterrupt from None
            raise ValueError(f"init_from=cycle: no periodic gait of {case} with these settings to start on (its "
                             f"start does not reach the section: {exc}); use init_from=rest") from None
        if problem is None:
            raise ValueError(f"init_from=cycle: {case} has no stride map (its walker has no stride_problem)")
        c = find_cycle(case, settings, params, problem=problem)
        if c.status == "interrupted":  # the run starts where the search stopped, and stops at once
            if not c.fixed_point.size:  # interrupted before the section was reached: nothing to start from
                raise KeyboardInterrupt
            return c, problem
        if c.status != "converged":
            raise ValueError(f"init_from=cycle: no periodic gait of {case} with these settings to start on "
                             f"({c.status}: {c.reason}); `python -m bipedsim cycle {case}` with the same settings "
                             "says more, or use init_from=rest")
        while len(_ORBITS) >= 8:
            _ORBITS.pop(next(iter(_ORBITS)))
        _ORBITS[key] = (c, problem)
    return _ORBITS[key]


def start_source(c: Cycle) -> dict:
    """What a run started on the orbit records as its initial_state_source."""
    return {"from": "cycle", "status": c.status, "section": c.section, "residual": c.residual,
            "max_multiplier": c.max_multiplier, "period_time": c.period_time, "x": [float(v) for v in c.fixed_point]}
