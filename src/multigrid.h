/*
 * Geometric multigrid for the cells' 2x2-block systems (multigrid.c).
 *
 * A cell's unknowns (phi_k, mu_k) live on a support of the fine mesh, which
 * is a dyadic refinement of the macro mesh (finemesh.h).  The coarser
 * levels are the same support seen on the coarser refinement levels, the
 * prolongation the P1 interpolation of the refinement, and the coarse
 * operators the Galerkin products P^T A P.  One application is a V-cycle
 * with point-block (2x2) Gauss-Seidel smoothing and an LU solve on the
 * coarsest level: a preconditioner for ms_gmres_prec.
 *
 * Life cycle: ms_mg_setup when the support (the pattern of A) changes;
 * ms_mg_numeric whenever the values of A changed; ms_mg_apply inside the
 * Krylov iteration; ms_mg_free.  Everything runs in the calling thread,
 * so cells can use their own hierarchies in parallel.
 */
#ifndef MS_MULTIGRID_H
#define MS_MULTIGRID_H

#include "finemesh.h"
#include "sparse.h"

#define MS_MG_MAX_LEVELS 8

typedef struct ms_mg_level {
    int n;           /* vertices of this level (2 n unknowns) */
    ms_csr A;        /* the level operator (unused on level 0: the caller's A) */
    int *dpos;       /* [n] block index of the diagonal block in row k */
    double *dinv;    /* [n][4] inverse of the diagonal 2x2 block, row-major */
    int *cp;         /* [n][2] parents on the next coarser level (-1: none) */
    double *cw;      /* [n][2] their interpolation weights */
    int *rap;        /* [blocks][2][2] block index in the coarse row of each parent pair */
    double *x, *b, *r; /* [2 n] work */
} ms_mg_level;

typedef struct ms_mg {
    int nlev;        /* levels in use, 0 before setup */
    ms_mg_level lev[MS_MG_MAX_LEVELS];
    ms_lu lu;        /* factorisation of the coarsest operator */
    int pre, post;   /* Gauss-Seidel sweeps before and after the coarse correction */
    int cycle;       /* 1: V-cycle, 2: W-cycle */
    long n_cycles;   /* V-cycles applied so far */
} ms_mg;

/* Build the hierarchy for a support: vid[n] ascending fine-vertex ids, A the
 * 2n x 2n pattern with full 2x2 blocks (rows 2k and 2k+1 sharing one
 * sorted column list).  Coarsens while the level has more than min_coarse
 * vertices, the fine mesh has coarser levels and the hierarchy has fewer
 * than max_levels levels (cells.c limits it to levels that still resolve
 * the diffuse interface). */
int ms_mg_setup(ms_mg *mg, const ms_finemesh *fm, const int *vid, int n, const ms_csr *A,
                int min_coarse, int max_levels, ms_err *err);
/* Coarse operators, smoother blocks and the coarsest factorisation for the
 * current values of A. */
int ms_mg_numeric(ms_mg *mg, const ms_csr *A, ms_err *err);
/* z = one V-cycle applied to v (zero initial guess). */
int ms_mg_apply(ms_mg *mg, const ms_csr *A, double *z, const double *v, ms_err *err);
/* The same, and Az = A z, for less than the cost of a separate product
 * (the last backward sweep yields it: multigrid.c).  A is level 0's matrix. */
int ms_mg_apply_mul(ms_mg *mg, const ms_csr *A, double *z, double *Az, const double *v,
                    ms_err *err);
void ms_mg_free(ms_mg *mg);

#endif
