/*
 * Multiphase-field cells on a surface (cell scale of the model).
 *
 * Each cell i is a phase field phi_i in [-1, 1] (1 inside) obeying, on the
 * current surface (held fixed within a step),
 *   (phi^{n+1} - phi^n)/tau + v0 div(e_i (phi^{n+1} + 1)) = Delta_Gamma mu^{n+1}
 *   mu = (1/Ca) b (W'/eps - eps Delta phi) + I_i                 (paper eq. varch)
 *   I_i = (1/In) [ 4 a_rep (phi_i + 1) S1_i - 1/2 a_att phi_i (phi_i^2 - 1) S2_i ]
 * with W = (1 - phi^2)^2/4, the de Gennes factor b = 1/g, g = G + delta,
 * G = 3/2 |1 - phi^2| (regularised by delta), and the interaction sums over
 * the other cells S1_i = sum_{j!=i} (phi_j + 1)^2, S2_i = sum_{j!=i}
 * (phi_j^2 - 1)^2 taken at t^n.
 *
 * Three forms of mu (mu_form):
 *  - MS_MU_MULTIPLIED (default): the equation for mu multiplied through by
 *    g, g mu = (W'/eps - eps Delta phi)/Ca + g I, discretised with nodal
 *    (lumped) g.  The stiff factor b (up to 1/delta) never multiplies a
 *    derivative, so the linearised operator keeps the translation mode of
 *    a moving interface: a free active cell moves at 0.96 v0 at tau =
 *    0.005 (tests/test_cells.c).
 *  - MS_MU_FULL: the variational derivative of F = int b (W/eps + eps
 *    |grad phi|^2 / 2), Ca mu = b W'/eps - eps div(b grad phi) + b' (W/eps
 *    + eps |grad phi|^2 / 2), b and b' at t^n.  A gradient flow of that
 *    energy (tested), but b and b' lagging behind a moving interface pin it
 *    (b varies by 1/delta across the tail): a free cell moves at 0.57 v0.
 *  - MS_MU_EQUILIBRIUM: the same with eps |grad phi|^2 / 2 replaced by its
 *    equilibrium value W/eps (the nodal b' ~ 3/delta^2 times a P1 gradient
 *    of a steep tanh kicked N = 32 cells at eps = 0.01 unstable); a free
 *    cell moves at 0.39 v0.
 * (Measured for one cell, eps = 0.02, 4.4 points across the interface.)
 *
 * Linear solves: GMRES on the interleaved (phi, mu) system of each support,
 * preconditioned by one multigrid V-cycle on the support's refinement
 * levels (multigrid.c, solver = multigrid, the default) or by the LU
 * factorisation of an earlier step's matrix (solver = lu, also the
 * fallback for a step where the multigrid solve does not converge).
 *
 * Time discretisation (linear, one solve per cell and step): b, g and S1,
 * S2 at t^n; W' Newton-linearised, W'(phi^{n+1}) ~ W'(phi^n) +
 * W''(phi^n)(phi^{n+1} - phi^n); the repulsion implicit in phi_i (it is
 * linear in it), the attraction explicit; advection implicit.  Where the
 * Newton linearisation is anti-diffusive (W'' < 0, |phi| < 1/sqrt 3) a
 * rough field (the corners of the Voronoi start at 4.4 points across the
 * interface) can leave the physical range in one step; a cell whose
 * solution leaves |phi| <= MS_CELL_PHI_LIMIT is solved again from phi^n
 * with the concave part of W explicit (W'' replaced by max(W'', 0): the
 * convex splitting, unconditionally stable for the double well; it costs
 * speed of moving interfaces, 0.49 v0 for the free cell), and counted in
 * n_convex.  Only if that fails too the step fails.
 *
 * Self-propulsion is transport of phi + 1 with the
 * tangential velocity v0 e_i in conservative form: the paper's
 * non-conservative v0 e_i . grad phi differs by v0 (phi + 1) div e_i, which
 * on a curved surface (e_i a fixed vector, its tangential part not
 * divergence-free) makes a moving cell gain or lose area — measured 1-2 %
 * within t = 1.5 for N = 12 at v0 = 0.16 — contradicting the model's
 * cells of constant area.  The paper's form is the option
 * MS_PROPULSION_ADVECTIVE, (v0 e_i . grad phi, psi); its area change is
 * removed by the mass correction after each solve (below).
 *
 * Space: P1 on the fine mesh restricted to the cell's support (vertices
 * within `margin` hops of {phi > -1 + 1e-3}); phi = -1 outside.  Mass
 * lumping for all zero-order terms (nodal quadrature), the stiffness
 * (grad u, grad psi) from cotangents, weighted per triangle by the mean b
 * of its corners for the div(b grad phi) term.  Weak form per support
 * vertex k (unknowns (phi_k, mu_k) interleaved):
 *   m_k/tau phi_k + v0 sum_l C_kl phi_l + sum_l S_kl mu_l = m_k/tau phi_k^n
 *   m_k g_k mu_k - m_k (W''/(eps Ca) + g_k 4 a_rep S1/In)_k phi_k - (eps/Ca) sum_l S_kl phi_l
 *       = m_k [ (W' - W'' phi)/(eps Ca) + g_k (4 a_rep S1/In
 *               - a_att phi (phi^2 - 1) S2 / (2 In)) ]_k         (multiplied form)
 * (the other forms: the mu row not multiplied by g, the stiffness weighted
 * per triangle by the mean b of its corners, b' terms on the right)
 * with C_kl = -sum_T |T|/3 (v0 e_T . grad psi_k|_T) (the conservative
 * transport, applied to phi + 1) and (full form) the lumped |grad phi^n|^2.  With
 * psi = 1 the first row conserves sum_k m_k (phi_k + 1) on the support
 * exactly.  The support follows the cell: it is rebuilt when its core, the
 * region phi + 1 > core_level (1e-3, or more where the cell's outside sits
 * above -1; measured on the inner half of the margin), comes within margin/2 hops of its edge; the new support is the
 * core dilated by margin hops, and the mass of the dropped vertices is put
 * back as a constant shift on the interface band |phi| < 0.9, so every
 * cell's area is conserved to round-off across rebuilds (tests).
 *
 * Moving surface (the coupled step): with the fine vertices moving at
 * u = (X^{n+1} - X^n)/tau and w = v_n n - u = -(u - (u.n) n) the relative
 * material velocity, the first row becomes, for u_i = phi_i + 1,
 *   (1/tau) [ (u^{n+1}, psi)_{n+1} - (u^n, psi)_n ] - (u^{n+1} w, grad psi) + ... = 0
 * (lumped masses of the new and the old surface, w per triangle from its
 * corners).  It conserves int (phi_i + 1), the cell's area, exactly on a
 * moving surface.  The paper writes the same law for phi itself (the term
 * -phi v_n H); the two differ only by the dilution of the constant -1
 * outside the cell, which a support-restricted field cannot carry and
 * which has no physical meaning: see docs/model.md.
 *
 * Self-propulsion: e_i is a unit tangent vector at the cell's centre of
 * mass c_i = int X (phi+1) / int (phi+1) (projected to the nearest support
 * vertex, whose normal defines the tangent plane).  After each step it is
 * projected onto the new tangent plane, normalised and rotated about the
 * normal by sqrt(2 D_r tau) xi, xi ~ N(0, 1) from the cell's own stream
 * (seed, cell id).  Cells are independent within a step, so the step is
 * parallel over cells (OpenMP) and its result does not depend on the number
 * of threads: the solves (one thread may first run the model's side job,
 * the surface's next factorisation), the support rebuilds (one scratch per
 * thread), the centres and the neighbour lists; the interaction sums and
 * the table of the cells at each vertex are parallel over ranges of fine
 * vertices, each vertex taking its cells in ascending order on any number
 * of threads (accumulate).  A distributed run (par.h)
 * splits them over ranks, each holding only its own cells and their halo
 * (section "Halo" below); a rank done with its cells' solves takes waiting
 * cells of another rank (section "Work sharing").
 */
#include "cells.h"

#ifdef _OPENMP
#include <omp.h>
#endif

#include <limits.h>
#include <math.h>
#include <sched.h>
#include <stdlib.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "par.h"
#include "status.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void ms_cell_params_default(ms_cell_params *p)
{
    p->eps = 0.01;
    p->Ca = 10.0;
    p->In = 0.05;
    p->a_rep = 0.0625;
    p->a_att = 0.48;
    p->v0 = 0.0;
    p->D_r = 0.005;
    p->delta = 1e-2;
    p->margin = 8;
    p->solver_rtol = 3e-7;
    p->seed = 1;
    p->mu_form = MS_MU_MULTIPLIED;
    p->extrapolate = 0;
    p->propulsion = MS_PROPULSION_CONSERVATIVE;
    p->solver = MS_CELL_SOLVER_MULTIGRID;
    p->coarse_reuse = 4;
    p->interaction_sums = MS_INTERACTION_MEAN;
    p->migrate_gap = 0.03;
    p->share_work = 1;
}

/* the support arrays, fields and matrix of a cell (NULL afterwards) */
static void cell_arrays_free(ms_cell *cl)
{
    int **ia[5] = {&cl->vid, &cl->tri, &cl->ltri, &cl->hop, &cl->dslot};
    double **da[6] = {&cl->phi, &cl->mu, &cl->mloc, &cl->mold, &cl->phi_old, &cl->mu_old};
    for (int k = 0; k < 5; ++k) {
        free(*ia[k]);
        *ia[k] = NULL;
    }
    for (int k = 0; k < 6; ++k) {
        free(*da[k]);
        *da[k] = NULL;
    }
    free(cl->slot);
    cl->slot = NULL;
    ms_csr_free(&cl->A);
}

static void cell_free(ms_cell *cl)
{
    cell_arrays_free(cl);
    ms_mg_free(&cl->mg);
    ms_lu_free(&cl->lu);
    memset(cl, 0, sizeof *cl);
}

static void scratch_free(ms_support_scratch *s)
{
    free(s->mark);
    free(s->loc);
    free(s->queue);
    free(s->tmark);
    free(s->scatter_phi);
    free(s->scatter_mu);
    memset(s, 0, sizeof *s);
}

/* allocate a scratch (if not yet); 0 when out of memory */
static int scratch_init(ms_support_scratch *s, int nv, int nf)
{
    if (s->mark && s->scatter_phi)
        return 1;
    if (!s->mark) {
        s->mark = calloc((size_t)nv, sizeof(int));
        s->loc = malloc((size_t)nv * sizeof(int));
        s->queue = malloc((size_t)nv * sizeof(int));
        s->tmark = calloc((size_t)nf, sizeof(int));
        s->stamp = 0;
    }
    if (!s->scatter_phi) {
        s->scatter_phi = malloc((size_t)nv * sizeof(double));
        s->scatter_mu = calloc((size_t)nv, sizeof(double));
        if (s->scatter_phi)
            for (int v = 0; v < nv; ++v)
                s->scatter_phi[v] = -1.0;
    }
    if (!s->mark || !s->loc || !s->queue || !s->tmark || !s->scatter_phi || !s->scatter_mu) {
        scratch_free(s);
        return 0;
    }
    return 1;
}


void ms_cells_free(ms_cells *c)
{
    if (!c)
        return;
    for (int i = 0; i < c->n; ++i)
        cell_free(&c->cell[i]);
    free(c->cell);
    free(c->S1);
    free(c->S2);
    free(c->nb_ptr);
    free(c->nb);
    free(c->vt);
    for (int t = 0; t < MS_CELLS_REBUILD_THREADS; ++t)
        scratch_free(&c->scr[t]);
    free(c->tri_geo);
    free(c->owner);
    free(c->need);
    free(c->holders_ptr);
    free(c->holders);
    memset(c, 0, sizeof *c);
}

int ms_cells_init(ms_cells *c, const ms_finemesh *fm, const ms_cell_params *p, ms_err *err)
{
    memset(c, 0, sizeof *c);
    if (!(p->eps > 0) || !(p->Ca > 0) || !(p->In > 0) || !(p->a_rep >= 0) ||
        !(p->a_att >= 0) || !(p->v0 >= 0) || !(p->D_r >= 0) || !(p->delta > 0) ||
        p->margin < 1 || !(p->solver_rtol > 0 && p->solver_rtol < 1) || p->coarse_reuse < 1 ||
        !(p->migrate_gap >= -1) || (p->share_work != 0 && p->share_work != 1) ||
        (p->solver != MS_CELL_SOLVER_MULTIGRID && p->solver != MS_CELL_SOLVER_LU))
        return ms_err_set(err, MS_ERR_ARG,
                          "cell parameters out of range (eps, Ca, In, delta > 0; a_rep, a_att, "
                          "v0, D_r >= 0; margin >= 1; 0 < solver_rtol < 1; coarse_reuse >= 1; "
                          "migrate_gap >= -1; share_work 0 or 1; solver multigrid or lu)");
    double points = 4.16 * p->eps / fm->h;
    if (points < 4.0)
        return ms_err_set(err, MS_ERR_ARG,
                          "the diffuse interface is not resolved: 4.16 eps / h = %.2f mesh "
                          "points across it (eps %g, fine h %.4g); at least 4 are needed — "
                          "raise the resolution or eps",
                          points, p->eps, fm->h);
    c->p = *p;
    c->fm = fm;
    const int nv = fm->mesh.nv, nf = fm->mesh.nf;
    c->S1 = calloc((size_t)nv, sizeof(double));
    c->S2 = calloc((size_t)nv, sizeof(double));
    if (!c->S1 || !c->S2 || !scratch_init(&c->scr[0], nv, nf)) {
        ms_cells_free(c);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the cells");
    }
    return MS_OK;
}

double ms_cell_phi_at(const ms_cell *cl, int v)
{
    int lo = 0, hi = cl->n - 1;
    while (lo <= hi) {
        int mid = (lo + hi) / 2;
        if (cl->vid[mid] == v)
            return cl->phi[mid];
        if (cl->vid[mid] < v)
            lo = mid + 1;
        else
            hi = mid - 1;
    }
    return -1.0;
}

/*
 * The level above which a vertex belongs to the core of a cell: phi + 1 >
 * max(1e-3, 4 (phi_floor + 1)), phi_floor the smallest phi on the inner
 * half of the margin (hop <= margin/2 from the core at the last rebuild).
 * The bulk of a relaxed cell's outside is not at -1 exactly but at -1 +
 * O(Ca eps delta mu) (the regularised de Gennes factor; measured 1.5e-4 at
 * eps = 0.02 and 1e-3 at eps = 0.04 for N = 12): a fixed level of 1e-3
 * would make such a support cover the whole surface.  Only the inner band
 * counts because a rebuild adds vertices at exactly -1 on the outer edge:
 * with them the floor would drop to -1, the level to 1e-3 below the
 * outside's plateau, the whole old support would become core and the
 * support would grow at every rebuild (seen in coupled runs with a fast
 * volume ramp: 97 % of the fine mesh after 12 steps).  A function of the
 * current field and the stored hops only, so restarts reproduce it.
 */
static double level_of_floor(double fl)
{
    return fmax(1e-3, 4 * fmax(isfinite(fl) ? fl : 0.0, 0.0));
}

static double core_level(const ms_cell *cl, int margin)
{
    double fl = INFINITY;
    for (int k = 0; k < cl->n; ++k) /* a comparison, not fmin: a call per vertex */
        if (2 * cl->hop[k] <= margin && cl->phi[k] + 1 < fl)
            fl = cl->phi[k] + 1;
    return level_of_floor(fl);
}

/*
 * The arrays of a support whose vertices are sc->queue[0 .. n) (ascending),
 * marked with stamp in sc->mark, with their hop distances in sc->loc:
 * local triangles and lumped mass; phi and mu from phi_all, mu_all (NULL:
 * -1 and 0), or where vals is not NULL phi from vals[s] at the ascending
 * vertices vals_at[s] (s < nvals) and -1 elsewhere.  They replace the
 * cell's arrays (and drop its solver state, the system's pattern included:
 * system_pattern).
 */
static int support_arrays(const ms_cells *c, ms_support_scratch *sc, ms_cell *cl, int stamp,
                          int n, const double *phi_all, const double *mu_all, const int *vals_at,
                          const double *vals, int nvals, ms_err *err)
{
    const ms_finemesh *fm = c->fm;
    int rc = MS_OK;
    int *vid = NULL, *hop = NULL, *tri = NULL, *ltri = NULL;
    double *phi = NULL, *mu = NULL, *mloc = NULL;
    vid = malloc((size_t)n * sizeof(int));
    hop = malloc((size_t)n * sizeof(int));
    phi = malloc((size_t)n * sizeof(double));
    mu = malloc((size_t)n * sizeof(double));
    mloc = calloc((size_t)n, sizeof(double));
    if (!vid || !hop || !phi || !mu || !mloc)
        goto nomem;
    for (int k = 0, s = 0; k < n; ++k) {
        int v = sc->queue[k];
        vid[k] = v;
        hop[k] = sc->loc[v];
        if (vals) { /* both ascending: a merge */
            while (s < nvals && vals_at[s] < v)
                s++;
            phi[k] = s < nvals && vals_at[s] == v && vals[s] > -1 ? vals[s] : -1.0;
        } else {
            phi[k] = phi_all && phi_all[v] > -1 ? phi_all[v] : -1.0;
        }
        mu[k] = mu_all ? mu_all[v] : 0.0;
        sc->loc[v] = k; /* from here on: local index */
    }
    /* triangles with all corners in the support (one pass; the sum of the
     * vertex degrees bounds their number) */
    size_t bound = 1;
    for (int k = 0; k < n; ++k)
        bound += (size_t)(fm->face_ptr[vid[k] + 1] - fm->face_ptr[vid[k]]);
    tri = malloc(bound * sizeof(int));
    if (!tri)
        goto nomem;
    int nt = 0, tstamp = ++sc->stamp;
    for (int k = 0; k < n; ++k) {
        int v = vid[k];
        for (int p = fm->face_ptr[v]; p < fm->face_ptr[v + 1]; ++p) {
            int t = fm->face_at[p];
            const int *q = fm->mesh.f + 3 * t;
            if (sc->tmark[t] != tstamp && sc->mark[q[0]] == stamp && sc->mark[q[1]] == stamp &&
                sc->mark[q[2]] == stamp) {
                sc->tmark[t] = tstamp;
                tri[nt++] = t;
            }
        }
    }
    ltri = malloc((size_t)(nt ? nt : 1) * 3 * sizeof(int));
    if (!ltri)
        goto nomem;
    ms_sort_ints(tri, nt);
    for (int j = 0; j < nt; ++j) {
        const int *q = fm->mesh.f + 3 * tri[j];
        for (int a = 0; a < 3; ++a)
            ltri[3 * j + a] = sc->loc[q[a]];
        for (int a = 0; a < 3; ++a)
            mloc[ltri[3 * j + a]] += ms_fine_face_area(fm, tri[j]) / 3.0;
    }
    /* replace the cell's arrays; the system's pattern follows at its first
     * solve on this rank (system_pattern), so a cell held only for its
     * fields (the halo of another rank's cells) has none */
    double *phi_old = malloc((size_t)n * sizeof(double)), *mu_old = malloc((size_t)n * sizeof(double));
    double *mold = malloc((size_t)n * sizeof(double));
    if (!phi_old || !mu_old || !mold) {
        free(phi_old);
        free(mu_old);
        free(mold);
        goto nomem;
    }
    memcpy(mold, mloc, (size_t)n * sizeof(double));
    cell_arrays_free(cl);
    ms_lu_free(&cl->lu);
    ms_mg_free(&cl->mg);
    cl->n = cl->size = n;
    cl->absent = 0;
    cl->vid = vid;
    cl->geo_epoch = 0; /* a new support: its fine geometry is checked again */
    cl->hop = hop;
    cl->phi = phi;
    cl->mu = mu;
    cl->mloc = mloc;
    cl->phi_old = phi_old;
    cl->mu_old = mu_old;
    cl->have_old = 0;
    cl->mold = mold;
    cl->nt = nt;
    cl->tri = tri;
    cl->ltri = ltri;
    vid = hop = NULL;
    phi = mu = mloc = NULL;
    tri = ltri = NULL;
    goto done;
nomem:
    rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for a cell support");
done:
    free(vid);
    free(hop);
    free(phi);
    free(mu);
    free(mloc);
    free(tri);
    free(ltri);
    return rc;
}

/*
 * (Re)build the support of a cell from the field values phi_all (global,
 * one per fine vertex, -1 outside; cand[0..ncand) lists the vertices where
 * phi_all may exceed -1 + level, or NULL for all of them, which costs a
 * scan of the whole mesh; or, where vals is not NULL, the values vals[s]
 * at the ascending vertices cand[s] and -1 elsewhere): core = {phi > -1 +
 * level}, dilated by margin hops; vertices outside are dropped (the caller
 * restores the mass they carried).  Builds local triangles, lumped mass, the matrix pattern
 * and slots.
 */
static int build_support(const ms_cells *c, ms_support_scratch *sc, ms_cell *cl,
                         const double *phi_all, const double *mu_all, double level,
                         const int *cand, const double *vals, int ncand, ms_err *err)
{
    const ms_finemesh *fm = c->fm;
    const ms_topo *tp = &fm->topo;
    const int margin = c->p.margin;
    int stamp = ++sc->stamp;
    int nq = 0;
    /* BFS from the core; sc->loc holds the hop distance while marked */
    int nsrc = 0;
    /* the core's vertices, from the candidates if given (the set, the hop
     * distances and, after the sort, the support do not depend on the
     * order in which the sources are found) */
    const int nscan = cand ? ncand : fm->mesh.nv;
    for (int s = 0; s < nscan; ++s) {
        int v = cand ? cand[s] : s;
        if ((vals ? vals[s] : phi_all[v]) > -1 + level && sc->mark[v] != stamp) {
            sc->mark[v] = stamp;
            sc->loc[v] = 0;
            sc->queue[nq++] = v;
            nsrc++;
        }
    }
    if (nsrc == 0)
        return ms_err_set(err, MS_ERR_ARG, "cell has no vertex with phi > -1 + %g", level);
    for (int q = 0; q < nq; ++q) {
        int v = sc->queue[q], d = sc->loc[v];
        if (d >= margin)
            continue;
        for (int p = tp->adj_ptr[v]; p < tp->adj_ptr[v + 1]; ++p) {
            int u = tp->adj[p];
            if (sc->mark[u] != stamp) {
                sc->mark[u] = stamp;
                sc->loc[u] = d + 1;
                sc->queue[nq++] = u;
            }
        }
    }
    ms_sort_ints(sc->queue, nq);
    return support_arrays(c, sc, cl, stamp, nq, phi_all, mu_all, cand, vals, ncand, err);
}

/* lumped mass of the cell's support triangles (after the surface moved) */
static void refresh_mass(const ms_cells *c, ms_cell *cl)
{
    if (cl->absent)
        return;
    memcpy(cl->mold, cl->mloc, (size_t)cl->n * sizeof(double));
    memset(cl->mloc, 0, (size_t)cl->n * sizeof(double));
    /* the support's triangles are sorted, so their macro triangle (whose
     * area every one of its fine faces has) changes rarely */
    int T = -1;
    double third = 0;
    for (int t = 0; t < cl->nt; ++t) {
        if (ms_fine_face_of(c->fm, cl->tri[t]) != T) {
            T = ms_fine_face_of(c->fm, cl->tri[t]);
            third = ms_fine_face_area(c->fm, cl->tri[t]) / 3.0;
        }
        for (int a = 0; a < 3; ++a)
            cl->mloc[cl->ltri[3 * t + a]] += third;
    }
}

void ms_cells_geometry_changed(ms_cells *c)
{
    c->tri_geo_fixed = 0; /* the transport geometry is computed again */
#pragma omp parallel for schedule(dynamic)
    for (int i = 0; i < c->n; ++i)
        refresh_mass(c, &c->cell[i]);
}

/* the centre of mass, its projection to the nearest support vertex and
 * that vertex's normal; with ball, also a ball around the centre of mass
 * holding every support vertex (its radius from the same distances) */
static void cell_centre(const ms_cells *c, ms_cell *cl, double *nrm, double *ball)
{
    const ms_finemesh *fm = c->fm;
    double s = 0, x[3] = {0, 0, 0};
    for (int k = 0; k < cl->n; ++k) {
        double w = cl->mloc[k] * (cl->phi[k] + 1);
        s += w;
        for (int d = 0; d < 3; ++d)
            x[d] += w * fm->mesh.x[3 * cl->vid[k] + d];
    }
    cl->mass = 0.5 * s;
    for (int d = 0; d < 3; ++d) {
        x[d] /= s;
        cl->com[d] = x[d];
    }
    /* project to the nearest support vertex */
    int best = 0;
    double bd = INFINITY, far = 0;
    for (int k = 0; k < cl->n; ++k) {
        const double *p = fm->mesh.x + 3 * cl->vid[k];
        double d2 = (p[0] - x[0]) * (p[0] - x[0]) + (p[1] - x[1]) * (p[1] - x[1]) +
                    (p[2] - x[2]) * (p[2] - x[2]);
        if (d2 < bd) {
            bd = d2;
            best = k;
        }
        if (d2 > far) /* not fmax: a call per vertex */
            far = d2;
    }
    for (int d = 0; d < 3; ++d) {
        cl->centre[d] = fm->mesh.x[3 * cl->vid[best] + d];
        nrm[d] = fm->geom.normal[3 * cl->vid[best] + d];
    }
    if (ball) {
        if (isfinite(x[0] + x[1] + x[2] + far)) {
            memcpy(ball, x, 3 * sizeof(double));
            ball[3] = sqrt(far);
        } else { /* no mass on the support: around the vertices' mean */
            ms_cells_support_ball(c, cl->vid, cl->n, ball);
        }
    }
}

/* e projected on the tangent plane of normal nrm and normalised; a
 * deterministic tangent if it degenerates */
static void tangent_dir(double *e, const double *nrm)
{
    double d = e[0] * nrm[0] + e[1] * nrm[1] + e[2] * nrm[2];
    for (int k = 0; k < 3; ++k)
        e[k] -= d * nrm[k];
    double l = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    if (l < 1e-12) {
        double a[3] = {1, 0, 0};
        if (fabs(nrm[0]) > 0.9) {
            a[0] = 0;
            a[1] = 1;
        }
        d = a[0] * nrm[0] + a[1] * nrm[1] + a[2] * nrm[2];
        for (int k = 0; k < 3; ++k)
            e[k] = a[k] - d * nrm[k];
        l = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    }
    for (int k = 0; k < 3; ++k)
        e[k] /= l;
}

static void rotate_about(double *e, const double *nrm, double ang)
{
    double t[3] = {nrm[1] * e[2] - nrm[2] * e[1], nrm[2] * e[0] - nrm[0] * e[2],
                   nrm[0] * e[1] - nrm[1] * e[0]};
    double cs = cos(ang), sn = sin(ang);
    for (int k = 0; k < 3; ++k)
        e[k] = cs * e[k] + sn * t[k];
}

int ms_cells_add(ms_cells *c, const double *phi_all, ms_err *err)
{
    return ms_cells_add_from(c, phi_all, NULL, 0, err);
}

/* a new cell number index from phi_all or vals (build_support): its
 * support, centre, random stream and direction */
static int new_cell(ms_cells *c, ms_cell *cl, int index, const double *phi_all, const int *cand,
                    const double *vals, int ncand, ms_err *err)
{
    memset(cl, 0, sizeof *cl);
    MS_TRY(build_support(c, &c->scr[0], cl, phi_all, NULL, 1e-3, cand, vals, ncand, err));
    /* the fine mesh may follow the surface lazily (finemesh.h): the
     * centre below reads the support's positions and normals */
    ms_finemesh_ensure(c->fm, cl->vid, cl->n);
    ms_rng_seed(&cl->rng, c->p.seed, (uint64_t)index);
    double nrm[3];
    cell_centre(c, cl, nrm, NULL);
    cl->mass0 = cl->mass;
    double th = 2 * M_PI * ms_rng_uniform(&cl->rng);
    cl->e[0] = cl->e[1] = cl->e[2] = 0;
    tangent_dir(cl->e, nrm);
    rotate_about(cl->e, nrm, th);
    return MS_OK;
}

/* room in c->cell for one more cell */
static int room_for_one(ms_cells *c, ms_err *err)
{
    if (c->n == c->cap) {
        int cap = c->cap ? 2 * c->cap : 16;
        ms_cell *p = realloc(c->cell, (size_t)cap * sizeof *p);
        if (!p)
            return ms_err_set(err, MS_ERR_NOMEM, "out of memory for cells");
        c->cell = p;
        c->cap = cap;
    }
    return MS_OK;
}

int ms_cells_add_from(ms_cells *c, const double *phi_all, const int *cand, int ncand, ms_err *err)
{
    MS_TRY(room_for_one(c, err));
    MS_TRY(new_cell(c, &c->cell[c->n], c->n, phi_all, cand, NULL, ncand, err));
    c->n++;
    return MS_OK;
}

int ms_cells_add_values(ms_cells *c, const int *vid, const double *phi, int n, ms_err *err)
{
    MS_TRY(room_for_one(c, err));
    MS_TRY(new_cell(c, &c->cell[c->n], c->n, NULL, vid, phi, n, err));
    c->n++;
    return MS_OK;
}

/* de Gennes factor b = 1/(G + delta) and its derivative */
static void degennes(double phi, double delta, double *b, double *db)
{
    double q = 1 - phi * phi, G = 1.5 * fabs(q);
    double dG = q >= 0 ? -3 * phi : 3 * phi;
    *b = 1 / (G + delta);
    *db = -dG / ((G + delta) * (G + delta));
}

/* gradient of the P1 function u on fine triangle t (corner values u3) */
/* n x (x_{a+2} - x_{a+1}) for the corners a of triangle t: 2|T| times the
 * gradient of the hat function of corner a */
static void tri_basis(const ms_finemesh *fm, int t, double gr[3][3])
{
    const int *q = fm->mesh.f + 3 * t;
    const double *n = ms_fine_face_normal(fm, t);
    for (int a = 0; a < 3; ++a) {
        const double *x1 = fm->mesh.x + 3 * q[(a + 1) % 3], *x2 = fm->mesh.x + 3 * q[(a + 2) % 3];
        double e[3] = {x2[0] - x1[0], x2[1] - x1[1], x2[2] - x1[2]};
        gr[a][0] = n[1] * e[2] - n[2] * e[1];
        gr[a][1] = n[2] * e[0] - n[0] * e[2];
        gr[a][2] = n[0] * e[1] - n[1] * e[0];
    }
}

/* gradient of the P1 function with corner values u3 from tri_basis */
static void grad_from_basis(double gr[3][3], double A2, const double *u3, double *g)
{
    g[0] = g[1] = g[2] = 0;
    for (int a = 0; a < 3; ++a)
        for (int d = 0; d < 3; ++d)
            g[d] += u3[a] * gr[a][d] / A2;
}

static void tri_grad(const ms_finemesh *fm, int t, const double *u3, double *g)
{
    double gr[3][3];
    tri_basis(fm, t, gr);
    grad_from_basis(gr, 2 * ms_fine_face_area(fm, t), u3, g);
}

/* the phi of cell cl at its vertex k that the other cells see in their
 * interaction: phi^n, or (phi^n + phi^{n-1})/2 (ms_cell_params
 * interaction_sums; phi^n alone right after a support rebuild) */
static inline double interaction_phi(const ms_cells *c, const ms_cell *cl, int k)
{
    return c->p.interaction_sums == MS_INTERACTION_MEAN && cl->have_old
               ? 0.5 * (cl->phi[k] + cl->phi_old[k])
               : cl->phi[k];
}

/* the first k in [lo, n) with u[k] >= v (u ascending), n if none */
static long lower_bound_from(const int *u, long lo, long n, int v)
{
    long hi = n;
    while (lo < hi) {
        const long mid = lo + (hi - lo) / 2;
        if (u[mid] < v)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo;
}

/* the support vertices kr[0] <= k < kr[1] of cl that lie in [v0, v1) (vid
 * ascending) */
static void support_range(const ms_cell *cl, int v0, int v1, int kr[2])
{
    kr[0] = (int)lower_bound_from(cl->vid, 0, cl->n, v0);
    kr[1] = (int)lower_bound_from(cl->vid, kr[0], cl->n, v1);
}

/* this thread's share [*v0, *v1) of the fine vertices 0 .. nv - 1, an even
 * split (the whole range outside a parallel region) */
static void thread_vertex_range(int nv, int *v0, int *v1)
{
    int T = 1, t = 0;
#ifdef _OPENMP
    T = omp_get_num_threads();
    t = omp_get_thread_num();
#endif
    *v0 = (int)((long long)nv * t / T);
    *v1 = (int)((long long)nv * (t + 1) / T);
}

/* the interaction sums S1, S2 over all cells at t^n, at the vertices of
 * the held supports (the only ones read: each cell reads them at its own
 * support), so the cost follows the held cells, not the fine mesh.  In
 * parallel over ranges of fine vertices: each thread visits every cell in
 * ascending order but only its support vertices in the thread's range, so
 * every vertex sums its cells in the same order on any number of threads */
static void accumulate(ms_cells *c)
{
    const int nv = c->fm->mesh.nv;
#pragma omp parallel if (c->n > 8)
    {
        int v0, v1;
        thread_vertex_range(nv, &v0, &v1);
        for (int i = 0; i < c->n; ++i) {
            const ms_cell *cl = &c->cell[i];
            int kr[2];
            support_range(cl, v0, v1, kr);
            for (int k = kr[0]; k < kr[1]; ++k)
                c->S1[cl->vid[k]] = c->S2[cl->vid[k]] = 0;
        }
        for (int i = 0; i < c->n; ++i) {
            const ms_cell *cl = &c->cell[i];
            int kr[2];
            support_range(cl, v0, v1, kr);
            for (int k = kr[0]; k < kr[1]; ++k) {
                double f = interaction_phi(c, cl, k);
                c->S1[cl->vid[k]] += (f + 1) * (f + 1);
                c->S2[cl->vid[k]] += (f * f - 1) * (f * f - 1);
            }
        }
    }
}

/*
 * Transport weights.  On triangle T with velocity V (the tangential part of
 * the relative material velocity -u, u the mean of its corners' mesh
 * velocities, plus in the conservative form the self-propulsion v0 e) the
 * transport of u = phi + 1 contributes sum_b wg[a] u_b to row a, with
 * wg[a] = -|T|/3 (V . grad psi_a).  In the advective form the
 * self-propulsion instead contributes (v0 e . grad u, psi_a) = sum_b wc[b]
 * u_b to every row a of the triangle, wc[b] = |T|/3 (v0 e . grad psi_b).
 * With gr[a] = n x (edge opposite a) = 2|T| grad psi_a,
 * |T|/3 V . grad psi_a = V . gr[a] / 6, and gr[a] is normal to n, so the
 * normal parts of u and e drop out without a projection.
 *
 * A fine triangle t is a scaled copy of its macro triangle M (finemesh.h):
 * gr[a] = sigma 2^-L G_M[(a + s) % 3] with G_M the macro gradients, and the
 * mesh velocity, linear on M, has at t's centroid the mean u = sum_b beta_b
 * U_b of M's corner velocities U_b weighted by the centroid's barycentric
 * coordinates.  So u . gr[a] = sigma 2^-L sum_b beta_b (U_b . G_M[c]), and
 * the products U_b . G_M[c] are all that changes per step: nine numbers
 * per macro triangle (tri_geo), computed once per step on a moving surface
 * and zero on a fixed one.  Corner 2's weights are minus the sum of the
 * other two (the edges of a triangle sum to zero), so every triangle's
 * weights sum to zero exactly.
 */
#define TRI_GEO 9
static int transport_geometry(ms_cells *c, ms_err *err)
{
    const ms_finemesh *fm = c->fm;
    const int nfm = fm->nf_macro;
    if (!c->mesh_velocity && c->tri_geo_fixed)
        return MS_OK; /* a fixed surface: still what the last step computed */
    if (!c->tri_geo) {
        c->tri_geo = malloc((size_t)(nfm ? nfm : 1) * TRI_GEO * sizeof(double));
        if (!c->tri_geo)
            return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the transport weights");
    }
    const double *vel = c->mesh_velocity; /* macro vertex ids are fine vertex ids */
    for (int T = 0; T < nfm; ++T) {
        const double *G = fm->macro_geo + MS_FINE_GEO * T + MS_FG_GRAD;
        double *q = c->tri_geo + TRI_GEO * (size_t)T;
        for (int b = 0; b < 3; ++b) {
            const double *U = vel ? vel + 3 * fm->macro_f[3 * T + b] : NULL;
            for (int k = 0; k < 3; ++k)
                q[3 * b + k] =
                    U ? U[0] * G[3 * k] + U[1] * G[3 * k + 1] + U[2] * G[3 * k + 2] : 0.0;
        }
    }
    c->tri_geo_fixed = !vel;
    return MS_OK;
}

/* what the fine triangles of one macro triangle M share in a cell's
 * assembly (the support's triangles are sorted, so M changes rarely):
 * half the cotangents of M's corners, v0 e . G_M[k], and tri_geo of M */
typedef struct macro_frame {
    int M;
    double hcot[3], eG[3];
    const double *q;
} macro_frame;

static const int ROT3[3][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1}}; /* (a + s) % 3 */

static void macro_frame_set(const ms_cells *c, const ms_cell *cl, int M, macro_frame *f)
{
    const double *o = c->fm->macro_geo + MS_FINE_GEO * M, *G = o + MS_FG_GRAD, *e = cl->e;
    f->M = M;
    f->q = c->tri_geo ? c->tri_geo + TRI_GEO * (size_t)M : NULL; /* NULL: nothing moves */
    for (int k = 0; k < 3; ++k) {
        f->hcot[k] = 0.5 * o[MS_FG_COT + k];
        f->eG[k] = c->p.v0 * (e[0] * G[3 * k] + e[1] * G[3 * k + 1] + e[2] * G[3 * k + 2]);
    }
}

/* wg, wc of the fine triangle at position j of the frame's macro triangle
 * (see transport_geometry) */
static void tri_transport(const ms_cells *c, const macro_frame *f, int j, double wg[3],
                          double wc[3])
{
    const ms_finemesh *fm = c->fm;
    const int *r = ROT3[fm->sub_shift[j]];
    const double *q = f->q, *beta = fm->sub_bary + 3 * j, sc = fm->sub_scale[j];
    const int advective = c->p.propulsion == MS_PROPULSION_ADVECTIVE;
    double eg[3], ug[3];
    for (int a = 0; a < 2; ++a) {
        int k = r[a];
        ug[a] = sc * (beta[0] * q[k] + beta[1] * q[3 + k] + beta[2] * q[6 + k]);
        eg[a] = sc * f->eG[k];
    }
    ug[2] = -(ug[0] + ug[1]);
    eg[2] = -(eg[0] + eg[1]);
    for (int a = 0; a < 3; ++a) {
        wg[a] = (ug[a] - (advective ? 0.0 : eg[a])) / 6;
        wc[a] = advective ? eg[a] / 6 : 0.0;
    }
}

/* multigrid: coarsen supports down to about this many vertices; GMRES
 * iterations (V-cycles) before a step falls back to the LU path (a running
 * simulation needs about 11 at the default solver_rtol) */
#define MG_MIN_COARSE 64
#define MG_MAX_ITERATIONS 60

/* Levels of the cells' multigrid: coarsen while the coarse level keeps at
 * least one mesh point across the interface (h <= 4.16 eps).  Deeper
 * levels cannot represent the linearised double well of the interface
 * (anti-diffusive where W'' < 0), and their coarse corrections amplify a
 * few interface modes: measured on one relaxed cell at 4.4 points, the
 * V-cycle as a stationary iteration contracts with 3 levels (1.1 points on
 * the coarsest) and diverges by a factor 5-7.6 per cycle with 4 or 5. */
static int mg_levels(const ms_cells *c)
{
    double points = 4.16 * c->p.eps / c->fm->h;
    int l = 1;
    while (points >= 2.0 && l < MS_MG_MAX_LEVELS) {
        points /= 2;
        l++;
    }
    return l;
}

/* step `step` is cell i's slot for renewing its coarse levels */
static int renewal_slot(const ms_cells *c, int i, long step)
{
    return (step + i) % c->p.coarse_reuse == 0;
}

/* Whether cell cl's solve at step `step` (0 for the first) computes fresh
 * coarse levels.  They are kept for about coarse_reuse steps (cell_solve).
 * Each cell renews them at the steps of its own slot, (step + index) a
 * multiple of coarse_reuse, once they have served at least half that many
 * steps, and at the latest after coarse_reuse + 1: so after a restart or a
 * checkpoint, which set every cell up at once, the renewals spread evenly
 * over the steps (a quarter of the cells at each for coarse_reuse = 4)
 * instead of all cells renewing at every fourth step.  That evens out the
 * steps' costs, and at every step it leaves cells whose next solve keeps
 * nothing of their owner's, which another rank may then take ("Work
 * sharing").  A function of the cell's own history and the step only. */
static int levels_fresh(const ms_cells *c, const ms_cell *cl, long step)
{
    const int R = c->p.coarse_reuse;
    if (cl->mg.nlev == 0 || cl->mg_age > R)
        return 1;
    return renewal_slot(c, (int)(cl - c->cell), step) && 2 * cl->mg_age >= R;
}

typedef struct mg_ctx {
    ms_mg *mg;
    const ms_csr *A;
} mg_ctx;

static int mg_apply(void *ctx, double *z, const double *v, ms_err *err)
{
    mg_ctx *q = ctx;
    return ms_mg_apply(q->mg, q->A, z, v, err);
}

static int mg_apply_mul(void *ctx, double *z, double *Az, const double *v, ms_err *err)
{
    mg_ctx *q = ctx;
    return ms_mg_apply_mul(q->mg, q->A, z, Az, v, err);
}

/* the GMRES initial guess: this step's (phi, mu), interleaved */
static void initial_guess(const ms_cell *cl, double *x)
{
    for (int k = 0; k < cl->n; ++k) {
        x[2 * k] = cl->phi[k];
        x[2 * k + 1] = cl->mu[k];
    }
}

/*
 * The pattern of the cell's 2n system and the slots of its triangles, from
 * the local triangles alone: (k, l) whenever a local triangle has both
 * corners, every pair as a 2x2 block; row k holds the corners of the local
 * triangles around vertex k, sorted and unique, and a vertex without a
 * local triangle gets a diagonal block.  Built by the rank that solves the
 * cell, at its first solve after a support update: about 420 bytes per
 * support vertex that the halo of another rank's cells does not need.
 */
static int system_pattern(ms_cell *cl, ms_err *err)
{
    const int n = cl->n, nt = cl->nt, *ltri = cl->ltri;
    int rc = MS_OK;
    int *tptr = calloc((size_t)n + 1, sizeof(int)), *tat = malloc((size_t)(nt ? nt : 1) * 3 * sizeof(int));
    int *pptr = malloc(((size_t)n + 1) * sizeof(int)), *pcol = malloc((size_t)(nt ? nt : 1) * 9 * sizeof(int));
    int *ptr = malloc(((size_t)2 * n + 1) * sizeof(int)), *col = NULL;
    unsigned char *slot = malloc((size_t)(nt ? nt : 1) * 9);
    int *dslot = malloc((size_t)(n ? n : 1) * sizeof(int));
    int *at = malloc((size_t)(n ? n : 1) * sizeof(int));
    if (!tptr || !tat || !pptr || !pcol || !ptr || !slot || !dslot || !at)
        goto nomem;
    ms_vertex_faces(n, ltri, nt, tptr, tat); /* the local triangles at each local vertex */
    /* each vertex row: the corners of its triangles, once each (a marker,
     * the row's vertex index), sorted by insertion (about 7 per row) */
    int nu = 0, extra = 0;
    for (int k = 0; k < n; ++k)
        dslot[k] = -1; /* the marker until the slots below */
    for (int k = 0; k < n; ++k) {
        const int start = nu;
        pptr[k] = start;
        for (int p = tptr[k]; p < tptr[k + 1]; ++p)
            for (int a = 0; a < 3; ++a) {
                int l = ltri[3 * tat[p] + a], m = nu;
                if (dslot[l] == k)
                    continue;
                dslot[l] = k;
                nu++;
                while (m > start && pcol[m - 1] > l) { /* insertion sort of a short row */
                    pcol[m] = pcol[m - 1];
                    m--;
                }
                pcol[m] = l;
            }
        extra += nu == start; /* no local triangle: the diagonal block alone */
    }
    pptr[n] = nu;
    if (!(col = malloc(((size_t)nu + (size_t)extra) * 4 * sizeof(int))))
        goto nomem;
    ptr[0] = 0;
    for (int k = 0; k < n; ++k) {
        const int hasdiag = pptr[k + 1] > pptr[k]; /* k is a corner of each of its triangles */
        for (int r = 0; r < 2; ++r) {
            int row = 2 * k + r, q = ptr[row];
            if (!hasdiag) {
                col[q++] = 2 * k;
                col[q++] = 2 * k + 1;
            }
            for (int jj = pptr[k]; jj < pptr[k + 1]; ++jj) {
                col[q++] = 2 * pcol[jj];
                col[q++] = 2 * pcol[jj] + 1;
            }
            ptr[row + 1] = q;
        }
    }
    /* the matrix takes the pattern's arrays as they are (no copy), values
     * zero */
    ms_csr A = {.n = 2 * n, .nnz = ptr[2 * n], .ptr = ptr, .col = col};
    if (!(A.val = calloc((size_t)(A.nnz > 0 ? A.nnz : 1), sizeof(double))))
        goto nomem;
    ptr = NULL;
    col = NULL;
    /* the block of corners (a, b) within corner a's vertex row (its
     * (phi row, phi col) entry at ptr[2 la] + 2 q, q the position of b in
     * a's block row pcol, a short sorted list); rows 2k and 2k + 1 share
     * their column list, so the (mu row, phi col) entry is the same
     * position in row 2k + 1.  A byte each: a vertex row holds a block per
     * neighbour and itself, about 7 (checked below 256) */
    for (int k = 0; k < n; ++k) {
        int q = 0; /* a vertex without local triangle: its diagonal block alone */
        while (pptr[k] + q < pptr[k + 1] && pcol[pptr[k] + q] != k)
            q++;
        dslot[k] = A.ptr[2 * k] + 2 * q;
    }
    /* row by row: each column's position q in row la (at[], scratch), then
     * the triangles at la, at each corner a that is la: every corner b of
     * them is in the row.  A position above 255 does not fit a byte: only in a
     * row longer than 256, whose last position some triangle uses */
    int wide = 0;
    for (int la = 0; la < n; ++la) {
        const int r0 = pptr[la], len = pptr[la + 1] - r0;
        wide |= len > 256;
        for (int q = 0; q < len; ++q)
            at[pcol[r0 + q]] = q;
        for (int p = tptr[la]; p < tptr[la + 1]; ++p) {
            const int t = tat[p], *c3 = ltri + 3 * t;
            for (int a = 0; a < 3; ++a) /* every corner that is la */
                if (c3[a] == la)
                    for (int b = 0; b < 3; ++b)
                        slot[9 * t + 3 * a + b] = (unsigned char)at[c3[b]];
        }
    }
    if (wide) {
        ms_csr_free(&A);
        rc = ms_err_set(err, MS_ERR_INTERNAL, "a cell's fine vertex with more than 255 neighbours");
        goto done;
    }
    ms_csr_free(&cl->A);
    free(cl->slot);
    free(cl->dslot);
    cl->A = A;
    cl->slot = slot;
    cl->dslot = dslot;
    slot = NULL;
    dslot = NULL;
    goto done;
nomem:
    rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for a cell matrix");
done:
    free(at);
    free(tptr);
    free(tat);
    free(pptr);
    free(pcol);
    free(ptr);
    free(col);
    free(slot);
    free(dslot);
    return rc;
}

/* the current phi and mu become the old ones (phi_old, mu_old) by a swap
 * of the arrays, which are of the support's size each: the caller then
 * writes every entry of phi and mu */
static void swap_old(ms_cell *cl)
{
    double *t = cl->phi_old;
    cl->phi_old = cl->phi;
    cl->phi = t;
    t = cl->mu_old;
    cl->mu_old = cl->mu;
    cl->mu = t;
    cl->have_old = 1;
}

/* One step of cell cl (0, 1: phi left the range, see MS_CELL_PHI_LIMIT, or
 * an error code): the interaction sums S1, S2 at its support vertices from
 * c (sums NULL), or as sums[k], sums[n + k] at its k-th vertex (a cell
 * solved for another rank, "Work sharing"). */
static int cell_solve(const ms_cells *c, ms_cell *cl, double dt, int convex, const double *sums,
                      double *work, ms_gmres_ws *ws, ms_mg_compact *cq, ms_mg_scratch *msc,
                      ms_err *err)
{
    const ms_cell_params *p = &c->p;
    const ms_finemesh *fm = c->fm;
    const int n = cl->n;
    double *rhs = work, *x = work + 2 * n, *g = work + 4 * n, *bn = work + 5 * n,
           *dbn = work + 6 * n, *wadv = work + 7 * n, *lin = work + 8 * n, *dir = work + 9 * n;
    /* linearisation point of the nonlinear coefficients: phi^n (default), or
     * the extrapolation 2 phi^n - phi^{n-1}.  With phi^n the lag of b and W''
     * behind a moving interface slows a free cell to 0.39 v0 at tau = 0.005
     * (0.75 v0 at tau = 0.001); the extrapolation restores 0.97 v0 but makes
     * the relaxation of packings unstable (energy grows, blow-up in ~40
     * steps), so it is off by default: an open problem (docs/model.md) */
    for (int k = 0; k < n; ++k) {
        double f = cl->phi[k];
        if (p->extrapolate && cl->have_old) {
            f = 2 * cl->phi[k] - cl->phi_old[k];
            f = f > 1 ? 1 : f < -1 ? -1 : f; /* stay in the physical range */
        }
        lin[k] = f;
    }
    const int mult = p->mu_form == MS_MU_MULTIPLIED;
    if (cl->A.n != 2 * n) { /* its time is part of the set-up (t_factor) */
        const double tp = now();
        MS_TRY(system_pattern(cl, err));
        cl->t_factor += now() - tp;
    }
    ms_csr *A = &cl->A;
    double ta = now();
    ms_csr_zero(A);
    memset(g, 0, (size_t)n * sizeof(double));
    memset(wadv, 0, (size_t)n * sizeof(double));
    for (int k = 0; k < n; ++k)
        degennes(lin[k], p->delta, &bn[k], &dbn[k]);
    /* what the form needs: |grad phi|^2 only in the full form, the mean b
     * of a triangle only where the mu row is not multiplied through by g,
     * the transport only when the surface or the cell moves */
    const int need_grad = p->mu_form == MS_MU_FULL;
    const int moving = c->mesh_velocity || p->v0 != 0;
    const double ec = p->eps / p->Ca;
    macro_frame frame = {.M = -1};
    for (int t = 0; t < cl->nt; ++t) {
        int tt = cl->tri[t];
        const int *lq = cl->ltri + 3 * t;
        const unsigned char *sl = cl->slot + 9 * t;
        if (need_grad) {
            double basis[3][3], area = ms_fine_face_area(fm, tt), gr[3];
            tri_basis(fm, tt, basis);
            double u3[3] = {lin[lq[0]], lin[lq[1]], lin[lq[2]]};
            grad_from_basis(basis, 2 * area, u3, gr);
            double g2 = gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2];
            for (int a = 0; a < 3; ++a)
                g[lq[a]] += area / 3 * g2;
        }
        double cm = mult ? ec : ec * (bn[lq[0]] + bn[lq[1]] + bn[lq[2]]) / 3; /* eps/Ca (b_T) */
        /* stiffness entries from cotangents: S_ab = -cot_k / 2 (k the third
         * corner), S_aa the negated sum of its row */
        const int M = ms_fine_face_of(fm, tt), j = ms_fine_sub(fm, tt);
        if (M != frame.M)
            macro_frame_set(c, cl, M, &frame);
        const int *rot = ROT3[fm->sub_shift[j]];
        double w0 = frame.hcot[rot[0]], w1 = frame.hcot[rot[1]], w2 = frame.hcot[rot[2]];
        double S[3][3] = {{w1 + w2, -w2, -w1}, {-w2, w0 + w2, -w0}, {-w1, -w0, w0 + w1}};
        /* transport of u = phi + 1 in conservative form, -(u V, grad psi_a)
         * = -sum_b |T|/3 (V . grad psi_a) u_b, with the velocity V on this
         * triangle the relative material velocity w = -(tangential part of
         * the mesh velocity) plus the self-propulsion v0 e (tangential part);
         * in the advective form the self-propulsion comes as wc[b] instead */
        double wg[3] = {0, 0, 0}, wc[3] = {0, 0, 0};
        if (moving) {
            tri_transport(c, &frame, j, wg, wc);
            for (int a = 0; a < 3; ++a)
                wadv[lq[a]] += 3 * wg[a]; /* the constant part of u = phi + 1: right-hand side */
        }
        for (int a = 0; a < 3; ++a) {
            const int row = 2 * lq[a], mu_off = A->ptr[row + 1] - A->ptr[row];
            for (int b = 0; b < 3; ++b) {
                int pp = A->ptr[row] + 2 * sl[3 * a + b], mp = pp + mu_off;
                if (moving)
                    A->val[pp] += wg[a] + wc[b]; /* (phi row, phi col) */
                A->val[pp + 1] += S[a][b];       /* (phi row, mu col) */
                A->val[mp] -= cm * S[a][b];      /* (mu row, phi col) */
            }
        }
    }
    for (int k = 0; k < n; ++k) {
        double m = cl->mloc[k];
        /* the diagonal block (pp, pm / mp, mm): row 2k + 1 has row 2k's columns */
        int dpp = cl->dslot[k], dmp = A->ptr[2 * k + 1] + (dpp - A->ptr[2 * k]), dmm = dmp + 1;
        if (m <= 0) { /* vertex without triangle: keep phi, mu = 0 */
            A->val[dpp] = 1;
            A->val[dmm] = 1;
            rhs[2 * k] = cl->phi[k];
            rhs[2 * k + 1] = 0;
            continue;
        }
        double f = lin[k], gk = g[k] / m, fn = cl->phi[k];
        double W = 0.25 * (1 - f * f) * (1 - f * f), W1 = f * f * f - f, W2 = 3 * f * f - 1;
        if (convex && W2 < 0)
            W2 = 0; /* the concave part of W explicit */
        const double fs = interaction_phi(c, cl, k); /* this cell's own part of S1, S2 */
        double s1 = (sums ? sums[k] : c->S1[cl->vid[k]]) - (fs + 1) * (fs + 1);
        double s2 = (sums ? sums[n + k] : c->S2[cl->vid[k]]) - (fs * fs - 1) * (fs * fs - 1);
        if (s1 < 0)
            s1 = 0;
        if (s2 < 0)
            s2 = 0;
        A->val[dpp] += m / dt;
        /* (m_new (phi^{n+1} + 1) - m_old (phi^n + 1))/tau + w-advection of (phi + 1) */
        rhs[2 * k] = (cl->mold[k] * (fn + 1) - m) / dt - wadv[k];
        double inter = 4 * p->a_rep * s1 / p->In - 0.5 * p->a_att * f * (f * f - 1) * s2 / p->In;
        if (mult) { /* the mu row multiplied by g = 1/b = G + delta */
            double gk_ = 1 / bn[k];
            A->val[dmm] += m * gk_;
            A->val[dmp] -= m * (W2 / (p->eps * p->Ca) + gk_ * 4 * p->a_rep * s1 / p->In);
            rhs[2 * k + 1] = m * ((W1 - W2 * f) / (p->eps * p->Ca) + gk_ * inter);
            continue;
        }
        A->val[dmm] += m;
        A->val[dmp] -= m * (bn[k] * W2 / (p->eps * p->Ca) + 4 * p->a_rep * s1 / p->In);
        double gpart = p->mu_form == MS_MU_FULL ? 0.5 * p->eps * gk : W / p->eps;
        rhs[2 * k + 1] = m * (bn[k] * (W1 - W2 * f) / (p->eps * p->Ca) +
                              dbn[k] * (W / p->eps + gpart) / p->Ca + inter);
    }
    double tb = now();
    cl->t_assemble += tb - ta;
    /* GMRES preconditioned with the factorisation of an earlier step (the
     * same renewal rule as the surface step: refactor when this step's
     * solves exceed the average cost per step since the last
     * factorisation); the old (phi, mu) is the initial guess */
    initial_guess(cl, x);
    int need = !cl->lu.numeric || cl->lu.n != A->n || cl->lu_dt != dt || cl->lu_age >= 100;
    if (p->solver == MS_CELL_SOLVER_MULTIGRID) {
        /* a V-cycle on the support's refinement levels (multigrid.c), set up
         * for this step's matrix; if it fails to converge (seen only on
         * rough starts: corners of the random Voronoi start at 4.4 points,
         * where the Newton-linearised double well is anti-diffusive) or
         * meets a singular block, this step goes to the LU path below */
        ms_err e2;
        int rc = MS_OK;
        /* the coarse levels and the coarsest factorisation are kept for
         * coarse_reuse steps (only level 0's smoother follows A): with
         * interaction_sums = mean the cells' matrices change little from
         * step to step, and at N = 92 the V-cycles per step stay within 1 %
         * for 4 steps (docs/performance.md, session 11).  A step that fails
         * with kept levels (a singular block, or GMRES not converging) is
         * redone once with fresh ones before the LU path. */
        for (int fresh = levels_fresh(c, cl, c->step);; fresh = 1) {
            double tf = now();
            /* fresh levels keep nothing of earlier steps but the hierarchy's
             * structure (a function of the support alone): also the coarsest
             * level's symbolic analysis is redone, as after a new set-up, so
             * that the cell may change owner at this step (migrate) */
            if (fresh && cl->mg.nlev > 0)
                ms_lu_free(&cl->mg.lu);
            cl->full_setup |= cl->mg.nlev == 0;
            if (cl->mg.nlev == 0)
                rc = ms_mg_setup(&cl->mg, fm, cl->vid, n, A, MG_MIN_COARSE, mg_levels(c), &e2);
            /* the cycles' scratch from this thread's (multigrid.h), lent
             * through the numeric phase and the solve */
            if (rc == MS_OK && msc)
                rc = ms_mg_lend(&cl->mg, msc, &e2);
            if (rc == MS_OK)
                rc = fresh ? ms_mg_numeric(&cl->mg, A, &e2) : ms_mg_numeric_fine(&cl->mg, A, &e2);
            cl->mg_age = rc == MS_OK ? (fresh ? 1 : cl->mg_age + 1) : 0;
            /* the sweeps of level 0 read a compact copy of A in this thread's
             * buffer (multigrid.h): fewer bytes per sweep, no memory per cell */
            int compact = rc == MS_OK && cq ? ms_mg_compact_build(cq, &cl->mg, A, &e2) : 1;
            if (compact < 0)
                rc = compact;
            cl->t_factor += now() - tf;
            if (rc != MS_OK)
                ms_mg_return(&cl->mg);
            if (rc == MS_ERR_NOMEM)
                return ms_err_set(err, rc, "%s", e2.msg);
            if (rc != MS_OK) { /* a singular block: with kept levels, try fresh ones */
                if (fresh)
                    break;
                rc = MS_OK;
                continue;
            }
            cl->n_mg_setup += fresh;
            mg_ctx q = {&cl->mg, A};
            ms_precond M = {mg_apply, &q, mg_apply_mul};
            long s0 = ws->n_solves;
            int its = 0;
            double tg = now();
            cl->mg.l0 = compact == MS_OK ? cq : NULL;
            /* GMRES starts from x^n moved along x^n - x^{n-1} to the least
             * residual (ms_gmres_ws.dir).  With interaction_sums = tn the
             * touching interfaces alternate from step to step (docs/model.md)
             * and alpha lands near -1: 9.2 instead of 10.3 V-cycles per cell
             * and step at N = 92 */
            if (cl->have_old) {
                for (int k = 0; k < n; ++k) {
                    dir[2 * k] = cl->phi[k] - cl->phi_old[k];
                    dir[2 * k + 1] = cl->mu[k] - cl->mu_old[k];
                }
                ws->dir = dir;
            }
            rc = ms_gmres_prec(A, &M, rhs, x, p->solver_rtol, MG_MAX_ITERATIONS, &its, ws, &e2);
            ws->dir = NULL;
            cl->mg.l0 = NULL;
            ms_mg_return(&cl->mg);
            cl->t_gmres += now() - tg;
            cl->n_solves += ws->n_solves - s0;
            if (rc == MS_OK)
                goto solved;
            if (fresh)
                break;
            initial_guess(cl, x);
            rc = MS_OK;
        }
        cl->n_mg_fallback++;
        initial_guess(cl, x);
    }
    for (int attempt = 0; attempt < 2; ++attempt) {
        if (need) {
            cl->lu.use_amd = 1; /* reentrant: cells are factorised in parallel */
            double tf = now();
            MS_TRY(ms_lu_factor(&cl->lu, A, err));
            cl->t_factor += now() - tf;
            cl->lu_dt = dt;
            cl->lu_age = 0;
            cl->lu_cost = cl->lu.factor_over_solve;
            cl->n_factor++;
        }
        long s0 = ws->n_solves;
        int its = 0;
        double tg = now();
        int rc = ms_gmres(A, &cl->lu, A, rhs, x, p->solver_rtol, 40, &its, ws, err);
        cl->t_gmres += now() - tg;
        if (rc < 0)
            return rc;
        double used = (double)(ws->n_solves - s0);
        cl->n_solves += (long)used;
        if (rc == MS_OK) {
            cl->lu_age++;
            cl->lu_cost += used;
            if (cl->lu_age >= 2 && used > cl->lu_cost / cl->lu_age)
                cl->lu_age = 100; /* refactor next step */
            break;
        }
        if (need)
            return ms_err_set(err, MS_ERR_SOLVE, "cell system did not converge with a fresh "
                                                 "factorisation");
        need = 1;
        initial_guess(cl, x);
    }
    /* the factors of a step that multigrid left to the LU path go at once:
     * in every run measured a cell's next fallback found its support
     * rebuilt or its factors otherwise stale (factorisations = fallbacks),
     * so keeping them only added one LU per such cell to the start-up's
     * memory peak (about 28 MB per cell at the N = 92 cell size and 4
     * points) */
    if (p->solver == MS_CELL_SOLVER_MULTIGRID)
        ms_lu_free(&cl->lu);
solved:
    /* The exact discrete solution conserves sum_k m_k (phi_k + 1) (the
     * stiffness columns sum to zero, and so do the transport rows): the
     * iterative solve leaves a defect of the size of its residual,
     * tau sum_k r_k.  Remove it by one constant shift on the interface band
     * |phi| < 0.9, so the mass balance holds to round-off independently of
     * the solver tolerance. */
    double defect = 0, band = 0;
    for (int k = 0; k < n; ++k) {
        defect += cl->mloc[k] * (x[2 * k] + 1) - cl->mold[k] * (cl->phi[k] + 1);
        if (fabs(x[2 * k]) < 0.9)
            band += cl->mloc[k];
    }
    double shift = band > 0 ? -defect / band : 0;
    for (int k = 0; k < n; ++k) /* out of the physical range: leave phi^n, say so */
        if (!isfinite(x[2 * k]) || fabs(x[2 * k]) > MS_CELL_PHI_LIMIT) {
            cl->bad_value = x[2 * k];
            cl->bad_vertex = cl->vid[k];
            return 1;
        }
    swap_old(cl); /* phi^n, mu^n become the old ones; every entry of phi, mu is written */
    for (int k = 0; k < n; ++k) {
        cl->phi[k] = x[2 * k] + (fabs(x[2 * k]) < 0.9 ? shift : 0.0);
        cl->mu[k] = x[2 * k + 1];
    }
    memcpy(cl->mold, cl->mloc, (size_t)n * sizeof(double));
    return MS_OK;
}

/* does the cell need a new support? (phi > -1 + 1e-3 far from its core) */
static int needs_rebuild(const ms_cells *c, const ms_cell *cl)
{
    /* in one pass over the support: the floor of the inner band
     * (core_level; hop <= margin/2 there is 2 hop <= margin) and the
     * largest phi beyond it */
    const int lim = c->p.margin / 2;
    double fl = INFINITY, top = -INFINITY;
    for (int k = 0; k < cl->n; ++k) {
        const double f = cl->phi[k];
        if (cl->hop[k] > lim) {
            if (f > top)
                top = f;
        } else if (f + 1 < fl) {
            fl = f + 1;
        }
    }
    return top > -1 + level_of_floor(fl);
}

static double support_mass(const ms_cell *cl)
{
    double s = 0;
    for (int k = 0; k < cl->n; ++k)
        s += cl->mloc[k] * (cl->phi[k] + 1);
    return s;
}

/*
 * A rebuilt support has other triangles: the lumped mass of former edge
 * vertices grows, and a dropped vertex takes its phi + 1 (below the core
 * level) with it, so sum m_k (phi_k + 1) changes by ~1e-5 relative or
 * less.  Restore it exactly by shifting phi by one constant on the
 * interface band |phi| < 0.9, so the cell's area is conserved to round-off.
 */
static int rebuild(const ms_cells *c, ms_support_scratch *sc, ms_cell *cl, ms_err *err)
{
    double before = support_mass(cl), level = core_level(cl, c->p.margin);
    double *phi_all = sc->scatter_phi, *mu_all = sc->scatter_mu;
    const int n_old = cl->n;
    int *old = malloc((size_t)(n_old ? n_old : 1) * sizeof(int));
    if (!old)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory rebuilding a support");
    memcpy(old, cl->vid, (size_t)n_old * sizeof(int));
    /* the scatter arrays hold -1 and 0 everywhere between rebuilds; the
     * new core lies inside the old support, so only its vertices need
     * setting, scanning and (after the build) resetting */
    for (int k = 0; k < n_old; ++k) {
        phi_all[old[k]] = cl->phi[k];
        mu_all[old[k]] = cl->mu[k];
    }
    int rc = build_support(c, sc, cl, phi_all, mu_all, level, old, NULL, n_old, err);
    for (int k = 0; k < n_old; ++k) {
        phi_all[old[k]] = -1.0;
        mu_all[old[k]] = 0.0;
    }
    free(old);
    MS_TRY(rc);
    double after = support_mass(cl), band = 0;
    for (int k = 0; k < cl->n; ++k)
        if (fabs(cl->phi[k]) < 0.9)
            band += cl->mloc[k];
    if (band > 0)
        for (int k = 0; k < cl->n; ++k)
            if (fabs(cl->phi[k]) < 0.9)
                cl->phi[k] += (before - after) / band;
    cl->support_updates++;
    return MS_OK;
}

/*
 * Owners of the cells in a distributed run (par.h): a recursive coordinate
 * bisection of the cells' centres of mass, so that each rank's cells form
 * a compact patch and its halo (the cells whose supports meet its own) is
 * a thin rim around it.  The cells are split along the axis of the
 * largest extent of their centres (ties of coordinates: lower index) at
 * the point where the weight on each side is nearest its ranks' share,
 * recursively down to one rank.  The weight is the running mean of the
 * cell's measured solve seconds once every cell has one (migrate), else
 * its support size.  Every rank has the same data, so all compute the
 * same table; and it is computed only where no cell keeps solver state
 * (the first step, after ms_cells_reset_solvers), so the results do not
 * depend on it.
 */
typedef struct weight_key {
    double x; /* the coordinate of the split */
    int i;
} weight_key;

static int cmp_key(const void *a, const void *b)
{
    const weight_key *p = a, *q = b;
    if (p->x != q->x)
        return p->x < q->x ? -1 : 1;
    return (p->i > q->i) - (p->i < q->i);
}

static void bisect(ms_cells *c, const double *w, int *idx, weight_key *key, int n, int r0, int np)
{
    if (np <= 1 || n <= 1) {
        for (int q = 0; q < n; ++q)
            c->owner[idx[q]] = r0;
        return;
    }
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int q = 0; q < n; ++q)
        for (int d = 0; d < 3; ++d) {
            lo[d] = fmin(lo[d], c->cell[idx[q]].com[d]);
            hi[d] = fmax(hi[d], c->cell[idx[q]].com[d]);
        }
    int ax = 0;
    for (int d = 1; d < 3; ++d)
        if (hi[d] - lo[d] > hi[ax] - lo[ax])
            ax = d;
    double total = 0;
    for (int q = 0; q < n; ++q) {
        key[q].x = c->cell[idx[q]].com[ax];
        key[q].i = idx[q];
        total += w[idx[q]];
    }
    qsort(key, (size_t)n, sizeof *key, cmp_key);
    for (int q = 0; q < n; ++q)
        idx[q] = key[q].i;
    const int nl = np / 2;
    const double target = total * nl / np;
    /* the prefix (at least one cell on each side) whose weight is nearest the target */
    int cut = 1;
    double acc = w[idx[0]], best = fabs(acc - target);
    for (int q = 1; q < n - 1; ++q) {
        acc += w[idx[q]];
        if (fabs(acc - target) < best) {
            best = fabs(acc - target);
            cut = q + 1;
        }
    }
    bisect(c, w, idx, key, cut, r0, nl);
    bisect(c, w, idx + cut, key, n - cut, r0 + nl, np - nl);
}

static int balance(ms_cells *c, ms_err *err)
{
    const int P = ms_par_size();
    free(c->owner);
    c->owner = calloc((size_t)(c->n ? c->n : 1), sizeof(int));
    weight_key *key = malloc((size_t)(c->n ? c->n : 1) * sizeof *key);
    double *w = malloc((size_t)(c->n ? c->n : 1) * sizeof(double));
    int *idx = malloc((size_t)(c->n ? c->n : 1) * sizeof(int));
    if (!c->owner || !key || !w || !idx) {
        free(key);
        free(w);
        free(idx);
        c->owner_n = 0;
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the cell owners");
    }
    int measured = c->n > 0;
    for (int i = 0; i < c->n; ++i)
        measured &= c->cell[i].cost > 0;
    for (int i = 0; i < c->n; ++i) {
        w[i] = measured ? c->cell[i].cost : (double)c->cell[i].size;
        idx[i] = i;
    }
    bisect(c, w, idx, key, c->n, 0, P);
    c->owner_n = c->n;
    free(key);
    free(w);
    free(idx);
    return MS_OK;
}

/* the balls of two cells' supports (halo) intersect */
static int spheres_meet(const ms_cell *a, const ms_cell *b)
{
    double d2 = 0;
    for (int k = 0; k < 3; ++k)
        d2 += (a->sphere[k] - b->sphere[k]) * (a->sphere[k] - b->sphere[k]);
    double r = (a->sphere[3] + b->sphere[3]) * (1 + 1e-9) + 1e-12;
    return d2 <= r * r;
}

/* a cell without solver state: no multigrid levels, no factorisation */
static void cell_reset_solver(ms_cell *cl)
{
    ms_lu_free(&cl->lu);
    ms_mg_free(&cl->mg);
    cl->lu.use_amd = 1;
    cl->lu_age = 0;
    cl->lu_cost = 0;
    cl->lu_dt = 0;
}

/*
 * A cell's seconds at a step, in units of its running mean (cl->cost), by
 * what its solve sets up: measured at N = 92 on 2 ranks (docs/performance.md,
 * sessions 21 and 25), 0.92 with kept coarse levels, 1.22 with fresh ones;
 * 2.12 with a whole new hierarchy, its system pattern included (median of
 * 64 such solves in 40 steps, 1.88-3.14 from the 10th to the 90th
 * percentile; session 24): after a support update, after a move, and on a
 * rank that takes the cell for one step (work sharing).
 */
#define COST_KEPT 0.92
#define COST_FRESH 1.22
#define COST_WHOLE 2.12

/* the unit of the seconds cl's solve just took (its t_step): fresh coarse
 * levels (age 1 after the solve) or kept ones */
static double cost_unit_done(const ms_cells *c, const ms_cell *cl)
{
    return c->p.solver == MS_CELL_SOLVER_MULTIGRID && cl->mg_age == 1 ? COST_FRESH : COST_KEPT;
}

/*
 * Load balance during a distributed run.  The cells' costs differ at equal
 * support size (at N = 92 the cells of one rank needed 10-20 % more solve
 * seconds than the other's in every step), and a rank's speed can differ
 * too, so the owners' measured seconds decide: every rank keeps each
 * cell's running mean (weight 1/4 on the last step) of the thread-seconds
 * its owner shared after the support updates, each divided by its step's
 * unit (kept or fresh coarse levels: cost_unit_done; steps that set up a
 * whole new hierarchy left out).  What is balanced is the time of the next
 * H = coarse_reuse steps (at least 2, at most 16): J = sum over those steps
 * of the most loaded rank's predicted seconds, where a cell costs
 * COST_WHOLE times its mean at the next step if it sets up a whole new
 * hierarchy there (its support was just updated, or it moves), COST_FRESH
 * at the steps where it renews its coarse levels (the next one from its
 * owner's flag, the later ones from its slot, levels_fresh) and COST_KEPT
 * at the others.  So a move pays for its set-up out of the balance it
 * brings over H steps.  With the next step alone and one cost per cell,
 * a rank renewing 15 cells' levels against the other's 10 looked 15 ms
 * more loaded at that step, and 7 cells moved in 22 steps; the ranks'
 * ends were 15-18 ms apart on average in steps of 0.31 s, against 10-14 ms
 * with 1-4 moves now (session 25).  While a
 * move lowers J by more than migrate_gap of the mean load of a rank and
 * step, the movable cell of the rank with the largest load over the H
 * steps that lowers J most goes to the rank with the smallest (a cell on
 * the rim of the receiving patch first; at most MIGRATE_MAX per step;
 * with migrate_gap < 0, for the tests, a cell moves at every chance; with
 * migrate_gap >= 1 none moves).  A cell is movable when its next solve
 * starts from nothing its owner keeps:
 * fresh multigrid levels (rebuilt from its support, which the new owner
 * holds or receives, "Halo") and no LU -- every cell whose support was
 * updated, at no extra cost.  Its old owner drops its solver state, and
 * the new owner's first solve is the one the old owner would have done, so
 * a move changes no bit of the results.  All ranks compute the same moves
 * from the same numbers.
 */
#define MIGRATE_MAX 8
#define MIGRATE_HORIZON_MAX 16

/* the running mean of a cell's seconds (weight 1/4 on the last step) */
static void cost_update(ms_cell *cl)
{
    if (cl->t_step > 0)
        cl->cost = cl->cost > 0 ? 0.75 * cl->cost + 0.25 * cl->t_step : cl->t_step;
}

static int migrate_horizon(const ms_cells *c)
{
    const int R = c->p.coarse_reuse;
    return R < 2 ? 2 : R > MIGRATE_HORIZON_MAX ? MIGRATE_HORIZON_MAX : R;
}

/* cell i's expected seconds at the k-th step from now (k = 1: the next),
 * with its owner now (a move sets up a whole new hierarchy at k = 1) */
static double cost_ahead(const ms_cells *c, int i, int k, int moved)
{
    const ms_cell *cl = &c->cell[i];
    double f;
    if (k == 1)
        f = cl->setup_due || moved ? COST_WHOLE : cl->movable ? COST_FRESH : COST_KEPT;
    else
        f = c->p.solver == MS_CELL_SOLVER_MULTIGRID && renewal_slot(c, i, c->step + k)
                ? COST_FRESH
                : COST_KEPT;
    return f * cl->cost;
}

static void migrate(ms_cells *c)
{
    const int P = ms_par_size(), me = ms_par_rank(), H = migrate_horizon(c);
    double *load = malloc((size_t)P * H * sizeof(double)), *others = malloc(H * sizeof(double));
    long ok = load && others;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN); /* no memory on one rank: no move on any */
    if (!ok) {
        free(load);
        free(others);
        return;
    }
    for (int i = 0; i < c->n; ++i)
        cost_update(&c->cell[i]);
    const int always = c->p.migrate_gap < 0; /* tests: every chance, even one that widens it */
    for (int moves = 0; moves < MIGRATE_MAX && c->p.migrate_gap < 1; ++moves) {
        /* load[r H + k - 1]: rank r's predicted seconds k steps ahead */
        for (int q = 0; q < P * H; ++q)
            load[q] = 0;
        for (int i = 0; i < c->n; ++i)
            for (int k = 1; k <= H; ++k)
                load[c->owner[i] * H + k - 1] += cost_ahead(c, i, k, 0);
        int hi = 0, lo = 0;
        double mean = 0, tot_hi = -1, tot_lo = 0;
        for (int r = 0; r < P; ++r) {
            double tot = 0;
            for (int k = 0; k < H; ++k)
                tot += load[r * H + k];
            mean += tot / ((double)P * H);
            if (tot > tot_hi) {
                hi = r;
                tot_hi = tot;
            }
            if (r == 0 || tot < tot_lo) {
                lo = r;
                tot_lo = tot;
            }
        }
        if (hi == lo)
            hi = (lo + 1) % P;
        /* J now, and the most loaded of the other ranks at each step */
        double J = 0;
        for (int k = 0; k < H; ++k) {
            others[k] = 0;
            for (int r = 0; r < P; ++r)
                if (r != hi && r != lo && load[r * H + k] > others[k])
                    others[k] = load[r * H + k];
            J += fmax(others[k], fmax(load[hi * H + k], load[lo * H + k]));
        }
        /* a cell on the rim of lo's patch (its ball meets one of lo's cells'),
         * so that the patches stay compact; among those, the one that lowers
         * J most */
        int best = -1, best_rim = 0;
        double best_J = 0;
        for (int i = 0; i < c->n; ++i) {
            const ms_cell *cl = &c->cell[i];
            if (c->owner[i] != hi || !cl->movable || !(always || cl->cost > 0))
                continue;
            double Jm = 0;
            for (int k = 1; k <= H; ++k) {
                const double a = load[hi * H + k - 1] - cost_ahead(c, i, k, 0),
                             b = load[lo * H + k - 1] + cost_ahead(c, i, k, 1);
                Jm += fmax(others[k - 1], fmax(a, b));
            }
            if (!always && !(Jm < J - c->p.migrate_gap * mean))
                continue;
            int rim = 0;
            for (int j = 0; j < c->n && !rim && c->spheres_valid; ++j)
                rim = c->owner[j] == lo && spheres_meet(cl, &c->cell[j]);
            if (best < 0 || rim > best_rim || (rim == best_rim && Jm < best_J)) {
                best = i;
                best_rim = rim;
                best_J = Jm;
            }
        }
        if (best < 0)
            break;
        ms_cell *cl = &c->cell[best];
        if (me == hi || me == lo) /* nothing of the old owner's solver goes along */
            cell_reset_solver(cl);
        cl->movable = 0;
        cl->setup_due = 1;
        c->owner[best] = lo;
        c->n_moves++;
    }
    free(load);
    free(others);
}

/*
 * The lowest failing cell over the ranks (bad < 0: none here) and its
 * message, from its owner, which meets the failure too: every rank that
 * holds a cell computes the same from the same data.  rc and err are the
 * same on every rank afterwards.  One allreduce, and a broadcast only when
 * some cell failed.
 */
static int agree_failure(const ms_cells *c, int bad, int rc, const char *msg, long *first_out,
                         ms_err *err)
{
    long first = bad >= 0 ? bad : c->n;
    ms_par_allreduce(&first, 1, MS_PAR_MIN);
    *first_out = first;
    if (first >= c->n)
        return MS_OK;
    struct {
        int rc;
        char msg[sizeof err->msg];
    } f;
    memset(&f, 0, sizeof f);
    const int root = c->owner ? c->owner[first] : 0;
    if (ms_par_rank() == root) {
        f.rc = rc < 0 ? rc : MS_ERR_INTERNAL;
        snprintf(f.msg, sizeof f.msg, "%s", bad == first && msg ? msg : "(no message)");
    }
    ms_par_bcast(&f, sizeof f, root);
    return ms_err_set(err, f.rc, "%s", f.msg);
}

int ms_cells_agree_failure(const ms_cells *c, int bad, int rc, ms_err *err)
{
    if (ms_par_size() <= 1)
        return bad >= 0 ? rc : MS_OK;
    char msg[sizeof err->msg] = "";
    if (err && bad >= 0)
        memcpy(msg, err->msg, sizeof msg);
    long first;
    ms_err e;
    int r = agree_failure(c, bad, rc, msg, &first, &e);
    if (r < 0 && err)
        *err = e;
    return r;
}

enum { TAG_EXCHANGE = 23 };

/* a held cell's copy before its new fields arrive: the old ones become
 * phi_old, mu_old and mold, as in cell_solve */
static void exchange_shift(ms_cell *cl)
{
    swap_old(cl);
    memcpy(cl->mold, cl->mloc, (size_t)cl->n * sizeof(double));
}

/* The exchange by messages that do not wait (par.h, irecv): every field
 * goes straight from the owner's array into the holder's, two messages
 * (phi, mu) per cell and holder in ascending cell order, one tag: MPI
 * matches one sender's messages to the receives in the order both were
 * posted.  The receives are posted before the sends, so that no send waits
 * for its receive; where one cannot start, the rest are received one by
 * one after the sends.  (A send that fails to start is an MPI error, fatal
 * under MPI's default handler.)  0 (on every rank) without memory for the
 * requests. */
static int exchange_direct(ms_cells *c)
{
    const int me = ms_par_rank();
    long count = 0;
    for (int j = 0; j < c->n; ++j)
        if (c->owner[j] == me)
            count += 2 * (c->holders_ptr[j + 1] - c->holders_ptr[j]);
        else if (!c->cell[j].absent)
            count += 2;
    ms_par_req **rq = malloc((size_t)(count ? count : 1) * sizeof *rq);
    long ok = rq != NULL;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok) {
        free(rq);
        return 0;
    }
    int nq = 0, rest = -1, rest_mu = 0; /* the first receive not started */
    for (int j = 0; j < c->n && rest < 0; ++j) {
        ms_cell *cl = &c->cell[j];
        if (c->owner[j] == me || cl->absent)
            continue;
        exchange_shift(cl);
        if (!(rq[nq] = ms_par_irecv(cl->phi, cl->n, c->owner[j], TAG_EXCHANGE))) {
            rest = j;
            break;
        }
        nq++;
        if (!(rq[nq] = ms_par_irecv(cl->mu, cl->n, c->owner[j], TAG_EXCHANGE))) {
            rest = j;
            rest_mu = 1;
            break;
        }
        nq++;
    }
    for (int j = 0; j < c->n; ++j) {
        const ms_cell *cl = &c->cell[j];
        if (c->owner[j] != me)
            continue;
        for (int q = c->holders_ptr[j]; q < c->holders_ptr[j + 1]; ++q) {
            rq[nq++] = ms_par_isend(cl->phi, cl->n, c->holders[q], TAG_EXCHANGE);
            rq[nq++] = ms_par_isend(cl->mu, cl->n, c->holders[q], TAG_EXCHANGE);
        }
    }
    for (int j = rest; j >= 0 && j < c->n; ++j) { /* in the order of the messages */
        ms_cell *cl = &c->cell[j];
        if (c->owner[j] == me || cl->absent)
            continue;
        if (j > rest)
            exchange_shift(cl);
        if (!(j == rest && rest_mu))
            ms_par_trecv(cl->phi, cl->n, c->owner[j], TAG_EXCHANGE);
        ms_par_trecv(cl->mu, cl->n, c->owner[j], TAG_EXCHANGE);
    }
    for (int k = 0; k < nq; ++k)
        while (!ms_par_done(rq[k]))
            ;
    free(rq);
    return 1;
}

/*
 * After the solves of a distributed step: every rank agrees on the first
 * failing cell (its owner's message), then each owner sends its cells' new
 * phi and mu to the ranks that hold them (holders, "Halo" below), which
 * update their copies as cell_solve did (phi_old, mold): by messages that
 * do not wait where the parallel layer has them (exchange_direct), else
 * packed into one alltoallv.
 */
static int exchange(ms_cells *c, double dt, int rc, int bad, const char *msg, ms_err *err)
{
    const int P = ms_par_size(), me = ms_par_rank();
    long first;
    ms_err e;
    int rf = agree_failure(c, bad, rc, msg, &first, &e);
    if (rf < 0)
        return ms_err_set(err, rf, "cell %ld, step %ld (t = %.6g): %s", first, c->step + 1,
                          c->t + dt, e.msg);
    if (ms_par_irecvs())
        return exchange_direct(c) ? MS_OK
                                  : ms_err_set(err, MS_ERR_NOMEM,
                                               "out of memory for the cell exchange");
    int *sc = calloc((size_t)P, sizeof(int)), *sd = calloc((size_t)P, sizeof(int));
    int *rn = calloc((size_t)P, sizeof(int)), *rd = calloc((size_t)P, sizeof(int));
    int *at = calloc((size_t)P, sizeof(int));
    long long ts = 0, tr = 0;
    for (int j = 0; sc && rn && j < c->n; ++j) {
        const ms_cell *cl = &c->cell[j];
        if (c->owner[j] == me)
            for (int q = c->holders_ptr[j]; q < c->holders_ptr[j + 1]; ++q)
                sc[c->holders[q]] += 2 * cl->n;
        else if (!cl->absent)
            rn[c->owner[j]] += 2 * cl->n;
    }
    for (int r = 0; sc && rn && r < P; ++r) {
        sd[r] = (int)ts;
        rd[r] = (int)tr;
        ts += sc[r];
        tr += rn[r];
    }
    double *sb = malloc((size_t)(ts ? ts : 1) * sizeof(double));
    double *rb = malloc((size_t)(tr ? tr : 1) * sizeof(double));
    long ok = sc && sd && rn && rd && at && sb && rb && ts <= INT_MAX && tr <= INT_MAX;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (ok) {
        memcpy(at, sd, (size_t)P * sizeof(int));
        for (int j = 0; j < c->n; ++j) {
            const ms_cell *cl = &c->cell[j];
            if (c->owner[j] != me)
                continue;
            for (int q = c->holders_ptr[j]; q < c->holders_ptr[j + 1]; ++q) {
                double *d = sb + at[c->holders[q]];
                memcpy(d, cl->phi, (size_t)cl->n * sizeof(double));
                memcpy(d + cl->n, cl->mu, (size_t)cl->n * sizeof(double));
                at[c->holders[q]] += 2 * cl->n;
            }
        }
        ms_par_alltoallv(sb, sc, sd, rb, rn, rd);
        memcpy(at, rd, (size_t)P * sizeof(int));
        for (int j = 0; j < c->n; ++j) {
            ms_cell *cl = &c->cell[j];
            if (c->owner[j] == me || cl->absent)
                continue;
            const double *p = rb + at[c->owner[j]];
            exchange_shift(cl);
            memcpy(cl->phi, p, (size_t)cl->n * sizeof(double));
            memcpy(cl->mu, p + cl->n, (size_t)cl->n * sizeof(double));
            at[c->owner[j]] += 2 * cl->n;
        }
    }
    free(sc);
    free(sd);
    free(rn);
    free(rd);
    free(at);
    free(sb);
    free(rb);
    return ok ? MS_OK : ms_err_set(err, MS_ERR_NOMEM, "out of memory for the cell exchange");
}

/* Distributed runs with the owner table of the current cells (par.h): the
 * per-cell work that follows the solves (centres, directions, neighbour
 * lists) is done by each cell's owner and then shared (share_cell_data).
 * The same on every rank, so all take the same branch. */
static int owners_split(const ms_cells *c)
{
    return ms_par_size() > 1 && c->owner && c->owner_n == c->n;
}

/* data[off[i] .. off[i+1]) is cell i's, filled on its owner: afterwards on
 * every rank.  off is the same on every rank.  One allgatherv of the
 * owners' blocks (cells ascending within each); an allocation that fails
 * on any rank fails on all, before anything is sent. */
static int share_cell_data(const ms_cells *c, double *data, const long *off, ms_err *err)
{
    const int P = ms_par_size(), me = ms_par_rank();
    int *counts = calloc((size_t)P, sizeof(int)), *displs = calloc((size_t)P, sizeof(int));
    long *at = calloc((size_t)P, sizeof(long));
    double *buf = malloc((size_t)(off[c->n] > 0 ? off[c->n] : 1) * sizeof(double));
    long ok = counts && displs && at && buf && off[c->n] <= 2147483647L;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok) {
        free(counts);
        free(displs);
        free(at);
        free(buf);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory sharing the cells' data");
    }
    for (int i = 0; i < c->n; ++i)
        counts[c->owner[i]] += (int)(off[i + 1] - off[i]);
    for (int r = 1; r < P; ++r)
        displs[r] = displs[r - 1] + counts[r - 1];
    for (int r = 0; r < P; ++r)
        at[r] = displs[r];
    for (int i = 0; i < c->n; ++i) /* pack (own block) and, below, unpack the others */
        if (c->owner[i] == me) {
            memcpy(buf + at[me], data + off[i], (size_t)(off[i + 1] - off[i]) * sizeof(double));
            at[me] += off[i + 1] - off[i];
        }
    ms_par_allgatherv(buf + displs[me], counts[me], buf, counts, displs);
    for (int i = 0; i < c->n; ++i) {
        const int r = c->owner[i];
        if (r == me)
            continue;
        memcpy(data + off[i], buf + at[r], (size_t)(off[i + 1] - off[i]) * sizeof(double));
        at[r] += off[i + 1] - off[i];
    }
    free(counts);
    free(displs);
    free(at);
    free(buf);
    return MS_OK;
}

/* what the owner shares of a cell after the support updates: its centre,
 * direction and random stream (rng_pack), its support's size and ball,
 * the solver counters, the step's thread-seconds and whether it may move
 * (migrate) */
enum { CENTRE_DOUBLES = 32 };

/* a random stream as 8 doubles: its 64-bit words as 32-bit halves, exact */
static void rng_pack(const ms_rng *r, double *v)
{
    for (int w = 0; w < 4; ++w) {
        v[2 * w] = (double)(uint32_t)(r->s[w] >> 32);
        v[2 * w + 1] = (double)(uint32_t)r->s[w];
    }
}

static void rng_unpack(ms_rng *r, const double *v)
{
    for (int w = 0; w < 4; ++w)
        r->s[w] = (uint64_t)v[2 * w] << 32 | (uint64_t)v[2 * w + 1];
}

static void centre_pack(const ms_cell *cl, double *v)
{
    v[0] = cl->mass;
    for (int d = 0; d < 3; ++d) {
        v[1 + d] = cl->com[d];
        v[4 + d] = cl->centre[d];
        v[7 + d] = cl->e[d];
    }
    rng_pack(&cl->rng, v + 10);
    for (int w = 0; w < 4; ++w)
        v[18 + w] = cl->sphere[w];
    v[22] = cl->size;
    v[23] = (double)cl->n_factor;
    v[24] = (double)cl->n_solves;
    v[25] = (double)cl->n_convex;
    v[26] = (double)cl->n_mg_setup;
    v[27] = (double)cl->n_mg_fallback;
    v[28] = cl->t_step;
    v[29] = cl->movable;
    v[30] = cl->support_updates;
    v[31] = cl->setup_due;
}

static void centre_unpack(ms_cell *cl, const double *v)
{
    cl->mass = v[0];
    for (int d = 0; d < 3; ++d) {
        cl->com[d] = v[1 + d];
        cl->centre[d] = v[4 + d];
        cl->e[d] = v[7 + d];
    }
    rng_unpack(&cl->rng, v + 10);
    for (int w = 0; w < 4; ++w)
        cl->sphere[w] = v[18 + w];
    cl->size = (int)v[22];
    cl->n_factor = (long)v[23];
    cl->n_solves = (long)v[24];
    cl->n_convex = (long)v[25];
    cl->n_mg_setup = (long)v[26];
    cl->n_mg_fallback = (long)v[27];
    cl->t_step = v[28];
    cl->movable = (int)v[29];
    cl->support_updates = (int)v[30];
    cl->setup_due = (int)v[31];
}

/* a ball around the vertices of the cell's support: their mean and the
 * largest distance from it (halo); the positions as they are current,
 * where the fine mesh follows the surface lazily without bringing them up
 * to date (a restart reads every cell's ball: ms_finemesh_position) */
void ms_cells_support_ball(const ms_cells *c, const int *vid, int n, double ball[4])
{
    const ms_finemesh *fm = c->fm;
    double m[3] = {0, 0, 0}, r2 = 0, p[3];
    for (int k = 0; k < n; ++k) {
        ms_finemesh_position(fm, vid[k], p);
        for (int d = 0; d < 3; ++d)
            m[d] += p[d];
    }
    for (int d = 0; d < 3; ++d)
        m[d] /= n > 0 ? n : 1;
    for (int k = 0; k < n; ++k) {
        ms_finemesh_position(fm, vid[k], p);
        double dx = p[0] - m[0], dy = p[1] - m[1], dz = p[2] - m[2];
        const double d2 = dx * dx + dy * dy + dz * dz;
        if (d2 > r2)
            r2 = d2;
    }
    memcpy(ball, m, sizeof m);
    ball[3] = sqrt(r2);
}

static void support_sphere(const ms_cells *c, ms_cell *cl)
{
    ms_cells_support_ball(c, cl->vid, cl->n, cl->sphere);
}

static int share_centres(ms_cells *c, ms_err *err);

/* centres and directions, each cell from its own data and random stream
 * (the same on any number of threads and ranks) */
static int centres_and_directions(ms_cells *c, double dt, ms_err *err)
{
    const int split = owners_split(c), me = ms_par_rank();
#pragma omp parallel for schedule(dynamic, 4) if (c->n > 8)
    for (int i = 0; i < c->n; ++i) {
        if (split && c->owner[i] != me)
            continue;
        ms_cell *cl = &c->cell[i];
        double nrm[3];
        /* in a distributed run also the ball of the support, shared with
         * the centres (any ball that holds the support will do, the same
         * on every rank: the owner's) */
        cell_centre(c, cl, nrm, split ? cl->sphere : NULL);
        /* for migrate, after the support updates (which drop the solver) */
        cl->setup_due = cl->mg.nlev == 0;
        cl->movable = levels_fresh(c, cl, c->step + 1) && !cl->lu.numeric && !cl->lu.symbolic;
        tangent_dir(cl->e, nrm);
        if (c->p.D_r > 0)
            rotate_about(cl->e, nrm, sqrt(2 * c->p.D_r * dt) * ms_rng_normal(&cl->rng));
    }
    if (!split)
        return MS_OK;
    return share_centres(c, err);
}

/* the owners' centre values (centre_pack) on every rank; the balls are
 * then every cell's current ones */
static int share_centres(ms_cells *c, ms_err *err)
{
    const int me = ms_par_rank();
    double *v = malloc((size_t)(c->n ? c->n : 1) * CENTRE_DOUBLES * sizeof(double));
    long *off = malloc(((size_t)c->n + 1) * sizeof(long));
    long ok = v && off;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    int rc = ok ? MS_OK : ms_err_set(err, MS_ERR_NOMEM, "out of memory sharing the centres");
    if (ok) {
        for (int i = 0; i <= c->n; ++i)
            off[i] = (long)i * CENTRE_DOUBLES;
        for (int i = 0; i < c->n; ++i)
            if (c->owner[i] == me)
                centre_pack(&c->cell[i], v + off[i]);
        rc = share_cell_data(c, v, off, err);
        for (int i = 0; i < c->n && rc >= 0; ++i)
            if (c->owner[i] != me)
                centre_unpack(&c->cell[i], v + off[i]);
        c->spheres_valid = rc >= 0;
    }
    free(v);
    free(off);
    return rc;
}

/* ---- Halo ---------------------------------------------------------------
 *
 * A distributed run holds the support arrays and fields of a cell only
 * where they are read.  Rank r holds its own cells and every cell whose
 * support may meet one of theirs: their balls (sphere, computed by the
 * owner after each support update and shared with the centres) intersect.
 * Supports that meet have a common vertex, so their balls intersect; the
 * test may take more cells than needed, never fewer.  That covers all a
 * rank reads:
 *  - the interaction sums S1, S2 at its own cells' vertices: every cell
 *    with a support there is held, and the sums run over the held cells in
 *    index order as the serial loop does, so they are the serial ones
 *    bitwise there (elsewhere they are incomplete and never read);
 *  - the support updates of the held cells, each from its own data;
 *  - the neighbour lists of its own cells: a neighbour has phi > -0.5 at
 *    one of their vertices, so its support meets theirs.
 * After the solves each owner sends phi and mu to the ranks that hold the
 * cell (exchange).  After the support updates and the moves (migrate) a
 * rank receives the cells it newly needs whole from their previous owners
 * (a pack: support, fields, per-cell values; the triangles and the matrix
 * pattern are rebuilt from the support) and drops the ones it no longer
 * needs.  Rank 0 receives every cell for the outputs that read all of
 * them (ms_cells_gather_root); those extra cells are dropped at the next
 * step.
 */

/* a cell as doubles: [index, n, have_old, support_updates, n_neigh, e,
 * centre, com, mass, mass0, n_factor, n_solves, rng halves, the LU
 * ordering flag], then vid,
 * hop, phi, mu, phi_old, mu_old, mloc, mold (phi and mu for the old
 * values right after a rebuild, as in a checkpoint) */
enum { PACK_HEAD = 27 };
static long pack_doubles(int n) { return PACK_HEAD + 8L * n; }

/* a pack's head and the per-cell values it carries (ms_cell_packed) */
static void head_write(const ms_cell_packed *h, int use_amd, double *v)
{
    v[0] = h->index;
    v[1] = h->n;
    v[2] = h->have_old;
    v[3] = h->support_updates;
    v[4] = h->n_neigh;
    for (int d = 0; d < 3; ++d) {
        v[5 + d] = h->e[d];
        v[8 + d] = h->centre[d];
        v[11 + d] = h->com[d];
    }
    v[14] = h->mass;
    v[15] = h->mass0;
    v[16] = (double)h->n_factor;
    v[17] = (double)h->n_solves;
    ms_rng r;
    memcpy(r.s, h->rng, sizeof r.s);
    rng_pack(&r, v + 18);
    v[26] = use_amd;
}

static void head_read(const double *v, ms_cell_packed *h)
{
    h->index = (int)v[0];
    h->n = (int)v[1];
    h->have_old = (int)v[2];
    h->support_updates = (int)v[3];
    h->n_neigh = (int)v[4];
    for (int d = 0; d < 3; ++d) {
        h->e[d] = v[5 + d];
        h->centre[d] = v[8 + d];
        h->com[d] = v[11 + d];
    }
    h->mass = v[14];
    h->mass0 = v[15];
    h->n_factor = (long)v[16];
    h->n_solves = (long)v[17];
    ms_rng r;
    rng_unpack(&r, v + 18);
    memcpy(h->rng, r.s, sizeof h->rng);
}

/* a cell's values into a head, and a head's into a cell (the support,
 * its size and ball, have_old and support_updates aside) */
static void head_of_cell(const ms_cell *cl, int index, ms_cell_packed *h)
{
    memset(h, 0, sizeof *h);
    h->index = index;
    h->n = cl->n;
    h->have_old = cl->have_old;
    h->support_updates = cl->support_updates;
    h->n_neigh = cl->n_neigh;
    memcpy(h->e, cl->e, sizeof h->e);
    memcpy(h->centre, cl->centre, sizeof h->centre);
    memcpy(h->com, cl->com, sizeof h->com);
    h->mass = cl->mass;
    h->mass0 = cl->mass0;
    h->n_factor = cl->n_factor;
    h->n_solves = cl->n_solves;
    memcpy(h->rng, cl->rng.s, sizeof h->rng);
}

static void values_of_head(ms_cell *cl, const ms_cell_packed *h)
{
    cl->n_neigh = h->n_neigh;
    memcpy(cl->e, h->e, sizeof cl->e);
    memcpy(cl->centre, h->centre, sizeof cl->centre);
    memcpy(cl->com, h->com, sizeof cl->com);
    cl->mass = h->mass;
    cl->mass0 = h->mass0;
    cl->n_factor = h->n_factor;
    cl->n_solves = h->n_solves;
    memcpy(cl->rng.s, h->rng, sizeof cl->rng.s);
}

static void cell_pack(const ms_cell *cl, int index, double *v)
{
    const int n = cl->n;
    ms_cell_packed h;
    head_of_cell(cl, index, &h);
    head_write(&h, cl->lu.use_amd, v);
    double *q = v + PACK_HEAD;
    for (int k = 0; k < n; ++k) {
        q[k] = cl->vid[k];
        q[n + k] = cl->hop[k];
    }
    memcpy(q + 2 * n, cl->phi, (size_t)n * sizeof(double));
    memcpy(q + 3 * n, cl->mu, (size_t)n * sizeof(double));
    memcpy(q + 4 * n, cl->have_old ? cl->phi_old : cl->phi, (size_t)n * sizeof(double));
    memcpy(q + 5 * n, cl->have_old ? cl->mu_old : cl->mu, (size_t)n * sizeof(double));
    memcpy(q + 6 * n, cl->mloc, (size_t)n * sizeof(double));
    memcpy(q + 7 * n, cl->mold, (size_t)n * sizeof(double));
}

/* the fields of a pack into cl, whose arrays have n entries */
static void unpack_fields(ms_cell *cl, const double *v)
{
    const int n = (int)v[1];
    const double *q = v + PACK_HEAD;
    memcpy(cl->phi, q + 2 * n, (size_t)n * sizeof(double));
    memcpy(cl->mu, q + 3 * n, (size_t)n * sizeof(double));
    memcpy(cl->phi_old, q + 4 * n, (size_t)n * sizeof(double));
    memcpy(cl->mu_old, q + 5 * n, (size_t)n * sizeof(double));
    memcpy(cl->mloc, q + 6 * n, (size_t)n * sizeof(double));
    memcpy(cl->mold, q + 7 * n, (size_t)n * sizeof(double));
    cl->have_old = (int)v[2];
    cl->support_updates = (int)v[3];
}

/* the per-cell values of a pack (those a placeholder may only estimate) */
static void unpack_values(ms_cell *cl, const double *v)
{
    ms_cell_packed h;
    head_read(v, &h);
    values_of_head(cl, &h);
}

/* A received (or loaded) cell, held from now on: its support arrays
 * rebuilt from the support (the same as its owner's), its fields and old
 * values as sent, no solver state (as the owner's, where it is solved
 * next: migrate, balance after ms_cells_reset_solvers, the first step). */
static int unpack_cell(const ms_cells *c, ms_support_scratch *sc, ms_cell *cl, const double *v,
                       ms_err *err)
{
    const int n = (int)v[1];
    const double *q = v + PACK_HEAD;
    const int nv = c->fm->mesh.nv;
    if (n <= 0 || n > nv)
        return ms_err_set(err, MS_ERR_INTERNAL, "a received cell has %d support vertices", n);
    int stamp = ++sc->stamp;
    for (int k = 0; k < n; ++k) {
        const int u = (int)q[k];
        if (u < 0 || u >= nv || (k > 0 && u <= sc->queue[k - 1]))
            return ms_err_set(err, MS_ERR_INTERNAL, "a received cell's support is not valid");
        sc->mark[u] = stamp;
        sc->loc[u] = (int)q[n + k];
        sc->queue[k] = u;
    }
    MS_TRY(support_arrays(c, sc, cl, stamp, n, NULL, NULL, NULL, NULL, 0, err));
    unpack_fields(cl, v);
    cl->mass0 = v[15]; /* not shared with the centres: a placeholder of the set-up lacks it */
    cell_reset_solver(cl);
    cl->lu.use_amd = (int)v[26]; /* as the sender had it (a fresh build: 0) */
    return MS_OK;
}

/* a cell this rank no longer holds: its arrays go, its shared values stay */
static void cell_drop(ms_cell *cl)
{
    cell_arrays_free(cl);
    cell_reset_solver(cl);
    cl->n = cl->nt = 0;
    cl->have_old = 0;
    cl->absent = 1;
}

int ms_cells_add_absent(ms_cells *c, const ms_cell_packed *v, const double ball[4], ms_err *err)
{
    MS_TRY(room_for_one(c, err));
    ms_cell *cl = &c->cell[c->n++];
    memset(cl, 0, sizeof *cl);
    cl->absent = 1;
    cl->size = v->n;
    memcpy(cl->sphere, ball, sizeof cl->sphere);
    cl->have_old = v->have_old;
    cl->support_updates = v->support_updates;
    values_of_head(cl, v);
    return MS_OK;
}

double *ms_cells_pack_make(const ms_cell_packed *v)
{
    const int n = v->n;
    double *q = malloc((size_t)pack_doubles(n) * sizeof(double));
    if (!q)
        return NULL;
    head_write(v, 0, q); /* 0: a fresh build's ordering flag */
    for (int a = 0; a < 8; ++a)
        memcpy(q + PACK_HEAD + (size_t)a * (size_t)n, v->vertex[a], (size_t)n * sizeof(double));
    return q;
}

int ms_cells_pack_new(ms_cells *c, int index, const int *vid, const double *phi, int n,
                      double **pack, ms_err *err)
{
    ms_cell cl;
    int rc = new_cell(c, &cl, index, NULL, vid, phi, n, err);
    if (rc >= 0 && !(*pack = malloc((size_t)pack_doubles(cl.n) * sizeof(double))))
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for a new cell");
    if (rc >= 0)
        cell_pack(&cl, index, *pack);
    cell_arrays_free(&cl);
    return rc;
}

int ms_cells_share_values(ms_cells *c, ms_err *err)
{
    if (!owners_split(c))
        return MS_OK;
    for (int i = 0; i < c->n; ++i)
        if (ms_cells_owns(c, i))
            support_sphere(c, &c->cell[i]);
    return share_centres(c, err);
}

static int new_owners(ms_cells *c, ms_err *err);

int ms_cells_distribute_loading(ms_cells *c,
                                int (*load)(void *ctx, int i, double **pack, ms_err *err),
                                void *ctx, ms_err *err)
{
    if (ms_par_size() <= 1)
        return ms_err_set(err, MS_ERR_INTERNAL, "cells loaded on demand in a serial run");
    c->load = load;
    c->load_ctx = ctx;
    int rc = ms_cells_distribute(c, err);
    c->load = NULL;
    c->load_ctx = NULL;
    return rc;
}

int ms_cells_distribute(ms_cells *c, ms_err *err)
{
    if (ms_par_size() <= 1)
        return MS_OK;
    for (int i = 0; i < c->n; ++i) /* placeholders come with theirs */
        if (!c->cell[i].absent)
            support_sphere(c, &c->cell[i]);
    c->spheres_valid = 1;
    return new_owners(c, err);
}

/*
 * Cells sent whole between the ranks: want[0 .. nwant) (ascending) are the
 * cells this rank asks for, from src[j]; the other ranks' wishes arrive in
 * an allgatherv.  Every pack says which cell it is and how long it is, so
 * only the totals travel ahead (one count from each rank to each, an
 * alltoallv).  Agreed on: a failure on any rank fails all.
 */
static int send_cells(ms_cells *c, const int *src, const int *want, int nwant, ms_err *err)
{
    const int P = ms_par_size(), me = ms_par_rank();
    long *cnt = calloc((size_t)P, sizeof(long));
    long ok = cnt != NULL;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok) {
        free(cnt);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory sending cells");
    }
    cnt[me] = nwant;
    ms_par_allreduce(cnt, P, MS_PAR_SUM);
    long total = 0;
    for (int r = 0; r < P; ++r)
        total += cnt[r];
    int rc = MS_OK;
    if (total == 0) {
        free(cnt);
        return MS_OK;
    }
    int *gc = malloc((size_t)P * sizeof(int)), *gd = malloc((size_t)P * sizeof(int));
    double *wish = malloc((size_t)total * sizeof(double));
    /* the doubles this rank sends to each rank, and receives from each */
    double *tos = calloc((size_t)P, sizeof(double)), *froms = calloc((size_t)P, sizeof(double));
    int *sc = calloc((size_t)P, sizeof(int)), *sd = calloc((size_t)P, sizeof(int));
    int *rn = calloc((size_t)P, sizeof(int)), *rd = calloc((size_t)P, sizeof(int));
    ok = gc && gd && wish && tos && froms && sc && sd && rn && rd;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    double *sb = NULL, *rb = NULL;
    if (!ok) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory sending cells");
        goto done;
    }
    long off = 0;
    for (int r = 0; r < P; ++r) {
        gc[r] = (int)cnt[r];
        gd[r] = (int)off;
        off += cnt[r];
    }
    for (int q = 0; q < nwant; ++q)
        wish[gd[me] + q] = want[q];
    ms_par_allgatherv(wish + gd[me], gc[me], wish, gc, gd);
    /* what this rank sends: the wished cells it is the source of */
    for (int r = 0; r < P; ++r)
        for (int q = gd[r]; q < gd[r] + gc[r]; ++q) {
            const int j = (int)wish[q];
            if (j >= 0 && j < c->n && src[j] == me && r != me)
                tos[r] += (double)pack_doubles(c->cell[j].n);
        }
    for (int r = 0; r < P; ++r) { /* one count to each rank */
        sc[r] = rn[r] = 1;
        sd[r] = rd[r] = r;
    }
    ms_par_alltoallv(tos, sc, sd, froms, rn, rd);
    long ts = 0, tr = 0;
    for (int r = 0; r < P; ++r) {
        sd[r] = (int)ts;
        rd[r] = (int)tr;
        ts += sc[r] = (int)tos[r];
        tr += rn[r] = (int)froms[r];
    }
    sb = malloc((size_t)(ts ? ts : 1) * sizeof(double));
    rb = malloc((size_t)(tr ? tr : 1) * sizeof(double));
    ok = sb && rb && ts <= INT_MAX && tr <= INT_MAX;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory sending cells");
        goto done;
    }
    for (int r = 0; r < P; ++r) {
        long at = sd[r];
        for (int q = gd[r]; q < gd[r] + gc[r] && r != me; ++q) {
            const int j = (int)wish[q];
            if (j >= 0 && j < c->n && src[j] == me) {
                cell_pack(&c->cell[j], j, sb + at);
                at += pack_doubles(c->cell[j].n);
            }
        }
    }
    ms_par_alltoallv(sb, sc, sd, rb, rn, rd);
    /* unpack what arrived (in the scratch of the serial set-up) */
    int bad = -1;
    char msg[sizeof err->msg] = "";
    if (!scratch_init(&c->scr[0], c->fm->mesh.nv, c->fm->mesh.nf)) {
        bad = 0;
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory receiving cells");
    }
    for (long at = 0; bad < 0 && at < tr;) {
        const int j = (int)rb[at];
        ms_err e;
        int r = j >= 0 && j < c->n && c->cell[j].absent
                    ? unpack_cell(c, &c->scr[0], &c->cell[j], rb + at, &e)
                    : ms_err_set(&e, MS_ERR_INTERNAL, "cell %d arrived unasked", j);
        if (r < 0) {
            bad = j >= 0 && j < c->n ? j : 0;
            rc = r;
            memcpy(msg, e.msg, sizeof msg);
            break;
        }
        c->halo_cells_received++;
        at += pack_doubles((int)rb[at + 1]);
    }
    for (int q = 0; q < nwant && bad < 0; ++q)
        if (c->cell[want[q]].absent) {
            bad = want[q];
            rc = MS_ERR_INTERNAL;
            snprintf(msg, sizeof msg, "cell %d did not arrive", want[q]);
        }
    /* a failure anywhere is a failure everywhere */
    {
        long f = bad >= 0;
        ms_par_allreduce(&f, 1, MS_PAR_MAX);
        if (f && bad < 0)
            rc = ms_err_set(err, MS_ERR_INTERNAL, "receiving cells failed on another rank");
        else if (bad >= 0)
            rc = ms_err_set(err, rc, "receiving cells: %s", msg);
    }
done:
    free(cnt);
    free(gc);
    free(gd);
    free(wish);
    free(tos);
    free(froms);
    free(sc);
    free(sd);
    free(rn);
    free(rd);
    free(sb);
    free(rb);
    return rc;
}

/*
 * The cells this rank needs after the owners changed or the supports
 * moved: its own and those whose balls meet theirs; for its own cells the
 * ranks that hold them.  The cells it lacks come from src (the owners
 * that held them), the ones it no longer needs are dropped.  All of it
 * from data every rank has, so the holders an owner computes are exactly
 * the ranks that hold the cell.
 */
static int halo_update(ms_cells *c, const int *src, ms_err *err)
{
    const int P = ms_par_size(), me = ms_par_rank(), n = c->n;
    unsigned char *need = calloc((size_t)(n ? n : 1), 1);
    int *hp = calloc((size_t)n + 1, sizeof(int)), *mark = malloc((size_t)P * sizeof(int));
    int *want = malloc((size_t)(n ? n : 1) * sizeof(int)), *hl = NULL;
    int rc = MS_OK;
    long ok = need && hp && mark && want;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the halo");
        goto done;
    }
    for (int i = 0; i < n; ++i)
        if (c->owner[i] == me) {
            need[i] = 1;
            for (int j = 0; j < n; ++j)
                if (!need[j] && spheres_meet(&c->cell[i], &c->cell[j]))
                    need[j] = 1;
        }
    for (int pass = 0; pass < 2; ++pass) { /* count, then list the holders */
        for (int r = 0; r < P; ++r)
            mark[r] = -1;
        for (int j = 0; j < n; ++j) {
            if (c->owner[j] != me)
                continue;
            int at = pass ? hp[j] : 0;
            for (int i = 0; i < n; ++i) {
                const int r = c->owner[i];
                if (r == me || mark[r] == j || !spheres_meet(&c->cell[i], &c->cell[j]))
                    continue;
                mark[r] = j;
                if (pass)
                    hl[at++] = r;
                else
                    hp[j + 1]++;
            }
        }
        if (pass == 0) {
            for (int j = 0; j < n; ++j)
                hp[j + 1] += hp[j];
            hl = malloc((size_t)(hp[n] ? hp[n] : 1) * sizeof(int));
            ok = hl != NULL;
            ms_par_allreduce(&ok, 1, MS_PAR_MIN);
            if (!ok) {
                rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the halo");
                goto done;
            }
        }
    }
    /* the holders in rank order (the exchange packs them so) */
    for (int j = 0; j < n; ++j)
        ms_sort_ints(hl + hp[j], hp[j + 1] - hp[j]);
    /* the placeholders' cells read or built now (ms_cells_distribute_loading)
     * first, then the others from their sources */
    if (c->load && !scratch_init(&c->scr[0], c->fm->mesh.nv, c->fm->mesh.nf))
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the halo");
    for (int j = 0; j < n && rc >= 0 && c->load; ++j) {
        if (!need[j] || !c->cell[j].absent)
            continue;
        double *pk = NULL;
        if ((rc = c->load(c->load_ctx, j, &pk, err)) >= 0)
            rc = unpack_cell(c, &c->scr[0], &c->cell[j], pk, err);
        if (rc >= 0) /* a placeholder's values may be estimates */
            unpack_values(&c->cell[j], pk);
        free(pk);
    }
    ok = rc >= 0;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok) {
        if (rc >= 0)
            rc = ms_err_set(err, MS_ERR_INTERNAL, "the halo failed on another rank");
        goto done;
    }
    int nwant = 0;
    for (int j = 0; j < n; ++j)
        if (need[j] && c->cell[j].absent)
            want[nwant++] = j;
    long missing_src = nwant > 0 && !src;
    ms_par_allreduce(&missing_src, 1, MS_PAR_MAX);
    rc = missing_src ? ms_err_set(err, MS_ERR_INTERNAL, "halo: cells wanted without a source")
                     : send_cells(c, src, want, nwant, err);
    if (rc >= 0) {
        for (int j = 0; j < n; ++j)
            if (!need[j] && !c->cell[j].absent)
                cell_drop(&c->cell[j]);
        int held = 0;
        for (int j = 0; j < n; ++j)
            held += need[j];
        c->held_last = held;
        if (held > c->held_max)
            c->held_max = held;
        if (c->held_min == 0 || held < c->held_min)
            c->held_min = held;
        free(c->need);
        free(c->holders_ptr);
        free(c->holders);
        c->need = need;
        c->holders_ptr = hp;
        c->holders = hl;
        need = NULL;
        hp = hl = NULL;
    }
done:
    free(need);
    free(hp);
    free(hl);
    free(mark);
    free(want);
    return rc;
}

/* drop the cells held beyond the halo (rank 0's after ms_cells_gather_root) */
static void halo_trim(ms_cells *c)
{
    if (!c->need)
        return;
    for (int j = 0; j < c->n; ++j)
        if (!c->need[j] && !c->cell[j].absent)
            cell_drop(&c->cell[j]);
}

int ms_cells_owns(const ms_cells *c, int i)
{
    /* the table stays valid after ms_cells_reset_solvers (owner_n = 0 only
     * asks for a new one at the next step): the owners still hold their cells */
    return ms_par_size() <= 1 || !c->owner || c->owner[i] == ms_par_rank();
}

int ms_cells_gather_root(ms_cells *c, ms_err *err)
{
    if (ms_par_size() <= 1 || !c->need)
        return MS_OK; /* every rank holds every cell */
    int *want = malloc((size_t)(c->n ? c->n : 1) * sizeof(int)), nwant = 0;
    long ok = want != NULL;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok) {
        free(want);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory gathering the cells");
    }
    /* the owners' versions of the halo copies too: those missed the step's
     * last exchange where it failed (the owners' solves went on) */
    for (int j = 0; ms_par_root() && j < c->n; ++j) {
        if (!ms_cells_owns(c, j) && !c->cell[j].absent)
            cell_drop(&c->cell[j]);
        if (c->cell[j].absent)
            want[nwant++] = j;
    }
    int rc = send_cells(c, c->owner, want, nwant, err);
    free(want);
    return rc;
}

int ms_cells_record_take(const ms_cells *c, ms_cells_record *r, ms_err *err)
{
    long need = 0;
    for (int i = 0; i < c->n; ++i)
        if (ms_cells_owns(c, i))
            need += pack_doubles(c->cell[i].n);
    if ((size_t)need > r->cap) {
        /* with room to grow: the supports grow a little now and then, and
         * every new size cost a new buffer (60 ms at N = 92 on 2 ranks,
         * twice in 20 steps); its old contents are not needed */
        const size_t cap = (size_t)need + (size_t)need / 4 + 1;
        free(r->buf);
        r->cap = 0;
        r->len = 0;
        if (!(r->buf = malloc(cap * sizeof(double))))
            return ms_err_set(err, MS_ERR_NOMEM, "out of memory recording the cells");
        r->cap = cap;
    }
    size_t at = 0;
    for (int i = 0; i < c->n; ++i)
        if (ms_cells_owns(c, i)) {
            cell_pack(&c->cell[i], i, r->buf + at);
            at += (size_t)pack_doubles(c->cell[i].n);
        }
    r->len = at;
    r->t = c->t;
    r->step = c->step;
    return MS_OK;
}

void ms_cells_record_free(ms_cells_record *r)
{
    if (!r)
        return;
    free(r->buf);
    memset(r, 0, sizeof *r);
}

int ms_cells_record_next(const double *buf, size_t len, size_t *at, ms_cell_packed *v)
{
    if (*at >= len)
        return 0;
    const double *q = buf + *at;
    const int n = len - *at >= PACK_HEAD ? (int)q[1] : -1;
    if (n < 0 || (size_t)pack_doubles(n) > len - *at)
        return -1;
    head_read(q, v);
    for (int a = 0; a < 8; ++a) /* vid, hop, phi, mu, phi_old, mu_old, mloc, mold */
        v->vertex[a] = q + PACK_HEAD + (size_t)a * (size_t)n;
    *at += (size_t)pack_doubles(n);
    return 1;
}

/*
 * A new owner table (balance) and, in a distributed run, the cells each
 * rank needs under it, received from the previous owners.  At the first
 * step (and after a restart) every rank holds every cell and computes the
 * balls itself.
 */
static int new_owners(ms_cells *c, ms_err *err)
{
    int *prev = c->owner;
    c->owner = NULL;
    int rc = balance(c, err);
    if (rc >= 0 && ms_par_size() > 1) {
        if (!c->spheres_valid) {
            int all = 1;
            for (int i = 0; i < c->n; ++i)
                all &= !c->cell[i].absent;
            if (!all)
                rc = ms_err_set(err, MS_ERR_INTERNAL, "halo: the balls of absent cells are unknown");
            for (int i = 0; i < c->n && all; ++i)
                support_sphere(c, &c->cell[i]);
            c->spheres_valid = all;
        }
        if (rc >= 0)
            rc = halo_update(c, prev, err);
    }
    free(prev);
    return rc;
}

/*
 * Tests (tests/test_mpi.sh): with MORPHOSURF_TEST_COSTS=seed in the
 * environment, each cell's measured seconds of a step are replaced by a
 * pseudo-random number in [0.01, 1.01) drawn from (seed, step, cell), the
 * same whichever rank owns the cell.  The balance after a checkpoint and
 * the moves then change the owners far more than the timing noise does,
 * and the results must not change.
 */
static unsigned long long test_costs_seed(void)
{
    const char *v = getenv("MORPHOSURF_TEST_COSTS");
    return v && *v ? strtoull(v, NULL, 10) + 1 : 0;
}

static double test_cost(unsigned long long seed, long step, int i)
{
    unsigned long long h = seed * 6364136223846793005ULL +
                           ((unsigned long long)step * 1000003ULL + (unsigned long long)i) *
                               1442695040888963407ULL;
    h ^= h >> 29;
    h *= 0xbf58476d1ce4e5b9ULL;
    h ^= h >> 32;
    return 0.01 + (double)(h % 1000) / 1000.0;
}

/* In a parallel loop over the cells: keep the failure of the lowest cell
 * index, the one a serial loop would meet first, so that the message does
 * not depend on the thread count. */
static void note_failure(int i, int r, const ms_err *e, int *bad, int *rc, char *msg, size_t len)
{
#pragma omp critical(ms_cells_failure)
    {
        if (*bad < 0 || i < *bad) {
            *bad = i;
            *rc = r;
            memcpy(msg, e->msg, len);
        }
    }
}

/* Lists of touched fine vertices (the neighbours' vertex table, the lazy
 * fine mesh) pay only where a rank's held supports are smaller than the
 * fine mesh: an entry, at a random address and checked once per support
 * that lists it, costs about what a sweep of the mesh costs per vertex
 * (N = 368 on 2 ranks, supports 1.04 times the mesh: the same time).  So
 * they are used below half of it (N = 368 on 8 ranks, 0.37 of the mesh:
 * fine update and neighbours 30 % faster than by sweeps); the environment
 * variable MORPHOSURF_TEST_SPARSE forces them, for the tests (test_mpi) */
static int use_lists(long long held, int nv)
{
    static int forced = -1;
    if (forced < 0)
        forced = getenv("MORPHOSURF_TEST_SPARSE") != NULL;
    return forced || held < nv / 2;
}

/* the support vertices of the cells this rank holds, counted once per cell */
static long long held_support(const ms_cells *c)
{
    long long held = 0;
    for (int i = 0; i < c->n; ++i)
        held += c->cell[i].n;
    return held;
}

int ms_cells_read_part_of_fine(const ms_cells *c)
{
    return use_lists(held_support(c), c->fm->mesh.nv);
}

/* The fine positions, masses and normals at every held support up to date
 * (where the model moves the fine mesh lazily, ms_cells_read_part_of_fine:
 * each rank then updates only what its cells read).  Called where supports
 * may have changed or arrived, so that they are current whenever the cells
 * are read: at the start of a step, after the support updates, after the
 * halo's. */
static void ensure_geometry(ms_cells *c)
{
    const ms_finemesh *fm = c->fm;
    if (fm->all_current)
        return;
    for (int i = 0; i < c->n; ++i) {
        ms_cell *cl = &c->cell[i];
        if (cl->geo_epoch != fm->epoch) {
            ms_finemesh_ensure(fm, cl->vid, cl->n);
            cl->geo_epoch = fm->epoch;
        }
    }
}

/* ---- Work sharing within a step -----------------------------------------
 *
 * The owners of a distributed run are balanced between steps (migrate), by
 * the cells' measured costs.  Within a step the ranks still end their
 * solves apart: on a machine whose cores change speed, one core ran 1.6
 * times slower than the other for several steps (docs/performance.md,
 * session 22), which no prediction from the last steps catches, while
 * the threads of one rank even it out by taking cells as they come.  So a
 * rank whose cells are done takes cells of another rank that has not
 * started them yet:
 *  - which cells: only those the taker holds (its halo) and whose next
 *    solve keeps nothing of their owner's (shareable: fresh multigrid
 *    levels and no LU, or a whole new hierarchy due anyway).  The taker's copy has the owner's fields
 *    (the exchange keeps them equal), the per-cell values are shared after
 *    every step, and the owner sends the interaction sums S1, S2 at the
 *    cell's support (the taker's own are incomplete there).  So the taker
 *    computes bitwise what the owner would have, and the cell then belongs
 *    to it: it keeps the new multigrid levels, the old owner drops its
 *    solver state, and the exchange sends phi and mu from the new owner.
 *  - the protocol: each rank solves its own cells from a queue, those
 *    others may take last.  Its first thread, between two cells, answers
 *    requests (TAG_ASK, carrying the asker's seconds still to go and its
 *    speed in this step): with the waiting cell that makes the later of
 *    the two ends earliest, if any makes it earlier than no move would,
 *    else with "none" (TAG_GIVE, [-1]) while it has cells the asker could
 *    take, and with "done" ([-2]) once it has none left.  The seconds are predicted from
 *    the cells' running means (migrate) and what each solve sets up
 *    (step_cost: the taker always sets up a whole multigrid hierarchy,
 *    about 1.7 times the owner's solve with fresh coarse levels), times
 *    each rank's speed so far in the step (share_speed), which follows a
 *    core that slows down.  A rank asks when it starts its last own cell
 *    (the answer arrives while it solves), then, idle, the ranks owning
 *    cells it could take, in turn, until each has answered "done": a rank
 *    that answered "none" is asked again, since its core may slow down
 *    later in the step (an answer comes only between two of its cells, so
 *    about one request per cell solved).  Then it enters a barrier that
 *    does not wait and answers "done" to every request until all ranks
 *    are in it.  A rank asks only after the answer
 *    to its last request, so when the barrier completes no request is
 *    left unanswered, and nothing crosses into the next step.  Only the
 *    messages with a cell are large; they go without waiting (isend), and
 *    their receiver, which asked for them, always takes them.
 *  - afterwards one allgatherv tells every rank the new owners (the
 *    exchange and the failure agreement need them); the taker sends phi
 *    and mu to the ranks that held the cell (the old owner included).
 * The moves depend on timing, the results do not (test_mpi forces moves
 * with MORPHOSURF_TEST_SHARE: odd ranks start late and grant what they
 * can, on one thread only every second request, the others answered
 * "none", so that the askers ask again).  Off with [cells] share_work = 0, and where the program
 * installed no non-blocking messages (par.h).
 */
enum { TAG_ASK = 21, TAG_GIVE = 22 };

typedef struct work_share {
    int on;               /* cells may move within this step (the same on every rank) */
    int *queue, head, tail; /* own cells: [0, head) started, [head, tail) waiting */
    int threads;          /* this rank's, sharing its queue */
    int *victims, nvictims, next; /* ranks to ask, most cells to take first */
    int asking;           /* a request of ours is out, to victims[next] */
    ms_par_req **req;     /* messages sent, to complete (and their buffers, or NULL) */
    double **buf;
    int nreq, capreq;
    int *given, ngiven;   /* pairs (cell, new owner) of this rank's cells taken */
    int *taken, ntaken, captaken; /* the cells this rank took: (cell, nh, holders...) */
    double *in;           /* a received cell: [cell, n, nh, holders, S1[n], S2[n]] */
    long in_cap;
    double test_delay;    /* MORPHOSURF_TEST_SHARE: odd ranks start late (s), and grant
                             the requests they can; on one thread only every second
                             one, the others get "none" (so that the asker asks again;
                             with more threads the others would take those cells
                             meanwhile) */
    int test_answers;     /* requests answered so far in this step (tests) */
    double actual, expected; /* seconds of the own cells solved so far, and as expected */
} work_share;

static const double share_none = -1, share_done = -2;

/* A cell's expected seconds at this step (its owner's solve, or taken = 1
 * by another rank, which always sets up a whole new hierarchy) */
static double step_cost(const ms_cells *c, const ms_cell *cl, int taken)
{
    const double f = taken || cl->mg.nlev == 0       ? COST_WHOLE
                     : levels_fresh(c, cl, c->step) ? COST_FRESH
                                                    : COST_KEPT;
    return f * cl->cost;
}

/* this rank's speed in the step so far: its cells' seconds over their
 * expected ones (1 before any) */
static double share_speed(const work_share *w)
{
    return w->expected > 0 ? w->actual / w->expected : 1.0;
}

static void share_free(work_share *w)
{
    free(w->queue);
    free(w->victims);
    for (int k = 0; k < w->nreq; ++k)
        free(w->buf[k]);
    free(w->req);
    free(w->buf);
    free(w->given);
    free(w->taken);
    free(w->in);
    memset(w, 0, sizeof *w);
}

/* May another rank take the cell at this step?  When its next solve keeps
 * nothing of its owner's: movable (fresh coarse levels, no LU), or a whole
 * new hierarchy due anyway (setup_due: a support just updated, or a cell
 * that migrate has just moved, whose next solve the taker does at no
 * extra cost; with solver = multigrid no LU outlives a step). */
static int shareable(const ms_cells *c, const ms_cell *cl)
{
    return cl->movable || (cl->setup_due && c->p.solver == MS_CELL_SOLVER_MULTIGRID);
}

/* is rank r among the holders of own cell j (besides its owner)? */
static int held_by(const ms_cells *c, int j, int r)
{
    for (int q = c->holders_ptr[j]; q < c->holders_ptr[j + 1]; ++q)
        if (c->holders[q] == r)
            return 1;
    return 0;
}

typedef struct cost_key {
    double cost;
    int i;
} cost_key;

static int cmp_cost_desc(const void *a, const void *b)
{
    const cost_key *p = a, *q = b;
    if (p->cost != q->cost)
        return p->cost > q->cost ? -1 : 1;
    return (p->i > q->i) - (p->i < q->i);
}

/* The cells of a queue by their expected seconds at this step, the largest
 * first (ties by index): the last cells of a step, whose ends the workers
 * wait for, are then the shortest ones (the "longest processing time
 * first" rule).  Where some cell has no measured cost yet (the first steps
 * of a run), or without memory for the keys, the queue stays ascending.
 * The order changes which worker solves a cell and when, not its result. */
static void queue_by_cost(const ms_cells *c, int *q, int n)
{
    cost_key *key = n > 1 ? malloc((size_t)n * sizeof *key) : NULL;
    if (!key)
        return;
    for (int p = 0; p < n; ++p) {
        const ms_cell *cl = &c->cell[q[p]];
        if (!(cl->cost > 0)) {
            free(key);
            return;
        }
        key[p].cost = step_cost(c, cl, 0);
        key[p].i = q[p];
    }
    qsort(key, (size_t)n, sizeof *key, cmp_cost_desc);
    for (int p = 0; p < n; ++p)
        q[p] = key[p].i;
    free(key);
}

/* The queue of this rank's cells (the ones others may take last, each
 * part by expected seconds, queue_by_cost) and, where work is shared, the
 * ranks to ask.  Collective where
 * the owners are split (an allocation that fails anywhere fails on all). */
static int share_setup(ms_cells *c, work_share *w, int maxn, ms_err *err)
{
    const int P = ms_par_size(), me = ms_par_rank(), split = owners_split(c);
    memset(w, 0, sizeof *w);
#ifdef _OPENMP
    w->threads = omp_get_max_threads();
#else
    w->threads = 1;
#endif
    w->on = split && c->p.share_work && ms_par_messages() && c->holders_ptr;
    w->queue = malloc((size_t)(c->n ? c->n : 1) * sizeof(int));
    long ok = w->queue != NULL;
    if (w->on) {
        w->victims = calloc((size_t)P, sizeof(int));
        w->given = malloc((size_t)(c->n ? 2 * c->n : 1) * sizeof(int));
        w->in_cap = 3 + P + 2L * maxn;
        w->in = malloc((size_t)w->in_cap * sizeof(double));
        ok = ok && w->victims && w->given && w->in;
    }
    if (split)
        ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok) {
        share_free(w);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the cells' queue");
    }
    for (int pass = 0; pass < 2; ++pass) {
        const int from = w->tail;
        for (int i = 0; i < c->n; ++i) {
            if (c->owner[i] != me)
                continue;
            const int late = w->on && shareable(c, &c->cell[i]) &&
                             c->holders_ptr[i + 1] > c->holders_ptr[i];
            if (late == pass)
                w->queue[w->tail++] = i;
        }
        queue_by_cost(c, w->queue + from, w->tail - from);
    }
    if (!w->on)
        return MS_OK;
    static double delay = -1;
    if (delay < 0) {
        const char *e = getenv("MORPHOSURF_TEST_SHARE");
        delay = e ? atof(e) / 1000 : 0;
        if (!(delay >= 0))
            delay = 0;
    }
    w->test_delay = delay;
    /* the ranks owning cells this rank holds and could take */
    int *count = w->victims; /* counts first, then overwritten by the ranks */
    for (int j = 0; j < c->n; ++j)
        if (c->owner[j] != me && !c->cell[j].absent && shareable(c, &c->cell[j]))
            count[c->owner[j]]++;
    int *order = malloc((size_t)P * sizeof(int));
    if (!order) { /* then this rank asks nobody: allowed */
        w->nvictims = 0;
        return MS_OK;
    }
    int nv = 0;
    for (int r = 0; r < P; ++r)
        if (count[r] > 0)
            order[nv++] = r;
    for (int a = 1; a < nv; ++a) /* most cells first, ties by rank */
        for (int b = a; b > 0 && count[order[b]] > count[order[b - 1]]; --b) {
            int t = order[b];
            order[b] = order[b - 1];
            order[b - 1] = t;
        }
    memcpy(w->victims, order, (size_t)nv * sizeof(int));
    w->nvictims = nv;
    free(order);
    return MS_OK;
}

/* the next own cell to solve, -1 if none waits; *last: it was the last */
static int share_take(work_share *w, int *last)
{
    int i = -1;
#pragma omp critical(ms_cells_queue)
    {
        if (w->head < w->tail)
            i = w->queue[w->head++];
        *last = w->head >= w->tail;
    }
    return i;
}

/* keep a message's request (and its buffer, freed once sent) */
static void share_keep(work_share *w, ms_par_req *r, double *b)
{
    if (!r) { /* not started (the MPI layer fails on errors before that) */
        free(b);
        return;
    }
    if (w->nreq == w->capreq) {
        const int cap = w->capreq ? 2 * w->capreq : 16;
        ms_par_req **nr = realloc(w->req, (size_t)cap * sizeof *nr);
        if (nr)
            w->req = nr;
        double **nb = nr ? realloc(w->buf, (size_t)cap * sizeof *nb) : NULL;
        if (nb)
            w->buf = nb;
        if (!nr || !nb) { /* no room to keep it: wait for it now */
            while (!ms_par_done(r))
                sched_yield();
            free(b);
            return;
        }
        w->capreq = cap;
    }
    w->req[w->nreq] = r;
    w->buf[w->nreq++] = b;
}

/* complete the messages sent (all of them: wait) */
static void share_complete(work_share *w, int all)
{
    int k = 0;
    while (k < w->nreq) {
        if (ms_par_done(w->req[k])) {
            free(w->buf[k]);
            w->req[k] = w->req[--w->nreq];
            w->buf[k] = w->buf[w->nreq];
        } else if (all) {
            sched_yield();
        } else {
            ++k;
        }
    }
}

/* ask the next rank for a cell, saying how many seconds this rank still has
 * and how fast it runs (share_speed) */
static void share_ask(work_share *w, double left)
{
    if (w->asking || w->nvictims == 0)
        return;
    double *b = malloc(2 * sizeof *b);
    if (!b) { /* asking is never required */
        w->nvictims = 0;
        return;
    }
    b[0] = left;
    b[1] = share_speed(w);
    share_keep(w, ms_par_isend(b, 2, w->victims[w->next], TAG_ASK), b);
    w->asking = 1;
}

/* the waiting own cell (its queue position) to give to rank r, which is
 * busy for `left` seconds more and runs at `speed` (share_speed): the one
 * that makes the later of the two ends earliest, if that is earlier than
 * without a move; -1 if none now, -2 if none of the waiting cells could
 * ever go to r in this step (share_done).  Both ranks' seconds are the expected ones
 * (step_cost) times the rank's speed in this step: the speeds of two
 * cores can change apart within seconds, the costs of the cells do not. */
static int share_pick(const ms_cells *c, const work_share *w, int r, double left, double speed)
{
    const double mine = share_speed(w) / w->threads;
    double R = 0;
    for (int p = w->head; p < w->tail; ++p)
        R += step_cost(c, &c->cell[w->queue[p]], 0);
    R *= mine;
    double best_end = fmax(R, left);
    int best = -2;
    for (int p = w->head; p < w->tail; ++p) {
        const int j = w->queue[p];
        const ms_cell *cl = &c->cell[j];
        if (!shareable(c, cl) || !held_by(c, j, r))
            continue;
        if (w->test_delay > 0)
            return p;
        if (!(cl->cost > 0))
            continue;
        best = best < 0 ? -1 : best; /* a candidate: "none" for now, not "done" */
        const double end = fmax(R - step_cost(c, cl, 0) * mine, left + step_cost(c, cl, 1) * speed);
        if (end < best_end) {
            best_end = end;
            best = p;
        }
    }
    return best;
}

/* answer the requests waiting (this rank's first thread, between cells) */
static void share_serve(ms_cells *c, work_share *w)
{
    const int me = ms_par_rank();
    int src, len;
    while (ms_par_probe(TAG_ASK, &src, &len)) {
        double ask[2];
        if (len != 2) { /* not a request of this protocol (cannot happen): off the line */
            double *junk = malloc((size_t)(len > 0 ? len : 1) * sizeof(double));
            if (!junk)
                break;
            ms_par_trecv(junk, len, src, TAG_ASK);
            free(junk);
            share_keep(w, ms_par_isend(&share_none, 1, src, TAG_GIVE), NULL);
            continue;
        }
        ms_par_trecv(ask, 2, src, TAG_ASK);
        int j = -1, p;
#pragma omp critical(ms_cells_queue)
        {
            p = share_pick(c, w, src, ask[0], ask[1]);
            if (p >= 0 && w->test_delay > 0 && w->threads == 1 && w->test_answers++ % 2 == 0)
                p = -1; /* tests: "none" first, the cell at the asker's next request */
            if (p >= 0) { /* out of the queue, the others keeping their order */
                j = w->queue[p];
                memmove(w->queue + p, w->queue + p + 1, (size_t)(w->tail - p - 1) * sizeof(int));
                w->tail--;
            }
        }
        if (p < 0) {
            share_keep(w, ms_par_isend(p == -2 ? &share_done : &share_none, 1, src, TAG_GIVE),
                       NULL);
            continue;
        }
        ms_cell *cl = &c->cell[j];
        const int n = cl->n;
        /* its holders as the new owner sees them: the old owner in, itself out */
        const int nh = c->holders_ptr[j + 1] - c->holders_ptr[j];
        double *b = malloc((size_t)(3 + nh + 2L * n) * sizeof(double));
        if (!b) { /* no memory to send it: it stays (back at the end of the queue) */
#pragma omp critical(ms_cells_queue)
            w->queue[w->tail++] = j;
            share_keep(w, ms_par_isend(&share_none, 1, src, TAG_GIVE), NULL);
            continue;
        }
        int at = 3, added = 0;
        for (int q = c->holders_ptr[j]; q < c->holders_ptr[j + 1]; ++q) {
            const int h = c->holders[q];
            if (!added && me < h) {
                b[at++] = me;
                added = 1;
            }
            if (h != src)
                b[at++] = h;
        }
        if (!added)
            b[at++] = me;
        b[0] = j;
        b[1] = n;
        b[2] = at - 3;
        for (int k = 0; k < n; ++k) {
            b[at + k] = c->S1[cl->vid[k]];
            b[at + n + k] = c->S2[cl->vid[k]];
        }
        share_keep(w, ms_par_isend(b, at + 2 * n, src, TAG_GIVE), b);
        cell_reset_solver(cl); /* nothing of it stays: the new owner sets it up */
        c->owner[j] = src;
        w->given[2 * w->ngiven] = j;
        w->given[2 * w->ngiven + 1] = src;
        w->ngiven++;
    }
}

/* note the holders of a cell this rank took (for the exchange) */
static int share_note_taken(work_share *w, int j, const double *h, int nh)
{
    if (w->ntaken + 2 + nh > w->captaken) {
        const int cap = 2 * (w->ntaken + 2 + nh) + 32;
        int *t = realloc(w->taken, (size_t)cap * sizeof(int));
        if (!t)
            return 0;
        w->taken = t;
        w->captaken = cap;
    }
    w->taken[w->ntaken++] = j;
    w->taken[w->ntaken++] = nh;
    for (int q = 0; q < nh; ++q)
        w->taken[w->ntaken++] = (int)h[q];
    return 1;
}

typedef struct solve_ctx { /* one thread's buffers for the cells' solves */
    double *work;
    ms_gmres_ws ws;
    int ok;
    ms_mg_compact cq;
    ms_mg_scratch msc;
} solve_ctx;

static void solve_cell(ms_cells *c, int i, double dt, const double *sums, solve_ctx *sx,
                       int *bad, int *rc, char *msg, size_t len);

/* This rank's first thread, its own cells done: take other ranks' cells
 * while they have some to give, then wait in the barrier, answering */
static void share_take_others(ms_cells *c, work_share *w, double dt, solve_ctx *sx, int *bad,
                              int *rc, char *msg, size_t len)
{
    const int me = ms_par_rank();
    for (;;) {
        if (!w->asking) {
            share_ask(w, 0);
            if (!w->asking)
                break;
        }
        int src, n;
        while (!ms_par_probe(TAG_GIVE, &src, &n)) {
            share_serve(c, w);
            share_complete(w, 0);
            sched_yield();
        }
        const int fits = n >= 1 && n <= w->in_cap;
        double *in = fits ? w->in : malloc((size_t)(n > 0 ? n : 1) * sizeof(double));
        if (in)
            ms_par_trecv(in, n, src, TAG_GIVE);
        w->asking = 0;
        if (!in) { /* a cell sent that could not be received: its step is lost */
            ms_err e;
            ms_err_set(&e, MS_ERR_NOMEM, "out of memory for a cell from rank %d", src);
            note_failure(0, MS_ERR_NOMEM, &e, bad, rc, msg, len);
            w->nvictims = 0;
            continue;
        }
        const int j = n >= 3 ? (int)in[0] : n == 1 && in[0] == share_done ? -2 : -1;
        if (j == -2) { /* "done" (src: the rank asked): never again in this step */
            int at = 0;
            for (int q = 0; q < w->nvictims; ++q)
                if (w->victims[q] != src)
                    w->victims[at++] = w->victims[q];
            w->nvictims = at;
        } else if (j < 0) { /* "none" for now: the next rank, then this one again */
            w->next++;
        }
        if (j < 0) {
            if (w->next >= w->nvictims)
                w->next = 0;
            if (!fits)
                free(in);
            continue;
        }
        ms_cell *cl = j < c->n ? &c->cell[j] : NULL;
        const int nh = (int)in[2];
        if (!fits || !cl || cl->absent || (int)in[1] != cl->n || nh < 0 ||
            n != 3 + nh + 2 * cl->n || !share_note_taken(w, j, in + 3, nh)) {
            ms_err e;
            ms_err_set(&e, fits ? MS_ERR_INTERNAL : MS_ERR_NOMEM,
                       "a cell from rank %d does not fit this rank's copy (or no memory)", src);
            note_failure(j < c->n ? j : 0, e.code, &e, bad, rc, msg, len);
            if (!fits)
                free(in);
            continue;
        }
        c->owner[j] = me;
        c->n_shared_here++;
        share_ask(w, step_cost(c, cl, 1) * share_speed(w)); /* the answer comes meanwhile */
        solve_cell(c, j, dt, in + 3 + nh, sx, bad, rc, msg, len);
    }
    ms_par_req *bar = ms_par_ibarrier();
    while (!ms_par_done(bar)) {
        share_serve(c, w);
        share_complete(w, 0);
        sched_yield();
    }
    share_complete(w, 1);
}

/* After the solves: every rank learns the new owners (one allgatherv of
 * the cells given, with their counts first), and the ranks that took
 * cells list their holders for the exchange.  Collective; an allocation
 * that fails anywhere fails on every rank. */
static int share_finish(ms_cells *c, work_share *w, ms_err *err)
{
    const int P = ms_par_size(), me = ms_par_rank();
    double *cnt = malloc((size_t)P * sizeof(double)), *all = NULL;
    int *counts = malloc((size_t)P * sizeof(int)), *displs = malloc((size_t)P * sizeof(int));
    int *hp = NULL, *hl = NULL, *where = NULL;
    int rc = MS_OK;
    long ok = cnt && counts && displs;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok)
        goto nomem;
    for (int r = 0; r < P; ++r) {
        counts[r] = 1;
        displs[r] = r;
    }
    cnt[me] = 2.0 * w->ngiven;
    ms_par_allgatherv(cnt + me, 1, cnt, counts, displs);
    long total = 0;
    for (int r = 0; r < P; ++r) {
        counts[r] = (int)cnt[r];
        displs[r] = (int)total;
        total += counts[r];
    }
    all = malloc((size_t)(total ? total : 1) * sizeof(double));
    ok = all != NULL;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok)
        goto nomem;
    for (int k = 0; k < 2 * w->ngiven; ++k)
        all[displs[me] + k] = w->given[k];
    ms_par_allgatherv(all + displs[me], counts[me], all, counts, displs);
    for (long k = 0; k + 1 < total; k += 2) {
        c->owner[(int)all[k]] = (int)all[k + 1];
        c->n_shared++;
    }
    /* the holders of the cells this rank took, from their old owners; the
     * other own cells' as they were */
    ok = 1;
    if (w->ntaken) {
        hp = calloc((size_t)c->n + 1, sizeof(int));
        where = malloc((size_t)c->n * sizeof(int));
        ok = hp && where;
        for (int i = 0; ok && i < c->n; ++i)
            where[i] = -1;
        for (int k = 0; ok && k < w->ntaken; k += 2 + w->taken[k + 1])
            where[w->taken[k]] = k;
        for (int i = 0; ok && i < c->n; ++i)
            hp[i + 1] = hp[i] + (c->owner[i] != me ? 0
                                 : where[i] >= 0 ? w->taken[where[i] + 1]
                                                 : c->holders_ptr[i + 1] - c->holders_ptr[i]);
        hl = ok ? malloc((size_t)(hp[c->n] ? hp[c->n] : 1) * sizeof(int)) : NULL;
        ok = hl != NULL;
    }
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok)
        goto nomem;
    if (w->ntaken) {
        for (int i = 0; i < c->n; ++i) {
            const int *from = where[i] >= 0 ? w->taken + where[i] + 2
                                            : c->holders + c->holders_ptr[i];
            memcpy(hl + hp[i], from, (size_t)(hp[i + 1] - hp[i]) * sizeof(int));
        }
        free(c->holders_ptr);
        free(c->holders);
        c->holders_ptr = hp;
        c->holders = hl;
        hp = hl = NULL;
    }
    goto done;
nomem:
    rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory sharing the cells' owners");
done:
    free(cnt);
    free(counts);
    free(displs);
    free(all);
    free(hp);
    free(hl);
    free(where);
    return rc;
}

/* One cell's step on this thread, with the convex splitting where Newton's
 * linearisation leaves the range; a failure is noted (note_failure). */
static void solve_cell(ms_cells *c, int i, double dt, const double *sums, solve_ctx *sx,
                       int *bad, int *rc, char *msg, size_t len)
{
    ms_cell *cl = &c->cell[i];
    ms_err e;
#pragma omp atomic
    c->timers.solved_vertices += cl->n;
    sx->ws.n = 2 * cl->n;
    int r = sx->work && sx->ok
                ? cell_solve(c, cl, dt, 0, sums, sx->work, &sx->ws, &sx->cq, &sx->msc, &e)
                : ms_err_set(&e, MS_ERR_NOMEM, "out of memory for a cell solve");
    if (r == 1) { /* Newton linearisation left the range: convex splitting */
        cl->n_convex++;
        r = cell_solve(c, cl, dt, 1, sums, sx->work, &sx->ws, &sx->cq, &sx->msc, &e);
        if (r == 1)
            r = ms_err_set(&e, MS_ERR_NUMERIC,
                           "phi = %g at fine vertex %d left [-%g, %g] also with the "
                           "convex splitting (time step too large or interface "
                           "under-resolved)",
                           cl->bad_value, cl->bad_vertex, MS_CELL_PHI_LIMIT, MS_CELL_PHI_LIMIT);
    }
    if (r < 0)
        note_failure(i, r, &e, bad, rc, msg, len);
}

int ms_cells_step(ms_cells *c, double dt, ms_err *err)
{
    if (!(dt > 0) || !isfinite(dt))
        return ms_err_set(err, MS_ERR_ARG, "time step %g must be positive", dt);
    /* the owners (and in a distributed run the cells each rank holds)
     * first: the interaction sums need every cell that meets a rank's own */
    if (!c->owner || c->owner_n != c->n)
        MS_TRY(new_owners(c, err));
    else
        halo_trim(c);
    double t0 = now();
    ensure_geometry(c);
    accumulate(c);
    if (c->mesh_velocity || c->p.v0 != 0)
        MS_TRY(transport_geometry(c, err));
    double t1 = now();
    c->timers.interaction += t1 - t0;
    int maxn = 0;
    for (int i = 0; i < c->n; ++i)
        if (c->cell[i].n > maxn)
            maxn = c->cell[i].n;
    int rc = MS_OK;
    char msg[sizeof err->msg] = "";
    int bad = -1;
    const int me = ms_par_rank();
    work_share w;
    MS_TRY(share_setup(c, &w, maxn, err));
    if (w.on && w.test_delay > 0 && me % 2 == 1) { /* tests: odd ranks start late */
        struct timespec ts = {(time_t)w.test_delay,
                              (long)(1e9 * (w.test_delay - (double)(time_t)w.test_delay))};
        nanosleep(&ts, NULL);
    }
#pragma omp parallel
    {
        solve_ctx sx = {0};
        ms_err e0;
        sx.work = malloc((size_t)maxn * 11 * sizeof(double));
        sx.ok = ms_gmres_ws_init(&sx.ws, 2 * maxn, 20, &e0) == MS_OK;
        int first = 1;
#ifdef _OPENMP
        first = omp_get_thread_num() == 0; /* the thread that may call MPI (par.h) */
#endif
#pragma omp single nowait
        {
            if (c->side_job) /* one thread; the others take cells meanwhile */
                c->side_job(c->side_ctx);
        }
        if (w.on && first) /* requests of ranks already done (the tests' late ranks) */
            share_serve(c, &w);
        for (;;) { /* this rank's cells, as they come */
            int last, i = share_take(&w, &last);
            if (i < 0)
                break;
            const ms_cell *cl = &c->cell[i];
            const double expect = w.on && cl->cost > 0 ? step_cost(c, cl, 0) : 0;
            if (w.on && first && last) /* ask now: the answer comes during the solve */
                share_ask(&w, expect * share_speed(&w));
            solve_cell(c, i, dt, NULL, &sx, &bad, &rc, msg, sizeof msg);
            if (expect > 0) {
                const double took = cl->t_assemble + cl->t_factor + cl->t_gmres;
#pragma omp atomic
                w.actual += took;
#pragma omp atomic
                w.expected += expect;
            }
            if (w.on && first)
                share_serve(c, &w);
        }
        if (w.on && first)
            share_take_others(c, &w, dt, &sx, &bad, &rc, msg, sizeof msg);
        free(sx.work);
        ms_mg_compact_free(&sx.cq);
        ms_mg_scratch_free(&sx.msc);
        if (sx.ok)
            ms_gmres_ws_free(&sx.ws);
    }
    if (w.on) {
        int rs = share_finish(c, &w, err);
        if (rs < 0) {
            share_free(&w);
            return rs;
        }
    }
    share_free(&w);
    double t2 = now();
    c->timers.solve += t2 - t1;
    const unsigned long long test_seed = test_costs_seed();
    for (int i = 0; i < c->n; ++i) { /* thread-seconds, summed over the cells */
        ms_cell *cl = &c->cell[i];
        c->timers.assemble += cl->t_assemble;
        c->timers.factor += cl->t_factor;
        c->timers.gmres += cl->t_gmres;
        if (c->owner[i] == me) { /* what migrate needs, shared in the exchange */
            /* a step with a whole new hierarchy (after a restart, a checkpoint,
             * a support rebuild or a move) is not typical: not counted */
            cl->t_step = cl->full_setup ? -1
                                        : (cl->t_assemble + cl->t_factor + cl->t_gmres) /
                                              cost_unit_done(c, cl);
            if (test_seed && cl->t_step > 0)
                cl->t_step = test_cost(test_seed, c->step, i);
            cl->full_setup = 0;
            if (!owners_split(c)) /* else in migrate, on every rank from the shared t_step */
                cost_update(cl);
        }
        cl->t_assemble = cl->t_factor = cl->t_gmres = 0;
    }
    if (ms_par_size() > 1) {
        double tx = now();
        rc = exchange(c, dt, rc, bad, msg, err);
        t2 = now();
        c->timers.exchange += t2 - tx;
        if (rc < 0)
            return rc;
    } else if (rc < 0) {
        return ms_err_set(err, rc, "cell %d, step %ld (t = %.6g): %s", bad, c->step + 1,
                          c->t + dt, msg);
    }
    /* supports follow the cells (on every rank: the same data, the same
     * result).  Each rebuild touches only its own cell and a scratch of its
     * thread, so they run in parallel; the result does not depend on the
     * thread, and the failure reported is that of the lowest cell index */
    int *todo = malloc((size_t)(c->n ? c->n : 1) * sizeof(int)), ntodo = 0;
    if (!todo)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory rebuilding supports");
    /* which ones (a scan of every held support: in parallel), then their
     * indices in ascending order */
#pragma omp parallel for schedule(dynamic, 4) if (c->n > 8)
    for (int i = 0; i < c->n; ++i)
        todo[i] = needs_rebuild(c, &c->cell[i]);
    for (int i = 0; i < c->n; ++i)
        if (todo[i])
            todo[ntodo++] = i;
    int nthr = 1;
#ifdef _OPENMP
    nthr = omp_get_max_threads();
#endif
    if (nthr > MS_CELLS_REBUILD_THREADS)
        nthr = MS_CELLS_REBUILD_THREADS;
    if (nthr > ntodo)
        nthr = ntodo > 0 ? ntodo : 1;
    const int nvf = c->fm->mesh.nv, nff = c->fm->mesh.nf;
    for (int t = 0; t < nthr; ++t)
        if (!scratch_init(&c->scr[t], nvf, nff)) {
            free(todo);
            return ms_err_set(err, MS_ERR_NOMEM, "out of memory rebuilding supports");
        }
    bad = -1;
#pragma omp parallel for schedule(dynamic, 1) num_threads(nthr) if (nthr > 1)
    for (int q = 0; q < ntodo; ++q) {
        int tid = 0;
#ifdef _OPENMP
        tid = omp_get_thread_num();
#endif
        int i = todo[q];
        ms_err e;
        int r = rebuild(c, &c->scr[tid], &c->cell[i], &e);
        if (r < 0)
            note_failure(i, r, &e, &bad, &rc, msg, sizeof msg);
    }
    free(todo);
    if (owners_split(c)) { /* every holder of a cell meets its failure: agree on the first */
        long first;
        ms_err e;
        if (agree_failure(c, bad, rc, msg, &first, &e) < 0) {
            bad = (int)first;
            rc = e.code;
            memcpy(msg, e.msg, sizeof msg);
        }
    }
    if (bad >= 0) {
        /* during a run a support that cannot be rebuilt is a numerical
         * failure (a cell that vanished), not bad input */
        ms_err_set(err, rc, "%s", msg);
        return ms_err_prefix(err, rc == MS_ERR_NOMEM ? rc : MS_ERR_NUMERIC,
                             "cell %d, step %ld (t = %.6g): support update", bad, c->step + 1,
                             c->t + dt);
    }
    ensure_geometry(c); /* the rebuilt supports */
    double t3 = now();
    c->timers.support += t3 - t2;
    MS_TRY(centres_and_directions(c, dt, err));
    if (owners_split(c)) { /* moves, then the cells each rank now needs */
        int *prev = malloc((size_t)c->n * sizeof(int));
        long ok = prev != NULL;
        ms_par_allreduce(&ok, 1, MS_PAR_MIN);
        if (!ok) {
            free(prev);
            return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the halo");
        }
        memcpy(prev, c->owner, (size_t)c->n * sizeof(int));
        migrate(c);
        rc = halo_update(c, prev, err);
        free(prev);
        if (rc < 0)
            return rc;
        ensure_geometry(c); /* the cells that arrived */
    }
    c->timers.centres += now() - t3;
    c->t += dt;
    c->step++;
    return MS_OK;
}

/* A pass over the dense table of the cells with phi > -0.5 at each fine
 * vertex (ms_cells_neighbours): with who NULL the counts into off[v + 1],
 * else who filled at off[v] + fill[v]; the entries visited are returned.
 * In parallel over ranges of vertices, each thread visiting the cells in
 * ascending order (as accumulate), so every vertex lists its cells
 * ascending on any number of threads. */
static long long vertex_table_pass(const ms_cells *c, int nv, int *off, int *fill, int *who)
{
    long long tot = 0;
#pragma omp parallel reduction(+ : tot) if (c->n > 8)
    {
        int v0, v1;
        thread_vertex_range(nv, &v0, &v1);
        for (int i = 0; i < c->n; ++i) {
            const ms_cell *cl = &c->cell[i];
            int kr[2];
            support_range(cl, v0, v1, kr);
            for (int k = kr[0]; k < kr[1]; ++k)
                if (cl->phi[k] > -0.5) {
                    const int v = cl->vid[k];
                    if (who)
                        who[off[v] + fill[v]++] = i;
                    else
                        off[v + 1]++;
                    tot++;
                }
        }
    }
    return tot;
}

/* off[v + 1] from the count of vertex v to the sum of the counts up to v
 * (off[0] = 0), in parallel over the ranges of vertex_table_pass, which
 * wrote each range's counts on its thread: exact integer sums, the same on
 * any number of threads.  The caller checked that the total fits. */
static void offsets_from_counts(int *off, int nv)
{
    enum { MAX_PARTS = 256 };
    long long part[MAX_PARTS + 1] = {0};
    int nthr = 1;
#ifdef _OPENMP
    nthr = omp_get_max_threads() < MAX_PARTS ? omp_get_max_threads() : MAX_PARTS;
#endif
#pragma omp parallel num_threads(nthr) if (nv > 100000)
    {
        int v0, v1, t = 0;
#ifdef _OPENMP
        t = omp_get_thread_num();
#endif
        thread_vertex_range(nv, &v0, &v1);
        long long at = 0;
        for (int v = v0; v < v1; ++v)
            at += off[v + 1];
        part[t + 1] = at;
#pragma omp barrier
        at = 0;
        for (int q = 0; q <= t; ++q)
            at += part[q];
        for (int v = v0; v < v1; ++v) {
            at += off[v + 1];
            off[v + 1] = (int)at;
        }
    }
}

int ms_cells_neighbours(ms_cells *c, ms_err *err)
{
    double t0 = now();
    const int nv = c->fm->mesh.nv, n = c->n;
    /* the cells with phi > -0.5 at each fine vertex (counting sort, cells
     * ascending), then each cell's neighbours from the vertices of its own
     * {phi > -0.5}: two passes over the cells (count, fill), each cell on
     * its own with a per-thread marker, the lists sorted ascending (as the
     * relation is symmetric, j is in i's list iff i is in j's).  In a
     * distributed run each rank does the passes for the cells it owns and
     * the lists are then shared (owners_split); the vertex table comes
     * from the held cells, which include every cell with phi > -0.5 at an
     * own cell's vertex ("Halo"). */
    const int split = owners_split(c), me = ms_par_rank();
    /* the table of the cells at each vertex, by counting sort.  Dense (the
     * held supports a large part of the mesh, as with one rank): offsets over
     * the whole mesh, v's cells at who[off[v] .. off[v + 1]).  Sparse (a
     * rank holding a small part of the cells): only the touched vertices,
     * in the persistent pairs c->vt (start, count), so the cost follows the
     * held cells, not the fine mesh (use_lists).  (Pairs in the dense case
     * cost 10-15 % more: they double the table's share of the cache.) */
    const long long held = held_support(c);
    long long tot = 0;
    const int dense = !use_lists(held, nv);
    if (!dense && !c->vt)
        c->vt = calloc((size_t)nv * 2, sizeof(int));
    int *vt = c->vt, *off = dense ? calloc((size_t)nv + 1, sizeof(int)) : NULL;
    int *deg = calloc((size_t)n + 1, sizeof(int));
    long *ldeg = split ? malloc(((size_t)n + 1) * sizeof(long)) : NULL;
    int *who = NULL, *nb = NULL, *touched = NULL, nt = 0;
    long fail = (dense ? !off : !vt) || !deg || (split && !ldeg);
    if (!fail && !dense) /* room for every touched vertex */
        fail = !(touched = malloc((size_t)(held ? held : 1) * sizeof(int)));
    if (!fail && dense) /* the counts */
        tot = vertex_table_pass(c, nv, off, NULL, NULL);
    for (int i = 0; i < n && !fail && !dense; ++i)
        for (int k = 0; k < c->cell[i].n; ++k)
            if (c->cell[i].phi[k] > -0.5) {
                const int v = c->cell[i].vid[k];
                tot++;
                if (vt[2 * v + 1]++ == 0)
                    touched[nt++] = v;
            }
    if (!fail) {
        who = malloc((size_t)(tot ? tot : 1) * sizeof(int));
        fail = !who || tot > INT_MAX;
    }
    if (!fail && dense) {
        offsets_from_counts(off, nv);
        int *fill = calloc((size_t)nv, sizeof(int));
        fail = !fill;
        if (fill)
            vertex_table_pass(c, nv, off, fill, who);
        free(fill);
    } else if (!fail) {
        for (int q = 0, at = 0; q < nt; ++q) {
            const int v = touched[q];
            vt[2 * v] = at;
            at += vt[2 * v + 1];
            vt[2 * v + 1] = 0; /* refilled below */
        }
        for (int i = 0; i < n; ++i)
            for (int k = 0; k < c->cell[i].n; ++k)
                if (c->cell[i].phi[k] > -0.5) {
                    const int v = c->cell[i].vid[k];
                    who[vt[2 * v] + vt[2 * v + 1]++] = i;
                }
    }
    /* split: a failure on any rank stops all, agreed before each exchange */
    for (int pass = 0; pass < 2; ++pass) {
        if (split)
            ms_par_allreduce(&fail, 1, MS_PAR_MAX);
        if (fail)
            break;
        if (pass == 1) {
            if (split) { /* the owners' counts on every rank */
                for (int i = 0; i < n; ++i)
                    ldeg[i] = deg[i + 1];
                ms_par_allreduce(ldeg, n, MS_PAR_SUM);
                for (int i = 0; i < n; ++i)
                    deg[i + 1] = (int)ldeg[i];
            }
            for (int i = 0; i < n; ++i)
                deg[i + 1] += deg[i];
            nb = malloc((size_t)(deg[n] ? deg[n] : 1) * sizeof(int));
            fail = !nb;
            if (split)
                ms_par_allreduce(&fail, 1, MS_PAR_MAX);
            if (fail)
                break;
        }
#pragma omp parallel if (n > 8)
        {
            int *mark = malloc((size_t)(n ? n : 1) * sizeof(int));
            if (!mark) {
#pragma omp atomic write
                fail = 1;
            } else {
                for (int j = 0; j < n; ++j)
                    mark[j] = -1;
            }
#pragma omp for schedule(dynamic, 4)
            for (int i = 0; i < n; ++i) {
                if (!mark || (split && c->owner[i] != me))
                    continue;
                const ms_cell *cl = &c->cell[i];
                int m = 0, *out = pass == 1 ? nb + deg[i] : NULL;
                mark[i] = i;
                for (int k = 0; k < cl->n; ++k) {
                    if (!(cl->phi[k] > -0.5))
                        continue;
                    const int v = cl->vid[k];
                    const int q0 = dense ? off[v] : vt[2 * v];
                    const int q1 = dense ? off[v + 1] : q0 + vt[2 * v + 1];
                    for (int q = q0; q < q1; ++q) {
                        int j = who[q];
                        if (mark[j] == i)
                            continue;
                        mark[j] = i;
                        if (out) { /* insertion into the sorted list */
                            int r = m;
                            while (r > 0 && out[r - 1] > j) {
                                out[r] = out[r - 1];
                                --r;
                            }
                            out[r] = j;
                        }
                        m++;
                    }
                }
                if (pass == 0)
                    deg[i + 1] = m;
            }
            free(mark);
        }
    }
    if (split) /* the fill pass's markers (every rank gets here, agreed or not) */
        ms_par_allreduce(&fail, 1, MS_PAR_MAX);
    if (split && !fail) { /* the lists of the other ranks' cells */
        double *v = malloc((size_t)(deg[n] ? deg[n] : 1) * sizeof(double));
        long *loff = ldeg; /* reused: the list offsets */
        for (int i = 0; i <= n; ++i)
            loff[i] = deg[i];
        for (int i = 0; v && i < n; ++i)
            if (c->owner[i] == me)
                for (int q = deg[i]; q < deg[i + 1]; ++q)
                    v[q] = nb[q];
        long ok = v != NULL;
        ms_par_allreduce(&ok, 1, MS_PAR_MIN);
        fail = !ok || share_cell_data(c, v, loff, err) < 0;
        for (int i = 0; v && !fail && i < n; ++i)
            if (c->owner[i] != me)
                for (int q = deg[i]; q < deg[i + 1]; ++q)
                    nb[q] = (int)v[q];
        free(v);
    }
    for (int q = 0; q < nt; ++q) /* the pairs' counts back to zero */
        vt[2 * touched[q] + 1] = 0;
    free(off);
    free(touched);
    free(who);
    free(ldeg);
    if (fail) {
        free(deg);
        free(nb);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for neighbours");
    }
    /* the relation is symmetric: with lists from several ranks, a check
     * that they fit together (the same data, so the same verdict, on every
     * rank) */
    for (int i = 0; split && i < n; ++i)
        for (int q = deg[i]; q < deg[i + 1]; ++q) {
            const int j = nb[q];
            int found = 0;
            if (j >= 0 && j < n)
                for (int r = deg[j]; r < deg[j + 1] && !found; ++r)
                    found = nb[r] == i;
            if (!found) {
                free(deg);
                free(nb);
                return ms_err_set(err, MS_ERR_INTERNAL,
                                  "neighbour lists of the ranks disagree (cell %d lists %d)", i, j);
            }
        }
    free(c->nb_ptr);
    free(c->nb);
    c->nb_ptr = deg;
    c->nb = nb;
    for (int i = 0; i < n; ++i)
        c->cell[i].n_neigh = deg[i + 1] - deg[i];
    c->timers.neighbours += now() - t0;
    return MS_OK;
}

double ms_cells_energy(const ms_cells *c)
{
    double a, b;
    ms_cells_energy_parts(c, &a, &b);
    return a + b;
}

/*
 * The energies cell by cell: ch[i] the Cahn-Hilliard part of cell i (its
 * triangles), in[i] the interaction at the fine vertices whose lowest
 * covering cell is i (nodal quadrature of the sum over ordered pairs), for
 * the held cells (own_only: this rank's own).  The sums at a vertex run
 * over the held cells in index order; a rank holds every cell that meets
 * its own, so at its own cells' vertices they and the lowest covering cell
 * are the serial ones, and the parts are the serial parts bitwise.  The
 * totals are then summed in cell order (ms_cells_energy_parts,
 * ms_cells_energy_parts_all), the same with any number of ranks.
 */
static int energy_cells(const ms_cells *c, int own_only, double *ch, double *in)
{
    const ms_cell_params *p = &c->p;
    const ms_finemesh *fm = c->fm;
    const int nv = fm->mesh.nv;
    double *s1 = calloc((size_t)nv, sizeof(double)), *s1q = calloc((size_t)nv, sizeof(double));
    double *sw = calloc((size_t)nv, sizeof(double)), *swq = calloc((size_t)nv, sizeof(double));
    int *low = malloc((size_t)nv * sizeof(int));
    int ok = s1 && s1q && sw && swq && low;
    for (int v = 0; ok && v < nv; ++v)
        low[v] = -1;
    /* the sums at each vertex over its cells in ascending order, in parallel
     * over ranges of vertices (as accumulate), then each cell's parts in
     * parallel over the cells */
#pragma omp parallel if (ok && c->n > 8)
    {
        int v0, v1;
        thread_vertex_range(nv, &v0, &v1);
        for (int i = 0; ok && i < c->n; ++i) {
            const ms_cell *cl = &c->cell[i];
            int kr[2];
            support_range(cl, v0, v1, kr);
            for (int k = kr[0]; k < kr[1]; ++k) {
                const int v = cl->vid[k];
                double f = cl->phi[k], a = (f + 1) * (f + 1),
                       w = 0.25 * (1 - f * f) * (1 - f * f);
                s1[v] += a;
                s1q[v] += a * a;
                sw[v] += w;
                swq[v] += w * w;
                if (low[v] < 0)
                    low[v] = i;
            }
        }
    }
#pragma omp parallel for schedule(dynamic, 2) if (ok && c->n > 8)
    for (int i = 0; i < c->n; ++i) {
        const ms_cell *cl = &c->cell[i];
        ch[i] = in[i] = 0;
        if (!ok || cl->absent || (own_only && !ms_cells_owns(c, i)))
            continue;
        double F = 0;
        for (int t = 0; t < cl->nt; ++t) {
            int tt = cl->tri[t];
            const int *lq = cl->ltri + 3 * t;
            double u3[3] = {cl->phi[lq[0]], cl->phi[lq[1]], cl->phi[lq[2]]}, gr[3];
            tri_grad(fm, tt, u3, gr);
            double bT = 0, pot = 0;
            for (int q = 0; q < 3; ++q) {
                double b, db, f = u3[q];
                degennes(f, p->delta, &b, &db);
                bT += b / 3;
                pot += b * 0.25 * (1 - f * f) * (1 - f * f) / p->eps / 3;
            }
            double area = ms_fine_face_area(fm, tt);
            F += area * (bT * 0.5 * p->eps * (gr[0] * gr[0] + gr[1] * gr[1] + gr[2] * gr[2]) + pot) /
                 p->Ca;
        }
        ch[i] = F;
        F = 0;
        for (int k = 0; k < cl->n; ++k) {
            const int v = cl->vid[k];
            if (low[v] == i)
                F += fm->geom.mass[v] *
                     (p->a_rep * (s1[v] * s1[v] - s1q[v]) - p->a_att * (sw[v] * sw[v] - swq[v])) /
                     p->In;
        }
        in[i] = F;
    }
    free(s1);
    free(s1q);
    free(sw);
    free(swq);
    free(low);
    return ok;
}

static void energy_totals(const ms_cells *c, const double *ch, const double *in, double *F_ch,
                          double *F_int)
{
    double a = 0, b = 0;
    for (int i = 0; i < c->n; ++i) {
        a += ch[i];
        b += in[i];
    }
    if (F_ch)
        *F_ch = a;
    if (F_int)
        *F_int = b;
}

void ms_cells_energy_parts(const ms_cells *c, double *F_ch, double *F_int)
{
    double *ch = malloc((size_t)(c->n ? c->n : 1) * sizeof(double));
    double *in = malloc((size_t)(c->n ? c->n : 1) * sizeof(double));
    int all = 1; /* a rank that lacks cells cannot sum them (ms_cells_energy_parts_all) */
    for (int i = 0; i < c->n; ++i)
        all &= !c->cell[i].absent;
    if (all && ch && in && energy_cells(c, 0, ch, in)) {
        energy_totals(c, ch, in, F_ch, F_int);
    } else {
        if (F_ch)
            *F_ch = NAN;
        if (F_int)
            *F_int = NAN;
    }
    free(ch);
    free(in);
}

int ms_cells_energy_parts_all(const ms_cells *c, double *F_ch, double *F_int, ms_err *err)
{
    if (ms_par_size() <= 1 || !c->need || !c->owner) {
        ms_cells_energy_parts(c, F_ch, F_int);
        return MS_OK;
    }
    const int n = c->n;
    double *v = malloc((size_t)(n ? n : 1) * 2 * sizeof(double));
    double *ch = malloc((size_t)(n ? n : 1) * sizeof(double));
    double *in = malloc((size_t)(n ? n : 1) * sizeof(double));
    long *off = malloc(((size_t)n + 1) * sizeof(long));
    long ok = v && ch && in && off && energy_cells(c, 1, ch, in);
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    int rc = ok ? MS_OK : ms_err_set(err, MS_ERR_NOMEM, "out of memory for the cell energies");
    if (ok) { /* the owners' parts on every rank, then the same sums */
        for (int i = 0; i <= n; ++i)
            off[i] = 2L * i;
        for (int i = 0; i < n; ++i) {
            v[2 * i] = ch[i];
            v[2 * i + 1] = in[i];
        }
        rc = share_cell_data(c, v, off, err);
        for (int i = 0; i < n && rc >= 0; ++i) {
            ch[i] = v[2 * i];
            in[i] = v[2 * i + 1];
        }
        if (rc >= 0)
            energy_totals(c, ch, in, F_ch, F_int);
    }
    free(v);
    free(ch);
    free(in);
    free(off);
    return rc;
}

/*
 * The frame fields: the two largest phi_i at every fine vertex and their
 * cells (-1 and cell -1 where there are none).  The comparisons run over
 * the held cells in index order, strictly greater first, so the first
 * cell wins a tie.  In a distributed run each vertex is reported by the
 * owner of its lowest covering cell.  That rank holds every cell covering
 * the vertex (their supports meet its cell's there), so its values are the
 * serial ones.  The rank whose range of the fine vertices holds the vertex
 * receives 5 doubles for it (one alltoallv), instead of the cells
 * themselves.  Where rank 0 holds every cell (a small run, or after
 * ms_cells_gather_root, as for the failed state, whose halo copies are not
 * the owners') it reports every vertex alone.
 */
/* cell i with phi = f at entry q of the two largest (p1, c1; p2, c2) */
static inline void top2_update(double *p1, int *c1, double *p2, int *c2, long q, double f, int i)
{
    if (f > p1[q]) {
        p2[q] = p1[q];
        c2[q] = c1[q];
        p1[q] = f;
        c1[q] = i;
    } else if (f > p2[q]) {
        p2[q] = f;
        c2[q] = i;
    }
}

static void top2_held(const ms_cells *c, double *p1, int *c1, double *p2, int *c2, int *low)
{
    const int nv = c->fm->mesh.nv;
    for (int v = 0; v < nv; ++v) {
        c1[v] = c2[v] = -1;
        p1[v] = p2[v] = -1;
        if (low)
            low[v] = -1;
    }
    for (int i = 0; i < c->n; ++i) { /* an absent cell has no support here (n = 0) */
        const ms_cell *cl = &c->cell[i];
        for (int k = 0; k < cl->n; ++k) {
            const int v = cl->vid[k];
            const double f = cl->phi[k];
            if (low && low[v] < 0)
                low[v] = i;
            top2_update(p1, c1, p2, c2, v, f, i);
        }
    }
}

/* the position of v in the ascending list u[0..n) at or after *at (v is in
 * it), *at moved there: the held supports are ascending too */
static long sorted_find(const int *u, long n, long *at, int v)
{
    long lo = *at;
    if (lo >= n || u[lo] > v)
        lo = 0;
    *at = lower_bound_from(u, lo, n, v);
    return *at;
}

/* The reports of this rank in a distributed frame (5 doubles each: v, p1,
 * c1, p2, c2 as top2_held computes them; *out malloc'ed, *count of them,
 * in ascending v): the vertices whose lowest covering held cell it owns,
 * or (all) every vertex its held cells cover.  lists: over the sorted union of the held
 * supports (O(held support) memory), else by a sweep of the fine mesh.
 * 0 where out of memory. */
static int top2_reports(const ms_cells *c, int lists, int all, double **out, long *count)
{
    const int nv = c->fm->mesh.nv;
    long h = 0, m = 0, mine = 0, nu = 0;
    for (int i = 0; i < c->n; ++i)
        h += c->cell[i].n;
    *out = NULL;
    *count = 0;
    int *u = NULL;
    if (lists) { /* the union of the held supports, ascending */
        if (!(u = malloc((size_t)(h ? h : 1) * sizeof(int))))
            return 0;
        for (int i = 0; i < c->n; ++i)
            for (int k = 0; k < c->cell[i].n; ++k)
                u[m++] = c->cell[i].vid[k];
        ms_sort_ints(u, (int)m);
        for (long k = 0; k < m; ++k)
            if (nu == 0 || u[k] != u[nu - 1])
                u[nu++] = u[k];
    }
    const size_t len = (size_t)(lists ? nu : nv) + 1;
    double *p1 = malloc(len * sizeof(double)), *p2 = malloc(len * sizeof(double));
    int *c1 = malloc(len * sizeof(int)), *c2 = malloc(len * sizeof(int)),
        *low = malloc(len * sizeof(int));
    int ok = p1 && p2 && c1 && c2 && low;
    if (ok && !lists)
        top2_held(c, p1, c1, p2, c2, low);
    for (long q = 0; ok && lists && q < nu; ++q) {
        c1[q] = c2[q] = low[q] = -1;
        p1[q] = p2[q] = -1;
    }
    for (int i = 0; ok && lists && i < c->n; ++i) { /* top2_held over the union */
        const ms_cell *cl = &c->cell[i];
        long at = 0;
        for (int k = 0; k < cl->n; ++k) {
            const long q = sorted_find(u, nu, &at, cl->vid[k]);
            const double f = cl->phi[k];
            if (low[q] < 0)
                low[q] = i;
            top2_update(p1, c1, p2, c2, q, f, i);
        }
    }
    const long nq = lists ? nu : nv;
    for (long q = 0; ok && q < nq; ++q)
        mine += low[q] >= 0 && (all || ms_cells_owns(c, low[q]));
    double *sb = ok ? malloc((size_t)(mine > 0 ? mine : 1) * 5 * sizeof(double)) : NULL;
    ok = ok && sb;
    for (long q = 0, r = 0; ok && q < nq; ++q)
        if (low[q] >= 0 && (all || ms_cells_owns(c, low[q]))) {
            double *e = sb + 5 * r++;
            e[0] = lists ? u[q] : (double)q;
            e[1] = p1[q];
            e[2] = c1[q];
            e[3] = p2[q];
            e[4] = c2[q];
        }
    free(u);
    free(p1);
    free(p2);
    free(c1);
    free(c2);
    free(low);
    if (!ok) {
        free(sb);
        return 0;
    }
    *out = sb;
    *count = mine;
    return 1;
}

/* the rank whose range holds v: the last r with start[r] <= v (start[P] = nv) */
static int range_rank(const long *start, int P, int v)
{
    int lo = 0, hi = P - 1;
    while (lo < hi) {
        const int mid = (lo + hi + 1) / 2;
        if (start[mid] <= v)
            lo = mid;
        else
            hi = mid - 1;
    }
    return lo;
}

int ms_cells_phi_top2_range(const ms_cells *c, int from, int to, double *p1, int *c1,
                            double *p2, int *c2, ms_err *err)
{
    const int nv = c->fm->mesh.nv;
    if (ms_par_size() <= 1 || !c->need) { /* every cell here */
        if (from == 0 && to == nv) {
            top2_held(c, p1, c1, p2, c2, NULL);
            return MS_OK;
        }
        if (from < 0 || from > to || to > nv)
            return ms_err_set(err, MS_ERR_ARG, "frame fields: vertices %d..%d of a mesh of %d",
                              from, to, nv);
        double *q1 = malloc((size_t)nv * sizeof(double)), *q2 = malloc((size_t)nv * sizeof(double));
        int *d1 = malloc((size_t)nv * sizeof(int)), *d2 = malloc((size_t)nv * sizeof(int));
        const int ok = q1 && q2 && d1 && d2;
        if (ok) {
            top2_held(c, q1, d1, q2, d2, NULL);
            memcpy(p1, q1 + from, (size_t)(to - from) * sizeof(double));
            memcpy(p2, q2 + from, (size_t)(to - from) * sizeof(double));
            memcpy(c1, d1 + from, (size_t)(to - from) * sizeof(int));
            memcpy(c2, d2 + from, (size_t)(to - from) * sizeof(int));
        }
        free(q1);
        free(q2);
        free(d1);
        free(d2);
        return ok ? MS_OK : ms_err_set(err, MS_ERR_NOMEM, "out of memory for the frame fields");
    }
    const int P = ms_par_size(), me = ms_par_rank();
    /* rank 0 holding every cell (a small run, or after ms_cells_gather_root)
     * reports every vertex, the others none */
    long full = ms_par_root();
    for (int i = 0; full && i < c->n; ++i)
        full = !c->cell[i].absent;
    ms_par_allreduce(&full, 1, MS_PAR_MAX);
    int rc = MS_OK;
    double *range = malloc(2 * (size_t)P * sizeof(double)), *cnt = malloc(2 * (size_t)P * sizeof(double)),
           *sb = NULL, *rb = NULL;
    long *start = malloc((size_t)(P + 1) * sizeof(long)), mine = 0, total = 0;
    int *sc = calloc((size_t)P, sizeof(int)), *sd = calloc((size_t)P, sizeof(int)),
        *rn = calloc((size_t)P, sizeof(int)), *rd = calloc((size_t)P, sizeof(int)),
        *two = malloc((size_t)P * sizeof(int)), *dis = malloc((size_t)P * sizeof(int));
    long ok = range && cnt && start && sc && sd && rn && rd && two && dis;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok)
        goto done;
    range[2 * me] = from;
    range[2 * me + 1] = to;
    for (int r = 0; r < P; ++r) {
        two[r] = 2;
        dis[r] = 2 * r;
    }
    ms_par_allgatherv(range + 2 * me, 2, range, two, dis);
    for (int r = 0; r < P && rc == MS_OK; ++r) /* the ranges tile the mesh in rank order */
        if (range[2 * r] != (r ? range[2 * r - 1] : 0) || range[2 * r + 1] < range[2 * r] ||
            (r == P - 1 && range[2 * r + 1] != nv))
            rc = ms_err_set(err, MS_ERR_ARG, "frame fields: rank %d's vertices %.0f..%.0f do "
                            "not follow on from the ranks before it (mesh of %d)", r,
                            range[2 * r], range[2 * r + 1], nv);
    if (rc != MS_OK) /* the same on every rank */
        goto done;
    for (int r = 0; r <= P; ++r)
        start[r] = r < P ? (long)range[2 * r] : nv;
    /* the reports, in ascending vertex order: one block for each rank,
     * whose range holds its vertices */
    if (!full || ms_par_root())
        ok = top2_reports(c, use_lists(held_support(c), nv), (int)full, &sb, &mine);
    for (long k = 0; ok && k < mine; ++k)
        sc[range_rank(start, P, (int)sb[5 * k])] += 5;
    for (int r = 1; r < P; ++r)
        sd[r] = sd[r - 1] + sc[r - 1];
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok)
        goto done;
    /* the counts to every rank, then the reports */
    for (int r = 0; r < P; ++r) {
        cnt[r] = sc[r];
        two[r] = 1;
        dis[r] = r;
    }
    ms_par_alltoallv(cnt, two, dis, cnt + P, two, dis);
    for (int r = 0; r < P; ++r) {
        rn[r] = (int)cnt[P + r];
        rd[r] = r ? rd[r - 1] + rn[r - 1] : 0;
        total += rn[r];
    }
    ok = total < 2147483647L && (rb = malloc((size_t)(total > 0 ? total : 1) * sizeof(double)));
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok)
        goto done;
    ms_par_alltoallv(sb, sc, sd, rb, rn, rd);
    free(sb);
    sb = NULL;
    for (int v = from; v < to; ++v) {
        c1[v - from] = c2[v - from] = -1;
        p1[v - from] = p2[v - from] = -1;
    }
    for (long k = 0; k < total && rc == MS_OK; k += 5) { /* each vertex reported once */
        const double *e = rb + k;
        const int v = (int)e[0];
        if (v < from || v >= to) {
            rc = ms_err_set(err, MS_ERR_INTERNAL, "frame fields: vertex %d is not in %d..%d", v,
                            from, to);
            break;
        }
        p1[v - from] = e[1];
        c1[v - from] = (int)e[2];
        p2[v - from] = e[3];
        c2[v - from] = (int)e[4];
    }
done:
    if (!ok && rc == MS_OK)
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the frame fields");
    free(range);
    free(cnt);
    free(start);
    free(sc);
    free(sd);
    free(rn);
    free(rd);
    free(two);
    free(dis);
    free(sb);
    free(rb);
    return rc;
}

int ms_cells_phi_top2(const ms_cells *c, double *p1, int *c1, double *p2, int *c2, ms_err *err)
{
    const int nv = c->fm->mesh.nv, all = ms_par_root() || ms_par_size() <= 1 || !c->need;
    return ms_cells_phi_top2_range(c, all ? 0 : nv, nv, p1, c1, p2, c2, err);
}

void ms_cells_reset_solvers(ms_cells *c)
{
    for (int i = 0; i < c->n; ++i)
        cell_reset_solver(&c->cell[i]);
    /* no factorisation is kept: cells may change owner without changing
     * their history (par.h) */
    c->owner_n = 0;
}
