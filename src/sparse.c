/* CSR matrices and the UMFPACK-based direct solver (see sparse.h). */
#include "sparse.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <umfpack.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "status.h"

/*
 * UMFPACK's dense kernels run in OpenBLAS, whose OpenMP build uses
 * omp_get_max_threads() threads when called outside a parallel region (the
 * surface and the kappa smoothing systems; the cells' factorisations run
 * inside the parallel loop over the cells and are single-threaded there).
 * Two threads split the BLAS work differently from one, so the surface
 * step -- and through it the whole coupled run -- changed in the last bits
 * with OMP_NUM_THREADS (seen as 1-ulp differences after one step of a
 * restarted N = 32 run), and the small fronts of these systems ran slower
 * on two threads (a level-4 surface factorisation took 0.36 s instead of
 * 8 ms on a loaded machine).  So the BLAS is single-threaded here: results
 * do not depend on the number of threads, and nothing is lost.
 */
static int blas_serial_begin(void)
{
#ifdef _OPENMP
    if (!omp_in_parallel()) {
        int n = omp_get_max_threads();
        if (n > 1) {
            omp_set_num_threads(1);
            return n;
        }
    }
#endif
    return 0;
}

static void blas_serial_end(int n)
{
#ifdef _OPENMP
    if (n > 0)
        omp_set_num_threads(n);
#else
    (void)n;
#endif
}

int ms_csr_init(ms_csr *A, int n, const int *ptr, const int *col, ms_err *err)
{
    memset(A, 0, sizeof *A);
    int nnz = ptr[n];
    A->ptr = malloc(((size_t)n + 1) * sizeof(int));
    A->col = malloc((size_t)(nnz > 0 ? nnz : 1) * sizeof(int));
    A->val = calloc((size_t)(nnz > 0 ? nnz : 1), sizeof(double));
    if (!A->ptr || !A->col || !A->val) {
        ms_csr_free(A);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for a %d x %d sparse matrix", n, n);
    }
    memcpy(A->ptr, ptr, ((size_t)n + 1) * sizeof(int));
    memcpy(A->col, col, (size_t)nnz * sizeof(int));
    A->n = n;
    A->nnz = nnz;
    return MS_OK;
}

void ms_csr_free(ms_csr *A)
{
    if (!A)
        return;
    free(A->ptr);
    free(A->col);
    free(A->val);
    memset(A, 0, sizeof *A);
}

void ms_csr_zero(ms_csr *A) { memset(A->val, 0, (size_t)A->nnz * sizeof(double)); }

static int cmp_int_asc(const void *a, const void *b)
{
    int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

/* LSD radix sort in three passes of 11, 11 and 10 bits (stable counting
 * sorts), ping-ponging between a and a scratch copy; qsort for short
 * arrays, negative values or when the scratch cannot be allocated. */
void ms_sort_ints(int *a, int n)
{
    if (n < 2)
        return;
    int neg = 0;
    for (int i = 0; i < n && !neg; ++i)
        neg = a[i] < 0;
    int *tmp = (n >= 512 && !neg) ? malloc((size_t)n * sizeof(int)) : NULL;
    if (!tmp) {
        qsort(a, (size_t)n, sizeof(int), cmp_int_asc);
        return;
    }
    int *src = a, *dst = tmp;
    for (int pass = 0; pass < 3; ++pass) {
        const int shift = 11 * pass, mask = pass < 2 ? 2047 : 1023;
        int count[2048 + 1] = {0};
        for (int i = 0; i < n; ++i)
            count[((unsigned)src[i] >> shift & (unsigned)mask) + 1]++;
        for (int b = 0; b < mask + 1; ++b)
            count[b + 1] += count[b];
        for (int i = 0; i < n; ++i)
            dst[count[(unsigned)src[i] >> shift & (unsigned)mask]++] = src[i];
        int *t = src;
        src = dst;
        dst = t;
    }
    /* three passes: the sorted data is in tmp */
    memcpy(a, src, (size_t)n * sizeof(int));
    free(tmp);
}

int ms_csr_slot(const ms_csr *A, int i, int j)
{
    int lo = A->ptr[i], hi = A->ptr[i + 1] - 1;
    while (lo <= hi) {
        int mid = (lo + hi) / 2;
        if (A->col[mid] == j)
            return mid;
        if (A->col[mid] < j)
            lo = mid + 1;
        else
            hi = mid - 1;
    }
    return -1;
}

void ms_csr_matvec(const ms_csr *A, const double *x, double *y)
{
    for (int i = 0; i < A->n; ++i) {
        double s = 0;
        for (int p = A->ptr[i]; p < A->ptr[i + 1]; ++p)
            s += A->val[p] * x[A->col[p]];
        y[i] = s;
    }
}

void ms_lu_free(ms_lu *lu)
{
    if (!lu)
        return;
    if (lu->numeric)
        umfpack_di_free_numeric(&lu->numeric);
    if (lu->symbolic)
        umfpack_di_free_symbolic(&lu->symbolic);
    memset(lu, 0, sizeof *lu);
}

static const char *umf_reason(int status)
{
    switch (status) {
    case UMFPACK_WARNING_singular_matrix: return "matrix is singular";
    case UMFPACK_ERROR_out_of_memory: return "out of memory";
    case UMFPACK_ERROR_invalid_matrix: return "invalid matrix";
    case UMFPACK_ERROR_different_pattern: return "pattern changed";
    default: return "UMFPACK error";
    }
}

int ms_lu_factor(ms_lu *lu, const ms_csr *A, ms_err *err)
{
    if (lu->symbolic && (lu->n != A->n || lu->nnz != A->nnz)) {
        umfpack_di_free_symbolic(&lu->symbolic);
        lu->symbolic = NULL;
    }
    if (!lu->symbolic) {
        umfpack_di_defaults(lu->control);
        lu->control[UMFPACK_PRL] = 0;
        lu->control[UMFPACK_STRATEGY] = UMFPACK_STRATEGY_SYMMETRIC;
        /* nested dissection: ~3x fewer flops than AMD on surface meshes (L4:
         * 4.5e8 vs 1.2e9); UMFPACK falls back to AMD if METIS is missing */
        lu->control[UMFPACK_ORDERING] = lu->use_amd ? UMFPACK_ORDERING_AMD : UMFPACK_ORDERING_METIS;
        lu->control[UMFPACK_IRSTEP] = 0; /* GMRES refines; A not accessed in solves */
        int st = umfpack_di_symbolic(A->n, A->n, A->ptr, A->col, A->val, &lu->symbolic,
                                     lu->control, lu->info);
        if (st != UMFPACK_OK) {
            lu->symbolic = NULL;
            return ms_err_set(err, MS_ERR_SOLVE, "sparse symbolic analysis failed: %s (%d)",
                              umf_reason(st), st);
        }
        lu->n = A->n;
        lu->nnz = A->nnz;
        lu->n_symbolic++;
    }
    if (lu->numeric)
        umfpack_di_free_numeric(&lu->numeric);
    lu->numeric = NULL;
    int nt = blas_serial_begin();
    int st = umfpack_di_numeric(A->ptr, A->col, A->val, lu->symbolic, &lu->numeric,
                                lu->control, lu->info);
    blas_serial_end(nt);
    if (st != UMFPACK_OK) {
        if (lu->numeric)
            umfpack_di_free_numeric(&lu->numeric);
        lu->numeric = NULL;
        return ms_err_set(err, MS_ERR_SOLVE, "sparse factorisation failed: %s (%d)",
                          umf_reason(st), st);
    }
    lu->n_numeric++;
    /* cost of a factorisation in units of solves: the flop ratio, divided
     * by MS_LU_FACTOR_SPEEDUP, the factorisation's flop rate (dense BLAS-3
     * kernels) over the solves' (sparse triangular, bound by memory).  The
     * ratio depends on whether the factors fit the cache: on the surface
     * systems (one thread, GMRES iterations timed against factorisations,
     * docs/performance.md, session 20) it is 1.2 at level 4 (16 MB of
     * factors; a factorisation costs 0.10 s = 91 iterations of 1.1 ms, at
     * 112 times the flops) and 4.5 at level 5 (0.52 s = 43 iterations of
     * 12 ms, at 194 times the flops).  The
     * renewal rule's optimum is flat (refactor about every sqrt(F) steps),
     * so one value between, 2.5, is within 5 % of the best surface cost at
     * both; 5 (before) made level 4 refactor twice as often as it pays. */
    double solve_flops = 2.0 * (lu->info[UMFPACK_LNZ] + lu->info[UMFPACK_UNZ]) + 1.0;
    lu->factor_over_solve = lu->info[UMFPACK_FLOPS] / solve_flops / MS_LU_FACTOR_SPEEDUP;
    return MS_OK;
}

double ms_lu_bytes(const ms_lu *lu)
{
    return lu->numeric ? lu->info[UMFPACK_NUMERIC_SIZE] * lu->info[UMFPACK_SIZE_OF_UNIT] : 0.0;
}

int ms_lu_solve(ms_lu *lu, const ms_csr *A, double *x, const double *b, ms_err *err)
{
    if (!lu->numeric)
        return ms_err_set(err, MS_ERR_INTERNAL, "solve called before factorisation");
    /* CSR of A = CSC of A^T: solve (A^T)^T x = b */
    /* a local Info: solves with one factorisation may run concurrently
     * (the surface step's three right-hand sides, helfrich.c); UMFPACK's
     * solve only reads Numeric and Control */
    double info[UMFPACK_INFO];
    int nt = blas_serial_begin();
    int st = umfpack_di_solve(UMFPACK_At, A->ptr, A->col, A->val, x, b, lu->numeric,
                              lu->control, info);
    blas_serial_end(nt);
    if (st != UMFPACK_OK)
        return ms_err_set(err, MS_ERR_SOLVE, "sparse solve failed: %s (%d)", umf_reason(st), st);
    for (int i = 0; i < A->n; ++i)
        if (!isfinite(x[i]))
            return ms_err_set(err, MS_ERR_SOLVE, "sparse solve produced a non-finite value");
    return MS_OK;
}

/* ---- GMRES ----------------------------------------------------------------
 * Arnoldi with modified Gram-Schmidt, Givens rotations on the Hessenberg
 * matrix (Saad, Iterative Methods for Sparse Linear Systems, alg. 6.10 in
 * its right-preconditioned form).  Memory: (m+1) basis vectors. */

int ms_gmres_ws_init(ms_gmres_ws *w, int n, int restart, ms_err *err)
{
    w->n = n;
    w->m = restart;
    w->n_solves = 0;
    w->dir = NULL;
    size_t sz = (size_t)(2 * restart + 1) * (size_t)n + 2 * (size_t)n +
                (size_t)(restart + 1) * (size_t)(restart + 4);
    w->mem = malloc(sz * sizeof(double));
    if (!w->mem)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for GMRES workspace");
    return MS_OK;
}

void ms_gmres_ws_free(ms_gmres_ws *w)
{
    if (!w)
        return;
    free(w->mem);
    w->mem = NULL;
}

/* x . y with four partial sums (i mod 4), added in a fixed order: the
 * result does not depend on the thread count, and the four independent
 * chains keep the floating-point adder busy (a single sum waits for each
 * add's latency, which made the Gram-Schmidt dots a third of GMRES) */
static double vdot(const double *x, const double *y, int n)
{
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        s0 += x[i] * y[i];
        s1 += x[i + 1] * y[i + 1];
        s2 += x[i + 2] * y[i + 2];
        s3 += x[i + 3] * y[i + 3];
    }
    for (; i < n; ++i)
        s0 += x[i] * y[i];
    return (s0 + s1) + (s2 + s3);
}

static double vnorm(const double *x, int n)
{
    return sqrt(vdot(x, x, n));
}

typedef struct lu_prec {
    ms_lu *lu;
    const ms_csr *P;
} lu_prec;

static int lu_apply(void *ctx, double *z, const double *v, ms_err *err)
{
    lu_prec *q = ctx;
    return ms_lu_solve(q->lu, q->P, z, v, err);
}

int ms_gmres(const ms_csr *A, ms_lu *prec, const ms_csr *P, const double *b, double *x,
             double rtol, int maxit, int *iters, ms_gmres_ws *w, ms_err *err)
{
    lu_prec q = {prec, P};
    ms_precond M = {lu_apply, &q, NULL};
    return ms_gmres_prec(A, &M, b, x, rtol, maxit, iters, w, err);
}

int ms_gmres_prec(const ms_csr *A, const ms_precond *M, const double *b, double *x,
                  double rtol, int maxit, int *iters, ms_gmres_ws *w, ms_err *err)
{
    const int n = A->n, m = w->m;
    /* Z keeps the preconditioned directions P^{-1} v_k (flexible-GMRES
     * style), so the update x += Z y needs no further solve */
    double *V = w->mem, *Z = V + (size_t)(m + 1) * n, *z = Z + (size_t)m * n, *r = z + n;
    double *Hm = r + n;                  /* (m+1) x m, column-major */
    double *cs = Hm + (size_t)(m + 1) * m, *sn = cs + m, *g = sn + m, *y = g + m + 1;
    double bnorm = vnorm(b, n);
    int total = 0;
    *iters = 0;
    if (bnorm == 0) {
        memset(x, 0, (size_t)n * sizeof(double));
        return MS_OK;
    }
    for (int cycle = 0;; ++cycle) {
        ms_csr_matvec(A, x, r);
        for (int i = 0; i < n; ++i)
            r[i] = b[i] - r[i];
        if (cycle == 0 && w->dir) { /* the line search along dir (z as scratch) */
            ms_csr_matvec(A, w->dir, z);
            double zz = vdot(z, z, n), alpha = zz > 0 ? vdot(r, z, n) / zz : 0.0;
            if (isfinite(alpha) && alpha != 0)
                for (int i = 0; i < n; ++i) {
                    x[i] += alpha * w->dir[i];
                    r[i] -= alpha * z[i];
                }
        }
        double beta = vnorm(r, n);
        if (beta <= rtol * bnorm) {
            *iters = total;
            return MS_OK;
        }
        if (total >= maxit) {
            *iters = total;
            return MS_WARN_NOT_CONVERGED;
        }
        for (int i = 0; i < n; ++i)
            V[i] = r[i] / beta;
        memset(g, 0, (size_t)(m + 1) * sizeof(double));
        g[0] = beta;
        int k = 0;
        for (; k < m && total < maxit; ++k, ++total) {
            double *vk = V + (size_t)k * n, *vn = V + (size_t)(k + 1) * n;
            double *zk = Z + (size_t)k * n;
            if (M->apply_mul) {
                MS_TRY(M->apply_mul(M->ctx, zk, vn, vk, err));
            } else {
                MS_TRY(M->apply(M->ctx, zk, vk, err));
                ms_csr_matvec(A, zk, vn);
            }
            w->n_solves++;
            double *h = Hm + (size_t)k * (m + 1);
            for (int j = 0; j <= k; ++j) {
                const double *vj = V + (size_t)j * n;
                double d = vdot(vn, vj, n);
                h[j] = d;
                for (int i = 0; i < n; ++i)
                    vn[i] -= d * vj[i];
            }
            h[k + 1] = vnorm(vn, n);
            if (h[k + 1] > 0)
                for (int i = 0; i < n; ++i)
                    vn[i] /= h[k + 1];
            for (int j = 0; j < k; ++j) {
                double t = cs[j] * h[j] + sn[j] * h[j + 1];
                h[j + 1] = -sn[j] * h[j] + cs[j] * h[j + 1];
                h[j] = t;
            }
            double den = hypot(h[k], h[k + 1]);
            cs[k] = den > 0 ? h[k] / den : 1.0;
            sn[k] = den > 0 ? h[k + 1] / den : 0.0;
            h[k] = den;
            h[k + 1] = 0;
            g[k + 1] = -sn[k] * g[k];
            g[k] = cs[k] * g[k];
            if (fabs(g[k + 1]) <= rtol * bnorm) {
                ++k;
                ++total;
                break;
            }
        }
        /* y = Hm^{-1} g (upper triangular k x k), x += P^{-1} V y */
        for (int j = k - 1; j >= 0; --j) {
            double s = g[j];
            for (int l = j + 1; l < k; ++l)
                s -= Hm[(size_t)l * (m + 1) + j] * y[l];
            y[j] = s / Hm[(size_t)j * (m + 1) + j];
        }
        for (int j = 0; j < k; ++j) {
            const double *zj = Z + (size_t)j * n;
            for (int i = 0; i < n; ++i)
                x[i] += y[j] * zj[i];
        }
    }
}
