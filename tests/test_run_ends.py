"""Issue #15: a run that ends at any instant is a result with its reason, for both walkers.

t = 0, a phase's first sample (a fall found when the walker enters it), inside an event
location, during a reset: the post-processing never assumes a phase ran a step.
"""

import json

import numpy as np
import pytest

from bipedsim import analysis, braun, cli, output
from bipedsim.cases import settings_table
from bipedsim.hybrid import Stop
from bipedsim.olensek import walker as olensek_walker

OLENSEK_ARGS = ["run", "case3", "--steps", "3", "--quiet"]


def strict_json(path):
    """The JSON at path; NaN or an infinity in it is an error (not JSON)."""
    def refuse(token):
        raise ValueError(f"{token} in {path}")
    return json.loads(path.read_text(), parse_constant=refuse)


def check_result(result):
    """What every run must give, however it ended: a status with its reason, loads at every sample,
    a summary that writes as strict JSON."""
    assert result.status in ("walking", "fell", "stalled", "max_steps", "error", "interrupted")
    assert result.status == "walking" or result.reason.strip()
    N = len(result.t)
    assert N >= 1 and result.x.shape[0] == N and result.phase.shape == (N,)
    assert result.torques.shape[0] == N and result.forces.shape[0] == N
    return analysis.summary(result)


# --- the crash of the issue: a fall on a phase's first sample ----------------------------------------
def test_fall_at_a_phase_entry_is_a_result_from_the_cli(tmp_path, capsys):
    """handover=torques: the front toe lands pulling, so the first double support is a fall at its
    first sample (the issue's L_st_nominal=1.11 did the same before the gait was retuned); it was
    an AssertionError in OlensekWalker.segments: exit 1, a traceback, no JSON."""
    js = tmp_path / "x.json"
    code = cli.main([*OLENSEK_ARGS, "--set", "handover=torques", "--json", str(js), "--out", str(tmp_path / "o")])
    assert code == 3
    summary = strict_json(js)
    assert summary["status"] == "fell" and "ds_left starts" in summary["reason"]
    assert "front toe" in summary["reason"]
    assert strict_json(tmp_path / "o" / "summary.json")["reason"] == summary["reason"]
    assert "fell" in capsys.readouterr().err


@pytest.fixture(scope="module")
def case3():
    return settings_table("case3").resolve("case3", {})


def forced_entry_fall(monkeypatch, entry: int):
    """Make the walker's `entry`-th phase entry (0: the start) a fall found at its first sample."""
    seen = []
    real = olensek_walker.CompiledPhase.violated

    def violated(self, x, t):
        seen.append(self.name)
        return ["hip_low"] if len(seen) == entry + 1 else real(self, x, t)

    monkeypatch.setattr(olensek_walker.CompiledPhase, "violated", violated)


@pytest.mark.parametrize("entry", [0, 1, 2, 3, 4])
def test_a_fall_forced_at_any_phase_entry_is_a_result(monkeypatch, case3, entry):
    """Synthetic, independent of the gait's numbers: entry 0 is the start (t = 0), 1 the first DS
    (a toe strike's reset), 2 the second SS (a take-off's reset), ..."""
    forced_entry_fall(monkeypatch, entry)
    w = olensek_walker.OlensekWalker("case3", *case3)
    engine = []
    real_loads = w.loads
    monkeypatch.setattr(w, "loads", lambda res: engine.append(res) or real_loads(res))
    result = w.run(steps=5)
    assert result.status == "fell" and "starts): the hip fell below z_fall" in result.reason
    assert len(w.instances) == entry + 1
    N = len(result.t)
    segments = w.segments(engine[0])
    assert w.segments(result) == segments  # the WalkResult carries the same entries
    # every sample in exactly one entry, in order; the entry that fell at its first sample has none
    # (at the start it has the state it started from)
    assert segments[0][2] == 0 and all(b == a for (*_, b), (_, _, a, _) in zip(segments, segments[1:]))
    assert segments[-1][2:] == ((0, N) if entry == 0 else (N, N))
    assert [name for name, *_ in segments] == [name for name, _ in w.instances]
    summary = check_result(result)
    assert summary["steps"] == entry // 2  # a step ends at each take-off (an SS entry)


def test_a_stop_during_a_reset_is_a_result(monkeypatch, case3):
    """The take-off's reset stops the run before the next phase exists (here a failure in it)."""
    def broken(self, reset, phase, t, x):
        raise RuntimeError("reset broke")

    monkeypatch.setattr(olensek_walker.OlensekWalker, "_release", broken)
    result = olensek_walker.OlensekWalker("case3", *case3).run(steps=5)
    assert result.status == "error" and "reset broke" in result.reason
    check_result(result)


@pytest.mark.parametrize("calls, in_c", [(1, True), (2, True), (8, True), (40, False)])
def test_braun_stop_at_a_guard_evaluation_is_a_result(monkeypatch, tmp_path, calls, in_c):
    """braun7: a stop raised by the k-th guard evaluation in Python (the start, a later mode's start;
    without the C loop, an event location)."""
    from bipedsim.braun import walker as bw

    real, n = bw.BraunWalk.phase, [0]

    def phase(self, name):
        ph = real(self, name)
        guards = ph.guards

        def counted(x, t):
            n[0] += 1
            if n[0] == calls:
                raise Stop("fell", f"forced at guard evaluation {calls}, t={t:.4f}")
            return guards(x, t)

        ph.guards = counted
        return ph

    monkeypatch.setattr(bw.BraunWalk, "phase", phase)
    s, mp = settings_table("braun-nominal").resolve("braun-nominal", {})
    result = braun.run("braun-nominal", s, mp, duration=2.0, in_c=in_c)
    assert result.status == "fell" and f"guard evaluation {calls}" in result.reason
    output.write_json(tmp_path / "b.json", check_result(result))
    assert strict_json(tmp_path / "b.json")["status"] == "fell"
