/*
 * Checkpoints (see checkpoint.h for what is stored and why, and
 * docs/checkpoint.md for the layout).
 *
 * Representation: one HDF5 file, groups /surface, /fine, /cells, /model,
 * /run (runs with cells) or /surface, /relax, /run (surface-only runs,
 * root attribute kind = "surface"; both kinds share the root attributes,
 * /config_ini, the /surface group and every writer and reader); arrays are datasets with their natural shapes ([nv][3] positions,
 * the cells' support arrays concatenated with an offset array
 * support_ptr [n+1], CSR style), scalars are attributes of their group.
 * Everything is written in little-endian IEEE / two's complement types.
 *
 * A checkpoint is written straight into DIR/checkpoint.h5.tmp (the sec2
 * driver), flushed, fsync'ed and renamed; a full disk or an I/O error is
 * an errno naming the file (close_durable).  The in-memory "last good
 * state" of ms_model_run is a recording of the same writers
 * (ms_checkpoint_snap, below), turned into an image in memory (the core
 * driver) only when it is needed; both give the same bytes.
 */
#include "checkpoint.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <hdf5.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "par.h"
#include "status.h"

/* ---- writing ------------------------------------------------------------- */

/*
 * Every writer below goes through the w_* calls, which either write into an
 * open HDF5 file or record: a recording (ms_checkpoint_snap) keeps the
 * calls in order -- groups, datasets, attributes, each with a copy of its
 * data -- in one buffer that is reused from step to step, and replays them
 * into HDF5 only when an image is asked for.  So the in-memory last good
 * state of ms_model_run costs one copy of the state per step, not an HDF5
 * file built in fresh memory, and its image is the direct one byte for byte
 * (object times are not stored, so equal states give equal files).
 */
/* REC_FINE_X: /fine/x derived on replay from the recorded surface
 * positions (entry `rank` of the recording) through the fine mesh
 * (ms_checkpoint_snap.fm), when the model's fine positions are the
 * surface's interpolated (ms_model.fine_interpolated): a recording then
 * copies the surface, not the fine mesh (16 MB a step at N = 92 and the
 * paper's resolution, 62 MB at N = 368) */
enum { REC_GROUP, REC_DATASET, REC_ATTR, REC_ATTR_STR, REC_DATASET_STR, REC_FINE_X };

typedef struct rec_entry {
    int kind, parent, rank; /* parent: 0 the root, k > 0 the k-th group */
    hid_t ftype, mtype;     /* predefined types (strings: rebuilt on replay) */
    hsize_t dims[3];
    size_t off; /* its data in ms_checkpoint_snap.data */
    char name[40];
} rec_entry;

struct ms_checkpoint_snap {
    rec_entry *e;
    int n, cap, ngroups;
    char *data;
    size_t len, dcap;
    int bad; /* out of memory while recording: no state kept */
    int cells_at; /* recorded without the cells (distributed runs): where they would
                     go (their entries are the ranks' parts, write_parts); -1: with them */
    const ms_finemesh *fm; /* the recorded model's, for REC_FINE_X */
};

typedef struct wctx {
    int bad;            /* an HDF5 call failed, or the recording ran out of memory */
    char what[96];      /* the first object that failed */
    ms_checkpoint_snap *rec; /* recording instead of writing (loc ids are then group ordinals) */
    hid_t dcpl, gcpl;    /* dataset and group creation properties: no time stamps */
    int without_cells;   /* record the body without the /cells group (cells_at) */
    const char *fine_tag; /* distributed checkpoints: /fine/x is virtual over the parts of
                             this tag (in the folder fine_stem), rank r's rows
                             fine_rows(nv, r) ..; NULL: written here */
    const char *fine_stem;
    int errno_at;        /* errno at the first failure */
    int surface_x;       /* the recording's entry of /surface/x (write_helfrich) */
} wctx;

static void w_fail(wctx *w, const char *name)
{
    if (!w->bad) {
        snprintf(w->what, sizeof w->what, "%s", name);
        w->errno_at = errno; /* a file's write error (the sec2 driver, write_parts) */
    }
    w->bad = 1;
}

/* a new entry of the recording with room for nbytes of data (NULL: out of
 * memory, w->bad set) */
static rec_entry *rec_add(wctx *w, int kind, hid_t parent, const char *name, size_t nbytes)
{
    ms_checkpoint_snap *s = w->rec;
    if (strlen(name) >= sizeof s->e[0].name) {
        w_fail(w, name);
        return NULL;
    }
    if (s->n == s->cap) {
        int cap = s->cap ? 2 * s->cap : 64;
        rec_entry *e = realloc(s->e, (size_t)cap * sizeof *e);
        if (!e) {
            w_fail(w, name);
            return NULL;
        }
        s->e = e;
        s->cap = cap;
    }
    size_t need = s->len + ((nbytes + 15) & ~(size_t)15);
    if (need > s->dcap) {
        size_t cap = s->dcap ? s->dcap : 1 << 16;
        while (cap < need)
            cap *= 2;
        char *d = realloc(s->data, cap);
        if (!d) {
            w_fail(w, name);
            return NULL;
        }
        s->data = d;
        s->dcap = cap;
    }
    rec_entry *e = &s->e[s->n++];
    memset(e, 0, sizeof *e);
    e->kind = kind;
    e->parent = (int)parent;
    snprintf(e->name, sizeof e->name, "%s", name);
    e->off = s->len;
    s->len = need;
    return e;
}

/* a dataset entry of the recording (rank <= 3): where its data goes, or
 * NULL (w->bad set) */
static char *rec_dataset(wctx *w, hid_t loc, const char *name, hid_t ftype, hid_t mtype,
                         int rank, const hsize_t *dims, size_t nbytes)
{
    if (rank > 3) { /* rec_entry.dims */
        w_fail(w, name);
        return NULL;
    }
    rec_entry *e = rec_add(w, REC_DATASET, loc, name, nbytes);
    if (!e)
        return NULL;
    e->ftype = ftype;
    e->mtype = mtype;
    e->rank = rank;
    for (int k = 0; k < rank; ++k)
        e->dims[k] = dims[k];
    return w->rec->data + e->off;
}

static void w_ds(wctx *w, hid_t loc, const char *name, hid_t ftype, hid_t mtype, int rank,
                 const hsize_t *dims, const void *data)
{
    if (w->bad)
        return;
    hsize_t count = 1;
    for (int k = 0; k < rank; ++k)
        count *= dims[k];
    if (w->rec) {
        size_t nb = (size_t)count * H5Tget_size(mtype);
        char *dst = rec_dataset(w, loc, name, ftype, mtype, rank, dims, nb);
        if (dst && nb)
            memcpy(dst, data, nb);
        return;
    }
    hid_t sp = H5Screate_simple(rank, dims, NULL);
    hid_t d = sp >= 0 ? H5Dcreate2(loc, name, ftype, sp, H5P_DEFAULT, w->dcpl, H5P_DEFAULT) : -1;
    if (d < 0 || (count > 0 && H5Dwrite(d, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0))
        w_fail(w, name);
    if (d >= 0)
        H5Dclose(d);
    if (sp >= 0)
        H5Sclose(sp);
}

/* a one-dimensional dataset of n pieces concatenated (piece[i], count[i]
 * elements of the memory type mtype): gathered into tmp (room for all of
 * them) to write, copied straight into a recording (tmp unused) */
static void w_cat(wctx *w, hid_t loc, const char *name, hid_t ftype, hid_t mtype, int n,
                  const void *const *piece, const int *count, void *tmp)
{
    if (w->bad)
        return;
    const size_t es = H5Tget_size(mtype);
    hsize_t total = 0;
    for (int i = 0; i < n; ++i)
        total += (hsize_t)count[i];
    char *dst = w->rec ? rec_dataset(w, loc, name, ftype, mtype, 1, &total, (size_t)total * es)
                       : tmp;
    if (!dst)
        return;
    /* the pieces' offsets, then the copies in parallel (the record before
     * every step copies all the cells' arrays: about 8 doubles per support
     * vertex); one after the other where there is no room for the offsets */
    size_t *at = malloc(((size_t)n + 1) * sizeof *at);
    if (at) {
        at[0] = 0;
        for (int i = 0; i < n; ++i)
            at[i + 1] = at[i] + (size_t)count[i] * es;
#pragma omp parallel for schedule(dynamic, 4) if (n > 8 && total > 100000)
        for (int i = 0; i < n; ++i)
            if (count[i])
                memcpy(dst + at[i], piece[i], (size_t)count[i] * es);
        free(at);
    } else {
        for (int i = 0; i < n; ++i) {
            if (count[i])
                memcpy(dst, piece[i], (size_t)count[i] * es);
            dst += (size_t)count[i] * es;
        }
    }
    if (!w->rec)
        w_ds(w, loc, name, ftype, mtype, 1, &total, tmp);
}

static void w_d1(wctx *w, hid_t loc, const char *name, hsize_t n, const double *x)
{
    w_ds(w, loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 1, &n, x);
}

static void w_d2(wctx *w, hid_t loc, const char *name, hsize_t n, hsize_t m, const double *x)
{
    hsize_t dims[2] = {n, m};
    w_ds(w, loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 2, dims, x);
}

static void w_i1(wctx *w, hid_t loc, const char *name, hsize_t n, const int *x)
{
    w_ds(w, loc, name, H5T_STD_I32LE, H5T_NATIVE_INT, 1, &n, x);
}

static void w_attr(wctx *w, hid_t loc, const char *name, hid_t ftype, hid_t mtype,
                   const void *v)
{
    if (w->bad)
        return;
    if (w->rec) {
        size_t nb = H5Tget_size(mtype);
        rec_entry *e = rec_add(w, REC_ATTR, loc, name, nb);
        if (e) {
            e->ftype = ftype;
            e->mtype = mtype;
            memcpy(w->rec->data + e->off, v, nb);
        }
        return;
    }
    hid_t sp = H5Screate(H5S_SCALAR);
    hid_t a = sp >= 0 ? H5Acreate2(loc, name, ftype, sp, H5P_DEFAULT, H5P_DEFAULT) : -1;
    if (a < 0 || H5Awrite(a, mtype, v) < 0)
        w_fail(w, name);
    if (a >= 0)
        H5Aclose(a);
    if (sp >= 0)
        H5Sclose(sp);
}

static void w_ad(wctx *w, hid_t loc, const char *name, double v)
{
    w_attr(w, loc, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &v);
}

static void w_al(wctx *w, hid_t loc, const char *name, long v)
{
    int64_t x = v;
    w_attr(w, loc, name, H5T_STD_I64LE, H5T_NATIVE_INT64, &x);
}

/* a fixed-length, NUL-terminated string: an attribute, or (dataset = 1) a
 * scalar dataset */
static void w_str(wctx *w, hid_t loc, const char *name, const char *s, int dataset)
{
    if (w->bad)
        return;
    if (w->rec) {
        size_t nb = strlen(s) + 1;
        rec_entry *e = rec_add(w, dataset ? REC_DATASET_STR : REC_ATTR_STR, loc, name, nb);
        if (e)
            memcpy(w->rec->data + e->off, s, nb);
        return;
    }
    hid_t t = H5Tcopy(H5T_C_S1);
    if (t < 0 || H5Tset_size(t, strlen(s) + 1) < 0 || H5Tset_strpad(t, H5T_STR_NULLTERM) < 0) {
        w_fail(w, name);
    } else if (!dataset) {
        w_attr(w, loc, name, t, t, s);
    } else {
        hid_t sp = H5Screate(H5S_SCALAR);
        hid_t d = sp >= 0 ? H5Dcreate2(loc, name, t, sp, H5P_DEFAULT, w->dcpl, H5P_DEFAULT) : -1;
        if (d < 0 || H5Dwrite(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, s) < 0)
            w_fail(w, name);
        if (d >= 0)
            H5Dclose(d);
        if (sp >= 0)
            H5Sclose(sp);
    }
    if (t >= 0)
        H5Tclose(t);
}

static void w_as(wctx *w, hid_t loc, const char *name, const char *s)
{
    w_str(w, loc, name, s, 0);
}

static hid_t w_group(wctx *w, hid_t f, const char *name)
{
    if (w->bad)
        return -1;
    if (w->rec) {
        if (!rec_add(w, REC_GROUP, f, name, 0))
            return -1;
        return ++w->rec->ngroups;
    }
    hid_t g = H5Gcreate2(f, name, H5P_DEFAULT, w->gcpl, H5P_DEFAULT);
    if (g < 0)
        w_fail(w, name);
    return g;
}

static void w_close_group(const wctx *w, hid_t g)
{
    if (!w->rec && g >= 0)
        H5Gclose(g);
}

/* the configuration as INI text in a malloc'ed string */
static char *config_text(const ms_config *c)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *fp = open_memstream(&buf, &len);
    if (!fp)
        return NULL;
    int rc = ms_config_write_ini(fp, c);
    if (fclose(fp) != 0 || rc < 0) {
        free(buf);
        return NULL;
    }
    return buf;
}

/* /surface: the state of the Helfrich flow (both kinds of checkpoint) */
static void write_helfrich(wctx *w, hid_t f, const ms_helfrich *h)
{
    const hsize_t nv = (hsize_t)h->mesh.nv;
    hid_t g = w_group(w, f, "surface");
    hsize_t dims[2] = {(hsize_t)h->mesh.nf, 3};
    w->surface_x = w->rec ? w->rec->n : -1; /* its entry in a recording (REC_FINE_X) */
    w_d2(w, g, "x", nv, 3, h->mesh.x);
    w_ds(w, g, "triangles", H5T_STD_I32LE, H5T_NATIVE_INT, 2, dims, h->mesh.f);
    w_d1(w, g, "kappa", nv, h->kappa);
    w_d1(w, g, "H", nv, h->H);
    w_d1(w, g, "vn", nv, h->vn);
    /* ms_helfrich.work: rhs [4nv], then sol0, solA, solV [4nv] each, the
     * GMRES initial guesses of the next step */
    hsize_t gd[3] = {3, nv, 4};
    w_ds(w, g, "gmres_guess", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 3, gd, h->work + 4 * nv);
    w_ad(w, g, "t", h->t);
    w_al(w, g, "step", h->step);
    w_ad(w, g, "lambda_A", h->lambda_A);
    w_ad(w, g, "lambda_V", h->lambda_V);
    w_ad(w, g, "energy", h->energy);
    w_ad(w, g, "area_target", h->opts.area_target);
    w_ad(w, g, "volume_start", h->opts.volume_start);
    w_ad(w, g, "volume_end", h->opts.volume_end);
    w_ad(w, g, "ramp_start", h->opts.ramp_start);
    w_ad(w, g, "ramp_time", h->opts.ramp_time);
    w_al(w, g, "exact_constraints", h->opts.exact_constraints);
    w_al(w, g, "newton_iters", h->newton_iters);
    w_al(w, g, "gmres_iters", h->gmres_iters);
    w_al(w, g, "n_factor", h->n_factor);
    w_al(w, g, "n_prefactor", h->n_prefactor);
    w_close_group(w, g);
}

/* the first fine vertex of rank r's rows of /fine/x in a distributed
 * checkpoint (r = P: nv): its share of the vertices, as for frames */
static hsize_t fine_rows(hsize_t nv, int r)
{
    return (hsize_t)ms_par_share((long long)nv, r);
}

/* g/name as a virtual dataset of shape dims (rank 1 or 2, float64 or
 * int32) over the ranks' parts, DIR/pstem/tag.rankR.h5: rank r's
 * selection sel[r] of it is the whole dataset src_name of its part, of
 * shape src + rank * r (none where that is empty).  Missing values read as
 * the fill value, -1 or NaN (the reader checks the parts first,
 * check_parts). */
static void w_virtual(wctx *w, hid_t g, const char *name, const char *src_name, int ints,
                      int rank, const hsize_t *dims, const hid_t *sel, const hsize_t *src,
                      const char *pstem, const char *tag)
{
    if (w->bad)
        return;
    const int P = ms_par_size(), m1 = -1;
    const double nan = NAN;
    hid_t dcpl = H5Pcopy(w->dcpl), sp = H5Screate_simple(rank, dims, NULL), d = -1;
    int ok = dcpl >= 0 && sp >= 0 &&
             H5Pset_fill_value(dcpl, ints ? H5T_NATIVE_INT : H5T_NATIVE_DOUBLE,
                               ints ? (const void *)&m1 : (const void *)&nan) >= 0;
    for (int r = 0; ok && r < P; ++r) {
        const hsize_t *sr = src + (size_t)rank * r;
        if (!sr[0])
            continue;
        char file[4400];
        hid_t ss = H5Screate_simple(rank, sr, NULL);
        ok = snprintf(file, sizeof file, "%s/%s.rank%d.h5", pstem, tag, r) < (int)sizeof file &&
             ss >= 0 && H5Pset_virtual(dcpl, sel[r], file, src_name, ss) >= 0;
        if (ss >= 0)
            H5Sclose(ss);
    }
    if (ok)
        d = H5Dcreate2(g, name, ints ? H5T_STD_I32LE : H5T_IEEE_F64LE, sp, H5P_DEFAULT, dcpl,
                       H5P_DEFAULT);
    if (d < 0)
        w_fail(w, name);
    else
        H5Dclose(d);
    if (sp >= 0)
        H5Sclose(sp);
    if (dcpl >= 0)
        H5Pclose(dcpl);
}

/* /fine/x (g) as a virtual dataset [nv][3]: rank r's rows fine_rows(nv, r)
 * .. are dataset fine_x of its part */
static void w_virtual_fine(wctx *w, hid_t g, hsize_t nv, const char *pstem, const char *tag)
{
    const int P = ms_par_size();
    const hsize_t dims[2] = {nv, 3};
    hid_t *sel = malloc((size_t)P * sizeof *sel);
    hsize_t *src = malloc((size_t)P * 2 * sizeof *src);
    int made = 0;
    if (!sel || !src)
        w_fail(w, "x (out of memory)");
    for (; !w->bad && made < P; ++made) { /* rows [start, start + count) of all 3 columns */
        const hsize_t start[2] = {fine_rows(nv, made), 0};
        src[2 * made] = fine_rows(nv, made + 1) - start[0];
        src[2 * made + 1] = 3;
        if ((sel[made] = H5Screate_simple(2, dims, NULL)) < 0 ||
            H5Sselect_hyperslab(sel[made], H5S_SELECT_SET, start, NULL, src + 2 * made, NULL) < 0)
            w_fail(w, "x (a selection)");
    }
    w_virtual(w, g, "x", "fine_x", 0, 2, dims, sel, src, pstem, tag);
    for (int r = 0; r < made; ++r)
        if (sel[r] >= 0)
            H5Sclose(sel[r]);
    free(sel);
    free(src);
}

static void write_surface(wctx *w, hid_t f, const ms_model *m)
{
    write_helfrich(w, f, &m->surf);
    hid_t g = w_group(w, f, "fine");
    if (w->rec && m->fine_interpolated) { /* derived on replay from /surface/x */
        rec_entry *e = rec_add(w, REC_FINE_X, g, "x", 0);
        if (e) {
            e->rank = w->surface_x;
            e->dims[0] = (hsize_t)m->fm.mesh.nv;
            w->rec->fm = &m->fm;
        }
    } else if (w->fine_tag) { /* each rank's rows in its part (write_parts) */
        w_virtual_fine(w, g, (hsize_t)m->fm.mesh.nv, w->fine_stem, w->fine_tag);
    } else {
        w_d2(w, g, "x", (hsize_t)m->fm.mesh.nv, 3, m->fm.mesh.x);
    }
    w_al(w, g, "levels", m->fm.levels);
    w_close_group(w, g);
}

/* per-cell and concatenated arrays of /cells */
typedef struct cells_in {
    int64_t *ptr;
    int *vid, *hop, *have_old, *n_neigh, *updates;
    double *phi, *mu, *phi_old, *mu_old, *mloc, *mold, *e, *centre, *com, *mass, *mass0;
    uint64_t *rng;
    int64_t *n_factor, *n_solves;
} cells_in;

static void cells_in_free(cells_in *a)
{
    free(a->ptr);
    free(a->vid);
    free(a->hop);
    free(a->have_old);
    free(a->n_neigh);
    free(a->updates);
    free(a->phi);
    free(a->mu);
    free(a->phi_old);
    free(a->mu_old);
    free(a->mloc);
    free(a->mold);
    free(a->e);
    free(a->centre);
    free(a->com);
    free(a->mass);
    free(a->mass0);
    free(a->rng);
    free(a->n_factor);
    free(a->n_solves);
}

/* the per-cell arrays of a for n cells */
static int per_cell_alloc(cells_in *a, int n)
{
    const size_t m = (size_t)n + 1;
    a->have_old = malloc(m * sizeof(int));
    a->n_neigh = malloc(m * sizeof(int));
    a->updates = malloc(m * sizeof(int));
    a->e = malloc(m * 3 * sizeof(double));
    a->centre = malloc(m * 3 * sizeof(double));
    a->com = malloc(m * 3 * sizeof(double));
    a->mass = malloc(m * sizeof(double));
    a->mass0 = malloc(m * sizeof(double));
    a->rng = malloc(m * 4 * sizeof(uint64_t));
    a->n_factor = malloc(m * sizeof(int64_t));
    a->n_solves = malloc(m * sizeof(int64_t));
    return a->have_old && a->n_neigh && a->updates && a->e && a->centre && a->com && a->mass &&
           a->mass0 && a->rng && a->n_factor && a->n_solves;
}

/* the per-cell values of cell i (vertex arrays not set) */
static void packed_values(const cells_in *a, int i, ms_cell_packed *v)
{
    memset(v, 0, sizeof *v);
    v->index = i;
    v->n = (int)(a->ptr[i + 1] - a->ptr[i]);
    v->have_old = a->have_old[i];
    v->support_updates = a->updates[i];
    v->n_neigh = a->n_neigh[i];
    memcpy(v->e, a->e + 3 * i, sizeof v->e);
    memcpy(v->centre, a->centre + 3 * i, sizeof v->centre);
    memcpy(v->com, a->com + 3 * i, sizeof v->com);
    v->mass = a->mass[i];
    v->mass0 = a->mass0[i];
    v->n_factor = (long)a->n_factor[i];
    v->n_solves = (long)a->n_solves[i];
    memcpy(v->rng, a->rng + 4 * i, sizeof v->rng);
}

/* cell v.index's per-cell values into a (packed_values backwards) */
static void column_put(cells_in *a, const ms_cell_packed *v)
{
    const int i = v->index;
    a->have_old[i] = v->have_old;
    a->n_neigh[i] = v->n_neigh;
    a->updates[i] = v->support_updates;
    memcpy(a->e + 3 * i, v->e, sizeof v->e);
    memcpy(a->centre + 3 * i, v->centre, sizeof v->centre);
    memcpy(a->com + 3 * i, v->com, sizeof v->com);
    a->mass[i] = v->mass;
    a->mass0[i] = v->mass0;
    a->n_factor[i] = v->n_factor;
    a->n_solves[i] = v->n_solves;
    memcpy(a->rng + 4 * i, v->rng, sizeof v->rng);
}

/* the per-vertex datasets of /cells, in the order of a pack (cells.h) */
static const char *const vertex_names[8] = {"vid", "hop", "phi", "mu",
                                            "phi_old", "mu_old", "mloc", "mold"};

/* the per-cell datasets and the attributes of /cells (group g) */
static void write_cell_columns(wctx *w, hid_t g, const cells_in *a, int n, double t, long step)
{
    hsize_t nn = (hsize_t)n, rd[2] = {nn, 4};
    w_i1(w, g, "have_old", nn, a->have_old);
    w_i1(w, g, "n_neigh", nn, a->n_neigh);
    w_i1(w, g, "support_updates", nn, a->updates);
    w_d2(w, g, "e", nn, 3, a->e);
    w_d2(w, g, "centre", nn, 3, a->centre);
    w_d2(w, g, "com", nn, 3, a->com);
    w_d1(w, g, "mass", nn, a->mass);
    w_d1(w, g, "mass0", nn, a->mass0);
    w_ds(w, g, "n_factor", H5T_STD_I64LE, H5T_NATIVE_INT64, 1, &nn, a->n_factor);
    w_ds(w, g, "n_solves", H5T_STD_I64LE, H5T_NATIVE_INT64, 1, &nn, a->n_solves);
    w_ds(w, g, "rng", H5T_STD_U64LE, H5T_NATIVE_UINT64, 2, rd, a->rng);
    w_al(w, g, "n", n);
    w_ad(w, g, "t", t);
    w_al(w, g, "step", step);
}

static int write_cells(wctx *w, hid_t f, const ms_cells *c, ms_err *err)
{
    const int n = c->n;
    long total = 0;
    for (int i = 0; i < n; ++i)
        total += c->cell[i].n;
    int64_t *ptr = malloc(((size_t)n + 1) * sizeof *ptr);
    /* the concatenated arrays are gathered into tmp to be written (a
     * recording copies the pieces straight into its buffer) */
    void *tmp = w->rec ? NULL : malloc((size_t)(total ? total : 1) * sizeof(double));
    const void **piece = malloc(((size_t)n + 1) * sizeof *piece);
    int *cnt = malloc(((size_t)n + 1) * sizeof(int));
    cells_in col = {0};
    int rc = MS_OK;
    if (!ptr || (!w->rec && !tmp) || !piece || !cnt || !per_cell_alloc(&col, n)) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory writing a checkpoint");
        goto done;
    }
    hid_t g = w_group(w, f, "cells");
    ptr[0] = 0;
    for (int i = 0; i < n; ++i) {
        ptr[i + 1] = ptr[i] + c->cell[i].n;
        cnt[i] = c->cell[i].n;
    }
    hsize_t np = (hsize_t)n + 1;
    w_ds(w, g, "support_ptr", H5T_STD_I64LE, H5T_NATIVE_INT64, 1, &np, ptr);
    /* concatenated per-vertex arrays */
#define CAT(expr, name, ftype, mtype)                                                          \
    do {                                                                                       \
        for (int i = 0; i < n; ++i)                                                            \
            piece[i] = c->cell[i].expr;                                                        \
        w_cat(w, g, name, ftype, mtype, n, piece, cnt, tmp);                                   \
    } while (0)
    CAT(vid, "vid", H5T_STD_I32LE, H5T_NATIVE_INT);
    CAT(hop, "hop", H5T_STD_I32LE, H5T_NATIVE_INT);
    CAT(phi, "phi", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE);
    CAT(mu, "mu", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE);
    /* phi_old is undefined right after a support rebuild (have_old = 0):
     * store phi there, so that equal states give equal files; the same for
     * mu_old */
    CAT(have_old ? c->cell[i].phi_old : c->cell[i].phi, "phi_old", H5T_IEEE_F64LE,
        H5T_NATIVE_DOUBLE);
    CAT(have_old ? c->cell[i].mu_old : c->cell[i].mu, "mu_old", H5T_IEEE_F64LE,
        H5T_NATIVE_DOUBLE);
    CAT(mloc, "mloc", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE);
    CAT(mold, "mold", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE);
#undef CAT
    for (int i = 0; i < n; ++i) { /* the per-cell values */
        const ms_cell *cl = &c->cell[i];
        ms_cell_packed v = {.index = i,
                            .have_old = cl->have_old,
                            .support_updates = cl->support_updates,
                            .n_neigh = cl->n_neigh,
                            .mass = cl->mass,
                            .mass0 = cl->mass0,
                            .n_factor = cl->n_factor,
                            .n_solves = cl->n_solves};
        memcpy(v.e, cl->e, sizeof v.e);
        memcpy(v.centre, cl->centre, sizeof v.centre);
        memcpy(v.com, cl->com, sizeof v.com);
        memcpy(v.rng, cl->rng.s, sizeof v.rng);
        column_put(&col, &v);
    }
    write_cell_columns(w, g, &col, n, c->t, c->step);
    w_close_group(w, g);
done:
    free(ptr);
    free(tmp);
    free(piece);
    free(cnt);
    cells_in_free(&col);
    return rc;
}

static void write_model(wctx *w, hid_t f, const ms_model *m)
{
    hid_t g = w_group(w, f, "model");
    w_d2(w, g, "prev_com", (hsize_t)m->cells.n, 3, m->prev_com);
    w_ad(w, g, "prev_t", m->prev_t);
    w_ad(w, g, "t", m->t);
    w_al(w, g, "step", m->step);
    w_al(w, g, "n_split", m->n_split);
    w_close_group(w, g);
    g = w_group(w, f, "run");
    w_d1(w, g, "frame_times", (hsize_t)m->frames, m->frame_t);
    w_ad(w, g, "next_frame", m->next_frame);
    w_ad(w, g, "next_row", m->next_row);
    w_ad(w, g, "next_checkpoint", m->next_ckpt);
    w_ad(w, g, "last_frame_t", m->last_frame_t);
    w_al(w, g, "frames", m->frames);
    w_al(w, g, "series_bytes", m->series_bytes);
    w_al(w, g, "cells_bytes", m->cells_bytes);
    w_close_group(w, g);
}

/* The body of a checkpoint: the groups below the root (the cells' or the
 * surface run's). */
typedef int (*body_fn)(wctx *w, hid_t f, const void *arg, ms_err *err);

/* The whole checkpoint through w: the root attributes (format, program,
 * version, kind, time, step), /config_ini, then body(arg). */
static int emit(wctx *w, hid_t f, const ms_config *cfg, const char *kind, double t, long step,
                body_fn body, const void *arg, ms_err *err)
{
    char *ini = config_text(cfg);
    if (!ini)
        return ms_err_set(err, MS_ERR_NOMEM, "checkpoint: cannot format the configuration");
    int fmt = MS_CHECKPOINT_FORMAT;
    w_attr(w, f, "format_version", H5T_STD_I32LE, H5T_NATIVE_INT, &fmt);
    w_as(w, f, "program", "morphosurf");
    w_as(w, f, "program_version", ms_version());
    w_as(w, f, "kind", kind);
    w_ad(w, f, "time", t);
    w_al(w, f, "step", step);
    w_str(w, f, "config_ini", ini, 1); /* the effective configuration */
    free(ini);
    return body(w, f, arg, err);
}

/* Replay a recording into the open file f (group ordinals to group ids).
 * A recording without the cells leaves them out (they are the ranks'
 * parts, write_parts). */
static void replay(wctx *w, hid_t f, const ms_checkpoint_snap *s)
{
    hid_t *grp = malloc(((size_t)s->ngroups + 1) * sizeof *grp);
    if (!grp) {
        w_fail(w, "(the recording)");
        return;
    }
    int ng = 0;
    grp[0] = f;
    for (int k = 0; k < s->n && !w->bad; ++k) {
        const rec_entry *e = &s->e[k];
        const void *d = s->data + e->off;
        hid_t loc = e->parent >= 0 && e->parent <= ng ? grp[e->parent] : -1;
        if (loc < 0) {
            w_fail(w, e->name);
            break;
        }
        switch (e->kind) {
        case REC_GROUP:
            grp[++ng] = w_group(w, loc, e->name);
            break;
        case REC_DATASET:
            w_ds(w, loc, e->name, e->ftype, e->mtype, e->rank, e->dims, d);
            break;
        case REC_ATTR:
            w_attr(w, loc, e->name, e->ftype, e->mtype, d);
            break;
        case REC_FINE_X: { /* the fine positions of the recorded surface */
            double *x = s->fm ? malloc((size_t)e->dims[0] * 3 * sizeof(double)) : NULL;
            if (!x) {
                w_fail(w, e->name);
                break;
            }
            ms_finemesh_interpolate(s->fm, (const double *)(s->data + s->e[e->rank].off), x);
            w_d2(w, loc, e->name, e->dims[0], 3, x);
            free(x);
            break;
        }
        default:
            w_str(w, loc, e->name, d, e->kind == REC_DATASET_STR);
        }
    }
    for (int k = 1; k <= ng; ++k)
        w_close_group(w, grp[k]);
    free(grp);
}

/* the writer's creation properties (no time stamps, so that equal states
 * give equal files) and the file's access list, or 0 */
static int writer_open(wctx *w, hid_t *fapl)
{
    *fapl = H5Pcreate(H5P_FILE_ACCESS);
    w->dcpl = H5Pcreate(H5P_DATASET_CREATE);
    w->gcpl = H5Pcreate(H5P_GROUP_CREATE);
    return *fapl >= 0 && w->dcpl >= 0 && w->gcpl >= 0 && H5Pset_obj_track_times(w->dcpl, 0) >= 0 &&
           H5Pset_obj_track_times(w->gcpl, 0) >= 0;
}

static void writer_close(wctx *w, hid_t fapl)
{
    if (fapl >= 0)
        H5Pclose(fapl);
    if (w->dcpl >= 0)
        H5Pclose(w->dcpl);
    if (w->gcpl >= 0)
        H5Pclose(w->gcpl);
}

/* Build a checkpoint image in memory: emit(...) into a file of the core
 * driver, or the replay of a recording (s != NULL). */
static int build_image(const ms_config *cfg, const char *kind, double t, long step, body_fn body,
                       const void *arg, const ms_checkpoint_snap *s, void **buf, size_t *len,
                       ms_err *err)
{
    *buf = NULL;
    *len = 0;
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    wctx w = {0};
    int rc = MS_OK;
    hid_t fapl, f = -1;
    if (!writer_open(&w, &fapl) || H5Pset_fapl_core(fapl, (size_t)1 << 20, 0) < 0 ||
        (f = H5Fcreate("morphosurf-checkpoint", H5F_ACC_TRUNC, H5P_DEFAULT, fapl)) < 0) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "checkpoint: cannot create an HDF5 image in memory");
        goto done;
    }
    if (s) {
        replay(&w, f, s);
    } else if ((rc = emit(&w, f, cfg, kind, t, step, body, arg, err)) < 0)
        goto done;
    if (w.bad) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "checkpoint: cannot write %s into the HDF5 image",
                        w.what);
        goto done;
    }
    if (H5Fflush(f, H5F_SCOPE_GLOBAL) < 0) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "checkpoint: cannot flush the HDF5 image");
        goto done;
    }
    ssize_t sz = H5Fget_file_image(f, NULL, 0);
    void *b = sz > 0 ? malloc((size_t)sz) : NULL;
    if (!b || H5Fget_file_image(f, b, (size_t)sz) != sz) {
        free(b);
        rc = ms_err_set(err, MS_ERR_NOMEM, "checkpoint: cannot copy the HDF5 image");
        goto done;
    }
    *buf = b;
    *len = (size_t)sz;
done:
    if (f >= 0)
        H5Fclose(f);
    writer_close(&w, fapl);
    return rc;
}

static int cells_body(wctx *w, hid_t f, const void *arg, ms_err *err)
{
    const ms_model *m = arg;
    write_surface(w, f, m);
    if (w->without_cells) { /* written apart (write_parts) */
        if (w->rec)
            w->rec->cells_at = w->rec->n;
    } else {
        MS_TRY(write_cells(w, f, &m->cells, err));
    }
    write_model(w, f, m);
    return MS_OK;
}

int ms_checkpoint_image(const ms_model *m, void **buf, size_t *len, ms_err *err)
{
    return build_image(&m->cfg, MS_CHECKPOINT_KIND_CELLS, m->t, m->step, cells_body, m, NULL,
                       buf, len, err);
}

static int snap_take(const ms_model *m, ms_checkpoint_snap **snap, int without_cells,
                     ms_err *err)
{
    ms_checkpoint_snap *s = *snap;
    if (!s && !(s = *snap = calloc(1, sizeof *s)))
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the last good state");
    s->n = s->ngroups = 0;
    s->len = 0;
    s->bad = 1; /* until the recording is complete */
    s->cells_at = -1;
    wctx w = {0};
    w.rec = s;
    w.without_cells = without_cells;
    MS_TRY(emit(&w, 0, &m->cfg, MS_CHECKPOINT_KIND_CELLS, m->t, m->step, cells_body, m, err));
    if (w.bad)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory recording the last good state (%s)",
                          w.what);
    s->bad = 0;
    return MS_OK;
}

int ms_checkpoint_snap_take(const ms_model *m, ms_checkpoint_snap **snap, ms_err *err)
{
    return snap_take(m, snap, 0, err);
}

int ms_checkpoint_snap_take_without_cells(const ms_model *m, ms_checkpoint_snap **snap,
                                          ms_err *err)
{
    return snap_take(m, snap, 1, err);
}

int ms_checkpoint_snap_image(const ms_checkpoint_snap *s, void **buf, size_t *len, ms_err *err)
{
    *buf = NULL;
    *len = 0;
    if (!s || s->bad)
        return ms_err_set(err, MS_ERR_ARG, "no last good state was recorded");
    if (s->cells_at >= 0)
        return ms_err_set(err, MS_ERR_ARG, "the last good state was recorded without its cells");
    return build_image(NULL, NULL, 0, 0, NULL, NULL, s, buf, len, err);
}

size_t ms_checkpoint_snap_bytes(const ms_checkpoint_snap *s)
{
    return s ? s->dcap + (size_t)s->cap * sizeof *s->e : 0;
}

void ms_checkpoint_snap_free(ms_checkpoint_snap *s)
{
    if (!s)
        return;
    free(s->e);
    free(s->data);
    free(s);
}

/* ---- surface-only runs: /surface, /relax, /run ---------------------------- */

typedef struct surface_arg {
    const ms_helfrich *h;
    const ms_relax_state *st;
} surface_arg;

static int surface_body(wctx *w, hid_t f, const void *arg, ms_err *err)
{
    (void)err;
    const surface_arg *a = arg;
    const ms_relax_state *st = a->st;
    write_helfrich(w, f, a->h);
    hid_t g = w_group(w, f, "relax");
    w_ad(w, g, "dt", st->dt);
    w_al(w, g, "good_steps", st->good);
    w_al(w, g, "rejected", st->rejected);
    w_al(w, g, "converged", st->converged);
    w_close_group(w, g);
    g = w_group(w, f, "run");
    w_d1(w, g, "frame_times", (hsize_t)st->frames, st->frame_t);
    w_ad(w, g, "next_frame", st->next_frame);
    w_ad(w, g, "next_row", st->next_row);
    w_ad(w, g, "next_checkpoint", st->next_ckpt);
    w_al(w, g, "frames", st->frames);
    w_al(w, g, "series_bytes", st->series_bytes);
    w_close_group(w, g);
    return MS_OK;
}

int ms_checkpoint_surface_image(const ms_helfrich *h, const ms_relax_state *st,
                                const ms_config *c, void **buf, size_t *len, ms_err *err)
{
    surface_arg a = {h, st};
    return build_image(c, MS_CHECKPOINT_KIND_SURFACE, h->t, h->step, surface_body, &a, NULL, buf,
                       len, err);
}

int ms_checkpoint_surface_write(const ms_helfrich *h, const ms_relax_state *st,
                                const ms_config *c, const char *dir, ms_err *err)
{
    void *buf;
    size_t len;
    MS_TRY(ms_checkpoint_surface_image(h, st, c, &buf, &len, err));
    int rc = ms_checkpoint_write_bytes(dir, MS_CHECKPOINT_FILE, buf, len, err);
    free(buf);
    return rc;
}

/* DIR/STEM.parts of DIR/NAME (n bytes at out), or -1 */
static int parts_dir(const char *dir, const char *name, char *out, size_t n)
{
    size_t l = strlen(name);
    if (l > 3 && strcmp(name + l - 3, ".h5") == 0)
        l -= 3;
    int k = snprintf(out, n, "%s/%.*s.parts", dir, (int)l, name);
    return k < 0 || (size_t)k >= n ? -1 : 0;
}

/* Delete the parts in pdir that are not of tag keep (NULL: every part,
 * and then pdir itself if it is left empty).  Only names of the parts'
 * form are touched. */
static void parts_clean(const char *pdir, const char *keep)
{
    DIR *d = opendir(pdir);
    if (!d)
        return;
    const size_t kl = keep ? strlen(keep) : 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        const char *s = e->d_name;
        const size_t l = strlen(s);
        if (strncmp(s, "step", 4) != 0 || l < 12 || strcmp(s + l - 3, ".h5") != 0 ||
            !strstr(s, ".rank"))
            continue;
        if (keep && strncmp(s, keep, kl) == 0 && strncmp(s + kl, ".rank", 5) == 0)
            continue;
        char p[4400];
        if (snprintf(p, sizeof p, "%s/%s", pdir, s) < (int)sizeof p)
            unlink(p);
    }
    closedir(d);
    if (!keep)
        rmdir(pdir); /* fails, harmlessly, where anything else is in it */
}

/* A checkpoint written by one process: the parts that an earlier
 * distributed checkpoint of that name left are deleted. */
static void parts_clean_all(const char *dir, const char *name)
{
    char pdir[4300];
    if (parts_dir(dir, name, pdir, sizeof pdir) == 0)
        parts_clean(pdir, NULL);
}

/* Flush, close and fsync the file f, written to tmp (kept: the file that
 * stays as it was if this fails); rc: the result so far, returned or
 * replaced by the first failure. */
void ms_checkpoint_skip_hdf5_atexit(void)
{
    H5dont_atexit();
}

static int close_durable(hid_t f, const char *tmp, const char *kept, int rc, ms_err *err)
{
    /* On a full disk the flush at the close fails, and HDF5 (1.10) then
     * keeps a half-closed file that crashes the process when the library
     * tries again at exit.  So the metadata is flushed first; if that
     * fails, the file, garbage now, is emptied to give the close the room
     * it needs, and flushed again until it succeeds (on this machine the
     * first flush after emptying still fails, the second succeeds, and
     * then the close.  In test_mpi's "full disk" case under load the
     * process crashed at exit in 8 of 15 runs with a bare close, in 3 of 20
     * after emptying without flushing again, in 0 of 20 then.  With two
     * ranks on one full disk the other may take the room again: it crashed
     * once more in a CI run of session 19, so the program also turns HDF5's
     * clean-up at exit off, ms_checkpoint_skip_hdf5_atexit) */
    if (H5Fflush(f, H5F_SCOPE_LOCAL) < 0) {
        const int e = errno;
        if (rc >= 0)
            rc = ms_err_set(err, MS_ERR_IO, "cannot write %s: %s (%s kept unchanged)", tmp,
                            e ? strerror(e) : "HDF5 error", kept);
        const int emptied = truncate(tmp, 0) == 0; /* if not, the close may fail: reported */
        for (int k = 0; emptied && k < 3 && H5Fflush(f, H5F_SCOPE_LOCAL) < 0; ++k)
            continue;
    }
    if (H5Fclose(f) < 0 && rc >= 0)
        rc = ms_err_set(err, MS_ERR_IO, "cannot write %s: %s (%s kept unchanged)", tmp,
                        strerror(errno), kept);
    if (rc >= 0) { /* durable before anything refers to it */
        int fd = open(tmp, O_RDONLY);
        if (fd < 0 || fsync(fd) != 0)
            rc = ms_err_set(err, MS_ERR_IO, "cannot write %s: fsync: %s (%s kept unchanged)", tmp,
                            strerror(errno), kept);
        if (fd >= 0)
            close(fd);
    }
    return rc;
}

/* A new HDF5 file at path written through w (sec2 driver), or -1 with the
 * error set. */
static hid_t create_file(wctx *w, hid_t *fapl, const char *path, ms_err *err)
{
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    errno = 0;
    hid_t f = -1;
    if (!writer_open(w, fapl) || H5Pset_fapl_sec2(*fapl) < 0 ||
        (f = H5Fcreate(path, H5F_ACC_TRUNC, H5P_DEFAULT, *fapl)) < 0)
        ms_err_set(err, MS_ERR_IO, "cannot create %s: %s", path,
                   errno ? strerror(errno) : "HDF5 error");
    return f;
}

/* w's first failure as the error of writing path */
static int w_failure(const wctx *w, const char *path, const char *kept, ms_err *err)
{
    return ms_err_set(err, MS_ERR_IO, "cannot write %s: %s (HDF5 failed on %s; %s kept unchanged)",
                      path, w->errno_at ? strerror(w->errno_at) : "HDF5 error", w->what, kept);
}

/* dir/name and the temporary file it is written to first, dir/name.tmp
 * (path [4200], tmp [4300]) */
static int tmp_paths(const char *dir, const char *name, char *path, char *tmp, ms_err *err)
{
    int k = snprintf(path, 4200, "%s/%s", dir, name);
    if (k < 0 || k >= 4200)
        return ms_err_set(err, MS_ERR_ARG, "output path too long: %s/%s", dir, name);
    snprintf(tmp, 4300, "%s.tmp", path);
    return MS_OK;
}

/* the complete, fsync'ed tmp renamed to path, and the rename made durable */
static int rename_durable(const char *dir, const char *tmp, const char *path, ms_err *err)
{
    if (rename(tmp, path) != 0) {
        int e = errno;
        unlink(tmp);
        return ms_err_set(err, MS_ERR_IO, "cannot rename %s to %s: %s", tmp, path, strerror(e));
    }
    int dfd = open(dir, O_RDONLY | O_DIRECTORY);
    if (dfd >= 0) {
        fsync(dfd);
        close(dfd);
    }
    return MS_OK;
}

int ms_checkpoint_write_bytes(const char *dir, const char *name, const void *buf, size_t len,
                              ms_err *err)
{
    char path[4200], tmp[4300];
    MS_TRY(tmp_paths(dir, name, path, tmp, err));
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC, 0666);
    if (fd < 0)
        return ms_err_set(err, MS_ERR_IO, "cannot create %s: %s", tmp, strerror(errno));
    const char *p = buf;
    size_t left = len;
    while (left > 0) {
        ssize_t wr = write(fd, p, left);
        if (wr < 0 && errno == EINTR)
            continue;
        if (wr <= 0) {
            int e = wr < 0 ? errno : ENOSPC;
            close(fd);
            unlink(tmp);
            return ms_err_set(err, MS_ERR_IO, "cannot write %s: %s (%s kept unchanged)", tmp,
                              strerror(e), path);
        }
        p += wr;
        left -= (size_t)wr;
    }
    if (fsync(fd) != 0) {
        int e = errno;
        close(fd);
        unlink(tmp);
        return ms_err_set(err, MS_ERR_IO, "cannot write %s: fsync: %s (%s kept unchanged)", tmp,
                          strerror(e), path);
    }
    if (close(fd) != 0) {
        int e = errno;
        unlink(tmp);
        return ms_err_set(err, MS_ERR_IO, "cannot write %s: %s (%s kept unchanged)", tmp,
                          strerror(e), path);
    }
    MS_TRY(rename_durable(dir, tmp, path, err));
    parts_clean_all(dir, name); /* a distributed checkpoint's, now replaced */
    return MS_OK;
}

/* Straight into dir/checkpoint.h5.tmp (the sec2 driver), not through an
 * image in memory: at N = 92 and the paper's resolution the image and its
 * copy cost 0.5 s of fresh memory and page faults, the write 0.27 s */
int ms_checkpoint_write(const ms_model *m, const char *dir, ms_err *err)
{
    char path[4200], tmp[4300];
    MS_TRY(tmp_paths(dir, MS_CHECKPOINT_FILE, path, tmp, err));
    wctx w = {0};
    w.dcpl = w.gcpl = -1;
    hid_t fapl = -1, f = create_file(&w, &fapl, tmp, err);
    int rc = f < 0 ? MS_ERR_IO : MS_OK;
    if (rc >= 0) {
        rc = emit(&w, f, &m->cfg, MS_CHECKPOINT_KIND_CELLS, m->t, m->step, cells_body, m, err);
        if (rc >= 0 && w.bad)
            rc = w_failure(&w, tmp, path, err);
        rc = close_durable(f, tmp, path, rc, err);
        if (rc >= 0 && (rc = rename_durable(dir, tmp, path, err)) >= 0)
            parts_clean_all(dir, MS_CHECKPOINT_FILE); /* a distributed one's, now replaced */
        else
            unlink(tmp);
    }
    writer_close(&w, fapl);
    return rc;
}

/* ---- distributed runs: every rank writes its own cells ---------------------
 *
 * A distributed run writes its checkpoints and last_good.h5 without
 * gathering the cells' fields on any rank.  Each rank writes the
 * per-vertex arrays of its own cells (ms_cells_record_take; for
 * last_good.h5 the record of the last good state it already keeps),
 * concatenated in ascending cell order, into a part of its own,
 * DIR/STEM.parts/TAG.rankR.h5 (STEM: NAME without ".h5"; TAG: stepS.K, K
 * the first number whose rank-0 part does not exist yet, so that no part
 * of an existing checkpoint is ever overwritten; every rank writes a part,
 * an empty one if it owns no cell).  Rank 0 receives the per-cell values
 * of every cell (PART_COLS doubles a cell) and writes DIR/NAME: the
 * datasets of the serial checkpoint, with /cells/vid ... /cells/mold as
 * HDF5 virtual datasets, each mapping the support slices of one rank's
 * cells (one selection per rank) to that rank's part.  A reader
 * (morphosurf, h5py, h5dump, h5diff) sees the serial layout and values;
 * the parts are found relative to the folder of DIR/NAME.
 *
 * The order of the writes: the parts (fsync'ed), DIR/NAME.tmp (fsync'ed
 * and renamed over DIR/NAME), and only then the parts of every other tag
 * are deleted.  A crash at any moment leaves the previous or the new
 * complete checkpoint with its parts, and at most stale parts, which the
 * next checkpoint deletes.
 */

/* the per-cell values of a cell as rank 0 receives them */
enum { PART_COLS = 21 };

static void col_pack(const ms_cell_packed *v, double *q)
{
    const int64_t nf = v->n_factor, ns = v->n_solves;
    q[0] = v->index;
    q[1] = v->have_old;
    q[2] = v->support_updates;
    q[3] = v->n_neigh;
    memcpy(q + 4, v->e, sizeof v->e);
    memcpy(q + 7, v->centre, sizeof v->centre);
    memcpy(q + 10, v->com, sizeof v->com);
    q[13] = v->mass;
    q[14] = v->mass0;
    memcpy(q + 15, &nf, sizeof nf); /* bit patterns: exact */
    memcpy(q + 16, &ns, sizeof ns);
    memcpy(q + 17, v->rng, sizeof v->rng);
}

/* col_pack backwards, into a (the cell's index checked by the caller) */
static void col_unpack(const double *q, cells_in *a)
{
    ms_cell_packed v = {.index = (int)q[0],
                        .have_old = (int)q[1],
                        .support_updates = (int)q[2],
                        .n_neigh = (int)q[3],
                        .mass = q[13],
                        .mass0 = q[14]};
    int64_t nf, ns;
    memcpy(v.e, q + 4, sizeof v.e);
    memcpy(v.centre, q + 7, sizeof v.centre);
    memcpy(v.com, q + 10, sizeof v.com);
    memcpy(&nf, q + 15, sizeof nf);
    memcpy(&ns, q + 16, sizeof ns);
    memcpy(v.rng, q + 17, sizeof v.rng);
    v.n_factor = (long)nf;
    v.n_solves = (long)ns;
    column_put(a, &v);
}

/* This rank's part at path: its cells' indices and per-vertex arrays
 * (the record's cells, nmine of them with S values in all, ascending). */
static int write_part(const char *path, const char *kept, const ms_cells_record *mine,
                      int nmine, hsize_t S, const ms_finemesh *fm, ms_err *err)
{
    wctx w = {0};
    w.dcpl = w.gcpl = -1;
    hid_t fapl = -1, f = create_file(&w, &fapl, path, err);
    int rc = f < 0 ? MS_ERR_IO : MS_OK;
    int *index = malloc(((size_t)nmine + 1) * sizeof(int));
    double *buf = malloc((size_t)(S ? S : 1) * sizeof(double));
    if (rc >= 0 && (!index || !buf))
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory writing %s", path);
    if (rc >= 0) {
        hsize_t nc = (hsize_t)nmine;
        size_t at = 0;
        ms_cell_packed v;
        for (int q = 0; ms_cells_record_next(mine->buf, mine->len, &at, &v) > 0; ++q)
            index[q] = v.index;
        w_al(&w, f, "rank", ms_par_rank());
        w_al(&w, f, "ranks", ms_par_size());
        w_al(&w, f, "step", mine->step);
        w_ad(&w, f, "t", mine->t);
        w_ds(&w, f, "cells", H5T_STD_I32LE, H5T_NATIVE_INT, 1, &nc, index);
        for (int a = 0; a < 8 && !w.bad; ++a) { /* each array concatenated over the cells */
            int *ib = (int *)buf;
            size_t k = 0;
            at = 0;
            while (ms_cells_record_next(mine->buf, mine->len, &at, &v) > 0)
                for (int q = 0; q < v.n; ++q, ++k) {
                    if (a < 2)
                        ib[k] = (int)v.vertex[a][q];
                    else
                        buf[k] = v.vertex[a][q];
                }
            w_ds(&w, f, vertex_names[a], a < 2 ? H5T_STD_I32LE : H5T_IEEE_F64LE,
                 a < 2 ? H5T_NATIVE_INT : H5T_NATIVE_DOUBLE, 1, &S, buf);
        }
        if (fm && !w.bad) { /* this rank's rows of /fine/x, wherever its cells are */
            const hsize_t nv = (hsize_t)fm->mesh.nv;
            const hsize_t v0 = fine_rows(nv, ms_par_rank()),
                          v1 = fine_rows(nv, ms_par_rank() + 1);
            double *x = malloc((size_t)(v1 > v0 ? v1 - v0 : 1) * 3 * sizeof(double));
            if (!x) {
                w_fail(&w, "fine_x (out of memory)");
            } else {
                for (hsize_t q = v0; q < v1; ++q)
                    ms_finemesh_position(fm, (int)q, x + 3 * (q - v0));
                w_d2(&w, f, "fine_x", v1 - v0, 3, x);
                free(x);
            }
        }
        if (w.bad)
            rc = w_failure(&w, path, kept, err);
    }
    if (f >= 0)
        rc = close_durable(f, path, kept, rc, err);
    writer_close(&w, fapl);
    free(index);
    free(buf);
    return rc;
}

/* rank 0: the /cells group of DIR/NAME (f) from every rank's cells
 * (owner[i], the support offsets k->ptr, the per-cell values in k) */
static void write_cells_index(wctx *w, hid_t f, const cells_in *k, const int *owner, int n,
                              int P, const char *pstem, const char *tag, double t, long step)
{
    hid_t g = w_group(w, f, "cells");
    hsize_t np = (hsize_t)n + 1, S = (hsize_t)k->ptr[n];
    w_ds(w, g, "support_ptr", H5T_STD_I64LE, H5T_NATIVE_INT64, 1, &np, k->ptr);
    hid_t *sel = malloc((size_t)P * sizeof *sel);
    hsize_t *Sr = calloc((size_t)P, sizeof *Sr), *run0 = calloc((size_t)P, sizeof *run0),
            *run1 = calloc((size_t)P, sizeof *run1);
    if (!sel || !Sr || !run0 || !run1)
        w_fail(w, "cells (out of memory)");
    for (int r = 0; sel && r < P; ++r)
        sel[r] = -1;
    for (int r = 0; !w->bad && r < P; ++r)
        if ((sel[r] = H5Screate_simple(1, &S, NULL)) < 0 || H5Sselect_none(sel[r]) < 0)
            w_fail(w, "cells (a selection)");
    /* each rank's cells as runs of consecutive support slices */
    for (int i = 0; !w->bad && i <= n; ++i) {
        const int r = i < n ? owner[i] : -1;
        const hsize_t lo = (hsize_t)k->ptr[i < n ? i : n], hi = (hsize_t)k->ptr[i < n ? i + 1 : n];
        for (int q = 0; q < P; ++q) { /* the runs that end here */
            if (run1[q] > run0[q] && (q != r || run1[q] != lo)) {
                hsize_t cnt = run1[q] - run0[q];
                if (H5Sselect_hyperslab(sel[q], H5S_SELECT_OR, &run0[q], NULL, &cnt, NULL) < 0)
                    w_fail(w, "cells (a selection)");
                run0[q] = run1[q] = 0;
            }
        }
        if (r < 0 || hi == lo)
            continue;
        if (run1[r] > run0[r]) {
            run1[r] = hi; /* goes on */
        } else {
            run0[r] = lo;
            run1[r] = hi;
        }
        Sr[r] += hi - lo;
    }
    for (int a = 0; a < 8; ++a)
        w_virtual(w, g, vertex_names[a], vertex_names[a], a < 2, 1, &S, sel, Sr, pstem, tag);
    write_cell_columns(w, g, k, n, t, step);
    for (int r = 0; sel && r < P; ++r)
        if (sel[r] >= 0)
            H5Sclose(sel[r]);
    free(sel);
    free(Sr);
    free(run0);
    free(run1);
    w_close_group(w, g);
}

/* dir/name from every rank's record of its cells (mine), each writing its
 * part, rank 0 the rest of the file too (rest(arg)); collective and agreed */
static int write_parts(const char *dir, const char *name, int n, const ms_cells_record *mine,
                       const ms_finemesh *fm, body_fn rest, const void *arg, ms_err *err)
{
    const int P = ms_par_size(), me = ms_par_rank(), root = me == 0;
    char path[4200], tmp[4300], pdir[4300], part[4400];
    int rc = tmp_paths(dir, name, path, tmp, err);
    if (rc >= 0 && parts_dir(dir, name, pdir, sizeof pdir) < 0)
        rc = ms_err_set(err, MS_ERR_ARG, "output path too long: %s/%s", dir, name);
    /* this rank's cells: ascending, their number and values */
    size_t at = 0;
    ms_cell_packed v;
    int nmine = 0, got, last = -1;
    hsize_t Smine = 0;
    while ((got = ms_cells_record_next(mine->buf, mine->len, &at, &v)) > 0) {
        if (v.index <= last || v.index >= n)
            got = -1;
        if (got < 0)
            break;
        last = v.index;
        nmine++;
        Smine += (hsize_t)v.n;
    }
    if (rc >= 0 && got < 0)
        rc = ms_err_set(err, MS_ERR_INTERNAL, "checkpoint: a bad record of the cells");
    int *cnt = calloc((size_t)P, sizeof(int)), *dsp = calloc((size_t)P, sizeof(int));
    int *owner = NULL;
    double *head = calloc((size_t)P * 2, sizeof(double));
    double *pairs = malloc(((size_t)n + 1) * 2 * sizeof(double));
    double *cols = malloc(((size_t)nmine + 1) * PART_COLS * sizeof(double));
    double *rb = NULL; /* rank 0: another rank's per-cell values */
    cells_in k = {0};
    if (rc >= 0 && !(cnt && dsp && head && pairs && cols))
        rc = ms_err_set(err, MS_ERR_NOMEM, "checkpoint: out of memory for the cells");
    if ((rc = ms_par_agree(rc, err)) < 0)
        goto done;
    /* every rank's cells: (index, support size) pairs */
    for (int r = 0; r < P; ++r) {
        cnt[r] = 2;
        dsp[r] = 2 * r;
    }
    head[2 * me] = nmine;
    head[2 * me + 1] = (double)Smine;
    ms_par_allgatherv(head + 2 * me, 2, head, cnt, dsp);
    long total = 0;
    for (int r = 0; r < P; ++r) {
        cnt[r] = 2 * (int)head[2 * r];
        dsp[r] = r ? dsp[r - 1] + cnt[r - 1] : 0;
        total += (long)head[2 * r];
    }
    if (total != n) { /* the same verdict on every rank */
        rc = ms_err_set(err, MS_ERR_INTERNAL, "checkpoint: %ld of %d cells recorded", total, n);
        goto done;
    }
    int mmax = 1; /* rank 0: room for the cells, the largest rank's values */
    for (int r = 1; r < P; ++r)
        mmax = (int)head[2 * r] > mmax ? (int)head[2 * r] : mmax;
    if (root) {
        owner = malloc(((size_t)n + 1) * sizeof(int));
        k.ptr = calloc((size_t)n + 1, sizeof(int64_t));
        rb = malloc((size_t)mmax * PART_COLS * sizeof(double));
        if (!owner || !k.ptr || !rb || !per_cell_alloc(&k, n))
            rc = ms_err_set(err, MS_ERR_NOMEM, "checkpoint: out of memory for the cells");
    }
    if ((rc = ms_par_agree(rc, err)) < 0)
        goto done;
    at = 0;
    for (int q = 0; ms_cells_record_next(mine->buf, mine->len, &at, &v) > 0; ++q) {
        pairs[dsp[me] + 2 * q] = v.index;
        pairs[dsp[me] + 2 * q + 1] = v.n;
        col_pack(&v, cols + (size_t)q * PART_COLS);
    }
    ms_par_allgatherv(pairs + dsp[me], cnt[me], pairs, cnt, dsp);
    /* the tag: rank 0 picks the first that no part has */
    char tag[48] = "";
    if (root) {
        if (mkdir(pdir, 0777) != 0 && errno != EEXIST) {
            rc = ms_err_set(err, MS_ERR_IO, "cannot create %s: %s", pdir, strerror(errno));
        } else {
            for (int q = 0; q < 1000; ++q) {
                snprintf(tag, sizeof tag, "step%ld.%d", mine->step, q);
                snprintf(part, sizeof part, "%s/%s.rank0.h5", pdir, tag);
                if (access(part, F_OK) != 0 && errno == ENOENT)
                    break;
                tag[0] = 0;
            }
            if (!tag[0])
                rc = ms_err_set(err, MS_ERR_IO, "%s: no free name for the parts of step %ld",
                                pdir, mine->step);
        }
    }
    if ((rc = ms_par_agree(rc, err)) < 0)
        goto done;
    ms_par_bcast(tag, sizeof tag, 0);
    /* every rank its part, then rank 0 the file that maps them */
    snprintf(part, sizeof part, "%s/%s.rank%d.h5", pdir, tag, me);
    rc = write_part(part, path, mine, nmine, Smine, fm, err);
    if ((rc = ms_par_agree(rc, err)) < 0)
        goto unlink_part;
    if (root) { /* each cell's owner and support offset */
        for (int i = 0; i < n; ++i)
            owner[i] = -1;
        for (int r = 0; r < P; ++r)
            for (int q = 0; q < (int)head[2 * r]; ++q) {
                const int i = (int)pairs[dsp[r] + 2 * q], m = (int)pairs[dsp[r] + 2 * q + 1];
                if (i < 0 || i >= n || owner[i] >= 0 || m < 0) {
                    rc = ms_err_set(err, MS_ERR_INTERNAL, "checkpoint: cell %d twice", i);
                } else {
                    owner[i] = r;
                    k.ptr[i + 1] = m;
                }
            }
        for (int i = 0; i < n; ++i)
            k.ptr[i + 1] += k.ptr[i];
    }
    /* the per-cell values to rank 0, in rank order (all received, whatever failed) */
    if (!root) {
        ms_par_send(cols, (long)nmine * PART_COLS, 0);
    } else {
        for (int r = 0; r < P; ++r) {
            const int m = (int)head[2 * r];
            if (r > 0 && m > 0)
                ms_par_recv(rb, (long)m * PART_COLS, r);
            const double *q = r ? rb : cols;
            for (int j = 0; rc >= 0 && j < m; ++j)
                if ((int)q[(size_t)j * PART_COLS] == (int)pairs[dsp[r] + 2 * j])
                    col_unpack(q + (size_t)j * PART_COLS, &k);
                else
                    rc = ms_err_set(err, MS_ERR_INTERNAL,
                                    "checkpoint: the cells of rank %d changed", r);
        }
    }
    if (root && rc >= 0) {
        wctx w = {0};
        w.dcpl = w.gcpl = -1;
        hid_t fapl = -1, f = create_file(&w, &fapl, tmp, err);
        rc = f < 0 ? MS_ERR_IO : MS_OK;
        if (rc >= 0) {
            char pstem[4300];
            const char *slash = strrchr(pdir, '/');
            snprintf(pstem, sizeof pstem, "%s", slash ? slash + 1 : pdir);
            write_cells_index(&w, f, &k, owner, n, P, pstem, tag, mine->t, mine->step);
            w.without_cells = 1;
            if (fm) {
                w.fine_tag = tag;
                w.fine_stem = pstem;
            }
            rc = rest(&w, f, arg, err);
            if (rc >= 0 && w.bad)
                rc = w_failure(&w, tmp, path, err);
            rc = close_durable(f, tmp, path, rc, err);
            if (rc >= 0)
                rc = rename_durable(dir, tmp, path, err);
            else
                unlink(tmp);
        }
        writer_close(&w, fapl);
    }
    if ((rc = ms_par_agree(rc, err)) >= 0) {
        if (root) /* the previous checkpoint's parts, and any stale ones */
            parts_clean(pdir, tag);
        goto done;
    }
unlink_part:
    unlink(part); /* nothing refers to it */
done:
    cells_in_free(&k);
    free(owner);
    free(cnt);
    free(dsp);
    free(head);
    free(pairs);
    free(cols);
    free(rb);
    return rc;
}

typedef struct model_rest {
    const ms_model *m;
} model_rest;

static int model_rest_body(wctx *w, hid_t f, const void *arg, ms_err *err)
{
    const ms_model *m = ((const model_rest *)arg)->m;
    return emit(w, f, &m->cfg, MS_CHECKPOINT_KIND_CELLS, m->t, m->step, cells_body, m, err);
}

int ms_checkpoint_write_dist(const ms_model *m, const char *dir, ms_cells_record *scratch,
                             ms_err *err)
{
    int rc = ms_cells_record_take(&m->cells, scratch, err);
    long ok = rc >= 0;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok)
        return rc < 0 ? rc : ms_err_set(err, MS_ERR_NOMEM, "checkpoint: another rank failed");
    model_rest a = {m};
    return write_parts(dir, MS_CHECKPOINT_FILE, m->cells.n, scratch, &m->fm, model_rest_body, &a,
                       err);
}

static int snap_rest_body(wctx *w, hid_t f, const void *arg, ms_err *err)
{
    (void)err;
    replay(w, f, arg);
    return MS_OK;
}

int ms_checkpoint_snap_write_dist(const ms_checkpoint_snap *s, const ms_cells_record *mine,
                                  int ncells, const char *dir, const char *name, ms_err *err)
{
    long ok = !ms_par_root() || (s && !s->bad && s->cells_at >= 0);
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    if (!ok)
        return ms_err_set(err, MS_ERR_ARG, "no last good state was recorded without its cells");
    return write_parts(dir, name, ncells, mine, NULL, snap_rest_body, s, err);
}

/* ---- reading ------------------------------------------------------------- */

typedef struct rctx {
    const char *path;
    ms_err *err;
} rctx;

static int r_fail(const rctx *r, const char *grp, const char *name, const char *why)
{
    return ms_err_set(r->err, MS_ERR_PARSE, "%s: %s%s%s: %s", r->path, grp, grp[1] ? "/" : "",
                      name, why);
}

/* Read dataset grp/name (grp "/" or "/surface") of the given rank and
 * shape into data. */
static int r_ds(const rctx *r, hid_t loc, const char *grp, const char *name, hid_t mtype,
                int rank, const hsize_t *dims, void *data)
{
    if (H5Lexists(loc, name, H5P_DEFAULT) <= 0)
        return r_fail(r, grp, name, "dataset missing");
    hid_t d = H5Dopen2(loc, name, H5P_DEFAULT);
    if (d < 0)
        return r_fail(r, grp, name, "cannot open the dataset (corrupt file?)");
    hid_t sp = H5Dget_space(d);
    int nd = sp >= 0 ? H5Sget_simple_extent_ndims(sp) : -1;
    hsize_t got[8] = {0};
    int rc = MS_OK;
    if (nd < 0 || nd > 8 || H5Sget_simple_extent_dims(sp, got, NULL) < 0) {
        rc = r_fail(r, grp, name, "cannot read the shape (corrupt file?)");
    } else {
        int same = nd == rank;
        for (int k = 0; same && k < rank; ++k)
            same = got[k] == dims[k];
        if (!same) {
            char why[200], *q = why;
            q += snprintf(q, 60, "has shape [");
            for (int k = 0; k < nd && k < 4; ++k)
                q += snprintf(q, 30, k ? " x %llu" : "%llu", (unsigned long long)got[k]);
            q += snprintf(q, 30, "], expected [");
            for (int k = 0; k < rank && k < 4; ++k)
                q += snprintf(q, 30, k ? " x %llu" : "%llu", (unsigned long long)dims[k]);
            snprintf(q, 10, "]");
            rc = r_fail(r, grp, name, why);
        } else {
            hsize_t count = 1;
            for (int k = 0; k < rank; ++k)
                count *= dims[k];
            if (count > 0 && H5Dread(d, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
                rc = r_fail(r, grp, name, "cannot read the data (truncated or corrupt file?)");
        }
    }
    if (sp >= 0)
        H5Sclose(sp);
    H5Dclose(d);
    return rc;
}

static int r_d1(const rctx *r, hid_t loc, const char *grp, const char *name, hsize_t n,
                double *x)
{
    return r_ds(r, loc, grp, name, H5T_NATIVE_DOUBLE, 1, &n, x);
}

static int r_d2(const rctx *r, hid_t loc, const char *grp, const char *name, hsize_t n,
                hsize_t m, double *x)
{
    hsize_t dims[2] = {n, m};
    return r_ds(r, loc, grp, name, H5T_NATIVE_DOUBLE, 2, dims, x);
}

static int r_i1(const rctx *r, hid_t loc, const char *grp, const char *name, hsize_t n, int *x)
{
    return r_ds(r, loc, grp, name, H5T_NATIVE_INT, 1, &n, x);
}

static int r_attr(const rctx *r, hid_t loc, const char *grp, const char *name, hid_t mtype,
                  void *v)
{
    if (H5Aexists(loc, name) <= 0)
        return r_fail(r, grp, name, "attribute missing");
    hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
    if (a < 0)
        return r_fail(r, grp, name, "cannot open the attribute (corrupt file?)");
    hid_t sp = H5Aget_space(a);
    int rc = MS_OK;
    if (sp < 0 || H5Sget_simple_extent_npoints(sp) != 1)
        rc = r_fail(r, grp, name, "attribute is not a scalar");
    else if (H5Aread(a, mtype, v) < 0)
        rc = r_fail(r, grp, name, "cannot read the attribute (wrong type or corrupt file?)");
    if (sp >= 0)
        H5Sclose(sp);
    H5Aclose(a);
    return rc;
}

static int r_ad(const rctx *r, hid_t loc, const char *grp, const char *name, double *v)
{
    return r_attr(r, loc, grp, name, H5T_NATIVE_DOUBLE, v);
}

static int r_al(const rctx *r, hid_t loc, const char *grp, const char *name, long *v)
{
    int64_t x = 0;
    MS_TRY(r_attr(r, loc, grp, name, H5T_NATIVE_INT64, &x));
    *v = (long)x;
    return MS_OK;
}

static int r_ai(const rctx *r, hid_t loc, const char *grp, const char *name, int *v)
{
    long x = 0;
    MS_TRY(r_al(r, loc, grp, name, &x));
    if (x < INT_MIN || x > INT_MAX) /* 2^32 + 2 must not load as 2 (found by fuzz_checkpoint) */
        return r_fail(r, grp, name, "does not fit an int");
    *v = (int)x;
    return MS_OK;
}

/* a string attribute or scalar string dataset into a malloc'ed buffer */
static int r_string(const rctx *r, hid_t loc, const char *grp, const char *name, int dataset,
                    char **out)
{
    *out = NULL;
    if (dataset ? H5Lexists(loc, name, H5P_DEFAULT) <= 0 : H5Aexists(loc, name) <= 0)
        return r_fail(r, grp, name, dataset ? "dataset missing" : "attribute missing");
    hid_t o = dataset ? H5Dopen2(loc, name, H5P_DEFAULT) : H5Aopen(loc, name, H5P_DEFAULT);
    if (o < 0)
        return r_fail(r, grp, name, "cannot open (corrupt file?)");
    hid_t t = dataset ? H5Dget_type(o) : H5Aget_type(o);
    int rc = MS_OK;
    size_t sz = t >= 0 ? H5Tget_size(t) : 0;
    /* one element only: the buffer below holds one string (a hostile file
     * with a string array would overflow it; found by fuzz_checkpoint) */
    hid_t sp = dataset ? H5Dget_space(o) : H5Aget_space(o);
    hssize_t npts = sp >= 0 ? H5Sget_simple_extent_npoints(sp) : -1;
    if (sp >= 0)
        H5Sclose(sp);
    if (t < 0 || H5Tget_class(t) != H5T_STRING || H5Tis_variable_str(t) != 0 || sz == 0 ||
        sz > ((size_t)1 << 24)) {
        rc = r_fail(r, grp, name, "not a fixed-length string");
    } else if (npts != 1) {
        rc = r_fail(r, grp, name, "not a single string (an array or an empty dataspace)");
    } else {
        char *s = calloc(sz + 1, 1);
        if (!s)
            rc = ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
        else if ((dataset ? H5Dread(o, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, s) : H5Aread(o, t, s)) <
                 0) {
            free(s);
            rc = r_fail(r, grp, name, "cannot read (truncated or corrupt file?)");
        } else {
            *out = s;
        }
    }
    if (t >= 0)
        H5Tclose(t);
    if (dataset)
        H5Dclose(o);
    else
        H5Aclose(o);
    return rc;
}

/* Open path as a checkpoint: HDF5, our program, our format version. */
static int open_checkpoint(const rctx *r, hid_t *fout)
{
    *fout = -1;
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
    struct stat st;
    if (stat(r->path, &st) != 0)
        return ms_err_set(r->err, MS_ERR_IO, "%s: cannot open: %s", r->path, strerror(errno));
    htri_t is = H5Fis_hdf5(r->path);
    if (is <= 0)
        return ms_err_set(r->err, MS_ERR_PARSE, "%s: not an HDF5 file (or truncated)", r->path);
    hid_t f = H5Fopen(r->path, H5F_ACC_RDONLY, H5P_DEFAULT);
    if (f < 0)
        return ms_err_set(r->err, MS_ERR_PARSE, "%s: cannot open as HDF5 (truncated or corrupt)",
                          r->path);
    char *prog = NULL;
    int fmt = 0, rc = r_string(r, f, "/", "program", 0, &prog);
    if (rc >= 0 && strcmp(prog, "morphosurf") != 0)
        rc = r_fail(r, "/", "program", "not a morphosurf checkpoint");
    free(prog);
    if (rc >= 0)
        rc = r_attr(r, f, "/", "format_version", H5T_NATIVE_INT, &fmt);
    if (rc >= 0 && fmt != MS_CHECKPOINT_FORMAT)
        rc = ms_err_set(r->err, MS_ERR_PARSE,
                        "%s: /format_version: format %d, this program reads format %d", r->path,
                        fmt, MS_CHECKPOINT_FORMAT);
    if (rc < 0) {
        H5Fclose(f);
        return rc;
    }
    *fout = f;
    return MS_OK;
}

/* The kind of the checkpoint (root attribute `kind`; absent: a checkpoint
 * of a run with cells written before surface runs had checkpoints) into
 * kind[n]. */
static int read_kind(const rctx *r, hid_t f, char *kind, size_t n)
{
    if (H5Aexists(f, "kind") <= 0) {
        snprintf(kind, n, "%s", MS_CHECKPOINT_KIND_CELLS);
        return MS_OK;
    }
    char *k = NULL;
    MS_TRY(r_string(r, f, "/", "kind", 0, &k));
    snprintf(kind, n, "%s", k);
    free(k);
    if (strcmp(kind, MS_CHECKPOINT_KIND_CELLS) != 0 && strcmp(kind, MS_CHECKPOINT_KIND_SURFACE) != 0)
        return r_fail(r, "/", "kind", "neither \"cells\" nor \"surface\"");
    return MS_OK;
}

/* Refuse a checkpoint of the other kind, saying which it is. */
static int check_kind(const rctx *r, hid_t f, const char *want)
{
    char kind[32];
    MS_TRY(read_kind(r, f, kind, sizeof kind));
    if (strcmp(kind, want) != 0)
        return ms_err_set(r->err, MS_ERR_PARSE, "%s: a checkpoint of %s, not of %s", r->path,
                          strcmp(kind, MS_CHECKPOINT_KIND_SURFACE) == 0
                              ? "a surface-only run ([cells] n = 0)"
                              : "a run with cells",
                          strcmp(want, MS_CHECKPOINT_KIND_SURFACE) == 0
                              ? "a surface-only run"
                              : "a run with cells");
    return MS_OK;
}

int ms_checkpoint_read_kind(const char *path, char *kind, size_t n, ms_err *err)
{
    rctx r = {path, err};
    hid_t f;
    MS_TRY(open_checkpoint(&r, &f));
    int rc = read_kind(&r, f, kind, n);
    H5Fclose(f);
    return rc;
}

int ms_checkpoint_read_config(const char *path, ms_config *c, char *version, size_t nversion,
                              ms_err *err)
{
    rctx r = {path, err};
    hid_t f;
    MS_TRY(open_checkpoint(&r, &f));
    char *ini = NULL, *ver = NULL;
    int rc = r_string(&r, f, "/", "program_version", 0, &ver);
    if (rc >= 0)
        rc = r_string(&r, f, "/", "config_ini", 1, &ini);
    H5Fclose(f);
    if (rc >= 0 && version)
        snprintf(version, nversion, "%s", ver);
    if (rc >= 0) {
        /* ms_config_load reads files: go through a private temporary file */
        char tmp[] = "/tmp/morphosurf-restart-XXXXXX";
        int fd = mkstemp(tmp);
        size_t len = strlen(ini);
        if (fd < 0 || write(fd, ini, len) != (ssize_t)len) {
            rc = ms_err_set(err, MS_ERR_IO, "%s: cannot write a temporary file for /config_ini",
                            path);
        } else {
            ms_err e;
            ms_config_defaults(c);
            if (ms_config_load(c, tmp, &e) < 0)
                rc = ms_err_set(err, MS_ERR_PARSE, "%s: /config_ini: %s", path, e.msg);
        }
        if (fd >= 0) {
            close(fd);
            unlink(tmp);
        }
    }
    free(ini);
    free(ver);
    return rc;
}

/* /surface into h, built from the checkpoint's configuration (its
 * triangles must be the stored ones) */
static int load_surface(const rctx *r, hid_t f, ms_helfrich *h)
{
    const hsize_t nv = (hsize_t)h->mesh.nv, nf = (hsize_t)h->mesh.nf;
    hid_t g = H5Gopen2(f, "surface", H5P_DEFAULT);
    if (g < 0)
        return r_fail(r, "/", "surface", "group missing");
    int rc = MS_OK;
    int *tri = malloc((size_t)nf * 3 * sizeof(int));
    double *x = malloc((size_t)nv * 3 * sizeof(double));
    if (!tri || !x) {
        rc = ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
        goto done;
    }
    hsize_t td[2] = {nf, 3};
    if ((rc = r_ds(r, g, "/surface", "triangles", H5T_NATIVE_INT, 2, td, tri)) < 0)
        goto done;
    if (memcmp(tri, h->mesh.f, (size_t)nf * 3 * sizeof(int)) != 0) {
        rc = r_fail(r, "/surface", "triangles", "differ from the mesh of the configuration");
        goto done;
    }
    if ((rc = r_d2(r, g, "/surface", "x", nv, 3, x)) < 0)
        goto done;
    hsize_t gd[3] = {3, nv, 4};
    double *work = h->work + 4 * nv;
    long ec = 0;
    if ((rc = r_d1(r, g, "/surface", "kappa", nv, h->kappa)) < 0 ||
        (rc = r_d1(r, g, "/surface", "H", nv, h->H)) < 0 ||
        (rc = r_d1(r, g, "/surface", "vn", nv, h->vn)) < 0 ||
        (rc = r_ds(r, g, "/surface", "gmres_guess", H5T_NATIVE_DOUBLE, 3, gd, work)) < 0 ||
        (rc = r_ad(r, g, "/surface", "t", &h->t)) < 0 ||
        (rc = r_al(r, g, "/surface", "step", &h->step)) < 0 ||
        (rc = r_ad(r, g, "/surface", "lambda_A", &h->lambda_A)) < 0 ||
        (rc = r_ad(r, g, "/surface", "lambda_V", &h->lambda_V)) < 0 ||
        (rc = r_ad(r, g, "/surface", "energy", &h->energy)) < 0 ||
        (rc = r_ad(r, g, "/surface", "area_target", &h->opts.area_target)) < 0 ||
        (rc = r_ad(r, g, "/surface", "volume_start", &h->opts.volume_start)) < 0 ||
        (rc = r_ad(r, g, "/surface", "volume_end", &h->opts.volume_end)) < 0 ||
        (rc = r_ad(r, g, "/surface", "ramp_start", &h->opts.ramp_start)) < 0 ||
        (rc = r_ad(r, g, "/surface", "ramp_time", &h->opts.ramp_time)) < 0 ||
        (rc = r_al(r, g, "/surface", "exact_constraints", &ec)) < 0 ||
        (rc = r_ai(r, g, "/surface", "newton_iters", &h->newton_iters)) < 0 ||
        (rc = r_ai(r, g, "/surface", "gmres_iters", &h->gmres_iters)) < 0 ||
        (rc = r_al(r, g, "/surface", "n_factor", &h->n_factor)) < 0)
        goto done;
    h->n_prefactor = 0; /* optional: older checkpoints of format 1 do not have it */
    if (H5Aexists(g, "n_prefactor") > 0 &&
        (rc = r_al(r, g, "/surface", "n_prefactor", &h->n_prefactor)) < 0)
        goto done;
    h->opts.exact_constraints = (int)ec;
    memcpy(h->mesh.x, x, (size_t)nv * 3 * sizeof(double));
    ms_err e;
    if (ms_geom_refresh(&h->geom, &h->mesh, &e) < 0)
        rc = r_fail(r, "/surface", "x", e.msg);
done:
    free(tri);
    free(x);
    H5Gclose(g);
    return rc;
}

/* 1 where this rank's share of /fine/x (ms_par_share: rows v0 .. v1 - 1)
 * holds the interpolation of the loaded surface, bitwise (every checkpoint
 * this code writes: the fine positions always are), read in slices of 64 k
 * vertices; 0 where it differs or cannot be read as slices (the whole read
 * then says why).  The ranks agree on it (load_fine), so each reads 1/P
 * of /fine/x -- of a distributed checkpoint, the part its rank wrote,
 * where the number of ranks is the same. */
static int fine_is_interpolated(hid_t g, const ms_model *m, int v0, int v1)
{
    const ms_finemesh *fm = &m->fm;
    const int nv = fm->mesh.nv, chunk = 65536;
    hid_t d = H5Dopen2(g, "x", H5P_DEFAULT);
    if (d < 0)
        return 0;
    hid_t fs = H5Dget_space(d);
    hsize_t dims[2] = {0, 0};
    int same = fs >= 0 && H5Sget_simple_extent_ndims(fs) == 2 &&
               H5Sget_simple_extent_dims(fs, dims, NULL) >= 0 && dims[0] == (hsize_t)nv &&
               dims[1] == 3;
    double *got = same ? malloc((size_t)chunk * 3 * sizeof(double)) : NULL;
    double *want = same ? malloc((size_t)chunk * 3 * sizeof(double)) : NULL;
    same = same && got && want;
    for (int v = v0; same && v < v1; v += chunk) {
        const int n = v1 - v < chunk ? v1 - v : chunk;
        hsize_t off[2] = {(hsize_t)v, 0}, cnt[2] = {(hsize_t)n, 3};
        hid_t ms = H5Screate_simple(2, cnt, NULL);
        same = ms >= 0 && H5Sselect_hyperslab(fs, H5S_SELECT_SET, off, NULL, cnt, NULL) >= 0 &&
               H5Dread(d, H5T_NATIVE_DOUBLE, ms, fs, H5P_DEFAULT, got) >= 0;
        if (ms >= 0)
            H5Sclose(ms);
        if (same) {
            ms_finemesh_interpolate_range(fm, m->surf.mesh.x, v, v + n, want);
            same = !memcmp(got, want, (size_t)n * 3 * sizeof(double));
        }
    }
    free(got);
    free(want);
    if (fs >= 0)
        H5Sclose(fs);
    H5Dclose(d);
    return same;
}

/* the path of a part named file in a checkpoint's mapping: relative names
 * are those of the checkpoint's folder */
static void part_path(const rctx *r, const char *file, char *out, size_t n)
{
    const char *slash = strrchr(r->path, '/');
    if (file[0] == '/' || !slash)
        snprintf(out, n, "%s", file);
    else
        snprintf(out, n, "%.*s/%s", (int)(slash - r->path), r->path, file);
}

/* the rank number in a part's name (".rankR.h5"), or NULL */
static const char *part_name_rank(const char *file)
{
    const char *k = NULL;
    for (const char *q = strstr(file, ".rank"); q; q = strstr(q + 1, ".rank"))
        k = q + 5;
    return k;
}

/* A distributed run's /cells/vid ... /cells/mold and /fine/x are virtual
 * datasets over its ranks' parts (write_parts), and HDF5 reads the fill
 * value where a part is missing: every part that the datasets names[0 ..
 * count) of group grp (g) map to must open and hold as many values as are
 * mapped to it (its whole dataset is).  Relative names are those of the
 * checkpoint's folder.  Each part file is opened once, for all the
 * datasets. */
static int check_parts(const rctx *r, hid_t g, const char *grp, const char *const *names,
                       int count)
{
    int rc = MS_OK;
    hid_t d[9], p[9];
    size_t nmap[9] = {0};
    if (count > 9)
        return ms_err_set(r->err, MS_ERR_INTERNAL, "check_parts: %d datasets", count);
    for (int a = 0; a < count; ++a) { /* the mappings of every dataset */
        d[a] = H5Lexists(g, names[a], H5P_DEFAULT) > 0 ? H5Dopen2(g, names[a], H5P_DEFAULT) : -1;
        p[a] = d[a] >= 0 ? H5Dget_create_plist(d[a]) : -1;
        if (p[a] < 0 || H5Pget_layout(p[a]) != H5D_VIRTUAL || H5Pget_virtual_count(p[a], &nmap[a]) < 0)
            nmap[a] = 0; /* not virtual, or missing: reported by the readers */
    }
    /* every part once: mapping q of each dataset is rank q's part
     * (write_parts), which holds all of them */
    size_t most = 0;
    for (int a = 0; a < count; ++a)
        most = nmap[a] > most ? nmap[a] : most;
    for (size_t q = 0; q < most && rc >= 0; ++q) {
        char file[4096] = "", path[8200];
        int a0 = 0;
        while (nmap[a0] <= q)
            ++a0;
        const int named = H5Pget_virtual_filename(p[a0], q, file, sizeof file) > 0;
        part_path(r, file, path, sizeof path);
        hid_t pf = named ? H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT) : -1;
        /* a part is the one of its name's rank (its attribute "rank") */
        const char *rk = part_name_rank(file);
        long own = -1;
        hid_t at = pf >= 0 && H5Aexists(pf, "rank") > 0 ? H5Aopen(pf, "rank", H5P_DEFAULT) : -1;
        if (at < 0 || H5Aread(at, H5T_NATIVE_LONG, &own) < 0)
            own = -1;
        if (at >= 0)
            H5Aclose(at);
        const char *name = names[a0];
        if (pf < 0)
            rc = r_fail(r, grp, name, "a part of this distributed run's checkpoint is missing or "
                                      "unreadable");
        else if (!rk || own != strtol(rk, NULL, 10))
            rc = r_fail(r, grp, name, "a part of this distributed run's checkpoint belongs to "
                                      "another rank");
        for (int a = a0; a < count && rc >= 0; ++a) {
            if (nmap[a] <= q)
                continue;
            char fa[4096] = "", dset[64] = "";
            hid_t vs = H5Pget_virtual_vspace(p[a], q);
            const int same = H5Pget_virtual_filename(p[a], q, fa, sizeof fa) > 0 &&
                             !strcmp(fa, file) &&
                             H5Pget_virtual_dsetname(p[a], q, dset, sizeof dset) > 0;
            hid_t sd = same ? H5Dopen2(pf, dset, H5P_DEFAULT) : -1;
            hid_t sp = sd >= 0 ? H5Dget_space(sd) : -1;
            /* write_parts maps a part's whole dataset: as many values as selected here */
            const hssize_t want = vs >= 0 ? H5Sget_select_npoints(vs) : -1,
                           have = sp >= 0 ? H5Sget_simple_extent_npoints(sp) : -2;
            if (!same)
                rc = r_fail(r, grp, names[a], "its parts are not those of the other datasets");
            else if (want < 0 || have != want)
                rc = r_fail(r, grp, names[a], "a part of this distributed run's checkpoint "
                                              "holds fewer values than it should");
            if (sp >= 0)
                H5Sclose(sp);
            if (sd >= 0)
                H5Dclose(sd);
            if (vs >= 0)
                H5Sclose(vs);
        }
        if (rc < 0) /* which one */
            snprintf(r->err->msg + strlen(r->err->msg), sizeof r->err->msg - strlen(r->err->msg),
                     " (%s)", path);
        if (pf >= 0)
            H5Fclose(pf);
    }
    for (int a = 0; a < count; ++a) {
        if (p[a] >= 0)
            H5Pclose(p[a]);
        if (d[a] >= 0)
            H5Dclose(d[a]);
    }
    return rc;
}

/* /fine: the positions and the geometry.  A rank that follows the surface
 * lazily (a distributed run's ranks but each node's first, model.c) only
 * checks that the positions are those of the surface, slice by slice, and
 * keeps the per-vertex state for its cells to bring up to date
 * (ms_finemesh_move), so it holds none of the whole fine mesh;
 * a distributed run's parts are checked first (check_parts) */
static int load_fine(const rctx *r, hid_t f, ms_model *m)
{
    hid_t g = H5Gopen2(f, "fine", H5P_DEFAULT);
    if (g < 0)
        return r_fail(r, "/", "fine", "group missing");
    int levels = -1;
    int rc = r_ai(r, g, "/fine", "levels", &levels);
    if (rc >= 0 && levels != m->fm.levels)
        rc = r_fail(r, "/fine", "levels", "differs from the configuration's fine mesh");
    static const char *const x_name[1] = {"x"};
    if (rc >= 0 && ms_par_root()) /* the others take rank 0's verdict */
        rc = check_parts(r, g, "/fine", x_name, 1);
    rc = ms_par_agree(rc, r->err);
    ms_err e;
    /* where every rank of a distributed run found its share of /fine/x
     * interpolated, none reads it: a lazy fine mesh (all ranks but each
     * node's first) keeps only the surface, a whole one (each node's first)
     * computes the positions from it, the same bits */
    long interpolated = 0;
    const int dist = ms_par_size() > 1 || !m->fm.all_current;
    if (rc >= 0 && dist)
        interpolated = fine_is_interpolated(g, m, (int)ms_par_share(m->fm.mesh.nv, ms_par_rank()),
                                            (int)ms_par_share(m->fm.mesh.nv, ms_par_rank() + 1));
    if (rc >= 0 && dist)
        ms_par_allreduce(&interpolated, 1, MS_PAR_MIN);
    if (rc >= 0 && interpolated) {
        if ((m->fm.all_current ? ms_finemesh_update(&m->fm, &m->surf.mesh, &e)
                               : ms_finemesh_move(&m->fm, &m->surf.mesh, &e)) < 0)
            rc = r_fail(r, "/fine", "x", e.msg);
        H5Gclose(g);
        return rc;
    }
    /* a node's shared fine state (finemesh.h, ms_finemesh_share_state):
     * its first rank reads the positions, and the geometry is computed in
     * shares by all of them */
    const int shared = m->fm.state != NULL;
    if (rc >= 0 && (!shared || ms_par_node_rank() == 0))
        rc = r_d2(r, g, "/fine", "x", (hsize_t)m->fm.mesh.nv, 3, m->fm.mesh.x);
    if (shared)
        rc = ms_par_agree(rc, r->err);
    if (rc >= 0 && ms_finemesh_geometry(&m->fm, &e) < 0)
        rc = r_fail(r, "/fine", "x", e.msg);
    H5Gclose(g);
    return rc;
}


/* The /cells group into a: everything, or (whole = 0, distributed runs)
 * the offsets and per-cell values only, the per-vertex datasets checked
 * for their shape (read cell by cell later, load_cells_dist). */
static int read_cells(const rctx *r, hid_t g, int n, int nvf, int whole, cells_in *a, double *ct,
                      long *cstep)
{
    const char *G = "/cells";
    hsize_t np = (hsize_t)n + 1, nn = (hsize_t)n;
    a->ptr = malloc(np * sizeof(int64_t));
    if (!a->ptr)
        return ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
    MS_TRY(r_ds(r, g, G, "support_ptr", H5T_NATIVE_INT64, 1, &np, a->ptr));
    if (a->ptr[0] != 0)
        return r_fail(r, G, "support_ptr", "does not start at 0");
    for (int i = 0; i < n; ++i)
        if (a->ptr[i + 1] <= a->ptr[i] || a->ptr[i + 1] - a->ptr[i] > nvf)
            return r_fail(r, G, "support_ptr", "support sizes out of range");
    const size_t tot = (size_t)a->ptr[n];
    const hsize_t nt = tot;
    if (whole || ms_par_root()) /* (the others agree on rank 0's verdict) */
        MS_TRY(check_parts(r, g, "/cells", vertex_names, 8));
    if (!whole)
        goto per_cell;
    a->vid = malloc(tot * sizeof(int));
    a->hop = malloc(tot * sizeof(int));
    a->phi = malloc(tot * sizeof(double));
    a->mu = malloc(tot * sizeof(double));
    a->phi_old = malloc(tot * sizeof(double));
    a->mu_old = malloc(tot * sizeof(double));
    a->mloc = malloc(tot * sizeof(double));
    a->mold = malloc(tot * sizeof(double));
    if (!a->vid || !a->hop || !a->phi || !a->mu || !a->phi_old || !a->mu_old || !a->mloc ||
        !a->mold)
        return ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
    MS_TRY(r_i1(r, g, G, "vid", nt, a->vid));
    MS_TRY(r_i1(r, g, G, "hop", nt, a->hop));
    MS_TRY(r_d1(r, g, G, "phi", nt, a->phi));
    MS_TRY(r_d1(r, g, G, "mu", nt, a->mu));
    MS_TRY(r_d1(r, g, G, "phi_old", nt, a->phi_old));
    /* mu_old: optional (checkpoints before it existed): then mu, so the
     * first line search after the restart goes along phi alone */
    if (H5Lexists(g, "mu_old", H5P_DEFAULT) > 0)
        MS_TRY(r_d1(r, g, G, "mu_old", nt, a->mu_old));
    else
        memcpy(a->mu_old, a->mu, tot * sizeof(double));
    MS_TRY(r_d1(r, g, G, "mloc", nt, a->mloc));
    MS_TRY(r_d1(r, g, G, "mold", nt, a->mold));
    for (size_t k = 0; k < tot; ++k)
        if (a->vid[k] < 0 || a->vid[k] >= nvf)
            return r_fail(r, G, "vid", "fine vertex id out of range");
per_cell:
    if (!per_cell_alloc(a, n))
        return ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
    hsize_t rd[2] = {nn, 4};
    MS_TRY(r_i1(r, g, G, "have_old", nn, a->have_old));
    MS_TRY(r_i1(r, g, G, "n_neigh", nn, a->n_neigh));
    MS_TRY(r_i1(r, g, G, "support_updates", nn, a->updates));
    MS_TRY(r_d2(r, g, G, "e", nn, 3, a->e));
    MS_TRY(r_d2(r, g, G, "centre", nn, 3, a->centre));
    MS_TRY(r_d2(r, g, G, "com", nn, 3, a->com));
    MS_TRY(r_d1(r, g, G, "mass", nn, a->mass));
    MS_TRY(r_d1(r, g, G, "mass0", nn, a->mass0));
    MS_TRY(r_ds(r, g, G, "n_factor", H5T_NATIVE_INT64, 1, &nn, a->n_factor));
    MS_TRY(r_ds(r, g, G, "n_solves", H5T_NATIVE_INT64, 1, &nn, a->n_solves));
    MS_TRY(r_ds(r, g, G, "rng", H5T_NATIVE_UINT64, 2, rd, a->rng));
    MS_TRY(r_ad(r, g, G, "t", ct));
    MS_TRY(r_al(r, g, G, "step", cstep));
    return MS_OK;
}

/* The loaded cells' time and step; their neighbour lists from phi, which
 * must reproduce the stored counts */
static int cells_loaded(const rctx *r, ms_model *m, const cells_in *a, int n, double ct,
                        long cstep)
{
    ms_err e;
    m->cells.t = ct;
    m->cells.step = cstep;
    if (ms_cells_neighbours(&m->cells, &e) < 0)
        return ms_err_set(r->err, e.code, "%s: /cells: %s", r->path, e.msg);
    for (int i = 0; i < n; ++i)
        if (m->cells.cell[i].n_neigh != a->n_neigh[i])
            return r_fail(r, "/cells", "n_neigh", "does not match the neighbours of phi");
    return MS_OK;
}

/* One rank: rebuild the cells on the stored supports: ms_cells_add with margin 0 and
 * phi = 0 exactly on the stored support builds that support (the core
 * {phi > -1 + 1e-3} without dilation) with its triangles and matrix
 * pattern; every stored field is then copied in. */
static int rebuild_cells(const rctx *r, ms_model *m, const cells_in *a, int n, double ct,
                         long cstep)
{
    ms_cell_params p = m->cells.p;
    const int nvf = m->fm.mesh.nv;
    ms_cells_free(&m->cells);
    ms_err e;
    if (ms_cells_init(&m->cells, &m->fm, &p, &e) < 0)
        return ms_err_set(r->err, e.code, "%s: /cells: %s", r->path, e.msg);
    double *phi_all = malloc((size_t)nvf * sizeof(double));
    if (!phi_all)
        return ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
    for (int v = 0; v < nvf; ++v)
        phi_all[v] = -1;
    int rc = MS_OK;
    m->cells.p.margin = 0;
    for (int i = 0; i < n && rc >= 0; ++i) {
        const int64_t o = a->ptr[i];
        const int len = (int)(a->ptr[i + 1] - o);
        for (int k = 0; k < len; ++k)
            phi_all[a->vid[o + k]] = 0;
        if (ms_cells_add_from(&m->cells, phi_all, a->vid + o, len, &e) < 0) {
            rc = ms_err_set(r->err, e.code, "%s: /cells/vid: cell %d: %s", r->path, i, e.msg);
            break;
        }
        for (int k = 0; k < len; ++k)
            phi_all[a->vid[o + k]] = -1;
        ms_cell *cl = &m->cells.cell[i];
        if (cl->n != len || memcmp(cl->vid, a->vid + o, (size_t)len * sizeof(int)) != 0) {
            rc = r_fail(r, "/cells", "vid", "a support is not an ascending list of distinct "
                                            "fine vertices");
            break;
        }
        memcpy(cl->hop, a->hop + o, (size_t)len * sizeof(int));
        memcpy(cl->phi, a->phi + o, (size_t)len * sizeof(double));
        memcpy(cl->mu, a->mu + o, (size_t)len * sizeof(double));
        memcpy(cl->phi_old, a->phi_old + o, (size_t)len * sizeof(double));
        memcpy(cl->mu_old, a->mu_old + o, (size_t)len * sizeof(double));
        memcpy(cl->mloc, a->mloc + o, (size_t)len * sizeof(double));
        memcpy(cl->mold, a->mold + o, (size_t)len * sizeof(double));
        cl->have_old = a->have_old[i];
        cl->n_neigh = a->n_neigh[i];
        cl->support_updates = a->updates[i];
        memcpy(cl->e, a->e + 3 * i, 3 * sizeof(double));
        memcpy(cl->centre, a->centre + 3 * i, 3 * sizeof(double));
        memcpy(cl->com, a->com + 3 * i, 3 * sizeof(double));
        cl->mass = a->mass[i];
        cl->mass0 = a->mass0[i];
        memcpy(cl->rng.s, a->rng + 4 * i, 4 * sizeof(uint64_t));
        cl->n_factor = (long)a->n_factor[i];
        cl->n_solves = (long)a->n_solves[i];
    }
    m->cells.p.margin = p.margin;
    free(phi_all);
    if (rc < 0)
        return rc;
    return cells_loaded(r, m, a, n, ct, cstep);
}

/*
 * Distributed runs: no rank reads every cell's fields.  Each rank reads the
 * per-cell values and, one cell at a time, the supports of its share of the
 * cells, for their balls (the halo's), which all ranks then share; it
 * appends every cell as a placeholder (ms_cells_add_absent), and
 * the distribution then reads only the fields of its own cells and their
 * halo, as hyperslabs of the /cells datasets (dist_load).
 */
/*
 * A distributed checkpoint's cells straight from the parts.  HDF5 opens
 * every source file of a virtual dataset that a read touches, once per
 * dataset, and keeps it open: 8 opens of a part for the 8 arrays, and a
 * rank that reads cells of every part (its share of the balls, below) opens
 * every part -- 8 P^2 opens over a restart on P ranks.  So a rank reads its
 * cells from the parts themselves, each part opened once and only where it
 * holds a cell the rank reads: the mappings of /cells/vid (in the main
 * file; reading them opens nothing) say which part holds each cell and
 * where, the k-th selected value of a mapping being the k-th of its part
 * (write_parts maps a part's whole dataset).  Where the mappings are not
 * the parts of whole cells, every dataset's the same, the cells are read
 * through the virtual datasets as before.
 */
typedef struct part_map {
    int nparts;
    char **path;         /* [nparts] the part files */
    char (*dset)[8][64]; /* [nparts][8] the arrays' source dataset names */
    int *part;           /* [n] the part of cell i */
    int64_t *off;        /* [n] where its support begins in the part */
    hid_t *pf, *pd;      /* [nparts], [nparts][8]: opened where needed, or -1 */
} part_map;

static void part_map_free(part_map *pm)
{
    for (int q = 0; q < pm->nparts; ++q) {
        for (int a = 0; pm->pd && a < 8; ++a)
            if (pm->pd[8 * q + a] >= 0)
                H5Dclose(pm->pd[8 * q + a]);
        if (pm->pf && pm->pf[q] >= 0)
            H5Fclose(pm->pf[q]);
        if (pm->path)
            free(pm->path[q]);
    }
    free(pm->path);
    free(pm->dset);
    free(pm->part);
    free(pm->off);
    free(pm->pf);
    free(pm->pd);
    memset(pm, 0, sizeof *pm);
}

static int block_cmp(const void *x, const void *y)
{
    const hsize_t a = ((const hsize_t *)x)[0], b = ((const hsize_t *)y)[0];
    return a < b ? -1 : a > b;
}

/* pm from the mappings of the datasets ds[0 .. 7] (ds[5] may be -1): 1, or
 * 0 where they are not the parts of whole cells (pm empty) */
static int part_map_build(const rctx *r, const hid_t *ds, const int64_t *ptr, int n, part_map *pm)
{
    memset(pm, 0, sizeof *pm);
    hid_t pl[8];
    size_t nmap = 0;
    int ok = 1;
    for (int a = 0; a < 8; ++a) {
        pl[a] = ds[a] >= 0 ? H5Dget_create_plist(ds[a]) : -1;
        size_t m = 0;
        if (ds[a] >= 0 && (pl[a] < 0 || H5Pget_layout(pl[a]) != H5D_VIRTUAL ||
                           H5Pget_virtual_count(pl[a], &m) < 0 || (a > 0 && m != nmap)))
            ok = 0;
        if (a == 0)
            nmap = m;
    }
    ok = ok && nmap > 0 && nmap < 1u << 30;
    pm->nparts = ok ? (int)nmap : 0;
    if (ok) {
        pm->path = calloc(nmap, sizeof *pm->path);
        pm->dset = calloc(nmap, sizeof *pm->dset);
        pm->pf = malloc(nmap * sizeof *pm->pf);
        pm->pd = malloc(nmap * 8 * sizeof *pm->pd);
        pm->part = malloc(((size_t)n + 1) * sizeof *pm->part);
        pm->off = malloc(((size_t)n + 1) * sizeof *pm->off);
        ok = pm->path && pm->dset && pm->pf && pm->pd && pm->part && pm->off;
    }
    for (size_t q = 0; ok && q < nmap; ++q)
        pm->pf[q] = -1;
    for (size_t q = 0; ok && q < 8 * nmap; ++q)
        pm->pd[q] = -1;
    for (int i = 0; ok && i < n; ++i)
        pm->part[i] = -1;
    for (size_t q = 0; ok && q < nmap; ++q) {
        char file[4096] = "", fa[4096];
        ok = H5Pget_virtual_filename(pl[0], q, file, sizeof file) > 0 &&
             (pm->path[q] = malloc(strlen(r->path) + strlen(file) + 2)) != NULL;
        for (int a = 0; ok && a < 8; ++a) /* the same part in every dataset */
            ok = ds[a] < 0 ||
                 (H5Pget_virtual_filename(pl[a], q, fa, sizeof fa) > 0 && !strcmp(fa, file) &&
                  H5Pget_virtual_dsetname(pl[a], q, pm->dset[q][a], sizeof pm->dset[q][a]) > 0);
        if (ok)
            part_path(r, file, pm->path[q], strlen(r->path) + strlen(file) + 2);
        /* its blocks, ascending: each the supports of consecutive whole cells */
        hid_t vs = ok ? H5Pget_virtual_vspace(pl[0], q) : -1;
        const hssize_t nb = vs >= 0 && H5Sget_select_type(vs) == H5S_SEL_HYPERSLABS
                                ? H5Sget_select_hyper_nblocks(vs)
                                : -1;
        hsize_t *b = nb > 0 ? malloc((size_t)nb * 2 * sizeof(hsize_t)) : NULL;
        ok = b && H5Sget_select_hyper_blocklist(vs, 0, (hsize_t)nb, b) >= 0;
        if (ok)
            qsort(b, (size_t)nb, 2 * sizeof(hsize_t), block_cmp);
        int64_t at = 0;
        for (hssize_t k = 0; ok && k < nb; ++k) {
            int lo = 0, hi = n; /* the cell whose support begins at the block */
            while (lo < hi) {
                const int mid = lo + (hi - lo) / 2;
                if ((hsize_t)ptr[mid] < b[2 * k])
                    lo = mid + 1;
                else
                    hi = mid;
            }
            ok = lo < n && (hsize_t)ptr[lo] == b[2 * k];
            for (int i = lo; ok && i < n && (hsize_t)ptr[i] <= b[2 * k + 1]; ++i) {
                ok = pm->part[i] < 0 && (hsize_t)ptr[i + 1] <= b[2 * k + 1] + 1;
                pm->part[i] = (int)q;
                pm->off[i] = at;
                at += ptr[i + 1] - ptr[i];
            }
        }
        free(b);
        if (vs >= 0)
            H5Sclose(vs);
    }
    for (int i = 0; ok && i < n; ++i)
        ok = pm->part[i] >= 0; /* every cell in a part */
    for (int a = 0; a < 8; ++a)
        if (pl[a] >= 0)
            H5Pclose(pl[a]);
    if (!ok)
        part_map_free(pm);
    return ok;
}

typedef struct dist_in {
    const rctx *r;
    const cells_in *a;
    hid_t ds[8]; /* vid, hop, phi, mu, phi_old, mu_old (or -1: mu), mloc, mold */
    int *ibuf;
    long nmax;
    part_map pm; /* the parts (nparts 0: read through ds) */
} dist_in;

/* array a of cell i (n values) into buf, from its part or through ds */
static int read_slice(dist_in *d, int a, hid_t mtype, int i, hsize_t cnt, void *buf)
{
    part_map *pm = &d->pm;
    hid_t src = d->ds[a];
    hsize_t off = (hsize_t)d->a->ptr[i];
    if (pm->nparts > 0) {
        const int q = pm->part[i];
        if (pm->pf[q] < 0)
            pm->pf[q] = H5Fopen(pm->path[q], H5F_ACC_RDONLY, H5P_DEFAULT);
        if (pm->pf[q] >= 0 && pm->pd[8 * q + a] < 0)
            pm->pd[8 * q + a] = H5Dopen2(pm->pf[q], pm->dset[q][a], H5P_DEFAULT);
        src = pm->pd[8 * q + a];
        off = (hsize_t)pm->off[i];
    }
    hid_t fs = src >= 0 ? H5Dget_space(src) : -1, ms = H5Screate_simple(1, &cnt, NULL);
    int ok = fs >= 0 && ms >= 0 &&
             H5Sselect_hyperslab(fs, H5S_SELECT_SET, &off, NULL, &cnt, NULL) >= 0 &&
             H5Dread(src, mtype, ms, fs, H5P_DEFAULT, buf) >= 0;
    if (ms >= 0)
        H5Sclose(ms);
    if (fs >= 0)
        H5Sclose(fs);
    return ok ? MS_OK
              : r_fail(d->r, "/cells", vertex_names[a],
                       "cannot read the data (truncated or corrupt file?)");
}

/* ms_cells_distribute_loading's loader: cell i as a pack */
static int dist_load(void *ctx, int i, double **pack, ms_err *err)
{
    dist_in *d = ctx;
    ms_cell_packed v;
    packed_values(d->a, i, &v);
    const hsize_t n = (hsize_t)v.n;
    double *f = malloc((size_t)(n ? n : 1) * 8 * sizeof(double));
    int rc = f ? MS_OK : ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", d->r->path);
    for (int a = 0; a < 8 && rc >= 0; ++a) {
        double *dst = f + (size_t)a * n;
        v.vertex[a] = dst;
        if (a < 2) { /* vid, hop: integers */
            rc = read_slice(d, a, H5T_NATIVE_INT, i, n, d->ibuf);
            for (hsize_t k = 0; rc >= 0 && k < n; ++k)
                dst[k] = d->ibuf[k];
        } else if (d->ds[a] < 0) { /* mu_old absent (older checkpoints): mu */
            memcpy(dst, f + 3 * n, (size_t)n * sizeof(double));
        } else {
            rc = read_slice(d, a, H5T_NATIVE_DOUBLE, i, n, dst);
        }
    }
    if (rc >= 0 && !(*pack = ms_cells_pack_make(&v)))
        rc = ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", d->r->path);
    free(f);
    return rc;
}

static int load_cells_dist(const rctx *r, hid_t g, ms_model *m, const cells_in *a, int n,
                           double ct, long cstep)
{
    ms_cell_params p = m->cells.p;
    const int nvf = m->fm.mesh.nv;
    const hsize_t S = (hsize_t)a->ptr[n];
    dist_in d = {r, a, {-1, -1, -1, -1, -1, -1, -1, -1}, NULL, 1, {0}};
    int rc = MS_OK;
    for (int i = 0; i < n; ++i)
        d.nmax = a->ptr[i + 1] - a->ptr[i] > d.nmax ? a->ptr[i + 1] - a->ptr[i] : d.nmax;
    for (int k = 0; k < 8 && rc >= 0; ++k) { /* each [S], mu_old optional */
        const char *name = vertex_names[k];
        if (H5Lexists(g, name, H5P_DEFAULT) <= 0) {
            if (k != 5)
                rc = r_fail(r, "/cells", name, "dataset missing");
            continue;
        }
        hsize_t got[2] = {0, 0};
        d.ds[k] = H5Dopen2(g, name, H5P_DEFAULT);
        hid_t sp = d.ds[k] >= 0 ? H5Dget_space(d.ds[k]) : -1;
        if (sp < 0 || H5Sget_simple_extent_ndims(sp) != 1 ||
            H5Sget_simple_extent_dims(sp, got, NULL) < 0 || got[0] != S)
            rc = r_fail(r, "/cells", name, "does not have the shape [support_ptr[n]]");
        if (sp >= 0)
            H5Sclose(sp);
    }
    ms_err e;
    ms_cells_free(&m->cells);
    if (rc >= 0 && ms_cells_init(&m->cells, &m->fm, &p, &e) < 0)
        rc = ms_err_set(r->err, e.code, "%s: /cells: %s", r->path, e.msg);
    if (rc >= 0 && !(d.ibuf = malloc((size_t)d.nmax * sizeof(int))))
        rc = ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
    if (rc >= 0)
        part_map_build(r, d.ds, a->ptr, n, &d.pm); /* the same on every rank */
    /* the supports' balls: each rank reads and checks the supports of its
     * share of the cells (consecutive ones in the order of the parts, then
     * of the cells, split by support size), and all share the balls (4
     * doubles a cell) */
    const int P = ms_par_size(), me = ms_par_rank();
    int *from = malloc(((size_t)P + 1) * sizeof(int)), *cnt = malloc((size_t)P * sizeof(int)),
        *dsp = malloc((size_t)P * sizeof(int)), *order = malloc(((size_t)n + 1) * sizeof(int));
    double *balls = malloc(((size_t)n + 1) * 4 * sizeof(double)),
           *got = malloc(((size_t)n + 1) * 4 * sizeof(double));
    if (rc >= 0 && !(from && cnt && dsp && order && balls && got))
        rc = ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
    if (rc >= 0) {
        int placed = 0; /* the cells by part (stable: ascending within one) */
        for (int q = 0; q < (d.pm.nparts ? d.pm.nparts : 1); ++q)
            for (int i = 0; i < n; ++i)
                if (!d.pm.nparts || d.pm.part[i] == q)
                    order[placed++] = i;
        int64_t sum = 0;
        for (int q = 0, j = 0; q <= P; ++q) { /* share q: order[from[q] .. from[q + 1] - 1] */
            while (q < P && j < n && sum * P < (int64_t)S * q)
                sum += a->ptr[order[j] + 1] - a->ptr[order[j]], ++j;
            from[q] = q < P ? j : n;
        }
        for (int j = from[me]; j < from[me + 1] && rc >= 0; ++j) {
            const int i = order[j], len = (int)(a->ptr[i + 1] - a->ptr[i]);
            rc = read_slice(&d, 0, H5T_NATIVE_INT, i, (hsize_t)len, d.ibuf);
            for (int k = 0; rc >= 0 && k < len; ++k)
                if (d.ibuf[k] < 0 || d.ibuf[k] >= nvf || (k > 0 && d.ibuf[k] <= d.ibuf[k - 1]))
                    rc = r_fail(r, "/cells", "vid", "a support is not an ascending list of "
                                                    "distinct fine vertices");
            if (rc >= 0)
                ms_cells_support_ball(&m->cells, d.ibuf, len, got + 4 * (size_t)j);
        }
    }
    rc = ms_par_agree(rc, r->err);
    if (rc >= 0) {
        for (int q = 0; q < P; ++q) {
            cnt[q] = 4 * (from[q + 1] - from[q]);
            dsp[q] = 4 * from[q];
        }
        ms_par_allgatherv(got + dsp[me], cnt[me], got, cnt, dsp);
        for (int j = 0; j < n; ++j)
            memcpy(balls + 4 * (size_t)order[j], got + 4 * (size_t)j, 4 * sizeof(double));
    }
    for (int i = 0; i < n && rc >= 0; ++i) { /* the placeholders */
        ms_cell_packed v;
        packed_values(a, i, &v);
        if (ms_cells_add_absent(&m->cells, &v, balls + 4 * (size_t)i, &e) < 0)
            rc = ms_err_set(r->err, e.code, "%s: %s", r->path, e.msg);
    }
    free(from);
    free(cnt);
    free(dsp);
    free(order);
    free(balls);
    free(got);
    rc = ms_par_agree(rc, r->err); /* all ranks go on, or none */
    if (rc >= 0 && ms_cells_distribute_loading(&m->cells, dist_load, &d, &e) < 0)
        rc = ms_err_set(r->err, e.code, "%s: /cells: %s", r->path, e.msg);
    part_map_free(&d.pm);
    for (int k = 0; k < 8; ++k)
        if (d.ds[k] >= 0)
            H5Dclose(d.ds[k]);
    free(d.ibuf);
    if (rc < 0)
        return rc;
    return cells_loaded(r, m, a, n, ct, cstep);
}

static int load_cells(const rctx *r, hid_t f, ms_model *m)
{
    hid_t g = H5Gopen2(f, "cells", H5P_DEFAULT);
    if (g < 0)
        return r_fail(r, "/", "cells", "group missing");
    int n = -1;
    int rc = r_ai(r, g, "/cells", "n", &n);
    if (rc >= 0 && n != m->cfg.cells.n)
        rc = r_fail(r, "/cells", "n", "differs from [cells] n of the configuration");
    cells_in a = {0};
    double ct = 0;
    long cstep = 0;
    const int dist = ms_par_size() > 1;
    if (rc >= 0)
        rc = read_cells(r, g, n, m->fm.mesh.nv, !dist, &a, &ct, &cstep);
    if (dist) /* every rank goes on, or none (the distribution is collective) */
        rc = ms_par_agree(rc, r->err);
    if (rc >= 0 && dist)
        rc = load_cells_dist(r, g, m, &a, n, ct, cstep);
    H5Gclose(g);
    if (rc >= 0 && !dist)
        rc = rebuild_cells(r, m, &a, n, ct, cstep);
    cells_in_free(&a);
    return rc;
}

static int load_model(const rctx *r, hid_t f, ms_model *m)
{
    hid_t g = H5Gopen2(f, "model", H5P_DEFAULT);
    if (g < 0)
        return r_fail(r, "/", "model", "group missing");
    int rc = r_d2(r, g, "/model", "prev_com", (hsize_t)m->cells.n, 3, m->prev_com);
    if (rc >= 0)
        rc = r_ad(r, g, "/model", "prev_t", &m->prev_t);
    if (rc >= 0)
        rc = r_ad(r, g, "/model", "t", &m->t);
    if (rc >= 0)
        rc = r_al(r, g, "/model", "step", &m->step);
    m->n_split = 0; /* optional: checkpoints before version 0.2 do not have it */
    if (rc >= 0 && H5Aexists(g, "n_split") > 0)
        rc = r_al(r, g, "/model", "n_split", &m->n_split);
    H5Gclose(g);
    MS_TRY(rc);
    if ((g = H5Gopen2(f, "run", H5P_DEFAULT)) < 0)
        return r_fail(r, "/", "run", "group missing");
    rc = r_ai(r, g, "/run", "frames", &m->frames);
    if (rc >= 0 && (m->frames < 0 || m->frames > 100000000))
        rc = r_fail(r, "/run", "frames", "out of range");
    if (rc >= 0) {
        free(m->frame_t);
        m->frame_cap = m->frames > 16 ? m->frames : 16;
        if (!(m->frame_t = malloc((size_t)m->frame_cap * sizeof(double))))
            rc = ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
    }
    if (rc >= 0)
        rc = r_d1(r, g, "/run", "frame_times", (hsize_t)m->frames, m->frame_t);
    if (rc >= 0)
        rc = r_ad(r, g, "/run", "next_frame", &m->next_frame);
    if (rc >= 0)
        rc = r_ad(r, g, "/run", "next_row", &m->next_row);
    if (rc >= 0)
        rc = r_ad(r, g, "/run", "next_checkpoint", &m->next_ckpt);
    if (rc >= 0)
        rc = r_ad(r, g, "/run", "last_frame_t", &m->last_frame_t);
    if (rc >= 0)
        rc = r_al(r, g, "/run", "series_bytes", &m->series_bytes);
    if (rc >= 0)
        rc = r_al(r, g, "/run", "cells_bytes", &m->cells_bytes);
    H5Gclose(g);
    return rc;
}

int ms_checkpoint_load(ms_model *m, const char *path, ms_err *err)
{
    rctx r = {path, err};
    hid_t f;
    MS_TRY(open_checkpoint(&r, &f));
    int rc = check_kind(&r, f, MS_CHECKPOINT_KIND_CELLS);
    if (rc >= 0)
        rc = load_surface(&r, f, &m->surf);
    if (rc >= 0)
        rc = load_fine(&r, f, m);
    if (rc >= 0)
        rc = load_cells(&r, f, m);
    if (rc >= 0)
        rc = load_model(&r, f, m);
    H5Fclose(f);
    MS_TRY(rc);
    ms_model_reset_solvers(m);
    m->restarted = 1;
    return MS_OK;
}

/* /relax and /run of a surface-only run into st */
static int load_relax_state(const rctx *r, hid_t f, ms_relax_state *st)
{
    hid_t g = H5Gopen2(f, "relax", H5P_DEFAULT);
    if (g < 0)
        return r_fail(r, "/", "relax", "group missing");
    long conv = 0;
    int rc = r_ad(r, g, "/relax", "dt", &st->dt);
    if (rc >= 0 && !(st->dt > 0 && isfinite(st->dt)))
        rc = r_fail(r, "/relax", "dt", "not a positive time step");
    if (rc >= 0)
        rc = r_ai(r, g, "/relax", "good_steps", &st->good);
    if (rc >= 0 && st->good < 0)
        rc = r_fail(r, "/relax", "good_steps", "negative");
    if (rc >= 0)
        rc = r_al(r, g, "/relax", "rejected", &st->rejected);
    if (rc >= 0)
        rc = r_al(r, g, "/relax", "converged", &conv);
    st->converged = conv != 0;
    H5Gclose(g);
    MS_TRY(rc);
    if ((g = H5Gopen2(f, "run", H5P_DEFAULT)) < 0)
        return r_fail(r, "/", "run", "group missing");
    rc = r_ai(r, g, "/run", "frames", &st->frames);
    if (rc >= 0 && (st->frames < 0 || st->frames > 100000000))
        rc = r_fail(r, "/run", "frames", "out of range");
    if (rc >= 0) {
        free(st->frame_t);
        st->frame_cap = st->frames > 16 ? st->frames : 16;
        if (!(st->frame_t = malloc((size_t)st->frame_cap * sizeof(double))))
            rc = ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
    }
    if (rc >= 0)
        rc = r_d1(r, g, "/run", "frame_times", (hsize_t)st->frames, st->frame_t);
    if (rc >= 0)
        rc = r_ad(r, g, "/run", "next_frame", &st->next_frame);
    if (rc >= 0)
        rc = r_ad(r, g, "/run", "next_row", &st->next_row);
    if (rc >= 0)
        rc = r_ad(r, g, "/run", "next_checkpoint", &st->next_ckpt);
    if (rc >= 0)
        rc = r_al(r, g, "/run", "series_bytes", &st->series_bytes);
    if (rc >= 0 && st->series_bytes < 0)
        rc = r_fail(r, "/run", "series_bytes", "negative");
    H5Gclose(g);
    return rc;
}

int ms_checkpoint_surface_load(ms_helfrich *h, ms_relax_state *st, const char *path, ms_err *err)
{
    rctx r = {path, err};
    hid_t f;
    MS_TRY(open_checkpoint(&r, &f));
    int rc = check_kind(&r, f, MS_CHECKPOINT_KIND_SURFACE);
    if (rc >= 0)
        rc = load_surface(&r, f, h);
    if (rc >= 0)
        rc = load_relax_state(&r, f, st);
    H5Fclose(f);
    MS_TRY(rc);
    /* as after every checkpoint of the continuing run (simulation.c) */
    ms_helfrich_reset_solver(h);
    ms_lu_free(&h->lu);
    h->lu_valid = 0;
    st->restarted = 1;
    return MS_OK;
}
