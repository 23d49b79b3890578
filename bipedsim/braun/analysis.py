"""braun7 results: torques, forces, steps, cost of transport, pulling-force share.

Mechanical cost of transport c_mt = W+ / (m g d): W+ = sum over the six joints of the
positive work, the integral of max(u_i omega_i, 0) dt (omega_i the joint angle rate,
child minus parent), d the forward distance of the upper body's mass centre.  Negative
work is taken as free (passive damping): the usual convention for actuated walkers
(Collins et al. 2005, the paper's [11]).  The sum of |u_i omega_i| is reported beside it.
"""

from __future__ import annotations

import numpy as np

from ..hybrid_walker import Loads
from ..walking import StepRecord, WalkResult
from .system import ITEM_ROW, ITEMS, ROWS, SIDES, row_mask

PULL = 1e-6  # N (N m at a knee stop): a real force or moment below -PULL pulls; above, round-off of 0


def mode_runs(phases) -> list[tuple[int, int, str]]:
    """The samples as runs of one mode: (first, end, mode name)."""
    phases = np.asarray(phases)
    if phases.size == 0:
        return []
    cuts = [0, *(np.flatnonzero(phases[1:] != phases[:-1]) + 1).tolist(), len(phases)]
    return [(a, b, str(phases[a])) for a, b in zip(cuts, cuts[1:])]


def sample_outputs(walk, phases, x, remember: bool = False):
    """u, lambda (real), lambda_d, the active item masks, eq. (7)'s torques, whether the
    feasible reading's bounds bind and q_dd at the samples x (one row each) in their phases
    (one compiled call per mode, or per run of a mode under the feasible reading; remember: see
    BraunWalk.outputs)."""
    N = len(x)
    u, u_eq7 = np.zeros((N, 6)), np.zeros((N, 6))
    lam = np.zeros((N, 10))
    lam_d = np.zeros((N, 10))
    qdd = np.zeros((N, walk.n))
    active = np.zeros((N, len(ITEMS)), dtype=bool)
    binding = np.zeros(N, dtype=bool)
    runs = [(np.arange(a, b), name) for a, b, name in mode_runs(phases)]
    if not walk.system.feasible:  # one call per mode over all its runs (the feasible QP's warm start keeps run order)
        by_mode: dict[str, list] = {}
        for idx, name in runs:
            by_mode.setdefault(name, []).append(idx)
        runs = [(np.concatenate(idx), name) for name, idx in by_mode.items()]
    for idx, name in runs:
        d = walk.outputs(name, x[idx], remember)
        u[idx], lam[idx], lam_d[idx], u_eq7[idx], binding[idx] = d["u"], d["lam"], d["lam_d"], d["u_eq7"], d["qp_binding"]
        qdd[idx] = d["qdd"]
        active[idx] = [k in walk.modes[name].items for k in ITEMS]
    return u, lam, lam_d, active, u_eq7, binding, qdd


def impact_measures(events) -> dict:
    """What the impacts ask of the contacts (impulses in N s, N m s at a knee stop).

    A pulling normal impulse needs the ground to pull; a pulling knee impulse a latch (the
    stance knee's lock in state 1 holds through impacts under the locked readings).  The
    friction an impact needs is |tangential| / normal impulse of each foot (toe and heel
    summed) where the foot takes at least 1 N s; a foot that takes less (the trailing foot at
    a heel strike) is reported by its largest tangential impulse."""
    normal, knee, ratios, light = [0.0], [0.0], [0.0], [0.0]
    for ev in events:
        imp = ev.info.get("impulses", {})
        normal += [v for r, v in imp.items() if r.endswith("_z")]
        knee += [v for r, v in imp.items() if r.endswith("_knee")]
        for side in SIDES:
            px = sum(imp.get(f"{side}_{p}_x", 0.0) for p in ("toe", "heel"))
            pz = sum(imp.get(f"{side}_{p}_z", 0.0) for p in ("toe", "heel"))
            if pz >= 1.0:
                ratios.append(abs(px) / pz)
            else:
                light.append(abs(px))
    return {"worst_pulling_normal_impulse": min(normal), "worst_pulling_knee_impulse": min(knee),
            "max_impulse_friction_ratio": max(ratios), "max_tangential_impulse_light_foot": max(light)}


def _dt_weights(t):
    """Trapezoid weights of the samples (zero across an event's repeated time)."""
    w = np.zeros_like(t)
    dt = np.diff(t)
    w[:-1] += dt / 2
    w[1:] += dt / 2
    return w


def summarize(walk, res, t_end, wall, q_printed, q0, eq_items, paper_speed):
    """The run's WalkResult (by the generic walker's result: status, loads) with braun7's measures."""
    n = walk.n
    model = walk.model
    t, x = res.t, res.x
    u, lam, lam_d, active, u_eq7, binding, qdd = sample_outputs(walk, res.phase, res.x)
    forces = np.column_stack([lam[:, 4] + lam[:, 6], lam[:, 5] + lam[:, 7], lam[:, 0] + lam[:, 2],
                              lam[:, 1] + lam[:, 3]])
    w = _dt_weights(t)
    # pulling share: contact time in which a real normal force or knee-stop moment pulls
    uni = np.array([lam[:, ITEM_ROW[k]] for k in ITEMS]).T
    in_contact = active.any(axis=1)
    pulling = active & (uni < -PULL)
    pulls = pulling.any(axis=1)
    contact_time = float(w[in_contact].sum())
    share = float(w[pulls].sum() / contact_time) if contact_time > 0 else 0.0
    normal, knee = pulling[:, :4], pulling[:, 4:]  # the share's toes and heels, its knee stops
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
    eq7_square = float(((u_eq7**2).sum(axis=1) * w).sum())  # 0 also when no time was simulated (one sample)
    # upper-body angle to the inertial horizontal (the slope of each sample's mode: a slope change)
    slope = np.zeros(len(t))
    for a, b, name in mode_runs(res.phase):
        slope[a:b] = walk.slope_of(walk.modes[name])
    theta = x[:, 2] + slope
    extra = {
        "contact_release": walk.settings["contact_release"],
        "pulling_force_share": share,
        "pulling_normal_share": float(w[normal.any(axis=1)].sum() / contact_time) if contact_time else 0.0,
        "pulling_knee_share": float(w[knee.any(axis=1)].sum() / contact_time) if contact_time else 0.0,
        "worst_pulling_force": min(worst_normal, 0.0),
        "worst_pulling_knee_moment": min(worst_knee, 0.0),
        **impact_measures(res.events),
        "qp_infeasible_calls": walk.system.qp_infeasible_calls,
        # how far the torques depart from eq. (7): the time share in which the feasible reading's
        # bounds bind, and the RMS of u - u_eq7 over the RMS of u_eq7 (both 0 under the other readings)
        "qp_binding_share": float(w[binding].sum() / T) if T > 0 else 0.0,
        "torque_departure_from_eq7": (float(np.sqrt((((u - u_eq7) ** 2).sum(axis=1) * w).sum() / eq7_square))
                                      if eq7_square > 0 else 0.0),
        "qp_worst_violation": walk.system.qp_worst_violation,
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
        "partial_step": partial_step(walk, res, steps),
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
        "worst_pulling_normal_impulse", "worst_pulling_knee_impulse", "max_impulse_friction_ratio",
        "max_tangential_impulse_light_foot",
        "qp_infeasible_calls", "qp_binding_share",
        "torque_departure_from_eq7",
        "cost_of_transport", "cost_of_transport_abs", "paper_mean_speed", "speed_error_vs_paper",
        "initial_state_correction", "inconsistent_contact_events")}
    # the compiled functions' inputs of each mode used (the benchmark evaluates them at samples)
    visited = {name for _, _, name in mode_runs(res.phase)}
    extra["mode_inputs"] = {name: {"p": walk.p_of(mode), "c": walk.control_vector(mode), "m": row_mask(mode.items)}
                            for name, mode in walk.modes.items() if name in visited}
    loads = Loads(u, forces, qdd, {f"{side}_{p}": lam[:, [ROWS.index(f"{side}_{p}_x"), ROWS.index(f"{side}_{p}_z")]]
                                   for side in SIDES for p in ("heel", "toe")}, extra["in_contact"])
    return walk.result(res, t_end, wall, loads, steps, extra | {"lambda": lam, "lambda_desired": lam_d, "active": active})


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
    """Steps from heel strike to the next heel strike, numbered from 1 as olensek8's (step 1 from t = 0).

    Only complete steps: the partial one a duration-limited run (or a fall) ends in is
    left out (see partial_step)."""
    t = res.t
    strikes = [(0.0, _stance_at_start(walk, res), 0)]
    for ev in res.events:
        if ev.next_phase is None or ev.next_phase == ev.phase:
            continue
        a, b = walk.modes[ev.phase], walk.modes[ev.next_phase]
        for side in SIDES:
            if b.state(side) == 1 and a.state(side) != 1:
                idx = int(np.searchsorted(t, ev.t, side="right") - 1)
                strikes.append((ev.t, side, idx))
    out = []
    for k in range(len(strikes) - 1):
        (t0, leg, i0), (t1, leg_next, i1) = strikes[k], strikes[k + 1]
        if t1 > t0:
            out.append(one_step(walk, k + 1, t, res.x, lam, active, t0, t1, i0, i1, leg, leg_next))
    return out


def partial_step(walk, res, steps) -> dict | None:
    """The step the run ended in (from the last heel strike to the end), if it lasted."""
    t0 = steps[-1].t_end if steps else 0.0
    if res.t[-1] <= t0:
        return None
    i0 = int(np.searchsorted(res.t, t0, side="right") - 1)
    return {"t_start": float(t0), "t_end": float(res.t[-1]),
            "speed": float((res.x[-1, 0] - res.x[i0, 0]) / (res.t[-1] - t0))}


def one_step(walk, k, t, x, lam, active, t0, t1, i0, i1, leg, leg_next) -> StepRecord:
    """The record of step k, from the heel strike at (t0, sample i0) to the one at (t1, i1)."""
    n = walk.n
    sel = (t >= t0) & (t <= t1)
    speed = float((x[i1, 0] - x[i0, 0]) / (t1 - t0))
    both = active[:, 0:2].any(axis=1) & active[:, 2:4].any(axis=1)
    ds = float(np.sum(np.diff(t[sel]) * both[sel][:-1])) if sel.sum() > 1 else 0.0
    zf = np.array([lam[:, 1], lam[:, 3], lam[:, 5], lam[:, 7]]).T
    vals = zf[sel][active[:, :4][sel]]
    r = walk.model.point_positions(x[i1, :n])
    other = SIDES[1 - SIDES.index(leg_next)]
    step_length = float(r[f"{leg_next}_heel"][0] - r[f"{other}_heel"][0])
    changes = walk.schedule.at_step(k)  # --at changes applied at this step's start
    return StepRecord(k=k, leg=leg or "-", t_start=float(t0), t_end=float(t1), speed=speed,
                      step_length=step_length, double_support=ds,
                      min_normal_force=float(vals.min()) if vals.size else 0.0,
                      extra={"changes": changes} if changes else {})


class LiveSteps:
    """Step records as the run goes: each one passed to on_step when its heel strike ends it.

    It sees every state the engine records (its on_sample observer), so a live record
    equals the one step_records makes from the whole run (tests/test_braun.py)."""

    def __init__(self, walk, on_step, t0: float, leg0: str):
        self.walk, self.on_step = walk, on_step
        self.t, self.x, self.phase = [], [], []
        self.k = 1  # steps are numbered from 1
        self.start = (t0, leg0)

    def sample(self, phase: str, t: float, x: np.ndarray) -> None:
        self.t.append(t)
        self.x.append(x.copy())
        self.phase.append(phase)

    def event(self, ev, strike_leg: str | None):
        if strike_leg is None:
            return
        (t0, leg), t1 = self.start, ev.t
        if t1 > t0:
            t = np.array(self.t)
            j0 = int(np.searchsorted(t, t0, side="left"))  # every sample at t >= t0, as step_records
            t = t[j0:]
            x = np.array(self.x[j0:])
            _, lam, _, active, _, _, _ = sample_outputs(self.walk, self.phase[j0:], x, remember=True)
            i0 = int(np.searchsorted(t, t0, side="right") - 1)
            self.on_step(one_step(self.walk, self.k, t, x, lam, active, t0, t1, i0, len(t) - 1, leg, strike_leg))
            self.k += 1
            del self.t[:j0], self.x[:j0], self.phase[:j0]
        self.start = (t1, strike_leg)


def _stance_at_start(walk, res) -> str:
    mode = walk.modes[res.phase[0]]
    return "right" if mode.states[0] == 1 else "left"


def clinical_angles(result: WalkResult, side: str = "left") -> dict[str, np.ndarray]:
    """braun7's clinical angles (deg) and joint moments (N m) of a leg, as bipedsim.human_gait reads them.

    Angles are absolute, counter-clockwise from +x, thigh and shank vectors pointing up and
    the foot's along the sole heel->toe: hip flexion = theta_thigh - theta (thigh against the
    upper body), knee flexion = theta_thigh - theta_shank, ankle dorsiflexion =
    theta_foot - theta_shank + 90 deg (all 0 standing upright, foot flat).  The hip, knee and
    ankle torques act in theta_thigh - theta, theta_shank - theta_thigh, theta_foot -
    theta_shank, i.e. as hip flexor, knee extensor and ankle dorsiflexor: the moments here are
    extensor positive (-u_hip, u_knee, -u_ankle: hip extensor, knee extensor, ankle plantarflexor).
    """
    c = {k: i for i, k in enumerate(result.coordinates)}
    base = {"right": 1, "left": 4}[side]
    q = np.degrees(result.q)
    body = q[:, c["theta"]]
    thigh, shank, foot = (q[:, c[f"theta{base + i}"]] for i in range(3))
    u = result.torques[:, base - 1: base + 2]
    return {"hip_angle": thigh - body, "knee_angle": thigh - shank, "ankle_angle": foot - shank + 90.0,
            "hip_moment": -u[:, 0], "knee_moment": u[:, 1], "ankle_moment": -u[:, 2]}


def clinical(result: WalkResult, side: str = "left") -> dict[str, np.ndarray]:
    """A leg's angles (deg) and moments (N m, extensor positive) for bipedsim.human_gait."""
    a = clinical_angles(result, side)
    return {"hip_flexion": a["hip_angle"], "knee_flexion": a["knee_angle"], "ankle_dorsiflexion": a["ankle_angle"],
            "ankle_moment": a["ankle_moment"], "knee_moment": a["knee_moment"], "hip_moment": a["hip_moment"]}
