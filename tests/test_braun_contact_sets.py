"""braun7's contact-set choices (bipedsim/braun/system.py) against brute force.

The impact set and the active set are chosen by enumeration with tie-breaks (docs/modelling.md):
here every subset of the candidates is tried again with an independent projection (numpy's
pseudoinverse on every row of the set, redundant ones included, instead of the Cholesky factors
on the independent rows) or the compiled dynamics called directly, on hand-made states where
several items touch, and the choice is checked against what it exists for: the largest impact
set without a pulling impulse or a left-out item approaching; the active set closest to the
current one whose forces push and whose left-out items do not sink; the least violation, counted,
when no set has none."""

import itertools

import numpy as np
import pytest

import bipedsim
from bipedsim.braun import CASES, SETTINGS
from bipedsim.braun.system import ITEM_ROW, ITEM_ROWS, ITEMS, BraunSystem, independent_rows, row_mask
from bipedsim.braun.walker import initial_state
from bipedsim.settings import SettingsTable

MODEL = bipedsim.load_model("braun7")
# the items made to touch (zero gap): single and double support, heel and toe strikes, knees at their stops
TOUCH_SETS = [("right_toe", "right_heel", "left_heel"), ("right_toe", "left_heel"), ("right_toe", "left_toe", "left_heel"),
              ("right_toe", "right_heel", "left_toe", "left_heel"), ("right_toe", "right_heel", "left_heel", "right_knee"),
              ("right_toe", "left_heel", "right_knee", "left_knee"), ("right_toe", "right_heel", "right_knee", "left_knee")]
TOL = 1e-12  # impact(): a violation at or below this is none (N s, m/s)
TOL_SET = 1e-9  # active_set(): the same (N, N m, 10 kg m/s^2)


def system(**over) -> BraunSystem:
    s, _ = SettingsTable(SETTINGS, CASES, MODEL.parameter_info).resolve("braun-nominal", over)
    return BraunSystem(MODEL, s)


Q0 = initial_state(system(), system().s)[1]  # the nominal start: right foot flat, left foot 14 mm up


def touching_state(sys_, items, rng, sigma=0.05):
    """A configuration near the nominal start with exactly `items` at zero gap (Newton on their
    gaps) and every other item at least 1 mm (1 mrad) away."""
    rows = [ITEM_ROW[k] for k in items]
    while True:
        q = Q0 + rng.normal(0, sigma, MODEL.n)
        for _ in range(30):
            gap, _, A = sys_.rows(q, np.zeros(MODEL.n))
            if np.abs(gap[rows]).max() < 1e-14:
                break
            q = q - np.linalg.lstsq(A[rows], gap[rows], rcond=None)[0]
        gap, _, A = sys_.rows(q, np.zeros(MODEL.n))
        held = independent_rows(items)  # away from singular sets (both feet flat, knees locked: a closed loop)
        if (np.abs(gap[rows]).max() < 1e-13 and min((gap[ITEM_ROW[k]] for k in ITEMS if k not in items), default=1) > 1e-3
                and np.linalg.svd(A[held], compute_uv=False)[-1] > 0.05):
            return q


def projection(q, qd, items):
    """Plastic impact onto every row of `items` (eq. 6) with the pseudoinverse: (qd+, impulse per row)."""
    _, _, A = system().rows(q, qd)
    rows = [r for k in items for r in ITEM_ROWS[k]]
    if not rows:
        return qd.copy(), {}
    J, Minv = A[rows], np.linalg.inv(MODEL.mass_matrix(q))
    F = -np.linalg.pinv(J @ Minv @ J.T, rcond=1e-10) @ (J @ qd)
    return qd + Minv @ J.T @ F, dict(zip(rows, F))


def impact_violation(q, qd, subset, cand, locked):
    """Pulling impulses on the set's items (N s, locked items exempt) plus the approach rates of
    the candidates left out (m/s)."""
    _, _, A = system().rows(q, qd)
    qd_plus, F = projection(q, qd, subset)
    pull = sum(max(0.0, -F[ITEM_ROW[k]]) for k in subset if k not in locked)
    rates = A @ qd_plus
    return pull + sum(max(0.0, -rates[ITEM_ROW[k]]) for k in cand if k not in subset), qd_plus, F


def impact_cases(n, seed):
    """(q, qd, items before, new items, locked): an item of the touching set just struck (it
    approaches), some of the others active before, at random velocities (every other case
    slow, so that violations below 1 N s occur)."""
    rng, sys_ = np.random.default_rng(seed), system()
    out = []
    while len(out) < n:
        touch = TOUCH_SETS[len(out) % len(TOUCH_SETS)]
        q = touching_state(sys_, touch, rng)
        qd = rng.normal(0, 0.5 if len(out) % 2 else 0.01, MODEL.n)
        _, rate, _ = sys_.rows(q, qd)
        approaching = [k for k in touch if rate[ITEM_ROW[k]] < 0]
        if not approaching:
            continue
        new = (approaching[rng.integers(len(approaching))],)
        before = tuple(k for k in touch if k not in new and rng.random() < 0.6)
        knees = [k for k in touch if "knee" in k]
        locked = tuple(k for k in knees if rng.random() < 0.5)
        out.append((q, qd, before, new, locked))
    return out


@pytest.mark.parametrize("reading", ["physical", "physical_locked", "feasible"])
def test_impact_set_is_the_largest_without_pulling_impulse_or_approach(reading):
    """The physical readings' impact set, against every subset tried again: it holds the struck
    items and the locked ones; with a set of no violation it has none and no such set is larger,
    else it has the least violation of all and the event is counted; its velocity and impulses
    are the projection onto it.  Under the feasible reading with knee_latch=0 a locked knee is
    unilateral too (no exemption from a pulling impulse)."""
    sys_ = system(contact_release=reading, **({"knee_latch": "0"} if reading == "feasible" else {}))
    consistent = fallback = 0
    for q, qd, before, new, locked in impact_cases(40, seed=31):
        lock = () if reading == "feasible" else locked
        touch = sys_.touching(q, qd)[0]
        cand = [k for k in ITEMS if k in set(touch) | set(before) | set(new)]
        allowed = [s for n in range(1, len(cand) + 1) for s in itertools.combinations(cand, n)
                   if set(new) <= set(s) and set(lock) <= set(s)]
        viol = {frozenset(s): impact_violation(q, qd, s, cand, lock)[0] for s in allowed}
        events = sys_.inconsistent_events
        qd_plus, chosen, info = sys_.impact(q, qd, before, new, locked)
        assert set(new) | set(lock) <= chosen <= set(cand)
        v, want_qd, F = impact_violation(q, qd, chosen, cand, lock)
        assert v == pytest.approx(viol[chosen], abs=1e-12) and info["impact_violation"] == pytest.approx(v, abs=1e-10)
        np.testing.assert_allclose(qd_plus, want_qd, atol=1e-9 * max(1, np.abs(qd).max()))
        for k in chosen:  # the unilateral impulses are unique (a flat foot's x split is not)
            assert info["impulses"][f"{k}_z" if "knee" not in k else k] == pytest.approx(F[ITEM_ROW[k]], abs=1e-9)
        best = min(viol.values())
        if best <= TOL:
            consistent += 1
            assert v <= TOL and len(chosen) == max(len(s) for s, w in viol.items() if w <= TOL)
            assert sys_.inconsistent_events == events
        else:
            fallback += 1
            assert v == pytest.approx(best, rel=1e-9)
            assert len(chosen) == max(len(s) for s, w in viol.items() if w <= best + 1e-12)
            assert sys_.inconsistent_events == events + (best > 1e-9)
    assert consistent >= 10 and fallback >= 3, (consistent, fallback)  # both branches are exercised


def test_desired_reading_impact_keeps_every_active_item_and_every_approaching_one():
    """Under the desired reading nothing releases at an impact: the set is the items before, the
    struck ones and every touching item that approaches, the projection onto all of them."""
    sys_ = system(contact_release="desired")
    for q, qd, before, new, locked in impact_cases(14, seed=32):
        touch, _, vel = sys_.touching(q, qd)
        qd_plus, chosen, info = sys_.impact(q, qd, before, new, locked)
        assert chosen == set(before) | set(new) | {k for k in touch if vel[k] < 0}
        np.testing.assert_allclose(qd_plus, projection(q, qd, chosen)[0], atol=1e-9 * max(1, np.abs(qd).max()))
        assert info["impact_violation"] == 0.0 and sys_.inconsistent_events == 0


def resting_cases(n, seed):
    """(q, qd, current set): the touching items at rest on their constraints (the velocity
    projected onto them), a random current set among them."""
    rng, sys_ = np.random.default_rng(seed), system()
    out = []
    for i in range(n):
        touch = TOUCH_SETS[i % len(TOUCH_SETS)]
        q = touching_state(sys_, touch, rng)
        qd = projection(q, rng.normal(0, 0.5, MODEL.n), touch)[0]
        out.append((q, qd, frozenset(k for k in touch if rng.random() < 0.6)))
    return out


def states_for(sub):
    """Leg states a set implies (a leg with its foot down is in stance, state 1; else swing, 3)."""
    return tuple(1 if {f"{side}_toe", f"{side}_heel"} & sub else 3 for side in ("right", "left"))


def set_violation(sys_, q, qd, sub, resting):
    """Forces below the release threshold on the set's items (locked ones exempt) plus 10 kg times
    the sinking accelerations of the resting items left out, from the compiled dynamics called
    directly (the feasible reading: its QP's motion)."""
    states = states_for(sub)
    c = sys_.control_vector(states, 0.0)
    out = [o[:, 0].copy() for o in MODEL.functions["gauss_dynamics"](q, qd, MODEL.p, c, row_mask(sub))[:7]]
    lam_real, lam_d, acc_real, acc_d = out[2], out[4], out[5], out[6]
    if sys_.reading == "feasible":
        f = sys_.feasible_motion(q, qd, MODEL.p, c, sub, watch=set(resting) - sub)
        lam_real, acc_real = f["lam"], f["row_acc"]
    desired = sys_.reading in ("desired", "feasible")
    lam = lam_d if desired else lam_real
    acc = acc_d if desired and sys_.s["inactive_check"] == "desired" else acc_real
    lock = sys_.locked(states)
    return (sum(max(0.0, sys_.threshold[k] - lam[ITEM_ROW[k]]) for k in sub if k not in lock)
            + sum(10.0 * max(0.0, -acc[ITEM_ROW[k]]) for k in resting if k not in sub))


@pytest.mark.parametrize("over", [{"contact_release": "physical"}, {"contact_release": "physical_locked"},
                                  {"contact_release": "desired"}, {"contact_release": "desired", "inactive_check": "desired"},
                                  {"contact_release": "feasible"}, {"contact_release": "physical", "release_force_heel": 40.0}],
                         ids=["physical", "physical_locked", "desired", "desired-inactive_check=desired", "feasible",
                              "physical-heel_threshold"])
def test_active_set_is_the_closest_consistent_set_or_the_least_violation(over):
    """The active set, against every subset of the resting items tried again: the locked items
    are in; with a consistent set (violation 0) it is consistent and no consistent set changes
    fewer items of the current one (then, no larger one does as many); without, its violation is
    the least and the event is counted.  inactive_check=desired judges the left-out items by the
    Q_d-driven motion, a release threshold makes a force below it a violation."""
    sys_ = system(**over)
    consistent = fallback = 0
    for q, qd, current in resting_cases(14, seed=33):
        resting = [k for k in ITEMS if k in sys_.resting(q, qd) or k in current]
        allowed = [frozenset(s) for n in range(len(resting) + 1) for s in itertools.combinations(resting, n)
                   if sys_.locked(states_for(frozenset(s))) & set(resting) <= set(s)]
        viol = {s: set_violation(sys_, q, qd, s, resting) for s in allowed}
        key = lambda s: (len(s ^ current), -len(s))
        events = sys_.inconsistent_events
        chosen, v = sys_.active_set(q, qd, current, states_for, lambda sub: sys_.control_vector(states_for(sub), 0.0))
        assert chosen in viol and v == pytest.approx(viol[chosen], abs=1e-7)
        best = min(viol.values())
        if best <= TOL_SET:
            consistent += 1
            assert v <= TOL_SET and sys_.inconsistent_events == events
            assert key(chosen) == min(key(s) for s, w in viol.items() if w <= TOL_SET)
        else:
            fallback += 1
            assert v == pytest.approx(best, rel=1e-6) and sys_.inconsistent_events == events + 1
    # both branches are exercised (the feasible reading's QP keeps these sets consistent: no fallback)
    assert consistent >= 4 and fallback >= (over["contact_release"] != "feasible"), (consistent, fallback)


def test_a_released_item_is_not_taken_back_at_once():
    """With a release threshold, an item just released stays out of the new set while any set
    without it is allowed (it returns through its gap guard), here where the set chosen without
    the release holds it; without a threshold the argument is ignored."""
    rng, touch = np.random.default_rng(34), ("right_toe", "left_heel", "right_knee", "left_knee")
    for _ in range(20):  # a state where the heel would be taken (measured: the first)
        q = touching_state(system(), touch, rng)
        qd = projection(q, np.zeros(MODEL.n), touch)[0]
        sys_ = system(contact_release="desired", release_force_heel=1e-3)
        control = lambda sub: sys_.control_vector(states_for(sub), 0.0)
        free, _ = sys_.active_set(q, qd, frozenset(touch), states_for, control)
        if "left_heel" in free:
            break
    assert "left_heel" in free
    chosen, _ = sys_.active_set(q, qd, frozenset(touch), states_for, control, released=("left_heel",))
    assert "left_heel" not in chosen
    plain = system(contact_release="desired")
    control = lambda sub: plain.control_vector(states_for(sub), 0.0)
    assert (plain.active_set(q, qd, frozenset(touch), states_for, control, released=("left_heel",))
            == plain.active_set(q, qd, frozenset(touch), states_for, control))


def test_touching_is_within_the_gap_tolerance_inclusive():
    """An item counts as touching at a gap of exactly gap_tol, not just beyond it."""
    sys_ = system()
    gap = sys_.rows(Q0, np.zeros(MODEL.n))[0][ITEM_ROW["left_toe"]]  # 14 mm up at the nominal start
    sys_.gap_tol = float(gap)
    assert "left_toe" in sys_.touching(Q0, np.zeros(MODEL.n))[0]
    sys_.gap_tol = float(np.nextafter(gap, 0))
    assert "left_toe" not in sys_.touching(Q0, np.zeros(MODEL.n))[0]


def test_resting_is_within_the_rate_tolerance_inclusive():
    """An item at zero gap rests at a rate of exactly 1e-6 (m/s, rad/s), not beyond."""
    sys_ = system()
    for rate, rests in ((1e-6, True), (-1e-6, True), (np.nextafter(1e-6, 1), False)):
        sys_.touching = lambda q, qd: (["right_toe"], {"right_toe": 0.0}, {"right_toe": rate})
        assert (sys_.resting(Q0, np.zeros(MODEL.n)) == ["right_toe"]) is rests


def test_feasible_torques_keep_watched_items_from_sinking():
    """Under the feasible reading an inactive item resting on its constraint (watched) gets no
    sinking gap acceleration from the torques, also where eq. (7)'s would sink it (then the
    bound binds); the active items' forces push.  Measured on the resting states: eq. (7)
    sinks a watched item in most of them."""
    sys_ = system(contact_release="feasible")
    sank = 0
    for q, qd, current in resting_cases(14, seed=35):
        touch = sys_.touching(q, qd)[0]
        for sub in (current, frozenset(touch[:1])):
            watch = set(touch) - sub
            c = sys_.control_vector(states_for(sub), 0.0)
            f = sys_.feasible_motion(q, qd, MODEL.p, c, sub, watch=watch)
            eq7 = MODEL.functions["gauss_dynamics"](q, qd, MODEL.p, c, row_mask(sub))[5][:, 0]
            if not f["qp"].exact:
                continue
            scale = max(1.0, np.abs(eq7).max())
            for k in watch:
                assert f["row_acc"][ITEM_ROW[k]] >= -1e-8 * scale, k
            for k in sub:
                assert f["lam"][ITEM_ROW[k]] >= -1e-7 * max(1.0, np.abs(f["lam"]).max()), k
            sank += any(eq7[ITEM_ROW[k]] < -1e-3 for k in watch)
    assert sank >= 3


def test_infeasible_qps_are_counted_with_their_worst_violation(monkeypatch):
    """The feasible reading counts the QPs that admit no torque and keeps the worst violation
    (reported as qp_infeasible_calls, qp_worst_violation); an exact QP is not counted.  (On
    these states every QP is exact, also with a friction cone of 0.01, so the solver's verdict
    is scripted: inexact with violations 0.3 and 0.1 among exact ones.)"""
    from types import SimpleNamespace

    import bipedsim.braun.system as system_module

    verdicts = iter([(True, 0.0), (False, 0.3), (True, 0.0), (False, 0.1), (True, 0.0)])
    real = system_module.solve_qp

    def scripted(*a, **k):
        res, (exact, violation) = real(*a, **k), next(verdicts)
        return SimpleNamespace(u=res.u, active=res.active, multipliers=res.multipliers, exact=exact,
                               violation=violation)

    monkeypatch.setattr(system_module, "solve_qp", scripted)
    sys_ = system(contact_release="feasible")
    for q, qd, current in resting_cases(5, seed=36):
        c = sys_.control_vector(states_for(current), 0.0)
        sys_.feasible_motion(q, qd, MODEL.p, c, current)
    assert sys_.qp_infeasible_calls == 2 and sys_.qp_worst_violation == 0.3


def test_active_set_enumeration_on_scripted_forces(monkeypatch):
    """The enumeration itself, on forces scripted per set (every set violates a little, by
    less than 1 N, or one set, not the first tried, violates nothing): the least violation is
    found and counted, or the consistent set, and the violation returned is the set's."""
    sys_ = system(contact_release="physical")
    touch = ["right_toe", "right_heel", "left_heel"]
    monkeypatch.setattr(sys_, "touching", lambda q, qd: (touch, {k: 0.0 for k in touch}, {k: 0.0 for k in ITEMS}))
    rng = np.random.default_rng(37)
    subsets = [frozenset(s) for n in range(4) for s in itertools.combinations(touch, n)]
    script = {s: (rng.uniform(-0.3, -0.01, 10), rng.uniform(-0.03, -0.001, 10)) for s in subsets}

    def dynamics(q, qd, c, items, watch=(), feasible=None):
        lam, acc = script[frozenset(items)]
        return {"lam": lam, "lam_d": lam, "row_acc": acc, "row_acc_d": acc}

    monkeypatch.setattr(sys_, "dynamics", dynamics)
    viol = {s: sum(-script[s][0][ITEM_ROW[k]] for k in s) + sum(-10 * script[s][1][ITEM_ROW[k]]
                                                                  for k in touch if k not in s) for s in subsets}
    current = frozenset(touch[:2])
    args = (Q0, np.zeros(MODEL.n), current, lambda sub: (3, 3), lambda sub: None)
    chosen, v = sys_.active_set(*args)
    best = min(viol, key=viol.get)
    assert max(viol.values()) < 1.0 and sorted(viol.values())[1] - viol[best] > 1e-6
    assert chosen == best and v == pytest.approx(viol[best], rel=1e-12) and sys_.inconsistent_events == 1
    consistent = frozenset(touch[1:])  # two changes from the current set: tried after closer ones
    script[consistent] = (np.full(10, 5.0), np.full(10, 0.0))
    chosen, v = sys_.active_set(*args)
    assert chosen == consistent and v == 0.0 and sys_.inconsistent_events == 1
