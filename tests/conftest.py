import numpy as np
import pytest

import bipedsim

MODEL_NAMES = ("olensek8", "braun7")


@pytest.fixture(scope="session", params=MODEL_NAMES)
def model(request):
    return bipedsim.load_model(request.param)


def random_state(model, rng):
    """A random configuration and velocity: angles anywhere, base near standing height."""
    q = rng.uniform(-np.pi, np.pi, model.n)
    for k, name in enumerate(model.coordinates):
        if name in ("xH", "x"):
            q[k] = rng.uniform(-2, 2)
        elif name in ("zH", "y"):
            q[k] = rng.uniform(0.5, 1.5)
    return q, rng.normal(0, 2, model.n)
