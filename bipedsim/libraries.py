"""Compiling every library a run needs, in advance: `python -m bipedsim build`, and a sweep before it
starts (its workers then only load them)."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path


def build(models=None, derivatives: bool = False) -> dict[str, Path] | None:
    """Compile the generated models' libraries (all, or `models`), the engine's inner loop and the
    walkers' own C (e.g. a feasible step), one compiler per core; {model: library path}, or None
    without a C compiler (the runtime then uses CasADi's serialized functions).  derivatives: the
    models' derivatives libraries too (the compiled sensitivities a cycle's Newton steps use)."""
    from .backend import DERIVATIVES, compiler, shared_library
    from .generated import check_current, model_names
    from .steploop import library
    from .walkers import walker_of_model, walkers

    if compiler() is None:
        return None
    names = list(models or model_names())
    for name in names:
        check_current(name)
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        chosen = [walker_of_model(n) for n in names if n in {w.MODEL for w in walkers().values()}] if models \
            else walkers().values()  # a sweep builds its own model's walker's C, not every walker's
        loops = [pool.submit(b) for b in (library, *(b for w in chosen for b in w.runtime_libraries()))]
        if derivatives:
            loops += [pool.submit(shared_library, name, library=DERIVATIVES) for name in names]
        built = dict(zip(names, pool.map(shared_library, names)))
        for loop in loops:
            loop.result()
    return built
