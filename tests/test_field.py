"""Issue #14: OpenSim export checked by OpenSim's inverse dynamics, animations, case files."""

import importlib.util
import json
import math
import sys

import numpy as np
import pytest

from bipedsim.analysis import last_cycle
from bipedsim.cases import settings_table, walker_for
from bipedsim.cli import main

from .conftest import tables

HAVE_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAVE_OPENSIM, reason="opensim is not installed: pip install 'bipedsim[field]'")
FRESH = "runs in a fresh process (test_opensim_tests_in_a_fresh_process): opensim's bundled casadi cannot load " \
        "beside the casadi other tests imported"


def opensim_here():
    """opensim, or a skip when this process has loaded casadi (the fresh-process test runs it then)."""
    from bipedsim.opensim_export import require_opensim

    try:
        return require_opensim()  # it also keeps opensim's LD_LIBRARY_PATH out of later subprocesses
    except ValueError as exc:
        if "casadi" in str(exc):
            pytest.skip(FRESH)
        raise


@needs_opensim
def test_opensim_tests_in_a_fresh_process():
    """The OpenSim tests in a process of their own when this one has casadi loaded."""
    import subprocess

    if "casadi" not in sys.modules:
        pytest.skip("the OpenSim tests run in this process")
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", __file__, "-k",
                          "(opensim or timeseriestable or exported_moments) and not fresh_process", "-rs"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0 and " skipped" not in out.stdout.splitlines()[-1], out.stdout[-3000:]
RUNS = {"case3": {"steps": 8, "duration": None}, "braun-nominal": {"steps": None, "duration": 4.0}}


@pytest.fixture(scope="module", params=list(RUNS))
def walk(request):
    case = request.param
    settings, params = settings_table(case).resolve(case, {})
    result = walker_for(case).run(case, settings, params, **RUNS[case])
    assert result.status == "walking"
    return result


@pytest.fixture(scope="module")
def exported(walk, tmp_path_factory):
    from bipedsim.opensim_export import export_opensim

    if HAVE_OPENSIM:
        opensim_here()

    out = tmp_path_factory.mktemp(walk.case)
    export_opensim(walk, out)
    return walk, out


def test_skeleton_rebuilds_the_mass_matrix(model):
    from bipedsim.skeleton import skeleton

    sk = skeleton(model)  # raises unless M(q) rebuilt from the bodies is the model's
    assert len(sk.bodies) == model.m + 1 and sk.root.parent is None
    assert sorted(b.input for b in sk.bodies[1:]) == sorted(model.inputs)
    assert sk.sign == tables(model).angle_sense  # clockwise (olensek8, rabbit) or counter-clockwise (braun7)


def _cycle_times(result):
    cyc = last_cycle(result)
    return result.t[cyc][0], result.t[cyc][-1]


@needs_opensim
def test_opensim_inverse_dynamics_equals_the_torques(exported):
    """OpenSim's InverseDynamicsSolver on the exported model, kinematics (motion, speeds,
    accelerations) and ground reactions (external_loads.xml) over a settled cycle: its joint
    moments are ours to 1e-6 of each joint's peak, its base forces vanish."""
    osim = opensim_here()

    result, out = exported
    m = osim.Model(str(out / "model.osim"))
    m.addModelComponent(osim.ExternalLoads(str(out / "external_loads.xml"), True))
    state = m.initSystem()
    tabs = {k: osim.TimeSeriesTable(str(out / f)) for k, f in
            (("q", "motion.mot"), ("u", "speeds.sto"), ("a", "accelerations.sto"), ("tau", "moments.sto"))}
    labels = list(tabs["q"].getColumnLabels())
    coords = [m.getCoordinateSet().get(c) for c in labels]
    scale = [math.pi / 180 if c.getMotionType() == 1 else 1.0 for c in coords]
    times = np.array(tabs["q"].getIndependentColumn())
    t0, t1 = _cycle_times(result)
    solver = osim.InverseDynamicsSolver(m)
    got, want = [], []
    for i in np.flatnonzero((times >= t0) & (times <= t1)):
        state.setTime(float(times[i]))
        q, u, a = (tabs[k].getRowAtIndex(int(i)).to_numpy() * scale for k in ("q", "u", "a"))
        for c, qi, ui in zip(coords, q, u):
            c.setValue(state, qi, False)
            c.setSpeedValue(state, ui)
        m.realizeDynamics(state)
        got.append(solver.solve(state, osim.Vector(a.tolist())).to_numpy())  # tree order is the file's
        want.append(tabs["tau"].getRowAtIndex(int(i)).to_numpy())
    got, want = np.array(got), np.array(want)
    assert len(got) > 100
    weight = float(np.abs(want).max())
    assert np.abs(got[:, :3]).max() < 1e-6 * weight  # no residual force on the floating base
    peak = np.abs(want).max(axis=0)
    rel = np.abs(got[:, 3:] - want).max(axis=0) / peak
    print(f"{result.case}: OpenSim ID vs bipedsim, max error / peak per joint:",
          dict(zip(labels[3:], np.round(rel, 15))))
    assert rel.max() < 1e-6


def test_exported_moments_are_the_torques(exported):
    """moments.sto is s u, but for braun7's knee while its stop holds (the stop's moment is in it)."""
    from bipedsim.opensim_export import Exported

    result, _ = exported
    ex = Exported(result)
    s = ex.sk.sign
    for k, b in enumerate(ex.sk.bodies[1:]):
        u = s * ex.torques[:, result.inputs.index(b.input)]
        free = np.ones(len(ex.t), bool)
        if result.model == "braun7" and "knee" in b.joint:
            keep = np.append(np.diff(result.t) > 0, True)
            free = ~result.extra["active"][keep][:, 4 + (b.joint.startswith("left"))]
        np.testing.assert_allclose(ex.moments[free, k], u[free], atol=1e-8 * np.abs(u).max())


@needs_opensim
def test_opensim_inverse_dynamics_tool(exported):
    """The InverseDynamicsTool itself (it splines the coordinates and differentiates them): the
    numerics allow agreement to about 0.1-0.5% of a joint's peak (median over the cycle); the
    velocity jumps at impacts defeat a spline near them (speeds.sto and accelerations.sto hold
    the exact rates: the test above)."""
    osim = opensim_here()

    result, out = exported
    t0, t1 = _cycle_times(result)
    tool = osim.InverseDynamicsTool()
    model = osim.Model(str(out / "model.osim"))  # kept: the tool holds a reference only
    tool.setModel(model)
    tool.setCoordinatesFileName(str(out / "motion.mot"))
    tool.setExternalLoadsFileName(str(out / "external_loads.xml"))
    tool.setLowpassCutoffFrequency(-1)
    tool.setStartTime(float(t0))
    tool.setEndTime(float(t1))
    tool.setResultsDir(str(out / "id"))
    tool.setOutputGenForceFileName("id.sto")
    assert tool.run()
    got = osim.TimeSeriesTable(str(out / "id" / "id.sto"))
    want = osim.TimeSeriesTable(str(out / "moments.sto"))
    idx = np.searchsorted(np.array(want.getIndependentColumn()), np.array(got.getIndependentColumn()))
    for label in want.getColumnLabels():
        a, b = got.getDependentColumn(label).to_numpy(), want.getDependentColumn(label).to_numpy()[idx]
        assert np.median(np.abs(a - b)) < 0.01 * np.abs(b).max(), label


@needs_opensim
@needs_opensim
def test_opensim_leaves_the_environment_alone():
    import os

    before = dict(os.environ)
    opensim_here()
    assert dict(os.environ) == before


def test_files_read_by_timeseriestable(exported):
    osim = opensim_here()

    from bipedsim.opensim_export import coordinate_names

    result, out = exported
    from bipedsim.opensim_export import Exported

    names = coordinate_names(Exported(result).sk)
    mot = osim.TimeSeriesTable(str(out / "motion.mot"))
    assert list(mot.getColumnLabels()) == names and mot.getTableMetaDataString("inDegrees") == "yes"
    assert mot.getNumRows() > 100
    root = names[0].removesuffix("_tilt")
    assert names[1:3] == [f"{root}_tx", f"{root}_ty"]
    grf = osim.TimeSeriesTable(str(out / "grf.mot"))
    points = result.contact_forces
    assert list(grf.getColumnLabels()) == [f"{p}_{k}{a}" for p in points for k in "vp" for a in "xyz"]
    assert grf.getTableMetaDataString("units") == "N, m"
    mom = osim.TimeSeriesTable(str(out / "moments.sto"))
    assert list(mom.getColumnLabels()) == [f"{c}_moment" for c in names[3:]]
    assert mom.getTableMetaDataString("units") == "N m"
    model = osim.Model(str(out / "model.osim"))
    assert model.getMarkerSet().getSize() >= len(points) and model.getBodySet().getSize() == len(names) - 2


def test_missing_opensim_is_a_clear_error(monkeypatch, walk, tmp_path):
    from bipedsim.opensim_export import export_opensim

    monkeypatch.setitem(sys.modules, "opensim", None)
    with pytest.raises(ValueError, match=r"pip install 'bipedsim\[field\]'"):
        export_opensim(walk, tmp_path)


@pytest.mark.parametrize("fmt", ["gif", "mp4"])
def test_animation_of_three_steps(tmp_path, fmt):
    from bipedsim.animation import animate, frame_times

    if fmt == "mp4":
        ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="imageio-ffmpeg is not installed: bipedsim[field]")
    settings, params = settings_table("case3").resolve("case3", {})
    result = walker_for("case3").run("case3", settings, params, steps=3, duration=None)
    keep = np.append(np.diff(result.t) > 0, True)
    expected = len(frame_times(result.t[keep], 2.0, 10.0))
    info = animate(result, tmp_path / f"walk.{fmt}", speed=2.0, fps=10.0, size=(240, 160))
    assert info["frames"] == expected > 5
    if fmt == "gif":
        from PIL import Image

        with Image.open(tmp_path / "walk.gif") as im:
            assert im.n_frames == expected
    else:
        assert ffmpeg.count_frames_and_secs(str(tmp_path / "walk.mp4"))[0] == expected


def test_animation_path_is_checked_before_the_run(tmp_path, capsys):
    assert main(["animate", "case3", "--steps", "1", "--out", str(tmp_path / "walk.avi")]) == 2
    assert "must end in .mp4 or .gif" in capsys.readouterr().err
    assert main(["run", "--quiet"]) == 2
    assert "--config" in capsys.readouterr().err


def _npz(path):
    with np.load(path) as z:
        return {k: z[k] for k in ("t", "q", "qd", "torques", "forces")}


@pytest.mark.parametrize("case,argv", [
    ("case3", ["--steps", "3", "--set", "init_separation=auto", "--at", "1.0", "v_gait_d=0.95"]),
    ("braun-nominal", ["--duration", "2", "--set", "k_body=300", "--at", "0.8", "theta_b=86"]),
])
def test_settings_json_reproduces_the_run(tmp_path, case, argv):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["run", case, *argv, "--out", str(a), "--quiet"]) == 0
    saved = json.loads((a / "settings.json").read_text())
    assert saved["case"] == case and saved["at"]
    assert main(["run", "--config", str(a / "settings.json"), "--out", str(b), "--quiet"]) == 0
    ra, rb = _npz(a / "trajectory.npz"), _npz(b / "trajectory.npz")
    assert all(np.array_equal(ra[k], rb[k]) for k in ra)  # bit for bit
    assert json.loads((b / "settings.json").read_text()) == saved


def test_toml_case_file_and_set_wins(tmp_path):
    cfg = tmp_path / "walk.toml"
    cfg.write_text('case = "case3"\nsteps = 2\n[settings]\nv_gait_d = 0.9\nkp_step = 0.25\n')
    assert main(["run", "--config", str(cfg), "--set", "v_gait_d=0.95", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    saved = json.loads((tmp_path / "r" / "settings.json").read_text())
    assert saved["settings"]["v_gait_d"] == 0.95 and saved["settings"]["kp_step"] == 0.25 and saved["steps"] == 2
    bad = tmp_path / "bad.toml"
    bad.write_text('case = "case3"\nsteps = 2\nspeed = 3\n')
    assert main(["run", "--config", str(bad)]) == 2


def test_cases_lists_every_case_with_its_source(capsys):
    from bipedsim.cases import all_cases

    assert main(["cases"]) == 0
    out = capsys.readouterr().out
    for case in all_cases():
        line = next(row for row in out.splitlines() if row.startswith(case + " "))
        assert "(20" in line and ("Table" in line)
