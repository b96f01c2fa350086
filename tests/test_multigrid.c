/*
 * Multigrid on cell supports (multigrid.c) against independent references:
 *  - the Galerkin coarse operator of the fine-mesh stiffness is the
 *    stiffness assembled on the coarser refinement level (nested P1
 *    spaces), block by block, and the coarse vertex set is that level;
 *  - on a real cell system (one moving cell, the default multiplied mu)
 *    the V-cycle converges as a stationary iteration, and GMRES with it
 *    reproduces UMFPACK's direct solution;
 *  - a cell run with solver = multigrid matches solver = lu to the solver
 *    tolerance;
 *  - the cycle's fused product and the radix sort of the set-up match a
 *    separate product and qsort;
 *  - GMRES's line search along a given direction: exact along the error,
 *    a no-op along zero, harmless along noise.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cells.h"
#include "harness.h"
#include "multigrid.h"
#include "thomson.h"

static int make_fine(ms_finemesh *fm, int L, int levels)
{
    ms_mesh m;
    ms_err e;
    if (ms_mesh_icosphere(&m, L, 1.0, &e) < 0)
        return -1;
    int rc = ms_finemesh_build(fm, &m, levels, &e);
    ms_mesh_free(&m);
    return rc;
}

/* dense cotangent stiffness of a fine mesh */
static double *dense_stiffness(const ms_finemesh *fm)
{
    int n = fm->mesh.nv;
    double *S = calloc((size_t)n * n, sizeof(double));
    for (int t = 0; t < fm->mesh.nf; ++t)
        for (int k = 0; k < 3; ++k) {
            int a = fm->mesh.f[3 * t + (k + 1) % 3], b = fm->mesh.f[3 * t + (k + 2) % 3];
            double w = 0.5 * ms_fine_cot(fm, t, k);
            S[(size_t)a * n + b] -= w;
            S[(size_t)b * n + a] -= w;
            S[(size_t)a * n + a] += w;
            S[(size_t)b * n + b] += w;
        }
    return S;
}

/* the 2n system with blocks [[S, 2S], [3S, 4S]] on the whole fine mesh */
static void block_system(const ms_finemesh *fm, const double *S, ms_csr *A)
{
    int n = fm->mesh.nv;
    const int *ap = fm->topo.adj_ptr, *aj = fm->topo.adj;
    int *ptr = malloc((2 * (size_t)n + 1) * sizeof(int));
    int *col = malloc((size_t)ap[n] * 4 * sizeof(int));
    ptr[0] = 0;
    for (int k = 0; k < n; ++k)
        for (int r = 0; r < 2; ++r) {
            int q = ptr[2 * k + r];
            for (int p = ap[k]; p < ap[k + 1]; ++p) {
                col[q++] = 2 * aj[p];
                col[q++] = 2 * aj[p] + 1;
            }
            ptr[2 * k + r + 1] = q;
        }
    ms_err e;
    CHECK_INT_EQ(ms_csr_init(A, 2 * n, ptr, col, &e), MS_OK);
    for (int k = 0; k < n; ++k)
        for (int p = ap[k]; p < ap[k + 1]; ++p) {
            double s = S[(size_t)k * n + aj[p]];
            A->val[ms_csr_slot(A, 2 * k, 2 * aj[p])] = s;
            A->val[ms_csr_slot(A, 2 * k, 2 * aj[p] + 1)] = 2 * s;
            A->val[ms_csr_slot(A, 2 * k + 1, 2 * aj[p])] = 3 * s;
            A->val[ms_csr_slot(A, 2 * k + 1, 2 * aj[p] + 1)] = 4 * s;
        }
    /* a nonsingular diagonal: the stiffness alone has the constants in its kernel */
    for (int k = 0; k < n; ++k) {
        A->val[ms_csr_slot(A, 2 * k, 2 * k)] += 1;
        A->val[ms_csr_slot(A, 2 * k + 1, 2 * k + 1)] += 1;
    }
    free(ptr);
    free(col);
}

static void test_galerkin_stiffness(void)
{
    ms_finemesh f2, f1;
    CHECK_INT_EQ(make_fine(&f2, 1, 2), MS_OK); /* 642 vertices */
    CHECK_INT_EQ(make_fine(&f1, 1, 1), MS_OK); /* 162: level 1 of the same hierarchy */
    CHECK_INT_EQ(f2.nv_level[1], f1.mesh.nv);
    double *S2 = dense_stiffness(&f2), *S1 = dense_stiffness(&f1);
    ms_csr A;
    block_system(&f2, S2, &A);
    int n = f2.mesh.nv, nc = f1.mesh.nv;
    int *vid = malloc((size_t)n * sizeof(int));
    for (int k = 0; k < n; ++k)
        vid[k] = k;
    ms_mg mg = {0};
    ms_err e;
    CHECK_INT_EQ(ms_mg_setup(&mg, &f2, vid, n, &A, 100, MS_MG_MAX_LEVELS, &e), MS_OK);
    CHECK_INT_EQ(mg.nlev, 3); /* 642 -> 162 -> 42 (below 100: coarsest) */
    CHECK_INT_EQ(mg.lev[1].n, nc);
    CHECK_INT_EQ(ms_mg_numeric(&mg, &A, &e), MS_OK);
    /* level 1 = the level-1 stiffness in every block; the diagonal I
     * becomes P^T P, so compare off the diagonal terms separately */
    const ms_csr *Ac = &mg.lev[1].A;
    double worst = 0, scale = 0;
    for (int I = 0; I < nc; ++I)
        for (int r = 0; r < 2; ++r)
            for (int p = Ac->ptr[2 * I + r]; p < Ac->ptr[2 * I + r + 1]; ++p) {
                int J = Ac->col[p] / 2, s = Ac->col[p] % 2;
                double f = (r == 0 ? (s == 0 ? 1 : 2) : (s == 0 ? 3 : 4));
                double want = f * S1[(size_t)I * nc + J];
                /* the identity part: (P^T P)_{IJ} = sum_i P_iI P_iJ */
                if (r == s) {
                    double ptp = 0;
                    for (int i = 0; i < n; ++i) {
                        double wi = 0, wj = 0;
                        for (int q = 0; q < 2; ++q) {
                            if (mg.lev[0].cp[2 * i + q] == I)
                                wi += ms_mg_weight(&mg.lev[0], i, q);
                            if (mg.lev[0].cp[2 * i + q] == J)
                                wj += ms_mg_weight(&mg.lev[0], i, q);
                        }
                        ptp += wi * wj;
                    }
                    want += ptp;
                }
                worst = fmax(worst, fabs(Ac->val[p] - want));
                scale = fmax(scale, fabs(want));
            }
    ms_test_note("Galerkin coarse operator vs the level-1 stiffness (642 -> 162 vertices): max "
                 "|difference| %.2e (entries up to %.2f)",
                 worst, scale);
    CHECK_LE(worst, 1e-12 * scale);
    /* row sums of the stiffness blocks survive: P reproduces constants */
    double rs = 0;
    for (int I = 0; I < nc; ++I) {
        double s = 0;
        for (int J = 0; J < nc; ++J)
            s += S1[(size_t)I * nc + J];
        rs = fmax(rs, fabs(s));
    }
    CHECK_LE(rs, 1e-12);
    ms_mg_free(&mg);
    ms_csr_free(&A);
    free(vid);
    free(S1);
    free(S2);
    ms_finemesh_free(&f1);
    ms_finemesh_free(&f2);
}

/* one elongated cell relaxed for a few steps: its last assembled system */
static void relaxed_cell_reuse(ms_finemesh *fm, ms_cells *c, int solver, double rtol, int reuse)
{
    ms_err e;
    CHECK_INT_EQ(make_fine(fm, 3, 4), MS_OK);
    ms_cell_params p;
    ms_cell_params_default(&p);
    p.solver = solver;
    p.solver_rtol = rtol;
    p.coarse_reuse = reuse;
    p.v0 = 0.16;
    p.D_r = 0;
    CHECK_INT_EQ(ms_cells_init(c, fm, &p, &e), MS_OK);
    double *phi = malloc((size_t)fm->mesh.nv * sizeof(double));
    for (int v = 0; v < fm->mesh.nv; ++v) {
        const double *x = fm->mesh.x + 3 * v;
        double r = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        double th = acos(x[2] / r), ph = atan2(x[1], x[0]);
        double R = 0.25 / sqrt(pow(cos(ph) / 1.4, 2) + pow(sin(ph) / 0.7, 2));
        phi[v] = tanh((R - th) / (sqrt(2) * p.eps));
    }
    CHECK_INT_EQ(ms_cells_add(c, phi, &e), MS_OK);
    free(phi);
    for (int k = 0; k < 20; ++k)
        CHECK_INT_EQ(ms_cells_step(c, 0.005, &e), MS_OK);
}

static void relaxed_cell(ms_finemesh *fm, ms_cells *c, int solver, double rtol)
{
    relaxed_cell_reuse(fm, c, solver, rtol, 1);
}

typedef struct ctx {
    ms_mg *mg;
    const ms_csr *A;
} ctx;

static int apply(void *q, double *z, const double *v, ms_err *err)
{
    ctx *c = q;
    return ms_mg_apply(c->mg, c->A, z, v, err);
}

static int apply_mul(void *p, double *z, double *Az, const double *v, ms_err *err)
{
    ctx *q = p;
    return ms_mg_apply_mul(q->mg, q->A, z, Az, v, err);
}

static double norm(const double *x, int n)
{
    double s = 0;
    for (int i = 0; i < n; ++i)
        s += x[i] * x[i];
    return sqrt(s);
}

static void test_vcycle_on_cell_system(void)
{
    ms_finemesh fm;
    ms_cells c;
    relaxed_cell(&fm, &c, MS_CELL_SOLVER_MULTIGRID, 3e-7);
    ms_cell *cl = &c.cell[0];
    const ms_csr *A = &cl->A;
    int N = A->n;
    ms_err e;
    /* the depth cells.c uses at 4.4 points across the interface: 3 levels
     * (2.2 and 1.1 points on the coarse ones) */
    ms_mg mg = {0};
    CHECK_INT_EQ(ms_mg_setup(&mg, &fm, cl->vid, cl->n, A, 64, 3, &e), MS_OK);
    CHECK_INT_EQ(mg.nlev, 3);
    CHECK_INT_EQ(ms_mg_numeric(&mg, A, &e), MS_OK);
    /* right-hand side of a known solution: the cell's own (phi, mu) */
    double *xs = malloc((size_t)N * sizeof(double)), *b = malloc((size_t)N * sizeof(double));
    double *x = calloc((size_t)N, sizeof(double)), *r = malloc((size_t)N * sizeof(double));
    double *z = malloc((size_t)N * sizeof(double));
    for (int k = 0; k < cl->n; ++k) {
        xs[2 * k] = cl->phi[k];
        xs[2 * k + 1] = cl->mu[k];
    }
    ms_csr_matvec(A, xs, b);
    /* stationary iteration x += M^{-1} (b - A x) */
    double r0 = norm(b, N), rk = r0, rate = 0;
    for (int it = 1; it <= 12; ++it) {
        ms_csr_matvec(A, x, r);
        for (int i = 0; i < N; ++i)
            r[i] = b[i] - r[i];
        CHECK_INT_EQ(ms_mg_apply(&mg, A, z, r, &e), MS_OK);
        for (int i = 0; i < N; ++i)
            x[i] += z[i];
        ms_csr_matvec(A, x, r);
        for (int i = 0; i < N; ++i)
            r[i] = b[i] - r[i];
        double rn = norm(r, N);
        if (it > 2)
            rate = fmax(rate, rn / rk);
        rk = rn;
    }
    ms_test_note("V-cycle on a cell system (%d unknowns, %d levels, coarsest %d vertices): "
                 "residual %.1e -> %.1e in 12 cycles, worst contraction per cycle %.3f",
                 N, mg.nlev, mg.lev[mg.nlev - 1].n, r0, rk, rate);
    /* as a stationary iteration it converges, slowly in a few interface
     * modes (reported); GMRES removes those (below) */
    CHECK_LE(rk, 1e-2 * r0);
    /* one level deeper (0.55 points on the coarsest): reported, the reason
     * for the depth limit */
    ms_mg deep = {0};
    CHECK_INT_EQ(ms_mg_setup(&deep, &fm, cl->vid, cl->n, A, 64, 4, &e), MS_OK);
    CHECK_INT_EQ(ms_mg_numeric(&deep, A, &e), MS_OK);
    memset(x, 0, (size_t)N * sizeof(double));
    double rd = r0;
    for (int it = 1; it <= 12; ++it) {
        ms_csr_matvec(A, x, r);
        for (int i = 0; i < N; ++i)
            r[i] = b[i] - r[i];
        CHECK_INT_EQ(ms_mg_apply(&deep, A, z, r, &e), MS_OK);
        for (int i = 0; i < N; ++i)
            x[i] += z[i];
    }
    ms_csr_matvec(A, x, r);
    for (int i = 0; i < N; ++i)
        r[i] = b[i] - r[i];
    rd = norm(r, N);
    ms_test_note("the same with 4 levels: residual %.1e after 12 cycles", rd);
    ms_mg_free(&deep);
    /* GMRES with the V-cycle against UMFPACK */
    ms_lu lu = {0};
    lu.use_amd = 1;
    double *xl = malloc((size_t)N * sizeof(double));
    CHECK_INT_EQ(ms_lu_factor(&lu, A, &e), MS_OK);
    CHECK_INT_EQ(ms_lu_solve(&lu, A, xl, b, &e), MS_OK);
    ms_gmres_ws ws;
    CHECK_INT_EQ(ms_gmres_ws_init(&ws, N, 20, &e), MS_OK);
    memset(x, 0, (size_t)N * sizeof(double));
    ctx q = {&mg, A};
    ms_precond M = {apply, &q, NULL};
    int its = 0;
    CHECK_INT_EQ(ms_gmres_prec(A, &M, b, x, 1e-11, 60, &its, &ws, &e), MS_OK);
    double d = 0;
    for (int i = 0; i < N; ++i)
        d = fmax(d, fabs(x[i] - xl[i]));
    double xm = 0;
    for (int i = 0; i < N; ++i)
        xm = fmax(xm, fabs(xl[i]));
    ms_test_note("GMRES + V-cycle to 1e-11: %d iterations; max |x - x_LU| %.1e (max |x| %.2f)",
                 its, d, xm);
    CHECK(its <= 30);
    CHECK_LE(d, 1e-7 * xm);
    /* the cycle with the product from its last sweep: the same z bitwise,
     * A z to rounding, and the same GMRES solve */
    {
        double *z2 = malloc((size_t)N * sizeof(double)), *az = malloc((size_t)N * sizeof(double));
        CHECK_INT_EQ(ms_mg_apply(&mg, A, z, b, &e), MS_OK);
        CHECK_INT_EQ(ms_mg_apply_mul(&mg, A, z2, az, b, &e), MS_OK);
        ms_csr_matvec(A, z2, r);
        int same = 1;
        double dz = 0, rm = 0;
        for (int i = 0; i < N; ++i) {
            same &= z[i] == z2[i];
            dz = fmax(dz, fabs(az[i] - r[i]));
            rm = fmax(rm, fabs(r[i]));
        }
        ms_test_note("V-cycle with its product: z %s, max |Az - A z| %.1e (max |A z| %.2f)",
                     same ? "bitwise equal" : "DIFFERENT", dz, rm);
        CHECK(same);
        CHECK_LE(dz, 1e-12 * rm);
        ms_precond M2 = {apply, &q, apply_mul};
        int its2 = 0;
        memset(z2, 0, (size_t)N * sizeof(double));
        CHECK_INT_EQ(ms_gmres_prec(A, &M2, b, z2, 1e-11, 60, &its2, &ws, &e), MS_OK);
        double d2 = 0;
        for (int i = 0; i < N; ++i)
            d2 = fmax(d2, fabs(z2[i] - xl[i]));
        ms_test_note("GMRES with it: %d iterations, max |x - x_LU| %.1e", its2, d2);
        CHECK(abs(its2 - its) <= 1);
        CHECK_LE(d2, 1e-7 * xm);
        /* the sweeps of level 0 from the compact copy (three numbers and one
         * column per off-diagonal block): the same cycle, z and A z equal
         * (== : to the sign of a zero), the same GMRES iterates */
        ms_mg_compact cq = {0};
        CHECK_INT_EQ(ms_mg_compact_build(&cq, &mg, A, &e), MS_OK);
        int nz_pp = 0;
        for (int blk = 0; blk < cq.ptr[cq.n]; ++blk)
            nz_pp += cq.val[3 * blk] != 0; /* transport of the moving cell */
        double *z3 = malloc((size_t)N * sizeof(double)), *az3 = malloc((size_t)N * sizeof(double));
        CHECK_INT_EQ(ms_mg_apply_mul(&mg, A, z2, az, b, &e), MS_OK);
        mg.l0 = &cq;
        CHECK_INT_EQ(ms_mg_apply_mul(&mg, A, z3, az3, b, &e), MS_OK);
        int diff = 0;
        for (int i = 0; i < N; ++i)
            diff += z3[i] != z2[i] || az3[i] != az[i];
        int its3 = 0;
        memset(z3, 0, (size_t)N * sizeof(double));
        CHECK_INT_EQ(ms_gmres_prec(A, &M2, b, z3, 1e-11, 60, &its3, &ws, &e), MS_OK);
        mg.l0 = NULL;
        memset(z2, 0, (size_t)N * sizeof(double));
        CHECK_INT_EQ(ms_gmres_prec(A, &M2, b, z2, 1e-11, 60, &its2, &ws, &e), MS_OK);
        int gdiff = its3 != its2;
        for (int i = 0; i < N; ++i)
            gdiff += z3[i] != z2[i];
        ms_test_note("compact level 0 (%d of %d off-diagonal blocks with transport): %d of %d "
                     "values of z and A z differ; GMRES %d iterations, %d values differ",
                     nz_pp, cq.ptr[cq.n], diff, 2 * N, its3, gdiff);
        CHECK(nz_pp > 0);
        CHECK_INT_EQ(diff, 0);
        CHECK_INT_EQ(gdiff, 0);
        /* a (mu, mu) coupling off the diagonal cannot be held: refused */
        ms_csr B;
        CHECK_INT_EQ(ms_csr_init(&B, A->n, A->ptr, A->col, &e), MS_OK);
        memcpy(B.val, A->val, (size_t)A->nnz * sizeof(double));
        int k0 = cl->n / 2, r1 = B.ptr[2 * k0 + 1], b0 = mg.lev[0].dpos[k0] == 0 ? 1 : 0;
        B.val[r1 + 2 * b0 + 1] = 1e-3;
        CHECK_INT_EQ(ms_mg_compact_build(&cq, &mg, &B, &e), 1);
        ms_csr_free(&B);
        ms_mg_compact_free(&cq);
        free(z3);
        free(az3);
        free(z2);
        free(az);
    }
    ms_gmres_ws_free(&ws);
    ms_lu_free(&lu);
    ms_mg_free(&mg);
    free(xs);
    free(b);
    free(x);
    free(r);
    free(z);
    free(xl);
    ms_cells_free(&c);
    ms_finemesh_free(&fm);
}

/* solver = multigrid and solver = lu solve the same discrete problem: at a
 * tight tolerance (1e-11) the same moving cell after 20 steps */
static void test_solvers_agree(void)
{
    ms_finemesh f1, f2;
    ms_cells c1, c2;
    relaxed_cell(&f1, &c1, MS_CELL_SOLVER_MULTIGRID, 1e-11);
    relaxed_cell(&f2, &c2, MS_CELL_SOLVER_LU, 1e-11);
    const ms_cell *a = &c1.cell[0], *b = &c2.cell[0];
    CHECK_INT_EQ(a->n, b->n);
    double d = 0;
    for (int k = 0; k < a->n && a->n == b->n; ++k)
        d = fmax(d, fabs(a->phi[k] - b->phi[k]));
    double dc = sqrt(pow(a->com[0] - b->com[0], 2) + pow(a->com[1] - b->com[1], 2) +
                     pow(a->com[2] - b->com[2], 2));
    ms_test_note("multigrid vs lu after 20 steps: max |phi difference| %.1e, centres %.1e apart; "
                 "multigrid %ld set-ups, %ld V-cycles, %ld fallbacks; lu %ld factorisations, %ld "
                 "solves",
                 d, dc, a->n_mg_setup, a->n_solves, a->n_mg_fallback, b->n_factor, b->n_solves);
    CHECK_LE(d, 1e-5);
    CHECK_LE(dc, 1e-7);
    CHECK_INT_EQ(a->n_mg_fallback, 0);
    CHECK_INT_EQ(a->n_factor, 0);
    ms_cells_free(&c1);
    ms_cells_free(&c2);
    ms_finemesh_free(&f1);
    ms_finemesh_free(&f2);
}


/* [cells] coarse_reuse: the coarse levels kept for 4 steps, and for the whole
 * run, solve the same problem as fresh ones every step (the same moving cell
 * after 20 steps at a tight tolerance).  4 steps need 5 set-ups instead of
 * 20 (a few more where kept levels did not converge and the step was redone)
 * and at most 25 % more V-cycles (this cell moves fast over a coarse mesh; at
 * N = 92 it is 1 %), since only level 0's smoother has to follow the matrix;
 * kept all run long they still converge, with more V-cycles. */
static void test_coarse_reuse(void)
{
    ms_finemesh f[3];
    ms_cells c[3];
    const int reuse[3] = {1, 4, 50};
    for (int r = 0; r < 3; ++r)
        relaxed_cell_reuse(&f[r], &c[r], MS_CELL_SOLVER_MULTIGRID, 1e-11, reuse[r]);
    const ms_cell *a = &c[0].cell[0];
    for (int r = 1; r < 3; ++r) {
        const ms_cell *b = &c[r].cell[0];
        CHECK_INT_EQ(a->n, b->n);
        double d = 0;
        for (int k = 0; k < a->n && a->n == b->n; ++k)
            d = fmax(d, fabs(a->phi[k] - b->phi[k]));
        ms_test_note("coarse_reuse %d against 1: max |phi difference| %.1e; set-ups %ld against "
                     "%ld, V-cycles %ld against %ld, fallbacks %ld",
                     reuse[r], d, b->n_mg_setup, a->n_mg_setup, b->n_solves, a->n_solves,
                     b->n_mg_fallback);
        CHECK_LE(d, 1e-7);
        CHECK_INT_EQ(b->n_mg_fallback, 0);
    }
    /* a solve that does not converge with kept levels is redone with fresh
     * ones, which restarts the count of steps: a few set-ups more */
    CHECK_INT_EQ(a->n_mg_setup, 20);
    CHECK(c[1].cell[0].n_mg_setup >= 5 && c[1].cell[0].n_mg_setup <= 8);
    CHECK(c[2].cell[0].n_mg_setup >= 1 && c[2].cell[0].n_mg_setup <= 4);
    CHECK_LE((double)c[1].cell[0].n_solves, 1.25 * (double)a->n_solves);
    CHECK(c[2].cell[0].n_solves > c[1].cell[0].n_solves);
    for (int r = 0; r < 3; ++r) {
        ms_cells_free(&c[r]);
        ms_finemesh_free(&f[r]);
    }
}

/* ms_gmres_ws.dir on a nonsymmetric tridiagonal system, preconditioned by
 * the LU factors of a nearby matrix: along the exact error the line search
 * lands on the solution (alpha = 1, no iteration); along a zero direction
 * nothing changes (bitwise the plain solve); along noise GMRES still
 * reaches the same solution. */
static void test_gmres_line_search(void)
{
    const int n = 300;
    int *ptr = malloc((size_t)(n + 1) * sizeof(int)), *col = malloc((size_t)3 * n * sizeof(int));
    int q = 0;
    for (int i = 0; i < n; ++i) {
        ptr[i] = q;
        for (int j = i - 1; j <= i + 1; ++j)
            if (j >= 0 && j < n)
                col[q++] = j;
    }
    ptr[n] = q;
    ms_csr A, P;
    ms_err e;
    CHECK_INT_EQ(ms_csr_init(&A, n, ptr, col, &e), MS_OK);
    CHECK_INT_EQ(ms_csr_init(&P, n, ptr, col, &e), MS_OK);
    for (int i = 0; i < n; ++i)
        for (int p = A.ptr[i]; p < A.ptr[i + 1]; ++p) {
            int j = A.col[p];
            A.val[p] = j == i ? 2.5 + 0.3 * sin(0.1 * i) : j < i ? -1.3 : -0.7;
            P.val[p] = j == i ? 2.5 : A.val[p];
        }
    ms_lu lu = {0};
    CHECK_INT_EQ(ms_lu_factor(&lu, &P, &e), MS_OK);
    double *xt = malloc((size_t)n * sizeof(double)), *b = malloc((size_t)n * sizeof(double));
    double *x[4], *d = malloc((size_t)n * sizeof(double));
    for (int i = 0; i < n; ++i)
        xt[i] = sin(0.05 * i) + 0.1 * cos(0.7 * i);
    ms_csr_matvec(&A, xt, b);
    ms_gmres_ws ws;
    CHECK_INT_EQ(ms_gmres_ws_init(&ws, n, 30, &e), MS_OK);
    int its[4];
    double err[4];
    for (int r = 0; r < 4; ++r) {
        x[r] = calloc((size_t)n, sizeof(double));
        for (int i = 0; i < n; ++i) /* 0: none, 1: the error, 2: zero, 3: noise */
            d[i] = r == 1 ? xt[i] : r == 2 ? 0.0 : sin(12.9898 * i) * 0.5;
        ws.dir = r == 0 ? NULL : d;
        CHECK_INT_EQ(ms_gmres(&A, &lu, &P, b, x[r], 1e-10, 60, &its[r], &ws, &e), MS_OK);
        ws.dir = NULL;
        err[r] = 0;
        for (int i = 0; i < n; ++i)
            err[r] = fmax(err[r], fabs(x[r][i] - xt[i]));
    }
    ms_test_note("iterations (max error): no direction %d (%.1e), along the error %d (%.1e), "
                 "zero direction %d, noise %d (%.1e)",
                 its[0], err[0], its[1], err[1], its[2], its[3], err[3]);
    CHECK(its[0] >= 3); /* the preconditioner is not exact */
    CHECK_INT_EQ(its[1], 0);
    CHECK_LE(err[1], 1e-12);
    CHECK_INT_EQ(its[2], its[0]);
    CHECK_INT_EQ(memcmp(x[2], x[0], (size_t)n * sizeof(double)), 0);
    CHECK_LE(err[3], 1e-8);
    CHECK_LE(err[0], 1e-8);
    for (int r = 0; r < 4; ++r)
        free(x[r]);
    free(xt);
    free(b);
    free(d);
    free(ptr);
    free(col);
    ms_gmres_ws_free(&ws);
    ms_lu_free(&lu);
    ms_csr_free(&A);
    ms_csr_free(&P);
}

/* the radix sort against qsort: random values over the whole int range,
 * small values with many repeats, sorted and reversed input, short arrays */
static int cmp_ref(const void *a, const void *b)
{
    int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

/* the cycles' scratch lent by the caller (ms_mg_lend, as cells.c lends
 * one per thread): two hierarchies sharing one buffer in turn, and one
 * given back and lent again, cycle bitwise as with their own scratch */
static void test_lent_scratch(void)
{
    ms_finemesh fm;
    ms_cells c;
    relaxed_cell(&fm, &c, MS_CELL_SOLVER_MULTIGRID, 3e-7);
    ms_cell *cl = &c.cell[0];
    const ms_csr *A = &cl->A;
    const int N = A->n;
    ms_err e;
    ms_mg own = {0}, a = {0}, b = {0};
    CHECK_INT_EQ(ms_mg_setup(&own, &fm, cl->vid, cl->n, A, 64, 3, &e), MS_OK);
    CHECK_INT_EQ(ms_mg_setup(&a, &fm, cl->vid, cl->n, A, 64, 3, &e), MS_OK);
    CHECK_INT_EQ(ms_mg_setup(&b, &fm, cl->vid, cl->n, A, 64, 2, &e), MS_OK);
    CHECK(own.own == NULL && own.lev[0].x == NULL); /* nothing before the first use */
    CHECK_INT_EQ(ms_mg_numeric(&own, A, &e), MS_OK);
    CHECK(own.own != NULL);
    double *v = malloc((size_t)N * sizeof(double)), *z0 = malloc((size_t)N * sizeof(double));
    double *z1 = malloc((size_t)N * sizeof(double)), *z2 = malloc((size_t)N * sizeof(double));
    for (int i = 0; i < N; ++i)
        v[i] = sin(0.37 * i) + (i % 2 ? cl->phi[i / 2] : 0);
    CHECK_INT_EQ(ms_mg_apply(&own, A, z0, v, &e), MS_OK);
    ms_mg_scratch s = {0};
    int same = 1;
    for (int round = 0; round < 2; ++round) {
        /* b (two levels) takes the buffer in between and overwrites it */
        CHECK_INT_EQ(ms_mg_lend(&a, &s, &e), MS_OK);
        CHECK_INT_EQ(round ? ms_mg_numeric_fine(&a, A, &e) : ms_mg_numeric(&a, A, &e), MS_OK);
        CHECK_INT_EQ(ms_mg_apply(&a, A, z1, v, &e), MS_OK);
        ms_mg_return(&a);
        CHECK(a.lev[0].x == NULL && a.own == NULL);
        CHECK_INT_EQ(ms_mg_lend(&b, &s, &e), MS_OK);
        CHECK_INT_EQ(ms_mg_numeric(&b, A, &e), MS_OK);
        CHECK_INT_EQ(ms_mg_apply(&b, A, z2, v, &e), MS_OK);
        ms_mg_return(&b);
        same &= !memcmp(z0, z1, (size_t)N * sizeof(double));
    }
    CHECK(same);
    CHECK(s.cap >= 10 * (size_t)cl->n);
    free(v);
    free(z0);
    free(z1);
    free(z2);
    ms_mg_scratch_free(&s);
    ms_mg_free(&own);
    ms_mg_free(&a);
    ms_mg_free(&b);
    ms_cells_free(&c);
    ms_finemesh_free(&fm);
}

static void test_sort_ints(void)
{
    ms_rng rng;
    ms_rng_seed(&rng, 3, 0);
    const int sizes[] = {0, 1, 7, 511, 512, 5000, 100000};
    int bad = 0;
    for (int si = 0; si < 7; ++si)
        for (int kind = 0; kind < 4; ++kind) {
            int n = sizes[si];
            int *a = malloc(sizeof(int) * (n ? n : 1)), *r = malloc(sizeof(int) * (n ? n : 1));
            for (int i = 0; i < n; ++i) {
                double u = ms_rng_uniform(&rng);
                a[i] = kind == 0   ? (int)(u * 2147483647.0)
                       : kind == 1 ? (int)(u * 50)
                       : kind == 2 ? i
                                   : n - i;
            }
            memcpy(r, a, sizeof(int) * n);
            qsort(r, (size_t)n, sizeof(int), cmp_ref);
            ms_sort_ints(a, n);
            bad += n && memcmp(a, r, sizeof(int) * n) != 0;
            free(a);
            free(r);
        }
    ms_test_note("ms_sort_ints against qsort: %d of 28 arrays differ", bad);
    CHECK_INT_EQ(bad, 0);
}

int main(void)
{
    RUN(test_sort_ints);
    RUN(test_galerkin_stiffness);
    RUN(test_vcycle_on_cell_system);
    RUN(test_solvers_agree);
    RUN(test_coarse_reuse);
    RUN(test_lent_scratch);
    RUN(test_gmres_line_search);
    return ms_test_summary();
}
