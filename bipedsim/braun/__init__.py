"""braun7 walking (Braun & Goldfarb 2009): the walker plugged into `python -m bipedsim run`.

    SETTINGS, CASES            the settings table and the three gaits (bipedsim/braun/cases.py)
    run(case, settings, model_params, *, steps, duration, on_step, changes) -> WalkResult
    CHANGEABLE                 the settings `changes` (`--at`) may change, at a heel strike

The default contact-release reading is CONTACT_RELEASE_DEFAULT ("desired": the one that
reproduces the paper's gaits; docs/modelling.md).
"""

from .cases import CASES, CHANGEABLE, DEFAULT_RELEASE as CONTACT_RELEASE_DEFAULT, PAPER_SPEED, SETTINGS
from .walker import run

MODEL = "braun7"
SOURCES = {"braun-nominal": "Braun & Goldfarb (2009), Table II, Fig. 4 (nominal gait, 0.88 m/s)",
           "braun-fast": "Braun & Goldfarb (2009), Table II, Fig. 5 (fast gait, 0.96 m/s)",
           "braun-slow": "Braun & Goldfarb (2009), Table II, Fig. 6 (slow gait, 0.6 m/s)"}

__all__ = ["CASES", "CHANGEABLE", "CONTACT_RELEASE_DEFAULT", "MODEL", "PAPER_SPEED", "SETTINGS", "SOURCES", "run"]
