"""The generated models: where they live, their manifest, and whether they are current.

The manifest (generated/manifest.json, written by `make codegen`) lists the sha256 of
every codegen source and model spec the C was generated from, and of the generated
files themselves.  Here they are hashed again as plain files; the runtime never
imports the symbolic side.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MANIFEST_FORMAT = 2


class StaleModelError(RuntimeError):
    """The generated code does not match the sources it claims to come from."""


def generated_dir() -> Path:
    return Path(os.environ.get("BIPEDSIM_GENERATED", ROOT / "generated"))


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

    Checks the generated files against their recorded hashes, and, where the codegen
    sources are present (a source checkout), each source the model was generated from
    and its spec files.
    """
    entry, data, gen = model_entry(name), manifest(), generated_dir()
    problems = []
    for kind, f in entry["files"].items():
        path = gen / f["path"]
        if not path.exists():
            problems.append(f"{path} is missing")
        elif _sha256(path) != f["sha256"]:
            problems.append(f"{path} was changed after generation")
    if (ROOT / "codegen").is_dir():
        recorded = dict(entry["codegen_sources"]) | entry["spec_files"]
        for rel, digest in recorded.items():
            path = ROOT / rel
            if not path.exists():
                problems.append(f"{rel} is gone")
            elif _sha256(path) != digest:
                problems.append(f"{rel} changed since generation")
        current = {str(p.relative_to(ROOT)) for p in (ROOT / "codegen").rglob("*.py")}
        specs = {path for e in data["models"].values() for path in e["spec_files"]}
        for rel in sorted(current - set(recorded) - specs):
            problems.append(f"{rel} is new since generation")
    return problems


def check_current(name: str) -> None:
    problems = staleness(name)
    if problems:
        raise StaleModelError(
            f"the generated model {name!r} is stale ({'; '.join(problems)}): run `make codegen`")
