"""olensek8's human-like gait (issue #9): the hand-over at phase entries and the gait targets.

The targets are measured by bipedsim.olensek.fidelity on the settled cycle of Table 2's
cases; docs/modelling.md ("olensek8: the human-like gait") has the design search and the
reason for every constant.  Targets the paper's structure did not reach with the design
kept are expected failures that say the measured value (strict: reaching one fails the
marker, so that it is noticed).
"""

import numpy as np
import pytest

from bipedsim import handover
from bipedsim.cases import settings_table
from bipedsim.olensek import fidelity, run
from bipedsim.olensek.walker import OlensekWalker

BODY_MASS = 2 * (1 + 5 + 7) + 10 + 7 + 35  # Table 1, kg


def walk(case="case3", steps=60, **overrides):
    settings, params = settings_table(case).resolve(case, {k: str(v) for k, v in overrides.items()})
    return run(case, settings, params, steps=steps, duration=None)


@pytest.fixture(scope="module")
def case3():
    return walk("case3")


@pytest.fixture(scope="module")
def targets(case3):
    assert case3.status == "walking", case3.reason
    return fidelity.targets(case3)


# --- the hand-over mechanism ------------------------------------------------------------

def test_hand_over_coefficients_match_value_rate_and_acceleration():
    """delta = (b0 + b1 tau + b2 tau^2) exp(-tau/T) starts at y, dy, ddy (mpmath's derivatives)."""
    import mpmath

    rng = np.random.default_rng(1)
    y, dy, ddy = rng.normal(size=(3, 5)) * [[1.0], [10.0], [100.0]]
    T = 0.023
    for coefs, want in zip(zip(*handover.coefficients(y, dy, ddy, T)), zip(y, dy, ddy)):
        delta = lambda tau: (coefs[0] + coefs[1] * tau + coefs[2] * tau ** 2) * mpmath.exp(-tau / T)  # noqa: E731
        got = [float(mpmath.diff(delta, 0, k)) for k in range(3)]
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("phase", ["ss_left", "ds_left"])
def test_hand_over_returns_the_previous_torques(phase):
    """With the force rows matched too, a phase entered at (x, t) applies exactly u_prev: the
    generated <phase>_entry and the runtime's coefficients undo the mismatch in value, rate and
    acceleration of every output (and the force rows' residual)."""
    settings, params = settings_table("case3").resolve("case3", {})
    w = OlensekWalker("case3", settings, params)
    res = w.run(steps=4)
    name, c, a, b = [seg for seg in w.segments(res) if seg[0] == phase][-1]
    ph = w.phases[phase]
    i = (a + b) // 2
    x, t = res.x[i], res.t[i]
    plain = c.copy()
    plain[[k for k, p in enumerate(ph.params) if p.startswith(handover.BLEND_PREFIXES)]] = 0.0
    plain[ph.params.index("t0")] = t  # the phase entered here
    u_plain = ph.torques(x, t, plain)
    u_prev = u_plain + np.random.default_rng(2).normal(scale=20.0, size=u_plain.size)
    matched = ph.hand_over(plain, x, t, u_prev, forces=True)
    assert np.allclose(ph.torques(x, t, matched), u_prev, rtol=1e-9, atol=1e-7)
    assert not np.allclose(matched, plain)


def switch_jumps(result):
    """(phase before, phase after, largest torque change per kg) at every phase switch."""
    sw = fidelity.phase_switches(result.phase)
    T = result.torques / BODY_MASS
    return [(result.phase[i - 1], result.phase[i], float(np.max(np.abs(T[i] - T[i - 1])))) for i in sw]


def test_torques_are_continuous_at_take_off_and_within_half_a_newton_metre_per_kg_at_toe_strike(case3):
    jumps = switch_jumps(case3)[4:]  # after the start's first steps
    take_off = [j for a, b, j in jumps if a.startswith("ds")]
    strike = [j for a, b, j in jumps if a.startswith("ss")]
    assert take_off and strike
    assert max(take_off) < 1e-6  # the same torques: the SS outputs continue the DS motion
    assert max(strike) <= 0.5  # the front toe lands unloaded: the force rows keep their plain design


def test_without_the_hand_over_the_switches_jump():
    jumps = switch_jumps(walk("case3", steps=12, handover="none"))[4:]
    assert max(j for a, b, j in jumps if a.startswith("ds")) > 2.0


def test_full_torque_continuity_at_toe_strike_would_need_a_pulling_front_toe():
    """handover=torques keeps the force rows continuous too: the SS torques, applied with both toes
    held, pull on the front toe, so the run falls as the first double support starts."""
    result = walk("case3", steps=4, handover="torques")
    assert result.status == "fell"
    assert "front toe" in result.reason and "ds_left starts" in result.reason


# --- the targets on case3's settled cycle -------------------------------------------------

def test_case3_settles_at_the_desired_speed_with_the_paper_s_double_support(case3, targets):
    assert abs(targets["step_length"] / targets["step_length_desired"] - 1) < 0.02
    assert targets["step_length"] >= targets["step_length_desired"]  # "somewhat greater than desired"
    assert 0.045 < targets["double_support_fraction"] < 0.055
    assert abs(case3.steps[-1].speed - 1.0) < 0.01


def test_case3_forces_and_moments_have_no_jumps(targets):
    assert targets["max_vertical_force_jump_bw"] <= 0.3
    assert targets["max_switch_moment_jump_nm_per_kg"] <= 0.5


def test_case3_pushes_off(targets):
    assert targets["push_off_velocity"] > 0  # the virtual leg lengthens at the end of SS


def test_case3_stays_below_one_and_a_half_body_weights_and_3_newton_metres_per_kg(targets):
    assert targets["max_vertical_force_bw"] <= 1.5
    assert targets["max_joint_moment_nm_per_kg"] <= 3


def test_case3_swing_knee_peaks_like_a_human_one(targets):
    assert 45 <= targets["swing_knee_peak_deg"] <= 75


@pytest.mark.xfail(strict=True, reason="missed: case3's second vertical-force hump is 0.75 BW (valley 0.71); "
                                       "no design of the search had both humps >= 1.0 BW with the first <= 1.5 BW")
def test_case3_vertical_force_has_two_humps(targets):
    humps = targets["vertical_force_humps"]
    first, valley, second = humps["first"], humps["valley"], humps["second"]
    assert first >= 1.0 and second >= 1.0
    assert valley <= min(first, second) - 0.08


def test_push_off_rises_with_speed():
    pushes = [fidelity.targets(walk(case))["push_off_velocity"] for case in ("case1", "case2", "case3")]
    assert pushes[0] < pushes[1] < pushes[2]


@pytest.mark.xfail(strict=True, reason="missed by 0.7 deg: case3's stance knee straightens to 15.7 deg "
                                       "(cases 1, 2, 4, 5, 7 reach 15); docs/modelling.md says what bounds it")
def test_case3_stance_knee_straightens_to_15_degrees(targets):
    assert targets["stance_knee_min_deg"] <= 15


# --- speed and cadence range (case2's settings, the start follows them) ---------------------

@pytest.mark.parametrize("change", [{"v_gait_d": 0.6}, {"v_gait_d": 1.1}, {"cad_gait_d": 95}, {"cad_gait_d": 125}])
def test_the_ends_of_the_speed_and_cadence_range_walk_and_settle(change):
    result = walk("case2", **change)
    assert result.status == "walking", result.reason
    v = change.get("v_gait_d", 0.9)
    assert abs(np.mean([s.speed for s in result.steps[-10:]]) / v - 1) < 0.01


@pytest.mark.xfail(strict=True, reason="missed above 1.1 m/s at 110 steps/min: the rear knee reaches full extension "
                                       "(the leg outputs' singularity) in the push-off")
def test_fast_walking_at_1_4_m_per_s():
    result = walk("case2", v_gait_d=1.4)
    assert result.status == "walking", result.reason
