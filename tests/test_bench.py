"""The benchmark measures what it claims: the C loop runs the same function as Python."""

import numpy as np
import pytest

import bipedsim
from bipedsim.backend import compiler, shared_library
from bipedsim.bench import _harness, c_loop_ns, median_time

pytestmark = pytest.mark.skipif(compiler() is None, reason="needs a C compiler")


@pytest.mark.parametrize("name, fname", [("olensek8", "constrained_dynamics_left_stance"),
                                         ("braun7", "forward_dynamics")])
def test_c_harness_computes_the_python_values(tmp_path, name, fname):
    model = bipedsim.load_model(name)
    rng = np.random.default_rng(0)
    args = {"q": rng.uniform(-1, 1, model.n), "qd": rng.normal(0, 1, model.n), "u": rng.normal(0, 5, model.m),
            "p": model.p}
    f = model.functions[fname]
    from bipedsim.generated import model_entry

    spec = model_entry(name)["functions"][fname]
    inputs = [args[k] for k, _ in spec["inputs"]]
    ns, values = c_loop_ns(_harness(tmp_path), shared_library(name), spec["symbol"], inputs, 10)
    assert ns > 0
    np.testing.assert_allclose(values, np.ravel(f(*inputs)[0], order="F"), rtol=1e-13, atol=1e-13)


def test_median_time_counts_calls():
    calls = []
    median_time(lambda: calls.append(1), reps=10, batches=3)
    assert len(calls) == 1 + 30
