"""Packaging (issue #16): the wheel and sdist of `python -m build`, installed as a user installs them.

The slow test builds both, installs the wheel (a real install: its dependencies from the package
index, through pip's cache) into a fresh virtual environment outside the checkout, and from a
temporary directory walks case3 and braun-nominal a few steps: the numbers equal the checkout's,
with a C compiler (libraries compiled on first use into the user cache) and without one (CasADi's
virtual machine, to 1e-9).  .ci/run runs it after the default suite.  The fast tests check the
checkout side: the version, and what every run's JSON records of the code it ran.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import time
import zipfile
from pathlib import Path

import pytest

import bipedsim
from bipedsim.generated import _sha256, generated_dir, installed, manifest

ROOT = Path(__file__).resolve().parent.parent
RUNS = {"case3": ["--steps", "3"], "braun-nominal": ["--duration", "1.5"]}
TIMING = {"wall_time", "setup_time", "realtime_factor"}  # differ from run to run


def _env(**kw) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("BIPEDSIM_") and k not in ("CC", "PYTHONPATH")}
    return env | kw


def _walk(python: str, cwd: Path, env: dict) -> dict[str, dict]:
    out = {}
    for case, length in RUNS.items():
        js = cwd / f"{case}-{len(list(cwd.glob('*.json')))}.json"
        proc = subprocess.run([python, "-m", "bipedsim", "run", case, *length, "--quiet", "--json", str(js)],
                              cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, proc.stderr
        out[case] = json.loads(js.read_text())
    return out


def _compare(a, b, rtol: float, path: str = "") -> list[str]:
    """Where two summaries differ (timings and the staleness-check description aside)."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{path}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a if k not in TIMING and k != "staleness_check" for d in _compare(a[k], b[k], rtol, f"{path}/{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _compare(x, y, rtol, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float) and not isinstance(a, bool):
        return [] if abs(a - b) <= rtol * max(1.0, abs(a)) else [f"{path}: {a!r} != {b!r}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


# --- the checkout (fast) -------------------------------------------------------------------------

def test_version_in_one_place():
    proc = subprocess.run([sys.executable, "-m", "bipedsim", "--version"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0 and proc.stdout.strip() == f"bipedsim {bipedsim.__version__}"
    assert "version = " not in (ROOT / "pyproject.toml").read_text().split("[project.optional-dependencies]")[0]


def test_checkout_uses_its_generated_and_build_dirs():
    from bipedsim.backend import build_dirs

    assert not installed() and generated_dir() == ROOT / "generated"
    assert build_dirs()[0] == ROOT / "build" or os.environ.get("BIPEDSIM_BUILD_DIR")


def test_run_json_records_version_and_digests(tmp_path):
    js = tmp_path / "s.json"
    proc = subprocess.run([sys.executable, "-m", "bipedsim", "run", "case3", "--steps", "1", "--quiet", "--json",
                           str(js)], capture_output=True, text=True, cwd=tmp_path, env=_env(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    rec = json.loads(js.read_text())["bipedsim"]
    entry = manifest()["models"]["olensek8"]
    assert rec["version"] == bipedsim.__version__ and rec["generated_model"] == "olensek8"
    assert rec["manifest_sha256"] == _sha256(ROOT / "generated" / "manifest.json")
    assert rec["files_sha256"] == {k: f["sha256"] for k, f in entry["files"].items()}
    assert rec["codegen_hash"] == entry["codegen_hash"] and "codegen sources" in rec["staleness_check"]


def test_installed_layout_uses_its_own_models_and_the_user_cache(tmp_path):
    """The layout of an installed wheel, laid out by hand: bipedsim/ with generated_models/ in a
    site-packages that also holds someone else's codegen/ and generated/."""
    site = tmp_path / "site"
    shutil.copytree(ROOT / "bipedsim", site / "bipedsim", ignore=shutil.ignore_patterns("__pycache__"))
    (site / "bipedsim" / "generated_models").symlink_to(ROOT / "generated", target_is_directory=True)
    (site / "codegen").mkdir()
    (site / "codegen" / "other.py").write_text("# another package's top-level codegen\n")
    (site / "generated").mkdir()
    code = ("import json, bipedsim.generated as g, bipedsim.backend as b; "
            "print(json.dumps([g.installed(), str(g.generated_dir()), g.staleness('olensek8'), "
            "[str(d) for d in b.build_dirs()], g.source_check()]))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                          env=_env(PYTHONPATH=str(site), XDG_CACHE_HOME=str(tmp_path / "cache")))
    assert proc.returncode == 0, proc.stderr
    inst, gen, stale, dirs, check = json.loads(proc.stdout)
    assert inst and gen == str(site / "bipedsim" / "generated_models") and stale == []
    assert dirs == [str(tmp_path / "cache" / "bipedsim")] and "no codegen sources" in check


# --- the wheel, installed (slow) -----------------------------------------------------------------

@pytest.fixture(scope="module")
def wheel_env(tmp_path_factory):
    """The sdist and wheel of the checkout (the wheel built from the sdist), the wheel installed in a
    fresh virtual environment; timings in `times`."""
    base = tmp_path_factory.mktemp("packaging")
    times = {}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "build", "--outdir", str(base / "dist"), str(ROOT)], check=True,
                   capture_output=True, env=_env(), timeout=1200)
    times["build_s"] = time.perf_counter() - t0
    (wheel,), (sdist,) = (base / "dist").glob("*.whl"), (base / "dist").glob("*.tar.gz")
    venv = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, env=_env())
    t0 = time.perf_counter()
    subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                    str(wheel)], check=True, capture_output=True, env=_env(), timeout=1800)
    times["install_s"] = time.perf_counter() - t0
    yield {"base": base, "wheel": wheel, "sdist": sdist, "python": str(venv / "bin" / "python"),
           "bin": venv / "bin", "times": times}
    shutil.rmtree(venv, ignore_errors=True)  # a few hundred MB


@pytest.mark.slow
def test_wheel_and_sdist_contents(wheel_env):
    names = set(zipfile.ZipFile(wheel_env["wheel"]).namelist())
    files = manifest()["models"]
    expected = {"bipedsim/generated_models/manifest.json", "bipedsim/steploop.c", "bipedsim/braun/feasible.c",
                "bipedsim/bench/harness.c"}
    expected |= {f"bipedsim/generated_models/{f['path']}" for e in files.values() for f in e["files"].values()}
    expected |= {str(p.relative_to(ROOT)) for p in (ROOT / "bipedsim").rglob("*.py")}  # every module, subpackage
    expected |= {str(p.relative_to(ROOT)) for p in (ROOT / "bipedsim").rglob("*.toml")}  # rabbit's optimized gait
    assert expected <= names, sorted(expected - names)
    tops = {n.split("/")[0] for n in names}
    assert tops == {"bipedsim", wheel_env["wheel"].name.split("-py3")[0] + ".dist-info"}, tops  # no codegen, tests
    size = wheel_env["wheel"].stat().st_size
    assert size < 20e6, size
    sdist = {n.split("/", 1)[1] for n in tarfile.open(wheel_env["sdist"]).getnames() if "/" in n}
    assert {"generated/manifest.json", "codegen/__main__.py", "setup.py", "Makefile", "tests/test_packaging.py"} <= sdist
    print(f"\nwheel {size / 1e6:.1f} MB, {len(names)} files; build {wheel_env['times']['build_s']:.0f} s, "
          f"install {wheel_env['times']['install_s']:.0f} s")


@pytest.mark.slow
def test_installed_wheel_walks_like_the_checkout(wheel_env, tmp_path):
    py, venv_bin = wheel_env["python"], wheel_env["bin"]
    # the base install is the runtime's: no sympy, no top-level codegen module
    probe = "import importlib.util as u; print(u.find_spec('sympy') is None, u.find_spec('codegen') is None)"
    assert subprocess.run([py, "-c", probe], cwd=tmp_path, capture_output=True, text=True).stdout.split() == ["True"] * 2
    version = subprocess.run([py, "-m", "bipedsim", "--version"], cwd=tmp_path, capture_output=True, text=True)
    assert version.stdout.strip() == f"bipedsim {bipedsim.__version__}"

    checkout = _walk(sys.executable, tmp_path, _env())  # the checkout's numbers, its build/ libraries

    # with a compiler: libraries compiled on first use into the user cache, nothing in site-packages
    run1, cache = tmp_path / "compiled", tmp_path / "cache"
    run1.mkdir()
    t0 = time.perf_counter()
    compiled = _walk(py, run1, _env(XDG_CACHE_HOME=str(cache)))
    first = time.perf_counter() - t0
    libs = sorted(p.name.split("-")[0] for p in (cache / "bipedsim" / "lib").glob("*.so"))
    assert libs == ["braun7", "feasible", "olensek8", "steploop"] or libs == ["braun7", "olensek8", "steploop"], libs
    site = Path(subprocess.run([py, "-c", "import bipedsim; print(bipedsim.__file__)"], capture_output=True,
                               text=True, cwd=tmp_path).stdout.strip()).parent
    assert not list(site.rglob("*.so")) and not (site.parent / "build").exists()
    t0 = time.perf_counter()
    _walk(py, run1, _env(XDG_CACHE_HOME=str(cache)))
    again = time.perf_counter() - t0
    for case in RUNS:
        assert compiled[case]["bipedsim"]["staleness_check"].startswith("generated files against the manifest only")
        assert not _compare(checkout[case], compiled[case], 0.0), _compare(checkout[case], compiled[case], 0.0)

    # no C compiler on PATH: CasADi's virtual machine, the same numbers within the integration's own
    # tolerance (rtol 1e-8 in both runs): the VM and the C code round differently in the last bits, and
    # the adaptive steps and located events carry that on (measured 1.4e-9 in case3's first step's
    # minimum normal force, the same before and after issue #13)
    run2 = tmp_path / "casadi"
    run2.mkdir()
    nocc = _walk(py, run2, _env(PATH=str(venv_bin), XDG_CACHE_HOME=str(tmp_path / "cache-nocc")))
    assert not (tmp_path / "cache-nocc").exists()  # nothing compiled
    for case in RUNS:
        assert not _compare(checkout[case], nocc[case], 1e-8), _compare(checkout[case], nocc[case], 1e-8)
    print(f"\nfirst runs from the wheel {first:.1f} s (compiling), again {again:.1f} s: "
          f"first-use compile about {first - again:.0f} s")

    # the installed wheel's staleness check is the generated files against the manifest
    casadi_file = site / "generated_models" / "braun7.casadi"
    casadi_file.write_text(casadi_file.read_text() + " ")
    proc = subprocess.run([py, "-m", "bipedsim", "run", "braun-nominal", "--duration", "0.1", "--quiet"],
                          cwd=tmp_path, env=_env(XDG_CACHE_HOME=str(cache)), capture_output=True, text=True)
    assert proc.returncode == 2 and "braun7.casadi was changed after generation" in proc.stderr, proc.stderr
    proc = subprocess.run([py, "-m", "bipedsim", "bench", "--quick"], cwd=tmp_path, env=_env(), capture_output=True,
                          text=True)
    assert proc.returncode == 2 and "source checkout" in proc.stderr, proc.stderr
