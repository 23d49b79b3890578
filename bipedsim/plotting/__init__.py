"""Figures of a run (matplotlib, Agg: files only, no screen)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")


def figures(result, out: Path) -> list[Path]:
    """Write the figures of `result` into `out`; which ones depends on the model."""
    out.mkdir(parents=True, exist_ok=True)
    if result.model == "olensek8":
        from . import olensek

        return olensek.figures(result, out)
    if result.model == "rabbit":
        from ..rabbit.figures import figures as rabbit_figures

        return rabbit_figures(result, out)
    from . import braun

    return braun.figures(result, out)
