"""RABBIT: the model against Pinocchio, its physics, the impact map, the HZD walker."""

import numpy as np
import pytest

import bipedsim
from bipedsim.cases import settings_table
from bipedsim.contact import energy_loss, hold_points
from bipedsim.rabbit import run, stride
from bipedsim.rabbit.walker import RabbitWalker, controller, relabel, relabel_torques

from .conftest import random_state
from .test_model_pinocchio import rel_err

TOL = 1e-10
POINTS = ("left_toe", "right_toe", "left_knee", "right_knee", "hip", "torso_top", "torso_com",
          "left_femur_com", "right_tibia_com")


@pytest.fixture(scope="module")
def model():
    return bipedsim.load_model("rabbit")


@pytest.fixture(scope="module")
def settled_run():
    s, mp = settings_table("rabbit").resolve("rabbit", {})
    return run("rabbit", s, mp, steps=30, duration=None)


@pytest.mark.parametrize("varied", [False, True])
def test_pinocchio_agreement(model, varied):
    pin_rabbit = pytest.importorskip("bipedsim.rabbit.pinocchio_model").rabbit
    if varied:
        rng = np.random.default_rng(7)
        model = model.with_params(**{k: v * rng.uniform(0.7, 1.3) for k, v in model.params.items()} | {"slope_deg": 4.0})
    ref = pin_rabbit(dict(model.params), model.coordinates)
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(100):
        q, qd = random_state(model, rng)
        worst = max(worst, rel_err(model.mass_matrix(q), ref.mass_matrix(q)),
                    rel_err(model.bias_forces(q, qd), ref.bias_forces(q, qd)))
        for p in POINTS:
            worst = max(worst, rel_err(model.point_position(p, q), ref.point_position(p, q)),
                        rel_err(model.point_jacobian(p, q), ref.point_jacobian(p, q)),
                        rel_err(model.point_jacobian_dot_qd(p, q, qd), ref.point_jacobian_dot_qd(p, q, qd)))
    assert worst < TOL, worst


def test_spec(model):
    assert model.total_mass() == pytest.approx(12 + 2 * (6.8 + 3.2))
    assert {"left_toe", "right_toe", "left_knee", "right_knee", "hip", "com", "torso_top", "torso_com",
            "left_femur_com", "right_tibia_com"} <= set(model.points)
    q = np.zeros(model.n)
    q[model.coordinates.index("z_hip")] = 0.8
    assert model.point_position("left_toe", q) == pytest.approx([0, 0], abs=1e-12)
    assert model.point_position("torso_com", q) == pytest.approx([0, 1.0])
    assert model.point_position("left_femur_com", q) == pytest.approx([0, 0.8 - 0.163])
    assert model.point_position("right_tibia_com", q) == pytest.approx([0, 0.4 - 0.128])


def test_mass_matrix_free_fall_and_energy(model):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, qd = random_state(model, rng)
        M = model.mass_matrix(q)
        assert np.allclose(M, M.T, atol=1e-12) and np.linalg.eigvalsh(M).min() > 0
        qdd = model.forward_dynamics(q, np.zeros(model.n), np.zeros(model.m))
        assert model.point_jacobian("com", q)[1] @ qdd == pytest.approx(-9.81, abs=1e-9)
    # passive motion conserves T + V (RK4, small steps)
    q, qd = random_state(model, rng)
    x = np.concatenate([q, qd])
    n = model.n
    E = lambda x: model.kinetic_energy(x[:n], x[n:]) + model.potential_energy(x[:n])  # noqa: E731
    f = lambda x: np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], np.zeros(model.m))])  # noqa: E731
    E0, h = E(x), 2e-4
    for _ in range(1000):
        k1 = f(x); k2 = f(x + h / 2 * k1); k3 = f(x + h / 2 * k2); k4 = f(x + h * k3)  # noqa: E702
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(E(x) - E0) < 1e-6 * max(1.0, abs(E0))


def test_impact_map(model, settled_run):
    ev = settled_run.events[-2]  # a toe strike of the settled gait
    n = model.n
    x_plus, impulse = hold_points(model, ev.x_minus, ("left_toe" if ev.phase == "ss_right" else "right_toe",))
    assert np.allclose(x_plus, ev.x_plus)
    new = "left_toe" if ev.phase == "ss_right" else "right_toe"
    assert np.abs(model.point_velocity(new, x_plus[:n], x_plus[n:])).max() < 1e-12  # the new stance toe at rest
    M = model.mass_matrix(ev.x_minus[:n])
    J = model.point_jacobian(new, ev.x_minus[:n])
    assert M @ (x_plus[n:] - ev.x_minus[n:]) == pytest.approx(J.T @ impulse, abs=1e-10)  # the impulse, only
    loss = energy_loss(M, ev.x_minus[n:], x_plus[n:])
    dv = x_plus[n:] - ev.x_minus[n:]
    assert loss == pytest.approx(0.5 * dv @ M @ dv) and loss > 0
    assert impulse[1] > 0


def test_walks_with_forces_and_friction(settled_run):
    r = settled_run
    assert r.status == "walking" and len(r.steps) == 30, r.reason
    speeds = [s.speed for s in r.steps[-10:]]
    assert 0.5 <= np.mean(speeds) <= 1.0 and np.ptp(speeds) < 1e-3
    settled = r.t >= r.steps[-10].t_start
    stance = r.extra["in_contact"][settled]
    for side, col in ((0, 0), (1, 2)):
        fn, ft = r.forces[settled, col + 1][stance[:, side]], r.forces[settled, col][stance[:, side]]
        assert fn.min() > 0
        assert np.max(np.abs(ft / fn)) < 0.6
    assert np.max(np.abs(r.torques)) < 150


def test_outputs_stay_zero(settled_run):
    """The optimized gait (plain controller): its impacts land on the zero dynamics surface to the
    collocation's accuracy (measured 6e-6 rad at 30 nodes), and the feedback keeps y there; the
    symmetric design's hand-over starts every step on y = 0 exactly."""
    assert np.max(np.abs(settled_run.extra["outputs"])) < 2e-5
    s, mp = settings_table("rabbit-symmetric").resolve("rabbit-symmetric", {})
    assert np.max(np.abs(run("rabbit-symmetric", s, mp, steps=30, duration=None).extra["outputs"])) < 1e-6


def test_relabelling_symmetry(model):
    s, mp = settings_table("rabbit").resolve("rabbit", {})
    w = RabbitWalker("rabbit", s, mp)
    left, right = w.phases["ss_left"], w.phases["ss_right"]
    left.set_controller(controller(left, s, 0.0))
    right.set_controller(controller(right, s, 0.0))
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = w.x0 + rng.normal(0, 0.02, w.x0.size)
        a, b = left.closed_loop(x, 0.1), right.closed_loop(relabel(model, x), 0.1)
        assert b["u"] == pytest.approx(relabel_torques(model, a["u"]), rel=1e-9, abs=1e-9)
        assert b["lam"] == pytest.approx(a["lam"], rel=1e-9, abs=1e-9)
        assert b["y"] == pytest.approx(a["y"], abs=1e-12)


def test_stride_multipliers_below_one():
    s, mp = settings_table("rabbit").resolve("rabbit", {})
    mult, residual = stride.multipliers("rabbit", s, mp, settle_steps=30)
    assert residual < 1e-3
    assert mult[0] < 1
