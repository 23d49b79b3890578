"""rabbit's figures: joint torques, ground forces and the virtual constraints' outputs."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt


def figures(result, out: Path) -> list[Path]:
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for k, name in enumerate(result.inputs):
        ax[0].plot(result.t, result.torques[:, k], label=name)
    ax[0].set_ylabel("torque [N m]")
    for k, name in enumerate(("left F_T", "left F_N", "right F_T", "right F_N")):
        ax[1].plot(result.t, result.forces[:, k], label=name)
    ax[1].set_ylabel("ground force [N]")
    ax[2].semilogy(result.t, abs(result.extra["outputs"]).max(axis=1) + 1e-16)
    ax[2].set_ylabel("max |y| [rad]")
    ax[2].set_xlabel("t [s]")
    for a in ax[:2]:
        a.legend(fontsize=7, ncol=4)
    path = out / "rabbit_loads.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [path]
