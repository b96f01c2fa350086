/*
 * The Helfrich flow (helfrich.c): fixed points, conservation, energy
 * decay, watchdogs, and the equilibrium energies against the independent
 * axisymmetric oracle (tests/support/oracle_axisym.c), and the solver: the
 * same result on any thread count, the factorisation ahead, and the
 * rigidity-rescaled preconditioner.
 *
 * Levels: conservation and watchdog tests on level 3 (642 vertices), the
 * oracle comparison on level 4 (2562 vertices), where the discretisation
 * error of F/(8 pi) is a few tenths of a percent (docs/convergence.md has
 * the table for levels 3-5).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifdef _OPENMP
#include <omp.h>
#endif

#include "harness.h"
#include "helfrich.h"
#include "oracle_axisym.h"
#include "shape_protocol.h"
#include "simulation.h"

static double volume_for(double vr, double area)
{
    return vr * pow(area, 1.5) / (6 * sqrt(M_PI));
}

static int make_flow(ms_helfrich *h, int level, int branch, double pert, double vr, double ramp)
{
    ms_mesh m;
    ms_err e;
    if (ms_start_shape(&m, level, 1.0, branch, pert, &e) < 0)
        return -1;
    ms_helfrich_opts o = {.area_target = 4 * M_PI,
                          .volume_start = ms_mesh_volume(&m),
                          .volume_end = vr > 0 ? volume_for(vr, 4 * M_PI) : 0,
                          .ramp_time = ramp,
                          .exact_constraints = 1};
    int rc = ms_helfrich_init(h, &m, &o, &e);
    if (rc < 0)
        ms_test_note("init failed: %s", e.msg);
    ms_mesh_free(&m);
    return rc;
}

static void test_sphere_fixed_point(void)
{
    ms_helfrich h;
    ms_mesh m;
    ms_err e;
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 3, 1.0, &e), MS_OK);
    ms_helfrich_opts o = {.exact_constraints = 1};
    CHECK_INT_EQ(ms_helfrich_init(&h, &m, &o, &e), MS_OK);
    double F0 = h.energy;
    for (int k = 0; k < 200; ++k)
        if (ms_helfrich_step(&h, 0.01, &e) < 0) {
            ms_test_note("step failed: %s", e.msg);
            break;
        }
    double rmean = 0, rdev = 0;
    for (int i = 0; i < h.mesh.nv; ++i)
        rmean += sqrt(h.mesh.x[3 * i] * h.mesh.x[3 * i] + h.mesh.x[3 * i + 1] * h.mesh.x[3 * i + 1] +
                      h.mesh.x[3 * i + 2] * h.mesh.x[3 * i + 2]) / h.mesh.nv;
    for (int i = 0; i < h.mesh.nv; ++i) {
        double r = sqrt(h.mesh.x[3 * i] * h.mesh.x[3 * i] + h.mesh.x[3 * i + 1] * h.mesh.x[3 * i + 1] +
                        h.mesh.x[3 * i + 2] * h.mesh.x[3 * i + 2]);
        if (fabs(r - rmean) / rmean > rdev)
            rdev = fabs(r - rmean) / rmean;
    }
    /* the icosphere is not exactly the scheme's discrete equilibrium: it
     * settles to one within O(h^2) of the round sphere (0.7 % at level 3) */
    ms_test_note("level 3 sphere after 200 steps: max |r - <r>|/<r> = %.2e, F/8pi %.8f -> "
                 "%.8f, max |v_n| %.2e",
                 rdev, F0 / (8 * M_PI), h.energy / (8 * M_PI), ms_helfrich_vmax(&h));
    CHECK_LE(rdev, 1e-2);
    CHECK_NEAR(h.energy / (8 * M_PI), 1.0, 5e-3);
    CHECK_LE(ms_helfrich_vmax(&h), 1e-3);
    CHECK_LE(h.energy, F0 * (1 + 1e-12));
    ms_helfrich_free(&h);
    ms_mesh_free(&m);
}

/* At fixed targets: area and volume constant to round-off and the energy
 * non-increasing, over 1000 steps, from a strongly perturbed start.  (With
 * dt = 5e-3 instead of 2e-3 the energy rises by up to 4e-8 relative in a
 * few steps of the initial transient: the explicit cubic term makes the
 * scheme monotone only for small enough steps.) */
static void test_conservation_and_decay(void)
{
    ms_helfrich h;
    ms_err e;
    CHECK_INT_EQ(make_flow(&h, 3, 0, 0.3, -1, 0), MS_OK);
    const double A0 = h.geom.area, V0 = h.geom.volume;
    double worst_A = 0, worst_V = 0, worst_up = 0, F_prev = h.energy, F_start = h.energy;
    int ups = 0, k;
    for (k = 0; k < 1000; ++k) {
        if (ms_helfrich_step(&h, 2e-3, &e) < 0) {
            ms_test_note("step %d failed: %s", k, e.msg);
            break;
        }
        worst_A = fmax(worst_A, fabs(h.geom.area - A0) / A0);
        worst_V = fmax(worst_V, fabs(h.geom.volume - V0) / V0);
        double up = (h.energy - F_prev) / F_prev;
        if (up > 1e-12) {
            ups++;
            worst_up = fmax(worst_up, up);
        }
        F_prev = h.energy;
    }
    CHECK_INT_EQ(k, 1000);
    ms_test_note("1000 steps at fixed targets: max rel. area error %.2e, volume error %.2e; "
                 "F/8pi %.6f -> %.6f; energy increases: %d (largest %.2e)",
                 worst_A, worst_V, F_start / (8 * M_PI), h.energy / (8 * M_PI), ups, worst_up);
    CHECK_LE(worst_A, 1e-9);
    CHECK_LE(worst_V, 1e-9);
    CHECK_INT_EQ(ups, 0);
    CHECK(h.energy < F_start);
    ms_helfrich_free(&h);

    /* the linearised constraint rows alone: drift is second order in dt and
     * pulled back every step */
    CHECK_INT_EQ(make_flow(&h, 3, 0, 0.3, -1, 0), MS_OK);
    h.opts.exact_constraints = 0;
    worst_A = worst_V = 0;
    for (k = 0; k < 200; ++k) {
        if (ms_helfrich_step(&h, 5e-3, &e) < 0)
            break;
        worst_A = fmax(worst_A, fabs(h.geom.area - A0) / A0);
        worst_V = fmax(worst_V, fabs(h.geom.volume - V0) / V0);
    }
    ms_test_note("linearised constraints only, 200 steps: max rel. area error %.2e, volume "
                 "error %.2e",
                 worst_A, worst_V);
    CHECK_LE(worst_A, 1e-3);
    CHECK_LE(worst_V, 1e-3);
    ms_helfrich_free(&h);
}

/*
 * Net force of a non-uniform rigidity (docs/experiments.md, "Why a vesicle
 * with cells drifts").  F = int kappa H^2/2 is invariant under translations
 * that carry kappa along, but the flow moves the surface only along its
 * normal, so kappa stays attached to points that slide tangentially with
 * respect to the shape.  A translation by a constant vector a is its normal
 * part plus a tangential slide of the points, which moves the kappa pattern
 * (kappa(x) -> kappa(x - a_t)); F does not change, so
 *   int f (a.n) dA = int (H^2/2) grad_Gamma kappa . a dA
 * (f = dF/d(normal displacement)); the constraint forces lambda_A H and
 * lambda_V have no net force on a closed surface, so the gradient flow's
 * v_n = -f - ... satisfies  int v_n n dA = -int (H^2/2) grad kappa dA:
 * a surface with a kappa gradient translates.
 * Checked after a few steps from a perturbed sphere with kappa = 1 + 0.5
 * a.x (P1 gradient per triangle, vertex H and lumped masses): the two
 * vectors agree to 2 % of their length (measured 0.44 % at level 3), and
 * with uniform kappa the net normal velocity is zero to round-off (1.6e-13
 * of int |v_n| dA; limit 1e-9).
 */
static void net_force(const ms_helfrich *h, double *vnn, double *hgk, double *vabs)
{
    const ms_mesh *m = &h->mesh;
    for (int d = 0; d < 3; ++d)
        vnn[d] = hgk[d] = 0;
    *vabs = 0;
    for (int i = 0; i < m->nv; ++i) {
        for (int d = 0; d < 3; ++d)
            vnn[d] += h->geom.mass[i] * h->vn[i] * h->geom.normal[3 * i + d];
        *vabs += h->geom.mass[i] * fabs(h->vn[i]);
    }
    for (int t = 0; t < m->nf; ++t) {
        const int *q = m->f + 3 * t;
        const double *p[3] = {m->x + 3 * q[0], m->x + 3 * q[1], m->x + 3 * q[2]};
        double e1[3], e2[3], c[3];
        for (int d = 0; d < 3; ++d) {
            e1[d] = p[1][d] - p[0][d];
            e2[d] = p[2][d] - p[0][d];
        }
        c[0] = e1[1] * e2[2] - e1[2] * e2[1];
        c[1] = e1[2] * e2[0] - e1[0] * e2[2];
        c[2] = e1[0] * e2[1] - e1[1] * e2[0];
        double a2 = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]), nrm[3];
        for (int d = 0; d < 3; ++d)
            nrm[d] = c[d] / a2;
        double g[3] = {0, 0, 0}, h2 = 0;
        for (int k = 0; k < 3; ++k) { /* grad of the P1 hat of corner k: n x (opposite edge) / 2A */
            const double *u = p[(k + 1) % 3], *w = p[(k + 2) % 3];
            double o[3] = {w[0] - u[0], w[1] - u[1], w[2] - u[2]};
            double r[3] = {nrm[1] * o[2] - nrm[2] * o[1], nrm[2] * o[0] - nrm[0] * o[2],
                           nrm[0] * o[1] - nrm[1] * o[0]};
            for (int d = 0; d < 3; ++d)
                g[d] += h->kappa[q[k]] * r[d] / a2;
            h2 += h->H[q[k]] * h->H[q[k]] / 6.0;
        }
        for (int d = 0; d < 3; ++d)
            hgk[d] += 0.5 * a2 * h2 * g[d];
    }
}

static void test_net_force_of_nonuniform_kappa(void)
{
    const double a[3] = {0.6, 0.0, 0.8};
    for (int uniform = 0; uniform < 2; ++uniform) {
        ms_helfrich h;
        ms_err e;
        CHECK_INT_EQ(make_flow(&h, 3, 0, 0.1, -1, 0), MS_OK);
        for (int i = 0; i < h.mesh.nv; ++i) {
            const double *x = h.mesh.x + 3 * i;
            h.kappa[i] = uniform ? 1.0 : 1.0 + 0.5 * (a[0] * x[0] + a[1] * x[1] + a[2] * x[2]);
        }
        int k;
        for (k = 0; k < 5; ++k)
            if (ms_helfrich_step(&h, 1e-3, &e) < 0) {
                ms_test_note("step %d failed: %s", k, e.msg);
                break;
            }
        CHECK_INT_EQ(k, 5);
        double vnn[3], hgk[3], vabs;
        net_force(&h, vnn, hgk, &vabs);
        double len = sqrt(hgk[0] * hgk[0] + hgk[1] * hgk[1] + hgk[2] * hgk[2]), dev = 0, net = 0;
        for (int d = 0; d < 3; ++d) {
            /* with the flow's v_n (along the outward n, helfrich.c) the
             * identity reads int v_n n dA = -int (H^2/2) grad kappa dA */
            dev += (vnn[d] + hgk[d]) * (vnn[d] + hgk[d]);
            net += vnn[d] * vnn[d];
        }
        dev = sqrt(dev);
        net = sqrt(net);
        ms_test_note("%s kappa: int v_n n dA = (%.4f, %.4f, %.4f), int (H^2/2) grad kappa dA = "
                     "(%.4f, %.4f, %.4f), |sum| / |grad term| = %.3g, |net| / int |v_n| = %.3g",
                     uniform ? "uniform" : "kappa = 1 + 0.5 a.x", vnn[0], vnn[1], vnn[2], hgk[0],
                     hgk[1], hgk[2], len > 0 ? dev / len : 0.0, net / vabs);
        if (uniform) {
            CHECK_LE(len, 1e-12);
            CHECK_LE(net / vabs, 1e-9);
        } else {
            CHECK(len > 0.1);
            CHECK_LE(dev / len, 0.02);
        }
        ms_helfrich_free(&h);
    }
}

/* A failing step (absurd kappa producing NaN) leaves the last good state. */
static void test_watchdog_keeps_last_good(void)
{
    ms_helfrich h;
    ms_err e;
    CHECK_INT_EQ(make_flow(&h, 2, 0, 0.1, 0.9, 1.0), MS_OK);
    for (int k = 0; k < 5; ++k)
        CHECK_INT_EQ(ms_helfrich_step(&h, 1e-3, &e), MS_OK);
    double *x = malloc(3 * (size_t)h.mesh.nv * sizeof(double));
    memcpy(x, h.mesh.x, 3 * (size_t)h.mesh.nv * sizeof(double));
    double t = h.t;
    h.kappa[7] = NAN;
    int rc = ms_helfrich_step(&h, 1e-3, &e);
    ms_test_note("NaN rigidity: rc %d: %s", rc, e.msg);
    CHECK(rc < 0);
    CHECK(memcmp(x, h.mesh.x, 3 * (size_t)h.mesh.nv * sizeof(double)) == 0);
    CHECK_NEAR(h.t, t, 0);
    h.kappa[7] = 1.0;
    /* an absurd time step during a fast volume change: must either succeed
     * or fail cleanly with the state unchanged */
    rc = ms_helfrich_step(&h, 50.0, &e);
    ms_test_note("dt = 50: rc %d %s", rc, rc < 0 ? e.msg : "(accepted)");
    if (rc < 0)
        CHECK(memcmp(x, h.mesh.x, 3 * (size_t)h.mesh.nv * sizeof(double)) == 0);
    rc = ms_helfrich_step(&h, -1.0, &e);
    CHECK_INT_EQ(rc, MS_ERR_ARG);
    free(x);
    ms_helfrich_free(&h);
}

static void check_branch(int branch, const double *vs, int n, double tol)
{
    shape_point p[8];
    CHECK_INT_EQ(shape_branch(4, branch, vs, n, p), MS_OK);
    for (int k = 0; k < n; ++k) {
        double rel = (p[k].energy_over_8pi - p[k].oracle) / p[k].oracle;
        ms_test_note("%s V_r = %.3f: 3D flow (level 4) F/8pi = %.6f, oracle %.6f, rel. diff "
                     "%+.3f %%, shape %s (axisymmetry defect %.1e), %.1f s",
                     branch ? "oblate " : "prolate", p[k].v, p[k].energy_over_8pi, p[k].oracle,
                     100 * rel, p[k].shape, p[k].axisymmetry_defect, p[k].seconds);
        CHECK(p[k].ok);
        CHECK_LE(fabs(rel), tol);
        CHECK(strcmp(p[k].shape, branch ? "oblate" : "prolate") == 0);
    }
}

static void test_oracle_prolate(void)
{
    const double vs[] = {0.95, 0.9, 0.8, 0.7};
    check_branch(0, vs, 4, 0.01);
}

static void test_oracle_oblate(void)
{
    const double vs[] = {0.65, 0.7, 0.75};
    check_branch(1, vs, 3, 0.01);
}

static void test_crossover(void)
{
    double d[3], vo, Eo;
    double vx = shape_crossover(4, d);
    CHECK_INT_EQ(oracle_axisym_crossover(&vo, &Eo), 0);
    ms_test_note("crossover: 3D flow (level 4) V_r = %.4f (F_p - F_o = %+.4f, %+.4f, %+.4f at "
                 "0.625, 0.65, 0.675), oracle %.4f",
                 vx, d[0], d[1], d[2], vo);
    CHECK(isfinite(vx));
    CHECK_NEAR(vx, vo, 0.01);
}

/* The surface step solves its three right-hand sides concurrently
 * (helfrich.c); the result must not depend on the number of threads.  Level
 * 4 (2562 vertices) is above the size from which the solves run in
 * parallel; 12 steps of a perturbed sphere with a non-uniform kappa, dt
 * halved after six, include steps with a fresh factorisation and steps with
 * an older one (GMRES iterating). */
/* The surface of the solver tests below: a prolate start at level `level`
 * with a rigidity that varies over the surface (1 + x/2), and the time
 * steps they take: 1e-2, then 5e-3 from step 6 on (the change of dt forces
 * a factorisation) */
static int varied_flow(ms_helfrich *h, int level)
{
    int rc = make_flow(h, level, 0, 0.3, -1, 0);
    if (rc == MS_OK)
        for (int i = 0; i < h->mesh.nv; ++i)
            h->kappa[i] = 1 + 0.5 * h->mesh.x[3 * i];
    return rc;
}

static double varied_dt(int k) { return k < 6 ? 1e-2 : 5e-3; }

static void test_threads_bitwise(void)
{
#ifdef _OPENMP
    const int old = omp_get_max_threads();
    double *x[3] = {NULL, NULL, NULL};
    long factors[3] = {0, 0, 0}, solves[3] = {0, 0, 0};
    int nx = 0;
    for (int r = 0; r < 3; ++r) {
        omp_set_num_threads(r + 1);
        ms_helfrich h;
        ms_err e;
        CHECK_INT_EQ(varied_flow(&h, 4), MS_OK);
        int k = 0;
        for (; k < 12; ++k) /* the change of dt forces a second factorisation */
            if (ms_helfrich_step(&h, varied_dt(k), &e) < 0) {
                ms_test_note("%d threads, step %d failed: %s", r + 1, k, e.msg);
                break;
            }
        CHECK_INT_EQ(k, 12);
        nx = 3 * h.mesh.nv;
        x[r] = malloc((size_t)nx * sizeof(double));
        memcpy(x[r], h.mesh.x, (size_t)nx * sizeof(double));
        factors[r] = h.n_factor;
        solves[r] = h.gmres.n_solves;
        ms_helfrich_free(&h);
    }
    omp_set_num_threads(old);
    int diff[3] = {0, 0, 0};
    for (int r = 1; r < 3; ++r)
        for (int k = 0; k < nx; ++k)
            diff[r] += x[0][k] != x[r][k];
    ms_test_note("12 surface steps, level 4: %ld factorisations, %ld preconditioned solves; "
                 "coordinates differing from 1 thread: %d (2 threads), %d (3 threads) of %d",
                 factors[0], solves[0], diff[1], diff[2], nx);
    CHECK(factors[0] >= 2);
    CHECK(solves[0] > 3 * factors[0]);
    for (int r = 1; r < 3; ++r) {
        CHECK_INT_EQ(diff[r], 0);
        CHECK(factors[r] == factors[0]);
        CHECK(solves[r] == solves[0]);
    }
    for (int r = 0; r < 3; ++r)
        free(x[r]);
#else
    ms_test_note("built without OpenMP: nothing to compare");
#endif
}

/* ms_helfrich_prefactor: a factorisation done ahead of a step is the one
 * the step would have made (the same matrix, bitwise the same positions);
 * if kappa changes after it (as the model's rigidity update does), it is
 * only a preconditioner, and the step lands where a fresh factorisation
 * lands, to the solver tolerance. */
static void test_prefactor(void)
{
    double *x[4] = {NULL, NULL, NULL, NULL};
    long factors[4] = {0, 0, 0, 0}, ahead[4] = {0, 0, 0, 0};
    int nx = 0, done[4] = {0, 0, 0, 0};
    for (int r = 0; r < 4; ++r) { /* r & 1: prefactor; r & 2: kappa changes every step */
        ms_helfrich h;
        ms_err e;
        CHECK_INT_EQ(varied_flow(&h, 3), MS_OK);
        int k = 0;
        for (; k < 12; ++k) {
            double dt = varied_dt(k);
            if (r & 2)
                for (int i = 0; i < h.mesh.nv; ++i)
                    h.kappa[i] *= 1 + 0.01 * sin(3.0 * i + k);
            if (ms_helfrich_step(&h, dt, &e) < 0) {
                ms_test_note("run %d, step %d failed: %s", r, k, e.msg);
                break;
            }
            if (r & 1)
                ms_helfrich_prefactor(&h, varied_dt(k + 1));
        }
        done[r] = k;
        nx = 3 * h.mesh.nv;
        x[r] = malloc((size_t)nx * sizeof(double));
        memcpy(x[r], h.mesh.x, (size_t)nx * sizeof(double));
        factors[r] = h.n_factor;
        ahead[r] = h.n_prefactor;
        ms_helfrich_free(&h);
    }
    int diff = 0;
    double dmax = 0;
    for (int k = 0; k < nx; ++k) {
        diff += x[0][k] != x[1][k];
        dmax = fmax(dmax, fabs(x[2][k] - x[3][k]));
    }
    ms_test_note("12 steps, level 3: %ld factorisations (%ld ahead); fixed kappa: %d of %d "
                 "coordinates differ; kappa changed after the factorisation ahead: %ld "
                 "factorisations (%ld ahead), max |dX| %.1e against the step's own",
                 factors[1], ahead[1], diff, nx, factors[3], ahead[3], dmax);
    for (int r = 0; r < 4; ++r)
        CHECK_INT_EQ(done[r], 12);
    CHECK_INT_EQ(diff, 0);
    CHECK(factors[1] == factors[0]);
    CHECK(ahead[1] >= 1 && ahead[1] == factors[1] - 1); /* all but the first */
    CHECK(ahead[3] >= 1);
    CHECK_LE(dmax, 1e-8);
    for (int r = 0; r < 4; ++r)
        free(x[r]);
}

/* The rigidity-rescaled preconditioner (helfrich.c): with kappa changing
 * at every step (a front of +-20 % moving over the surface), a kept
 * factorisation used as P = L(kappa_0) K_0^{-1} K needs fewer GMRES
 * iterations than used as it is, and both land on the same surface to the
 * solver tolerance. */
static void test_kappa_rescaled_preconditioner(void)
{
    double *x[2] = {NULL, NULL};
    long solves[2] = {0, 0}, factors[2] = {0, 0};
    int nx = 0, done[2] = {0, 0};
    for (int r = 0; r < 2; ++r) {
        ms_helfrich h;
        ms_err e;
        CHECK_INT_EQ(varied_flow(&h, 3), MS_OK);
        h.kappa_rescale = r == 0;
        int k = 0;
        for (; k < 12; ++k) {
            for (int i = 0; i < h.mesh.nv; ++i) {
                const double *y = h.mesh.x + 3 * i;
                h.kappa[i] = 1 + 0.2 * tanh(8 * sin(3 * y[0] + 2 * y[1] - 0.25 * k));
            }
            if (ms_helfrich_step(&h, varied_dt(k), &e) < 0) {
                ms_test_note("run %d, step %d failed: %s", r, k, e.msg);
                break;
            }
        }
        done[r] = k;
        nx = 3 * h.mesh.nv;
        x[r] = malloc((size_t)nx * sizeof(double));
        memcpy(x[r], h.mesh.x, (size_t)nx * sizeof(double));
        solves[r] = h.gmres.n_solves;
        factors[r] = h.n_factor;
        ms_helfrich_free(&h);
    }
    double dmax = 0;
    for (int k = 0; k < nx; ++k)
        dmax = fmax(dmax, fabs(x[0][k] - x[1][k]));
    ms_test_note("12 steps, level 3, kappa changing every step: %ld solves and %ld "
                 "factorisations rescaled, %ld and %ld without; max |dX| between the two %.1e",
                 solves[0], factors[0], solves[1], factors[1], dmax);
    CHECK_INT_EQ(done[0], 12);
    CHECK_INT_EQ(done[1], 12);
    CHECK(solves[0] < solves[1]);
    CHECK(factors[0] <= factors[1]);
    CHECK_LE(dmax, 1e-8);
    free(x[0]);
    free(x[1]);
}

/* The step sizes of a run to t_end (ms_next_step, as the run loops of
 * model.c and simulation.c use it): with t_end = t0 + n dt every step is dt,
 * bitwise, although t reaches t_end only up to rounding (from t0 = 0.1 with
 * dt = 0.005, min(dt, t_end - t) made the 22nd step 1e-17 shorter, and
 * every solver factorised afresh for it); a t_end between steps still ends
 * with the short step that reaches it. */
static void test_next_step(void)
{
    const struct {
        double t0, dt, n;
    } runs[] = {{0.1, 0.005, 22}, {0, 0.005, 40}, {0, 1e-3, 1000}, {0.3, 0.1, 7}, {1, 0.01, 2.5}};
    int short_before = 0;
    for (size_t r = 0; r < sizeof runs / sizeof runs[0]; ++r) {
        const double dt = runs[r].dt, t_end = runs[r].t0 + runs[r].n * dt;
        double t = runs[r].t0, t_old = runs[r].t0, last = 0;
        int steps = 0, not_dt = 0;
        while (t < t_end * (1 - 1e-12) && steps < 10000) {
            last = ms_next_step(dt, t, t_end);
            not_dt += last != dt;
            short_before += fmin(dt, t_end - t_old) != dt && runs[r].n == floor(runs[r].n);
            t += last;
            t_old += fmin(dt, t_end - t_old);
            steps++;
        }
        if (runs[r].n == floor(runs[r].n)) {
            CHECK_INT_EQ(steps, (int)runs[r].n);
            CHECK_INT_EQ(not_dt, 0);
        } else { /* 2.5 steps: two of dt, then one of dt / 2 */
            CHECK_INT_EQ(steps, 3);
            CHECK_INT_EQ(not_dt, 1);
            CHECK_NEAR(last, 0.5 * dt, 1e-15);
        }
        CHECK_NEAR(t, t_end, 1e-12 * fabs(t_end) + 1e-15);
    }
    ms_test_note("steps that min(dt, t_end - t) would have made shorter than dt: %d", short_before);
    CHECK(short_before > 0); /* the cases above include the one measured */
}

int main(void)
{
    RUN(test_sphere_fixed_point);
    RUN(test_conservation_and_decay);
    RUN(test_net_force_of_nonuniform_kappa);
    RUN(test_watchdog_keeps_last_good);
    RUN(test_oracle_prolate);
    RUN(test_oracle_oblate);
    RUN(test_crossover);
    RUN(test_threads_bitwise);
    RUN(test_prefactor);
    RUN(test_kappa_rescaled_preconditioner);
    RUN(test_next_step);
    return ms_test_summary();
}
