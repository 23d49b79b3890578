"""olensek8 walks: the maps, the events, the contact forces and Table 2's seven cases."""

import json
import subprocess
import sys

import numpy as np
import pytest

import bipedsim
from bipedsim import analysis
from bipedsim.cases import settings_table
from bipedsim.contact import energy_loss, impact_map
from bipedsim.olensek import run
from bipedsim.olensek.poincare import StrideMap

from .conftest import random_state

CASES = [f"case{i}" for i in range(1, 8)]


def walk(case="case3", steps=60, **overrides):
    settings, params = settings_table(case).resolve(case, overrides)
    return run(case, settings, params, steps=steps, duration=None)


@pytest.fixture(scope="module")
def case3():
    return walk("case3", steps=12)


@pytest.fixture(scope="module")
def model():
    return bipedsim.load_model("olensek8")


def test_impact_map_is_the_m_orthogonal_projection(model):
    """Eq. (6): J qd+ = 0, qd+ - qd- in range(M^-1 J^T), kinetic energy never rises."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        q, qd = random_state(model, rng)
        M = model.mass_matrix(q)
        J = np.vstack([model.point_jacobian("left_toe", q), model.point_jacobian("right_toe", q)])
        qd_plus, impulse = impact_map(M, J, qd)
        np.testing.assert_allclose(J @ qd_plus, 0, atol=1e-10)
        np.testing.assert_allclose(M @ (qd_plus - qd), J.T @ impulse, atol=1e-9)
        loss = energy_loss(M, qd, qd_plus)
        assert loss >= -1e-12
        dq = qd_plus - qd
        assert loss == pytest.approx(0.5 * dq @ M @ dq, rel=1e-9, abs=1e-12)


def test_take_off_map_keeps_double_support_velocities(model):
    """Eq. (9) on a velocity that already holds both toes changes nothing."""
    rng = np.random.default_rng(1)
    q, qd = random_state(model, rng)
    J2 = np.vstack([model.point_jacobian("left_toe", q), model.point_jacobian("right_toe", q)])
    M = model.mass_matrix(q)
    qd_ds, _ = impact_map(M, J2, qd)
    qd_plus, impulse = impact_map(M, model.point_jacobian("left_toe", q), qd_ds)
    np.testing.assert_allclose(qd_plus, qd_ds, atol=1e-12)
    np.testing.assert_allclose(impulse, 0, atol=1e-9)


def test_impacts_in_a_walk(case3, model):
    n = model.n
    strikes = [e for e in case3.events if e.name == "toe_strike"]
    assert len(strikes) >= 11
    for e, info in zip(strikes, case3.extra["impacts"]):
        q, qd = e.x_plus[:n], e.x_plus[n:]
        J = np.vstack([model.point_jacobian("left_toe", q), model.point_jacobian("right_toe", q)])
        np.testing.assert_allclose(J @ qd, 0, atol=1e-9)  # all four contact constraints
        assert model.kinetic_energy(q, qd) <= model.kinetic_energy(q, e.x_minus[n:])
        assert info["striking_impulse"][1] > 0  # the striking toe is pushed, not pulled
        striking = info["striking"]
        assert abs(model.point_position(f"{striking}_toe", q)[1]) < 1e-9  # on the guard


def test_events_land_on_their_guards(case3, model):
    for e in case3.events:
        if e.name == "toe_strike":
            swing = "right" if e.phase == "ss_left" else "left"
            assert abs(model.point_position(f"{swing}_toe", e.x_minus[: model.n])[1]) < 1e-9
        else:
            assert e.name == "take_off"
            assert abs(e.guard_value) < 1e-3  # the rear toe's normal force, N, at a 1e-10 s bracket


def test_contacts_hold_to_1e9(case3, model):
    """Each toe stays where it struck while it is in contact (constraint drift < 1e-9 m)."""
    n = model.n
    worst = 0.0
    anchor = {}
    for i, ph in enumerate(case3.phase):
        held = ("left", "right") if ph.startswith("ds") else (ph.split("_")[1],)
        for side in ("left", "right"):
            if side not in held:
                anchor.pop(side, None)
                continue
            p = model.point_position(f"{side}_toe", case3.x[i, :n])
            anchor.setdefault(side, p)
            worst = max(worst, float(np.max(np.abs(p - anchor[side]))))
    assert worst < 1e-9, worst


def test_feet_keep_the_toe_ahead_of_the_ankle(case3):
    """The outputs can also be met with an inverted foot; the walk must stay on the human branch."""
    c = {k: i for i, k in enumerate(case3.coordinates)}
    for foot in ("qL1", "qR1"):
        angle = case3.q[:, c[foot]]
        assert np.all((-np.pi < angle) & (angle < 0)), foot


def test_an_inverted_initial_foot_is_refused():
    out = _cli("run", "case3", "--quiet", "--set", "init_front_foot=0.5")
    assert out.returncode == 2 and "inverted foot" in out.stderr


def test_normal_forces_and_heel(case3, model):
    contact = case3.extra["in_contact"]
    assert np.all(case3.forces[:, 1][contact[:, 0]] > -1e-5)
    assert np.all(case3.forces[:, 3][contact[:, 1]] > -1e-5)
    # a toe off the ground (by its height, not by the phase names the forces were written from)
    # carries no force and is not labelled in contact
    rows = np.arange(0, len(case3.t), 5)
    toe_z = np.array([[model.point_position(f"{s}_toe", case3.q[i])[1] for s in ("left", "right")] for i in rows])
    off = toe_z > 1e-6
    assert off.any() and not contact[rows][off].any()
    assert np.all(case3.forces[rows][:, [1, 3]][off] == 0)
    heels = np.array([[model.point_position(f"{s}_heel", q)[1] for s in ("left", "right")] for q in case3.q[::5]])
    assert heels.min() > 0.01  # the heel (the ankle end of the foot) never comes near the ground


@pytest.mark.parametrize("case", CASES)
def test_every_case_settles_into_a_limit_cycle(case):
    # 80 steps: the human-like gait's slowest case contracts by 0.73 per stride (case1; 0.57-0.66 the rest)
    result = walk(case, steps=80)
    assert result.status == "walking", result.reason
    s = analysis.summary(result)
    v_d = result.settings["v_gait_d"]
    assert abs(s["settled"]["speed"] / v_d - 1) < 0.01
    assert analysis.periodicity(result, after_step=60) < 1e-4
    assert 0.02 <= s["settled"]["double_support_fraction"] <= 0.15
    assert s["min_normal_force"] > -1e-5
    assert s["min_striking_normal_impulse"] > 0


@pytest.mark.parametrize("factor", [0.8, 1.2])
def test_converges_from_other_forward_velocities(factor):
    result = walk("case3", steps=60, init_vx=factor * 1.0)
    assert result.status == "walking", result.reason
    assert abs(analysis.settled(result)["speed"] - 1.0) < 0.02


def test_limit_cycle_multipliers_inside_unit_circle():
    settings, params = settings_table("case3").resolve("case3", {})
    P = StrideMap("case3", settings, params)
    z = P.settle(30)  # the start converges through its first ~10 steps (the adaptation's memory starts off the cycle)
    z_next, status = P(z)
    assert status == "walking"
    assert np.max(np.abs(z_next - z)) < 1e-4  # near the fixed point
    multipliers, _ = P.multipliers(z_next)
    assert np.max(np.abs(multipliers)) < 0.9


def test_a_fall_is_a_result_that_keeps_the_trajectory():
    result = walk("case3", steps=10, init_vx=0.2)
    assert result.status == "fell"
    assert "t = " in result.reason and "step 1" in result.reason
    assert len(result.t) > 10 and result.exit_code() == 3


def test_singular_decoupling_stops_the_run():
    result = walk("case3", steps=4, cond_min=0.5)
    assert result.status == "fell"
    assert "decoupling matrix became singular" in result.reason


def test_same_inputs_same_numbers():
    a, b = walk("case2", steps=4), walk("case2", steps=4)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.t, b.t)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "bipedsim", *args], capture_output=True, text=True)


def test_cli_run_writes_outputs(tmp_path):
    out = _cli("run", "case3", "--steps", "4", "--quiet", "--out", str(tmp_path), "--json",
               str(tmp_path / "s.json"))
    assert out.returncode == 0, out.stderr
    s = json.loads((tmp_path / "s.json").read_text())
    for key in ("model", "case", "status", "reason", "steps", "simulated_time", "mean_speed", "settled",
                "per_step", "min_normal_force", "max_friction_ratio", "wall_time"):
        assert key in s
    assert set(s["settled"]) >= {"speed", "step_length", "cadence", "double_support_fraction",
                                 "periodicity_residual"}
    assert s["per_step"][0].keys() >= {"k", "t", "speed", "step_length", "push_off_velocity"}
    for name in ("trajectory.npz", "trajectory.csv", "events.csv", "adaptation.png", "orbits.png"):
        assert (tmp_path / name).exists()


def test_cli_fall_exit_code_and_files(tmp_path):
    out = _cli("run", "case3", "--quiet", "--set", "init_vx=0.2", "--out", str(tmp_path))
    assert out.returncode == 3
    assert (tmp_path / "summary.json").exists()
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "fell"


@pytest.mark.parametrize("arg, message", [
    ("v_gait=1", "unknown setting 'v_gait'; allowed:"),
    ("v_gait_d=-1", "v_gait_d = '-1' must be > 0"),
    ("v_gait_d", "--set takes NAME=VALUE"),
    ("torso_mass=0", "torso_mass = '0' is not physical"),
    ("step_rule=sometimes", "is not one of desired, measured"),
])
def test_cli_bad_settings(arg, message):
    out = _cli("run", "case3", "--quiet", "--set", arg)
    assert out.returncode == 2
    assert message in out.stderr


def test_cli_unknown_case():
    out = _cli("run", "case9")
    assert out.returncode == 2 and "unknown case 'case9'" in out.stderr


def test_params_lists_table2_names():
    out = _cli("params", "case3")
    assert out.returncode == 0
    for name in ("v_gait_d", "q_T_d", "cad_gait_d", "Ldot_st_ankle_v_d", "init_vx", "torso_mass"):
        assert name in out.stdout


def test_c_inner_loop_agrees_with_the_python_engine():
    settings, params = settings_table("case3").resolve("case3", {})
    from bipedsim.olensek.walker import OlensekWalker

    a = OlensekWalker("case3", settings, params).run(steps=6, in_c=True)
    b = OlensekWalker("case3", settings, params).run(steps=6, in_c=False)
    assert a.status == b.status == "walking"
    assert len(a.t) == len(b.t)
    assert np.max(np.abs(a.t - b.t)) < 1e-8
    assert np.max(np.abs(a.x - b.x)) < 1e-6 * max(1.0, np.max(np.abs(b.x)))
    np.testing.assert_allclose([s.speed for s in a.steps], [s.speed for s in b.steps], rtol=1e-8)


def test_at_applies_at_a_single_support_start_and_the_gait_settles_at_the_new_speed():
    """--at for olensek8: v_gait_d = 0.9 requested at 5 s acts from the first single-support start
    (take-off) at or after 5 s, in the references and in eq. (30)'s target: until then the run is the
    unchanged one; 25 steps later the step speed (eq. 31) is 0.9 to 1% (measured 1e-4); recorded in
    the JSON and on the step; a change of a setting that cannot change mid-run is refused."""
    settings, params = settings_table("case3").resolve("case3", {})
    base = run("case3", dict(settings), params, steps=None, duration=6.0)
    changed = run("case3", dict(settings), params, steps=None, duration=20.0, changes=[(5.0, "v_gait_d", 0.9)])
    k = next(s.k for s in base.steps if s.t_end >= 5.0) + 1  # the step that starts at that take-off
    (c,) = analysis.summary(changed)["changes"]
    assert (c["name"], c["value"], c["step"], c["t_requested"]) == ("v_gait_d", 0.9, k, 5.0)
    assert c["t_applied"] == pytest.approx(changed.steps[k - 1].t_start, abs=1e-12)
    assert c["t_applied"] == pytest.approx(base.steps[k - 2].t_end, abs=1e-12)
    n = (base.t <= c["t_applied"]).sum()
    np.testing.assert_array_equal(changed.x[:n], base.x[:n])
    assert [s.k for s in changed.steps if s.extra.get("changes")] == [k]
    assert changed.status == "walking" and changed.settings["v_gait_d"] == 1.0  # the settings it started with
    assert np.mean([s.speed for s in changed.steps[-3:]]) == pytest.approx(0.9, rel=0.01)
    assert np.mean([s.speed for s in changed.steps[k - 4:k - 1]]) > 0.95  # before: near the old target 1.0
    with pytest.raises(ValueError, match="cannot change during a run.*v_gait_d"):
        run("case3", dict(settings), params, steps=3, duration=None, changes=[(1.0, "init_vx", 0.9)])


def test_the_leading_multiplier_is_the_rate_at_which_simulation_forgets_a_perturbation():
    """Along the leading eigenvector a small perturbation's left-eigenvector component shrinks by
    |lambda| per stride in simulation: the multipliers are the map's on the section, not those of
    a sheared chart (with the plain null-space basis case3's came out 0.70, simulation says 0.60)."""
    import scipy.linalg as sl

    settings, params = settings_table("case3").resolve("case3", {})
    P = StrideMap("case3", settings, params)
    z = P.settle(40)
    _, J = P.multipliers(z, eps=1e-4)
    lam, left, right = sl.eig(J, left=True)
    i = int(np.argmax(np.abs(lam)))
    B = P.tangent_basis(z)
    zk = z + 1e-3 * B @ np.real(right[:, i])
    zk[: 2 * P.n] = P.consistent(zk[: 2 * P.n])
    c = []
    for _ in range(5):
        c.append(np.vdot(left[:, i], B.T @ (zk - z)))
        zk, status = P(zk)
        assert status == "walking"
    rates = np.abs(np.array(c[1:]) / np.array(c[:-1]))
    assert np.allclose(rates, abs(lam[i]), rtol=0.01), (rates, abs(lam[i]))
