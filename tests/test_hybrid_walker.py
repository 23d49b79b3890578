"""The generic walker and the walking declarations it runs (bipedsim/hybrid_walker.py, hybrid_system.py).

* a declaration whose names do not meet is refused at registration, naming the bad one;
* the generic walker on a tiny declared hybrid system with a known answer, no model library:
  the rimless wheel (McGeer 1990), its impact ratio and its steady speed on a slope in closed form;
* every registered model's walk follows its declaration, with one WalkResult shape whose
  accelerations and contact forces satisfy the equations of motion;
* two runs on one Model interleaved step by step give the results of two separate runs.
"""

from __future__ import annotations

import math
import threading
from dataclasses import replace
from types import MappingProxyType

import numpy as np
import pytest

from bipedsim import analysis
from bipedsim.cases import settings_table
from bipedsim.hybrid import Guard, Phase, Result, dopri5_step
from bipedsim.hybrid_system import DeclarationError, HybridSystem, PhaseSpec, Reset, check, declared
from bipedsim.hybrid_walker import HybridWalker, walk_status
from bipedsim.walkers import WalkerError, check_walking, walkers


# --- the declaration is checked --------------------------------------------------------------------
@pytest.fixture(scope="module")
def some_system():
    name = next(iter(walkers()))
    return name, declared(name)


def _with_phase(system, name, **changes):
    phases = dict(system.phases)
    phases[name] = replace(phases[name], **changes)
    return replace(system, phases=MappingProxyType(phases))


def _with_reset(system, name, **changes):
    resets = dict(system.resets)
    resets[name] = replace(resets[name], **changes)
    return replace(system, resets=MappingProxyType(resets))


def _check(model, system):
    from bipedsim.generated import model_entry

    entry = model_entry(model)
    return check(system, entry["points"], entry["constraint_sets"], entry.get("phases", {}))


def test_every_registered_walking_is_consistent():
    for model, walker in walkers().items():
        system = declared(model)
        assert system.initial in system.phases and system.resets and system.falls
        for spec in system.phases.values():  # every guard is a transition or a fall with a message
            assert all(g in spec.transitions or system.falls.get(g) for g in spec.guards)


def test_a_phase_naming_an_unknown_reset_is_refused_naming_it(some_system):
    model, system = some_system
    phase = next(iter(system.phases))
    guard = next(iter(system.phases[phase].transitions))
    bad = _with_phase(system, phase, transitions=MappingProxyType({guard: "no_such_reset"}))
    with pytest.raises(DeclarationError, match=rf"phase {phase!r}: guard {guard!r} names unknown reset 'no_such_reset'"):
        _check(model, bad)


def test_a_transition_on_an_unknown_guard_is_refused(some_system):
    model, system = some_system
    phase = next(iter(system.phases))
    spec = system.phases[phase]
    bad = _with_phase(system, phase, transitions=MappingProxyType(dict(spec.transitions) | {"no_such_guard": next(
        iter(spec.transitions.values()))}))
    with pytest.raises(DeclarationError, match=rf"phase {phase!r} has a transition on unknown guard 'no_such_guard'"):
        _check(model, bad)


def test_a_reset_to_an_unknown_phase_is_refused(some_system):
    model, system = some_system
    reset = next(iter(system.resets))
    with pytest.raises(DeclarationError, match=rf"reset {reset!r} leads to unknown phase 'nowhere'"):
        _check(model, _with_reset(system, reset, next="nowhere"))


def test_a_guard_without_a_transition_or_a_fall_message_is_refused(some_system):
    model, system = some_system
    falls = dict(system.falls)
    guard = next(iter(falls))
    del falls[guard]
    with pytest.raises(DeclarationError, match=rf"guard {guard!r} is neither a transition nor a fall"):
        _check(model, replace(system, falls=MappingProxyType(falls)))


def test_an_impact_on_an_unknown_point_is_refused():
    model, system = next((m, s) for m, s in ((m, declared(m)) for m in walkers())
                         if any(v.kind == "impact" for v in s.resets.values()))
    name = next(r for r, v in system.resets.items() if v.kind == "impact")
    with pytest.raises(DeclarationError, match=rf"reset {name!r} names unknown point 'elbow'"):
        _check(model, _with_reset(system, name, hold=("elbow",)))


def test_a_walker_class_without_the_hooks_its_walking_needs_is_refused():
    model, walker = next((m, w) for m, w in walkers().items()
                         if any(not p.family for p in declared(m).phases.values()))

    class Bare(HybridWalker):
        pass

    with pytest.raises(WalkerError, match="Bare lacks the hook\\(s\\) controller"):
        check_walking("bipedsim.fake", model, Bare)
    with pytest.raises(WalkerError, match="WALKER must be a bipedsim.hybrid_walker.HybridWalker subclass"):
        check_walking("bipedsim.fake", model, object)
    family = next(m for m in walkers() if any(p.family for p in declared(m).phases.values()))

    class NoContactLogic(HybridWalker):
        def controller(self, ph, t, x):
            return np.zeros(0)

    with pytest.raises(WalkerError, match="lacks the hook\\(s\\) apply_reset"):
        check_walking("bipedsim.fake", family, NoContactLogic)


# --- one status rule ----------------------------------------------------------------------------
def _res(status, reason="why", info=None):
    return Result(np.zeros(1), np.zeros((1, 2)), np.array(["a"]), [], status, reason, info or {})


def test_one_status_rule_for_every_walker():
    assert walk_status(_res("completed"), 10.0) == ("walking", "walked to t=10 s")
    for kept in ("walking", "fell", "max_steps", "interrupted"):
        assert walk_status(_res(kept), 1.0) == (kept, "why")
    # a non-finite state is a numerical failure, whatever the model (README: error)
    assert walk_status(_res("error", "non-finite state in phase 'a'", {"cause": "non_finite"}), 1.0) == \
        ("error", "non-finite state in phase 'a'")
    assert walk_status(_res("max_events"), 1.0) == ("error", "max_events: why")


# --- the rimless wheel: a declared hybrid system with a known answer ---------------------------------
M_HUB, I_HUB, L, ALPHA, GAMMA, G = 1.0, 0.1, 1.0, math.pi / 8, 0.08, 9.81
SPOKES = 8  # 2 alpha apart
J_PIVOT = I_HUB + M_HUB * L**2


def spoke(k: int) -> str:
    k %= SPOKES
    return f"{'left' if k % 2 == 0 else 'right'}_spoke{k}"


class WheelModel:
    """A hub of mass m and inertia I with massless spokes: q = (x, z, theta); spoke k at
    phi_k = theta - 2 alpha k from the downward normal of the ground, its foot at hub - L (sin, cos)."""

    name, n, m = "wheel", 3, 0
    coordinates, inputs = ("x", "z", "theta"), ()
    points = tuple(spoke(k) for k in range(SPOKES))
    constraint_sets = MappingProxyType({f"on_{k}": ((spoke(k), "x"), (spoke(k), "z")) for k in range(SPOKES)})
    params = MappingProxyType({"gravity": G})

    def workspace(self):
        return None

    def total_mass(self):
        return M_HUB

    def mass_matrix(self, q):
        return np.diag([M_HUB, M_HUB, I_HUB])

    @staticmethod
    def angle(name, q):
        return q[2] - 2 * ALPHA * int(name.split("spoke")[1])

    def point_position(self, name, q):
        phi = self.angle(name, q)
        return np.array([q[0] - L * math.sin(phi), q[1] - L * math.cos(phi)])

    def point_jacobian(self, name, q):
        phi = self.angle(name, q)
        return np.array([[1.0, 0.0, -L * math.cos(phi)], [0.0, 1.0, L * math.sin(phi)]])

    def point_jacobians(self, q):
        return {name: self.point_jacobian(name, q) for name in self.points}

    def point_velocity(self, name, q, qd):
        return self.point_jacobian(name, q) @ qd

    def energy(self, x):
        q, qd = x[:3], x[3:]
        # gravity along (sin gamma, -cos gamma): down the slope is +x
        return 0.5 * qd @ self.mass_matrix(q) @ qd + M_HUB * G * (math.cos(GAMMA) * q[1] - math.sin(GAMMA) * q[0])


class WheelPhase:
    """Standing on spoke k: the constrained dynamics in numpy, with CompiledPhase's methods."""

    params = outputs = force_outputs = ()
    c = np.zeros(0)

    def __init__(self, model: WheelModel, k: int):
        self.model, self.k, self.name = model, k, f"stand_{k}"
        self.guard_names = ("strike", "unloaded", "rolled_back")
        self.min_normal_force = math.inf

    def closed_loop(self, x, t):
        model, q, qd = self.model, x[:3], x[3:]
        phi = model.angle(spoke(self.k), q)
        J = model.point_jacobian(spoke(self.k), q)
        Jdqd = np.array([L * math.sin(phi), L * math.cos(phi)]) * qd[2] ** 2
        K = np.block([[model.mass_matrix(q), -J.T], [J, np.zeros((2, 2))]])
        force = M_HUB * G * np.array([math.sin(GAMMA), -math.cos(GAMMA), 0.0])
        sol = np.linalg.solve(K, np.concatenate([force, -Jdqd]))
        return {"xdot": np.concatenate([qd, sol[:3]]), "u": np.zeros(0), "lam": sol[3:], "y": np.zeros(0),
                "dy": np.zeros(0), "cond": 1.0}

    def closed_loop_samples(self, x, t):
        rows = [self.closed_loop(xi, ti) for xi, ti in zip(x, t)]
        return {k: np.array([r[k] for r in rows]).reshape(len(rows), -1) if k != "cond" else
                np.array([r[k] for r in rows]) for k in rows[0]}

    def guards(self, x, t):
        q = x[:3]
        lam = self.closed_loop(x, t)["lam"]
        self.min_normal_force = min(self.min_normal_force, lam[1])
        phi = self.model.angle(spoke(self.k), q)
        return np.array([self.model.point_position(spoke(self.k + 1), q)[1], lam[1], phi + ALPHA + 0.2])

    def monitors(self, x):
        q = x[:3]
        m = {"x_hub": q[0], "x_st": self.model.point_position(spoke(self.k), q)[0],
             "x_sw": self.model.point_position(spoke(self.k + 1), q)[0]}
        return m, {}

    def violated(self, x, t):
        return [g for g, v in zip(self.guard_names, self.guards(x, t)) if v < 0 and g != "strike"]

    def set_controller(self, c):
        pass

    def hand_over(self, c, *args):
        return c

    def reset_watch(self):
        self.min_normal_force = math.inf

    def engine_phase(self, in_c=True):
        return Phase(self.name, dopri5_step(lambda t, x: self.closed_loop(x, t)["xdot"]), self.guards,
                     tuple(Guard(g) for g in self.guard_names))


def wheel_walking() -> HybridSystem:
    phases = {f"stand_{k}": PhaseSpec(f"stand_{k}", f"on_{k}", ("strike", "unloaded", "rolled_back"),
                                      MappingProxyType({"strike": f"strike_{(k + 1) % SPOKES}"}),
                                      stance="left" if k % 2 == 0 else "right", starts_step=True)
              for k in range(SPOKES)}
    resets = {f"strike_{j}": Reset(f"strike_{j}", "impact", hold=(spoke(j),), next=f"stand_{j}", strike=spoke(j),
                                   lifts=(spoke(j - 1),), ends_step=True) for j in range(SPOKES)}
    system = HybridSystem("wheel", "stand_0", MappingProxyType(phases), MappingProxyType(resets),
                          MappingProxyType({"unloaded": "the stance spoke's normal force reached zero",
                                            "rolled_back": "the wheel rolled back"}), watch="unloaded",
                          measures=MappingProxyType({"position": "x_hub", "stance": "x_st", "swing": "x_sw",
                                                     "coordinate": "x"}))
    return check(system, WheelModel.points, WheelModel.constraint_sets)


class WheelWalker(HybridWalker):
    def __init__(self, omega0: float):
        super().__init__("wheel", {"rtol": 1e-11, "atol": 1e-12, "handover": "none"}, WheelModel(), wheel_walking())
        phi = -ALPHA  # spoke 0 on the ground ahead of the hub, its foot at the origin
        q = np.array([L * math.sin(phi), L * math.cos(phi), phi])
        self.x0 = np.concatenate([q, L * omega0 * np.array([math.cos(phi), -math.sin(phi)]), [omega0]])

    def make_phase(self, name):
        return WheelPhase(self.model, int(name.split("_")[1]))

    def controller(self, ph, t, x):
        return np.zeros(0)


def test_the_rimless_wheel_walks_to_its_closed_form_speed():
    """Each impact keeps the angular momentum about the new foot: omega+ / omega- = (m L^2 cos 2a + I) /
    (m L^2 + I); each step gains 2 m g L sin a sin gamma of energy, so omega-^2 tends to
    4 m g L sin a sin gamma / (J (1 - eta^2)) (McGeer 1990)."""
    w = WheelWalker(omega0=1.5)
    r = w.run(steps=40, in_c=False)
    assert r.status == "walking" and len(r.steps) == 40 and r.reason == "40 steps"
    eta = (M_HUB * L**2 * math.cos(2 * ALPHA) + I_HUB) / J_PIVOT
    ratios = [ev.x_plus[5] / ev.x_minus[5] for ev in r.events if ev.next_phase is not None]  # not the last: it stops
    assert len(ratios) == 39
    assert max(abs(q - eta) for q in ratios) < 1e-10  # measured 2.5e-12: the drift of the stance foot off rest
    omega_star = math.sqrt(4 * M_HUB * G * L * math.sin(ALPHA) * math.sin(GAMMA) / (J_PIVOT * (1 - eta**2)))
    assert abs(r.events[-1].x_minus[5] - omega_star) < 1e-7 * omega_star
    # the declaration's next phases, in order; the impulse pushes and the old spoke lifts off
    assert [ev.next_phase for ev in r.events[:-1]] == [f"stand_{(k + 1) % SPOKES}" for k in range(39)]
    assert all(i["striking_impulse"][1] > 0 and min(i["takeoff_velocity"].values()) > 0 for i in w.impacts)
    # between impacts the energy is kept; at each the loss is what eq. (6) says
    for (start, name), end in zip(r.entries, [e for e, _ in r.entries[1:]] + [len(r.t)]):
        e = [WheelModel().energy(x) for x in r.x[start:end - 1 if end < len(r.t) else end]]
        assert max(e) - min(e) < 1e-8
    loss = [0.5 * J_PIVOT * ev.x_minus[5] ** 2 * (1 - eta**2) for ev in r.events[:-1]]
    assert np.allclose([i["energy_loss"] for i in w.impacts][:-1], loss, rtol=1e-10)
    # steps: the spokes 2 L sin(alpha) apart, the speed the hub's advance over the step's time
    assert all(abs(s.step_length - 2 * L * math.sin(ALPHA)) < 1e-9 for s in r.steps)
    s = r.steps[-1]
    i0, i1 = np.searchsorted(r.t, s.t_start), np.searchsorted(r.t, s.t_end)  # the first samples at those times
    assert s.speed == pytest.approx((r.x[i1, 0] - r.x[i0, 0]) / (s.t_end - s.t_start), rel=1e-12)
    # one WalkResult shape: the normal force of each spoke while it stands, per foot in `forces`
    assert r.accelerations.shape == (len(r.t), 3) and set(r.contact_forces) == set(WheelModel.points)
    np.testing.assert_array_equal(r.forces[:, 1], sum(f[:, 1] for p, f in r.contact_forces.items()
                                                      if p.startswith("left")))
    assert (r.extra["in_contact"].sum(axis=1) == 1).all()
    assert all(s.min_normal_force > 0 for s in r.steps)


def test_the_rimless_wheel_falls_with_its_declared_message():
    """Too slow to pass over the top: it rolls back, the declared fall with its message."""
    r = WheelWalker(omega0=0.3).run(steps=5, in_c=False)
    assert r.status == "fell" and r.reason.startswith("t = ") and r.reason.endswith("step 1 (stand_0): the wheel "
                                                                                    "rolled back")
    assert r.events[-1].name == "rolled_back" and r.events[-1].info == {"guard": "rolled_back"}
    assert r.steps == [] and len(r.t) == len(r.torques) == len(r.accelerations) and r.simulated_time > 0


# --- every model's walk follows its declaration -----------------------------------------------------
@pytest.fixture(scope="module", params=sorted(walkers()))
def walk(request):
    w = walkers()[request.param]
    case = next(iter(w.CASES))
    settings, params = settings_table(case).resolve(case, {})
    return request.param, w.run(case, settings, params, steps=4, duration=None)


def test_every_event_is_a_declared_transition_or_a_declared_fall(walk):
    model, r = walk
    system = declared(model)
    family = next((name for name, p in system.phases.items() if p.family), None)
    for ev in r.events:
        declared_phase = family or ev.phase
        reset = system.transition(declared_phase, ev.name)
        if reset is None:  # a fall: the last event, its declared message in the reason
            assert ev is r.events[-1] and ev.next_phase is None and system.fall_message(ev.name) in r.reason
        elif ev.next_phase is not None and reset.next is not None:
            assert ev.next_phase == reset.next
    assert analysis.summary(r)["status"] == r.status


def test_one_walk_result_shape_and_the_equations_of_motion(walk):
    """Accelerations and contact forces at every sample, for every walker: M q_dd + C q_dot + G - B u =
    sum J_p^T f_p over the contact points (the generated model's terms, evaluated here) in the rows the
    torques do not act on (the whole body's momentum balance; joint constraints such as a knee stop act
    in the others)."""
    model_name, r = walk
    from bipedsim import load_model

    model = load_model(model_name, **{k: v for k, v in r.params.items()})
    N = len(r.t)
    assert r.accelerations.shape == (N, model.n) and r.torques.shape == (N, model.m)
    assert r.contact_forces and all(f.shape == (N, 2) for f in r.contact_forces.values())
    worst = 0.0
    for i in range(0, N, max(1, N // 60)):
        q, qd = r.q[i], r.qd[i]
        B = model.input_matrix(q)
        free = np.all(B == 0, axis=1)
        assert free.sum() >= 2  # the base's translation at least
        lhs = model.mass_matrix(q) @ r.accelerations[i] + model.bias_forces(q, qd) - B @ r.torques[i]
        rhs = sum(model.point_jacobian(p, q).T @ f[i] for p, f in r.contact_forces.items())
        worst = max(worst, np.abs(lhs - rhs)[free].max() / max(1.0, np.abs(lhs).max()))
    assert worst < 1e-8, worst


# --- the per-run workspace: two runs on one Model interleaved step by step -----------------------------
def _interleaved(run_a, run_b):
    """Run a in this thread and b in another, alternating one recorded sample each (ctypes releases the
    GIL in the compiled calls, but only one run moves at a time): (result a, result b)."""
    go = {"a": threading.Semaphore(0), "b": threading.Semaphore(0)}
    done = {"a": False, "b": False}
    out = {}

    def turn(me, other):
        def on_sample(phase, t, x):
            if not done[other]:
                go[other].release()
                go[me].acquire()
        return on_sample

    def second():
        go["b"].acquire()
        try:
            out["b"] = run_b(turn("b", "a"))
        finally:
            done["b"] = True
            go["a"].release()

    thread = threading.Thread(target=second)
    thread.start()
    try:
        out["a"] = run_a(turn("a", "b"))
    finally:
        done["a"] = True
        go["b"].release()
        thread.join()
    return out["a"], out["b"]


@pytest.mark.parametrize("in_c", [False, True])
def test_two_runs_on_one_model_interleaved_step_by_step_give_the_separate_results(in_c):
    """case3 and case5 (other controller vectors, references, speeds) on one Model, their steps
    alternating: each gives exactly what it gives alone (in Python every accepted step alternates; in C
    every chunk of steps between two recorded samples)."""
    from bipedsim import load_model
    from bipedsim.olensek.walker import OlensekWalker

    model = load_model("olensek8")
    cases = [(c, *settings_table(c).resolve(c, {})) for c in ("case3", "case5")]
    alone = [OlensekWalker(c, s, p, model=model).run(steps=3, in_c=in_c) for c, s, p in cases]
    runs = [lambda on_sample, c=c, s=s, p=p: OlensekWalker(c, s, p, model=model).run(steps=3, in_c=in_c,
                                                                                       on_sample=on_sample)
            for c, s, p in cases]
    together = _interleaved(*runs)
    for a, b in zip(together, alone):
        assert a.status == b.status == "walking"
        np.testing.assert_array_equal(a.t, b.t)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.torques, b.torques)
        np.testing.assert_array_equal(a.forces, b.forces)
    assert not np.array_equal(together[0].x[-1], together[1].x[-1])  # two different walks
