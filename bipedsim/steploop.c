/* The hybrid engine's inner loop in C: error-controlled steps of one phase until a guard
 * crosses, t_end, a full sample buffer or a failure, with no Python in between.
 *
 * It calls the generated CasADi step functions through their C API: step(x, t, h, ...)
 * -> (x_new, err, g_new, k_last), one whole Dormand-Prince 5(4) step with the guard
 * values and the state derivative at its end (its last stage), and step_fsal, the same
 * given that derivative at its start (first same as last: six stages instead of seven).  Step-size
 * control, the error norm and the guards' arming are exactly those of bipedsim/hybrid.py
 * (_run_phase, _error_norm, _Arming), so both paths give the same trajectory.  bipedsim_locate
 * then finds the crossing by the Illinois iterations of the engine's Python locator
 * (_Simulation._locate) on the same compiled step and guards, to the last bit; the engine
 * applies the reset in Python.
 */
#include <math.h>
#include <string.h>

typedef long long int ci;
typedef int (*eval_t)(const double **, double **, ci *, double *, int);

typedef struct {  /* one generated function and its preallocated buffers */
    eval_t f;
    double **arg;  /* arg[0] = x, arg[1] = t (, arg[2] = h); the rest set once by the caller */
    double **res;
    ci *iw;
    double *w;
} fn_t;

typedef struct {
    int nx, ng;
    double t_end, h_max, h_min, rtol, guard_tol;
    const double *atol;    /* nx */
    const double *dirs;    /* ng: -1, 0, +1 */
    const double *margin;  /* ng: added to every guard value */
    ci max_steps;
    int k1_arg;            /* the index of step_fsal's input k1 (its last input) */
    int watch;             /* a guard whose smallest accepted value (less margin) is kept, or -1 */
    double event_tol;      /* bipedsim_locate's bracket width */
} options_t;

typedef struct {  /* in/out */
    double *x, t, h, fac_max;
    double *g, *ref;                       /* guard values at (t, x); arming references */
    double *x_prev, t_prev, *g_prev, h_step;  /* the step that crossed, when code 1 */
    ci n_steps, n_rejected, n_step_calls, n_guard_evals;
    double watch_min;
    ci n_fsal_calls;                       /* of n_step_calls, those given their first stage */
    double tau;                            /* bipedsim_locate: the crossing's time within the step */
} state_t;

enum { DONE = 0, CROSSED = 1, FULL = 2, MAX_STEPS = 3, LOCATED = 4, NONFINITE = -1, TOO_SMALL = -2,
       GUARD_NONFINITE = -3, STEP_FAILED = -4, GUARDS_FAILED = -5 };

/* 1 if a live guard crossed at g; else the references move to g (as _Arming.check). */
static int crossed(const options_t *o, double *ref, const double *g) {
    double rel_min = INFINITY;
    for (int i = 0; i < o->ng; i++) rel_min = fmin(rel_min, ref[i] * g[i]);
    if (o->ng == 0 || rel_min > o->guard_tol) return 0;
    for (int i = 0; i < o->ng; i++)
        if (ref[i] != 0 && o->dirs[i] != ref[i] && ref[i] * g[i] <= 0) return 1;
    for (int i = 0; i < o->ng; i++)
        if (fabs(g[i]) > o->guard_tol) ref[i] = g[i] > 0 ? 1.0 : -1.0;
    return 0;
}

int bipedsim_advance(const fn_t *S, const fn_t *F, const options_t *o, state_t *st,
                     double *sample_t, double *sample_x, int capacity, int *n_samples) {
    const int nx = o->nx;
    int have_k = 0;  /* F->arg[k1_arg] holds the derivative at (t, x) */
    *n_samples = 0;
    while (st->t < o->t_end) {
        if (st->n_steps >= o->max_steps) return MAX_STEPS;
        double h = fmin(st->h, o->h_max);
        int last = st->t + h >= o->t_end;
        if (last) h = o->t_end - st->t;
        const fn_t *call = have_k ? F : S;
        memcpy(call->arg[0], st->x, nx * sizeof(double));
        call->arg[1][0] = st->t;
        call->arg[2][0] = h;
        if (call->f((const double **)call->arg, call->res, call->iw, call->w, 0)) return STEP_FAILED;
        st->n_step_calls++;
        st->n_fsal_calls += have_k;
        const double *xn = call->res[0], *err = call->res[1];
        double sum = 0, xx = 0;
        for (int i = 0; i < nx; i++) {  /* Hairer's scaled RMS norm */
            double scale = o->atol[i] + o->rtol * fmax(fabs(st->x[i]), fabs(xn[i]));
            double e = err[i] / scale;
            sum += e * e;
            xx += xn[i] * xn[i];
        }
        double norm = sqrt(sum / nx);
        if (!isfinite(norm) || !isfinite(xx)) { st->h = h; return NONFINITE; }
        double fac = 0.9 * pow(fmax(norm, 1e-10), -0.2);
        if (norm > 1.0) {
            st->n_rejected++;
            st->h = h * fmax(0.2, fac);
            st->fac_max = 1.0;
            if (st->h < o->h_min) return TOO_SMALL;
            continue;
        }
        st->n_steps++;
        double h_next = h * fmin(st->fac_max, fmax(0.2, fac));
        st->fac_max = 5.0;
        double t_new = last ? o->t_end : st->t + h;
        double g_new[o->ng > 0 ? o->ng : 1];
        for (int i = 0; i < o->ng; i++) g_new[i] = call->res[2][i] + o->margin[i];
        st->n_guard_evals++;
        for (int i = 0; i < o->ng; i++)
            if (!isfinite(g_new[i])) return GUARD_NONFINITE;
        if (o->watch >= 0) st->watch_min = fmin(st->watch_min, g_new[o->watch] - o->margin[o->watch]);
        if (crossed(o, st->ref, g_new)) {
            memcpy(st->x_prev, st->x, nx * sizeof(double));
            memcpy(st->g_prev, st->g, o->ng * sizeof(double));
            st->t_prev = st->t;
            st->h_step = h;
            memcpy(st->x, xn, nx * sizeof(double));
            memcpy(st->g, g_new, o->ng * sizeof(double));
            st->t = t_new;
            st->h = h_next;
            return CROSSED;
        }
        memcpy(F->arg[o->k1_arg], call->res[3], nx * sizeof(double));  /* the next step's first stage */
        have_k = 1;
        memcpy(st->x, xn, nx * sizeof(double));
        memcpy(st->g, g_new, o->ng * sizeof(double));
        st->t = t_new;
        st->h = h_next;
        sample_t[*n_samples] = t_new;
        memcpy(sample_x + (ci)(*n_samples) * nx, xn, nx * sizeof(double));
        if (++*n_samples == capacity) return FULL;
    }
    return DONE;
}

/* Python's min(a, b) and max(a, b) of two floats (the first unless the second is smaller / larger). */
static double py_min(double a, double b) { return b < a ? b : a; }
static double py_max(double a, double b) { return b > a ? b : a; }

/* The smallest ref * g over the live guards, INFINITY if none (as _Arming.phi). */
static double phi(const options_t *o, const double *ref, const double *g) {
    double f = INFINITY;
    for (int i = 0; i < o->ng; i++)
        if (ref[i] != 0 && o->dirs[i] != ref[i]) f = fmin(f, ref[i] * g[i]);
    return f;
}

/* The crossing in the step of code CROSSED (from (t_prev, x_prev), g_prev, of size h_step, to
 * (t, x), g): _Simulation._locate's Illinois iterations, on L (a step: L(x, t, h, ...) -> x_new
 * first) and G (the guards: G(x, t, ...) -> g, plus margin), whose other inputs the caller set.
 * Returns LOCATED with tau, and the crossed end of the final bracket in x, g and t (t_prev + tau
 * when tau < h_step); each iteration counts one step call and one guard evaluation, and G's raw
 * watched guard goes into watch_min (as CompiledPhase.guards).  A failure returns its code with
 * t at the failing call (and g the non-finite guard values). */
int bipedsim_locate(const fn_t *L, const fn_t *G, const options_t *o, state_t *st) {
    const int nx = o->nx, ng = o->ng;
    const double tol = o->event_tol, t = st->t_prev;
    double a = 0.0, fa = phi(o, st->ref, st->g_prev);
    double b = st->h_step, fb = phi(o, st->ref, st->g);
    int side = 0;                            /* which end moved last */
    double width0 = INFINITY, width1 = INFINITY;  /* the last two bracket widths */
    while (b - a > tol) {
        double width = b - a, m;
        if (width > 0.9 * width0) m = 0.5 * (a + b);
        else m = py_min(py_max(b - fb * width / (fb - fa), a + 0.5 * tol), b - 0.5 * tol);
        width0 = width1;
        width1 = width;
        memcpy(L->arg[0], st->x_prev, nx * sizeof(double));
        L->arg[1][0] = t;
        L->arg[2][0] = m;
        st->n_step_calls++;
        if (L->f((const double **)L->arg, L->res, L->iw, L->w, 0)) { st->t = t; return STEP_FAILED; }
        memcpy(G->arg[0], L->res[0], nx * sizeof(double));
        G->arg[1][0] = t + m;
        st->n_guard_evals++;
        if (G->f((const double **)G->arg, G->res, G->iw, G->w, 0)) { st->t = t + m; return GUARDS_FAILED; }
        const double *raw = G->res[0];
        if (o->watch >= 0) st->watch_min = fmin(st->watch_min, raw[o->watch]);
        double gm[ng > 0 ? ng : 1], gg = 0;
        for (int i = 0; i < ng; i++) {
            gm[i] = raw[i] + o->margin[i];
            gg += gm[i] * gm[i];
        }
        if (!isfinite(gg)) {  /* as _Simulation._guards */
            memcpy(st->g, gm, ng * sizeof(double));
            st->t = t + m;
            return GUARD_NONFINITE;
        }
        double fm = phi(o, st->ref, gm);
        if (fm <= 0) {
            b = m;
            fb = fm;
            memcpy(st->x, L->res[0], nx * sizeof(double));
            memcpy(st->g, gm, ng * sizeof(double));
            if (side == 1) fa *= 0.5;
            side = 1;
        } else {
            a = m;
            fa = fm;
            if (side == -1) fb *= 0.5;
            side = -1;
        }
    }
    st->tau = b;
    if (b < st->h_step) st->t = t + b;
    return LOCATED;
}

/* One generated function over n samples, for a run's analysis (bipedsim/batch.py).  in and out
 * are tables of n_in and n_out rows (index, address, row stride, row size; sizes in doubles):
 * before sample i each varying input (an arg index) is copied from address + i * stride, the
 * function is called, and each wanted output (a res index) copied to address + i * stride; the
 * other inputs hold what the caller set.  Returns 0, or 1 + the sample whose call failed. */
int bipedsim_map(const fn_t *F, int n_in, const ci *in, int n_out, const ci *out, ci n) {
    for (ci i = 0; i < n; i++) {
        for (int k = 0; k < n_in; k++) {
            const ci *r = in + 4 * k;
            memcpy(F->arg[r[0]], (const double *)(size_t)r[1] + i * r[2], r[3] * sizeof(double));
        }
        if (F->f((const double **)F->arg, F->res, F->iw, F->w, 0)) return (int)(1 + i);
        for (int j = 0; j < n_out; j++) {
            const ci *r = out + 4 * j;
            memcpy((double *)(size_t)r[1] + i * r[2], F->res[r[0]], r[3] * sizeof(double));
        }
    }
    return 0;
}
