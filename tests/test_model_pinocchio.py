"""The generated dynamics and kinematics against Pinocchio, an independent implementation."""

import numpy as np
import pytest

import bipedsim

from .conftest import random_state, tables
from bipedsim.bench.pinocchio_models import builder

N_STATES = 200
TOL = 1e-10
COMPARED_POINTS = ("left_toe", "right_toe", "left_heel", "right_heel", "hip", "left_knee", "right_ankle")


def rel_err(a, b):
    return np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))


def _varied(model):
    rng = np.random.default_rng(7)
    params = {k: v * rng.uniform(0.7, 1.3) for k, v in model.params.items()}
    params["slope_deg"] = 4.0
    if "foot_com_normal" in params:
        params["foot_com_normal"] = 0.01
    return model.with_params(**params)


# Two parameter sets: the papers' values, and every parameter changed (and a slope).
@pytest.fixture(scope="module", params=["defaults", "varied"])
def pair(request, model):
    m = model if request.param == "defaults" else _varied(model)
    return m, builder(m.name)(dict(m.params), m.coordinates)


def test_mass_matrix_and_bias_forces(pair):
    model, ref = pair
    rng = np.random.default_rng(0)
    worst_M = worst_h = 0.0
    for _ in range(N_STATES):
        q, qd = random_state(model, rng)
        worst_M = max(worst_M, rel_err(model.mass_matrix(q), ref.mass_matrix(q)))
        worst_h = max(worst_h, rel_err(model.bias_forces(q, qd), ref.bias_forces(q, qd)))
    assert worst_M < TOL, worst_M
    assert worst_h < TOL, worst_h


def test_points_and_jacobians(pair):
    model, ref = pair
    rng = np.random.default_rng(1)
    names = [p for p in COMPARED_POINTS if p in ref.frames]
    worst = {"position": 0.0, "jacobian": 0.0, "jdot_qd": 0.0}
    for _ in range(N_STATES):
        q, qd = random_state(model, rng)
        for name in names:
            worst["position"] = max(worst["position"], rel_err(model.point_position(name, q), ref.point_position(name, q)))
            worst["jacobian"] = max(worst["jacobian"], rel_err(model.point_jacobian(name, q), ref.point_jacobian(name, q)))
            worst["jdot_qd"] = max(worst["jdot_qd"],
                                   rel_err(model.point_jacobian_dot_qd(name, q, qd), ref.point_jacobian_dot_qd(name, q, qd)))
    assert all(v < TOL for v in worst.values()), worst


def test_point_names_cover_spec(model):
    required = {f"{s}_{p}" for s in ("left", "right") for p in ("toe", "heel", "ankle", "knee")} | {"hip", "com"}
    required |= set(tables(model).required_points)
    assert required <= set(model.points)
    coms = {point for _, _, point, _ in tables(model).bodies if point.endswith("_com")}  # <segment>_com of every body
    assert len(coms) >= 5 and coms <= set(model.points)
