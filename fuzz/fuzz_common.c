/*
 * Scratch files, contract checks and the mesh round trip shared by the
 * harnesses (see fuzz.h).
 */
#define _GNU_SOURCE /* memfd_create */

#include "fuzz.h"

#include <errno.h>
#include <fcntl.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "meshio.h"

#define FUZZ_NDIRFILES 4

static struct {
    int fd[FUZZ_NSLOTS];        /* -1 until opened */
    char path[FUZZ_NSLOTS][600];
    char dir[512];              /* mkdtemp directory, "" until created */
    char dfile[FUZZ_NDIRFILES][700];
    int ndfile;
    int ready;
} g;

void fuzz_fail(const char *fmt, ...)
{
    va_list ap;
    fputs("fuzz: contract broken: ", stderr);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    fflush(stderr);
    abort();
}

static void cleanup(void)
{
    for (int i = 0; i < FUZZ_NSLOTS; ++i)
        if (g.fd[i] >= 0 && strncmp(g.path[i], "/proc/", 6) != 0)
            unlink(g.path[i]);
    for (int i = 0; i < g.ndfile; ++i) {
        char tmp[720];
        unlink(g.dfile[i]);
        snprintf(tmp, sizeof tmp, "%s.tmp", g.dfile[i]);
        unlink(tmp);
    }
    if (g.dir[0])
        rmdir(g.dir);
}

static void make_dir(void)
{
    if (g.dir[0])
        return;
    const char *t = getenv("TMPDIR");
    snprintf(g.dir, sizeof g.dir, "%s/ms-fuzz-XXXXXX", t && t[0] ? t : "/tmp");
    if (!mkdtemp(g.dir)) {
        int e = errno;
        g.dir[0] = '\0';
        fuzz_fail("cannot create a scratch directory: %s", strerror(e));
    }
}

static void init(void)
{
    if (g.ready)
        return;
    g.ready = 1;
    for (int i = 0; i < FUZZ_NSLOTS; ++i)
        g.fd[i] = -1;
    atexit(cleanup);
}

/* Open slot i: a memfd reachable through /proc, else a file in g.dir. */
static void open_slot(int i)
{
    int fd = memfd_create("ms-fuzz", MFD_CLOEXEC);
    if (fd >= 0) {
        snprintf(g.path[i], sizeof g.path[i], "/proc/self/fd/%d", fd);
        if (access(g.path[i], R_OK) == 0) {
            g.fd[i] = fd;
            return;
        }
        close(fd);
    }
    make_dir();
    snprintf(g.path[i], sizeof g.path[i], "%s/input%d", g.dir, i);
    fd = open(g.path[i], O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    if (fd < 0)
        fuzz_fail("cannot create %s: %s", g.path[i], strerror(errno));
    g.fd[i] = fd;
}

const char *fuzz_scratch(int slot, const void *data, size_t size)
{
    init();
    if (slot < 0 || slot >= FUZZ_NSLOTS)
        fuzz_fail("scratch slot %d out of range", slot);
    if (g.fd[slot] < 0)
        open_slot(slot);
    int fd = g.fd[slot];
    if (ftruncate(fd, 0) != 0)
        fuzz_fail("cannot truncate %s: %s", g.path[slot], strerror(errno));
    const char *p = data;
    size_t done = 0;
    while (done < size) {
        ssize_t w = pwrite(fd, p + done, size - done, (off_t)done);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0)
            fuzz_fail("cannot write %s: %s", g.path[slot], strerror(errno));
        done += (size_t)w;
    }
    return g.path[slot];
}

const char *fuzz_dir_path(const char *name)
{
    init();
    make_dir();
    char p[700];
    snprintf(p, sizeof p, "%s/%s", g.dir, name);
    for (int i = 0; i < g.ndfile; ++i)
        if (strcmp(g.dfile[i], p) == 0)
            return g.dfile[i];
    if (g.ndfile == FUZZ_NDIRFILES)
        fuzz_fail("more than %d scratch directory files", FUZZ_NDIRFILES);
    memcpy(g.dfile[g.ndfile], p, sizeof p);
    return g.dfile[g.ndfile++];
}

void fuzz_check_error(const char *what, int rc, const ms_err *err)
{
    if (rc >= 0)
        fuzz_fail("%s: status %d is not an error", what, rc);
    if (err->code != rc)
        fuzz_fail("%s: returned %d but err.code is %d", what, rc, err->code);
    if (!memchr(err->msg, '\0', sizeof err->msg))
        fuzz_fail("%s: error message not NUL-terminated", what);
    if (!err->msg[0])
        fuzz_fail("%s: error %d without a message", what, rc);
}

static int same_mesh(const ms_mesh *a, const ms_mesh *b)
{
    return a->nv == b->nv && a->nf == b->nf &&
           memcmp(a->x, b->x, (size_t)a->nv * 3 * sizeof *a->x) == 0 &&
           memcmp(a->f, b->f, (size_t)a->nf * 3 * sizeof *a->f) == 0;
}

void fuzz_mesh_roundtrip(const ms_mesh *m)
{
    ms_err err = {0};
    if (m->nv <= 0 || m->nf <= 0 || !m->x || !m->f)
        fuzz_fail("reader succeeded with an empty mesh (nv %d, nf %d)", m->nv, m->nf);
    int rc = ms_mesh_validate(m, &err);
    if (rc < 0)
        fuzz_check_error("ms_mesh_validate", rc, &err);

    static const char *const names[2] = {"rt.off", "rt.ply"};
    for (int k = 0; k < 2; ++k) {
        const char *p = fuzz_dir_path(names[k]);
        rc = k == 0 ? ms_mesh_write_off(p, m, &err) : ms_mesh_write_ply(p, m, &err);
        if (rc < 0)
            fuzz_fail("%s of an accepted mesh failed: %s", k ? "write_ply" : "write_off",
                      err.msg);
        ms_mesh back = {0};
        rc = k == 0 ? ms_mesh_read_off(p, &back, &err) : ms_mesh_read_ply(p, &back, &err);
        if (rc < 0)
            fuzz_fail("re-reading the written %s failed: %s", names[k], err.msg);
        if (!same_mesh(m, &back))
            fuzz_fail("%s round trip changed the mesh (nv %d -> %d, nf %d -> %d)", names[k],
                      m->nv, back.nv, m->nf, back.nf);
        ms_mesh_free(&back);
    }
}
