"""The feasible reading's step in C (feasible.c), for the engine's C inner loop.

`FeasibleSteps(model, system)` gives two objects that look like the generated loop steps to
bipedsim.steploop.StepLoop (a C function with the CasADi calling convention, its argument and
result buffers): `step(x, t, h, p, c, m, o, spec) -> (x_new, err, g_new, k_last)` and `fsal`,
the same given k1.  Each Dormand-Prince stage solves the QP of BraunSystem.feasible_motion in C
on the compiled affine maps; `spec(items, watch)` encodes a mode's bounds, `use(suffix)` selects
the affine maps and guards a mode calls (the masked ones, or those specialized to its row mask).  `outputs` gives
the state derivative, torques and forces at one state (the run's samples; the tests against
the numpy path).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from ..backend import c_library
from ..hybrid import DOPRI5_A, DOPRI5_E
from ..steploop import DOUBLE_P, FnStruct, fn_struct
from .system import ITEM_ROW, ITEM_ROWS, ITEMS, SIDES

SOURCE = Path(__file__).with_name("feasible.c")
SPEC_SIZE = 27
MAX_BOUNDS = 10


class _Ctx(ctypes.Structure):
    _fields_ = [("affine", FnStruct), ("guards", FnStruct), ("np", ctypes.c_int), ("nc", ctypes.c_int), ("nm", ctypes.c_int),
                ("no", ctypes.c_int), ("ng", ctypes.c_int), ("a", (ctypes.c_double * 7) * 7),
                ("e", ctypes.c_double * 7), ("infeasible_calls", ctypes.c_longlong),
                ("worst_violation", ctypes.c_double), ("start", ctypes.c_int * MAX_BOUNDS), ("n_start", ctypes.c_int)]


def library() -> ctypes.CDLL:
    """The compiled feasible step (built once under build/lib/)."""
    return c_library(SOURCE, "braun_feasible_step", "braun_feasible_step_fsal", "braun_feasible_sample")


class _Step:
    """A C step with its buffers, bound as StepLoop calls it (as bipedsim.backend.CompiledFunction.binding)."""

    def __init__(self, f, ctx_ptr, sizes: list[int], n_out: list[int]):
        self.inputs = tuple(np.zeros(n) for n in sizes)
        self.outputs = tuple(np.zeros((n, 1), order="F") for n in n_out)
        arg = (DOUBLE_P * len(sizes))(*[a.ctypes.data_as(DOUBLE_P) for a in self.inputs])
        res = (DOUBLE_P * len(n_out))(*[a.ctypes.data_as(DOUBLE_P) for a in self.outputs])
        self._binding = FnStruct.of(f, arg, res, (ctypes.c_longlong * 1)(), ctypes.cast(ctx_ptr, DOUBLE_P))

    def binding(self) -> FnStruct:
        return self._binding

    def call(self) -> tuple[np.ndarray, ...]:
        """One call from Python on the input buffers."""
        if self._binding.call():
            raise RuntimeError("the feasible step's generated functions failed")
        return self.outputs


class FeasibleSteps:
    def __init__(self, model, watch_omega: float, friction_limit: float):
        lib = library()
        self.functions = model.functions
        self.affine, self.guard_fn = model.functions["gauss_affine"], model.functions["gauss_guards"]
        self._suffix = ""
        self.omega, self.mu = float(watch_omega), float(friction_limit)
        ng = self.guard_fn.outputs[0].shape[0]
        sizes = [a.size for a in self.guard_fn.inputs]  # x, t, p, c, m, o
        self.ctx = _Ctx(affine=fn_struct(self.affine), guards=fn_struct(self.guard_fn), np=sizes[2], nc=sizes[3],
                        nm=sizes[4], no=sizes[5], ng=ng)
        for i, row in enumerate(DOPRI5_A):
            for j, v in enumerate(row):
                self.ctx.a[i][j] = v
        for i in range(7):
            self.ctx.e[i] = DOPRI5_E[i]
        ptr = ctypes.pointer(self.ctx)
        nx = sizes[0]
        step_in = [nx, 1, 1, *sizes[2:], SPEC_SIZE]
        self.step = _Step(lib.braun_feasible_step, ptr, step_in, [nx, nx, ng, nx])
        self.fsal = _Step(lib.braun_feasible_step_fsal, ptr, [*step_in, nx], [nx, nx, ng, nx])
        # at one state: (p, c, m, spec, x) -> (x_dot, u, lambda, bounds held); bipedsim.batch maps it over samples
        self.sample = _Step(lib.braun_feasible_sample, ptr, [*sizes[2:5], SPEC_SIZE, nx], [nx, 6, 10, 1])
        self._ptr = ptr

    def use(self, suffix: str) -> None:
        """Call the affine maps and guards named with `suffix` (bipedsim.braun.system.specialization; ""
        the masked ones) from now on; the same calling convention, the same context and warm start."""
        if suffix != self._suffix:
            self.ctx.affine = fn_struct(self.functions["gauss_affine" + suffix])
            self.ctx.guards = fn_struct(self.functions["gauss_guards" + suffix])
            self._suffix = suffix

    def spec(self, items, watch) -> np.ndarray:
        """A mode's bounds: active unilateral rows, watched rows, omega, mu and each foot's rows."""
        s = np.zeros(SPEC_SIZE)
        act = [ITEM_ROW[k] for k in ITEMS if k in items]
        wat = [ITEM_ROW[k] for k in ITEMS if k in watch]
        s[0], s[1:1 + len(act)] = len(act), act
        s[7], s[8:8 + len(wat)] = len(wat), wat
        s[14], s[15] = self.omega, self.mu
        for f, side in enumerate(SIDES):
            pts = [ITEM_ROWS[k] for k in (f"{side}_toe", f"{side}_heel") if k in items]
            base = 16 + 5 * f
            s[base] = len(pts)
            for i, (xr, zr) in enumerate(pts):
                s[base + 1 + i], s[base + 3 + i] = xr, zr
        return s

    def step_once(self, x, t, h, inputs) -> tuple[np.ndarray, np.ndarray]:
        """One step from Python (x_new, err); inputs = (p, c, m, o, spec)."""
        st = self.step
        st.inputs[0][:] = x
        st.inputs[1][0], st.inputs[2][0] = t, h
        for buf, value in zip(st.inputs[3:], inputs, strict=True):
            buf[:] = value
        if st.binding().call():
            raise RuntimeError(f"the feasible step's generated functions failed at t={t:.6g}")
        return st.outputs[0][:, 0].copy(), st.outputs[1][:, 0].copy()  # non-finite: the engine says so

    def outputs(self, x, p, c, m, spec) -> dict:
        """At a state x: the state derivative, the torques u, the real lambda and whether a bound
        of the QP holds (what the run reports at each sample)."""
        f = self.sample
        for buf, value in zip(f.inputs, (p, c, m, spec, x), strict=True):
            buf[:] = value
        xdot, u, lam, k = (o[:, 0].copy() for o in f.call())
        return {"xdot": xdot, "u": u, "lam": lam, "qp_binding": bool(k[0] > 0)}

    def rhs(self, x, p, c, m, spec) -> np.ndarray:
        """The state derivative at x."""
        return self.outputs(x, p, c, m, spec)["xdot"]

    @property
    def infeasible_calls(self) -> int:
        return int(self.ctx.infeasible_calls)

    @property
    def worst_violation(self) -> float:
        return float(self.ctx.worst_violation)
