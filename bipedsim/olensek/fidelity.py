"""olensek8's gait targets (issue #9, "human-like gait") measured on a run's settled cycle.

On the last full gait cycle (left toe strike to left toe strike, `analysis.last_cycle`):
knee angles by eq. (33) over the left leg's stance and swing, the vertical ground force of
each foot in body weights (its peak, its largest jump between consecutive samples, its two
humps and valley over the left stance), the joint torques per kg of body mass (their
largest magnitude and their largest change across a phase switch: the last sample of one
phase against the first of the next).  Over the settled steps (`analysis.SETTLED_STEPS`):
the push-off velocity of eq. (30), step length against desired, double-support fraction.
docs/modelling.md, "Measuring against human walking", says why each is measured so.
"""

from __future__ import annotations

import math

import numpy as np

from ..analysis import SETTLED_STEPS, last_cycle, settled
from .clinical import clinical_angles
from ..human_gait import body_mass, cycle_percent, force_humps
from ..walking import WalkResult


def desired_step_length(settings: dict) -> float:
    """L_step,d / 2: eq. (13)'s stride 2 v_d / cad_d (cadence in steps per second), halved."""
    return settings["v_gait_d"] / (settings["cad_gait_d"] / 60.0)


def phase_switches(phase: np.ndarray) -> np.ndarray:
    """Indices i where phase[i] differs from phase[i - 1] (the first sample of a phase)."""
    return np.flatnonzero(phase[1:] != phase[:-1]) + 1


def targets(result: WalkResult) -> dict | None:
    """Every target of the issue measured on `result` (olensek8); None without a full cycle."""
    if len([s for s in result.extra.get("strikes", []) if s["leg"] == "left"]) < 2:
        return None
    cyc = last_cycle(result)
    phase, t = result.phase[cyc], result.t[cyc]
    pct = cycle_percent(t)
    W, m = result.extra["weight"], body_mass(result)
    knee = clinical_angles(result, "L")["knee_angle"][cyc]
    contact = result.extra["in_contact"][cyc, 0]
    lift = np.flatnonzero(contact[:-1] & ~contact[1:])
    end = lift[0] if lift.size else len(t) - 1
    stance = contact & (np.arange(len(t)) <= end)  # the left stance that starts the cycle, not the next
    swing = phase == "ss_right"
    Fz = result.forces[cyc][:, (1, 3)] / W
    jumps = np.abs(np.diff(Fz, axis=0))
    j = np.unravel_index(int(np.argmax(jumps)), jumps.shape)
    T = result.torques[cyc] / m
    k = np.unravel_index(int(np.argmax(np.abs(T))), T.shape)
    sw = phase_switches(phase)
    dT = np.abs(T[sw] - T[sw - 1])
    s = np.unravel_index(int(np.argmax(dT)), dT.shape) if sw.size else None
    pushes = [st.push_off_velocity for st in result.steps[-SETTLED_STEPS:] if st.push_off_velocity is not None]
    st = settled(result)
    desired = desired_step_length(result.settings)
    return {
        "stance_knee_min_deg": float(knee[stance].min()),
        "stance_knee_min_percent": float(pct[stance][np.argmin(knee[stance])]),
        "swing_knee_peak_deg": float(knee[swing].max()) if swing.any() else math.nan,
        "max_vertical_force_bw": float(Fz.max()),
        "max_vertical_force_jump_bw": float(jumps[j]),
        "max_vertical_force_jump_at": {"t": float(t[j[0] + 1]), "percent": float(pct[j[0] + 1]),
                                       "foot": ("left", "right")[j[1]],
                                       "phases": [str(phase[j[0]]), str(phase[j[0] + 1])]},
        "max_joint_moment_nm_per_kg": float(abs(T[k])),
        "max_joint_moment_at": {"joint": result.inputs[k[1]], "t": float(t[k[0]]), "percent": float(pct[k[0]]),
                                "phase": str(phase[k[0]])},
        "max_switch_moment_jump_nm_per_kg": float(dT[s]) if s is not None else math.nan,
        "max_switch_moment_jump_at": ({"joint": result.inputs[s[1]], "t": float(t[sw[s[0]]]),
                                       "phases": [str(phase[sw[s[0]] - 1]), str(phase[sw[s[0]]])]}
                                      if s is not None else None),
        "push_off_velocity": float(np.mean(pushes)) if pushes else math.nan,
        "push_off_velocity_last": float(pushes[-1]) if pushes else math.nan,
        "vertical_force_humps": force_humps(Fz[stance, 0], pct[stance]),
        "step_length": st["step_length"],
        "step_length_desired": desired,
        "step_length_ratio": st["step_length"] / desired,
        "double_support_fraction": st["double_support_fraction"],
    }
