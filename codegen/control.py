"""Input-output linearizing control of a constrained phase, generated symbolically.

A controlled phase is a constraint set (the contacts held) and outputs:

* kinematic outputs y = h(q, t, c) of relative degree two, with their references folded
  in (c: values frozen at phase start, desired values, polynomial coefficients, gains);
* force outputs: a combination sum_j w_j lambda_j of constraint forces (weights in t, c)
  that must follow a reference r(t, c) (relative degree zero: lambda is affine in u).

Under the phase's constraints the accelerations are affine in the torques,
q_dd = f(x) + g(x) u, lambda = lambda_0(x) + Lambda(x) u (Schur complement on the sparse
LDL^T of M).  The Lie derivatives, with the references' time derivatives, are

    L_f h     = dh/dq qd + dh/dt
    L_f^2 h   = dh/dq f + d(L_f h)/dq qd + d(L_f h)/dt
    L_g L_f h = dh/dq g                                     (the decoupling matrix)

h is a sympy expression; its derivatives are taken symbolically on its SX graph
(CasADi's algorithmic differentiation, exact); f and g are numeric-form SX.  The
feedback is eq. (26) of Olensek & Matjacic, L_g L_f h u = -(L_f^2 h + K_D L_f h + K_P h),
stacked with the force rows sum_j w_j (lambda_0j + Lambda_j u) = r; a square system is solved
by QR (its conditioning reported as min|R_ii| / max|R_ii|), a wide one by the
minimum-norm (right pseudo-) inverse A^T (A A^T)^-1, eq. (27) with the erratum of (28).

Hand-over (torques continuous at phase entry).  Every kinematic output carries a decaying
correction and every force output a decaying offset, from the phase start t0:

    y_i = h_i - (b0_i + b1_i tau + b2_i tau^2) exp(-tau / T_blend_i),      tau = t - t0
    sum_j w_j lambda_j = r + f0_k F_k(t, c)          (F_k(t0) = 1; by default exp(-tau / T_blend))

With the coefficients zero the phase is the plain design.  The runtime sets them at phase
entry from the previous phase's torques u- (bipedsim/handover.py): b0, b1, b2 cancel the
value, rate and acceleration of each output's error under u-, f0 the force rows' residual
under u-, so the feedback returns u- at t0 and the torques are continuous.
<phase>_entry gives what that needs: the outputs, their rates and accelerations and the
force rows' residuals under given torques (not the feedback).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs

from .export import DERIVATIVES, FUNCTION_OPTIONS
import sympy as sp

TIME = sp.Symbol("t", real=True)
CONDITION = sp.Symbol("decoupling_condition", real=True)


def force_symbol(row: int) -> sp.Symbol:
    """Placeholder for the phase's constraint force row `row` in guard expressions."""
    return sp.Symbol(f"lambda_{row}", real=True)


@dataclass(frozen=True)
class ControlledPhase:
    name: str
    constraint_set: str
    params: tuple[str, ...]  # names of the controller parameter vector c
    outputs: tuple[tuple[str, sp.Expr], ...]  # (name, h(q, t, c))
    gains: tuple[tuple[sp.Expr, sp.Expr], ...]  # (K_P, K_D) per kinematic output, in c
    force_outputs: tuple[tuple[str, dict[int, sp.Expr], sp.Expr], ...] = ()  # (name, {row: weight}, r(t, c))
    # the hand-over offset's shape F_k(t, c) per force output (1 at t0; default exp(-tau / T_blend))
    force_blend: tuple[sp.Expr, ...] | None = None
    guards: tuple[tuple[str, sp.Expr], ...] = ()  # in q, qd, t, c, lambda_j, CONDITION
    monitors: tuple[tuple[str, sp.Expr], ...] = ()  # functions of q the runtime reads (and their rates)


def param_symbols(names) -> dict[str, sp.Symbol]:
    return {k: sp.Symbol(k, real=True) for k in names}


def blend_parameter_names(outputs, force_outputs) -> tuple[str, ...]:
    """The hand-over coefficients a phase appends to its controller vector."""
    return ("T_blend", *(f"{k}_{o}" for o in outputs for k in ("T_blend", "b0", "b1", "b2")),
            *(f"f0_{o}" for o in force_outputs))


def blend_decay(c: dict) -> sp.Expr:
    return sp.exp(-(TIME - c["t0"]) / c["T_blend"])


def lie_derivatives(h: cs.SX, q: cs.SX, qd: cs.SX, t: cs.SX):
    """dh/dq, L_f h (= y_dot) and the drift part of y_ddot (all but dh/dq q_dd).

    By CasADi's symbolic differentiation of the SX graph of the sympy outputs: exact,
    and far cheaper to generate than sympy's diff of the atan2 and square-root chains.
    """
    H = cs.jacobian(h, q)
    dh = H @ qd + cs.jacobian(h, t)
    drift = cs.jtimes(dh, q, qd) + cs.jacobian(dh, t)
    return H, dh, drift


def square_solver(A: cs.SX):
    """c -> A^-1 c (any number of columns) by Householder-free QR (Gram-Schmidt in SX) and back
    substitution, one factorization for every right-hand side; and A's conditioning min|R_ii| / max|R_ii|."""
    Q, R = cs.qr(A)
    n = A.shape[0]

    def solve(c):
        y = Q.T @ c
        x = [None] * n
        for i in reversed(range(n)):
            s = y[i, :]
            for j in range(i + 1, n):
                s = s - R[i, j] * x[j]
            x[i] = s / R[i, i]
        return cs.vertcat(*x)

    diag = cs.fabs(cs.diag(R))
    return solve, cs.mmin(diag) / cs.mmax(diag)


def solve_min_norm(A: cs.SX, c: cs.SX):
    """Minimum-norm x with A x = c for a wide A: x = A^T (A A^T)^-1 c."""
    AAT = cs.sparsify(A @ A.T)
    D, LT, perm = cs.ldl(AAT, True)
    d = cs.fabs(D)
    return A.T @ cs.ldl_solve(c, D, LT, perm), cs.sqrt(cs.mmin(d) / cs.mmax(d))


def held_derivative(residual, z, wrt: cs.SX) -> cs.SX:
    """dR/d wrt of residual(*z) with the unknowns z held fixed (symbols while differentiating),
    their values substituted after: the partial derivative the implicit-function step needs."""
    held = [cs.SX.sym(f"z{i}", v.shape[0]) for i, v in enumerate(z)]
    dR = cs.jacobian(residual(*held), wrt)
    return cs.substitute(dR, cs.vertcat(*held), cs.vertcat(*z))


class ClosedLoopEquations:
    """A controlled phase's closed loop as equations linear in z = (q_dd, lambda, u), K(x) z = r(x):

        M q_dd - J^T lambda - B u = -(C qd + G)                   eq. (1) with the phase's contacts
        J q_dd                    = -J_dot qd                     the contacts held
        dh/dq q_dd                = -(drift + K_D L_f h + K_P h)  eq. (26): y_ddot = -K_D y_dot - K_P y
        W lambda                  = r                             the force rows

    `solve` applies K^-1 to any number of columns by block elimination on the factorizations the
    value is computed with (the LDL^T of M and of the Schur complement, the QR of the output rows
    A = [dh/dq g; W Lambda]); `derivative` gives dz/dv = -K^-1 dR/dv for the residual
    R(z, v) = K z - r differentiated at z held fixed (Carpentier & Mansard's way for ABA: the
    equations differentiated, not the solver), so one factorization serves the value and every
    direction.
    """

    def __init__(self, sxm, constraint_set: str, g, Lam, H, out_drift, W, ref, solve_outputs):
        self.sxm, self.g, self.Lam = sxm, g, Lam
        self.J, self.jd, _, _ = sxm.schur(constraint_set)
        self.constrained = sxm.constrained_solve(constraint_set)
        self.H, self.out_drift, self.W, self.ref = H, out_drift, W, ref
        self.solve_outputs = solve_outputs

    def residual(self, qdd, lam, u):
        s = self.sxm
        return cs.vertcat(s.M @ qdd + s.h - self.J.T @ lam - s.B @ u, self.J @ qdd + self.jd,
                          self.H @ qdd + self.out_drift, self.W @ lam - self.ref)

    def solve(self, a):
        """z = K^-1 a (columns), a split as the residual's rows."""
        n, nc, ny = self.sxm.model.n, self.J.shape[0], self.H.shape[0]
        x, lam = self.constrained(a[:n, :], a[n:n + nc, :])
        u = self.solve_outputs(cs.vertcat(a[n + nc:n + nc + ny, :] - self.H @ x, a[n + nc + ny:, :] - self.W @ lam))
        return x + self.g @ u, lam + self.Lam @ u, u

    def derivative(self, z, wrt):
        """d(q_dd, lambda, u)/d wrt at the solution z = (q_dd, lambda, u)."""
        return self.solve(-held_derivative(self.residual, z, wrt))


def phase_functions(sxm, fs, phase: ControlledPhase, derivatives: bool = False) -> dict:
    """Add <phase>_closed_loop, <phase>_step, <phase>_guards, <phase>_monitors to the function set.

    With `derivatives`, also the benchmark's <phase>_jacobian, <phase>_jacobian_tc (the
    stride map's sensitivities), <phase>_lie and <phase>_output_terms, in the separately
    compiled derivatives library.
    """
    from .integrators import dopri5_step

    d, n = sxm.derivation, sxm.model.n
    names = tuple(phase.params) + blend_parameter_names([o for o, _ in phase.outputs],
                                                        [o for o, _, _ in phase.force_outputs])
    cp = param_symbols(names)
    c = cs.SX.sym("c", len(names))
    t = cs.SX.sym("t")
    tr = sxm.translator({cp[name]: c[i] for i, name in enumerate(names)} | {TIME: t})
    sx = lambda e: sxm.sx(e, tr)  # noqa: E731
    decay, tau = blend_decay(cp), TIME - cp["t0"]
    outputs = [(o, h - (cp[f"b0_{o}"] + cp[f"b1_{o}"] * tau + cp[f"b2_{o}"] * tau ** 2)
                * sp.exp(-tau / cp[f"T_blend_{o}"])) for o, h in phase.outputs]
    shapes = phase.force_blend or (decay,) * len(phase.force_outputs)
    force_outputs = [(o, w, ref + cp[f"f0_{o}"] * F) for (o, w, ref), F in zip(phase.force_outputs, shapes)]

    f, g, lam0, Lam = sxm.affine_dynamics(phase.constraint_set)
    rows, rhs, residual = [], [], []
    if outputs:
        hs = sx(sp.Matrix([e for _, e in outputs]))
        Hs, dhs, drift_s = lie_derivatives(hs, sxm.q, sxm.qd, t)
        kp = cs.vertcat(*[sx(k) for k, _ in phase.gains])
        kd = cs.vertcat(*[sx(k) for _, k in phase.gains])
        LgLfh, Lf2h = Hs @ g, Hs @ f + drift_s
        rows.append(LgLfh)
        rhs.append(-(Lf2h + kd * dhs + kp * hs))  # eq. (26): -(L_f^2 h + K_D L_f h + K_P h)
    else:
        hs = dhs = cs.SX(0, 1)
    for _, weights, ref in force_outputs:
        w = {row: sx(wt) for row, wt in weights.items()}
        rows.append(sum((w[r] * Lam[r, :] for r in w), cs.SX.zeros(1, Lam.shape[1])))
        rhs.append(sx(ref) - sum((w[r] * lam0[r] for r in w), cs.SX(0)))
        residual.append((w, sx(ref)))
    A, b = cs.vertcat(*rows), cs.vertcat(*rhs)
    equations = None
    if A.shape[0] == A.shape[1]:
        solve_outputs, cond = square_solver(A)
        u = solve_outputs(b)
        W = cs.SX(len(residual), Lam.shape[0])
        for k, (w, _) in enumerate(residual):
            for r, wt in w.items():
                W[k, r] = wt
        equations = ClosedLoopEquations(
            sxm, phase.constraint_set, g, Lam, Hs if outputs else cs.SX(0, n),
            drift_s + kd * dhs + kp * hs if outputs else cs.SX(0, 1), W,
            cs.vertcat(*[ref for _, ref in residual]) if residual else cs.SX(0, 1), solve_outputs)
    elif A.shape[0] < A.shape[1]:
        u, cond = solve_min_norm(A, b)
    else:
        raise ValueError(f"{phase.name}: {A.shape[0]} outputs for {A.shape[1]} torques")
    qdd, lam = f + g @ u, lam0 + Lam @ u
    q, qd, p = sxm.q, sxm.qd, sxm.p
    ins = [("q", q), ("qd", qd), ("t", t), ("p", p), ("c", c)]
    closed = fs.add(f"{phase.name}_closed_loop", ins,
                    [("xdot", cs.vertcat(qd, qdd)), ("u", u), ("lam", lam), ("y", hs), ("dy", dhs), ("cond", cond)],
                    f"closed-loop state derivative of {phase.name}, torques, contact forces, outputs")
    # the hand-over: the outputs' value, rate and acceleration and the force rows' residual under given torques
    u_in = cs.SX.sym("u", g.shape[1])
    qdd_u, lam_u = f + g @ u_in, lam0 + Lam @ u_in
    ddy = Hs @ qdd_u + drift_s if outputs else cs.SX(0, 1)
    fres = cs.vertcat(*[sum((w[r] * lam_u[r] for r in w), cs.SX(0)) - ref for w, ref in residual]) \
        if residual else cs.SX(0, 1)
    fs.add(f"{phase.name}_entry", ins + [("u", u_in)], [("y", hs), ("dy", dhs), ("ddy", ddy), ("force_residual", fres)],
           f"outputs of {phase.name} with their rates and accelerations, and the force rows' residuals, "
           f"under given torques (the hand-over at phase entry)")
    if derivatives:
        xdot, x = cs.vertcat(qd, qdd), cs.vertcat(q, qd)
        tc = cs.vertcat(t, c)
        w = cs.SX.sym("w", lam.shape[0])
        if equations is not None:  # by the equations: one factorization for the value and every direction
            y = cs.vertcat(x, tc)
            dqdd, dlam, _ = equations.derivative((qdd, lam, u), y)
            dxdot = cs.vertcat(cs.horzcat(cs.SX.zeros(n, n), cs.SX.eye(n), cs.SX.zeros(n, tc.shape[0])), dqdd)
            dxdot_dx, dxdot_dtc, dwlam = dxdot[:, :2 * n], dxdot[:, 2 * n:], w.T @ dlam
            how = "by differentiating the closed loop's equations (ClosedLoopEquations)"
        else:  # a wide output system (minimum-norm torques): forward AD through the solves
            dxdot_dx, dxdot_dtc = cs.jacobian(xdot, x), cs.jacobian(xdot, tc)
            dwlam = cs.jtimes(lam, cs.vertcat(x, tc), w, True).T
            how = "by forward AD through the solves"
        fs.add(f"{phase.name}_jacobian", ins, [("dxdot_dx", dxdot_dx)],
               f"Jacobian of the closed-loop state derivative of {phase.name}, {how}", DERIVATIVES)
        # The stride map's variational sensitivities (bipedsim/olensek/sensitivity.py): xdot and
        # its derivative in (t, c) (that in x is <phase>_jacobian); where a force output ends
        # the phase (double support's take-off guard is the rear toe's normal force), also the
        # gradient of a weighted contact force w . lam in (q, qd, t, c).
        outs = [("xdot", xdot), ("lam", lam), ("dxdot_dtc", dxdot_dtc)]
        extra = []
        if phase.force_outputs:
            extra = [("w", w)]
            outs.append(("dwlam", dwlam))
        fs.add(f"{phase.name}_jacobian_tc", ins + extra, outs,
               f"closed-loop xdot, lam of {phase.name}, d xdot/d(t, c) and (double support) "
               f"d(w . lam)/d(q, qd, t, c), {how}: the stride map's variational sensitivities", DERIVATIVES)
    if derivatives and outputs:
        fs.add(f"{phase.name}_lie", ins, [("h", hs), ("Lfh", dhs), ("Lf2h", Lf2h), ("LgLfh", LgLfh)],
               f"outputs of {phase.name} and their Lie derivatives under its constraints", DERIVATIVES)
        fs.add(f"{phase.name}_output_terms", ins, [("h", hs), ("H", Hs), ("Lfh", dhs), ("drift", drift_s)],
               f"dh/dq and the drift of y_ddot of {phase.name}, for numeric composition with f and g",
               DERIVATIVES)
    # The step and the guards call the closed loop as a subfunction (MX), not inline copies.
    X, T, Hs_, P, Cc = cs.MX.sym("x", 2 * n), cs.MX.sym("t"), cs.MX.sym("h"), cs.MX.sym("p", p.shape[0]), \
        cs.MX.sym("c", c.shape[0])
    lam_in, cond_in = cs.SX.sym("lam", lam.shape[0]), cs.SX.sym("cond")
    for i in range(lam.shape[0]):
        tr.bind(force_symbol(i), lam_in[i])
    tr.bind(CONDITION, cond_in)
    g_sx = cs.Function(f"{phase.name}_guard_values", [q, qd, t, p, c, lam_in, cond_in],
                       [cs.vertcat(*[sx(e) for _, e in phase.guards])], FUNCTION_OPTIONS)
    rhs = lambda xx, tt: closed(xx[:n], xx[n:], tt, P, Cc)  # noqa: E731
    x_new, err, last = dopri5_step(rhs, X, T, Hs_, with_outputs=True)
    g_new = g_sx(x_new[:n], x_new[n:], T + Hs_, P, Cc, last[2], last[5])  # guards at y5, from the last stage
    fs.add(f"{phase.name}_step", [("x", X), ("t", T), ("h", Hs_), ("p", P), ("c", Cc)],
           [("x_new", x_new), ("err", err), ("g_new", g_new), ("k_last", last[0])],
           f"one Dormand-Prince 5(4) step of {phase.name}, with the guard values and derivative at its end")
    K1 = cs.MX.sym("k1", 2 * n)
    x_new, err, last = dopri5_step(rhs, X, T, Hs_, with_outputs=True, k1=K1)
    g_new = g_sx(x_new[:n], x_new[n:], T + Hs_, P, Cc, last[2], last[5])
    fs.add(f"{phase.name}_step_fsal", [("x", X), ("t", T), ("h", Hs_), ("p", P), ("c", Cc), ("k1", K1)],
           [("x_new", x_new), ("err", err), ("g_new", g_new), ("k_last", last[0])],
           "the same step, given the derivative at its start (the last stage of the step before)")
    out = closed(X[:n], X[n:], T, P, Cc)
    fs.add(f"{phase.name}_guards", [("x", X), ("t", T), ("p", P), ("c", Cc)],
           [("g", g_sx(X[:n], X[n:], T, P, Cc, out[2], out[5]))], f"guard values of {phase.name}")
    if phase.monitors:
        m = sp.Matrix([e for _, e in phase.monitors])
        fs.add(f"{phase.name}_monitors", [("q", q), ("qd", qd), ("p", p)],
               [("m", sx(m)), ("mdot", sx(m.jacobian(d.q) * d.qd))], f"monitored quantities of {phase.name}")
    return {
        "monitors": [k for k, _ in phase.monitors],
        "constraint_set": phase.constraint_set,
        "params": list(names),
        "outputs": [o for o, _ in phase.outputs],
        "force_outputs": [o for o, _, _ in phase.force_outputs],
        "guards": [gname for gname, _ in phase.guards],
    }
