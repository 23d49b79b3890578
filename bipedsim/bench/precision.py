"""Extended-precision references: a CasADi SX Function's algorithm replayed in mpmath.

The reference Jacobian of a compiled function is a central difference of its own
expression graph evaluated with 50 significant digits and a step of 1e-20: truncation
error ~1e-40, rounding ~1e-30, so every double-precision method is compared against
a reference exact to the last bit of a double.
"""

from __future__ import annotations

import casadi as cs
import mpmath
import numpy as np

DIGITS = 50
STEP = mpmath.mpf("1e-20")

_BINARY = {
    cs.OP_ADD: lambda a, b: a + b, cs.OP_SUB: lambda a, b: a - b, cs.OP_MUL: lambda a, b: a * b,
    cs.OP_DIV: lambda a, b: a / b, cs.OP_POW: lambda a, b: a ** b, cs.OP_CONSTPOW: lambda a, b: a ** b,
    cs.OP_ATAN2: mpmath.atan2, cs.OP_FMIN: min, cs.OP_FMAX: max,
    cs.OP_EQ: lambda a, b: mpmath.mpf(a == b), cs.OP_NE: lambda a, b: mpmath.mpf(a != b),
    cs.OP_LT: lambda a, b: mpmath.mpf(a < b), cs.OP_LE: lambda a, b: mpmath.mpf(a <= b),
    cs.OP_IF_ELSE_ZERO: lambda c, x: x if c != 0 else mpmath.mpf(0),
}
_UNARY = {
    cs.OP_NEG: lambda a: -a, cs.OP_SQ: lambda a: a * a, cs.OP_TWICE: lambda a: 2 * a, cs.OP_INV: lambda a: 1 / a,
    cs.OP_SQRT: mpmath.sqrt, cs.OP_SIN: mpmath.sin, cs.OP_COS: mpmath.cos, cs.OP_TAN: mpmath.tan,
    cs.OP_EXP: mpmath.exp, cs.OP_LOG: mpmath.log, cs.OP_FABS: abs, cs.OP_ATAN: mpmath.atan,
    cs.OP_TANH: mpmath.tanh, cs.OP_SIGN: mpmath.sign,
}


class MpFunction:
    """Evaluate an SXFunction's instructions in mpmath (dense inputs and outputs)."""

    def __init__(self, f: cs.Function):
        if not f.is_a("SXFunction"):
            raise ValueError(f"{f.name()} is not an SX function")
        self.f = f
        self.program = [(f.instruction_id(k), f.instruction_output(k), f.instruction_input(k),
                         f.instruction_constant(k) if f.instruction_id(k) == cs.OP_CONST else None)
                        for k in range(f.n_instructions())]
        unknown = {op for op, *_ in self.program} - set(_BINARY) - set(_UNARY) - {
            cs.OP_INPUT, cs.OP_OUTPUT, cs.OP_CONST}
        if unknown:
            raise NotImplementedError(f"{f.name()}: operations {sorted(unknown)} not replayed")

    def __call__(self, inputs: list[list]) -> list[list]:
        f = self.f
        w = [None] * f.sz_w()
        out = [[mpmath.mpf(0)] * f.nnz_out(i) for i in range(f.n_out())]
        for op, o, i, const in self.program:
            if op == cs.OP_INPUT:
                w[o[0]] = inputs[i[0]][i[1]]
            elif op == cs.OP_OUTPUT:
                out[o[0]][o[1]] = w[i[0]]
            elif op == cs.OP_CONST:
                w[o[0]] = mpmath.mpf(const)
            elif op in _UNARY:
                w[o[0]] = _UNARY[op](w[i[0]])
            else:
                w[o[0]] = _BINARY[op](w[i[0]], w[i[1]])
        return out


def reference_jacobian(f: cs.Function, inputs: list[np.ndarray], wrt: int = 2, output: int = 0) -> np.ndarray:
    """d output / d (inputs[0..wrt-1] stacked), by central differences in DIGITS digits."""
    mp = MpFunction(f)
    with mpmath.workdps(DIGITS):
        base = [[mpmath.mpf(float(v)) for v in np.ravel(a, order="F")] for a in inputs]
        cols = []
        for i in range(wrt):
            for j in range(len(base[i])):
                plus = [list(b) for b in base]
                minus = [list(b) for b in base]
                plus[i][j] += STEP
                minus[i][j] -= STEP
                fp, fm = mp(plus)[output], mp(minus)[output]
                cols.append([float((a - b) / (2 * STEP)) for a, b in zip(fp, fm)])
    return np.array(cols).T


def reference_value(f: cs.Function, inputs: list[np.ndarray], output: int = 0) -> np.ndarray:
    mp = MpFunction(f)
    with mpmath.workdps(DIGITS):
        base = [[mpmath.mpf(float(v)) for v in np.ravel(a, order="F")] for a in inputs]
        return np.array([float(v) for v in mp(base)[output]])
