"""A periodic RABBIT gait at a given speed: its Bezier coefficients by collocation (bipedsim/optimize.py).

The trajectory is one left single support under the walker's own closed loop (the compiled
`ss_left_closed_loop`: the HZD feedback with the coefficients alpha and theta_plus, theta_minus
as decision variables p), so the optimized trajectory is the run's.  The step closes on the next
one through the impact map on the right toe and the relabelling; it starts on the zero dynamics
surface (y = 0, dy = 0), which the closed loop keeps, and the impact puts it back there: the
coefficients run under the plain controller (`handover = "none"`) walk this gait.
docs/modelling.md, "Gait optimization", gives the problem.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import optimize
from ..model import load_model
from ..compiled_phase import CompiledPhase
from . import cases
from .walker import RabbitWalker, controller, relabel

PHASE, STANCE, SWING = "ss_left", "left_toe", "right_toe"
ALPHAS = tuple(f"alpha_{o}_{k}" for o in cases.OUTPUTS for k in range(cases.gait.DEGREE + 1))
FREE = ("theta_plus", "theta_minus", *ALPHAS)  # the decision entries of the controller vector
TORQUE_LIMIT = 150.0  # N m, each joint
NODES = 30
LIFT_MIN = 0.01  # m/s: the old stance toe leaves the ground, the swing toe comes down, at least this fast
THETA_DOT_MIN = 0.1  # rad/s: the phase variable increases through the step
OPTIONS = {  # the optimizer's own settings (`--set NAME=VALUE` on `optimize`), with their defaults
    "clearance": (0.04, "m", "the swing toe's height above 4 tau (1 - tau) x this along the step (tau = t / T)"),
    "torque_limit": (TORQUE_LIMIT, "N m", "|u| of every joint at most this"),
    "nodes": (NODES, "-", "collocation intervals"),
    "normal_force_min": (0.0, "N", "the stance toe's normal force at least this"),
    "friction_margin": (0.05, "-", "|F_T / F_N| at most mu less this (the run's slip guard is at mu)"),
}


def relabel_matrix(model) -> np.ndarray:
    """The relabelling (the legs' names swapped) as a matrix on the state."""
    return np.column_stack([relabel(model, e) for e in np.eye(2 * model.n)])


def problem(settings: dict, model_params: dict, speed: float, clearance: float = OPTIONS["clearance"][0],
            torque_limit: float = TORQUE_LIMIT, normal_force_min: float = OPTIONS["normal_force_min"][0],
            friction_margin: float = OPTIONS["friction_margin"][0]) -> optimize.TrajectoryProblem:
    """One left step at `speed` under the closed loop of `settings` (gains, mu), its periodicity
    through the impact and the relabelling, as a TrajectoryProblem (docs/modelling.md)."""
    import casadi as cs

    model = load_model("rabbit", **model_params)
    ph = optimize.PhaseExpressions(model, PHASE, controller(CompiledPhase(model, PHASE), settings, 0.0), FREE)
    n, mu_opt = model.n, settings["mu"] - friction_margin
    R = cs.DM(relabel_matrix(model))
    ix = model.coordinates.index("x_hip")

    def stage(x, t, p, tau):
        out = ph.closed_loop(x, t, p)
        m, mdot = ph.monitors(x)
        u, lam = out["u"], out["lam"]  # lam: the stance toe's (x, z) force
        return out["xdot"], cs.sumsqr(u), cs.vertcat(
            u, lam[1], mu_opt * lam[1] - lam[0], mu_opt * lam[1] + lam[0],
            m["z_sw_toe"] - clearance * 4 * tau * (1 - tau), mdot["theta"],
            m["H0q_stance_knee"], m["H0q_swing_knee"])

    inf = np.inf
    path_lo = [-torque_limit] * 4 + [normal_force_min, 0, 0, 0, THETA_DOT_MIN, 0, 0]
    path_hi = [torque_limit] * 4 + [inf] * 7

    def boundary(x0, xN, T, p):
        q = xN[:n]
        qd_plus, impulse = ph.impact(q, xN[n:], (SWING,))
        swing_toe = ph.point(SWING, q)
        step = swing_toe[0] - ph.point(STANCE, q)[0]
        lift = ph.point_velocity(STANCE, q, qd_plus)[1]  # the old stance toe after the impact
        strike = ph.point_velocity(SWING, q, xN[n:])[1]
        x_plus = R @ cs.vertcat(q, qd_plus)
        x_plus[ix] = x_plus[ix] - swing_toe[0]  # the new stance toe at x = 0
        start = ph.closed_loop(x0, 0, p)
        return cs.vertcat(swing_toe[1], step - speed * T, x0 - x_plus, start["y"], start["dy"],
                          ph.monitors(x0)[0]["theta"] - p[0], ph.monitors(xN)[0]["theta"] - p[1],
                          impulse[1], mu_opt * impulse[1] - impulse[0], mu_opt * impulse[1] + impulse[0], lift, -strike)

    eq = 2 + 2 * n + 8 + 2
    b_lo = [0.0] * eq + [0, 0, 0, LIFT_MIN, LIFT_MIN]
    b_hi = [0.0] * eq + [inf] * 5
    p_lo = [-0.8, 0.0] + [-2.0] * len(ALPHAS)
    p_hi = [0.0, 0.8] + [2.0] * len(ALPHAS)

    def distance(x0, xN, T, p):
        return speed * T  # the step length (the boundary's speed constraint)

    return optimize.TrajectoryProblem(
        n_x=2 * n, n_p=len(FREE), stage=stage, path_bounds=(path_lo, path_hi),
        boundary=boundary, boundary_bounds=(b_lo, b_hi), distance=distance, p_bounds=(p_lo, p_hi),
        T_bounds=(0.1, 2.0))


def guess(settings: dict, model_params: dict, nodes: int):
    """(T, p, X): a settled left step of the case's own gait (rabbit-symmetric: the hand-made one), resampled
    on the nodes, with its coefficients."""
    s = dict(settings)
    walker = RabbitWalker("rabbit", s, model_params)
    res = walker.run(steps=12)
    if res.status != "walking":
        raise RuntimeError(f"the start of the optimization, the case's own gait, does not walk: {res.reason}")
    step = next(st for st in reversed(walker.steps) if st.leg == "left")
    keep = (res.t >= step.t_start) & (res.t <= step.t_end) & (res.phase == PHASE)
    t, x = res.t[keep], res.x[keep].copy()
    x[:, walker.model.coordinates.index("x_hip")] -= walker.model.point_position(STANCE, x[0, :walker.model.n])[0]
    tn = np.linspace(t[0], t[-1], nodes + 1)
    X = np.column_stack([np.interp(tn, t, col) for col in x.T])
    a = cases.alphas(s)
    p = np.array([cases.theta_plus(s), s["theta_minus"], *(a[k] for k in ALPHAS)])
    return float(t[-1] - t[0]), p, X


def optimize_gait(case: str, settings: dict, model_params: dict, speed: float, options: dict | None = None,
                  print_level: int = 0):
    """Solve for a periodic gait at `speed`; returns (Solution, the settings of its case file)."""
    opts = {k: v[0] for k, v in OPTIONS.items()} | (options or {})
    nodes = int(opts.pop("nodes"))
    pr = problem(settings, model_params, speed, **opts)
    start = guess(settings, model_params, nodes)
    sol = optimize.solve(pr, start, nodes, print_level=print_level)
    values = dict(zip(FREE, sol.p.tolist()))
    model = load_model("rabbit", **model_params)
    ph = optimize.PhaseExpressions(model, PHASE, controller(CompiledPhase(model, PHASE), settings, 0.0), FREE)
    values["init_theta_dot"] = float(ph.monitors(sol.x[0])[1]["theta"])
    values["handover"] = "none"  # the impact lands on the zero dynamics: the plain controller walks it
    sol.extra["options"] = opts | {"nodes": nodes}
    return sol, values


def check_run(settings: dict, values: dict, model_params: dict, steps: int = 10):
    """A walk of `steps` steps on the optimized coefficients: (result, its settled speed)."""
    walker = RabbitWalker("rabbit", settings | values, model_params)
    res = walker.run(steps=steps)
    return res, (res.steps[-1].speed if res.steps else math.nan)


def optimize_case(case: str, settings: dict, model_params: dict, *, speed: float, out, options: dict,
                  vary=(), print_level: int = 0) -> dict:
    """`python -m bipedsim optimize rabbit --speed V --out F.toml`: solve, check by a run, write F."""
    if vary:
        raise ValueError(f"rabbit's optimizer chooses its own variables ({', '.join(FREE)}); --vary is not taken")
    for k, v in options.items():
        if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"optimizer option {k} = {v!r} must be a number >= 0 ({OPTIONS[k][1]}: {OPTIONS[k][2]})")
    if "nodes" in options and (int(options["nodes"]) != options["nodes"] or options["nodes"] < 4):
        raise ValueError(f"optimizer option nodes = {options['nodes']!r} must be an integer >= 4")
    if options.get("friction_margin", 0.0) >= settings["mu"]:
        raise ValueError(f"optimizer option friction_margin = {options['friction_margin']} must be below mu = "
                         f"{settings['mu']} (the friction allowed is mu - friction_margin)")
    if not 0.1 <= speed <= 2.0:
        raise ValueError(f"--speed {speed} m/s: rabbit's optimizer takes 0.1 to 2 m/s")
    t0 = time.perf_counter()
    sol, values = optimize_gait(case, settings, model_params, speed, options, print_level)
    wall = time.perf_counter() - t0
    report = {"speed": speed, "cost": sol.cost, "status": sol.status, "success": sol.success,
              "iterations": sol.iterations, "solver_wall_s": sol.wall_s, "wall_s": wall, "step_time": sol.T,
              "step_length": speed * sol.T, "max_defect": sol.max_defect, "options": sol.extra["options"],
              "controller_variables": len(FREE), "method": "Hermite-Simpson collocation, IPOPT"}
    if not sol.success:
        raise RuntimeError(f"IPOPT did not converge ({sol.status}, {sol.iterations} iterations): no case file "
                           "written; try another --speed or looser options")
    res, v_run = check_run(settings, values, model_params)
    report |= {"check_status": res.status, "check_steps": len(res.steps), "check_speed": v_run}
    header = [f"RABBIT gait optimized by `python -m bipedsim optimize {case} --speed {speed}`",
              "Hermite-Simpson collocation of one left step under the HZD closed loop, IPOPT (CasADi nlpsol)",
              f"speed {speed} m/s, step {speed * sol.T:.4f} m in {sol.T:.4f} s; cost "
              f"integral |u|^2 dt / step = {sol.cost:.6g} N^2 m s",
              f"{sol.iterations} iterations, {sol.wall_s:.1f} s in IPOPT ({wall:.1f} s in all), {sol.status}",
              "options: " + ", ".join(f"{k} = {v}" for k, v in sol.extra["options"].items()),
              f"checked: {res.status}, {len(res.steps)} steps, the last at {v_run:.4f} m/s",
              "docs/modelling.md, 'Gait optimization'"]
    optimize.write_case_file(out, case, header, optimize.case_changes(case, settings, values), model_params)
    report["out"] = str(out)
    return report
