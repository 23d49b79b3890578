"""The stride map of a rabbit gait on the pre-impact section, and its multipliers.

P maps the state just before the left toe strikes (the right leg standing) to the same
state one stride (two steps) later: the impact, the hand-over from the torques there (under
the plain controller: the step's own hand-over has decayed by then) and two controlled
steps.  Horizontal position is taken relative to the stance toe (the map is invariant under
translation).  Its Jacobian by central finite differences; the largest |eigenvalue| below 1
means the gait is locally exponentially stable (the translation gives an eigenvalue 0).
`stride_problem` gives `cycle` (bipedsim/periodic.py) the same map in the section's
tangent coordinates.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import null_space

from ..contact import hold_points
from ..periodic import Stride, StrideProblem
from .walker import RabbitWalker, controller

SECTION = "just before the left toe strikes (the right leg standing): (q, qd) with the stance (right) toe at x = 0"


def _relative(walker, x, stance: str) -> np.ndarray:
    out = x.copy()
    out[walker.model.coordinates.index("x_hip")] -= walker.model.point_position(f"{stance}_toe", x[:walker.model.n])[0]
    return out


def start_after(walker: RabbitWalker, x_minus: np.ndarray) -> dict:
    """walker.run keywords for the step that the left toe's strike at x_minus starts: the impact,
    and the torques before it (the right stance's plain controller) for the hand-over."""
    ph = walker.phases["ss_right"]
    ph.set_controller(controller(ph, walker.s, -1e3))
    u = ph.closed_loop(x_minus, 0.0)["u"]
    x_plus, _ = hold_points(walker.model, x_minus, ("left_toe",))
    return {"start": x_plus, "leg": "left", "start_torques": u}


def stride(walker: RabbitWalker, x_minus: np.ndarray) -> Stride:
    """One stride from the pre-impact state x_minus, on one walker (its record cleared)."""
    walker.steps, walker.impacts, walker.strikes, walker.instances = [], [], [], []
    res = walker.run(steps=2, **start_after(walker, x_minus))
    if res.status != "walking":
        raise RuntimeError(f"the stride did not complete: {res.reason}")
    return Stride(_relative(walker, res.events[-1].x_minus, "right"), float(res.events[-1].t - res.t[0]),
                  tuple(name for _, name in res.entries))


def stride_map(walker: RabbitWalker, x_minus: np.ndarray) -> np.ndarray:
    return stride(walker, x_minus).z


def multipliers(case: str, settings: dict, model_params: dict, settle_steps: int = 30, eps: float = 1e-6):
    """(|eigenvalues| of dP/dx sorted descending, the fixed point's residual |P(x*) - x*|)."""
    walker = RabbitWalker(case, settings, model_params)
    res = walker.run(steps=settle_steps)
    x_star = next(e.x_minus for e in reversed(res.events) if e.phase == "ss_right")
    x_star = _relative(walker, x_star, "right")
    P0 = stride_map(walker, x_star)
    n = x_star.size
    J = np.zeros((n, n))
    for i in range(n):
        d = np.zeros(n)
        d[i] = eps
        J[:, i] = (stride_map(walker, x_star + d) - stride_map(walker, x_star - d)) / (2 * eps)
    return np.sort(np.abs(np.linalg.eigvals(J)))[::-1], float(np.max(np.abs(P0 - x_star)))


def stride_problem(case: str, settings: dict, params: dict) -> StrideProblem:
    """The stride map for `cycle`: SECTION; its Jacobian by central differences of whole strides
    (step 1e-6) in the coordinates tangent to the section (the swing toe's height zero) without the
    horizontal translation.  One walker makes every stride."""
    walker = RabbitWalker(case, settings, params)
    model = walker.model
    n = model.n
    ix = model.coordinates.index("x_hip")
    res = walker.run(steps=2)
    if res.status != "walking":
        raise RuntimeError(res.reason)
    z0 = _relative(walker, next(e.x_minus for e in reversed(res.events) if e.phase == "ss_right"), "right")

    def height(z):
        return model.point_position("left_toe", z[:n])[1]

    def basis(z):
        g = np.zeros((2, 2 * n))
        g[0, :n] = model.point_jacobian("left_toe", z[:n])[1]  # the section: the swing toe's height
        g[1, ix] = 1.0  # the translation (the map does not see it)
        return null_space(g)

    def retract(z):  # back onto the section (toe height zero) and the stance toe at x = 0
        z = z.copy()
        for _ in range(3):
            J = model.point_jacobian("left_toe", z[:n])[1]
            z[:n] -= J * height(z) / (J @ J)
        return _relative(walker, z, "right")

    names = [*model.coordinates, *(f"d{c}" for c in model.coordinates)]
    return StrideProblem(z0=z0, stride=lambda z: stride(walker, z), basis=basis, retract=retract,
                         jacobian_method="central differences of whole strides (step 1e-6)", section=SECTION,
                         names=names)


def start_on_cycle(walker: RabbitWalker, case: str, settings: dict, params: dict) -> tuple[dict, dict]:
    """init_from=cycle: walker.run keywords for a run from the fixed point's impact (time 0 just
    after it), and the start's record (initial_state_source)."""
    from ..periodic import orbit, start_source

    c, _ = orbit(case, settings, params)
    return start_after(walker, c.fixed_point), start_source(c)
