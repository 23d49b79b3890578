"""Normal human walking as data, and the comparison of a run's settled gait cycle with it.

Source: shared/HUMAN_GAIT.md, which quotes D. A. Winter, *The Biomechanics and Motor
Control of Human Gait* (1991) and *Biomechanics and Motor Control of Human Movement*
(4th ed., 2009); J. Perry & J. M. Burnfield, *Gait Analysis* (2nd ed., 2010); C. Kirtley,
*Clinical Gait Analysis* (2006): healthy adults on level ground at 1.2-1.4 m/s.

Every quantity is of one leg (the left) over its gait cycle, 0 % at its initial contact
(the walker's left-foot strike: a toe or a heel strike) to 100 % at the next; the angles and
moments are its walker's (`clinical` of the walker interface):

* angles in degrees, clinical signs: hip flexion (thigh against the upper body), knee
  flexion, ankle dorsiflexion positive;
* ground reaction of the foot in body weights (vertical up, horizontal forward: braking
  negative);
* internal joint moments in N m per kg of body mass, extensor positive (Winter's sense):
  ankle plantarflexor, knee extensor, hip extensor positive.

Each quantity lists events (percent of the cycle, band low..high).  Where the table gives
one value ("≈ 0", "+10") the band is that value ± `APPROX_HALF_WIDTH` of its unit; events
marked "derived" are not in the table but follow from it (a foot off the ground carries
no force; the unloaded limb's moments are small).  The band's mid-line over the cycle is
piecewise linear through the events' mid values, periodic (100 % joins 0 %).
docs/modelling.md, "Measuring against human walking", gives every choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .analysis import last_cycle
from .walking import WalkResult

SOURCE = ("shared/HUMAN_GAIT.md: Winter (1991, 2009), Perry & Burnfield (2010), Kirtley (2006); "
          "normal adult walking at 1.2-1.4 m/s")
APPROX_HALF_WIDTH = {"deg": 5.0, "BW": 0.05, "N m/kg": 0.2}
NOTE = ("forefoot (toe-first) walkers, as olensek8 by design, land with 10-20 deg of knee flexion and stay "
        "plantarflexed; their knee and hip patterns and the two force humps remain those of normal walking")
TABLE, DERIVED = "table", "derived"


@dataclass(frozen=True)
class GaitEvent:
    name: str
    percent: float  # of the gait cycle
    low: float
    high: float
    source: str = TABLE  # "table" (HUMAN_GAIT.md), or "derived" (follows from it; see the module's doc)

    @property
    def mid(self) -> float:
        return 0.5 * (self.low + self.high)


@dataclass(frozen=True)
class Quantity:
    label: str
    unit: str
    events: tuple[GaitEvent, ...]
    ceiling: float | None = None  # no sample above this (vertical force: 1.3 BW)

    def mid_line(self, percent) -> np.ndarray:
        """The band's mid-line at `percent` (any values; the line is periodic over 100 %)."""
        return self.line(percent, "mid")

    def line(self, percent, which: str = "mid") -> np.ndarray:
        """Piecewise linear through the events' `which` ("low", "mid", "high"), periodic over 100 %."""
        ev = sorted(self.events, key=lambda e: e.percent)
        x = [ev[-1].percent - 100.0] + [e.percent for e in ev] + [ev[0].percent + 100.0]
        y = [getattr(e, which) for e in (ev[-1], *ev, ev[0])]
        return np.interp(np.mod(np.asarray(percent, dtype=float), 100.0), x, y)


def _approx(name, percent, value, unit, source=TABLE):
    return GaitEvent(name, percent, value - APPROX_HALF_WIDTH[unit], value + APPROX_HALF_WIDTH[unit], source)


def _zero(name, percent):
    """A force that is zero by definition (the foot just touching, or off the ground)."""
    return GaitEvent(name, percent, 0.0, 0.0, DERIVED)


# HUMAN_GAIT.md's tables.  Percent: the table's own timing where a cell gives one (the middle
# of its range), else its column's: contact 0, loading 12, mid/late stance 45, toe-off 60.
NORMAL_WALKING: dict[str, Quantity] = {
    "hip_flexion": Quantity("hip flexion", "deg", (
        GaitEvent("contact", 0.0, 25.0, 30.0),
        GaitEvent("loading", 12.0, 20.0, 25.0),
        GaitEvent("peak extension", 52.5, -20.0, -10.0),
        _approx("toe-off", 60.0, 0.0, "deg"),
        GaitEvent("swing peak", 85.0, 30.0, 35.0),
    )),
    "knee_flexion": Quantity("knee flexion", "deg", (
        GaitEvent("contact", 0.0, 0.0, 5.0),
        GaitEvent("loading peak", 15.0, 15.0, 20.0),
        GaitEvent("stance minimum", 40.0, 3.0, 8.0),
        GaitEvent("toe-off", 60.0, 35.0, 40.0),
        GaitEvent("swing peak", 71.5, 60.0, 65.0),
    )),
    "ankle_dorsiflexion": Quantity("ankle dorsiflexion", "deg", (
        _approx("contact", 0.0, 0.0, "deg"),
        GaitEvent("loading", 7.0, -7.0, -5.0),
        _approx("mid/late stance", 45.0, 10.0, "deg"),
        GaitEvent("toe-off (peak plantarflexion)", 62.0, -20.0, -15.0),
        _approx("mid-swing", 80.0, 0.0, "deg"),
    )),
    "vertical_force": Quantity("vertical ground force", "BW", (
        _zero("contact", 0.0),
        GaitEvent("first peak (loading)", 13.5, 1.1, 1.2),
        GaitEvent("valley (midstance)", 30.0, 0.7, 0.8),
        GaitEvent("second peak (push-off)", 47.5, 1.1, 1.2),
        _zero("toe-off", 60.0),
    ), ceiling=1.3),
    "horizontal_force": Quantity("horizontal ground force", "BW", (
        _zero("contact", 0.0),
        GaitEvent("braking peak", 12.5, -0.2, -0.15),
        _approx("zero crossing (midstance)", 30.0, 0.0, "BW"),
        GaitEvent("propulsion peak", 50.0, 0.15, 0.2),
        _zero("toe-off", 60.0),
    )),
    "ankle_moment": Quantity("ankle plantarflexor moment", "N m/kg", (
        _approx("contact", 0.0, 0.0, "N m/kg", DERIVED),
        GaitEvent("plantarflexor peak", 47.5, 1.4, 1.6),
        _approx("toe-off", 60.0, 0.0, "N m/kg", DERIVED),
    )),
    "knee_moment": Quantity("knee extensor moment", "N m/kg", (
        _approx("contact", 0.0, 0.0, "N m/kg", DERIVED),
        GaitEvent("extensor peak", 13.5, 0.4, 0.8),
        _approx("toe-off", 60.0, 0.0, "N m/kg", DERIVED),
    )),
    "hip_moment": Quantity("hip extensor moment", "N m/kg", (
        GaitEvent("extensor peak", 7.5, 0.6, 1.0),
        GaitEvent("flexor peak", 50.0, -1.0, -0.6),
        _approx("mid-swing", 80.0, 0.0, "N m/kg", DERIVED),
    )),
}
# HUMAN_GAIT.md's timing, percent of the cycle (a walker may compare its double support with its
# paper's instead: its DOUBLE_SUPPORT_BAND)
TOE_OFF_PERCENT = (60.0, 62.0)
DOUBLE_SUPPORT_PERCENT = (10.0, 12.0)


def body_mass(result: WalkResult) -> float:
    return result.extra["weight"] / result.params["gravity"]


def joint_quantities(result: WalkResult, side: str = "left") -> dict[str, np.ndarray] | None:
    """The NORMAL_WALKING quantities of one leg at every sample of the run (their units, signs), from
    its walker's clinical angles and moments (None: a walker without them)."""
    from .walkers import walker_of_model

    a = walker_of_model(result.model).clinical(result, side)
    if a is None:
        return None
    f = {"left": 0, "right": 2}[side]
    W, m = result.extra["weight"], body_mass(result)
    return {"hip_flexion": a["hip_flexion"], "knee_flexion": a["knee_flexion"],
            "ankle_dorsiflexion": a["ankle_dorsiflexion"],
            "vertical_force": result.forces[:, f + 1] / W, "horizontal_force": result.forces[:, f] / W,
            "ankle_moment": a["ankle_moment"] / m, "knee_moment": a["knee_moment"] / m, "hip_moment": a["hip_moment"] / m}


def cycle_percent(t: np.ndarray) -> np.ndarray:
    return 100.0 * (t - t[0]) / (t[-1] - t[0])


def rms_distance(percent: np.ndarray, values: np.ndarray, line: np.ndarray) -> float:
    """RMS of values - line over the cycle, trapezoid-weighted in percent (samples at one instant weigh 0)."""
    w = np.zeros_like(percent)
    d = np.diff(percent)
    w[:-1] += d / 2
    w[1:] += d / 2
    return float(np.sqrt(np.sum(w * (values - line) ** 2) / np.sum(w)))


def interval_percent(percent: np.ndarray, mask: np.ndarray) -> float:
    """The share of the cycle (percent) between consecutive samples that both satisfy mask."""
    both = mask[:-1] & mask[1:]
    return float(np.sum(np.diff(percent)[both]))


def value_at(percent: np.ndarray, values: np.ndarray, p: float) -> float:
    """values at cycle percent p, linear between samples; at an instant recorded twice (an
    event: the samples before and after it) the later sample's value."""
    i = int(np.searchsorted(percent, p, side="right")) - 1
    if i < 0:
        return float(values[0])
    if i >= len(percent) - 1 or percent[i] == p:
        return float(values[min(i, len(values) - 1)])
    a = (p - percent[i]) / (percent[i + 1] - percent[i])
    return float((1 - a) * values[i] + a * values[i + 1])


def local_maxima(v: np.ndarray) -> list[int]:
    """Samples above the previous one and not below the next, a plateau counted once (at its start)."""
    peaks = []
    i = 1
    while i < len(v) - 1:
        j = i
        while j < len(v) - 1 and v[j + 1] == v[j]:
            j += 1  # a plateau i..j
        if v[i] > v[i - 1] and j < len(v) - 1 and v[j] > v[j + 1]:
            peaks.append(i)
        i = j + 1
    return peaks


def force_humps(values: np.ndarray, percent: np.ndarray) -> dict:
    """The two humps and the valley of a force over a stance (samples at cycle `percent`): the
    highest local maximum in the first half of the stance's time, the highest in the second
    half, and the minimum between them; a half without a local maximum gives None there."""
    v, x = np.asarray(values, dtype=float), np.asarray(percent, dtype=float)
    peaks = local_maxima(v)
    middle = 0.5 * (x[0] + x[-1])
    halves = [[i for i in peaks if x[i] < middle], [i for i in peaks if x[i] >= middle]]
    best = [max(h, key=lambda i: v[i]) if h else None for h in halves]
    out = {"n_local_maxima": len(peaks)}
    for key, i in zip(("first", "second"), best):
        out[key], out[f"{key}_percent"] = (float(v[i]), float(x[i])) if i is not None else (None, None)
    out["valley"] = out["valley_percent"] = None
    if None not in best:
        a, b = best
        k = a + int(np.argmin(v[a:b + 1]))
        out["valley"], out["valley_percent"] = float(v[k]), float(x[k])
    return out


def compare_cycle(percent: np.ndarray, values: dict[str, np.ndarray], stance: np.ndarray | None = None) -> dict:
    """Each quantity of `values` (one cycle, at `percent`) against NORMAL_WALKING: its value at
    every event (`value_at`), the band, whether inside, and the RMS distance to the
    band's mid-line.  `stance` (the foot's contact mask) adds the vertical force's humps."""
    out = {}
    for name, v in values.items():
        ref = NORMAL_WALKING[name]
        events = []
        for e in ref.events:
            model = value_at(percent, v, e.percent)
            events.append({"event": e.name, "percent": e.percent, "band": [e.low, e.high], "mid": e.mid,
                           "source": e.source, "model": model, "inside": bool(e.low <= model <= e.high)})
        q = {"unit": ref.unit, "label": ref.label, "events": events,
             "rms_to_mid_line": rms_distance(percent, v, ref.mid_line(percent)),
             "model_min": float(np.min(v)), "model_max": float(np.max(v))}
        if ref.ceiling is not None:
            q["ceiling"] = ref.ceiling
            q["above_ceiling"] = bool(np.max(v) > ref.ceiling)
        if name == "vertical_force" and stance is not None and stance.any():
            q["humps"] = force_humps(v[stance], percent[stance])
        out[name] = q
    return out


def compare(result: WalkResult) -> dict | None:
    """The last full gait cycle of the left leg against normal walking; None without one."""
    if len([s for s in result.extra.get("strikes", []) if s["leg"] == "left"]) < 2:
        return None
    quantities = joint_quantities(result)
    if quantities is None:  # a walker without clinical joint angles
        return None
    cyc = last_cycle(result)
    pct = cycle_percent(result.t[cyc])
    values = {k: v[cyc] for k, v in quantities.items()}
    contact = result.extra["in_contact"][cyc]
    ds = contact[:, 0] & contact[:, 1]
    off = np.flatnonzero(contact[:-1, 0] & ~contact[1:, 0])  # the left foot's last contact sample
    stance = contact[:, 0] & (np.arange(len(pct)) <= (off[0] if off.size else len(pct)))  # not the next contact
    from .walkers import walker_of_model

    ds_ref = walker_of_model(result.model).DOUBLE_SUPPORT_BAND or DOUBLE_SUPPORT_PERCENT
    return {
        "source": SOURCE,
        "note": NOTE,
        "cycle": {"t_start": float(result.t[cyc][0]), "t_end": float(result.t[cyc][-1]),
                  "from": "left foot's initial contact to its next",
                  "moments": "internal, extensor positive (ankle plantarflexor, knee extensor, hip extensor)"},
        "timing": {
            "toe_off_percent": float(pct[off[0]]) if off.size else math.nan, "toe_off_band": list(TOE_OFF_PERCENT),
            "double_support_percent": interval_percent(pct, ds) / 2, "double_support_band": list(ds_ref),
        },
        "quantities": compare_cycle(pct, values, stance),
    }
