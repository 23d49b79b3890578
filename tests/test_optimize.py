"""`optimize`: the generic collocation on problems with known optima, the symbolic impact map,
RABBIT's optimized gait against its constraints in simulation, olensek8's search."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import bipedsim
from bipedsim import optimize
from bipedsim.cases import settings_table
from bipedsim.cli import main
from bipedsim.config import load_config
from bipedsim.contact import impact_map
from bipedsim.rabbit import run as rabbit_run
from bipedsim.rabbit.cases import GAIT_FILE
from bipedsim.rabbit.optimize import FREE, LIFT_MIN, OPTIONS as RABBIT_OPTIONS

INF = math.inf


def _double_integrator(boundary, bounds, T_bounds, running=lambda x, u: u ** 2, distance=None):
    """x = (position, velocity), x'' = u with u = p0 + p1 t: the optima below are linear in t, so
    Hermite-Simpson (exact for cubic states) and Simpson's rule (exact for quadratics) are exact."""
    def stage(x, t, p, tau):
        u = p[0] + p[1] * t
        import casadi as cs

        return cs.vertcat(x[1], u), running(x, u), u
    kw = {} if distance is None else {"distance": distance}
    return optimize.TrajectoryProblem(n_x=2, n_p=2, stage=stage, path_bounds=([-INF], [INF]), boundary=boundary,
                                      boundary_bounds=bounds, T_bounds=T_bounds, **kw)


def test_minimum_energy_reach_with_free_end_velocity():
    """min int_0^1 u^2 dt, x(0) = v(0) = 0, x(1) = 1, v(1) free: u = 3 (1 - t), cost 3 (Pontryagin:
    the costate of v is linear and vanishes at t = 1)."""
    import casadi as cs

    pr = _double_integrator(lambda x0, xN, T, p: cs.vertcat(x0, xN[0]), ([0, 0, 1], [0, 0, 1]), (1.0, 1.0))
    sol = optimize.solve(pr, (1.0, np.zeros(2), np.zeros((11, 2))), nodes=10)
    assert sol.success, sol.status
    assert sol.p == pytest.approx([3.0, -3.0], abs=1e-7)
    assert sol.cost == pytest.approx(3.0, abs=1e-7)
    assert sol.x[-1] == pytest.approx([1.0, 1.5], abs=1e-7)  # v(1) = 3 - 3/2
    assert sol.max_defect < 1e-9


def test_free_time_rest_to_rest_per_distance():
    """min (int_0^T u^2 + 1 dt) / D, rest to rest over D = 2: u linear, cost (12 D^2 / T^3 + T) / D,
    least at T = (36 D^2)^(1/4) = sqrt(12), cost 4 T / (3 D)."""
    import casadi as cs

    D = 2.0
    pr = _double_integrator(lambda x0, xN, T, p: cs.vertcat(x0, xN - cs.vertcat(D, 0)), ([0] * 4, [0] * 4),
                            (0.5, 10.0), running=lambda x, u: u ** 2 + 1, distance=lambda x0, xN, T, p: xN[0])
    with pytest.raises(ValueError, match="cost not finite"):  # at rest throughout: a zero distance
        optimize.solve(pr, (1.0, np.zeros(2), np.zeros((9, 2))), nodes=8)
    guess = np.column_stack([np.linspace(0, D, 9), np.zeros(9)])
    sol = optimize.solve(pr, (1.0, np.zeros(2), guess), nodes=8)
    T_star = (36 * D ** 2) ** 0.25
    assert sol.success and sol.T == pytest.approx(T_star, rel=1e-6)
    assert sol.cost == pytest.approx(4 * T_star / (3 * D), rel=1e-7)
    assert sol.p == pytest.approx([6 * D / T_star ** 2, -12 * D / T_star ** 3], rel=1e-6)


def test_a_bad_guess_is_refused_before_solving():
    pr = _double_integrator(lambda x0, xN, T, p: x0, ([0, 0], [0, 0]), (1.0, 1.0))
    with pytest.raises(ValueError, match=r"shape \(11, 2\)"):
        optimize.solve(pr, (1.0, np.zeros(2), np.zeros((5, 2))), nodes=10)


def test_symbolic_impact_map_is_the_runtime_one():
    import casadi as cs

    rng = np.random.default_rng(3)
    A = rng.normal(size=(7, 7))
    M, J, qd = A @ A.T + 7 * np.eye(7), rng.normal(size=(2, 7)), rng.normal(size=7)
    qd_plus, impulse = optimize.impact_map(cs.DM(M), cs.DM(J), cs.DM(qd))
    ref_qd, ref_impulse = impact_map(M, J, qd)
    assert np.asarray(qd_plus).ravel() == pytest.approx(ref_qd, abs=1e-12)
    assert np.asarray(impulse).ravel() == pytest.approx(ref_impulse, abs=1e-12)


def test_phase_expressions_are_the_runtime_phase():
    """What the NLP is written in gives the runtime's numbers: the closed loop with the free entries
    as parameters, the monitors, and the impact on a named point (contact.hold_points)."""
    import casadi as cs

    from bipedsim.contact import hold_points
    from bipedsim.compiled_phase import CompiledPhase
    from bipedsim.rabbit.walker import RabbitWalker, controller

    s, mp = settings_table("rabbit").resolve("rabbit", {})
    w = RabbitWalker("rabbit", s, mp)
    ph = CompiledPhase(w.model, "ss_left")
    c = controller(ph, s, 0.0)
    ex = optimize.PhaseExpressions(w.model, "ss_left", np.zeros_like(c), ph.params)  # every entry free
    ph.set_controller(c)
    x = w.x0 + np.random.default_rng(2).normal(0, 0.02, w.x0.size)
    got, ref = ex.closed_loop(cs.DM(x), 0.0, cs.DM(c)), ph.closed_loop(x, 0.0)
    for k in ("xdot", "u", "lam", "y", "dy"):
        assert np.asarray(got[k]).ravel() == pytest.approx(ref[k], rel=1e-12, abs=1e-12), k
    m, _ = ph.monitors(x)
    assert float(ex.monitors(cs.DM(x))[0]["theta"]) == pytest.approx(m["theta"], abs=1e-14)
    qd_plus, impulse = ex.impact(cs.DM(x[:7]), cs.DM(x[7:]), ("right_toe",))
    x_plus, ref_impulse = hold_points(w.model, x, ("right_toe",))
    assert np.asarray(qd_plus).ravel() == pytest.approx(x_plus[7:], abs=1e-12)
    assert np.asarray(impulse).ravel() == pytest.approx(ref_impulse, abs=1e-10)
    with pytest.raises(ValueError, match="no controller entries alpha_nothing"):
        optimize.PhaseExpressions(w.model, "ss_left", c, ("alpha_nothing",))


# --- RABBIT's optimized gait ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def optimized_run():
    cfg = load_config(GAIT_FILE)  # the committed case file, as `run --config` reads it
    s, mp = settings_table(cfg["case"]).resolve(cfg["case"], cfg["overrides"])
    return rabbit_run(cfg["case"], s, mp, steps=30, duration=None)


def test_the_default_case_is_the_committed_optimized_gait():
    s, _ = settings_table("rabbit").resolve("rabbit", {})
    settings = tomllib.loads(GAIT_FILE.read_text())["settings"]
    assert set(FREE) <= set(settings) and all(s[k] == settings[k] for k in settings)
    assert s["handover"] == "none"


def test_optimized_gait_keeps_its_constraints_in_simulation(optimized_run):
    """The optimizer's constraints, measured on the run (all 30 steps): normal force >= 0 (> 100 N),
    |F_T / F_N| <= mu - friction_margin (+1e-3: the collocation imposes it at nodes and midpoints), the
    swing toe above the clearance profile (-1 mm), |u| <= 150 N m, the speed 0.75 m/s (within 1e-3),
    the impact's impulse inside the friction cone and the old stance toe lifting off."""
    r = optimized_run
    assert r.status == "walking" and len(r.steps) == 30, r.reason
    header = GAIT_FILE.read_text()
    speed = float(header.split("--speed ")[1].split("`")[0])
    assert 0.5 <= speed <= 1.0
    assert all(abs(st.speed - speed) < 1e-3 for st in r.steps)
    mu, margin = r.settings["mu"], RABBIT_OPTIONS["friction_margin"][0]
    for side, col in ((0, 0), (1, 2)):
        stance = r.extra["in_contact"][:, side]
        fn, ft = r.forces[stance, col + 1], r.forces[stance, col]
        assert fn.min() > 100
        assert np.max(np.abs(ft / fn)) <= mu - margin + 1e-3
    assert np.max(np.abs(r.torques)) <= RABBIT_OPTIONS["torque_limit"][0]
    model = bipedsim.load_model("rabbit")
    clearance = RABBIT_OPTIONS["clearance"][0]
    for st in r.steps:
        keep = (r.t >= st.t_start) & (r.t <= st.t_end)
        swing = "right_toe" if st.leg == "left" else "left_toe"
        z = np.array([model.point_position(swing, q)[1] for q in r.x[keep, :model.n]])
        tau = (r.t[keep] - st.t_start) / (st.t_end - st.t_start)
        assert np.min(z - clearance * 4 * tau * (1 - tau)) > -1e-3
    for imp in r.extra["impacts"]:
        assert imp["striking_impulse"][1] > 0 and imp["friction_ratio"] <= mu - margin + 1e-3
        assert min(imp["takeoff_velocity"].values()) >= LIFT_MIN - 1e-3  # the old stance toe lifting


def test_optimize_refuses_bad_input(tmp_path):
    out = str(tmp_path / "g.toml")
    assert main(["optimize", "braun-nominal", "--speed", "1", "--out", out]) == 2  # no optimizer
    assert main(["optimize", "rabbit", "--speed", "-1", "--out", out]) == 2
    assert main(["optimize", "rabbit", "--speed", "5", "--out", out]) == 2  # outside what it takes
    assert main(["optimize", "rabbit", "--speed", "0.7", "--out", str(tmp_path / "g.txt")]) == 2
    assert main(["optimize", "rabbit", "--speed", "0.7", "--vary", "omega", "--out", out]) == 2
    for option in ("nodes=2.5", "nodes=abc", "clearance=-1", "friction_margin=0.7", "no_such=1"):
        assert main(["optimize", "rabbit", "--speed", "0.7", "--set", option, "--out", out]) == 2, option
    assert main(["optimize", "case3", "--speed", "1", "--out", out]) == 2  # no --vary
    assert main(["optimize", "case3", "--speed", "1", "--vary", "v_gait_d", "--out", out]) == 2
    assert main(["optimize", "case3", "--speed", "1", "--vary", "no_such", "--out", out]) == 2
    assert not Path(out).exists()


def test_a_coarse_rabbit_optimization_walks_near_its_speed(tmp_path):
    """6 intervals (seconds): the discretization error shows as the walked speed's departure
    (measured 0.762 for 0.75 m/s; at 30 intervals 0.7500); the file is accepted by run and cycle."""
    import json

    out, js = tmp_path / "g.toml", tmp_path / "r.json"
    assert main(["optimize", "rabbit-symmetric", "--speed", "0.75", "--set", "nodes=6", "--out", str(out),
                 "--json", str(js)]) == 0
    rep = json.loads(js.read_text())
    assert rep["success"] and rep["check_status"] == "walking" and abs(rep["check_speed"] - 0.75) < 0.03
    text = out.read_text()
    for item in ("--speed 0.75", f"{rep['iterations']} iterations", "s in IPOPT", "nodes = 6"):
        assert item in text  # the header says what was optimized
    assert main(["run", "--config", str(out), "--steps", "10", "--quiet"]) == 0
    assert main(["cycle", "--config", str(out)]) == 0


def test_an_infeasible_optimization_writes_nothing(tmp_path):
    out = tmp_path / "g.toml"
    assert main(["optimize", "rabbit", "--speed", "0.75", "--set", "torque_limit=1", "--set", "nodes=4",
                 "--out", str(out)]) == 3
    assert not out.exists()


@pytest.mark.slow
def test_optimize_rabbit_reproduces_the_committed_gait(tmp_path):
    """The command that wrote bipedsim/rabbit/optimized_gait.toml, again: the same coefficients
    (IPOPT is deterministic; 1e-6 leaves room for another machine's floating point)."""
    out = tmp_path / "g.toml"
    assert main(["optimize", "rabbit-symmetric", "--speed", "0.75", "--out", str(out)]) == 0
    new, old = (tomllib.loads(p.read_text())["settings"] for p in (out, GAIT_FILE))
    assert set(new) == set(old)
    for k in FREE:
        assert new[k] == pytest.approx(old[k], abs=1e-6), k
    assert main(["run", "--config", str(out), "--steps", "10", "--quiet"]) == 0


# --- olensek8: a search over settings ------------------------------------------------------------

def test_nelder_mead_search_finds_a_known_minimum():
    r = optimize.search(lambda x: (x[0] - 1) ** 2 + 10 * (x[1] + 2) ** 2 + 3, [0.0, 0.0], [0.5, 0.5],
                        max_evaluations=400, xatol=1e-6, fatol=1e-10)
    assert r.x == pytest.approx([1, -2], abs=1e-4) and r.cost == pytest.approx(3, abs=1e-8)


def test_search_refuses_a_cost_that_is_not_finite():
    with pytest.raises(RuntimeError, match="not finite"):
        optimize.search(lambda x: math.nan, [0.0], [1.0])


def test_optimize_olensek8_lowers_cost_of_transport_and_holds_the_speed(tmp_path):
    """A short search (10 runs of 12 + 4 steps): the written case is no costlier than the start and
    walks at --speed within the tolerance, as `run --config` replays it."""
    out, js = tmp_path / "c.toml", tmp_path / "r.json"
    assert main(["optimize", "case3", "--speed", "1.0", "--vary", "cad_gait_d", "--set", "max_evaluations=10",
                 "--set", "settle_steps=12", "--set", "measure_steps=4", "--set", "kp_step=0.25",
                 "--set", "torso_mass=40", "--out", str(out), "--json", str(js)]) == 0
    import json

    rep = json.loads(js.read_text())
    assert rep["speed_held"] and abs(rep["measured_speed"] - 1.0) <= 0.01
    assert rep["cost_of_transport"] <= rep["start_cost"] + 1e-12
    cfg = load_config(out)
    s, _ = settings_table("case3").resolve("case3", cfg["overrides"])
    assert cfg["case"] == "case3" and s["cad_gait_d"] == pytest.approx(rep["best"]["cad_gait_d"])
    assert cfg["overrides"]["kp_step"] == 0.25 and cfg["overrides"]["torso_mass"] == 40  # the --set it ran under
    assert "settle_steps" not in cfg["overrides"]  # the optimizer's own options are not settings
    assert main(["run", "--config", str(out), "--steps", "16", "--quiet"]) == 0
