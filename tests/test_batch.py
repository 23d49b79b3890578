"""A run's analysis in one compiled call (bipedsim.batch): the same numbers, bit for bit, as
calling the generated functions sample by sample from Python."""

import numpy as np
import pytest

import bipedsim
from bipedsim import batch
from bipedsim.cases import settings_table, walker_for


def _states(model, n, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.6, 0.6, (n, model.n)), rng.normal(0, 1, (n, model.n))])


def test_evaluate_gives_the_per_sample_calls_numbers():
    """Vector and matrix outputs, inputs taken from strided views (q and q_dot of one state array),
    the other inputs as set: equal to f(*args) sample by sample."""
    m = bipedsim.load_model("braun7")
    f = m.workspace().functions["gauss_dynamics"]
    x, mask = _states(m, 40, 1), np.array([1, 1, 0, 0, 1, 1, 0, 0, 1, 0], dtype=float)
    c = np.random.default_rng(2).uniform(0.1, 1.0, f.inputs[3].size)
    f.inputs[2][:], f.inputs[3][:], f.inputs[4][:] = m.p, c, mask
    wanted = (0, 1, 10)  # q_dd, u and the 10 x 9 row gradient A
    got = batch.evaluate(f, {0: x[:, :9], 1: x[:, 9:]}, wanted)
    assert [g.shape for g in got] == [(40, 9), (40, 6), (40, 10, 9)]
    for i in range(len(x)):
        ref = f(x[i, :9], x[i, 9:], m.p, c, mask)
        for g, j in zip(got, wanted):
            np.testing.assert_array_equal(g[i], ref[j][:, 0] if ref[j].shape[1] == 1 else ref[j])


def test_evaluate_checks_its_rows():
    m = bipedsim.load_model("olensek8")
    f = m.workspace().functions["ss_left_closed_loop"]
    with pytest.raises(ValueError, match=r"rows of 10 values expected.*shape \(3, 9\)"):
        batch.evaluate(f, {0: np.zeros((3, 9)), 1: np.zeros((3, 10)), 2: np.zeros(3)}, [0])
    with pytest.raises(ValueError, match="3 of them"):
        batch.evaluate(f, {0: np.zeros((3, 10)), 1: np.zeros((4, 10)), 2: np.zeros(3)}, [0])
    assert batch.evaluate(f, {0: np.zeros((0, 10)), 1: np.zeros((0, 10)), 2: np.zeros(0)}, [0, 5])[1].shape == (0, 1)


RUNS = {  # short runs of every walker, each reading of braun7 (the feasible one on feasible.c's C QP)
    "case3": ({}, {"steps": 4, "duration": None}),
    "rabbit": ({}, {"steps": None, "duration": 1.5}),
    "braun-nominal": ({}, {"steps": None, "duration": 1.5}),
    "braun-nominal/feasible": ({"contact_release": "feasible", "init_from": "cycle"}, {"steps": None, "duration": 1.5}),
    # the live step table asks first for the states of each finished step
    "braun-nominal/feasible/live": ({"contact_release": "feasible", "init_from": "cycle"},
                                    {"steps": None, "duration": 2.5, "live": True}),
}


@pytest.mark.parametrize("key", RUNS)
def test_run_analysis_equals_the_per_sample_one(key, monkeypatch):
    """Everything a run reports per sample: torques, forces, accelerations and the walker's own
    per-sample extras (conditioning, outputs, lambda, the active items, ...)."""
    case = key.split("/")[0]
    over, kw = RUNS[key]
    settings, params = settings_table(case).resolve(case, over)
    kw, live = dict(kw), ([], []) if kw.get("live") else None
    kw.pop("live", None)
    fast = walker_for(case).run(case, settings, params, **kw, **({"on_step": live[0].append} if live else {}))
    monkeypatch.setattr(batch, "PER_SAMPLE", True)
    slow = walker_for(case).run(case, settings, params, **kw, **({"on_step": live[1].append} if live else {}))
    assert fast.status == slow.status == "walking" and len(fast.t) > 100
    if live:
        assert live[0] == live[1] == fast.steps and len(fast.steps) >= 2
    np.testing.assert_array_equal(fast.x, slow.x)
    for name in ("torques", "forces", "accelerations"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name), err_msg=name)
    for k, v in fast.contact_forces.items():
        np.testing.assert_array_equal(v, slow.contact_forces[k], err_msg=k)
    per_sample = [k for k, v in fast.extra.items() if isinstance(v, np.ndarray) and len(v) == len(fast.t)]
    assert len(per_sample) >= 3, per_sample
    for k in per_sample:
        np.testing.assert_array_equal(fast.extra[k], slow.extra[k], err_msg=k)
    assert repr(fast.extra["summary"]) == repr(slow.extra["summary"])  # nan included
