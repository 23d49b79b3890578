"""`cycle`: the periodic gait by Newton on the stride map, checked against simulation; runs
started on it (init_from=cycle)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import bipedsim
from bipedsim import hybrid, periodic
from bipedsim.cases import settings_table, walker_for
from bipedsim.cli import main
from bipedsim.periodic import find_cycle

BRAUN = ["braun-nominal", "braun-fast", "braun-slow"]
HORIZONTAL = {"olensek8": "xH", "rabbit": "x_hip", "braun7": "x"}  # the translation the sections remove


def _cycle(case: str, **over):
    """The cycle and its problem (periodic.orbit: searched once per session, shared with init_from=cycle)."""
    settings, params = settings_table(case).resolve(case, over)
    return periodic.orbit(case, settings, params)


def _measured_rates(case: str, eps: float = 1e-3, strides: int = 5):
    """The per-stride factors of a perturbation eps along the leading eigenvector, measured by
    simulation: its component on the left eigenvector (exactly |lambda| per stride for the
    linearized map, also for a complex pair, whose plain norm oscillates)."""
    import scipy.linalg as sl

    c, problem = _cycle(case)
    assert c.status == "converged", c.reason
    lam, left, right = sl.eig(c.jacobian, left=True)
    i = int(np.argmax(np.abs(lam)))
    problem.basis(c.fixed_point)  # the section's constraints at the fixed point (braun7's retraction holds them)
    z = problem.retract(c.fixed_point + eps * c.basis @ np.real(right[:, i]))
    comps = []
    for _ in range(strides):
        comps.append(np.vdot(left[:, i], c.basis.T @ (z - c.fixed_point)))
        z, _ = problem.step(z)
    return c, np.abs(np.array(comps[1:]) / np.array(comps[:-1]))


@pytest.mark.parametrize("case", ["case3", "rabbit", "braun-nominal"])
def test_a_perturbation_along_the_leading_eigenvector_decays_at_its_multiplier(case):
    """Within 2 %: a 1e-3 perturbation's second-order error is ~1e-3 relative, the integration's
    noise (~1e-6, the floor the residual also meets) ~1e-3 relative per stride; case3 measured
    0.603-0.605 against 0.604 (with the section's tangent basis, olensek/poincare.py);
    braun-nominal 0.765 against 0.765."""
    c, rates = _measured_rates(case)
    assert np.allclose(rates, c.max_multiplier, rtol=0.02), (rates, c.max_multiplier)


def test_cycle_case3_converges_and_matches_the_stride_map():
    c = bipedsim.cycle("case3")  # its wall time (0.76 s measured) is a figure for the note, not a test
    assert c.status == "converged" and c.residual < 1e-6
    assert c.period_steps == 2 and 0.9 < c.period_time < 1.3
    # the stride map's own multipliers (test_olensek_walking: the settled gait, central differences)
    assert 0.55 < c.max_multiplier < 0.65  # docs/modelling.md: 0.60 for case3
    assert c.halving_steps == pytest.approx(2 * np.log(2) / -np.log(c.max_multiplier))


@pytest.mark.parametrize("case", BRAUN)
def test_braun7_cycle_converges_on_its_heel_strike_section_in_one_mode_sequence(case):
    """Every gait: a fixed point to 1e-6 whose stride passes the Fig. 3 state machine through
    one heel strike of each leg, every perturbed stride of the Jacobian in the same modes, the
    leg states part of the state, stable (measured 0.765 / 0.622 / 0.314)."""
    c, problem = _cycle(case)
    assert c.status == "converged" and c.residual < 1e-6, c.reason
    assert c.period_steps == 2 and 1.4 < c.period_time < 2.0
    assert c.names[-2:] == ["state_right", "state_left"] and c.fixed_point[-1] == 1  # the left leg strikes: state 1
    assert c.modes[0] == c.modes[-1] and len(set(c.modes)) >= 6  # the stride returns to its mode
    assert c.modes[0].split("-")[1].endswith("L1") and any("-R1L" in m for m in c.modes)  # both heels strike
    assert "all" in c.mode_check and "visit the same" in c.mode_check
    assert 0 < c.max_multiplier < 1
    # the section: every tangent direction keeps the resting items on their constraints (first order)
    B = problem.basis(c.fixed_point)
    assert np.allclose(B.T @ B, np.eye(B.shape[1]), atol=1e-12) and not B[-2:].any()
    # and the Jacobian is that of whole strides: the stride of z* + d is z* + J d (second order)
    d = 1e-4 * B[:, 0]
    z1, _ = problem.step(problem.retract(c.fixed_point + d))
    assert np.abs(B.T @ (z1 - c.fixed_point) - c.jacobian @ (B.T @ d)).max() < 1e-6


def test_a_perturbed_stride_in_another_mode_sequence_is_named(monkeypatch):
    """difference_jacobian: a perturbation that changes the modes is retried smaller, then
    one-sided on the side that keeps them; with neither, a ModeChange names the modes."""
    from bipedsim.periodic import ModeChange, Stride, StrideProblem, difference_jacobian

    def stride(z, bend=0.0):  # a piecewise map: the mode changes where z[0] crosses bend
        return Stride(np.array([0.5 * z[0], 0.25 * z[1]]), 1.0, ("a", "b") if z[0] <= bend else ("a", "c"))

    basis = lambda z: np.eye(2)  # noqa: E731
    p = StrideProblem(z0=np.zeros(2), stride=stride, basis=basis, retract=lambda z: z)
    J, note = difference_jacobian(p, np.zeros(2), stride(np.zeros(2)))  # z[0] = 0: + side changes mode
    assert np.allclose(J, np.diag([0.5, 0.25])) and note.startswith("3 of 4") and "(1 one-sided)" in note
    p.stride = lambda z: Stride(z, 1.0, ("a",) if abs(z[0]) < 1e-12 else ("b",))
    with pytest.raises(ModeChange, match="tangent direction 0 changes the stride's mode sequence"):
        difference_jacobian(p, np.zeros(2), p.stride(np.zeros(2)))


def test_cycle_cli_json(tmp_path):
    out = tmp_path / "c.json"
    assert main(["cycle", "rabbit", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    for key in ("fixed_point", "period_steps", "period_time", "multipliers", "max_multiplier", "residual", "status"):
        assert key in d
    assert d["status"] == "converged" and d["residual"] < 1e-6
    assert d["max_multiplier"] < 1  # the optimized gait (the default rabbit case) is stable
    assert d["max_multiplier"] == pytest.approx(max(np.hypot(*m) for m in d["multipliers"]))


@pytest.mark.parametrize("case", ["case3", "rabbit", "braun-nominal"])
def test_a_run_started_on_the_cycle_is_periodic_from_its_first_stride(case):
    """init_from=cycle: the run starts on the fixed point, time 0 on the section; the states where
    it crosses the section after one and two strides are the start's up to the translation, to the
    cycle's residual and the integration's noise (1e-6)."""
    settings, params = settings_table(case).resolve(case, {"init_from": "cycle"})
    walker = walker_for(case)
    r = walker.run(case, settings, params, steps=6, duration=None)  # (the last event is not reset: stride 3)
    source = r.extra["initial_state_source"]
    assert r.status == "walking" and source["from"] == "cycle" and source["residual"] < 1e-6
    keep = np.ones(r.x.shape[1], bool)
    keep[list(r.coordinates).index(HORIZONTAL[walker.MODEL])] = False
    T = source["period_time"]
    for k in (1, 2):
        ev = min(r.events, key=lambda e: abs(e.t - k * T))
        assert abs(ev.t - k * T) < 1e-6 * k
        assert np.abs(ev.x_plus[keep] - r.x[0][keep]).max() < 1e-6, (k, ev.name)


def test_braun7_init_from_cycle_starts_a_disturbed_run_on_the_undisturbed_orbit():
    """The ground's disturbances (a push, a slope) act from t = 0 on the gait's orbit: the same
    start with and without a -5 deg slope, and on the slope it walks away from it."""
    s0, mp = settings_table("braun-nominal").resolve("braun-nominal", {"init_from": "cycle"})
    s1, _ = settings_table("braun-nominal").resolve("braun-nominal", {"init_from": "cycle", "slope_deg": "-5"})
    a = walker_for("braun-nominal").run("braun-nominal", s0, mp, steps=2, duration=None)
    b = walker_for("braun-nominal").run("braun-nominal", s1, mp, steps=2, duration=None)
    assert np.array_equal(a.x[0], b.x[0]) and a.status == b.status == "walking"
    assert np.abs(a.events[-1].x_plus - b.events[-1].x_plus).max() > 1e-3


def test_init_from_cycle_without_a_cycle_says_so():
    s, mp = settings_table("braun-nominal").resolve("braun-nominal", {"init_from": "cycle",
                                                                      "contact_release": "physical"})
    with pytest.raises(ValueError, match="init_from=cycle: no periodic gait of braun-nominal"):
        walker_for("braun-nominal").run("braun-nominal", s, mp, steps=2, duration=None)


def test_init_from_cycle_from_a_start_that_falls_says_so():
    """A start that falls before the section (found by the fuzz test: case3 with handover=torques)."""
    s, mp = settings_table("case3").resolve("case3", {"init_from": "cycle", "handover": "torques"})
    with pytest.raises(ValueError, match="init_from=cycle: no periodic gait of case3 .* does not reach the section"):
        walker_for("case3").run("case3", s, mp, steps=1, duration=None)


def test_bad_input_is_refused_before_any_walking(monkeypatch, capsys, tmp_path):
    """A push or a later slope makes no periodic gait: exit 2 before a stride is walked."""
    walked = []
    monkeypatch.setattr("bipedsim.braun.stride.run", lambda *a, **k: walked.append(1))
    assert main(["cycle", "braun-nominal", "--set", "push_force=100"]) == 2
    assert "push_force = 100 is a disturbance at a time" in capsys.readouterr().err
    assert main(["cycle", "braun-nominal", "--set", "slope_start=2"]) == 2
    assert main(["cycle", "case3", "--set", "v_gait_d=-1"]) == 2
    assert main(["cycle", "braun-nominal", "--json", str(tmp_path)]) == 2  # a directory, not a file
    assert not walked


def test_an_interrupted_cycle_exits_130_and_keeps_its_best_point(monkeypatch, tmp_path):
    """Ctrl-C during the search (the handler's request, set after the third stride): status
    "interrupted", exit 130, the JSON written with the point reached."""
    build = periodic.stride_problem

    def interrupted_after_three(case, settings, params):
        problem = build(case, settings, params)
        stride, count = problem.stride, []

        def counted(z):
            count.append(1)
            if len(count) == 3:
                hybrid.INTERRUPTS.signal = "SIGINT"
            return stride(z)
        problem.stride = counted
        return problem

    monkeypatch.setattr(periodic, "stride_problem", interrupted_after_three)
    out = tmp_path / "c.json"
    assert main(["cycle", "braun-nominal", "--json", str(out)]) == 130
    d = json.loads(out.read_text())
    assert d["status"] == "interrupted" and len(d["fixed_point"]) == 20 and d["settle_strides"] == 1
    assert hybrid.interrupt_requested() is None  # it does not outlive the command


def test_a_walker_without_a_stride_map_is_not_available(monkeypatch):
    import bipedsim.braun as braun

    monkeypatch.setattr(braun, "stride_problem", None)  # a walker without one (bipedsim.walkers: None)
    assert main(["cycle", "braun-nominal"]) == 3
    assert find_cycle("braun-nominal", *settings_table("braun-nominal").resolve("braun-nominal", {})).status == \
        "not available"
