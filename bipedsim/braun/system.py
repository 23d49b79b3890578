"""The braun7 system at run time: masks, controller vectors, and the contact logic.

The compiled functions (codegen/models/braun7_control.py) take a 0/1 mask over the ten
constraint rows; here a *contact set* is the set of active unilateral items (toe and heel
of each foot, each knee stop).  An active toe or heel holds its point's z (non-
penetration) and x (no-slip) rows; an active knee its stop row.

Contact logic (docs/modelling.md):

* impact: when an inactive item's gap reaches zero, the velocity is projected
  M-orthogonally onto the null space of the rows of the new set (plastic), with the
  impact set chosen among the touching items so that no active item takes a pulling
  impulse and no touching item left out approaches the ground or its stop;
* active set: after every impact and every release, among the touching items (gap and
  rate zero) the set is chosen by enumeration so that every active item's force pushes
  (real, or of the Q_d-driven motion, by the reading) and no inactive touching item has a
  penetrating acceleration; locked items (the stance knee in state 1 under the locked
  readings) are always in.  If no set satisfies every condition (eq. (7) makes the forces
  depend on the set), the set with the smallest violation is taken and the event counted.

Feasible torques (contact_release=feasible): release and the active set as under
`desired`, but the torques are eq. (7) made physically feasible: u minimizes eq. (5)'s
M-weighted acceleration error subject to no pulling real force on an active item and no
sinking of an inactive item resting on its constraint (a small QP, bipedsim/qp.py; eq. (7)
is its unconstrained solution, so it departs from the paper only where eq. (7) would pull).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..contact import impact_map
from ..generated import model_entry
from ..qp import solve_qp

# The layout of the generated functions' rows, items, controller vector c and guards, as
# codegen/models/braun7_control.py wrote it into the manifest (one source, not a copy).
LAYOUT = model_entry("braun7")["gauss"]
ROWS = tuple(LAYOUT["rows"])
ITEMS = tuple(LAYOUT["unilateral"])  # toe and heel of each foot, each knee stop
ITEM_ROW = dict(zip(ITEMS, LAYOUT["unilateral_rows"]))  # the unilateral row of each item
# an active toe or heel holds its point's x (no-slip) and z (non-penetration) rows, a knee its stop row
ITEM_ROWS = {k: tuple(ROWS.index(r) for r in (f"{k}_x", f"{k}_z")) if "knee" not in k else (ITEM_ROW[k],)
             for k in ITEMS}
C_INDEX = {name: i for i, name in enumerate(LAYOUT["control_params"])}  # each controller entry's index in c
# c ends with the parameter vector p_c of the controller's model (eq. 7's M and A, the desired motion)
C_MODEL = slice(min(i for k, i in C_INDEX.items() if k.startswith("model_")), len(C_INDEX))
LEG_PARAMS = tuple(name.removeprefix("right_") for name in LAYOUT["control_params"] if name.startswith("right_"))
GUARD_NAMES = tuple(LAYOUT["guards"])
GUARD_OPTIONS = tuple(LAYOUT["guard_options"])
SIDES = ("right", "left")
# the row masks whose hot functions are also generated specialized (to the mask and to p_c = p), and
# those functions' names: the masked ones' with the suffix (codegen/models/braun7_control.py)
SPECIALIZED = LAYOUT["specialized"]
SPECIALIZED_MASKS = frozenset(SPECIALIZED["masks"])


def row_mask(items) -> np.ndarray:
    m = np.zeros(len(ROWS))
    for k in items:
        m[list(ITEM_ROWS[k])] = 1.0
    return m


def specialization(m, p, c) -> str:
    """The suffix of the compiled functions a mode with row mask m, plant parameters p and controller
    vector c calls: those specialized to its mask (0/1 products folded; the controller's model the
    plant's, so eq. (7)'s M, A and solves computed once) when m is one of SPECIALIZED_MASKS and the
    controller's model p_c (the tail of c) is p bit for bit; else "" (the masked functions: an
    unlisted mode, a model-error run).  Both give the same numbers (tests/test_braun_specialized.py)."""
    key = "".join("1" if v else "0" for v in m)
    single = np.asarray(c, dtype=float)[C_MODEL].tobytes() == np.asarray(p, dtype=float).tobytes()
    return SPECIALIZED["suffix"].format(mask=key) if key in SPECIALIZED_MASKS and single else ""


def independent_rows(items) -> list[int]:
    """The active rows without a flat foot's redundant toe x (the compiled rule)."""
    rows = sorted(r for k in items for r in ITEM_ROWS[k])
    for side in SIDES:
        if f"{side}_toe" in items and f"{side}_heel" in items:
            rows.remove(ITEM_ROWS[f"{side}_toe"][0])
    return rows


class BraunSystem:
    """Compiled functions of one model and the settings of one run."""

    def __init__(self, model, settings: dict, p_controller=None):
        self.model = model
        self.f = model.functions
        self.p = np.array(model.p)
        # the controller's model (model error: controller_mass_scale, controller_length_scale); the plant's by default
        self.p_controller = np.array(model.p if p_controller is None else p_controller, dtype=float)
        self.s = settings
        self.reading = settings["contact_release"]
        self.feasible = self.reading == "feasible"
        self.use_desired = 1.0 if self.reading in ("desired", "feasible") else 0.0
        self.locked_knee = self.reading in ("desired", "physical_locked", "feasible")
        self.watch_omega = float(settings["watch_omega"])
        self.knee_latch = settings["knee_latch"] == "1"
        self.friction_limit = float(settings["friction_limit"])
        self.qp_worst_violation = 0.0  # the feasible reading's worst infeasible QP (N, N m or m/s^2)
        self.qp_infeasible_calls = 0
        self._qp_start: dict = {}  # the last working set of each contact set (a warm start only)
        self.lock_states = tuple(int(k) for k in str(settings["knee_lock_states"]).split(","))
        self.gap_tol = float(settings["gap_tol"])
        self.n = model.n
        self.inconsistent_events = 0
        # release thresholds (N): an active toe / heel releases when its force falls to this
        self.threshold = {k: float(settings[f"release_force_{k.split('_')[1]}"]) if "knee" not in k else 0.0
                          for k in ITEMS}

    # --- controller vector c and guard options o -----------------------------------
    def control_vector(self, states: tuple[int, int], push: float, settings: dict | None = None) -> np.ndarray:
        """c for leg states (right, left) and a push force (N); the gains of `settings` (a stage of
        the run's changes) or the run's."""
        s = self.s if settings is None else settings
        c = np.zeros(len(C_INDEX))
        c[C_INDEX["k_body"]], c[C_INDEX["b_body"]] = s["k_body"], s["b_body"]
        c[C_INDEX["theta_b"]] = math.radians(s["theta_b"])
        for side, k in zip(SIDES, states):
            for name in LEG_PARAMS:
                v = s[f"{name}_s{k}"]
                c[C_INDEX[f"{side}_{name}"]] = math.radians(v) if name.startswith("theta") else float(v)
        c[C_INDEX["push_force"]] = push
        c[C_MODEL] = self.p_controller
        return c

    def locked(self, states: tuple[int, int]) -> set[str]:
        """Items that may not release: the stance knee in state 1 under the locked readings."""
        return {f"{side}_knee" for side, k in zip(SIDES, states) if self.locked_knee and k in self.lock_states}

    # --- evaluations ----------------------------------------------------------------
    def dynamics(self, q, qd, c, items, watch=(), feasible: bool | None = None) -> dict:
        """Accelerations, torques and forces (real and desired) in the set `items`; under the
        feasible reading (or feasible=True) u, q_dd, lambda and the row accelerations are those
        of its QP, else eq. (7)'s."""
        out = self.f["gauss_dynamics"](q, qd, self.p, c, row_mask(items))
        names = ("qdd", "u", "lam", "qdd_d", "lam_d", "row_acc", "row_acc_d", "rows", "row_rates", "Qd")
        d = {k: out[i][:, 0].copy() for i, k in enumerate(names)} | {"A": out[10].copy(), "b": out[11][:, 0].copy()}
        d["u_eq7"] = d["u"]
        if self.feasible if feasible is None else feasible:
            d |= self.feasible_motion(q, qd, self.p, c, items, watch)
        return d

    def feasible_motion(self, q, qd, p, c, items, watch=()) -> dict:
        """The feasible reading's torques and the real motion they give (eqs. 4, 5).

        u minimizes 1/2 u'Gu - rhs'u (eq. 5's M-weighted error to the desired acceleration; on
        G's null space a tiny tie-break, _split_null_space) subject to lambda_i >= 0 on the
        active unilateral items; on the watched items (inactive, resting on their constraint
        when the mode began) a gap acceleration >= -w^2 gap - 2 w rate (>= 0 at zero gap and
        rate: no sinking); with friction_limit mu > 0, |F_x| <= mu F_z on each foot in contact."""
        # the bounds are the controller's prediction (its model, p_c in c); the motion is the plant's
        G, null, rhs, qdd0, qdd_u, lam0, lam_u, acc0, acc_u, rows, rates, lam0_real, lam_u_real = (
            o.copy() for o in self.f["gauss_affine"](q, qd, p, c, row_mask(items)))
        rhs = rhs[:, 0]
        act = [ITEM_ROW[k] for k in ITEMS if k in items]
        wat = [ITEM_ROW[k] for k in ITEMS if k in watch]
        w = self.watch_omega
        C = [lam_u[act], acc_u[wat]]
        d = [-lam0[act, 0], -acc0[wat, 0] - w * w * rows[wat, 0] - 2 * w * rates[wat, 0]]
        if self.friction_limit > 0:  # Coulomb: |F_x| <= mu F_z on each foot (its toe and heel summed)
            mu = self.friction_limit
            for side in SIDES:
                pts = [ITEM_ROWS[k] for k in (f"{side}_toe", f"{side}_heel") if k in items]
                if pts:
                    x, z = [r[0] for r in pts], [r[1] for r in pts]
                    Fx_u, Fz_u = lam_u[x].sum(axis=0), lam_u[z].sum(axis=0)
                    Fx0, Fz0 = lam0[x, 0].sum(), lam0[z, 0].sum()
                    C.append(np.array([mu * Fz_u - Fx_u, mu * Fz_u + Fx_u]))
                    d.append(np.array([Fx0 - mu * Fz0, -Fx0 - mu * Fz0]))
        C, d = np.vstack(C), np.concatenate(d)
        H, f, T = self._split_null_space(G, null, rhs)
        key = (frozenset(items), frozenset(watch))
        res = solve_qp(H, f, C @ T, d, start=self._qp_start.get(key, ()))
        self._qp_start[key] = res.active
        if not res.exact:
            self.qp_infeasible_calls += 1
            self.qp_worst_violation = max(self.qp_worst_violation, res.violation)
        u = T @ res.u
        return {"u": u, "qdd": qdd0[:, 0] + qdd_u @ u, "lam": lam0_real[:, 0] + lam_u_real @ u,
                "row_acc": acc0[:, 0] + acc_u @ u, "qp": res, "qp_problem": (T @ H @ T.T, T @ f, C, d)}

    @staticmethod
    def _split_null_space(G, null, rhs):
        """The QP's objective in coordinates v = T^T u that split off G's null space.

        G is singular exactly on range(Z) (torques that only load the constraints), where eq.
        (7)'s penalty Z Z^T is positive; elsewhere Z Z^T is zero, and in a mode without such
        torques it is round-off (1e-28).  T = [R N] (eigenvectors of Z Z^T: N with eigenvalues
        above 1e-12, its entries being O(0.01-1) m^2 where it exists, R the rest); on R the
        objective is G's, on N (where G and rhs are round-off, dropped) the tie-break
        1e-6 max(G_ii) Z Z^T / max eig: nearly free, so that the bounds use these torques
        first, and zero when no bound binds (eq. (7)'s minimum-norm u).  Returns (H, f, T)."""
        if np.trace(null) <= 1e-12:  # Z Z^T is positive semidefinite: no eigenvalue above this
            return G, rhs, np.eye(G.shape[0])
        ev, V = np.linalg.eigh(null)
        on_null = ev > 1e-12
        R, N = V[:, ~on_null], V[:, on_null]
        T = np.hstack([R, N])
        k = R.shape[1]
        H = np.zeros_like(G)
        H[:k, :k] = R.T @ G @ R
        H[k:, k:] = np.diag(1e-6 * np.max(np.diag(G)) * ev[on_null] / ev[on_null].max())
        return H, np.concatenate([R.T @ rhs, np.zeros(N.shape[1])]), T

    def rows(self, q, qd):
        """Every row's value (gap), rate and gradient A (they depend on the state only)."""
        out = self.f["gauss_dynamics"](q, qd, self.p, self.control_vector((1, 1), 0.0), row_mask(()))
        return out[7][:, 0].copy(), out[8][:, 0].copy(), out[10].copy()

    def touching(self, q, qd) -> tuple[list[str], dict, dict]:
        """Items at zero gap (within gap_tol), with their gap rates."""
        rows, rates, _ = self.rows(q, qd)
        gaps = {k: rows[ITEM_ROW[k]] for k in ITEMS}
        vel = {k: rates[ITEM_ROW[k]] for k in ITEMS}
        return [k for k in ITEMS if abs(gaps[k]) <= self.gap_tol], gaps, vel

    def resting(self, q, qd, tol_v: float = 1e-6) -> list[str]:
        """Items at zero gap (within gap_tol) and at rest on it (|rate| <= tol_v)."""
        touch, _, vel = self.touching(q, qd)
        return [k for k in touch if abs(vel[k]) <= tol_v]

    # --- impact ---------------------------------------------------------------------
    def impact(self, q, qd, items, new_items, locked=()) -> tuple[np.ndarray, frozenset, dict]:
        """Plastic impact onto a consistent subset of the touching items.

        `items` are the active items before, `new_items` the ones whose gap just closed.
        Under the physical readings the subset is the largest in which no active item
        takes a pulling impulse and no touching item left out approaches; under the
        desired reading every active item stays (the desired forces decide after it).
        Returns (qd_plus, impact set, info).
        """
        touch, gaps, vel = self.touching(q, qd)
        cand = sorted(set(touch) | set(items) | set(new_items), key=ITEMS.index)
        M = self.model.mass_matrix(q)
        _, _, A = self.rows(q, qd)
        if self.feasible and not self.knee_latch:
            locked = ()  # the knee stop is unilateral in impacts too: a pulling knee impulse releases it
        elif self.use_desired and not self.feasible:  # no release at an impact: the desired forces decide after it
            keep = sorted(set(items) | set(new_items) | {k for k in cand if vel[k] < 0}, key=ITEMS.index)
            rows = independent_rows(keep)
            qd_plus, imp = impact_map(M, A[rows], qd)
            return qd_plus, frozenset(keep), {"impulses": {ROWS[r]: float(v) for r, v in zip(rows, imp)},
                                              "impact_violation": 0.0}
        best = None
        for size in range(len(cand), 0, -1):
            for subset in itertools.combinations(cand, size):
                if not set(new_items) <= set(subset) or not set(locked) & set(cand) <= set(subset):
                    continue
                rows = independent_rows(subset)
                qd_plus, imp = impact_map(M, A[rows], qd)
                impulse = dict(zip(rows, imp))
                viol = 0.0
                for k in subset:
                    if k not in locked:
                        viol += max(0.0, -impulse.get(ITEM_ROW[k], 0.0))
                rates = A @ qd_plus
                for k in cand:
                    if k not in subset:
                        viol += max(0.0, -rates[ITEM_ROW[k]])
                if best is None or viol < best[0] - 1e-12:
                    best = (viol, frozenset(subset), qd_plus, impulse)
                if viol <= 1e-12:
                    break
            if best is not None and best[0] <= 1e-12:
                break
        viol, subset, qd_plus, impulse = best
        if viol > 1e-9:
            self.inconsistent_events += 1
        return qd_plus, subset, {"impulses": {ROWS[r]: float(v) for r, v in impulse.items()},
                                 "impact_violation": float(viol)}

    # --- consistent active set ------------------------------------------------------
    def active_set(self, q, qd, items, states_for, control, released=()) -> tuple[frozenset, float]:
        """The consistent set among the touching items at rest on their constraint.

        states_for(items) -> leg states that the set implies (the gains depend on them);
        control(items) -> the controller vector c under those states.
        Returns (items, violation).  Violation 0: every active unilateral force pushes and no
        inactive touching item accelerates into its gap, both in the real motion (physical
        readings) or both in the Q_d-driven motion (desired reading: then it is that
        motion's contact complementarity problem, which has a solution because Q_d does
        not depend on the set); locked items are always in.  With a nonzero release
        threshold an active force must be at least the threshold, and an item just released
        (`released`) is not taken back at once (it returns through its gap guard).
        """
        touch, gaps, vel = self.touching(q, qd)
        tol_v = 1e-6
        resting = [k for k in ITEMS if k in items or (k in touch and abs(vel[k]) <= tol_v)]
        best = None
        pref = frozenset(items)
        cands = []
        for size in range(len(resting), -1, -1):
            cands += [frozenset(sub) for sub in itertools.combinations(resting, size)]
        cands.sort(key=lambda sub: (len(sub ^ pref), -len(sub)))
        if any(self.threshold.values()):
            cands = [sub for sub in cands if not set(released) & sub] or cands
        for subset in cands:
            states = states_for(subset)
            lock = self.locked(states)
            if not (lock & set(resting)) <= subset:
                continue
            d = self.dynamics(q, qd, control(subset), subset, watch=set(resting) - subset)
            lam = d["lam_d"] if self.use_desired else d["lam"]
            viol = 0.0
            for k in subset:
                if k not in lock:
                    viol += max(0.0, self.threshold[k] - lam[ITEM_ROW[k]])  # N, or N m at a knee
            acc = d["row_acc_d"] if self.use_desired and self.s["inactive_check"] == "desired" else d["row_acc"]
            for k in resting:
                if k not in subset:
                    viol += 10.0 * max(0.0, -acc[ITEM_ROW[k]])  # m/s^2 (rad/s^2) x 10 kg
            if best is None or viol < best[1] - 1e-9:
                best = (subset, viol)
            if viol <= 1e-9:
                break
        if best[1] > 1e-9:
            self.inconsistent_events += 1
        return best
