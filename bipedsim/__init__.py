"""bipedsim runtime: compiled planar biped models, their simulation and analysis.

    import bipedsim
    model = bipedsim.load_model("olensek8", torso_mass=40.0)
    M = model.mass_matrix(q)

The runtime reads only generated/ (C source, serialized CasADi Functions and the
manifest written by `make codegen`); it never imports sympy.
"""

from .generated import StaleModelError, model_names
from .model import Model, load_model

__all__ = ["Model", "StaleModelError", "load_model", "model_names"]
