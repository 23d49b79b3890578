"""Gait optimization: `python -m bipedsim optimize CASE --speed V [--vary NAME ...] --out F.toml`.

Two methods, each walker choosing by what it provides (`OPTIMIZER`, an optional walker member):

* **collocation** (a walker whose gait is one controlled phase and a reset, e.g. an HZD gait):
  the walker describes the problem as CasADi expressions of the compiled functions
  (`TrajectoryProblem`); this module discretizes it by Hermite-Simpson collocation on N
  intervals of a free duration T and solves it with IPOPT (CasADi's nlpsol, exact first and
  second derivatives by CasADi's algorithmic differentiation);
* **search** (a walker whose runs are hybrid and event-driven with memory between steps, where
  a run is not a smooth function of its settings): a derivative-free minimization of a cost
  measured on settled runs, over the settings named by --vary (`search`).

The walker turns the solution into a case file (`case_file`), written atomically with a header
saying what was optimized.  docs/modelling.md, "Gait optimization", gives the problems.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np


# --- collocation -----------------------------------------------------------------------------

@dataclass
class TrajectoryProblem:
    """One phase's trajectory on [0, T] with free parameters p, as CasADi expressions.

    stage(x, t, p, tau) -> (xdot, the cost integrand, g): the dynamics, the running cost and the
    path constraints g (within path_bounds) at one point, tau = t / T in [0, 1]; g is imposed at
    every node and every interval's midpoint;
    boundary(x0, xN, T, p) -> b with boundary_bounds (periodicity through the reset, events);
    distance(x0, xN, T, p) -> what the integral is divided by (1: none).
    Cost: integral of the integrand dt / distance.  Bounds are (lower, upper) sequences (+-inf allowed).
    """

    n_x: int
    n_p: int
    stage: Callable
    path_bounds: tuple
    boundary: Callable
    boundary_bounds: tuple
    distance: Callable = lambda x0, xN, T, p: 1.0
    p_bounds: tuple | None = None
    T_bounds: tuple = (1e-3, 10.0)
    x_names: Sequence[str] = ()
    p_names: Sequence[str] = ()


@dataclass
class Solution:
    T: float
    p: np.ndarray
    t: np.ndarray  # the nodes' times
    x: np.ndarray  # (N + 1, n_x) node states
    cost: float
    status: str  # IPOPT's return status
    success: bool
    iterations: int
    wall_s: float
    max_defect: float  # the largest collocation defect, the dynamics' residual at the solution
    extra: dict = field(default_factory=dict)


def hermite_simpson(problem: TrajectoryProblem, nodes: int):
    """The NLP of `problem` on `nodes` intervals (compressed Hermite-Simpson: the midpoint state
    x_m = (x_k + x_k+1)/2 + h/8 (f_k - f_k+1), the defect x_k+1 - x_k - h/6 (f_k + 4 f_m + f_k+1),
    Simpson's rule for the cost).  Returns (nlp dict, bounds dict, unpack(w) -> (T, p, X))."""
    import casadi as cs

    N, nx, npar = nodes, problem.n_x, problem.n_p
    w = cs.MX.sym("w", 1 + npar + nx * (N + 1))
    T, p = w[0], w[1:1 + npar]
    X = cs.reshape(w[1 + npar:], nx, N + 1)
    h = T / N
    lo, hi = (np.asarray(b, dtype=float) for b in problem.path_bounds)
    nodes_at = [problem.stage(X[:, k], h * k, p, k / N) for k in range(N + 1)]  # (xdot, L, g) at each node
    defects, path, lbg, ubg = [], [], [], []
    integral = 0
    for k in range(N):
        (f0, L0, g0), (f1, L1, _) = nodes_at[k], nodes_at[k + 1]
        xm = (X[:, k] + X[:, k + 1]) / 2 + h / 8 * (f0 - f1)
        fm, Lm, gm = problem.stage(xm, h * (k + 0.5), p, (k + 0.5) / N)
        defects.append(X[:, k + 1] - X[:, k] - h / 6 * (f0 + 4 * fm + f1))
        integral += h / 6 * (L0 + 4 * Lm + L1)
        path += [g0, gm]
    path.append(nodes_at[N][2])
    n_defects = nx * N
    g = defects + path
    lbg = [np.zeros(n_defects)] + [lo] * len(path)
    ubg = [np.zeros(n_defects)] + [hi] * len(path)
    blo, bhi = (np.asarray(b, dtype=float) for b in problem.boundary_bounds)
    g.append(problem.boundary(X[:, 0], X[:, N], T, p))
    lbg.append(blo), ubg.append(bhi)
    cost = integral / problem.distance(X[:, 0], X[:, N], T, p)
    plo, phi = problem.p_bounds or (-np.inf * np.ones(npar), np.inf * np.ones(npar))
    lbw = np.concatenate([[problem.T_bounds[0]], plo, -np.inf * np.ones(nx * (N + 1))])
    ubw = np.concatenate([[problem.T_bounds[1]], phi, np.inf * np.ones(nx * (N + 1))])

    def unpack(wv):
        wv = np.asarray(wv, dtype=float).ravel()
        return float(wv[0]), wv[1:1 + npar].copy(), wv[1 + npar:].reshape(N + 1, nx)

    nlp = {"x": w, "f": cost, "g": cs.vertcat(*g)}
    bounds = {"lbx": lbw, "ubx": ubw, "lbg": np.concatenate(lbg), "ubg": np.concatenate(ubg)}
    return nlp, bounds, unpack, n_defects


def pack(T: float, p, X) -> np.ndarray:
    return np.concatenate([[T], np.asarray(p, dtype=float).ravel(), np.asarray(X, dtype=float).ravel()])


def solve(problem: TrajectoryProblem, guess: tuple, nodes: int = 30, *, max_iter: int = 500, tol: float = 1e-8,
          print_level: int = 0, constraint_tol: float = 1e-9) -> Solution:
    """Solve `problem` by Hermite-Simpson collocation and IPOPT from guess = (T, p, X (nodes + 1, n_x))."""
    import casadi as cs

    if nodes < 2:
        raise ValueError(f"nodes must be at least 2, got {nodes}")
    T0, p0, X0 = guess
    X0 = np.asarray(X0, dtype=float)
    if X0.shape != (nodes + 1, problem.n_x):
        raise ValueError(f"the guess's states must have shape ({nodes + 1}, {problem.n_x}), got {X0.shape}")
    nlp, bounds, unpack, n_defects = hermite_simpson(problem, nodes)
    opts = {"ipopt": {"max_iter": max_iter, "tol": tol, "constr_viol_tol": constraint_tol,
                      "print_level": print_level, "sb": "yes", "mu_strategy": "adaptive"},
            "print_time": False, "expand": True}  # MX of the compiled SX functions -> one SX graph: faster
    solver = cs.nlpsol("gait", "ipopt", nlp, opts)
    start = time.perf_counter()
    sol = solver(x0=pack(T0, p0, X0), **bounds)
    wall = time.perf_counter() - start
    stats = solver.stats()
    T, p, X = unpack(sol["x"])
    g = np.asarray(sol["g"]).ravel()
    cost = float(sol["f"])
    for what, v in (("cost", np.array([cost])), ("solution", np.asarray(sol["x"]))):
        if not np.all(np.isfinite(v)):
            raise RuntimeError(f"IPOPT returned a non-finite {what} ({stats['return_status']})")
    return Solution(T=T, p=p, t=np.linspace(0.0, T, nodes + 1), x=X, cost=cost,
                    status=stats["return_status"], success=bool(stats["success"]), iterations=int(stats["iter_count"]),
                    wall_s=wall, max_defect=float(np.max(np.abs(g[:n_defects]))),
                    extra={"g": g, "bounds": bounds})


def impact_map(M, J, qd_minus):
    """A plastic impact that enforces J qd+ = 0, as CasADi expressions: (qd+, impulses), eq. (6) of
    Olensek & Matjacic (bipedsim.contact.impact_map's numbers, symbolically)."""
    import casadi as cs

    MinvJT = cs.solve(M, J.T, "symbolicqr")  # a QR on the graph: it expands to SX like the rest
    impulse = -cs.solve(J @ MinvJT, J @ qd_minus, "symbolicqr")
    return qd_minus + MinvJT @ impulse, impulse


def casadi_functions(model: str) -> dict:
    """The generated functions of `model` as CasADi Functions (for use inside an NLP), by short name."""
    from .backend import serialized_functions

    return serialized_functions(model)


# --- derivative-free search over settings ------------------------------------------------------

@dataclass
class SearchResult:
    x: np.ndarray
    cost: float
    evaluations: int
    iterations: int
    wall_s: float
    success: bool
    message: str
    history: list = field(default_factory=list)


def search(cost: Callable[[np.ndarray], float], x0: Sequence[float], scale: Sequence[float], *,
           max_evaluations: int = 200, xatol: float = 1e-3, fatol: float = 1e-4) -> SearchResult:
    """Minimize cost(x) by Nelder-Mead (scipy) in coordinates scaled by `scale` (x = x0 + scale * z).

    Nelder-Mead needs no derivatives and tolerates the steps a hybrid run's cost takes (an event
    that comes one sample earlier, a fall's penalty); the initial simplex is one `scale` along
    each coordinate."""
    from scipy.optimize import minimize

    x0, scale = np.asarray(x0, dtype=float), np.asarray(scale, dtype=float)
    history = []

    def f(z):
        x = x0 + scale * z
        c = float(cost(x))
        if not math.isfinite(c):
            raise RuntimeError(f"the cost at {x.tolist()} is not finite ({c}): a cost function must penalize, "
                               "not return nan or inf")
        history.append((x.tolist(), c))
        return c

    n = x0.size
    simplex = np.vstack([np.zeros(n), np.eye(n)])
    start = time.perf_counter()
    r = minimize(f, np.zeros(n), method="Nelder-Mead",
                 options={"initial_simplex": simplex, "maxfev": max_evaluations, "xatol": xatol, "fatol": fatol})
    return SearchResult(x=x0 + scale * r.x, cost=float(r.fun), evaluations=int(r.nfev), iterations=int(r.nit),
                        wall_s=time.perf_counter() - start, success=bool(r.success), message=str(r.message),
                        history=history)


# --- the case file -------------------------------------------------------------------------------

def write_case_file(path, case: str, header: Sequence[str], settings: dict, steps: int | None = None) -> None:
    """A TOML case file (bipedsim/config.py) with a comment header, written atomically."""
    from pathlib import Path

    from .output import atomic_write

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, float)):
            if not math.isfinite(v):
                raise ValueError(f"a case file cannot hold the non-finite value {v}")
            return repr(float(v)) if isinstance(v, float) else str(v)
        return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'

    lines = [f"# {h}" if h else "#" for h in header]
    lines += [f'case = "{case}"']
    if steps is not None:
        lines.append(f"steps = {int(steps)}")
    lines += ["", "[settings]"] + [f"{k} = {value(v)}" for k, v in settings.items()]
    text = "\n".join(lines) + "\n"
    atomic_write(Path(path), lambda f: f.write(text))
