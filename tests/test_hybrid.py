"""The hybrid engine against systems with analytic solutions: oscillators, a bouncing
ball, a piecewise-linear oscillator.  Bounds are stated next to the measured values."""

import math
import re
from fractions import Fraction

import numpy as np
import pytest

from bipedsim.hybrid import (DOPRI5_A, DOPRI5_B4, DOPRI5_B5, DOPRI5_C, DOPRI5_E, Guard, Phase, Stop,
                             dopri5_step, simulate)

GRAVITY = 9.81
NO_GUARDS = np.empty(0)


def oscillator(omega=1.0):
    """x'' = -omega^2 x as a first-order system (x, v)."""
    return lambda t, x: np.array([x[1], -omega**2 * x[0]])


def free_phase(f, name="osc", project=None):
    return Phase(name, dopri5_step(f), lambda x, t: NO_GUARDS, (), project)


def ball_phase(*extra_guards, floor=Guard("floor"), level=1.0):
    """Ballistic flight (y, v); guard 0 is the floor y = 0, the others the height y - level."""
    specs = (floor, *extra_guards)
    n_level = len(extra_guards)
    return Phase("flight", dopri5_step(lambda t, x: np.array([x[1], -GRAVITY])),
                 lambda x, t: np.array([x[0]] + [x[0] - level] * n_level), specs)


def bounce(e):
    """Reset map of an impact with coefficient of restitution e."""
    def reset(guard, phase, t, x):
        return "flight", np.array([x[0], -e * x[1]]), {"v_minus": x[1]}
    return reset


def bounce_times(y0, e, n):
    """Impact times of a ball dropped from rest at height y0: t_1 = sqrt(2 y0 / g), then
    flights of 2 e^k v_1 / g with impact speed v_1 = sqrt(2 g y0)."""
    v1 = math.sqrt(2 * GRAVITY * y0)
    return math.sqrt(2 * y0 / GRAVITY) + np.concatenate([[0.0], np.cumsum(2 * v1 * e ** np.arange(1, n) / GRAVITY)])


# 1. Integrator accuracy ------------------------------------------------------------------

def test_dopri5_tableau_is_consistent():
    for c, row in zip(DOPRI5_C, DOPRI5_A):
        assert math.isclose(sum(row), c, abs_tol=1e-15)
    assert math.isclose(sum(DOPRI5_B5), 1.0) and math.isclose(sum(DOPRI5_B4), 1.0)
    assert DOPRI5_A[-1] == DOPRI5_B5[:6]  # FSAL: the last stage is at the 5th-order solution
    exact_e = [Fraction(b5).limit_denominator(10**6) - Fraction(b4).limit_denominator(10**6)
               for b5, b4 in zip(DOPRI5_B5, DOPRI5_B4)]
    assert DOPRI5_E == tuple(map(float, exact_e))  # B5 - B4 computed exactly, rounded once


def test_dopri5_step_orders():
    """Halving h divides the local error of y5 by 2^6 and the estimate y5 - y4 by 2^5
    (measured 64.2 and 31.95 from h = 0.2 to 0.1)."""
    step = dopri5_step(oscillator())
    errors, estimates = [], []
    for h in (0.2, 0.1):
        y, est = step(np.array([1.0, 0.0]), 0.0, h)
        errors.append(np.abs(y - [math.cos(h), -math.sin(h)]).max())
        estimates.append(np.abs(est).max())
    assert 60 < errors[0] / errors[1] < 68
    assert 30 < estimates[0] / estimates[1] < 34


def test_oscillator_global_error_scales_with_tolerance():
    """Five periods of x'' = -x: max error 3.8e-10 at rtol=1e-10 (bound 1e-9), about 4*rtol
    at every tolerance."""
    t_end = 10 * math.pi
    errors = {}
    for rtol in (1e-6, 1e-8, 1e-10):
        res = simulate({"osc": free_phase(oscillator())}, None, "osc", [1.0, 0.0], 0.0, t_end,
                       rtol=rtol, atol=rtol / 100)
        assert res.status == "completed" and res.t[-1] == t_end
        errors[rtol] = np.abs(res.x - np.c_[np.cos(res.t), -np.sin(res.t)]).max()
    assert errors[1e-10] < 1e-9
    assert errors[1e-6] / errors[1e-8] > 30 and errors[1e-8] / errors[1e-10] > 30


def test_relative_error_of_a_growing_solution():
    """x' = x^2, x(0) = 1, so x = 1/(1 - t), up to x = 10: max relative error 1.4e-10 at rtol=1e-10."""
    phase = free_phase(lambda t, x: x * x, "blowup")
    res = simulate({"blowup": phase}, None, "blowup", [1.0], 0.0, 0.9, rtol=1e-10, atol=1e-14)
    assert np.abs(res.x[:, 0] * (1 - res.t) - 1).max() < 5e-10


def test_h_max_bounds_the_step():
    res = simulate({"osc": free_phase(oscillator())}, None, "osc", [1.0, 0.0], 0.0, 2.0, h_max=0.01)
    assert np.diff(res.t).max() <= 0.01 * (1 + 1e-12) and res.t[-1] == 2.0


def test_projection_keeps_the_state_on_its_manifold():
    """A point rotating on the unit circle, renormalized after every step."""
    unit = free_phase(oscillator(), "circle", project=lambda x, t: x / np.linalg.norm(x))
    res = simulate({"circle": unit}, None, "circle", [1.0, 0.0], 0.0, 20.0, rtol=1e-6)
    assert np.abs(np.linalg.norm(res.x, axis=1) - 1).max() < 1e-15
    assert np.abs(res.x[-1] - [math.cos(20.0), -math.sin(20.0)]).max() < 1e-5


# 2. Bouncing ball: event location and resets ----------------------------------------------

def test_bouncing_ball_impact_times_and_resets():
    """Impact times within 1e-9 s of t_k (measured 1.4e-10), the pre-impact state on the
    floor to 1e-9 m (measured 1.7e-10) and on its far side, v+ = -e v-."""
    e, n = 0.8, 10
    res = simulate({"flight": ball_phase()}, bounce(e), "flight", [1.0, 0.0], 0.0, 10.0,
                   h_max=0.05, max_events=n)
    assert res.status == "max_events" and len(res.events) == n
    t_k = bounce_times(1.0, e, n)
    v1 = math.sqrt(2 * GRAVITY)
    for k, ev in enumerate(res.events):
        assert (ev.name, ev.phase, ev.next_phase) == ("floor", "flight", "flight")
        assert abs(ev.t - t_k[k]) < 1e-9
        assert -1e-9 < ev.x_minus[0] <= 0 and ev.guard_value == ev.x_minus[0]
        assert abs(ev.x_minus[1] + e**k * v1) < 1e-8
        assert ev.x_plus[1] == -e * ev.x_minus[1] and ev.info == {"v_minus": ev.x_minus[1]}
        i = np.flatnonzero(res.t == ev.t)  # both sides of the event are samples
        assert len(i) == 2 and i[1] == i[0] + 1
        assert np.array_equal(res.x[i[0]], ev.x_minus) and np.array_equal(res.x[i[1]], ev.x_plus)
    assert res.t[-1] == res.events[-1].t  # stopped right after the last reset


def test_on_event_can_stop_after_n_bounces():
    def stop_after_five(event):
        if len(seen) == 4:
            raise Stop("done", "five bounces", {"n": 5})
        seen.append(event)

    seen = []
    res = simulate({"flight": ball_phase()}, bounce(0.5), "flight", [1.0, 0.0], 0.0, 10.0,
                   h_max=0.05, on_event=stop_after_five)
    assert (res.status, res.reason, res.info) == ("done", "five bounces", {"n": 5})
    assert len(res.events) == 5 and np.array_equal(res.x[-1], res.events[-1].x_plus)
    assert np.allclose([ev.t for ev in res.events], bounce_times(1.0, 0.5, 5), rtol=0, atol=1e-9)


# 3. Direction handling ------------------------------------------------------------------

def test_guard_directions_and_non_terminal_events():
    """Thrown up from y0 = 0.2 at v0 = 4 through the level y = 1: the +1 guard fires on the
    way up, the -1 guard on the way down, the 0 guard both times; the flight goes on."""
    level_guards = (Guard("down", -1, False), Guard("up", +1, False), Guard("either", 0, False))
    y0, v0 = 0.2, 4.0
    res = simulate({"flight": ball_phase(*level_guards)}, bounce(0.5), "flight", [y0, v0], 0.0, 10.0,
                   h_max=0.05, max_events=5)
    root = math.sqrt(v0**2 - 2 * GRAVITY * (1.0 - y0))  # y0 + v0 t - g t^2 / 2 = 1
    t_up, t_down = (v0 - root) / GRAVITY, (v0 + root) / GRAVITY
    names = [ev.name for ev in res.events]
    assert names == ["up", "either", "down", "either", "floor"]
    for ev, t in zip(res.events[:4], [t_up, t_up, t_down, t_down]):
        assert abs(ev.t - t) < 1e-9 and ev.next_phase == "flight" and ev.x_plus is ev.x_minus
    t_floor = (v0 + math.sqrt(v0**2 + 2 * GRAVITY * y0)) / GRAVITY
    assert abs(res.events[4].t - t_floor) < 1e-9


def test_simultaneous_crossings_record_the_non_terminal_then_reset():
    """A non-terminal copy of the floor guard crosses at the same time as the floor."""
    res = simulate({"flight": ball_phase(Guard("touch", -1, False), level=0.0)}, bounce(0.8), "flight",
                   [1.0, 0.0], 0.0, 10.0, h_max=0.05, max_events=6)
    assert [ev.name for ev in res.events] == ["touch", "floor"] * 3
    for touch, floor in zip(res.events[::2], res.events[1::2]):
        assert touch.t == floor.t and touch.next_phase == "flight" and touch.x_plus[1] < 0 < floor.x_plus[1]
    assert np.allclose([ev.t for ev in res.events[1::2]], bounce_times(1.0, 0.8, 3), rtol=0, atol=1e-9)


def test_upward_floor_guard_ignores_a_falling_ball():
    phase = ball_phase(floor=Guard("floor", direction=+1))
    res = simulate({"flight": phase}, bounce(0.8), "flight", [1.0, 0.0], 0.0, 2.0, h_max=0.05)
    assert res.status == "completed" and res.events == [] and res.x[-1, 0] < -15


def test_guard_starting_on_its_triggered_side_must_come_back_first():
    """Below the floor and falling: no sign change from + to -, so no impact."""
    res = simulate({"flight": ball_phase()}, bounce(0.8), "flight", [-0.1, -1.0], 0.0, 1.0, h_max=0.05)
    assert res.status == "completed" and res.events == []


# 4. Phase switching ---------------------------------------------------------------------

def test_piecewise_linear_oscillator_alternates_phases():
    """x'' = -w1^2 x for x > 0 (phase "right"), -w2^2 x for x < 0 ("left"), from x = 1 at
    rest: crossings at pi/(2 w1) (a quarter period), then alternately half periods pi/w2 and
    pi/w1, always at speed w1.  Crossing times within 1e-9 s."""
    w1, w2 = 1.0, 3.0
    phases = {
        "right": Phase("right", dopri5_step(oscillator(w1)), lambda x, t: x[:1], (Guard("to_left", -1),)),
        "left": Phase("left", dopri5_step(oscillator(w2)), lambda x, t: x[:1], (Guard("to_right", +1),)),
    }
    other = {"right": "left", "left": "right"}

    def switch(guard, phase, t, x):
        return other[phase], x, {}

    res = simulate(phases, switch, "right", [1.0, 0.0], 0.0, 12.0, rtol=1e-12, atol=1e-14)
    assert res.status == "completed" and res.t[-1] == 12.0
    half_periods = np.resize([math.pi / w2, math.pi / w1], len(res.events) - 1)
    t_cross = math.pi / (2 * w1) + np.concatenate([[0.0], np.cumsum(half_periods)])
    assert len(res.events) == 6 and t_cross[-1] < 12.0 < t_cross[-1] + half_periods[0]
    for k, ev in enumerate(res.events):
        assert (ev.phase, ev.next_phase) == (("right", "left") if k % 2 == 0 else ("left", "right"))
        assert abs(ev.t - t_cross[k]) < 1e-9
        assert abs(ev.x_minus[0]) < 1e-9 and abs(abs(ev.x_minus[1]) - w1) < 1e-9
    right = res.phase == "right"
    assert res.x[right, 0].min() > -1e-9 and res.x[~right, 0].max() < 1e-9
    assert math.isclose(-res.x[~right, 0].min(), w1 / w2, rel_tol=1e-3)  # amplitude in "left"


# 5. Stops and failures keep the trajectory ----------------------------------------------

def test_stop_from_reset_keeps_the_trajectory():
    def fall_on_third(guard, phase, t, x):
        fall_on_third.n += 1
        if fall_on_third.n == 3:
            raise Stop("fell", f"third impact at t={t:.3f}", {"speed": -x[1]})
        return bounce(0.8)(guard, phase, t, x)

    fall_on_third.n = 0
    res = simulate({"flight": ball_phase()}, fall_on_third, "flight", [1.0, 0.0], 0.0, 10.0, h_max=0.05)
    last = res.events[-1]
    assert res.status == "fell" and res.reason.startswith("third impact at t=")
    assert len(res.events) == 3 and last.next_phase is None and last.x_plus is last.x_minus
    assert res.info == last.info == {"speed": -last.x_minus[1]}
    assert res.t[-1] == last.t and np.array_equal(res.x[-1], last.x_minus)
    assert abs(last.t - bounce_times(1.0, 0.8, 3)[-1]) < 1e-9


def test_nan_right_hand_side_is_an_error_naming_phase_and_time():
    def f(t, x):
        return oscillator()(t, x) if t < 0.5 else np.full(2, np.nan)

    res = simulate({"osc": free_phase(f)}, None, "osc", [1.0, 0.0], 0.0, 1.0, h_max=0.01)
    assert res.status == "error" and "'osc'" in res.reason
    assert res.info["cause"] == "non_finite"  # so that a walker can call it a fall without reading the text
    t_fail = float(re.search(r"t=([-+.e\d]+)", res.reason).group(1))
    assert abs(t_fail - res.t[-1]) < 1e-9 and 0.49 <= t_fail < 0.5  # the last accepted time
    assert np.isfinite(res.x).all() and np.allclose(res.x[:, 0], np.cos(res.t), atol=1e-8)


def test_nan_guard_is_an_error_naming_the_guard():
    """The guard is undefined below x = -0.5 (after its non-terminal crossing at x = 0.5)."""
    def guards(x, t):
        return np.array([x[0] - 0.5 if x[0] > -0.5 else np.nan])

    phase = Phase("p", dopri5_step(oscillator()), guards, (Guard("half", terminal=False),))
    res = simulate({"p": phase}, None, "p", [1.0, 0.0], 0.0, 5.0)
    assert res.status == "error" and "half" in res.reason and "'p'" in res.reason
    assert res.info["cause"] == "non_finite"
    assert len(res.events) == 1 and abs(res.events[0].t - math.acos(0.5)) < 1e-9
    assert res.x[-1, 0] > -0.5 and abs(math.cos(res.t[-1]) + 0.5) < 0.1


def test_step_size_below_h_min_is_an_error():
    def never_accurate(x, t, h):
        return x.copy(), np.ones_like(x)

    phase = Phase("stuck", never_accurate, lambda x, t: NO_GUARDS, ())
    res = simulate({"stuck": phase}, None, "stuck", [1.0], 0.0, 1.0, h_min=1e-6)
    assert res.status == "error" and "h_min" in res.reason and "'stuck'" in res.reason
    assert len(res.t) == 1 and res.stats["n_steps"] == 0 and res.stats["n_rejected"] > 0


# 6. A guard at zero when a phase starts --------------------------------------------------

@pytest.mark.parametrize("y0", [0.0, 1e-12, -1e-12])
def test_guard_at_zero_at_phase_start_does_not_retrigger(y0):
    """Launched upward from the floor: the first impact is after the flight time 2 v0 / g."""
    v0 = 3.0
    res = simulate({"flight": ball_phase()}, bounce(0.8), "flight", [y0, v0], 0.0, 5.0,
                   h_max=0.05, max_events=1)
    assert len(res.events) == 1 and abs(res.events[0].t - 2 * v0 / GRAVITY) < 1e-9


@pytest.mark.parametrize("x0", [0.0, 1e-12, -1e-12, 5e-10])
def test_guard_starting_on_zero_and_heading_down_waits_to_leave_zero(x0):
    """x = x0 cos t - 0.1 sin t starts on the guard (within guard_tol) and dips below it, like
    a scuffing swing foot: the first + to - crossing is at 2 pi + atan(10 x0), not at once."""
    phase = Phase("p", dopri5_step(oscillator()), lambda x, t: x[:1], (Guard("zero", -1, False),))
    res = simulate({"p": phase}, None, "p", [x0, -0.1], 0.0, 7.0, rtol=1e-10, atol=1e-14, max_events=1)
    assert len(res.events) == 1 and abs(res.events[0].t - 2 * math.pi - math.atan(10 * x0)) < 1e-9


# 7. Reproducibility ---------------------------------------------------------------------

def test_two_runs_are_identical():
    def run():
        return simulate({"flight": ball_phase(Guard("level", 0, False))}, bounce(0.7), "flight",
                        [1.5, 0.0], 0.0, 4.0, h_max=0.05)

    a, b = run(), run()
    assert np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x) and np.array_equal(a.phase, b.phase)
    assert [(ev.t, ev.name) for ev in a.events] == [(ev.t, ev.name) for ev in b.events]
    assert a.stats == b.stats and len(a.events) > 5


# 8. Programming errors ------------------------------------------------------------------

def test_unknown_initial_phase_names_it_and_the_known_ones():
    with pytest.raises(ValueError, match=r"'hopping'.*'flight'"):
        simulate({"flight": ball_phase()}, bounce(0.8), "hopping", [1.0, 0.0], 0.0, 1.0)


def test_reset_to_an_unknown_phase_names_it():
    def reset(guard, phase, t, x):
        return "stance", x, {}

    with pytest.raises(ValueError, match=r"'stance'.*known phases: 'flight'"):
        simulate({"flight": ball_phase()}, reset, "flight", [1.0, 0.0], 0.0, 1.0)


def test_bad_guard_direction_is_rejected():
    with pytest.raises(ValueError, match="direction"):
        Guard("g", direction=2)


def test_on_sample_sees_every_recorded_state():
    """The observer gets exactly the recorded trajectory, phase by phase, as it is made."""
    flight = Phase("flight", dopri5_step(lambda t, x: np.array([x[1], -9.81])),
                   guards=lambda x, t: x[:1].copy(), guard_specs=(Guard("ground"),))
    seen = []
    res = simulate({"flight": flight}, lambda g, p, t, x: ("flight", np.array([0.0, -0.8 * x[1]]), {}),
                   "flight", [1.0, 0.0], 0.0, 2.0, h_max=0.05,
                   on_sample=lambda phase, t, x: seen.append((phase, t, x.copy())))
    assert len(seen) == len(res.t)
    np.testing.assert_array_equal([t for _, t, _ in seen], res.t)
    np.testing.assert_array_equal(np.array([x for _, _, x in seen]), res.x)
    assert all(p == "flight" for p, _, _ in seen)


def test_an_exception_in_a_reset_map_ends_the_run_and_keeps_it():
    flight = Phase("flight", dopri5_step(lambda t, x: np.array([x[1], -9.81])),
                   guards=lambda x, t: x[:1].copy(), guard_specs=(Guard("ground"),))

    def broken(guard, phase, t, x):
        raise np.linalg.LinAlgError("singular contact rows")

    res = simulate({"flight": flight}, broken, "flight", [1.0, 0.0], 0.0, 2.0, h_max=0.05)
    assert res.status == "error"
    assert "the reset of guard 'ground'" in res.reason and "LinAlgError: singular contact rows" in res.reason
    assert res.t[-1] == pytest.approx(math.sqrt(2 / 9.81), abs=1e-9)  # kept up to the impact


@pytest.mark.parametrize("where", ["step", "guards"])
def test_an_exception_in_a_step_or_guard_ends_the_run_and_keeps_it(where):
    def f(t, x):
        if where == "step" and t > 0.3:
            raise RuntimeError("compiled call failed")
        return np.array([x[1], -9.81])

    def guards(x, t):
        if where == "guards" and t > 0.3:
            raise RuntimeError("compiled guard failed")
        return x[:1].copy()

    flight = Phase("flight", dopri5_step(f), guards, (Guard("ground"),))
    res = simulate({"flight": flight}, bounce(0.8), "flight", [1.0, 0.0], 0.0, 2.0, h_max=0.05)
    assert res.status == "error" and f"the {where} of phase 'flight' failed" in res.reason
    assert "RuntimeError" in res.reason and 0.25 < res.t[-1] <= 0.3 + 1e-12


def test_the_code_generator_uses_the_same_tableau():
    """codegen/integrators.py (exact rationals, for the compiled step) and the numpy one agree."""
    from codegen import integrators

    assert [float(c) for c in integrators.C] == pytest.approx(list(DOPRI5_C), abs=1e-16)
    for row, ref in zip(integrators.A, DOPRI5_A):
        assert [float(a) for a in row] == pytest.approx(list(ref), abs=1e-16)
    assert [float(e) for e in integrators.E] == pytest.approx(list(DOPRI5_E), abs=1e-16)


def scripted_step(norms):
    """A step function whose error estimates follow `norms` (with rtol=0, atol=1: err = norm),
    recording the step sizes it was asked for."""
    sizes, script = [], iter(norms)

    def step(x, t, h):
        sizes.append(h)
        return x + h, np.array([next(script, 1e-12)])

    return step, sizes


def test_step_size_growth_is_limited_to_one_right_after_a_rejection():
    """Hairer's controller on its own: a rejected step shrinks by max(0.2, 0.9 norm^-1/5); the
    accepted step right after it may not grow (factor at most 1) however small its error;
    the one after that grows by at most 5."""
    step, sizes = scripted_step([1e6, 1e-12, 1e-12, 1e-12])
    ph = Phase("p", step, lambda x, t: NO_GUARDS, ())
    res = simulate({"p": ph}, None, "p", [0.0], 0.0, 1.0, rtol=0.0, atol=1.0, h0=1e-3, max_steps=3)
    assert res.status == "max_steps" and res.stats["n_rejected"] == 1
    np.testing.assert_allclose(sizes, [1e-3, 2e-4, 2e-4, 1e-3], rtol=1e-12)


def test_step_size_follows_the_error_norm_within_its_limits():
    # norm 32: factor 0.9 / 2 = 0.45 (rejected); norm 1/32 accepted: 0.9 * 2 = 1.8, but capped at 1 after the rejection
    step, sizes = scripted_step([32.0, 1 / 32, 1 / 32, 0.5])
    ph = Phase("p", step, lambda x, t: NO_GUARDS, ())
    simulate({"p": ph}, None, "p", [0.0], 0.0, 1.0, rtol=0.0, atol=1.0, h0=1e-2, max_steps=3)
    np.testing.assert_allclose(sizes, [1e-2, 4.5e-3, 4.5e-3, 4.5e-3 * 1.8], rtol=1e-12)


def test_a_step_of_error_norm_exactly_one_is_accepted():
    step, sizes = scripted_step([1.0, 1.0])
    ph = Phase("p", step, lambda x, t: NO_GUARDS, ())
    res = simulate({"p": ph}, None, "p", [0.0], 0.0, 1.0, rtol=0.0, atol=1.0, h0=1e-2, max_steps=2)
    assert res.stats["n_rejected"] == 0 and sizes == pytest.approx([1e-2, 9e-3])


@pytest.mark.filterwarnings("ignore:overflow encountered")
def test_a_state_beyond_1e154_is_non_finite_even_with_a_finite_error():
    ph = Phase("p", lambda x, t, h: (np.full(2, 1e200), np.zeros(2)), lambda x, t: NO_GUARDS, ())
    res = simulate({"p": ph}, None, "p", [0.0, 0.0], 0.0, 1.0)
    assert res.status == "error" and "non-finite state" in res.reason and res.info == {"cause": "non_finite"}


@pytest.mark.parametrize("bad", [{"t_end": -1.0}, {"h0": 0.0}, {"h_max": 0.0}, {"event_tol": 0.0},
                                 {"guard_tol": -1e-9}, {"atol": np.ones(3)}, {"atol": 0.0}, {"rtol": -1e-8}])
def test_invalid_integration_arguments_are_refused(bad):
    args = {"t_end": 1.0} | bad
    with pytest.raises(ValueError):
        simulate({"osc": free_phase(oscillator())}, None, "osc", [1.0, 0.0], 0.0, **args)


def test_event_location_converges_superlinearly():
    """Illinois on the bouncing ball: 70 step calls locate the 10 impacts to 1e-10 s (7 per
    impact; bisection of a 0.05 s step to 1e-10 s would take 29).  Every step call is counted:
    accepted and rejected steps plus the locator's."""
    calls = []
    phase = ball_phase()
    inner = phase.step
    phase.step = lambda x, t, h: (calls.append(h), inner(x, t, h))[1]
    res = simulate({"flight": phase}, bounce(0.8), "flight", [1.0, 0.0], 0.0, 10.0, h_max=0.05, max_events=10)
    s = res.stats
    assert s["n_step_calls"] == len(calls)
    assert s["n_step_calls"] - s["n_steps"] - s["n_rejected"] < 150  # measured 70; bisection takes ~290


def test_event_location_halves_the_end_that_stays():
    """A convex guard (exp(-5 x) - 0.01 on x = t) keeps moving the same end of the bracket:
    Illinois halves the other end's value and needs 10 trial steps (plain regula falsi: 20)."""
    ph = Phase("p", dopri5_step(lambda t, x: np.array([1.0])), lambda x, t: np.array([math.exp(-5 * x[0]) - 0.01]),
               (Guard("g"),))
    res = simulate({"p": ph}, lambda g, p, t, x: ("p", x, {}), "p", [0.0], 0.0, 2.0, h_max=0.5, max_events=1)
    s = res.stats
    assert res.events[0].t == pytest.approx(math.log(100) / 5, abs=1e-10)
    assert s["n_step_calls"] - s["n_steps"] - s["n_rejected"] <= 12


def test_progress_is_reported_at_most_every_interval(monkeypatch):
    from bipedsim import hybrid

    seen = []
    monkeypatch.setattr(hybrid.INTERRUPTS, "progress", seen.append)
    monkeypatch.setattr(hybrid.INTERRUPTS, "_last", 0.0)
    for t in range(100):  # well within 0.2 s of wall time
        hybrid.INTERRUPTS.poll(float(t))
    assert seen == [0.0]


def test_the_first_signal_asks_and_the_second_aborts(monkeypatch):
    import signal

    from bipedsim import hybrid
    from bipedsim.hybrid import interrupt_requested, interruptible

    monkeypatch.setattr(hybrid.INTERRUPTS, "signal", None)  # the request is cleared for the later tests
    with interruptible():
        assert interrupt_requested() is None
        try:
            signal.raise_signal(signal.SIGINT)  # a request, no exception
        except KeyboardInterrupt:
            pytest.fail("the first SIGINT aborted")
        assert interrupt_requested() == "SIGINT"
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)


class FakeLoop:
    """A compiled inner loop's interface (bipedsim.steploop.StepLoop): each call answers the
    next scripted code (the last one from then on) after one accepted step to t + h, or, for
    "max_steps", after as many steps as it was allowed; locate answers locate_code half-way
    through the step that crossed, with guard values g_located there."""

    def __init__(self, code, n=1, locate_code="located", g_located=()):
        self.codes = [code] if isinstance(code, str) else list(code)
        self.calls, self.x, self.g = 0, np.zeros(n), np.zeros(0)
        self.locate_code, self.g_located = locate_code, np.array(g_located, dtype=float)

    def locate(self, event_tol):
        from types import SimpleNamespace

        self.g = self.g_located
        return self.locate_code, SimpleNamespace(n_step_calls=3, n_guard_evals=3, t=0.5e-3, tau=0.5e-3)

    def advance(self, x, t, h, fac_max, g, ref, dirs, **kw):
        from types import SimpleNamespace

        code = self.codes[min(self.calls, len(self.codes) - 1)]
        self.calls += 1
        steps = kw["max_steps"] if code == "max_steps" else 1
        self.x = x + h
        st = SimpleNamespace(n_steps=steps, n_rejected=0, n_step_calls=steps, n_guard_evals=steps, n_fsal_calls=0,
                             t=t + h, h=h, fac_max=5.0)
        return code, st, np.array([t + h]), self.x[None, :].copy()


@pytest.mark.parametrize("code, status, words", [("too_small", "error", "below h_min"),
                                                 ("step_failed", "error", "compiled step"),
                                                 ("state_nonfinite", "error", "non-finite state"),
                                                 ("guard_nonfinite", "error", "non-finite guard value")])
def test_each_code_of_the_compiled_loop_ends_the_run_as_it_says(code, status, words):
    loop = FakeLoop(code)
    ph = Phase("p", lambda x, t, h: pytest.fail("the Python step ran"), lambda x, t: NO_GUARDS, (), loop=loop)
    res = simulate({"p": ph}, None, "p", [0.0], 0.0, 1.0)
    assert loop.calls == 1 and res.status == status and words in res.reason
    assert res.t.tolist() == [0.0, 1e-3]  # the loop's accepted sample is kept


def test_the_compiled_loop_stops_at_max_steps_exactly():
    """After a chunk of one step the loop may take only the 2 steps left of max_steps=3."""
    loop = FakeLoop(["full", "max_steps"])
    ph = Phase("p", lambda x, t, h: pytest.fail("the Python step ran"), lambda x, t: NO_GUARDS, (), loop=loop)
    res = simulate({"p": ph}, None, "p", [0.0], 0.0, 1.0, max_steps=3)
    assert res.status == "max_steps" and res.stats["n_steps"] == 3 and loop.calls == 2


def test_a_phase_with_a_projection_never_runs_in_the_compiled_loop():
    loop = FakeLoop("done", 2)
    ph = free_phase(oscillator(), project=lambda x, t: x)
    ph.loop = loop
    res = simulate({"osc": ph}, None, "osc", [1.0, 0.0], 0.0, 0.1)
    assert loop.calls == 0 and res.status == "completed"


@pytest.mark.parametrize("code, words", [("step_failed", "the compiled step of phase 'p' failed at t=0.0005"),
                                         ("guards_failed", "the compiled guards of phase 'p' failed at t=0.0005"),
                                         ("guard_nonfinite", "non-finite value of guard(s) b in phase 'p' at t=0.0005")])
def test_a_failure_while_locating_in_c_ends_the_run_naming_it(code, words):
    loop = FakeLoop("crossed", locate_code=code, g_located=[1.0, math.nan])
    ph = Phase("p", lambda x, t, h: pytest.fail("the Python step ran"), lambda x, t: np.array([1.0, 1.0]),
               (Guard("a"), Guard("b")), loop=loop)
    res = simulate({"p": ph}, lambda *a: pytest.fail("a reset"), "p", [0.0], 0.0, 1.0)
    assert res.status == "error" and res.reason == words
    assert res.info == ({"cause": "non_finite"} if code == "guard_nonfinite" else {})
    assert res.stats["n_step_calls"] == 1 + 3 and res.stats["n_guard_evals"] == 1 + 1 + 3
