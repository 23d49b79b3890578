"""The settled gait cycle of any run beside normal human walking (bipedsim.human_gait).

Left-leg hip, knee and ankle angles and moments (N m/kg, extensor positive), both feet's
ground reaction forces (BW), and one model-specific panel; normal walking's bands (grey,
mid-line dashed) behind the model's curves, double support shaded."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from ..analysis import last_cycle
from ..human_gait import NORMAL_WALKING, cycle_percent, joint_quantities

BAND = dict(color="tab:green", alpha=0.18, lw=0)
PANELS = (("ankle_dorsiflexion", "knee_flexion", "hip_flexion"), ("ankle_moment", "knee_moment", "hip_moment"),
          ("horizontal_force", "vertical_force"))


def human_band(ax, name: str) -> None:
    """Normal walking's band of quantity `name` over 0-100 % and its mid-line."""
    ref = NORMAL_WALKING[name]
    x = np.linspace(0, 100, 401)
    ax.fill_between(x, ref.line(x, "low"), ref.line(x, "high"), label="normal walking", **BAND)
    ax.plot(x, ref.line(x, "mid"), color="tab:green", lw=0.8, ls="--")


def double_support(ax, result, cyc, pct) -> None:
    both = result.extra["in_contact"][cyc].all(axis=1)
    i = 0
    while i < len(both):
        if both[i]:
            j = i
            while j + 1 < len(both) and both[j + 1]:
                j += 1
            ax.axvspan(pct[i], pct[j], color="0.9", lw=0, zorder=0)
            i = j + 1
        else:
            i += 1


def gait_cycle(result, path: Path, extra_panel=None, strike: str = "toe") -> Path:
    """The figure; extra_panel(ax, result, cyc, pct) fills the last panel (the model's posture)."""
    cyc = last_cycle(result)
    pct = cycle_percent(result.t[cyc])
    left = {k: v[cyc] for k, v in joint_quantities(result, "left").items()}
    right = {k: v[cyc] for k, v in joint_quantities(result, "right").items()}
    fig, axes = plt.subplots(3, 3, figsize=(11, 8), sharex=True)
    for row, names in enumerate(PANELS):
        for col, name in enumerate(names):
            ax = axes[row, col]
            human_band(ax, name)
            ax.plot(pct, left[name], color="C0", label="left (model)")
            if row == 2:
                ax.plot(pct, right[name], color="C1", lw=0.8, label="right (model)")
            ref = NORMAL_WALKING[name]
            ax.set_title(f"{ref.label} [{ref.unit}]")
    if extra_panel is not None:
        extra_panel(axes[2, 2], result, cyc, pct)
    axes[2, 0].legend(fontsize=7)
    for ax in axes.flat:
        double_support(ax, result, cyc, pct)
    for ax in axes[2]:
        ax.set_xlabel(f"% gait cycle (left {strike} strike to left {strike} strike)")
    fig.suptitle(f"{result.case}: one settled gait cycle beside normal walking (green band; grey: double support)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
