/*
 * Geometry of icospheres: area and volume converge to 4 pi r^2 and
 * 4/3 pi r^3 at second order, Gauss-Bonnet holds exactly, H -> -2/r,
 * the vertex sums are those of a serial loop over the faces bitwise on any
 * number of threads, and the mesh validator accepts closed meshes and names
 * the problem of broken ones.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "geometry.h"
#include "harness.h"
#include "mesh.h"

static void test_icosphere_counts(void)
{
    for (int L = 0; L <= 5; ++L) {
        ms_mesh m;
        ms_err e;
        CHECK_INT_EQ(ms_mesh_icosphere(&m, L, 1.0, &e), MS_OK);
        CHECK_INT_EQ(m.nv, 10 * (1 << (2 * L)) + 2);
        CHECK_INT_EQ(m.nf, 20 * (1 << (2 * L)));
        CHECK_INT_EQ(ms_mesh_validate(&m, &e), MS_OK);
        ms_mesh_free(&m);
    }
    ms_mesh m;
    ms_err e;
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 8, 1.0, &e), MS_ERR_ARG);
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 2, -1.0, &e), MS_ERR_ARG);
}

static void test_convergence(void)
{
    const double R = 1.3;
    double ea_prev = 0, ev_prev = 0, eh_prev = 0;
    for (int L = 1; L <= 6; ++L) {
        ms_mesh m;
        ms_geom g;
        ms_err e;
        CHECK_INT_EQ(ms_mesh_icosphere(&m, L, R, &e), MS_OK);
        CHECK_INT_EQ(ms_geom_init(&g, &m, &e), MS_OK);
        double ea = fabs(g.area - 4 * M_PI * R * R) / (4 * M_PI * R * R);
        double ev = fabs(g.volume - 4.0 / 3 * M_PI * R * R * R) / (4.0 / 3 * M_PI * R * R * R);
        double gb = 0, eh = 0, emax = 0, hmean = 0, F = ms_geom_bending_energy(&g, NULL);
        for (int i = 0; i < m.nv; ++i) {
            gb += g.mass[i] * g.K[i];
            eh += g.mass[i] * (g.H[i] * R + 2) * (g.H[i] * R + 2);
            hmean += g.mass[i] * g.H[i] * R;
            if (fabs(g.H[i] * R + 2) > emax)
                emax = fabs(g.H[i] * R + 2);
        }
        eh = sqrt(eh / g.area);
        hmean /= g.area;
        /* The pointwise error stays ~0.29 at the 12 valence-5 vertices (the
         * barycentric cotangent Laplacian is not pointwise consistent there);
         * its L2 norm converges at first order, the mean at second. */
        ms_test_note("L=%d nv=%6d  area err %.3e  vol err %.3e  L2|HR+2| %.3e (max %.3f)  "
                     "<HR>+2 %.3e  F/8pi %.8f  sum K dA - 4pi %.2e",
                     L, m.nv, ea, ev, eh, emax, hmean + 2, F / (8 * M_PI), gb - 4 * M_PI);
        CHECK_NEAR(gb, 4 * M_PI, 1e-10);
        if (L >= 3) {
            /* second order: error ratio ~4 per level (h halves) */
            CHECK(ea_prev / ea > 3.5 && ea_prev / ea < 4.5);
            CHECK(ev_prev / ev > 3.5 && ev_prev / ev < 4.5);
            CHECK(eh_prev / eh > 1.8);
        }
        ea_prev = ea;
        ev_prev = ev;
        eh_prev = eh;
        if (L == 6) {
            CHECK_LE(eh, 0.02);
            CHECK_NEAR(hmean, -2.0, 1e-3);
            CHECK_NEAR(F / (8 * M_PI), 1.0, 1e-3);
        }
        ms_geom_free(&g);
        ms_mesh_free(&m);
    }
}

static void test_validator(void)
{
    ms_mesh m;
    ms_err e;
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 1, 1.0, &e), MS_OK);
    /* flip one face: inconsistent orientation */
    int tmp = m.f[1];
    m.f[1] = m.f[2];
    m.f[2] = tmp;
    CHECK_INT_EQ(ms_mesh_validate(&m, &e), MS_ERR_MESH);
    ms_test_note("flipped face: %s", e.msg);
    CHECK(strstr(e.msg, "orientation") != NULL);
    m.f[2] = m.f[1];
    m.f[1] = tmp;
    /* drop the last face: open mesh */
    m.nf--;
    CHECK_INT_EQ(ms_mesh_validate(&m, &e), MS_ERR_MESH);
    ms_test_note("open mesh: %s", e.msg);
    CHECK(strstr(e.msg, "open") != NULL);
    m.nf++;
    /* all faces reversed: closed but inward */
    for (int f = 0; f < m.nf; ++f) {
        tmp = m.f[3 * f + 1];
        m.f[3 * f + 1] = m.f[3 * f + 2];
        m.f[3 * f + 2] = tmp;
    }
    CHECK_INT_EQ(ms_mesh_validate(&m, &e), MS_ERR_MESH);
    ms_test_note("inward: %s", e.msg);
    CHECK(strstr(e.msg, "inward") != NULL);
    /* index out of range */
    m.f[5] = m.nv + 3;
    CHECK_INT_EQ(ms_mesh_validate(&m, &e), MS_ERR_MESH);
    ms_test_note("bad index: %s", e.msg);
    ms_mesh_free(&m);

    /* two tetrahedra sharing one vertex: a bow-tie (non-manifold vertex) */
    ms_mesh b;
    CHECK_INT_EQ(ms_mesh_alloc(&b, 7, 8), MS_OK);
    const double X[7][3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1},
                            {-1, 0, 0}, {0, -1, 0}, {0, 0, -1}};
    const int F[8][3] = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3},
                         {0, 4, 5}, {0, 6, 4}, {0, 5, 6}, {4, 6, 5}};
    memcpy(b.x, X, sizeof X);
    memcpy(b.f, F, sizeof F);
    int rc = ms_mesh_validate(&b, &e);
    ms_test_note("bow tie: %s", e.msg);
    CHECK_INT_EQ(rc, MS_ERR_MESH);
    CHECK(strstr(e.msg, "non-manifold vertex") != NULL);
    /* one tetrahedron alone is fine */
    b.nv = 4;
    b.nf = 4;
    CHECK_INT_EQ(ms_mesh_validate(&b, &e), MS_OK);
    ms_mesh_free(&b);
}

/* The vertex sums of ms_geom_refresh against the plain scatter over the
 * faces in face order, written out here: bitwise equal, on one and on two
 * threads, on a perturbed level-6 sphere (40962 vertices, above the
 * threshold of its parallel loops).  A per-vertex gather in parallel,
 * tried in session 9, passed this but was slower on one thread and no
 * faster on two (docs/performance.md). */
static void test_vertex_sums_serial_order(void)
{
    ms_mesh m;
    ms_err e;
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 6, 1.0, &e), MS_OK);
    for (int i = 0; i < m.nv; ++i) { /* a bumpy shape: every sum different */
        double *x = m.x + 3 * i, r = 1 + 0.1 * sin(3 * x[0] + 1) * cos(2 * x[1]) + 0.05 * x[2];
        for (int d = 0; d < 3; ++d)
            x[d] *= r;
    }
    const int nv = m.nv, nf = m.nf;
    double *mass = calloc((size_t)nv, sizeof(double)), *om = calloc(3 * (size_t)nv, sizeof(double));
    double *K = malloc((size_t)nv * sizeof(double)), *cv = calloc(3 * (size_t)nv, sizeof(double));
    CHECK(mass && om && K && cv);
    ms_geom g;
    CHECK_INT_EQ(ms_geom_init(&g, &m, &e), MS_OK);
    for (int i = 0; i < nv; ++i)
        K[i] = 2.0 * M_PI;
    for (int t = 0; t < nf; ++t) {
        const int *q = m.f + 3 * t;
        double a = g.face_area[t];
        for (int k = 0; k < 3; ++k) {
            const double *x0 = m.x + 3 * q[k], *x1 = m.x + 3 * q[(k + 1) % 3],
                         *x2 = m.x + 3 * q[(k + 2) % 3];
            double u[3] = {x1[0] - x0[0], x1[1] - x0[1], x1[2] - x0[2]};
            double w[3] = {x2[0] - x0[0], x2[1] - x0[1], x2[2] - x0[2]};
            /* the corner angle as geometry.c takes it: |u x w| = 2 |T| */
            K[q[k]] -= atan2(2 * a, u[0] * w[0] + u[1] * w[1] + u[2] * w[2]);
            mass[q[k]] += a / 3.0;
            for (int d = 0; d < 3; ++d)
                om[3 * q[k] + d] += a * g.face_normal[3 * t + d];
        }
        for (int k = 0; k < 3; ++k) {
            int j = q[(k + 1) % 3], l = q[(k + 2) % 3];
            double wk = 0.5 * g.cot[3 * t + k];
            for (int d = 0; d < 3; ++d) {
                double dx = m.x[3 * j + d] - m.x[3 * l + d];
                cv[3 * j + d] -= wk * dx;
                cv[3 * l + d] += wk * dx;
            }
        }
    }
    int threads[2] = {1, 2}, diff[2] = {0, 0};
    for (int r = 0; r < 2; ++r) {
#ifdef _OPENMP
        int old = omp_get_max_threads();
        omp_set_num_threads(threads[r]);
#endif
        CHECK_INT_EQ(ms_geom_refresh(&g, &m, &e), MS_OK);
#ifdef _OPENMP
        omp_set_num_threads(old);
#endif
        for (int i = 0; i < nv; ++i) {
            double s = 3 * mass[i], o[3] = {om[3 * i] / s, om[3 * i + 1] / s, om[3 * i + 2] / s};
            diff[r] += g.mass[i] != mass[i];
            diff[r] += memcmp(g.omega + 3 * i, o, sizeof o) != 0;
            diff[r] += g.K[i] != K[i] / mass[i];
            for (int d = 0; d < 3; ++d)
                diff[r] += g.curv[3 * i + d] != cv[3 * i + d] / mass[i];
        }
    }
    ms_test_note("%d vertices: values that differ from the serial scatter over the faces: %d on "
                 "one thread, %d on two",
                 nv, diff[0], diff[1]);
    CHECK_INT_EQ(diff[0], 0);
    CHECK_INT_EQ(diff[1], 0);
    ms_geom_free(&g);
    ms_mesh_free(&m);
    free(mass);
    free(om);
    free(K);
    free(cv);
}

int main(void)
{
    RUN(test_icosphere_counts);
    RUN(test_convergence);
    RUN(test_vertex_sums_serial_order);
    RUN(test_validator);
    return ms_test_summary();
}
