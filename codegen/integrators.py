"""A whole Dormand-Prince 5(4) step as one SX expression, so that it compiles to one call.

The runtime's engine (bipedsim/hybrid.py) controls the step size from the returned
error estimate y5 - y4 and locates events on this same step function.  Tableau: Hairer,
Norsett & Wanner, Solving ODEs I, table II.5.2 (the runtime keeps the same table for its
numpy reference step).
"""

from __future__ import annotations

import sympy as sp

R = sp.Rational
C = (0, R(1, 5), R(3, 10), R(4, 5), R(8, 9), 1, 1)
A = (
    (),
    (R(1, 5),),
    (R(3, 40), R(9, 40)),
    (R(44, 45), R(-56, 15), R(32, 9)),
    (R(19372, 6561), R(-25360, 2187), R(64448, 6561), R(-212, 729)),
    (R(9017, 3168), R(-355, 33), R(46732, 5247), R(49, 176), R(-5103, 18656)),
    (R(35, 384), 0, R(500, 1113), R(125, 192), R(-2187, 6784), R(11, 84)),
)
B4 = (R(5179, 57600), 0, R(7571, 16695), R(393, 640), R(-92097, 339200), R(187, 2100), R(1, 40))
E = tuple(b5 - b4 for b5, b4 in zip(A[-1] + (0,), B4))  # y5 - y4 = h sum E_i k_i


def _combine(weights, k):
    terms = [float(w) * kj for w, kj in zip(weights, k) if w != 0]
    out = terms[0]
    for term in terms[1:]:
        out = out + term
    return out


def dopri5_step(rhs, x, t, h, with_outputs: bool = False, k1=None):
    """(y5, y5 - y4) of one step of x' = rhs(x, t) from (t, x) with step h (SX or MX).

    rhs returns the state derivative, or a list whose first entry it is.  The last stage
    is evaluated at y5 (first same as last): with_outputs also returns that stage's list,
    so that what the right-hand side computes there (contact forces, ...) comes with the
    step, and k1, when given, is the derivative at (t, x) from the previous step's last
    stage (six evaluations instead of seven).  With MX and rhs a Function call, the
    generated step calls the right-hand side instead of inlining copies of it.
    """
    def derivative(outs):
        return outs[0] if isinstance(outs, (list, tuple)) else outs

    k = [derivative(rhs(x, t)) if k1 is None else k1]
    for i in range(1, 7):
        xi = x + h * _combine(A[i], k)
        outs = rhs(xi, t + float(C[i]) * h)
        k.append(derivative(outs))
    err = h * _combine(E, k)
    return (xi, err, outs) if with_outputs else (xi, err)
