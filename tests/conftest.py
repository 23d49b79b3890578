import numpy as np
import pytest

import bipedsim
from bipedsim.walkers import walker_of_model, walkers

MODEL_NAMES = tuple(walkers())  # every model with a registered walker


def tables(model):
    """The per-model tables kept beside its walker (bipedsim.walkers.ModelTables)."""
    return walker_of_model(model.name).TABLES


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


# --- hypothesis (issue #15): the default suite's seeded draws, and `make fuzz`'s long ones ----------------
import os  # noqa: E402
from pathlib import Path  # noqa: E402

from hypothesis import HealthCheck, settings  # noqa: E402
from hypothesis.database import DirectoryBasedExampleDatabase  # noqa: E402

# the default suite: the same draws every run (derandomized, no database); failures found by make fuzz
# are replayed as explicit @examples
settings.register_profile("default", derandomize=True, deadline=None, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
# make fuzz: random draws; what fails is kept in tests/hypothesis-db (committed) and replayed first
settings.register_profile("fuzz", database=DirectoryBasedExampleDatabase(Path(__file__).parent / "hypothesis-db"),
                          deadline=None, print_blob=True, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("fuzz" if os.environ.get("BIPEDSIM_FUZZ") == "1" else "default")
