"""braun7's reported figures (bipedsim/braun/analysis.py) recomputed from a run's trajectories.

Two short runs on a slope that grows in over two heel strikes (the upper-body angle's slope
term): the desired reading, whose real forces pull at times, and the feasible reading from the
walking cycle, whose torques depart from eq. (7) where its bounds bind.  Each figure is
recomputed here from the states, multipliers, active items and torques the run keeps, or, for
eq. (7)'s torques, from the compiled dynamics at each sample with the inputs of its mode; the
step table's parts on made-up data."""

from types import SimpleNamespace

import numpy as np
import pytest

import bipedsim
from bipedsim.braun import CASES, SETTINGS, run
from bipedsim.braun.analysis import _stance_at_start, clinical_angles, one_step, step_records, theta_stats
from bipedsim.braun.system import ITEM_ROW, ITEMS, ROWS
from bipedsim.settings import SettingsTable

MODEL = bipedsim.load_model("braun7")
SLOPE = {"slope_deg": 1.0, "slope_start": 1.0, "slope_steps": 2}  # flat, then 0.5 deg, then 1 deg uphill
PULL = 1e-6  # N, N m: below this a real force pulls (above, it is round-off of zero)


def _run(**over):
    s, p = SettingsTable(SETTINGS, CASES, MODEL.parameter_info).resolve("braun-nominal", SLOPE | over)
    return run("braun-nominal", s, p, steps=None, duration=4.0), s


@pytest.fixture(scope="module")
def desired():
    return _run(contact_release="desired")


@pytest.fixture(scope="module")
def feasible():
    return _run(contact_release="feasible", init_from="cycle")


@pytest.fixture(scope="module")
def feasible_short():
    """5 us of the feasible reading from the cycle: two samples, its bounds binding (a torque
    departure over a time so short that the integral of |u_eq7|^2 is below 1 N^2 m^2 s)."""
    s, p = SettingsTable(SETTINGS, CASES, MODEL.parameter_info).resolve(
        "braun-nominal", {"contact_release": "feasible", "init_from": "cycle"})
    return run("braun-nominal", s, p, steps=None, duration=5e-6), s


def weights(t):
    """Each sample's share of the time (trapezoid rule; a repeated event time has none)."""
    w = np.zeros_like(t)
    w[1:] += np.diff(t) / 2
    w[:-1] += np.diff(t) / 2
    return w


def test_the_runs_walk_on_the_slope(desired, feasible):
    for r, s in (desired, feasible):
        assert r.status == "walking", r.reason
        assert len(r.steps) >= 4
        slopes = {round(float(m["p"][list(MODEL.parameter_info).index("slope_deg")]), 9)
                  for m in r.extra["mode_inputs"].values()}
        assert slopes == {0.0, 0.5, 1.0}  # the slope grew in over two heel strikes


@pytest.mark.parametrize("which", ["desired", "feasible"])
def test_pulling_shares_and_worst_pulls_recomputed(which, request):
    """The time shares (of the contact time) in which an active toe or heel's real normal force
    pulls, an active knee stop's moment pulls, either pulls; the most negative normal force and
    knee moment of the active items.  The shares add up: a pull is a normal or a knee pull."""
    r, _ = request.getfixturevalue(which)
    lam, active, e, w = r.extra["lambda"], r.extra["active"], r.extra, weights(r.t)
    feet, knees = [ITEMS.index(k) for k in ITEMS if "knee" not in k], [ITEMS.index(k) for k in ITEMS if "knee" in k]
    force = np.column_stack([lam[:, ITEM_ROW[k]] for k in ITEMS])  # the z row of a toe or heel, a knee's stop row
    assert all(ROWS[ITEM_ROW[ITEMS[i]]].endswith("_z") for i in feet)
    contact = w[active.any(axis=1)].sum()
    pull_normal = (active[:, feet] & (force[:, feet] < -PULL)).any(axis=1)
    pull_knee = (active[:, knees] & (force[:, knees] < -PULL)).any(axis=1)
    assert e["pulling_force_share"] == pytest.approx(w[pull_normal | pull_knee].sum() / contact, rel=1e-12, abs=1e-15)
    assert e["pulling_normal_share"] == pytest.approx(w[pull_normal].sum() / contact, rel=1e-12, abs=1e-15)
    assert e["pulling_knee_share"] == pytest.approx(w[pull_knee].sum() / contact, rel=1e-12, abs=1e-15)
    assert max(e["pulling_normal_share"], e["pulling_knee_share"]) <= e["pulling_force_share"] <= (
        e["pulling_normal_share"] + e["pulling_knee_share"] + 1e-12)
    worst = lambda cols: min(0.0, force[:, cols][active[:, cols]].min())
    assert e["worst_pulling_force"] == worst(feet) and e["worst_pulling_knee_moment"] == worst(knees)
    if which == "desired":  # its real forces pull, both kinds (measured: 54 % and 31 % of the contact time)
        assert 0.2 < e["pulling_normal_share"] < 0.9 and 0.1 < e["pulling_knee_share"] < 0.9
        assert e["worst_pulling_force"] < -100 and e["worst_pulling_knee_moment"] < -10
    else:  # never: the feasible reading's forces push (round-off of zero is not a pull)
        assert e["pulling_force_share"] == e["pulling_normal_share"] == e["pulling_knee_share"] == 0.0
        assert -PULL < e["worst_pulling_force"] <= 0 and -PULL < e["worst_pulling_knee_moment"] <= 0


def _eq7_torques(r):
    """Eq. (7)'s torques at each sample, from the compiled dynamics with its mode's inputs."""
    n = MODEL.n
    out = []
    for x, phase in zip(r.x, r.phase):
        m = r.extra["mode_inputs"][phase]
        out.append(MODEL.functions["gauss_dynamics"](x[:n], x[n:], m["p"], m["c"], m["m"])[1][:, 0].copy())
    return np.array(out)


@pytest.mark.parametrize("which", ["desired", "feasible", "feasible_short"])
def test_departure_from_eq7_and_the_binding_share_recomputed(which, request):
    """How far the torques depart from eq. (7): the RMS of u - u_eq7 over the RMS of u_eq7 (time
    weighted), and the time share (of the whole run) in which the feasible QP holds a bound:
    where it does not, its torques are eq. (7)'s.  Under the desired reading the torques are
    eq. (7)'s and both are 0."""
    r, _ = request.getfixturevalue(which)
    e, w = r.extra, weights(r.t)
    u7, u = _eq7_torques(r), r.torques
    sq = lambda a: ((a ** 2).sum(axis=1) * w).sum()
    assert e["torque_departure_from_eq7"] == pytest.approx(np.sqrt(sq(u - u7) / sq(u7)), rel=1e-7, abs=1e-12)
    departs = np.abs(u - u7).max(axis=1) > 1e-6 * (1 + np.abs(u7).max(axis=1))
    share = w[departs].sum() / (r.t[-1] - r.t[0])
    if which == "desired":
        assert e["torque_departure_from_eq7"] == 0.0 and e["qp_binding_share"] == 0.0 and not departs.any()
    elif which == "feasible_short":  # measured: binding throughout, departure 0.047
        assert len(r.t) == 2 and sq(u7) < 1.0 and e["qp_binding_share"] == 1.0
        assert 0.01 < e["torque_departure_from_eq7"] < 1
    else:  # binding without departing: a bound met exactly where eq. (7) just pushes (measured: 0.67 of the time)
        assert 0.3 < e["qp_binding_share"] < 1 and 0.2 < e["torque_departure_from_eq7"] < 2
        assert share <= e["qp_binding_share"] + 1e-12 and e["qp_binding_share"] == pytest.approx(share, abs=0.02)


def test_initial_state_and_its_correction(desired):
    """The run starts at the printed q(0) (the case's init_* settings) plus the reported
    correction that puts the right foot flat on the ground."""
    r, s = desired
    printed = np.array([s[f"init_{c}"] for c in MODEL.coordinates])
    e = r.extra
    np.testing.assert_array_equal(e["initial_state_printed"], printed)
    np.testing.assert_array_equal(e["initial_state"], r.x[0, :MODEL.n])
    np.testing.assert_allclose(printed + np.array(e["initial_state_correction"]), r.x[0, :MODEL.n], rtol=0, atol=1e-15)
    assert 0 < np.abs(e["initial_state_correction"]).max() < 0.05  # printed values are rounded


@pytest.mark.parametrize("which", ["desired", "feasible"])
def test_cadence_is_sixty_over_the_mean_step_time_after_the_first(which, request):
    r, _ = request.getfixturevalue(which)
    later = [s.t_end - s.t_start for s in r.steps[1:]]  # step 1 starts from the initial state
    assert r.extra["cadence_steps_per_min"] == pytest.approx(60.0 / np.mean(later), rel=1e-12)


@pytest.mark.parametrize("which", ["desired", "feasible"])
def test_strike_states_are_taken_relative_to_the_striking_heel(which, request):
    """The translation-invariant state at each heel strike: the striking heel at x = 0, every
    other coordinate and velocity the run's at that instant."""
    r, _ = request.getfixturevalue(which)
    strikes, n = r.extra["strikes"], MODEL.n
    assert len(strikes) == len(r.steps) - 1
    for prev, rec, st in zip(r.steps, r.steps[1:], strikes):
        assert (st["t"], st["leg"], st["k"]) == (rec.t_start, rec.leg, prev.k)
        state = np.array(st["state"])
        assert MODEL.point_position(f"{rec.leg}_heel", state[:n])[0] == pytest.approx(0.0, abs=1e-12)
        i = int(np.searchsorted(r.t, rec.t_start, side="right") - 1)
        np.testing.assert_array_equal(state[1:], r.x[i, 1:])


@pytest.mark.parametrize("which", ["desired", "feasible"])
def test_upper_body_angle_is_to_the_inertial_horizontal(which, request):
    """The upper body's angle per step is the ground-relative angle plus the slope of each
    sample's mode (0 on the flat start, then 0.5 and 1 deg), averaged over the step's samples."""
    r, _ = request.getfixturevalue(which)
    k = list(MODEL.parameter_info).index("slope_deg")
    slope = np.array([r.extra["mode_inputs"][ph]["p"][k] for ph in r.phase])
    theta = np.degrees(r.x[:, 2]) + slope
    means = [theta[(r.t >= s.t_start) & (r.t <= s.t_end)].mean() for s in r.steps]
    ub = r.extra["upper_body_angle_deg"]
    assert ub["per_step_mean"] == pytest.approx(means, rel=1e-12)
    assert ub["final_mean"] == ub["per_step_mean"][-1]


@pytest.mark.parametrize("which", ["desired", "feasible"])
def test_step_length_is_the_striking_heel_ahead_of_the_other(which, request):
    """A step's length: at the heel strike that ends it, the striking heel's x minus the other's
    (positive walking forward)."""
    r, _ = request.getfixturevalue(which)
    n = MODEL.n
    for s, nxt in zip(r.steps, r.steps[1:]):
        i = int(np.searchsorted(r.t, s.t_end, side="right") - 1)
        other = "left" if nxt.leg == "right" else "right"
        heel = lambda side: MODEL.point_position(f"{side}_heel", r.x[i, :n])[0]
        assert s.step_length == pytest.approx(heel(nxt.leg) - heel(other), rel=1e-12)
    assert np.mean([s.step_length for s in r.steps]) > 0.1


def test_theta_stats_settles_on_the_last_steps_mean():
    """The first step from which every step's mean stays within 1 deg of the last one's; with
    three steps already; none with fewer."""
    for means, settled in (([3.0, 3.5, 4.4, 5.3], 2), ([10.0, 5.0, 5.2], 1), ([8.0, 9.5], None)):
        steps = [SimpleNamespace(t_start=float(k), t_end=float(k + 1)) for k in range(len(means))]
        t = np.arange(len(means)) + 0.5  # one sample in each step
        out = theta_stats(t, np.radians(means), steps)
        assert out["per_step_mean"] == pytest.approx(means, rel=1e-12)
        assert out["settled_after_steps"] == settled, means
        assert out["final_mean"] == pytest.approx(means[-1], rel=1e-12)


def test_stance_at_start_is_the_leg_in_state_one():
    for states, leg in (((1, 3), "right"), ((3, 1), "left"), ((1, 4), "right"), ((2, 1), "left")):
        later = SimpleNamespace(states=states[::-1])  # the run's later modes do not matter
        walk = SimpleNamespace(modes={"m": SimpleNamespace(states=states), "later": later})
        assert _stance_at_start(walk, SimpleNamespace(phase=["m", "m", "later"])) == leg


def test_min_normal_force_is_the_least_of_the_active_toes_and_heels():
    """One step's smallest normal force is over the active toes and heels only, whichever of
    the four has it (an inactive item's multiplier, a knee's moment and samples outside the
    step are left out)."""
    n, N = MODEL.n, 11
    t = np.linspace(0.0, 1.0, N)
    x = np.tile(np.r_[np.array([0, 1.24, 1.5, 1.86, 1.86, 0, 1.23, 1.23, 0]), np.zeros(n)], (N, 1))
    walk = SimpleNamespace(n=n, model=MODEL, schedule=SimpleNamespace(at_step=lambda k: {}))
    feet = [k for k in ITEMS if "knee" not in k]
    for j, item in enumerate(feet):
        lam = np.full((N, 10), 500.0)
        active = np.zeros((N, len(ITEMS)), dtype=bool)
        active[:, ITEMS.index(item)] = active[:, ITEMS.index(feet[(j + 1) % 4])] = True
        lam[5, ITEM_ROW[item]] = 40.0  # the least normal force, at an active item
        lam[6, ITEM_ROW[feet[(j + 2) % 4]]] = -7.0  # an inactive item's multiplier
        lam[:, 8:] = -90.0  # knee moments
        lam[:, ROWS.index(f"{item.split('_')[0]}_{item.split('_')[1]}_x")] = -30.0  # tangential
        lam[0, ITEM_ROW[item]] = lam[10, ITEM_ROW[item]] = 1.0  # outside the step: samples 1 to 9
        rec = one_step(walk, 2, t, x, lam, active, 0.1, 0.9, 1, 9, "right", "left")
        assert rec.min_normal_force == 40.0, item
    active[:, :4] = False  # no toe or heel down in the step: no normal force
    assert one_step(walk, 2, t, x, lam, active, 0.1, 0.9, 1, 9, "right", "left").min_normal_force == 0.0


def test_clinical_moments_are_the_legs_joint_torques():
    """Each leg's hip, knee and ankle moment is the torque on that joint's angle, found from the
    model's input matrix (the hip's acts on thigh minus upper body, the knee's on shank minus
    thigh, the ankle's on foot minus shank), as extensor moments: -hip, +knee, -ankle."""
    c = {k: i for i, k in enumerate(MODEL.coordinates)}
    B = MODEL.input_matrix(np.zeros(MODEL.n))
    torques = np.arange(1.0, 7.0)[None, :] * np.array([[1.0], [2.0]])
    result = SimpleNamespace(coordinates=MODEL.coordinates, q=np.zeros((2, MODEL.n)), torques=torques)

    def column(child, parent):
        want = np.zeros(MODEL.n)
        want[c[child]], want[c[parent]] = 1, -1
        return next(i for i in range(B.shape[1]) if np.allclose(B[:, i], want))

    for side, base in (("right", 1), ("left", 4)):
        thigh, shank, foot = (f"theta{base + i}" for i in range(3))
        m = clinical_angles(result, side)
        np.testing.assert_array_equal(m["hip_moment"], -torques[:, column(thigh, "theta")])
        np.testing.assert_array_equal(m["knee_moment"], torques[:, column(shank, thigh)])
        np.testing.assert_array_equal(m["ankle_moment"], -torques[:, column(foot, shank)])


@pytest.mark.parametrize("over", [{"contact_release": "desired"}, {"contact_release": "feasible"},
                                  {"contact_release": "desired", "init_theta5": 1.1}],
                         ids=["desired", "feasible", "left-knee-off-its-stop"])
def test_a_run_interrupted_at_its_start_reports_defined_figures(over):
    """Ctrl-C before the first step: one sample, no time, no distance, no contact time.  The
    run keeps it and every figure is defined (shares and speed 0, no step, no cadence; the cost
    of transport infinite: work over no distance), none NaN and no division by zero; the worst
    pulls are those of the items active at that sample (with the left knee off its stop, the
    right knee's alone: -192 N m measured)."""
    import warnings

    from bipedsim.hybrid import INTERRUPTS

    s, p = SettingsTable(SETTINGS, CASES, MODEL.parameter_info).resolve("braun-nominal", over)
    INTERRUPTS.signal = "SIGINT"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a 0/0 in numpy would warn
            r = run("braun-nominal", s, p, steps=None, duration=2.0)
    finally:
        INTERRUPTS.signal = None
    assert r.status == "interrupted" and len(r.t) == 1 and r.steps == []
    e = r.extra
    for key in ("pulling_force_share", "pulling_normal_share", "pulling_knee_share", "qp_binding_share",
                "torque_departure_from_eq7", "mean_speed", "distance_m", "positive_work_J"):
        assert e[key] == 0.0, key
    assert e["cost_of_transport"] == e["cost_of_transport_abs"] == float("inf")
    assert e["cadence_steps_per_min"] is None and e["partial_step"] is None
    assert e["speed_error_vs_paper"] == -1.0
    for key, v in e["summary"].items():
        if isinstance(v, float) and not key.startswith("cost_of_transport"):
            assert np.isfinite(v), key
    lam, active = e["lambda"][0], e["active"][0]
    for key, items in (("worst_pulling_force", [k for k in ITEMS if "knee" not in k]),
                       ("worst_pulling_knee_moment", [k for k in ITEMS if "knee" in k])):
        held = [lam[ITEM_ROW[k]] for k in items if active[ITEMS.index(k)]]
        assert held and e[key] == min(0.0, *held), key
    if "init_theta5" in over:
        assert not active[ITEMS.index("left_knee")] and e["worst_pulling_knee_moment"] < -1


def test_double_support_of_a_step_of_two_samples():
    """A step's double support is the time both feet have an active item, also in a step that
    has only its two end samples."""
    n = MODEL.n
    walk = SimpleNamespace(n=n, model=MODEL, schedule=SimpleNamespace(at_step=lambda k: {}))
    t = np.array([0.0, 0.3, 0.5, 0.9])
    x = np.tile(np.r_[np.array([0, 1.24, 1.5, 1.86, 1.86, 0, 1.23, 1.23, 0]), np.zeros(n)], (4, 1))
    lam = np.full((4, 10), 100.0)
    active = np.zeros((4, len(ITEMS)), dtype=bool)
    active[:, ITEMS.index("right_heel")] = active[:, ITEMS.index("left_toe")] = True  # both feet down throughout
    rec = one_step(walk, 1, t, x, lam, active, 0.3, 0.5, 1, 2, "right", "left")
    assert rec.double_support == pytest.approx(0.2) and rec.speed == 0.0
    active[1, ITEMS.index("left_toe")] = False  # the left foot lifts over the first interval
    assert one_step(walk, 1, t, x, lam, active, 0.3, 0.5, 1, 2, "right", "left").double_support == 0.0


def test_steps_run_from_heel_strike_to_heel_strike_past_events_that_keep_the_mode():
    """Step records on a made-up run: an event that keeps its mode (a contact re-checked) and
    the final stop are no heel strikes, and the strikes after them still end steps."""
    n = MODEL.n

    def mode(states):
        return SimpleNamespace(states=states, state=lambda side: states[("right", "left").index(side)])

    walk = SimpleNamespace(n=n, model=MODEL, schedule=SimpleNamespace(at_step=lambda k: {}),
                           modes={"R": mode((1, 3)), "L": mode((2, 1)), "R2": mode((1, 2))})
    t = np.array([0.0, 0.2, 0.2, 0.5, 0.5, 0.8, 0.8, 0.9])
    x = np.tile(np.r_[np.array([0, 1.24, 1.5, 1.86, 1.86, 0, 1.23, 1.23, 0]), np.zeros(n)], (len(t), 1))
    x[:, 0] = t  # 1 m/s
    phase = ["R", "R", "R", "R", "L", "L", "R2", "R2"]
    ev = lambda t, a, b: SimpleNamespace(t=t, phase=a, next_phase=b)
    res = SimpleNamespace(t=t, x=x, phase=phase, events=[ev(0.2, "R", "R"), ev(0.5, "R", "L"), ev(0.8, "L", "R2"),
                                                          ev(0.9, "R2", None)])
    lam, active = np.full((len(t), 10), 100.0), np.ones((len(t), len(ITEMS)), dtype=bool)
    steps = step_records(walk, res, lam, active)
    assert [(s.k, s.leg, s.t_start, s.t_end) for s in steps] == [(1, "right", 0.0, 0.5), (2, "left", 0.5, 0.8)]
    assert [s.speed for s in steps] == pytest.approx([1.0, 1.0])


def test_mode_runs_split_the_samples_where_the_mode_changes():
    from bipedsim.braun.analysis import mode_runs

    assert mode_runs([]) == [] and mode_runs(np.array([], dtype=str)) == []
    assert mode_runs(["a", "a", "b", "a"]) == [(0, 2, "a"), (2, 3, "b"), (3, 4, "a")]


def test_cadence_is_a_mean_over_at_least_two_steps_after_the_first():
    """Step 1 starts from the initial state, so the cadence is taken over the later steps, and
    only when there are at least two of them (a mean, not one step's rate)."""
    s, p = SettingsTable(SETTINGS, CASES, MODEL.parameter_info).resolve("braun-nominal", {})
    for steps in (2, 3):
        r = run("braun-nominal", s, p, steps=steps, duration=None)
        assert len(r.steps) == steps, r.reason
        cadence = r.extra["cadence_steps_per_min"]
        if steps == 2:
            assert cadence is None
        else:
            assert cadence == pytest.approx(60.0 / np.mean([x.t_end - x.t_start for x in r.steps[1:]]), rel=1e-12)
