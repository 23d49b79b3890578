"""Figures of a sweep (bipedsim/sweeps.py): one summary quantity a figure, `DIR/<quantity>.png`.

Over one swept setting: the quantity against it (walking points joined), and over two: a heat map
on the grid (a scatter for random points), the other settings' values each a line / a panel
when more are swept.  Points that did not end walking are marked (x: fell, stalled, max_steps;
!: error or crashed) and left out of the colours, so the walking region is the coloured one.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..output import atomic_path  # noqa: E402

FAILED = ("error", "crashed")


def _label(df, q: str) -> str:
    return q.replace("_", " ")


def _marks(ax, x, y, status, transform=None):
    kw = {"transform": transform} if transform is not None else {}
    fell = ~status.isin(["walking", *FAILED])
    failed = status.isin(FAILED)
    if fell.any():
        ax.plot(x[fell], y[fell], "kx", ms=7, mew=1.5, label="not walking (fell, stalled)", ls="none", **kw)
    if failed.any():
        ax.plot(x[failed], y[failed], "r*", ms=9, label="failed (error, crashed)", ls="none", **kw)


def _edges(v: np.ndarray) -> np.ndarray:
    """Cell edges around sorted centres v (halfway between neighbours)."""
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def lines(df, x: str, q: str, by: list[str], out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6, 4))
    groups = df.groupby(by, sort=True, dropna=False) if by else [((), df)]
    for k, g in groups:
        g = g.sort_values(x)
        walking = g["status"] == "walking"
        label = ", ".join(f"{n}={v:g}" if isinstance(v, float) else f"{n}={v}"
                          for n, v in zip(by, k if isinstance(k, tuple) else (k,))) or None
        ax.plot(g[x][walking], g[q][walking], "o-", ms=4, label=label)
    _marks(ax, df[x], np.full(len(df), 0.03), df["status"], ax.get_xaxis_transform())
    ax.set_xlabel(x)
    ax.set_ylabel(_label(df, q))
    ax.set_title(f"{df.attrs.get('case', '')} {q} over {x}".strip())
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / f"{q}.png"
    with atomic_path(path) as tmp:  # a Ctrl-C mid-write leaves the old figure or none, never half of one
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
    return path


def _heat(fig, ax, df, x: str, y: str, q: str) -> None:
    xs, ys = np.sort(df[x].unique()), np.sort(df[y].unique())
    walking = df["status"] == "walking"
    vals = df[q].where(walking).astype(float)
    if len(xs) * len(ys) == len(df):  # a grid
        grid = np.full((len(ys), len(xs)), np.nan)
        grid[np.searchsorted(ys, df[y]), np.searchsorted(xs, df[x])] = vals
        m = ax.pcolormesh(_edges(xs.astype(float)), _edges(ys.astype(float)), np.ma.masked_invalid(grid),
                          cmap="viridis", shading="flat")
    else:  # random points
        m = ax.scatter(df[x][walking], df[y][walking], c=vals[walking], cmap="viridis", s=30)
    fig.colorbar(m, ax=ax, label=_label(df, q))
    _marks(ax, df[x], df[y], df["status"])
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{df.attrs.get('case', '')} {q}".strip(), fontsize=10)
    if ax.get_legend_handles_labels()[0]:  # below the map, not over its cells
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)


def heat_map(df, x: str, y: str, q: str, out: Path) -> Path:
    return maps(df, x, y, [q], out / f"{q}.png")


def maps(df, x: str, y: str, quantities: list[str], path: Path, title: str | None = None) -> Path:
    """Heat maps of `quantities` side by side over settings x and y, in one file."""
    fig, axes = plt.subplots(1, len(quantities), figsize=(6 * len(quantities), 4.5), squeeze=False)
    for ax, q in zip(axes[0], quantities):
        _heat(fig, ax, df, x, y, q)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def figures(df, swept: list[str], quantities: list[str], out: Path) -> list[Path]:
    """A figure per quantity: a heat map over two swept settings when both are numeric, else lines
    over the first numeric one (the other swept settings' values as separate lines)."""
    numeric = [s for s in swept if df[s].dtype.kind in "fi"]
    if not numeric:
        return []
    written = []
    for q in quantities:
        if len(numeric) >= 2 and len(swept) == 2:
            written.append(heat_map(df, numeric[0], numeric[1], q, out))
        else:
            written.append(lines(df, numeric[0], q, [s for s in swept if s != numeric[0]], out))
    return written
