"""RABBIT as the tests and the benchmark know it by hand (Chevallereau et al. 2003, Table 1)."""

from __future__ import annotations

import numpy as np

from ..walkers import ModelTables


def upright(model) -> np.ndarray:
    """Standing straight: every angle 0, the point feet on the ground 0.8 m (femur + tibia) below the hip."""
    q = np.zeros(model.n)
    q[model.coordinates.index("z_hip")] = 0.8
    return q


def hand_check(model, q) -> None:
    """32 kg: torso 12 at 0.8 + 0.2, femurs 2 x 6.8 at 0.8 - 0.163, tibias 2 x 3.2 at 0.4 - 0.128; the
    toes under the hip at the ground."""
    assert abs(model.total_mass() - 32.0) <= 1e-12, model.total_mass()
    z = (12 * 1.0 + 2 * 6.8 * 0.637 + 2 * 3.2 * 0.272) / 32
    np.testing.assert_allclose(model.point_position("com", q), [0.0, z], atol=1e-12)
    np.testing.assert_allclose(model.point_position("left_toe", q), [0.0, 0.0], atol=1e-12)


TABLES = ModelTables(
    bodies=(("torso_mass", "torso_inertia", "torso_com", "q_torso"),
            *((f"{side}_{seg}_mass", f"{seg}_inertia", f"{side}_{seg}_com", f"q_{side}_{seg}")
              for side in ("left", "right") for seg in ("femur", "tibia"))),
    angle_sense=-1.0,  # clockwise-forward absolute angles, as olensek8's
    mirror={"q_left_femur": "q_right_femur", "q_left_tibia": "q_right_tibia"},
    mirrored_point="left_toe",
    required_points=("torso_top",),
    upright=upright,
    hand_check=hand_check,
    pinocchio="bipedsim.rabbit.pinocchio_model:rabbit",
)
