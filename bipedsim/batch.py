"""One compiled function over all of a run's samples in one call (a run's analysis at C speed).

`evaluate(f, varying, wanted)` evaluates a generated function (or any object with its
interface: `inputs`, `outputs`, `call()`, and `binding()` for C) at N samples: input k takes
row i of `varying[k]` for sample i, the other inputs keep what `f.inputs` holds (a phase's
parameters and controller vector), and the wanted outputs come back with one row per sample.
With a binding the loop runs in C (`bipedsim_map` in steploop.c) over the function's own
buffers and calls the very same compiled code a per-sample call does, so the numbers are
bitwise those of calling it sample by sample from Python (tests/test_batch.py); without one
(CasADi's virtual machine) it is that Python loop.
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping, Sequence

import numpy as np

from . import steploop

PER_SAMPLE = False  # True: every function sample by sample from Python (the reference the tests compare with)
_ci = ctypes.c_longlong


def _rows(a, size: int, n: int | None, what: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a.reshape(-1, 1)
    if a.ndim != 2 or a.shape[1] != size or (n is not None and a.shape[0] != n):
        raise ValueError(f"{what}: rows of {size} values expected" + (f", {n} of them" if n is not None else "")
                         + f", got shape {a.shape}")
    if a.strides[1] != a.itemsize or a.strides[0] % a.itemsize:
        a = np.ascontiguousarray(a)
    return a


def evaluate(f, varying: Mapping[int, np.ndarray], wanted: Sequence[int]) -> list[np.ndarray]:
    """f at N samples: input k set to row i of varying[k] ((N, size_k), or (N,) for a scalar input)
    at sample i; returns output j of each sample for j in wanted: (N, rows) for a column output,
    (N, rows, cols) for a matrix."""
    n = None
    rows = {}
    for k, a in varying.items():
        rows[k] = _rows(a, f.inputs[k].size, n, f"{getattr(f, 'name', 'function')} input {k}")
        n = rows[k].shape[0]
    if n is None:
        raise ValueError("evaluate needs at least one varying input (the samples)")
    shapes = [f.outputs[j].shape for j in wanted]
    sizes = [r * c for r, c in shapes]
    offsets = np.cumsum([0, *sizes])
    block = np.empty((n, offsets[-1]))  # per sample, each output in CasADi's column-major layout
    if n and not PER_SAMPLE and hasattr(f, "binding"):
        _in_c(f.binding(), rows, wanted, block, offsets, n, getattr(f, "name", "function"))
    else:
        for i in range(n):
            for k, a in rows.items():
                f.inputs[k][:] = a[i]
            out = f.call()
            for j, o in zip(wanted, offsets):
                block[i, o: o + out[j].size] = out[j].ravel(order="F")
    return [block[:, o: o + r] if c == 1 else block[:, o: o + r * c].reshape(n, c, r).transpose(0, 2, 1)
            for o, (r, c) in zip(offsets, shapes)]


def _map():
    """bipedsim_map with its argument types."""
    global _MAP
    if _MAP is None:
        f = steploop.library().bipedsim_map
        f.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, _ci]
        _MAP = f
    return _MAP


_MAP = None


def _in_c(binding, rows: dict, wanted: Sequence[int], block: np.ndarray, offsets, n: int, name: str) -> None:
    # rows of (input index, address, row stride, row size), in doubles; the outputs' likewise
    table_in = np.array([(k, a.ctypes.data, a.strides[0] // 8, a.shape[1]) for k, a in rows.items()], dtype=np.int64)
    base, width = block.ctypes.data, block.shape[1]
    table_out = np.array([(j, base + 8 * int(o), width, int(offsets[i + 1] - o))
                          for i, (j, o) in enumerate(zip(wanted, offsets))], dtype=np.int64).reshape(-1, 4)
    code = _map()(ctypes.addressof(binding), len(table_in), table_in.ctypes.data, len(table_out),
                  table_out.ctypes.data, n)
    if code:
        raise RuntimeError(f"{name} returned an error at sample {code - 1} of {n}")
