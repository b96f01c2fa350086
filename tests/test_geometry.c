/*
 * Geometry of icospheres: area and volume converge to 4 pi r^2 and
 * 4/3 pi r^3 at second order, Gauss-Bonnet holds exactly, H -> -2/r,
 * the vertex sums are those of a serial loop over the faces bitwise on any
 * number of threads, the fine mesh's geometry taken from its macro
 * triangles is the geometry of its own positions, and the mesh validator
 * accepts closed meshes and names the problem of broken ones.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "finemesh.h"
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

/* ms_finemesh_geometry (areas, normals, cotangents from the macro triangle,
 * corners rotated; masses and vertex normals grouped by macro triangle) and
 * the tables of hat gradients and centroids against the generic geometry
 * of the fine positions, on a bumpy macro
 * mesh, after building and after the macro mesh moved, for 0..3 levels */
static void test_finemesh_geometry_from_macro(void)
{
    for (int levels = 0; levels <= 3; ++levels) {
        ms_mesh m;
        ms_err e;
        CHECK_INT_EQ(ms_mesh_icosphere(&m, 2, 1.0, &e), MS_OK);
        for (int i = 0; i < m.nv; ++i) { /* irregular triangles, no symmetry left */
            double *x = m.x + 3 * i;
            double r = 1 + 0.15 * sin(3 * x[0] + 1) * cos(2 * x[1]) + 0.05 * x[2];
            x[0] = r * x[0] + 0.03 * sin(7.0 * i);
            x[1] = r * x[1] + 0.03 * cos(5.0 * i);
            x[2] *= r;
        }
        ms_finemesh fm;
        CHECK_INT_EQ(ms_finemesh_build(&fm, &m, levels, &e), MS_OK);
        for (int pass = 0; pass < 2; ++pass) {
            if (pass == 1) { /* move the macro mesh and follow it */
                for (int i = 0; i < 3 * m.nv; ++i)
                    m.x[i] *= 1 + 0.02 * cos(1.3 * i);
                CHECK_INT_EQ(ms_finemesh_update(&fm, &m, &e), MS_OK);
            }
            ms_geom ref;
            CHECK_INT_EQ(ms_geom_init_lite(&ref, &fm.mesh, &e), MS_OK);
            const ms_geom *g = &fm.geom;
            double da = 0, dn = 0, dc = 0, dm = 0, dvn = 0, amean = ref.area / ref.nf;
            for (int t = 0; t < ref.nf; ++t) {
                da = fmax(da, fabs(ms_fine_face_area(&fm, t) - ref.face_area[t]) / amean);
                for (int d = 0; d < 3; ++d) {
                    dn = fmax(dn, fabs(ms_fine_face_normal(&fm, t)[d] - ref.face_normal[3 * t + d]));
                    dc = fmax(dc, fabs(ms_fine_cot(&fm, t, d) - ref.cot[3 * t + d]));
                }
            }
            for (int v = 0; v < ref.nv; ++v) {
                dm = fmax(dm, fabs(g->mass[v] - ref.mass[v]) / (3 * amean));
                for (int d = 0; d < 3; ++d)
                    dvn = fmax(dvn, fabs(g->normal[3 * v + d] - ref.normal[3 * v + d]));
            }
            ms_test_note("levels %d%s: largest differences from the geometry of the fine "
                         "positions: area %.1e, normal %.1e, cot %.1e, mass %.1e, vertex normal "
                         "%.1e (relative to the mean face), total area %.1e, volume %.1e",
                         levels, pass ? " after a move" : "", da, dn, dc, dm, dvn,
                         fabs(g->area - ref.area) / ref.area,
                         fabs(g->volume - ref.volume) / fabs(ref.volume));
            /* hat gradients 2|t| grad psi_a and the centroid from T's */
            double dg = 0, dx = 0, h = sqrt(amean);
            for (int t = 0; t < ref.nf; ++t) {
                const int *q = fm.mesh.f + 3 * t, T = ms_fine_face_of(&fm, t),
                          j = ms_fine_sub(&fm, t), *qm = fm.macro_f + 3 * T;
                const double *o = fm.macro_geo + MS_FINE_GEO * T, *n = ref.face_normal + 3 * t;
                for (int a = 0; a < 3; ++a) {
                    const double *x1 = fm.mesh.x + 3 * q[(a + 1) % 3],
                                 *x2 = fm.mesh.x + 3 * q[(a + 2) % 3];
                    double ed[3] = {x2[0] - x1[0], x2[1] - x1[1], x2[2] - x1[2]};
                    double gd[3] = {n[1] * ed[2] - n[2] * ed[1], n[2] * ed[0] - n[0] * ed[2],
                                    n[0] * ed[1] - n[1] * ed[0]};
                    const double *G = o + MS_FG_GRAD + 3 * ((a + fm.sub_shift[j]) % 3);
                    for (int d = 0; d < 3; ++d)
                        dg = fmax(dg, fabs(fm.sub_scale[j] * G[d] - gd[d]) / h);
                }
                for (int d = 0; d < 3; ++d) {
                    double c = (fm.mesh.x[3 * q[0] + d] + fm.mesh.x[3 * q[1] + d] +
                                fm.mesh.x[3 * q[2] + d]) / 3, cb = 0;
                    for (int b = 0; b < 3; ++b)
                        cb += fm.sub_bary[3 * j + b] * fm.mesh.x[3 * qm[b] + d];
                    dx = fmax(dx, fabs(cb - c) / h);
                }
            }
            ms_test_note("levels %d%s: hat gradients %.1e, centroids %.1e (relative to the "
                         "mean fine edge)",
                         levels, pass ? " after a move" : "", dg, dx);
            const double tol = 1e-11;
            CHECK(dg <= tol);
            CHECK(dx <= tol);
            CHECK(da <= tol);
            CHECK(dn <= tol);
            CHECK(dc <= tol);
            CHECK(dm <= tol);
            CHECK(dvn <= tol);
            CHECK_NEAR(g->area, ref.area, tol * ref.area);
            CHECK_NEAR(g->volume, ref.volume, tol * fabs(ref.volume));
            CHECK_NEAR(g->min_face_area, ref.min_face_area, tol * amean);
            CHECK_NEAR(g->max_aspect, ref.max_aspect, tol * ref.max_aspect);
            ms_geom_free(&ref);
        }
        /* a collapsed macro triangle is reported, not turned into NaNs */
        const int *q = m.f;
        for (int d = 0; d < 3; ++d)
            m.x[3 * q[1] + d] = m.x[3 * q[0] + d];
        CHECK_INT_EQ(ms_finemesh_update(&fm, &m, &e), MS_ERR_NUMERIC);
        CHECK(strstr(e.msg, "degenerate") != NULL);
        ms_finemesh_free(&fm);
        ms_mesh_free(&m);
    }
}

/* The lazy fine mesh (ms_finemesh_move, ms_finemesh_ensure,
 * ms_finemesh_ensure_all) against the full update, bitwise: positions,
 * masses and normals of a listed subset after a move (the others untouched,
 * still those before it), everything after ensure_all, the totals and the
 * macro geometry right after the move, over two moves of a bumpy mesh. */
/* resident pages of n bytes at p (mincore), and all of them */
static void resident_pages(const void *p, size_t n, size_t *res, size_t *all)
{
    const size_t pg = (size_t)sysconf(_SC_PAGESIZE);
    uintptr_t a = (uintptr_t)p / pg * pg, e = ((uintptr_t)p + n + pg - 1) / pg * pg;
    size_t np = (e - a) / pg;
    unsigned char *vec = malloc(np ? np : 1);
    *res = 0;
    *all = np;
    if (vec && mincore((void *)a, e - a, vec) == 0)
        for (size_t i = 0; i < np; ++i)
            *res += vec[i] & 1;
    free(vec);
}

/* the lazy move, without and with the release of stale memory */
static void finemesh_lazy(int release)
{
    ms_mesh m;
    ms_err e;
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 2, 1.0, &e), MS_OK);
    for (int i = 0; i < m.nv; ++i) {
        double *x = m.x + 3 * i, r = 1 + 0.1 * sin(3 * x[0] + 1) * cos(2 * x[1]);
        for (int d = 0; d < 3; ++d)
            x[d] *= r;
    }
    ms_finemesh lazy, full;
    CHECK_INT_EQ(ms_finemesh_build(&lazy, &m, 3, &e), MS_OK);
    CHECK_INT_EQ(ms_finemesh_build(&full, &m, 3, &e), MS_OK);
    const int nv = full.mesh.nv;
    int *sub = malloc((size_t)nv * sizeof(int)), ns = 0;
    for (int v = 0; v < nv; v += 7) /* every seventh vertex, some listed twice */
        sub[ns++] = v;
    for (int v = 3; v < nv && ns < nv; v += 49)
        sub[ns++] = v - 3;
    double *before = malloc((size_t)nv * 3 * sizeof(double));
    lazy.release_stale = release;
    for (int move = 0; move < 2; ++move) {
        for (int i = 0; i < 3 * m.nv; ++i)
            m.x[i] *= 1 + 0.03 * cos(1.7 * i + move);
        memcpy(before, lazy.mesh.x, (size_t)nv * 3 * sizeof(double));
        CHECK_INT_EQ(ms_finemesh_update(&full, &m, &e), MS_OK);
        CHECK_INT_EQ(ms_finemesh_move(&lazy, &m, &e), MS_OK);
        CHECK(!lazy.all_current);
        if (release && move == 0) { /* the first move hands the stale pages back */
            size_t res, all;
            resident_pages(lazy.mesh.x, (size_t)nv * 3 * sizeof(double), &res, &all);
            ms_test_note("after the first move: %zu of %zu pages of the positions resident", res,
                         all);
            CHECK(res * 5 < all);
        }
        CHECK(memcmp(lazy.macro_geo, full.macro_geo,
                     (size_t)full.nf_macro * MS_FINE_GEO * sizeof(double)) == 0);
        CHECK(lazy.geom.area == full.geom.area && lazy.geom.volume == full.geom.volume);
        ms_finemesh_ensure(&lazy, sub, ns);
        int listed_ok = 1, others_kept = 1;
        char *in = calloc((size_t)nv, 1);
        for (int k = 0; k < ns; ++k)
            in[sub[k]] = 1;
        for (int v = 0; v < nv; ++v) {
            const int same = memcmp(lazy.mesh.x + 3 * v, full.mesh.x + 3 * v, 24) == 0 &&
                             lazy.geom.mass[v] == full.geom.mass[v] &&
                             memcmp(lazy.geom.normal + 3 * v, full.geom.normal + 3 * v, 24) == 0;
            if (in[v] || v < lazy.nv_level[1]) /* listed, or checked in the move */
                listed_ok &= same;
            else if (!release) /* with the release: zeros, or what a page kept */
                others_kept &= memcmp(lazy.mesh.x + 3 * v, before + 3 * v, 24) == 0;
        }
        free(in);
        CHECK(listed_ok);
        CHECK(others_kept);
        ms_finemesh_ensure_all(&lazy);
        CHECK(lazy.all_current);
        CHECK(memcmp(lazy.mesh.x, full.mesh.x, (size_t)nv * 3 * sizeof(double)) == 0);
        CHECK(memcmp(lazy.geom.mass, full.geom.mass, (size_t)nv * sizeof(double)) == 0);
        CHECK(memcmp(lazy.geom.normal, full.geom.normal, (size_t)nv * 3 * sizeof(double)) == 0);
    }
    /* a collapsed macro triangle is reported by the move too */
    for (int d = 0; d < 3; ++d)
        m.x[3 * m.f[1] + d] = m.x[3 * m.f[0] + d];
    CHECK_INT_EQ(ms_finemesh_move(&lazy, &m, &e), MS_ERR_NUMERIC);
    CHECK(strstr(e.msg, "degenerate") != NULL);
    free(before);
    free(sub);
    ms_finemesh_free(&lazy);
    ms_finemesh_free(&full);
    ms_mesh_free(&m);
}

static void test_finemesh_lazy(void)
{
    finemesh_lazy(0);
    finemesh_lazy(1);
}

/* ms_nearest_points against the plain scan, index for index: cell-like
 * points on a sphere (with exact duplicates, so ties, and a NaN point),
 * queries on, inside and far outside it, and a handful of points (the scan
 * itself). */
static int scan_nearest(const double *x, int np, const double *p)
{
    int best = 0;
    double bd = INFINITY;
    for (int j = 0; j < np; ++j) {
        double d = (x[0] - p[3 * j]) * (x[0] - p[3 * j]) +
                   (x[1] - p[3 * j + 1]) * (x[1] - p[3 * j + 1]) +
                   (x[2] - p[3 * j + 2]) * (x[2] - p[3 * j + 2]);
        if (d < bd) {
            bd = d;
            best = j;
        }
    }
    return best;
}

/* the fine mesh's structure in one block (as the ranks of a node share
 * it, ms_finemesh_build_shared): a mesh moved into the block and one
 * attached to it have the arrays, positions and geometry of a mesh built
 * on its own, bitwise, and follow a moving surface the same */
static int same_ints(const int *a, const int *b, size_t n) { return !memcmp(a, b, n * sizeof(int)); }
static int same_doubles(const double *a, const double *b, size_t n)
{
    return !memcmp(a, b, n * sizeof(double));
}

static void check_same_finemesh(const ms_finemesh *a, const ms_finemesh *r, const char *what)
{
    const size_t nv = (size_t)r->mesh.nv, nf = (size_t)r->mesh.nf;
    int ok = a->mesh.nv == r->mesh.nv && a->mesh.nf == r->mesh.nf && a->levels == r->levels &&
             a->h == r->h && !memcmp(a->nv_level, r->nv_level, sizeof a->nv_level);
    ok = ok && same_ints(a->mesh.f, r->mesh.f, 3 * nf) &&
         same_ints(a->topo.adj_ptr, r->topo.adj_ptr, nv + 1) &&
         same_ints(a->topo.adj, r->topo.adj, (size_t)r->topo.adj_ptr[nv]) &&
         same_ints(a->par, r->par, 3 * nv) && same_ints(a->edge_par, r->edge_par, 2 * nv) &&
         same_ints(a->vf_ptr, r->vf_ptr, nv + 1) &&
         same_ints(a->vf_face, r->vf_face, (size_t)r->vf_ptr[nv]) &&
         !memcmp(a->vf_count, r->vf_count, (size_t)r->vf_ptr[nv]) &&
         same_ints(a->face_ptr, r->face_ptr, nv + 1) && same_ints(a->face_at, r->face_at, 3 * nf) &&
         same_doubles(a->w, r->w, 3 * nv);
    if (!ok)
        ms_test_fail(__FILE__, __LINE__, "%s: the structure differs", what);
    int state = same_doubles(a->mesh.x, r->mesh.x, 3 * nv) &&
                same_doubles(a->geom.mass, r->geom.mass, nv) &&
                same_doubles(a->geom.normal, r->geom.normal, 3 * nv) &&
                same_doubles(a->macro_geo, r->macro_geo, (size_t)r->nf_macro * MS_FINE_GEO) &&
                a->geom.area == r->geom.area && a->geom.volume == r->geom.volume;
    if (!state)
        ms_test_fail(__FILE__, __LINE__, "%s: positions or geometry differ", what);
}

static void test_finemesh_structure_block(void)
{
    ms_mesh m;
    ms_err e;
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 1, 1.0, &e), MS_OK);
    for (int i = 0; i < m.nv; ++i)
        m.x[3 * i] *= 1 + 0.1 * sin(2.0 * i);
    ms_finemesh ref, own, att;
    CHECK_INT_EQ(ms_finemesh_build(&ref, &m, 3, &e), MS_OK);
    CHECK_INT_EQ(ms_finemesh_build(&own, &m, 3, &e), MS_OK);
    CHECK(ref.topo.edge == NULL && ref.topo.ne == 0); /* dropped after the build */
    size_t bytes = ms_finemesh_structure_bytes(&own);
    /* the block holds one int per face corner twice, adjacency, parents
     * (ints and doubles), edge parents and the incidence tables */
    ms_test_note("structure of %d fine vertices: %zu bytes, %.1f per vertex", own.mesh.nv, bytes,
                 (double)bytes / own.mesh.nv);
    CHECK(bytes > 24 * (size_t)own.mesh.nv * 4 && bytes < 200 * (size_t)own.mesh.nv);
    void *block = malloc(bytes);
    CHECK(block != NULL);
    if (!block)
        return;
    memset(block, 0xff, bytes);
    ms_finemesh_structure_move(&own, block);
    CHECK(own.structure == block && (void *)own.mesh.f > block);
    check_same_finemesh(&own, &ref, "moved into the block");
    CHECK_INT_EQ(ms_finemesh_structure_attach(&att, block, &m, 0, &e), MS_OK);
    check_same_finemesh(&att, &ref, "attached to the block");
    /* attached lazily (the ranks of a distributed run but the node's
     * first): the totals at once, a vertex when ensured, bitwise; the
     * others not computed */
    ms_finemesh lz;
    CHECK_INT_EQ(ms_finemesh_structure_attach(&lz, block, &m, 1, &e), MS_OK);
    CHECK(!lz.all_current && lz.geom.area == ref.geom.area && lz.geom.volume == ref.geom.volume);
    const int nv = ref.mesh.nv, probe = ref.nv_level[1];
    int some[3] = {nv - 1, probe + 7, nv / 2}, fresh = 0, right = 0;
    for (int k = 0; k < 3; ++k)
        fresh += lz.stamp[some[k]] == lz.epoch;
    ms_finemesh_ensure(&lz, some, 3);
    for (int k = 0; k < 3; ++k) {
        const int v = some[k];
        right += lz.stamp[v] == lz.epoch && same_doubles(lz.mesh.x + 3 * v, ref.mesh.x + 3 * v, 3) &&
                 lz.geom.mass[v] == ref.geom.mass[v] &&
                 same_doubles(lz.geom.normal + 3 * v, ref.geom.normal + 3 * v, 3);
    }
    CHECK_INT_EQ(fresh, 0);
    CHECK_INT_EQ(right, 3);
    ms_finemesh_ensure_range(&lz, 0, nv / 3);
    ms_finemesh_ensure_all(&lz);
    check_same_finemesh(&lz, &ref, "attached lazily, then ensured");
    ms_finemesh_free(&lz);
    for (int i = 0; i < 3 * m.nv; ++i) /* the surface moves */
        m.x[i] *= 1 + 0.03 * cos(0.7 * i);
    CHECK_INT_EQ(ms_finemesh_update(&ref, &m, &e), MS_OK);
    CHECK_INT_EQ(ms_finemesh_update(&own, &m, &e), MS_OK);
    CHECK_INT_EQ(ms_finemesh_move(&att, &m, &e), MS_OK);
    ms_finemesh_ensure_all(&att);
    check_same_finemesh(&own, &ref, "moved into the block, after a surface move");
    check_same_finemesh(&att, &ref, "attached, after a lazy surface move");
    /* a block of another refinement is refused */
    ms_mesh m2;
    ms_finemesh bad;
    CHECK_INT_EQ(ms_mesh_icosphere(&m2, 2, 1.0, &e), MS_OK);
    CHECK_INT_EQ(ms_finemesh_structure_attach(&bad, block, &m2, 0, &e), MS_ERR_ARG);
    ms_mesh_free(&m2);
    ms_finemesh_free(&att);
    ms_finemesh_free(&own); /* the block stays its owner's */
    ms_finemesh_free(&ref);
    free(block);
    ms_mesh_free(&m);
}

static void test_nearest_points(void)
{
    const int np = 700, nq = 6000;
    double *p = malloc(3 * (size_t)np * sizeof(double)), *q = malloc(3 * (size_t)nq * sizeof(double));
    int *out = malloc((size_t)nq * sizeof(int));
    uint64_t s = 12345;
    for (int j = 0; j < np; ++j) { /* LCG points on the unit sphere */
        double u[3], l = 0;
        for (int d = 0; d < 3; ++d) {
            s = s * 6364136223846793005ULL + 1442695040888963407ULL;
            u[d] = (double)(s >> 11) / 9007199254740992.0 - 0.5; /* [-0.5, 0.5) */
            l += u[d] * u[d];
        }
        for (int d = 0; d < 3; ++d)
            p[3 * j + d] = u[d] / sqrt(l);
    }
    for (int j = 600; j < 640; ++j) /* exact duplicates of lower-index points: ties */
        for (int d = 0; d < 3; ++d)
            p[3 * j + d] = p[3 * (j - 600) * 7 + d];
    p[3 * 650] = NAN; /* never nearest */
    for (int i = 0; i < nq; ++i) {
        double r = i % 10 == 0 ? 0.3 : i % 10 == 1 ? 3.0 : 1.02;
        const double *b = p + 3 * (i % 600);
        for (int d = 0; d < 3; ++d)
            q[3 * i + d] = r * b[d] + 0.01 * sin(1.7 * i + d);
    }
    for (int d = 0; d < 3; ++d) /* a query exactly at a duplicated point */
        q[d] = p[3 * 601 + d];
    const int sizes[3] = {np, 20, 1};
    for (int c = 0; c < 3; ++c) {
        ms_nearest_points(nq, q, sizes[c], p, out);
        int differ = 0, ties = 0;
        for (int i = 0; i < nq; ++i) {
            int ref = scan_nearest(q + 3 * i, sizes[c], p);
            differ += out[i] != ref;
            ties += c == 0 && ref % 7 == 0 && ref < 280; /* a point with a duplicate */
        }
        ms_test_note("%d points, %d queries: %d indices differ from the scan (%d nearest to a "
                     "duplicated point)",
                     sizes[c], nq, differ, ties);
        CHECK_INT_EQ(differ, 0);
        if (c == 0) {
            CHECK(ties > 100);
            CHECK_INT_EQ(out[0], 7); /* at p[601] = p[7]: the lower index */
        }
    }
    free(p);
    free(q);
    free(out);
}

int main(void)
{
    RUN(test_nearest_points);
    RUN(test_icosphere_counts);
    RUN(test_convergence);
    RUN(test_vertex_sums_serial_order);
    RUN(test_finemesh_geometry_from_macro);
    RUN(test_finemesh_lazy);
    RUN(test_finemesh_structure_block);
    RUN(test_validator);
    return ms_test_summary();
}
