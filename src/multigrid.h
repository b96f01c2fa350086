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
#define MS_MG_NO_PAIR 255

typedef struct ms_mg_level {
    int n;           /* vertices of this level (2 n unknowns) */
    ms_csr A;        /* the level operator (unused on level 0: the caller's A) */
    int *dpos;       /* [n] block index of the diagonal block in row k */
    double *dinv;    /* [n][4] inverse of the diagonal 2x2 block, row-major */
    int *cp;         /* [n][2] parents on the next coarser level (-1: none; MS_MG_SELF
                        second: the vertex is one of the coarser level's itself) */
    unsigned char *rap; /* [blocks][2][2] block index in the coarse row of each parent
                           pair (MS_MG_NO_PAIR: none); a coarse row has at most 255
                           blocks (checked), about 20 on these meshes */
    double *x, *b, *r; /* [2 n] work (the cycle's scratch: ms_mg_lend) */
} ms_mg_level;

/* The interpolation weight of vertex k's parent p (0 or 1): 1 for a vertex
 * of the coarser level, 1/2 for each parent of an edge midpoint (either may
 * lie outside the coarse support, cp < 0); exact, so not stored */
enum { MS_MG_SELF = -2 };
static inline double ms_mg_weight(const ms_mg_level *L, int k, int p)
{
    return p == 0 && L->cp[2 * k + 1] == MS_MG_SELF ? 1.0 : 0.5;
}

/* A compact copy of the level-0 operator for the sweeps: per vertex row the
 * off-diagonal blocks, one column index each and three numbers (phi, phi),
 * (phi, mu), (mu, phi), the (mu, mu) entry being zero off the diagonal (it
 * is in the cells' matrices: mu enters its own row through the lumped mass
 * only); split[k] is the first block right of the diagonal.  About 200
 * instead of 336 bytes per vertex for a sweep to read.  Built from the CSR
 * before a solve (ms_mg_compact_build) into a buffer that one thread
 * reuses for all its cells, so it costs no memory per cell. */
typedef struct ms_mg_compact {
    int n, cap_n, cap_b;
    int *ptr;    /* [n + 1] */
    int *split;  /* [n] */
    int *col;    /* [blocks] */
    double *val; /* [blocks][3] */
} ms_mg_compact;

typedef struct ms_mg {
    const ms_mg_compact *l0; /* if not NULL, the sweeps of level 0 read this copy of the
                                operator (set by the caller around its solves) */
    int nlev;        /* levels in use, 0 before setup */
    ms_mg_level lev[MS_MG_MAX_LEVELS];
    ms_lu lu;        /* factorisation of the coarsest operator */
    int pre, post;   /* Gauss-Seidel sweeps before and after the coarse correction */
    int cycle;       /* 1: V-cycle, 2: W-cycle */
    long n_cycles;   /* V-cycles applied so far */
    double *own;     /* the cycle's scratch where none is lent (allocated at first use) */
    int lent;        /* 1 between ms_mg_lend and ms_mg_return */
} ms_mg;

/* The cycle's scratch (every level's x, b, r and level 0's smoother
 * blocks: about 96 bytes per level-0 vertex) lent by the caller for a
 * hierarchy's numeric phase and cycles, so that a thread solving many
 * cells one after the other keeps one instead of one per cell.  Lend it
 * before ms_mg_numeric / ms_mg_numeric_fine and keep it lent through the
 * cycles that follow (level 0's smoother blocks are computed into it);
 * ms_mg_return hands it back.  A hierarchy never lent one allocates its
 * own at its first use. */
typedef struct ms_mg_scratch {
    double *buf;
    size_t cap; /* doubles */
} ms_mg_scratch;
int ms_mg_lend(ms_mg *mg, ms_mg_scratch *s, ms_err *err);
void ms_mg_return(ms_mg *mg);
void ms_mg_scratch_free(ms_mg_scratch *s);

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
/* Only the finest level's smoother blocks for the current values of A; the
 * coarse operators and the coarsest factorisation stay those of the last
 * ms_mg_numeric (a preconditioner of an earlier A's coarse levels).  A
 * one-level hierarchy is refreshed whole. */
int ms_mg_numeric_fine(ms_mg *mg, const ms_csr *A, ms_err *err);
/* z = one V-cycle applied to v (zero initial guess). */
int ms_mg_apply(ms_mg *mg, const ms_csr *A, double *z, const double *v, ms_err *err);
/* The same, and Az = A z, for less than the cost of a separate product
 * (the last backward sweep yields it: multigrid.c).  A is level 0's matrix. */
int ms_mg_apply_mul(ms_mg *mg, const ms_csr *A, double *z, double *Az, const double *v,
                    ms_err *err);
void ms_mg_free(ms_mg *mg);

/* Build q from A, the level-0 operator of mg (after ms_mg_setup), reusing q's
 * arrays.  Returns MS_OK, 1 if A has a nonzero (mu, mu) entry off the
 * diagonal (no copy possible: leave mg->l0 NULL), or MS_ERR_NOMEM.  The
 * cycle gives the same result with the copy as with A (to the sign of a
 * zero: test_multigrid). */
int ms_mg_compact_build(ms_mg_compact *q, const ms_mg *mg, const ms_csr *A, ms_err *err);
void ms_mg_compact_free(ms_mg_compact *q);

#endif
