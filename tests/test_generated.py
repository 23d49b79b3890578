"""generated/: current with the specs, reproducible, and refused when stale."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import bipedsim
from bipedsim import generated

ROOT = Path(__file__).resolve().parent.parent


def test_committed_generated_matches_current_specs():
    """Fast check by the manifest's hashes of every codegen source and spec."""
    for name in generated.model_names():
        assert generated.staleness(name) == [], name


def test_manifest_records_versions_and_hashes():
    m = generated.manifest()
    for entry in m["models"].values():
        assert set(entry["versions"]) == {"sympy", "casadi"}
        assert entry["codegen_sources"] and len(entry["codegen_hash"]) == 64
        assert all(len(h) == 64 for h in entry["spec_files"].values())
        assert {"c_source", "serialized"} <= set(entry["files"])


@pytest.fixture
def generated_copy(tmp_path, monkeypatch):
    copy = tmp_path / "generated"
    shutil.copytree(generated.generated_dir(), copy)
    monkeypatch.setenv("BIPEDSIM_GENERATED", str(copy))
    generated.manifest.cache_clear()
    yield copy
    generated.manifest.cache_clear()


@pytest.mark.parametrize("stale, record, path, current", [
    # a spec edited since generation; the other model stays current
    ("olensek8", "spec_files", "codegen/models/olensek8.py", "braun7"),
    # each model records its own sources: regenerating another one cannot hide it
    ("braun7", "codegen_sources", "codegen/export.py", "olensek8"),
])
def test_a_model_generated_from_other_sources_is_refused(generated_copy, stale, record, path, current):
    manifest = generated_copy / "manifest.json"
    m = json.loads(manifest.read_text())
    m["models"][stale][record][path] = "0" * 64
    manifest.write_text(json.dumps(m))
    with pytest.raises(bipedsim.StaleModelError, match=rf"{stale}.*{path} changed since generation.*make codegen"):
        bipedsim.load_model(stale)
    bipedsim.load_model(current)


def test_edited_c_source_is_refused(generated_copy):
    c = generated_copy / "braun7.c"
    c.write_text(c.read_text() + "\n/* edited */\n")
    with pytest.raises(bipedsim.StaleModelError, match=r"braun7.c was changed after generation"):
        bipedsim.load_model("braun7")


def test_missing_generated_tree(tmp_path, monkeypatch):
    monkeypatch.setenv("BIPEDSIM_GENERATED", str(tmp_path / "nowhere"))
    generated.manifest.cache_clear()
    try:
        with pytest.raises(bipedsim.StaleModelError, match="run `make codegen`"):
            bipedsim.load_model("olensek8")
    finally:
        generated.manifest.cache_clear()


def _codegen(out: Path):
    env = dict(os.environ, PYTHONHASHSEED="0")
    subprocess.run([sys.executable, "-m", "codegen", "--out", str(out), "--timings", str(out.parent / "timings.json")],
                   cwd=ROOT, env=env, check=True, capture_output=True)
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


def test_codegen_is_byte_identical(tmp_path):
    """Two regenerations agree byte for byte, and with the committed generated/."""
    first = _codegen(tmp_path / "a")
    second = _codegen(tmp_path / "b")
    assert first == second
    committed = {p.name: p.read_bytes() for p in sorted((ROOT / "generated").iterdir())}
    assert first == committed


def _imports(path: Path) -> set[str]:
    import ast

    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found


def test_layers_do_not_cross():
    """A walk of each model and the CLI run without sympy; codegen/ never imports the runtime."""
    code = ("import sys; from bipedsim.cli import main; "
            "assert main(['run', 'case3', '--steps', '2', '--quiet']) == 0; "
            "assert main(['run', 'braun-nominal', '--duration', '0.5', '--quiet']) in (0, 3); "
            "assert 'sympy' not in sys.modules, 'sympy imported'")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True)
    for path in (ROOT / "bipedsim").rglob("*.py"):
        assert "sympy" not in _imports(path), path
    for path in (ROOT / "codegen").rglob("*.py"):
        assert "bipedsim" not in _imports(path), path


THROWAWAY_SPEC = '''"""chain3: a throwaway two-link chain on a floating base, to test adding a model."""

from ..multibody import Body, ConstraintSet, Joint, Parameter, PlanarModel

PARAMETERS = (Parameter("link_mass", 1.0, "kg", "each link's mass", "positive"),
              Parameter("link_length", 0.5, "m", "each link's length", "positive"),
              Parameter("link_inertia", 0.02, "kg m^2", "each link's inertia", "nonnegative"),
              Parameter("gravity", 9.81, "m/s^2", "gravitational acceleration", "nonnegative"),
              Parameter("slope_deg", 0.0, "deg", "ground slope", "real"))
s = {p.name: p.symbol for p in PARAMETERS}
link = lambda name, angle, origin, end: Body(name, angle, origin, s["link_mass"], s["link_inertia"],  # noqa: E731
                                             (s["link_length"] / 2, 0), {end: (s["link_length"], 0)})
MODEL = PlanarModel(name="chain3", title="a throwaway two-link chain", convention="horizontal_ccw",
                    coordinates=("x", "y", "a1", "a2"), base=("root", "x", "y"),
                    bodies=(link("first", "a1", "root", "elbow"), link("second", "a2", "elbow", "tip")),
                    joints=(Joint("u1", "first", "second"),), parameters=PARAMETERS,
                    constraint_sets=(ConstraintSet("pinned", (("root", "x"), ("root", "z"))),))
'''


def test_a_model_added_in_new_files_is_found_generated_alone_and_loaded(tmp_path):
    """A fourth model, added as new files in a copy of the checkout: `python -m codegen chain3`
    generates it (only it: the other entries are kept as they were), bipedsim loads it, and the
    existing models are still current."""
    copy = tmp_path / "checkout"
    for part in ("codegen", "bipedsim", "generated"):
        shutil.copytree(ROOT / part, copy / part, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "codegen" / "models" / "chain3.py").write_text(THROWAWAY_SPEC)
    env = dict(os.environ, PYTHONHASHSEED="0", PYTHONPATH=str(copy), BIPEDSIM_BUILD_DIR=str(tmp_path / "build"))
    env.pop("BIPEDSIM_GENERATED", None)
    before = json.loads((copy / "generated" / "manifest.json").read_text())["models"]
    subprocess.run([sys.executable, "-m", "codegen", "chain3", "--timings", str(tmp_path / "timings.json")],
                   cwd=copy, env=env, check=True, capture_output=True)
    after = json.loads((copy / "generated" / "manifest.json").read_text())["models"]
    assert set(after) == set(before) | {"chain3"}
    assert all(after[name] == entry for name, entry in before.items())
    assert set(after["chain3"]["spec_files"]) == {"codegen/models/chain3.py"}
    assert all("chain3" not in path for entry in before.values() for path in entry["spec_files"])
    code = ("import numpy as np, bipedsim; from bipedsim import generated; "
            "assert bipedsim.__file__.startswith(%r), bipedsim.__file__; "
            "m = bipedsim.load_model('chain3'); "
            "assert m.coordinates == ('x', 'y', 'a1', 'a2') and m.inputs == ('u1',), m.coordinates; "
            "M = m.mass_matrix(np.zeros(4)); assert np.allclose(M, M.T) and np.all(np.linalg.eigvalsh(M) > 0); "
            "stale = {n: generated.staleness(n) for n in generated.model_names()}; "
            "assert stale == {n: [] for n in stale}, stale; print(sorted(stale))" % str(copy))
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(sorted(after))


def test_compile_units_keep_callees_with_their_callers():
    """Each library's C is split into at most PIECES files: every function once, a function and
    the functions it calls (a step and its closed loop) in the same file, the pieces of similar
    size and the same for the same functions."""
    import casadi

    from codegen.export import PIECES, compile_units

    for stem in ("braun7", "olensek8"):
        fs = casadi.StringDeserializer((generated.generated_dir() / f"{stem}.casadi").read_text()).unpack()
        units = compile_units(fs)
        assert 2 <= len(units) <= PIECES
        where = {f.name(): k for k, unit in enumerate(units) for f in unit}
        assert sorted(where) == sorted(f.name() for f in fs)
        calls = 0
        for f in fs:
            for g in (f.find_functions() if f.class_name() == "MXFunction" else []):
                if g.name() in where:
                    assert where[g.name()] == where[f.name()], (f.name(), g.name())
                    calls += 1
        assert calls >= 3
        sizes = [sum(f.n_instructions() for f in unit) for unit in units]
        assert max(sizes) < 0.5 * sum(sizes)
        assert [[f.name() for f in u] for u in compile_units(fs)] == [[f.name() for f in u] for u in units]


def test_a_library_of_pieces_rebuilds_only_the_piece_that_changed(tmp_path, monkeypatch):
    import ctypes

    from bipedsim.backend import compile_sources

    monkeypatch.setenv("BIPEDSIM_BUILD_DIR", str(tmp_path / "build"))
    a, b = tmp_path / "lib.c", tmp_path / "lib_part2.c"
    a.write_text("int piece_a(void) { return 1; }\n")
    b.write_text("int piece_b(void) { return 2; }\n")
    lib = compile_sources([a, b])
    assert (ctypes.CDLL(str(lib)).piece_a(), ctypes.CDLL(str(lib)).piece_b()) == (1, 2)
    objects = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "build" / "obj").glob("*.o")}
    assert len(objects) == 2 and compile_sources([a, b]) == lib  # built once
    b.write_text("int piece_b(void) { return 3; }\n")
    again = compile_sources([a, b])
    after = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "build" / "obj").glob("*.o")}
    assert again != lib and len(after) == 3
    assert [k for k in after if k in objects and after[k] == objects[k]] == list(objects)  # both old objects kept
    kept = [k for k in after if k.startswith("lib-")]
    assert len(kept) == 1  # piece a: one object, reused
    assert ctypes.CDLL(str(again)).piece_b() == 3
