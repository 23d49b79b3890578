"""The generated models: where they live, their manifest, and whether they are current.

The manifest (generated/manifest.json, written by `make codegen`) lists the sha256 of
every codegen source and model spec the C was generated from, and of the generated
files themselves.  Here they are hashed again as plain files; the runtime never
imports the symbolic side.

Where they live: in a source checkout, generated/ beside bipedsim/; in an installed wheel,
bipedsim/generated_models/ (setup.py maps the checkout's generated/ there at build time,
after checking it is current).  A wheel carries no codegen sources, so there the staleness
check can only compare the generated files with the manifest's hashes; the comparison with
the sources was made when the wheel was built.  This module imports only the standard
library: setup.py loads it on its own for that build-time check.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import cache
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
ROOT = PACKAGE.parent  # the checkout (in an installed wheel: site-packages, which is not ours)
INSTALLED_GENERATED = PACKAGE / "generated_models"  # a wheel's copy of generated/
MANIFEST_FORMAT = 2
WHEEL_CHECK = ("generated files against the manifest only: an installed wheel carries no codegen sources "
               "(they were checked when the wheel was built)")


class StaleModelError(RuntimeError):
    """The generated code does not match the sources it claims to come from."""


def installed() -> bool:
    """True when running from an installed wheel (its own generated_models/), False in a checkout."""
    return INSTALLED_GENERATED.is_dir()


def generated_dir() -> Path:
    if os.environ.get("BIPEDSIM_GENERATED"):
        return Path(os.environ["BIPEDSIM_GENERATED"])
    return INSTALLED_GENERATED if installed() else ROOT / "generated"


def source_check() -> str:
    """What staleness() compares: with the codegen sources (a checkout), or the files only (a wheel)."""
    if installed() or not (ROOT / "codegen").is_dir():
        return WHEEL_CHECK if installed() else "generated files against the manifest only: no codegen/ here"
    return "generated files and codegen sources against the manifest"


def _sha256(path: Path) -> str:
    """sha256 of a file, computed once per (path, size, modification time) in a process."""
    st = path.stat()
    return _sha256_of(str(path), st.st_size, st.st_mtime_ns)


@cache
def _sha256_of(path: str, size: int, mtime_ns: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@cache
def manifest() -> dict:
    path = generated_dir() / "manifest.json"
    if not path.exists():
        raise StaleModelError(f"no generated models at {path.parent}: run `make codegen`")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise StaleModelError(f"cannot read {path} ({exc.__class__.__name__}: {exc}): run `make codegen`") from None
    except json.JSONDecodeError as exc:
        raise StaleModelError(f"{path} is corrupt (not JSON: {exc}): run `make codegen`") from None
    if not isinstance(data, dict) or not isinstance(data.get("models"), dict):
        raise StaleModelError(f"{path} is corrupt (no 'models' table): run `make codegen`")
    if data.get("format") != MANIFEST_FORMAT:
        raise StaleModelError(
            f"{path} has format {data.get('format')!r}, this runtime reads {MANIFEST_FORMAT}: run `make codegen`")
    if "spec_dir" not in data:
        raise StaleModelError(f"{path} predates model discovery (no 'spec_dir'): run `make codegen`")
    return data


def model_names() -> list[str]:
    return sorted(manifest()["models"])


def model_entry(name: str) -> dict:
    models = manifest()["models"]
    if name not in models:
        raise ValueError(f"unknown model {name!r}; the generated models are {sorted(models)}")
    return models[name]


def staleness(name: str) -> list[str]:
    """Why the generated model `name` is out of date ([] when it is current).

    Checks the generated files against their recorded hashes, and, in a source checkout
    (not in an installed wheel, which has no codegen sources: see source_check()), each
    source the model was generated from and its spec files.
    """
    entry, data, gen = model_entry(name), manifest(), generated_dir()
    problems = []
    for kind, f in entry["files"].items():
        path = gen / f["path"]
        if not path.exists():
            problems.append(f"{path} is missing")
        elif _sha256(path) != f["sha256"]:
            problems.append(f"{path} was changed after generation")
    if not installed() and (ROOT / "codegen").is_dir():
        recorded = dict(entry["codegen_sources"]) | entry["spec_files"]
        for rel, digest in recorded.items():
            path = ROOT / rel
            if not path.exists():
                problems.append(f"{rel} is gone")
            elif _sha256(path) != digest:
                problems.append(f"{rel} changed since generation")
        # a new generic source is news to every model; a new spec file (another model's) to none
        spec_dir = ROOT / data["spec_dir"]
        current = {str(p.relative_to(ROOT)) for p in (ROOT / "codegen").rglob("*.py")
                   if not (p.parent == spec_dir and not p.name.startswith("_"))}
        for rel in sorted(current - set(recorded)):
            problems.append(f"{rel} is new since generation")
    return problems


def check_current(name: str) -> None:
    problems = staleness(name)
    if problems:
        raise StaleModelError(
            f"the generated model {name!r} is stale ({'; '.join(problems)}): run `make codegen`")


def provenance(name: str) -> dict:
    """What a run's JSON records of the code it ran: bipedsim's version and the generated model's digests."""
    from . import __version__

    path = generated_dir() / "manifest.json"
    entry = model_entry(name)
    return {"version": __version__, "generated_model": name, "manifest_sha256": _sha256(path),
            "codegen_hash": entry["codegen_hash"],
            "files_sha256": {kind: f["sha256"] for kind, f in sorted(entry["files"].items())},
            "staleness_check": source_check()}
