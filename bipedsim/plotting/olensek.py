"""olensek8 figures, after the paper's: Fig. 7 (orbits), Fig. 8 (adaptation), Figs. 9-12."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..analysis import clinical_angles, last_cycle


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


def _ds_bands(ax, result, cyc, t0, T):
    phase = result.phase[cyc]
    t = result.t[cyc]
    ds = np.array([p.startswith("ds") for p in phase])
    edges = np.flatnonzero(np.diff(ds.astype(int)))
    starts = [0] if ds[0] else []
    starts += [e + 1 for e in edges if not ds[e]]
    for s_ in starts:
        e = s_
        while e + 1 < len(ds) and ds[e + 1]:
            e += 1
        ax.axvspan(100 * (t[s_] - t0) / T, 100 * (t[e] - t0) / T, color="0.88", lw=0)


def gait_cycle(result, path: Path) -> Path:
    """Figs. 9-12: left-leg angles and moments, eq. (33), and ground reaction forces, one cycle."""
    cyc = last_cycle(result)
    t = result.t[cyc]
    t0, T = t[0], t[-1] - t[0]
    gc = 100 * (t - t0) / T
    ang = {k: v[cyc] for k, v in clinical_angles(result, "L").items()}
    fig, axes = plt.subplots(3, 3, figsize=(11, 8), sharex=True)
    for col, joint in enumerate(("ankle", "knee", "hip")):
        axes[0, col].plot(gc, ang[f"{joint}_angle"])
        axes[0, col].set_title(f"{joint} angle [deg]")
        axes[1, col].plot(gc, ang[f"{joint}_moment"])
        axes[1, col].set_title(f"{joint} moment [N m]")
    F = result.forces[cyc]
    axes[2, 0].plot(gc, F[:, 0], label="left")
    axes[2, 0].plot(gc, F[:, 2], label="right")
    axes[2, 0].set_title("horizontal GRF [N]")
    axes[2, 0].legend()
    axes[2, 1].plot(gc, F[:, 1], label="left")
    axes[2, 1].plot(gc, F[:, 3], label="right")
    axes[2, 1].set_title("vertical GRF [N]")
    c = {k: i for i, k in enumerate(result.coordinates)}
    axes[2, 2].plot(gc, np.degrees(result.q[cyc, c["qT"]]), label="torso")
    axes[2, 2].plot(gc, np.degrees(result.q[cyc, c["qP"]]), label="pelvis")
    axes[2, 2].set_title("torso and pelvis [deg]")
    axes[2, 2].legend()
    for ax in axes.flat:
        _ds_bands(ax, result, cyc, t0, T)
    for ax in axes[2]:
        ax.set_xlabel("% gait cycle (left toe strike to left toe strike)")
    fig.suptitle(f"{result.case}: one settled gait cycle (grey: double support)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
