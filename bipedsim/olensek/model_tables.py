"""olensek8 as the tests and the benchmark know it by hand (Table 1 of the paper; docs/modelling.md)."""

from __future__ import annotations

import numpy as np

from ..walkers import ModelTables


def upright(model) -> np.ndarray:
    """Standing upright, feet flat: the ankles at the ground (shank 0.5 + thigh 0.5 below the hip)."""
    q = np.zeros(model.n)
    c = {k: i for i, k in enumerate(model.coordinates)}
    q[c["qL1"]] = q[c["qR1"]] = -np.pi / 2
    q[c["zH"]] = 1.0
    return q


def hand_check(model, q) -> None:
    """Table 1 by hand: 78 kg; feet 2 x 1 kg at z = 0 (0.075 m ahead), shanks 2 x 5 at 0.25, thighs
    2 x 7 at 0.75, hip 10 at 1.0, pelvis 7 at 1.075, torso 35 at 1.35; the toe 0.15 m ahead."""
    assert abs(model.total_mass() - 78.0) <= 1e-12, model.total_mass()
    z = (2 * 5 * 0.25 + 2 * 7 * 0.75 + 10 * 1.0 + 7 * 1.075 + 35 * 1.35) / 78
    np.testing.assert_allclose(model.point_position("com", q), [2 * 0.075 / 78, z], atol=1e-12)
    np.testing.assert_allclose(model.point_position("left_toe", q), [0.15, 0.0], atol=1e-12)


TABLES = ModelTables(
    bodies=tuple([(f"{side}_{seg}_mass", f"{seg}_inertia", f"{side}_{seg}_com", f"q{side[0].upper()}{k}")
                  for side in ("left", "right") for k, seg in ((1, "foot"), (2, "shank"), (3, "thigh"))]
                 + [("pelvis_mass", "pelvis_inertia", "pelvis_com", "qP"),
                    ("torso_mass", "torso_inertia", "torso_com", "qT"), ("hip_mass", None, "hip", None)]),
    angle_sense=-1.0,  # clockwise-forward absolute angles
    mirror={"qL1": "qR1", "qL2": "qR2", "qL3": "qR3"},
    mirrored_point="left_toe",
    required_points=("lumbar", "torso_top"),
    upright=upright,
    hand_check=hand_check,
    pinocchio="bipedsim.olensek.pinocchio_model:build",
)
