"""`cycle`: the periodic gait by Newton on the stride map, checked against simulation."""

from __future__ import annotations

import json

import numpy as np
import pytest

import bipedsim
from bipedsim.cases import settings_table
from bipedsim.cli import main
from bipedsim.periodic import find_cycle


def _measured_rates(case: str, eps: float = 1e-3, strides: int = 5):
    """The per-stride factors of a perturbation eps along the leading eigenvector, measured by
    simulation: its component on the left eigenvector (exactly |lambda| per stride for the
    linearized map, also for a complex pair, whose plain norm oscillates)."""
    import scipy.linalg as sl

    settings, params = settings_table(case).resolve(case, {})
    c = find_cycle(case, settings, params)
    assert c.status == "converged", c.reason
    problem = bipedsim.cases.walker_for(case).stride_problem(case, settings, params)
    lam, left, right = sl.eig(c.jacobian, left=True)
    i = int(np.argmax(np.abs(lam)))
    z = problem.retract(c.fixed_point + eps * c.basis @ np.real(right[:, i]))
    comps = []
    for _ in range(strides):
        comps.append(np.vdot(left[:, i], c.basis.T @ (z - c.fixed_point)))
        z, _ = problem.step(z)
    return c, np.abs(np.array(comps[1:]) / np.array(comps[:-1]))


@pytest.mark.parametrize("case", ["case3", "rabbit"])
def test_a_perturbation_along_the_leading_eigenvector_decays_at_its_multiplier(case):
    """Within 2 %: a 1e-3 perturbation's second-order error is ~1e-3 relative, the integration's
    noise (~1e-6, the floor the residual also meets) ~1e-3 relative per stride; case3 measured
    0.603-0.605 against 0.604 (with the section's tangent basis, olensek/poincare.py)."""
    c, rates = _measured_rates(case)
    assert np.allclose(rates, c.max_multiplier, rtol=0.02), (rates, c.max_multiplier)


def test_cycle_case3_converges_and_matches_the_stride_map():
    c = bipedsim.cycle("case3")  # its wall time (0.76 s measured) is a figure for the note, not a test
    assert c.status == "converged" and c.residual < 1e-6
    assert c.period_steps == 2 and 0.9 < c.period_time < 1.3
    # the stride map's own multipliers (test_olensek_walking: the settled gait, central differences)
    assert 0.55 < c.max_multiplier < 0.65  # docs/modelling.md: 0.60 for case3
    assert c.halving_steps == pytest.approx(2 * np.log(2) / -np.log(c.max_multiplier))


def test_cycle_cli_json(tmp_path):
    out = tmp_path / "c.json"
    assert main(["cycle", "rabbit", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    for key in ("fixed_point", "period_steps", "period_time", "multipliers", "max_multiplier", "residual", "status"):
        assert key in d
    assert d["status"] == "converged" and d["residual"] < 1e-6
    assert d["max_multiplier"] == pytest.approx(max(np.hypot(*m) for m in d["multipliers"]))


def test_cycle_braun7_says_it_is_not_available():
    assert main(["cycle", "braun-nominal"]) == 3
