/*
 * The cell scale on a fixed sphere (cells.c, cellinit.c): mass
 * conservation, energy decay and relaxation of one cell, the interaction
 * potential of two cells against a 1D quadrature, a cell that stays in place
 * while the mesh turns under it, a passive N = 12 packing,
 * thread independence, the exact time rescaling of the parameters, the
 * de Gennes regularisation, the nearest-vertex grid, and bad input.
 *
 * Resolutions: eps = 0.01 on a level 3+4 fine mesh (h = 0.0094, 4.4 points
 * across the 4.16 eps interface) where one cell suffices; the N = 12 tests
 * use eps = 0.02 on a level 3+3 mesh (h = 0.0188, the same 4.4 points) to
 * keep the suite fast.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "cellinit.h"
#include "analysis.h"
#include "harness.h"
#include "minkowski.h"
#include "model.h"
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

/* perimeter of the zero level set of a cell (marching triangles) */
static double perimeter(const ms_finemesh *fm, const ms_cell *cl)
{
    double len = 0;
    for (int t = 0; t < cl->nt; ++t) {
        const int *lq = cl->ltri + 3 * t, *q = fm->mesh.f + 3 * cl->tri[t];
        double f[3] = {cl->phi[lq[0]], cl->phi[lq[1]], cl->phi[lq[2]]}, p[2][3];
        int np = 0;
        for (int a = 0; a < 3 && np < 2; ++a) {
            int b = (a + 1) % 3;
            if ((f[a] > 0) != (f[b] > 0)) {
                double s = f[a] / (f[a] - f[b]);
                for (int d = 0; d < 3; ++d)
                    p[np][d] = fm->mesh.x[3 * q[a] + d] +
                               s * (fm->mesh.x[3 * q[b] + d] - fm->mesh.x[3 * q[a] + d]);
                np++;
            }
        }
        if (np == 2)
            len += sqrt((p[0][0] - p[1][0]) * (p[0][0] - p[1][0]) +
                        (p[0][1] - p[1][1]) * (p[0][1] - p[1][1]) +
                        (p[0][2] - p[1][2]) * (p[0][2] - p[1][2]));
    }
    return len;
}

/* One elongated cell relaxing: with the full variational derivative
 * (bprime_full = 1) the scheme decreases F_CH + F_INT at every step; the
 * default equilibrium form of the b' term (cells.c) is not exactly a
 * gradient flow of that energy: its rises are reported and bounded. */
static void one_cell(int form)
{
    const int full = form == MS_MU_FULL;
    ms_finemesh fm;
    ms_err e;
    CHECK_INT_EQ(make_fine(&fm, 3, 4), MS_OK);
    ms_cell_params p;
    ms_cell_params_default(&p);
    p.mu_form = form;
    /* the scheme's energy law holds for the exact discrete solution: solve
     * far below the energy change per step near equilibrium (~1e-11 F) */
    p.solver_rtol = 1e-10;
    ms_cells c;
    CHECK_INT_EQ(ms_cells_init(&c, &fm, &p, &e), MS_OK);
    /* an elongated cell (semi-axes 0.35 x 0.175 rad) at the north pole */
    double *phi = malloc((size_t)fm.mesh.nv * sizeof(double));
    for (int v = 0; v < fm.mesh.nv; ++v) {
        const double *x = fm.mesh.x + 3 * v;
        double r = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        double th = acos(x[2] / r), ph = atan2(x[1], x[0]);
        double R = 0.25 / sqrt(pow(cos(ph) / 1.4, 2) + pow(sin(ph) / 0.7, 2));
        phi[v] = tanh((R - th) / (sqrt(2) * p.eps));
    }
    CHECK_INT_EQ(ms_cells_add(&c, phi, &e), MS_OK);
    free(phi);
    const ms_cell *cl = &c.cell[0];
    double m0 = cl->mass, worst = 0, F = ms_cells_energy(&c), F0 = F, rise = 0;
    int ups = 0, k;
    for (k = 0; k < 1000; ++k) {
        if (ms_cells_step(&c, 0.005, &e) < 0) {
            ms_test_note("step %d: %s", k, e.msg);
            break;
        }
        double s = 0;
        for (int j = 0; j < cl->n; ++j)
            s += cl->mloc[j] * (cl->phi[j] + 1);
        worst = fmax(worst, fabs(0.5 * s - m0) / m0);
        double F1 = ms_cells_energy(&c);
        if (F1 > F * (1 + 1e-12)) {
            ups++;
            rise = fmax(rise, (F1 - F) / F);
        }
        F = F1;
    }
    CHECK_INT_EQ(k, 1000);
    double A = cl->mass, r = acos(1 - A / (2 * M_PI)), P = perimeter(&fm, cl),
           Pd = 2 * M_PI * sin(r);
    ms_test_note("one cell (%s b' term), 1000 steps (t = 5): max rel. mass change %.2e, F %.6f "
                 "-> %.6f, energy rises %d (largest %.1e), support %d vertices rebuilt %d times, "
                 "perimeter %.5f vs geodesic disk %.5f (%+.2f %%)",
                 full ? "full" : form == MS_MU_EQUILIBRIUM ? "equilibrium" : "multiplied", worst, F0, F, ups, rise, cl->n,
                 cl->support_updates, P, Pd, 100 * (P / Pd - 1));
    CHECK_LE(worst, 1e-10);
    if (full)
        CHECK_INT_EQ(ups, 0); /* a gradient flow of F */
    else if (form == MS_MU_EQUILIBRIUM)
        CHECK_LE(rise, 1e-6);
    else
        CHECK(F < F0); /* not a gradient flow of F: relaxes overall */
    CHECK_LE(fabs(P / Pd - 1), 0.01);
    ms_cells_free(&c);
    ms_finemesh_free(&fm);
}

static void test_one_cell_full(void) { one_cell(MS_MU_FULL); }
static void test_one_cell_equilibrium(void) { one_cell(MS_MU_EQUILIBRIUM); }
static void test_one_cell_multiplied(void) { one_cell(MS_MU_MULTIPLIED); }

/* Interaction energy per contact length of two cells whose zero level sets
 * are a gap d apart along the equator, against the 1D integral of the same
 * energy density for tanh profiles. */
static double interaction_1d(const ms_cell_params *p, double d)
{
    double s = 0, h = p->eps / 200;
    for (double x = -12 * p->eps; x <= d + 12 * p->eps; x += h) {
        double f1 = tanh(-x / (sqrt(2) * p->eps)), f2 = tanh((x - d) / (sqrt(2) * p->eps));
        double W1 = 0.25 * (1 - f1 * f1) * (1 - f1 * f1), W2 = 0.25 * (1 - f2 * f2) * (1 - f2 * f2);
        s += h * 2 * (p->a_rep * (f1 + 1) * (f1 + 1) * (f2 + 1) * (f2 + 1) - p->a_att * W1 * W2) /
             p->In;
    }
    return s;
}

static void test_interaction_profile(void)
{
    ms_finemesh fm;
    ms_err e;
    CHECK_INT_EQ(make_fine(&fm, 3, 4), MS_OK);
    ms_cell_params p;
    ms_cell_params_default(&p);
    double *phi = malloc((size_t)fm.mesh.nv * sizeof(double));
    const double gaps[] = {0, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0};
    double fmin_1d = 0;
    for (int g = 0; g < 7; ++g)
        fmin_1d = fmin(fmin_1d, interaction_1d(&p, gaps[g] * p.eps));
    double best_gap = -1, best = INFINITY;
    for (int g = 0; g < 7; ++g) {
        double d = gaps[g] * p.eps, z0 = -d / 2, z1 = d / 2;
        ms_cells c;
        CHECK_INT_EQ(ms_cells_init(&c, &fm, &p, &e), MS_OK);
        /* two bands around the equator: cell 0 below z0 (within 0.3), cell 1
         * above z1: the interaction is concentrated at the equator */
        for (int side = 0; side < 2; ++side) {
            for (int v = 0; v < fm.mesh.nv; ++v) {
                const double *x = fm.mesh.x + 3 * v;
                double r = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
                double lat = asin(x[2] / r); /* geodesic height above the equator */
                double sd = side ? lat - z1 : z0 - lat;
                /* bounded bands of width 0.3 so each cell is a proper region */
                double far = 0.3 - (side ? lat - z1 : z0 - lat);
                phi[v] = tanh(fmin(sd, far) / (sqrt(2) * p.eps));
            }
            CHECK_INT_EQ(ms_cells_add(&c, phi, &e), MS_OK);
        }
        double Fint;
        ms_cells_energy_parts(&c, NULL, &Fint);
        double L = 2 * M_PI; /* contact line: the equator */
        double f3 = Fint / L, f1 = interaction_1d(&p, d);
        ms_test_note("gap %.1f eps: F_int per length %+.6f, 1D quadrature %+.6f (diff %.1e)",
                     gaps[g], f3, f1, f3 - f1);
        /* h = 0.94 eps: nodal quadrature of the product of two profiles,
         * 1 % of the value plus 3 % of the depth of the minimum */
        CHECK_NEAR(f3, f1, 0.01 * fabs(f1) + 0.03 * fabs(fmin_1d));
        if (f3 < best) {
            best = f3;
            best_gap = gaps[g];
        }
        ms_cells_free(&c);
    }
    /* repulsive at contact, attractive minimum near 1.5 eps, ~0 at 5 eps */
    CHECK(interaction_1d(&p, 0) > 0);
    CHECK_NEAR(best_gap, 1.5, 0.5);
    CHECK_LE(fabs(interaction_1d(&p, 5 * p.eps)), 0.02 * fabs(fmin_1d));
    free(phi);
    ms_finemesh_free(&fm);
}

/* A free active cell (v0 = 0.16, no noise): moves along e and keeps its
 * area (conservative transport of phi + 1, or the advective form with the
 * mass correction after each solve); its speed is reported. */
static double moving_cell(int form, int propulsion)
{
    ms_finemesh fm;
    ms_err e;
    CHECK_INT_EQ(make_fine(&fm, 3, 3), MS_OK);
    ms_cell_params p;
    ms_cell_params_default(&p);
    p.eps = 0.02;
    p.v0 = 0.16;
    p.D_r = 0;
    p.mu_form = form;
    p.propulsion = propulsion;
    ms_cells c;
    CHECK_INT_EQ(ms_cells_init(&c, &fm, &p, &e), MS_OK);
    double *phi = malloc((size_t)fm.mesh.nv * sizeof(double));
    for (int v = 0; v < fm.mesh.nv; ++v) {
        const double *x = fm.mesh.x + 3 * v;
        double r = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        phi[v] = tanh((0.3 - acos(x[2] / r)) / (sqrt(2) * p.eps));
    }
    CHECK_INT_EQ(ms_cells_add(&c, phi, &e), MS_OK);
    free(phi);
    const ms_cell *cl = &c.cell[0];
    double c0[3], e0[3], m0 = cl->mass;
    memcpy(c0, cl->com, sizeof c0);
    memcpy(e0, cl->e, sizeof e0);
    for (int k = 0; k < 200; ++k)
        if (ms_cells_step(&c, 0.005, &e) < 0) {
            ms_test_note("step %d: %s", k, e.msg);
            break;
        }
    double d[3] = {cl->com[0] - c0[0], cl->com[1] - c0[1], cl->com[2] - c0[2]};
    double dl = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    double cosang = (d[0] * e0[0] + d[1] * e0[1] + d[2] * e0[2]) / dl;
    /* the centre moves on a sphere of radius < 1: the chord of the arc
     * 0.16 at radius ~0.96 is within 0.1 % of the arc */
    ms_test_note("free cell (mu form %d, %s propulsion), v0 = 0.16, t = 1: moved %.4f (speed %.2f "
                 "v0) along e (cos %.4f), area drift %.1e, %d support rebuilds, %ld convex steps",
                 form, propulsion == MS_PROPULSION_ADVECTIVE ? "advective" : "conservative", dl, dl / 0.16, cosang, (cl->mass - m0) / m0, cl->support_updates,
                 cl->n_convex);
    CHECK_LE(fabs(cl->mass - m0) / m0, 1e-10);
    CHECK(cosang > 0.99);
    ms_cells_free(&c);
    ms_finemesh_free(&fm);
    return dl / 0.16;
}

/* A free active cell (v0 = 0.16, no noise): moves along e at nearly v0
 * with the default (multiplied) form of mu and keeps its area
 * (conservative transport of phi + 1).  The lagged-b forms pin the
 * interface (their speeds are reported). */
static void test_moving_cell(void)
{
    double s_mult = moving_cell(MS_MU_MULTIPLIED, MS_PROPULSION_CONSERVATIVE);
    double s_eq = moving_cell(MS_MU_EQUILIBRIUM, MS_PROPULSION_CONSERVATIVE);
    CHECK(s_mult >= 0.9 && s_mult <= 1.05);
    CHECK(s_eq > 0.1); /* moves, slowly: the documented artefact of that form */
    /* the paper's advective form: the same speed to within the difference
     * of the two forms' transport of a curved-surface disk (reported) */
    double s_adv = moving_cell(MS_MU_MULTIPLIED, MS_PROPULSION_ADVECTIVE);
    CHECK(s_adv >= 0.9 && s_adv <= 1.05);
    CHECK_NEAR(s_adv, s_mult, 0.05);
}

/* Rigid rotation of the mesh under a passive cell: material points move
 * only normally (MODEL.md), so the transport by the relative velocity -u
 * (the tangential mesh velocity) must keep the cell where it is in space
 * while the mesh turns under it.  One disk on the equator, the macro mesh
 * turned about z at omega = 0.16 for t = 1 (the mesh moves 0.16 under the
 * centre, 8 eps); the cell's centre is compared with the same cell on the
 * mesh at rest.  Without the transport the cell rides along with the mesh
 * (the control below), with its sign reversed it moves twice as far. */
static double rotating_mesh(int with_transport, double *area_drift)
{
    ms_mesh m;
    ms_err e;
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 3, 1.0, &e), MS_OK);
    ms_finemesh fm;
    CHECK_INT_EQ(ms_finemesh_build(&fm, &m, 3, &e), MS_OK);
    const int nv = fm.mesh.nv, steps = 200;
    const double dt = 0.005, omega = 0.16;
    double *x0 = malloc((size_t)m.nv * 3 * sizeof(double));
    double *prev = malloc((size_t)nv * 3 * sizeof(double)), *vel = malloc((size_t)nv * 3 * sizeof(double));
    double *phi = malloc((size_t)nv * sizeof(double));
    memcpy(x0, m.x, (size_t)m.nv * 3 * sizeof(double));
    ms_cell_params p;
    ms_cell_params_default(&p);
    p.eps = 0.02;
    p.v0 = 0;
    p.D_r = 0;
    ms_cells c, rest;
    CHECK_INT_EQ(ms_cells_init(&c, &fm, &p, &e), MS_OK);
    for (int v = 0; v < nv; ++v) { /* a disk of geodesic radius 0.3 about (1, 0, 0) */
        const double *x = fm.mesh.x + 3 * v;
        double r = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        phi[v] = tanh((0.3 - acos(x[0] / r)) / (sqrt(2) * p.eps));
    }
    CHECK_INT_EQ(ms_cells_add(&c, phi, &e), MS_OK);
    /* the reference: the same cell on a second fine mesh at rest */
    ms_finemesh fm_rest;
    CHECK_INT_EQ(ms_finemesh_build(&fm_rest, &m, 3, &e), MS_OK);
    CHECK_INT_EQ(ms_cells_init(&rest, &fm_rest, &p, &e), MS_OK);
    CHECK_INT_EQ(ms_cells_add(&rest, phi, &e), MS_OK);
    const double m0 = c.cell[0].mass;
    int k;
    for (k = 0; k < steps; ++k) {
        double a = omega * dt * (k + 1), ca = cos(a), sa = sin(a);
        for (int i = 0; i < m.nv; ++i) {
            const double *y = x0 + 3 * i;
            m.x[3 * i] = ca * y[0] - sa * y[1];
            m.x[3 * i + 1] = sa * y[0] + ca * y[1];
        }
        memcpy(prev, fm.mesh.x, (size_t)nv * 3 * sizeof(double));
        CHECK_INT_EQ(ms_finemesh_update(&fm, &m, &e), MS_OK);
        for (int i = 0; i < 3 * nv; ++i)
            vel[i] = (fm.mesh.x[i] - prev[i]) / dt;
        c.mesh_velocity = with_transport ? vel : NULL;
        ms_cells_geometry_changed(&c);
        if (ms_cells_step(&c, dt, &e) < 0 || ms_cells_step(&rest, dt, &e) < 0) {
            ms_test_note("step %d: %s", k, e.msg);
            break;
        }
    }
    CHECK_INT_EQ(k, steps);
    const double *q = c.cell[0].com, *r = rest.cell[0].com;
    double d = sqrt((q[0] - r[0]) * (q[0] - r[0]) + (q[1] - r[1]) * (q[1] - r[1]) +
                    (q[2] - r[2]) * (q[2] - r[2]));
    *area_drift = fabs(c.cell[0].mass - m0) / m0;
    ms_test_note("%s: the mesh moved %.3f under the centre; the centre is %.4f (%.1f %% of "
                 "that) from the cell on the mesh at rest; %d support rebuilds, area drift %.1e",
                 with_transport ? "with the transport" : "control, no transport",
                 omega * dt * steps, d, 100 * d / (omega * dt * steps),
                 c.cell[0].support_updates, *area_drift);
    ms_cells_free(&c);
    ms_cells_free(&rest);
    ms_finemesh_free(&fm);
    ms_finemesh_free(&fm_rest);
    ms_mesh_free(&m);
    free(x0);
    free(prev);
    free(vel);
    free(phi);
    return d / (omega * dt * steps);
}

static void test_rotating_mesh(void)
{
    double drift = 0;
    double with = rotating_mesh(1, &drift);
    CHECK_LE(drift, 1e-10);
    CHECK_LE(with, 0.05);
    double without = rotating_mesh(0, &drift);
    CHECK(without >= 0.9 && without <= 1.1);
}

/* The interface flicker (docs/model.md): with the other cells at t^n in
 * the interaction sums, touching interfaces alternate from step to step
 * (the two-step change of phi on |phi| < 0.5 is much smaller than the
 * one-step change); with the mean of t^n and t^{n-1} they drift smoothly
 * (ratio near 2) and the solves need fewer iterations.  N = 32 passive
 * cells on the unit sphere, eps = 0.02, 4.4 points, 24 steps, the last 6
 * measured. */
static double flicker(int sums, double *rms, long *solves)
{
    ms_config cfg;
    ms_config_defaults(&cfg);
    cfg.surface.level = 3;
    cfg.surface.evolve = false;
    cfg.cells.n = 32;
    cfg.cells.eps = 0.02;
    cfg.cells.placement = MS_PLACEMENT_THOMSON;
    cfg.cells.interaction_sums = sums;
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(ms_model_init(&m, &cfg, &e), MS_OK);
    double one = 0, two = 0;
    long cnt = 0, s0 = 0;
    int k;
    for (k = 0; k < 24; ++k) {
        const int measured = k >= 18;
        double **old = NULL;
        int *upd = NULL;
        if (k == 18)
            for (int i = 0; i < m.cells.n; ++i)
                s0 += m.cells.cell[i].n_solves;
        if (measured) { /* phi^{n-1} of every cell, before the step */
            const size_t nc = m.cells.n > 0 ? (size_t)m.cells.n : 1;
            old = calloc(nc, sizeof *old);
            upd = malloc(nc * sizeof *upd);
            for (int i = 0; i < m.cells.n; ++i) {
                const ms_cell *cl = &m.cells.cell[i];
                upd[i] = cl->support_updates;
                if (cl->have_old) {
                    old[i] = malloc((size_t)cl->n * sizeof(double));
                    memcpy(old[i], cl->phi_old, (size_t)cl->n * sizeof(double));
                }
            }
        }
        if (ms_model_step(&m, 0.005, &e) < 0) {
            ms_test_note("step %d: %s", k, e.msg);
            break;
        }
        if (measured) {
            for (int i = 0; i < m.cells.n; ++i) {
                const ms_cell *cl = &m.cells.cell[i];
                if (old[i] && cl->support_updates == upd[i] && cl->have_old)
                    for (int q = 0; q < cl->n; ++q)
                        if (fabs(cl->phi_old[q]) < 0.5) {
                            double d1 = cl->phi[q] - cl->phi_old[q], d2 = cl->phi[q] - old[i][q];
                            one += d1 * d1;
                            two += d2 * d2;
                            cnt++;
                        }
                free(old[i]);
            }
            free(old);
            free(upd);
        }
    }
    CHECK_INT_EQ(k, 24);
    *solves = -s0;
    for (int i = 0; i < m.cells.n; ++i)
        *solves += m.cells.cell[i].n_solves;
    *rms = cnt ? sqrt(one / (double)cnt) : NAN;
    ms_model_free(&m);
    return one > 0 ? sqrt(two / one) : NAN;
}

static void test_interface_flicker(void)
{
    double rms_tn, rms_mean;
    long sol_tn, sol_mean;
    double r_tn = flicker(MS_INTERACTION_TN, &rms_tn, &sol_tn);
    double r_mean = flicker(MS_INTERACTION_MEAN, &rms_mean, &sol_mean);
    ms_test_note("interaction sums at t^n: rms change of phi on the band %.3g per step, two-step "
                 "/ one-step %.2f, %ld solves in 6 steps; at the mean of t^n and t^{n-1}: %.3g, "
                 "%.2f, %ld solves",
                 rms_tn, r_tn, sol_tn, rms_mean, r_mean, sol_mean);
    CHECK(r_tn < 0.7);   /* alternating */
    CHECK(r_mean > 1.5); /* a steady drift */
    CHECK(rms_mean < 0.5 * rms_tn);
    CHECK(sol_mean < sol_tn);
}

/* N = 92 at the default resolution (4.4 points): from the Voronoi start
 * the Newton linearisation leaves the physical range in some cells at the
 * first steps (the shrunk regions' corners); those steps are redone with
 * the convex splitting and the run goes on. */
/* The grid nearest-vertex search against a plain scan over all vertices:
 * points on, inside and far outside a refined sphere, vertices themselves
 * (distance 0) and points equidistant from two vertices (edge midpoints:
 * the lower index must win, as in the scan). */
static void test_nearest_vertices(void)
{
    ms_finemesh fm;
    CHECK_INT_EQ(make_fine(&fm, 2, 3), MS_OK);
    const ms_mesh *m = &fm.mesh;
    enum { NQ = 600 };
    double *q = malloc(sizeof(double) * 3 * NQ);
    int *got = malloc(sizeof(int) * NQ);
    ms_rng rng;
    ms_rng_seed(&rng, 7, 0);
    for (int i = 0; i < NQ; ++i) {
        double *p = q + 3 * i;
        if (i < 100) { /* a vertex */
            memcpy(p, m->x + 3 * ((i * 97) % m->nv), sizeof(double) * 3);
        } else if (i < 200) { /* an edge midpoint */
            int a = m->f[3 * (i * 13 % m->nf)], b = m->f[3 * (i * 13 % m->nf) + 1];
            for (int d = 0; d < 3; ++d)
                p[d] = 0.5 * (m->x[3 * a + d] + m->x[3 * b + d]);
        } else { /* random directions at radii 0 .. 3 */
            double r = 0, z[3];
            for (int d = 0; d < 3; ++d) {
                z[d] = ms_rng_normal(&rng);
                r += z[d] * z[d];
            }
            double rad = i < 300 ? 1.0 : i < 400 ? 0.3 + ms_rng_uniform(&rng) : 3 * ms_rng_uniform(&rng);
            for (int d = 0; d < 3; ++d)
                p[d] = rad * z[d] / sqrt(r);
        }
    }
    ms_err e;
    CHECK_INT_EQ(ms_nearest_vertices(m, q, NQ, got, &e), MS_OK);
    int wrong = 0;
    for (int i = 0; i < NQ; ++i) {
        int best = 0;
        double bd = INFINITY;
        for (int v = 0; v < m->nv; ++v) {
            const double *x = m->x + 3 * v, *p = q + 3 * i;
            double d2 = (x[0] - p[0]) * (x[0] - p[0]) + (x[1] - p[1]) * (x[1] - p[1]) +
                        (x[2] - p[2]) * (x[2] - p[2]);
            if (d2 < bd) {
                bd = d2;
                best = v;
            }
        }
        wrong += got[i] != best;
    }
    ms_test_note("%d query points on a %d-vertex sphere: %d differ from the plain scan", NQ,
                 m->nv, wrong);
    CHECK_INT_EQ(wrong, 0);
    free(q);
    free(got);
    ms_finemesh_free(&fm);
}

static void test_n92_start(void)
{
    ms_config cfg;
    ms_config_defaults(&cfg);
    cfg.surface.level = 4;
    cfg.surface.evolve = false;
    cfg.cells.n = 92;
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(ms_model_init(&m, &cfg, &e), MS_OK);
    long conv = 0;
    int k, rc = MS_OK;
    for (k = 0; k < 4 && rc == MS_OK; ++k)
        if ((rc = ms_model_step(&m, 0.005, &e)) < 0)
            ms_test_note("step %d: %s", k, e.msg);
    double worst = 0;
    for (int i = 0; i < m.cells.n; ++i) {
        conv += m.cells.cell[i].n_convex;
        worst = fmax(worst, fabs(m.cells.cell[i].mass / m.cells.cell[i].mass0 - 1));
    }
    ms_test_note("N = 92, 4.4 points, 4 steps: %ld cell steps redone with the convex splitting, "
                 "worst area change %.1e", conv, worst);
    CHECK_INT_EQ(rc, MS_OK);
    CHECK_LE(worst, 1e-10);
    ms_model_free(&m);
}

/* n cells from Thomson seeds at 94 % packing on the level 3+3 unit sphere */
static int thomson_start(int n, const ms_cell_params *p, ms_cells *c, ms_finemesh *fm)
{
    ms_err e;
    if (make_fine(fm, 3, 3) < 0)
        return -1;
    if (ms_cells_init(c, fm, p, &e) < 0)
        return -1;
    double *x = malloc(3 * (size_t)n * sizeof(double));
    ms_thomson(n, 1, MS_THOMSON_DEFAULT_RESTARTS, x, NULL, &e);
    int rc = ms_cells_seed_voronoi(c, x, n, 0.94 * 4 * M_PI / n, &e);
    free(x);
    if (rc < 0)
        ms_test_note("seed: %s", e.msg);
    return rc;
}

/* n cells from a Thomson start, steps of 0.005 on `threads` threads; margin
 * and v0 as given when positive (else the defaults) */
static int packing_with(int n, int steps, double delta, int threads, int margin, double v0,
                        ms_cells *c, ms_finemesh *fm)
{
    ms_err e;
    ms_cell_params p;
    ms_cell_params_default(&p);
    p.eps = 0.02;
    p.delta = delta;
    if (margin > 0)
        p.margin = margin;
    if (v0 > 0)
        p.v0 = v0;
    int rc = thomson_start(n, &p, c, fm);
    if (rc < 0)
        return rc;
#ifdef _OPENMP
    int old = omp_get_max_threads();
    omp_set_num_threads(threads);
#else
    (void)threads;
#endif
    for (int k = 0; k < steps && rc >= 0; ++k)
        rc = ms_cells_step(c, 0.005, &e);
#ifdef _OPENMP
    omp_set_num_threads(old);
#endif
    if (rc < 0)
        ms_test_note("step: %s", e.msg);
    ms_cells_neighbours(c, &e);
    return rc;
}

static int packing(int n, int steps, double delta, int threads, ms_cells *c, ms_finemesh *fm)
{
    return packing_with(n, steps, delta, threads, 0, 0.0, c, fm);
}

/* The p in 2..8 of a cell's largest surface Minkowski measure mu_p (mu
 * filled), or -1 if its contour is not one closed loop. */
static int largest_mu_p(const ms_finemesh *fm, const ms_cell *cl, double mu[9])
{
    int loops = 0;
    ms_err e;
    if (ms_cell_minkowski(fm, cl, 8, mu, &loops, &e) != MS_OK || loops != 1)
        return -1;
    int best = 2;
    for (int q = 3; q <= 8; ++q)
        if (mu[q] > mu[best])
            best = q;
    return best;
}

static void test_packing_n12(void)
{
    ms_cells c;
    ms_finemesh fm;
    CHECK_INT_EQ(packing(12, 200, 1e-2, 2, &c, &fm), MS_OK);
    int fives = 0;
    double amin = INFINITY, amax = 0;
    for (int i = 0; i < c.n; ++i) {
        fives += c.cell[i].n_neigh == 5;
        amin = fmin(amin, c.cell[i].mass);
        amax = fmax(amax, c.cell[i].mass);
    }
    ms_test_note("N = 12 after t = 1: %d of 12 cells with 5 neighbours; areas %.6f .. %.6f "
                 "(a_c = %.6f)",
                 fives, amin, amax, 0.94 * 4 * M_PI / 12);
    CHECK_INT_EQ(fives, 12);
    /* every cell's largest surface Minkowski measure is mu_5 (paper s.3.2) */
    int best5 = 0;
    double mu5 = 0;
    for (int i = 0; i < c.n; ++i) {
        double mu[9];
        int best = largest_mu_p(&fm, &c.cell[i], mu);
        if (best < 0)
            continue;
        best5 += best == 5;
        mu5 += mu[5] / 12;
    }
    ms_test_note("N = 12: %d of 12 cells have their largest mu_p at p = 5 (mean mu_5 %.3f)", best5,
                 mu5);
    CHECK_INT_EQ(best5, 12);
    ms_cells_free(&c);
    ms_finemesh_free(&fm);
}

/* ms_cells_neighbours against the definition, pair by pair: i ~ j iff some
 * fine vertex has phi_i > -0.5 and phi_j > -0.5; lists ascending.  Returns
 * the number of disagreements. */
static int neighbours_by_definition(const ms_cells *c)
{
    int bad = 0;
    for (int i = 0; i < c->n; ++i) {
        int m = 0;
        for (int j = 0; j < c->n; ++j) {
            if (j == i)
                continue;
            const ms_cell *a = &c->cell[i];
            int touch = 0;
            for (int k = 0; k < a->n && !touch; ++k)
                touch = a->phi[k] > -0.5 && ms_cell_phi_at(&c->cell[j], a->vid[k]) > -0.5;
            if (!touch)
                continue;
            int p = c->nb_ptr[i] + m++;
            bad += p >= c->nb_ptr[i + 1] || c->nb[p] != j;
        }
        bad += m != c->nb_ptr[i + 1] - c->nb_ptr[i] || m != c->cell[i].n_neigh;
    }
    return bad;
}

static void test_packing_n32(void)
{
    ms_cells c;
    ms_finemesh fm;
    CHECK_INT_EQ(packing(32, 200, 1e-2, 2, &c, &fm), MS_OK);
    int disagree = neighbours_by_definition(&c);
    ms_test_note("neighbour lists against the pairwise definition: %d disagreements", disagree);
    CHECK_INT_EQ(disagree, 0);
    int hist[16] = {0};
    for (int i = 0; i < c.n; ++i)
        hist[c.cell[i].n_neigh < 15 ? c.cell[i].n_neigh : 15]++;
    ms_test_note("N = 32 after t = 1: %d cells with 5 neighbours, %d with 6, %d other", hist[5],
                 hist[6], 32 - hist[5] - hist[6]);
    CHECK_INT_EQ(hist[5], 12);
    CHECK_INT_EQ(hist[6], 20);
    /* the analysis on this relaxed packing (paper s.3.2): the largest
     * surface Minkowski measure mu_p of a five-neighbour cell is at p = 5,
     * of a six-neighbour cell at p = 6; the six axes joining opposite
     * five-neighbour cells meet at arccos(1/sqrt 5) = 63.43 degrees */
    int match = 0;
    double mu5 = 0, mu6 = 0, pos[12][3];
    int n5 = 0;
    for (int i = 0; i < c.n; ++i) {
        double mu[9];
        int best = largest_mu_p(&fm, &c.cell[i], mu);
        if (best < 0)
            continue;
        match += best == c.cell[i].n_neigh;
        if (c.cell[i].n_neigh == 5) {
            mu5 += mu[5] / 12;
            if (n5 < 12)
                memcpy(pos[n5], c.cell[i].com, sizeof pos[0]);
            n5++;
        } else {
            mu6 += mu[6] / 20;
        }
    }
    ms_anl_axes ax;
    ms_err e;
    CHECK_INT_EQ(n5, 12);
    CHECK_INT_EQ(ms_anl_axes12(&pos[0][0], &ax, &e), MS_OK);
    ms_test_note("N = 32: %d of 32 cells have their largest mu_p at p = their neighbour count; "
                 "mean mu_5 of the 5-cells %.3f, mean mu_6 of the 6-cells %.3f; axes meet at "
                 "%.2f degrees (icosahedron 63.43)",
                 match, mu5, mu6, ax.mean_angle_all);
    CHECK_INT_EQ(match, 32);
    CHECK_NEAR(ax.mean_angle_all, 63.4349, 0.5);
    ms_cells_free(&c);
    ms_finemesh_free(&fm);
}

/* The exact rescaling of the cell equation (docs/experiments.md): in the
 * time s = t / Ca only Ca v0, Ca / In and Ca D_r matter, and the discrete
 * scheme keeps this when the time step scales too (tau' = tau Ca' / Ca;
 * the noise increments sqrt(2 D_r tau) are then the same numbers).  Two
 * active N = 12 runs, (v0, Ca, In, D_r, tau) = (0.05, 10, 0.05, 0.005,
 * 0.005) and (0.16, 3.125, 0.015625, 0.016, 0.0015625), must give the same
 * fields after the same number of steps, to the solver tolerance.  A check
 * that Ca, In, v0, D_r and tau enter the solver exactly as the equation says. */
static int active_run(double v0, double Ca, double In, double D_r, double dt, int steps,
                      ms_cells *c, ms_finemesh *fm, double com0[36])
{
    ms_err e;
    ms_cell_params p;
    ms_cell_params_default(&p);
    p.eps = 0.02;
    p.v0 = v0;
    p.Ca = Ca;
    p.In = In;
    p.D_r = D_r;
    p.solver_rtol = 1e-11;
    int rc = thomson_start(12, &p, c, fm);
    for (int i = 0; i < c->n && rc >= 0; ++i)
        memcpy(com0 + 3 * i, c->cell[i].com, 3 * sizeof(double));
    for (int k = 0; k < steps && rc >= 0; ++k)
        rc = ms_cells_step(c, dt, &e);
    if (rc < 0)
        ms_test_note("active run: %s", e.msg);
    return rc;
}

static void test_time_rescaling(void)
{
    ms_cells a, b;
    ms_finemesh fa, fb;
    const double s = 3.125 / 10; /* Ca' / Ca */
    double c0[36], c1[36];
    CHECK_INT_EQ(active_run(0.05, 10, 0.05, 0.005, 0.005, 20, &a, &fa, c0), MS_OK);
    CHECK_INT_EQ(active_run(0.05 / s, 10 * s, 0.05 * s, 0.005 / s, 0.005 * s, 20, &b, &fb, c1),
                 MS_OK);
    double dphi = 0, dc = 0, moved = 0;
    int same_support = 1;
    for (int i = 0; i < a.n; ++i) {
        const ms_cell *p = &a.cell[i], *q = &b.cell[i];
        if (p->n != q->n || memcmp(p->vid, q->vid, (size_t)p->n * sizeof(int))) {
            same_support = 0;
            continue;
        }
        for (int k = 0; k < p->n; ++k)
            dphi = fmax(dphi, fabs(p->phi[k] - q->phi[k]));
        double d2 = 0, m2 = 0;
        for (int d = 0; d < 3; ++d) {
            d2 += (p->com[d] - q->com[d]) * (p->com[d] - q->com[d]);
            m2 += (p->com[d] - c0[3 * i + d]) * (p->com[d] - c0[3 * i + d]);
        }
        dc = fmax(dc, sqrt(d2));
        moved = fmax(moved, sqrt(m2));
    }
    ms_test_note("20 steps of (v0, Ca, In, D_r, tau) and of the same scaled by Ca'/Ca = %.4f: "
                 "supports %s, max |phi difference| %.1e, centres %.1e apart (cells moved up "
                 "to %.1e)",
                 s, same_support ? "equal" : "DIFFERENT", dphi, dc, moved);
    CHECK(same_support);
    CHECK_LE(dphi, 1e-8);
    CHECK_LE(dc, 1e-3 * moved);
    ms_cells_free(&a);
    ms_cells_free(&b);
    ms_finemesh_free(&fa);
    ms_finemesh_free(&fb);
}

static void test_threads_and_rerun(void)
{
    ms_cells a, b, r;
    ms_finemesh fa, fb, fr;
    /* a narrow margin and active cells, so that supports are rebuilt, in
     * several cells of one step (they run in parallel) */
    CHECK_INT_EQ(packing_with(12, 10, 1e-2, 1, 2, 0.3, &a, &fa), MS_OK);
    CHECK_INT_EQ(packing_with(12, 10, 1e-2, 2, 2, 0.3, &b, &fb), MS_OK);
    CHECK_INT_EQ(packing_with(12, 10, 1e-2, 2, 2, 0.3, &r, &fr), MS_OK);
    int same_threads = 1, same_rerun = 1;
    long rebuilt = 0; /* support rebuilds, which run in parallel too */
    for (int i = 0; i < a.n; ++i) {
        rebuilt += b.cell[i].support_updates;
        if (a.cell[i].support_updates != b.cell[i].support_updates)
            same_threads = 0;
        if (a.cell[i].n != b.cell[i].n ||
            memcmp(a.cell[i].phi, b.cell[i].phi, (size_t)a.cell[i].n * sizeof(double)) ||
            memcmp(a.cell[i].e, b.cell[i].e, sizeof a.cell[i].e))
            same_threads = 0;
        if (r.cell[i].n != b.cell[i].n ||
            memcmp(r.cell[i].phi, b.cell[i].phi, (size_t)r.cell[i].n * sizeof(double)))
            same_rerun = 0;
    }
    ms_test_note("10 steps of N = 12 with %ld support rebuilds: 1 vs 2 threads bitwise equal: "
                 "%s; rerun: %s",
                 rebuilt, same_threads ? "yes" : "no", same_rerun ? "yes" : "no");
    CHECK(rebuilt >= 2);
    CHECK(same_threads);
    CHECK(same_rerun);
    ms_cells_free(&a);
    ms_cells_free(&b);
    ms_cells_free(&r);
    ms_finemesh_free(&fa);
    ms_finemesh_free(&fb);
    ms_finemesh_free(&fr);
}

/* The cells renew their coarse multigrid levels in turns (cells.c,
 * levels_fresh): after the first step, which sets every cell up, a quarter
 * of them at each step for coarse_reuse = 4, not all of them at every
 * fourth step.  Counted per step over the cells whose support was not
 * rebuilt; a cell rebuilt earlier may renew off its turn once (tolerance). */
static void test_staggered_levels(void)
{
    ms_cells c;
    ms_finemesh fm;
    ms_err e;
    ms_cell_params p;
    ms_cell_params_default(&p);
    p.eps = 0.02;
    const int n = 32, steps = 10;
    CHECK_INT_EQ(thomson_start(n, &p, &c, &fm), MS_OK);
    long setups[32], updates[32];
    int worst = 0, total = 0, counted = 0;
    long rebuilt_before = 0;
    char line[256] = "";
    for (int s = 0; s < steps; ++s) {
        for (int i = 0; i < n; ++i) {
            setups[i] = c.cell[i].n_mg_setup;
            updates[i] = c.cell[i].support_updates;
        }
        if (ms_cells_step(&c, 0.005, &e) != MS_OK) {
            ms_test_note("step: %s", e.msg);
            CHECK(0);
            break;
        }
        int fresh = 0, rebuilt = 0;
        for (int i = 0; i < n; ++i) {
            if (c.cell[i].support_updates != updates[i]) {
                rebuilt++;
                continue;
            }
            fresh += c.cell[i].n_mg_setup > setups[i];
        }
        if (s == 0) {
            CHECK_INT_EQ(fresh + rebuilt, n); /* the first step sets every cell up */
        } else if (s >= 2) {
            const int off = abs(fresh - n / p.coarse_reuse);
            if (off > rebuilt_before && off > worst)
                worst = off;
            total += fresh;
            counted++;
        }
        rebuilt_before += rebuilt;
        size_t at = strlen(line);
        snprintf(line + at, sizeof line - at, " %d", fresh);
    }
    ms_test_note("N = %d: cells renewing their coarse levels at steps 1..%d:%s (supports "
                 "rebuilt: %ld)",
                 n, steps, line, rebuilt_before);
    CHECK_INT_EQ(worst, 0);
    CHECK(counted > 0 && abs(total - counted * n / p.coarse_reuse) <= rebuilt_before + 1);
    ms_cells_free(&c);
    ms_finemesh_free(&fm);
}

/* area of {phi > 0} (lumped), the cell's visible size */
static double inside_area(const ms_cell *cl)
{
    double s = 0;
    for (int k = 0; k < cl->n; ++k)
        if (cl->phi[k] > 0)
            s += cl->mloc[k];
    return s;
}

static void test_degennes_delta(void)
{
    ms_cells a, b;
    ms_finemesh fa, fb;
    CHECK_INT_EQ(packing(12, 100, 1e-2, 2, &a, &fa), MS_OK);
    CHECK_INT_EQ(packing(12, 100, 1e-3, 2, &b, &fb), MS_OK);
    int same = 1;
    double worst = 0;
    for (int i = 0; i < a.n; ++i) {
        same &= a.cell[i].n_neigh == b.cell[i].n_neigh;
        double ia = inside_area(&a.cell[i]), ib = inside_area(&b.cell[i]);
        worst = fmax(worst, fabs(ia - ib) / ia);
    }
    double Fa = ms_cells_energy(&a), Fb = ms_cells_energy(&b);
    ms_test_note("delta 1e-2 vs 1e-3 (N = 12, t = 0.5): neighbour counts %s, area of {phi > 0} "
                 "differs by at most %.3f %%, energy %.6f vs %.6f (%.3f %%)",
                 same ? "identical" : "DIFFER", 100 * worst, Fa, Fb, 100 * fabs(Fa - Fb) / Fa);
    CHECK(same);
    CHECK_LE(worst, 0.01);
    ms_cells_free(&a);
    ms_cells_free(&b);
    ms_finemesh_free(&fa);
    ms_finemesh_free(&fb);
}

static void test_bad_input(void)
{
    ms_finemesh fm;
    ms_err e;
    CHECK_INT_EQ(make_fine(&fm, 3, 3), MS_OK);
    ms_cell_params p;
    ms_cell_params_default(&p);
    ms_cells c;
    /* eps = 0.01 on h = 0.019: 2.2 points across the interface */
    CHECK_INT_EQ(ms_cells_init(&c, &fm, &p, &e), MS_ERR_ARG);
    ms_test_note("unresolved: %s", e.msg);
    p.eps = 0.02;
    p.Ca = -1;
    CHECK_INT_EQ(ms_cells_init(&c, &fm, &p, &e), MS_ERR_ARG);
    ms_test_note("negative Ca: %s", e.msg);
    p.Ca = 10;
    CHECK_INT_EQ(ms_cells_init(&c, &fm, &p, &e), MS_OK);
    double x[12 * 3];
    ms_thomson(12, 1, 4, x, NULL, &e);
    /* cells that cannot fit: 12 cells of area 1.2 (115 % packing) */
    CHECK_INT_EQ(ms_cells_seed_voronoi(&c, x, 12, 1.2, &e), MS_ERR_ARG);
    ms_test_note("too large: %s", e.msg);
    CHECK(strstr(e.msg, "cannot fit") != NULL);
    ms_cells_free(&c);
    CHECK_INT_EQ(ms_cells_init(&c, &fm, &p, &e), MS_OK);
    CHECK_INT_EQ(ms_cells_seed_voronoi(&c, x, 0, 0.5, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_cells_step(&c, -1, &e), MS_ERR_ARG);
    ms_cells_free(&c);
    ms_finemesh_free(&fm);
}

int main(void)
{
    RUN(test_bad_input);
    RUN(test_nearest_vertices);
    RUN(test_interaction_profile);
    RUN(test_one_cell_full);
    RUN(test_one_cell_equilibrium);
    RUN(test_one_cell_multiplied);
    RUN(test_moving_cell);
    RUN(test_rotating_mesh);
    RUN(test_interface_flicker);
    RUN(test_n92_start);
    RUN(test_packing_n12);
    RUN(test_packing_n32);
    RUN(test_threads_and_rerun);
    RUN(test_staggered_levels);
    RUN(test_time_rescaling);
    RUN(test_degennes_delta);
    return ms_test_summary();
}
