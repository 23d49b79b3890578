"""`python -m codegen [--out DIR] [--timings FILE] [MODEL ...]`: regenerate the compiled models.

Writes <model>.c (and its further pieces <model>_part<k>.c: compiled in parallel, and each
again only when it changes), <model>.casadi and manifest.json into generated/, the models in
parallel processes (one per core).  The output is
byte-identical for unchanged inputs (sympy's set iteration depends on the string hash
seed, so the generator re-runs itself with PYTHONHASHSEED=0).  Timings go to --timings
(build/codegen_timings.json by default), which is not part of the generated tree.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import casadi
import sympy

from .export import build_functions, sha256, write_manifest, write_model
from .lagrangian import derive
from .models import SPEC_DIR, discover, is_spec_file

ROOT = Path(__file__).resolve().parent.parent
FORMAT = 2


def fingerprints(models: dict) -> tuple[dict[str, str], dict[str, dict]]:
    """sha256 of each generic codegen source (every codegen file but the per-model spec files:
    adding a model changes none of them), and of each model's own spec files."""
    specs = {name: [Path(m.__file__).resolve() for m in spec.modules] for name, spec in models.items()}
    sources = {str(p.relative_to(ROOT)): sha256(p)
               for p in sorted((ROOT / "codegen").rglob("*.py")) if not is_spec_file(p.resolve())}
    return sources, {name: {str(p.relative_to(ROOT)): sha256(p) for p in files} for name, files in specs.items()}


def extensions(spec) -> list:
    """What a model's control module adds: its export(sxm, function_set) -> metadata."""
    return [spec.control.export] if spec.control is not None else []


def _generate(name: str, out: Path) -> tuple[dict, dict]:
    """One model's files written into out: its manifest entry (files and metadata) and timings."""
    spec = discover()[name]
    t0 = time.perf_counter()
    derivation = derive(spec.model.MODEL)
    t1 = time.perf_counter()
    exported = build_functions(derivation, extensions(spec))
    t2 = time.perf_counter()
    entry = write_model(exported, name, out)
    t3 = time.perf_counter()
    pieces = [f for kind, f in entry["files"].items() if kind.split("_")[0] == "c"]  # the runtime library's C
    return entry, {"derivation_s": t1 - t0, "export_s": t2 - t1, "write_s": t3 - t2,
                   "c_bytes": sum(f["bytes"] for f in pieces), "c_pieces": len(pieces)}


def main(argv=None) -> int:
    if os.environ.get("PYTHONHASHSEED") != "0":
        raise RuntimeError("codegen needs PYTHONHASHSEED=0 (sympy's set order follows the hash seed); "
                           "run `make codegen` or `python -m codegen`")
    ap = argparse.ArgumentParser(prog="python -m codegen", description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", help="models to regenerate, by name (default: every spec found in "
                    "codegen/models/); the others' manifest entries are kept")
    ap.add_argument("--out", type=Path, default=ROOT / "generated")
    ap.add_argument("--timings", type=Path, default=ROOT / "build" / "codegen_timings.json",
                    help="where to write the per-model timings (JSON)")
    args = ap.parse_args(argv)
    models = discover()
    unknown = set(args.models) - set(models)
    if unknown:
        ap.error(f"unknown model(s) {sorted(unknown)}; known: {sorted(models)}")
    args.out.mkdir(parents=True, exist_ok=True)
    manifest_path = args.out / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    sources, specs = fingerprints(models)
    # the runtime's staleness check: files here (but helpers, `_*.py`) are per-model, never "new" to another model
    manifest.update({"format": FORMAT, "spec_dir": str(SPEC_DIR.relative_to(ROOT))})
    manifest.setdefault("models", {})
    timings = {}
    names = args.models or sorted(models)
    # one process per model (each is independent and deterministic under PYTHONHASHSEED=0), one per core
    with ProcessPoolExecutor(max_workers=min(len(names), os.cpu_count() or 1),
                             mp_context=multiprocessing.get_context("fork")) as pool:
        done = dict(zip(names, pool.map(_generate, names, [args.out] * len(names))))
    for name in names:
        entry, timings[name] = done[name]
        entry["spec_files"] = specs[name]
        # what this model was generated from, so that regenerating one model never makes
        # another one look current
        entry["codegen_sources"] = sources
        entry["codegen_hash"] = hashlib.sha256(json.dumps(sources, sort_keys=True).encode()).hexdigest()
        entry["versions"] = {"sympy": sympy.__version__, "casadi": casadi.__version__}
        manifest["models"][name] = entry
        t = timings[name]
        print(f"{name}: derivation {t['derivation_s']:.2f} s, SX and CSE {t['export_s']:.2f} s, C and serialization "
              f"{t['write_s']:.2f} s, {t['c_bytes'] / 1e3:.0f} kB of C in {t['c_pieces']} files")
    write_manifest(args.out, manifest)
    args.timings.parent.mkdir(parents=True, exist_ok=True)
    args.timings.write_text(json.dumps(timings, indent=1))
    return 0


if __name__ == "__main__":
    if os.environ.get("PYTHONHASHSEED") != "0":  # re-run this command with the seed fixed
        os.environ["PYTHONHASHSEED"] = "0"
        os.execv(sys.executable, [sys.executable, "-m", "codegen", *sys.argv[1:]])
    sys.exit(main())
