"""olensek8 figures, after the paper's: Fig. 7 (orbits), Fig. 8 (adaptation), Figs. 9-12."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from .gait_cycle import gait_cycle as shared_gait_cycle


def adaptation(result, path: Path) -> Path:
    """Fig. 8: push-off velocity, gait velocity and step length over the steps."""
    k = [s.k for s in result.steps]
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    axes[0].plot(k, [s.push_off_velocity for s in result.steps], "o-", ms=3)
    axes[0].set_ylabel(r"$\dot L_{st,v,d}|_{T_{ss,end}}$ [m/s]")
    axes[1].plot(k, [s.speed for s in result.steps], "o-", ms=3, label=r"$v^k$")
    axes[1].axhline(result.settings["v_gait_d"], color="k", lw=0.8, ls="--", label=r"$v_{gait,d}$")
    axes[1].set_ylabel("gait velocity [m/s]")
    axes[1].legend()
    stride = 2 * result.settings["v_gait_d"] / (result.settings["cad_gait_d"] / 60)
    axes[2].plot(k, [s.step_length for s in result.steps], "o-", ms=3, label="step length")
    axes[2].axhline(stride / 2, color="k", lw=0.8, ls="--", label=r"$L_{step,d}/2$")
    axes[2].set_ylabel("step length [m]")
    axes[2].set_xlabel("step k")
    axes[2].legend()
    fig.suptitle(f"{result.case}: between-step adaptation")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _posture(ax, result, cyc, pct):
    c = {k: i for i, k in enumerate(result.coordinates)}
    ax.plot(pct, np.degrees(result.q[cyc, c["qT"]]), label="torso")
    ax.plot(pct, np.degrees(result.q[cyc, c["qP"]]), label="pelvis")
    ax.set_title("torso and pelvis [deg]")
    ax.legend(fontsize=7)


def gait_cycle(result, path: Path) -> Path:
    """Figs. 9-12: left-leg angles (eq. 33) and moments, ground reaction forces, one settled
    cycle, beside normal human walking (bipedsim/plotting/gait_cycle.py)."""
    return shared_gait_cycle(result, path, _posture, strike="toe")


def orbits(result, path: Path) -> Path:
    """Fig. 7: state-space orbits (coordinate against its rate) over the whole run."""
    n = len(result.coordinates)
    fig, axes = plt.subplots(2, 5, figsize=(14, 5.5))
    half = len(result.t) // 2
    for i, ax in enumerate(axes.flat[:n]):
        ax.plot(result.q[:, i], result.qd[:, i], lw=0.4, color="0.6")
        ax.plot(result.q[half:, i], result.qd[half:, i], lw=0.8, color="C0")
        ax.set_title(result.coordinates[i])
    fig.suptitle(f"{result.case}: state-space orbits (grey: whole run, blue: second half)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def figures(result, out: Path) -> list[Path]:
    paths = [orbits(result, out / "orbits.png")]
    if result.steps:
        paths.append(adaptation(result, out / "adaptation.png"))
    if len([s for s in result.extra.get("strikes", []) if s["leg"] == "left"]) >= 2:
        paths.append(gait_cycle(result, out / "gait_cycle.png"))
    return paths
