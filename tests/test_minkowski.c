/*
 * Cell contours (contour.c) and irreducible surface Minkowski tensors
 * (minkowski.c), against independent facts:
 *   - planar regular p-gons: mu_p = 1 and mu_q = 0 for p not dividing q;
 *     the accumulated-turning evaluation equals a direct planar evaluation
 *     (atan2 of each edge normal) for a random polygon;
 *   - circles sampled at random angles: mu_p -> 0 at second order;
 *   - ellipses: mu_2 of the inscribed polygon converges to mu_2 from a
 *     trapezoidal quadrature of the parametrised ellipse;
 *   - regular geodesic polygons on spheres (faces of the spherical
 *     dodecahedron, cube, icosahedron): mu_p = 1, the raw turning is
 *     2 pi - area (Gauss-Bonnet), and the uncompensated variant gives the
 *     analytic "hexagon" values (mu_5 = 1/5, mu_6 = 1 for the dodecahedron);
 *   - marching triangles on icospheres: a latitude circle of the right
 *     length (O(h^2)), orientation and turning; two blobs give two loops;
 *     vertices with f == 0; an open support gives an open chain and the
 *     warning; a subset agrees with the whole mesh; smoothing of a regular
 *     polygon shrinks it by the known factor;
 *   - the pipeline for a real cell (ms_cells_add of a tanh profile of a
 *     geodesic hexagon / pentagon): one loop, mu_6 (mu_5) dominant;
 *   - bad input.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cells.h"
#include "contour.h"
#include "finemesh.h"
#include "geometry.h"
#include "harness.h"
#include "mesh.h"
#include "minkowski.h"
#include "thomson.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define PMAX 8

/* ---- small vector helpers ------------------------------------------------------ */

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void cross3(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static void normalise3(double *a)
{
    double l = sqrt(dot3(a, a));
    a[0] /= l;
    a[1] /= l;
    a[2] /= l;
}

/* rotation R = Rz(a) Rx(b) Rz(c), row-major */
static void rotation(double a, double b, double c, double R[9])
{
    double ca = cos(a), sa = sin(a), cb = cos(b), sb = sin(b), cc = cos(c), sc = sin(c);
    double A[9] = {ca, -sa, 0, sa, ca, 0, 0, 0, 1};
    double B[9] = {1, 0, 0, 0, cb, -sb, 0, sb, cb};
    double C[9] = {cc, -sc, 0, sc, cc, 0, 0, 0, 1};
    double T[9];
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            T[3 * i + j] = 0;
            for (int k = 0; k < 3; ++k)
                T[3 * i + j] += B[3 * i + k] * C[3 * k + j];
        }
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            R[3 * i + j] = 0;
            for (int k = 0; k < 3; ++k)
                R[3 * i + j] += A[3 * i + k] * T[3 * k + j];
        }
}

static void apply(const double R[9], const double *p, double *q)
{
    double t[3];
    for (int i = 0; i < 3; ++i)
        t[i] = R[3 * i] * p[0] + R[3 * i + 1] * p[1] + R[3 * i + 2] * p[2];
    q[0] = t[0];
    q[1] = t[1];
    q[2] = t[2];
}

/* signed area vector component of a closed polygon along d */
static double winding_along(const double *x, int n, const double *d)
{
    double s = 0, c[3];
    for (int k = 0; k < n; ++k) {
        cross3(x + 3 * k, x + 3 * ((k + 1) % n), c);
        s += dot3(c, d);
    }
    return s;
}

/* ---- planar polygons ---------------------------------------------------------- */

/* Regular p-gons in a rotated plane, both orientations, with and without
 * normals: mu_p = 1, mu_q = 0 unless p | q.  The only error is rounding of
 * p sums of cos/sin of angles accumulated over p steps: 1e-13 is ~500 ulps. */
static void test_planar_regular(void)
{
    double R[9], worst1 = 0, worst0 = 0;
    rotation(0.3, 1.1, -0.7, R);
    const double nrm[3] = {R[2], R[5], R[8]}; /* R e_z */
    for (int p = 3; p <= 12; ++p)
        for (int orient = 0; orient < 2; ++orient)
            for (int usen = 0; usen < 2; ++usen) {
                double x[12 * 3], nn[12 * 3];
                for (int k = 0; k < p; ++k) {
                    double a = 0.4 + (orient ? -1 : 1) * 2 * M_PI * k / p;
                    double q[3] = {2.0 + 1.7 * cos(a), -1.0 + 1.7 * sin(a), 0.0};
                    apply(R, q, x + 3 * k);
                    x[3 * k] += 5.0; /* off the origin */
                    for (int d = 0; d < 3; ++d)
                        nn[3 * k + d] = nrm[d];
                }
                double mu[PMAX + 5];
                ms_mink_info info;
                ms_err e;
                CHECK_INT_EQ(ms_minkowski(p, x, usen ? nn : NULL, PMAX + 4, 0, mu, &info, &e), MS_OK);
                CHECK_NEAR(mu[0], 1.0, 0.0);
                for (int q = 1; q <= PMAX + 4; ++q) {
                    if (q % p == 0) {
                        CHECK_NEAR(mu[q], 1.0, 1e-13);
                        worst1 = fmax(worst1, fabs(mu[q] - 1));
                    } else {
                        CHECK_NEAR(mu[q], 0.0, 1e-13);
                        worst0 = fmax(worst0, mu[q]);
                    }
                }
                /* with the plane's normal (or Newell's) a planar polygon turns by
                 * +-2 pi: the compensation factor is 1 up to rounding */
                CHECK_NEAR(fabs(info.scale), 1.0, 1e-14);
                CHECK_NEAR(fabs(info.turning), 2 * M_PI, 1e-13);
            }
    ms_test_note("regular planar p-gons p = 3..12: max |mu_p - 1| = %.2e, max mu_q (p !| q) = %.2e",
                 worst1, worst0);
    /* the square by itself: mu_4 = 1, mu_2 = 0, mu_8 = 1 */
    double sq[12] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0}, mu[PMAX + 1];
    CHECK_INT_EQ(ms_minkowski(4, sq, NULL, PMAX, 0, mu, NULL, NULL), MS_OK);
    CHECK_NEAR(mu[2], 0.0, 1e-15);
    CHECK_NEAR(mu[4], 1.0, 1e-15);
    CHECK_NEAR(mu[8], 1.0, 1e-15);
    CHECK_NEAR(mu[3], 0.0, 1e-15);
}

/* A random star-shaped planar polygon: the accumulated turning (compensated
 * or not) reproduces the direct planar formula with theta_e = atan2 of each
 * outward edge normal.  Differences are rounding of sums of ~100 angles:
 * 1e-12. */
static void test_planar_reduces_exactly(void)
{
    ms_rng rng;
    ms_rng_seed(&rng, 7, 1);
    enum { N = 97 };
    double x[N * 3];
    for (int k = 0; k < N; ++k) {
        double a = 2 * M_PI * (k + 0.8 * ms_rng_uniform(&rng)) / N;
        double r = 1.0 + 0.5 * ms_rng_uniform(&rng);
        x[3 * k] = r * cos(a);
        x[3 * k + 1] = r * sin(a);
        x[3 * k + 2] = 0.0;
    }
    double ref[PMAX + 1], per = 0;
    for (int p = 0; p <= PMAX; ++p) {
        double re = 0, im = 0;
        per = 0;
        for (int k = 0; k < N; ++k) {
            const double *a = x + 3 * k, *b = x + 3 * ((k + 1) % N);
            double dx = b[0] - a[0], dy = b[1] - a[1], L = hypot(dx, dy);
            double th = atan2(-dx, dy); /* outward normal of a CCW polygon: (dy, -dx) */
            re += L * cos(p * th);
            im += L * sin(p * th);
            per += L;
        }
        ref[p] = hypot(re, im) / per;
    }
    double mu[PMAX + 1], mu_raw[PMAX + 1], worst = 0;
    ms_mink_info info;
    CHECK_INT_EQ(ms_minkowski(N, x, NULL, PMAX, 0, mu, &info, NULL), MS_OK);
    CHECK_INT_EQ(ms_minkowski(N, x, NULL, PMAX, MS_MINK_UNCOMPENSATED, mu_raw, NULL, NULL), MS_OK);
    for (int p = 1; p <= PMAX; ++p) {
        CHECK_NEAR(mu[p], ref[p], 1e-12);
        CHECK_NEAR(mu_raw[p], ref[p], 1e-12);
        worst = fmax(worst, fabs(mu[p] - ref[p]));
    }
    CHECK_NEAR(info.perimeter, per, 1e-12);
    ms_test_note("random planar 97-gon: max |mu_p - direct planar formula| = %.2e (mu_2 = %.4f)",
                 worst, ref[2]);
}

/* Circles sampled at random angles: mu_p -> 0.  The polygon's psi_p is a
 * midpoint-type rule for int e^{i p theta} ds = 0 with local error O(d^3)
 * per edge, so max_p mu_p falls like n^-2: a factor 4 from n to 4n is
 * demanded where 16 is expected (random sampling makes it noisy). */
static void test_circle(void)
{
    double prev = 0;
    for (int n = 250; n <= 4000; n *= 4) {
        ms_rng rng;
        ms_rng_seed(&rng, 11, (uint64_t)n);
        double *x = malloc((size_t)n * 3 * sizeof(double));
        for (int k = 0; k < n; ++k) {
            double a = 2 * M_PI * (k + 0.9 * ms_rng_uniform(&rng)) / n;
            x[3 * k] = 0.3 + 2.0 * cos(a);
            x[3 * k + 1] = 2.0 * sin(a);
            x[3 * k + 2] = 1.0;
        }
        double mu[PMAX + 1], mx = 0;
        CHECK_INT_EQ(ms_minkowski(n, x, NULL, PMAX, 0, mu, NULL, NULL), MS_OK);
        for (int p = 2; p <= PMAX; ++p)
            mx = fmax(mx, mu[p]);
        ms_test_note("circle with %d random points: max_{p=2..8} mu_p = %.3e", n, mx);
        /* d ~ 2 pi / n, p^2 d^2 / 24 ~ 64 * 6e-4 / 24 = 1.6e-3 bounds it at n = 250 */
        CHECK_LE(mx, 64.0 * pow(2 * M_PI / n, 2) / 24.0);
        if (prev > 0)
            CHECK_LE(mx, prev / 4.0);
        prev = mx;
        free(x);
    }
}

/* mu_2 of the ellipse (a cos t, b sin t) by the periodic trapezoidal rule
 * (spectrally accurate for the smooth periodic integrands): with
 * w(t) = sqrt(a^2 sin^2 t + b^2 cos^2 t) and the outward normal
 * (b cos t, a sin t)/w,
 *   int e^{2 i theta} ds = int (b cos t + i a sin t)^2 / w dt,
 *   perimeter = int w dt. */
static double ellipse_mu2_quadrature(double a, double b, int m)
{
    double re = 0, im = 0, per = 0;
    for (int j = 0; j < m; ++j) {
        double t = 2 * M_PI * j / m, c = cos(t), s = sin(t);
        double w = sqrt(a * a * s * s + b * b * c * c);
        re += (b * b * c * c - a * a * s * s) / w;
        im += 2 * a * b * c * s / w;
        per += w;
    }
    return hypot(re, im) / per;
}

/* Polygons inscribed in ellipses, corners at t_k = s_k + w sin(s_k), s_k
 * uniform.  For w = 0 (an affine image of a regular polygon) the chord of
 * [t_k, t_k+1] is 2 sin(dt/2) times the tangent at the mid-parameter, the
 * factor cancels in psi_2 / perimeter and mu_2 is the midpoint rule of the
 * two integrals above: exact to rounding for any n >= 8.  For w = 0.4 the
 * sampling is non-uniform and the polygon is O(h^2) off. */
static void test_ellipse(void)
{
    const double ax[2][2] = {{1.0, 0.6}, {2.0, 0.5}};
    for (int c = 0; c < 2; ++c) {
        double a = ax[c][0], b = ax[c][1];
        double ref = ellipse_mu2_quadrature(a, b, 4096);
        /* the rule has converged: 4096 vs 2048 nodes agree to rounding */
        CHECK_NEAR(ellipse_mu2_quadrature(a, b, 2048), ref, 1e-14);
        for (int iw = 0; iw < 2; ++iw) {
            double w = 0.4 * iw, err_prev = 0;
            for (int n = 256; n <= 4096; n *= 4) {
                double *x = malloc((size_t)n * 3 * sizeof(double)), mu[3];
                for (int k = 0; k < n; ++k) {
                    double sk = 2 * M_PI * (k + 0.25) / n, t = sk + w * sin(sk);
                    x[3 * k] = a * cos(t);
                    x[3 * k + 1] = b * sin(t);
                    x[3 * k + 2] = 0;
                }
                CHECK_INT_EQ(ms_minkowski(n, x, NULL, 2, 0, mu, NULL, NULL), MS_OK);
                double er = fabs(mu[2] - ref);
                ms_test_note("ellipse %.1f x %.1f, %4d points (w = %.1f): mu_2 = %.12f vs "
                             "quadrature %.12f (err %.2e)",
                             a, b, n, w, mu[2], ref, er);
                if (iw == 0) {
                    CHECK_NEAR(mu[2], ref, 1e-13); /* rounding of n-term sums */
                } else {
                    /* O(h^2), h the longest chord ~ 2 pi a (1 + w) / n:
                     * (h / b)^2 bounds it (3e-3 at n = 256, 2 x 0.6) */
                    CHECK_LE(er, pow(2 * M_PI * a * (1 + w) / n / b, 2));
                    if (err_prev > 0)
                        CHECK_LE(er, err_prev / 10.0); /* second order: 16 expected */
                }
                err_prev = er;
                free(x);
            }
        }
    }
}

/* ---- regular geodesic polygons on spheres --------------------------------------- */

/* The p vertices of the platonic solid (given as directions) closest to
 * direction c, ordered counter-clockwise about c seen from outside. */
static int face_about(const double *verts, int nverts, const double c[3], int p, double *out)
{
    double best[16];
    int id[16];
    for (int k = 0; k < p; ++k)
        best[k] = -2, id[k] = -1;
    for (int v = 0; v < nverts; ++v) {
        double u[3] = {verts[3 * v], verts[3 * v + 1], verts[3 * v + 2]};
        normalise3(u);
        double d = dot3(u, c);
        for (int k = 0; k < p; ++k)
            if (d > best[k]) {
                for (int j = p - 1; j > k; --j)
                    best[j] = best[j - 1], id[j] = id[j - 1];
                best[k] = d;
                id[k] = v;
                break;
            }
    }
    /* tangent frame at c, sort by angle */
    double e1[3] = {1, 0, 0}, e2[3];
    if (fabs(c[0]) > 0.9)
        e1[0] = 0, e1[1] = 1;
    double t = dot3(e1, c);
    for (int d = 0; d < 3; ++d)
        e1[d] -= t * c[d];
    normalise3(e1);
    cross3(c, e1, e2);
    double ang[16];
    for (int k = 0; k < p; ++k) {
        const double *u = verts + 3 * id[k];
        ang[k] = atan2(dot3(u, e2), dot3(u, e1));
    }
    for (int k = 0; k < p; ++k)
        for (int j = k + 1; j < p; ++j)
            if (ang[j] < ang[k]) {
                double ta = ang[k];
                ang[k] = ang[j];
                ang[j] = ta;
                int ti = id[k];
                id[k] = id[j];
                id[j] = ti;
            }
    for (int k = 0; k < p; ++k) {
        double u[3] = {verts[3 * id[k]], verts[3 * id[k] + 1], verts[3 * id[k] + 2]};
        normalise3(u);
        for (int d = 0; d < 3; ++d)
            out[3 * k + d] = u[d];
    }
    return p;
}

/* The geodesic polygon through the unit corners u[p], each side split into
 * m pieces along its great circle (slerp), rotated by R and scaled to
 * radius rad; normals radial.  Returns the point count p m. */
static int geodesic_polygon(const double *u, int p, int m, const double R[9], double rad,
                            double *x, double *nrm)
{
    int n = 0;
    for (int k = 0; k < p; ++k) {
        const double *a = u + 3 * k, *b = u + 3 * ((k + 1) % p);
        double om = acos(fmin(1.0, dot3(a, b)));
        for (int j = 0; j < m; ++j) {
            double s = (double)j / m, q[3];
            double wa = sin((1 - s) * om) / sin(om), wb = sin(s * om) / sin(om);
            for (int d = 0; d < 3; ++d)
                q[d] = wa * a[d] + wb * b[d];
            normalise3(q);
            apply(R, q, nrm + 3 * n);
            for (int d = 0; d < 3; ++d)
                x[3 * n + d] = rad * nrm[3 * n + d];
            n++;
        }
    }
    return n;
}

static void test_sphere_polygons(void)
{
    const double ph = 0.5 * (1 + sqrt(5.0)), iph = 1 / ph;
    /* dodecahedron: (+-1, +-1, +-1), (0, +-1/phi, +-phi), (+-1/phi, +-phi, 0), (+-phi, 0, +-1/phi) */
    double dod[20 * 3];
    int nd = 0;
    for (int i = 0; i < 8; ++i) {
        dod[3 * nd] = (i & 1) ? 1 : -1;
        dod[3 * nd + 1] = (i & 2) ? 1 : -1;
        dod[3 * nd + 2] = (i & 4) ? 1 : -1;
        nd++;
    }
    for (int i = 0; i < 4; ++i) {
        double s1 = (i & 1) ? 1 : -1, s2 = (i & 2) ? 1 : -1;
        double v[3][3] = {{0, s1 * iph, s2 * ph}, {s1 * iph, s2 * ph, 0}, {s1 * ph, 0, s2 * iph}};
        for (int j = 0; j < 3; ++j, ++nd)
            for (int d = 0; d < 3; ++d)
                dod[3 * nd + d] = v[j][d];
    }
    double cube[8 * 3];
    for (int i = 0; i < 8; ++i) {
        cube[3 * i] = (i & 1) ? 1 : -1;
        cube[3 * i + 1] = (i & 2) ? 1 : -1;
        cube[3 * i + 2] = (i & 4) ? 1 : -1;
    }
    double ico[12 * 3];
    for (int i = 0; i < 4; ++i) {
        double s1 = (i & 1) ? 1 : -1, s2 = (i & 2) ? 1 : -1;
        double v[3][3] = {{0, s1, s2 * ph}, {s1, s2 * ph, 0}, {s2 * ph, 0, s1}};
        for (int j = 0; j < 3; ++j)
            for (int d = 0; d < 3; ++d)
                ico[3 * (3 * i + j) + d] = v[j][d];
    }
    /* face centres: dodecahedron face about a vertex (0, phi, 1) of its dual,
     * cube face about +z, icosahedron face about a dodecahedron vertex (1,1,1) */
    struct {
        const char *name;
        const double *verts;
        int nverts, p, nfaces;
        double c[3];
        double raw_p, raw_6; /* uncompensated mu_p and mu_6 (analytic, see below) */
    } solid[3] = {
        {"dodecahedron", dod, 20, 5, 12, {0, 0, 1}, 0.2, 1.0},
        {"cube", cube, 8, 4, 6, {0, 0, 1}, 0.25, 1.0},
        {"icosahedron", ico, 12, 3, 20, {1, 1, 1}, 0, 0},
    };
    solid[0].c[1] = ph;
    normalise3(solid[0].c);
    normalise3(solid[2].c);
    /* Uncompensated: each corner turns by (2 pi - A)/p with A = 4 pi / nfaces,
     * i.e. pi/3 for the dodecahedron (A = pi/3) and for the cube (A = 2 pi/3):
     * edge directions as in a regular hexagon, so mu_6 = 1 and
     * mu_p = |sum_{e<p} exp(i p e pi/3)| / p: dodecahedron |sum of 5 sixth
     * roots of unity| / 5 = 1/5; cube |1 + w^2 + w^4 + 1| / 4 = 1/4 with
     * w = e^{i 2 pi/3}.  The icosahedron face (A = pi/5, turn 3 pi/5 each)
     * is only checked to differ from 1. */
    double R[9];
    rotation(0.4, 2.1, -1.3, R);
    for (int s = 0; s < 3; ++s) {
        double u[5 * 3];
        face_about(solid[s].verts, solid[s].nverts, solid[s].c, solid[s].p, u);
        int p = solid[s].p;
        double area = 4 * M_PI / solid[s].nfaces;
        for (int m = 1; m <= 64; m *= 64) {
            double x[5 * 64 * 3], nrm[5 * 64 * 3], mu[PMAX + 1], raw[PMAX + 1];
            double rad = m == 1 ? 1.0 : 2.5; /* scale invariance: any radius */
            int n = geodesic_polygon(u, p, m, R, rad, x, nrm);
            ms_mink_info info, info_raw;
            ms_err e;
            CHECK_INT_EQ(ms_minkowski(n, x, nrm, PMAX, 0, mu, &info, &e), MS_OK);
            CHECK_INT_EQ(ms_minkowski(n, x, nrm, PMAX, MS_MINK_UNCOMPENSATED, raw, &info_raw, &e),
                         MS_OK);
            /* by symmetry exact up to rounding: 1e-12 (the sums run over up to
             * 320 accumulated angles) */
            CHECK_NEAR(mu[p], 1.0, 1e-12);
            /* Gauss-Bonnet: the raw turning is 2 pi - int K = 2 pi - A / rad^2 * rad^2 */
            CHECK_NEAR(info.turning, 2 * M_PI - area, 1e-11);
            /* p-fold symmetry about the centre: mu_q = 0 for p !| q */
            for (int q = 1; q <= PMAX; ++q)
                if (q % p)
                    CHECK_NEAR(mu[q], 0.0, 1e-12);
            if (solid[s].raw_p > 0) {
                CHECK_NEAR(raw[p], solid[s].raw_p, 1e-12);
                CHECK_NEAR(raw[6], solid[s].raw_6, 1e-12);
            }
            /* in general the raw angles advance by beta = (2 pi - A)/p per
             * side: mu_q = |sum_{e<p} exp(i q e beta)| / p */
            double beta = (2 * M_PI - area) / p;
            for (int q = 1; q <= PMAX; ++q) {
                double re = 0, im = 0;
                for (int k = 0; k < p; ++k) {
                    re += cos(q * k * beta);
                    im += sin(q * k * beta);
                }
                CHECK_NEAR(raw[q], hypot(re, im) / p, 1e-12);
            }
            CHECK_LE(raw[p], 0.9); /* the uncompensated measure misses the p-gon */
            ms_test_note("spherical %s face, %3d points, radius %.1f: mu_%d = 1 %+.1e, turning "
                         "%.12f = 2 pi - A %+.1e; uncompensated mu_%d = %.12f, mu_6 = %.12f",
                         solid[s].name, n, rad, p, mu[p] - 1, info.turning,
                         info.turning - (2 * M_PI - area), p, raw[p], raw[6]);
        }
    }
}

/* Regular geodesic p-gons that are no faces of a platonic solid: corners on
 * the circle of polar angle th0, joined by great-circle arcs.  mu_p = 1 for
 * every p and th0 (hexagon and heptagon of several sizes); the measures do
 * not change under rotations of the sphere (two rotations compared to
 * 1e-12), and they are robust: random displacements of the contour points
 * by up to eta times the point spacing turn each edge normal by ~eta, the
 * phases p theta_e by ~p eta, so mu_p changes by O((p eta)^2); bounded here
 * by p eta.  (Relative to the polygon's side the same displacement is 64 x
 * smaller: noise at the scale of the point spacing is what the 7-point
 * smoothing of the cell contours removes.) */
static void test_sphere_regular_any(void)
{
    double R1[9], R2[9];
    rotation(0.4, 2.1, -1.3, R1);
    rotation(-1.7, 0.3, 2.9, R2);
    const int ps[2] = {6, 7};
    const double th0s[3] = {0.2, 0.6, 1.2};
    double worst = 0, worst_rot = 0;
    for (int a = 0; a < 2; ++a)
        for (int b = 0; b < 3; ++b) {
            int p = ps[a], m = 16;
            double u[7 * 3];
            for (int k = 0; k < p; ++k) {
                double ang = 2 * M_PI * k / p;
                u[3 * k] = sin(th0s[b]) * cos(ang);
                u[3 * k + 1] = sin(th0s[b]) * sin(ang);
                u[3 * k + 2] = cos(th0s[b]);
            }
            double x1[7 * 16 * 3], n1[7 * 16 * 3], x2[7 * 16 * 3], n2[7 * 16 * 3];
            double mu1[PMAX + 1], mu2[PMAX + 1];
            int n = geodesic_polygon(u, p, m, R1, 1.0, x1, n1);
            geodesic_polygon(u, p, m, R2, 1.0, x2, n2);
            ms_err e;
            CHECK_INT_EQ(ms_minkowski(n, x1, n1, PMAX, 0, mu1, NULL, &e), MS_OK);
            CHECK_INT_EQ(ms_minkowski(n, x2, n2, PMAX, 0, mu2, NULL, &e), MS_OK);
            CHECK_NEAR(mu1[p], 1.0, 1e-12);
            worst = fmax(worst, fabs(mu1[p] - 1));
            for (int q = 1; q <= PMAX; ++q) {
                CHECK_NEAR(mu1[q], mu2[q], 1e-12);
                worst_rot = fmax(worst_rot, fabs(mu1[q] - mu2[q]));
            }
        }
    ms_test_note("regular geodesic hexagons and heptagons (polar radius 0.2, 0.6, 1.2): "
                 "max |mu_p - 1| %.1e; two rotations of the sphere differ by at most %.1e",
                 worst, worst_rot);
    /* robustness: hexagon of polar radius 0.6, 64 points per side */
    double u[6 * 3];
    for (int k = 0; k < 6; ++k) {
        u[3 * k] = sin(0.6) * cos(M_PI * k / 3);
        u[3 * k + 1] = sin(0.6) * sin(M_PI * k / 3);
        u[3 * k + 2] = cos(0.6);
    }
    static double x[6 * 64 * 3], nrm[6 * 64 * 3], y[6 * 64 * 3];
    double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    int n = geodesic_polygon(u, 6, 64, I, 1.0, x, nrm);
    double side = 0;
    for (int k = 0; k < n; ++k) {
        const double *pa = x + 3 * k, *pb = x + 3 * ((k + 1) % n);
        side += sqrt((pa[0] - pb[0]) * (pa[0] - pb[0]) + (pa[1] - pb[1]) * (pa[1] - pb[1]) +
                     (pa[2] - pb[2]) * (pa[2] - pb[2]));
    }
    side /= n; /* the point spacing */
    const double etas[2] = {1e-3, 1e-2};
    uint64_t st = 12345;
    for (int ie = 0; ie < 2; ++ie) {
        for (int k = 0; k < 3 * n; ++k) {
            st = st * 6364136223846793005ULL + 1442695040888963407ULL;
            double r = (double)(st >> 11) / 9007199254740992.0 - 0.5;
            y[k] = x[k] + 2 * etas[ie] * side * r;
        }
        for (int k = 0; k < n; ++k) { /* back onto the sphere */
            double *q = y + 3 * k, r = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
            for (int d = 0; d < 3; ++d)
                q[d] /= r;
        }
        double mu[PMAX + 1];
        ms_err e;
        CHECK_INT_EQ(ms_minkowski(n, y, y, PMAX, 0, mu, NULL, &e), MS_OK);
        ms_test_note("hexagon, points displaced by up to %.0e x their spacing: mu_6 = %.6f "
                     "(change %.1e)",
                     etas[ie], mu[6], 1 - mu[6]);
        CHECK_LE(fabs(1 - mu[6]), 6 * etas[ie]);
    }
}

/* ---- marching triangles on icospheres ------------------------------------------- */

typedef struct sphere {
    ms_mesh m;
    ms_geom g;
    double h;
} sphere;

static int sphere_make(sphere *s, int level)
{
    ms_err e;
    memset(s, 0, sizeof *s);
    if (ms_mesh_icosphere(&s->m, level, 1.0, &e) < 0 || ms_geom_init(&s->g, &s->m, &e) < 0)
        return -1;
    ms_topo t;
    if (ms_topo_build(&t, &s->m, &e) < 0)
        return -1;
    s->h = ms_mesh_mean_edge(&s->m, &t);
    ms_topo_free(&t);
    return 0;
}

static void sphere_free(sphere *s)
{
    ms_geom_free(&s->g);
    ms_mesh_free(&s->m);
}

/* f = z - z0: one loop of length 2 pi sqrt(1 - z0^2) up to O(h^2), every
 * point exactly at z = z0 (f is linear along the edges), f > 0 (the cap
 * z > z0) on the left, raw turning 2 pi z0 (Gauss-Bonnet: 2 pi - cap area
 * 2 pi (1 - z0)), mu_p small. */
static void test_latitude(void)
{
    const double z0 = 0.3, Lex = 2 * M_PI * sqrt(1 - z0 * z0);
    double prev_err = 0, prev_h = 0;
    for (int level = 2; level <= 6; ++level) {
        sphere s;
        CHECK_INT_EQ(sphere_make(&s, level), 0);
        double *f = malloc((size_t)s.m.nv * sizeof(double));
        for (int v = 0; v < s.m.nv; ++v)
            f[v] = s.m.x[3 * v + 2] - z0;
        ms_contour c;
        ms_err e;
        CHECK_INT_EQ(ms_contour_extract(s.m.nv, s.m.x, s.m.nf, s.m.f, s.g.normal, f, &c, &e), MS_OK);
        CHECK_INT_EQ(c.nchain, 1);
        CHECK_INT_EQ(c.nclosed, 1);
        CHECK_INT_EQ(c.nopen, 0);
        if (c.nchain == 1) {
            int n = c.ptr[1];
            double zerr = 0, L = ms_contour_length(&c, 0);
            for (int k = 0; k < n; ++k) {
                zerr = fmax(zerr, fabs(c.x[3 * k + 2] - z0));
                /* the point is where it says: on edge (a, b) at t */
                int a = c.edge[2 * k], b = c.edge[2 * k + 1];
                CHECK(a < b);
                double t = c.t[k];
                CHECK(t >= 0 && t <= 1);
                CHECK_NEAR(c.x[3 * k], (1 - t) * s.m.x[3 * a] + t * s.m.x[3 * b], 1e-15);
            }
            const double zax[3] = {0, 0, 1};
            CHECK(winding_along(c.x, n, zax) > 0); /* counter-clockwise about +z */
            CHECK_LE(zerr, 1e-15);
            double mu[PMAX + 1], mus[PMAX + 1], mx = 0, mxs = 0;
            ms_mink_info info;
            CHECK_INT_EQ(ms_minkowski_contour(&c, 0, PMAX, 0, mu, &info, &e), MS_OK);
            CHECK_INT_EQ(ms_contour_smooth(&c, MS_CONTOUR_SMOOTH_WINDOW, &e), MS_OK);
            CHECK_INT_EQ(ms_minkowski_contour(&c, 0, PMAX, 0, mus, NULL, &e), MS_OK);
            for (int p = 2; p <= PMAX; ++p) {
                mx = fmax(mx, mu[p]);
                mxs = fmax(mxs, mus[p]);
            }
            double err = fabs(L - Lex) / Lex;
            ms_test_note("icosphere level %d (h %.4f): %4d points, length rel. err %.2e, "
                         "turning %.5f (2 pi z0 = %.5f), max mu_2..8 %.2e raw / %.2e smoothed",
                         level, s.h, n, err, info.turning, 2 * M_PI * z0, mx, mxs);
            /* O(h^2): chords of length l lose l^2 / (24 r^2) of the circle's
             * length and lie inside the sphere by up to l^2 / 8; with l up to
             * ~1.2 h (icosphere edges vary), 0.25 h^2 bounds the sum */
            CHECK_LE(err, 0.25 * s.h * s.h);
            if (prev_err > 0)
                ms_test_note("  convergence order %.2f", log(prev_err / err) / log(prev_h / s.h));
            if (level >= 4) {
                /* discrete Gauss-Bonnet on the faceted sphere: observed 8e-4,
                 * 1.1e-4, 1.0e-4 at levels 4, 5, 6; 0.02 h leaves a margin of 2 */
                CHECK_NEAR(info.turning, 2 * M_PI * z0, 0.02 * s.h);
                CHECK_LE(mxs, 0.02);
            }
            prev_err = err;
            prev_h = s.h;
        }
        ms_contour_free(&c);
        free(f);
        sphere_free(&s);
    }
}

/* Two caps of angular radius 0.5 about d1 and d2 (90 degrees apart): two
 * loops, each counter-clockwise about its centre, of length ~2 pi sin 0.5. */
static void test_two_blobs(void)
{
    sphere s;
    CHECK_INT_EQ(sphere_make(&s, 5), 0);
    double d[2][3] = {{0.8, 0.1, 0.59}, {-0.3, 0.9, -0.4}};
    normalise3(d[0]);
    normalise3(d[1]);
    double *f = malloc((size_t)s.m.nv * sizeof(double));
    for (int v = 0; v < s.m.nv; ++v)
        f[v] = fmax(dot3(s.m.x + 3 * v, d[0]), dot3(s.m.x + 3 * v, d[1])) - cos(0.5);
    ms_contour c;
    ms_err e;
    CHECK_INT_EQ(ms_contour_extract(s.m.nv, s.m.x, s.m.nf, s.m.f, NULL, f, &c, &e), MS_OK);
    CHECK_INT_EQ(c.nchain, 2);
    CHECK_INT_EQ(c.nclosed, 2);
    int seen[2] = {0, 0};
    for (int k = 0; k < c.nchain; ++k) {
        const double *x = c.x + 3 * c.ptr[k];
        int n = c.ptr[k + 1] - c.ptr[k];
        double cen[3] = {0, 0, 0};
        for (int j = 0; j < n; ++j)
            for (int q = 0; q < 3; ++q)
                cen[q] += x[3 * j + q];
        int which = dot3(cen, d[0]) > dot3(cen, d[1]) ? 0 : 1;
        seen[which]++;
        CHECK(winding_along(x, n, d[which]) > 0);
        double L = ms_contour_length(&c, k), Lex = 2 * M_PI * sin(0.5);
        /* h = 0.036 at level 5: h^2 ~ 1.3e-3, plus the non-linear max() */
        CHECK_LE(fabs(L - Lex) / Lex, 0.005);
        double mu[PMAX + 1];
        CHECK_INT_EQ(ms_contour_smooth(&c, 7, &e), MS_OK);
        CHECK_INT_EQ(ms_minkowski_contour(&c, k, PMAX, 0, mu, NULL, &e), MS_OK);
        double mx = 0;
        for (int p = 2; p <= PMAX; ++p)
            mx = fmax(mx, mu[p]);
        ms_test_note("blob %d: %d points, length %.5f vs %.5f, max mu_2..8 %.2e", which, n, L,
                     Lex, mx);
        CHECK_LE(mx, 0.05);
    }
    CHECK_INT_EQ(seen[0], 1);
    CHECK_INT_EQ(seen[1], 1);
    ms_contour_free(&c);
    free(f);
    sphere_free(&s);
}

/* Vertices with f == 0 exactly (treated as f > 0). */
static void test_zero_vertices(void)
{
    sphere s;
    CHECK_INT_EQ(sphere_make(&s, 4), 0);
    const int nv = s.m.nv;
    double *f = malloc((size_t)nv * sizeof(double));
    ms_contour c;
    ms_err e;
    /* f = z: the icosphere has vertices on the equator (mirror symmetry) */
    int nzero = 0;
    for (int v = 0; v < nv; ++v) {
        f[v] = s.m.x[3 * v + 2];
        nzero += f[v] == 0.0;
    }
    CHECK(nzero > 0);
    CHECK_INT_EQ(ms_contour_extract(nv, s.m.x, s.m.nf, s.m.f, s.g.normal, f, &c, &e), MS_OK);
    CHECK_INT_EQ(c.nchain, 1);
    if (c.nchain == 1) {
        double L = ms_contour_length(&c, 0);
        ms_test_note("f = z with %d vertices at 0: %d points, length %.6f vs 2 pi (rel %.2e)",
                     nzero, c.ptr[1], L, L / (2 * M_PI) - 1);
        CHECK_LE(fabs(L / (2 * M_PI) - 1), s.h * s.h);
        for (int k = 0; k < c.ptr[1]; ++k)
            CHECK_NEAR(c.x[3 * k + 2], 0.0, 1e-16);
        /* no duplicate consecutive points */
        for (int k = 0; k < c.ptr[1]; ++k) {
            const double *a = c.x + 3 * k, *b = c.x + 3 * ((k + 1) % c.ptr[1]);
            CHECK(a[0] != b[0] || a[1] != b[1] || a[2] != b[2]);
        }
        /* the equator encloses half the curvature: no compensation exists */
        double mu[PMAX + 1];
        CHECK_INT_EQ(ms_minkowski_contour(&c, 0, PMAX, 0, mu, NULL, &e), MS_ERR_NUMERIC);
        ms_test_note("equator: %s", e.msg);
        CHECK(isnan(mu[2]));
    }
    ms_contour_free(&c);
    /* f = z - z_v for a vertex v near z = 0.5: the loop passes through v */
    int vz = 0;
    for (int v = 0; v < nv; ++v)
        if (fabs(s.m.x[3 * v + 2] - 0.5) < fabs(s.m.x[3 * vz + 2] - 0.5))
            vz = v;
    double z0 = s.m.x[3 * vz + 2];
    nzero = 0;
    for (int v = 0; v < nv; ++v) {
        f[v] = s.m.x[3 * v + 2] - z0;
        nzero += f[v] == 0.0;
    }
    CHECK_INT_EQ(ms_contour_extract(nv, s.m.x, s.m.nf, s.m.f, s.g.normal, f, &c, &e), MS_OK);
    CHECK_INT_EQ(c.nchain, 1);
    if (c.nchain == 1) {
        int through = 0;
        for (int k = 0; k < c.ptr[1]; ++k)
            through += (c.edge[2 * k] == vz && c.t[k] == 0) || (c.edge[2 * k + 1] == vz && c.t[k] == 1);
        CHECK_INT_EQ(through, 1);
        double L = ms_contour_length(&c, 0), Lex = 2 * M_PI * sqrt(1 - z0 * z0), mu[PMAX + 1];
        CHECK_LE(fabs(L / Lex - 1), s.h * s.h);
        CHECK_INT_EQ(ms_minkowski_contour(&c, 0, PMAX, 0, mu, NULL, &e), MS_OK);
        ms_test_note("f = z - %.4f (%d vertices at 0): %d points, length rel. err %.2e, mu_2 %.2e",
                     z0, nzero, c.ptr[1], L / Lex - 1, mu[2]);
    }
    ms_contour_free(&c);
    /* an isolated vertex at 0 among negative ones: a loop of zero length,
     * dropped; constant fields: empty */
    for (int v = 0; v < nv; ++v)
        f[v] = -1.0;
    f[17] = 0.0;
    CHECK_INT_EQ(ms_contour_extract(nv, s.m.x, s.m.nf, s.m.f, s.g.normal, f, &c, &e), MS_OK);
    CHECK_INT_EQ(c.nchain, 0);
    CHECK_INT_EQ(c.ndropped, 1);
    ms_contour_free(&c);
    for (int v = 0; v < nv; ++v)
        f[v] = 0.0;
    CHECK_INT_EQ(ms_contour_extract(nv, s.m.x, s.m.nf, s.m.f, NULL, f, &c, &e), MS_OK);
    CHECK_INT_EQ(c.nchain, 0);
    CHECK_INT_EQ(c.ndropped, 0);
    ms_contour_free(&c);
    free(f);
    sphere_free(&s);
}

/* A cap-shaped support {triangles with centroid z > 0.2}: f = x leaves it
 * (an open chain ending on border edges, MS_WARN_CONTOUR_OPEN); f = z - 0.6
 * stays inside and gives the loop of the whole mesh. */
static void test_subset_and_open(void)
{
    sphere s;
    CHECK_INT_EQ(sphere_make(&s, 4), 0);
    const int nv = s.m.nv, nf = s.m.nf;
    int *tid = malloc((size_t)nf * sizeof(int)), *ltri = malloc((size_t)nf * 3 * sizeof(int));
    int *loc = malloc((size_t)nv * sizeof(int)), *vid = malloc((size_t)nv * sizeof(int));
    double *fl = malloc((size_t)nv * sizeof(double)), *f = malloc((size_t)nv * sizeof(double));
    int nsub = 0, nloc = 0;
    for (int v = 0; v < nv; ++v)
        loc[v] = -1;
    for (int t = 0; t < nf; ++t) {
        const int *q = s.m.f + 3 * t;
        double zc = (s.m.x[3 * q[0] + 2] + s.m.x[3 * q[1] + 2] + s.m.x[3 * q[2] + 2]) / 3;
        if (zc <= 0.2)
            continue;
        for (int a = 0; a < 3; ++a) {
            if (loc[q[a]] < 0) {
                vid[nloc] = q[a];
                loc[q[a]] = nloc++;
            }
            ltri[3 * nsub + a] = loc[q[a]];
        }
        tid[nsub++] = t;
    }
    ms_contour c;
    ms_err e;
    for (int k = 0; k < nloc; ++k)
        fl[k] = s.m.x[3 * vid[k]];
    int rc = ms_contour_extract_subset(nv, s.m.x, nf, s.m.f, s.g.normal, nsub, tid, ltri, nloc,
                                       fl, &c, &e);
    CHECK_INT_EQ(rc, MS_WARN_CONTOUR_OPEN);
    CHECK_INT_EQ(e.code, MS_WARN_CONTOUR_OPEN);
    ms_test_note("open support: rc %d, \"%s\"", rc, e.msg);
    CHECK_INT_EQ(c.nchain, 1);
    CHECK_INT_EQ(c.nopen, 1);
    CHECK_INT_EQ(c.nclosed, 0);
    if (c.nchain == 1) {
        CHECK_INT_EQ(c.closed[0], 0);
        /* both ends lie on border edges: edges of only one subset triangle */
        int n = c.ptr[1];
        for (int end = 0; end < 2; ++end) {
            int k = end ? n - 1 : 0, a = c.edge[2 * k], b = c.edge[2 * k + 1], cnt = 0;
            for (int j = 0; j < nsub; ++j) {
                const int *q = s.m.f + 3 * tid[j];
                int ha = q[0] == a || q[1] == a || q[2] == a, hb = q[0] == b || q[1] == b || q[2] == b;
                cnt += ha && hb;
            }
            CHECK_INT_EQ(cnt, 1);
        }
        /* f > 0 (x > 0) on the left seen from outside (n ~ +z on the cap):
         * the left of the travel direction d is n x d = +x for d = -y */
        const double *p0 = c.x, *p1 = c.x + 3 * (n - 1);
        CHECK(p1[1] - p0[1] < 0);
        double mu[PMAX + 1];
        CHECK_INT_EQ(ms_minkowski_contour(&c, 0, PMAX, 0, mu, NULL, &e), MS_ERR_ARG);
        /* smoothing keeps the end points of open chains */
        double e0[3] = {p0[0], p0[1], p0[2]}, e1[3] = {p1[0], p1[1], p1[2]};
        CHECK_INT_EQ(ms_contour_smooth(&c, 7, &e), MS_OK);
        CHECK_NEAR(c.x[0], e0[0], 0);
        CHECK_NEAR(c.x[1], e0[1], 0);
        CHECK_NEAR(c.x[3 * (n - 1) + 2], e1[2], 0);
    }
    ms_contour_free(&c);
    /* ms_cell_minkowski on the same support as a hand-built cell: no closed loop */
    ms_finemesh fm;
    memset(&fm, 0, sizeof fm);
    fm.mesh = s.m;
    fm.geom = s.g;
    ms_cell cl;
    memset(&cl, 0, sizeof cl);
    cl.n = nloc;
    cl.vid = vid;
    cl.nt = nsub;
    cl.tri = tid;
    cl.ltri = ltri;
    cl.phi = fl;
    double mu[PMAX + 1];
    int nloops = -1;
    CHECK_INT_EQ(ms_cell_minkowski(&fm, &cl, PMAX, mu, &nloops, &e), MS_WARN_CONTOUR_EMPTY);
    CHECK_INT_EQ(nloops, 0);
    CHECK(isnan(mu[5]));
    /* a closed loop inside the support: the same as on the whole mesh */
    for (int k = 0; k < nloc; ++k)
        fl[k] = s.m.x[3 * vid[k] + 2] - 0.6;
    for (int v = 0; v < nv; ++v)
        f[v] = s.m.x[3 * v + 2] - 0.6;
    ms_contour cs, cw;
    CHECK_INT_EQ(ms_contour_extract_subset(nv, s.m.x, nf, s.m.f, s.g.normal, nsub, tid, ltri, nloc,
                                           fl, &cs, &e),
                 MS_OK);
    CHECK_INT_EQ(ms_contour_extract(nv, s.m.x, nf, s.m.f, s.g.normal, f, &cw, &e), MS_OK);
    CHECK_INT_EQ(cs.nchain, 1);
    CHECK_INT_EQ(cw.nchain, 1);
    if (cs.nchain == 1 && cw.nchain == 1) {
        CHECK_INT_EQ(cs.ptr[1], cw.ptr[1]);
        /* the same points (bit-identical), maybe from another start */
        CHECK_NEAR(ms_contour_length(&cs, 0), ms_contour_length(&cw, 0), 1e-13);
        double mua[PMAX + 1], mub[PMAX + 1];
        CHECK_INT_EQ(ms_minkowski_contour(&cs, 0, PMAX, 0, mua, NULL, &e), MS_OK);
        CHECK_INT_EQ(ms_minkowski_contour(&cw, 0, PMAX, 0, mub, NULL, &e), MS_OK);
        for (int p = 2; p <= PMAX; ++p)
            CHECK_NEAR(mua[p], mub[p], 1e-12);
        CHECK_INT_EQ(ms_cell_minkowski(&fm, &cl, PMAX, mu, &nloops, &e), MS_OK);
        CHECK_INT_EQ(nloops, 1);
    }
    ms_contour_free(&cs);
    ms_contour_free(&cw);
    free(tid);
    free(ltri);
    free(loc);
    free(vid);
    free(fl);
    free(f);
    sphere_free(&s);
}

/* Smoothing a regular n-gon of radius r with the 7-point mean gives the
 * regular n-gon of radius r (1/7) sum_{j=-3}^{3} cos(2 pi j / n). */
static void test_smoothing(void)
{
    enum { N = 40 };
    ms_contour c = {0};
    c.nchain = c.nclosed = 1;
    c.ptr = malloc(2 * sizeof(int));
    c.closed = malloc(sizeof(int));
    c.x = malloc(N * 3 * sizeof(double));
    c.normal = malloc(N * 3 * sizeof(double));
    c.edge = calloc(N * 2, sizeof(int));
    c.t = calloc(N, sizeof(double));
    c.ptr[0] = 0;
    c.ptr[1] = N;
    c.closed[0] = 1;
    for (int k = 0; k < N; ++k) {
        double a = 2 * M_PI * k / N;
        c.x[3 * k] = 1.5 * cos(a);
        c.x[3 * k + 1] = 1.5 * sin(a);
        c.x[3 * k + 2] = 0.25;
        c.normal[3 * k] = c.normal[3 * k + 1] = 0;
        c.normal[3 * k + 2] = 1;
    }
    double fac = 0;
    for (int j = -3; j <= 3; ++j)
        fac += cos(2 * M_PI * j / N) / 7;
    ms_err e;
    CHECK_INT_EQ(ms_contour_smooth(&c, 7, &e), MS_OK);
    double worst = 0;
    for (int k = 0; k < N; ++k) {
        double a = 2 * M_PI * k / N;
        worst = fmax(worst, fabs(c.x[3 * k] - 1.5 * fac * cos(a)));
        worst = fmax(worst, fabs(c.x[3 * k + 1] - 1.5 * fac * sin(a)));
        CHECK_NEAR(c.x[3 * k + 2], 0.25, 1e-15);
        CHECK_NEAR(c.normal[3 * k + 2], 1.0, 1e-15);
    }
    CHECK_LE(worst, 1e-14);
    CHECK_INT_EQ(ms_contour_smooth(&c, 6, &e), MS_ERR_ARG);
    ms_contour_free(&c);
    CHECK(c.x == NULL);
    ms_contour_free(&c); /* twice: fine */
    ms_contour_free(NULL);
}

/* ---- a real cell ------------------------------------------------------------------ */

/* phi = tanh(d / (sqrt 2 eps)) with d = r_in - max_k (g . e_k) in the
 * gnomonic coordinates g of the tangent plane at the centre c (great circles
 * are straight lines there, and the rotation about c is a rotation of the
 * plane), e_k the unit normals of a regular p-gon: {d = 0} is a regular
 * geodesic p-gon. */
static void polygon_field(const ms_finemesh *fm, const double c[3], int p, double r_in, double eps,
                          double *phi)
{
    double e1[3] = {1, 0, 0}, e2[3];
    double t = dot3(e1, c);
    for (int d = 0; d < 3; ++d)
        e1[d] -= t * c[d];
    normalise3(e1);
    cross3(c, e1, e2);
    for (int v = 0; v < fm->mesh.nv; ++v) {
        const double *x = fm->mesh.x + 3 * v;
        double z = dot3(x, c);
        if (z <= 0.05) {
            phi[v] = -1;
            continue;
        }
        double gx = dot3(x, e1) / z, gy = dot3(x, e2) / z, mx = -1e300;
        for (int k = 0; k < p; ++k) {
            double a = 0.3 + 2 * M_PI * k / p;
            mx = fmax(mx, gx * cos(a) + gy * sin(a));
        }
        phi[v] = tanh((r_in - mx) / (sqrt(2.0) * eps));
    }
}

/* The paper's pipeline on cells made by ms_cells_add.  The zero level set
 * of the tanh profile is the exact geodesic polygon; what mu_p loses comes
 * from the corners, cut by the P1 interpolation over ~h and rounded by the
 * 7-point mean over ~6 point spacings: a deficit 1 - mu_p proportional to
 * the rounded fraction of the perimeter, O(h).  Checked on fine meshes
 * 3+2, 3+3, 3+4 (h = 0.038, 0.019, 0.0094): one loop, the deficit shrinking
 * by at least 0.7 per halving of h (0.5 expected), below 0.25 at h = 0.019
 * and 0.1 at h = 0.0094; the other mu_q below 0.05 (0.1 at h = 0.038).
 * They do not vanish as h -> 0: the fine mesh lies in the flat macro
 * triangles (finemesh.h), so the surface is a polyhedron of 1280 facets and
 * its curvature (and the turning of the contour) sits on the macro edges. */
static void test_cell_pipeline(void)
{
    const int shapes[2] = {6, 5};
    double prev_def[2] = {0, 0};
    for (int levels = 2; levels <= 4; ++levels) {
        ms_mesh macro;
        ms_finemesh fm;
        ms_err e;
        CHECK_INT_EQ(ms_mesh_icosphere(&macro, 3, 1.0, &e), MS_OK);
        CHECK_INT_EQ(ms_finemesh_build(&fm, &macro, levels, &e), MS_OK);
        ms_mesh_free(&macro);
        ms_cell_params par;
        ms_cell_params_default(&par);
        par.eps = 0.04; /* 4.16 eps / h >= 4.4 points across the interface */
        ms_cells cells;
        CHECK_INT_EQ(ms_cells_init(&cells, &fm, &par, &e), MS_OK);
        double *phi = malloc((size_t)fm.mesh.nv * sizeof(double));
        double c[3] = {0.3, -0.5, 0.8};
        normalise3(c);
        for (int s = 0; s < 2; ++s) {
            int p = shapes[s];
            polygon_field(&fm, c, p, tan(0.3), par.eps, phi);
            CHECK_INT_EQ(ms_cells_add(&cells, phi, &e), MS_OK);
            const ms_cell *cl = &cells.cell[cells.n - 1];
            double mu[PMAX + 1], raw[PMAX + 1];
            int nloops = -1;
            CHECK_INT_EQ(ms_cell_minkowski(&fm, cl, PMAX, mu, &nloops, &e), MS_OK);
            CHECK_INT_EQ(nloops, 1);
            /* the same contour unsmoothed */
            ms_contour ct;
            CHECK_INT_EQ(ms_contour_extract_subset(fm.mesh.nv, fm.mesh.x, fm.mesh.nf, fm.mesh.f,
                                                   fm.geom.normal, cl->nt, cl->tri, cl->ltri,
                                                   cl->n, cl->phi, &ct, &e),
                         MS_OK);
            CHECK_INT_EQ(ct.nchain, 1);
            CHECK_INT_EQ(ms_minkowski_contour(&ct, 0, PMAX, 0, raw, NULL, &e), MS_OK);
            double other = 0;
            for (int q = 2; q <= PMAX; ++q)
                if (q != p)
                    other = fmax(other, mu[q]);
            ms_test_note("cell: geodesic %d-gon profile (fine h %.4f, support %d vertices, %d "
                         "contour points): mu_2..8 = %.3f %.3f %.3f %.3f %.3f %.3f %.3f; "
                         "unsmoothed mu_%d = %.3f",
                         p, fm.h, cl->n, ct.ptr[1], mu[2], mu[3], mu[4], mu[5], mu[6], mu[7],
                         mu[8], p, raw[p]);
            ms_contour_free(&ct);
            double def = 1 - mu[p];
            CHECK_LE(other, levels == 2 ? 0.1 : 0.05);
            if (prev_def[s] > 0)
                CHECK_LE(def, 0.7 * prev_def[s]);
            if (levels == 3)
                CHECK_LE(def, 0.25);
            if (levels == 4)
                CHECK_LE(def, 0.1);
            prev_def[s] = def;
        }
        free(phi);
        ms_cells_free(&cells);
        ms_finemesh_free(&fm);
    }
}

/* ---- bad input -------------------------------------------------------------------- */

static void test_bad_input(void)
{
    ms_err e;
    ms_contour c;
    double x[4 * 3] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
    int tri[6] = {0, 1, 2, 0, 2, 3}, flipped[6] = {0, 1, 2, 0, 3, 2}, bad[6] = {0, 1, 2, 0, 2, 4};
    double f[4] = {-0.5, 0.5, 0.5, -0.5}, fnan[4] = {-0.5, NAN, 0.5, -0.5};
    CHECK_INT_EQ(ms_contour_extract(4, NULL, 2, tri, NULL, f, &c, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_contour_extract(4, x, 2, tri, NULL, NULL, &c, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_contour_extract(4, x, 2, tri, NULL, f, NULL, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_contour_extract(0, x, 2, tri, NULL, f, &c, &e), MS_ERR_ARG);
    ms_test_note("nv = 0: %s", e.msg);
    CHECK_INT_EQ(ms_contour_extract(4, x, 2, bad, NULL, f, &c, &e), MS_ERR_ARG);
    ms_test_note("bad index: %s", e.msg);
    CHECK_INT_EQ(ms_contour_extract(4, x, 2, tri, NULL, fnan, &c, &e), MS_ERR_NUMERIC);
    ms_test_note("NaN field: %s", e.msg);
    CHECK_INT_EQ(c.nchain, 0);
    CHECK(c.x == NULL);
    /* the open unit square, consistently oriented: an open chain */
    CHECK_INT_EQ(ms_contour_extract(4, x, 2, tri, NULL, f, &c, &e), MS_WARN_CONTOUR_OPEN);
    CHECK_INT_EQ(c.nopen, 1);
    if (c.nchain == 1) {
        CHECK_INT_EQ(c.ptr[1], 3); /* (0.5, 0), the diagonal's midpoint, (0.5, 1) */
        /* seen from +z with f > 0 (x > 0.5) on its left it runs towards -y */
        CHECK_NEAR(c.x[1], 1.0, 0);
        CHECK_NEAR(c.x[7], 0.0, 0);
    }
    ms_contour_free(&c);
    CHECK_INT_EQ(ms_contour_extract(4, x, 2, flipped, NULL, f, &c, &e), MS_ERR_MESH);
    ms_test_note("inconsistent orientation: %s", e.msg);
    int tid[1] = {5}, lt[3] = {0, 1, 2};
    CHECK_INT_EQ(ms_contour_extract_subset(4, x, 2, tri, NULL, 1, tid, lt, 4, f, &c, &e),
                 MS_ERR_ARG);
    tid[0] = 0;
    CHECK_INT_EQ(ms_contour_extract_subset(4, x, 2, tri, NULL, 1, tid, lt, 2, f, &c, &e),
                 MS_ERR_ARG);
    CHECK_INT_EQ(ms_contour_extract_subset(4, x, 2, tri, NULL, 1, NULL, lt, 4, f, &c, &e),
                 MS_ERR_ARG);
    CHECK_INT_EQ(ms_contour_extract_subset(4, x, 2, tri, NULL, 0, NULL, NULL, 0, NULL, &c, &e),
                 MS_OK);
    CHECK_INT_EQ(c.nchain, 0);
    ms_contour_free(&c);

    double mu[PMAX + 1];
    CHECK_INT_EQ(ms_minkowski(4, NULL, NULL, PMAX, 0, mu, NULL, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_minkowski(4, x, NULL, PMAX, 0, NULL, NULL, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_minkowski(4, x, NULL, 0, 0, mu, NULL, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_minkowski(2, x, NULL, PMAX, 0, mu, NULL, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_minkowski(4, x, NULL, PMAX, 8u, mu, NULL, &e), MS_ERR_ARG);
    double xn[12] = {0, 0, 0, 1, NAN, 0, 1, 1, 0, 0, 1, 0};
    CHECK_INT_EQ(ms_minkowski(4, xn, NULL, PMAX, 0, mu, NULL, &e), MS_ERR_NUMERIC);
    ms_test_note("NaN point: %s", e.msg);
    CHECK(isnan(mu[3]));
    double xd[12] = {1, 1, 0, 1, 1, 0, 2, 2, 0, 1, 1, 0}; /* two distinct points */
    CHECK_INT_EQ(ms_minkowski(4, xd, NULL, PMAX, 0, mu, NULL, &e), MS_ERR_ARG);
    ms_test_note("degenerate polygon: %s", e.msg);
    double xl[9] = {0, 0, 0, 1, 0, 0, 2, 0, 0}; /* collinear: no Newell normal */
    CHECK_INT_EQ(ms_minkowski(3, xl, NULL, PMAX, 0, mu, NULL, &e), MS_ERR_ARG);
    /* a repeated point is merged: the square with a doubled corner */
    double x5[15] = {0, 0, 0, 1, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
    ms_mink_info info;
    CHECK_INT_EQ(ms_minkowski(5, x5, NULL, PMAX, 0, mu, &info, &e), MS_OK);
    CHECK_INT_EQ(info.nedge, 4);
    CHECK_NEAR(mu[4], 1.0, 1e-15);
    CHECK_INT_EQ(ms_cell_minkowski(NULL, NULL, PMAX, mu, NULL, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_contour_smooth(NULL, 7, &e), MS_ERR_ARG);
}

int main(void)
{
    RUN(test_planar_regular);
    RUN(test_planar_reduces_exactly);
    RUN(test_circle);
    RUN(test_ellipse);
    RUN(test_sphere_polygons);
    RUN(test_sphere_regular_any);
    RUN(test_latitude);
    RUN(test_two_blobs);
    RUN(test_zero_vertices);
    RUN(test_subset_and_open);
    RUN(test_smoothing);
    RUN(test_cell_pipeline);
    RUN(test_bad_input);
    return ms_test_summary();
}
