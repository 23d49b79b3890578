"""braun7 results: torques, forces, steps, cost of transport, pulling-force share.

Mechanical cost of transport c_mt = W+ / (m g d): W+ = sum over the six joints of the
positive work, the integral of max(u_i omega_i, 0) dt (omega_i the joint angle rate,
child minus parent), d the forward distance of the upper body's mass centre.  Negative
work is taken as free (passive damping): the usual convention for actuated walkers
(Collins et al. 2005, the paper's [11]).  The sum of |u_i omega_i| is reported beside it.
"""

from __future__ import annotations

import numpy as np

from ..walking import StepRecord, WalkResult
from .system import ITEM_ROW, ITEMS, SIDES, row_mask


def sample_outputs(walk, res):
    """u, lambda (real) and lambda_d at every sample, with the active item masks."""
    n = walk.n
    N = len(res.t)
    u = np.zeros((N, 6))
    lam = np.zeros((N, 10))
    lam_d = np.zeros((N, 10))
    active = np.zeros((N, len(ITEMS)), dtype=bool)
    f = walk.model.functions["gauss_dynamics"]
    cache = {}
    for i in range(N):
        name = res.phase[i]
        if name not in cache:
            mode = walk.modes[name]
            cache[name] = (walk.control_vector(mode), row_mask(mode.items),
                           np.array([k in mode.items for k in ITEMS]))
        c, m, act = cache[name]
        out = f(res.x[i, :n], res.x[i, n:], walk.model.p, c, m)
        u[i], lam[i], lam_d[i] = out[1][:, 0], out[2][:, 0], out[4][:, 0]
        active[i] = act
    return u, lam, lam_d, active


def _dt_weights(t):
    """Trapezoid weights of the samples (zero across an event's repeated time)."""
    w = np.zeros_like(t)
    dt = np.diff(t)
    w[:-1] += dt / 2
    w[1:] += dt / 2
    return w


def summarize(walk, case, res, status, reason, wall, setup, q_printed, q0, eq_items, on_step, paper_speed):
    n = walk.n
    model = walk.model
    t, x = res.t, res.x
    u, lam, lam_d, active = sample_outputs(walk, res)
    forces = np.column_stack([lam[:, 4] + lam[:, 6], lam[:, 5] + lam[:, 7], lam[:, 0] + lam[:, 2],
                              lam[:, 1] + lam[:, 3]])
    w = _dt_weights(t)
    # pulling share: contact time in which a real normal force or knee-stop moment pulls
    uni = np.array([lam[:, ITEM_ROW[k]] for k in ITEMS]).T
    in_contact = active.any(axis=1)
    pulls = (active & (uni < -1e-6)).any(axis=1)
    contact_time = float(w[in_contact].sum())
    share = float(w[pulls].sum() / contact_time) if contact_time > 0 else 0.0
    normal = active[:, :4] & (uni[:, :4] < 0)
    knee = active[:, 4:] & (uni[:, 4:] < 0)
    worst_normal = float(uni[:, :4][active[:, :4]].min()) if active[:, :4].any() else 0.0
    worst_knee = float(uni[:, 4:][active[:, 4:]].min()) if active[:, 4:].any() else 0.0
    # energy
    B = model.input_matrix(x[0, :n])
    omega = x[:, n:] @ B
    power = u * omega
    w_pos = float((np.maximum(power, 0).sum(axis=1) * w).sum())
    w_abs = float((np.abs(power).sum(axis=1) * w).sum())
    distance = float(x[-1, 0] - x[0, 0])
    weight = model.total_mass() * float(model.params["gravity"])
    T = float(t[-1] - t[0])
    mean_speed = distance / T if T > 0 else 0.0
    cot = w_pos / (weight * distance) if distance > 0 else float("inf")
    cot_abs = w_abs / (weight * distance) if distance > 0 else float("inf")
    steps = step_records(walk, res, lam, active)
    for s in steps:
        if on_step is not None:
            on_step(s)
    theta = x[:, 2] + walk.alpha  # upper-body angle to the inertial horizontal
    extra = {
        "contact_release": walk.settings["contact_release"],
        "pulling_force_share": share,
        "pulling_normal_share": float(w[normal.any(axis=1)].sum() / contact_time) if contact_time else 0.0,
        "pulling_knee_share": float(w[knee.any(axis=1)].sum() / contact_time) if contact_time else 0.0,
        "worst_pulling_force": min(worst_normal, 0.0),
        "worst_pulling_knee_moment": min(worst_knee, 0.0),
        "mean_speed": mean_speed,
        "paper_mean_speed": paper_speed,
        "speed_error_vs_paper": (mean_speed / paper_speed - 1.0) if paper_speed else None,
        "cost_of_transport": cot,
        "cost_of_transport_abs": cot_abs,
        "positive_work_J": w_pos,
        "distance_m": distance,
        "initial_state_printed": q_printed.tolist(),
        "initial_state": q0.tolist(),
        "initial_state_correction": (q0 - q_printed).tolist(),
        "initial_constraints": list(eq_items),
        "inconsistent_contact_events": walk.system.inconsistent_events,
        "n_modes": len(walk.modes),
        "n_events": len(res.events),
        "transitions": walk.transitions,
        "upper_body_angle_deg": theta_stats(t, theta, steps),
        "engine_stats": res.stats,
        "cadence_steps_per_min": (60.0 * (len(steps) - 1) / (steps[-1].t_end - steps[1].t_start)
                                  if len(steps) > 2 else None),
    }
    # what bipedsim.analysis reads for every walker
    extra["in_contact"] = np.column_stack([active[:, 2] | active[:, 3], active[:, 0] | active[:, 1]])
    extra["reference_x"] = x[:, 0]
    extra["weight"] = weight
    extra["strikes"] = _strikes(walk, res, steps)
    extra["summary"] = {k: extra[k] for k in (
        "contact_release", "pulling_force_share", "worst_pulling_force", "worst_pulling_knee_moment",
        "cost_of_transport", "cost_of_transport_abs", "paper_mean_speed", "speed_error_vs_paper",
        "initial_state_correction", "inconsistent_contact_events")}
    return WalkResult(
        model="braun7", case=case, status=status, reason=reason, coordinates=model.coordinates,
        inputs=model.inputs, t=t, x=x, phase=res.phase, torques=u, forces=forces, events=res.events,
        steps=steps, settings=dict(walk.settings), params=dict(walk.params), wall_time=wall, setup_time=setup,
        extra=extra | {"lambda": lam, "lambda_desired": lam_d, "active": active},
    )


def _strikes(walk, res, steps) -> list[dict]:
    """The translation-invariant state (x relative to the striking heel) at each heel strike."""
    n = walk.n
    out = []
    for prev, rec in zip(steps, steps[1:]):
        i = int(np.searchsorted(res.t, rec.t_start, side="right") - 1)
        state = res.x[i].copy()
        state[0] -= walk.model.point_position(f"{rec.leg}_heel", res.x[i, :n])[0]
        out.append({"t": rec.t_start, "k": prev.k, "leg": rec.leg, "state": state.tolist()})
    return out


def theta_stats(t, theta, steps):
    """Mean upper-body angle per step (deg) and the first step after which it stays within 1 deg."""
    means = []
    for s in steps:
        sel = (t >= s.t_start) & (t <= s.t_end)
        if sel.any():
            means.append(float(np.degrees(theta[sel].mean())))
    settled = None
    if len(means) >= 3:
        final = means[-1]
        for k in range(len(means)):
            if all(abs(m - final) < 1.0 for m in means[k:]):
                settled = k
                break
    return {"per_step_mean": means, "settled_after_steps": settled,
            "final_mean": means[-1] if means else float(np.degrees(theta[-1]))}


def step_records(walk, res, lam, active) -> list[StepRecord]:
    """Steps from heel strike to the next heel strike (step 0 from t = 0)."""
    n = walk.n
    t, x = res.t, res.x
    strikes = [(0.0, _stance_at_start(walk, res), 0)]
    for ev in res.events:
        if ev.next_phase is None or ev.next_phase == ev.phase:
            continue
        a, b = walk.modes[ev.phase], walk.modes[ev.next_phase]
        for side in SIDES:
            if b.state(side) == 1 and a.state(side) != 1:
                idx = int(np.searchsorted(t, ev.t, side="right") - 1)
                strikes.append((ev.t, side, idx))
    strikes.append((float(t[-1]), None, len(t) - 1))
    out = []
    for k in range(len(strikes) - 1):
        t0, leg, i0 = strikes[k]
        t1, leg_next, i1 = strikes[k + 1]
        if t1 <= t0:
            continue
        sel = (t >= t0) & (t <= t1)
        speed = float((x[i1, 0] - x[i0, 0]) / (t1 - t0))
        both = active[:, 0:2].any(axis=1) & active[:, 2:4].any(axis=1)
        ds = float(np.sum(np.diff(t[sel]) * both[sel][:-1])) if sel.sum() > 1 else 0.0
        zf = np.array([lam[:, 1], lam[:, 3], lam[:, 5], lam[:, 7]]).T
        act = active[:, :4]
        vals = zf[sel][act[sel]]
        step_length = 0.0
        if leg_next is not None:
            r = walk.model.point_positions(x[i1, :n])
            other = SIDES[1 - SIDES.index(leg_next)]
            step_length = float(r[f"{leg_next}_heel"][0] - r[f"{other}_heel"][0])
        out.append(StepRecord(k=k, leg=leg or "-", t_start=float(t0), t_end=float(t1), speed=speed,
                              step_length=step_length, double_support=ds,
                              min_normal_force=float(vals.min()) if vals.size else 0.0))
    return out


def _stance_at_start(walk, res) -> str:
    mode = walk.modes[res.phase[0]]
    return "right" if mode.states[0] == 1 else "left"
