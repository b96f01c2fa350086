/*
 * Fuzz harness: the ParaView collection reader, ms_pvd_read()
 * (src/meshio.c).
 *
 * Input: the bytes of a .pvd file, as is.  Checked on every input:
 *  - failure: a negative status with err.code equal to it and a non-empty
 *    message, and the collection left empty ({0}) as meshio.h promises;
 *  - success: the path copied, n >= 0, every time finite and every file
 *    name non-empty and free of control characters;
 *  - round trip: the entries written with ms_pvd_init() and ms_pvd_add()
 *    (the writer of a run's collections) read back as the same times bit
 *    for bit and the same names.  The writer refuses absolute names
 *    ('/' or '\\' first), which the reader accepts: for such a collection
 *    the add must fail with MS_ERR_ARG and the round trip stops there.
 */
#include <string.h>

#include "fuzz.h"
#include "meshio.h"

static int is_empty(const ms_pvd *p)
{
    return !p->path && p->n == 0 && p->cap == 0 && !p->time && !p->file;
}

static void roundtrip(const ms_pvd *p)
{
    const char *out = fuzz_dir_path("rt.pvd");
    ms_pvd w;
    ms_err err = {0};
    int rc = ms_pvd_init(&w, out, &err);
    if (rc < 0)
        fuzz_fail("ms_pvd_init failed: %s", err.msg);
    int n = 0;
    for (; n < p->n; ++n) {
        int absolute = p->file[n][0] == '/' || p->file[n][0] == '\\';
        rc = ms_pvd_add(&w, p->time[n], p->file[n], &err);
        if (absolute) {
            if (rc != MS_ERR_ARG)
                fuzz_fail("ms_pvd_add accepted the absolute name '%s' (%d)", p->file[n], rc);
            fuzz_check_error("ms_pvd_add", rc, &err);
            if (w.n != n)
                fuzz_fail("a failed ms_pvd_add changed the list (%d -> %d)", n, w.n);
            break;
        }
        if (rc < 0)
            fuzz_fail("ms_pvd_add of entry %d of an accepted .pvd failed: %s", n, err.msg);
    }
    ms_pvd_free(&w);
    ms_pvd back;
    rc = ms_pvd_read(out, &back, &err);
    if (rc < 0)
        fuzz_fail("re-reading the written .pvd failed: %s", err.msg);
    if (back.n != n)
        fuzz_fail("pvd round trip: %d entries became %d", n, back.n);
    for (int i = 0; i < n; ++i) {
        if (memcmp(&back.time[i], &p->time[i], sizeof(double)) != 0)
            fuzz_fail("pvd round trip: time %d changed (%.17g -> %.17g)", i, p->time[i],
                      back.time[i]);
        if (strcmp(back.file[i], p->file[i]) != 0)
            fuzz_fail("pvd round trip: file name %d changed", i);
    }
    ms_pvd_free(&back);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_scratch(0, data, size);
    ms_pvd p;
    memset(&p, 0x5a, sizeof p); /* must come back overwritten */
    ms_err err = {0};
    int rc = ms_pvd_read(path, &p, &err);
    if (rc < 0) {
        fuzz_check_error("ms_pvd_read", rc, &err);
        if (!is_empty(&p))
            fuzz_fail("ms_pvd_read failed (%s) but left a non-empty collection", err.msg);
        return 0;
    }
    if (!p.path || strcmp(p.path, path) != 0)
        fuzz_fail("ms_pvd_read: path not copied");
    if (p.n < 0 || p.n > p.cap || (p.n > 0 && (!p.time || !p.file)))
        fuzz_fail("ms_pvd_read: n %d, cap %d", p.n, p.cap);
    for (int i = 0; i < p.n; ++i) {
        if (!(p.time[i] - p.time[i] == 0))
            fuzz_fail("ms_pvd_read: time %d is not finite", i);
        if (!p.file[i] || !p.file[i][0])
            fuzz_fail("ms_pvd_read: entry %d without a file name", i);
        for (const char *s = p.file[i]; *s; ++s)
            if ((unsigned char)*s < 0x20 || *s == 0x7f)
                fuzz_fail("ms_pvd_read: file name %d with a control character", i);
    }
    roundtrip(&p);
    ms_pvd_free(&p);
    if (!is_empty(&p))
        fuzz_fail("ms_pvd_free did not reset the collection to {0}");
    return 0;
}
