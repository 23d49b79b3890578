"""braun7 figures from a WalkResult: stroboscopic stick figure (Figs. 4-6), forward velocity
of the upper body's mass centre (Fig. 7), upper-body angle (Fig. 8), joint torques and
ground reaction forces.  PNGs through matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..model import load_model  # noqa: E402
from .gait_cycle import gait_cycle  # noqa: E402

_CHAINS = {
    "body": ("hip", "upper_body_top"),
    "right": ("hip", "right_knee", "right_ankle", "right_heel", "right_toe", "right_ankle"),
    "left": ("hip", "left_knee", "left_ankle", "left_heel", "left_toe", "left_ankle"),
}
_COLOURS = {"body": "k", "right": "tab:red", "left": "tab:blue"}


def _model(result):
    return load_model("braun7", **{k: v for k, v in result.params.items()})


def stick_figure(result, out_dir: Path, every: float = 0.1) -> Path:
    """Stroboscopic view: the robot every `every` seconds (the paper's Figs. 4-6)."""
    model = _model(result)
    fig, ax = plt.subplots(figsize=(14, 3.2))
    next_t = result.t[0]
    n = len(result.coordinates)
    for t, x in zip(result.t, result.x):
        if t + 1e-12 < next_t:
            continue
        next_t = t + every
        r = model.point_positions(x[:n])
        for name, chain in _CHAINS.items():
            pts = np.array([r[p] for p in chain])
            ax.plot(pts[:, 0], pts[:, 1], color=_COLOURS[name], lw=0.6, alpha=0.8)
    ax.axhline(0, color="0.4", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m, along the ground)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"{result.case}: {result.status}, mean speed {result.extra.get('mean_speed', float('nan')):.2f} m/s "
                 f"({result.extra.get('contact_release')} release)")
    return _save(fig, out_dir, f"{result.case}_stick.png")


def forward_velocity(result, out_dir: Path) -> Path:
    n = len(result.coordinates)
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(result.t, result.x[:, n], lw=0.8)
    ax.axhline(result.extra.get("mean_speed", 0.0), color="tab:orange", ls="--", lw=0.8, label="mean")
    if result.extra.get("paper_mean_speed"):
        ax.axhline(result.extra["paper_mean_speed"], color="tab:green", ls=":", lw=0.8, label="paper")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("upper-body CoM forward velocity (m/s)")
    ax.legend()
    return _save(fig, out_dir, f"{result.case}_velocity.png")


def upper_body_angle(result, out_dir: Path) -> Path:
    alpha = float(result.settings.get("slope_deg", 0.0))
    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(result.t, np.degrees(result.x[:, 2]) + alpha, lw=0.8)
    ax.axhline(90, color="0.5", lw=0.6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("upper-body angle (deg, 90 upright)")
    return _save(fig, out_dir, f"{result.case}_upper_body.png")


def torques_and_forces(result, out_dir: Path) -> Path:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for i, name in enumerate(result.inputs):
        a1.plot(result.t, result.torques[:, i], lw=0.7, label=name)
    a1.set_ylabel("joint torque (N m)")
    a1.legend(ncol=6, fontsize=7)
    labels = ("left x", "left z", "right x", "right z")
    for i, name in enumerate(labels):
        a2.plot(result.t, result.forces[:, i], lw=0.7, label=name)
    a2.set_ylabel("ground reaction (N)")
    a2.set_xlabel("t (s)")
    a2.legend(ncol=4, fontsize=7)
    return _save(fig, out_dir, f"{result.case}_torques_forces.png")


def _save(fig, out_dir, name) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / name
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figures(result, out_dir) -> list[Path]:
    """All braun7 figures of a run; returns the files written."""
    paths = [stick_figure(result, out_dir), forward_velocity(result, out_dir), upper_body_angle(result, out_dir),
             torques_and_forces(result, out_dir)]
    if len([s for s in result.extra.get("strikes", []) if s["leg"] == "left"]) >= 2:
        paths.append(gait_cycle(result, Path(out_dir) / "gait_cycle.png", _upper_body, strike="heel"))
    return paths


def _upper_body(ax, result, cyc, pct):
    ax.plot(pct, np.degrees(result.x[cyc, 2]), label="upper body")
    ax.set_title("upper-body angle [deg, 90 upright]")
