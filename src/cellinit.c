/* Voronoi initialisation of cells (see cellinit.h). */
#include "cellinit.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "par.h"
#include "status.h"

/* binary min-heap of (key, vertex) with decrease-key by lazy insertion */
typedef struct heap {
    int n, cap;
    double *key;
    int *val;
} heap;

static int heap_push(heap *h, double k, int v)
{
    if (h->n == h->cap) {
        int cap = h->cap ? 2 * h->cap : 1024;
        double *kk = realloc(h->key, (size_t)cap * sizeof(double));
        if (!kk)
            return -1;
        h->key = kk;
        int *vv = realloc(h->val, (size_t)cap * sizeof(int));
        if (!vv)
            return -1;
        h->val = vv;
        h->cap = cap;
    }
    int i = h->n++;
    while (i > 0) {
        int p = (i - 1) / 2;
        if (h->key[p] <= k)
            break;
        h->key[i] = h->key[p];
        h->val[i] = h->val[p];
        i = p;
    }
    h->key[i] = k;
    h->val[i] = v;
    return 0;
}

static int heap_pop(heap *h, double *k, int *v)
{
    if (h->n == 0)
        return 0;
    *k = h->key[0];
    *v = h->val[0];
    double lk = h->key[--h->n];
    int lv = h->val[h->n], i = 0;
    for (;;) {
        int a = 2 * i + 1, b = a + 1, m = i;
        double mk = lk;
        if (a < h->n && h->key[a] < mk) {
            m = a;
            mk = h->key[a];
        }
        if (b < h->n && h->key[b] < mk)
            m = b;
        if (m == i)
            break;
        h->key[i] = h->key[m];
        h->val[i] = h->val[m];
        i = m;
    }
    h->key[i] = lk;
    h->val[i] = lv;
    return 1;
}

static double edge_len(const ms_mesh *m, int a, int b)
{
    const double *p = m->x + 3 * a, *q = m->x + 3 * b;
    return sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                (p[2] - q[2]) * (p[2] - q[2]));
}

/* Exact nearest fine vertex to many query points.  The vertices are
 * bucketed in a uniform grid of cubes of side s (counting sort, so each
 * bucket lists its vertices in increasing index); a query scans the cubes
 * at Chebyshev distance 0, 1, 2, ... from its own and stops once the best
 * distance found is below the distance from the query to the faces of the
 * block scanned so far, beyond which all unscanned vertices lie.  Ties go to the lowest vertex index, as in a
 * plain scan.  The side is chosen so that the grid has about nv cubes. */
typedef struct vgrid {
    double lo[3], s;
    int dim[3];
    int *start, *vert; /* bucket b holds vert[start[b] .. start[b+1]) */
} vgrid;

static long vgrid_cube(const vgrid *g, const int c[3])
{
    return ((long)c[2] * g->dim[1] + c[1]) * g->dim[0] + c[0];
}

static void vgrid_coords(const vgrid *g, const double *p, int c[3])
{
    for (int d = 0; d < 3; ++d) {
        long k = (long)floor((p[d] - g->lo[d]) / g->s);
        c[d] = k < 0 ? 0 : k >= g->dim[d] ? g->dim[d] - 1 : (int)k;
    }
}

static int vgrid_build(vgrid *g, const ms_mesh *m)
{
    double hi[3];
    for (int d = 0; d < 3; ++d)
        g->lo[d] = hi[d] = m->x[d];
    for (int v = 1; v < m->nv; ++v)
        for (int d = 0; d < 3; ++d) {
            g->lo[d] = fmin(g->lo[d], m->x[3 * v + d]);
            hi[d] = fmax(hi[d], m->x[3 * v + d]);
        }
    double ext = fmax(hi[0] - g->lo[0], fmax(hi[1] - g->lo[1], hi[2] - g->lo[2]));
    g->s = ext > 0 ? ext / fmax(1.0, cbrt((double)m->nv)) : 1.0;
    long ncube = 1;
    for (int d = 0; d < 3; ++d) {
        g->dim[d] = (int)((hi[d] - g->lo[d]) / g->s) + 1;
        ncube *= g->dim[d];
    }
    g->start = calloc((size_t)ncube + 1, sizeof(int));
    g->vert = malloc((size_t)m->nv * sizeof(int));
    int *cube = malloc((size_t)m->nv * sizeof(int));
    if (!g->start || !g->vert || !cube) {
        free(cube);
        return -1;
    }
    for (int v = 0; v < m->nv; ++v) {
        int c[3];
        vgrid_coords(g, m->x + 3 * v, c);
        cube[v] = (int)vgrid_cube(g, c);
        g->start[cube[v] + 1]++;
    }
    for (long b = 0; b < ncube; ++b)
        g->start[b + 1] += g->start[b];
    int *fill = malloc((size_t)ncube * sizeof(int));
    if (!fill) {
        free(cube);
        return -1;
    }
    memcpy(fill, g->start, (size_t)ncube * sizeof(int));
    for (int v = 0; v < m->nv; ++v)
        g->vert[fill[cube[v]]++] = v;
    free(fill);
    free(cube);
    return 0;
}

static int vgrid_nearest(const vgrid *g, const ms_mesh *m, const double *q)
{
    int c[3], best = -1;
    double bd = INFINITY;
    vgrid_coords(g, q, c);
    for (int k = 0;; ++k) {
        int a[3];
        for (a[2] = c[2] - k; a[2] <= c[2] + k; ++a[2])
            for (a[1] = c[1] - k; a[1] <= c[1] + k; ++a[1])
                for (a[0] = c[0] - k; a[0] <= c[0] + k; ++a[0]) {
                    if (abs(a[0] - c[0]) != k && abs(a[1] - c[1]) != k && abs(a[2] - c[2]) != k)
                        continue; /* inner cubes were scanned at smaller k */
                    if (a[0] < 0 || a[1] < 0 || a[2] < 0 || a[0] >= g->dim[0] ||
                        a[1] >= g->dim[1] || a[2] >= g->dim[2])
                        continue;
                    long b = vgrid_cube(g, a);
                    for (int e = g->start[b]; e < g->start[b + 1]; ++e) {
                        int v = g->vert[e];
                        const double *p = m->x + 3 * v;
                        double d2 = (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                                    (p[2] - q[2]) * (p[2] - q[2]);
                        if (d2 < bd || (d2 == bd && v < best)) {
                            bd = d2;
                            best = v;
                        }
                    }
                }
        /* every unscanned vertex lies outside the block of cubes scanned
         * so far (or beyond the grid, where there are none): stop once the
         * best distance is below the distance from q to the block's open
         * faces (negative if q lies outside the grid's box) */
        double margin = INFINITY;
        for (int d = 0; d < 3; ++d) {
            if (c[d] - k > 0)
                margin = fmin(margin, q[d] - (g->lo[d] + (c[d] - k) * g->s));
            if (c[d] + k + 1 < g->dim[d])
                margin = fmin(margin, g->lo[d] + (c[d] + k + 1) * g->s - q[d]);
        }
        if (best >= 0 && sqrt(bd) < margin)
            break;
        if (margin == INFINITY)
            break; /* the whole grid has been scanned */
    }
    return best;
}

int ms_nearest_vertices(const ms_mesh *m, const double *q, int nq, int *out, ms_err *err)
{
    if (m->nv < 1)
        return ms_err_set(err, MS_ERR_ARG, "nearest vertex on a mesh without vertices");
    vgrid g = {0};
    int rc = MS_OK;
    if (vgrid_build(&g, m) < 0)
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for a vertex grid");
    else
        for (int i = 0; i < nq; ++i)
            out[i] = vgrid_nearest(&g, m, q + 3 * i);
    free(g.start);
    free(g.vert);
    return rc;
}

/* The seeding's state, cell by cell (seed_region, seed_phi): the Voronoi
 * regions (owner, and by_owner[owner_start[i] ..] the vertices of region
 * i ascending), the distance field sd and nearest boundary point src of the
 * current cell, its vertices touched[0 .. nt), its phi (-1 elsewhere). */
typedef struct seeder {
    ms_cells *c;
    double area, eps, band;
    int *owner, *by_owner, *owner_start, *touched;
    double *sd, *phi, *src;
    heap h;
} seeder;

/* cell i's signed distances: the vertices of its region and of the band
 * outside it, touched[0 .. *nt) */
static int seed_region(seeder *z, int i, int *ntp, ms_err *err)
{
    const ms_finemesh *fm = z->c->fm;
    const ms_mesh *m = &fm->mesh;
    const ms_topo *t = &fm->topo;
    const int *owner = z->owner;
    double *sd = z->sd, *src = z->src;
    int *touched = z->touched, nt = 0;
    const double band = z->band;
    heap *hp = &z->h;
    hp->n = 0;
    for (int e = z->owner_start[i]; e < z->owner_start[i + 1]; ++e) {
        int v = z->by_owner[e];
        for (int p = t->adj_ptr[v]; p < t->adj_ptr[v + 1]; ++p) {
            int u = t->adj[p];
            if (owner[u] == i)
                continue;
            /* boundary at the edge midpoint */
            double half = 0.5 * edge_len(m, v, u), mid[3];
            for (int d = 0; d < 3; ++d)
                mid[d] = 0.5 * (m->x[3 * v + d] + m->x[3 * u + d]);
            for (int s = 0; s < 2; ++s) {
                int w = s ? u : v;
                if (isnan(sd[w])) {
                    sd[w] = INFINITY;
                    touched[nt++] = w;
                }
                if (half < sd[w]) {
                    sd[w] = half;
                    memcpy(src + 3 * w, mid, sizeof mid);
                    if (heap_push(hp, half, w) < 0) {
                        *ntp = nt;
                        return ms_err_set(err, MS_ERR_NOMEM, "out of memory seeding cells");
                    }
                }
            }
        }
    }
    double k;
    int v;
    while (heap_pop(hp, &k, &v)) {
        if (k > sd[v])
            continue;
        for (int p = t->adj_ptr[v]; p < t->adj_ptr[v + 1]; ++p) {
            int u = t->adj[p];
            /* stay inside the region, or within the band outside; never
             * cross the boundary (both sides start from it) */
            if ((owner[u] == i) != (owner[v] == i))
                continue;
            const double *xu = m->x + 3 * u, *f = src + 3 * v;
            double d = sqrt((xu[0] - f[0]) * (xu[0] - f[0]) + (xu[1] - f[1]) * (xu[1] - f[1]) +
                            (xu[2] - f[2]) * (xu[2] - f[2]));
            if (owner[u] != i && d > band)
                continue;
            if (isnan(sd[u])) {
                sd[u] = INFINITY;
                touched[nt++] = u;
            }
            if (d < sd[u]) {
                sd[u] = d;
                memcpy(src + 3 * u, f, 3 * sizeof(double));
                if (heap_push(hp, d, u) < 0) {
                    *ntp = nt;
                    return ms_err_set(err, MS_ERR_NOMEM, "out of memory seeding cells");
                }
            }
        }
    }
    *ntp = nt;
    return MS_OK;
}

/* cell i's profile on its touched vertices: phi = tanh((s - s0)/(sqrt 2
 * eps)) with the shift s0 that gives the cell its area (full = 0: only the
 * check that the region can hold it) */
static int seed_phi(seeder *z, int i, int nt, int full, ms_err *err)
{
    const ms_finemesh *fm = z->c->fm;
    const double eps = z->eps, area = z->area;
    const int *owner = z->owner, *touched = z->touched;
    const double *sd = z->sd;
    /* bisection on the shrink distance s0 for the area; s0 may be slightly
     * negative (down to -2 eps: the cell reaches over its region's edge)
     * for regions a little smaller than the cell area (the five-fold
     * regions of N = 92 at 94 % packing) */
    double lo = -2 * eps, hi = 0;
    for (int j = 0; j < nt; ++j) {
        int w = touched[j];
        if (owner[w] == i && sd[w] > hi)
            hi = sd[w];
    }
    double a0 = 0;
    for (int j = 0; j < nt; ++j) {
        int w = touched[j];
        double s = owner[w] == i ? sd[w] : -sd[w];
        a0 += fm->geom.mass[w] * 0.5 * (tanh((s + 2 * eps) / (sqrt(2) * eps)) + 1);
    }
    if (a0 < area)
        return ms_err_set(err, MS_ERR_ARG,
                          "cell %d cannot fit: its Voronoi region holds area %.4g but each "
                          "cell needs %.4g (lower the packing or the number of cells)",
                          i, a0, area);
    if (!full)
        return MS_OK;
    for (int it = 0; it < 100; ++it) {
        double s0 = 0.5 * (lo + hi), a = 0;
        if (s0 == lo || s0 == hi)
            break; /* adjacent doubles: the bisection would not move again */
        for (int j = 0; j < nt; ++j) {
            int w = touched[j];
            double s = owner[w] == i ? sd[w] : -sd[w];
            a += fm->geom.mass[w] * 0.5 * (tanh((s - s0) / (sqrt(2) * eps)) + 1);
        }
        if (a > area)
            lo = s0;
        else
            hi = s0;
    }
    double s0 = 0.5 * (lo + hi);
    for (int j = 0; j < nt; ++j) {
        int w = touched[j];
        double s = owner[w] == i ? sd[w] : -sd[w];
        z->phi[w] = tanh((s - s0) / (sqrt(2) * eps));
    }
    return MS_OK;
}

static void seed_reset(seeder *z, int nt)
{
    for (int j = 0; j < nt; ++j) {
        z->phi[z->touched[j]] = -1;
        z->sd[z->touched[j]] = NAN;
    }
}

/* distributed runs (ms_cells_distribute_loading): cell i built as a pack */
static int seed_load(void *ctx, int i, double **pack, ms_err *err)
{
    seeder *z = ctx;
    int nt = 0;
    int rc = seed_region(z, i, &nt, err);
    if (rc >= 0)
        rc = seed_phi(z, i, nt, 1, err);
    if (rc >= 0)
        rc = ms_cells_pack_new(z->c, i, z->phi, z->touched, nt, pack, err);
    seed_reset(z, nt);
    return rc;
}

/* A ball that holds cell i's support (cells.c, build_support): the core,
 * the vertices with phi > -1 + 1e-3, dilated by margin hops, each at most
 * the longest fine edge long.  phi = tanh((s - s0)/(sqrt 2 eps)) with
 * s0 >= -2 eps (seed_phi) exceeds -1 + 1e-3 only where s > s0 - 5.374 eps
 * (atanh(0.999) = 3.8002), so the core lies among the touched vertices
 * with s > -7.5 eps. */
static void seed_ball(const seeder *z, int i, int nt, double hmax, double ball[4])
{
    const double *x = z->c->fm->mesh.x;
    double m[3] = {0, 0, 0}, r2 = 0;
    int nc = 0;
    for (int j = 0; j < nt; ++j) {
        const int w = z->touched[j];
        if ((z->owner[w] == i ? z->sd[w] : -z->sd[w]) > -7.5 * z->eps) {
            for (int d = 0; d < 3; ++d)
                m[d] += x[3 * w + d];
            nc++;
        }
    }
    for (int d = 0; d < 3; ++d)
        m[d] /= nc > 0 ? nc : 1;
    for (int j = 0; j < nt; ++j) {
        const int w = z->touched[j];
        if ((z->owner[w] == i ? z->sd[w] : -z->sd[w]) <= -7.5 * z->eps)
            continue;
        const double *p = x + 3 * w;
        double dx = p[0] - m[0], dy = p[1] - m[1], dz = p[2] - m[2];
        r2 = fmax(r2, dx * dx + dy * dy + dz * dz);
    }
    memcpy(ball, m, sizeof m);
    ball[3] = sqrt(r2) * (1 + 1e-12) + (z->c->p.margin + 1) * hmax;
}

int ms_cells_seed_voronoi(ms_cells *c, const double *pts, int n, double area, ms_err *err)
{
    const ms_finemesh *fm = c->fm;
    const ms_mesh *m = &fm->mesh;
    const ms_topo *t = &fm->topo;
    const int nv = m->nv;
    const double eps = c->p.eps, band = 12 * eps;
    if (n < 1 || !(area > 0))
        return ms_err_set(err, MS_ERR_ARG, "need at least one cell and a positive cell area");
    int *owner = malloc((size_t)nv * sizeof(int));
    double *dist = malloc((size_t)nv * sizeof(double));
    double *sd = malloc((size_t)nv * sizeof(double));
    double *phi = malloc((size_t)nv * sizeof(double));
    int *touched = malloc((size_t)nv * sizeof(int));
    double *src = malloc((size_t)nv * 3 * sizeof(double));
    int *by_owner = NULL, *owner_start = NULL; /* vertices of region i, ascending */
    int *snap = malloc((size_t)n * sizeof(int));
    heap h = {0};
    int rc = MS_OK;
    if (!owner || !dist || !sd || !phi || !touched || !src || !snap) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory seeding cells");
        goto done;
    }
    /* Voronoi regions by multi-source Dijkstra from the snapped seeds */
    for (int v = 0; v < nv; ++v) {
        owner[v] = -1;
        dist[v] = INFINITY;
        sd[v] = NAN;
        phi[v] = -1;
    }
    if ((rc = ms_nearest_vertices(m, pts, n, snap, err)) < 0)
        goto done;
    for (int i = 0; i < n; ++i) {
        int best = snap[i];
        if (owner[best] >= 0) {
            rc = ms_err_set(err, MS_ERR_ARG,
                            "seed points %d and %d fall on the same fine vertex: too many "
                            "cells for this mesh",
                            owner[best], i);
            goto done;
        }
        owner[best] = i;
        dist[best] = 0;
        if (heap_push(&h, 0, best) < 0) {
            rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory seeding cells");
            goto done;
        }
    }
    {
        double k;
        int v;
        while (heap_pop(&h, &k, &v)) {
            if (k > dist[v])
                continue;
            for (int p = t->adj_ptr[v]; p < t->adj_ptr[v + 1]; ++p) {
                int u = t->adj[p];
                double d = k + edge_len(m, v, u);
                if (d < dist[u]) {
                    dist[u] = d;
                    owner[u] = owner[v];
                    if (heap_push(&h, d, u) < 0) {
                        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory seeding cells");
                        goto done;
                    }
                }
            }
        }
    }
    /* the vertices of each region, in increasing index (counting sort) */
    by_owner = malloc((size_t)nv * sizeof(int));
    owner_start = calloc((size_t)n + 2, sizeof(int));
    if (!by_owner || !owner_start) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory seeding cells");
        goto done;
    }
    for (int v = 0; v < nv; ++v)
        if (owner[v] >= 0)
            owner_start[owner[v] + 2]++;
    for (int i = 0; i < n; ++i)
        owner_start[i + 2] += owner_start[i + 1];
    for (int v = 0; v < nv; ++v)
        if (owner[v] >= 0)
            by_owner[owner_start[owner[v] + 1]++] = v;
    /* one cell at a time: signed distance to its region's boundary, then
     * the profile.  A distributed run builds only the cells each rank
     * needs: every cell first as a placeholder (its seed point for the
     * centre, its touched vertices for the size, a ball that holds its
     * support for the halo; the area check of every cell, as a serial
     * run makes it), then the distribution builds each rank's own cells
     * and their halo (seed_load), and the owners' values replace the
     * estimates (ms_cells_share_values). */
    {
        seeder z = {c, area, eps, band, owner, by_owner, owner_start, touched, sd, phi, src, h};
        const int distributed = ms_par_size() > 1;
        double hmax = 0;
        for (int v = 0; distributed && v < nv; ++v)
            for (int p = t->adj_ptr[v]; p < t->adj_ptr[v + 1]; ++p)
                hmax = fmax(hmax, edge_len(m, v, t->adj[p]));
        for (int i = 0; i < n && rc == MS_OK; ++i) {
            int nt = 0;
            rc = seed_region(&z, i, &nt, err);
            if (rc >= 0)
                rc = seed_phi(&z, i, nt, !distributed, err);
            if (rc >= 0 && !distributed)
                rc = ms_cells_add_from(c, phi, touched, nt, err);
            if (rc >= 0 && distributed) {
                ms_cell_packed v;
                memset(&v, 0, sizeof v);
                v.index = i;
                v.n = nt;
                memcpy(v.com, pts + 3 * i, sizeof v.com);
                double ball[4];
                seed_ball(&z, i, nt, hmax, ball);
                rc = ms_cells_add_absent(c, &v, ball, err);
            }
            seed_reset(&z, nt);
        }
        if (distributed) {
            rc = ms_par_agree(rc, err); /* the same verdict on every rank */
            if (rc >= 0)
                rc = ms_cells_distribute_loading(c, seed_load, &z, err);
            if (rc >= 0)
                rc = ms_cells_share_values(c, err);
        }
        h = z.h; /* grown meanwhile */
        goto out;
    }
done:
    /* a failure before the cells (every rank passes here or at the agreement
     * above, never both) */
    if (ms_par_size() > 1)
        rc = ms_par_agree(rc, err);
out:
    free(by_owner);
    free(owner_start);
    free(snap);
    free(owner);
    free(dist);
    free(sd);
    free(phi);
    free(touched);
    free(src);
    free(h.key);
    free(h.val);
    return rc;
}
