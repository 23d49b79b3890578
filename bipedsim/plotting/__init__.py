"""Figures of a run (matplotlib, Agg: files only, no screen)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")


def figures(result, out: Path) -> list[Path]:
    """Write the figures of `result` into `out`: its model's walker's figures."""
    from ..walkers import walker_of_model

    out.mkdir(parents=True, exist_ok=True)
    return walker_of_model(result.model).figures(result, out)
