"""Torques continuous across a phase switch: the hand-over coefficients at phase entry.

Every generated controlled phase (codegen/control.py) carries, from its start t0,

    y_i = h_i - (b0_i + b1_i tau + b2_i tau^2) exp(-tau / T_blend_i)    (kinematic outputs)
    sum_j w_j lambda_j = r_k + f0_k F_k(t)          F_k(t0) = 1        (force outputs)

With every coefficient zero the phase is its plain design.  Matching them at entry to the
previous phase's torques u- (the outputs' error, its rate and its acceleration under u-;
the force rows' residual under u-) makes the feedback return u- at t0: the torques, and
with them the ground forces, are continuous at the switch, and the new phase's demands
come in over T_blend instead of in one sample.
"""

from __future__ import annotations

from functools import cache

import numpy as np

BLEND_PREFIXES = ("b0_", "b1_", "b2_", "f0_")


@cache
def _hand_over_names(names: tuple[str, ...]) -> tuple[tuple[tuple[str, str], ...], tuple[str, ...]]:
    """Controller vector `names`' time constants (entry, its output) and coefficient entries."""
    return (tuple((k, k.removeprefix("T_blend_")) for k in names if k.startswith("T_blend")),
            tuple(k for k in names if k.startswith(BLEND_PREFIXES)))


def plain(names, T_blend: float, T_output: dict[str, float] | None = None) -> dict[str, float]:
    """The hand-over entries of controller vector `names` for no hand-over (all zero), with the
    time constants: T_blend, or T_output[o] for output o."""
    T_output = T_output or {}
    times, coefficients = _hand_over_names(tuple(names))
    return {k: T_output.get(o, T_blend) for k, o in times} | dict.fromkeys(coefficients, 0.0)


@cache
def _hand_over_rows(names: tuple[str, ...], outputs: tuple[str, ...], force_outputs: tuple[str, ...]):
    """The rows of controller vector `names` that matched() reads and sets: the outputs' T_blend,
    b0, b1, b2, and the force outputs' f0."""
    index = {k: i for i, k in enumerate(names)}
    return ([index[f"T_blend_{o}"] for o in outputs], [[index[f"b{k}_{o}"] for o in outputs] for k in range(3)],
            [index[f"f0_{o}"] for o in force_outputs])


def coefficients(y: np.ndarray, dy: np.ndarray, ddy: np.ndarray, T: float):
    """(b0, b1, b2) with delta = (b0 + b1 tau + b2 tau^2) exp(-tau/T) matching y, dy, ddy at tau = 0."""
    b0 = y
    b1 = dy + b0 / T
    b2 = (ddy + 2 * b1 / T - b0 / T ** 2) / 2
    return b0, b1, b2


def matched(names, c: np.ndarray, entry: dict, outputs, force_outputs, forces: bool = True) -> np.ndarray:
    """c with its hand-over entries set from `entry` (the phase's <name>_entry at c, plain, and u-);
    forces=False keeps the force rows plain."""
    times, rows, force_rows = _hand_over_rows(tuple(names), tuple(outputs), tuple(force_outputs))
    c = np.array(c, dtype=float)
    b = coefficients(entry["y"], entry["dy"], entry["ddy"], c[times])
    for k in range(3):
        c[rows[k]] = b[k]
    if forces:
        c[force_rows] = entry["force_residual"]
    return c
