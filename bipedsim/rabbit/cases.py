"""rabbit settings: the HZD gait (Bezier coefficients or the symmetric design they default to),
the feedback, the falls and the start.  `python -m bipedsim params rabbit` lists them."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..settings import TOLERANCE, Setting, init_from_setting
from . import gait

GAIT = "gait (symmetric design)"
BEZIER = "virtual constraints (Bezier coefficients)"
CTRL = "feedback"
SIM = "simulation"
INIT = "initial state"
OUTPUTS = ("torso", "stance_knee", "swing_leg", "swing_knee")

SETTINGS = [
    Setting("theta_minus", 0.25, "rad", "stance leg angle at impact (toe->hip from vertical)",
            "positive", GAIT),
    Setting("theta_plus", "auto", "rad", "stance leg angle at the step's start (s = 0); auto: -theta_minus",
            "real|auto", GAIT),
    Setting("torso_lean", 0.05, "rad", "torso angle, forward > 0", "real", GAIT),
    Setting("stance_knee", 0.3, "rad", "knee flexion of the stance leg and of the swing leg at its ends",
            "real", GAIT),
    Setting("swing_lift", 0.6, "rad", "extra swing-knee flexion in mid-swing (foot clearance)", "real", GAIT),
    *(Setting(f"alpha_{o}_{k}", "auto", "rad", f"Bezier coefficient {k} of the {o.replace('_', ' ')} output; "
              "auto: the symmetric design", "real|auto", BEZIER) for o in OUTPUTS for k in range(gait.DEGREE + 1)),
    Setting("omega", 20.0, "rad/s", "output bandwidth: K_P = omega^2, K_D = 2 zeta omega", "positive", CTRL),
    Setting("zeta", 1.0, "-", "output damping ratio", "positive", CTRL),
    Setting("handover", "torques", "-", "at a step start: torques continuous (each step starts on y = 0) "
            "or the plain virtual constraints", "torques|none", CTRL),
    Setting("T_blend", 0.05, "s", "time constant of the hand-over", "positive", CTRL),
    Setting("cond_min", 1e-4, "-", "smallest allowed min|R_ii|/max|R_ii| of the decoupling matrix",
            "positive", CTRL),
    Setting("mu", 0.6, "-", "friction coefficient: the stance toe slips beyond it (a fall)", "positive", SIM),
    Setting("z_fall", 0.5, "m", "the hip below this height is a fall", "positive", SIM),
    Setting("roll_back", 0.2, "rad", "the stance leg rotating back this far past theta_plus is a fall",
            "positive", SIM),
    Setting("overrun", 0.3, "rad", "the stance leg passing theta_minus by this much without an impact is a fall",
            "positive", SIM),
    Setting("rtol", 1e-8, "-", "integrator relative tolerance", "positive", SIM, TOLERANCE),
    Setting("atol", 1e-10, "-", "integrator absolute tolerance", "positive", SIM, TOLERANCE),
    Setting("init_theta_dot", 1.2, "rad/s", "stance leg angular rate at the start (on the gait's posture at "
            "s = 0, the left leg standing)", "positive", INIT),
    init_from_setting("the gait's posture at s = 0 with init_theta_dot", INIT),
]
CHANGEABLE: tuple[str, ...] = ()  # no --at changes yet (the walker refuses them)
GAIT_FILE = Path(__file__).with_name("optimized_gait.toml")  # `optimize rabbit-symmetric --speed 0.75` wrote it


def _optimized() -> dict:
    """The settings of the committed optimized gait (its case file's [settings])."""
    return tomllib.loads(GAIT_FILE.read_text())["settings"]


CASES = {"rabbit": _optimized(), "rabbit-symmetric": {}}  # the optimized gait; the hand-made one it started from


def alphas(s: dict) -> dict[str, float]:
    """The Bezier coefficients of settings s: each `auto` one from the symmetric design."""
    design = gait.symmetric(s["theta_minus"], s["torso_lean"], s["stance_knee"], s["swing_lift"])
    return {k: (design[k] if s[k] == "auto" else s[k]) for k in design}


def theta_plus(s: dict) -> float:
    """The stance leg angle at s = 0: the setting, or (auto) the symmetric gait's -theta_minus."""
    return -s["theta_minus"] if s["theta_plus"] == "auto" else s["theta_plus"]
