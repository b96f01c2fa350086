/*
 * Sparse matrices in CSR form and a direct solver through SuiteSparse.
 *
 * ms_csr is three arrays and two sizes (after CSparse's cs):
 *   ptr[n+1], col[nnz] (sorted within each row), val[nnz].
 * The pattern is built once per mesh connectivity; values are refilled
 * every step (assemblers keep precomputed slot indices into val).
 *
 * ms_lu wraps UMFPACK: the symbolic analysis (fill-reducing ordering) is
 * done once per pattern and reused; the numeric factorisation is redone
 * whenever the values change.  Because CSR of A is CSC of A^T, the solve
 * asks UMFPACK for the transposed system, so no copy is made.
 */
#ifndef MS_SPARSE_H
#define MS_SPARSE_H

#include "morphosurf.h"

typedef struct ms_csr {
    int n;       /* rows = columns */
    int nnz;
    int *ptr;    /* [n+1] */
    int *col;    /* [nnz], sorted in each row */
    double *val; /* [nnz] */
} ms_csr;

/* Allocate a CSR with the given pattern (copied), values zero. */
int ms_csr_init(ms_csr *A, int n, const int *ptr, const int *col, ms_err *err);
void ms_csr_free(ms_csr *A);
void ms_csr_zero(ms_csr *A);
/* Sort n ints ascending (radix sort: O(n); the same result as qsort). */
void ms_sort_ints(int *a, int n);
/* Index into val of entry (i, j), or -1 if not in the pattern. */
int ms_csr_slot(const ms_csr *A, int i, int j);
/* y = A x */
void ms_csr_matvec(const ms_csr *A, const double *x, double *y);

/* the flop rate of a factorisation over that of a solve (sparse.c) */
#define MS_LU_FACTOR_SPEEDUP 2.5

typedef struct ms_lu {
    int n, nnz;
    void *symbolic;
    void *numeric;
    double control[20];
    double info[90];
    int n_symbolic, n_numeric; /* how often each was computed */
    double factor_over_solve;  /* a factorisation's cost in solves: its flops over a
                                  solve's, / MS_LU_FACTOR_SPEEDUP (sparse.c) */
    int use_amd;               /* set before the first factorisation: AMD instead of
                                  METIS ordering.  METIS keeps global state and is
                                  not reentrant: factorisations that run in parallel
                                  threads (the cells) must use AMD */
} ms_lu;

/* Factor A (symbolic analysis on first use or when the pattern size
 * changed, numeric always).  Returns MS_ERR_SOLVE for singular matrices. */
int ms_lu_factor(ms_lu *lu, const ms_csr *A, ms_err *err);
/* Solve A x = b with the last factorisation (x and b must differ). */
int ms_lu_solve(ms_lu *lu, const ms_csr *A, double *x, const double *b, ms_err *err);
void ms_lu_free(ms_lu *lu);
/* The bytes of the numeric factors (UMFPACK's count; 0 without them). */
double ms_lu_bytes(const ms_lu *lu);

/*
 * Right-preconditioned restarted GMRES for A x = b, preconditioned by a
 * factorisation of a nearby matrix (typically A of an earlier time step):
 * solves A P^{-1} y = b, x = P^{-1} y.  x holds the initial guess on entry.
 * Stops when ||b - A x|| <= rtol ||b||.  Returns MS_OK, or
 * MS_WARN_NOT_CONVERGED after maxit iterations (x is then the best iterate),
 * or an error.  *iters receives the number of iterations.
 */
typedef struct ms_gmres_ws {
    int n, m;       /* size, restart length */
    double *mem;    /* (2m+1) n basis and directions + 2 n + (m+1)(m+4) scalars */
    long n_solves;  /* preconditioner applications so far (a cost counter) */
    /* Optional line search before the first cycle (NULL: none; set by the
     * caller for one solve): x += alpha dir with the alpha that minimises
     * |b - A x|, for one product with A.  It can only lower the starting
     * residual.  A time stepper passes x^n - x^{n-1}. */
    const double *dir;
} ms_gmres_ws;

int ms_gmres_ws_init(ms_gmres_ws *w, int n, int restart, ms_err *err);
void ms_gmres_ws_free(ms_gmres_ws *w);
int ms_gmres(const ms_csr *A, ms_lu *prec, const ms_csr *P, const double *b, double *x,
             double rtol, int maxit, int *iters, ms_gmres_ws *w, ms_err *err);

/* The same with any preconditioner: apply(ctx, z, v) sets z = M^{-1} v.
 * Flexible: M may change between applications (the directions are kept).
 * apply_mul, if not NULL, is used instead: it also sets Az = A z, for
 * preconditioners that get that product cheaper than a full one (the
 * multigrid V-cycle's last sweep). */
typedef struct ms_precond {
    int (*apply)(void *ctx, double *z, const double *v, ms_err *err);
    void *ctx;
    int (*apply_mul)(void *ctx, double *z, double *Az, const double *v, ms_err *err);
} ms_precond;
int ms_gmres_prec(const ms_csr *A, const ms_precond *M, const double *b, double *x,
                  double rtol, int maxit, int *iters, ms_gmres_ws *w, ms_err *err);

#endif
