"""Issue #10: nothing computed is lost, nothing written is mixed, nothing broken runs silently.

One test (or a few) per numbered defect of the issue; each fails on the code before the fix.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import bipedsim
from bipedsim import backend, cli, output, walking
from bipedsim.cases import settings_table
from bipedsim.generated import ROOT
from bipedsim.settings import parse_assignments

PY = [sys.executable, "-m", "bipedsim"]


def _bs(*args, env=None, **kw):
    return subprocess.run([*PY, *args], capture_output=True, text=True, cwd=ROOT, timeout=120,
                          env=os.environ | (env or {}), **kw)


# --- 1. an interrupt is a result -------------------------------------------------------------
@pytest.mark.parametrize("case, length", [("case3", ["--steps", "100000"]), ("braun-nominal", ["--duration", "5000"])])
def test_sigint_ends_the_run_as_interrupted_and_writes_it(tmp_path, case, length):
    out, js = tmp_path / "r", tmp_path / "r.json"
    proc = subprocess.Popen([*PY, "run", case, *length, "--quiet", "--out", str(out), "--json", str(js)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.5)  # imports, set-up, then a second or so of walking
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    summary = json.loads(js.read_text())
    assert summary["status"] == "interrupted" and summary["steps"] > 0
    assert summary["settings"]["rtol"] > 0  # the settings are in the --json summary
    assert (out / "trajectory.npz").is_file() and json.loads((out / "summary.json").read_text())["status"] == \
        "interrupted"


def test_engine_polls_for_an_interrupt():
    from bipedsim.hybrid import INTERRUPTS, Phase, dopri5_step, simulate

    ph = Phase("f", dopri5_step(lambda t, x: -x), lambda x, t: np.zeros(0), ())
    INTERRUPTS.signal = "SIGINT"
    try:
        res = simulate({"f": ph}, None, "f", [1.0], 0.0, 10.0)
    finally:
        INTERRUPTS.signal = None
    assert res.status == "interrupted" and len(res.t) >= 1


# --- 2. outputs are checked before the run ------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["--out", "{file}"], "existing file"),
    (["--out", "/proc/bipedsim-x"], "cannot write"),
    (["--json", "{dir}"], "is a directory"),
    (["--out", ""], "names no directory"),
    (["--json", ""], "names no file"),
])
def test_bad_outputs_are_refused_before_any_simulation(tmp_path, monkeypatch, capsys, args, message):
    import bipedsim.olensek

    (tmp_path / "file").write_text("x")
    monkeypatch.setattr(bipedsim.olensek, "run", lambda *a, **k: pytest.fail("simulated before checking outputs"))
    args = [a.format(file=tmp_path / "file", dir=tmp_path) for a in args]
    assert cli.main(["run", "case3", "--steps", "2", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


# --- 3. a damaged compile cache is rebuilt, never loaded ---------------------------------------------
@pytest.mark.parametrize("size", [1000, 0])
def test_truncated_library_is_compiled_again(tmp_path, monkeypatch, size):
    src = ROOT / "bipedsim" / "steploop.c"  # small: compiles in well under a second
    good = backend.compile_source(src)
    monkeypatch.setenv("BIPEDSIM_BUILD_DIR", str(tmp_path))
    lib = tmp_path / "lib" / good.name
    lib.parent.mkdir()
    shutil.copy(good, lib)
    shutil.copy(good.with_name(good.name + ".json"), lib.with_name(lib.name + ".json"))
    os.truncate(lib, size)
    assert not backend.verified(lib)
    assert backend.compile_source(src) == lib
    assert backend.verified(lib) and lib.stat().st_size == good.stat().st_size


# --- 4. a run directory holds one run ----------------------------------------------------------------
def test_run_directory_is_replaced_not_mixed(tmp_path, capsys):
    d = tmp_path / "D"
    assert cli.main(["run", "case3", "--steps", "2", "--quiet", "--out", str(d)]) == 0
    assert (d / "adaptation.png").exists()
    cli.main(["run", "braun-nominal", "--duration", "1.5", "--quiet", "--out", str(d)])
    names = set(os.listdir(d))
    assert "adaptation.png" not in names and "orbits.png" not in names  # no olensek figure beside braun data
    assert json.loads((d / "summary.json").read_text())["model"] == "braun7"
    assert not [n for n in names if n.startswith(".staging") or n.endswith(".tmp")]


def test_run_directory_is_locked_and_foreign_directories_refused(tmp_path):
    held = output.RunDir.open(str(tmp_path / "D"))
    try:
        with pytest.raises(ValueError, match="in use by another bipedsim run"):
            output.RunDir.open(str(tmp_path / "D"))
    finally:
        held.close()
    output.RunDir.open(str(tmp_path / "D")).close()  # free again
    (tmp_path / "E").mkdir()
    (tmp_path / "E" / "thesis.tex").write_text("mine")
    with pytest.raises(ValueError, match="not a bipedsim run directory"):
        output.RunDir.open(str(tmp_path / "E"))


def test_atomic_write_keeps_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("old\n")

    def half(f):
        f.write("new, half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        output.atomic_write(path, half)
    assert path.read_text() == "old\n" and os.listdir(tmp_path) == ["a.csv"]


def test_atomic_files_take_the_umask_without_changing_it_meanwhile(tmp_path, monkeypatch):
    """The permissions of a written file are 0o666 less the umask, and reading the umask never
    sets it (a sweep's threads writing files at that instant would get world-writable files)."""
    calls = []
    real = os.umask
    old = real(0o027)
    try:
        monkeypatch.setattr(os, "umask", lambda m: calls.append(m) or real(m))
        path = output.atomic_write(tmp_path / "u.txt", lambda f: f.write("x"))
        assert path.stat().st_mode & 0o777 == 0o640
        if Path("/proc/self/status").exists():
            assert calls == []
    finally:
        real(old)


# --- 5. no hidden caps ---------------------------------------------------------------------------------
def test_integrator_limit_follows_the_request_and_is_reported(monkeypatch):
    assert walking.integrator_limit(7000, None) > 7000 * 1000  # case3 takes about 150 per step
    assert walking.integrator_limit(None, 1e4) >= 1e4 * 1000
    monkeypatch.setattr(walking, "STEPS_PER_STEP", 50)
    import bipedsim.hybrid_walker as hw

    monkeypatch.setattr(hw, "integrator_limit", walking.integrator_limit)
    settings, params = settings_table("case3").resolve("case3", {})
    r = bipedsim.olensek.run("case3", settings, params, steps=5, duration=None)
    assert r.status == "max_steps" and "max_steps=250" in r.reason and r.exit_code() == 3


def test_the_walk_before_a_cycle_start_is_bounded():
    """init_from=cycle walks to the orbit before the run (periodic.find_cycle): at most
    settle_strides strides, then at most max_newton Newton steps (no setting makes it longer)."""
    from bipedsim.periodic import find_cycle

    s, mp = settings_table("braun-nominal").resolve("braun-nominal", {})
    c = find_cycle("braun-nominal", s, mp, settle_strides=2, max_newton=1)  # it needs 22 strides to get close
    assert c.settle_strides == 2 and c.iterations == 1 and c.status in ("converged", "not converged")


# --- 6. the API never returns NaN silently --------------------------------------------------------------
def test_singular_constraint_sets_and_overflow_raise():
    o8, b7 = bipedsim.load_model("olensek8"), bipedsim.load_model("braun7")
    with pytest.raises(ValueError, match=r"'double_support' of olensek8 is singular.*rank 3 < 4"):
        o8.constrained_dynamics("double_support", np.zeros(10), np.zeros(10), np.zeros(7))
    with pytest.raises(ValueError, match=r"'double_flat' of braun7 is singular.*rank 5 < 6"):
        b7.constrained_dynamics("double_flat", np.zeros(9), np.zeros(9), np.zeros(6))
    with pytest.raises(ValueError, match="bias_forces of olensek8 is not finite"):
        o8.bias_forces(np.zeros(10), np.full(10, 1e200))


@pytest.mark.parametrize("dtype", [bool, complex])
def test_bool_and_complex_arrays_are_refused(dtype):
    with pytest.raises(ValueError, match="array of real numbers"):
        bipedsim.load_model("olensek8").mass_matrix(np.zeros(10, dtype=dtype))


# --- 7. a read-only checkout ----------------------------------------------------------------------------
def _read_only_checkout(tmp_path, script, cache_writable):
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare (a mount namespace) to make the checkout read-only for root")
    empty, cache = tmp_path / "empty", tmp_path / "cache"
    empty.mkdir()
    cache.mkdir()
    ro = [f"mount --bind {ROOT} {ROOT}", f"mount -o remount,bind,ro {ROOT} {ROOT}"]
    if (ROOT / "build").is_dir():  # hide the checkout's build/: a read-only checkout without one
        ro += [f"mount --bind {empty} {ROOT}/build", f"mount -o remount,bind,ro {empty} {ROOT}/build"]
    if not cache_writable:
        ro += [f"mount --bind {cache} {cache}", f"mount -o remount,bind,ro {cache} {cache}"]
    probe = subprocess.run(["unshare", "-rm", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"no mount namespace here ({probe.stderr.decode().strip()})")
    env = {k: v for k, v in os.environ.items() if k != "BIPEDSIM_BUILD_DIR"} | {"XDG_CACHE_HOME": str(cache),
                                                                                "PYTHONDONTWRITEBYTECODE": "1"}
    cmd = " && ".join(ro) + f" && {sys.executable} -c {script!r}"
    return subprocess.run(["unshare", "-rm", "sh", "-c", cmd], capture_output=True, text=True, env=env, cwd=tmp_path,
                          timeout=120), cache


def test_read_only_checkout_uses_the_user_cache(tmp_path):
    src = ROOT / "bipedsim" / "steploop.c"
    script = ("from pathlib import Path; from bipedsim import backend; "
              f"print(backend.compile_source(Path({str(src)!r})))")
    res, cache = _read_only_checkout(tmp_path, script, cache_writable=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().startswith(str(cache / "bipedsim" / "lib"))


def test_read_only_everything_falls_back_to_casadi(tmp_path):
    script = ("import numpy as np, bipedsim; m = bipedsim.load_model('olensek8'); "
              "print(m.backend, m.total_mass())")
    res, _ = _read_only_checkout(tmp_path, script, cache_writable=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[0] == "casadi" and "no writable build directory" in res.stderr


def test_every_environment_variable_is_documented():
    readme = (ROOT / "README.md").read_text()
    for var in ("BIPEDSIM_BUILD_DIR", "BIPEDSIM_BACKEND", "BIPEDSIM_GENERATED", "XDG_CACHE_HOME", "CC"):
        assert f"`{var}`" in readme, var


# --- 8. a missing or corrupt manifest -------------------------------------------------------------------
@pytest.mark.parametrize("content", [None, "{not json", "[]"])
def test_missing_or_corrupt_manifest_is_one_line(tmp_path, content):
    if content is not None:
        (tmp_path / "manifest.json").write_text(content)
    env = {"BIPEDSIM_GENERATED": str(tmp_path)}
    assert _bs("--help", env=env).returncode == 0
    assert _bs("run", "--help", env=env).returncode == 0
    for cmd in (["run", "case3"], ["params", "case3"], ["build"]):
        res = _bs(*cmd, env=env)
        assert res.returncode == 2, (cmd, res.stderr)
        assert "make codegen" in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr


# --- 9. meaningless values -----------------------------------------------------------------------------
@pytest.mark.parametrize("case, name, value, match", [
    ("case3", "shank_com", "5", "within the segment"),
    ("case3", "rtol", "10", r"rtol = 10 is outside"),
    ("case3", "slope_deg", "90", "slope"),
    ("braun-nominal", "slope_deg", "-89", r"outside \[-45, 45\]"),
])
def test_meaningless_settings_are_refused(case, name, value, match):
    from bipedsim.model import load_model

    with pytest.raises(ValueError, match=match):
        _, params = settings_table(case).resolve(case, {name: value})
        load_model("olensek8" if case.startswith("case") else "braun7", **params)


def test_booleans_are_not_numbers():
    with pytest.raises(ValueError, match="must be a real number"):
        bipedsim.load_model("olensek8", torso_mass=True)


def test_zero_steps_is_never_walking():
    settings, params = settings_table("case3").resolve("case3", {})
    r = bipedsim.olensek.run("case3", settings, params, steps=None, duration=0.2)
    assert r.status == "stalled" and r.exit_code() == 3


# --- 10. no silences ------------------------------------------------------------------------------------
def test_quiet_still_reports_a_fall(capsys):
    assert cli.main(["run", "case3", "--quiet", "--steps", "3", "--set", "init_hip_z=0.5"]) == 3
    cap = capsys.readouterr()
    assert cap.out == "" and "olensek8 case3: fell" in cap.err


def test_no_table_header_before_a_bad_input_error(capsys):
    assert cli.main(["run", "case3", "--steps", "3", "--set", "init_hip_z=2"]) == 2
    cap = capsys.readouterr()
    assert "step" not in cap.out and "reach" in cap.err


def test_repeated_set_and_settings_that_do_nothing_warn():
    with pytest.warns(UserWarning, match="given twice"):
        parse_assignments(["rtol=1e-8", "rtol=1e-7"])
    with pytest.warns(UserWarning, match="friction_limit=0.6 does nothing under contact_release=desired"):
        settings_table("braun-nominal").resolve("braun-nominal", {"friction_limit": "0.6"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        settings_table("braun-nominal").resolve("braun-nominal", {"friction_limit": "0.6",
                                                                  "contact_release": "feasible"})


def test_progress_only_on_a_terminal_and_help_lists_cases(capsys):
    with output.progress(total=3) as bar:  # stderr is not a terminal under pytest
        assert bar.disable
    with pytest.raises(SystemExit):
        cli.main(["run", "--help"])
    text = capsys.readouterr().out
    assert "braun-nominal" in text and "case7" in text and "whichever is reached first" in text and "130" in text


def test_units_in_csv_header_and_npz(tmp_path):
    assert cli.main(["run", "case3", "--steps", "1", "--quiet", "--out", str(tmp_path / "u")]) == 0
    header = (tmp_path / "u" / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t [s],phase [-],qL1 [rad]") and "xH [m]" in header and "u_TL1 [N m]" in header
    units = dict(np.load(tmp_path / "u" / "trajectory.npz")["units"])
    assert units["zH_dot"] == "m/s" and units["F_left_z"] == "N"


def test_sigint_keeps_the_finished_trends(tmp_path):
    js = tmp_path / "t.json"
    proc = subprocess.Popen([*PY, "trends", "--steps", "400", "--json", str(js)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(4)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    data = json.loads(js.read_text())
    assert data["complete"] is False and "Traceback" not in err
    assert out.startswith("case")


def test_an_interrupted_bench_keeps_its_finished_sections(tmp_path, monkeypatch):
    """Ctrl-C during `bench` (the first one asks): the sections finished so far are written,
    marked incomplete, and it exits 130; the section it was in finishes, the next never starts."""
    import json

    from bipedsim import bench, hybrid

    if bench.compiler() is None:
        pytest.skip("bench needs a C compiler")

    def codegen_then_ctrl_c(tmp, chain_max):
        hybrid.INTERRUPTS.signal = "SIGINT"  # as the handler of interruptible() does
        return {"codegen_wall_s": 1.0}

    started = []
    monkeypatch.setattr(bench, "codegen_costs", codegen_then_ctrl_c)
    monkeypatch.setattr(bench, "walker_benches", lambda: started.append("closed_loop") or {})
    try:
        code = bench.main(quick=True, json_path=str(tmp_path / "bench.json"))
    finally:
        hybrid.INTERRUPTS.signal = None
    assert code == 130 and not started
    data = json.loads((tmp_path / "bench.json").read_text())
    assert data["complete"] is False and data["interrupted_before"] == "derivatives_library_build_s"
    assert data["codegen"] == {"codegen_wall_s": 1.0}


def test_a_failing_figure_does_not_cost_the_run_its_data(tmp_path):
    """A run directory's extras (figures, exports, videos) may fail; the data files are written
    all the same, the failing extra's partial files are left out, and a warning names it."""
    from bipedsim import analysis, output
    from bipedsim.cases import settings_table
    from bipedsim.olensek import run

    settings, params = settings_table("case3").resolve("case3", {})
    result = run("case3", settings, params, steps=2, duration=None)

    def broken_plot(r, d):
        (d / "half.png").write_bytes(b"\x89PNG")
        raise RuntimeError("matplotlib said no")

    run_dir = output.RunDir.open(str(tmp_path / "D"))
    try:
        with pytest.warns(UserWarning, match="broken_plot failed .*matplotlib said no"):
            written = run_dir.write(result, analysis.summary(result), [broken_plot])
    finally:
        run_dir.close()
    names = {p.name for p in written}
    assert {"trajectory.npz", "trajectory.csv", "events.csv", "summary.json", "settings.json"} <= names
    assert all((tmp_path / "D" / n).exists() for n in names) and not (tmp_path / "D" / "half.png").exists()


def test_an_interrupt_does_not_outlive_its_run():
    """A Ctrl-C that ended one interruptible() block does not stop the next run in the process."""
    from bipedsim import hybrid

    with hybrid.interruptible():
        hybrid.INTERRUPTS.signal = "SIGINT"  # as the handler does
    assert hybrid.interrupt_requested() is None


def test_a_closed_pipe_ends_the_command_quietly():
    """`params case3 | head -1`: the reader has gone; no traceback, the shell's SIGPIPE status."""
    read, write = os.pipe()
    os.close(read)  # every write to the pipe fails (EPIPE)
    try:
        proc = subprocess.run([*PY, "params", "case3"], cwd=ROOT, stdout=write, stderr=subprocess.PIPE, timeout=60)
    finally:
        os.close(write)
    assert proc.returncode == 128 + signal.SIGPIPE and b"Traceback" not in proc.stderr, proc.stderr


def test_params_of_a_case_named_as_its_model_lists_both():
    out = _bs("params", "rabbit")
    assert out.returncode == 0, out.stderr
    settings, _, parameters = out.stdout.partition("parameters of the model rabbit")
    assert "theta_minus" in settings and "alpha_torso_0" in settings
    assert "torso_mass" in parameters and "femur_inertia" in parameters
