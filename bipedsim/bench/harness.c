/* Time one generated CasADi function in a C loop.
 *
 *   harness LIB SYMBOL REPS < inputs
 *
 * LIB is the compiled model, SYMBOL the function; the input values (all inputs,
 * concatenated, dense) are read from standard input.  Prints the median time per
 * call in nanoseconds over 9 batches of REPS calls, then the first output's values.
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

int main(int argc, char **argv) {
    if (argc != 4) { fprintf(stderr, "usage: harness LIB SYMBOL REPS < inputs\n"); return 2; }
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
    for (casadi_int i = 0; i < n_in; i++) {
        casadi_int n = nnz(sp_in(i));
        double *x = calloc(n + 1, sizeof *x);
        for (casadi_int k = 0; k < n; k++)
            if (scanf("%lf", &x[k]) != 1) { fprintf(stderr, "harness: too few input values\n"); return 2; }
        arg[i] = x;
    }
    for (casadi_int i = 0; i < n_out; i++) res[i] = calloc(nnz(sp_out(i)) + 1, sizeof(double));
    volatile double sink = 0;
    for (long r = 0; r < reps; r++) { eval(arg, res, iw, w, 0); sink += res[0][0]; }  /* warm-up */
    double t[9];
    for (int b = 0; b < 9; b++) {
        double t0 = now();
        for (long r = 0; r < reps; r++) { eval(arg, res, iw, w, 0); sink += res[0][0]; }
        t[b] = (now() - t0) / reps * 1e9;
    }
    qsort(t, 9, sizeof t[0], cmp);
    printf("%.3f\n", t[4]);
    casadi_int n0 = nnz(sp_out(0));
    for (casadi_int k = 0; k < n0; k++) printf("%.17g ", res[0][k]);
    printf("\n");
    return sink == 12345.678 ? 1 : 0;
}
