"""The stride map's Jacobian from compiled variational sensitivities (one stride simulated).

StrideMap.multipliers differentiates whole-stride simulations (2 x 18 strides).  Here one
stride is simulated and differentiated along its recorded steps instead:

* Within a phase segment c is fixed.  Each accepted Dormand-Prince step is differentiated
  exactly, stage by stage, with its step size held (internal differentiation: the exact
  derivative of the computed map, not of the ODE's flow): dk_i = F_x dX_i + F_t dT_i +
  F_c dc, with F_x from the compiled <phase>_jacobian and F_t, F_c from the compiled
  <phase>_jacobian_tc (derivatives library).  The state's time is carried as a
  sensitivity too: c = C(x_start, t_start) holds t0, and eq. (31) divides by step times.
* The right phases use the model's mirror symmetry (swapping the legs' coordinates maps
  ss_right/ds_right onto ss_left/ds_left with the same c; checked by `mirror_error`).
* Events: the last step's size h_e follows from the guard, g(x(h_e), t + h_e, c) = 0:
  dh_e = -(g_x dx~ + g_t dt + g_c dc) / (g_x dx/dh + g_t), the discrete form of the
  saltation correction (toe strike: the swing toe's height, gradient from the point
  Jacobian; take-off: the rear toe's normal force, its gradient in (q, qd, t, c) from
  the compiled reverse sweep of <phase>_jacobian_tc).
* The resets (eqs. 6, 9), the references c = C(x, t[, Ldot]) (numpy) and the start's
  `consistent` projection are differentiated by central differences (step 1e-6): cheap
  numpy maps, truncation error ~1e-12.  Eqs. (30)-(31) are differentiated exactly.
"""

from __future__ import annotations

import numpy as np

from ..backend import DERIVATIVES, load_functions
from ..contact import hold_points
from ..hybrid import DOPRI5_A, DOPRI5_C
from ..hybrid_walker import other
from . import references
from .between_step import gait_speed

_A = [np.array(row) for row in DOPRI5_A]


def numeric_jacobian(f, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central differences of a cheap numpy map (the resets, the references)."""
    cols = []
    for j in range(x.size):
        d = np.zeros_like(x)
        d[j] = eps * max(1.0, abs(x[j]))
        cols.append((np.asarray(f(x + d)) - np.asarray(f(x - d))) / (2 * d[j]))
    return np.column_stack(cols)


class PhaseSensitivity:
    """xdot, lam and their derivatives in (x, t, c) of one phase, compiled (left) or mirrored."""

    def __init__(self, model, name: str, functions: dict):
        self.n = n = model.n
        self.left = name.endswith("left")
        base = name.replace("right", "left")
        self._jx, self._jtc = functions[f"{base}_jacobian"], functions[f"{base}_jacobian_tc"]
        for f in (self._jx, self._jtc):
            f.inputs[3][:] = model.p
        self.M = mirror_matrix(model)
        nlam = self._jtc.outputs[1].shape[0]
        self.P = np.eye(nlam) if nlam == 2 else np.eye(4)[[2, 3, 0, 1]]  # DS rows: left x, z, right x, z
        self.forces = len(self._jtc.inputs) > 5  # d(w . lam) for a force guard (double support)

    def set_controller(self, c, force_row: int | None = None):
        """c, and the contact force whose gradient is wanted (its row in this phase's lam)."""
        for f in (self._jx, self._jtc):
            f.inputs[4][:] = c
        if self.forces:
            w = np.zeros(self.P.shape[0])
            if force_row is not None:
                w[force_row] = 1.0
            self._jtc.inputs[5][:] = w if self.left else self.P.T @ w  # right: the row in the mirrored left phase

    def __call__(self, x, t):
        """(xdot, lam, F_x, F_tc, d lam_row / dx, d lam_row / d(t, c)) at (x, t)."""
        n = self.n
        xm = x if self.left else self.M @ x
        for f in (self._jx, self._jtc):
            f.inputs[0][:] = xm[:n]
            f.inputs[1][:] = xm[n:]
            f.inputs[2][0] = t
        Fx = self._jx.call()[0].copy()
        xdot, lam, Ftc, *force = (o.copy() for o in self._jtc.call())
        xdot, lam = xdot[:, 0], lam[:, 0]
        gx, gtc = (force[0][0, :2 * n], force[0][0, 2 * n:]) if force else (None, None)
        if self.left:
            return xdot, lam, Fx, Ftc, gx, gtc
        M = self.M
        return M @ xdot, self.P @ lam, M @ Fx @ M, M @ Ftc, None if gx is None else gx @ M, gtc


def mirror_matrix(model) -> np.ndarray:
    """The state permutation that swaps the left and right legs' coordinates."""
    names = list(model.coordinates)
    perm = [names.index(k.replace("L", "#").replace("R", "L").replace("#", "R")) if k[:2] in ("qL", "qR") else i
            for i, k in enumerate(names)]
    P = np.eye(model.n)[perm]
    return np.kron(np.eye(2), P)


class StrideSensitivity:
    """The Jacobian of StrideMap at z, in its tangent coordinates, from one stride."""

    def __init__(self, stride_map, backend: str = "compiled"):
        """backend: "compiled" (the derivatives library, compiled on first use) or "casadi"
        (CasADi's virtual machine on the same Functions: slower, no compilation)."""
        self.sm = stride_map
        self.model = stride_map.model
        _, fns = load_functions("olensek8", backend, DERIVATIVES)
        self.phases = {name: PhaseSensitivity(self.model, name, fns) for name in self.model.phases}
        self.n_evaluations = 0

    # --- one phase segment ---------------------------------------------------------------
    def _segment(self, ph: PhaseSensitivity, c, dC, ts, xs, dX, dT, guard, force_row=None):
        """Propagate (dX, dT) along the recorded steps of one segment; the last step ends on `guard`."""
        ph.set_controller(c, force_row)
        n2 = 2 * self.model.n
        ncol = dX.shape[1]
        x, t = xs[0], ts[0]
        ev = ph(x, t)
        self.n_evaluations += 1
        K = len(ts) - 1
        for k in range(K):
            h = ts[k + 1] - ts[k]
            last = k == K - 1
            # columns: the tangent directions, and on the last step one more for dh
            dXk = np.hstack([dX, np.zeros((n2, 1))]) if last else dX
            dTC = np.vstack([dT, dC])  # d(t, c) along the columns, at the step's start
            if last:
                dTC = np.hstack([dTC, np.zeros((dTC.shape[0], 1))])
                dH = np.zeros(ncol + 1)
                dH[-1] = 1.0
            kk = np.empty((7, n2))
            dk = np.empty((7, n2, dXk.shape[1]))
            kk[0], dk[0] = ev[0], ev[2] @ dXk + ev[3] @ dTC
            for i in range(1, 7):
                a = _A[i]
                xi = x + h * (a @ kk[:i])
                dxi = dXk + h * np.tensordot(a, dk[:i], 1)
                ev = ph(xi, t + DOPRI5_C[i] * h)
                self.n_evaluations += 1
                kk[i] = ev[0]
                dk[i] = ev[2] @ dxi + ev[3] @ dTC
                if last:  # the stage's dependence on h: through its point and its time
                    dxi += np.outer(a @ kk[:i], dH)
                    dk[i] = ev[2] @ dxi + ev[3] @ dTC + np.outer(ev[3][:, 0], DOPRI5_C[i] * dH)
            x, t = xs[k + 1], ts[k + 1]
            if not last:
                dX = dxi
                continue
            # the event: dh from the guard's condition g(x(h), t + h, c) = 0
            gx, gtc = guard(ev, x)
            dg = gx @ dxi[:, :ncol] + gtc[0] * dT + gtc[1:] @ dC
            dh = -dg / (gx @ dxi[:, ncol] + gtc[0])
            dX = dxi[:, :ncol] + np.outer(dxi[:, ncol], dh)
            dT = dT + dh
            # the FSAL stage is at y5 = x: the next segment re-evaluates at its own x+
        return dX, dT

    def _toe_strike_guard(self, stance):
        n = self.model.n
        swing = other(stance)

        def guard(ev, x):
            gx = np.zeros(2 * n)
            gx[:n] = self.model.point_jacobian(f"{swing}_toe", x[:n])[1]
            return gx, np.zeros(ev[3].shape[1])  # the toe's height: no t or c in it
        return guard

    @staticmethod
    def _take_off_guard(stance):
        row = 1 if stance == "left" else 3  # the rear toe's normal force (double support rows)

        def guard(ev, x):
            return ev[4], ev[5]
        return row, guard

    # --- the stride ------------------------------------------------------------------------
    def jacobian(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(eigenvalues, Jacobian) in StrideMap.tangent_basis(z) coordinates, like multipliers."""
        sm, model = self.sm, self.model
        n = model.n
        s = sm.settings
        B = sm.tangent_basis(z)
        z_x, Ldot, v_prev, u_prev = sm.split(z)
        w, res = sm.walk(z)
        if res.status != "walking":
            raise RuntimeError(f"the stride from z does not walk: {res.reason}")
        x0 = sm.consistent(z_x)
        kp, kd = s["kp_step"], s["kd_step"]
        segments = [(name, a, b) for name, _, a, b in w.segments(res)]  # (phase, first index, end index)
        wp = w.phases
        # the start: x0 = consistent(z_x), c = C_ss(x0, 0, Ldot) with the hand-over from z's torques
        dX = numeric_jacobian(sm.consistent, z_x) @ B[:2 * n]
        dT = np.zeros(B.shape[1])
        dL, dV, dU = B[2 * n].copy(), B[2 * n + 1].copy(), B[2 * n + 2:]
        ss_start = (x0, 0.0, dX, dT)  # for eq. (31)
        x_hip = lambda ph, x: ph.monitors(x)[0]["x_hip"]  # noqa: E731

        def torques_at_end(ph, c, dC, x_e, dX_e, t_e, dT_e):
            """The torques a phase ends with, and their sensitivity (central differences in x, t, c)."""
            U = lambda v: ph.torques(v[:2 * n], v[2 * n], v[2 * n + 1:])  # noqa: E731
            v = np.concatenate([x_e, [t_e], c])
            return U(v), numeric_jacobian(U, v) @ np.vstack([dX_e, dT_e, dC])

        for j, (name, a, b) in enumerate(segments):
            ph, cph = self.phases[name], wp[name]
            ts, xs = res.t[a:b], res.x[a:b]
            stance = name.split("_")[1]
            x_in, t_in = xs[0], ts[0]
            # c = C(x+, t, Ldot) at the phase start (the references), by central differences
            if name.startswith("ss"):
                ref = lambda u: references.single_support(  # noqa: E731
                    cph.params, *cph.monitors(u[:2 * n]), u[2 * n], s, u[2 * n + 1])
                u, du = np.concatenate([x_in, [t_in, Ldot]]), [dX, dT, dL]
                force_row, guard = None, self._toe_strike_guard(stance)
            else:
                ref = lambda u: references.double_support(cph.params, *cph.monitors(u[:2 * n]), u[2 * n], s)  # noqa: E731
                u, du = np.concatenate([x_in, [t_in]]), [dX, dT]
                force_row, guard = self._take_off_guard(stance)
            # the hand-over: c also depends on the torques the phase before ended with
            k = u.size
            C = lambda v: w.entry_controller(cph, ref(v[:k]), v[:2 * n], v[2 * n], v[k:])  # noqa: E731
            u, du = np.concatenate([u, u_prev]), np.vstack(du + [dU])
            c = w.instances[j][1]
            assert np.allclose(C(u), c, rtol=1e-12, atol=1e-12), f"{name}: c is not C(x+, t, Ldot)"
            dC = numeric_jacobian(C, u) @ du
            dX, dT = self._segment(ph, c, dC, ts, xs, dX, dT, guard, force_row)
            x_e, t_e = xs[-1], ts[-1]
            u_prev, dU = torques_at_end(cph, c, dC, x_e, dX, t_e, dT)
            if name.startswith("ss"):  # toe strike, eq. (6)
                dX = numeric_jacobian(lambda u: self._strike(u), x_e) @ dX
                continue
            # take-off: eqs. (31), (30), then eq. (9) and the next SS
            xs0, ts0, dXs0, dTs0 = ss_start
            gx_e = gx_s = np.eye(2 * n)[sm.ix]  # the hip's x is the coordinate xH: its gradient is a unit vector
            T = t_e - ts0
            v = gait_speed(x_hip(cph, xs0), x_hip(cph, x_e), ts0, t_e)
            dv = (gx_e @ dX - gx_s @ dXs0) / T - v * (dT - dTs0) / T
            Ldot = Ldot + kp * (s["v_gait_d"] - v) + kd * (v_prev - v)
            dL = dL - kp * dv + kd * (dV - dv)
            v_prev, dV = v, dv
            if j == len(segments) - 1:
                break
            new = other(stance)
            dX = numeric_jacobian(lambda u: self._lift(u, new), x_e) @ dX
            ss_start = (self._lift(x_e, new), t_e, dX, dT)
        # the end: z' = (normalized x-, Ldot, v)
        q_e = x_e[:n]
        dX = dX.copy()
        dX[sm.ix] -= model.point_jacobian("left_toe", q_e)[0] @ dX[:n]
        dz = np.vstack([dX, dL, dV, dU])
        Jac = B.T @ dz
        return np.linalg.eigvals(Jac), Jac

    def _strike(self, x):  # eq. (6), as the walker's toe strike
        return hold_points(self.model, x, ("left_toe", "right_toe"))[0]

    def _lift(self, x, stance):  # eq. (9), as the walker's take-off
        return hold_points(self.model, x, (f"{stance}_toe",))[0]


def mirror_error(model, x: np.ndarray, t: float, c_ss: np.ndarray, c_ds: np.ndarray) -> float:
    """max |F_right(x) - M F_left(M x)| over ss and ds (the mirror symmetry used above)."""
    fn = model.functions
    M = mirror_matrix(model)
    n = model.n
    err = 0.0
    for kind, c in (("ss", c_ss), ("ds", c_ds)):
        r = fn[f"{kind}_right_closed_loop"](x[:n], x[n:], np.array([t]), model.p, c)[0][:, 0].copy()
        xm = M @ x
        left = fn[f"{kind}_left_closed_loop"](xm[:n], xm[n:], np.array([t]), model.p, c)[0][:, 0].copy()
        err = max(err, float(np.max(np.abs(r - M @ left)) / max(1.0, np.max(np.abs(r)))))
    return err
