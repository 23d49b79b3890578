"""bipedsim runtime: compiled planar biped models, their simulation and analysis.

    import bipedsim
    model = bipedsim.load_model("olensek8", torso_mass=40.0)
    M = model.mass_matrix(q)

The runtime reads only generated/ (C source, serialized CasADi Functions and the
manifest written by `make codegen`); it never imports sympy.
"""

# The version, in this one place: pyproject.toml reads it (dynamic), `python -m bipedsim --version`
# prints it and every run's JSON records it.
__version__ = "0.1.0"

from .generated import StaleModelError  # noqa: E402, model_names
from .model import Model, load_model  # noqa: E402



def cycle(case: str, **settings):
    """The periodic gait of `case` (settings as `--set`): bipedsim.periodic.Cycle (fixed point, period,
    Floquet multipliers); `python -m bipedsim cycle CASE`."""
    from .periodic import cycle as _cycle

    return _cycle(case, **settings)


def run(case: str, steps: int | None = None, duration: float | None = None, **settings):
    """Walk `case` (settings as `--set`, changes=[(TIME, NAME, VALUE)] as `--at`): a bipedsim.api.Walk
    (summary, trajectories, events, plot(out), save(out)); `python -m bipedsim run CASE`."""
    from .api import run as _run

    return _run(case, steps, duration, **settings)


def sweep(case: str, grid: dict | None = None, **options):
    """Walk `case` at every point of `grid` ({NAME: "START:STOP:N" | "V1,V2" | values}) and/or `random=N`
    points in `ranges` ({NAME: (LO, HI)}), in parallel (workers=, dask=), stored in `out` (resume=):
    a pandas.DataFrame, a row a point; `python -m bipedsim sweep CASE` (bipedsim.sweeps.sweep)."""
    from .sweeps import sweep as _sweep

    return _sweep(case, grid, **options)


__all__ = ["Model", "StaleModelError", "__version__", "cycle", "load_model", "model_names", "run", "sweep"]
