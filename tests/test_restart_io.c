/*
 * Checkpoint files (checkpoint.h): a written checkpoint loads back into a
 * freshly initialised model with the same state, and every damaged file
 * (missing dataset, missing attribute, wrong shape, other format version,
 * truncated, not HDF5, missing) gives a one-line error naming the file and
 * the dataset, never a crash.
 */
#include <hdf5.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "checkpoint.h"
#include "harness.h"
#include "status.h"

static char dir[64];

static void small_config(ms_config *c)
{
    ms_config_defaults(c);
    c->surface.level = 2;
    c->surface.evolve = false;
    c->cells.n = 4;
    c->cells.eps = 0.08;
    c->cells.resolution = 4;
    c->time.dt = 0.005;
    c->time.t_end = 0.02;
}

/* a model after two steps, written to dir/checkpoint.h5 */
static int make_checkpoint(ms_model *m)
{
    ms_config c;
    small_config(&c);
    ms_err err;
    if (ms_model_init(m, &c, &err) < 0 || ms_model_step(m, 0.005, &err) < 0 ||
        ms_model_step(m, 0.005, &err) < 0 || ms_checkpoint_write(m, dir, &err) < 0) {
        ms_test_note("set-up failed: %s", err.msg);
        return -1;
    }
    return 0;
}

static void test_roundtrip(void)
{
    ms_model a, b;
    CHECK(make_checkpoint(&a) == 0);
    ms_config c;
    char path[128], ver[64];
    snprintf(path, sizeof path, "%s/checkpoint.h5", dir);
    ms_err err;
    CHECK_INT_EQ(ms_checkpoint_read_config(path, &c, ver, sizeof ver, &err), MS_OK);
    CHECK(strcmp(ver, ms_version()) == 0);
    CHECK_INT_EQ(c.cells.n, 4);
    CHECK(ms_model_init(&b, &c, &err) == MS_OK);
    int rc = ms_checkpoint_load(&b, path, &err);
    if (rc < 0)
        ms_test_note("load: %s", err.msg);
    CHECK_INT_EQ(rc, MS_OK);
    CHECK_INT_EQ((int)b.step, 2);
    CHECK(b.t == a.t);
    CHECK(memcmp(a.surf.mesh.x, b.surf.mesh.x, (size_t)a.surf.mesh.nv * 3 * sizeof(double)) == 0);
    CHECK(memcmp(a.fm.mesh.x, b.fm.mesh.x, (size_t)a.fm.mesh.nv * 3 * sizeof(double)) == 0);
    for (int i = 0; i < a.cells.n; ++i) {
        const ms_cell *p = &a.cells.cell[i], *q = &b.cells.cell[i];
        CHECK_INT_EQ(p->n, q->n);
        CHECK_INT_EQ(p->nt, q->nt);
        CHECK(memcmp(p->vid, q->vid, (size_t)p->n * sizeof(int)) == 0);
        CHECK(memcmp(p->phi, q->phi, (size_t)p->n * sizeof(double)) == 0);
        CHECK(memcmp(p->mu, q->mu, (size_t)p->n * sizeof(double)) == 0);
        CHECK(memcmp(p->mloc, q->mloc, (size_t)p->n * sizeof(double)) == 0);
        CHECK(memcmp(&p->rng, &q->rng, sizeof p->rng) == 0);
        CHECK(memcmp(p->e, q->e, sizeof p->e) == 0);
        CHECK_INT_EQ(p->n_neigh, q->n_neigh);
    }
    /* one more step in both: identical (a's solvers reset as after a checkpoint) */
    ms_model_reset_solvers(&a);
    CHECK(ms_model_step(&a, 0.005, &err) == MS_OK);
    CHECK(ms_model_step(&b, 0.005, &err) == MS_OK);
    for (int i = 0; i < a.cells.n; ++i)
        CHECK(memcmp(a.cells.cell[i].phi, b.cells.cell[i].phi,
                     (size_t)a.cells.cell[i].n * sizeof(double)) == 0);
    ms_model_free(&a);
    ms_model_free(&b);
}

/* damage a copy of the checkpoint with fn, then expect a load error whose
 * message contains every string in want */
typedef void (*damage_fn)(hid_t f);

/* apply fn to the file at path, opened for writing */
static void damage(const char *path, damage_fn fn)
{
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    hid_t f = H5Fopen(path, H5F_ACC_RDWR, H5P_DEFAULT);
    CHECK(f >= 0);
    fn(f);
    H5Fclose(f);
}

static void expect_error(const char *name, damage_fn fn, const char *want1, const char *want2)
{
    ms_model a, b;
    CHECK(make_checkpoint(&a) == 0);
    char path[128];
    snprintf(path, sizeof path, "%s/checkpoint.h5", dir);
    if (fn)
        damage(path, fn);
    ms_config c;
    small_config(&c);
    ms_err err = {0};
    CHECK(ms_model_init(&b, &c, &err) == MS_OK);
    int rc = ms_checkpoint_load(&b, path, &err);
    ms_test_note("%s: %s", name, err.msg);
    CHECK(rc < 0);
    CHECK(strstr(err.msg, path) != NULL);
    CHECK(want1 == NULL || strstr(err.msg, want1) != NULL);
    CHECK(want2 == NULL || strstr(err.msg, want2) != NULL);
    CHECK(strchr(err.msg, '\n') == NULL);
    ms_model_free(&a);
    ms_model_free(&b);
}

static void drop_phi(hid_t f)
{
    H5Ldelete(f, "/cells/phi", H5P_DEFAULT);
}

static void drop_lambda(hid_t f)
{
    hid_t g = H5Gopen2(f, "surface", H5P_DEFAULT);
    H5Adelete(g, "lambda_A");
    H5Gclose(g);
}

static void short_kappa(hid_t f)
{
    H5Ldelete(f, "/surface/kappa", H5P_DEFAULT);
    hsize_t n = 7;
    double v[7] = {0};
    hid_t sp = H5Screate_simple(1, &n, NULL);
    hid_t d = H5Dcreate2(f, "/surface/kappa", H5T_IEEE_F64LE, sp, H5P_DEFAULT, H5P_DEFAULT,
                         H5P_DEFAULT);
    H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v);
    H5Dclose(d);
    H5Sclose(sp);
}

static void future_format(hid_t f)
{
    int v = 99;
    hid_t a = H5Aopen(f, "format_version", H5P_DEFAULT);
    H5Awrite(a, H5T_NATIVE_INT, &v);
    H5Aclose(a);
}

static void test_damaged(void)
{
    expect_error("missing dataset", drop_phi, "/cells/phi", "missing");
    expect_error("missing attribute", drop_lambda, "/surface/lambda_A", "missing");
    expect_error("wrong shape", short_kappa, "/surface/kappa", "shape [7]");
    expect_error("format version", future_format, "format_version", "format 99");
}

static void test_truncated_and_foreign(void)
{
    ms_model a, b;
    CHECK(make_checkpoint(&a) == 0);
    char path[128];
    snprintf(path, sizeof path, "%s/checkpoint.h5", dir);
    FILE *fp = fopen(path, "rb");
    CHECK(fp != NULL);
    fseek(fp, 0, SEEK_END);
    long len = ftell(fp);
    fclose(fp);
    ms_config c;
    small_config(&c);
    ms_err err;
    CHECK(ms_model_init(&b, &c, &err) == MS_OK);
    /* cut at several lengths: always an error, never a crash */
    long cuts[] = {len / 2, len - 1000, 4000, 100};
    for (size_t k = 0; k < sizeof cuts / sizeof cuts[0]; ++k) {
        CHECK(ms_checkpoint_write(&a, dir, &err) == MS_OK);
        CHECK(truncate(path, cuts[k]) == 0);
        int rc = ms_checkpoint_load(&b, path, &err);
        ms_test_note("cut at %ld of %ld bytes: %s", cuts[k], len, err.msg);
        CHECK(rc < 0 && strstr(err.msg, path) != NULL);
        ms_model_free(&b);
        CHECK(ms_model_init(&b, &c, &err) == MS_OK);
    }
    fp = fopen(path, "w");
    fputs("[surface]\nlevel = 2\n", fp);
    fclose(fp);
    CHECK(ms_checkpoint_load(&b, path, &err) == MS_ERR_PARSE);
    CHECK(strstr(err.msg, "not an HDF5 file") != NULL);
    unlink(path);
    CHECK(ms_checkpoint_load(&b, path, &err) == MS_ERR_IO);
    ms_test_note("missing: %s", err.msg);
    CHECK(ms_checkpoint_read_config(path, &c, NULL, 0, &err) == MS_ERR_IO);
    ms_model_free(&a);
    ms_model_free(&b);
}

/* dir/name's bytes (malloc'ed, *len of them), or NULL */
static char *read_file(const char *name, size_t *len)
{
    char path[128];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    long n = f && fseek(f, 0, SEEK_END) == 0 ? ftell(f) : -1;
    if (n >= 0 && fseek(f, 0, SEEK_SET) == 0 && (buf = malloc((size_t)n + 1)) &&
        fread(buf, 1, (size_t)n, f) != (size_t)n) {
        free(buf);
        buf = NULL;
    }
    if (f)
        fclose(f);
    *len = n > 0 ? (size_t)n : 0;
    return buf;
}

/* The recorded last good state (ms_checkpoint_snap): its image is the
 * direct image of the same state byte for byte, also when the recording is
 * reused after steps that rebuild supports and change sizes; two direct
 * images of one state are equal (no time stamps), and so is the file that
 * ms_checkpoint_write writes. */
static void test_snapshot_image(void)
{
    ms_config c;
    small_config(&c);
    c.cells.v0 = 0.5; /* moving cells: supports are rebuilt */
    ms_model m;
    ms_err err;
    CHECK(ms_model_init(&m, &c, &err) == MS_OK);
    ms_checkpoint_snap *s = NULL;
    int updates0 = 0;
    for (int i = 0; i < m.cells.n; ++i)
        updates0 += m.cells.cell[i].support_updates;
    for (int round = 0; round < 4; ++round) {
        CHECK_INT_EQ(ms_checkpoint_snap_take(&m, &s, &err), MS_OK);
        void *a = NULL, *b = NULL, *d = NULL;
        size_t la = 0, lb = 0, ld = 0;
        CHECK_INT_EQ(ms_checkpoint_snap_image(s, &a, &la, &err), MS_OK);
        CHECK_INT_EQ(ms_checkpoint_image(&m, &b, &lb, &err), MS_OK);
        CHECK_INT_EQ(ms_checkpoint_image(&m, &d, &ld, &err), MS_OK);
        CHECK(la == lb && a && b && memcmp(a, b, la) == 0);
        CHECK(lb == ld && d && memcmp(b, d, lb) == 0);
        if (round == 0)
            ms_test_note("image %zu bytes, recording %zu bytes", lb, ms_checkpoint_snap_bytes(s));
        /* the checkpoint, written straight to its file, is the image byte
         * for byte */
        CHECK_INT_EQ(ms_checkpoint_write(&m, dir, &err), MS_OK);
        size_t lf = 0;
        char *file = read_file(MS_CHECKPOINT_FILE, &lf);
        CHECK(file && lf == lb && memcmp(file, b, lb) == 0);
        free(file);
        free(a);
        free(b);
        free(d);
        for (int k = 0; k < 3; ++k)
            CHECK(ms_model_step(&m, 0.01, &err) == MS_OK);
    }
    int updates = 0;
    for (int i = 0; i < m.cells.n; ++i)
        updates += m.cells.cell[i].support_updates;
    ms_test_note("support rebuilds during the rounds: %d", updates - updates0);
    CHECK(updates > updates0);
    /* the recording holds its own copy: changing the model does not change it */
    CHECK_INT_EQ(ms_checkpoint_snap_take(&m, &s, &err), MS_OK);
    void *a = NULL, *b = NULL;
    size_t la = 0, lb = 0;
    CHECK_INT_EQ(ms_checkpoint_image(&m, &b, &lb, &err), MS_OK);
    m.cells.cell[0].phi[0] += 1;
    CHECK_INT_EQ(ms_checkpoint_snap_image(s, &a, &la, &err), MS_OK);
    CHECK(la == lb && a && b && memcmp(a, b, la) == 0);
    free(a);
    free(b);
    ms_checkpoint_snap_free(s);
    CHECK(ms_checkpoint_snap_image(NULL, &a, &la, &err) == MS_ERR_ARG);
    ms_model_free(&m);
}

/* On a moving surface the recording derives /fine/x from the recorded
 * surface positions (checkpoint.c, REC_FINE_X) instead of copying the fine
 * mesh: its image is still the direct image byte for byte, and later moves
 * of the surface or the fine mesh do not change it. */
static void test_snapshot_moving_surface(void)
{
    ms_config c;
    small_config(&c);
    c.surface.evolve = true;
    c.surface.hold_time = 0;
    c.surface.perturbation = 0.05;
    c.surface.reduced_volume = 0.95;
    c.surface.ramp_time = 0.02;
    ms_model m;
    ms_err err;
    CHECK(ms_model_init(&m, &c, &err) == MS_OK);
    ms_checkpoint_snap *s = NULL;
    for (int round = 0; round < 3; ++round) {
        CHECK_INT_EQ(ms_checkpoint_snap_take(&m, &s, &err), MS_OK);
        void *a = NULL, *b = NULL;
        size_t la = 0, lb = 0;
        CHECK_INT_EQ(ms_checkpoint_snap_image(s, &a, &la, &err), MS_OK);
        CHECK_INT_EQ(ms_checkpoint_image(&m, &b, &lb, &err), MS_OK);
        CHECK(la == lb && a && b && memcmp(a, b, la) == 0);
        if (round > 0) { /* the fine mesh is not in the recording, and moves are not */
            CHECK(m.fine_interpolated);
            size_t fine = (size_t)m.fm.mesh.nv * 3 * sizeof(double);
            ms_test_note("round %d: recording %zu bytes, fine positions %zu bytes", round,
                         ms_checkpoint_snap_bytes(s), fine);
            const double fx = m.fm.mesh.x[0], sx = m.surf.mesh.x[0];
            m.fm.mesh.x[0] += 1;
            m.surf.mesh.x[0] += 1;
            void *d = NULL;
            size_t ld = 0;
            CHECK_INT_EQ(ms_checkpoint_snap_image(s, &d, &ld, &err), MS_OK);
            CHECK(ld == la && d && memcmp(d, a, la) == 0);
            free(d);
            m.fm.mesh.x[0] = fx;
            m.surf.mesh.x[0] = sx;
        }
        free(a);
        free(b);
        for (int k = 0; k < 2; ++k)
            CHECK(ms_model_step(&m, 0.005, &err) == MS_OK);
    }
    ms_checkpoint_snap_free(s);
    ms_model_free(&m);
}

/* /fine/x nudged by one ulp at one vertex: no longer the surface's
 * interpolation */
static void nudge_fine_x(hid_t f)
{
    hid_t d = H5Dopen2(f, "/fine/x", H5P_DEFAULT), sp = H5Dget_space(d);
    hsize_t dims[2];
    H5Sget_simple_extent_dims(sp, dims, NULL);
    double *x = malloc((size_t)dims[0] * 3 * sizeof(double));
    H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, x);
    x[3 * 17] = nextafter(x[3 * 17], 10.0);
    H5Dwrite(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, x);
    free(x);
    H5Sclose(sp);
    H5Dclose(d);
}

/* A model whose fine mesh follows the surface lazily (as on the ranks of a
 * distributed run that share their node's fine mesh) checks /fine/x in
 * slices instead of keeping it: it stays lazy, and what it then computes is
 * bitwise the whole load's.  A /fine/x that is not the surface's
 * interpolation is read whole instead, as by the whole load. */
static void test_lazy_fine_load(void)
{
    char path[128];
    snprintf(path, sizeof path, "%s/checkpoint.h5", dir);
    for (int nudged = 0; nudged < 2; ++nudged) {
        ms_model a, whole, lazy;
        CHECK(make_checkpoint(&a) == 0);
        if (nudged)
            damage(path, nudge_fine_x);
        ms_config c;
        small_config(&c);
        ms_err err;
        CHECK(ms_model_init(&whole, &c, &err) == MS_OK);
        CHECK(ms_model_init(&lazy, &c, &err) == MS_OK);
        CHECK_INT_EQ(ms_finemesh_move(&lazy.fm, &lazy.surf.mesh, &err), MS_OK); /* lazy now */
        CHECK_INT_EQ(ms_checkpoint_load(&whole, path, &err), MS_OK);
        CHECK_INT_EQ(ms_checkpoint_load(&lazy, path, &err), MS_OK);
        CHECK_INT_EQ(lazy.fm.all_current, nudged); /* kept lazy only where it may be */
        const size_t nv = (size_t)whole.fm.mesh.nv;
        ms_finemesh_ensure_all(&lazy.fm);
        CHECK(!memcmp(lazy.fm.mesh.x, whole.fm.mesh.x, 3 * nv * sizeof(double)));
        CHECK(!memcmp(lazy.fm.geom.mass, whole.fm.geom.mass, nv * sizeof(double)));
        CHECK(!memcmp(lazy.fm.geom.normal, whole.fm.geom.normal, 3 * nv * sizeof(double)));
        CHECK((whole.fm.mesh.x[3 * 17] != a.fm.mesh.x[3 * 17]) == nudged);
        for (int i = 0; i < a.cells.n; ++i)
            CHECK(!memcmp(lazy.cells.cell[i].com, whole.cells.cell[i].com, 3 * sizeof(double)));
        ms_model_free(&a);
        ms_model_free(&whole);
        ms_model_free(&lazy);
    }
}

int main(void)
{
    snprintf(dir, sizeof dir, "/tmp/ms-restart-io-XXXXXX");
    if (!mkdtemp(dir))
        return 1;
    RUN(test_roundtrip);
    RUN(test_damaged);
    RUN(test_truncated_and_foreign);
    RUN(test_snapshot_image);
    RUN(test_snapshot_moving_surface);
    RUN(test_lazy_fine_load);
    char p[128];
    snprintf(p, sizeof p, "%s/checkpoint.h5", dir);
    unlink(p);
    rmdir(dir);
    return ms_test_summary();
}
