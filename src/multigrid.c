/*
 * Geometric multigrid on a cell support (see multigrid.h).
 *
 * Levels.  Level 0 is the support: vertices vid[k] of the fine mesh, which
 * is refinement level L = fm->levels of the macro mesh.  Level l + 1 is
 * built from level l (refinement level G = L - l): a vertex v of level l
 * that already exists on refinement level G - 1 (v < nv_level[G-1]) has
 * itself as its only parent (weight 1); a vertex created on level G is the
 * midpoint of the level-(G-1) edge (a, b) and has the parents a, b with
 * weights 1/2.  The coarse vertex set is the union of all parents, so it
 * covers the support and reaches one coarse ring beyond its rim.  The
 * prolongation P (fine value = sum of weight x parent value, the same for
 * phi and mu) is the P1 interpolation of the nested spaces, because fine
 * vertices lie in the planes of their macro triangles.
 *
 * Operators.  A_{l+1} = P^T A_l P (Galerkin), computed block by block: the
 * fine 2x2 block (i, j) adds w_I(i) w_J(j) times itself to the coarse
 * block (I, J) for every parent I of i and J of j.  For the Laplacian
 * part this reproduces the coarse-mesh stiffness exactly; the lumped
 * masses become consistent-like coarse masses.  Row sums are preserved
 * (P reproduces constants), so the conservation structure of the cell
 * equation survives on every level.
 *
 * Cycle.  V-cycle, zero initial guess: `pre` forward point-block
 * Gauss-Seidel sweeps (each vertex's 2x2 block solved exactly for
 * (phi_k, mu_k) with the neighbours' latest values), residual, restriction
 * P^T r, the coarse correction (recursively; UMFPACK on the coarsest
 * level), prolongation, `post` backward sweeps.  The forward/backward pair
 * makes the cycle a fixed linear operator, which flexible GMRES needs only
 * to be nonsingular.  Two fusions save fine-level products: the first sweep
 * from zero needs only the blocks left of the diagonal and the blocks right
 * of it then give the residual (block_gs_zero_residual); the last backward
 * sweep yields A z as b plus the left blocks applied to its change
 * (block_gs_backward_mul, for GMRES through ms_mg_apply_mul).  With
 * mg->l0 set, these two fused sweeps of level 0 read a compact copy of the
 * operator instead (ms_mg_compact: one column index and three numbers per
 * off-diagonal block, since the (mu, mu) coupling of the cell matrices is
 * diagonal), summing the same products in the same order, so the cycle is
 * the same to the sign of a zero.  cycle = 2 visits the coarse levels twice (W-cycle):
 * on the res-7 proxy of docs/performance.md it cut the GMRES iterations
 * from 10.3 to 6.9 per cell and step but cost 23 % more time, as did two
 * sweeps each way (8.3 iterations, 22 % more); the defaults are one sweep
 * and the V-cycle.  Point-block relaxation of the coupled (phi, mu)
 * system is the classical smoother for Cahn-Hilliard multigrid (Kim, Kang
 * and Lowengrub, J. Comput. Phys. 193, 2004).
 */
#include "multigrid.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "status.h"

/* level l's arrays (the cycle's scratch is not the level's: point_scratch) */
static void level_free(ms_mg_level *L, int l)
{
    ms_csr_free(&L->A);
    free(L->dpos);
    if (l > 0)
        free(L->dinv);
    free(L->cp);
    free(L->rap);
    memset(L, 0, sizeof *L);
}

void ms_mg_free(ms_mg *mg)
{
    if (!mg)
        return;
    for (int l = 0; l < MS_MG_MAX_LEVELS; ++l)
        level_free(&mg->lev[l], l);
    ms_lu_free(&mg->lu);
    free(mg->own);
    memset(mg, 0, sizeof *mg);
}

/* The cycle's scratch: x, b, r of every level and level 0's smoother
 * blocks (dinv, recomputed by every numeric phase), in one buffer: the
 * hierarchy's own, or one lent by the caller for its solves
 * (ms_mg_lend). */
static size_t scratch_doubles(const ms_mg *mg)
{
    size_t n = 4 * (size_t)mg->lev[0].n;
    for (int l = 0; l < mg->nlev; ++l)
        n += 6 * (size_t)mg->lev[l].n;
    return n ? n : 1;
}

static void point_scratch(ms_mg *mg, double *buf)
{
    for (int l = 0; l < mg->nlev; ++l) {
        ms_mg_level *L = &mg->lev[l];
        const size_t n2 = 2 * (size_t)L->n;
        L->x = buf ? buf : NULL;
        L->b = buf ? buf + n2 : NULL;
        L->r = buf ? buf + 2 * n2 : NULL;
        if (buf)
            buf += 3 * n2;
    }
    mg->lev[0].dinv = buf;
}

/* the scratch before a numeric phase or a cycle: lent, or the own one */
static int have_scratch(ms_mg *mg, ms_err *err)
{
    if (mg->lent || mg->own)
        return MS_OK;
    if (!(mg->own = malloc(scratch_doubles(mg) * sizeof(double))))
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for a multigrid hierarchy");
    point_scratch(mg, mg->own);
    return MS_OK;
}

int ms_mg_lend(ms_mg *mg, ms_mg_scratch *s, ms_err *err)
{
    const size_t need = scratch_doubles(mg);
    if (need > s->cap) {
        double *b = realloc(s->buf, need * sizeof(double));
        if (!b)
            return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the multigrid scratch");
        s->buf = b;
        s->cap = need;
    }
    point_scratch(mg, s->buf);
    mg->lent = 1;
    return MS_OK;
}

void ms_mg_return(ms_mg *mg)
{
    if (!mg->lent)
        return;
    point_scratch(mg, mg->own);
    mg->lent = 0;
}

void ms_mg_scratch_free(ms_mg_scratch *s)
{
    free(s->buf);
    s->buf = NULL;
    s->cap = 0;
}

/* index of key in sorted a[0..n-1], or -1 */
static int find_int(const int *a, int n, int key)
{
    int lo = 0, hi = n - 1;
    while (lo <= hi) {
        int mid = (lo + hi) / 2;
        if (a[mid] < key)
            lo = mid + 1;
        else if (a[mid] > key)
            hi = mid - 1;
        else
            return mid;
    }
    return -1;
}

/* blocks in vertex row k of a 2x2-block CSR */
static inline int nblk(const ms_csr *A, int k)
{
    return (A->ptr[2 * k + 1] - A->ptr[2 * k]) / 2;
}

/* check the layout the cycle relies on: full 2x2 blocks, rows 2k and
 * 2k+1 with one column list, a diagonal block in every row */
static int check_blocks(const ms_csr *A, int n, int *dpos)
{
    if (A->n != 2 * n)
        return 0;
    for (int k = 0; k < n; ++k) {
        int p0 = A->ptr[2 * k], p1 = A->ptr[2 * k + 1], p2 = A->ptr[2 * k + 2];
        if ((p1 - p0) != (p2 - p1) || (p1 - p0) % 2)
            return 0;
        dpos[k] = -1;
        for (int b = 0; b < (p1 - p0) / 2; ++b) {
            int c0 = A->col[p0 + 2 * b];
            if (c0 % 2 || A->col[p0 + 2 * b + 1] != c0 + 1 || A->col[p1 + 2 * b] != c0 ||
                A->col[p1 + 2 * b + 1] != c0 + 1)
                return 0;
            if (c0 / 2 == k)
                dpos[k] = b;
        }
        if (dpos[k] < 0)
            return 0;
    }
    return 1;
}

/* a coarse level's smoother blocks, kept from its numeric phase (level 0's
 * and the cycle's scratch: point_scratch) */
static int alloc_work(ms_mg_level *L)
{
    L->dinv = malloc(4 * (size_t)(L->n ? L->n : 1) * sizeof(double));
    return L->dinv != NULL;
}

int ms_mg_setup(ms_mg *mg, const ms_finemesh *fm, const int *vid, int n, const ms_csr *A,
                int min_coarse, int max_levels, ms_err *err)
{
    ms_mg_free(mg);
    mg->pre = mg->post = 1;
    mg->cycle = 1;
    int *gid = malloc((size_t)(n ? n : 1) * sizeof(int)); /* level vertex -> fine-mesh id */
    if (!gid)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for a multigrid hierarchy");
    memcpy(gid, vid, (size_t)n * sizeof(int));
    ms_mg_level *L0 = &mg->lev[0];
    L0->n = n;
    L0->dpos = malloc((size_t)(n ? n : 1) * sizeof(int));
    if (!L0->dpos) {
        free(gid);
        ms_mg_free(mg);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for a multigrid hierarchy");
    }
    if (!check_blocks(A, n, L0->dpos)) {
        free(gid);
        ms_mg_free(mg);
        return ms_err_set(err, MS_ERR_INTERNAL, "multigrid: matrix without the 2x2 block layout");
    }
    mg->nlev = 1;
    int G = fm->levels;
    const ms_csr *Af = A;
    if (max_levels > MS_MG_MAX_LEVELS)
        max_levels = MS_MG_MAX_LEVELS;
    while (G > 0 && mg->nlev < max_levels && mg->lev[mg->nlev - 1].n > min_coarse) {
        ms_mg_level *F = &mg->lev[mg->nlev - 1], *C = &mg->lev[mg->nlev];
        int nf = F->n, nv_coarse = fm->nv_level[G - 1];
        F->cp = malloc((size_t)nf * 2 * sizeof(int));
        int *cg = malloc((size_t)nf * 2 * sizeof(int));
        if (!F->cp || !cg) {
            free(cg);
            goto nomem;
        }
        int m = 0;
        for (int k = 0; k < nf; ++k) {
            int v = gid[k];
            if (v < nv_coarse) {
                cg[m++] = v;
            } else {
                cg[m++] = fm->edge_par[2 * v];
                cg[m++] = fm->edge_par[2 * v + 1];
            }
        }
        ms_sort_ints(cg, m);
        int nc = 0;
        for (int q = 0; q < m; ++q)
            if (q == 0 || cg[q] != cg[nc - 1])
                cg[nc++] = cg[q];
        for (int k = 0; k < nf; ++k) {
            int v = gid[k];
            if (v < nv_coarse) {
                F->cp[2 * k] = find_int(cg, nc, v);
                F->cp[2 * k + 1] = MS_MG_SELF; /* weight 1 on itself (ms_mg_weight) */
            } else {
                F->cp[2 * k] = find_int(cg, nc, fm->edge_par[2 * v]);
                F->cp[2 * k + 1] = find_int(cg, nc, fm->edge_par[2 * v + 1]);
            }
        }
        /* coarse block pattern: (I, J) for every parent I of i, J of j over
         * the fine blocks (i, j).  Row I is built from the fine vertices of
         * which I is a parent (its children, listed by a counting sort of
         * cp): the parents J of their blocks' columns, made unique with a
         * marker array and sorted (rows hold ~7-20 blocks); a second pass
         * over the same blocks stores each pair's block index within row I,
         * read from a map J -> index: the rap slots of ms_mg_numeric, one
         * byte each (four ints had been 16 % of a cell's solver memory).
         * Every write goes to a child's own blocks or to row I, so the
         * pattern costs O(fine blocks) with no scatter through temporaries
         * of the size of all pairs (that scatter had been 38 % of the
         * set-up's samples, docs/performance.md, session 24). */
        long nbf = Af->ptr[2 * nf] / 4;
        int *cstart = calloc((size_t)nc + 2, sizeof(int)); /* children of I at */
        int *child = malloc((size_t)(nf ? nf : 1) * 2 * sizeof(int)); /* 2 i + p */
        int *mark = malloc((size_t)(nc ? nc : 1) * sizeof(int));
        int *pos = malloc((size_t)(nc ? nc : 1) * sizeof(int)); /* J -> index in row I */
        int *ucol = malloc((size_t)(nbf ? nbf : 1) * 4 * sizeof(int)); /* unique J per row */
        int *blkcount = malloc((size_t)(nc ? nc : 1) * sizeof(int));
        int *ptr = malloc(((size_t)2 * nc + 1) * sizeof(int));
        F->rap = malloc((size_t)(nbf ? nbf : 1) * 4);
        if (!cstart || !child || !mark || !pos || !ucol || !blkcount || !ptr || !F->rap) {
            free(cstart);
            free(child);
            free(mark);
            free(pos);
            free(ucol);
            free(blkcount);
            free(ptr);
            free(cg);
            goto nomem;
        }
        memset(F->rap, MS_MG_NO_PAIR, (size_t)nbf * 4);
        for (int q = 0; q < 2 * nf; ++q)
            if (F->cp[q] >= 0)
                cstart[F->cp[q] + 2]++;
        for (int I = 0; I < nc; ++I)
            cstart[I + 2] += cstart[I + 1];
        for (int q = 0; q < 2 * nf; ++q)
            if (F->cp[q] >= 0)
                child[cstart[F->cp[q] + 1]++] = q;
        /* now the children of I are child[cstart[I] .. cstart[I + 1]) */
        for (int J = 0; J < nc; ++J)
            mark[J] = -1;
        int ntot = 0, wide = 0;
        for (int I = 0; I < nc && !wide; ++I) {
            int nu = 0;
            int *row = ucol + ntot;
            for (int e = cstart[I]; e < cstart[I + 1]; ++e) {
                const int i = child[e] / 2, r0 = Af->ptr[2 * i];
                for (int b = 0; b < nblk(Af, i); ++b) {
                    const int j = Af->col[r0 + 2 * b] / 2;
                    for (int r = 0; r < 2; ++r) {
                        const int J = F->cp[2 * j + r];
                        if (J < 0 || mark[J] == I)
                            continue;
                        mark[J] = I;
                        int q = nu++; /* insertion into the sorted row */
                        while (q > 0 && row[q - 1] > J) {
                            row[q] = row[q - 1];
                            --q;
                        }
                        row[q] = J;
                    }
                }
            }
            wide |= nu >= MS_MG_NO_PAIR;
            for (int q = 0; q < nu; ++q)
                pos[row[q]] = q;
            for (int e = cstart[I]; e < cstart[I + 1] && !wide; ++e) {
                const int i = child[e] / 2, p = child[e] % 2, r0 = Af->ptr[2 * i];
                for (int b = 0; b < nblk(Af, i); ++b) {
                    const int j = Af->col[r0 + 2 * b] / 2;
                    unsigned char *slot = F->rap + 4 * ((long)r0 / 4 + b);
                    for (int r = 0; r < 2; ++r) {
                        const int J = F->cp[2 * j + r];
                        if (J >= 0)
                            slot[2 * p + r] = (unsigned char)pos[J];
                    }
                }
            }
            blkcount[I] = nu;
            ntot += nu;
        }
        free(cstart);
        free(child);
        free(mark);
        free(pos);
        if (wide) {
            free(ucol);
            free(blkcount);
            free(ptr);
            free(cg);
            free(gid);
            ms_mg_free(mg);
            return ms_err_set(err, MS_ERR_INTERNAL,
                              "multigrid: a coarse row with %d or more blocks", MS_MG_NO_PAIR);
        }
        int *col = malloc((size_t)(ntot ? ntot : 1) * 4 * sizeof(int));
        if (!col) {
            free(ucol);
            free(blkcount);
            free(ptr);
            free(cg);
            goto nomem;
        }
        ptr[0] = 0;
        for (int I = 0, u0 = 0; I < nc; u0 += blkcount[I], ++I) {
            for (int s = 0; s < 2; ++s) {
                int rrow = 2 * I + s, q = ptr[rrow];
                for (int e = u0; e < u0 + blkcount[I]; ++e) {
                    col[q++] = 2 * ucol[e];
                    col[q++] = 2 * ucol[e] + 1;
                }
                ptr[rrow + 1] = q;
            }
        }
        free(ucol);
        free(blkcount);
        C->n = nc;
        int rc = ms_csr_init(&C->A, 2 * nc, ptr, col, err);
        free(ptr);
        free(col);
        C->dpos = malloc((size_t)(nc ? nc : 1) * sizeof(int));
        if (rc < 0 || !C->dpos || !alloc_work(C)) {
            free(cg);
            free(gid);
            ms_mg_free(mg);
            return rc < 0 ? rc : ms_err_set(err, MS_ERR_NOMEM, "out of memory for a multigrid hierarchy");
        }
        if (!check_blocks(&C->A, nc, C->dpos)) {
            free(cg);
            free(gid);
            ms_mg_free(mg);
            return ms_err_set(err, MS_ERR_INTERNAL, "multigrid: coarse operator without diagonal block");
        }
        free(gid);
        gid = cg;
        mg->nlev++;
        G--;
        Af = &C->A;
    }
    free(gid);
    return MS_OK;
nomem:
    free(gid);
    ms_mg_free(mg);
    return ms_err_set(err, MS_ERR_NOMEM, "out of memory for a multigrid hierarchy");
}

/* inverses of the diagonal blocks; 0 if one is singular */
static int diag_inverses(ms_mg_level *L, const ms_csr *A)
{
    for (int k = 0; k < L->n; ++k) {
        int p0 = A->ptr[2 * k] + 2 * L->dpos[k], p1 = A->ptr[2 * k + 1] + 2 * L->dpos[k];
        double a = A->val[p0], b = A->val[p0 + 1], c = A->val[p1], d = A->val[p1 + 1];
        double det = a * d - b * c;
        if (!(det != 0) || !isfinite(det))
            return 0;
        double *q = L->dinv + 4 * k;
        q[0] = d / det;
        q[1] = -b / det;
        q[2] = -c / det;
        q[3] = a / det;
    }
    return 1;
}

int ms_mg_numeric(ms_mg *mg, const ms_csr *A, ms_err *err)
{
    if (mg->nlev < 1)
        return ms_err_set(err, MS_ERR_INTERNAL, "multigrid used before its setup");
    MS_TRY(have_scratch(mg, err));
    const ms_csr *Af = A;
    for (int l = 0; l < mg->nlev; ++l) {
        ms_mg_level *F = &mg->lev[l];
        if (!diag_inverses(F, Af))
            return ms_err_set(err, MS_ERR_SOLVE, "multigrid: singular 2x2 diagonal block on level %d", l);
        if (l == mg->nlev - 1)
            break;
        ms_csr *Ac = &mg->lev[l + 1].A;
        ms_csr_zero(Ac);
        for (int i = 0; i < F->n; ++i) {
            int r0 = Af->ptr[2 * i], r1 = Af->ptr[2 * i + 1];
            for (int b = 0; b < (r1 - r0) / 2; ++b) {
                int j = Af->col[r0 + 2 * b] / 2;
                double a00 = Af->val[r0 + 2 * b], a01 = Af->val[r0 + 2 * b + 1];
                double a10 = Af->val[r1 + 2 * b], a11 = Af->val[r1 + 2 * b + 1];
                const unsigned char *slot = F->rap + 4 * ((long)r0 / 4 + b);
                for (int p = 0; p < 2; ++p) {
                    int I = F->cp[2 * i + p];
                    if (I < 0)
                        continue;
                    for (int r = 0; r < 2; ++r) {
                        int pos = slot[2 * p + r];
                        if (pos == MS_MG_NO_PAIR)
                            continue;
                        double w = ms_mg_weight(F, i, p) * ms_mg_weight(F, j, r);
                        double *c0 = Ac->val + Ac->ptr[2 * I] + 2 * pos;
                        double *c1 = Ac->val + Ac->ptr[2 * I + 1] + 2 * pos;
                        c0[0] += w * a00;
                        c0[1] += w * a01;
                        c1[0] += w * a10;
                        c1[1] += w * a11;
                    }
                }
            }
        }
        Af = Ac;
    }
    if (mg->nlev > 1) {
        mg->lu.use_amd = 1; /* reentrant: cells set up their hierarchies in parallel */
        return ms_lu_factor(&mg->lu, &mg->lev[mg->nlev - 1].A, err);
    }
    return ms_lu_factor(&mg->lu, A, err); /* one level: a plain LU */
}

int ms_mg_numeric_fine(ms_mg *mg, const ms_csr *A, ms_err *err)
{
    if (mg->nlev < 1)
        return ms_err_set(err, MS_ERR_INTERNAL, "multigrid used before its setup");
    if (mg->nlev == 1) /* the plain LU is the whole solver: it must be A's */
        return ms_mg_numeric(mg, A, err);
    MS_TRY(have_scratch(mg, err));
    if (!diag_inverses(&mg->lev[0], A))
        return ms_err_set(err, MS_ERR_SOLVE, "multigrid: singular 2x2 diagonal block on level 0");
    return MS_OK;
}

/* (s0, s1) -= sg * (block q of vertex row k) x_q for the blocks q0 <= q < q1
 * other than skip (-1: none); r0, r1 are the starts of the rows 2k and
 * 2k + 1.  sg is 1 or -1 (then it adds, exactly as s += ... would).  The
 * row is read through restrict pointers (the compiler may keep them in
 * registers across the stores to x of the sweeps), the skipped diagonal
 * splits the range instead of a test per block, and the block products
 * alternate between two partial sums per row, so four independent chains
 * of adds overlap. */
static inline void row_range_add(const int *restrict col, const double *restrict v0,
                                 const double *restrict v1, int q0, int q1,
                                 const double *restrict x, double *s0, double *s1)
{
    double a0 = 0, a1 = 0, b0 = 0, b1 = 0;
    int q = q0;
    for (; q + 1 < q1; q += 2) {
        int c = col[2 * q], d = col[2 * q + 2];
        double x0 = x[c], x1 = x[c + 1], y0 = x[d], y1 = x[d + 1];
        a0 += v0[2 * q] * x0 + v0[2 * q + 1] * x1;
        a1 += v1[2 * q] * x0 + v1[2 * q + 1] * x1;
        b0 += v0[2 * q + 2] * y0 + v0[2 * q + 3] * y1;
        b1 += v1[2 * q + 2] * y0 + v1[2 * q + 3] * y1;
    }
    if (q < q1) {
        int c = col[2 * q];
        double x0 = x[c], x1 = x[c + 1];
        a0 += v0[2 * q] * x0 + v0[2 * q + 1] * x1;
        a1 += v1[2 * q] * x0 + v1[2 * q + 1] * x1;
    }
    *s0 += a0 + b0;
    *s1 += a1 + b1;
}

static inline void row_blocks_sub(const ms_csr *A, int r0, int r1, int q0, int q1, int skip,
                                  double sg, const double *x, double *s0, double *s1)
{
    const int *col = A->col + r0;
    const double *v0 = A->val + r0, *v1 = A->val + r1;
    double t0 = 0, t1 = 0;
    if (skip >= q0 && skip < q1) {
        row_range_add(col, v0, v1, q0, skip, x, &t0, &t1);
        row_range_add(col, v0, v1, skip + 1, q1, x, &t0, &t1);
    } else {
        row_range_add(col, v0, v1, q0, q1, x, &t0, &t1);
    }
    *s0 -= sg * t0;
    *s1 -= sg * t1;
}

/* one point-block Gauss-Seidel sweep, forward (dir > 0) or backward */
static void block_gs(const ms_mg_level *L, const ms_csr *A, double *x, const double *b, int dir)
{
    int n = L->n;
    for (int s = 0; s < n; ++s) {
        int k = dir > 0 ? s : n - 1 - s;
        int r0 = A->ptr[2 * k], r1 = A->ptr[2 * k + 1], nb = (r1 - r0) / 2, dk = L->dpos[k];
        double s0 = b[2 * k], s1 = b[2 * k + 1];
        row_blocks_sub(A, r0, r1, 0, nb, dk, 1.0, x, &s0, &s1);
        const double *d = L->dinv + 4 * k;
        x[2 * k] = d[0] * s0 + d[1] * s1;
        x[2 * k + 1] = d[2] * s0 + d[3] * s1;
    }
}

/* The first forward sweep from x = 0 and the residual after it, for the
 * cost of one matrix-vector product instead of two.  Row k of the sweep
 * sees x_j = 0 for every j > k, so it needs only the blocks left of the
 * diagonal: x_k = D_k^-1 (b_k - sum_{j<k} A_kj x_j).  Then D_k x_k plus
 * that sum is b_k (to rounding), and the residual b - A x is what the
 * blocks right of the diagonal contribute: r_k = -sum_{j>k} A_kj x_j.
 * Columns within a row are ascending, so the diagonal block dpos[k]
 * splits them. */
static void block_gs_zero_residual(const ms_mg_level *L, const ms_csr *A, double *x,
                                   const double *b, double *r)
{
    int n = L->n;
    for (int k = 0; k < n; ++k) {
        int r0 = A->ptr[2 * k], r1 = A->ptr[2 * k + 1], dk = L->dpos[k];
        double s0 = b[2 * k], s1 = b[2 * k + 1];
        row_blocks_sub(A, r0, r1, 0, dk, -1, 1.0, x, &s0, &s1);
        const double *d = L->dinv + 4 * k;
        x[2 * k] = d[0] * s0 + d[1] * s1;
        x[2 * k + 1] = d[2] * s0 + d[3] * s1;
    }
    for (int k = 0; k < n; ++k) {
        int r0 = A->ptr[2 * k], r1 = A->ptr[2 * k + 1], nb = (r1 - r0) / 2, dk = L->dpos[k];
        double s0 = 0, s1 = 0;
        row_blocks_sub(A, r0, r1, dk + 1, nb, -1, 1.0, x, &s0, &s1);
        r[2 * k] = s0;
        r[2 * k + 1] = s1;
    }
}

/* vertex k of a backward sweep: x_k = D_k^-1 s, and its change in d */
static inline void backward_update(const double *di, double s0, double s1, double *xk, double *dk)
{
    double n0 = di[0] * s0 + di[1] * s1, n1 = di[2] * s0 + di[3] * s1;
    dk[0] = n0 - xk[0];
    dk[1] = n1 - xk[1];
    xk[0] = n0;
    xk[1] = n1;
}

/* The last backward sweep and the product A x after it, for the cost of
 * one and a half matrix-vector products instead of two.  Row k of the
 * backward sweep uses the new x_j for j > k and the old ones for j < k:
 * D_k x_k = b_k - sum_{j<k} A_kj x_j^old - sum_{j>k} A_kj x_j, so
 * (A x)_k = b_k + sum_{j<k} A_kj (x_j - x_j^old), the blocks left of the
 * diagonal applied to the change d (kept in the level's r). */
static void block_gs_backward_mul(const ms_mg_level *L, const ms_csr *A, double *x,
                                  const double *b, double *Ax)
{
    int n = L->n;
    double *d = L->r;
    for (int k = n - 1; k >= 0; --k) {
        int r0 = A->ptr[2 * k], r1 = A->ptr[2 * k + 1], nb = (r1 - r0) / 2, dk = L->dpos[k];
        double s0 = b[2 * k], s1 = b[2 * k + 1];
        row_blocks_sub(A, r0, r1, 0, nb, dk, 1.0, x, &s0, &s1);
        backward_update(L->dinv + 4 * k, s0, s1, x + 2 * k, d + 2 * k);
    }
    for (int k = 0; k < n; ++k) {
        int r0 = A->ptr[2 * k], r1 = A->ptr[2 * k + 1], dk = L->dpos[k];
        double s0 = b[2 * k], s1 = b[2 * k + 1];
        row_blocks_sub(A, r0, r1, 0, dk, -1, -1.0, d, &s0, &s1); /* adds */
        Ax[2 * k] = s0;
        Ax[2 * k + 1] = s1;
    }
}

/* --- level 0 from the compact copy (ms_mg_compact): the same sums in the
 * same order as row_range_add over the blocks left and right of the
 * diagonal, with the (mu, mu) products, zero, left out --- */

void ms_mg_compact_free(ms_mg_compact *q)
{
    if (!q)
        return;
    free(q->ptr);
    free(q->split);
    free(q->col);
    free(q->val);
    memset(q, 0, sizeof *q);
}

int ms_mg_compact_build(ms_mg_compact *q, const ms_mg *mg, const ms_csr *A, ms_err *err)
{
    const ms_mg_level *L = &mg->lev[0];
    const int n = L->n;
    if (mg->nlev < 1 || A->n != 2 * n)
        return ms_err_set(err, MS_ERR_INTERNAL, "multigrid: compact copy before the setup");
    const int nb = A->ptr[2 * n] / 4 - n; /* off-diagonal blocks */
    if (n + 1 > q->cap_n) {
        int *p = realloc(q->ptr, ((size_t)n + 1) * sizeof(int));
        int *sp = p ? realloc(q->split, ((size_t)n + 1) * sizeof(int)) : NULL;
        if (p)
            q->ptr = p;
        if (!p || !sp)
            return ms_err_set(err, MS_ERR_NOMEM, "out of memory for a compact cell matrix");
        q->split = sp;
        q->cap_n = n + 1;
    }
    if (nb > q->cap_b) {
        int *c = realloc(q->col, ((size_t)nb + 1) * sizeof(int));
        double *v = c ? realloc(q->val, ((size_t)nb + 1) * 3 * sizeof(double)) : NULL;
        if (c)
            q->col = c;
        if (!c || !v)
            return ms_err_set(err, MS_ERR_NOMEM, "out of memory for a compact cell matrix");
        q->val = v;
        q->cap_b = nb;
    }
    q->n = n;
    int m = 0;
    for (int k = 0; k < n; ++k) {
        int r0 = A->ptr[2 * k], r1 = A->ptr[2 * k + 1], nbk = (r1 - r0) / 2, dk = L->dpos[k];
        q->ptr[k] = m;
        for (int b = 0; b < nbk; ++b) {
            if (b == dk) {
                q->split[k] = m;
                continue;
            }
            if (A->val[r1 + 2 * b + 1] != 0)
                return 1; /* a (mu, mu) coupling off the diagonal */
            q->col[m] = A->col[r0 + 2 * b];
            q->val[3 * m] = A->val[r0 + 2 * b];
            q->val[3 * m + 1] = A->val[r0 + 2 * b + 1];
            q->val[3 * m + 2] = A->val[r1 + 2 * b];
            m++;
        }
    }
    q->ptr[n] = m;
    return MS_OK;
}

/* t0, t1 += the blocks q0 <= q < q1 of the copy applied to x (interleaved),
 * pairwise like row_range_add; col holds 2 j (the phi index of vertex j) */
static inline void compact_range_add(const int *restrict col, const double *restrict v, int q0,
                                     int q1, const double *restrict x, double *t0, double *t1)
{
    double a0 = 0, a1 = 0, b0 = 0, b1 = 0;
    int q = q0;
    for (; q + 1 < q1; q += 2) {
        int c = col[q], d = col[q + 1];
        double x0 = x[c], x1 = x[c + 1], y0 = x[d], y1 = x[d + 1];
        a0 += v[3 * q] * x0 + v[3 * q + 1] * x1;
        a1 += v[3 * q + 2] * x0;
        b0 += v[3 * q + 3] * y0 + v[3 * q + 4] * y1;
        b1 += v[3 * q + 5] * y0;
    }
    if (q < q1) {
        int c = col[q];
        double x0 = x[c], x1 = x[c + 1];
        a0 += v[3 * q] * x0 + v[3 * q + 1] * x1;
        a1 += v[3 * q + 2] * x0;
    }
    *t0 += a0 + b0;
    *t1 += a1 + b1;
}

/* block_gs_zero_residual from the copy */
static void compact_gs_zero_residual(const ms_mg_level *L, const ms_mg_compact *Q, double *x,
                                     const double *b, double *r)
{
    int n = L->n;
    for (int k = 0; k < n; ++k) {
        double t0 = 0, t1 = 0;
        compact_range_add(Q->col, Q->val, Q->ptr[k], Q->split[k], x, &t0, &t1);
        double s0 = b[2 * k] - t0, s1 = b[2 * k + 1] - t1;
        const double *d = L->dinv + 4 * k;
        x[2 * k] = d[0] * s0 + d[1] * s1;
        x[2 * k + 1] = d[2] * s0 + d[3] * s1;
    }
    for (int k = 0; k < n; ++k) {
        double t0 = 0, t1 = 0;
        compact_range_add(Q->col, Q->val, Q->split[k], Q->ptr[k + 1], x, &t0, &t1);
        r[2 * k] = 0 - t0;
        r[2 * k + 1] = 0 - t1;
    }
}

/* block_gs_backward_mul from the copy */
static void compact_gs_backward_mul(const ms_mg_level *L, const ms_mg_compact *Q, double *x,
                                    const double *b, double *Ax)
{
    int n = L->n;
    double *d = L->r;
    for (int k = n - 1; k >= 0; --k) {
        double t0 = 0, t1 = 0;
        compact_range_add(Q->col, Q->val, Q->ptr[k], Q->split[k], x, &t0, &t1);
        compact_range_add(Q->col, Q->val, Q->split[k], Q->ptr[k + 1], x, &t0, &t1);
        double s0 = b[2 * k] - t0, s1 = b[2 * k + 1] - t1;
        backward_update(L->dinv + 4 * k, s0, s1, x + 2 * k, d + 2 * k);
    }
    for (int k = 0; k < n; ++k) {
        double t0 = 0, t1 = 0;
        compact_range_add(Q->col, Q->val, Q->ptr[k], Q->split[k], d, &t0, &t1);
        Ax[2 * k] = b[2 * k] + t0;
        Ax[2 * k + 1] = b[2 * k + 1] + t1;
    }
}

/* x = the cycle applied to b on level l; if Ax is not NULL also A x */
static int vcycle(ms_mg *mg, int l, const ms_csr *A, double *x, double *Ax, const double *b,
                  ms_err *err)
{
    ms_mg_level *L = &mg->lev[l];
    int n2 = 2 * L->n;
    if (l == mg->nlev - 1 || l + 1 >= MS_MG_MAX_LEVELS) {
        MS_TRY(ms_lu_solve(&mg->lu, A, x, b, err));
        if (Ax)
            ms_csr_matvec(A, x, Ax);
        return MS_OK;
    }
    ms_mg_level *C = &mg->lev[l + 1];
    int fused = mg->pre == 1; /* one sweep from zero: sweep and residual fused */
    const ms_mg_compact *Q = l == 0 ? mg->l0 : NULL;
    if (fused && Q) {
        compact_gs_zero_residual(L, Q, x, b, L->r);
    } else if (fused) {
        block_gs_zero_residual(L, A, x, b, L->r); /* writes every x_k before reading it */
    } else {
        memset(x, 0, (size_t)n2 * sizeof(double));
        for (int s = 0; s < mg->pre; ++s)
            block_gs(L, A, x, b, +1);
    }
    int visits = (mg->cycle == 2 && l + 2 < mg->nlev) ? 2 : 1; /* W-cycle: twice below */
    for (int visit = 0; visit < visits; ++visit) {
        if (!(fused && visit == 0)) {
            ms_csr_matvec(A, x, L->r);
            for (int i = 0; i < n2; ++i)
                L->r[i] = b[i] - L->r[i];
        }
        memset(C->b, 0, 2 * (size_t)C->n * sizeof(double));
        for (int k = 0; k < L->n; ++k)
            for (int p = 0; p < 2; ++p) {
                int I = L->cp[2 * k + p];
                if (I < 0)
                    continue;
                double w = ms_mg_weight(L, k, p);
                C->b[2 * I] += w * L->r[2 * k];
                C->b[2 * I + 1] += w * L->r[2 * k + 1];
            }
        MS_TRY(vcycle(mg, l + 1, &C->A, C->x, NULL, C->b, err));
        for (int k = 0; k < L->n; ++k)
            for (int p = 0; p < 2; ++p) {
                int I = L->cp[2 * k + p];
                if (I < 0)
                    continue;
                double w = ms_mg_weight(L, k, p);
                x[2 * k] += w * C->x[2 * I];
                x[2 * k + 1] += w * C->x[2 * I + 1];
            }
    }
    if (Ax && mg->post >= 1) {
        for (int s = 0; s < mg->post - 1; ++s)
            block_gs(L, A, x, b, -1);
        if (Q)
            compact_gs_backward_mul(L, Q, x, b, Ax);
        else
            block_gs_backward_mul(L, A, x, b, Ax);
    } else {
        for (int s = 0; s < mg->post; ++s)
            block_gs(L, A, x, b, -1);
        if (Ax)
            ms_csr_matvec(A, x, Ax);
    }
    return MS_OK;
}

int ms_mg_apply(ms_mg *mg, const ms_csr *A, double *z, const double *v, ms_err *err)
{
    if (mg->nlev < 1)
        return ms_err_set(err, MS_ERR_INTERNAL, "multigrid used before its setup");
    MS_TRY(have_scratch(mg, err));
    mg->n_cycles++;
    return vcycle(mg, 0, A, z, NULL, v, err);
}

int ms_mg_apply_mul(ms_mg *mg, const ms_csr *A, double *z, double *Az, const double *v,
                    ms_err *err)
{
    if (mg->nlev < 1)
        return ms_err_set(err, MS_ERR_INTERNAL, "multigrid used before its setup");
    MS_TRY(have_scratch(mg, err));
    mg->n_cycles++;
    return vcycle(mg, 0, A, z, Az, v, err);
}
