"""The engine's inner loop in C (steploop.c) for phases whose step and guards are compiled.

`StepLoop(step, step_fsal, guards, margin)` wraps the compiled step functions step(x, t, h, ...)
-> (x_new, err, g_new, k_last) and step_fsal(x, t, h, ..., k1) -> the same, and the phase's
guards(x, t, ...) -> g (their input buffers other than x, t, h, k1 must already hold p and c);
`advance(...)` runs accepted steps in C until a guard crosses or the phase time runs
out, and hands back the samples; `locate(...)` then finds the crossing in C, by the engine's
Python locator's iterations on the phase's own step and guards (the same numbers).
bipedsim.hybrid.simulate uses it when a Phase carries one (Phase.loop).
"""

from __future__ import annotations

import ctypes
from functools import partial
from pathlib import Path

import numpy as np

from .backend import CallBinding as FnStruct, c_library

SOURCE = Path(__file__).with_name("steploop.c")
CAPACITY = 4096  # samples per call; a fuller buffer only costs one more call
DOUBLE_P = ctypes.POINTER(ctypes.c_double)
CODES = {0: "done", 1: "crossed", 2: "full", 3: "max_steps", 4: "located", -1: "nonfinite", -2: "too_small",
         -3: "guard_nonfinite", -4: "step_failed", -5: "guards_failed"}


class _Options(ctypes.Structure):
    _fields_ = [("nx", ctypes.c_int), ("ng", ctypes.c_int), ("t_end", ctypes.c_double),
                ("h_max", ctypes.c_double), ("h_min", ctypes.c_double), ("rtol", ctypes.c_double),
                ("guard_tol", ctypes.c_double), ("atol", DOUBLE_P), ("dirs", DOUBLE_P), ("margin", DOUBLE_P),
                ("max_steps", ctypes.c_longlong), ("k1_arg", ctypes.c_int), ("watch", ctypes.c_int),
                ("event_tol", ctypes.c_double)]


class _State(ctypes.Structure):
    _fields_ = [("x", DOUBLE_P), ("t", ctypes.c_double), ("h", ctypes.c_double), ("fac_max", ctypes.c_double),
                ("g", DOUBLE_P), ("ref", DOUBLE_P), ("x_prev", DOUBLE_P), ("t_prev", ctypes.c_double), ("g_prev", DOUBLE_P),
                ("h_step", ctypes.c_double), ("n_steps", ctypes.c_longlong), ("n_rejected", ctypes.c_longlong),
                ("n_step_calls", ctypes.c_longlong), ("n_guard_evals", ctypes.c_longlong),
                ("watch_min", ctypes.c_double), ("n_fsal_calls", ctypes.c_longlong), ("tau", ctypes.c_double)]


def library() -> ctypes.CDLL:
    """The compiled inner loop (built once under build/lib/)."""
    return c_library(SOURCE, "bipedsim_advance", "bipedsim_locate", "bipedsim_map")


def fn_struct(cf) -> FnStruct:
    """The fn_t of a compiled function: its public binding (bipedsim.backend.CompiledFunction.binding)."""
    return cf.binding()


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(DOUBLE_P)


class StepLoop:
    """The inner loop of one phase (or of modes sharing its functions).

    guards: the phase's compiled guards, plus margin (the values its Python guards give); locate_step:
    the compiled step the Python locator calls (default: step).  watch: index of a guard whose
    smallest value (less margin; advance's accepted points and locate's trial points) is kept in
    watch_min."""

    def __init__(self, step, step_fsal, guards, margin, watch: int = -1, locate_step=None):
        lib = library()  # compiled (once) now, not inside a timed run
        self.step_fn, self.fsal_fn = fn_struct(step), fn_struct(step_fsal)
        self.locate_fn, self.guards_fn = fn_struct(step if locate_step is None else locate_step), fn_struct(guards)
        self._keep = (step, step_fsal, guards, locate_step)
        self.k1_arg = len(step_fsal.inputs) - 1
        self.nx = step.inputs[0].size
        self.margin = np.asarray(margin, dtype=float)
        self.ng = self.margin.size
        self.x, self.x_prev = np.zeros(self.nx), np.zeros(self.nx)
        self.g, self.g_prev = np.zeros(self.ng), np.zeros(self.ng)
        self.ref, self.dirs = np.zeros(self.ng), np.zeros(self.ng)  # the arming references and directions of a call
        self.samples_t, self.samples_x = np.zeros(CAPACITY), np.zeros((CAPACITY, self.nx))
        self.atol = np.zeros(self.nx)
        self.n = ctypes.c_int(0)
        self.watch = watch
        self.watch_min = np.inf
        # the C side's options and state, on these buffers (their addresses taken once); advance sets the rest
        self._opts = _Options(self.nx, self.ng, atol=_ptr(self.atol), dirs=_ptr(self.dirs), margin=_ptr(self.margin),
                              k1_arg=self.k1_arg, watch=watch)
        self._st = _State(x=_ptr(self.x), g=_ptr(self.g), ref=_ptr(self.ref), x_prev=_ptr(self.x_prev),
                          g_prev=_ptr(self.g_prev))
        opts, st = ctypes.byref(self._opts), ctypes.byref(self._st)
        self._advance = partial(lib.bipedsim_advance, ctypes.byref(self.step_fn), ctypes.byref(self.fsal_fn), opts, st,
                                _ptr(self.samples_t), _ptr(self.samples_x), CAPACITY, ctypes.byref(self.n))
        self._locate = partial(lib.bipedsim_locate, ctypes.byref(self.locate_fn), ctypes.byref(self.guards_fn), opts, st)

    def advance(self, x, t, h, fac_max, g, ref: np.ndarray, dirs: np.ndarray, *, t_end, h_max, h_min, rtol, atol,
                guard_tol, max_steps):
        """Run steps from (t, x); ref is the arming reference array, updated in place; dirs the
        guards' directions.

        Returns (code, state, samples_t, samples_x): state has t, h, fac_max, x, g, the
        crossing step's x_prev, t_prev, g_prev, h_step, and the step counts of this call (n_fsal_calls:
        the step calls given their first stage, step_fsal's).
        """
        self.x[:] = x
        self.g[:] = g
        self.ref[:] = ref
        self.dirs[:] = dirs
        self.atol[:] = atol
        opts, st = self._opts, self._st
        opts.t_end, opts.h_max, opts.h_min, opts.rtol, opts.guard_tol = t_end, h_max, h_min, rtol, guard_tol
        opts.max_steps = max_steps
        st.t, st.h, st.fac_max, st.watch_min = t, h, fac_max, self.watch_min
        st.n_steps = st.n_rejected = st.n_step_calls = st.n_guard_evals = st.n_fsal_calls = 0
        code = self._advance()
        ref[:] = self.ref
        k = self.n.value
        self.watch_min = st.watch_min
        return CODES[code], st, self.samples_t[:k].copy(), self.samples_x[:k].copy()

    def locate(self, event_tol: float):
        """The crossing in the step the last advance() ended with (code "crossed"), within event_tol:
        bipedsim.hybrid's locator in C, on locate_step and guards (with the arming references advance
        ended with).  Returns (code, state): "located" with the crossed end of the final bracket in x,
        g and state.t (tau in state.tau), the step calls and guard evaluations counted; or a failure's
        code, state.t its time (g the guard values when they are not finite)."""
        st = self._st
        self._opts.event_tol = event_tol
        st.n_steps = st.n_rejected = st.n_step_calls = st.n_guard_evals = st.n_fsal_calls = 0
        st.watch_min = self.watch_min
        code = self._locate()
        self.watch_min = st.watch_min
        return CODES[code], st
