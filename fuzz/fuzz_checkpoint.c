/*
 * Fuzz harness: the checkpoint reader of runs with cells (src/checkpoint.c):
 * ms_checkpoint_load(), ms_checkpoint_read_config(), ms_checkpoint_read_kind().
 *
 * Structure-aware.  Raw bytes would mostly exercise libhdf5's own file
 * parser, which is not ours and not hardened against hostile files (see
 * docs/robustness.md).  Instead, at start-up the harness builds one small
 * valid checkpoint with the library itself (2 cells, eps 0.141, surface
 * level 1 = 42 vertices, fine mesh 642 vertices, one step; about 110 kB,
 * ms_checkpoint_image), and each input is a little program of mutations
 * that are applied through the HDF5 API to an in-memory copy (core
 * driver): scalar attributes set to extreme, negative, NaN values or other
 * types and shapes, datasets resized, retyped, truncated, entries changed
 * (vertex ids out of range, non-ascending or repeated ids, support_ptr not
 * monotone, ...), objects deleted, swapped, replaced by soft/external links
 * or by an object of the other kind, the config_ini text replaced or
 * spliced with bytes of the input, string attributes replaced; and
 * mutations that keep the meaning (chunked and deflated storage,
 * big-endian types, extra objects), after which the load must succeed and
 * give the state of the original.
 *
 * Input: byte 0 chooses the mode: (byte0 % 16) == 15 is the plain-byte
 * mode (the image itself truncated, bits flipped, bytes overwritten at
 * offsets given by the input; MS_FUZZ_CKPT_RAW=0 in the environment turns
 * it off, since crashes there are mostly libhdf5's); bit 4 of byte 0 asks
 * for a write/read round trip of an accepted checkpoint, bits 5 to 7
 * together for ms_model_free() and a new model after a failed load.  The
 * rest is a sequence of operations: one byte op (% OP_COUNT), one byte
 * target (% the table size), then parameter bytes as each op reads them
 * (missing bytes read as 0).  An empty input is the unmodified checkpoint.
 *
 * Then, as `run --restart` does: ms_checkpoint_read_kind() and
 * ms_checkpoint_read_config() of the file, and ms_checkpoint_load() into a
 * model built by ms_model_init() from the original configuration (one
 * model, reused: see restore()).  Where the stored configuration parses to
 * another, cheap one (no larger meshes, at most 4 cells) the program's path
 * is taken in full: ms_model_init() of it, then the load, then free.
 * Checked:
 *  - every call: status < 0 with err.code equal to it and a one-line
 *    message naming the file, or success; no HDF5 object left open after
 *    the input (H5Fget_obj_count);
 *  - a load that fails leaves a model that ms_model_free() can free;
 *  - an accepted checkpoint gives a consistent model: restarted set, the
 *    configured number of cells, supports ascending lists of distinct fine
 *    vertices, frames in range with their times, the configuration's
 *    triangles; ms_watchdog_model() runs (any result); with the round-trip
 *    bit, ms_checkpoint_image() of it loads back to the same state
 *    (fingerprint of everything a checkpoint stores);
 *  - meaning-preserving mutations only: the load succeeds with the
 *    original state.
 * Crashes, leaks, out-of-bounds accesses and undefined behaviour are left
 * to the sanitizers, hangs to libFuzzer's -timeout.
 *
 * Environment: MS_FUZZ_VERBOSE (a line per call on stderr), MS_FUZZ_STATS
 * (counts at exit), MS_FUZZ_CKPT_RAW=0 (no plain-byte mode; =only: every
 * input in the plain-byte mode, byte 0 then only carries bits 4 to 7),
 * MS_FUZZ_CKPT_KNOWN=0 (not the inputs of the bug marked FIXED BUG below,
 * string arrays where one string is expected).  The checkpoints are
 * written as files of the scratch directory (fuzz_dir_path), not memfds:
 * libhdf5 resolves the path of a file it opens, and /proc/self/fd/N of a
 * memfd has none.
 */
#include <hdf5.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "checkpoint.h"
#include "fuzz.h"
#include "model.h"
#include "watchdog.h"

/* In the plain-byte mode libhdf5 asks for sizes read from the corrupt file
 * (up to 2^63 bytes) and copes with NULL, as it does without ASan. */
const char *__asan_default_options(void);
const char *__asan_default_options(void) { return "allocator_may_return_null=1"; }

/* ---- the base checkpoint ----------------------------------------------- */

static const char *const base_sets[] = {
    "surface.level=1",   "surface.evolve=false", "cells.n=2",         "cells.eps=0.141",
    "cells.packing=0.99", "cells.resolution=4",  "cells.margin=2",    "time.dt=0.005",
    "output.dir=fuzz-checkpoint"};

static struct {
    int ready;
    int raw_ok;          /* plain-byte mode enabled */
    int raw_only;        /* MS_FUZZ_CKPT_RAW=only: every input in that mode */
    int verbose;         /* MS_FUZZ_VERBOSE set: one line per call on stderr */
    int known;           /* also inputs that hit the fixed bug below (MS_FUZZ_CKPT_KNOWN=0: not) */
    ms_config cfg;       /* the base configuration */
    ms_model m;          /* built from cfg, holds the original state between inputs */
    void *img;           /* the original checkpoint image */
    size_t len;
    const char *orig_path;
    uint64_t fp;         /* fingerprint of the original state */
    int *tri;            /* the configuration's surface triangles */
    int nf, nvf;
    long total;          /* support vertices of all cells */
    long stat[8];        /* inputs, accepted, reinit, fresh-config path, raw, ... */
} B;

enum { ST_INPUTS, ST_ACCEPTED, ST_REINIT, ST_FRESH, ST_RAW, ST_KEEP, ST_RESTORE };

/* ---- fingerprint of everything a checkpoint stores ---------------------- */

static uint64_t h_bytes(uint64_t h, const void *p, size_t n)
{
    const unsigned char *s = p;
    for (size_t i = 0; i < n; ++i) {
        h ^= s[i];
        h *= 1099511628211ULL;
    }
    return h;
}

#define HV(x) (h = h_bytes(h, &(x), sizeof(x)))
#define HA(p, n) (h = (p) ? h_bytes(h, (p), (size_t)(n) * sizeof *(p)) : h_bytes(h, "0", 1))

static uint64_t fingerprint(const ms_model *m)
{
    uint64_t h = 1469598103934665603ULL;
    const ms_helfrich *s = &m->surf;
    const int nv = s->mesh.nv, nf = s->mesh.nf;
    HV(nv);
    HV(nf);
    HA(s->mesh.x, 3 * nv);
    HA(s->mesh.f, 3 * nf);
    HA(s->kappa, nv);
    HA(s->H, nv);
    HA(s->vn, nv);
    if (s->work)
        HA(s->work + 4 * nv, 12 * nv);
    HV(s->t);
    HV(s->step);
    HV(s->lambda_A);
    HV(s->lambda_V);
    HV(s->energy);
    HV(s->opts.area_target);
    HV(s->opts.volume_start);
    HV(s->opts.volume_end);
    HV(s->opts.ramp_start);
    HV(s->opts.ramp_time);
    HV(s->opts.exact_constraints);
    HV(s->newton_iters);
    HV(s->gmres_iters);
    HV(s->n_factor);
    HV(m->fm.levels);
    HV(m->fm.mesh.nv);
    HA(m->fm.mesh.x, 3 * m->fm.mesh.nv);
    const ms_cells *c = &m->cells;
    HV(c->n);
    HV(c->t);
    HV(c->step);
    for (int i = 0; c->cell && i < c->n; ++i) {
        const ms_cell *cl = &c->cell[i];
        const int n = cl->n;
        HV(cl->n);
        HA(cl->vid, n);
        HA(cl->hop, n);
        HA(cl->phi, n);
        HA(cl->mu, n);
        HA(cl->have_old ? cl->phi_old : cl->phi, n); /* as the writer stores it */
        HA(cl->mloc, n);
        HA(cl->mold, n);
        HV(cl->have_old);
        HV(cl->n_neigh);
        HV(cl->support_updates);
        HV(cl->e);
        HV(cl->centre);
        HV(cl->com);
        HV(cl->mass);
        HV(cl->mass0);
        HV(cl->rng.s);
        HV(cl->n_factor);
        HV(cl->n_solves);
    }
    HV(m->t);
    HV(m->step);
    HA(m->prev_com, 3 * c->n);
    HV(m->prev_t);
    HV(m->n_split);
    HV(m->next_frame);
    HV(m->next_row);
    HV(m->next_ckpt);
    HV(m->last_frame_t);
    HV(m->frames);
    if (m->frames > 0 && m->frames <= m->frame_cap)
        HA(m->frame_t, m->frames);
    HV(m->series_bytes);
    HV(m->cells_bytes);
    return h;
}

/* ---- files ---------------------------------------------------------------- */

/* Write a checkpoint image to the file `name` of the scratch directory and
 * return its path.  (Not fuzz_scratch(): libhdf5 resolves the path of a
 * file it opens, and the memfd behind /proc/self/fd/N has none.) */
static const char *put_file(const char *name, const void *data, size_t size)
{
    const char *p = fuzz_dir_path(name);
    FILE *fp = fopen(p, "wb");
    if (!fp || fwrite(data, 1, size, fp) != size || fclose(fp) != 0)
        fuzz_fail("cannot write %s", p);
    return p;
}

/* ---- checks ------------------------------------------------------------- */

static void check_open_objects(const char *when)
{
    ssize_t k = H5Fget_obj_count(H5F_OBJ_ALL, H5F_OBJ_ALL);
    if (k != 0)
        fuzz_fail("%zd HDF5 objects left open %s", k, when);
}

static void say(const char *what, int rc, const ms_err *err)
{
    if (B.verbose)
        fprintf(stderr, "  %s: %s\n", what, rc < 0 ? err->msg : "ok");
}

/* a failed call: the usual contract, plus one line naming the file */
static void check_fail(const char *what, int rc, const ms_err *err, const char *path)
{
    fuzz_check_error(what, rc, err);
    if (strchr(err->msg, '\n'))
        fuzz_fail("%s: message of more than one line: %s", what, err->msg);
    if (!strstr(err->msg, path))
        fuzz_fail("%s: message does not name the file: %s", what, err->msg);
}

static void check_model(const ms_model *m, const ms_config *c)
{
    const ms_cells *cs = &m->cells;
    const int nvf = m->fm.mesh.nv;
    if (!m->restarted)
        fuzz_fail("ms_checkpoint_load succeeded without setting restarted");
    if (cs->n != c->cells.n || !cs->cell)
        fuzz_fail("loaded %d cells, configured %d", cs->n, c->cells.n);
    for (int i = 0; i < cs->n; ++i) {
        const ms_cell *cl = &cs->cell[i];
        if (cl->n < 1 || cl->n > nvf)
            fuzz_fail("cell %d: support of %d vertices (fine mesh %d)", i, cl->n, nvf);
        for (int k = 0; k < cl->n; ++k)
            if (cl->vid[k] < 0 || cl->vid[k] >= nvf || (k > 0 && cl->vid[k] <= cl->vid[k - 1]))
                fuzz_fail("cell %d: support entry %d = %d not ascending in [0, %d)", i, k,
                          cl->vid[k], nvf);
        if (cl->n_neigh < 0 || cl->n_neigh >= cs->n)
            fuzz_fail("cell %d: %d neighbours of %d cells", i, cl->n_neigh, cs->n);
    }
    if (m->frames < 0 || m->frames > 100000000 || m->frames > m->frame_cap ||
        (m->frames > 0 && !m->frame_t))
        fuzz_fail("frames %d, frame_cap %d", m->frames, m->frame_cap);
    ms_watchdog_opts o;
    ms_watchdog_opts_default(&o);
    ms_err err = {0};
    int rc = ms_watchdog_model(m, &o, &err);
    if (rc < 0)
        fuzz_check_error("ms_watchdog_model", rc, &err);
    int hist[32];
    ms_model_neighbour_histogram(m, hist);
}

/* ---- the model between inputs -------------------------------------------- */

static void build_model(void)
{
    ms_err err = {0};
    if (ms_model_init(&B.m, &B.cfg, &err) < 0)
        fuzz_fail("ms_model_init of the base configuration: %s", err.msg);
}

/* Bring B.m back to the original state after an input: nothing to do when
 * the fingerprint says the load left (or put back) every stored value as
 * it was; otherwise load the original checkpoint, and if that fails or
 * does not give the original state, free the model and build it anew. */
static void restore(int force)
{
    if (!force && fingerprint(&B.m) == B.fp && B.m.cells.n == B.cfg.cells.n) {
        B.stat[ST_KEEP]++;
        return;
    }
    B.stat[ST_RESTORE]++;
    ms_err err = {0};
    if (ms_checkpoint_load(&B.m, B.orig_path, &err) >= 0 && fingerprint(&B.m) == B.fp)
        return;
    B.stat[ST_REINIT]++;
    ms_model_free(&B.m);
    build_model();
    if (ms_checkpoint_load(&B.m, B.orig_path, &err) < 0)
        fuzz_fail("the original checkpoint does not load into a new model: %s", err.msg);
    if (fingerprint(&B.m) != B.fp)
        fuzz_fail("the original checkpoint loads to another state");
}

static void print_stats(void)
{
    if (getenv("MS_FUZZ_STATS"))
        fprintf(stderr, "fuzz_checkpoint: %ld inputs (%ld raw), %ld loads accepted, %ld with "
                        "another configuration; after the input: model kept %ld, reloaded "
                        "%ld, rebuilt %ld\n",
                B.stat[ST_INPUTS], B.stat[ST_RAW], B.stat[ST_ACCEPTED], B.stat[ST_FRESH],
                B.stat[ST_KEEP], B.stat[ST_RESTORE], B.stat[ST_REINIT]);
}

static void setup(void)
{
    if (B.ready)
        return;
    B.ready = 1;
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    const char *raw = getenv("MS_FUZZ_CKPT_RAW");
    B.raw_ok = !(raw && raw[0] == '0');
    B.raw_only = raw && !strcmp(raw, "only");
    B.verbose = getenv("MS_FUZZ_VERBOSE") != NULL;
    const char *known = getenv("MS_FUZZ_CKPT_KNOWN");
    B.known = !(known && known[0] == '0'); /* the bug is fixed: on unless turned off */
    ms_err err = {0};
    ms_config_defaults(&B.cfg);
    for (size_t i = 0; i < sizeof base_sets / sizeof base_sets[0]; ++i)
        if (ms_config_set(&B.cfg, base_sets[i], &err) < 0)
            fuzz_fail("base configuration: %s", err.msg);
    build_model();
    ms_model *m = &B.m;
    if (ms_model_step(m, B.cfg.time.dt, &err) < 0)
        fuzz_fail("step of the base model: %s", err.msg);
    /* an output schedule as ms_model_run leaves it after two frames */
    if (m->frame_cap < 16) {
        double *ft = realloc(m->frame_t, 16 * sizeof *ft);
        if (!ft)
            fuzz_fail("out of memory");
        m->frame_t = ft;
        m->frame_cap = 16;
    }
    m->frames = 2;
    m->frame_t[0] = 0;
    m->frame_t[1] = m->t;
    m->last_frame_t = m->t;
    m->next_frame = m->t + 0.25;
    m->next_row = m->t + 0.05;
    m->next_ckpt = m->t + 1;
    m->series_bytes = 391;
    m->cells_bytes = 873;
    if (ms_checkpoint_image(m, &B.img, &B.len, &err) < 0)
        fuzz_fail("ms_checkpoint_image of the base model: %s", err.msg);
    B.orig_path = put_file("original.h5", B.img, B.len);
    B.nf = m->surf.mesh.nf;
    B.nvf = m->fm.mesh.nv;
    B.tri = malloc((size_t)B.nf * 3 * sizeof *B.tri);
    if (!B.tri)
        fuzz_fail("out of memory");
    memcpy(B.tri, m->surf.mesh.f, (size_t)B.nf * 3 * sizeof *B.tri);
    for (int i = 0; i < m->cells.n; ++i)
        B.total += m->cells.cell[i].n;
    if (ms_checkpoint_load(m, B.orig_path, &err) < 0)
        fuzz_fail("the base checkpoint does not load: %s", err.msg);
    B.fp = fingerprint(m);
    check_model(m, &B.cfg);
    atexit(print_stats);
}

/* ---- reading the input ------------------------------------------------------ */

typedef struct src {
    const uint8_t *p;
    size_t n, pos;
} src;

static unsigned u8(src *s) { return s->pos < s->n ? s->p[s->pos++] : 0u; }
static unsigned u16(src *s) { return u8(s) | u8(s) << 8; }
static uint32_t u32(src *s) { return (uint32_t)u16(s) | (uint32_t)u16(s) << 16; }
static uint64_t u64(src *s) { return (uint64_t)u32(s) | (uint64_t)u32(s) << 32; }

/* up to max bytes of the input (count from the input) into buf */
static size_t take_bytes(src *s, char *buf, size_t max)
{
    size_t k = u16(s) % (max + 1);
    if (k > s->n - s->pos)
        k = s->n - s->pos;
    memcpy(buf, s->p + s->pos, k);
    s->pos += k;
    return k;
}

/* ---- the objects of a checkpoint ---------------------------------------- */

typedef struct obj {
    const char *grp, *name;
    char type; /* d double, f float32 (none), i int32, l int64, u uint64, s string */
} obj;

static const obj attrs[] = {
    {"/", "format_version", 'i'},     {"/", "program", 's'},
    {"/", "program_version", 's'},    {"/", "kind", 's'},
    {"/", "time", 'd'},               {"/", "step", 'l'},
    {"surface", "t", 'd'},            {"surface", "step", 'l'},
    {"surface", "lambda_A", 'd'},     {"surface", "lambda_V", 'd'},
    {"surface", "energy", 'd'},       {"surface", "area_target", 'd'},
    {"surface", "volume_start", 'd'}, {"surface", "volume_end", 'd'},
    {"surface", "ramp_start", 'd'},   {"surface", "ramp_time", 'd'},
    {"surface", "exact_constraints", 'l'}, {"surface", "newton_iters", 'l'},
    {"surface", "gmres_iters", 'l'},  {"surface", "n_factor", 'l'},
    {"fine", "levels", 'l'},          {"cells", "n", 'l'},
    {"cells", "t", 'd'},              {"cells", "step", 'l'},
    {"model", "prev_t", 'd'},         {"model", "t", 'd'},
    {"model", "step", 'l'},           {"model", "n_split", 'l'},
    {"run", "next_frame", 'd'},       {"run", "next_row", 'd'},
    {"run", "next_checkpoint", 'd'},  {"run", "last_frame_t", 'd'},
    {"run", "frames", 'l'},           {"run", "series_bytes", 'l'},
    {"run", "cells_bytes", 'l'},
};
#define NATTR (sizeof attrs / sizeof attrs[0])

static const obj dsets[] = {
    {"surface", "x", 'd'},         {"surface", "triangles", 'i'}, {"surface", "kappa", 'd'},
    {"surface", "H", 'd'},         {"surface", "vn", 'd'},        {"surface", "gmres_guess", 'd'},
    {"fine", "x", 'd'},            {"cells", "support_ptr", 'l'}, {"cells", "vid", 'i'},
    {"cells", "hop", 'i'},         {"cells", "phi", 'd'},         {"cells", "mu", 'd'},
    {"cells", "phi_old", 'd'},     {"cells", "mloc", 'd'},        {"cells", "mold", 'd'},
    {"cells", "have_old", 'i'},    {"cells", "n_neigh", 'i'},     {"cells", "support_updates", 'i'},
    {"cells", "e", 'd'},           {"cells", "centre", 'd'},      {"cells", "com", 'd'},
    {"cells", "mass", 'd'},        {"cells", "mass0", 'd'},       {"cells", "n_factor", 'l'},
    {"cells", "n_solves", 'l'},    {"cells", "rng", 'u'},         {"model", "prev_com", 'd'},
    {"run", "frame_times", 'd'},   {"/", "config_ini", 's'},
};
#define NDSET (sizeof dsets / sizeof dsets[0])

static const char *const groups[] = {"surface", "fine", "cells", "model", "run"};
#define NGROUP (sizeof groups / sizeof groups[0])

/* every link name of the file, for links and deletions: datasets, then groups */
static void link_path(unsigned k, char *buf, size_t n)
{
    k %= (unsigned)(NDSET + NGROUP);
    if (k < NDSET) {
        if (!strcmp(dsets[k].grp, "/"))
            snprintf(buf, n, "/%s", dsets[k].name);
        else
            snprintf(buf, n, "/%s/%s", dsets[k].grp, dsets[k].name);
    } else {
        snprintf(buf, n, "/%s", groups[k - NDSET]);
    }
}

static hid_t open_grp(hid_t f, const char *grp)
{
    if (!strcmp(grp, "/"))
        return H5Gopen2(f, "/", H5P_DEFAULT);
    if (H5Lexists(f, grp, H5P_DEFAULT) <= 0)
        return -1;
    hid_t o = H5Oopen(f, grp, H5P_DEFAULT);
    if (o < 0)
        return -1;
    int is_group = H5Iget_type(o) == H5I_GROUP;
    H5Oclose(o);
    return is_group ? H5Gopen2(f, grp, H5P_DEFAULT) : -1;
}

/* ---- values ---------------------------------------------------------------- */

typedef struct val {
    int64_t i;
    uint64_t u;
    double d;
} val;

static val from_int(int64_t i) { return (val){i, (uint64_t)i, (double)i}; }
/* two's complement wrap-around, without signed overflow */
static int64_t wrap(uint64_t u)
{
    int64_t i;
    memcpy(&i, &u, sizeof i);
    return i;
}
static val from_dbl(double d)
{
    val v = {0, 0, d};
    if (d == d && fabs(d) < 9e18) {
        v.i = (int64_t)d;
        v.u = (uint64_t)v.i;
    } else if (d == d) {
        v.i = d > 0 ? INT64_MAX : INT64_MIN;
        v.u = d > 0 ? UINT64_MAX : 0;
    }
    return v;
}

/* A value for an entry or attribute whose current value is cur: an edge
 * value, one relative to cur or to the checkpoint's sizes, or raw bits. */
static val pick_value(src *s, val cur)
{
    static const double dedge[] = {NAN,   INFINITY, -INFINITY, 0.0,     -0.0,   1e308,
                                   -1e308, 4.9e-324, 1.0,      -1.0,    0.5,    2147483648.0,
                                   9.3e18, 1e-300,  1e300,     0.005,   -0.005, 1e-12};
    static const int64_t iedge[] = {0, 1, -1, 2, 3, INT32_MAX, INT32_MIN, (int64_t)INT32_MAX + 1,
                                    (int64_t)UINT32_MAX, (int64_t)1 << 32,
                                    ((int64_t)1 << 32) + 2, INT64_MAX, INT64_MIN, 100000000,
                                    100000001, -2, (int64_t)1 << 53};
    const unsigned k = u8(s);
    const size_t nd = sizeof dedge / sizeof dedge[0], ni = sizeof iedge / sizeof iedge[0];
    if (k < 64)
        return from_dbl(dedge[k % nd]);
    if (k < 128)
        return from_int(iedge[(k - 64) % ni]);
    switch (k % 16) {
    case 0: return from_int(wrap((uint64_t)cur.i + 1));
    case 1: return from_int(wrap((uint64_t)cur.i - 1));
    case 2: return from_int(wrap((uint64_t)cur.i + ((uint64_t)1 << 32)));
    case 3: return from_int(wrap(0 - (uint64_t)cur.i));
    case 4: return from_int(B.nvf);
    case 5: return from_int(B.nvf - 1);
    case 6: return from_int(B.nvf + 1);
    case 7: return from_int(B.total);
    case 8: return from_int(B.total + 1);
    case 9: return from_dbl(cur.d * 1e10);
    case 10: return from_dbl(-cur.d);
    case 11: return from_dbl(cur.d + 1);
    case 12: {
        uint64_t bits = u64(s);
        val v;
        memcpy(&v.d, &bits, sizeof v.d);
        v.i = wrap(bits);
        v.u = bits;
        return v;
    }
    case 13: return from_int(B.cfg.cells.n + 1);
    case 14: return from_int((int64_t)(u32(s) % 100000) - 50000);
    default: return cur;
    }
}

/* The file type for a choice: the original one (orig) or another. */
static hid_t pick_type(unsigned k, hid_t orig)
{
    switch (k % 10) {
    case 1: return H5Tcopy(H5T_STD_I32LE);
    case 2: return H5Tcopy(H5T_STD_I64LE);
    case 3: return H5Tcopy(H5T_STD_U64LE);
    case 4: return H5Tcopy(H5T_IEEE_F64LE);
    case 5: return H5Tcopy(H5T_IEEE_F32LE);
    case 6: return H5Tcopy(H5T_STD_I8LE);
    case 7: return H5Tcopy(H5T_IEEE_F64BE);
    case 8: return H5Tcopy(H5T_STD_U8LE);
    case 9: return H5Tcopy(H5T_STD_I16BE);
    default: return H5Tcopy(orig);
    }
}

/* memory type and buffer of one value for a file type class */
static hid_t mem_type(hid_t ft, const val *v, const void **p)
{
    H5T_class_t c = H5Tget_class(ft);
    if (c == H5T_FLOAT) {
        *p = &v->d;
        return H5T_NATIVE_DOUBLE;
    }
    if (c == H5T_INTEGER && H5Tget_sign(ft) == H5T_SGN_NONE) {
        *p = &v->u;
        return H5T_NATIVE_UINT64;
    }
    *p = &v->i;
    return H5T_NATIVE_INT64;
}

/* A dataspace for a shape choice: mostly scalar, sometimes [1], [2],
 * [0] or null. */
static hid_t pick_space(unsigned k, hsize_t *npts)
{
    hsize_t d;
    switch (k % 12) {
    case 8: d = 1; *npts = 1; return H5Screate_simple(1, &d, NULL);
    case 9: d = 2; *npts = 2; return H5Screate_simple(1, &d, NULL);
    case 10: d = 0; *npts = 0; return H5Screate_simple(1, &d, NULL);
    case 11: *npts = 0; return H5Screate(H5S_NULL);
    default: *npts = 1; return H5Screate(H5S_SCALAR);
    }
}

/* ---- whole datasets ------------------------------------------------------- */

#define MAX_ELEMS ((size_t)1 << 20)

typedef struct dbuf {
    int rank;
    hsize_t dims[H5S_MAX_RANK];
    size_t n;
    H5T_class_t cls;
    int is_unsigned;
    hid_t ftype;     /* copy of the file type */
    unsigned char *v; /* n values of 8 bytes (double, int64 or uint64) */
} dbuf;

static void dbuf_free(dbuf *b)
{
    if (b->ftype >= 0)
        H5Tclose(b->ftype);
    free(b->v);
    b->v = NULL;
    b->ftype = -1;
}

static hid_t dbuf_mtype(const dbuf *b)
{
    return b->cls == H5T_FLOAT ? H5T_NATIVE_DOUBLE
                               : b->is_unsigned ? H5T_NATIVE_UINT64 : H5T_NATIVE_INT64;
}

/* Read a numeric dataset whole; 0 on success. */
static int read_ds(hid_t loc, const char *name, dbuf *b)
{
    memset(b, 0, sizeof *b);
    b->ftype = -1;
    if (H5Lexists(loc, name, H5P_DEFAULT) <= 0)
        return -1;
    hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
    if (d < 0)
        return -1;
    int rc = -1;
    hid_t sp = H5Dget_space(d);
    b->ftype = H5Dget_type(d);
    b->cls = b->ftype >= 0 ? H5Tget_class(b->ftype) : H5T_NO_CLASS;
    b->rank = sp >= 0 ? H5Sget_simple_extent_ndims(sp) : -1;
    if ((b->cls == H5T_FLOAT || b->cls == H5T_INTEGER) && b->rank >= 0 &&
        H5Sget_simple_extent_dims(sp, b->dims, NULL) >= 0) {
        b->is_unsigned = b->cls == H5T_INTEGER && H5Tget_sign(b->ftype) == H5T_SGN_NONE;
        b->n = 1;
        for (int k = 0; k < b->rank; ++k)
            b->n = b->dims[k] > MAX_ELEMS ? MAX_ELEMS + 1 : b->n * b->dims[k];
        if (H5Sget_simple_extent_type(sp) == H5S_NULL)
            b->n = 0;
        if (b->n <= MAX_ELEMS) {
            b->v = calloc(b->n ? b->n : 1, 8);
            if (b->v && (b->n == 0 || H5Dread(d, dbuf_mtype(b), H5S_ALL, H5S_ALL,
                                              H5P_DEFAULT, b->v) >= 0))
                rc = 0;
        }
    }
    if (sp >= 0)
        H5Sclose(sp);
    H5Dclose(d);
    if (rc < 0)
        dbuf_free(b);
    return rc;
}

/* (Re)create dataset name in loc with file type ft, shape (rank, dims) and
 * the values of buf (memory type mt); dcpl may be H5P_DEFAULT.  0 on
 * success. */
static int write_ds(hid_t loc, const char *name, hid_t ft, int rank, const hsize_t *dims,
                    hid_t mt, const void *buf, hid_t dcpl)
{
    if (H5Lexists(loc, name, H5P_DEFAULT) > 0 && H5Ldelete(loc, name, H5P_DEFAULT) < 0)
        return -1;
    hid_t sp = rank == 0 ? H5Screate(H5S_SCALAR) : H5Screate_simple(rank, dims, NULL);
    if (sp < 0)
        return -1;
    hid_t d = H5Dcreate2(loc, name, ft, sp, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    hsize_t n = 1;
    for (int k = 0; k < rank; ++k)
        n *= dims[k];
    int rc = d >= 0 && (n == 0 || H5Dwrite(d, mt, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf) >= 0)
                 ? 0
                 : -1;
    if (d >= 0)
        H5Dclose(d);
    H5Sclose(sp);
    return rc;
}

/* ---- string objects ------------------------------------------------------- */

/* Write string s (n bytes) as attribute (dataset = 0) or dataset `name`
 * of loc, in the representation chosen by k: fixed NUL-terminated, fixed
 * without room for the NUL (NULLPAD), SPACEPAD, variable length, or a
 * fixed string with a dataspace of 2 or 3 elements.  0 on success. */
static int write_string(hid_t loc, const char *name, int dataset, const char *s, size_t n,
                        unsigned k)
{
    if (dataset ? H5Lexists(loc, name, H5P_DEFAULT) > 0 && H5Ldelete(loc, name, H5P_DEFAULT) < 0
                : H5Aexists(loc, name) > 0 && H5Adelete(loc, name) < 0)
        return -1;
    char *tmp = calloc(3 * (n + 1), 1);
    if (!tmp)
        return -1;
    for (int r = 0; r < 3; ++r)
        memcpy(tmp + (size_t)r * (n + 1), s, n);
    hid_t t = H5Tcopy(H5T_C_S1);
    hsize_t dims = 1;
    const void *buf = tmp;
    char *vl[3] = {tmp, tmp, tmp};
    switch (k % 6) {
    case 1: /* NULLPAD, no terminator */
        H5Tset_size(t, n ? n : 1);
        H5Tset_strpad(t, H5T_STR_NULLPAD);
        break;
    case 2:
        H5Tset_size(t, n + 1);
        H5Tset_strpad(t, H5T_STR_SPACEPAD);
        break;
    case 3:
        H5Tset_size(t, H5T_VARIABLE);
        buf = vl;
        break;
    case 4:
    case 5:
        /* FIXED BUG (src/checkpoint.c r_string): a string attribute or
         * dataset of more than one element overflowed the buffer sized for
         * one; now refused.  Written as a scalar only with
         * MS_FUZZ_CKPT_KNOWN=0; see docs/robustness.md. */
        dims = !B.known ? 1 : k % 6 == 4 ? 2 : 3;
        H5Tset_size(t, n + 1);
        H5Tset_strpad(t, H5T_STR_NULLTERM);
        break;
    default:
        H5Tset_size(t, n + 1);
        H5Tset_strpad(t, H5T_STR_NULLTERM);
        break;
    }
    hid_t sp = dims == 1 ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &dims, NULL);
    hid_t o = dataset ? H5Dcreate2(loc, name, t, sp, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT)
                      : H5Acreate2(loc, name, t, sp, H5P_DEFAULT, H5P_DEFAULT);
    int rc = -1;
    if (o >= 0) {
        herr_t w = dataset ? H5Dwrite(o, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf)
                           : H5Awrite(o, t, buf);
        rc = w < 0 ? -1 : 0;
        if (dataset)
            H5Dclose(o);
        else
            H5Aclose(o);
    }
    H5Sclose(sp);
    H5Tclose(t);
    free(tmp);
    return rc;
}

/* The current text of /config_ini (malloc'd, NUL-terminated) or NULL. */
static char *read_config_text(hid_t f, size_t *n)
{
    *n = 0;
    if (H5Lexists(f, "config_ini", H5P_DEFAULT) <= 0)
        return NULL;
    hid_t d = H5Dopen2(f, "config_ini", H5P_DEFAULT);
    if (d < 0)
        return NULL;
    hid_t t = H5Dget_type(d), sp = H5Dget_space(d);
    char *s = NULL;
    size_t sz = t >= 0 ? H5Tget_size(t) : 0;
    if (t >= 0 && sp >= 0 && H5Tget_class(t) == H5T_STRING && H5Tis_variable_str(t) == 0 &&
        H5Sget_simple_extent_npoints(sp) == 1 && sz > 0 && sz < ((size_t)1 << 20)) {
        s = calloc(sz + 1, 1);
        if (s && H5Dread(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, s) < 0) {
            free(s);
            s = NULL;
        }
    }
    if (s)
        *n = strlen(s);
    if (sp >= 0)
        H5Sclose(sp);
    if (t >= 0)
        H5Tclose(t);
    H5Dclose(d);
    return s;
}

/* ---- the operations ------------------------------------------------------ */

/* Each returns 1 when the file may now mean something else than the
 * original, 0 when it means the same (a meaning-preserving op that worked,
 * or an op that found nothing to do). */

static int op_set_attr(hid_t f, src *s)
{
    const obj *o = &attrs[u8(s) % NATTR];
    unsigned tk = u8(s), shape = u8(s);
    hid_t g = open_grp(f, o->grp);
    if (g < 0)
        return 0;
    val cur = {0, 0, 0};
    hid_t orig = -1;
    if (H5Aexists(g, o->name) > 0) {
        hid_t a = H5Aopen(g, o->name, H5P_DEFAULT);
        hid_t sp = a >= 0 ? H5Aget_space(a) : -1;
        int one = sp >= 0 && H5Sget_simple_extent_npoints(sp) == 1;
        if (sp >= 0)
            H5Sclose(sp);
        if (a >= 0)
            orig = H5Aget_type(a);
        if (a >= 0 && one) {
            double d = 0;
            int64_t i = 0;
            if (H5Aread(a, H5T_NATIVE_DOUBLE, &d) >= 0)
                cur.d = d;
            if (H5Aread(a, H5T_NATIVE_INT64, &i) >= 0) {
                cur.i = i;
                cur.u = (uint64_t)i;
            }
        }
        if (a >= 0)
            H5Aclose(a);
    }
    if (orig < 0 || H5Tget_class(orig) == H5T_STRING) {
        if (orig >= 0)
            H5Tclose(orig);
        orig = H5Tcopy(o->type == 'd' ? H5T_IEEE_F64LE
                                      : o->type == 'i' ? H5T_STD_I32LE : H5T_STD_I64LE);
    }
    val v = pick_value(s, cur);
    hid_t ft = pick_type(tk, orig);
    hsize_t npts = 1;
    hid_t sp = pick_space(shape, &npts);
    if (H5Aexists(g, o->name) > 0)
        H5Adelete(g, o->name);
    hid_t a = H5Acreate2(g, o->name, ft, sp, H5P_DEFAULT, H5P_DEFAULT);
    if (a >= 0) {
        const void *p;
        hid_t mt = mem_type(ft, &v, &p);
        unsigned char two[2 * sizeof(val)];
        memcpy(two, p, 8);
        memcpy(two + 8, p, 8);
        if (npts > 0)
            H5Awrite(a, mt, two);
        H5Aclose(a);
    }
    H5Sclose(sp);
    H5Tclose(ft);
    H5Tclose(orig);
    H5Gclose(g);
    return 1;
}

static int op_del_attr(hid_t f, src *s)
{
    const obj *o = &attrs[u8(s) % NATTR];
    hid_t g = open_grp(f, o->grp);
    if (g < 0)
        return 0;
    int did = H5Aexists(g, o->name) > 0 && H5Adelete(g, o->name) >= 0;
    H5Gclose(g);
    return did;
}

static int op_del_link(hid_t f, src *s)
{
    char p[64];
    link_path(u8(s), p, sizeof p);
    return H5Lexists(f, p + 1, H5P_DEFAULT) > 0 && H5Ldelete(f, p, H5P_DEFAULT) >= 0;
}

static const obj *pick_dset(src *s, hid_t f, hid_t *g)
{
    const obj *o = &dsets[u8(s) % NDSET];
    *g = open_grp(f, o->grp);
    return o;
}

/* a new shape: each dimension kept, +-1, 0, doubled, halved, 1 or from the
 * input; sometimes another rank */
static int op_reshape(hid_t f, src *s)
{
    hid_t g;
    const obj *o = pick_dset(s, f, &g);
    if (g < 0)
        return 0;
    dbuf b;
    if (read_ds(g, o->name, &b) < 0) {
        H5Gclose(g);
        return 0;
    }
    unsigned rk = u8(s);
    int rank = rk < 200 ? b.rank : (int)(rk % 4);
    hsize_t dims[H5S_MAX_RANK];
    size_t n = 1;
    for (int k = 0; k < rank; ++k) {
        hsize_t d0 = k < b.rank ? b.dims[k] : 1;
        unsigned c = u8(s);
        switch (c % 8) {
        case 1: dims[k] = d0 + 1; break;
        case 2: dims[k] = d0 ? d0 - 1 : 0; break;
        case 3: dims[k] = 0; break;
        case 4: dims[k] = 2 * d0; break;
        case 5: dims[k] = d0 / 2; break;
        case 6: dims[k] = 1; break;
        case 7: dims[k] = c >> 3; break;
        default: dims[k] = d0; break;
        }
        n *= dims[k];
    }
    int rc = 0;
    if (n <= 4 * b.n + 4096) {
        unsigned char *v = calloc(n ? n : 1, 8);
        if (v) {
            val fill = pick_value(s, from_int(0));
            const void *p;
            mem_type(b.ftype, &fill, &p);
            for (size_t i = 0; i < n; ++i)
                memcpy(v + 8 * i, i < b.n ? b.v + 8 * i : (const unsigned char *)p, 8);
            write_ds(g, o->name, b.ftype, rank, dims, dbuf_mtype(&b), v, H5P_DEFAULT);
            free(v);
            rc = 1;
        }
    }
    dbuf_free(&b);
    H5Gclose(g);
    return rc;
}

/* one entry: an edge value, +-1, a copy of the previous entry, swapped
 * with the next one */
static int op_set_entry(hid_t f, src *s)
{
    hid_t g;
    const obj *o = pick_dset(s, f, &g);
    if (g < 0)
        return 0;
    dbuf b;
    if (read_ds(g, o->name, &b) < 0) {
        H5Gclose(g);
        return 0;
    }
    int rc = 0;
    if (b.n > 0) {
        size_t i = u32(s) % b.n;
        unsigned how = u8(s);
        unsigned char *e = b.v + 8 * i;
        if (how % 4 == 1 && i > 0) { /* duplicate the previous entry */
            memcpy(e, e - 8, 8);
        } else if (how % 4 == 2 && i + 1 < b.n) { /* swap with the next */
            unsigned char t[8];
            memcpy(t, e, 8);
            memcpy(e, e + 8, 8);
            memcpy(e + 8, t, 8);
        } else {
            val cur = {0, 0, 0};
            if (b.cls == H5T_FLOAT) {
                memcpy(&cur.d, e, 8);
                cur = from_dbl(cur.d);
            } else {
                memcpy(&cur.i, e, 8);
                cur.u = (uint64_t)cur.i;
                cur.d = (double)cur.i;
            }
            val v = pick_value(s, cur);
            memcpy(e, b.cls == H5T_FLOAT ? (const void *)&v.d
                                         : b.is_unsigned ? (const void *)&v.u : (const void *)&v.i,
                   8);
        }
        hid_t d = H5Dopen2(g, o->name, H5P_DEFAULT);
        if (d >= 0) {
            H5Dwrite(d, dbuf_mtype(&b), H5S_ALL, H5S_ALL, H5P_DEFAULT, b.v);
            H5Dclose(d);
        }
        rc = 1;
    }
    dbuf_free(&b);
    H5Gclose(g);
    return rc;
}

/* the same shape and values in another file type (lossy or not) */
static int op_retype(hid_t f, src *s)
{
    hid_t g;
    const obj *o = pick_dset(s, f, &g);
    unsigned tk = u8(s);
    if (g < 0)
        return 0;
    dbuf b;
    if (read_ds(g, o->name, &b) < 0) {
        H5Gclose(g);
        return 0;
    }
    hid_t ft = pick_type(tk, b.ftype);
    int same = H5Tequal(ft, b.ftype) > 0;
    write_ds(g, o->name, ft, b.rank, b.dims, dbuf_mtype(&b), b.v, H5P_DEFAULT);
    H5Tclose(ft);
    dbuf_free(&b);
    H5Gclose(g);
    return !same;
}

/* meaning-preserving: chunked storage, maybe deflate/shuffle/fletcher32,
 * or the big-endian twin of the type */
static int op_storage(hid_t f, src *s)
{
    hid_t g;
    const obj *o = pick_dset(s, f, &g);
    unsigned how = u8(s);
    if (g < 0)
        return 0;
    dbuf b;
    if (read_ds(g, o->name, &b) < 0) {
        H5Gclose(g);
        return 0;
    }
    int rc = 0;
    hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    hid_t ft = H5Tcopy(b.ftype);
    int ok = b.rank > 0 && b.n > 0;
    if (how % 2 == 1 && ok) {
        hsize_t chunk[H5S_MAX_RANK];
        for (int k = 0; k < b.rank; ++k)
            chunk[k] = b.dims[k] > 7 ? b.dims[k] / 7 : 1;
        H5Pset_chunk(dcpl, b.rank, chunk);
        if (how & 2)
            H5Pset_shuffle(dcpl);
        if (how & 4)
            H5Pset_deflate(dcpl, 1);
        if (how & 8)
            H5Pset_fletcher32(dcpl);
    }
    if (how % 2 == 0 && H5Tget_size(ft) > 1)
        H5Tset_order(ft, H5T_ORDER_BE);
    if (write_ds(g, o->name, ft, b.rank, b.dims, dbuf_mtype(&b), b.v, dcpl) < 0)
        rc = 1; /* half done: the dataset may be gone */
    H5Tclose(ft);
    H5Pclose(dcpl);
    dbuf_free(&b);
    H5Gclose(g);
    return rc;
}

/* /config_ini: replaced by input bytes, spliced, stored in another string
 * representation, or an integer */
static int op_config(hid_t f, src *s)
{
    unsigned how = u8(s), rep = u8(s);
    size_t n = 0;
    char *cur = read_config_text(f, &n);
    char chunk[2048];
    size_t k = take_bytes(s, chunk, sizeof chunk);
    char *txt = malloc(n + k + 1);
    if (!txt) {
        free(cur);
        return 0;
    }
    size_t len = 0;
    switch (how % 5) {
    case 0: /* replace */
        memcpy(txt, chunk, k);
        len = k;
        break;
    case 1: /* overwrite at an offset */
    case 2: { /* insert at an offset */
        size_t at = n ? u16(s) % (n + 1) : 0;
        if (cur)
            memcpy(txt, cur, n);
        if (how % 5 == 2 && cur) {
            memmove(txt + at + k, txt + at, n - at);
            memcpy(txt + at, chunk, k);
            len = n + k;
        } else {
            size_t end = at + k > n ? at + k : n;
            memcpy(txt + at, chunk, k);
            len = end;
        }
        break;
    }
    case 3: /* the same text, another representation */
        if (cur)
            memcpy(txt, cur, n);
        len = n;
        break;
    default: { /* an integer dataset */
        int64_t z = 7;
        write_ds(f, "config_ini", H5T_STD_I64LE, 0, NULL, H5T_NATIVE_INT64, &z, H5P_DEFAULT);
        free(txt);
        free(cur);
        return 1;
    }
    }
    write_string(f, "config_ini", 1, txt, len, how % 5 == 3 ? rep : rep % 3 ? 0 : rep);
    free(txt);
    free(cur);
    return 1;
}

/* program, program_version, kind: known values or input bytes */
static int op_string_attr(hid_t f, src *s)
{
    static const char *const names[] = {"program", "program_version", "kind"};
    static const char *const known[] = {"morphosurf", "cells",  "surface", "",
                                        "Morphosurf", "cells ", "0.0.0",   "morphosurf\x01"};
    const char *name = names[u8(s) % 3];
    unsigned how = u8(s), rep = u8(s);
    char buf[256];
    size_t n;
    if (how % 2 == 0) {
        const char *k = known[(how / 2) % (sizeof known / sizeof known[0])];
        n = strlen(k);
        memcpy(buf, k, n);
    } else {
        n = take_bytes(s, buf, 64);
    }
    write_string(f, name, 0, buf, n, rep);
    return 1;
}

/* a group replaced by a dataset or a dataset by a group */
static int op_kind_swap(hid_t f, src *s)
{
    char p[64];
    link_path(u8(s), p, sizeof p);
    if (H5Lexists(f, p + 1, H5P_DEFAULT) <= 0 || H5Ldelete(f, p, H5P_DEFAULT) < 0)
        return 0;
    hid_t g = H5Gcreate2(f, p, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    if (g >= 0) {
        H5Gclose(g);
    } else {
        double z = 1;
        write_ds(f, p, H5T_IEEE_F64LE, 0, NULL, H5T_NATIVE_DOUBLE, &z, H5P_DEFAULT);
    }
    return 1;
}

/* an object replaced by a soft link to another one (or itself, or
 * nothing) or by an external link */
static int op_link(hid_t f, src *s)
{
    char p[64], q[64];
    link_path(u8(s), p, sizeof p);
    unsigned how = u8(s);
    link_path(u8(s), q, sizeof q);
    if (H5Lexists(f, p + 1, H5P_DEFAULT) > 0 && H5Ldelete(f, p, H5P_DEFAULT) < 0)
        return 0;
    /* the parent group must exist for the link */
    switch (how % 4) {
    case 0: H5Lcreate_soft(q, f, p, H5P_DEFAULT, H5P_DEFAULT); break;
    case 1: H5Lcreate_soft(p, f, p, H5P_DEFAULT, H5P_DEFAULT); break;
    case 2: H5Lcreate_soft("/nowhere", f, p, H5P_DEFAULT, H5P_DEFAULT); break;
    default:
        H5Lcreate_external("/nonexistent/ms-fuzz.h5", q, f, p, H5P_DEFAULT, H5P_DEFAULT);
        break;
    }
    return 1;
}

/* two objects exchange their names (e.g. vid and hop) */
static int op_swap(hid_t f, src *s)
{
    char p[64], q[64];
    link_path(u8(s), p, sizeof p);
    link_path(u8(s), q, sizeof q);
    if (!strcmp(p, q) || H5Lexists(f, p + 1, H5P_DEFAULT) <= 0 ||
        H5Lexists(f, q + 1, H5P_DEFAULT) <= 0)
        return 0;
    /* moving a group into itself fails; whatever happens counts as a change */
    if (H5Lmove(f, p, f, "/ms_fuzz_tmp", H5P_DEFAULT, H5P_DEFAULT) >= 0) {
        H5Lmove(f, q, f, p, H5P_DEFAULT, H5P_DEFAULT);
        H5Lmove(f, "/ms_fuzz_tmp", f, q, H5P_DEFAULT, H5P_DEFAULT);
    }
    return 1;
}

/* meaning-preserving: an unknown attribute, dataset or group */
static int op_extra(hid_t f, src *s)
{
    hid_t g = open_grp(f, groups[u8(s) % NGROUP]);
    unsigned how = u8(s);
    if (g < 0)
        return 0;
    int rc = 0;
    double z[3] = {1, 2, 3};
    hsize_t three = 3;
    if (how % 3 == 0) {
        if (H5Aexists(g, "ms_fuzz_extra") <= 0) {
            hid_t sp = H5Screate(H5S_SCALAR);
            hid_t a = H5Acreate2(g, "ms_fuzz_extra", H5T_IEEE_F64LE, sp, H5P_DEFAULT,
                                 H5P_DEFAULT);
            if (a >= 0) {
                H5Awrite(a, H5T_NATIVE_DOUBLE, z);
                H5Aclose(a);
            }
            H5Sclose(sp);
        }
    } else if (how % 3 == 1) {
        if (H5Lexists(g, "ms_fuzz_extra", H5P_DEFAULT) <= 0)
            write_ds(g, "ms_fuzz_extra", H5T_IEEE_F64LE, 1, &three, H5T_NATIVE_DOUBLE, z,
                     H5P_DEFAULT);
    } else if (H5Lexists(g, "ms_fuzz_group", H5P_DEFAULT) <= 0) {
        hid_t h = H5Gcreate2(g, "ms_fuzz_group", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
        if (h >= 0)
            H5Gclose(h);
    }
    H5Gclose(g);
    return rc;
}

typedef int (*op_fn)(hid_t f, src *s);
static const op_fn ops[] = {op_set_attr, op_del_attr,    op_del_link,  op_reshape,
                            op_set_entry, op_set_entry,  op_retype,    op_storage,
                            op_config,   op_string_attr, op_kind_swap, op_link,
                            op_swap,     op_extra};
#define OP_COUNT (sizeof ops / sizeof ops[0])
#define MAX_OPS 16

/* Apply the operations of the input to a copy of the original image:
 * *out (malloc'd), *nout; *changed as described above. */
static void mutate(src *s, void **out, size_t *nout, int *changed)
{
    *out = NULL;
    *nout = 0;
    *changed = 0;
    hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
    if (fapl < 0 || H5Pset_fapl_core(fapl, (size_t)1 << 16, 0) < 0 ||
        H5Pset_file_image(fapl, B.img, B.len) < 0)
        fuzz_fail("cannot set up an HDF5 file image");
    hid_t f = H5Fopen("ms-fuzz-checkpoint-image", H5F_ACC_RDWR, fapl);
    if (f < 0)
        fuzz_fail("cannot open the original image");
    for (int k = 0; k < MAX_OPS && s->pos < s->n; ++k)
        *changed |= ops[u8(s) % OP_COUNT](f, s);
    if (H5Fflush(f, H5F_SCOPE_GLOBAL) < 0)
        fuzz_fail("cannot flush the mutated image");
    ssize_t sz = H5Fget_file_image(f, NULL, 0);
    void *b = sz > 0 ? malloc((size_t)sz) : NULL;
    if (!b || H5Fget_file_image(f, b, (size_t)sz) != sz)
        fuzz_fail("cannot copy the mutated image");
    H5Fclose(f);
    H5Pclose(fapl);
    *out = b;
    *nout = (size_t)sz;
}

/* plain-byte mode: truncation, bit flips, overwritten or zeroed bytes */
static void mutate_raw(src *s, void **out, size_t *nout)
{
    unsigned char *b = malloc(B.len);
    if (!b)
        fuzz_fail("out of memory");
    memcpy(b, B.img, B.len);
    size_t len = B.len;
    for (int k = 0; k < MAX_OPS && s->pos < s->n && len > 0; ++k) {
        unsigned op = u8(s);
        /* offsets: anywhere, or in the first 4 kB (superblock, root group) */
        size_t at = (op & 0x80) ? u16(s) % (len < 4096 ? len : 4096) : u32(s) % len;
        switch (op % 4) {
        case 0: len = at; break;
        case 1: b[at] ^= (unsigned char)(1u << (u8(s) % 8)); break;
        case 2: {
            size_t m = u8(s) % 9;
            for (size_t i = 0; i < m && at + i < len; ++i)
                b[at + i] = (unsigned char)u8(s);
            break;
        }
        default: {
            size_t m = u8(s) % 64;
            for (size_t i = 0; i < m && at + i < len; ++i)
                b[at + i] = 0;
            break;
        }
        }
    }
    *out = b;
    *nout = len;
}

/* ---- one input ------------------------------------------------------------ */

static int same_config(const ms_config *a, const ms_config *b)
{
    size_t n = 0;
    const ms_config_entry *e = ms_config_entries(&n);
    for (size_t i = 0; i < n; ++i) {
        char va[2 * MS_CONFIG_STRLEN], vb[2 * MS_CONFIG_STRLEN];
        ms_config_format_value(a, &e[i], va, sizeof va);
        ms_config_format_value(b, &e[i], vb, sizeof vb);
        if (strcmp(va, vb) != 0)
            return 0;
    }
    return 1;
}

/* A configuration whose model is no larger than the base one's. */
static int cheap_config(const ms_config *c)
{
    return !c->surface.mesh[0] && c->surface.level <= B.cfg.surface.level && c->cells.n <= 4 &&
           c->surface.radius <= B.cfg.surface.radius &&
           c->cells.resolution > 0 && c->cells.eps / c->cells.resolution >=
                                          B.cfg.cells.eps / B.cfg.cells.resolution;
}

/* The program's path with another stored configuration: a new model from
 * it, the load, the checks, free. */
static void load_fresh(const char *path, const ms_config *c)
{
    ms_err err = {0};
    ms_model m;
    int rc = ms_model_init(&m, c, &err);
    if (rc < 0) {
        fuzz_check_error("ms_model_init", rc, &err);
        return;
    }
    B.stat[ST_FRESH]++;
    rc = ms_checkpoint_load(&m, path, &err);
    say("load with the stored configuration", rc, &err);
    if (rc < 0)
        check_fail("ms_checkpoint_load", rc, &err, path);
    else
        check_model(&m, c);
    ms_model_free(&m);
}

static void roundtrip(void)
{
    ms_err err = {0};
    void *img;
    size_t len;
    if (ms_checkpoint_image(&B.m, &img, &len, &err) < 0)
        fuzz_fail("ms_checkpoint_image of an accepted checkpoint failed: %s", err.msg);
    const char *p = put_file("roundtrip.h5", img, len);
    free(img);
    uint64_t before = fingerprint(&B.m);
    if (ms_checkpoint_load(&B.m, p, &err) < 0)
        fuzz_fail("the image of an accepted checkpoint does not load: %s", err.msg);
    if (fingerprint(&B.m) != before)
        fuzz_fail("the image of an accepted checkpoint loads to another state");
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    setup();
    B.stat[ST_INPUTS]++;
    src s = {data, size, 0};
    const unsigned mode = u8(&s);
    const int raw = B.raw_only || mode % 16 == 15;
    if (raw && !B.raw_ok)
        return 0;
    void *img;
    size_t len;
    int changed = 1;
    if (raw) {
        B.stat[ST_RAW]++;
        mutate_raw(&s, &img, &len);
    } else {
        mutate(&s, &img, &len, &changed);
    }
    check_open_objects("after the mutations");
    const char *path = put_file("input.h5", img, len);
    free(img);

    ms_err err = {0};
    char kind[32];
    int rc = ms_checkpoint_read_kind(path, kind, sizeof kind, &err);
    say("read_kind", rc, &err);
    if (rc < 0)
        check_fail("ms_checkpoint_read_kind", rc, &err, path);
    else if (strcmp(kind, MS_CHECKPOINT_KIND_CELLS) && strcmp(kind, MS_CHECKPOINT_KIND_SURFACE))
        fuzz_fail("ms_checkpoint_read_kind: kind '%s'", kind);

    ms_config c;
    char version[64];
    rc = ms_checkpoint_read_config(path, &c, version, sizeof version, &err);
    say("read_config", rc, &err);
    if (rc < 0) {
        check_fail("ms_checkpoint_read_config", rc, &err, path);
    } else if (!same_config(&c, &B.cfg) && cheap_config(&c)) {
        load_fresh(path, &c);
        check_open_objects("after a load with another configuration");
    }

    rc = ms_checkpoint_load(&B.m, path, &err);
    say(changed ? "load" : "load (same meaning)", rc, &err);
    if (rc < 0) {
        check_fail("ms_checkpoint_load", rc, &err, path);
        if (!changed)
            fuzz_fail("a checkpoint changed only in its storage does not load: %s", err.msg);
        check_open_objects("after a failed load");
        if ((mode & 0xe0) == 0xe0) { /* "on error m may be half-loaded: free it" */
            B.stat[ST_REINIT]++;
            ms_model_free(&B.m);
            build_model();
            restore(1);
        } else {
            restore(0);
        }
    } else {
        B.stat[ST_ACCEPTED]++;
        check_model(&B.m, &B.cfg);
        if (memcmp(B.m.surf.mesh.f, B.tri, (size_t)B.nf * 3 * sizeof *B.tri) != 0)
            fuzz_fail("an accepted checkpoint changed the surface triangles");
        if (!changed && fingerprint(&B.m) != B.fp)
            fuzz_fail("a checkpoint changed only in its storage loads to another state");
        if (mode & 16)
            roundtrip();
        check_open_objects("after a load");
        restore(0);
    }
    check_open_objects("after restoring the model");
    return 0;
}
