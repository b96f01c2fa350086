/*
 * Zero level sets of P1 fields by marching triangles (see contour.h).
 *
 * ---- Segments ---------------------------------------------------------------
 * Signs: s_v = + if f_v >= 0, - if f_v < 0 (f == 0 is f + epsilon).  A
 * triangle (v0, v1, v2), counter-clockwise from outside, is cut iff its
 * corners do not share one sign; then exactly one corner v_i has the odd
 * sign and {f = 0} crosses its two edges (v_{i-1}, v_i) and (v_i, v_{i+1})
 * (indices mod 3).  With P(e) the crossing on edge e the segment is
 *     P(v_i, v_{i+1}) -> P(v_{i-1}, v_i)   if v_i is the lone +,
 *     P(v_{i-1}, v_i) -> P(v_i, v_{i+1})   if v_i is the lone -,
 * which keeps {f > 0} on the left seen from outside (in the triangle the
 * interior is on the left of v_i -> v_{i+1}; e.g. v = (0,0), (1,0), (0,1),
 * lone + at v0: (1/2, 0) -> (0, 1/2) has v0 on its left).
 *
 * ---- Crossing points --------------------------------------------------------
 * On the edge {a, b}, a < b (mesh vertex ids), with f_a, f_b of opposite
 * signs:  t = f_a / (f_a - f_b) in [0, 1],  P = (1 - t) x_a + t x_b.
 * The formula only sees the ordered edge, so the two triangles of an edge
 * produce bit-identical points; t = 0 / 1 (a vertex with f == 0) gives x_a /
 * x_b exactly.
 *
 * ---- Chaining ---------------------------------------------------------------
 * With consistently oriented triangles a segment that ends on edge e is
 * continued by the segment of the neighbouring triangle that starts on e.
 * Segments are keyed by their start edge (key a * nv + b), sorted, and each
 * end edge is looked up by bisection: O(S log S) for S segments.  Two
 * segments starting (or ending) on the same edge mean a non-manifold edge or
 * inconsistently oriented triangles: MS_ERR_MESH.  Chains are first grown
 * from segments without predecessor (open: they start and end on edges of
 * only one triangle of the set), the remaining segments form disjoint
 * cycles (closed loops).  A closed loop of S segments has S points (the
 * start points), an open chain S + 1.
 *
 * ---- Degenerate cases -------------------------------------------------------
 * Where the level set runs through a vertex with f == 0, consecutive
 * segments can have coincident end points; exact duplicates of the previous
 * point are dropped (first point kept).  A loop with fewer than 3 distinct
 * points (e.g. an isolated vertex with f == 0 among negative ones: a loop
 * of zero length around it) and an open chain with fewer than 2 are
 * dropped and counted in ndropped.
 *
 * ---- Normals ----------------------------------------------------------------
 * With vertex normals n_v given: n(P) = normalise((1 - t) n_a + t n_b).
 * Without (or where that sum vanishes): the normalised sum of the unit
 * normals of the (one or two) triangles of the chain that meet at P.
 */
#include "contour.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "status.h"

typedef struct ct_seg {
    int a[2], b[2];  /* start (0) and end (1) edge, a < b */
    double t[2];     /* crossing parameters */
    int face;        /* mesh triangle id */
} ct_seg;

typedef struct ct_key {
    long long key;
    int seg;
} ct_key;

static int ct_cmp_key(const void *p, const void *q)
{
    long long x = ((const ct_key *)p)->key, y = ((const ct_key *)q)->key;
    return (x > y) - (x < y);
}

/* index of key in sorted keys[0..n-1], -1 if absent */
static int ct_find(const ct_key *keys, int n, long long key)
{
    int lo = 0, hi = n - 1;
    while (lo <= hi) {
        int mid = lo + (hi - lo) / 2;
        if (keys[mid].key < key)
            lo = mid + 1;
        else if (keys[mid].key > key)
            hi = mid - 1;
        else
            return mid;
    }
    return -1;
}

/* crossing on the edge between mesh vertices u, v with values fu, fv of
 * opposite signs: ordered edge (a, b) and parameter t */
static void ct_cross(int u, int v, double fu, double fv, int *a, int *b, double *t)
{
    if (u > v) {
        int ti = u;
        u = v;
        v = ti;
        double tf = fu;
        fu = fv;
        fv = tf;
    }
    *a = u;
    *b = v;
    *t = fu / (fu - fv);
}

static void ct_face_normal(const double *x, const int *tri, int face, double n[3])
{
    const int *q = tri + 3 * face;
    const double *p0 = x + 3 * q[0], *p1 = x + 3 * q[1], *p2 = x + 3 * q[2];
    double e1[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
    double e2[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (l > 0)
        for (int d = 0; d < 3; ++d)
            n[d] /= l;
}

/* normalise n in place; returns 0 if it is (numerically) zero */
static int ct_normalise(double n[3])
{
    double l = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(l > 1e-300))
        return 0;
    for (int d = 0; d < 3; ++d)
        n[d] /= l;
    return 1;
}

void ms_contour_free(ms_contour *c)
{
    if (!c)
        return;
    free(c->ptr);
    free(c->closed);
    free(c->x);
    free(c->normal);
    free(c->edge);
    free(c->t);
    memset(c, 0, sizeof *c);
}

/*
 * Core of both extractors: subset triangles tid (NULL: all nt triangles),
 * local field indices ltri (NULL: the mesh vertex ids, field fl[nv]).
 */
static int ct_extract(int nv, const double *x, int nt, const int *tri, const double *normal,
                      int nsub, const int *tid, const int *ltri, int nloc, const double *fl,
                      ms_contour *out, ms_err *err)
{
    int rc = MS_OK;
    ct_seg *seg = NULL;
    ct_key *keys = NULL;
    int *next = NULL, *hasprev = NULL, *done = NULL, *chain = NULL;
    ms_contour c = {0};

    /* ---- validate and cut the triangles ---- */
    for (int k = 0; k < nsub; ++k) {
        int face = tid ? tid[k] : k;
        if (face < 0 || face >= nt)
            return ms_err_set(err, MS_ERR_ARG, "contour: subset triangle %d has id %d outside [0, %d)",
                              k, face, nt);
        for (int a = 0; a < 3; ++a) {
            int v = tri[3 * face + a];
            int l = ltri ? ltri[3 * k + a] : v;
            if (v < 0 || v >= nv)
                return ms_err_set(err, MS_ERR_ARG,
                                  "contour: triangle %d has vertex index %d outside [0, %d)", face,
                                  v, nv);
            if (l < 0 || l >= nloc)
                return ms_err_set(err, MS_ERR_ARG,
                                  "contour: local index %d of subset triangle %d outside [0, %d)",
                                  l, k, nloc);
            if (!isfinite(fl[l]))
                return ms_err_set(err, MS_ERR_NUMERIC,
                                  "contour: field value at vertex %d is not finite (%g)", v, fl[l]);
            if (!isfinite(x[3 * v]) || !isfinite(x[3 * v + 1]) || !isfinite(x[3 * v + 2]))
                return ms_err_set(err, MS_ERR_NUMERIC,
                                  "contour: position of vertex %d is not finite", v);
        }
    }
    seg = malloc((size_t)(nsub > 0 ? nsub : 1) * sizeof *seg);
    if (!seg)
        return ms_err_set(err, MS_ERR_NOMEM, "contour: out of memory for %d segments", nsub);
    int ns = 0;
    for (int k = 0; k < nsub; ++k) {
        int face = tid ? tid[k] : k;
        const int *q = tri + 3 * face;
        double g[3];
        int npos = 0;
        for (int a = 0; a < 3; ++a) {
            g[a] = fl[ltri ? ltri[3 * k + a] : q[a]];
            npos += g[a] >= 0;
        }
        if (npos == 0 || npos == 3)
            continue;
        int i = 0; /* the corner with the odd sign */
        for (int a = 0; a < 3; ++a)
            if ((g[a] >= 0) == (npos == 1))
                i = a;
        int ip = (i + 1) % 3, im = (i + 2) % 3;
        ct_seg *s = &seg[ns++];
        int first = npos == 1 ? 0 : 1; /* which end lies on (v_i, v_{i+1}) */
        ct_cross(q[i], q[ip], g[i], g[ip], &s->a[first], &s->b[first], &s->t[first]);
        ct_cross(q[im], q[i], g[im], g[i], &s->a[1 - first], &s->b[1 - first], &s->t[1 - first]);
        s->face = face;
    }

    /* ---- chain ---- */
    size_t nsz = (size_t)(ns > 0 ? ns : 1);
    keys = malloc(nsz * sizeof *keys);
    next = malloc(nsz * sizeof(int));
    hasprev = calloc(nsz, sizeof(int));
    done = calloc(nsz, sizeof(int));
    chain = malloc(nsz * sizeof(int));
    c.ptr = malloc((nsz + 1) * sizeof(int));
    c.closed = malloc(nsz * sizeof(int));
    c.x = malloc(2 * nsz * 3 * sizeof(double));
    c.normal = malloc(2 * nsz * 3 * sizeof(double));
    c.edge = malloc(2 * nsz * 2 * sizeof(int));
    c.t = malloc(2 * nsz * sizeof(double));
    if (!keys || !next || !hasprev || !done || !chain || !c.ptr || !c.closed || !c.x ||
        !c.normal || !c.edge || !c.t) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "contour: out of memory for %d segments", ns);
        goto done;
    }
    for (int s = 0; s < ns; ++s) {
        keys[s].key = (long long)seg[s].a[0] * nv + seg[s].b[0];
        keys[s].seg = s;
    }
    qsort(keys, (size_t)ns, sizeof *keys, ct_cmp_key);
    for (int s = 0; s + 1 < ns; ++s)
        if (keys[s].key == keys[s + 1].key) {
            const ct_seg *q = &seg[keys[s].seg];
            rc = ms_err_set(err, MS_ERR_MESH,
                            "contour: the level set leaves two triangles (%d, %d) through edge "
                            "(%d, %d) in the same direction: the triangles are not consistently "
                            "oriented or the edge is non-manifold",
                            q->face, seg[keys[s + 1].seg].face, q->a[0], q->b[0]);
            goto done;
        }
    for (int s = 0; s < ns; ++s) {
        int j = ct_find(keys, ns, (long long)seg[s].a[1] * nv + seg[s].b[1]);
        next[s] = j < 0 ? -1 : keys[j].seg;
        if (j >= 0) {
            if (hasprev[next[s]]) {
                rc = ms_err_set(err, MS_ERR_MESH,
                                "contour: the level set enters triangle %d through edge (%d, %d) "
                                "from two triangles: the edge is non-manifold",
                                seg[next[s]].face, seg[s].a[1], seg[s].b[1]);
                goto done;
            }
            hasprev[next[s]] = 1;
        }
    }
    c.ptr[0] = 0;
    int np = 0;
    for (int pass = 0; pass < 2; ++pass) {
        for (int s0 = 0; s0 < ns; ++s0) {
            if (done[s0] || (pass == 0 && hasprev[s0]))
                continue;
            int isclosed = pass == 1, m = 0;
            for (int s = s0; s >= 0 && !done[s]; s = next[s]) {
                done[s] = 1;
                chain[m++] = s;
            }
            if (isclosed && next[chain[m - 1]] != s0) {
                rc = ms_err_set(err, MS_ERR_INTERNAL, "contour: a cycle of segments did not close");
                goto done;
            }
            /* raw points: start of every segment, plus the end of the last if open */
            int start = np, npts = isclosed ? m : m + 1;
            for (int j = 0; j < npts; ++j) {
                const ct_seg *s = &seg[chain[j < m ? j : m - 1]];
                int e = j < m ? 0 : 1;
                int a = s->a[e], b = s->b[e];
                double t = s->t[e], p[3], n[3] = {0, 0, 0};
                for (int d = 0; d < 3; ++d)
                    p[d] = (1 - t) * x[3 * a + d] + t * x[3 * b + d];
                if (np > start && p[0] == c.x[3 * (np - 1)] && p[1] == c.x[3 * (np - 1) + 1] &&
                    p[2] == c.x[3 * (np - 1) + 2])
                    continue; /* duplicate of the previous point */
                int have = 0;
                if (normal) {
                    for (int d = 0; d < 3; ++d)
                        n[d] = (1 - t) * normal[3 * a + d] + t * normal[3 * b + d];
                    have = ct_normalise(n);
                }
                if (!have) {
                    /* triangles of the segments meeting at this point */
                    int fa = -1, fb = -1;
                    if (j < m)
                        fa = s->face;
                    if (j > 0)
                        fb = seg[chain[j - 1]].face;
                    else if (isclosed)
                        fb = seg[chain[m - 1]].face;
                    double na[3] = {0, 0, 0}, nb[3] = {0, 0, 0};
                    if (fa >= 0)
                        ct_face_normal(x, tri, fa, na);
                    if (fb >= 0)
                        ct_face_normal(x, tri, fb, nb);
                    for (int d = 0; d < 3; ++d)
                        n[d] = na[d] + nb[d];
                    if (!ct_normalise(n)) {
                        n[0] = na[0];
                        n[1] = na[1];
                        n[2] = na[2];
                    }
                }
                for (int d = 0; d < 3; ++d) {
                    c.x[3 * np + d] = p[d];
                    c.normal[3 * np + d] = n[d];
                }
                c.edge[2 * np] = a;
                c.edge[2 * np + 1] = b;
                c.t[np] = t;
                np++;
            }
            if (isclosed)
                while (np - start > 1 && c.x[3 * (np - 1)] == c.x[3 * start] &&
                       c.x[3 * (np - 1) + 1] == c.x[3 * start + 1] &&
                       c.x[3 * (np - 1) + 2] == c.x[3 * start + 2])
                    np--;
            if (np - start < (isclosed ? 3 : 2)) {
                np = start;
                c.ndropped++;
                continue;
            }
            c.closed[c.nchain] = isclosed;
            c.ptr[++c.nchain] = np;
            if (isclosed)
                c.nclosed++;
            else
                c.nopen++;
        }
    }
    *out = c;
    memset(&c, 0, sizeof c);
    rc = out->nopen > 0 ? MS_WARN_CONTOUR_OPEN : MS_OK;
    if (rc == MS_WARN_CONTOUR_OPEN)
        ms_err_set(err, MS_WARN_CONTOUR_OPEN,
                   "contour: %d of %d chains are open (the level set reaches the border of the "
                   "triangle set)",
                   out->nopen, out->nchain);
    else
        ms_err_clear(err);
done:
    ms_contour_free(&c);
    free(seg);
    free(keys);
    free(next);
    free(hasprev);
    free(done);
    free(chain);
    return rc;
}

int ms_contour_extract(int nv, const double *x, int nt, const int *tri, const double *normal,
                       const double *f, ms_contour *out, ms_err *err)
{
    if (out)
        memset(out, 0, sizeof *out);
    if (!out || !x || !tri || !f)
        return ms_err_set(err, MS_ERR_ARG, "contour: NULL argument (out, x, tri or f)");
    if (nv < 1 || nt < 1)
        return ms_err_set(err, MS_ERR_ARG, "contour: empty mesh (nv = %d, nt = %d)", nv, nt);
    return ct_extract(nv, x, nt, tri, normal, nt, NULL, NULL, nv, f, out, err);
}

int ms_contour_extract_subset(int nv, const double *x, int nt, const int *tri,
                              const double *normal, int nsub, const int *tid, const int *ltri,
                              int nloc, const double *fl, ms_contour *out, ms_err *err)
{
    if (out)
        memset(out, 0, sizeof *out);
    if (!out || !x || !tri)
        return ms_err_set(err, MS_ERR_ARG, "contour: NULL argument (out, x or tri)");
    if (nv < 1 || nt < 1)
        return ms_err_set(err, MS_ERR_ARG, "contour: empty mesh (nv = %d, nt = %d)", nv, nt);
    if (nsub < 0 || nloc < 0)
        return ms_err_set(err, MS_ERR_ARG, "contour: negative subset size (nsub = %d, nloc = %d)",
                          nsub, nloc);
    if (nsub > 0 && (!tid || !ltri || !fl))
        return ms_err_set(err, MS_ERR_ARG, "contour: NULL subset argument (tid, ltri or fl)");
    return ct_extract(nv, x, nt, tri, normal, nsub, tid, ltri, nloc, fl, out, err);
}

int ms_contour_smooth(ms_contour *c, int window, ms_err *err)
{
    if (!c)
        return ms_err_set(err, MS_ERR_ARG, "contour smoothing: NULL contour");
    if (window < 1 || window % 2 == 0)
        return ms_err_set(err, MS_ERR_ARG, "contour smoothing: window %d is not odd and >= 1",
                          window);
    if (window == 1 || c->nchain == 0)
        return MS_OK;
    int maxn = 0;
    for (int k = 0; k < c->nchain; ++k)
        if (c->ptr[k + 1] - c->ptr[k] > maxn)
            maxn = c->ptr[k + 1] - c->ptr[k];
    double *tmp = malloc((size_t)maxn * 6 * sizeof(double));
    if (!tmp)
        return ms_err_set(err, MS_ERR_NOMEM, "contour smoothing: out of memory");
    const int half = window / 2;
    for (int k = 0; k < c->nchain; ++k) {
        int n = c->ptr[k + 1] - c->ptr[k];
        double *px = c->x + 3 * c->ptr[k], *pn = c->normal + 3 * c->ptr[k];
        if (c->closed[k] && n <= window)
            continue;
        for (int i = 0; i < n; ++i) {
            int h = half;
            if (!c->closed[k]) {
                if (h > i)
                    h = i;
                if (h > n - 1 - i)
                    h = n - 1 - i;
            }
            double sx[3] = {0, 0, 0}, sn[3] = {0, 0, 0};
            for (int j = -h; j <= h; ++j) {
                int q = ((i + j) % n + n) % n;
                for (int d = 0; d < 3; ++d) {
                    sx[d] += px[3 * q + d];
                    sn[d] += pn[3 * q + d];
                }
            }
            double w = 1.0 / (2 * h + 1);
            for (int d = 0; d < 3; ++d)
                tmp[6 * i + d] = sx[d] * w;
            if (!ct_normalise(sn))
                for (int d = 0; d < 3; ++d)
                    sn[d] = pn[3 * i + d];
            for (int d = 0; d < 3; ++d)
                tmp[6 * i + 3 + d] = sn[d];
        }
        for (int i = 0; i < n; ++i)
            for (int d = 0; d < 3; ++d) {
                px[3 * i + d] = tmp[6 * i + d];
                pn[3 * i + d] = tmp[6 * i + 3 + d];
            }
    }
    free(tmp);
    return MS_OK;
}

double ms_contour_length(const ms_contour *c, int k)
{
    if (!c || k < 0 || k >= c->nchain)
        return 0.0;
    int n = c->ptr[k + 1] - c->ptr[k];
    const double *p = c->x + 3 * c->ptr[k];
    double len = 0.0;
    int nseg = c->closed[k] ? n : n - 1;
    for (int i = 0; i < nseg; ++i) {
        const double *a = p + 3 * i, *b = p + 3 * ((i + 1) % n);
        double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
        len += sqrt(dx * dx + dy * dy + dz * dz);
    }
    return len;
}
