"""braun7 as the tests and the benchmark know it by hand (Table I, Winter; docs/modelling.md)."""

from __future__ import annotations

import numpy as np

from ..walkers import ModelTables

L, M = 1.8, 75.0  # body height and mass of Table I


def upright(model) -> np.ndarray:
    """Standing upright, feet flat: every segment vertical, the feet horizontal."""
    q = np.zeros(model.n)
    c = {k: i for i, k in enumerate(model.coordinates)}
    for k in ("theta", "theta1", "theta2", "theta4", "theta5"):
        q[c[k]] = np.pi / 2
    q[c["y"]] = 0.039 * L + 0.246 * L + 0.245 * L + 0.626 * 0.288 * L
    return q


def hand_check(model, q) -> None:
    """Table I by hand: 75 kg, the mass centre over the ankles, toe and heel on the ground."""
    assert abs(model.total_mass() - M) <= 1e-12, model.total_mass()
    h, l3, l2 = 0.039 * L, 0.246 * L, 0.245 * L
    parts = [  # (mass fraction, height of its mass centre), Table I
        (0.678, h + l3 + l2 + 0.626 * 0.288 * L),
        (2 * 0.1, h + l3 + l2 - 0.433 * l2),
        (2 * 0.0465, h + l3 - 0.433 * l3),
        (2 * 0.0145, h),  # foot mass centre at the ankle (docs/modelling.md)
    ]
    np.testing.assert_allclose(model.point_position("com", q), [0.0, sum(f * z for f, z in parts)], atol=1e-12)
    np.testing.assert_allclose(model.point_position("right_toe", q), [0.75 * 0.152 * L, 0.0], atol=1e-12)
    np.testing.assert_allclose(model.point_position("right_heel", q), [-0.25 * 0.152 * L, 0.0], atol=1e-12)


TABLES = ModelTables(
    bodies=tuple([("upper_body_mass", "upper_body_inertia", "upper_body_com", "theta")]
                 + [(f"{side}_{seg}_mass", f"{seg}_inertia", f"{side}_{seg}_com", f"theta{k + 3 * j}")
                    for j, side in enumerate(("right", "left")) for k, seg in ((1, "thigh"), (2, "shank"), (3, "foot"))]),
    angle_sense=1.0,  # counter-clockwise from the forward horizontal
    mirror={"theta4": "theta1", "theta5": "theta2", "theta6": "theta3"},
    mirrored_point="left_toe",
    required_points=("upper_body_com",),
    upright=upright,
    hand_check=hand_check,
    pinocchio="bipedsim.braun.pinocchio_model:build",
)
