"""Case files: `python -m bipedsim run --config FILE` (and `animate --config FILE`).

A TOML file (read with tomllib) or a run's own settings.json (written by every `--out`):

    case = "case3"            # the case or gait (`python -m bipedsim cases`)
    steps = 20                # run length (optional; either or both, as --steps / --duration)
    duration = 30.0
    at = [[20.0, "v_gait_d=0.9"]]       # --at TIME NAME=VALUE changes (optional)
    [settings]                # any setting or model parameter (`params CASE`), as --set
    kp_step = 0.25
    [params]                  # model parameters may also go here
    torso_mass = 40

settings.json holds the same keys ("settings" and "params" complete, as the run used them), so
feeding it back reproduces the run exactly.  On the command line, --set wins over the file,
--steps / --duration replace the file's, and --at changes are added to the file's.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

KEYS = ("case", "model", "steps", "duration", "at", "settings", "params", "bipedsim")


def load_config(arg) -> dict:
    """{"case", "overrides" (NAME -> value, only those that differ from the case's), "changes"
    [(TIME, NAME, VALUE) strings], "steps", "duration"}; a ValueError names what is wrong."""
    from .cases import settings_table, walker_for
    from .model import load_model

    path = Path(arg)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"--config {arg}: cannot read it ({exc.strerror})") from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"--config {arg}: not valid {'JSON' if path.suffix.lower() == '.json' else 'TOML'} ({exc})") \
            from None
    if not isinstance(data, dict):
        raise ValueError(f"--config {arg}: expected a table of {', '.join(KEYS)}")
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise ValueError(f"--config {arg}: unknown keys {', '.join(unknown)}; allowed: {', '.join(KEYS)}")
    if not isinstance(data.get("case"), str):
        raise ValueError(f"--config {arg}: `case` (a case name, `python -m bipedsim cases`) is missing")
    case = data["case"]
    walker = walker_for(case)
    if "model" in data and data["model"] != walker.MODEL:
        raise ValueError(f"--config {arg}: case {case} is of model {walker.MODEL}, not {data['model']}")
    table = settings_table(case)
    base, _ = table.resolve(case, {})
    defaults = {k: i.default for k, i in load_model(walker.MODEL).parameter_info.items()}
    overrides = {}
    for section, reference in (("settings", base), ("params", defaults)):
        values = data.get(section, {})
        if not isinstance(values, dict):
            raise ValueError(f"--config {arg}: `{section}` must be a table of NAME = VALUE")
        for k, v in values.items():
            if isinstance(v, list):
                v = tuple(v)
            if k in reference and _same(reference[k], v):
                continue  # as the case has it: not an override (and no warning for an unused one)
            overrides[k] = v
    changes = []
    for item in data.get("at", []):
        if not (isinstance(item, (list, tuple)) and len(item) == 2 and isinstance(item[1], str)):
            raise ValueError(f"--config {arg}: `at` takes [TIME, \"NAME=VALUE\"] pairs, got {item!r}")
        name, sep, value = item[1].partition("=")
        if not sep:
            raise ValueError(f"--config {arg}: `at` takes [TIME, \"NAME=VALUE\"] pairs, got {item!r}")
        changes.append((repr(item[0]) if isinstance(item[0], float) else str(item[0]), name.strip(), value.strip()))
    length = {}
    for key in ("steps", "duration"):
        v = data.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise ValueError(f"--config {arg}: `{key}` must be a number, got {v!r}")
        length[key] = v
    if length["steps"] is not None and int(length["steps"]) != length["steps"]:
        raise ValueError(f"--config {arg}: `steps` must be an integer, got {length['steps']!r}")
    if length["steps"] is not None:
        length["steps"] = int(length["steps"])
    return {"case": case, "overrides": overrides, "changes": changes, **length}


def _same(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return str(a) == str(b)
    try:
        return float(a) == float(b)
    except (TypeError, ValueError):
        return False


def run_record(case: str, steps, duration, changes) -> dict:
    """What settings.json adds to the settings for `--config` to repeat the run."""
    return {"case": case, "steps": steps, "duration": duration, "at": [[t, f"{n}={v}"] for t, n, v in changes]}
