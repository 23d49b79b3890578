"""The runtime API: shapes, parameters, bad input, and the compiler-less fallback."""

import numpy as np
import pytest

import bipedsim
from bipedsim.generated import model_entry

from .conftest import MODEL_NAMES, random_state


def test_coordinates_in_spec_order():
    assert bipedsim.load_model("olensek8").coordinates == (
        "qL1", "qL2", "qL3", "qR1", "qR2", "qR3", "qP", "qT", "xH", "zH")
    assert bipedsim.load_model("braun7").coordinates == (
        "x", "y", "theta", "theta1", "theta2", "theta3", "theta4", "theta5", "theta6")


def test_shapes_and_types(model):
    q, qd = random_state(model, np.random.default_rng(0))
    n = model.n
    assert model.mass_matrix(q).shape == (n, n)
    assert model.bias_forces(q, qd).shape == (n,)
    assert model.input_matrix(q).shape == (n, model.m)
    assert isinstance(model.kinetic_energy(q, qd), float)
    assert isinstance(model.potential_energy(q), float)
    for name in model.points:
        assert model.point_position(name, q).shape == (2,)
        assert model.point_velocity(name, q, qd).shape == (2,)
        assert model.point_jacobian(name, q).shape == (2, n)
        assert model.point_jacobian_dot_qd(name, q, qd).shape == (2,)
        assert model.point_position(name, q).dtype == np.float64


def test_results_are_not_shared_buffers(model):
    q, _ = random_state(model, np.random.default_rng(1))
    M1 = model.mass_matrix(q)
    M1_saved = M1.copy()
    model.mass_matrix(q + 0.1)  # a shared output buffer would now hold M(q + 0.1) in M1
    np.testing.assert_array_equal(M1, M1_saved)
    np.testing.assert_array_equal(M1, model.mass_matrix(q))


def test_every_point_jacobian_at_once_is_each_ones(model):
    q, _ = random_state(model, np.random.default_rng(3))
    every = model.point_jacobians(q)
    assert list(every) == list(model.points)
    for name in model.points:
        np.testing.assert_array_equal(every[name], model.point_jacobian(name, q))


def test_point_velocity_is_jacobian_times_qd(model):
    q, qd = random_state(model, np.random.default_rng(2))
    for name in model.points:
        np.testing.assert_allclose(model.point_velocity(name, q, qd), model.point_jacobian(name, q) @ qd,
                                   atol=1e-12)


def test_parameters_are_runtime_inputs():
    heavy = bipedsim.load_model("olensek8", torso_mass=45.0)
    assert heavy.params["torso_mass"] == 45.0
    assert heavy.total_mass() == pytest.approx(88.0)
    assert bipedsim.load_model("olensek8").total_mass() == pytest.approx(78.0)


def test_vector_parameter_group():
    m = bipedsim.load_model("braun7", foot_com=(0.02, 0.01))
    assert (m.params["foot_com_along"], m.params["foot_com_normal"]) == (0.02, 0.01)
    with pytest.raises(ValueError, match="foot_com takes 2 values"):
        bipedsim.load_model("braun7", foot_com=0.1)


@pytest.mark.parametrize("kwargs, match", [
    ({"torso_mass": -1.0}, r"torso_mass = -1.0 is not physical: it must be > 0"),
    ({"shank_length": 0.0}, r"shank_length = 0.0 is not physical"),
    ({"foot_inertia": -0.1}, r"must be >= 0"),
    ({"gravity": float("nan")}, r"gravity = nan is not physical"),
    ({"torso_mas": 3.0}, r"unknown parameter 'torso_mas'.*torso_mass"),
    ({"torso_mass": "heavy"}, r"torso_mass must be a number"),
])
def test_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        bipedsim.load_model("olensek8", **kwargs)


def test_unknown_model():
    with pytest.raises(ValueError, match=r"unknown model 'olensek9'; available: braun7, olensek8"):
        bipedsim.load_model("olensek9")


def test_bad_states(model):
    q, qd = random_state(model, np.random.default_rng(3))
    with pytest.raises(ValueError, match=rf"q must have shape \({model.n},\)"):
        model.mass_matrix(q[:-1])
    bad = q.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match=r"q has non-finite entries at \[2\]"):
        model.mass_matrix(bad)
    with pytest.raises(ValueError, match="qd has non-finite"):
        model.bias_forces(q, np.full(model.n, np.inf))
    with pytest.raises(ValueError, match=r"unknown point 'nose'.*left_toe"):
        model.point_position("nose", q)
    with pytest.raises(ValueError, match=rf"u must have shape \({model.m},\)"):
        model.forward_dynamics(q, qd, np.zeros(model.m + 1))
    with pytest.raises(ValueError, match="unknown constraint set"):
        model.constrained_dynamics("flying", q, qd, np.zeros(model.m))


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_casadi_fallback_gives_the_same_numbers(name):
    """Without a compiler the serialized CasADi Functions give the compiled numbers to 1e-12."""
    compiled = bipedsim.load_model(name, backend="compiled")
    vm = bipedsim.load_model(name, backend="casadi")
    assert vm.backend == "casadi"
    rng = np.random.default_rng(4)
    u = rng.normal(0, 10, compiled.m)
    for _ in range(5):
        q, qd = random_state(compiled, rng)
        args = {"q": q, "qd": qd, "u": u, "p": compiled.p, "x": np.concatenate([q, qd]), "t": 0.1, "h": 1e-3}
        for fname, f in compiled.functions.items():
            spec = model_entry(name)["functions"][fname]["inputs"]
            # controller vectors: positive values of order one keep time constants sane;
            # braun7's row masks m are 0/1
            inputs = [args[k] if k in args else rng.integers(0, 2, size).astype(float) if k == "m"
                      else rng.uniform(0.5, 1.5, size) for k, size in spec]
            a, b = f(*inputs), vm.functions[fname](*inputs)
            for x, y in zip(a, b):
                assert x.shape == y.shape, fname
                # random inputs can blow a whole integration step up (rabbit's at h ~ 1 s): the same
                # overflow in both is the same number
                assert np.array_equal(np.isfinite(x), np.isfinite(y)), fname
                x, y = x[np.isfinite(x)], y[np.isfinite(y)]
                if x.size:  # (an empty output: a phase with no force rows has no force residuals)
                    assert np.max(np.abs(x - y)) <= 1e-12 * max(1.0, np.max(np.abs(x))), fname


def test_backend_choice_is_validated():
    with pytest.raises(ValueError, match="unknown backend 'fortran'"):
        bipedsim.load_model("olensek8", backend="fortran")
