/*
 * Watchdogs on the state of a run (see watchdog.h).
 *
 * Cells (ms_watchdog_cells), for every cell i in id order:
 *  1. finite fields: phi_k, mu_k, the lumped masses m_k (current surface),
 *     the direction e_i and the centre of mass c_i.  A NaN in mu (the
 *     initial guess of the next solve) or in m_k (the next mass balance)
 *     would otherwise only show up one step later as a failed solve.
 *  2. range: |phi_k| <= MS_CELL_PHI_LIMIT (the cell step rejects a solve
 *     beyond it, but the mass shift after the solve and after a support
 *     rebuild moves phi again).
 *  3. area: M_i = 1/2 sum_k m_k (phi_k + 1) against M_i^0 = mass0 (at
 *     creation).  The discrete scheme conserves sum_k m_k (phi_k + 1)
 *     exactly, on a fixed and on a moving surface, through the solver
 *     defect correction and the support rebuilds (cells.c), so
 *     |M_i - M_i^0| / M_i^0 stays at round-off (measured <= 1.6e-14 after
 *     40 coupled steps): more than mass_rtol (1e-8) is a bug, not a
 *     discretisation error.
 *  4. support: n_i support vertices against the size expected for a cell
 *     of area M_i^0,
 *         n_exp = pi (sqrt(M^0 / pi) + w + margin h)^2 / (|Gamma_h| / N_v),
 *     w = sqrt(2) eps atanh(1 - 2e-3) = 5.37 eps the distance from the
 *     zero level of the tanh profile to phi = -1 + 1e-3 (the core level),
 *     margin h the dilation of the core by `margin` fine edges of mean
 *     length h, |Gamma_h| / N_v the mean area per fine vertex (a planar
 *     disk: on a sphere an upper bound of the geodesic one).  Relaxed
 *     cells measure n / n_exp = 0.84-1.3.  The support has run away if
 *     n > support_factor n_exp, or if n > support_fraction N_v while
 *     n_exp <= N_v / 2 (a cell meant to cover at most half of the surface
 *     now covers nearly all of it).
 * Surface (ms_watchdog_surface):
 *  1. finite positions, kappa and H at every vertex;
 *  2. no degenerate triangle: |T| > 1e-12 |Gamma_h| / N_f;
 *  3. no folded triangle: a triangle whose unit normal nu_T has a negative
 *     scalar product with the unit vertex normals (area-weighted means of
 *     the adjacent triangles' normals) of all three of its corners points
 *     against its whole neighbourhood.  (Against two corners is not enough:
 *     a coarse surface with a sharp crease has such triangles — measured
 *     on a level-1 surface lowered to V_r = 0.6 — while its steps are
 *     still sound.)  (The surface step checks the flip of
 *     every triangle against Gamma^n; this check needs no reference state.)
 */
#include "watchdog.h"

#include <math.h>
#include <stddef.h>

#include "par.h"
#include "status.h"

void ms_watchdog_opts_default(ms_watchdog_opts *o)
{
    o->mass_rtol = 1e-8;
    o->support_factor = 8;
    o->support_fraction = 0.9;
}

double ms_watchdog_cell_area(const ms_cell *cl)
{
    double s = 0;
    for (int k = 0; k < cl->n; ++k)
        s += cl->mloc[k] * (cl->phi[k] + 1);
    return 0.5 * s;
}

double ms_watchdog_expected_support(const ms_cells *c, const ms_cell *cl)
{
    const ms_finemesh *fm = c->fm;
    const int nv = fm->mesh.nv;
    double tail = sqrt(2.0) * c->p.eps * atanh(1 - 2e-3);
    double a0 = cl->mass0 > 0 ? cl->mass0 : 0;
    double R = sqrt(a0 / M_PI) + tail + c->p.margin * fm->h;
    double per_vertex = fm->geom.area / nv;
    double n = per_vertex > 0 ? M_PI * R * R / per_vertex : nv;
    return n < nv ? n : nv;
}

static const char *nonfinite(double v) { return isnan(v) ? "NaN" : "Inf"; }

static int check_cell(const ms_cells *c, int i, const ms_watchdog_opts *o, ms_err *err);

int ms_watchdog_cells(const ms_cells *c, const ms_watchdog_opts *o, ms_err *err)
{
    ms_watchdog_opts def;
    if (!o) {
        ms_watchdog_opts_default(&def);
        o = &def;
    }
    /* a distributed run checks each cell on its owner, and all ranks agree
     * on the lowest failing cell (cells.h).  The cells are checked in
     * parallel (a read-only scan); the failure reported is that of the
     * lowest cell index, as a serial loop finds it, on any number of
     * threads. */
    int bad = -1, rc = MS_OK;
#pragma omp parallel for schedule(dynamic, 4) if (c->n > 8)
    for (int i = 0; i < c->n; ++i) {
        if (!ms_cells_owns(c, i))
            continue;
        ms_err e;
        const int r = check_cell(c, i, o, &e);
        if (r < 0) {
#pragma omp critical(ms_watchdog_bad)
            if (bad < 0 || i < bad) {
                bad = i;
                rc = r;
                if (err)
                    *err = e;
            }
        }
    }
    return ms_par_size() > 1 ? ms_cells_agree_failure(c, bad, rc, err) : rc;
}

static int check_cell(const ms_cells *c, int i, const ms_watchdog_opts *o, ms_err *err)
{
    const int nv = c->fm->mesh.nv;
    {
        const ms_cell *cl = &c->cell[i];
        /* 1, 2: finite fields, phi in range */
        for (int k = 0; k < cl->n; ++k) {
            const double f = cl->phi[k];
            const double vals[3] = {f, cl->mu[k], cl->mloc[k]};
            static const char *const names[3] = {"phi", "mu", "the lumped mass"};
            for (int q = 0; q < 3; ++q)
                if (!isfinite(vals[q]))
                    return ms_err_set(err, MS_ERR_NUMERIC,
                                      "cell %d, step %ld (t = %g): %s is %s at fine vertex %d",
                                      i, c->step, c->t, names[q], nonfinite(vals[q]),
                                      cl->vid[k]);
            if (fabs(f) > MS_CELL_PHI_LIMIT)
                return ms_err_set(err, MS_ERR_NUMERIC,
                                  "cell %d, step %ld (t = %g): phi = %g at fine vertex %d is "
                                  "outside [-%g, %g]",
                                  i, c->step, c->t, f, cl->vid[k], MS_CELL_PHI_LIMIT,
                                  MS_CELL_PHI_LIMIT);
        }
        const double *vec[2] = {cl->e, cl->com};
        static const char *const vnames[2] = {"the direction e", "the centre of mass"};
        for (int q = 0; q < 2; ++q)
            if (!isfinite(vec[q][0]) || !isfinite(vec[q][1]) || !isfinite(vec[q][2]))
                return ms_err_set(err, MS_ERR_NUMERIC,
                                  "cell %d, step %ld (t = %g): %s is not finite (%g, %g, %g)",
                                  i, c->step, c->t, vnames[q], vec[q][0], vec[q][1], vec[q][2]);
        /* 3: the area, conserved to round-off */
        if (o->mass_rtol > 0) {
            double M = ms_watchdog_cell_area(cl), rel = fabs(M - cl->mass0) / fabs(cl->mass0);
            if (!(rel <= o->mass_rtol))
                return ms_err_set(err, MS_ERR_NUMERIC,
                                  "cell %d, step %ld (t = %g): area int (phi+1)/2 = %.12g drifted "
                                  "from its initial %.12g (relative %.3g > %.3g; conserved to "
                                  "round-off by construction: a bug)",
                                  i, c->step, c->t, M, cl->mass0, rel, o->mass_rtol);
        }
        /* 4: the support */
        double nexp = ms_watchdog_expected_support(c, cl);
        int over_factor = o->support_factor > 0 && cl->n > o->support_factor * nexp;
        int over_mesh = o->support_fraction > 0 && nexp <= 0.5 * nv &&
                        cl->n > o->support_fraction * nv;
        if (over_factor || over_mesh)
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "cell %d, step %ld (t = %g): support ran away: %d fine vertices "
                              "(%.0f %% of the fine mesh), %.1f x the %.0f expected for its "
                              "area %.4g (limits %g x, %.0f %% of the mesh)",
                              i, c->step, c->t, cl->n, 100.0 * cl->n / nv, cl->n / nexp, nexp,
                              cl->mass0, o->support_factor, 100 * o->support_fraction);
    }
    return MS_OK;
}

int ms_watchdog_surface(const ms_helfrich *h, long step, double t, ms_err *err)
{
    const ms_mesh *m = &h->mesh;
    const ms_geom *g = &h->geom;
    for (int i = 0; i < m->nv; ++i) {
        const double *x = m->x + 3 * i;
        if (!isfinite(x[0]) || !isfinite(x[1]) || !isfinite(x[2]))
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "surface, step %ld (t = %g): vertex %d is at (%g, %g, %g), not "
                              "finite",
                              step, t, i, x[0], x[1], x[2]);
        if (!isfinite(h->kappa[i]) || !isfinite(h->H[i]))
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "surface, step %ld (t = %g): %s = %g at vertex %d is not finite",
                              step, t, !isfinite(h->kappa[i]) ? "kappa" : "H",
                              !isfinite(h->kappa[i]) ? h->kappa[i] : h->H[i], i);
    }
    const double amin = 1e-12 * g->area / m->nf;
    for (int f = 0; f < m->nf; ++f) {
        const int *q = m->f + 3 * f;
        const double *nu = g->face_normal + 3 * f;
        if (!(g->face_area[f] > amin))
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "surface, step %ld (t = %g): triangle %d (vertices %d %d %d) is "
                              "degenerate (area %.3g)",
                              step, t, f, q[0], q[1], q[2], g->face_area[f]);
        int against = 0;
        for (int a = 0; a < 3; ++a) {
            const double *nv = g->normal + 3 * q[a];
            against += nu[0] * nv[0] + nu[1] * nv[1] + nu[2] * nv[2] < 0;
        }
        if (against == 3)
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "surface, step %ld (t = %g): triangle %d (vertices %d %d %d) is "
                              "inverted: its normal points against the vertex normals of "
                              "all its corners",
                              step, t, f, q[0], q[1], q[2]);
    }
    return MS_OK;
}

int ms_watchdog_model(const ms_model *m, const ms_watchdog_opts *o, ms_err *err)
{
    MS_TRY(ms_watchdog_cells(&m->cells, o, err));
    if (m->cfg.surface.evolve)
        MS_TRY(ms_watchdog_surface(&m->surf, m->cells.step, m->cells.t, err));
    return MS_OK;
}
