"""olensek8's gait optimizer: controller constants (--vary NAME ...) that minimize the cost of
transport at v_d (bipedsim/optimize.py's search: Nelder-Mead over settled runs).

Its runs are hybrid and event-driven with memory between steps (the between-step adaptation of
eq. 30, the phase switches on contact forces): a run's cost is not a smooth function of the
constants (an event one integrator step earlier, a fall), so the search uses no derivatives.
The speed is the controller's own target v_gait_d, set to --speed and held by a penalty on the
measured settled speed.
"""

from __future__ import annotations

from .. import optimize
from .cases import SETTINGS

SPEED_SETTING = "v_gait_d"
OPTIONS = optimize.SEARCH_OPTIONS


def optimize_case(case: str, settings: dict, model_params: dict, *, speed: float, out, options: dict,
                  vary=()) -> dict:
    """`python -m bipedsim optimize CASE --speed V --vary NAME ... --out F.toml`."""
    from .. import olensek

    return optimize.search_case(olensek, case, settings, model_params, speed=speed, speed_setting=SPEED_SETTING,
                                vary=tuple(vary), options=options, out=out,
                                settings_info={s.name: s for s in SETTINGS})
