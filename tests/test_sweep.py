"""Sweeps (issue #11): points, checks before any work, engines giving one table, a failed point as a
row, resumption after a SIGINT, workers that compile nothing; and the Python API's run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

import bipedsim  # noqa: E402
from bipedsim import sweeps as sw  # noqa: E402
from bipedsim.sweeps import TIMING_COLUMNS  # noqa: E402
from bipedsim.cli import main  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
# columns that differ between identical runs: where and how long


def test_grid_points():
    assert sw.axis_values("v", "0.8:1.2:5") == pytest.approx((0.8, 0.9, 1.0, 1.1, 1.2))
    assert sw.axis_values("v", "0.8:1.2:5")[-1] == 1.2  # both ends exactly
    assert sw.axis_values("r", "desired, feasible") == ("desired", "feasible")
    pts = sw.points(sw.parse_grid(["a=1:2:2", "b=x,y,z"]))
    assert pts == [{"a": 1.0, "b": "x"}, {"a": 1.0, "b": "y"}, {"a": 1.0, "b": "z"},
                   {"a": 2.0, "b": "x"}, {"a": 2.0, "b": "y"}, {"a": 2.0, "b": "z"}]  # the last axis fastest
    for bad, match in (("v=1:2:1", "at least 2"), ("v=a:2:3", "START:STOP:N"), ("v=1:2", "START:STOP:N"),
                       ("v=1,,2", "NAME=START"), ("v", "--grid takes")):
        with pytest.raises(ValueError, match=match):
            sw.parse_grid([bad])
    with pytest.raises(ValueError, match="given twice"):
        sw.parse_grid(["v=1,2", "v=3,4"])


def test_random_points_reproducible():
    ranges = sw.parse_ranges(["a=0:1", "b=-2:-1"])
    one, again, other = (sw.points({}, ranges, 50, seed) for seed in (7, 7, 8))
    assert one == again and one != other
    a, b = np.array([[p["a"], p["b"]] for p in one]).T
    assert (0 <= a).all() and (a <= 1).all() and (-2 <= b).all() and (b <= -1).all()
    both = sw.points({"c": (1.0, 2.0, 3.0)}, ranges, 4, 0)
    assert len(both) == 12 and [p["a"] for p in both[:4]] == [p["a"] for p in both[4:8]]  # each grid point x draws
    for args, match in ((({}, ranges, None), "needs --random"), (({}, {}, 3), "at least one --range"),
                        (({}, {}, None), "nothing to sweep"), (({"a": (1,)}, ranges, 2), "both a --grid and a --range")):
        with pytest.raises(ValueError, match=match):
            sw.points(*args)
    with pytest.raises(ValueError, match="LO < HI"):
        sw.parse_ranges(["a=1:0"])


def test_settings_checked_before_any_work(tmp_path):
    out = tmp_path / "never"
    for kw, match in ((dict(grid={"nope": "1,2"}), "cannot sweep 'nope'"),
                      (dict(grid={"v_gait_d": "0.9,-1"}), "sweep point v_gait_d=-1: v_gait_d = '-1' must be > 0"),
                      (dict(grid={"v_gait_d": "0.9,1"}, fixed={"v_gait_d": "1"}), "both swept and --set"),
                      (dict(grid={"v_gait_d": "0.9,1"}, steps=0), "steps must be a positive"),
                      (dict(grid={"v_gait_d": "0.9,0.90"}), "are the same point"),
                      (dict(grid={"v_gait_d": "0.9,1"}, seed=-1), "--seed")):
        with pytest.raises(ValueError, match=match):
            sw.Sweep.make("case3", **kw)
    assert main(["sweep", "case3", "--grid", "nope=1,2", "--out", str(out)]) == 2
    assert main(["sweep", "case3", "--grid", "v_gait_d=1,2", "--workers", "0", "--out", str(out)]) == 2
    assert not out.exists()  # nothing was made


def test_failed_point_is_a_row(tmp_path):
    """v_gait_d = 2.5 passes the settings' checks, but its initial state is out of the leg's reach:
    the walker raises, and the point is a row with that reason, the others walk on."""
    df = bipedsim.sweep("case3", grid={"v_gait_d": [1.0, 2.5]}, steps=3, workers=1, out=tmp_path / "s",
                        progress=False)
    assert list(df["status"]) == ["walking", "error"]
    assert "out of the leg's reach" in df["reason"][1] and df["reason"][1].startswith("ValueError")
    assert df["steps"][0] == 3 and np.isnan(df["steps"][1])
    stored = __import__("pandas").read_parquet(tmp_path / "s" / "results.parquet")
    assert list(stored["status"]) == ["walking", "error"] and not list((tmp_path / "s" / "parts").iterdir())
    assert (tmp_path / "s" / "settled_speed.png").is_file()  # a line over v_gait_d, the failed point marked


def _crashing_task(task):
    if task["swept"]["i"] == 2:
        os._exit(9)  # the worker process dies (a segfault, the OOM killer)
    return dict(task["swept"]) | {"status": "walking", "reason": "", "key": task["key"], "pid": os.getpid()}


def test_a_worker_crash_is_a_row():
    tasks = [{"key": f"k{i}", "swept": {"i": i}} for i in range(5)]
    rows = []
    with sw.Pool(2, task=_crashing_task) as pool:
        pool.run(tasks, rows.append)
    by = {r["i"]: r for r in rows}
    assert sorted(by) == [0, 1, 2, 3, 4] and len(rows) == 5  # every point once
    assert by[2]["status"] == sw.CRASHED and "died" in by[2]["reason"]
    assert all(by[i]["status"] == "walking" for i in (0, 1, 3, 4))


@pytest.mark.slow
def test_a_dask_worker_crash_is_a_row():
    """On a LocalCluster, a point that kills its worker (no retries allowed) is a row of status crashed.
    A point the scheduler had given the same worker dies with it (dask's KilledWorker counts it too):
    it is crashed as well, and a --resume runs it again."""
    pytest.importorskip("distributed")  # before config.set: its defaults are dask's config from then on
    import dask

    tasks = [{"key": f"k{i}", "swept": {"i": i}} for i in range(4)]
    rows = []
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with sw.Dask("local", 2, "olensek8", task=_crashing_task) as cluster:
            cluster.run(tasks, rows.append)
    by = {r["i"]: r for r in rows}
    assert sorted(by) == [0, 1, 2, 3] and len(rows) == 4
    assert by[2]["status"] == sw.CRASHED and "died" in by[2]["reason"]
    others = [by[i] for i in (0, 1, 3)]
    assert all(r["status"] == "walking" or (r["status"] == sw.CRASHED and "died" in r["reason"]) for r in others)
    assert any(r["status"] == "walking" for r in others)  # the cluster went on after the crash


@pytest.fixture(scope="module")
def serial_table():
    grid = {"v_gait_d": "0.9,1.0", "q_T_d": "0,0.05"}
    return grid, bipedsim.sweep("case3", grid=grid, steps=8, workers=1, progress=False)


def _same(a, b):
    cols = [c for c in a.columns if c not in TIMING_COLUMNS]
    assert sorted(cols) == sorted(c for c in b.columns if c not in TIMING_COLUMNS)
    __import__("pandas").testing.assert_frame_equal(a[cols], b[cols], check_exact=True)


def test_serial_table_is_the_runs(serial_table):
    grid, table = serial_table
    assert len(table) == 4 and list(table["v_gait_d"]) == [0.9, 0.9, 1.0, 1.0]
    for _, row in table.iterrows():
        walk = bipedsim.run("case3", steps=8, v_gait_d=row["v_gait_d"], q_T_d=row["q_T_d"])
        assert row["status"] == walk.status
        assert row["settled_speed"] == walk.summary["settled"]["speed"]
        assert row["mean_speed"] == walk.summary["mean_speed"]
        assert row["settled_double_support_fraction"] == walk.summary["settled"]["double_support_fraction"]


def test_process_pool_and_local_cluster_give_the_serial_table(serial_table, tmp_path):
    pytest.importorskip("distributed")
    grid, table = serial_table
    pooled = bipedsim.sweep("case3", grid=grid, steps=8, workers=2, progress=False, out=tmp_path / "pool")
    assert pooled.attrs["engine"].startswith("process pool") and pooled["worker"].nunique() == 2
    _same(table, pooled)
    assert {Path(p).name for p in pooled.attrs["figures"]} >= {"settled_speed.png", "settled_cadence.png"}  # maps
    clustered = bipedsim.sweep("case3", grid=grid, steps=8, workers=2, dask="local", progress=False)
    assert clustered.attrs["engine"].startswith("dask LocalCluster")
    _same(table, clustered)


def test_resume_after_sigint_reruns_nothing_finished(tmp_path):
    """A sweep interrupted half-way (SIGINT to it and its workers, as Ctrl-C) keeps its finished
    points (exit 130); --resume runs only the others: counted by the session that ran each row."""
    out = tmp_path / "s"
    cmd = [sys.executable, "-m", "bipedsim", "sweep", "case3", "--grid", "v_gait_d=0.8:1.1:16", "--steps", "30",
           "--workers", "2", "--out", str(out)]
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        parts = list((out / "parts").glob("*.parquet")) if (out / "parts").is_dir() else []
        if len(parts) >= 3:
            break
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C on a terminal: the sweep and its workers
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    first = __import__("pandas").read_parquet(out / "results.parquet")
    k = len(first)
    assert 3 <= k < 16 and set(first["session"]) == {0}
    # the runs the Ctrl-C cut short in the workers are not kept: every row is a whole run
    assert set(first["status"]) <= {"walking", "fell"} and (first["steps"][first["status"] == "walking"] == 30).all()
    assert main(["sweep", "case3", "--grid", "v_gait_d=0.8:1.1:16", "--steps", "30", "--workers", "2", "--out",
                 str(out), "--resume"]) == 0
    final = __import__("pandas").read_parquet(out / "results.parquet")
    assert len(final) == 16 and final["key"].is_unique
    assert (final["session"] == 0).sum() == k and (final["session"] == 1).sum() == 16 - k  # nothing finished re-ran
    sessions = json.loads((out / "sweep.json").read_text())["sessions"]
    assert [s["ran"] for s in sessions] == [k, 16 - k] and sessions[1]["skipped"] == k
    assert sessions[0]["interrupted"] and not sessions[1]["interrupted"]
    kept = first.set_index("key")
    pd.testing.assert_series_equal(final.set_index("key").loc[kept.index, "settled_speed"], kept["settled_speed"],
                                   check_exact=True)  # NaN (a fall) equals NaN here, unlike ==
    # a finished sweep resumed runs nothing; another sweep's definition is refused
    assert bipedsim.sweep("case3", grid={"v_gait_d": "0.8:1.1:16"}, steps=30, out=out, resume=True,
                          progress=False).attrs["ran"] == 0
    with pytest.raises(ValueError, match="other steps"):
        bipedsim.sweep("case3", grid={"v_gait_d": "0.8:1.1:16"}, steps=20, out=out, resume=True)
    with pytest.raises(ValueError, match="holds a sweep already"):
        bipedsim.sweep("case3", grid={"v_gait_d": "0.8:1.1:16"}, steps=30, out=out)


def test_workers_compile_nothing(tmp_path):
    """A worker without the libraries says so (BIPEDSIM_NO_COMPILE) instead of compiling them."""
    code = "from bipedsim.sweeps import worker_check; import json; print(json.dumps(worker_check('olensek8')))"
    env = os.environ | {"PYTHONPATH": str(ROOT), "BIPEDSIM_BUILD_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    answer = json.loads(out.stdout.strip().splitlines()[-1])
    assert "BIPEDSIM_NO_COMPILE" in answer["error"] and not list(tmp_path.rglob("*.so"))


def test_api_run(tmp_path):
    walk = bipedsim.run("case3", steps=20, v_gait_d=1.1)  # 20: settled near its 1.1 m/s
    assert walk.status == "walking" and len(walk.steps) == 20 and walk.settings["v_gait_d"] == 1.1
    traj = walk.trajectories()
    assert traj["t"].shape == traj["xH"].shape == (len(walk.t),) and walk.events
    assert walk.summary["steps"] == 20 and walk.summary["settled"]["speed"] == pytest.approx(1.1, rel=0.05)
    written = walk.save(tmp_path / "run")  # as `run --out`: the data, then the figures (what plot() draws)
    assert {"trajectory.npz", "summary.json", "settings.json"} <= {p.name for p in written}
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["settled"]["speed"] == \
        walk.summary["settled"]["speed"]
    figures = walk.plot(tmp_path / "fig")
    assert figures and {p.name for p in figures} <= {p.name for p in written}
    with pytest.raises(ValueError, match="v_gait_d"):
        bipedsim.run("case3", steps=4, v_gait_d=-1)
