"""The stride-to-stride (Poincare) map of olensek8, its fixed point and multipliers.

Section: the start of a left single support (the right toe's take-off).  The map's
state is the walker's state there, made translation-invariant (the stance toe at
x = 0), with the controller's memory: the between-step controller's (Ldot, the last step's
speed) and the torques the double support ended with (the next phase's hand-over starts from
them): z = (q, qd, Ldot, v_prev, u).  One application walks two steps.  Its Jacobian, by
central differences over perturbations tangent to the single-support constraints,
gives the multipliers: the gait is a stable limit cycle when all lie inside the unit
circle.  sensitivity.StrideSensitivity gives the same Jacobian from one stride's compiled
variational sensitivities.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import null_space

from ..contact import hold_points
from ..periodic import Stride, StrideProblem, section_basis
from .walker import OlensekWalker

SECTION = ("the start of a left single support (the right toe's take-off): (q, qd) with the stance (left) toe "
           "at x = 0, and the controller's memory (Ldot, the last step's speed, the hand-over torques)")


class StrideMap:
    def __init__(self, case: str, settings: dict, model_params: dict | None = None):
        self.case, self.settings, self.model_params = case, settings, model_params or {}
        probe = OlensekWalker(case, settings, self.model_params)
        self.model = probe.model
        self.n = probe.model.n
        self.ix = probe.model.coordinates.index("xH")

    def _normalize(self, x: np.ndarray) -> np.ndarray:
        z = x.copy()
        z[self.ix] -= self.model.point_position("left_toe", x[: self.n])[0]
        return z

    def consistent(self, x: np.ndarray) -> np.ndarray:
        """x with its velocity projected (M-orthogonally) onto the stance toe held at rest."""
        return hold_points(self.model, x, ("left_toe",))[0]

    def __call__(self, z: np.ndarray) -> tuple[np.ndarray, str]:
        """z = (x, Ldot, v_prev) at a left SS start -> the same two steps later, and the status.

        A perturbed configuration moves the toe's velocity off zero to first order, so the
        start is made consistent first (a smooth map: it does not bias the derivative)."""
        w, res = self.walk(z)
        if res.status != "walking":
            return np.full_like(z, np.nan), res.reason
        return self.section(w, res), res.status

    def split(self, z: np.ndarray) -> tuple[np.ndarray, float, float, np.ndarray]:
        """z -> (x, Ldot, v_prev, u)."""
        k = 2 * self.n
        return z[:k], float(z[k]), float(z[k + 1]), z[k + 2:]

    def walk(self, z: np.ndarray, steps: int = 2):
        """A walker and its run of `steps` steps from z (its start made consistent)."""
        x, Ldot, v_prev, u = self.split(z)
        w = OlensekWalker(self.case, self.settings, self.model_params)
        w.adaptation.Ldot = Ldot
        w.adaptation.speeds = [v_prev]
        return w, w.run(steps=steps, start=self.consistent(x), leg="left", start_torques=u)

    def section(self, w: OlensekWalker, res) -> np.ndarray:
        """The map's state where a walk ended (a left SS start)."""
        return np.concatenate([self._normalize(res.x[-1]), [w.adaptation.Ldot, w.adaptation.speeds[-1]],
                               w.last_torques])

    def settle(self, strides: int = 30) -> np.ndarray:
        """A point near the fixed point: the state after walking `strides` strides from the start."""
        w = OlensekWalker(self.case, self.settings, self.model_params)
        res = w.run(steps=2 * strides)
        if res.status != "walking":
            raise RuntimeError(f"{self.case} does not walk {2 * strides} steps: {res.reason}")
        return self.section(w, res)

    def tangent_basis(self, z: np.ndarray) -> np.ndarray:
        """An orthonormal basis of the section's tangent space at z, and the controller memory.

        The section holds the stance toe at rest on the ground: J(q) dq = 0 and
        J dqd + (dJ dq) qd = 0.  Its tangent space is the image of the null-space directions
        (dq, dqd) in null(J) x null(J) under the derivative of `consistent` (which corrects the
        velocity of a moved configuration), orthonormalized.  Only then are the input chart
        w -> consistent(z + B w) and the output coordinates B^T (z' - z) inverse to each other
        to first order, and the Jacobian's eigenvalues the map's: with the plain null-space
        directions the velocity correction of a configuration direction has a component along
        the velocity directions, a shear that changes the eigenvalues (case3: 0.70 against 0.60)."""
        n, m = self.n, z.size - 2 * self.n - 2
        Nq = null_space(self.model.point_jacobian("left_toe", z[:n]))  # J dqd = 0 is linear in qd: the same space
        tangent = section_basis(self.consistent, z[:2 * n], Nq, Nq)
        k = Nq.shape[1]
        B = np.zeros((2 * n + 2 + m, 2 * k + 2 + m))
        B[:2 * n, :2 * k] = tangent
        B[2 * n:, 2 * k:] = np.eye(2 + m)  # the controller's memory: Ldot, v_prev, the torques
        return B

    def multipliers(self, z: np.ndarray, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """Eigenvalues of the map's Jacobian in tangent coordinates, and the Jacobian."""
        B = self.tangent_basis(z)
        cols = []
        for j in range(B.shape[1]):
            plus, _ = self(z + eps * B[:, j])
            minus, _ = self(z - eps * B[:, j])
            cols.append(B.T @ (plus - minus) / (2 * eps))  # back into the basis (B orthonormal)
        Jac = np.column_stack(cols)
        return np.linalg.eigvals(Jac), Jac


def stride_problem(case: str, settings: dict, params: dict) -> StrideProblem:
    """The stride map for `cycle` (bipedsim/periodic.py): SECTION; its Jacobian from one stride's
    compiled variational sensitivities (sensitivity.StrideSensitivity)."""
    from .sensitivity import StrideSensitivity

    sm = StrideMap(case, settings, params)
    sens = StrideSensitivity(sm)
    z0 = sm.settle(1)

    def stride(z):
        w, res = sm.walk(z)
        if res.status != "walking":
            raise RuntimeError(res.reason)
        return Stride(sm.section(w, res), float(res.t[-1] - res.t[0]), tuple(name for _, name in res.entries))

    n = sm.n
    toe0 = sm.model.point_position("left_toe", z0[:n])  # where the section holds the stance toe

    def retract(z):  # the configuration back on the toe's contact, the velocities consistent with it
        z = z.copy()
        for _ in range(3):
            z[:n] -= np.linalg.pinv(sm.model.point_jacobian("left_toe", z[:n])) @ (
                sm.model.point_position("left_toe", z[:n]) - toe0)
        z[:2 * n] = sm.consistent(z[:2 * n])
        return z

    names = [*sm.model.coordinates, *(f"d{c}" for c in sm.model.coordinates), "Ldot", "v_prev"]
    names += [f"u{i}" for i in range(z0.size - len(names))]
    return StrideProblem(z0=z0, stride=stride, basis=sm.tangent_basis, jacobian=lambda z: sens.jacobian(z)[1],
                         retract=retract, jacobian_method="compiled variational sensitivities (StrideSensitivity)",
                         section=SECTION, names=names[: z0.size])


def start_on_cycle(walker: OlensekWalker, case: str, settings: dict, params: dict) -> tuple[dict, dict]:
    """init_from=cycle: the walker's memory set to the fixed point's, and the run's start
    (walker.run keywords) there; with the start's record (initial_state_source)."""
    from ..periodic import orbit, start_source

    c, problem = orbit(case, settings, params)
    sm = StrideMap(case, settings, params)
    x, Ldot, v_prev, u = sm.split(c.fixed_point)
    walker.adaptation.Ldot = Ldot
    walker.adaptation.speeds = [v_prev]
    return {"start": sm.consistent(x), "leg": "left", "start_torques": u}, start_source(c)
