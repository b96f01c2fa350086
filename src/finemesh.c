/*
 * Fine mesh of the cell scale (see finemesh.h).
 *
 * Construction: repeated ms_mesh_subdivide without projection; a new vertex
 * of the edge (a, b) gets the parent weights 1/2 (w_a + w_b), merged by
 * macro vertex.  a and b always lie in one closed macro triangle, so the
 * merged set has at most three macro vertices (checked).
 */
#include "finemesh.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "par.h"
#include "status.h"

void ms_finemesh_free(ms_finemesh *fm)
{
    if (!fm)
        return;
    if (fm->state) { /* the node's shared per-vertex state (ms_finemesh_share_state) */
        fm->mesh.x = fm->geom.mass = fm->geom.normal = NULL;
        ms_par_node_free(fm->state, fm->state_bytes);
    }
    if (fm->structure) { /* not fm's own allocations (finemesh.h) */
        fm->mesh.f = fm->topo.adj_ptr = fm->topo.adj = fm->par = fm->edge_par = NULL;
        fm->vf_ptr = fm->vf_face = fm->face_ptr = fm->face_at = NULL;
        fm->w = NULL;
        fm->vf_count = NULL;
        if (fm->structure_shared)
            ms_par_node_free(fm->structure, fm->structure_bytes);
    }
    ms_mesh_free(&fm->mesh);
    ms_topo_free(&fm->topo);
    ms_geom_free(&fm->geom);
    free(fm->par);
    free(fm->w);
    free(fm->edge_par);
    free(fm->macro_f);
    free(fm->sub_shift);
    free(fm->sub_scale);
    free(fm->sub_bary);
    free(fm->vf_ptr);
    free(fm->vf_face);
    free(fm->vf_count);
    free(fm->face_ptr);
    free(fm->face_at);
    free(fm->stamp);
    free(fm->macro_geo);
    memset(fm, 0, sizeof *fm);
}

double ms_mesh_mean_edge(const ms_mesh *m, const ms_topo *t)
{
    double s = 0;
    for (int e = 0; e < t->ne; ++e) {
        const double *a = m->x + 3 * t->edge[2 * e], *b = m->x + 3 * t->edge[2 * e + 1];
        s += sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                  (a[2] - b[2]) * (a[2] - b[2]));
    }
    return t->ne ? s / t->ne : 0;
}

/* merge 1/2 (pa, wa) + 1/2 (pb, wb) into (p, w); returns 0 if more than
 * three distinct parents would be needed */
static int merge(const int *pa, const double *wa, const int *pb, const double *wb, int *p,
                 double *w)
{
    int n = 0;
    int idx[6];
    double val[6];
    for (int s = 0; s < 2; ++s)
        for (int k = 0; k < 3; ++k) {
            int q = s ? pb[k] : pa[k];
            double x = 0.5 * (s ? wb[k] : wa[k]);
            if (x == 0)
                continue;
            int j = 0;
            while (j < n && idx[j] != q)
                j++;
            if (j == n) {
                idx[n] = q;
                val[n++] = x;
            } else {
                val[j] += x;
            }
        }
    if (n > 3 || n == 0)
        return 0;
    for (int k = 0; k < 3; ++k) {
        p[k] = k < n ? idx[k] : idx[0];
        w[k] = k < n ? val[k] : 0.0;
    }
    return 1;
}

/* the tables of ms_finemesh_geometry (finemesh.h) of size O(macro): the
 * macro triangles and the corner rotation of every fine face position
 * within its macro triangle */
static int build_macro_tables(ms_finemesh *fm, const ms_mesh *macro, ms_err *err)
{
    const int L = fm->levels, nfm = macro->nf;
    const size_t nsub = (size_t)1 << (2 * L);
    fm->nf_macro = nfm;
    fm->macro_f = malloc((size_t)nfm * 3 * sizeof(int));
    fm->sub_shift = malloc(nsub);
    fm->sub_scale = malloc(nsub * sizeof(double));
    fm->sub_bary = malloc(nsub * 3 * sizeof(double));
    fm->macro_geo = malloc((size_t)nfm * MS_FINE_GEO * sizeof(double));
    if (!fm->macro_f || !fm->sub_shift || !fm->sub_scale || !fm->sub_bary || !fm->macro_geo)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the fine mesh");
    memcpy(fm->macro_f, macro->f, (size_t)nfm * 3 * sizeof(int));
    static const unsigned char child_shift[4] = {0, 1, 2, 2};
    for (size_t j = 0; j < nsub; ++j) {
        /* the corners of sub-position j in T's barycentric coordinates,
         * splitting from the top level down (mesh.c's children: (p0, m01,
         * m20), (p1, m12, m01), (p2, m20, m12), (m01, m12, m20)); dyadic
         * fractions, exact */
        double P[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
        int sh = 0, turned = 0;
        for (int l = L - 1; l >= 0; --l) {
            int ch = (int)((j >> (2 * l)) & 3);
            double m[3][3]; /* m[k] = midpoint of P[k], P[k+1] */
            for (int k = 0; k < 3; ++k)
                for (int d = 0; d < 3; ++d)
                    m[k][d] = 0.5 * (P[k][d] + P[(k + 1) % 3][d]);
            double Q[3][3];
            for (int d = 0; d < 3; ++d) {
                if (ch < 3) { /* (p_ch, m_{ch,ch+1}, m_{ch+2,ch}) */
                    Q[0][d] = P[ch][d];
                    Q[1][d] = m[ch][d];
                    Q[2][d] = m[(ch + 2) % 3][d];
                } else {
                    Q[0][d] = m[0][d];
                    Q[1][d] = m[1][d];
                    Q[2][d] = m[2][d];
                }
            }
            memcpy(P, Q, sizeof P);
            sh += child_shift[ch];
            turned ^= ch == 3;
        }
        fm->sub_shift[j] = (unsigned char)(sh % 3);
        fm->sub_scale[j] = (turned ? -1.0 : 1.0) * ldexp(1.0, -L);
        for (int d = 0; d < 3; ++d)
            fm->sub_bary[3 * j + d] = (P[0][d] + P[1][d] + P[2][d]) / 3.0;
    }
    return MS_OK;
}

/* the incidence tables of the fine vertices (part of the structure): their
 * macro triangles with the counts c_vT, and their fine faces */
static int build_vertex_tables(ms_finemesh *fm, ms_err *err)
{
    const int nv = fm->mesh.nv, nf = fm->mesh.nf, L = fm->levels;
    fm->vf_ptr = calloc((size_t)nv + 1, sizeof(int));
    fm->face_ptr = calloc((size_t)nv + 1, sizeof(int));
    fm->face_at = malloc((size_t)(nf ? nf : 1) * 3 * sizeof(int));
    int *last = malloc((size_t)(nv ? nv : 1) * sizeof(int));
    if (!fm->vf_ptr || !fm->face_ptr || !fm->face_at || !last) {
        free(last);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the fine mesh");
    }
    ms_vertex_faces(nv, fm->mesh.f, nf, fm->face_ptr, fm->face_at);
    /* fine faces of one macro triangle are contiguous, so a vertex meets
     * its macro triangles in ascending order: count, then fill */
    for (int pass = 0; pass < 2; ++pass) {
        for (int v = 0; v < nv; ++v)
            last[v] = -1;
        for (int t = 0; t < nf; ++t) {
            int T = t >> (2 * L);
            for (int k = 0; k < 3; ++k) {
                int v = fm->mesh.f[3 * t + k];
                if (last[v] != T) {
                    last[v] = T;
                    if (pass == 0)
                        fm->vf_ptr[v + 1]++;
                    else {
                        int q = fm->vf_ptr[v]++;
                        fm->vf_face[q] = T;
                        fm->vf_count[q] = 1;
                    }
                } else if (pass == 1)
                    fm->vf_count[fm->vf_ptr[v] - 1]++;
            }
        }
        if (pass == 0) {
            for (int v = 0; v < nv; ++v)
                fm->vf_ptr[v + 1] += fm->vf_ptr[v];
            size_t m = (size_t)fm->vf_ptr[nv];
            fm->vf_face = malloc((m ? m : 1) * sizeof(int));
            fm->vf_count = malloc(m ? m : 1);
            if (!fm->vf_face || !fm->vf_count) {
                free(last);
                return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the fine mesh");
            }
        } else { /* vf_ptr[v] now holds the end of v's range: shift back */
            for (int v = nv; v > 0; --v)
                fm->vf_ptr[v] = fm->vf_ptr[v - 1];
            fm->vf_ptr[0] = 0;
        }
    }
    free(last);
    return MS_OK;
}

/* 1. per macro triangle (fm->macro_geo and the totals) */
static int macro_geometry(ms_finemesh *fm, ms_err *err)
{
    ms_geom *g = &fm->geom;
    const ms_mesh *m = &fm->mesh;
    const int L = fm->levels, nfm = fm->nf_macro;
    const double scale = ldexp(1.0, -2 * L); /* 4^-L, exact */
    double *mg = fm->macro_geo;
    /* 1. per macro triangle, from the fine positions of the macro vertices
     * (fine vertex ids below nv_level[0] are the macro ids, at exactly the
     * macro positions): the formulas of ms_geom_refresh */
    double area = 0, vol = 0, amin = INFINITY, aspect = 0;
    for (int T = 0; T < nfm; ++T) {
        const int *q = fm->macro_f + 3 * T;
        const double *x[3] = {m->x + 3 * q[0], m->x + 3 * q[1], m->x + 3 * q[2]};
        double u[3][3], n[3];
        for (int k = 0; k < 3; ++k)
            for (int d = 0; d < 3; ++d)
                u[k][d] = x[(k + 1) % 3][d] - x[k][d]; /* the side leaving corner k */
        n[0] = u[0][1] * (-u[2][2]) - u[0][2] * (-u[2][1]);
        n[1] = u[0][2] * (-u[2][0]) - u[0][0] * (-u[2][2]);
        n[2] = u[0][0] * (-u[2][1]) - u[0][1] * (-u[2][0]);
        double twice = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        if (!(twice > 0) || !isfinite(twice))
            return ms_err_set(err, MS_ERR_NUMERIC,
                              "face %d (in surface triangle %d) is degenerate or not finite",
                              T << (2 * L), T);
        double *o = mg + MS_FINE_GEO * T, lmax = 0;
        o[MS_FG_AREA] = 0.5 * twice * scale;
        for (int d = 0; d < 3; ++d)
            o[MS_FG_NORMAL + d] = n[d] / twice;
        const double *nu = o + MS_FG_NORMAL;
        for (int k = 0; k < 3; ++k) { /* u = x_{k+1} - x_k, w = x_{k+2} - x_k = -u_{k+2} */
            const double *a = u[k], *b = u[(k + 2) % 3];
            o[MS_FG_COT + k] = -(a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / twice;
            double l2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
            if (l2 > lmax)
                lmax = l2;
            /* n x (x_{k+2} - x_{k+1}) = n x u_{k+1} */
            const double *e = u[(k + 1) % 3];
            double *gr = o + MS_FG_GRAD + 3 * k;
            gr[0] = nu[1] * e[2] - nu[2] * e[1];
            gr[1] = nu[2] * e[0] - nu[0] * e[2];
            gr[2] = nu[0] * e[1] - nu[1] * e[0];
        }
        o[MS_FG_ASPECT] = lmax / twice;
        area += 0.5 * twice;
        vol += (x[0][0] * n[0] + x[0][1] * n[1] + x[0][2] * n[2]) / 6.0;
        if (o[MS_FG_AREA] < amin)
            amin = o[MS_FG_AREA];
        if (o[MS_FG_ASPECT] > aspect)
            aspect = o[MS_FG_ASPECT];
    }
    g->area = area;
    g->volume = vol;
    g->min_face_area = amin;
    g->max_aspect = aspect;
    return MS_OK;
}

/* mass and normal of fine vertex v from its incident macro triangles (the
 * face quantities stay per macro triangle: ms_fine_face_area and friends);
 * 0 where v has no normal */
static int vertex_geometry(const ms_finemesh *fm, int v)
{
    const double *mg = fm->macro_geo;
    double a = 0, om[3] = {0, 0, 0};
    for (int p = fm->vf_ptr[v]; p < fm->vf_ptr[v + 1]; ++p) {
        const double *o = mg + MS_FINE_GEO * fm->vf_face[p];
        double ca = fm->vf_count[p] * o[MS_FG_AREA];
        a += ca;
        for (int d = 0; d < 3; ++d)
            om[d] += ca * o[MS_FG_NORMAL + d];
    }
    fm->geom.mass[v] = a / 3.0;
    double w[3]; /* the BGN vertex normal omega_v (geometry.h), not kept */
    for (int d = 0; d < 3; ++d)
        w[d] = om[d] / a;
    double len = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    if (!(len > 0))
        return 0;
    for (int d = 0; d < 3; ++d)
        fm->geom.normal[3 * v + d] = w[d] / len;
    return 1;
}

static inline void vertex_position(const ms_finemesh *fm, const double *X, int v)
{
    ms_finemesh_interpolate_one(fm, X, v, fm->mesh.x + 3 * v);
}

/* ms_finemesh_geometry of a node's shared state: the positions are
 * complete when every rank of the node is past the first barrier; each
 * computes the macro tables (its own) and its share of the vertices; the
 * lowest vertex without a normal is agreed on at the second */
static int shared_geometry(ms_finemesh *fm, ms_err *err)
{
    long done = 1, bad = fm->mesh.nv;
    ms_par_node_allreduce(&done, 1, MS_PAR_MIN);
    int rc = macro_geometry(fm, err); /* the same on every rank */
    for (int v = fm->state_from; v < fm->state_to && rc >= 0; ++v)
        if (!vertex_geometry(fm, v) && v < bad)
            bad = v;
    ms_par_node_allreduce(&bad, 1, MS_PAR_MIN);
    if (rc < 0)
        return rc;
    if (bad < fm->mesh.nv)
        return ms_err_set(err, MS_ERR_NUMERIC, "fine vertex %ld has a zero normal", bad);
    fm->all_current = 1;
    return MS_OK;
}

int ms_finemesh_geometry(ms_finemesh *fm, ms_err *err)
{
    if (fm->state)
        return shared_geometry(fm, err);
    MS_TRY(macro_geometry(fm, err));
    /* 2. per fine vertex; the lowest vertex without a normal is reported */
    const int nv = fm->mesh.nv;
    int bad = nv;
#pragma omp parallel for schedule(static) reduction(min : bad) if (nv > 20000)
    for (int v = 0; v < nv; ++v)
        if (!vertex_geometry(fm, v) && v < bad)
            bad = v;
    if (bad < nv)
        return ms_err_set(err, MS_ERR_NUMERIC, "fine vertex %d has a zero normal", bad);
    fm->all_current = 1;
    return MS_OK;
}

static int vertex_state(ms_finemesh *fm, const ms_mesh *macro, int lazy, ms_err *err);
static int macro_part(ms_finemesh *fm, const double *X, ms_err *err);

int ms_finemesh_build(ms_finemesh *fm, const ms_mesh *macro, int levels, ms_err *err)
{
    memset(fm, 0, sizeof *fm);
    if (levels < 0 || levels > 8)
        return ms_err_set(err, MS_ERR_ARG, "fine mesh levels %d out of range 0..8", levels);
    long long nf = (long long)macro->nf << (2 * levels);
    if (nf > 40000000LL)
        return ms_err_set(err, MS_ERR_ARG,
                          "fine mesh would have %lld triangles (limit 4e7): lower the "
                          "resolution or the surface level",
                          nf);
    int rc = ms_mesh_copy(&fm->mesh, macro);
    if (rc < 0)
        return ms_err_set(err, rc, "out of memory for the fine mesh");
    int nv = macro->nv;
    fm->par = malloc((size_t)nv * 3 * sizeof(int));
    fm->w = malloc((size_t)nv * 3 * sizeof(double));
    fm->edge_par = malloc((size_t)nv * 2 * sizeof(int));
    fm->nv_level[0] = nv;
    if (!fm->par || !fm->w || !fm->edge_par) {
        ms_finemesh_free(fm);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the fine mesh");
    }
    for (int v = 0; v < nv; ++v) {
        fm->par[3 * v] = fm->par[3 * v + 1] = fm->par[3 * v + 2] = v;
        fm->w[3 * v] = 1;
        fm->w[3 * v + 1] = fm->w[3 * v + 2] = 0;
        fm->edge_par[2 * v] = fm->edge_par[2 * v + 1] = -1;
    }
    for (int l = 0; l < levels; ++l) {
        ms_topo t;
        ms_mesh fine;
        if ((rc = ms_topo_build(&t, &fm->mesh, err)) < 0)
            goto fail;
        if ((rc = ms_mesh_subdivide(&fine, &fm->mesh, 0.0, err)) < 0) {
            ms_topo_free(&t);
            goto fail;
        }
        int *par = realloc(fm->par, (size_t)fine.nv * 3 * sizeof(int));
        if (par)
            fm->par = par;
        double *w = realloc(fm->w, (size_t)fine.nv * 3 * sizeof(double));
        if (w)
            fm->w = w;
        int *ep = realloc(fm->edge_par, (size_t)fine.nv * 2 * sizeof(int));
        if (ep)
            fm->edge_par = ep;
        if (!par || !w || !ep) {
            ms_topo_free(&t);
            ms_mesh_free(&fine);
            rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the fine mesh");
            goto fail;
        }
        for (int e = 0; e < t.ne; ++e) {
            int a = t.edge[2 * e], b = t.edge[2 * e + 1], v = fm->mesh.nv + e;
            fm->edge_par[2 * v] = a;
            fm->edge_par[2 * v + 1] = b;
            if (!merge(fm->par + 3 * a, fm->w + 3 * a, fm->par + 3 * b, fm->w + 3 * b,
                       fm->par + 3 * v, fm->w + 3 * v)) {
                ms_topo_free(&t);
                ms_mesh_free(&fine);
                rc = ms_err_set(err, MS_ERR_INTERNAL, "fine vertex with more than three parents");
                goto fail;
            }
        }
        ms_topo_free(&t);
        ms_mesh_free(&fm->mesh);
        fm->mesh = fine;
        fm->nv_level[l + 1] = fine.nv;
    }
    fm->levels = levels;
    if ((rc = ms_topo_build(&fm->topo, &fm->mesh, err)) < 0)
        goto fail;
    if ((rc = build_vertex_tables(fm, err)) < 0)
        goto fail;
    if ((rc = vertex_state(fm, macro, 0, err)) < 0)
        goto fail;
    /* h of the interpolated positions; then the edges, which nothing reads
     * any more, go (3 ints per fine vertex each) */
    fm->h = ms_mesh_mean_edge(&fm->mesh, &fm->topo);
    free(fm->topo.edge);
    free(fm->topo.face_edge);
    free(fm->topo.edge_face);
    fm->topo.edge = fm->topo.face_edge = fm->topo.edge_face = NULL;
    fm->topo.ne = 0;
    return MS_OK;
fail:
    ms_finemesh_free(fm);
    return rc;
}

/* what every rank computes for itself from the structure and the macro
 * mesh: the O(macro) tables, the positions and the geometry (lazy: only
 * what a move computes, every other vertex stale for ms_finemesh_ensure;
 * the arrays are allocated but not written, so they take no memory where
 * nothing ensures them) */
static int vertex_state(ms_finemesh *fm, const ms_mesh *macro, int lazy, ms_err *err)
{
    MS_TRY(build_macro_tables(fm, macro, err));
    if (!lazy)
        ms_finemesh_interpolate(fm, macro->x, fm->mesh.x);
    fm->macro_x = macro->x;
    fm->geom.nv = fm->mesh.nv;
    fm->geom.nf = fm->mesh.nf;
    fm->geom.lite = 1;
    fm->geom.mass = malloc((size_t)fm->mesh.nv * sizeof(double));
    fm->geom.normal = malloc((size_t)fm->mesh.nv * 3 * sizeof(double));
    fm->stamp = calloc((size_t)fm->mesh.nv, sizeof(unsigned));
    fm->epoch = 1;
    if (!fm->geom.mass || !fm->geom.normal || !fm->stamp)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the fine geometry");
    return lazy ? macro_part(fm, macro->x, err) : ms_finemesh_geometry(fm, err);
}

/* ---- the structure in one block (shared by the ranks of a node) --------- */

/* the block: a header, then the arrays, each at a multiple of 64 bytes */
typedef struct {
    int nv, nf, nadj, nvf, levels, nv_level[9];
    double h;
} structure_header;

enum { S_F, S_ADJ_PTR, S_ADJ, S_PAR, S_EDGE_PAR, S_VF_PTR, S_VF_FACE, S_FACE_PTR, S_FACE_AT,
       S_W, S_VF_COUNT, S_N };

/* the offset and the length in bytes of every array; returns the total */
static size_t structure_layout(const structure_header *h, size_t off[S_N], size_t len[S_N])
{
    const size_t n[S_N] = {
        [S_F] = 3 * (size_t)h->nf * sizeof(int),
        [S_ADJ_PTR] = ((size_t)h->nv + 1) * sizeof(int),
        [S_ADJ] = (size_t)h->nadj * sizeof(int),
        [S_PAR] = 3 * (size_t)h->nv * sizeof(int),
        [S_EDGE_PAR] = 2 * (size_t)h->nv * sizeof(int),
        [S_VF_PTR] = ((size_t)h->nv + 1) * sizeof(int),
        [S_VF_FACE] = (size_t)h->nvf * sizeof(int),
        [S_FACE_PTR] = ((size_t)h->nv + 1) * sizeof(int),
        [S_FACE_AT] = 3 * (size_t)h->nf * sizeof(int),
        [S_W] = 3 * (size_t)h->nv * sizeof(double),
        [S_VF_COUNT] = (size_t)h->nvf,
    };
    size_t at = (sizeof *h + 63) / 64 * 64;
    for (int k = 0; k < S_N; ++k) {
        off[k] = at;
        len[k] = n[k];
        at += (n[k] + 63) / 64 * 64;
    }
    return at;
}

static structure_header header_of(const ms_finemesh *fm)
{
    structure_header h;
    memset(&h, 0, sizeof h);
    h.nv = fm->mesh.nv;
    h.nf = fm->mesh.nf;
    h.nadj = fm->topo.adj_ptr[fm->mesh.nv];
    h.nvf = fm->vf_ptr[fm->mesh.nv];
    h.levels = fm->levels;
    memcpy(h.nv_level, fm->nv_level, sizeof h.nv_level);
    h.h = fm->h;
    return h;
}

/* point fm's structure arrays into the block */
static void structure_point(ms_finemesh *fm, void *block)
{
    const structure_header *h = block;
    size_t off[S_N], len[S_N];
    structure_layout(h, off, len);
    char *b = block; /* read-only where shared: nothing writes the structure */
    fm->mesh.f = (int *)(b + off[S_F]);
    fm->topo.adj_ptr = (int *)(b + off[S_ADJ_PTR]);
    fm->topo.adj = (int *)(b + off[S_ADJ]);
    fm->par = (int *)(b + off[S_PAR]);
    fm->edge_par = (int *)(b + off[S_EDGE_PAR]);
    fm->vf_ptr = (int *)(b + off[S_VF_PTR]);
    fm->vf_face = (int *)(b + off[S_VF_FACE]);
    fm->face_ptr = (int *)(b + off[S_FACE_PTR]);
    fm->face_at = (int *)(b + off[S_FACE_AT]);
    fm->w = (double *)(b + off[S_W]);
    fm->vf_count = (unsigned char *)(b + off[S_VF_COUNT]);
    fm->structure = block;
}

size_t ms_finemesh_structure_bytes(const ms_finemesh *fm)
{
    structure_header h = header_of(fm);
    size_t off[S_N], len[S_N];
    return structure_layout(&h, off, len);
}

void ms_finemesh_structure_move(ms_finemesh *fm, void *block)
{
    structure_header h = header_of(fm);
    size_t off[S_N], len[S_N];
    size_t bytes = structure_layout(&h, off, len);
    char *b = block;
    memcpy(b, &h, sizeof h);
    void *own[S_N] = {[S_F] = fm->mesh.f,         [S_ADJ_PTR] = fm->topo.adj_ptr,
                      [S_ADJ] = fm->topo.adj,     [S_PAR] = fm->par,
                      [S_EDGE_PAR] = fm->edge_par, [S_VF_PTR] = fm->vf_ptr,
                      [S_VF_FACE] = fm->vf_face,  [S_FACE_PTR] = fm->face_ptr,
                      [S_FACE_AT] = fm->face_at,  [S_W] = fm->w,
                      [S_VF_COUNT] = fm->vf_count};
    for (int k = 0; k < S_N; ++k) {
        memcpy(b + off[k], own[k], len[k]);
        free(own[k]);
    }
    structure_point(fm, block);
    fm->structure_bytes = bytes;
}

int ms_finemesh_structure_attach(ms_finemesh *fm, void *block, const ms_mesh *macro, int lazy,
                                 ms_err *err)
{
    memset(fm, 0, sizeof *fm);
    const structure_header *h = block;
    size_t off[S_N], len[S_N];
    fm->structure_bytes = structure_layout(h, off, len);
    fm->levels = h->levels;
    memcpy(fm->nv_level, h->nv_level, sizeof fm->nv_level);
    fm->h = h->h;
    fm->mesh.nv = h->nv;
    fm->mesh.nf = h->nf;
    fm->topo.nv = h->nv;
    fm->topo.nf = h->nf;
    structure_point(fm, block);
    int rc = macro->nv == h->nv_level[0] && macro->nf << (2 * h->levels) == h->nf
                 ? MS_OK
                 : ms_err_set(err, MS_ERR_ARG, "the shared fine mesh is not one of this surface");
    if (rc >= 0 && !(fm->mesh.x = malloc((size_t)(h->nv ? h->nv : 1) * 3 * sizeof(double))))
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the fine mesh");
    if (rc >= 0)
        rc = vertex_state(fm, macro, lazy, err);
    if (rc < 0)
        ms_finemesh_free(fm);
    return rc;
}

int ms_finemesh_build_shared(ms_finemesh *fm, const ms_mesh *macro, int levels, int lazy,
                             ms_err *err)
{
    if (ms_par_node_size() <= 1)
        return ms_finemesh_build(fm, macro, levels, err);
    const int leader = ms_par_node_rank() == 0;
    /* node rank 0 builds; its status (and its message) goes to the others,
     * which would have met the same (the build is deterministic) */
    struct {
        int rc;
        unsigned long long bytes;
        char msg[sizeof err->msg];
    } st;
    memset(&st, 0, sizeof st);
    if (leader) {
        ms_err e;
        st.rc = ms_finemesh_build(fm, macro, levels, &e);
        if (st.rc < 0)
            memcpy(st.msg, e.msg, sizeof st.msg);
        else
            st.bytes = ms_finemesh_structure_bytes(fm);
    }
    ms_par_node_bcast(&st, sizeof st);
    if (st.rc < 0) {
        if (!leader)
            memset(fm, 0, sizeof *fm);
        return ms_err_set(err, st.rc, "%s", st.msg);
    }
    void *block = ms_par_node_alloc((size_t)st.bytes);
    if (!block) /* nothing to share: every rank its own copy */
        return leader ? MS_OK : ms_finemesh_build(fm, macro, levels, err);
    if (leader) {
        ms_finemesh_structure_move(fm, block);
        fm->structure_shared = 1;
    }
    ms_par_node_publish(block, (size_t)st.bytes);
    if (leader)
        return MS_OK;
    int rc = ms_finemesh_structure_attach(fm, block, macro, lazy, err);
    if (rc < 0) {
        ms_par_node_free(block, (size_t)st.bytes);
        return rc;
    }
    fm->structure_shared = 1;
    return MS_OK;
}

void ms_finemesh_interpolate(const ms_finemesh *fm, const double *X, double *x)
{
#pragma omp parallel for schedule(static) if (fm->mesh.nv > 20000)
    for (int v = 0; v < fm->mesh.nv; ++v)
        ms_finemesh_interpolate_one(fm, X, v, x + 3 * v);
}

void ms_finemesh_interpolate_range(const ms_finemesh *fm, const double *X, int from, int to,
                                   double *x)
{
    for (int v = from; v < to; ++v)
        ms_finemesh_interpolate_one(fm, X, v, x + 3 * (v - from));
}

int ms_finemesh_update(ms_finemesh *fm, const ms_mesh *macro, ms_err *err)
{
    if (fm->state) { /* after every rank of the node is done with the old state */
        long done = 1;
        ms_par_node_allreduce(&done, 1, MS_PAR_MIN);
        for (int v = fm->state_from; v < fm->state_to; ++v)
            ms_finemesh_interpolate_one(fm, macro->x, v, fm->mesh.x + 3 * v);
        fm->macro_x = macro->x;
        return shared_geometry(fm, err);
    }
    ms_finemesh_interpolate(fm, macro->x, fm->mesh.x);
    fm->macro_x = macro->x;
    if (fm->geom.nv)
        return ms_finemesh_geometry(fm, err);
    return MS_OK;
}

/* hand back the whole pages of bytes [from, to) of array p: they read as
 * zeros until written again (private anonymous memory, as malloc's) */
static void release_pages(void *p, size_t from, size_t to)
{
    const long pg = sysconf(_SC_PAGESIZE);
    if (pg <= 0 || !p)
        return;
    uintptr_t a = (uintptr_t)p + from, e = (uintptr_t)p + to;
    a = (a + (uintptr_t)pg - 1) / (uintptr_t)pg * (uintptr_t)pg;
    e = e / (uintptr_t)pg * (uintptr_t)pg;
    if (e > a)
        madvise((void *)a, e - a, MADV_DONTNEED);
}

/* every vertex from `first` on is stale: its position, mass and normal
 * are written before they are read again (ms_finemesh_ensure), so their
 * memory can go; the pages come back, zeroed, where a rank ensures them */
static void release_stale(ms_finemesh *fm, int first)
{
    const size_t nv = (size_t)fm->mesh.nv, f = (size_t)first;
    release_pages(fm->mesh.x, 3 * f * sizeof(double), 3 * nv * sizeof(double));
    release_pages(fm->geom.mass, f * sizeof(double), nv * sizeof(double));
    release_pages(fm->geom.normal, 3 * f * sizeof(double), 3 * nv * sizeof(double));
}

int ms_finemesh_share_state(ms_finemesh *fm, const ms_mesh *macro, ms_err *err)
{
    const size_t nv = (size_t)fm->mesh.nv, bytes = nv * 7 * sizeof(double);
    void *block = ms_par_node_alloc_writable(bytes); /* collective: NULL on all or none */
    if (!block)
        return 0;
    double *x = block;
    free(fm->mesh.x);
    free(fm->geom.mass);
    free(fm->geom.normal);
    fm->mesh.x = x;
    fm->geom.mass = x + 3 * nv;
    fm->geom.normal = x + 4 * nv;
    fm->state = block;
    fm->state_bytes = bytes;
    const long long q = ms_par_node_rank(), Q = ms_par_node_size();
    fm->state_from = (int)((long long)nv * q / Q);
    fm->state_to = (int)((long long)nv * (q + 1) / Q);
    fm->release_stale = 0; /* madvise would zero the node's copy */
    fm->all_current = 0;
    MS_TRY(ms_finemesh_update(fm, macro, err));
    return 1;
}

int ms_finemesh_move(ms_finemesh *fm, const ms_mesh *macro, ms_err *err)
{
    if (fm->state) /* the node's copy, all of it, in shares */
        return ms_finemesh_update(fm, macro, err);
    const int nprobe = fm->nv_level[fm->levels > 0 ? 1 : 0];
    /* every vertex stale first, so that after a failure below the positions
     * completed by ms_finemesh_ensure_all are the new ones, as after a
     * failed ms_finemesh_update */
    fm->macro_x = macro->x;
    fm->all_current = 0;
    if (++fm->epoch == 0) { /* wrapped (after 2^32 moves): every stamp is stale again */
        memset(fm->stamp, 0, (size_t)fm->mesh.nv * sizeof(unsigned));
        fm->epoch = 1;
    }
    if (fm->release_stale && fm->epoch % MS_FINE_RELEASE_EVERY == 2)
        release_stale(fm, nprobe); /* the first move after the build (epoch 2), and so on */
    return macro_part(fm, macro->x, err);
}

/* what a move computes at once from the macro positions X: the macro
 * vertices, the per-macro-triangle geometry and the totals, and the probe
 * vertices (the macro vertices and one per macro edge), on which the check
 * for a zero normal is exact */
static int macro_part(ms_finemesh *fm, const double *X, ms_err *err)
{
    const int nvm = fm->nv_level[0], nprobe = fm->nv_level[fm->levels > 0 ? 1 : 0];
    for (int v = 0; v < nvm; ++v) /* what the macro geometry reads */
        vertex_position(fm, X, v);
    MS_TRY(macro_geometry(fm, err));
    for (int v = 0; v < nprobe; ++v) {
        if (v >= nvm) /* the macro vertices' positions are set above */
            vertex_position(fm, X, v);
        if (!vertex_geometry(fm, v))
            return ms_err_set(err, MS_ERR_NUMERIC, "fine vertex %d has a zero normal", v);
        fm->stamp[v] = fm->epoch;
    }
    return MS_OK;
}

void ms_finemesh_ensure(const ms_finemesh *fm, const int *vid, int n)
{
    if (fm->all_current)
        return;
    for (int k = 0; k < n; ++k) {
        const int v = vid[k];
        if (fm->stamp[v] == fm->epoch)
            continue;
        vertex_position(fm, fm->macro_x, v);
        vertex_geometry(fm, v); /* nonzero: checked in the move */
        fm->stamp[v] = fm->epoch;
    }
}

void ms_finemesh_ensure_range(const ms_finemesh *fm, int from, int to)
{
    if (fm->all_current)
        return;
#pragma omp parallel for schedule(static) if (to - from > 20000)
    for (int v = from; v < to; ++v)
        if (fm->stamp[v] != fm->epoch) {
            vertex_position(fm, fm->macro_x, v);
            vertex_geometry(fm, v);
            fm->stamp[v] = fm->epoch;
        }
}

void ms_finemesh_ensure_all(ms_finemesh *fm)
{
    ms_finemesh_ensure_range(fm, 0, fm->mesh.nv);
    fm->all_current = 1;
}
