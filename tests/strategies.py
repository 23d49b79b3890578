"""Hypothesis strategies for bipedsim's settings and model parameters, within their documented bounds.

A setting's bounds are its domain and `limits` (bipedsim/settings.py, the walkers' cases.py); a
model parameter's its domain and the physical bounds of bipedsim/model.py (a mass centre within
its segment, braun7's within the foot, a slope within +-45 deg).  Most domains are open ended
("positive", "real"): there a value is drawn around the case's own (a factor of 2**[-SPREAD,
SPREAD] for a positive one, +- a unit-sized span for a real one), so that the draws stay where a
researcher scanning the settings would look, and reach the documented limits where there are any.
"""

from __future__ import annotations

import math

from hypothesis import strategies as st

from bipedsim.cases import settings_table, walker_for
from bipedsim.model import SLOPE_LIMIT_DEG

SPREAD = 1.5  # positive values: case value * 2**[-SPREAD, SPREAD]
# real values: case value +- max(half its size, this span of its unit)
REAL_SPAN = {"rad": 0.3, "m": 0.1, "m/s": 0.3, "deg": 10.0, "N m/rad": 20.0, "N m s/rad": 5.0, "N": 50.0,
             "s": 0.5, "-": 0.5, "m|rad": 1e-5}
# settings whose cost grows with the value: drawn in a cheaper part of their documented range
CHEAP = {"stall_time": (0.2, 4.0), "push_start": (0.0, 2.0)}
PARAM_SPREAD = 1.0  # model parameters: default * 2**[-1, 1]


def _positive(center: float, lo: float = 0.0, hi: float = math.inf):
    base = center if center > 0 else 1.0
    return st.floats(-SPREAD, SPREAD).map(lambda e: min(max(base * 2.0**e, lo), hi)).filter(lambda v: v > 0)


def _real(center: float, unit: str):
    span = max(0.5 * abs(center), REAL_SPAN.get(unit, 0.5))
    return st.floats(center - span, center + span, allow_nan=False, allow_infinity=False)


def setting_values(setting, value):
    """Values of one Setting around `value` (the case's), within its domain and limits."""
    domain = setting.domain
    choices = domain.split("|") if "|" in domain else [domain]
    words = [c for c in choices if c not in ("positive", "nonnegative", "real")]
    numeric = [c for c in choices if c in ("positive", "nonnegative", "real")]
    out = [st.sampled_from(words)] if words else []
    if numeric:
        center = value if isinstance(value, (int, float)) else float(setting.default) \
            if isinstance(setting.default, (int, float)) else 1.0
        kind = numeric[0]
        if setting.name in CHEAP:
            lo, hi = CHEAP[setting.name]
            num = st.floats(lo, hi).filter(lambda v: kind != "positive" or v > 0)
        elif setting.limits is not None:
            lo, hi = setting.limits
            if kind == "positive":  # (lo, hi], log-uniform: tolerances span decades
                num = st.floats(math.log10(max(lo, 1e-14)), math.log10(hi)).map(lambda e: 10.0**e)
            else:
                num = st.floats(lo, hi)
        elif isinstance(setting.default, int) and not isinstance(setting.default, bool):
            num = st.integers(1 if kind == "positive" else 0, max(4, 2 * int(setting.default)))
        elif kind == "positive":
            num = _positive(float(center))
        elif kind == "nonnegative":
            num = st.one_of(st.just(0.0), _positive(float(center)))
        else:
            num = _real(float(center), setting.unit)
        out.append(num)
    return st.one_of(*out)


def parameter_values(name: str, info, defaults: dict):
    """Values of one model parameter within its domain and physical bounds (given the defaults)."""
    if name == "slope_deg":
        return st.floats(-SLOPE_LIMIT_DEG, SLOPE_LIMIT_DEG)
    seg = name.removesuffix("_com")
    if seg != name and f"{seg}_length" in defaults:  # within the segment (of its default length)
        return st.floats(0.0, 1.0).map(lambda f: f * defaults[f"{seg}_length"])
    if name in ("foot_com_along", "foot_com_normal"):
        lo, hi = ((-defaults["foot_heel"], defaults["foot_toe"]) if name == "foot_com_along"
                  else (-defaults["ankle_height"], defaults["ankle_height"]))
        return st.floats(lo, hi)
    scaled = st.floats(-PARAM_SPREAD, PARAM_SPREAD).map(lambda e: info.default * 2.0**e)
    if info.domain == "nonnegative":
        return st.one_of(st.just(0.0), scaled)
    return scaled


def fmt(v) -> str:
    """A --set value: floats exactly (repr), words as they are."""
    return repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


@st.composite
def assignments(draw, case: str, max_settings: int = 5, max_params: int = 2) -> dict:
    """Several settings of `case` at once, and some model parameters: NAME -> value."""
    table = settings_table(case)
    values, _ = table.resolve(case, {})
    names = sorted(table.settings)
    chosen = draw(st.lists(st.sampled_from(names), min_size=1, max_size=max_settings, unique=True))
    out = {k: draw(setting_values(table.settings[k], values[k])) for k in chosen}
    params = table.model_parameters
    defaults = {k: i.default for k, i in params.items()}
    for k in draw(st.lists(st.sampled_from(sorted(params)), max_size=max_params, unique=True)):
        out[k] = draw(parameter_values(k, params[k], defaults))
    return out


def run_length(case: str, long: bool):
    """--steps and/or --duration: short ones (a few steps, a second or two)."""
    olensek = walker_for(case).MODEL == "olensek8"
    steps = st.integers(1, 8 if long else 3)
    duration = st.floats(0.01, 4.0 if long else (1.5 if olensek else 1.0))
    return st.one_of(steps.map(lambda n: ["--steps", str(n)]), duration.map(lambda d: ["--duration", repr(d)]),
                     st.tuples(steps, duration).map(lambda p: ["--steps", str(p[0]), "--duration", repr(p[1])]))
