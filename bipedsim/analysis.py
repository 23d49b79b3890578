"""Gait measures of a WalkResult: the JSON summary, settled values, periodicity, eq. (33).

Settled values are means over the last `SETTLED_STEPS` steps.  The periodicity residual
compares the translation-invariant state (horizontal positions relative to the
contact point, everything else as is) at consecutive contacts of the left foot.
"""

from __future__ import annotations

import math

import numpy as np

from .generated import provenance
from .walkers import walker_of_model
from .walking import WalkResult

SETTLED_STEPS = 10
LOADED = 0.01  # a normal force above this share of body weight counts for friction ratios


def mean_speed(result: WalkResult) -> float:
    """Forward distance of the walker's reference point over the simulated time."""
    x = result.extra["reference_x"]
    return float((x[-1] - x[0]) / result.simulated_time) if result.simulated_time > 0 else math.nan


def periodicity(result: WalkResult, after_step: int = 0) -> float:
    """Largest change of the invariant state between consecutive left-foot contacts.

    Only the contacts that end steps after `after_step` count; NaN with fewer than two.
    """
    strikes = [s for s in result.extra.get("strikes", []) if s["leg"] == "left" and s["k"] > after_step]
    if len(strikes) < 2:
        return math.nan
    states = np.array([s["state"] for s in strikes])
    return float(np.max(np.abs(np.diff(states, axis=0))))


def friction_and_normal(result: WalkResult, samples: slice = slice(None)) -> tuple[float, float]:
    """(largest |F_T / F_N| over loaded contacts, smallest normal force in contact)."""
    weight = result.extra.get("weight", 1.0)
    ratios, normals = [], []
    for side in (0, 2):
        ft, fn = result.forces[samples, side], result.forces[samples, side + 1]
        contact = result.extra["in_contact"][samples, side // 2]
        if contact.any():
            normals.append(fn[contact].min())
            loaded = contact & (fn > LOADED * weight)
            if loaded.any():
                ratios.append(np.max(np.abs(ft[loaded] / fn[loaded])))
    return (max(ratios) if ratios else math.nan), (min(normals) if normals else math.nan)


def settled(result: WalkResult) -> dict:
    steps = result.steps[-SETTLED_STEPS:]
    if not steps:
        return {"speed": math.nan, "step_length": math.nan, "cadence": math.nan,
                "double_support_fraction": math.nan, "periodicity_residual": math.nan,
                "max_friction_ratio": math.nan}
    durations = [s.t_end - s.t_start for s in steps]
    step_time = float(np.mean(durations))
    return {
        "speed": float(np.mean([s.speed for s in steps])),
        "step_length": float(np.mean([s.step_length for s in steps])),
        "cadence": 60.0 / step_time,
        # each double support as a share of the gait cycle (two steps)
        "double_support_fraction": float(np.mean([s.double_support for s in steps]) / (2 * step_time)),
        "periodicity_residual": periodicity(result, after_step=max(0, len(result.steps) - SETTLED_STEPS)),
        "max_friction_ratio": friction_and_normal(result, last_cycle(result))[0],
    }


def summary(result: WalkResult) -> dict:
    from . import human_gait  # it reads this module's last_cycle

    friction, normal = friction_and_normal(result)
    out = {
        "model": result.model,
        "case": result.case,
        "status": result.status,
        "reason": result.reason,
        "steps": len(result.steps),
        "simulated_time": result.simulated_time,
        "mean_speed": mean_speed(result),
        "settled": settled(result),
        "per_step": [{"k": s.k, "t": s.t_end, "leg": s.leg, "speed": s.speed, "step_length": s.step_length,
                      "push_off_velocity": s.push_off_velocity, "double_support": s.double_support,
                      "min_normal_force": s.min_normal_force, **s.extra} for s in result.steps],
        "min_normal_force": normal,
        "max_friction_ratio": friction,
        "wall_time": result.wall_time,
        "setup_time": result.setup_time,
        "realtime_factor": result.simulated_time / result.wall_time if result.wall_time > 0 else math.nan,
        "human_comparison": human_gait.compare(result),
        "bipedsim": provenance(result.model),  # version and the generated model's digests
    }
    assert tuple(out) == CORE_KEYS
    extras = walker_of_model(result.model).summary_extras(result)
    clash = set(extras) & set(out)
    if clash:
        raise ValueError(f"the {result.model} walker's summary extras would overwrite {sorted(clash)}")
    return out | extras


# the keys every walker's summary has (summary() builds exactly these; the rest are its walker's extras)
CORE_KEYS = ("model", "case", "status", "reason", "steps", "simulated_time", "mean_speed", "settled", "per_step",
             "min_normal_force", "max_friction_ratio", "wall_time", "setup_time", "realtime_factor",
             "human_comparison", "bipedsim")


def last_cycle(result: WalkResult) -> slice:
    """Samples of the last full gait cycle: between the last two left-foot contacts."""
    strikes = [s["t"] for s in result.extra.get("strikes", []) if s["leg"] == "left"]
    if len(strikes) < 2:
        return slice(0, len(result.t))
    t0, t1 = strikes[-2], strikes[-1]
    idx = np.nonzero((result.t >= t0) & (result.t <= t1))[0]
    return slice(int(idx[0]), int(idx[-1]) + 1)
