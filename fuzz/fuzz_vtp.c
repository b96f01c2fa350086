/*
 * Fuzz harness: the VTK XML PolyData reader, ms_vtp_read() (src/meshio.c),
 * with ms_vtp_find() and ms_vtp_require() on what it returns.
 *
 * Input: the bytes of a .vtp file, as is.  Checked on every input:
 *  - failure: a negative status with err.code equal to it and a non-empty
 *    message, and the output left empty ({0}) as meshio.h promises;
 *  - success: the promises of meshio.h on the result -- the path copied,
 *    face indices in [0, nv), finite coordinates, every field named
 *    (non-empty, no control character), 1 <= ncomp <= 64, exactly one of
 *    data/idata set as is_int says, names unique within the point and the
 *    cell fields, each found by ms_vtp_find() and ms_vtp_require() (and a
 *    require of the wrong kind refused with MS_ERR_PARSE);
 *    ms_mesh_validate() runs (any result);
 *  - round trip: the surface and its fields written with ms_vtp_write()
 *    (float fields as Float64, integer fields as Int32) read back with the
 *    same mesh and, field by field (found by name), the same values bit for
 *    bit.  (The writer puts the float fields before the integer ones, so
 *    the order within a section may change.)
 */
#include <stdlib.h>
#include <string.h>

#include "fuzz.h"
#include "meshio.h"

static void check_name(const char *where, const char *name)
{
    if (!name || !name[0])
        fuzz_fail("ms_vtp_read: %s field without a name", where);
    for (const char *s = name; *s; ++s)
        if ((unsigned char)*s < 0x20 || *s == 0x7f)
            fuzz_fail("ms_vtp_read: %s field name with a control character", where);
}

static void check_fields(const ms_vtp *v, int cell)
{
    const char *where = cell ? "cell" : "point";
    const ms_vtp_field *f = cell ? v->cf : v->pf;
    int n = cell ? v->ncf : v->npf;
    if (n < 0 || (n > 0 && !f))
        fuzz_fail("ms_vtp_read: %d %s fields but the list is %p", n, where, (const void *)f);
    for (int i = 0; i < n; ++i) {
        check_name(where, f[i].name);
        if (f[i].ncomp < 1 || f[i].ncomp > 64)
            fuzz_fail("ms_vtp_read: %s field '%s' with ncomp %d", where, f[i].name, f[i].ncomp);
        if (f[i].is_int ? (!f[i].idata || f[i].data) : (!f[i].data || f[i].idata))
            fuzz_fail("ms_vtp_read: %s field '%s': is_int %d but data %p idata %p", where,
                      f[i].name, f[i].is_int, (void *)f[i].data, (void *)f[i].idata);
        for (int j = 0; j < i; ++j)
            if (!strcmp(f[i].name, f[j].name))
                fuzz_fail("ms_vtp_read: duplicate %s field '%s'", where, f[i].name);
        if (ms_vtp_find(v, cell, f[i].name) != &f[i])
            fuzz_fail("ms_vtp_find does not find %s field '%s'", where, f[i].name);
        const ms_vtp_field *got = NULL;
        ms_err err = {0};
        int rc = ms_vtp_require(v, cell, f[i].name, f[i].is_int, f[i].ncomp, &got, &err);
        if (rc < 0 || got != &f[i])
            fuzz_fail("ms_vtp_require refuses %s field '%s' as read: %s", where, f[i].name,
                      err.msg);
        rc = ms_vtp_require(v, cell, f[i].name, !f[i].is_int, f[i].ncomp, &got, &err);
        if (rc != MS_ERR_PARSE || got)
            fuzz_fail("ms_vtp_require accepts %s field '%s' of the wrong kind (%d)", where,
                      f[i].name, rc);
        fuzz_check_error("ms_vtp_require", rc, &err);
    }
}

static void check_result(const ms_vtp *v, const char *path)
{
    const ms_mesh *m = &v->mesh;
    if (!v->path || strcmp(v->path, path) != 0)
        fuzz_fail("ms_vtp_read: path not copied");
    if (m->nv < 0 || m->nf < 0 || m->nv > MS_MESHIO_MAX_COUNT || m->nf > MS_MESHIO_MAX_COUNT)
        fuzz_fail("ms_vtp_read: counts nv %d nf %d", m->nv, m->nf);
    if ((m->nv > 0 && !m->x) || (m->nf > 0 && !m->f))
        fuzz_fail("ms_vtp_read: mesh arrays missing");
    for (long long k = 0; k < 3LL * m->nf; ++k)
        if (m->f[k] < 0 || m->f[k] >= m->nv)
            fuzz_fail("ms_vtp_read: triangle %lld has vertex %d of %d", k / 3, m->f[k], m->nv);
    for (long long k = 0; k < 3LL * m->nv; ++k)
        if (!(m->x[k] - m->x[k] == 0))
            fuzz_fail("ms_vtp_read: point %lld is not finite", k / 3);
    check_fields(v, 0);
    check_fields(v, 1);
    ms_err err = {0};
    int rc = ms_mesh_validate(m, &err);
    if (rc < 0)
        fuzz_check_error("ms_mesh_validate", rc, &err);
}

/* Split one section into the writer's float and integer lists. */
static void split(const ms_vtp_field *f, int n, ms_field *ff, int *nff, ms_ifield *fi,
                  int *nfi)
{
    *nff = *nfi = 0;
    for (int i = 0; i < n; ++i) {
        if (f[i].is_int)
            fi[(*nfi)++] = (ms_ifield){f[i].name, f[i].idata};
        else
            ff[(*nff)++] = (ms_field){f[i].name, f[i].ncomp, f[i].data};
    }
}

static void same_fields(const ms_vtp *a, const ms_vtp *b, int cell)
{
    const ms_vtp_field *f = cell ? a->cf : a->pf;
    int n = cell ? a->ncf : a->npf, nb = cell ? b->ncf : b->npf;
    size_t ntuple = (size_t)(cell ? a->mesh.nf : a->mesh.nv);
    if (n != nb)
        fuzz_fail("vtp round trip: %d %s fields became %d", n, cell ? "cell" : "point", nb);
    for (int i = 0; i < n; ++i) {
        const ms_vtp_field *g = ms_vtp_find(b, cell, f[i].name);
        if (!g || g->is_int != f[i].is_int || g->ncomp != f[i].ncomp)
            fuzz_fail("vtp round trip: field '%s' lost or changed kind", f[i].name);
        size_t nval = ntuple * (size_t)f[i].ncomp;
        int same = f[i].is_int ? !memcmp(f[i].idata, g->idata, nval * sizeof(int))
                               : !memcmp(f[i].data, g->data, nval * sizeof(double));
        if (!same)
            fuzz_fail("vtp round trip: values of field '%s' changed", f[i].name);
    }
}

static void roundtrip(const ms_vtp *v)
{
    const int np = v->npf, nc = v->ncf;
    ms_field *pf = malloc((size_t)(np + 1) * sizeof *pf);
    ms_field *cf = malloc((size_t)(nc + 1) * sizeof *cf);
    ms_ifield *pi = malloc((size_t)(np + 1) * sizeof *pi);
    ms_ifield *ci = malloc((size_t)(nc + 1) * sizeof *ci);
    if (!pf || !cf || !pi || !ci)
        fuzz_fail("out of memory");
    int npf, npi, ncf, nci;
    split(v->pf, np, pf, &npf, pi, &npi);
    split(v->cf, nc, cf, &ncf, ci, &nci);
    const char *p = fuzz_dir_path("rt.vtp");
    ms_err err = {0};
    int rc = ms_vtp_write(p, &v->mesh, pf, npf, pi, npi, cf, ncf, ci, nci, &err);
    free(pf);
    free(cf);
    free(pi);
    free(ci);
    if (rc < 0)
        fuzz_fail("ms_vtp_write of an accepted .vtp failed: %s", err.msg);
    ms_vtp back = {0};
    rc = ms_vtp_read(p, &back, &err);
    if (rc < 0)
        fuzz_fail("re-reading the written .vtp failed: %s", err.msg);
    const ms_mesh *a = &v->mesh, *b = &back.mesh;
    if (a->nv != b->nv || a->nf != b->nf ||
        memcmp(a->x, b->x, (size_t)a->nv * 3 * sizeof *a->x) != 0 ||
        memcmp(a->f, b->f, (size_t)a->nf * 3 * sizeof *a->f) != 0)
        fuzz_fail("vtp round trip changed the mesh (nv %d -> %d, nf %d -> %d)", a->nv, b->nv,
                  a->nf, b->nf);
    same_fields(v, &back, 0);
    same_fields(v, &back, 1);
    ms_vtp_free(&back);
}

static int is_empty(const ms_vtp *v)
{
    return !v->path && v->mesh.nv == 0 && v->mesh.nf == 0 && !v->mesh.x && !v->mesh.f &&
           v->npf == 0 && v->ncf == 0 && !v->pf && !v->cf;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_scratch(0, data, size);
    ms_vtp v;
    memset(&v, 0x5a, sizeof v); /* must come back overwritten */
    ms_err err = {0};
    int rc = ms_vtp_read(path, &v, &err);
    if (rc < 0) {
        fuzz_check_error("ms_vtp_read", rc, &err);
        if (!is_empty(&v))
            fuzz_fail("ms_vtp_read failed (%s) but left a non-empty result", err.msg);
        return 0;
    }
    check_result(&v, path);
    roundtrip(&v);
    ms_vtp_free(&v);
    if (!is_empty(&v))
        fuzz_fail("ms_vtp_free did not reset the result to {0}");
    return 0;
}
