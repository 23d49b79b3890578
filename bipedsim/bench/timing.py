"""Timing helpers: medians over batches in Python, and the C harness (harness.c)."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import numpy as np

from ..backend import compiler

HARNESS = Path(__file__).with_name("harness.c")


def median_time(fn, reps: int, batches: int = 7) -> float:
    """Median seconds per call of fn() over `batches` batches of `reps` calls, after a warm-up."""
    for _ in range(max(1, reps // 10)):
        fn()
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(reps):
            fn()
        times.append((time.perf_counter() - t0) / reps)
    return float(np.median(times))


def build_harness(tmp: Path) -> Path:
    exe = tmp / "harness"
    subprocess.run([compiler(), "-O2", "-o", str(exe), str(HARNESS), "-ldl"], check=True)
    return exe


def c_loop_ns(exe: Path, lib: Path, symbol: str, inputs: list, reps: int,
              fd: tuple[str, int, float] | None = None) -> tuple[float, np.ndarray]:
    """Median ns per call (or per finite-difference Jacobian, fd=(kind, k, step)) and the values."""
    stdin = " ".join(f"{v:.17g}" for a in inputs for v in np.ravel(a, order="F"))
    args = [str(exe), str(lib), symbol, str(max(reps, 1))] + ([fd[0], str(fd[1]), repr(fd[2])] if fd else [])
    out = subprocess.run(args, input=stdin, capture_output=True, text=True, check=True).stdout.split("\n")
    return float(out[0]), np.array([float(v) for v in out[1].split()])
