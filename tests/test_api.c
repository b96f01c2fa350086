/*
 * The public ms_sim API (include/morphosurf.h, src/api.c):
 *   - parameters: unknown key and bad value give an error with a one-line
 *     message (and a suggestion) and change nothing; ms_sim_get reads back;
 *     after ms_sim_init only the late keys may change;
 *   - unbuilt and NULL handles: errors, NaN/-1 getters, free(NULL) safe;
 *   - stepping: n steps advance the time by n dt and the step count by n;
 *   - observables and fields equal what the model holds (api.h gives the
 *     model), the fine-mesh cell ids equal those of the written frames'
 *     computation (ms_model_phi_top2);
 *   - buffers: count query, partial fill up to cap, nothing beyond it,
 *     bad capacities;
 *   - outputs: .vtp, PNG and checkpoint files are written; a simulation
 *     from the checkpoint continues bitwise like the original;
 *   - [output] frame_times: ms_sim_run writes frames at exactly the chosen
 *     times (at the first step reaching each), with and without
 *     frame_interval, in cells.pvd and surface.pvd; a run stopped at a
 *     checkpoint and continued writes the same .pvd collections as the
 *     uninterrupted one.
 * A small model: 4 cells, eps 0.08, a level-2 fixed sphere (~0.1 s a step).
 * Temporary files live in a mkdtemp directory under /tmp, removed at the end.
 */
#define _XOPEN_SOURCE 700 /* nftw */

#include <ftw.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api.h"
#include "harness.h"
#include "morphosurf.h"

static char tmpdir[64];

#define CHECK_CONTAINS(hay, needle)                                           \
    do {                                                                      \
        if (!strstr((hay), (needle)))                                         \
            ms_test_fail(__FILE__, __LINE__, "\"%s\" does not contain \"%s\"", \
                         (hay), (needle));                                    \
    } while (0)

/* set key=value, failing the test (with the message) on error */
static void set(ms_sim *s, const char *key, const char *value)
{
    ms_err err = {0};
    int rc = ms_sim_set(s, key, value, &err);
    if (rc != MS_OK)
        ms_test_fail(__FILE__, __LINE__, "ms_sim_set(%s, %s): %s", key, value, err.msg);
}

/* the small model, unbuilt */
static ms_sim *small_sim(void)
{
    ms_sim *s = NULL;
    ms_err err = {0};
    if (ms_sim_create_default(&s, &err) != MS_OK) {
        ms_test_fail(__FILE__, __LINE__, "create: %s", err.msg);
        return NULL;
    }
    set(s, "surface.level", "2");
    set(s, "surface.evolve", "false");
    set(s, "cells.n", "4");
    set(s, "cells.eps", "0.08");
    set(s, "cells.resolution", "4");
    set(s, "time.dt", "0.005");
    set(s, "time.t_end", "0.04");
    return s;
}

static ms_sim *small_built(void)
{
    ms_sim *s = small_sim();
    ms_err err = {0};
    if (s && ms_sim_init(s, &err) != MS_OK) {
        ms_test_fail(__FILE__, __LINE__, "init: %s", err.msg);
        ms_sim_free(&s);
    }
    return s;
}

static int exists(const char *dir, const char *name)
{
    char p[512];
    struct stat st;
    snprintf(p, sizeof p, "%s/%s", dir, name);
    return stat(p, &st) == 0 && st.st_size > 0;
}

static void test_parameters(void)
{
    ms_err err = {0};
    ms_sim *s = NULL;
    CHECK_INT_EQ(ms_sim_create_default(&s, &err), MS_OK);
    if (!s)
        return;
    char buf[64];
    CHECK_INT_EQ(ms_sim_get(s, "surface.level", buf, sizeof buf, &err), MS_OK);
    CHECK(strcmp(buf, "4") == 0);

    CHECK_INT_EQ(ms_sim_set(s, "surface.levle", "3", &err), MS_ERR_PARSE);
    ms_test_note("%s", err.msg);
    CHECK(strncmp(err.msg, "ms_sim_set", 10) == 0);
    CHECK_CONTAINS(err.msg, "unknown key [surface] levle (did you mean level?)");
    CHECK(strchr(err.msg, '\n') == NULL);
    CHECK_INT_EQ(ms_sim_set(s, "surfce.level", "3", &err), MS_ERR_PARSE);
    CHECK_CONTAINS(err.msg, "did you mean [surface]?");
    CHECK_INT_EQ(ms_sim_set(s, "surface.level", "9", &err), MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    CHECK_CONTAINS(err.msg, "[surface] level = 9: must be in [0, 7]");
    CHECK_INT_EQ(ms_sim_set(s, "surface.level", "3x", &err), MS_ERR_PARSE);
    CHECK_CONTAINS(err.msg, "not an integer");
    CHECK_INT_EQ(ms_sim_set(s, "level", "3", &err), MS_ERR_PARSE);
    CHECK_CONTAINS(err.msg, "missing '.'");
    CHECK_INT_EQ(ms_sim_set(s, "output.frame_times", "1, 0.5", &err), MS_ERR_ARG);
    CHECK_CONTAINS(err.msg, "increasing");
    CHECK_INT_EQ(ms_sim_set(s, NULL, "3", &err), MS_ERR_ARG);
    CHECK_INT_EQ(ms_sim_get(s, "surface.level", buf, sizeof buf, &err), MS_OK);
    CHECK(strcmp(buf, "4") == 0); /* nothing changed */
    CHECK_INT_EQ(ms_sim_get(s, "surface.levle", buf, sizeof buf, &err), MS_ERR_PARSE);
    CHECK_CONTAINS(err.msg, "did you mean level?");
    set(s, "surface.level", "3");
    CHECK_INT_EQ(ms_sim_get(s, "surface.level", buf, sizeof buf, &err), MS_OK);
    CHECK(strcmp(buf, "3") == 0);

    /* a run needs cells: the model's own message */
    CHECK_INT_EQ(ms_sim_init(s, &err), MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    CHECK_CONTAINS(err.msg, "n >= 2");
    CHECK(!ms_sim_is_built(s));
    /* validation before building */
    set(s, "time.t_end", "0.0001");
    CHECK_INT_EQ(ms_sim_init(s, &err), MS_ERR_ARG);
    CHECK_CONTAINS(err.msg, "must be <= [time] t_end");

    /* unbuilt: errors and NaN / -1, no crash */
    CHECK_INT_EQ(ms_sim_step(s, 1, &err), MS_ERR_ARG);
    CHECK_CONTAINS(err.msg, "ms_sim_step: the simulation is not built");
    CHECK(isnan(ms_sim_time(s)) && isnan(ms_sim_energy(s)) && isnan(ms_sim_area(s)));
    CHECK_INT_EQ(ms_sim_cell_count(s), -1);
    CHECK_INT_EQ(ms_sim_steps(s), -1);
    CHECK_INT_EQ(ms_sim_cell_centres(s, NULL, 0), MS_ERR_ARG);
    CHECK_INT_EQ(ms_sim_fine_cell_ids(s, NULL, 0), MS_ERR_ARG);
    CHECK_INT_EQ(ms_sim_write_png(s, "x.png", &err), MS_ERR_ARG);
    CHECK(ms_sim_model(s) == NULL);
    ms_sim_free(&s);
    CHECK(s == NULL);

    /* NULL everywhere */
    ms_sim_free(&s);   /* pointer to NULL */
    ms_sim_free(NULL); /* NULL itself */
    CHECK(isnan(ms_sim_time(NULL)) && isnan(ms_sim_dt(NULL)));
    CHECK_INT_EQ(ms_sim_neighbour_counts(NULL, NULL, 0), MS_ERR_ARG);
    CHECK_INT_EQ(ms_sim_set(NULL, "surface.level", "3", &err), MS_ERR_ARG);
    CHECK_INT_EQ(ms_sim_step(NULL, 1, NULL), MS_ERR_ARG); /* NULL err is allowed */
    CHECK_INT_EQ(ms_sim_create_default(NULL, &err), MS_ERR_ARG);

    /* files */
    char path[128];
    snprintf(path, sizeof path, "%s/missing.ini", tmpdir);
    s = (ms_sim *)&err; /* must be reset to NULL on failure */
    CHECK_INT_EQ(ms_sim_create_from_file(&s, path, &err), MS_ERR_IO);
    CHECK(s == NULL);
    CHECK_CONTAINS(err.msg, "missing.ini: cannot open");
    snprintf(path, sizeof path, "%s/typo.ini", tmpdir);
    FILE *fp = fopen(path, "w");
    CHECK(fp != NULL);
    if (fp) {
        fputs("[cells]\nn = 4\n[surface]\nreduce_volume = 0.8\n", fp);
        fclose(fp);
    }
    CHECK_INT_EQ(ms_sim_create_from_file(&s, path, &err), MS_ERR_PARSE);
    CHECK_CONTAINS(err.msg, "typo.ini:4: unknown key [surface] reduce_volume");
    snprintf(path, sizeof path, "%s/nothing.h5", tmpdir);
    CHECK(ms_sim_create_from_checkpoint(&s, path, &err) < 0);
    CHECK(s == NULL);
    ms_test_note("%s", err.msg);
    CHECK_CONTAINS(err.msg, "nothing.h5");
}

static void test_step_and_observables(void)
{
    ms_err err = {0};
    ms_sim *s = small_built();
    if (!s)
        return;
    const ms_model *m = ms_sim_model(s);
    CHECK(m != NULL && ms_sim_is_built(s));
    CHECK_INT_EQ(ms_sim_init(s, &err), MS_ERR_ARG); /* once */
    CHECK_NEAR(ms_sim_time(s), 0, 0);
    CHECK_INT_EQ(ms_sim_steps(s), 0);
    CHECK_INT_EQ(ms_sim_step(s, 0, &err), MS_OK);
    CHECK_INT_EQ(ms_sim_step(s, -1, &err), MS_ERR_ARG);
    CHECK_INT_EQ(ms_sim_step(s, 3, &err), MS_OK);
    CHECK_NEAR(ms_sim_time(s), 3 * 0.005, 1e-15);
    CHECK_INT_EQ(ms_sim_steps(s), 3);
    CHECK_INT_EQ(ms_sim_step(s, 2, &err), MS_OK);
    CHECK_NEAR(ms_sim_time(s), 5 * ms_sim_dt(s), 1e-15);
    CHECK_INT_EQ(ms_sim_steps(s), 5);
    if (!m) {
        ms_sim_free(&s);
        return;
    }

    /* scalars: as series.csv reports them */
    CHECK_INT_EQ(ms_sim_cell_count(s), 4);
    CHECK_INT_EQ(ms_sim_cell_count(s), m->cells.n);
    CHECK(ms_sim_time(s) == m->t);
    CHECK(ms_sim_energy(s) == m->surf.energy / (8 * M_PI));
    CHECK_NEAR(ms_sim_energy(s), 1, 0.05); /* a unit sphere at level 2 */
    CHECK(ms_sim_area(s) == m->surf.geom.area);
    CHECK(ms_sim_volume(s) == m->surf.geom.volume);
    CHECK_NEAR(ms_sim_reduced_volume(s),
               6 * sqrt(M_PI) * ms_sim_volume(s) / pow(ms_sim_area(s), 1.5), 1e-14);
    CHECK(ms_sim_lambda_area(s) == m->surf.lambda_A);
    CHECK(ms_sim_lambda_volume(s) == m->surf.lambda_V);

    /* per cell */
    int nn[8];
    double c[8][3], a[8];
    CHECK_INT_EQ(ms_sim_neighbour_counts(s, nn, 8), 4);
    CHECK_INT_EQ(ms_sim_cell_centres(s, &c[0][0], 8), 4);
    CHECK_INT_EQ(ms_sim_cell_areas(s, a, 8), 4);
    for (int i = 0; i < 4; ++i) {
        CHECK_INT_EQ(nn[i], m->cells.cell[i].n_neigh);
        CHECK_INT_EQ(nn[i], 3); /* four cells on a sphere: a tetrahedron */
        CHECK(memcmp(c[i], m->cells.cell[i].com, sizeof c[i]) == 0);
        CHECK(a[i] == m->cells.cell[i].mass);
    }

    /* fields */
    const int nv = ms_sim_surface_vertex_count(s), nf = ms_sim_surface_face_count(s);
    CHECK_INT_EQ(nv, 162); /* level-2 icosphere */
    CHECK_INT_EQ(nf, 320);
    double *x = malloc((size_t)nv * 3 * sizeof(double)), *H = malloc((size_t)nv * sizeof(double));
    double *k = malloc((size_t)nv * sizeof(double));
    int *f = malloc((size_t)nf * 3 * sizeof(int));
    if (x && H && k && f) {
        CHECK_INT_EQ(ms_sim_surface_positions(s, x, nv), nv);
        CHECK_INT_EQ(ms_sim_surface_faces(s, f, nf), nf);
        CHECK_INT_EQ(ms_sim_surface_mean_curvature(s, H, nv), nv);
        CHECK_INT_EQ(ms_sim_surface_kappa(s, k, nv), nv);
        CHECK(memcmp(x, m->surf.mesh.x, (size_t)nv * 3 * sizeof(double)) == 0);
        CHECK(memcmp(f, m->surf.mesh.f, (size_t)nf * 3 * sizeof(int)) == 0);
        CHECK(memcmp(H, m->surf.geom.H, (size_t)nv * sizeof(double)) == 0);
        CHECK(memcmp(k, m->surf.kappa, (size_t)nv * sizeof(double)) == 0);
        double Hmean = 0;
        for (int i = 0; i < nv; ++i)
            Hmean += H[i] / nv;
        CHECK_NEAR(Hmean, -2, 0.1); /* unit sphere */
        CHECK_NEAR(k[0], 1, 0);
    }
    free(x);
    free(H);
    free(k);
    free(f);

    const int nfv = ms_sim_fine_vertex_count(s);
    CHECK_INT_EQ(nfv, m->fm.mesh.nv);
    CHECK(nfv > nv);
    int *id = malloc((size_t)nfv * sizeof(int)), *c1 = malloc((size_t)nfv * sizeof(int));
    int *c2 = malloc((size_t)nfv * sizeof(int));
    double *pm = malloc((size_t)nfv * sizeof(double)), *p1 = malloc((size_t)nfv * sizeof(double));
    double *p2 = malloc((size_t)nfv * sizeof(double)), *fx = malloc((size_t)nfv * 3 * sizeof(double));
    if (id && c1 && c2 && pm && p1 && p2 && fx) {
        CHECK_INT_EQ(ms_sim_fine_cell_ids(s, id, nfv), nfv);
        CHECK_INT_EQ(ms_sim_fine_phi_max(s, pm, nfv), nfv);
        CHECK_INT_EQ(ms_sim_fine_positions(s, fx, nfv), nfv);
        CHECK(memcmp(fx, m->fm.mesh.x, (size_t)nfv * 3 * sizeof(double)) == 0);
        ms_model_phi_top2(m, p1, c1, p2, c2);
        int seen[4] = {0, 0, 0, 0}, bad = 0;
        for (int v = 0; v < nfv; ++v) {
            bad += id[v] != (p1[v] > 0 ? c1[v] : -1) || pm[v] != p1[v];
            bad += id[v] < -1 || id[v] >= 4 || pm[v] > 1.5;
            if (id[v] >= 0)
                seen[id[v]]++;
        }
        CHECK_INT_EQ(bad, 0);
        for (int i = 0; i < 4; ++i)
            CHECK(seen[i] > 0);
    }
    free(id);
    free(c1);
    free(c2);
    free(pm);
    free(p1);
    free(p2);
    free(fx);

    /* after init only the late keys */
    CHECK_INT_EQ(ms_sim_set(s, "cells.n", "5", &err), MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    CHECK_CONTAINS(err.msg, "[cells] n cannot change once the model is built");
    char buf[32];
    CHECK_INT_EQ(ms_sim_get(s, "cells.n", buf, sizeof buf, &err), MS_OK);
    CHECK(strcmp(buf, "4") == 0);
    set(s, "time.t_end", "1.5");
    CHECK_NEAR(m->cfg.time.t_end, 1.5, 0); /* reaches the model */
    CHECK_INT_EQ(ms_sim_set(s, "time.t_end", "0.001", &err), MS_ERR_ARG); /* < dt */
    CHECK_NEAR(m->cfg.time.t_end, 1.5, 0);
    ms_sim_free(&s);
    CHECK(s == NULL);
}

static void test_buffers(void)
{
    ms_sim *s = small_built();
    if (!s)
        return;
    const ms_model *m = ms_sim_model(s);
    /* count queries */
    CHECK_INT_EQ(ms_sim_cell_centres(s, NULL, 0), 4);
    CHECK_INT_EQ(ms_sim_neighbour_counts(s, NULL, 0), 4);
    CHECK_INT_EQ(ms_sim_surface_positions(s, NULL, 0), 162);
    CHECK_INT_EQ(ms_sim_fine_cell_ids(s, NULL, 0), ms_sim_fine_vertex_count(s));
    CHECK_INT_EQ(ms_sim_fine_phi_max(s, NULL, 0), ms_sim_fine_vertex_count(s));
    /* bad capacities */
    double c[4][3];
    int ids[3];
    CHECK_INT_EQ(ms_sim_cell_centres(s, NULL, 2), MS_ERR_ARG);
    CHECK_INT_EQ(ms_sim_cell_centres(s, &c[0][0], -1), MS_ERR_ARG);
    CHECK_INT_EQ(ms_sim_fine_cell_ids(s, NULL, 3), MS_ERR_ARG);
    CHECK_INT_EQ(ms_sim_fine_phi_max(s, (double *)c, -2), MS_ERR_ARG);
    /* partial: the first cap items, nothing beyond */
    for (int i = 0; i < 4; ++i)
        c[i][0] = c[i][1] = c[i][2] = 42;
    CHECK_INT_EQ(ms_sim_cell_centres(s, &c[0][0], 2), 4);
    if (m) {
        CHECK(memcmp(c[1], m->cells.cell[1].com, sizeof c[1]) == 0);
        CHECK(c[2][0] == 42 && c[2][2] == 42 && c[3][1] == 42);
    }
    int nn[4] = {-7, -7, -7, -7};
    CHECK_INT_EQ(ms_sim_neighbour_counts(s, nn, 1), 4);
    CHECK(nn[1] == -7);
    if (m)
        CHECK_INT_EQ(nn[0], m->cells.cell[0].n_neigh);
    ids[0] = ids[1] = ids[2] = -7;
    CHECK_INT_EQ(ms_sim_fine_cell_ids(s, ids, 2), ms_sim_fine_vertex_count(s));
    CHECK(ids[0] >= -1 && ids[1] >= -1 && ids[2] == -7);
    double a[5] = {42, 42, 42, 42, 42};
    CHECK_INT_EQ(ms_sim_cell_areas(s, a, 0), 4); /* cap 0 with a buffer: count only */
    CHECK(a[0] == 42);
    CHECK_INT_EQ(ms_sim_cell_areas(s, a, 5), 4); /* a larger buffer: n items */
    CHECK(a[3] != 42 && a[4] == 42);
    ms_sim_free(&s);
}

static void test_outputs_and_checkpoint(void)
{
    ms_err err = {0};
    ms_sim *s = small_built();
    if (!s)
        return;
    char dir[128], p[192];
    snprintf(dir, sizeof dir, "%s/out", tmpdir);
    CHECK_INT_EQ(ms_sim_step(s, 2, &err), MS_OK);
    CHECK_INT_EQ(ms_sim_write_checkpoint(s, dir, &err), MS_OK); /* creates dir */
    snprintf(p, sizeof p, "%s/surface.vtp", dir);
    CHECK_INT_EQ(ms_sim_write_surface_vtp(s, p, &err), MS_OK);
    snprintf(p, sizeof p, "%s/cells.vtp", dir);
    CHECK_INT_EQ(ms_sim_write_cells_vtp(s, p, &err), MS_OK);
    snprintf(p, sizeof p, "%s/cells.png", dir);
    CHECK_INT_EQ(ms_sim_write_png(s, p, &err), MS_OK);
    CHECK(exists(dir, "checkpoint.h5") && exists(dir, "surface.vtp") &&
          exists(dir, "cells.vtp") && exists(dir, "cells.png"));
    snprintf(p, sizeof p, "%s/afile/x.vtp", dir);
    CHECK_INT_EQ(ms_sim_write_cells_vtp(s, p, &err), MS_ERR_IO);
    CHECK_CONTAINS(err.msg, "afile");
    ms_test_note("%s", err.msg);

    /* from the checkpoint: the same state, and the same next steps */
    ms_sim *r = NULL;
    snprintf(p, sizeof p, "%s/checkpoint.h5", dir);
    CHECK_INT_EQ(ms_sim_create_from_checkpoint(&r, p, &err), MS_OK);
    if (r) {
        CHECK(ms_sim_is_built(r));
        CHECK(ms_sim_time(r) == ms_sim_time(s));
        CHECK_INT_EQ(ms_sim_steps(r), 2);
        CHECK(ms_sim_energy(r) == ms_sim_energy(s));
        CHECK_INT_EQ(ms_sim_step(s, 2, &err), MS_OK);
        CHECK_INT_EQ(ms_sim_step(r, 2, &err), MS_OK);
        double a[4][3], b[4][3];
        CHECK_INT_EQ(ms_sim_cell_centres(s, &a[0][0], 4), 4);
        CHECK_INT_EQ(ms_sim_cell_centres(r, &b[0][0], 4), 4);
        CHECK(memcmp(a, b, sizeof a) == 0);
        CHECK(ms_sim_time(r) == ms_sim_time(s));
    }
    ms_sim_free(&r);
    ms_sim_free(&s);
}

/* The timestep="..." values of a .pvd file, into t (at most cap); their count. */
static int pvd_times(const char *path, double *t, int cap)
{
    FILE *fp = fopen(path, "r");
    if (!fp)
        return -1;
    char line[512];
    int n = 0;
    while (fgets(line, sizeof line, fp)) {
        const char *q = strstr(line, "timestep=\"");
        if (q && n < cap)
            t[n] = strtod(q + 10, NULL);
        if (q)
            n++;
    }
    fclose(fp);
    return n;
}

static char *slurp(const char *path)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return NULL;
    char *buf = calloc(1, 1 << 16);
    if (buf && fread(buf, 1, (1 << 16) - 1, fp) == 0)
        buf[0] = '\0';
    fclose(fp);
    return buf;
}

/* one ms_sim_run of the small model into dir with these output settings */
static int run_small(const char *dir, const char *frame_interval, const char *frame_times,
                     const char *t_end, const char *ckpt)
{
    ms_sim *s = small_sim();
    ms_err err = {0};
    if (!s)
        return -1;
    set(s, "output.frame_interval", frame_interval);
    set(s, "output.frame_times", frame_times);
    set(s, "output.checkpoint_interval", ckpt);
    set(s, "time.t_end", t_end);
    int rc = ms_sim_init(s, &err);
    if (rc == MS_OK)
        rc = ms_sim_run(s, dir, &err);
    if (rc == MS_OK) {
        rc = ms_sim_run(s, dir, &err) == MS_ERR_ARG ? MS_OK : -1; /* only once */
        if (rc == MS_OK && !strstr(err.msg, "has run already"))
            rc = -1;
    }
    if (rc != MS_OK)
        ms_test_note("run in %s: %s", dir, err.msg);
    ms_sim_free(&s);
    return rc;
}

/* the frames of dir are at exactly the times want[0 .. n-1] in both .pvd */
static void check_frames(const char *dir, const double *want, int n)
{
    char p[192];
    double t[32];
    const char *pvd[2] = {"cells.pvd", "surface.pvd"};
    for (int q = 0; q < 2; ++q) {
        snprintf(p, sizeof p, "%s/%s", dir, pvd[q]);
        int got = pvd_times(p, t, 32);
        CHECK_INT_EQ(got, n);
        for (int k = 0; k < n && k < got; ++k)
            CHECK_NEAR(t[k], want[k], 1e-12);
    }
    char name[64];
    snprintf(name, sizeof name, "cells_%06d.vtp", n - 1);
    CHECK(exists(dir, name));
    snprintf(name, sizeof name, "cells_%06d.vtp", n);
    CHECK(!exists(dir, name));
}

static void test_frame_times(void)
{
    char a[128], b[128], c[128], pa[192], pb[192];
    snprintf(a, sizeof a, "%s/ft_a", tmpdir);
    snprintf(b, sizeof b, "%s/ft_b", tmpdir);
    snprintf(c, sizeof c, "%s/ft_c", tmpdir);
    /* only the chosen times (0.012 is reached at 0.015) + start and end */
    CHECK_INT_EQ(run_small(a, "0", "0.012, 0.02, 0.03", "0.04", "0.02"), MS_OK);
    const double want_a[] = {0, 0.015, 0.02, 0.03, 0.04};
    check_frames(a, want_a, 5);
    /* with frame_interval: the union, one frame where both meet (0.02) and
     * none after t_end (0.5) */
    CHECK_INT_EQ(run_small(c, "0.02", "0.005, 0.02, 0.5", "0.04", "0"), MS_OK);
    const double want_c[] = {0, 0.005, 0.02, 0.04};
    check_frames(c, want_c, 4);

    /* stopped at t = 0.02 (its end checkpoint), continued to 0.04: the same
     * collections as the uninterrupted run a */
    CHECK_INT_EQ(run_small(b, "0", "0.012, 0.02, 0.03", "0.02", "0.02"), MS_OK);
    ms_sim *r = NULL;
    ms_err err = {0};
    snprintf(pb, sizeof pb, "%s/checkpoint.h5", b);
    CHECK_INT_EQ(ms_sim_create_from_checkpoint(&r, pb, &err), MS_OK);
    if (r) {
        set(r, "time.t_end", "0.04");
        CHECK_INT_EQ(ms_sim_run(r, b, &err), MS_OK);
        if (err.code)
            ms_test_note("%s", err.msg);
    }
    ms_sim_free(&r);
    check_frames(b, want_a, 5);
    const char *files[] = {"cells.pvd", "surface.pvd", "cells.csv"};
    for (int q = 0; q < 3; ++q) {
        snprintf(pa, sizeof pa, "%s/%s", a, files[q]);
        snprintf(pb, sizeof pb, "%s/%s", b, files[q]);
        char *ta = slurp(pa), *tb = slurp(pb);
        CHECK(ta && tb && strcmp(ta, tb) == 0);
        free(ta);
        free(tb);
    }
}

static int rm_one(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
    (void)st;
    (void)flag;
    (void)ftw;
    return remove(path);
}

int main(void)
{
    snprintf(tmpdir, sizeof tmpdir, "/tmp/ms_test_api_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        perror("mkdtemp");
        return EXIT_FAILURE;
    }
    RUN(test_parameters);
    RUN(test_step_and_observables);
    RUN(test_buffers);
    RUN(test_outputs_and_checkpoint);
    RUN(test_frame_times);
    if (getenv("MS_KEEP_TMP"))
        printf("kept %s\n", tmpdir);
    else
        nftw(tmpdir, rm_one, 16, FTW_DEPTH | FTW_PHYS);
    return ms_test_summary();
}
