/*
 * Geometry cache of a triangle mesh (see geometry.h for the definitions).
 *
 * The cotangent at corner k of face (x0, x1, x2) is
 *   cot = (u . w) / |u x w|,  u, w the two edges leaving that corner,
 * and the cotangent stiffness matrix A (assembled in fem.c) has
 *   (A X)_i = 1/2 sum_{j ~ i} (cot a_ij + cot b_ij) (x_i - x_j),
 * the gradient of the total area with respect to x_i.  The mean-curvature
 * vector is its lumped-mass-scaled negative, Delta_Gamma X = H n.
 */
#include "geometry.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "status.h"

void ms_geom_free(ms_geom *g)
{
    if (!g)
        return;
    free(g->face_area);
    free(g->face_normal);
    free(g->cot);
    free(g->mass);
    free(g->omega);
    free(g->normal);
    free(g->K);
    free(g->curv);
    free(g->H);
    free(g->scratch);
    free(g->vstatus);
    memset(g, 0, sizeof *g);
}

static int geom_alloc(ms_geom *g, const ms_mesh *m, int lite, ms_err *err);

static int geom_init(ms_geom *g, const ms_mesh *m, int lite, ms_err *err)
{
    MS_TRY(geom_alloc(g, m, lite, err));
    int rc = ms_geom_refresh(g, m, err);
    if (rc < 0)
        ms_geom_free(g);
    return rc;
}

int ms_geom_init(ms_geom *g, const ms_mesh *m, ms_err *err)
{
    return geom_init(g, m, 0, err);
}

int ms_geom_init_lite(ms_geom *g, const ms_mesh *m, ms_err *err)
{
    return geom_init(g, m, 1, err);
}


/* the arrays for m's sizes, with the scratch of ms_geom_refresh */
static int geom_alloc(ms_geom *g, const ms_mesh *m, int lite, ms_err *err)
{
    memset(g, 0, sizeof *g);
    size_t nv = (size_t)m->nv, nf = (size_t)m->nf;
    g->nv = m->nv;
    g->nf = m->nf;
    g->face_area = malloc(nf * sizeof(double));
    g->face_normal = malloc(3 * nf * sizeof(double));
    g->cot = malloc(3 * nf * sizeof(double));
    g->mass = malloc(nv * sizeof(double));
    g->omega = malloc(3 * nv * sizeof(double));
    g->normal = malloc(3 * nv * sizeof(double));
    g->lite = lite;
    if (!lite) {
        g->K = malloc(nv * sizeof(double));
        g->curv = malloc(3 * nv * sizeof(double));
        g->H = malloc(nv * sizeof(double));
    }
    g->scratch = malloc(4 * (nf ? nf : 1) * sizeof(double));
    g->vstatus = malloc((nv ? nv : 1) * sizeof(int));
    if (!g->face_area || !g->face_normal || !g->cot || !g->mass || !g->omega || !g->normal ||
        (!lite && (!g->K || !g->curv || !g->H)) || !g->scratch || !g->vstatus) {
        ms_geom_free(g);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for mesh geometry");
    }
    return MS_OK;
}

static void sub3(double *r, const double *a, const double *b)
{
    r[0] = a[0] - b[0];
    r[1] = a[1] - b[1];
    r[2] = a[2] - b[2];
}
static double dot3(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
static void cross3(double *r, const double *a, const double *b)
{
    r[0] = a[1] * b[2] - a[2] * b[1];
    r[1] = a[2] * b[0] - a[0] * b[2];
    r[2] = a[0] * b[1] - a[1] * b[0];
}

int ms_geom_refresh(ms_geom *g, const ms_mesh *m, ms_err *err)
{
    const int nv = m->nv, nf = m->nf, lite = g->lite;
    if (!g->scratch && !(g->scratch = malloc(4 * (nf ? (size_t)nf : 1) * sizeof(double))))
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for mesh geometry");
    double *ang = g->scratch, *fvol = g->scratch + 3 * (size_t)nf;
    /* 1. per face, in parallel: area, normal, cotangents and angles */
#pragma omp parallel for schedule(static) if (nf > 20000)
    for (int t = 0; t < nf; ++t) {
        const int *q = m->f + 3 * t;
        const double *x[3] = {m->x + 3 * q[0], m->x + 3 * q[1], m->x + 3 * q[2]};
        double e01[3], e02[3], n[3];
        sub3(e01, x[1], x[0]);
        sub3(e02, x[2], x[0]);
        cross3(n, e01, e02);
        double twice = sqrt(dot3(n, n));
        g->face_area[t] = 0.5 * twice;
        for (int k = 0; k < 3; ++k)
            g->face_normal[3 * t + k] = n[k] / twice;
        fvol[t] = dot3(x[0], n) / 6.0; /* x0 . (e01 x e02) = x0 . (x1 x x2) */
        /* the two edges leaving corner k span the same triangle, so
         * |u x w| = 2 |T| at every corner: one square root per face */
        for (int k = 0; k < 3; ++k) {
            double u[3], w[3];
            sub3(u, x[(k + 1) % 3], x[k]);
            sub3(w, x[(k + 2) % 3], x[k]);
            g->cot[3 * t + k] = dot3(u, w) / twice;
            if (!lite)
                ang[3 * t + k] = atan2(twice, dot3(u, w));
        }
    }
    /* 2. sums over faces, serial in face order */
    memset(g->mass, 0, (size_t)nv * sizeof(double));
    memset(g->omega, 0, 3 * (size_t)nv * sizeof(double));
    if (!lite) {
        memset(g->curv, 0, 3 * (size_t)nv * sizeof(double));
        for (int i = 0; i < nv; ++i)
            g->K[i] = 2.0 * M_PI;
    }
    double area = 0, vol = 0, amin = INFINITY, aspect = 0;
    for (int t = 0; t < nf; ++t) {
        const int *q = m->f + 3 * t;
        double a = g->face_area[t], twice = 2 * a;
        if (!(twice > 0) || !isfinite(twice))
            return ms_err_set(err, MS_ERR_NUMERIC, "face %d is degenerate or not finite", t);
        area += a;
        vol += fvol[t];
        if (a < amin)
            amin = a;
        double lmax = 0;
        for (int k = 0; k < 3; ++k) {
            if (!lite)
                g->K[q[k]] -= ang[3 * t + k];
            g->mass[q[k]] += a / 3.0;
            for (int d = 0; d < 3; ++d)
                g->omega[3 * q[k] + d] += a * g->face_normal[3 * t + d];
            double u[3];
            sub3(u, m->x + 3 * q[(k + 1) % 3], m->x + 3 * q[k]);
            double l2 = dot3(u, u);
            if (l2 > lmax)
                lmax = l2;
        }
        if (lmax / twice > aspect)
            aspect = lmax / twice;
        /* (A X)_i: the side opposite corner k joins j = k+1 and l = k+2 with
         * weight cot_k / 2: (A X)_j += w (x_j - x_l), (A X)_l += w (x_l - x_j) */
        for (int k = 0; k < 3 && !lite; ++k) {
            int j = q[(k + 1) % 3], l = q[(k + 2) % 3];
            double w = 0.5 * g->cot[3 * t + k], d[3];
            sub3(d, m->x + 3 * j, m->x + 3 * l);
            for (int c = 0; c < 3; ++c) {
                g->curv[3 * j + c] -= w * d[c];
                g->curv[3 * l + c] += w * d[c];
            }
        }
    }
    /* 3. per vertex, in parallel; the first failing vertex is reported */
#pragma omp parallel for schedule(static) if (nv > 20000)
    for (int i = 0; i < nv; ++i) {
        double *om = g->omega + 3 * i, s = 3.0 * g->mass[i]; /* sum |T| */
        g->vstatus[i] = 0;
        if (!(s > 0)) {
            g->vstatus[i] = 1;
            continue;
        }
        for (int d = 0; d < 3; ++d)
            om[d] /= s;
        double len = sqrt(dot3(om, om));
        if (!(len > 0)) {
            g->vstatus[i] = 2;
            continue;
        }
        for (int d = 0; d < 3; ++d)
            g->normal[3 * i + d] = om[d] / len;
        if (lite)
            continue;
        for (int d = 0; d < 3; ++d)
            g->curv[3 * i + d] /= g->mass[i];
        g->H[i] = dot3(g->curv + 3 * i, g->normal + 3 * i);
        g->K[i] /= g->mass[i];
        if (!isfinite(g->H[i]) || !isfinite(g->K[i]))
            g->vstatus[i] = 3;
    }
    for (int i = 0; i < nv; ++i)
        switch (g->vstatus[i]) {
        case 1: return ms_err_set(err, MS_ERR_NUMERIC, "vertex %d has no area", i);
        case 2: return ms_err_set(err, MS_ERR_NUMERIC, "vertex %d has a zero normal", i);
        case 3: return ms_err_set(err, MS_ERR_NUMERIC, "curvature at vertex %d is not finite", i);
        default: break;
        }
    g->area = area;
    g->volume = vol;
    g->min_face_area = amin;
    g->max_aspect = aspect;
    return MS_OK;
}

double ms_geom_bending_energy(const ms_geom *g, const double *kappa)
{
    double F = 0;
    for (int i = 0; i < g->nv; ++i)
        F += 0.5 * g->mass[i] * (kappa ? kappa[i] : 1.0) * g->H[i] * g->H[i];
    return F;
}

double ms_reduced_volume(double area, double volume)
{
    return 6.0 * sqrt(M_PI) * volume / pow(area, 1.5);
}

void ms_sym3_eigen(double a[9], double eval[3], double evec[9])
{
    double v[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    for (int sweep = 0; sweep < 50; ++sweep) {
        double off = a[1] * a[1] + a[2] * a[2] + a[5] * a[5];
        double diag = a[0] * a[0] + a[4] * a[4] + a[8] * a[8];
        if (off <= 1e-30 * diag || off == 0)
            break;
        for (int p = 0; p < 2; ++p)
            for (int q = p + 1; q < 3; ++q) {
                double apq = a[3 * p + q];
                if (apq == 0)
                    continue;
                double theta = (a[3 * q + q] - a[3 * p + p]) / (2 * apq);
                double t = (theta >= 0 ? 1 : -1) / (fabs(theta) + sqrt(theta * theta + 1));
                double c = 1 / sqrt(t * t + 1), sn = t * c;
                for (int k = 0; k < 3; ++k) { /* A <- A J */
                    double akp = a[3 * k + p], akq = a[3 * k + q];
                    a[3 * k + p] = c * akp - sn * akq;
                    a[3 * k + q] = sn * akp + c * akq;
                }
                for (int k = 0; k < 3; ++k) { /* A <- J^T A */
                    double apk = a[3 * p + k], aqk = a[3 * q + k];
                    a[3 * p + k] = c * apk - sn * aqk;
                    a[3 * q + k] = sn * apk + c * aqk;
                }
                for (int k = 0; k < 3; ++k) {
                    double vkp = v[3 * k + p], vkq = v[3 * k + q];
                    v[3 * k + p] = c * vkp - sn * vkq;
                    v[3 * k + q] = sn * vkp + c * vkq;
                }
            }
    }
    int idx[3] = {0, 1, 2};
    for (int i = 0; i < 3; ++i)
        for (int j = i + 1; j < 3; ++j)
            if (a[4 * idx[j]] < a[4 * idx[i]]) {
                int t = idx[i];
                idx[i] = idx[j];
                idx[j] = t;
            }
    for (int k = 0; k < 3; ++k) {
        eval[k] = a[4 * idx[k]];
        for (int r = 0; r < 3; ++r)
            evec[3 * r + k] = v[3 * r + idx[k]];
    }
}

void ms_geom_gyration(const ms_geom *g, const ms_mesh *m, double centre[3], double eval[3],
                      double evec[9])
{
    double c[3] = {0, 0, 0}, A = 0;
    for (int i = 0; i < m->nv; ++i) {
        for (int d = 0; d < 3; ++d)
            c[d] += g->mass[i] * m->x[3 * i + d];
        A += g->mass[i];
    }
    for (int d = 0; d < 3; ++d)
        c[d] /= A;
    double G[9] = {0};
    for (int i = 0; i < m->nv; ++i) {
        double r[3] = {m->x[3 * i] - c[0], m->x[3 * i + 1] - c[1], m->x[3 * i + 2] - c[2]};
        for (int p = 0; p < 3; ++p)
            for (int q = 0; q < 3; ++q)
                G[3 * p + q] += g->mass[i] * r[p] * r[q] / A;
    }
    if (centre)
        for (int d = 0; d < 3; ++d)
            centre[d] = c[d];
    ms_sym3_eigen(G, eval, evec);
}

/*
 * Nearest points by a uniform grid over the points' bounding box, about
 * np^(1/3) cells along its longest side, searched in rings of cells around
 * the query's cell (its Chebyshev distance in cells).  After ring r every
 * point not yet seen lies outside the box of the rings searched, so the
 * search stops once the best squared distance is below the squared distance
 * from the query to that box's open sides (shrunk by a relative 1e-12, so
 * that rounding in the binning cannot end it early).  Distances and ties are
 * those of the plain scan, which gives the same indices bit for bit.
 */
static void nearest_scan(int nq, const double *q, int np, const double *p, int *out)
{
    for (int i = 0; i < nq; ++i) {
        const double *x = q + 3 * i;
        int best = 0;
        double bd = INFINITY;
        for (int j = 0; j < np; ++j) {
            const double *c = p + 3 * j;
            double d = (x[0] - c[0]) * (x[0] - c[0]) + (x[1] - c[1]) * (x[1] - c[1]) +
                       (x[2] - c[2]) * (x[2] - c[2]);
            if (d < bd) {
                bd = d;
                best = j;
            }
        }
        out[i] = best;
    }
}

void ms_nearest_points(int nq, const double *q, int np, const double *p, int *out)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    int finite = 0;
    for (int j = 0; j < np; ++j) {
        const double *c = p + 3 * j;
        if (!isfinite(c[0]) || !isfinite(c[1]) || !isfinite(c[2]))
            continue;
        finite++;
        for (int d = 0; d < 3; ++d) {
            lo[d] = fmin(lo[d], c[d]);
            hi[d] = fmax(hi[d], c[d]);
        }
    }
    double ext = 0;
    for (int d = 0; finite && d < 3; ++d)
        ext = fmax(ext, hi[d] - lo[d]);
    const int G = (int)ceil(cbrt((double)(finite > 0 ? finite : 1)));
    const double h = ext / G;
    int dim[3] = {1, 1, 1};
    long ncell = 1;
    for (int d = 0; d < 3 && h > 0; ++d) {
        dim[d] = (int)((hi[d] - lo[d]) / h) + 1;
        ncell *= dim[d];
    }
    int *start = NULL, *item = NULL, *slot = NULL;
    if (np > 32 && h > 0 && isfinite(h) && ncell < 8L * np + 64) {
        start = calloc((size_t)ncell + 1, sizeof(int));
        item = malloc((size_t)finite * sizeof(int));
        slot = malloc((size_t)np * sizeof(int));
    }
    if (!start || !item || !slot) { /* few points, or no memory: the scan itself */
        free(start);
        free(item);
        free(slot);
        nearest_scan(nq, q, np, p, out);
        return;
    }
#define CELL_OF(x, d) ((int)fmin(fmax(floor(((x) - lo[d]) / h), 0), dim[d] - 1))
    for (int j = 0; j < np; ++j) {
        const double *c = p + 3 * j;
        slot[j] = -1;
        if (!isfinite(c[0]) || !isfinite(c[1]) || !isfinite(c[2]))
            continue;
        slot[j] = (CELL_OF(c[2], 2) * dim[1] + CELL_OF(c[1], 1)) * dim[0] + CELL_OF(c[0], 0);
        start[slot[j] + 1]++;
    }
    for (long k = 0; k < ncell; ++k)
        start[k + 1] += start[k];
    for (int j = 0; j < np; ++j) /* ascending within each cell */
        if (slot[j] >= 0)
            item[start[slot[j]]++] = j;
    for (long k = ncell; k > 0; --k) /* start[] was advanced to the ends: shift back */
        start[k] = start[k - 1];
    start[0] = 0;
    free(slot);
    const double slack = 1e-12 * ext;
    for (int i = 0; i < nq; ++i) {
        const double *x = q + 3 * i;
        if (!isfinite(x[0]) || !isfinite(x[1]) || !isfinite(x[2])) {
            nearest_scan(1, x, np, p, out + i);
            continue;
        }
        const int ic[3] = {CELL_OF(x[0], 0), CELL_OF(x[1], 1), CELL_OF(x[2], 2)};
        int best = -1;
        double bd = INFINITY;
        for (int r = 0;; ++r) {
            int b0[3], b1[3], whole = 1;
            for (int d = 0; d < 3; ++d) {
                b0[d] = ic[d] - r > 0 ? ic[d] - r : 0;
                b1[d] = ic[d] + r < dim[d] - 1 ? ic[d] + r : dim[d] - 1;
                whole &= b0[d] == 0 && b1[d] == dim[d] - 1;
            }
            for (int cz = b0[2]; cz <= b1[2]; ++cz)
                for (int cy = b0[1]; cy <= b1[1]; ++cy)
                    for (int cx = b0[0]; cx <= b1[0]; ++cx) {
                        int ring = abs(cx - ic[0]);
                        ring = abs(cy - ic[1]) > ring ? abs(cy - ic[1]) : ring;
                        ring = abs(cz - ic[2]) > ring ? abs(cz - ic[2]) : ring;
                        if (ring != r)
                            continue;
                        const long k = ((long)cz * dim[1] + cy) * dim[0] + cx;
                        for (int s = start[k]; s < start[k + 1]; ++s) {
                            const int j = item[s];
                            const double *c = p + 3 * j;
                            double d = (x[0] - c[0]) * (x[0] - c[0]) +
                                       (x[1] - c[1]) * (x[1] - c[1]) +
                                       (x[2] - c[2]) * (x[2] - c[2]);
                            if (d < bd || (d == bd && j < best)) {
                                bd = d;
                                best = j;
                            }
                        }
                    }
            if (whole)
                break;
            /* the nearest point not yet seen is at least this far: the distance
             * to the searched box's sides that do not lie on the grid's border */
            double gap = INFINITY;
            for (int d = 0; d < 3; ++d) {
                if (b0[d] > 0)
                    gap = fmin(gap, x[d] - (lo[d] + b0[d] * h));
                if (b1[d] < dim[d] - 1)
                    gap = fmin(gap, lo[d] + (b1[d] + 1) * h - x[d]);
            }
            gap -= slack;
            if (best >= 0 && gap > 0 && bd < gap * gap)
                break;
        }
        out[i] = best >= 0 ? best : 0;
    }
#undef CELL_OF
    free(start);
    free(item);
}
