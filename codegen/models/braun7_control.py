"""braun7 dynamics and control of Braun & Goldfarb (2009), generated: eqs. (3), (4), (7), (8).

One model for every phase.  The ten constraint rows A q_dd = b (eq. 3), in this order,

    0 right_toe x   1 right_toe z   2 right_heel x  3 right_heel z
    4 left_toe x    5 left_toe z    6 left_heel x   7 left_heel z
    8 right_knee    9 left_knee

are contact rows (no-slip x, non-penetration z: J q_dd = -J_dot qd) and the knees'
full-extension stops (gap theta_thigh - theta_shank >= 0: A = e_thigh - e_shank, b = 0),
each written so that its force lambda_i >= 0 pushes (ground on robot along +x/+z; a
knee-stop moment that extends the knee).  A 0/1 activity mask m (an input) selects the
rows: D = diag(m), with the one redundancy a flat foot has removed exactly (toe x is
dropped when heel x is active: at a flat foot the two rows are equal, and the
acceleration of eq. (4) does not depend on which of the dependent rows are present).

Eq. (4), q_dd = a + R^-1 C^+ (b - A a) with C = A R^-1, equals
q_dd = a + M^-1 A^T S^+ (b - A a), S = A M^-1 A^T (from C^+ = C^T (C C^T)^+).  With the
masked rows S^+ is exact without an SVD: S~ = D S D + (I - D) is S's active block with
unit diagonal entries on the inactive rows, nonsingular when the active rows are
independent, and lambda = S~^-1 D (b - A a) is zero on the inactive rows.

Eq. (7), u = (N R^-T E)^+ N R^-T Q_d, N = I - C^+ C.  With W = N R^-T E its normal
equations are G u = E^T P Q_d, G = W^T W = E^T P E, P = M^-1 - M^-1 A^T S^+ A M^-1 (the
constrained inverse inertia).  G is singular exactly when a torque direction only loads
the constraints (E u in range(A^T): a knee torque against its stop, internal forces
between two contacts); that null space is range(E^+ A^T Pi), Pi the projector onto the
active rows whose forces are self-equilibrated (K mu = 0, K = L A^T: net force and
moment on the robot).  Then u = (G + H)^-1 E^T P Q_d with H = (E^+ A^T Pi)(E^+ A^T Pi)^T
is the minimum-norm solution W^+ (N R^-T Q_d), exactly: G + H is positive definite and
H adds nothing along range(G).  Pi = D_knee when fewer than two contact points are
active (then K restricted to the active contact rows is injective), else
Pi = D - D K^T (K D K^T)^-1 K D.

Eq. (8): Q_d = (d phi/dq)^T (-K_d (phi - phi_d) - B_d phi_dot) on
phi = [theta, theta1, theta2 - theta1, theta3 - theta2 + pi/2, theta4, theta5 - theta4,
theta6 - theta5 + pi/2] (the hip entries theta_i - w (theta - pi/2) with the frame weight w =
hip_rel, 0 as printed: inertial), plus an external horizontal force F_push at the upper body's
mass centre (generalized force F_push e_x, since (x, y) is that point).  The gains and
equilibrium angles of the per-leg states (Table II) are the controller vector c, followed by
the parameters p_c of the controller's model: eq. (7)'s M and A and the desired motion (eq. 4
driven by Q_d) use p_c, the real motion the plant's p (model error; p_c = p: one model).

The runtime's hot functions (HOT) are generated twice over in the one library: masked (m an
input: every mode) and specialized to each row mask the gaits visit (SPECIALIZED_MASKS) and to
the single-model loop, the same expressions with m := the mask and p_c := p (add_hot builds
both), named with SUFFIX.
"""

from __future__ import annotations

import casadi as cs
import numpy as np

from .. import walking as walk
from ..control import held_derivative
from ..export import DERIVATIVES, FUNCTION_OPTIONS, ldl_solver

ROWS = ("right_toe_x", "right_toe_z", "right_heel_x", "right_heel_z",
        "left_toe_x", "left_toe_z", "left_heel_x", "left_heel_z", "right_knee", "left_knee")
# The unilateral items (guards, consistency): z rows of the contact points and the knees.
UNILATERAL = ("right_toe", "right_heel", "left_toe", "left_heel", "right_knee", "left_knee")
UNILATERAL_ROWS = (1, 3, 5, 7, 8, 9)
# hip_rel (0..1): the hip spring's frame, 0 the inertial frame (the paper), 1 the upper body's
# (phi_hip = theta_i - hip_rel (theta - pi/2): the hip joint angle, upright torso = inertial)
LEG_PARAMS = ("k_hip", "b_hip", "theta_l", "k_knee", "b_knee", "k_ankle", "b_ankle", "theta_a", "hip_rel")
CONTROL_PARAMS = ("k_body", "b_body", "theta_b", *(f"right_{k}" for k in LEG_PARAMS),
                  *(f"left_{k}" for k in LEG_PARAMS), "push_force")
GUARD_OPTIONS = (*(f"release_{k}" for k in UNILATERAL), "use_desired", "y_fall", "push_start", "push_end",
                 "gap_allowance", *(f"threshold_{k}" for k in UNILATERAL), "stall_deadline")
FALL_GUARDS = ("upper_body_low", "right_knee_ground", "left_knee_ground", "hip_ground", "upper_body_top_ground",
               "stalled")
GUARDS = (*UNILATERAL, *FALL_GUARDS, "push_on", "push_off")


def _rows(sxm):
    """A (10 x n), b (10), and the row values phi (positions / knee gaps), all rows."""
    d = sxm.derivation
    A, b, phi = [], [], []
    P = sxm.sx(d.point_positions)
    for name in ROWS[:8]:
        point, axis = name.rsplit("_", 1)
        r = 2 * d.point_index(point) + "xz".index(axis)
        A.append(sxm.J_all[r, :])
        b.append(-sxm.Jdqd[r % 2, r // 2])
        phi.append(P[r % 2, r // 2])
    coords = sxm.model.coordinates
    for thigh, shank in (("theta1", "theta2"), ("theta4", "theta5")):
        i, j = coords.index(thigh), coords.index(shank)
        row = cs.SX(1, sxm.model.n)
        row[i], row[j] = 1, -1
        A.append(row)
        b.append(cs.SX(0))
        phi.append(sxm.q[i] - sxm.q[j])
    return cs.vertcat(*A), cs.vertcat(*b), cs.vertcat(*phi)


def effective_mask(m):
    """Row mask with a flat foot's redundant toe-x row dropped (0/1 inputs)."""
    rows = [m[i] for i in range(10)]
    rows[0] = m[0] * (1 - m[2])
    rows[4] = m[4] * (1 - m[6])
    return cs.vertcat(*rows)


def _two_points(z):
    """1 when at least two of the four contact points are active (0/1 entries)."""
    none = (1 - z[0]) * (1 - z[1]) * (1 - z[2]) * (1 - z[3])
    one = sum(z[i] * np.prod([1 - z[j] for j in range(4) if j != i]) for i in range(4))
    return 1 - none - one


def desired_forces(sxm, c):
    """Q_d of eq. (8) and the push force, in generalized coordinates."""
    q, qd, n = sxm.q, sxm.qd, sxm.model.n
    k = {name: c[i] for i, name in enumerate(CONTROL_PARAMS)}
    wr, wl = k["right_hip_rel"], k["left_hip_rel"]
    phi = cs.vertcat(q[2], q[3] - wr * (q[2] - np.pi / 2), q[4] - q[3], q[5] - q[4] + np.pi / 2,
                     q[6] - wl * (q[2] - np.pi / 2), q[7] - q[6], q[8] - q[7] + np.pi / 2)
    Jphi = cs.jacobian(phi, q)
    leg = lambda s: [k[f"{s}_theta_l"], 0, k[f"{s}_theta_a"]]  # noqa: E731
    phi_d = cs.vertcat(k["theta_b"], *leg("right"), *leg("left"))
    K = cs.vertcat(k["k_body"], *[k[f"{s}_{g}"] for s in ("right", "left") for g in ("k_hip", "k_knee", "k_ankle")])
    B = cs.vertcat(k["b_body"], *[k[f"{s}_{g}"] for s in ("right", "left") for g in ("b_hip", "b_knee", "b_ankle")])
    Qd = Jphi.T @ (-K * (phi - phi_d) - B * (Jphi @ qd))
    push = cs.SX(n, 1)
    push[0] = k["push_force"]
    return Qd, push


def gauss_dynamics(sxm, c, m):
    """Everything eqs. (3), (4), (7) give for masks m: a dict of SX expressions; and the solves and
    terms closed_loop_jacobian needs, in the plant's p (before the controller's p_c is substituted)."""
    n = sxm.model.n
    A, b, phi = _rows(sxm)
    D = effective_mask(m)
    Dm = cs.diag(D)
    E = sxm.B
    E_num = np.array(cs.evalf(E))
    E_pinv = cs.DM(np.linalg.solve(E_num.T @ E_num, E_num.T))  # E^+, constant
    MinvAT = sxm.solve(A.T)  # M^-1 A^T, n x 10
    S = A @ MinvAT
    S_tilde = Dm @ S @ Dm + cs.diag(1 - D)  # eq. (4)'s C^+ on the active rows, unit entries elsewhere
    solve_S = ldl_solver(S_tilde)

    def constrained(Q):  # eq. (4): q_dd and lambda for generalized force Q (h = C qd + G)
        a = sxm.solve(Q - sxm.h)
        lam = solve_S(Dm @ (b - A @ a))
        return a + MinvAT @ (Dm @ lam), lam

    def project(F):  # P F = M^-1 F - M^-1 A^T S^+ A M^-1 F
        MinvF = sxm.solve(F)
        return MinvF - MinvAT @ (Dm @ solve_S(Dm @ (A @ MinvF)))

    Qd, push = desired_forces(sxm, c)
    G = E.T @ project(E)
    rhs = E.T @ project(Qd)  # E^T P Q_d = W^T N R^-T Q_d
    # Null space of G: self-equilibrated constraint forces, K mu = 0 (K = L A^T).
    L = cs.DM.zeros(3, n)
    L[0, 0], L[1, 1] = 1, 1
    L[2, 2:] = 1
    K = L @ A.T
    zc = cs.vertcat(D[1], D[3], D[5], D[7])
    delta = _two_points(zc)
    Dc = cs.diag(cs.vertcat(D[:8], 0, 0))
    KD = K @ Dc
    # a net-force component no active row acts on (a mask of z rows only: no net x) has a zero
    # row and column in K D K^T; a unit diagonal entry there changes nothing else (exact)
    unused = cs.vertcat(*[cs.if_else(cs.sumsqr(KD[i, :]) == 0, 1, 0) for i in range(3)])
    KDK = KD @ K.T + (1 - delta) * cs.DM.eye(3) + delta * cs.diag(unused)
    Pi_c = Dc - Dc @ K.T @ cs.solve(KDK, K @ Dc)
    Pi = cs.diag(cs.vertcat(cs.SX.zeros(8), D[8], D[9])) + delta * Pi_c
    Z = E_pinv @ A.T @ Pi
    GH = G + Z @ Z.T
    solve_GH = ldl_solver(GH)
    u = solve_GH(rhs)  # eq. (7)

    def rows_held(a1, a2):  # M x - A^T D mu = a1, D A x + (I - D) mu = a2 (the solves of eq. 4, any columns)
        x0 = sxm.solve(a1)
        mu = solve_S(a2 - Dm @ (A @ x0))
        return x0 + MinvAT @ (Dm @ mu), mu

    qdd_d, lam_d = constrained(Qd + push)
    # The real motion is affine in u for a fixed mask: q_dd = q_dd0 + P E u (eq. 4),
    # lambda = lambda0 - S^+ A M^-1 E u; the feasible-torque reading's QP is built on these.
    qdd0, lam0 = constrained(push)
    PE = project(E)
    lam_u = -solve_S(Dm @ (A @ sxm.solve(E)))
    # What the controller computes (eq. 7's M and A, the desired motion of eq. 4 driven by Q_d, and
    # the feasible QP's predictions) comes from its own model, the parameters p_c at the end of c;
    # the real motion integrates the plant's p.  p_c = p: the single-model loop.
    ctrl = {"u": u, "qdd_d": qdd_d, "lam_d": lam_d, "row_acc_d": A @ qdd_d - b, "gauss_matrix": GH, "G": G,
            "null_penalty": Z @ Z.T, "rhs": rhs, "lam0": lam0, "lam_u": lam_u, "row_acc0": A @ qdd0 - b,
            "row_acc_u": A @ PE}
    pc = c[len(CONTROL_PARAMS):]
    ctrl = dict(zip(ctrl, cs.substitute(list(ctrl.values()), [sxm.p], [pc])))
    qdd, lam = constrained(E @ ctrl["u"] + push)
    row_acc = A @ qdd - b  # second derivative of each row's value (gap acceleration)
    equations = {"rows_held": rows_held, "solve_GH": solve_GH, "u": u, "null_basis": Z, "push": push}
    return ctrl | {"qdd": qdd, "lam": lam, "row_acc": row_acc, "rows": phi, "row_rates": A @ sxm.qd, "Qd": Qd,
                   "A": A, "b": b, "qdd0": qdd0, "qdd_u": PE, "lam0_real": lam0, "lam_u_real": lam_u}, equations


def closed_loop_jacobian(sxm, c, m, out, equations) -> tuple[cs.SX, cs.SX]:
    """d xdot/dx of the closed loop, and du/dx of eq. (7)'s torques, by differentiating its equations,
    not the solvers (`out`, `equations`: gauss_dynamics' for masks m).

    The closed loop is linear in its unknowns.  The controller's (on its model p_c): zeta =
    P (Q_d - E u), its row forces mu, and u, by eq. (7)'s normal equations with the tie-break,

        M zeta - A^T D mu + E u = Q_d,    D A zeta + (I - D) mu = 0,    E^T zeta - Z Z^T u = 0;

    the plant's (on p), eq. (4) driven by E u:  M q_dd - A^T D lambda - E u = push - h,
    D A q_dd + (I - D) lambda = D b.  With R(z, x) their residual, dz/dx = -K^-1 dR/dx at z held
    (K the unknowns' matrix), solved block by block with the value's own factorizations: the LDL^T
    of M and of S~, and that of G + Z Z^T (u = (G + Z Z^T)^-1 (E^T zeta~ - a_3) eliminates zeta).
    """
    eq, n = equations, sxm.model.n
    q, qd, p, E, h, M = sxm.q, sxm.qd, sxm.p, sxm.B, sxm.h, sxm.M
    x = cs.vertcat(q, qd)
    A, b, D = out["A"], out["b"], effective_mask(m)
    Dm, free = cs.diag(D), cs.diag(1 - D)
    k = A.shape[0]

    def derivative(residual, z):  # -dR/dx at z held
        return -held_derivative(residual, z, x)

    # the controller, in p; its model p_c substituted at the end (as gauss_dynamics does)
    zeta, mu = eq["rows_held"](out["Qd"] - E @ eq["u"], cs.SX.zeros(k))
    a = derivative(lambda z, mm, v: cs.vertcat(M @ z - A.T @ (Dm @ mm) + E @ v - out["Qd"], Dm @ (A @ z) + free @ mm),
                   (zeta, mu, eq["u"]))
    # the tie-break's row E^T zeta - Z Z^T u: -d/dx at u held is d(Z Z^T) u = Z (dZ^T u), since Z^T u = 0 at
    # the solution (u is the minimum-norm torque, orthogonal to the null space range(Z))
    Z = eq["null_basis"]
    a = cs.vertcat(a, -Z @ derivative(lambda v: Z.T @ v, (eq["u"],)))
    zeta_t, _ = eq["rows_held"](a[:n, :], a[n:n + k, :])
    du = eq["solve_GH"](E.T @ zeta_t - a[n + k:, :])
    du = cs.substitute(du, p, c[len(CONTROL_PARAMS):])
    # the plant, in p, driven by the controller's torques
    a = derivative(lambda z, lam, v: cs.vertcat(M @ z - A.T @ (Dm @ lam) - E @ v - eq["push"] + h,
                                                Dm @ (A @ z) + free @ lam - Dm @ b), (out["qdd"], out["lam"], out["u"]))
    dqdd, _ = eq["rows_held"](a[:n, :] + E @ du, a[n:, :])
    return cs.vertcat(cs.horzcat(cs.SX.zeros(n, n), cs.SX.eye(n)), dqdd), du


# The row masks (row_mask(items) of bipedsim/braun/system.py, rows in ROWS order) with functions
# specialized to them and to the single-model loop (p_c = p).  Found by running the paper's three
# gaits (braun-nominal, braun-fast, braun-slow, 30 s; also contact_release=feasible from the walking
# cycle) and collecting the masks of result.extra["mode_inputs"]: these eight (four mirror pairs: a
# flat foot, with one or both knee stops; a heel and the other toe; a heel alone, with its knee stop)
# hold at least 99.7 % of each walking run's time.  Every other mode (a flat foot with the other toe,
# 0.2 %; a heel and a toe without a knee stop, 0.1 %; those of a fall) takes the masked functions.
SPECIALIZED_MASKS = ("1111000010", "0000111101", "1111000011", "0000111111", "0011110010", "1100001101",
                     "0011000010", "0000001101")
SUFFIX = "_m{mask}"  # a specialized function's name: the masked one's with this suffix (gauss_step_m1111000010)
HOT = ("gauss_dynamics", "gauss_affine", "gauss_closed_loop", "gauss_step", "gauss_guards", "gauss_loop_step",
       "gauss_loop_step_fsal")


def guard_terms(sxm) -> cs.Function:
    """The guard values (GUARDS) from q, t, p, the rows' forces (real and desired) and values, m and o.

    An inactive unilateral item's gap (plus a small allowance, so that an item released at zero
    gap is armed at once and a penetration beyond the allowance is an impact), an active one's
    force (real or desired; 1 when it may not release), the fall conditions (and the stall
    deadline: the last heel strike plus stall_time) and the push's start and end.  An active
    item releases when its force falls to its threshold (0 as printed; > 0 releases early, < 0
    tolerates a pull)."""
    q, t, p = sxm.q, cs.SX.sym("t"), sxm.p
    lam, lam_d, rows = (cs.SX.sym(k, len(ROWS)) for k in ("lam", "lam_d", "rows"))
    m, o = cs.SX.sym("m", len(ROWS)), cs.SX.sym("o", len(GUARD_OPTIONS))
    rel, use_d, y_fall, t_on, t_off, allowance, thr, deadline = (o[:6], o[6], o[7], o[8], o[9], o[10], o[11:17],
                                                                 o[17])
    D = effective_mask(m)
    g = []
    for k, r in enumerate(UNILATERAL_ROWS):
        force = use_d * lam_d[r] + (1 - use_d) * lam[r]
        held = rel[k] * (force - thr[k]) + (1 - rel[k])
        g.append(D[r] * held + (1 - D[r]) * (rows[r] + allowance))
    d = sxm.derivation
    Pz = sxm.sx(d.point_positions)[1, :]
    z = lambda name: Pz[d.point_index(name)]  # noqa: E731
    g += [q[1] - y_fall, z("right_knee"), z("left_knee"), z("hip"), z("upper_body_top"), deadline - t,
          t - t_on, t - t_off]
    return cs.Function("braun7_guard_values", [q, t, p, lam, lam_d, rows, m, o], [cs.vertcat(*g)], FUNCTION_OPTIONS)


def add_hot(fs, sxm, out: dict, c, m, terms: cs.Function, mask: str | None = None) -> None:
    """The runtime's hot functions (HOT) from gauss_dynamics' expressions `out`: masked (mask None:
    m an input), or, with `out` specialized to a row mask and to p_c = p, named with SUFFIX (their
    inputs the masked ones', m and c's p_c unread: one calling convention)."""
    from ..integrators import dopri5_step

    n, q, qd, p, t = sxm.model.n, sxm.q, sxm.qd, sxm.p, cs.SX.sym("t")
    suffix, what = ("", "for masks m") if mask is None else (SUFFIX.format(mask=mask), f"for the row mask {mask}, p_c = p")
    names = ("qdd", "u", "lam", "qdd_d", "lam_d", "row_acc", "row_acc_d", "rows", "row_rates", "Qd")
    dynamics = fs.add("gauss_dynamics" + suffix, [("q", q), ("qd", qd), ("p", p), ("c", c), ("m", m)],
                      [(k, out[k]) for k in names] + [("A", out["A"]), ("b", out["b"])],
                      f"eqs. (3), (4), (7), (8) {what}: accelerations, torques, constraint forces "
                      "(real and of the Q_d-driven motion), row values, rates and accelerations")
    affine = ("G", "null_penalty", "rhs", "qdd0", "qdd_u", "lam0", "lam_u", "row_acc0", "row_acc_u", "rows",
              "row_rates", "lam0_real", "lam_u_real")
    fs.add("gauss_affine" + suffix, [("q", q), ("qd", qd), ("p", p), ("c", c), ("m", m)],
           [(k, out[k]) for k in affine],
           f"the real motion as an affine function of the torques u {what} (eq. 4): q_dd = qdd0 + qdd_u u, "
           "lambda = lam0_real + lam_u_real u; the controller's model's prediction (p_c): lambda = lam0 + lam_u u, "
           "row accelerations row_acc0 + row_acc_u u, eq. (5)'s error 1/2 u^T G u - rhs^T u (+ const) and the "
           "penalty Z Z^T on its null space (eq. 7's tie-break)")
    closed = fs.add("gauss_closed_loop" + suffix, [("x", cs.vertcat(q, qd)), ("t", t), ("p", p), ("c", c), ("m", m)],
                    [("xdot", cs.vertcat(qd, out["qdd"]))], f"closed-loop state derivative with eq. (7) torques {what}")
    X, T, H = cs.MX.sym("x", 2 * n), cs.MX.sym("t"), cs.MX.sym("h")
    P, Cc, Mm = cs.MX.sym("p", p.shape[0]), cs.MX.sym("c", c.shape[0]), cs.MX.sym("m", m.shape[0])
    O, K1 = cs.MX.sym("o", len(GUARD_OPTIONS)), cs.MX.sym("k1", 2 * n)
    mask_value = Mm if mask is None else cs.MX(cs.DM([float(v) for v in mask]))

    def rhs(xx, tt):
        return closed(xx, tt, P, Cc, Mm)

    def guards(xx, tt):  # the guard values from the dynamics' forces and rows (GUARDS)
        out_x = dynamics(xx[:n], xx[n:], P, Cc, Mm)
        return terms(xx[:n], tt, P, out_x[names.index("lam")], out_x[names.index("lam_d")], out_x[names.index("rows")],
                     mask_value, O)

    x_new, err = dopri5_step(rhs, X, T, H)
    fs.add("gauss_step" + suffix, [("x", X), ("t", T), ("h", H), ("p", P), ("c", Cc), ("m", Mm)],
           [("x_new", x_new), ("err", err)], f"one Dormand-Prince 5(4) step of the closed loop {what}")
    fs.add("gauss_guards" + suffix, [("x", X), ("t", T), ("p", P), ("c", Cc), ("m", Mm), ("o", O)],
           [("g", guards(X, T))], f"guard values {what}: " + ", ".join(GUARDS))
    # For the engine's C inner loop: the step with the guard values at its end, and the same
    # step given the derivative at its start (first same as last: six stages, not seven).
    loop_inputs = [("x", X), ("t", T), ("h", H), ("p", P), ("c", Cc), ("m", Mm), ("o", O)]
    for name, k1 in (("gauss_loop_step", None), ("gauss_loop_step_fsal", K1)):
        x_end, err_end, k_last = dopri5_step(rhs, X, T, H, with_outputs=True, k1=k1)
        fs.add(name + suffix, loop_inputs + ([("k1", K1)] if k1 is not None else []),
               [("x_new", x_end), ("err", err_end), ("g_new", guards(x_end, T + H)), ("k_last", k_last)],
               f"one step with the guards and the derivative at its end (C inner loop) {what}")


def export(sxm, fs) -> dict:
    """braun7's functions: the hot ones (add_hot) masked and specialized to each of SPECIALIZED_MASKS
    and p_c = p, and gauss_jacobian (the benchmark's), masked and specialized likewise."""
    q, qd, p = sxm.q, sxm.qd, sxm.p
    c = cs.SX.sym("c", len(CONTROL_PARAMS) + p.shape[0])  # the gains, then the controller's model p_c
    m = cs.SX.sym("m", len(ROWS))
    t = cs.SX.sym("t")
    out, equations = gauss_dynamics(sxm, c, m)
    terms = guard_terms(sxm)
    add_hot(fs, sxm, out, c, m, terms)
    jacobian_inputs = [("x", cs.vertcat(q, qd)), ("t", t), ("p", p), ("c", c), ("m", m)]
    dxdot_dx = closed_loop_jacobian(sxm, c, m, out, equations)[0]
    fs.add("gauss_jacobian", jacobian_inputs, [("dxdot_dx", dxdot_dx)],
           "Jacobian of the closed-loop state derivative by differentiating its equations (closed_loop_jacobian)",
           DERIVATIVES)
    # the same expressions with m := a mask and p_c := p (CasADi folds the 0/1 products and the
    # controller's M, A and solves become the plant's: computed once), the masked ones' numbers
    single = cs.vertcat(c[:len(CONTROL_PARAMS)], p)
    for mask in SPECIALIZED_MASKS:
        bits = cs.SX(cs.DM([float(v) for v in mask]))
        add_hot(fs, sxm, dict(zip(out, cs.substitute(list(out.values()), [m, c], [bits, single]))), c, m, terms, mask)
        fs.add("gauss_jacobian" + SUFFIX.format(mask=mask), jacobian_inputs,
               [("dxdot_dx", cs.substitute(dxdot_dx, cs.vertcat(m, c), cs.vertcat(bits, single)))],
               f"gauss_jacobian for the row mask {mask}, p_c = p (the benchmark's, against differences of the "
               f"specialized closed loop)", DERIVATIVES)
    return {"walking": walking(), "gauss": {"rows": list(ROWS), "unilateral": list(UNILATERAL), "unilateral_rows": list(UNILATERAL_ROWS),
                      "control_params": [*CONTROL_PARAMS, *(f"model_{k.name}" for k in sxm.model.parameters)],
                      "guard_options": list(GUARD_OPTIONS),
                      "guards": list(GUARDS),
                      "specialized": {"masks": list(SPECIALIZED_MASKS), "suffix": SUFFIX, "functions": list(HOT)}}}


FALLS = {"upper_body_low": "the upper body's mass centre fell below y_fall",
         "right_knee_ground": "the right knee hit the ground", "left_knee_ground": "the left knee hit the ground",
         "hip_ground": "the hip hit the ground", "upper_body_top_ground": "the upper body hit the ground",
         "stalled": "stopped walking: no heel strike for stall_time (standing deadlock)"}


def walking() -> dict:
    """One phase family, the contact modes (active items, leg states, push stage, ...), made at run
    time on the shared compiled functions: an item's guard is its impact (inactive) or release
    (active), the next mode chosen by the contact logic and the legs' state machine (Fig. 3); the
    push's start and end update the discrete state."""
    items = [g for g in GUARDS if g not in FALLS and not g.startswith("push")]
    mode = walk.phase(None, GUARDS, {**{k: "contact" for k in items}, "push_on": "push", "push_off": "push"},
                      family=True)
    return walk.declare(initial="mode", phases={"mode": mode}, falls=FALLS,
                        resets={"contact": walk.contact("an inactive item's impact (eq. 6 on the items held after "
                                                        "it) or an active item's release, then the consistent set"),
                                "push": walk.update("the push's stage: before, during, after")})
