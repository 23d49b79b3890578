"""braun7's stride map for `cycle` and init_from=cycle (bipedsim/periodic.py).

Section: just after a left heel strike, once its impact and the new active set are applied
(the state a run's heel-strike event hands on, and a run can start from).  The map's state is
z = (q, qd, s_right, s_left): the configuration with the left heel at x = 0 (the map is
invariant under translation; the slope tilts gravity, not the ground's x axis), the velocities,
and the state machine's leg states (Fig. 3; s_left = 1 there).  One application walks two
steps (a right, then the next left heel strike).  The section's constraints are those of the
items at rest on their constraint there (gap and rate zero: under `desired` the left heel, both
knees at their stops and the whole right foot; under `feasible` the right heel already lifts):
their gaps, and the left heel's x, fix the configuration's normal directions, their rows' rates
the velocity's.

The Jacobian is by central differences of whole strides (step 1e-4: under the feasible reading
the map is rough below ~1e-4 at the default tolerances, its QP changing working set inside a
mode) in the section's tangent coordinates (periodic.section_basis, periodic.difference_jacobian).
Not compiled sensitivities: a stride passes 7-11 contact modes (releases, impacts, knee stops,
the active-set choice after each); the compiled variational equations exist for olensek8's
phases only, and differentiating through the modes needs each event's saltation with the
active set held, which whole strides that keep the mode sequence give without new code.  Every perturbed stride must
visit the unperturbed one's modes in order (periodic.difference_jacobian says what happens
when one does not).

A stride map needs an autonomous system: a push (push_force) and a slope that starts later
(slope_start > 0) are disturbances at a time, refused by `cycle`.  init_from=cycle starts a run
on the orbit of its settings without the ground's disturbances (DISTURBANCES: the push and the
slope), which then act from t = 0 as they would hit the walking gait; the robot's own
properties (mass and length scales, the controller's model error) are part of its orbit (a
state of another robot's orbit would not even stand on the ground: its lengths differ).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import null_space

from ..contact import impact_map
from ..periodic import Stride, StrideProblem, orbit, section_basis, start_source
from .cases import DIST, SETTINGS
from .system import ITEM_ROW, ROWS, independent_rows
from .walker import BraunWalk, Mode, run

SECTION = ("just after a left heel strike (its impact and active set applied): (q, qd) with the left heel at "
           "x = 0, and the leg states (right, left) of Fig. 3")
DISTURBANCES = tuple(s.name for s in SETTINGS if s.group == DIST and s.name.startswith(("push_", "slope_")))
TIMED = {"push_force": 0.0, "slope_start": 0.0}  # disturbances at a time: not part of a stride map
SEED_READING = "desired"  # the reading that walks from rest; the others start from its walk (docs/modelling.md)
N_STATES = 2  # (right, left) after the 2 n continuous entries of z


def check_autonomous(settings: dict) -> None:
    """A ValueError unless the settings make the stride map autonomous (no disturbance at a time)."""
    for name, off in TIMED.items():
        if float(settings[name]) != off:
            raise ValueError(f"cycle: {name} = {settings[name]:g} is a disturbance at a time, not part of a periodic "
                             f"gait; set {name}={off:g} (init_from=cycle starts a disturbed run on the gait's orbit)")


class Section:
    """The section's geometry under one run's settings: its constraints, the normalization, the
    consistent projection, the tangent basis."""

    def __init__(self, settings: dict, params: dict):
        walk = BraunWalk(settings, params)
        self.model, self.system, self.n = walk.model, walk.system, walk.n
        self.system.p = walk.p_of(Mode(frozenset(), (1, 1), 0))  # the ground (the slope's gravity)
        self.heel_x = ROWS.index("left_heel_x")

    def resting(self, x: np.ndarray) -> list[str]:
        """The items at rest on their constraint, as the walker judges them (gap_tol, rate 1e-6): a run
        started at x sets its contacts (and, under the feasible reading, its watched items) from them."""
        return self.system.resting(x[:self.n], x[self.n:])

    def normalize(self, x: np.ndarray) -> np.ndarray:
        out = x.copy()
        out[0] -= self.model.point_position("left_heel", x[:self.n])[0]  # x is the translation
        return out

    def consistent(self, x: np.ndarray, items, gaps) -> np.ndarray:
        """x on the items' constraints: the configuration by Gauss-Newton onto their rows' values `gaps`
        (an impact fires at a gap of -gap_allowance, and the rows are held there), the left heel's x by
        translation; the velocity projected M-orthogonally onto their rows' null space."""
        n, q = self.n, x[:self.n].copy()
        gap_rows = [ITEM_ROW[k] for k in items]
        for _ in range(4):
            rows, _, A = self.system.rows(q, x[n:])
            q -= np.linalg.pinv(A[gap_rows]) @ (rows[gap_rows] - gaps)
        q = self.normalize(np.concatenate([q, x[n:]]))[:n]
        _, _, A = self.system.rows(q, x[n:])
        qd, _ = impact_map(self.model.mass_matrix(q), A[independent_rows(items)], x[n:])
        return np.concatenate([q, qd])

    def constraints(self, x: np.ndarray) -> tuple[list[str], np.ndarray]:
        """The section's items at x (at rest on their constraint) and their rows' values there."""
        items = self.resting(x)
        rows, _, _ = self.system.rows(x[:self.n], x[self.n:])
        return items, rows[[ITEM_ROW[k] for k in items]]

    def basis(self, z: np.ndarray) -> np.ndarray:
        n = self.n
        items, gaps = self.constraints(z[:2 * n])
        _, _, A = self.system.rows(z[:n], z[n:2 * n])
        Nq = null_space(A[[ITEM_ROW[k] for k in items] + [self.heel_x]])
        Nv = null_space(A[independent_rows(items)])
        tangent = section_basis(lambda x: self.consistent(x, items, gaps), z[:2 * n], Nq, Nv)
        return np.vstack([tangent, np.zeros((N_STATES, tangent.shape[1]))])  # the leg states: discrete


def _start(z: np.ndarray, n: int) -> dict:
    return {"x": z[:2 * n], "states": tuple(int(round(v)) for v in z[2 * n:])}


def stride_problem(case: str, settings: dict, params: dict) -> StrideProblem:
    """The stride map for `cycle`: SECTION, from the first left heel strike of the case walked from
    rest (under SEED_READING, walked until close, when the settings' reading is another)."""
    check_autonomous(settings)
    settings = dict(settings) | {"init_from": "rest"}
    section = Section(settings, params)
    n = section.n

    def stride_under(s):
        def stride(z):
            r = run(case, s, params, steps=2, start=_start(z, n), raw=True)  # the engine's result: no analysis
            ev = r.events[-1] if r.events else None
            if r.status != "walking" or ev is None or "left" not in ev.info.get("heel_strike", ()):
                raise RuntimeError(f"the stride did not reach the next left heel strike ({r.status}: {r.reason})")
            return Stride(np.concatenate([section.normalize(ev.x_plus), ev.info["states"]]), float(ev.t),
                          tuple(name for _, name in r.entries))
        return stride

    seed = settings | {"contact_release": SEED_READING}
    r = run(case, seed, params, steps=2, raw=True)  # from rest, to its first left heel strike
    ev = next((e for e in r.events if "left" in e.info.get("heel_strike", ())), None)
    if r.status != "walking" or ev is None:
        raise RuntimeError(f"{case} does not walk to a left heel strike from rest ({r.status}: {r.reason})")
    z0 = np.concatenate([section.normalize(ev.x_plus), ev.info["states"]])
    if settings["contact_release"] != SEED_READING:  # walk the seed reading's own gait until close
        seed_stride = stride_under(seed)
        for _ in range(40):  # near enough (1e-2) for the reading's own strides to take over
            z1 = seed_stride(z0).z
            done = np.max(np.abs(z1 - z0)) < 1e-2
            z0 = z1
            if done:
                break

    reference = [section.constraints(z0[:2 * n])]  # the section's items and gaps at the latest reference point

    def basis(z):
        reference[0] = section.constraints(z[:2 * n])
        return section.basis(z)

    def retract(z):  # a Newton step's end back on the reference's constraints, the leg states as they were
        return np.concatenate([section.consistent(z[:2 * n], *reference[0]), np.round(z[2 * n:])])

    stride = stride_under(settings)

    names = [*section.model.coordinates, *(f"d{c}" for c in section.model.coordinates), "state_right", "state_left"]
    return StrideProblem(z0=z0, stride=stride, basis=basis, retract=retract,
                         jacobian_method="central differences of whole strides (step 1e-4), mode-checked", eps=1e-4,
                         section=SECTION, names=names)


def orbit_settings(case: str, settings: dict) -> dict:
    """The settings of the orbit a run with init_from=cycle starts on: the ground's disturbances
    (DISTURBANCES: the push, the slope) at the case's own values."""
    from .. import cases

    own, _ = cases.settings_table(case).resolve(case, {})
    return dict(settings) | {k: own[k] for k in DISTURBANCES}


def start_on_cycle(case: str, settings: dict, params: dict) -> tuple[dict, dict]:
    """init_from=cycle: run()'s start at the fixed point of orbit_settings, and its record."""
    c, _ = orbit(case, orbit_settings(case, settings), params)
    n = (c.fixed_point.size - N_STATES) // 2
    return _start(c.fixed_point, n), start_source(c) | {"states": list(_start(c.fixed_point, n)["states"])}
