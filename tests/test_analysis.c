/*
 * Tests of the run statistics (src/analysis.c), each against an independent
 * reference:
 *  - unit sphere (icosphere levels 3..5, H from the cotangent formula):
 *    <H> -> -2 and <|grad H|> -> 0, with the error falling under refinement;
 *  - ellipsoid 1.3 x 1 x 0.7 (a scaled icosphere, level 5): <H> against a
 *    fine midpoint quadrature of the analytic mean curvature of the
 *    ellipsoid in (theta, phi);
 *  - <H> per class on a hand-made split, the nearest-cell rule;
 *  - neighbour statistics of a synthetic list (mean, population standard
 *    deviation and histogram computed by hand), bad counts refused;
 *  - axes: the 12 vertices of an icosahedron (shuffled, rotated, shifted):
 *    six axes of equal length, mean angle arccos(1/sqrt 5) = 63.4349 deg;
 *    stretched along one axis, that axis is the longest and its angle moves;
 *  - lag partners and per-time shape-change terms average to
 *    ms_sh_shape_change's relative and absolute changes;
 *  - velocity field of a rigid rotation of 100 cell centres about z (both
 *    the phase-field weighting on a fine sample mesh and the Gaussian one):
 *    tangential speed omega r sin(theta) along omega x r, normal part ~ 0.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "analysis.h"
#include "geometry.h"
#include "harness.h"
#include "morphosurf.h"
#include "shapesh.h"

static void sphere_stats(int level, double *eH, double *gH)
{
    ms_err err = {0};
    ms_mesh m = {0};
    ms_geom g = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&m, level, 1.0, &err), MS_OK);
    CHECK_INT_EQ(ms_geom_init(&g, &m, &err), MS_OK);
    double mean = 0, grad = 0, area = 0;
    CHECK_INT_EQ(ms_anl_surface_curvature(&m, g.H, &mean, &grad, &area, &err), MS_OK);
    *eH = fabs(mean + 2.0);
    *gH = grad;
    ms_test_note("level %d: <H> = %.8f (error %.2e), <|grad H|> = %.3e, area %.6f", level, mean,
                 *eH, grad, area);
    ms_geom_free(&g);
    ms_mesh_free(&m);
}

static void test_sphere(void)
{
    double e3, g3, e4, g4, e5, g5;
    sphere_stats(3, &e3, &g3);
    sphere_stats(4, &e4, &g4);
    sphere_stats(5, &e5, &g5);
    /* Level 4 (h ~ 0.08): the area average of the cotangent H converges
     * like h^2 (measured 1.5e-5, 2.3e-6, 3.0e-7 at levels 3, 4, 5: a factor
     * ~7 per level); 2e-5 leaves a factor ~10 over level 4 and fails for an
     * unweighted vertex mean (which sees the valence-5 vertices: ~1e-4) or
     * any O(1) slip (sign, factor 1/2). */
    CHECK_NEAR(e4, 0.0, 2e-5);
    /* the gradient of the P1 interpolant of the pointwise H error: O(h),
     * measured 0.14, 0.083, 0.047 at levels 3, 4, 5 (halving with h); 0.1
     * at level 4 separates it from a wrong gradient formula on this H (a
     * misplaced vertex term gives |grad H| ~ |H| / h ~ 25) */
    CHECK_LE(g4, 0.1);
    /* both fall with refinement: h^2 (factor ~4 or better), h (factor ~2) */
    CHECK_LE(e5, 0.25 * e4);
    CHECK_LE(g5, 0.7 * g4);
    CHECK_LE(g4, 0.7 * g3);
}

/* Analytic -(kappa1 + kappa2) of the ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1
 * at a point on it: div(grad F / |grad F|) with F the quadric. */
static double ellipsoid_H(const double p[3], const double ax[3])
{
    double gF[3], hs[3];
    for (int k = 0; k < 3; ++k) {
        gF[k] = 2 * p[k] / (ax[k] * ax[k]);
        hs[k] = 2 / (ax[k] * ax[k]);
    }
    double g2 = gF[0] * gF[0] + gF[1] * gF[1] + gF[2] * gF[2];
    double tr = hs[0] + hs[1] + hs[2];
    double gHg = hs[0] * gF[0] * gF[0] + hs[1] * gF[1] * gF[1] + hs[2] * gF[2] * gF[2];
    return -(g2 * tr - gHg) / pow(g2, 1.5);
}

static void test_ellipsoid(void)
{
    const double ax[3] = {1.3, 1.0, 0.7};
    /* reference: midpoint rule in (theta, phi) of H dA with
     * x = (a sin t cos p, b sin t sin p, c cos t), dA = |x_t x x_p| dt dp;
     * periodic in phi (spectral), O(dt^2) ~ 1e-7 in theta */
    const int nt = 1500, np = 3000;
    double sHA = 0, sA = 0;
    for (int i = 0; i < nt; ++i) {
        double t = M_PI * (i + 0.5) / nt, st = sin(t), ct = cos(t);
        for (int j = 0; j < np; ++j) {
            double ph = 2 * M_PI * (j + 0.5) / np, sp = sin(ph), cp = cos(ph);
            double p[3] = {ax[0] * st * cp, ax[1] * st * sp, ax[2] * ct};
            double xt[3] = {ax[0] * ct * cp, ax[1] * ct * sp, -ax[2] * st};
            double xp[3] = {-ax[0] * st * sp, ax[1] * st * cp, 0};
            double n[3] = {xt[1] * xp[2] - xt[2] * xp[1], xt[2] * xp[0] - xt[0] * xp[2],
                           xt[0] * xp[1] - xt[1] * xp[0]};
            double dA = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
            sHA += ellipsoid_H(p, ax) * dA;
            sA += dA;
        }
    }
    double ref = sHA / sA;
    ms_err err = {0};
    ms_mesh m = {0};
    ms_geom g = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 5, 1.0, &err), MS_OK);
    for (int i = 0; i < m.nv; ++i)
        for (int k = 0; k < 3; ++k)
            m.x[3 * i + k] *= ax[k];
    CHECK_INT_EQ(ms_geom_init(&g, &m, &err), MS_OK);
    double mean = 0, grad = 0, area = 0;
    CHECK_INT_EQ(ms_anl_surface_curvature(&m, g.H, &mean, &grad, &area, &err), MS_OK);
    /* the mesh H at the vertices against the analytic H there: the pointwise
     * error of the discrete operator, a scale for the tolerance */
    double emax = 0;
    for (int i = 0; i < m.nv; ++i)
        emax = fmax(emax, fabs(g.H[i] - ellipsoid_H(m.x + 3 * i, ax)));
    ms_test_note("ellipsoid: <H> = %.7f, quadrature %.7f (diff %.2e), area %.6f vs %.6f, "
                 "max vertex error %.2e, <|grad H|> = %.4f",
                 mean, ref, fabs(mean - ref), area, sA * (M_PI / nt) * (2 * M_PI / np), emax, grad);
    /* Level 5 (h ~ 0.04 x the axes): the pointwise cotangent H of the
     * stretched, irregular mesh is poor at the valence-5 vertices (emax
     * above, ~0.4) but its area average converges like the sphere's, h^2
     * (measured 4.4e-5); 5e-4 leaves a factor ~10 and still fails for the
     * sphere value -2 (off by 6e-2) or a wrong area weight. */
    CHECK_NEAR(mean, ref, 5e-4);
    CHECK(fabs(ref + 2.0) > 5e-2); /* the test is not a sphere in disguise */
    /* an ellipsoid has a clearly non-zero curvature gradient */
    CHECK(grad > 0.3);
    ms_geom_free(&g);
    ms_mesh_free(&m);
}

static void test_class_mean_and_nearest(void)
{
    ms_err err = {0};
    ms_mesh m = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 3, 1.0, &err), MS_OK);
    double *val = malloc((size_t)m.nv * sizeof *val);
    int *cls = malloc((size_t)m.nv * sizeof *cls), *near = malloc((size_t)m.nv * sizeof *near);
    /* two "cells" at the poles: nearest = hemisphere; value z */
    const double cen[6] = {0, 0, 1, 0, 0, -1};
    CHECK_INT_EQ(ms_anl_nearest_cell(&m, 2, cen, near, &err), MS_OK);
    int bad = 0;
    for (int i = 0; i < m.nv; ++i) {
        double z = m.x[3 * i + 2];
        if ((z > 1e-12 && near[i] != 0) || (z < -1e-12 && near[i] != 1))
            bad++;
        val[i] = z;
        cls[i] = near[i] == 0 ? 5 : 6;
    }
    CHECK_INT_EQ(bad, 0);
    double m5, m6, m7, a5, a7;
    CHECK_INT_EQ(ms_anl_class_mean(&m, val, cls, 5, &m5, &a5, &err), MS_OK);
    CHECK_INT_EQ(ms_anl_class_mean(&m, val, cls, 6, &m6, NULL, &err), MS_OK);
    CHECK_INT_EQ(ms_anl_class_mean(&m, val, cls, 7, &m7, &a7, &err), MS_OK);
    /* mean of z over the upper hemisphere = 1/2 (area-weighted); the lumped
     * areas of the equator vertices (z = 0, assigned to cell 0) shift it by
     * O(h) ~ 2e-2 at level 3 */
    ms_test_note("<z> upper %.5f lower %.5f, upper area %.5f (2 pi = %.5f)", m5, m6, a5, 2 * M_PI);
    CHECK_NEAR(m5, 0.5, 3e-2);
    CHECK_NEAR(m6, -0.5, 3e-2);
    CHECK(isnan(m7) && a7 == 0);
    free(val);
    free(cls);
    free(near);
    ms_mesh_free(&m);
}

static void test_neighbours(void)
{
    ms_err err = {0};
    const int c[8] = {5, 5, 6, 6, 6, 7, 4, 6};
    int hist[MS_ANL_NEIGH_MAX + 1];
    double mean, sd;
    CHECK_INT_EQ(ms_anl_neighbour_stats(8, c, hist, &mean, &sd, &err), MS_OK);
    /* by hand: sum 45, mean 5.625; squares of deviations
     * 2(0.625^2) + 4(0.375^2) + 1.375^2 + 1.625^2 = 5.875, /8 = 0.734375 */
    CHECK_NEAR(mean, 5.625, 1e-15);
    CHECK_NEAR(sd, sqrt(0.734375), 1e-15);
    CHECK_INT_EQ(hist[4], 1);
    CHECK_INT_EQ(hist[5], 2);
    CHECK_INT_EQ(hist[6], 4);
    CHECK_INT_EQ(hist[7], 1);
    CHECK_INT_EQ(hist[3] + hist[8], 0);
    const int d[2] = {5, 40};
    CHECK_INT_EQ(ms_anl_neighbour_stats(2, d, hist, &mean, &sd, &err), MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    CHECK_INT_EQ(ms_anl_neighbour_stats(0, c, hist, &mean, &sd, &err), MS_ERR_ARG);
}

static void icosahedron(double p[12][3])
{
    const double g = (1 + sqrt(5.0)) / 2;
    int k = 0;
    for (int s1 = -1; s1 <= 1; s1 += 2)
        for (int s2 = -1; s2 <= 1; s2 += 2) {
            double a = s1, b = s2 * g;
            double q[3][3] = {{0, a, b}, {a, b, 0}, {b, 0, a}};
            for (int r = 0; r < 3; ++r)
                for (int j = 0; j < 3; ++j)
                    p[k + 4 * r][j] = q[r][j];
            k++;
        }
}

static void test_axes(void)
{
    ms_err err = {0};
    double p[12][3], q[12 * 3];
    icosahedron(p);
    /* shuffle (a fixed permutation), rotate about (1,2,3) by 0.7, shift */
    const int perm[12] = {7, 2, 11, 0, 5, 9, 3, 10, 1, 6, 8, 4};
    double ax[3] = {1, 2, 3}, L = sqrt(14.0), th = 0.7;
    for (int k = 0; k < 3; ++k)
        ax[k] /= L;
    for (int i = 0; i < 12; ++i) {
        const double *v = p[perm[i]];
        double c = cos(th), s = sin(th), d = ax[0] * v[0] + ax[1] * v[1] + ax[2] * v[2];
        double x[3] = {ax[1] * v[2] - ax[2] * v[1], ax[2] * v[0] - ax[0] * v[2],
                       ax[0] * v[1] - ax[1] * v[0]};
        for (int k = 0; k < 3; ++k)
            q[3 * i + k] = 0.3 * (v[k] * c + x[k] * s + ax[k] * d * (1 - c)) + (k + 1) * 0.25;
    }
    ms_anl_axes a;
    CHECK_INT_EQ(ms_anl_axes12(q, &a, &err), MS_OK);
    const double len = 0.3 * 2 * sqrt(1 + pow((1 + sqrt(5.0)) / 2, 2));
    const double ang = acos(1 / sqrt(5.0)) * 180 / M_PI;
    for (int k = 0; k < 6; ++k) {
        CHECK_NEAR(a.length[k], len, 1e-12);
        CHECK_NEAR(a.mean_angle_deg[k], ang, 1e-9);
        /* the pair is antipodal in the original numbering */
        const double *u = p[perm[a.a[k]]], *v = p[perm[a.b[k]]];
        CHECK_NEAR(u[0] + v[0], 0, 1e-15);
        CHECK_NEAR(u[1] + v[1], 0, 1e-15);
        CHECK_NEAR(u[2] + v[2], 0, 1e-15);
    }
    CHECK_NEAR(a.mean_angle_all, 63.4349488, 1e-6);
    ms_test_note("icosahedron: length %.6f, mean angle %.6f deg", a.length[0], a.mean_angle_all);

    /* stretch along the axis through vertices (0, +-1, +-g) ... the first
     * vertex's axis: it becomes the longest, the others equal */
    double u[3] = {p[0][0], p[0][1], p[0][2]}, un = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    for (int k = 0; k < 3; ++k)
        u[k] /= un;
    for (int i = 0; i < 12; ++i) {
        double d = p[i][0] * u[0] + p[i][1] * u[1] + p[i][2] * u[2];
        for (int k = 0; k < 3; ++k)
            q[3 * i + k] = p[i][k] + 0.2 * d * u[k];
    }
    CHECK_INT_EQ(ms_anl_axes12(q, &a, &err), MS_OK);
    int longest = 0;
    for (int k = 1; k < 6; ++k)
        if (a.length[k] > a.length[longest])
            longest = k;
    CHECK(a.a[longest] == 0 || a.b[longest] == 0);
    CHECK_NEAR(a.length[longest], 1.2 * 2 * un, 1e-12);
    for (int k = 0; k < 6; ++k)
        if (k != longest) {
            CHECK(a.length[k] < a.length[longest] - 0.1);
            CHECK(fabs(a.mean_angle_deg[k] - ang) > 0.1);
        }
    /* the stretched axis makes smaller angles with the others (they tilt
     * towards it) */
    CHECK(a.mean_angle_deg[longest] < ang - 1.0);
    ms_test_note("stretched: long axis %.4f at %.3f deg, others e.g. %.4f at %.3f deg",
                 a.length[longest], a.mean_angle_deg[longest], a.length[(longest + 1) % 6],
                 a.mean_angle_deg[(longest + 1) % 6]);
    double bad[36] = {0};
    CHECK_INT_EQ(ms_anl_axes12(bad, &a, &err), MS_ERR_ARG);
}

static void test_shape_change_terms(void)
{
    ms_err err = {0};
    enum { NT = 41, L = 4 };
    double t[NT], qt[NT * (L + 1)], rel[NT], abs_[NT];
    for (int n = 0; n < NT; ++n) {
        t[n] = 0.025 * n + (n % 3) * 1e-4; /* slightly irregular sampling */
        for (int l = 0; l <= L; ++l)
            qt[n * (L + 1) + l] = l == 0 ? 0.9 + 0.01 * sin(3 * t[n]) : 0.02 * cos(l * t[n] + l);
    }
    CHECK_INT_EQ(ms_anl_shape_change_terms(NT, t, qt, L, 0.125, rel, abs_, &err), MS_OK);
    double sr = 0, sa = 0;
    int nr = 0;
    for (int n = 0; n < NT; ++n) {
        sa += abs_[n];
        if (!isnan(rel[n])) {
            sr += rel[n];
            nr++;
        }
    }
    double R, A;
    CHECK_INT_EQ(ms_sh_shape_change(NT, t, qt, L, 0.125, &R, &A, &err), MS_OK);
    CHECK_NEAR(sr / nr, R, 1e-14);
    CHECK_NEAR(sa / NT, A, 1e-14);
    CHECK_INT_EQ(nr, NT - 5); /* the last 5 samples have no partner 0.125 later */
    CHECK(abs_[0] == 0);
    CHECK_INT_EQ(ms_anl_lag_partner(NT, t, 0, 0.125), 5);
    CHECK_INT_EQ(ms_anl_lag_partner(NT, t, NT - 1, 0.125), -1);
    CHECK_INT_EQ(ms_anl_lag_partner(NT, t, 0, 1e-4), -1); /* partner = itself */
    t[3] = t[2];
    CHECK_INT_EQ(ms_anl_shape_change_terms(NT, t, qt, L, 0.125, rel, abs_, &err), MS_ERR_ARG);
}

/* 100 points of a Fibonacci lattice on the unit sphere. */
static void fibonacci(int n, double *c)
{
    const double ga = M_PI * (3 - sqrt(5.0));
    for (int i = 0; i < n; ++i) {
        double z = 1 - (2 * i + 1.0) / n, r = sqrt(1 - z * z);
        c[3 * i] = r * cos(ga * i);
        c[3 * i + 1] = r * sin(ga * i);
        c[3 * i + 2] = z;
    }
}

/* Errors of a rotation field omega z x r over the target vertices
 * (relative to omega): max and area-RMS of |vt - omega r sin(theta)| and of
 * |vn|, and the smallest cosine between the tangential part and omega x r
 * where r sin(theta) > 0.3. */
typedef struct rot_err {
    double speed_max, speed_rms, normal_max, normal_rms, mincos;
} rot_err;

static rot_err rotation_errors(const ms_mesh *m, const double *vel, const double *vn,
                               const double *vt, double omega)
{
    rot_err e = {0, 0, 0, 0, 1};
    double *mass = malloc((size_t)m->nv * sizeof *mass), A = 0;
    ms_anl_vertex_areas(m, mass, NULL);
    for (int i = 0; i < m->nv; ++i) {
        const double *x = m->x + 3 * i;
        double s = sqrt(x[0] * x[0] + x[1] * x[1]); /* r sin theta */
        double es = fabs(vt[i] - omega * s) / omega, en = fabs(vn[i]) / omega;
        e.speed_max = fmax(e.speed_max, es);
        e.normal_max = fmax(e.normal_max, en);
        e.speed_rms += mass[i] * es * es;
        e.normal_rms += mass[i] * en * en;
        A += mass[i];
        if (s > 0.3) {
            double r = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
            double t[3];
            for (int k = 0; k < 3; ++k)
                t[k] = vel[3 * i + k] - vn[i] * x[k] / r; /* tangential part (unit sphere) */
            double c = (t[0] * -x[1] + t[1] * x[0]) /
                       (s * sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]));
            e.mincos = fmin(e.mincos, c);
        }
    }
    e.speed_rms = sqrt(e.speed_rms / A);
    e.normal_rms = sqrt(e.normal_rms / A);
    free(mass);
    return e;
}

static void test_velocity_rotation(void)
{
    ms_err err = {0};
    enum { N = 100 };
    double c0[3 * N], c1[3 * N], v[3 * N];
    fibonacci(N, c0);
    const double omega = 0.2, lag = 0.05, a = omega * lag;
    for (int i = 0; i < N; ++i) {
        c1[3 * i] = cos(a) * c0[3 * i] - sin(a) * c0[3 * i + 1];
        c1[3 * i + 1] = sin(a) * c0[3 * i] + cos(a) * c0[3 * i + 1];
        c1[3 * i + 2] = c0[3 * i + 2];
    }
    ms_anl_cell_velocities(N, c0, c1, lag, v);
    const double R = sqrt(4.0 / N); /* cell radius: pi R^2 = 4 pi / N */
    ms_mesh tgt = {0}, fine = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&tgt, 3, 1.0, &err), MS_OK);
    CHECK_INT_EQ(ms_mesh_icosphere(&fine, 5, 1.0, &err), MS_OK);
    /* indicator: Voronoi cells with a diffuse border, phi1 = tanh of the
     * distance difference to the two nearest centres, phi2 = -phi1 */
    int *c1i = malloc((size_t)fine.nv * sizeof(int)), *c2i = malloc((size_t)fine.nv * sizeof(int));
    double *p1 = malloc((size_t)fine.nv * sizeof(double)), *p2 = malloc((size_t)fine.nv * sizeof(double));
    for (int y = 0; y < fine.nv; ++y) {
        double d1 = INFINITY, d2 = INFINITY;
        int i1 = -1, i2 = -1;
        for (int i = 0; i < N; ++i) {
            double dx = fine.x[3 * y] - c0[3 * i], dy = fine.x[3 * y + 1] - c0[3 * i + 1],
                   dz = fine.x[3 * y + 2] - c0[3 * i + 2];
            double d = sqrt(dx * dx + dy * dy + dz * dz);
            if (d < d1) {
                d2 = d1;
                i2 = i1;
                d1 = d;
                i1 = i;
            } else if (d < d2) {
                d2 = d;
                i2 = i;
            }
        }
        c1i[y] = i1;
        c2i[y] = i2;
        p1[y] = tanh((d2 - d1) / 0.05);
        p2[y] = -p1[y];
    }
    double *vel = malloc((size_t)tgt.nv * 3 * sizeof(double));
    double *vn = malloc((size_t)tgt.nv * sizeof(double)), *vt = malloc((size_t)tgt.nv * sizeof(double));
    CHECK_INT_EQ(ms_anl_velocity_phase(&tgt, NULL, N, v, R, &fine, c1i, p1, c2i, p2, vel, vn, vt,
                                       &err),
                 MS_OK);
    rot_err e = rotation_errors(&tgt, vel, vn, vt, omega);
    ms_test_note("phase weighting, R = %.3f: |vt - w r sin|/w max %.4f rms %.4f, |vn|/w max "
                 "%.4f rms %.4f, min cos(vt, w x r) = %.6f", R, e.speed_max, e.speed_rms,
                 e.normal_max, e.normal_rms, e.mincos);
    /* Error budget (relative to omega, unit sphere, cell radius R = 0.2):
     * omega x c_i is tangent at c_i, not at x: seen from x, a cell at
     * distance d has a normal component ~ omega d and a tangential one short
     * by ~ d^2/2.  Symmetric neighbourhoods cancel the O(d) part; the
     * irregular Voronoi cells of the lattice leave an asymmetry that can
     * reach O(R) at single vertices (max bounds 0.1 = R/2) but averages out
     * (RMS bound 0.03 ~ R^2 - a wrong normalisation, lag or sign would be
     * off by O(1)).  The chord of the finite rotation adds a/2 = 5e-3 to
     * the normal part. */
    CHECK_LE(e.speed_max, 0.1);
    CHECK_LE(e.speed_rms, 0.03);
    CHECK_LE(e.normal_max, 0.1);
    CHECK_LE(e.normal_rms, 0.03);
    /* direction: a transverse error up to the O(R) asymmetry above (~0.06
     * omega) at a speed >= 0.3 omega turns it by up to 11 degrees */
    CHECK(e.mincos > 0.98);

    CHECK_INT_EQ(ms_anl_velocity_gauss(&tgt, NULL, N, c0, v, R, vel, vn, vt, &err), MS_OK);
    e = rotation_errors(&tgt, vel, vn, vt, omega);
    ms_test_note("Gaussian weighting: |vt - w r sin|/w max %.4f rms %.4f, |vn|/w max %.4f rms "
                 "%.4f, min cos = %.6f", e.speed_max, e.speed_rms, e.normal_max, e.normal_rms,
                 e.mincos);
    /* the Gaussian of width R reaches further (weight e^-2 at 2R): the
     * averaged omega x c is shorter by ~ <d^2>/2 ~ R^2 = 0.04 on average;
     * same bounds as above */
    CHECK_LE(e.speed_max, 0.1);
    CHECK_LE(e.speed_rms, 0.05);
    CHECK_LE(e.normal_max, 0.1);
    CHECK_LE(e.normal_rms, 0.03);
    CHECK(e.mincos > 0.98);

    /* bad input */
    CHECK_INT_EQ(ms_anl_velocity_phase(&tgt, NULL, N, v, -1, &fine, c1i, p1, c2i, p2, vel, vn, vt,
                                       &err),
                 MS_ERR_ARG);
    c1i[5] = N + 3;
    CHECK_INT_EQ(ms_anl_velocity_phase(&tgt, NULL, N, v, R, &fine, c1i, p1, c2i, p2, vel, vn, vt,
                                       &err),
                 MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    free(c1i);
    free(c2i);
    free(p1);
    free(p2);
    free(vel);
    free(vn);
    free(vt);
    ms_mesh_free(&tgt);
    ms_mesh_free(&fine);
}

/* Rigid-rotation fit: for 12 unit icosahedral centres sum c c^T = 4 I, so
 * a rigid rotation omega gives sum c x v = 8 omega and L = 8 / sum sin
 * theta_i (theta_i the angle between c_i and omega), R2 = 1 and omega
 * back; the tangential projection of a constant vector (no rotation, sum
 * c = 0) gives L = R2 = 0; a rotation plus an equal-energy orthogonal
 * (irrotational) part gives R2 = 1/2. */
static void test_rotation_fit(void)
{
    double p[12][3], c[36], v[36], om[3], L, R2;
    icosahedron(p);
    for (int i = 0; i < 12; ++i) {
        double r = sqrt(p[i][0] * p[i][0] + p[i][1] * p[i][1] + p[i][2] * p[i][2]);
        for (int d = 0; d < 3; ++d)
            c[3 * i + d] = p[i][d] / r;
    }
    const double w[3] = {0.3, -0.2, 0.5}, a[3] = {0.1, 0.4, -0.25};
    double wl = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]), ssin = 0;
    for (int i = 0; i < 12; ++i) {
        const double *x = c + 3 * i;
        v[3 * i] = w[1] * x[2] - w[2] * x[1];
        v[3 * i + 1] = w[2] * x[0] - w[0] * x[2];
        v[3 * i + 2] = w[0] * x[1] - w[1] * x[0];
        double cs = (w[0] * x[0] + w[1] * x[1] + w[2] * x[2]) / wl;
        ssin += sqrt(fmax(0, 1 - cs * cs));
    }
    ms_anl_rotation(12, c, v, om, &L, &R2);
    ms_test_note("rigid rotation of 12 icosahedral centres: L = %.6f (8 / sum sin = %.6f), R2 = %.3g",
                 L, 8 / ssin, R2);
    CHECK_NEAR(L, 8 / ssin, 1e-12);
    CHECK_NEAR(R2, 1, 1e-12);
    for (int d = 0; d < 3; ++d)
        CHECK_NEAR(om[d], w[d], 1e-12);
    /* the irrotational field: tangential projections of a */
    double u[36], uu = 0, vv = 0;
    for (int i = 0; i < 12; ++i) {
        const double *x = c + 3 * i;
        double ax = a[0] * x[0] + a[1] * x[1] + a[2] * x[2];
        for (int d = 0; d < 3; ++d)
            u[3 * i + d] = a[d] - ax * x[d];
    }
    ms_anl_rotation(12, c, u, om, &L, &R2);
    CHECK_LE(L, 1e-12);
    CHECK_LE(fabs(R2), 1e-12);
    CHECK_LE(fabs(om[0]) + fabs(om[1]) + fabs(om[2]), 1e-12);
    /* equal energies: R2 = 1/2 (the two parts are orthogonal: sum c x u = 0) */
    for (int k = 0; k < 36; ++k) {
        uu += u[k] * u[k];
        vv += v[k] * v[k];
    }
    double mix[36];
    for (int k = 0; k < 36; ++k)
        mix[k] = v[k] + sqrt(vv / uu) * u[k];
    ms_anl_rotation(12, c, mix, om, &L, &R2);
    CHECK_NEAR(R2, 0.5, 1e-12);
    for (int d = 0; d < 3; ++d)
        CHECK_NEAR(om[d], w[d], 1e-12);
    /* nothing moves, or collinear centres: zeros */
    double z[36] = {0};
    ms_anl_rotation(12, c, z, om, &L, &R2);
    CHECK(L == 0 && R2 == 0 && om[0] == 0);
    double line[6] = {0, 0, 1, 0, 0, -1}, vl[6] = {1, 0, 0, -1, 0, 0};
    ms_anl_rotation(2, line, vl, om, &L, &R2);
    CHECK(R2 == 0 && om[0] == 0 && om[1] == 0 && om[2] == 0);
}

static void test_bad_input(void)
{
    ms_err err = {0};
    double mean, grad;
    CHECK_INT_EQ(ms_anl_surface_curvature(NULL, NULL, &mean, &grad, NULL, &err), MS_ERR_ARG);
    ms_mesh m = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 1, 1.0, &err), MS_OK);
    double *H = calloc((size_t)m.nv, sizeof *H);
    H[3] = NAN;
    CHECK_INT_EQ(ms_anl_surface_curvature(&m, H, &mean, &grad, NULL, &err), MS_ERR_NUMERIC);
    ms_test_note("%s", err.msg);
    H[3] = 0;
    m.f[7] = m.nv;
    CHECK_INT_EQ(ms_anl_surface_curvature(&m, H, &mean, &grad, NULL, &err), MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    free(H);
    ms_mesh_free(&m);
}

int main(void)
{
    RUN(test_sphere);
    RUN(test_ellipsoid);
    RUN(test_class_mean_and_nearest);
    RUN(test_neighbours);
    RUN(test_axes);
    RUN(test_shape_change_terms);
    RUN(test_velocity_rotation);
    RUN(test_rotation_fit);
    RUN(test_bad_input);
    return ms_test_summary();
}
