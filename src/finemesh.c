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
#include <stdlib.h>
#include <string.h>

#include "status.h"

void ms_finemesh_free(ms_finemesh *fm)
{
    if (!fm)
        return;
    ms_mesh_free(&fm->mesh);
    ms_topo_free(&fm->topo);
    ms_geom_free(&fm->geom);
    free(fm->par);
    free(fm->w);
    free(fm->edge_par);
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
    if ((rc = ms_finemesh_update(fm, macro, err)) < 0)
        goto fail;
    if ((rc = ms_geom_init_lite(&fm->geom, &fm->mesh, err)) < 0)
        goto fail;
    fm->h = ms_mesh_mean_edge(&fm->mesh, &fm->topo);
    return MS_OK;
fail:
    ms_finemesh_free(fm);
    return rc;
}

int ms_finemesh_update(ms_finemesh *fm, const ms_mesh *macro, ms_err *err)
{
#pragma omp parallel for schedule(static) if (fm->mesh.nv > 20000)
    for (int v = 0; v < fm->mesh.nv; ++v) {
        const int *p = fm->par + 3 * v;
        const double *w = fm->w + 3 * v;
        for (int d = 0; d < 3; ++d)
            fm->mesh.x[3 * v + d] = w[0] * macro->x[3 * p[0] + d] + w[1] * macro->x[3 * p[1] + d] +
                                    w[2] * macro->x[3 * p[2] + d];
    }
    if (fm->geom.nv)
        return ms_geom_refresh(&fm->geom, &fm->mesh, err);
    return MS_OK;
}
