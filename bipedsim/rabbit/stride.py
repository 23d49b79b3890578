"""The stride map of a rabbit gait on the pre-impact section, and its multipliers.

P maps the state just before the left toe strikes (the right leg standing) to the same
state one stride (two steps) later: the impact, the hand-over from the torques there (under
the plain controller: the step's own hand-over has decayed by then) and two controlled
steps.  Horizontal position is taken relative to the stance toe (the map is invariant under
translation).  Its Jacobian by central finite differences; the largest |eigenvalue| below 1
means the gait is locally exponentially stable (the translation gives an eigenvalue 0).
"""

from __future__ import annotations

import numpy as np

from ..contact import hold_points
from .walker import RabbitWalker, controller


def _relative(walker, x, stance: str) -> np.ndarray:
    out = x.copy()
    out[walker.model.coordinates.index("x_hip")] -= walker.model.point_position(f"{stance}_toe", x[:walker.model.n])[0]
    return out


def stride_map(walker: RabbitWalker, x_minus: np.ndarray) -> np.ndarray:
    ph = walker.phases["ss_right"]
    ph.set_controller(controller(ph, walker.s, -1e3))
    u = ph.closed_loop(x_minus, 0.0)["u"]
    x_plus, _ = hold_points(walker.model, x_minus, ("left_toe",))
    walker.steps, walker.impacts, walker.strikes, walker.instances = [], [], [], []
    res = walker.run(steps=2, start=x_plus, leg="left", start_torques=u)
    if res.status != "walking":
        raise RuntimeError(f"the stride from the perturbed state did not complete: {res.reason}")
    return _relative(walker, res.events[-1].x_minus, "right")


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


def stride_problem(case: str, settings: dict, params: dict):
    """The stride map for `cycle` (bipedsim.periodic.StrideProblem): just before the left toe strikes,
    the state with the stance toe at x = 0; its Jacobian by central differences of whole strides
    (step 1e-6), in the coordinates tangent to the section (the swing toe's height zero) without the
    horizontal translation."""
    from scipy.linalg import null_space

    from ..periodic import StrideProblem

    walker = RabbitWalker(case, settings, params)
    model = walker.model
    n = model.n
    ix = model.coordinates.index("x_hip")
    res = walker.run(steps=2)
    if res.status != "walking":
        raise RuntimeError(res.reason)
    z0 = _relative(walker, next(e.x_minus for e in reversed(res.events) if e.phase == "ss_right"), "right")

    def step(z):  # stride_map, keeping the run's time
        w = RabbitWalker(case, settings, params)
        ph = w.phases["ss_right"]
        ph.set_controller(controller(ph, w.s, -1e3))
        u = ph.closed_loop(z, 0.0)["u"]
        x_plus, _ = hold_points(model, z, ("left_toe",))
        r = w.run(steps=2, start=x_plus, leg="left", start_torques=u)
        if r.status != "walking":
            raise RuntimeError(f"the stride did not complete: {r.reason}")
        return _relative(w, r.events[-1].x_minus, "right"), float(r.events[-1].t - r.t[0])

    def height(z):
        return model.point_position("left_toe", z[:n])[1]

    def basis(z):
        g = np.zeros((2, 2 * n))
        g[0, :n] = model.point_jacobian("left_toe", z[:n])[1]  # the section: the swing toe's height
        g[1, ix] = 1.0  # the translation (the map does not see it)
        return null_space(g)

    def jacobian(z, eps=1e-6):
        B = basis(z)
        cols = []
        for j in range(B.shape[1]):
            plus, _ = step(z + eps * B[:, j])
            minus, _ = step(z - eps * B[:, j])
            cols.append(B.T @ (plus - minus) / (2 * eps))
        return np.column_stack(cols)

    def retract(z):  # back onto the section (toe height zero) and the stance toe at x = 0
        z = z.copy()
        for _ in range(3):
            J = model.point_jacobian("left_toe", z[:n])[1]
            z[:n] -= J * height(z) / (J @ J)
        return _relative(walker, z, "right")

    names = [*model.coordinates, *(f"d{c}" for c in model.coordinates)]
    return StrideProblem(z0=z0, step=step, basis=basis, jacobian=jacobian, retract=retract,
                         jacobian_method="central differences of whole strides (step 1e-6)", names=names)
