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

static double dist3(const double *p, const double *q)
{
    return sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                (p[2] - q[2]) * (p[2] - q[2]));
}

static double edge_len(const ms_mesh *m, int a, int b)
{
    return dist3(m->x + 3 * a, m->x + 3 * b);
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
 * i ascending; private, or the node's copy in a distributed run), and the
 * current cell's scratch in local numbering: touched[j] the j-th vertex
 * its distance field reached, sd[j] its signed distance, src[3j ..] the
 * nearest boundary point, phi[j] its field, found through an open-address
 * table (hkey: vertex or -1, hval: j; hpos[j] where touched[j] sits), so
 * that nothing here is an array over the fine mesh. */
typedef struct seeder {
    ms_cells *c;
    double area, eps, band;
    const int *owner, *by_owner, *owner_start;
    int nt, cap;
    int *touched;
    double *sd, *src, *phi;
    int hcap, *hkey, *hval, *hpos;
    long long *order; /* sorting the touched vertices (cell_values) */
    int *vid;
    double *val;
    heap h;
} seeder;

static void seeder_free(seeder *z)
{
    free(z->touched);
    free(z->sd);
    free(z->src);
    free(z->phi);
    free(z->hkey);
    free(z->hval);
    free(z->hpos);
    free(z->order);
    free(z->vid);
    free(z->val);
    free(z->h.key);
    free(z->h.val);
}

static unsigned slot_hash(int v, int hcap)
{
    return ((unsigned)v * 2654435761u) & (unsigned)(hcap - 1);
}

/* the local index of vertex v, or -1 where the field has not reached it */
static int slot_of(const seeder *z, int v)
{
    if (!z->hcap)
        return -1;
    for (unsigned p = slot_hash(v, z->hcap);; p = (p + 1) & (unsigned)(z->hcap - 1)) {
        if (z->hkey[p] == v)
            return z->hval[p];
        if (z->hkey[p] < 0)
            return -1;
    }
}

static void slot_put(seeder *z, int v, int j)
{
    unsigned p = slot_hash(v, z->hcap);
    while (z->hkey[p] >= 0)
        p = (p + 1) & (unsigned)(z->hcap - 1);
    z->hkey[p] = v;
    z->hval[p] = j;
    z->hpos[j] = (int)p;
}

/* a new local index for vertex v (not yet reached), at distance +inf;
 * -1 without memory */
static int slot_add(seeder *z, int v)
{
    if (z->nt == z->cap) {
        const int cap = z->cap ? 2 * z->cap : 4096;
        int *t = realloc(z->touched, (size_t)cap * sizeof(int));
        if (t)
            z->touched = t;
        double *a = realloc(z->sd, (size_t)cap * sizeof(double));
        if (a)
            z->sd = a;
        double *b = realloc(z->src, (size_t)cap * 3 * sizeof(double));
        if (b)
            z->src = b;
        double *f = realloc(z->phi, (size_t)cap * sizeof(double));
        if (f)
            z->phi = f;
        int *hp = realloc(z->hpos, (size_t)cap * sizeof(int));
        if (hp)
            z->hpos = hp;
        if (!t || !a || !b || !f || !hp)
            return -1;
        z->cap = cap;
    }
    if (2 * (z->nt + 1) > z->hcap) { /* at most half full: a new table */
        const int hcap = z->hcap ? 2 * z->hcap : 8192;
        int *k = malloc((size_t)hcap * sizeof(int)), *w = malloc((size_t)hcap * sizeof(int));
        if (!k || !w) {
            free(k);
            free(w);
            return -1;
        }
        free(z->hkey);
        free(z->hval);
        z->hkey = k;
        z->hval = w;
        z->hcap = hcap;
        for (int p = 0; p < hcap; ++p)
            k[p] = -1;
        for (int j = 0; j < z->nt; ++j)
            slot_put(z, z->touched[j], j);
    }
    const int j = z->nt++;
    z->touched[j] = v;
    z->sd[j] = INFINITY;
    slot_put(z, v, j);
    return j;
}

/* forget the current cell's vertices */
static void seed_reset(seeder *z)
{
    for (int j = 0; j < z->nt; ++j)
        z->hkey[z->hpos[j]] = -1;
    z->nt = 0;
}

/* the position of fine vertex v, brought up to date first where the fine
 * mesh follows the surface lazily (a distributed run: finemesh.h) */
static const double *fine_x(const ms_finemesh *fm, int v)
{
    ms_finemesh_ensure(fm, &v, 1);
    return fm->mesh.x + 3 * v;
}

static int seed_nomem(ms_err *err)
{
    return ms_err_set(err, MS_ERR_NOMEM, "out of memory seeding cells");
}

/* cell i's signed distances: the vertices of its region and of the band
 * outside it (every one of them brought up to date: fine_x) */
static int seed_region(seeder *z, int i, ms_err *err)
{
    const ms_finemesh *fm = z->c->fm;
    const ms_topo *t = &fm->topo;
    const int *owner = z->owner;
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
            const double *xv = fine_x(fm, v), *xu = fine_x(fm, u);
            double half = 0.5 * dist3(xv, xu), mid[3];
            for (int d = 0; d < 3; ++d)
                mid[d] = 0.5 * (xv[d] + xu[d]);
            for (int s = 0; s < 2; ++s) {
                int w = s ? u : v, j = slot_of(z, w);
                if (j < 0 && (j = slot_add(z, w)) < 0)
                    return seed_nomem(err);
                if (half < z->sd[j]) {
                    z->sd[j] = half;
                    memcpy(z->src + 3 * j, mid, sizeof mid);
                    if (heap_push(hp, half, j) < 0)
                        return seed_nomem(err);
                }
            }
        }
    }
    double k;
    int j;
    while (heap_pop(hp, &k, &j)) {
        if (k > z->sd[j])
            continue;
        const int v = z->touched[j];
        for (int p = t->adj_ptr[v]; p < t->adj_ptr[v + 1]; ++p) {
            int u = t->adj[p];
            /* stay inside the region, or within the band outside; never
             * cross the boundary (both sides start from it) */
            if ((owner[u] == i) != (owner[v] == i))
                continue;
            double d = dist3(fine_x(fm, u), z->src + 3 * j);
            if (owner[u] != i && d > band)
                continue;
            int ju = slot_of(z, u);
            if (ju < 0 && (ju = slot_add(z, u)) < 0)
                return seed_nomem(err);
            if (d < z->sd[ju]) {
                z->sd[ju] = d;
                memcpy(z->src + 3 * ju, z->src + 3 * j, 3 * sizeof(double));
                if (heap_push(hp, d, ju) < 0)
                    return seed_nomem(err);
            }
        }
    }
    return MS_OK;
}

/* the signed distance of local vertex j of cell i: positive inside */
static double seed_s(const seeder *z, int i, int j)
{
    return z->owner[z->touched[j]] == i ? z->sd[j] : -z->sd[j];
}

/* cell i's profile on its touched vertices: phi = tanh((s - s0)/(sqrt 2
 * eps)) with the shift s0 that gives the cell its area (full = 0: only the
 * check that the region can hold it).  The masses read are current: every
 * touched vertex was brought up to date in seed_region. */
static int seed_phi(seeder *z, int i, int full, ms_err *err)
{
    const ms_finemesh *fm = z->c->fm;
    const double eps = z->eps, area = z->area, *mass = fm->geom.mass;
    const int nt = z->nt, *touched = z->touched;
    /* bisection on the shrink distance s0 for the area; s0 may be slightly
     * negative (down to -2 eps: the cell reaches over its region's edge)
     * for regions a little smaller than the cell area (the five-fold
     * regions of N = 92 at 94 % packing) */
    double lo = -2 * eps, hi = 0;
    for (int j = 0; j < nt; ++j)
        if (z->owner[touched[j]] == i && z->sd[j] > hi)
            hi = z->sd[j];
    double a0 = 0;
    for (int j = 0; j < nt; ++j)
        a0 += mass[touched[j]] * 0.5 * (tanh((seed_s(z, i, j) + 2 * eps) / (sqrt(2) * eps)) + 1);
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
        for (int j = 0; j < nt; ++j)
            a += mass[touched[j]] * 0.5 * (tanh((seed_s(z, i, j) - s0) / (sqrt(2) * eps)) + 1);
        if (a > area)
            lo = s0;
        else
            hi = s0;
    }
    double s0 = 0.5 * (lo + hi);
    for (int j = 0; j < nt; ++j)
        z->phi[j] = tanh((seed_s(z, i, j) - s0) / (sqrt(2) * eps));
    return MS_OK;
}

static int cmp_ll(const void *a, const void *b)
{
    long long x = *(const long long *)a, y = *(const long long *)b;
    return (x > y) - (x < y);
}

/* the current cell's field as ascending vertices z->vid and values z->val */
static int cell_values(seeder *z)
{
    const int nt = z->nt;
    long long *o = realloc(z->order, (size_t)(nt ? nt : 1) * sizeof(long long));
    if (o)
        z->order = o;
    int *vid = realloc(z->vid, (size_t)(nt ? nt : 1) * sizeof(int));
    if (vid)
        z->vid = vid;
    double *val = realloc(z->val, (size_t)(nt ? nt : 1) * sizeof(double));
    if (val)
        z->val = val;
    if (!o || !vid || !val)
        return -1;
    for (int j = 0; j < nt; ++j)
        o[j] = (long long)z->touched[j] << 32 | j;
    qsort(o, (size_t)nt, sizeof *o, cmp_ll);
    for (int k = 0; k < nt; ++k) {
        vid[k] = (int)(o[k] >> 32);
        val[k] = z->phi[o[k] & 0xffffffffLL];
    }
    return 0;
}

/* cell i's field into z->vid, z->val (seed_reset afterwards) */
static int seed_cell(seeder *z, int i, ms_err *err)
{
    int rc = seed_region(z, i, err);
    if (rc >= 0)
        rc = seed_phi(z, i, 1, err);
    if (rc >= 0 && cell_values(z) < 0)
        rc = seed_nomem(err);
    return rc;
}

/* distributed runs (ms_cells_distribute_loading): cell i built as a pack */
static int seed_load(void *ctx, int i, double **pack, ms_err *err)
{
    seeder *z = ctx;
    int rc = seed_cell(z, i, err);
    if (rc >= 0)
        rc = ms_cells_pack_new(z->c, i, z->vid, z->val, z->nt, pack, err);
    seed_reset(z);
    return rc;
}

/* A ball that holds cell i's support (cells.c, build_support): the core,
 * the vertices with phi > -1 + 1e-3, dilated by margin hops, each at most
 * the longest fine edge long.  phi = tanh((s - s0)/(sqrt 2 eps)) with
 * s0 >= -2 eps (seed_phi) exceeds -1 + 1e-3 only where s > s0 - 5.374 eps
 * (atanh(0.999) = 3.8002), so the core lies among the touched vertices
 * with s > -7.5 eps. */
static void seed_ball(const seeder *z, int i, double hmax, double ball[4])
{
    const double *x = z->c->fm->mesh.x;
    double m[3] = {0, 0, 0}, r2 = 0;
    int nc = 0;
    for (int j = 0; j < z->nt; ++j)
        if (seed_s(z, i, j) > -7.5 * z->eps) {
            for (int d = 0; d < 3; ++d)
                m[d] += x[3 * z->touched[j] + d];
            nc++;
        }
    for (int d = 0; d < 3; ++d)
        m[d] /= nc > 0 ? nc : 1;
    for (int j = 0; j < z->nt; ++j) {
        if (seed_s(z, i, j) <= -7.5 * z->eps)
            continue;
        const double *p = x + 3 * z->touched[j];
        double dx = p[0] - m[0], dy = p[1] - m[1], dz = p[2] - m[2];
        r2 = fmax(r2, dx * dx + dy * dy + dz * dz);
    }
    memcpy(ball, m, sizeof m);
    ball[3] = sqrt(r2) * (1 + 1e-12) + (z->c->p.margin + 1) * hmax;
}

/* The regions (read by every rank, so in a distributed run shared by the
 * ranks of a node): owner[nv], by_owner[nv], owner_start[n + 2], and for a
 * distributed run every cell's placeholder place[5i ..] (its touched
 * vertices, a ball that holds its support). */
typedef struct regions {
    int *owner, *by_owner, *owner_start;
    double *place;
} regions;

static size_t regions_bytes(int nv, int n, size_t off[4])
{
    off[0] = 0;
    off[1] = off[0] + (size_t)nv * sizeof(int);
    off[2] = off[1] + (size_t)nv * sizeof(int);
    off[3] = (off[2] + ((size_t)n + 2) * sizeof(int) + 7) / 8 * 8;
    return off[3] + (size_t)n * 5 * sizeof(double);
}

/* multi-source Dijkstra from the snapped seeds into r->owner; the regions'
 * vertex lists (whole fine mesh: the positions must be current) */
static int find_regions(const ms_finemesh *fm, const double *pts, int n, regions *r, heap *h,
                        ms_err *err)
{
    const ms_mesh *m = &fm->mesh;
    const ms_topo *t = &fm->topo;
    const int nv = m->nv;
    int *owner = r->owner, rc = MS_OK;
    double *dist = malloc((size_t)nv * sizeof(double));
    int *snap = malloc((size_t)n * sizeof(int));
    if (!dist || !snap) {
        rc = seed_nomem(err);
        goto done;
    }
    for (int v = 0; v < nv; ++v) {
        owner[v] = -1;
        dist[v] = INFINITY;
    }
    if ((rc = ms_nearest_vertices(m, pts, n, snap, err)) < 0)
        goto done;
    h->n = 0;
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
        if (heap_push(h, 0, best) < 0) {
            rc = seed_nomem(err);
            goto done;
        }
    }
    double k;
    int v;
    while (heap_pop(h, &k, &v)) {
        if (k > dist[v])
            continue;
        for (int p = t->adj_ptr[v]; p < t->adj_ptr[v + 1]; ++p) {
            int u = t->adj[p];
            double d = k + edge_len(m, v, u);
            if (d < dist[u]) {
                dist[u] = d;
                owner[u] = owner[v];
                if (heap_push(h, d, u) < 0) {
                    rc = seed_nomem(err);
                    goto done;
                }
            }
        }
    }
    /* the vertices of each region, in increasing index (counting sort) */
    int *start = r->owner_start;
    memset(start, 0, ((size_t)n + 2) * sizeof(int));
    for (int u = 0; u < nv; ++u)
        if (owner[u] >= 0)
            start[owner[u] + 2]++;
    for (int i = 0; i < n; ++i)
        start[i + 2] += start[i + 1];
    for (int u = 0; u < nv; ++u)
        if (owner[u] >= 0)
            r->by_owner[start[owner[u] + 1]++] = u;
done:
    free(dist);
    free(snap);
    return rc;
}

/* the regions, and in a distributed run every cell's placeholder with the
 * area check of every cell, as a serial run makes it; hmax: the longest
 * fine edge */
static int scan_regions(seeder *z, const double *pts, int n, regions *r, double hmax, ms_err *err)
{
    MS_TRY(find_regions(z->c->fm, pts, n, r, &z->h, err));
    z->owner = r->owner;
    z->by_owner = r->by_owner;
    z->owner_start = r->owner_start;
    int rc = MS_OK;
    for (int i = 0; r->place && i < n && rc == MS_OK; ++i) {
        rc = seed_region(z, i, err);
        if (rc >= 0)
            rc = seed_phi(z, i, 0, err);
        if (rc >= 0) {
            r->place[5 * i] = z->nt;
            seed_ball(z, i, hmax, r->place + 5 * i + 1);
        }
        seed_reset(z);
    }
    return rc;
}

static double longest_edge(const ms_finemesh *fm)
{
    const ms_topo *t = &fm->topo;
    double hmax = 0;
    for (int v = 0; v < fm->mesh.nv; ++v)
        for (int p = t->adj_ptr[v]; p < t->adj_ptr[v + 1]; ++p)
            hmax = fmax(hmax, edge_len(&fm->mesh, v, t->adj[p]));
    return hmax;
}

static int regions_alloc(regions *r, int nv, int n, int distributed)
{
    r->owner = malloc((size_t)nv * sizeof(int));
    r->by_owner = malloc((size_t)nv * sizeof(int));
    r->owner_start = malloc(((size_t)n + 2) * sizeof(int));
    r->place = distributed ? malloc((size_t)n * 5 * sizeof(double)) : NULL;
    return r->owner && r->by_owner && r->owner_start && (r->place || !distributed) ? 0 : -1;
}

static void regions_free(regions *r)
{
    free(r->owner);
    free(r->by_owner);
    free(r->owner_start);
    free(r->place);
    memset(r, 0, sizeof *r);
}

/* A distributed run: node rank 0 scans the regions (it holds the whole fine
 * mesh: ms_finemesh_build_shared) into memory shared by the node's ranks,
 * which only read them; without such memory every rank scans for itself.
 * *block: the shared block (NULL: r is private). */
static int shared_regions(seeder *z, const double *pts, int n, regions *r, void **block,
                          size_t *bytes, ms_err *err)
{
    const ms_finemesh *fm = z->c->fm;
    const int nv = fm->mesh.nv, leader = ms_par_node_rank() == 0;
    size_t off[4];
    *bytes = regions_bytes(nv, n, off);
    *block = NULL;
    struct {
        int rc;
        double hmax;
        char msg[sizeof err->msg];
    } st;
    memset(&st, 0, sizeof st);
    if (leader) {
        ms_err e;
        st.hmax = longest_edge(fm);
        st.rc = regions_alloc(r, nv, n, 1) < 0 ? seed_nomem(&e)
                                                : scan_regions(z, pts, n, r, st.hmax, &e);
        if (st.rc < 0)
            memcpy(st.msg, e.msg, sizeof st.msg);
    }
    if (ms_par_node_size() > 1)
        ms_par_node_bcast(&st, sizeof st);
    if (st.rc < 0) {
        regions_free(r);
        return ms_err_set(err, st.rc, "%s", st.msg);
    }
    char *b = ms_par_node_size() > 1 ? ms_par_node_alloc(*bytes) : NULL;
    if (b) {
        if (leader) {
            memcpy(b + off[0], r->owner, (size_t)nv * sizeof(int));
            memcpy(b + off[1], r->by_owner, (size_t)nv * sizeof(int));
            memcpy(b + off[2], r->owner_start, ((size_t)n + 2) * sizeof(int));
            memcpy(b + off[3], r->place, (size_t)n * 5 * sizeof(double));
            regions_free(r);
        }
        ms_par_node_publish(b, *bytes);
        r->owner = (int *)(b + off[0]);
        r->by_owner = (int *)(b + off[1]);
        r->owner_start = (int *)(b + off[2]);
        r->place = (double *)(b + off[3]);
        z->owner = r->owner;
        z->by_owner = r->by_owner;
        z->owner_start = r->owner_start;
        *block = b;
        return MS_OK;
    }
    if (leader)
        return MS_OK;
    /* a copy per rank: the whole fine mesh current first */
    ms_finemesh_ensure_range(fm, 0, nv);
    if (regions_alloc(r, nv, n, 1) < 0)
        return seed_nomem(err);
    return scan_regions(z, pts, n, r, st.hmax, err);
}

int ms_cells_seed_voronoi(ms_cells *c, const double *pts, int n, double area, ms_err *err)
{
    const ms_finemesh *fm = c->fm;
    const int nv = fm->mesh.nv;
    if (n < 1 || !(area > 0))
        return ms_err_set(err, MS_ERR_ARG, "need at least one cell and a positive cell area");
    const int distributed = ms_par_size() > 1;
    seeder z;
    memset(&z, 0, sizeof z);
    z.c = c;
    z.area = area;
    z.eps = c->p.eps;
    z.band = 12 * c->p.eps;
    regions r = {0};
    void *block = NULL;
    size_t bytes = 0;
    int rc;
    if (!distributed) {
        /* one cell at a time: signed distance to its region's boundary,
         * then the profile */
        rc = regions_alloc(&r, nv, n, 0) < 0 ? seed_nomem(err) : scan_regions(&z, pts, n, &r, 0, err);
        for (int i = 0; i < n && rc == MS_OK; ++i) {
            rc = seed_cell(&z, i, err);
            if (rc >= 0)
                rc = ms_cells_add_values(c, z.vid, z.val, z.nt, err);
            seed_reset(&z);
        }
        regions_free(&r);
        seeder_free(&z);
        return rc;
    }
    /* A distributed run builds only the cells each rank needs: every cell
     * first as a placeholder (its seed point for the centre, its touched
     * vertices for the size, a ball that holds its support for the halo;
     * the area check of every cell, as a serial run makes it), then the
     * distribution builds each rank's own cells and their halo (seed_load,
     * which brings up to date only the fine vertices it reads), and the
     * owners' values replace the estimates (ms_cells_share_values). */
    rc = shared_regions(&z, pts, n, &r, &block, &bytes, err);
    for (int i = 0; i < n && rc == MS_OK; ++i) {
        ms_cell_packed v;
        memset(&v, 0, sizeof v);
        v.index = i;
        v.n = (int)r.place[5 * i];
        memcpy(v.com, pts + 3 * i, sizeof v.com);
        rc = ms_cells_add_absent(c, &v, r.place + 5 * i + 1, err);
    }
    rc = ms_par_agree(rc, err); /* the same verdict on every rank */
    if (rc >= 0)
        rc = ms_cells_distribute_loading(c, seed_load, &z, err);
    if (rc >= 0)
        rc = ms_cells_share_values(c, err);
    if (block)
        ms_par_node_free(block, bytes);
    else
        regions_free(&r);
    seeder_free(&z);
    return rc;
}
