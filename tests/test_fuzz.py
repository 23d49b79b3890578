"""Issue #15: property-based tests (hypothesis) of the walkers, the API and the hybrid engine.

Two depths (profiles in tests/conftest.py): the default suite draws a few seeded examples of each
(derandomized: the same every run); `make fuzz` (BIPEDSIM_FUZZ=1) draws thousands, in parallel, and
keeps what fails in tests/hypothesis-db (committed, replayed first by the next `make fuzz`).  Each
distinct failure found is also an explicit @example below (or, for the walkers, whose draws go
through st.data(), a test in tests/test_run_ends.py), so the default suite replays it too.  Walks run in-process (cli.main) and short: a few steps or a second or two.
"""

from __future__ import annotations

import json
import math
import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import bipedsim
from bipedsim import cli
from bipedsim.cases import all_cases
from bipedsim.hybrid import Guard, Phase, Stop, dopri5_step, simulate

from .conftest import MODEL_NAMES
from .strategies import assignments, fmt, parameter_values, run_length

FUZZ = os.environ.get("BIPEDSIM_FUZZ") == "1"


def examples(short: int, long: int) -> int:
    """max_examples: `short` in the default suite, `long` (times BIPEDSIM_FUZZ_SCALE) under make fuzz."""
    return int(long * float(os.environ.get("BIPEDSIM_FUZZ_SCALE", "1"))) if FUZZ else short


def strict_json(path):
    def refuse(token):
        raise AssertionError(f"{token} in {path}")
    return json.loads(path.read_text(), parse_constant=refuse)


def walk(tmp_path, case, length, values, out: bool, capsys) -> int:
    """`run case` in-process with the drawn settings; checks what every run must give."""
    js, od = tmp_path / "run.json", tmp_path / "out"
    js.unlink(missing_ok=True)
    args = ["run", case, *length, "--quiet", "--json", str(js)] + (["--out", str(od)] if out else [])
    for k, v in values.items():
        args += ["--set", f"{k}={fmt(v)}"]
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "does nothing under ..." and numerical warnings: not the property
        code = cli.main(args)
    err = capsys.readouterr().err
    assert code in (0, 2, 3), (code, err)
    if code == 2:  # bad input, in one line, before any simulation (an initial state out of reach, ...)
        assert err.startswith("bipedsim: ") and len(err.strip().splitlines()) == 1, err
        return code
    summary = strict_json(js)  # written, and no NaN or infinity in it
    assert (summary["status"] == "walking") == (code == 0), summary["status"]
    if summary["status"] != "walking":
        assert summary["reason"].strip() and summary["status"] in err, err
    if out:
        assert strict_json(od / "summary.json") == {k: v for k, v in summary.items() if k not in ("settings", "params")}
        saved = strict_json(od / "settings.json")  # with the case, length and --at changes (run --config repeats it)
        assert {k: saved[k] for k in ("settings", "params")} == {"settings": summary["settings"],
                                                                 "params": summary["params"]}
        assert saved["case"] == case
        with np.load(od / "trajectory.npz") as npz:
            t = npz["t"]
            for k in ("t", "q", "qd", "torques", "forces"):
                assert np.isfinite(npz[k]).all(), k
            assert len(npz["phase"]) == len(t) >= 1
            assert math.isclose(t[-1] - t[0], summary["simulated_time"], abs_tol=1e-12)
        events = (od / "events.csv").read_text().splitlines()
        assert len(events) - 1 == summary.get("n_events", len(events) - 1)
    return code


# --- the walkers: every case, drawn settings and model parameters -----------------------------------
CASES = all_cases()


@pytest.mark.parametrize("case", CASES)
@settings(max_examples=examples(6, 150), suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(data=st.data())
def test_drawn_settings_give_a_result_never_a_traceback(tmp_path, capsys, case, data):
    values = data.draw(assignments(case), label="settings")
    length = data.draw(run_length(case, FUZZ), label="length")
    out = data.draw(st.integers(0, 7), label="out") == 0  # --out (figures: slower) in one run of eight
    walk(tmp_path, case, length, values, out, capsys)


# --- the Python API: drawn parameters and states --------------------------------------------------------
MODELS = MODEL_NAMES
DEFAULTS = {name: bipedsim.load_model(name) for name in MODELS}
reals = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@st.composite
def model_and_state(draw, name):
    base = DEFAULTS[name]
    info = base.parameter_info
    defaults = {k: i.default for k, i in info.items()}
    params = {k: draw(parameter_values(k, info[k], defaults))
              for k in draw(st.lists(st.sampled_from(sorted(info)), max_size=4, unique=True))}
    scale = draw(st.sampled_from([1.0, 10.0, 1e3]))  # near standing, wild, huge
    q = np.array(draw(st.lists(st.floats(-scale, scale), min_size=base.n, max_size=base.n)))
    qd = np.array(draw(st.lists(st.floats(-scale, scale), min_size=base.n, max_size=base.n)))
    u = np.array(draw(st.lists(reals, min_size=base.m, max_size=base.m)))
    return params, q, qd, u, draw(st.sampled_from(base.points)), draw(st.sampled_from(sorted(base.constraint_sets)))


def finite_or_value_error(f, *args):
    try:
        out = f(*args)
    except ValueError as exc:
        assert str(exc).strip()
        return None
    for a in out if isinstance(out, tuple) else (out,):
        assert np.isfinite(a).all(), (f.__name__, a)
    return out


@pytest.mark.parametrize("name", MODELS)
@settings(max_examples=examples(25, 1000))
@given(data=st.data())
def test_api_gives_finite_results_or_a_value_error(name, data):
    params, q, qd, u, point, cset = data.draw(model_and_state(name))
    try:
        model = bipedsim.load_model(name, **params)
    except ValueError:
        return
    for f, args in ((model.mass_matrix, (q,)), (model.bias_forces, (q, qd)), (model.input_matrix, (q,)),
                    (model.gravity_forces, (q,)), (model.kinetic_energy, (q, qd)),
                    (model.potential_energy, (q,)), (model.forward_dynamics, (q, qd, u)),
                    (model.point_position, (point, q)), (model.point_jacobian, (point, q)),
                    (model.point_velocity, (point, q, qd)), (model.point_jacobian_dot_qd, (point, q, qd)),
                    (model.constrained_dynamics, (cset, q, qd, u))):
        finite_or_value_error(f, *args)


# --- the hybrid engine: drawn guard placements on systems with known answers --------------------------
EVENT_TOL = 1e-10


def times(min_size=1, max_size=8, t_end=5.0):
    return st.lists(st.floats(1e-6, t_end), min_size=min_size, max_size=max_size)


@settings(max_examples=examples(40, 2000))
# found while writing this test: a guard at t_end exactly may be 1 ulp short of crossing there
@example(ts=[1.0], t_end=1.0, h_max=math.inf, direction=-1)
@given(ts=times(), t_end=st.floats(0.5, 5.0), h_max=st.sampled_from([math.inf, 0.3, 0.01]),
       direction=st.sampled_from([-1, 0]))
def test_clock_guards_fire_once_each_in_order(ts, t_end, h_max, direction):
    """x' = 1 from 0: non-terminal guards t_i - x cross at t_i exactly (the integration is exact)."""
    T = np.array(ts)
    ph = Phase("clock", dopri5_step(lambda t, x: np.ones(1)), lambda x, t: T - x[0],
               tuple(Guard(f"g{i}", direction, terminal=False) for i in range(len(T))))
    res = simulate({"clock": ph}, None, "clock", [0.0], 0.0, t_end, h_max=h_max, event_tol=EVENT_TOL)
    assert res.status == "completed", res.reason
    # each one once; one within the guard tolerance of t_end may not have crossed yet in floating point
    # (x and t are summed separately: x(t_end) can be 1 ulp short), none after t_end
    got = [(e.t, e.name) for e in res.events]
    names = sorted(n for _, n in got)
    assert len(set(names)) == len(names)
    assert {f"g{i}" for i, t in enumerate(T) if t <= t_end - 1e-9} <= set(names)
    assert set(names) <= {f"g{i}" for i, t in enumerate(T) if t <= t_end}
    assert [e.t for e in res.events] == sorted(e.t for e in res.events)  # in order
    for t_ev, name in got:
        t_true = T[int(name[1:])]
        assert -4e-16 * max(t_end, 1.0) <= t_ev - t_true <= EVENT_TOL + 4e-16 * t_end, (t_ev, t_true)  # the crossed end, within tol


@settings(max_examples=examples(40, 2000))
@given(ts=times(max_size=6), rtol=st.sampled_from([1e-6, 1e-8, 1e-10]), h_max=st.sampled_from([math.inf, 0.05]))
def test_decay_terminal_guards_switch_phases_at_their_times(ts, rtol, h_max):
    """x' = -x from 1: phase k's terminal guard x - exp(-t_k) crosses at t_k; each reset starts phase
    k + 1 with the state kept, so the crossings are found once each, in order, to the integration error."""
    T = np.unique(np.array(ts))
    T = T[np.concatenate([[True], np.diff(T) > 1e-6])]  # a phase lasts: at most one guard per reset
    step = dopri5_step(lambda t, x: -x)
    phases = {f"p{k}": Phase(f"p{k}", step, (lambda c: lambda x, t: np.array([x[0] - c]))(math.exp(-t_k)),
                             (Guard("level"),)) for k, t_k in enumerate(T)}
    phases[f"p{len(T)}"] = Phase(f"p{len(T)}", step, lambda x, t: np.empty(0), ())
    reset = lambda guard, phase, t, x: (f"p{int(phase[1:]) + 1}", x, {})  # noqa: E731
    res = simulate(phases, reset, "p0", [1.0], 0.0, float(T[-1]) + 0.5, rtol=rtol, atol=1e-12, h_max=h_max,
                   event_tol=EVENT_TOL)
    assert res.status == "completed", res.reason
    assert [e.phase for e in res.events] == [f"p{k}" for k in range(len(T))]
    err = np.array([e.t for e in res.events]) - T
    assert np.abs(err).max() <= 20 * rtol * (1 + T.max()) + 2 * EVENT_TOL, err
    assert [n for _, n in res.entries] == [f"p{k}" for k in range(len(T) + 1)]
    assert [a for a, _ in res.entries] == sorted(a for a, _ in res.entries)


@settings(max_examples=examples(40, 2000))
@given(ts=times(max_size=6), stop_at=st.integers(0, 6), where=st.sampled_from(["reset", "guard", "step"]))
def test_a_run_stopped_anywhere_keeps_its_record_consistent(ts, stop_at, where):
    """The engine stopped in a reset, a guard evaluation or a step (any instant, at the start too):
    a Result whose entries, phases and samples agree."""
    T = np.sort(np.array(ts))
    calls = {"reset": 0, "guard": 0, "step": 0}
    base = dopri5_step(lambda t, x: np.ones(1))

    def maybe_stop(kind):
        calls[kind] += 1
        if kind == where and calls[kind] > stop_at:
            raise Stop("fell", f"forced in a {kind} call {calls[kind]}")

    def step(x, t, h):
        maybe_stop("step")
        return base(x, t, h)

    def guards(x, t):
        maybe_stop("guard")
        return np.array([T[-1] + 1.0 - x[0]] + [t_k - x[0] for t_k in T])

    ph = Phase("a", step, guards, (Guard("end"),) + tuple(Guard(f"g{i}", terminal=False) for i in range(len(T))))
    phb = Phase("b", step, guards, ph.guard_specs)

    def reset(guard, phase, t, x):
        maybe_stop("reset")
        return ("b" if phase == "a" else "a"), x, {}

    res = simulate({"a": ph, "b": phb}, reset, "a", [0.0], 0.0, float(T[-1]) + 3.0, event_tol=EVENT_TOL)
    assert res.status in ("fell", "completed") and res.reason
    N = len(res.t)
    assert N >= 1 and res.entries[0] == (0, "a") and res.x.shape == (N, 1)
    starts = [a for a, _ in res.entries] + [N]
    assert all(a < b for a, b in zip(starts, starts[1:]))  # every entry has at least one sample
    for (a, name), b in zip(res.entries, starts[1:]):
        assert set(res.phase[a:b]) == {name}
