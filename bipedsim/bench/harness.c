/* Time one generated CasADi function in a C loop.
 *
 *   harness LIB SYMBOL REPS [forward|central K STEP] < inputs
 *
 * LIB is the compiled model, SYMBOL the function; the input values (all inputs,
 * concatenated, dense) are read from standard input.  Prints the median time in
 * nanoseconds over 9 batches of REPS, then values.  Plain: one call, and the first
 * output.  forward/central: one finite-difference Jacobian of the first output with
 * respect to every entry of the first K inputs (n+1 or 2n calls), step STEP, and that
 * Jacobian (column-major).
 */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef long long int casadi_int;
typedef int (*eval_t)(const double **, double **, casadi_int *, double *, int);
typedef int (*work_t)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef casadi_int (*count_t)(void);
typedef const casadi_int *(*sparsity_t)(casadi_int);

static void *sym(void *lib, const char *base, const char *suffix) {
    char name[512];
    snprintf(name, sizeof name, "%s%s", base, suffix);
    void *p = dlsym(lib, name);
    if (!p) { fprintf(stderr, "harness: no symbol %s\n", name); exit(2); }
    return p;
}

/* CasADi's compressed sparsity: {nrow, ncol, 1} when dense, else CCS with colind[0] = 0. */
static casadi_int nnz(const casadi_int *sp) { return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]]; }

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* One finite-difference Jacobian of output 0 with respect to the first k inputs. */
static void fd_jacobian(eval_t eval, double **x, casadi_int *nx, casadi_int k, int central, double step,
                        const double **arg, double **res, casadi_int *iw, double *w, casadi_int n0,
                        double *base, double *jac) {
    if (!central) { eval(arg, res, iw, w, 0); memcpy(base, res[0], n0 * sizeof(double)); }
    casadi_int col = 0;
    for (casadi_int i = 0; i < k; i++)
        for (casadi_int j = 0; j < nx[i]; j++, col++) {
            double keep = x[i][j];
            x[i][j] = keep + step;
            eval(arg, res, iw, w, 0);
            double *J = jac + col * n0;
            memcpy(J, res[0], n0 * sizeof(double));
            if (central) {
                x[i][j] = keep - step;
                eval(arg, res, iw, w, 0);
                for (casadi_int r = 0; r < n0; r++) J[r] = (J[r] - res[0][r]) / (2 * step);
            } else {
                for (casadi_int r = 0; r < n0; r++) J[r] = (J[r] - base[r]) / step;
            }
            x[i][j] = keep;
        }
}

int main(int argc, char **argv) {
    if (argc != 4 && argc != 7) {
        fprintf(stderr, "usage: harness LIB SYMBOL REPS [forward|central K STEP] < inputs\n");
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW);
    if (!lib) { fprintf(stderr, "harness: %s\n", dlerror()); return 2; }
    const char *f = argv[2];
    long reps = atol(argv[3]);
    eval_t eval = (eval_t)sym(lib, f, "");
    casadi_int n_in = ((count_t)sym(lib, f, "_n_in"))(), n_out = ((count_t)sym(lib, f, "_n_out"))();
    sparsity_t sp_in = (sparsity_t)sym(lib, f, "_sparsity_in"), sp_out = (sparsity_t)sym(lib, f, "_sparsity_out");
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    ((work_t)sym(lib, f, "_work"))(&sz_arg, &sz_res, &sz_iw, &sz_w);
    const double **arg = calloc(sz_arg, sizeof *arg);
    double **res = calloc(sz_res, sizeof *res);
    casadi_int *iw = calloc(sz_iw + 1, sizeof *iw);
    double *w = calloc(sz_w + 1, sizeof *w);
    double **x = calloc(n_in + 1, sizeof *x);
    casadi_int *nx = calloc(n_in + 1, sizeof *nx);
    for (casadi_int i = 0; i < n_in; i++) {
        casadi_int n = nx[i] = nnz(sp_in(i));
        x[i] = calloc(n + 1, sizeof **x);
        for (casadi_int k = 0; k < n; k++)
            if (scanf("%lf", &x[i][k]) != 1) { fprintf(stderr, "harness: too few input values\n"); return 2; }
        arg[i] = x[i];
    }
    for (casadi_int i = 0; i < n_out; i++) res[i] = calloc(nnz(sp_out(i)) + 1, sizeof(double));
    casadi_int n0 = nnz(sp_out(0));
    int fd = argc == 7, central = fd && strcmp(argv[4], "central") == 0;
    casadi_int k = fd ? atol(argv[5]) : 0, ncol = 0;
    for (casadi_int i = 0; i < k && i < n_in; i++) ncol += nx[i];
    double step = fd ? atof(argv[6]) : 0, *base = calloc(n0 + 1, sizeof(double));
    double *jac = calloc(n0 * ncol + 1, sizeof(double));
    volatile double sink = 0;
    double t[9];
    for (int b = -1; b < 9; b++) {  /* b = -1: warm-up */
        double t0 = now();
        for (long r = 0; r < reps; r++) {
            if (fd) fd_jacobian(eval, x, nx, k, central, step, arg, res, iw, w, n0, base, jac);
            else eval(arg, res, iw, w, 0);
            sink += res[0][0];
        }
        if (b >= 0) t[b] = (now() - t0) / reps * 1e9;
    }
    qsort(t, 9, sizeof t[0], cmp);
    printf("%.3f\n", t[4]);
    casadi_int nv = fd ? n0 * ncol : n0;
    for (casadi_int j = 0; j < nv; j++) printf("%.17g ", fd ? jac[j] : res[0][j]);
    printf("\n");
    return sink == 12345.678 ? 1 : 0;
}
