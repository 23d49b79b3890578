"""Gait optimization: `python -m bipedsim optimize CASE --speed V [--vary NAME ...] --out F.toml`.

A walker that has an optimizer (the optional members `optimize_case`, `OPTIMIZE_OPTIONS`:
bipedsim.walkers.Optimizer) uses one of two methods:

* **collocation** (a walker whose gait is one controlled phase and a reset, e.g. an HZD gait):
  the walker describes the problem as CasADi expressions of the compiled functions
  (`TrajectoryProblem`); this module discretizes it by Hermite-Simpson collocation on N
  intervals of a free duration T and solves it with IPOPT (CasADi's nlpsol, exact first and
  second derivatives by CasADi's algorithmic differentiation);
* **search** (a walker whose runs are hybrid and event-driven with memory between steps, where
  a run is not a smooth function of its settings): a derivative-free minimization of a cost
  measured on settled runs, over the settings named by --vary (`search`).

The walker turns the solution into a case file (`write_case_file`, with `case_changes`), written
atomically with a header saying what was optimized.  docs/modelling.md, "Gait optimization", gives the problems.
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
    Simpson's rule for the cost).  Returns (nlp dict, bounds dict, unpack(w) -> (T, p, X), the number
    of defect rows, which come first in g)."""
    import casadi as cs

    N, nx, npar = nodes, problem.n_x, problem.n_p
    # the stage as one SX function (the compiled SX functions inlined), evaluated at every node and
    # midpoint into one SX graph: measured the fastest here (an MX graph of calls to it, or of the
    # compiled functions expanded by nlpsol, took longer per iteration or to set up)
    xs, ts, ps, taus = cs.SX.sym("x", nx), cs.SX.sym("t"), cs.SX.sym("p", npar), cs.SX.sym("tau")
    fs, Ls, gs = problem.stage(xs, ts, ps, taus)
    stage = cs.Function("stage", [xs, ts, ps, taus], [fs, Ls, gs])
    w = cs.SX.sym("w", 1 + npar + nx * (N + 1))  # (T, p, the node states)
    T, p = w[0], w[1:1 + npar]
    X = cs.reshape(w[1 + npar:], nx, N + 1)
    h = T / N
    lo, hi = (np.asarray(b, dtype=float) for b in problem.path_bounds)
    k = np.arange(N + 1)
    f, L, g_nodes = stage.map(N + 1)(X, h * cs.DM(k).T, cs.repmat(p, 1, N + 1), cs.DM(k / N).T)
    xm = (X[:, :-1] + X[:, 1:]) / 2 + h / 8 * (f[:, :-1] - f[:, 1:])
    fm, Lm, g_mid = stage.map(N)(xm, h * cs.DM(k[:-1] + 0.5).T, cs.repmat(p, 1, N), cs.DM((k[:-1] + 0.5) / N).T)
    defects = X[:, 1:] - X[:, :-1] - h / 6 * (f[:, :-1] + 4 * fm + f[:, 1:])
    integral = cs.sum2(h / 6 * (L[:, :-1] + 4 * Lm + L[:, 1:]))
    n_g = g_nodes.shape[0]
    g = [cs.vec(defects), cs.vec(g_nodes), cs.vec(g_mid)]
    lbg = [np.zeros(nx * N), np.tile(lo, N + 1), np.tile(lo, N)]
    ubg = [np.zeros(nx * N), np.tile(hi, N + 1), np.tile(hi, N)]
    if lo.size != n_g:
        raise ValueError(f"path_bounds have {lo.size} entries for {n_g} path constraints")
    n_defects = nx * N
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
    if np.size(p0) != problem.n_p or not problem.T_bounds[0] <= T0 <= problem.T_bounds[1]:
        raise ValueError(f"the guess needs {problem.n_p} parameters (got {np.size(p0)}) and a duration within "
                         f"{problem.T_bounds} (got {T0})")
    nlp, bounds, unpack, n_defects = hermite_simpson(problem, nodes)
    opts = {"ipopt": {"max_iter": max_iter, "tol": tol, "constr_viol_tol": constraint_tol,
                      "print_level": print_level, "sb": "yes", "mu_strategy": "adaptive"},
            "print_time": False}
    w0 = pack(T0, p0, X0)
    f0, g0 = cs.Function("at_guess", [nlp["x"]], [nlp["f"], nlp["g"]])(w0)
    bad = [what for what, v in (("cost", f0), ("constraints", g0)) if not np.all(np.isfinite(np.asarray(v)))]
    if bad:
        raise ValueError(f"the guess makes the {' and the '.join(bad)} not finite (a zero distance, a singular "
                         "configuration?): start from a trajectory the problem is defined on")
    solver = cs.nlpsol("gait", "ipopt", nlp, opts)
    start = time.perf_counter()
    sol = solver(x0=w0, **bounds)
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

    def solve(A, b):  # SX: a QR on the graph; MX: the same QR as a node that still expands to SX
        return cs.solve(A, b) if isinstance(A, (cs.SX, cs.DM)) else cs.solve(A, b, "symbolicqr")

    MinvJT = solve(M, J.T)
    impulse = -solve(J @ MinvJT, J @ qd_minus)
    return qd_minus + MinvJT @ impulse, impulse


class PhaseExpressions:
    """A generated controlled phase of `model` as CasADi expressions, with some entries of its
    controller vector free: what a walker writes its TrajectoryProblem with.

    c_fixed: the phase's controller vector (the walker's, numbers); free: the names of its entries
    that are the problem's parameters p, in p's order."""

    def __init__(self, model, phase: str, c_fixed, free):
        import casadi as cs

        self.model, self.phase, self.n = model, phase, model.n
        self.F = casadi_functions(model.name)
        meta = model.phases[phase]
        names = list(meta["params"])
        unknown = [k for k in free if k not in names]
        if unknown:
            raise ValueError(f"{phase} has no controller entries {', '.join(unknown)}; it has {', '.join(names)}")
        index = {names.index(k): j for j, k in enumerate(free)}
        c_fixed = np.asarray(c_fixed, dtype=float)
        self._c = lambda p: cs.vertcat(*[p[index[i]] if i in index else c_fixed[i] for i in range(len(names))])
        self.P = cs.DM(model.p)
        self.monitor_names = list(meta["monitors"])
        self._points = {k: i for i, k in enumerate(model.points)}

    def closed_loop(self, x, t, p) -> dict:
        """The closed loop's outputs by name (xdot, u, lam, y, dy, cond) at (x, t) with parameters p."""
        f = self.F[f"{self.phase}_closed_loop"]
        out = f(x[:self.n], x[self.n:], t, self.P, self._c(p))
        return dict(zip(f.name_out(), out))

    def monitors(self, x) -> tuple[dict, dict]:
        """The phase's monitors and their rates, by name."""
        m, mdot = self.F[f"{self.phase}_monitors"](x[:self.n], x[self.n:], self.P)
        return ({k: m[i] for i, k in enumerate(self.monitor_names)},
                {k: mdot[i] for i, k in enumerate(self.monitor_names)})

    def point(self, name: str, q):
        return self.F["point_positions"](q, self.P)[:, self._points[name]]

    def point_velocity(self, name: str, q, qd):
        return self.F["point_velocities"](q, qd, self.P)[:, self._points[name]]

    def impact(self, q, qd, points):
        """(qd+, impulses) of a plastic impact holding the named points at rest (eq. 6)."""
        import casadi as cs

        k = [self._points[p] for p in points]
        J = cs.vertcat(*[self.F["point_jacobians"](q, self.P)[2 * i:2 * i + 2, :] for i in k])
        return impact_map(self.F["mass_matrix"](q, self.P), J, qd)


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


def mechanical_cost_of_transport(result, t_from: float) -> tuple[float, float]:
    """(W+ / (m g d), mean speed) of a run from t_from on: W+ the joints' positive work, the sum
    over joints of the integral of max(u_i omega_i, 0) dt (omega = B^T qd, the joint rates), d the
    whole body's mass centre's forward travel (c_mt, docs/modelling.md)."""
    from .model import load_model

    model = load_model(result.model, **result.params)
    keep = result.t >= t_from
    t, x, u = result.t[keep], result.x[keep], result.torques[keep]
    if t.size < 2:
        return math.inf, 0.0
    n = model.n
    power = np.array([u[i] * (model.input_matrix(x[i, :n]).T @ x[i, n:]) for i in range(t.size)])
    w = np.diff(t)
    positive = np.maximum(power, 0).sum(axis=1)
    work = float(np.sum(w * (positive[:-1] + positive[1:]) / 2))
    d = float(model.point_position("com", x[-1, :n])[0] - model.point_position("com", x[0, :n])[0])
    weight = model.total_mass() * model.params["gravity"]
    return (work / (weight * d) if d > 0 else math.inf), d / float(t[-1] - t[0])


SEARCH_OPTIONS = {  # the search's own settings (`--set NAME=VALUE` on `optimize`), with their defaults
    "settle_steps": (30, "steps", "steps walked before the cost is measured"),
    "measure_steps": (10, "steps", "steps over which the cost of transport and the speed are measured"),
    "speed_tolerance": (0.01, "m/s", "the measured speed within this of --speed (else penalized)"),
    "max_evaluations": (120, "runs", "runs the search may make"),
}
FALL_COST = 10.0  # a run that does not walk its steps costs this, plus the share of steps it missed


def search_case(walker, case: str, settings: dict, model_params: dict, *, speed: float, speed_setting: str,
                vary, options: dict, out, settings_info) -> dict:
    """Minimize the mechanical cost of transport at `speed` over the settings `vary` (Nelder-Mead,
    `search`), each evaluation a settled run; write the best as a case file `out`; a report."""
    opts = {k: v[0] for k, v in SEARCH_OPTIONS.items()} | options
    for k in ("settle_steps", "measure_steps", "max_evaluations"):
        if int(opts[k]) != opts[k] or opts[k] < 1:
            raise ValueError(f"optimizer option {k} = {opts[k]!r} must be a whole number >= 1")
        opts[k] = int(opts[k])
    if not opts["speed_tolerance"] > 0:
        raise ValueError(f"optimizer option speed_tolerance = {opts['speed_tolerance']!r} must be > 0 (m/s)")
    if not vary:
        raise ValueError(f"optimize {case}: name the settings to optimize with --vary NAME ...; numeric settings: "
                         + ", ".join(k for k, i in settings_info.items() if isinstance(settings[k], float)))
    for k in vary:
        if k not in settings_info:
            raise ValueError(f"--vary {k}: no such setting of {case}; `params {case}` lists them")
        if k == speed_setting:
            raise ValueError(f"--vary {k}: that is the speed the gait must keep (--speed), not a free constant")
        if isinstance(settings[k], str) or isinstance(settings[k], bool):
            raise ValueError(f"--vary {k}: it is {settings[k]!r}, not a number; give it a value with --set {k}=X")
    if len(set(vary)) != len(vary):
        raise ValueError(f"--vary names a setting twice: {' '.join(vary)}")
    settle, measure = int(opts["settle_steps"]), int(opts["measure_steps"])
    base = dict(settings) | {speed_setting: speed}
    total = settle + measure

    def evaluate(x):
        trial = base | dict(zip(vary, map(float, x)))
        try:
            for k, v in zip(vary, x):
                settings_info[k].check(float(v))
            res = walker.run(case, trial, model_params, steps=total, duration=None)
        except ValueError:  # outside a setting's domain, or a start the walker refuses
            return FALL_COST * 2, None
        if res.status != "walking" or len(res.steps) < total:
            return FALL_COST * (1 + (total - len(res.steps)) / total), res
        cot, _ = mechanical_cost_of_transport(res, res.steps[-measure].t_start)
        v = float(np.mean([st.speed for st in res.steps[-measure:]]))
        excess = max(0.0, abs(v - speed) - opts["speed_tolerance"])
        return cot + excess / opts["speed_tolerance"], res  # an exact penalty: zero where the speed is held

    x0 = np.array([float(settings[k]) for k in vary])
    scale = np.where(np.abs(x0) > 0, 0.1 * np.abs(x0), 0.05)
    cost0, _ = evaluate(x0)
    r = search(lambda x: evaluate(x)[0], x0, scale, max_evaluations=int(opts["max_evaluations"]))
    cost, res = evaluate(r.x)
    if res is None or res.status != "walking":
        raise RuntimeError(f"the search found no walking gait at {speed} m/s over {', '.join(vary)} "
                           f"({r.evaluations} runs)")
    cot, _ = mechanical_cost_of_transport(res, res.steps[-measure].t_start)
    v = float(np.mean([st.speed for st in res.steps[-measure:]]))
    held = abs(v - speed) <= opts["speed_tolerance"]
    values = {speed_setting: speed} | dict(zip(vary, r.x.tolist()))
    report = {"method": "Nelder-Mead (scipy), each evaluation a settled run", "speed": speed, "vary": list(vary),
              "start": dict(zip(vary, x0.tolist())), "start_cost": cost0, "best": dict(zip(vary, r.x.tolist())),
              "cost_of_transport": cot, "measured_speed": v, "speed_held": held, "evaluations": r.evaluations,
              "iterations": r.iterations, "wall_s": r.wall_s, "converged": r.success, "message": r.message,
              "options": opts}
    header = [f"{case} optimized by `python -m bipedsim optimize {case} --speed {speed} --vary {' '.join(vary)}`",
              "Nelder-Mead (scipy) on the mechanical cost of transport of settled runs, falls penalized",
              f"cost of transport {cot:.5g} (start {cost0:.5g}); speed {v:.4f} m/s "
              f"({'held' if held else 'NOT held'} within {opts['speed_tolerance']} m/s)",
              f"{r.evaluations} runs, {r.iterations} iterations, {r.wall_s:.1f} s; {r.message}",
              "options: " + ", ".join(f"{k} = {v}" for k, v in opts.items()),
              "docs/modelling.md, 'Gait optimization'"]
    if not held:
        raise RuntimeError(f"the best gait found walks at {v:.4f} m/s, not {speed} +- {opts['speed_tolerance']} "
                           f"m/s: no case file written ({r.evaluations} runs)")
    write_case_file(out, case, header, case_changes(case, settings, values), model_params)
    report["out"] = str(out)
    return report


# --- the case file -------------------------------------------------------------------------------

def case_changes(case: str, settings: dict, values: dict) -> dict:
    """The settings of a case file on `case`: those of `settings` that differ from the case's own
    (what --set changed for the optimization), then the optimized `values`."""
    from .cases import settings_table

    base, _ = settings_table(case).resolve(case, {})
    return {k: v for k, v in settings.items() if k not in values and str(v) != str(base.get(k))} | values


def write_case_file(path, case: str, header: Sequence[str], settings: dict, params: dict | None = None,
                    steps: int | None = None) -> None:
    """A TOML case file (bipedsim/config.py) with a comment header, written atomically."""
    from pathlib import Path

    from .output import atomic_write

    def value(v):
        if isinstance(v, (tuple, list)):
            return "[" + ", ".join(value(x) for x in v) + "]"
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
    if params:
        lines += ["", "[params]"] + [f"{k} = {value(v)}" for k, v in params.items()]
    text = "\n".join(lines) + "\n"
    atomic_write(Path(path), lambda f: f.write(text))
