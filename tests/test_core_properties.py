"""Properties the runtime's core exists for, each on data made for it (issue #17).

Every test here was written against a mutant that the rest of the suite let through
(docs/mutation.md): it asserts the property, with numbers computed by hand or by an
independent route, so that the plausible bug fails it.  None depends on the tuned gait
constants of bipedsim/olensek/cases.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import bipedsim
from bipedsim import analysis
from bipedsim.cases import settings_table
from bipedsim.walking import (EXIT_BAD_INPUT, EXIT_FELL, EXIT_INTERRUPTED, EXIT_WALKING, StepRecord, WalkResult, check_run_length,
                              integrator_limit)


def made_up_walk(steps, t=None, reference_x=None, status="walking", forces=None, strikes=()):
    t = np.linspace(0.0, 2.0, 21) if t is None else t
    n = len(t)
    return WalkResult(
        model="olensek8", case="made-up", status=status, reason="", coordinates=("xH",), inputs=("u",),
        t=t, x=np.zeros((n, 2)), phase=np.array(["ss_left"] * n), torques=np.zeros((n, 1)),
        forces=np.zeros((n, 4)) if forces is None else forces, events=[], steps=steps, settings={}, params={},
        wall_time=1.0,
        extra={"reference_x": np.linspace(0, 1, n) if reference_x is None else reference_x, "strikes": list(strikes),
               "in_contact": np.ones((n, 2), dtype=bool), "weight": 100.0})


def step(k, t0, t1, ds, speed=1.0, length=0.5):
    return StepRecord(k=k, leg="left" if k % 2 else "right", t_start=t0, t_end=t1, speed=speed, step_length=length,
                      double_support=ds, min_normal_force=1.0)


# --- analysis.py -----------------------------------------------------------------------

def test_double_support_fraction_of_two_made_up_steps():
    """Two steps of 0.5 s and 0.7 s with 0.06 s and 0.10 s of double support: each double
    support is 0.08 / (2 * 0.6) of the gait cycle (two steps), cadence 60 / 0.6."""
    s = analysis.settled(made_up_walk([step(1, 0.0, 0.5, 0.06, 1.0, 0.4), step(2, 0.5, 1.2, 0.10, 1.2, 0.6)]))
    assert s["double_support_fraction"] == pytest.approx(0.08 / 1.2, rel=1e-12)
    assert s["cadence"] == pytest.approx(100.0, rel=1e-12)
    assert s["speed"] == pytest.approx(1.1, rel=1e-12) and s["step_length"] == pytest.approx(0.5, rel=1e-12)


def test_settled_values_are_means_over_the_last_steps_only():
    early = analysis.SETTLED_STEPS + 2
    steps = [step(k, k - 1.0, k - 0.5, 0.1, speed=9.0) for k in range(1, early + 1)]
    steps += [step(k, k - 1.0, k - 0.5, 0.05, speed=1.0) for k in range(early + 1, early + 1 + analysis.SETTLED_STEPS)]
    s = analysis.settled(made_up_walk(steps))
    assert analysis.SETTLED_STEPS == 10
    assert s["speed"] == pytest.approx(1.0, rel=1e-12)  # the early steps are left out
    assert s["double_support_fraction"] == pytest.approx(0.05, rel=1e-12)
    assert all(math.isnan(v) for v in analysis.settled(made_up_walk([], status="fell")).values())


def test_mean_speed_is_distance_over_time_from_a_start_away_from_the_origin():
    t = np.linspace(1.0, 3.0, 11)
    r = made_up_walk([step(1, 1.0, 3.0, 0.1)], t=t, reference_x=np.linspace(5.0, 6.0, 11))
    assert r.simulated_time == pytest.approx(2.0, rel=1e-12)
    assert analysis.mean_speed(r) == pytest.approx(0.5, rel=1e-12)
    short = made_up_walk([step(1, 1.0, 1.5, 0.1)], t=np.linspace(1.0, 1.5, 6), reference_x=np.linspace(5.0, 5.4, 6))
    assert analysis.mean_speed(short) == pytest.approx(0.8, rel=1e-12)
    assert math.isnan(analysis.mean_speed(made_up_walk([step(1, 0, 1, 0.1)], t=np.zeros(1), reference_x=np.ones(1))))
    empty = made_up_walk([step(1, 0, 1, 0.1)], t=np.zeros(0), reference_x=np.zeros(0))
    assert empty.simulated_time == 0.0 and empty.setup_time == 0.0


def test_periodicity_compares_consecutive_left_contacts_after_the_given_step():
    strikes = [{"leg": "left", "k": 1, "state": [0.0, 0.0], "t": 0.5},
               {"leg": "right", "k": 2, "state": [9.0, 9.0], "t": 1.0},
               {"leg": "left", "k": 3, "state": [0.5, 0.1], "t": 1.5},
               {"leg": "left", "k": 5, "state": [0.6, -0.2], "t": 2.0}]
    r = made_up_walk([step(1, 0, 1, 0.1)], strikes=strikes)
    assert analysis.periodicity(r) == pytest.approx(0.5, rel=1e-12)
    assert analysis.periodicity(r, after_step=1) == pytest.approx(0.3, rel=1e-12)
    assert math.isnan(analysis.periodicity(r, after_step=3))
    assert analysis.last_cycle(r) == slice(15, 21)  # samples from t = 1.5 to t = 2.0
    two = made_up_walk([step(1, 0, 1, 0.1)], strikes=[strikes[0], strikes[2]])
    assert analysis.last_cycle(two) == slice(5, 16)  # t = 0.5 .. 1.5
    assert analysis.last_cycle(made_up_walk([step(1, 0, 1, 0.1)], strikes=strikes[:1])) == slice(0, 21)


def test_settled_periodicity_and_friction_are_of_the_settled_steps_and_the_last_cycle():
    """periodicity over the left contacts after the last SETTLED_STEPS steps' start (all of
    them in a short walk); the friction ratio over the last cycle only."""
    strikes = [{"leg": "left", "k": k, "state": [v], "t": 0.1 * k} for k, v in ((1, 5.0), (3, 1.0), (5, 0.1), (7, 0.3))]
    f = np.zeros((21, 4))
    f[:, 1] = 100.0
    f[:5, 0] = 60.0  # a ratio of 0.6 before t = 0.5, outside the last cycle (t = 0.5 .. 0.7)
    f[5:, 0] = 20.0
    s = analysis.settled(made_up_walk([step(k, k - 1, k - 0.5, 0.1) for k in range(1, 8)], forces=f, strikes=strikes))
    assert s["periodicity_residual"] == pytest.approx(4.0, rel=1e-12)  # 7 steps: every contact, k = 1 too
    assert s["max_friction_ratio"] == pytest.approx(0.2, rel=1e-12)
    many = [step(k, k - 1, k - 0.5, 0.1) for k in range(1, 14)]  # 13 steps: the contacts after step 3
    s = analysis.settled(made_up_walk(many, forces=f, strikes=strikes))
    assert s["periodicity_residual"] == pytest.approx(0.2, rel=1e-12)


def test_friction_ratio_counts_only_loaded_contacts():
    n = 21
    f = np.zeros((n, 4))
    f[:, 0], f[:, 1] = 30.0, 100.0  # left: |F_T / F_N| = 0.3
    f[:, 2], f[:, 3] = 50.0, 0.5  # right: a ratio of 100, but below 1 % of the 100 N weight
    ratio, normal = analysis.friction_and_normal(made_up_walk([step(1, 0, 1, 0.1)], forces=f))
    assert ratio == pytest.approx(0.3, rel=1e-12) and normal == pytest.approx(0.5)
    f[:, 3] = 1.0  # exactly 1 % of the weight: still not loaded
    assert analysis.friction_and_normal(made_up_walk([step(1, 0, 1, 0.1)], forces=f))[0] == pytest.approx(0.3)
    # a foot off the ground counts for neither: the right one, pulling and sliding
    f[:, 2], f[:, 3] = 500.0, -50.0
    r = made_up_walk([step(1, 0, 1, 0.1)], forces=f)
    r.extra["in_contact"][:, 1] = False
    assert analysis.friction_and_normal(r) == pytest.approx((0.3, 100.0))
    r.extra["in_contact"][:] = False
    assert all(math.isnan(v) for v in analysis.friction_and_normal(r))
    # without a weight, forces are taken as shares of it: 0.005 is below 1 %, 0.02 above
    f = np.zeros((21, 4))
    f[:, 0], f[:, 1], f[:, 2], f[:, 3] = 0.001, 0.02, 0.1, 0.005
    r = made_up_walk([step(1, 0, 1, 0.1)], forces=f)
    del r.extra["weight"]
    assert analysis.friction_and_normal(r)[0] == pytest.approx(0.05)


def test_summary_figures_of_a_made_up_walk():
    r = made_up_walk([step(1, 0.0, 0.5, 0.06), step(2, 0.5, 1.2, 0.10)], reference_x=np.linspace(2.0, 3.0, 21))
    r.wall_time = 0.5
    out = analysis.summary(r)
    assert tuple(out) == analysis.CORE_KEYS and out["human_comparison"] is None  # no full cycle
    assert out["realtime_factor"] == pytest.approx(4.0, rel=1e-12)  # 2 s simulated in 0.5 s
    assert out["mean_speed"] == pytest.approx(0.5, rel=1e-12) and out["steps"] == 2
    assert out["settled"]["double_support_fraction"] == pytest.approx(0.08 / 1.2, rel=1e-12)
    r.wall_time = 0.0
    assert math.isnan(analysis.summary(r)["realtime_factor"])


# --- walking.py ------------------------------------------------------------------------

@pytest.mark.parametrize("status, code", [("walking", EXIT_WALKING), ("fell", EXIT_FELL), ("stalled", EXIT_FELL),
                                          ("max_steps", EXIT_FELL), ("error", EXIT_FELL),
                                          ("interrupted", EXIT_INTERRUPTED)])
def test_each_status_has_its_exit_code(status, code):
    """README's table: 0 walking, 3 fell/stalled/max_steps/error, 130 interrupted."""
    assert made_up_walk([step(1, 0, 1, 0.1)], status=status).exit_code() == code
    assert (EXIT_WALKING, EXIT_BAD_INPUT, EXIT_FELL, EXIT_INTERRUPTED) == (0, 2, 3, 130)


def test_walking_without_a_step_is_stalled():
    r = made_up_walk([], status="walking")
    assert r.status == "stalled" and r.exit_code() == 3 and "no step completed in 2.000 s" in r.reason


def test_integrator_limit_is_the_larger_budget():
    assert integrator_limit(3, None) == 60_000
    assert integrator_limit(None, 2.5) == 125_000
    assert integrator_limit(None, 0.1) == 50_000  # at least one second's budget
    assert integrator_limit(10, 1.0) == 200_000 and integrator_limit(1, 2.0) == 100_000
    assert integrator_limit(None, None) is None


@pytest.mark.parametrize("steps, duration", [(0, None), (1.5, None), (None, 0.0), (None, -1.0), (None, math.inf)])
def test_run_length_must_be_positive(steps, duration):
    with pytest.raises(ValueError):
        check_run_length(steps, duration)
    check_run_length(1, None), check_run_length(None, 1e-3)


# --- olensek/between_step.py -------------------------------------------------------------

def test_push_off_adaptation_eq30_by_hand():
    from bipedsim.olensek.between_step import PushOffAdaptation, gait_speed

    a = PushOffAdaptation(v_d=1.0, kp=0.5, kd=0.25, Ldot=0.2)
    assert a.step_done(0.8) == pytest.approx(0.2 + 0.5 * 0.2, rel=1e-12)  # no v^(k-2) yet: no kd term
    assert a.step_done(0.9) == pytest.approx(0.3 + 0.5 * 0.1 + 0.25 * (0.8 - 0.9), rel=1e-12)
    assert gait_speed(1.0, 1.6, 2.0, 2.5) == pytest.approx(1.2, rel=1e-12)


# --- olensek/references.py ---------------------------------------------------------------

def poly(coefs, s, order=0):
    return sum(math.perm(i, order) * c * s ** (i - order) for i, c in enumerate(coefs) if i >= order)


@pytest.fixture(scope="module")
def olensek_walker():
    from bipedsim.olensek.walker import OlensekWalker

    settings, params = settings_table("case3").resolve("case3", {"qdot_st_min": 0.05})
    return OlensekWalker("case3", settings, params)


def test_single_support_polynomials_meet_their_boundary_conditions(olensek_walker):
    """Eqs. (14), (15), (20) in s = q_st,v - q_st0: values at 0, S/2, S, and time slopes turned
    into slopes in s by dividing by the stance rate, at both ends (the end slope of eq. (15)
    is the between-step push-off Ldot)."""
    from bipedsim.olensek import references

    w = olensek_walker
    # settings pinned where the tuned values could hide a mistake (k2 q_P = k2 + q_P, zeta = 1, omega = 1)
    s = dict(w.s, k2=1.3, q_P_nominal=0.05, zeta_ss=0.7, omega_ss=9.0, step_rule="measured")
    ph = w.phases["ss_left"]
    m, mdot = ph.monitors(w.x0)
    m = dict(m, x_st_toe=m["x_st_toe"] + 0.4, x_sw_toe=m["x_sw_toe"] + 0.4)  # the same separation, 0.4 m on
    mdot = dict(mdot, q_st_v=0.9, L_st_v=-0.05, q_P=0.3)  # a stance rate well away from 1 and qdot_st_min
    Ldot_end = 0.37
    c = dict(zip(ph.params, references.single_support(ph.params, m, mdot, 0.0, s, Ldot_end)))
    S = c["q_std"] - c["q_st0"]
    assert S > 0 and c["q_st0"] == m["q_st_v"]
    leg = [c[f"c_leg{i}"] for i in range(5)]
    rate = 0.9
    assert poly(leg, 0) == pytest.approx(m["L_st_v"], abs=1e-12)
    assert poly(leg, S / 2) == pytest.approx(s["L_st_v_nominal"], abs=1e-12)
    assert poly(leg, S) == pytest.approx(s["L_st_nominal"], abs=1e-12)
    assert poly(leg, 0, 1) * rate == pytest.approx(-0.05, rel=1e-9)
    assert poly(leg, S, 1) * rate == pytest.approx(Ldot_end, rel=1e-9)  # eq. (15)'s end slope
    pelvis = [c[f"c_pelvis{i}"] for i in range(6)]
    assert poly(pelvis, 0, 1) * rate == pytest.approx(0.3, rel=1e-9)
    assert poly(pelvis, S / 2, 1) == pytest.approx(0, abs=1e-9) and poly(pelvis, S, 1) == pytest.approx(0, abs=1e-9)
    assert poly(pelvis, S / 2) == pytest.approx(s["k2"] * s["q_P_nominal"], abs=1e-12)
    assert poly(pelvis, 0) == pytest.approx(m["q_P"], abs=1e-12) and poly(pelvis, S) == pytest.approx(s["q_P_nominal"])
    ankle = [c[f"c_ankle{i}"] for i in range(5)]
    assert poly(ankle, S, 1) * rate == pytest.approx(s["Ldot_st_ankle_v_d"], rel=1e-9)
    assert poly(ankle, S) == pytest.approx(s["kE"] * s["ankle_ref"], abs=1e-12)
    swing = [c[f"c_swing_ankle{i}"] for i in range(2)]
    assert poly(swing, 0) == pytest.approx(m["L_sw_ankle_v"], abs=1e-12)
    assert poly(swing, S) == pytest.approx(s["ankle_ref"], abs=1e-12)
    # the end angle of eq. (13) from the toes' separation, the symmetry and time references' starts
    assert c["q_std"] == pytest.approx(references.step_angle(s, m["x_st_toe"] - m["x_sw_toe"]), rel=1e-12)
    assert c["sigma0"] == pytest.approx(m["q_st_v"] + m["q_sw_v"], rel=1e-12)
    assert c["sigma_rate0"] == pytest.approx(0.9 + mdot["q_sw_v"], rel=1e-12)
    assert c["order"] == {"exponential": 1, "settling": 2}[s["ss_time_references"]]  # the references' order
    gains = [k.removeprefix("kp_") for k in ph.params if k.startswith("kp_")]
    assert gains and all(c[f"kp_{o}"] == pytest.approx(s["omega_ss"] ** 2) for o in gains)
    assert all(c[f"kd_{o}"] == pytest.approx(2 * s["zeta_ss"] * s["omega_ss"]) for o in gains)


def test_double_support_references_start_at_the_outputs_and_settle_to_their_targets(olensek_walker):
    """The DS vector: each output's reference starts at its value and rate after the impact;
    the torso settles to q_T,d, the others to where their rate would take them in T_ds_ref."""
    from bipedsim.olensek import references

    w = olensek_walker
    s = dict(w.s, T_ds_ref=0.12, omega_ds=11.0, zeta_ds=0.6, q_T_d=0.05)
    ph = w.phases["ds_left"]
    rng = np.random.default_rng(2)
    m = {k: float(rng.uniform(-1, 1)) for k in references.DS_VALUES.values()}
    mdot = {k: float(rng.uniform(-1, 1)) for k in references.DS_VALUES.values()}
    c = dict(zip(ph.params, references.double_support(ph.params, m, mdot, 0.3, s)))
    assert (c["t0"], c["T_ds_ref"], c["T_ds"]) == (0.3, 0.12, s["T_ds"])
    for o, key in references.DS_VALUES.items():
        assert (c[f"y0_{o}"], c[f"yd0_{o}"]) == (m[key], mdot[key])
        target = 0.05 if o == "torso" else m[key] + 0.12 * mdot[key]
        assert c[f"ytgt_{o}"] == pytest.approx(target, rel=1e-12)
        assert (c[f"kp_{o}"], c[f"kd_{o}"]) == pytest.approx((121.0, 2 * 0.6 * 11.0), rel=1e-12)


@pytest.mark.parametrize("rule", ["exponential", "settling"])
def test_the_time_references_order_follows_the_setting(olensek_walker, rule):
    from bipedsim.olensek import references

    w = olensek_walker
    ph = w.phases["ss_left"]
    m, mdot = ph.monitors(w.x0)
    c = dict(zip(ph.params, references.single_support(ph.params, m, mdot, 0.0, w.s | {"ss_time_references": rule},
                                                      0.3)))
    assert c["order"] == {"exponential": 1, "settling": 2}[rule]


def test_slow_stance_rate_is_floored_at_qdot_st_min(olensek_walker):
    from bipedsim.olensek import references

    w = olensek_walker
    ph = w.phases["ss_left"]
    m, mdot = ph.monitors(w.x0)
    c = dict(zip(ph.params, references.single_support(ph.params, m, dict(mdot, q_st_v=0.01), 0.0, w.s, 0.37)))
    leg = [c[f"c_leg{i}"] for i in range(5)]
    assert poly(leg, c["q_std"] - c["q_st0"], 1) * 0.05 == pytest.approx(0.37, rel=1e-9)


def test_step_angle_of_eq13():
    from bipedsim.olensek.references import step_angle

    s = {"v_gait_d": 1.1, "cad_gait_d": 110.0, "L_leg_nominal": 0.9, "step_rule": "measured"}
    stride = 2 * 1.1 / (110 / 60)
    assert step_angle(s, 0.1) == pytest.approx(math.asin((stride - 0.1) / 1.8), rel=1e-12)
    assert step_angle(s | {"step_rule": "desired"}, 0.1) == pytest.approx(math.asin(stride / 3.6), rel=1e-12)
    with pytest.raises(ValueError):
        step_angle(s | {"L_leg_nominal": 0.1}, 0.0)
    exact = {"v_gait_d": 1.5, "cad_gait_d": 120.0, "L_leg_nominal": 0.5, "step_rule": "measured"}  # a 1.5 m stride
    for separation in (0.5, 2.5, 0.0):  # (1.5 - separation) / 1 exactly 1, exactly -1, 1.5: no angle
        with pytest.raises(ValueError, match="eq. \\(13\\) has no step angle"):
            step_angle(exact, separation)
    assert step_angle(exact, 0.75) == pytest.approx(math.asin(0.75), rel=1e-12)
    assert step_angle(exact, 1.75) == pytest.approx(math.asin(-0.25), rel=1e-12)  # a negative angle is one too


# --- the take-off map (olensek/walker.py, eq. 9) ----------------------------------------

def test_take_off_releases_the_rear_toe_without_an_impulse():
    """At take-off the front toe stays and the rear one lifts: a velocity that already holds
    the front toe and lifts the rear one passes eq. (9) unchanged (no impulse on the lifting
    toe), and the next phase stands on the front leg."""
    from bipedsim.olensek.walker import OlensekWalker

    settings, params = settings_table("case3").resolve("case3", {})
    w = OlensekWalker("case3", settings, params)
    res = w.run(steps=1)
    ev = res.events[-1]
    assert ev.name == "take_off" and ev.phase == "ds_left"  # left was the stance (rear) leg
    model, n = w.model, w.model.n
    x = ev.x_minus.copy()
    q = x[:n]
    Jf, Jr = model.point_jacobian("right_toe", q), model.point_jacobian("left_toe", q)
    # a velocity change that keeps the front (right) toe still and lifts the rear (left) one at 0.1 m/s
    N = np.eye(n) - np.linalg.pinv(Jf) @ Jf
    d = N @ np.linalg.lstsq(Jr @ N, np.array([0.0, 0.1]), rcond=None)[0]
    x[n:] += d
    w.max_steps = None
    name, x_plus, _ = w.reset("take_off", "ds_left", ev.t, x)
    assert name == "ss_right"
    np.testing.assert_allclose(Jr @ x_plus[n:], Jr @ x[n:], atol=1e-9)  # the lifting toe keeps its velocity
    assert (Jr @ x_plus[n:])[1] == pytest.approx(0.1 + (Jr @ ev.x_minus[n:])[1], abs=1e-9)
    np.testing.assert_allclose(Jf @ x_plus[n:], 0.0, atol=1e-9)


# --- contact.py ------------------------------------------------------------------------

def test_impact_impulses_are_the_ground_forces_that_stop_the_points():
    """M (qd+ - qd-) = J^T F with J qd+ = 0 on a hand-made two-mass system: a unit mass
    moving at (1, -2) hits a wall holding its y; the impulse is +2 (pushing up)."""
    from bipedsim.contact import SingularContactError, energy_loss, impact_map

    M = np.diag([1.0, 3.0])
    qd_plus, F = impact_map(M, np.array([[0.0, 1.0]]), np.array([1.0, -2.0]))
    np.testing.assert_allclose(qd_plus, [1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(F, [6.0], rtol=1e-14)
    assert energy_loss(M, np.array([1.0, -2.0]), qd_plus) == pytest.approx(6.0, rel=1e-14)
    with pytest.raises(SingularContactError, match="impact with 2 contact rows"):  # dependent rows
        impact_map(np.diag([1.0, 3.0, 2.0]), np.array([[0.0, 1.0, 0.0], [0.0, 2.0, 0.0]]), np.array([1.0, -2.0, 0.0]))


# --- bench/jacobians.py ------------------------------------------------------------------

def test_benchmark_error_is_measured_against_the_extended_precision_reference(monkeypatch, tmp_path):
    """The compiled Jacobian's error against the 50-digit reference is a real, small number:
    above 0 (it is not compared with itself) and below both finite differences' errors.
    (The derivatives library is taken through CasADi's VM, the same expression graph, and the
    timings are stubbed: this is about the errors, not the speed.)"""
    from bipedsim.backend import DERIVATIVES, MAIN
    from bipedsim.bench import jacobians
    from bipedsim.bench.timing import build_harness

    real_load, real_lib, real_loop = jacobians.load_functions, jacobians.shared_library, jacobians.c_loop_ns
    monkeypatch.setattr(jacobians, "load_functions",
                        lambda name, kind="compiled", library=MAIN: real_load(name, "casadi" if library == DERIVATIVES
                                                                              else kind, library))
    monkeypatch.setattr(jacobians, "shared_library",
                        lambda name, library=MAIN: None if library == DERIVATIVES else real_lib(name))
    monkeypatch.setattr(jacobians, "c_loop_ns",
                        lambda exe, lib, *a, **k: (3000.0, None) if lib is None else real_loop(exe, lib, *a, **k))
    monkeypatch.setattr(jacobians, "median_time", lambda f, reps: (f(), 2e-6)[1])  # s per call
    model = bipedsim.load_model("olensek8")
    rng = np.random.default_rng(3)
    q, qd = rng.uniform(-1, 1, model.n), rng.normal(0, 1, model.n)
    row = jacobians.jacobian_row(model, build_harness(tmp_path), "bias_forces", "bias_forces_jacobian",
                                  [q, qd, model.p], 2, True)
    err = row["jacobian_max_error"]
    assert 0 < err < 1e-13
    assert err < row["jacobian_fd_central_max_error"] < row["jacobian_fd_forward_max_error"]
    # the units: c_loop_ns gives ns per call, median_time s per call; the row has microseconds
    assert row["jacobian_c_us"] == pytest.approx(3.0) and row["jacobian_python_us"] == pytest.approx(2.0)
    assert row["jacobian_vm_us"] == pytest.approx(2.0) and row["rhs_python_us"] == pytest.approx(2.0)
    assert row["jacobian_fd_central_python_us"] == pytest.approx(2.0)
    assert 0.005 < row["rhs_c_us"] < 1e3 and 0.005 < row["jacobian_fd_central_c_us"] < 1e4  # measured, in us
    sweep = row["fd_error_by_step"]["central"]
    assert min(sweep.values()) > err and max(sweep.values()) < 1  # the sweep is against the reference too
    assert list(sweep) == [f"1e-{k:02d}" for k in range(2, 13)]
    assert 1e-10 < min(row["fd_error_by_step"]["forward"].values()) < 1e-6  # forward differences: ~sqrt(eps)
    # each entry is the error of differences with the step it names, against the reference
    from bipedsim.backend import load_functions
    from bipedsim.bench.precision import reference_jacobian

    inputs = [q, qd, model.p]
    ref = reference_jacobian(load_functions("olensek8", "casadi")[1]["bias_forces"]._f, inputs, wrt=2)
    fd = jacobians._fd_python(model.functions["bias_forces"], inputs, 2, 1e-4, True)
    assert sweep["1e-04"] == pytest.approx(jacobians.rel_err(fd, ref), rel=1e-9)


# --- braun/analysis.py -------------------------------------------------------------------

@pytest.fixture(scope="module")
def braun_runs():
    """braun-nominal for 3 s from x = 0 and from x = 3 m."""
    from bipedsim.braun import run

    out = {}
    for x0 in (0.0, 3.0):
        settings, params = settings_table("braun-nominal").resolve("braun-nominal", {"init_x": x0})
        out[x0] = run("braun-nominal", settings, params, steps=None, duration=3.0)
    return out


def test_braun_mean_speed_is_the_distance_walked_from_a_start_away_from_the_origin(braun_runs):
    """braun7 started 3 m from the origin walks as it does from x = 0 (the model is invariant
    under horizontal translation): the same mean speed, (x[-1] - x[0]) / T of its trajectory."""
    for x0, r in braun_runs.items():
        assert r.x[0, 0] == pytest.approx(x0)
        assert r.extra["mean_speed"] == pytest.approx((r.x[-1, 0] - r.x[0, 0]) / r.simulated_time, rel=1e-12)
        assert r.extra["distance_m"] == pytest.approx(r.x[-1, 0] - r.x[0, 0], rel=1e-12)
        assert r.extra["speed_error_vs_paper"] == pytest.approx(r.extra["mean_speed"] / 0.88 - 1, rel=1e-12)
    assert braun_runs[3.0].extra["mean_speed"] == pytest.approx(braun_runs[0.0].extra["mean_speed"], rel=1e-6)
    assert 0.3 < braun_runs[0.0].extra["mean_speed"] < 1.5
    step_speeds = [s.speed for s in braun_runs[3.0].steps]
    assert step_speeds == pytest.approx([s.speed for s in braun_runs[0.0].steps], rel=1e-6)


def test_braun_summary_figures_recomputed_from_the_run(braun_runs):
    """The ground forces, contact flags, work, cost of transport, pulling share and steps of
    a braun7 run, recomputed from its multipliers, active items, torques and states."""
    from bipedsim.braun.analysis import _dt_weights
    from bipedsim.braun.system import ITEM_ROW, ITEMS, ROWS

    r = braun_runs[0.0]
    lam, active, e = r.extra["lambda"], r.extra["active"], r.extra
    col = lambda name: lam[:, ROWS.index(name)]
    for k, (side, axis) in enumerate((("left", "x"), ("left", "z"), ("right", "x"), ("right", "z"))):
        np.testing.assert_allclose(r.forces[:, k], col(f"{side}_toe_{axis}") + col(f"{side}_heel_{axis}"), atol=1e-9)
    item = lambda name: active[:, ITEMS.index(name)]
    for k, side in enumerate(("left", "right")):
        np.testing.assert_array_equal(r.extra["in_contact"][:, k], item(f"{side}_toe") | item(f"{side}_heel"))
    model = bipedsim.load_model("braun7")
    n, w = model.n, _dt_weights(r.t)
    power = r.torques * (r.x[:, n:] @ model.input_matrix(r.x[0, :n]))
    w_pos, w_abs = (np.maximum(power, 0).sum(axis=1) * w).sum(), (np.abs(power).sum(axis=1) * w).sum()
    W, d = model.total_mass() * 9.81, e["distance_m"]
    assert e["positive_work_J"] == pytest.approx(w_pos, rel=1e-12)
    assert (e["cost_of_transport"], e["cost_of_transport_abs"]) == pytest.approx((w_pos / (W * d), w_abs / (W * d)),
                                                                                 rel=1e-12)
    uni = np.array([lam[:, ITEM_ROW[k]] for k in ITEMS]).T
    pulls = (active & (uni < -1e-6)).any(axis=1)
    assert e["pulling_force_share"] == pytest.approx(w[pulls].sum() / w[active.any(axis=1)].sum(), rel=1e-12)
    assert 0 < e["pulling_force_share"] < 1  # the default reading pulls, at times
    steps = r.steps
    assert len(steps) >= 3
    for s in steps:
        i0, i1 = (int(np.searchsorted(r.t, tt, side="right") - 1) for tt in (s.t_start, s.t_end))
        assert s.speed == pytest.approx((r.x[i1, 0] - r.x[i0, 0]) / (s.t_end - s.t_start), rel=1e-9)
        sel = (r.t >= s.t_start) & (r.t <= s.t_end)
        both = r.extra["in_contact"][sel].all(axis=1)
        assert s.double_support == pytest.approx(np.sum(np.diff(r.t[sel]) * both[:-1]), abs=1e-12)
        assert 0 <= s.double_support < s.t_end - s.t_start
        # the smallest normal force of an active toe or heel in the step
        normals = np.column_stack([col(f"{p}_z") for p in ("right_toe", "right_heel", "left_toe", "left_heel")])
        held = np.column_stack([item(p) for p in ("right_toe", "right_heel", "left_toe", "left_heel")])
        assert s.min_normal_force == pytest.approx(normals[sel][held[sel]].min(), rel=1e-12)
    # the step the run ended in: from the last heel strike to the end
    p = e["partial_step"]
    i0 = int(np.searchsorted(r.t, steps[-1].t_end, side="right") - 1)
    assert (p["t_start"], p["t_end"]) == (steps[-1].t_end, r.t[-1])
    assert p["speed"] == pytest.approx((r.x[-1, 0] - r.x[i0, 0]) / (r.t[-1] - steps[-1].t_end), rel=1e-12)


# --- settings.py -----------------------------------------------------------------------

def test_numbers_are_checked_against_their_domain():
    from bipedsim.settings import check_number

    assert check_number("a", "1.5", "positive", "m", "") == 1.5 and check_number("a", 0, "nonnegative", "m", "") == 0
    assert check_number("a", -3, "real", "m", "") == -3.0
    for value, domain in ((0, "positive"), (-1e-300, "nonnegative"), (math.inf, "real"), (math.nan, "real"),
                          (True, "real"), (np.bool_(False), "real"), (1 + 0j, "real"), ("x", "real"), (None, "real")):
        with pytest.raises(ValueError, match="^a "):
            check_number("a", value, domain, "m", "")
    with pytest.raises(ValueError, match=r"a = -1 is not physical: it must be > 0 \(kg: mass\)"):
        check_number("a", -1, "positive", "kg", "mass", physical=True)
    with pytest.raises(ValueError, match=r"a = -1 must be >= 0"):
        check_number("a", -1, "nonnegative", "kg", "mass")


def test_limits_are_a_closed_interval():
    from bipedsim.settings import SLOPE, TOLERANCE, Setting, check_limits

    assert TOLERANCE == (0.0, 1e-2) and SLOPE == (-45.0, 45.0)
    assert check_limits("s", 45.0, SLOPE, "deg") == 45.0 and check_limits("s", -45.0, SLOPE, "deg") == -45.0
    assert check_limits("s", 1e9, None, "deg") == 1e9
    with pytest.raises(ValueError, match=r"s = 45.1 is outside \[-45, 45\] deg"):
        check_limits("s", 45.1, SLOPE, "deg")
    tol = Setting("rtol", 1e-8, "-", "tolerance", "positive", "sim", TOLERANCE)
    import dataclasses

    with pytest.raises(dataclasses.FrozenInstanceError):  # a table's settings cannot be changed in place
        tol.default = 1.0
    assert tol.check(1e-2) == 1e-2 and tol.check("1e-6") == 1e-6
    for bad in (0.0, 0.011):
        with pytest.raises(ValueError):
            tol.check(bad)


def test_a_choice_or_a_number():
    from bipedsim.settings import Setting

    rule = Setting("rule", "desired", "-", "", "desired|measured")
    assert rule.check("measured") == "measured"
    with pytest.raises(ValueError, match="rule = 'sometimes' is not one of desired, measured"):
        rule.check("sometimes")
    t = Setting("T", "auto", "s", "time", "positive|auto", limits=(0.0, 2.0))
    assert t.check("auto") == "auto" and t.check("0.5") == 0.5 and t.check(2.0) == 2.0
    with pytest.raises(ValueError, match=r"T = '-1': use a number > 0 \(s\) or auto"):
        t.check("-1")
    with pytest.raises(ValueError, match="outside"):
        t.check(2.5)
    with pytest.raises(ValueError):  # a plain numeric domain is not a choice of its own name
        Setting("x", 0.0, "m", "", "positive").check("positive")


def test_assignments_and_changes_are_parsed():
    import warnings

    from bipedsim.settings import parse_assignments, parse_changes

    assert parse_assignments([" a = 1 ", "b=x=y"]) == {"a": "1", "b": "x=y"}
    for bad in ("a", "=1", "a=", " =1", "a= "):
        with pytest.raises(ValueError, match="--set takes NAME=VALUE"):
            parse_assignments([bad])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert parse_assignments(["a=1", "a= 1"]) == {"a": "1"}  # the same value twice: no warning
    with pytest.warns(UserWarning, match=r"--set a given twice \(1, then 2\): using 2"):
        assert parse_assignments(["a=1", "a=2"]) == {"a": "2"}
    assert parse_changes([["3", " kp = 0.5"]]) == [("3", "kp", "0.5")]
    for bad in ("kp", "=1", "kp="):
        with pytest.raises(ValueError, match="--at takes TIME NAME=VALUE"):
            parse_changes([["1", bad]])


def test_changes_apply_at_the_first_step_start_at_or_after_their_time():
    from bipedsim.settings import ChangeSchedule, Setting

    table = [Setting("kp", 0.1, "-", "", "real"), Setting("rule", "a", "-", "", "a|b"), Setting("m", 1.0, "kg", "")]
    sched = ChangeSchedule([("2.0", "kp", "0.3"), (1.0, "rule", "b"), (1.0, "kp", 0.2), (9.0, "kp", 1.0)], table,
                           ("kp", "rule"))
    assert sched.due(0.5, 1) == {}
    assert sched.due(1.0, 2) == {"rule": "b", "kp": 0.2}  # at its time exactly, in the given order
    assert sched.at_step(2) == ["rule=b", "kp=0.2"] and sched.at_step(3) == []
    assert sched.due(3.0, 4) == {"kp": 0.3}
    rec = sched.record()
    assert [(c["name"], c["t_applied"], c["step"]) for c in rec] == [("rule", 1.0, 2), ("kp", 1.0, 2), ("kp", 3.0, 4),
                                                                     ("kp", None, None)]
    for bad, match in ((("x", "kp", 1),), "must be a number"), (((-1, "kp", 1),), ">= 0"), \
                      (((1, "m", 2),), "cannot change during a run"), (((1, "zz", 2),), "unknown setting"), \
                      (((1, "kp"),), "a change is"), ((5,), "a change is"), (((1, "rule", "c"),), "not one of"):
        with pytest.raises(ValueError, match=match):
            ChangeSchedule(bad, table, ("kp", "rule"))


def test_a_settings_table_resolves_cases_overrides_and_model_parameters():
    import warnings

    from bipedsim.settings import Setting, SettingsTable

    class Info:
        def __init__(self, group=None):
            self.group, self.default, self.unit, self.description = group, 1.0, "kg", "a mass"

        def check(self, raw):
            return float(raw)

    table = SettingsTable([Setting("kp", 0.1, "-", "gain"), Setting("mode", "a", "-", "", "a|b"),
                           Setting("mu", 0.5, "-", "friction", "nonnegative", only_under=("mode", ("b",)))],
                          {"c1": {}, "c2": {"kp": 0.4}}, {"mass": Info(), "com_x": Info(("com", 0))})
    assert table.names() == ["kp", "mode", "mu", "com_x", "mass"]
    assert table.resolve("c2", {}) == ({"kp": 0.4, "mode": "a", "mu": 0.5}, {})
    values, model = table.resolve("c2", {"kp": "0.7", "mass": "2", "com": "0.1,0.2"})
    assert values["kp"] == 0.7 and model == {"mass": 2.0, "com": ("0.1", "0.2")}
    with pytest.raises(ValueError, match="unknown case 'c3'; cases: c1, c2"):
        table.resolve("c3", {})
    with pytest.raises(ValueError, match="unknown setting 'kq'; allowed: kp, mode, mu, com_x, mass, com"):
        table.resolve("c1", {"kq": 1})
    with pytest.warns(UserWarning, match=r"mu=0.2 does nothing under mode=a \(it acts under mode=b\)"):
        table.resolve("c1", {"mu": 0.2})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table.resolve("c1", {"mu": 0.2, "mode": "b"})
    auto = SettingsTable([Setting("T", "auto", "s", "a time", "positive|auto")], {"c": {}}, {})
    assert "T                      auto=0.25    s          a time" in auto.listing("c", derive=lambda v: {"T": 0.25})
    listing = table.listing("c2", derive=lambda v: {}).splitlines()
    assert listing[0].split() == ["name", "value", "unit", "description"] and "# controller" in listing
    assert "kp                     0.4          -          gain" in listing
    assert listing[-3] == "# model (physical parameters)" and listing[-1].split()[:3] == ["com_x", "1", "kg"]


def test_benchmark_error_measures_by_hand():
    from bipedsim.bench.jacobians import _leading, multiplier_error, rel_err

    assert rel_err([1.0, 2.5], np.array([1.0, 2.0])) == pytest.approx(0.25, rel=1e-15)  # max |a - ref| / max |ref|
    assert rel_err([1e-301], np.zeros(1)) == pytest.approx(1e-301 / 1e-300)
    ev = np.array([0.1, -0.5, 0.3 + 0.4j, 0.2, -0.05])
    np.testing.assert_array_equal(_leading(ev), [-0.5, 0.3 + 0.4j, 0.2])  # |.|: 0.5, 0.5 (stable order), 0.2
    assert len(_leading(ev, 4)) == 4
    # the three largest of ev against their nearest in the reference
    assert multiplier_error(ev, np.array([-0.49, 0.3 + 0.41j, 0.25, 0.0])) == pytest.approx(0.05, rel=1e-12)
    assert multiplier_error(ev, np.array([-0.5, 0.3 + 0.4j, 0.2, 0.1]), k=4) == pytest.approx(0.0, abs=1e-15)


def test_braun_impact_measures_by_hand():
    from types import SimpleNamespace

    from bipedsim.braun.analysis import impact_measures

    ev = lambda imp: SimpleNamespace(info={"impulses": imp})
    m = impact_measures([ev({"right_heel_x": -3.0, "right_heel_z": 8.0, "right_toe_z": 2.0, "left_toe_x": 0.4,
                             "left_toe_z": 0.5, "right_knee": -0.7}),
                         ev({"left_heel_z": -1.5, "left_heel_x": 1.0, "left_toe_x": 1.0, "left_toe_z": 4.0}),
                         SimpleNamespace(info={})])
    assert m["worst_pulling_normal_impulse"] == -1.5 and m["worst_pulling_knee_impulse"] == -0.7
    assert m["max_impulse_friction_ratio"] == pytest.approx(0.8)  # left, 2nd event: 2 / 2.5 (right: 3 / 10)
    assert m["max_tangential_impulse_light_foot"] == pytest.approx(0.4)  # left, 1st event: 0.5 N s < 1 N s
    # exactly 1 N s counts as taking the impact
    assert impact_measures([ev({"left_toe_x": 0.5, "left_toe_z": 1.0})])["max_impulse_friction_ratio"] == 0.5
    assert impact_measures([]) == {"worst_pulling_normal_impulse": 0.0, "worst_pulling_knee_impulse": 0.0,
                                   "max_impulse_friction_ratio": 0.0, "max_tangential_impulse_light_foot": 0.0}


def test_braun_trapezoid_weights_and_upper_body_settling():
    from bipedsim.braun.analysis import _dt_weights, theta_stats

    t = np.array([0.0, 0.1, 0.3, 0.3, 0.6])  # an event repeats t = 0.3
    np.testing.assert_allclose(_dt_weights(t), [0.05, 0.15, 0.1, 0.15, 0.15], atol=1e-15)
    assert _dt_weights(t).sum() == pytest.approx(0.6)
    t = np.linspace(0, 5, 51)
    theta = np.radians(np.where(t < 2, 10.0, 1.0) + np.where(t >= 4, 0.5, 0.0))
    steps = [step(k, float(k), k + 1.0, 0.1) for k in range(5)]
    s = theta_stats(t, theta, steps)
    assert s["settled_after_steps"] == 2 and s["final_mean"] == pytest.approx(s["per_step_mean"][-1])
    assert s["per_step_mean"][0] == pytest.approx(10.0) and s["per_step_mean"][3] == pytest.approx(1.0 + 0.5 / 11)
    assert theta_stats(t, theta, steps[:2])["settled_after_steps"] is None  # fewer than three steps
    assert theta_stats(t, theta, [])["final_mean"] == pytest.approx(1.5)
    assert theta_stats(t, theta, [step(9, 7.0, 8.0, 0.1)])["per_step_mean"] == []


# --- braun/system.py ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def braun_system():
    from bipedsim.braun.system import BraunSystem

    settings, params = settings_table("braun-nominal").resolve("braun-nominal", {})
    return BraunSystem(bipedsim.load_model("braun7", **params), settings), settings


def test_braun_rows_are_gaps_with_their_rates_and_gradients(braun_system):
    """The contact rows at a random state: the z row of a toe or heel is its height (flat
    ground), a row's rate is its gradient times the velocity; counters start at zero."""
    from bipedsim.braun.system import ROWS

    system, _ = braun_system
    assert (system.qp_infeasible_calls, system.inconsistent_events, system.qp_worst_violation) == (0, 0, 0.0)
    assert system.use_desired == 1.0  # the default reading, desired
    rng = np.random.default_rng(5)
    q, qd = rng.uniform(-0.5, 0.5, 9), rng.normal(0, 1, 9)
    q[1] = 1.0
    gaps, rates, A = system.rows(q, qd)
    np.testing.assert_allclose(rates, A @ qd, rtol=1e-10, atol=1e-12)
    for point in ("right_toe", "left_heel"):
        assert gaps[ROWS.index(f"{point}_z")] == pytest.approx(system.model.point_position(point, q)[1], abs=1e-12)
    touch, g, v = system.touching(q, qd)
    assert touch == [] and g["left_heel"] == gaps[ROWS.index("left_heel_z")]


def test_settings_listing_shows_auto_values_only_for_auto_settings():
    """The settings listing (`params`) shows `auto=<value>` for a setting left at auto, and a
    setting given a number as that number, though the derivation returns every start setting."""
    from bipedsim.olensek import derived_settings

    table = settings_table("case3")
    values, _ = table.resolve("case3", {})
    derived = derived_settings(values)
    assert values["init_hip_z"] == "auto" and "init_front_foot" in derived  # both kinds are derived
    rows = {line.split()[0]: line.split()[1] for line in table.listing("case3", derived_settings).splitlines()
            if line and not line.startswith(("#", "name"))}
    assert rows["init_hip_z"] == f"auto={derived['init_hip_z']:.4g}"
    assert rows["init_front_foot"] == f"{values['init_front_foot']:.6g}"


def test_init_from_setting_says_what_the_cycle_leaves_out():
    from bipedsim.settings import init_from_setting

    plain, orbit = init_from_setting("the printed state", "init"), init_from_setting("x", "init", "without the push")
    assert "'rest': the printed state" in plain.description and "  " not in plain.description
    assert "same settings without the push (time 0" in orbit.description
    assert plain.default == "rest" and plain.domain == "rest|cycle"
