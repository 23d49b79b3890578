"""The event locator in C (steploop.c's bipedsim_locate) against the engine's Python locator
(bipedsim.hybrid._Simulation._locate) on the walkers' compiled phases: at every crossing of a
case3 and a braun7 run both locate from the same step, and agree to the last bit."""

from dataclasses import replace

import numpy as np
import pytest

from bipedsim import hybrid
from bipedsim.cases import settings_table, walker_for


class BothLocators:
    """A phase's C inner loop whose every crossing is also located by the engine's Python
    locator, on the phase's own step and guards (the pairs go into `found`)."""

    def __init__(self, sim, ph: hybrid.Phase, found: list):
        self.sim, self.ph, self.loop, self.found = sim, ph, ph.loop, found

    def advance(self, x, t, h, fac_max, g, ref, dirs, **kw):
        self.arming, self.st = (ref, dirs), None
        code, self.st, ts, xs = self.loop.advance(x, t, h, fac_max, g, ref, dirs, **kw)
        return code, self.st, ts, xs

    def locate(self, event_tol):
        loop, st, (ref, dirs) = self.loop, self.st, self.arming
        arm = hybrid._Arming(self.ph.guard_specs, loop.g.copy(), 0.0)
        arm.ref, arm.dirs = ref.copy(), dirs
        arm.refresh()
        calls = self.sim.n_step_calls
        tau, x, g = self.sim._locate(self.ph, arm, loop.x_prev.copy(), st.t_prev, loop.g_prev.copy(), st.h_step,
                                     loop.x.copy(), loop.g.copy())
        python = (tau, x, g, self.sim.n_step_calls - calls)
        code, st = self.loop.locate(event_tol)
        assert code == "located"
        self.found.append((python, (st.tau, loop.x.copy(), loop.g.copy(), st.n_step_calls)))
        return code, st

    def __getattr__(self, name):
        return getattr(self.loop, name)


def located_both_ways(monkeypatch, case, over, **length):
    """The (Python, C) locations of every crossing of a run of `case`."""
    found = []
    in_c = hybrid._Simulation._run_phase_in_c

    def run_phase_in_c(sim, name, ph, x, t, h):
        return in_c(sim, name, ph, x, t, h) if isinstance(ph.loop, BothLocators) else \
            in_c(sim, name, replace(ph, loop=BothLocators(sim, ph, found)), x, t, h)

    monkeypatch.setattr(hybrid._Simulation, "_run_phase_in_c", run_phase_in_c)
    settings, params = settings_table(case).resolve(case, over)
    result = walker_for(case).run(case, settings, params, **length)
    assert result.status == "walking"
    return found


@pytest.mark.parametrize("case, over, length, crossings", [
    ("case3", {}, {"steps": 3, "duration": None}, 6),
    ("braun-nominal", {}, {"steps": None, "duration": 1.5}, 5)])
def test_the_c_locator_finds_the_python_locators_crossing_to_the_last_bit(monkeypatch, case, over, length,
                                                                         crossings):
    found = located_both_ways(monkeypatch, case, over, **length)
    assert len(found) >= crossings
    for (tau, x, g, calls), (tau_c, x_c, g_c, calls_c) in found:
        assert np.float64(tau).tobytes() == np.float64(tau_c).tobytes()
        assert x.tobytes() == x_c.tobytes() and g.tobytes() == g_c.tobytes()
        assert calls == calls_c > 0
