/*
 * Triangle meshes: icosphere construction, edge topology and validation.
 *
 * Icosphere of level L: the regular icosahedron with vertices
 * (0, +-1, +-phi), (+-1, +-phi, 0), (+-phi, 0, +-1), normalised, subdivided
 * L times (each triangle into four through its edge midpoints, midpoints
 * pushed back to the sphere after every level).  It has 10*4^L + 2 vertices
 * and 20*4^L faces and is mirror-symmetric in the three coordinate planes,
 * which the surface flow preserves up to round-off.
 *
 * Edges are found by sorting the 3*nf half-edges by their (min, max) vertex
 * pair: O(nf log nf), no hashing, deterministic numbering.
 */
#include "mesh.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "status.h"

int ms_mesh_alloc(ms_mesh *m, int nv, int nf)
{
    memset(m, 0, sizeof *m);
    if (nv < 0 || nf < 0)
        return MS_ERR_ARG;
    m->x = malloc((size_t)(nv > 0 ? nv : 1) * 3 * sizeof(double));
    m->f = malloc((size_t)(nf > 0 ? nf : 1) * 3 * sizeof(int));
    if (!m->x || !m->f) {
        free(m->x);
        free(m->f);
        memset(m, 0, sizeof *m);
        return MS_ERR_NOMEM;
    }
    m->nv = nv;
    m->nf = nf;
    return MS_OK;
}

void ms_mesh_free(ms_mesh *m)
{
    if (!m)
        return;
    free(m->x);
    free(m->f);
    memset(m, 0, sizeof *m);
}

int ms_mesh_copy(ms_mesh *dst, const ms_mesh *src)
{
    MS_TRY(ms_mesh_alloc(dst, src->nv, src->nf));
    memcpy(dst->x, src->x, (size_t)src->nv * 3 * sizeof(double));
    memcpy(dst->f, src->f, (size_t)src->nf * 3 * sizeof(int));
    return MS_OK;
}

double ms_mesh_volume(const ms_mesh *m)
{
    double v = 0.0;
    for (int t = 0; t < m->nf; ++t) {
        const double *a = m->x + 3 * m->f[3 * t], *b = m->x + 3 * m->f[3 * t + 1],
                     *c = m->x + 3 * m->f[3 * t + 2];
        v += a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) +
             a[2] * (b[0] * c[1] - b[1] * c[0]);
    }
    return v / 6.0;
}

static double tri_area(const double *a, const double *b, const double *c)
{
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double n0 = u[1] * w[2] - u[2] * w[1], n1 = u[2] * w[0] - u[0] * w[2],
           n2 = u[0] * w[1] - u[1] * w[0];
    return 0.5 * sqrt(n0 * n0 + n1 * n1 + n2 * n2);
}

double ms_mesh_area(const ms_mesh *m)
{
    double s = 0.0;
    for (int t = 0; t < m->nf; ++t)
        s += tri_area(m->x + 3 * m->f[3 * t], m->x + 3 * m->f[3 * t + 1],
                      m->x + 3 * m->f[3 * t + 2]);
    return s;
}

/* ---- topology ------------------------------------------------------------ */

typedef struct half {
    int a, b;  /* a < b */
    int face;  /* face index */
    int side;  /* k: side (f[k], f[k+1]) */
} half;

static int half_cmp(const void *p, const void *q)
{
    const half *x = p, *y = q;
    if (x->a != y->a)
        return x->a < y->a ? -1 : 1;
    if (x->b != y->b)
        return x->b < y->b ? -1 : 1;
    if (x->face != y->face)
        return x->face < y->face ? -1 : 1;
    return 0;
}

static int int_cmp(const void *p, const void *q)
{
    int x = *(const int *)p, y = *(const int *)q;
    return (x > y) - (x < y);
}

void ms_topo_free(ms_topo *t)
{
    if (!t)
        return;
    free(t->edge);
    free(t->face_edge);
    free(t->edge_face);
    free(t->adj_ptr);
    free(t->adj);
    memset(t, 0, sizeof *t);
}

void ms_vertex_faces(int nv, const int *f, int nf, int *ptr, int *at)
{
    for (int i = 0; i < 3 * nf; ++i)
        ptr[f[i] + 1]++;
    for (int v = 0; v < nv; ++v)
        ptr[v + 1] += ptr[v];
    for (int i = 0; i < 3 * nf; ++i) /* ptr[v] is v's fill position meanwhile */
        at[ptr[f[i]]++] = i / 3;
    for (int v = nv; v > 0; --v) /* ... and ends at v's end: shift back */
        ptr[v] = ptr[v - 1];
    ptr[0] = 0;
}

int ms_topo_build(ms_topo *t, const ms_mesh *m, ms_err *err)
{
    memset(t, 0, sizeof *t);
    const int nf = m->nf, nv = m->nv;
    for (int i = 0; i < 3 * nf; ++i)
        if (m->f[i] < 0 || m->f[i] >= nv)
            return ms_err_set(err, MS_ERR_MESH, "face %d refers to vertex %d (mesh has %d)",
                              i / 3, m->f[i], nv);
    half *h = malloc((size_t)(3 * nf > 0 ? 3 * nf : 1) * sizeof *h);
    if (!h)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory building mesh topology");
    for (int f = 0; f < nf; ++f)
        for (int k = 0; k < 3; ++k) {
            int u = m->f[3 * f + k], v = m->f[3 * f + (k + 1) % 3];
            half *e = &h[3 * f + k];
            e->a = u < v ? u : v;
            e->b = u < v ? v : u;
            e->face = f;
            e->side = k;
        }
    qsort(h, (size_t)(3 * nf), sizeof *h, half_cmp);
    int ne = 0;
    for (int i = 0; i < 3 * nf; ++i)
        if (i == 0 || h[i].a != h[i - 1].a || h[i].b != h[i - 1].b)
            ne++;
    int rc = MS_OK;
    t->nv = nv;
    t->nf = nf;
    t->ne = ne;
    t->edge = malloc((size_t)(ne > 0 ? ne : 1) * 2 * sizeof(int));
    t->edge_face = malloc((size_t)(ne > 0 ? ne : 1) * 2 * sizeof(int));
    t->face_edge = malloc((size_t)(nf > 0 ? nf : 1) * 3 * sizeof(int));
    t->adj_ptr = calloc((size_t)nv + 1, sizeof(int));
    if (!t->edge || !t->edge_face || !t->face_edge || !t->adj_ptr) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory building mesh topology");
        goto done;
    }
    int e = -1, count = 0;
    for (int i = 0; i < 3 * nf; ++i) {
        if (i == 0 || h[i].a != h[i - 1].a || h[i].b != h[i - 1].b) {
            e++;
            count = 0;
            t->edge[2 * e] = h[i].a;
            t->edge[2 * e + 1] = h[i].b;
            t->edge_face[2 * e] = t->edge_face[2 * e + 1] = -1;
        }
        if (count >= 2) {
            rc = ms_err_set(err, MS_ERR_MESH,
                            "non-manifold edge (%d, %d): shared by more than two faces",
                            h[i].a, h[i].b);
            goto done;
        }
        t->edge_face[2 * e + count++] = h[i].face;
        t->face_edge[3 * h[i].face + h[i].side] = e;
    }
    /* vertex adjacency incl. self: degree from edges */
    for (int k = 0; k < ne; ++k) {
        t->adj_ptr[t->edge[2 * k] + 1]++;
        t->adj_ptr[t->edge[2 * k + 1] + 1]++;
    }
    for (int v = 0; v < nv; ++v)
        t->adj_ptr[v + 1] += t->adj_ptr[v] + 1;
    t->adj = malloc((size_t)(t->adj_ptr[nv] > 0 ? t->adj_ptr[nv] : 1) * sizeof(int));
    if (!t->adj) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory building mesh topology");
        goto done;
    }
    {
        int *fill = malloc((size_t)(nv > 0 ? nv : 1) * sizeof(int));
        if (!fill) {
            rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory building mesh topology");
            goto done;
        }
        for (int v = 0; v < nv; ++v) {
            fill[v] = t->adj_ptr[v];
            t->adj[fill[v]++] = v;
        }
        for (int k = 0; k < ne; ++k) {
            int a = t->edge[2 * k], b = t->edge[2 * k + 1];
            t->adj[fill[a]++] = b;
            t->adj[fill[b]++] = a;
        }
        for (int v = 0; v < nv; ++v)
            qsort(t->adj + t->adj_ptr[v], (size_t)(t->adj_ptr[v + 1] - t->adj_ptr[v]),
                  sizeof(int), int_cmp);
        free(fill);
    }
done:
    free(h);
    if (rc < 0)
        ms_topo_free(t);
    return rc;
}

/* ---- subdivision and icosphere ------------------------------------------ */

int ms_mesh_subdivide(ms_mesh *out, const ms_mesh *in, double radius, ms_err *err)
{
    ms_topo t;
    memset(out, 0, sizeof *out);
    MS_TRY(ms_topo_build(&t, in, err));
    int64_t nv = (int64_t)in->nv + t.ne, nf = 4 * (int64_t)in->nf;
    if (nv > INT32_MAX / 4 || nf > INT32_MAX / 4) {
        ms_topo_free(&t);
        return ms_err_set(err, MS_ERR_ARG, "subdivided mesh would be too large (%lld faces)",
                          (long long)nf);
    }
    if (ms_mesh_alloc(out, (int)nv, (int)nf) < 0) {
        ms_topo_free(&t);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory subdividing mesh");
    }
    memcpy(out->x, in->x, (size_t)in->nv * 3 * sizeof(double));
    for (int e = 0; e < t.ne; ++e) {
        const double *a = in->x + 3 * t.edge[2 * e], *b = in->x + 3 * t.edge[2 * e + 1];
        double *p = out->x + 3 * (in->nv + e);
        for (int k = 0; k < 3; ++k)
            p[k] = 0.5 * (a[k] + b[k]);
    }
    for (int f = 0; f < in->nf; ++f) {
        int v0 = in->f[3 * f], v1 = in->f[3 * f + 1], v2 = in->f[3 * f + 2];
        int m01 = in->nv + t.face_edge[3 * f], m12 = in->nv + t.face_edge[3 * f + 1],
            m20 = in->nv + t.face_edge[3 * f + 2];
        int quad[4][3] = {{v0, m01, m20}, {v1, m12, m01}, {v2, m20, m12}, {m01, m12, m20}};
        memcpy(out->f + 12 * f, quad, sizeof quad);
    }
    if (radius > 0)
        for (int v = 0; v < out->nv; ++v) {
            double *p = out->x + 3 * v;
            double r = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
            for (int k = 0; k < 3; ++k)
                p[k] *= radius / r;
        }
    ms_topo_free(&t);
    return MS_OK;
}

int ms_mesh_icosphere(ms_mesh *m, int level, double radius, ms_err *err)
{
    memset(m, 0, sizeof *m);
    if (level < 0 || level > 7)
        return ms_err_set(err, MS_ERR_ARG, "icosphere level %d out of range 0..7", level);
    if (!(radius > 0) || !isfinite(radius))
        return ms_err_set(err, MS_ERR_ARG, "icosphere radius %g must be positive", radius);
    const double p = 0.5 * (1.0 + sqrt(5.0));
    static const int faces[20][3] = {
        {0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
        {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
        {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
        {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    const double verts[12][3] = {{-1, p, 0}, {1, p, 0}, {-1, -p, 0}, {1, -p, 0},
                                 {0, -1, p}, {0, 1, p}, {0, -1, -p}, {0, 1, -p},
                                 {p, 0, -1}, {p, 0, 1}, {-p, 0, -1}, {-p, 0, 1}};
    MS_TRY(ms_mesh_alloc(m, 12, 20));
    for (int v = 0; v < 12; ++v) {
        double r = sqrt(1.0 + p * p);
        for (int k = 0; k < 3; ++k)
            m->x[3 * v + k] = radius * verts[v][k] / r;
    }
    for (int f = 0; f < 20; ++f) {
        /* orient outward: normal . centroid > 0 */
        const double *a = verts[faces[f][0]], *b = verts[faces[f][1]], *c = verts[faces[f][2]];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double n[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                       u[0] * w[1] - u[1] * w[0]};
        double d = n[0] * (a[0] + b[0] + c[0]) + n[1] * (a[1] + b[1] + c[1]) +
                   n[2] * (a[2] + b[2] + c[2]);
        m->f[3 * f] = faces[f][0];
        m->f[3 * f + 1] = d > 0 ? faces[f][1] : faces[f][2];
        m->f[3 * f + 2] = d > 0 ? faces[f][2] : faces[f][1];
    }
    for (int l = 0; l < level; ++l) {
        ms_mesh fine;
        int rc = ms_mesh_subdivide(&fine, m, radius, err);
        ms_mesh_free(m);
        if (rc < 0)
            return rc;
        *m = fine;
    }
    return MS_OK;
}

/* ---- validation ------------------------------------------------------------ */

int ms_mesh_validate(const ms_mesh *m, ms_err *err)
{
    if (!m || m->nv < 4 || m->nf < 4 || !m->x || !m->f)
        return ms_err_set(err, MS_ERR_MESH,
                          "mesh too small to be closed (%d vertices, %d faces)", m ? m->nv : 0,
                          m ? m->nf : 0);
    for (int i = 0; i < 3 * m->nv; ++i)
        if (!isfinite(m->x[i]))
            return ms_err_set(err, MS_ERR_MESH, "vertex %d has a non-finite coordinate", i / 3);
    for (int f = 0; f < m->nf; ++f) {
        const int *q = m->f + 3 * f;
        for (int k = 0; k < 3; ++k)
            if (q[k] < 0 || q[k] >= m->nv)
                return ms_err_set(err, MS_ERR_MESH, "face %d refers to vertex %d (mesh has %d)",
                                  f, q[k], m->nv);
        if (q[0] == q[1] || q[1] == q[2] || q[0] == q[2])
            return ms_err_set(err, MS_ERR_MESH, "face %d repeats a vertex (%d %d %d)", f, q[0],
                              q[1], q[2]);
    }
    ms_topo t;
    MS_TRY(ms_topo_build(&t, m, err));
    int rc = MS_OK;
    /* closed and consistently oriented: each edge has two faces that traverse
     * it in opposite directions */
    for (int e = 0; e < t.ne && rc == MS_OK; ++e) {
        int a = t.edge[2 * e], b = t.edge[2 * e + 1];
        if (t.edge_face[2 * e + 1] < 0) {
            rc = ms_err_set(err, MS_ERR_MESH,
                            "open mesh: edge (%d, %d) belongs to only one face (%d)", a, b,
                            t.edge_face[2 * e]);
            break;
        }
        int dir[2];
        for (int s = 0; s < 2; ++s) {
            int f = t.edge_face[2 * e + s];
            dir[s] = 0;
            for (int k = 0; k < 3; ++k)
                if (m->f[3 * f + k] == a && m->f[3 * f + (k + 1) % 3] == b)
                    dir[s] = 1;
        }
        if (dir[0] == dir[1])
            rc = ms_err_set(err, MS_ERR_MESH,
                            "inconsistent orientation: faces %d and %d traverse edge (%d, %d) "
                            "in the same direction",
                            t.edge_face[2 * e], t.edge_face[2 * e + 1], a, b);
    }
    /* vertex manifoldness: faces around each vertex form one fan, i.e. the
     * number of incident faces equals the number of incident edges and the
     * fan walk visits all of them; also no unused vertices */
    if (rc == MS_OK) {
        int *deg_f = calloc((size_t)m->nv, sizeof(int));
        if (!deg_f) {
            rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory validating mesh");
        } else {
            for (int i = 0; i < 3 * m->nf; ++i)
                deg_f[m->f[i]]++;
            for (int v = 0; v < m->nv && rc == MS_OK; ++v) {
                int deg_e = t.adj_ptr[v + 1] - t.adj_ptr[v] - 1;
                if (deg_f[v] == 0)
                    rc = ms_err_set(err, MS_ERR_MESH, "vertex %d is not used by any face", v);
                else if (deg_e != deg_f[v])
                    rc = ms_err_set(err, MS_ERR_MESH,
                                    "non-manifold vertex %d: %d faces but %d edges around it",
                                    v, deg_f[v], deg_e);
            }
            free(deg_f);
        }
    }
    /* fan connectivity: walk around each vertex from one face via shared
     * edges; a vertex with two fans touching (a "bow tie") fails */
    if (rc == MS_OK) {
        int *vf_ptr = calloc((size_t)m->nv + 1, sizeof(int));
        int *vf = malloc((size_t)3 * m->nf * sizeof(int));
        int *seen = calloc((size_t)m->nf, sizeof(int));
        if (!vf_ptr || !vf || !seen) {
            rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory validating mesh");
        } else {
            ms_vertex_faces(m->nv, m->f, m->nf, vf_ptr, vf);
            for (int v = 0; v < m->nv && rc == MS_OK; ++v) {
                int n = vf_ptr[v + 1] - vf_ptr[v], f = vf[vf_ptr[v]], visited = 0;
                /* walk: from face f, leave through the side that starts at v */
                for (int step = 0; step <= n; ++step) {
                    if (seen[f] == v + 1)
                        break;
                    seen[f] = v + 1;
                    visited++;
                    int k = 0;
                    while (m->f[3 * f + k] != v)
                        k++;
                    int e = t.face_edge[3 * f + k];
                    f = t.edge_face[2 * e] == f ? t.edge_face[2 * e + 1] : t.edge_face[2 * e];
                }
                if (visited != n)
                    rc = ms_err_set(err, MS_ERR_MESH,
                                    "non-manifold vertex %d: its faces form more than one fan",
                                    v);
            }
        }
        free(vf_ptr);
        free(vf);
        free(seen);
    }
    if (rc == MS_OK) {
        double area = ms_mesh_area(m), amin = INFINITY;
        int fmin = -1;
        for (int f = 0; f < m->nf; ++f) {
            double a = tri_area(m->x + 3 * m->f[3 * f], m->x + 3 * m->f[3 * f + 1],
                                m->x + 3 * m->f[3 * f + 2]);
            if (a < amin) {
                amin = a;
                fmin = f;
            }
        }
        if (!(amin > 1e-14 * area / m->nf))
            rc = ms_err_set(err, MS_ERR_MESH, "face %d is degenerate (area %.3g)", fmin, amin);
        else if (!(ms_mesh_volume(m) > 0))
            rc = ms_err_set(err, MS_ERR_MESH,
                            "mesh is oriented inward (enclosed volume %.6g <= 0); flip the faces",
                            ms_mesh_volume(m));
    }
    ms_topo_free(&t);
    return rc;
}
