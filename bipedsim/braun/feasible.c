/* braun7's feasible-torque reading in C: one Dormand-Prince 5(4) step of the closed loop whose
 * torques solve, at every stage, the QP of bipedsim/braun/system.py (BraunSystem.feasible_motion,
 * _split_null_space) by the algorithm of bipedsim/qp.py (solve_qp), so that the engine's C
 * inner loop (bipedsim/steploop.c) can drive it like a generated step: the same signature,
 * inputs (x, t, h, p, c, m, o, spec[, k1]) and outputs (x_new, err, g_new, k_last).  The numpy
 * path stays the reference; tests/test_braun.py checks that both agree.
 *
 * It calls the generated braun7_gauss_affine (the real motion, affine in u) and
 * braun7_gauss_guards through their C API; its context (those functions, the Butcher tableau,
 * the sizes, counters) comes through the `w` pointer of the call.
 *
 * spec (doubles): n_act, 6 active unilateral rows, n_watch, 6 watched rows, omega, mu, then
 * per foot (right, left): n_points, 2 x rows, 2 z rows.
 */
#include <math.h>
#include <string.h>

typedef long long int ci;
typedef int (*eval_t)(const double **, double **, ci *, double *, int);

typedef struct {
    eval_t f;
    double **arg;
    double **res;
    ci *iw;
    double *w;
} fn_t;

enum { NU = 6, NQ = 9, NX = 18, NROW = 10, MAXC = 10, MAXK = NU + MAXC };

typedef struct {
    fn_t affine;               /* braun7_gauss_affine(q, qd, p, c, m) */
    fn_t guards;               /* braun7_gauss_guards(x, t, p, c, m, o) */
    int np, nc, nm, no, ng;
    double a[7][7], e[7];      /* the tableau of bipedsim.hybrid (row 6 of a is B5; the loop is autonomous) */
    long long infeasible_calls;
    double worst_violation;
    int start[MAXC], n_start;  /* the last working set: a warm start only */
} ctx_t;

/* ---- small dense linear algebra ------------------------------------------------------- */

/* Solve A x = b (n x n, row-major, overwritten) by Gaussian elimination with partial pivoting.
 * Returns 0, or 1 when a pivot vanishes. */
static int solve(int n, double *A, double *b) {
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(A[i * n + k]) > fabs(A[p * n + k])) p = i;
        if (A[p * n + k] == 0.0 || !isfinite(A[p * n + k])) return 1;
        if (p != k) {
            for (int j = 0; j < n; j++) {
                double t = A[k * n + j]; A[k * n + j] = A[p * n + j]; A[p * n + j] = t;
            }
            double t = b[k]; b[k] = b[p]; b[p] = t;
        }
        for (int i = k + 1; i < n; i++) {
            double f = A[i * n + k] / A[k * n + k];
            if (f == 0.0) continue;
            for (int j = k; j < n; j++) A[i * n + j] -= f * A[k * n + j];
            b[i] -= f * b[k];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (int j = i + 1; j < n; j++) s -= A[i * n + j] * b[j];
        b[i] = s / A[i * n + i];
    }
    return 0;
}

/* Eigenvalues (ascending) and eigenvectors (columns of V, row-major) of a symmetric n x n
 * matrix S (row-major, destroyed), by cyclic Jacobi rotations. */
static void eigh(int n, double *S, double *ev, double *V) {
    for (int i = 0; i < n * n; i++) V[i] = 0.0;
    for (int i = 0; i < n; i++) V[i * n + i] = 1.0;
    for (int sweep = 0; sweep < 100; sweep++) {
        double off = 0.0, diag = 0.0;
        for (int i = 0; i < n; i++) {
            diag += S[i * n + i] * S[i * n + i];
            for (int j = i + 1; j < n; j++) off += S[i * n + j] * S[i * n + j];
        }
        if (off <= 1e-32 * diag || off == 0.0) break;
        for (int p = 0; p < n; p++)
            for (int q = p + 1; q < n; q++) {
                double apq = S[p * n + q];
                if (apq == 0.0) continue;
                double theta = (S[q * n + q] - S[p * n + p]) / (2.0 * apq);
                double t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                double c = 1.0 / sqrt(t * t + 1.0), s = t * c;
                for (int k = 0; k < n; k++) {  /* S <- J^T S J */
                    double skp = S[k * n + p], skq = S[k * n + q];
                    S[k * n + p] = c * skp - s * skq;
                    S[k * n + q] = s * skp + c * skq;
                }
                for (int k = 0; k < n; k++) {
                    double spk = S[p * n + k], sqk = S[q * n + k];
                    S[p * n + k] = c * spk - s * sqk;
                    S[q * n + k] = s * spk + c * sqk;
                }
                for (int k = 0; k < n; k++) {
                    double vkp = V[k * n + p], vkq = V[k * n + q];
                    V[k * n + p] = c * vkp - s * vkq;
                    V[k * n + q] = s * vkp + c * vkq;
                }
            }
    }
    int order[NU];
    for (int i = 0; i < n; i++) order[i] = i;
    for (int i = 1; i < n; i++)  /* insertion sort, ascending */
        for (int j = i; j > 0 && S[order[j] * n + order[j]] < S[order[j - 1] * n + order[j - 1]]; j--) {
            int t = order[j]; order[j] = order[j - 1]; order[j - 1] = t;
        }
    double W[NU * NU];
    memcpy(W, V, sizeof(double) * n * n);
    for (int j = 0; j < n; j++) {
        ev[j] = S[order[j] * n + order[j]];
        for (int i = 0; i < n; i++) V[i * n + j] = W[i * n + order[j]];
    }
}

/* ---- the QP: min 1/2 v'Hv - f'v subject to C v >= d (bipedsim/qp.py) ------------------ */

typedef struct {
    int m;
    double H[NU * NU], f[NU], C[MAXC * NU], d[MAXC], scale[MAXC];
} qp_t;

/* The minimizer with C_W v = d_W and its multipliers; 1 if singular (dependent rows). */
static int kkt(const qp_t *Q, const int *W, int k, double *v, double *mu) {
    int n = NU + k;
    if (k > NU) return 1;
    if (k > 1) {  /* H is positive definite: K is nonsingular exactly when the rows C_W are independent */
        double Gm[NU * NU], ev[NU], V[NU * NU];
        for (int i = 0; i < k; i++)
            for (int j = 0; j < k; j++) {
                double s = 0;
                for (int l = 0; l < NU; l++) s += Q->C[W[i] * NU + l] * Q->C[W[j] * NU + l];
                Gm[i * k + j] = s;
            }
        eigh(k, Gm, ev, V);
        if (!(ev[0] > 0) || ev[k - 1] / ev[0] > 1e12) return 1;
    }
    double K[MAXK * MAXK], b[MAXK];
    memset(K, 0, sizeof(double) * n * n);
    for (int i = 0; i < NU; i++) {
        for (int j = 0; j < NU; j++) K[i * n + j] = Q->H[i * NU + j];
        b[i] = Q->f[i];
    }
    for (int r = 0; r < k; r++)
        for (int j = 0; j < NU; j++) {
            K[j * n + NU + r] = -Q->C[W[r] * NU + j];
            K[(NU + r) * n + j] = Q->C[W[r] * NU + j];
        }
    for (int r = 0; r < k; r++) b[NU + r] = Q->d[W[r]];
    if (solve(n, K, b)) return 1;
    memcpy(v, b, sizeof(double) * NU);
    for (int r = 0; r < k; r++) mu[r] = b[NU + r];
    return 0;
}

static double slack(const qp_t *Q, int i, const double *v) {
    double s = -Q->d[i];
    for (int j = 0; j < NU; j++) s += Q->C[i * NU + j] * v[j];
    return s;
}

static double violation(const qp_t *Q, const double *v) {
    double worst = 0;
    for (int i = 0; i < Q->m; i++) worst = fmax(worst, -slack(Q, i, v) * Q->scale[i]);
    return worst;
}

/* Returns 1 when exact, 0 for the penalty's least-violation answer; W (size *k) the working set. */
static int solve_qp(qp_t *Q, double *v, int *W, int *k) {
    const double tol = 1e-9;
    for (int i = 0; i < Q->m; i++) {  /* normalized rows */
        double s = 0;
        for (int j = 0; j < NU; j++) s += Q->C[i * NU + j] * Q->C[i * NU + j];
        s = sqrt(s);
        Q->scale[i] = s > 0 ? s : 1.0;
        for (int j = 0; j < NU; j++) Q->C[i * NU + j] /= Q->scale[i];
        Q->d[i] /= Q->scale[i];
    }
    double mu[MAXC];
    int kk = 0, w[MAXC];
    for (int i = 0; i < *k; i++)
        if (W[i] >= 0 && W[i] < Q->m) w[kk++] = W[i];
    for (int it = 0; it < 50; it++) {  /* primal-dual active set from the warm start */
        if (kkt(Q, w, kk, v, mu)) break;
        int worst_mu = -1;
        for (int r = 0; r < kk; r++)
            if (mu[r] < -tol && (worst_mu < 0 || mu[r] < mu[worst_mu])) worst_mu = r;
        if (worst_mu >= 0) {
            for (int r = worst_mu; r < kk - 1; r++) w[r] = w[r + 1];
            kk--;
            continue;
        }
        int worst = -1;
        double rmin = INFINITY;
        for (int i = 0; i < Q->m; i++) {
            double r = slack(Q, i, v);
            if (r < rmin) { rmin = r; worst = i; }
        }
        int in_w = 0;
        for (int r = 0; r < kk; r++) in_w |= w[r] == worst;
        if (Q->m && rmin < -tol && !in_w) { w[kk++] = worst; continue; }
        memcpy(W, w, sizeof(int) * kk);
        *k = kk;
        return 1;
    }
    for (int size = 0; size <= Q->m && size <= NU; size++)  /* enumeration of the working sets */
        for (unsigned bits = 0; bits < (1u << Q->m); bits++) {
            if (__builtin_popcount(bits) != size) continue;
            kk = 0;
            for (int i = 0; i < Q->m; i++)
                if (bits & (1u << i)) w[kk++] = i;
            if (kkt(Q, w, kk, v, mu)) continue;
            int ok = 1;
            for (int r = 0; r < kk; r++) ok &= mu[r] >= -tol;
            for (int i = 0; i < Q->m; i++) ok &= slack(Q, i, v) >= -tol;
            if (ok) { memcpy(W, w, sizeof(int) * kk); *k = kk; return 1; }
        }
    /* infeasible: quadratic penalty by semismooth Newton */
    double rho = 0;
    for (int i = 0; i < NU; i++) rho = fmax(rho, Q->H[i * NU + i]);
    rho *= 1e8;
    unsigned prev = ~0u;
    double A[NU * NU], b[NU];
    memcpy(A, Q->H, sizeof A);
    memcpy(b, Q->f, sizeof b);
    *k = 0;
    for (int i = 0; i < NU; i++) v[i] = NAN;  /* a singular or non-finite problem: no torques, said so */
    if (solve(NU, A, b)) return 0;
    memcpy(v, b, sizeof b);
    for (int it = 0; it < 100; it++) {
        unsigned viol = 0;
        for (int i = 0; i < Q->m; i++)
            if (slack(Q, i, v) < 0) viol |= 1u << i;
        if (viol == prev) break;
        prev = viol;
        memcpy(A, Q->H, sizeof A);
        memcpy(b, Q->f, sizeof b);
        for (int i = 0; i < Q->m; i++) {
            if (!(viol & (1u << i))) continue;
            for (int r = 0; r < NU; r++) {
                for (int c = 0; c < NU; c++) A[r * NU + c] += rho * Q->C[i * NU + r] * Q->C[i * NU + c];
                b[r] += rho * Q->C[i * NU + r] * Q->d[i];
            }
        }
        if (solve(NU, A, b)) {
            for (int i = 0; i < NU; i++) v[i] = NAN;
            return 0;
        }
        memcpy(v, b, sizeof b);
    }
    return 0;
}

/* ---- the closed loop ------------------------------------------------------------------ */

#define AT(M, rows, i, j) ((M)[(i) + (ci)(j) * (rows)])  /* generated outputs are column-major */

/* xdot = (qd, qdd(u)) with u the QP's torques at x. Returns 0, or 1 when the generated function fails. */
static int rhs(ctx_t *X, const double *x, const double *spec, double *xdot, double *u_out, double *lam_out,
               int *n_binding) {
    fn_t *A = &X->affine;
    memcpy(A->arg[0], x, sizeof(double) * NQ);
    memcpy(A->arg[1], x + NQ, sizeof(double) * NQ);
    if (A->f((const double **)A->arg, A->res, A->iw, A->w, 0)) return 1;
    const double *G = A->res[0], *null = A->res[1], *r = A->res[2], *qdd0 = A->res[3], *qdd_u = A->res[4],
                 *lam0 = A->res[5], *lam_u = A->res[6], *acc0 = A->res[7], *acc_u = A->res[8], *rows = A->res[9],
                 *rates = A->res[10], *lam0_real = A->res[11], *lam_u_real = A->res[12];
    /* the bounds are the controller's prediction (its model p_c), the motion and lam_out the plant's */
    /* the bounds, in u */
    double Cu[MAXC * NU], d[MAXC];
    int m = 0;
    int n_act = (int)spec[0], n_wat = (int)spec[7];
    double omega = spec[14], mu = spec[15];
    for (int i = 0; i < n_act; i++, m++) {
        int row = (int)spec[1 + i];
        for (int j = 0; j < NU; j++) Cu[m * NU + j] = AT(lam_u, NROW, row, j);
        d[m] = -lam0[row];
    }
    for (int i = 0; i < n_wat; i++, m++) {
        int row = (int)spec[8 + i];
        for (int j = 0; j < NU; j++) Cu[m * NU + j] = AT(acc_u, NROW, row, j);
        d[m] = -acc0[row] - omega * omega * rows[row] - 2 * omega * rates[row];
    }
    if (mu > 0)
        for (int foot = 0; foot < 2; foot++) {
            const double *fs = spec + 16 + 5 * foot;
            int n_pts = (int)fs[0];
            if (!n_pts) continue;
            double Fx_u[NU] = {0}, Fz_u[NU] = {0}, Fx0 = 0, Fz0 = 0;
            for (int p = 0; p < n_pts; p++) {
                int xr = (int)fs[1 + p], zr = (int)fs[3 + p];
                for (int j = 0; j < NU; j++) { Fx_u[j] += AT(lam_u, NROW, xr, j); Fz_u[j] += AT(lam_u, NROW, zr, j); }
                Fx0 += lam0[xr];
                Fz0 += lam0[zr];
            }
            for (int j = 0; j < NU; j++) { Cu[m * NU + j] = mu * Fz_u[j] - Fx_u[j]; Cu[(m + 1) * NU + j] = mu * Fz_u[j] + Fx_u[j]; }
            d[m] = Fx0 - mu * Fz0;
            d[m + 1] = -Fx0 - mu * Fz0;
            m += 2;
        }
    /* G's null space split off (BraunSystem._split_null_space) */
    qp_t Q;
    Q.m = m;
    double T[NU * NU];  /* row-major: u = T v */
    double trace = 0, gmax = 0;
    for (int i = 0; i < NU; i++) { trace += AT(null, NU, i, i); gmax = fmax(gmax, AT(G, NU, i, i)); }
    if (trace <= 1e-12) {
        for (int i = 0; i < NU; i++) {
            for (int j = 0; j < NU; j++) { Q.H[i * NU + j] = AT(G, NU, i, j); T[i * NU + j] = i == j; }
            Q.f[i] = r[i];
        }
    } else {
        double S[NU * NU], ev[NU], V[NU * NU];
        for (int i = 0; i < NU; i++)
            for (int j = 0; j < NU; j++) S[i * NU + j] = AT(null, NU, i, j);
        eigh(NU, S, ev, V);
        int cols[NU], k = 0, nn = 0;
        double evmax = 0;
        for (int j = 0; j < NU; j++) if (!(ev[j] > 1e-12)) cols[k++] = j;  /* R first, */
        for (int j = 0; j < NU; j++) if (ev[j] > 1e-12) { cols[k + nn++] = j; evmax = fmax(evmax, ev[j]); }  /* then N */
        for (int i = 0; i < NU; i++)
            for (int j = 0; j < NU; j++) T[i * NU + j] = V[i * NU + cols[j]];
        for (int a = 0; a < NU; a++) {
            for (int b = 0; b < NU; b++) {
                double s = 0;
                if (a < k && b < k)
                    for (int i = 0; i < NU; i++)
                        for (int j = 0; j < NU; j++) s += T[i * NU + a] * AT(G, NU, i, j) * T[j * NU + b];
                else if (a == b)
                    s = 1e-6 * gmax * ev[cols[a]] / evmax;
                Q.H[a * NU + b] = s;
            }
            double s = 0;
            if (a < k)
                for (int i = 0; i < NU; i++) s += T[i * NU + a] * r[i];
            Q.f[a] = s;
        }
    }
    for (int i = 0; i < m; i++) {  /* C T */
        for (int j = 0; j < NU; j++) {
            double s = 0;
            for (int l = 0; l < NU; l++) s += Cu[i * NU + l] * T[l * NU + j];
            Q.C[i * NU + j] = s;
        }
        Q.d[i] = d[i];
    }
    double v[NU];
    int W[MAXC], k = X->n_start;
    memcpy(W, X->start, sizeof(int) * k);
    int exact = solve_qp(&Q, v, W, &k);
    memcpy(X->start, W, sizeof(int) * k);
    X->n_start = k;
    if (!exact) {
        X->infeasible_calls++;
        X->worst_violation = fmax(X->worst_violation, violation(&Q, v));
    }
    double u[NU];
    for (int i = 0; i < NU; i++) {
        u[i] = 0;
        for (int j = 0; j < NU; j++) u[i] += T[i * NU + j] * v[j];
    }
    if (u_out) memcpy(u_out, u, sizeof u);
    if (lam_out)
        for (int i = 0; i < NROW; i++) {
            double s = lam0_real[i];
            for (int j = 0; j < NU; j++) s += AT(lam_u_real, NROW, i, j) * u[j];
            lam_out[i] = s;
        }
    if (n_binding) *n_binding = k;
    memcpy(xdot, x + NQ, sizeof(double) * NQ);
    for (int i = 0; i < NQ; i++) {
        double s = qdd0[i];
        for (int j = 0; j < NU; j++) s += AT(qdd_u, NQ, i, j) * u[j];
        xdot[NQ + i] = s;
    }
    return 0;  /* a non-finite derivative goes on: the loop reports a non-finite state, as for a generated step */
}

/* The step, with the generated step's signature: arg = x, t, h, p, c, m, o, spec[, k1];
 * res = x_new, err, g_new, k_last; w = the context. */
static int step(const double **arg, double **res, double *w, int fsal) {
    ctx_t *X = (ctx_t *)w;
    const double *x = arg[0], t = arg[1][0], h = arg[2][0], *spec = arg[7];
    fn_t *A = &X->affine, *Gd = &X->guards;
    memcpy(A->arg[2], arg[3], sizeof(double) * X->np);
    memcpy(A->arg[3], arg[4], sizeof(double) * X->nc);
    memcpy(A->arg[4], arg[5], sizeof(double) * X->nm);
    double k[7][NX], xi[NX];
    if (fsal) memcpy(k[0], arg[8], sizeof(double) * NX);
    else if (rhs(X, x, spec, k[0], NULL, NULL, NULL)) return 1;
    for (int s = 1; s < 7; s++) {
        for (int i = 0; i < NX; i++) {
            double acc = 0;
            for (int j = 0; j < s; j++) acc += X->a[s][j] * k[j][i];
            xi[i] = x[i] + h * acc;
        }
        if (rhs(X, xi, spec, k[s], NULL, NULL, NULL)) return 1;
    }
    (void)t;
    for (int i = 0; i < NX; i++) {  /* the last stage point is y5 (first same as last) */
        double e = 0;
        for (int j = 0; j < 7; j++) e += X->e[j] * k[j][i];
        res[0][i] = xi[i];
        res[1][i] = h * e;
        res[3][i] = k[6][i];
    }
    memcpy(Gd->arg[0], xi, sizeof(double) * NX);
    Gd->arg[1][0] = t + h;
    memcpy(Gd->arg[2], arg[3], sizeof(double) * X->np);
    memcpy(Gd->arg[3], arg[4], sizeof(double) * X->nc);
    memcpy(Gd->arg[4], arg[5], sizeof(double) * X->nm);
    memcpy(Gd->arg[5], arg[6], sizeof(double) * X->no);
    if (Gd->f((const double **)Gd->arg, Gd->res, Gd->iw, Gd->w, 0)) return 1;
    memcpy(res[2], Gd->res[0], sizeof(double) * X->ng);
    return 0;
}

int braun_feasible_step(const double **arg, double **res, ci *iw, double *w, int mem) {
    (void)iw; (void)mem;
    return step(arg, res, w, 0);
}

int braun_feasible_step_fsal(const double **arg, double **res, ci *iw, double *w, int mem) {
    (void)iw; (void)mem;
    return step(arg, res, w, 1);
}

/* The state derivative at x and what the run reports there: the torques u, the real forces
 * lambda (10 rows) and the number of bounds the QP holds (its working set). */
int braun_feasible_outputs(double *w, const double *p, const double *c, const double *m, const double *spec,
                           const double *x, double *xdot, double *u, double *lam, int *n_binding) {
    ctx_t *X = (ctx_t *)w;
    memcpy(X->affine.arg[2], p, sizeof(double) * X->np);
    memcpy(X->affine.arg[3], c, sizeof(double) * X->nc);
    memcpy(X->affine.arg[4], m, sizeof(double) * X->nm);
    return rhs(X, x, spec, xdot, u, lam, n_binding);
}

/* braun_feasible_outputs in CasADi's calling convention (for bipedsim.batch, one state per call):
 * arg = p, c, m, spec, x; res = xdot, u, lambda, the number of bounds held (one double);
 * w = the context. */
int braun_feasible_sample(const double **arg, double **res, ci *iw, double *w, int mem) {
    (void)iw; (void)mem;
    int k = 0;
    int code = braun_feasible_outputs(w, arg[0], arg[1], arg[2], arg[3], arg[4], res[0], res[1], res[2], &k);
    res[3][0] = k;
    return code;
}
