/*
 * The coupled two-scale step (model.c): neighbour-dependent rigidity, and
 * conservation of the surface area, the enclosed volume and every cell's
 * area while the surface moves under the cells (v0 = 0).
 *
 * Resolution: eps = 0.03 on a level-3 surface refined 3 times (h = 0.0188,
 * 6.6 points across the interface), N = 12 Thomson cells, to keep the test
 * to about a minute.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "harness.h"
#include "model.h"

static void test_kappa_values(void)
{
    /* MODEL.md s.5 for k_fac = 0.022, k_lower = 0.008 */
    CHECK_NEAR(ms_kappa_of_neighbours(6, 0.022, 0.008), 0.030, 1e-12);
    CHECK_NEAR(ms_kappa_of_neighbours(5, 0.022, 0.008), 0.01324, 1e-5);
    CHECK_NEAR(ms_kappa_of_neighbours(7, 0.022, 0.008), 0.01324, 1e-5);
    CHECK_NEAR(ms_kappa_of_neighbours(4, 0.022, 0.008), 0.00879, 1e-5);
    CHECK_NEAR(ms_kappa_of_neighbours(8, 0.022, 0.008), 0.00879, 1e-5);
}

/* the tests' coupled configuration: level 3, kappa from the neighbours,
 * 5 % perturbation, 12 cells at eps = 0.03 */
static void coupled_config(ms_config *c, double vr, double ramp)
{
    ms_config_defaults(c);
    c->surface.level = 3;
    c->surface.evolve = true;
    c->surface.kappa_mode = MS_KAPPA_NEIGHBOURS;
    c->surface.perturbation = 0.05;
    c->surface.reduced_volume = vr;
    c->surface.ramp_time = ramp;
    c->cells.n = 12;
    c->cells.eps = 0.03;
}

static int coupled(ms_model *m, double vr, double ramp)
{
    ms_config c;
    coupled_config(&c, vr, ramp);
    ms_err e;
    int rc = ms_model_init(m, &c, &e);
    if (rc < 0)
        ms_test_note("init: %s", e.msg);
    return rc;
}

/* The coupled step does not depend on the number of threads, bitwise.
 * The surface and smoothing systems are factorised outside the parallel
 * loop over the cells, where OpenBLAS (OpenMP build) used every thread and
 * split its sums differently: 1-ulp differences in the surface after one
 * step, spreading to the cells (src/sparse.c, blas_serial_begin). */
static void test_threads_bitwise(void)
{
#ifdef _OPENMP
    const int old = omp_get_max_threads();
    double *x[2] = {NULL, NULL}, *phi[2] = {NULL, NULL};
    int nx = 0, nphi = 0;
    for (int r = 0; r < 2; ++r) {
        omp_set_num_threads(r + 1);
        ms_model m;
        CHECK_INT_EQ(coupled(&m, 0.97, 0.05), MS_OK);
        ms_err e;
        int rc = MS_OK;
        for (int k = 0; k < 3 && rc >= 0; ++k)
            if ((rc = ms_model_step(&m, 0.005, &e)) < 0)
                ms_test_note("%d threads, step %d: %s", r + 1, k, e.msg);
        CHECK_INT_EQ(rc, MS_OK);
        nx = 3 * m.surf.mesh.nv;
        x[r] = malloc((size_t)nx * sizeof(double));
        memcpy(x[r], m.surf.mesh.x, (size_t)nx * sizeof(double));
        nphi = 0;
        for (int i = 0; i < m.cells.n; ++i)
            nphi += m.cells.cell[i].n;
        phi[r] = malloc((size_t)nphi * sizeof(double));
        for (int i = 0, o = 0; i < m.cells.n; o += m.cells.cell[i].n, ++i)
            memcpy(phi[r] + o, m.cells.cell[i].phi, (size_t)m.cells.cell[i].n * sizeof(double));
        ms_model_free(&m);
    }
    omp_set_num_threads(old);
    int dx = 0, dphi = 0;
    for (int k = 0; k < nx; ++k)
        dx += x[0][k] != x[1][k];
    for (int k = 0; k < nphi; ++k)
        dphi += phi[0][k] != phi[1][k];
    ms_test_note("3 coupled steps, 1 vs 2 threads: %d of %d surface coordinates and %d of %d "
                 "phi values differ",
                 dx, nx, dphi, nphi);
    CHECK_INT_EQ(dx, 0);
    CHECK_INT_EQ(dphi, 0);
    for (int r = 0; r < 2; ++r) {
        free(x[r]);
        free(phi[r]);
    }
#else
    ms_test_note("built without OpenMP: one thread only");
#endif
}

/* The smoothed rigidity of each step against a direct solve of the same
 * implicit heat step, (M + s S) kappa = M kappa_raw, factorised afresh
 * from the state before the step (an oracle by another method): the
 * model's GMRES, preconditioned with the factors of an earlier step, must
 * agree to 1e-11, and it must reuse the factors (at most two
 * factorisations in eight steps).  Before the fourth step the model's
 * factors are replaced by those of a 1e8 times stronger smoothing, with
 * which GMRES does not converge: that step must factorise afresh and still
 * agree. */
static void test_kappa_smoothing(void)
{
    ms_model m;
    CHECK_INT_EQ(coupled(&m, 0.97, 0.05), MS_OK);
    const int nv = m.surf.mesh.nv;
    int *nearest = malloc((size_t)nv * sizeof(int)), *slots = NULL;
    double *raw = malloc((size_t)nv * sizeof(double)), *rhs = malloc((size_t)nv * sizeof(double));
    double *oracle = malloc((size_t)nv * sizeof(double));
    ms_csr A = {0};
    ms_lu lu = {0};
    ms_err e;
    CHECK(nearest && raw && rhs && oracle);
    CHECK_INT_EQ(ms_fem_matrix(&A, &m.surf.topo, &e), MS_OK);
    CHECK((slots = ms_fem_slots(&A, &m.surf.mesh, &e)) != NULL);
    const long f0 = m.smooth_factorisations;
    double worst = 0;
    int rc = MS_OK;
    for (int k = 0; k < 8 && rc >= 0 && slots; ++k) {
        ms_model_nearest_cells(&m, nearest);
        for (int i = 0; i < nv; ++i)
            raw[i] = ms_kappa_of_neighbours(m.cells.cell[nearest[i]].n_neigh,
                                            m.cfg.surface.k_fac, m.cfg.surface.k_lower);
        ms_fem_assemble(&A, &m.surf.mesh, &m.surf.geom, slots, m.smooth_time, NULL, 0.0);
        for (int i = 0; i < nv; ++i) {
            A.val[ms_csr_slot(&A, i, i)] += m.surf.geom.mass[i];
            rhs[i] = m.surf.geom.mass[i] * raw[i];
        }
        CHECK_INT_EQ(ms_lu_factor(&lu, &A, &e), MS_OK);
        CHECK_INT_EQ(ms_lu_solve(&lu, &A, oracle, rhs, &e), MS_OK);
        if (k == 3) { /* the model's factors for a far stronger smoothing: a poor preconditioner */
            ms_fem_assemble(&m.smooth, &m.surf.mesh, &m.surf.geom, m.smooth_slots,
                            1e8 * m.smooth_time, NULL, 0.0);
            for (int i = 0; i < nv; ++i)
                m.smooth.val[ms_csr_slot(&m.smooth, i, i)] += m.surf.geom.mass[i];
            CHECK_INT_EQ(ms_lu_factor(&m.smooth_lu, &m.smooth, &e), MS_OK);
        }
        const long fk = m.smooth_factorisations;
        if ((rc = ms_model_step(&m, 0.005, &e)) < 0)
            ms_test_note("step %d: %s", k, e.msg);
        for (int i = 0; i < nv; ++i)
            worst = fmax(worst, fabs(m.surf.kappa[i] - oracle[i]) / oracle[i]);
        if (k == 3) { /* GMRES does not converge with them: it factorises afresh */
            ms_test_note("step 4 with the poor factors: %ld factorisation(s)",
                         m.smooth_factorisations - fk);
            CHECK_INT_EQ(m.smooth_factorisations - fk, 1);
        }
    }
    CHECK_INT_EQ(rc, MS_OK);
    const long nf = m.smooth_factorisations - f0;
    ms_test_note("8 coupled steps: kappa against a fresh direct solve, largest relative "
                 "difference %.2e; %ld factorisations of the smoothing matrix",
                 worst, nf);
    CHECK(worst < 1e-11);
    CHECK(nf >= 1 && nf <= 2);
    ms_lu_free(&lu);
    ms_csr_free(&A);
    free(slots);
    free(nearest);
    free(raw);
    free(rhs);
    free(oracle);
    ms_model_free(&m);
}

/* Lowering the volume close to a sphere with a non-uniform kappa (N = 32:
 * twelve soft five-fold cells) from a 2 % perturbation: the full first
 * steps cannot meet the constraints (the area and volume responses are
 * nearly parallel), so ms_model_step must redo them as half steps — and
 * still keep the area, the volume target and every cell's area. */
static void test_split_near_sphere(void)
{
    ms_config c;
    coupled_config(&c, 0.99, 5);
    c.surface.perturbation = 0.02;
    c.cells.n = 32;
    c.cells.eps = 0.02;
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(ms_model_init(&m, &c, &e), MS_OK);
    const double A0 = m.surf.geom.area;
    double *mass0 = malloc((size_t)m.cells.n * sizeof(double));
    for (int i = 0; i < m.cells.n; ++i)
        mass0[i] = m.cells.cell[i].mass;
    int k, rc = MS_OK;
    for (k = 0; k < 4 && rc >= 0; ++k)
        if ((rc = ms_model_step(&m, 0.005, &e)) < 0)
            ms_test_note("step %d: %s", k, e.msg);
    double worstC = 0, Vt = ms_helfrich_volume_target(&m.surf, m.surf.t);
    for (int i = 0; i < m.cells.n; ++i)
        worstC = fmax(worstC, fabs(m.cells.cell[i].mass - mass0[i]) / mass0[i]);
    ms_test_note("N = 32, 2 %% perturbation, V_r -> 0.99: %d steps, %ld halvings, t = %.6g, "
                 "area drift %.1e, volume vs target %.1e, worst cell area drift %.1e",
                 k, m.n_split, m.t, fabs(m.surf.geom.area - A0) / A0,
                 fabs(m.surf.geom.volume - Vt) / Vt, worstC);
    CHECK_INT_EQ(rc, MS_OK);
    CHECK(m.n_split >= 1);
    CHECK_NEAR(m.t, 0.02, 1e-15);
    CHECK_LE(fabs(m.surf.geom.area - A0) / A0, 1e-10);
    CHECK_LE(fabs(m.surf.geom.volume - Vt) / Vt, 1e-10);
    CHECK_LE(worstC, 1e-10);
    free(mass0);
    ms_model_free(&m);
}

/* [surface] hold_time: the surface stays at its start shape (bitwise)
 * while the cells relax, then moves and its volume ramp starts. */
static void test_hold_time(void)
{
    ms_config c;
    coupled_config(&c, 0.95, 1);
    c.surface.hold_time = 0.01;
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(ms_model_init(&m, &c, &e), MS_OK);
    const size_t n3 = 3 * (size_t)m.surf.mesh.nv;
    double *x0 = malloc(n3 * sizeof(double)), phi0 = m.cells.cell[0].phi[0];
    memcpy(x0, m.surf.mesh.x, n3 * sizeof(double));
    for (int k = 0; k < 2; ++k)
        CHECK_INT_EQ(ms_model_step(&m, 0.005, &e), MS_OK);
    CHECK(memcmp(x0, m.surf.mesh.x, n3 * sizeof(double)) == 0);
    CHECK(m.surf.t == 0);
    CHECK(m.cells.cell[0].phi[0] != phi0 || m.cells.step == 2);
    CHECK_INT_EQ(ms_model_step(&m, 0.005, &e), MS_OK);
    double moved = 0;
    for (size_t k = 0; k < n3; ++k)
        moved = fmax(moved, fabs(m.surf.mesh.x[k] - x0[k]));
    ms_test_note("held for 2 steps (t = 0.01): surface unchanged; after one more step it moved "
                 "%.2e, surface clock %g", moved, m.surf.t);
    CHECK(moved > 0);
    CHECK_NEAR(m.surf.t, 0.005, 1e-15);
    free(x0);
    ms_model_free(&m);
}

static void test_conservation(void)
{
    ms_model m;
    /* hold the start volume: targets fixed, the surface relaxes under kappa */
    CHECK_INT_EQ(coupled(&m, 1.0, 0), MS_OK);
    m.surf.opts.volume_end = m.surf.opts.volume_start;
    const double A0 = m.surf.geom.area, V0 = m.surf.geom.volume;
    double worstA = 0, worstV = 0, worstC = 0, move = 0;
    double k5 = ms_kappa_of_neighbours(5, 0.022, 0.008), kdev = 0;
    ms_err e;
    int k;
    double *x0 = malloc(3 * (size_t)m.surf.mesh.nv * sizeof(double));
    memcpy(x0, m.surf.mesh.x, 3 * (size_t)m.surf.mesh.nv * sizeof(double));
    for (k = 0; k < 200; ++k) {
        if (ms_model_step(&m, 0.005, &e) < 0) {
            ms_test_note("step %d: %s", k, e.msg);
            break;
        }
        worstA = fmax(worstA, fabs(m.surf.geom.area - A0) / A0);
        worstV = fmax(worstV, fabs(m.surf.geom.volume - V0) / V0);
        for (int i = 0; i < m.cells.n; ++i) {
            const ms_cell *cl = &m.cells.cell[i];
            double s = 0;
            for (int j = 0; j < cl->n; ++j)
                s += cl->mloc[j] * (cl->phi[j] + 1);
            worstC = fmax(worstC, fabs(0.5 * s - cl->mass0) / cl->mass0);
        }
    }
    /* kappa as used by the last step (from the neighbours of the step before) */
    for (int i = 0; i < m.surf.mesh.nv; ++i)
        kdev = fmax(kdev, fabs(m.surf.kappa[i] - k5));
    for (int i = 0; i < 3 * m.surf.mesh.nv; ++i)
        move = fmax(move, fabs(m.surf.mesh.x[i] - x0[i]));
    free(x0);
    int fives = 0;
    for (int i = 0; i < m.cells.n; ++i)
        fives += m.cells.cell[i].n_neigh == 5;
    ms_test_note("coupled, 200 steps: surface moved by up to %.3g; max rel. error of area %.2e, "
                 "volume %.2e, cell areas %.2e; %d cells with 5 neighbours; max |kappa - "
                 "kappa(5)| %.1e",
                 move, worstA, worstV, worstC, fives, kdev);
    CHECK_INT_EQ(k, 200);
    CHECK(move > 1e-4); /* the surface did move */
    CHECK_LE(worstA, 1e-8);
    CHECK_LE(worstV, 1e-8);
    CHECK_LE(worstC, 1e-8);
    CHECK_INT_EQ(fives, 12);
    /* all cells have five neighbours: kappa uniform (the smoothing keeps a constant;
     * at the start, before the cells touch, they have none and kappa = kappa(0)) */
    CHECK_LE(kdev, 1e-12);
    ms_model_free(&m);
}

static void test_volume_ramp(void)
{
    ms_model m;
    CHECK_INT_EQ(coupled(&m, 0.97, 0.25), MS_OK);
    ms_err e;
    for (int k = 0; k < 60; ++k)
        if (ms_model_step(&m, 0.005, &e) < 0) {
            ms_test_note("step %d: %s", k, e.msg);
            break;
        }
    double vr = ms_reduced_volume(m.surf.geom.area, m.surf.geom.volume);
    ms_test_note("after the ramp: V_r = %.12f (target 0.97), area %.12f", vr, m.surf.geom.area);
    CHECK_NEAR(vr, 0.97, 1e-10);
    ms_model_free(&m);
}

int main(void)
{
    RUN(test_kappa_values);
    RUN(test_threads_bitwise);
    RUN(test_kappa_smoothing);
    RUN(test_split_near_sphere);
    RUN(test_hold_time);
    RUN(test_conservation);
    RUN(test_volume_ramp);
    return ms_test_summary();
}
