/*
 * Watchdogs (docs/robustness.md, "Watchdogs"): every kind of numerical
 * failure is provoked, and for each the test checks the status code, that
 * the message names the quantity, where (cell, vertex, triangle) and when
 * (step, time), and that the state left behind is the last good one — in
 * memory where the step promises it (the surface step), in last_good.h5
 * for ms_model_run (compared with a copy of the state before the failing
 * step, loaded back through the checkpoint reader).
 *
 * Provocations: absurd time steps of the surface step (huge: an inverted
 * triangle; tiny: the solver fails), unreachable constraints (a reduced
 * volume above a sphere's, an exact sphere asked to change its volume),
 * NaN/Inf in kappa and the positions, a folded triangle; a self-propulsion
 * speed far beyond what the cell step can carry (phi leaves its range
 * also with the convex splitting), NaN in a cell's phi (whose interaction
 * sums make a neighbour's matrix singular) and mu, a cell losing mass, a
 * support covering the whole mesh; coupled runs that fail in the surface
 * step or in the cell step after the surface moved.
 *
 * Sizes: level-2 surfaces (162 vertices) for the surface step; cells with
 * eps = 0.1 on a level-1 surface refined to 2562 fine vertices, 4 cells.
 * About 10 s in all on one core.
 */
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "checkpoint.h"
#include "harness.h"
#include "model.h"
#include "simulation.h"
#include "status.h"
#include "watchdog.h"

/* ---- helpers ------------------------------------------------------------ */

/* msg contains every one of the NULL-terminated substrings */
static int msg_has(const char *file, int line, const char *msg, const char *const *subs)
{
    int ok = 1;
    for (const char *const *s = subs; *s; ++s)
        if (!strstr(msg, *s)) {
            ms_test_fail(file, line, "message lacks \"%s\": %s", *s, msg);
            ok = 0;
        }
    return ok;
}
#define CHECK_MSG(msg, ...)                                                   \
    do {                                                                      \
        const char *const ms__subs[] = {__VA_ARGS__, NULL};                   \
        msg_has(__FILE__, __LINE__, (msg), ms__subs);                         \
    } while (0)

static int same(const double *a, const double *b, size_t n)
{
    return memcmp(a, b, n * sizeof(double)) == 0;
}

static double *copy_of(const double *x, size_t n)
{
    double *y = malloc(n * sizeof(double));
    memcpy(y, x, n * sizeof(double));
    return y;
}

/* A surface flow on a level-2 start shape (perturbation 0: exact sphere),
 * volume target V_r = vr at once (vr <= 0: the start volume). */
static int surface(ms_helfrich *h, double pert, double vr)
{
    ms_mesh m;
    ms_err e;
    int rc = pert > 0 ? ms_start_shape(&m, 2, 1.0, 0, pert, &e) : ms_mesh_icosphere(&m, 2, 1.0, &e);
    if (rc < 0)
        return rc;
    double A = ms_mesh_area(&m);
    ms_helfrich_opts o = {.area_target = A,
                          .volume_start = ms_mesh_volume(&m),
                          .volume_end = vr > 0 ? vr * pow(A, 1.5) / (6 * sqrt(M_PI)) : 0,
                          .ramp_time = 0,
                          .exact_constraints = 1};
    rc = ms_helfrich_init(h, &m, &o, &e);
    ms_mesh_free(&m);
    if (rc < 0)
        ms_test_note("surface init: %s", e.msg);
    return rc;
}

/* the state of a surface flow that a failed step must leave alone */
typedef struct surf_copy {
    double *x, *H, *vn, t, lA, lV, energy, area, volume;
    long step;
    int nv;
} surf_copy;

static surf_copy surf_save(const ms_helfrich *h)
{
    size_t nv = (size_t)h->mesh.nv;
    surf_copy s = {copy_of(h->mesh.x, 3 * nv), copy_of(h->H, nv), copy_of(h->vn, nv), h->t, h->lambda_A,
                   h->lambda_V, h->energy, h->geom.area, h->geom.volume, h->step, h->mesh.nv};
    return s;
}

static int surf_unchanged(const surf_copy *s, const ms_helfrich *h)
{
    size_t nv = (size_t)s->nv;
    return same(s->x, h->mesh.x, 3 * nv) && same(s->H, h->H, nv) && same(s->vn, h->vn, nv) &&
           s->t == h->t && s->step == h->step && s->lA == h->lambda_A && s->lV == h->lambda_V &&
           s->energy == h->energy && s->area == h->geom.area && s->volume == h->geom.volume;
}

static void surf_free(surf_copy *s)
{
    free(s->x);
    free(s->H);
    free(s->vn);
}

/* One surface step that must fail with code `want`; the message is
 * returned in e and the state must be unchanged. */
static void failing_step(ms_helfrich *h, double dt, int want, ms_err *e)
{
    surf_copy s = surf_save(h);
    int rc = ms_helfrich_step(h, dt, e);
    ms_test_note("dt %g -> %s: %s", dt, ms_status_str(rc), e->msg);
    CHECK_INT_EQ(rc, want);
    CHECK(surf_unchanged(&s, h));
    surf_free(&s);
}

/* A model with cells: eps = 0.1 on a level-1 surface (2562 fine vertices),
 * 4 Thomson cells, fixed surface unless evolve. */
static void cells_config(ms_config *c, int evolve)
{
    ms_config_defaults(c);
    c->surface.level = 1;
    c->surface.evolve = evolve;
    c->surface.perturbation = evolve ? 0.05 : 0;
    c->cells.n = 4;
    c->cells.eps = 0.1;
    c->time.dt = 0.01;
}

static int model(ms_model *m, const ms_config *c)
{
    ms_err e;
    int rc = ms_model_init(m, c, &e);
    if (rc < 0)
        ms_test_note("model init: %s", e.msg);
    return rc;
}

/* the state of a model: time, surface positions, every cell's support,
 * phi and mu */
typedef struct model_copy {
    double t, cells_t, *x, *fx;
    long step, cells_step;
    int ncell, *n, **vid;
    double **phi, **mu;
} model_copy;

static model_copy model_save(const ms_model *m)
{
    model_copy s;
    s.t = m->t;
    s.step = m->step;
    s.cells_t = m->cells.t;
    s.cells_step = m->cells.step;
    s.x = copy_of(m->surf.mesh.x, 3 * (size_t)m->surf.mesh.nv);
    s.fx = copy_of(m->fm.mesh.x, 3 * (size_t)m->fm.mesh.nv);
    s.ncell = m->cells.n;
    s.n = malloc((size_t)s.ncell * sizeof(int));
    s.vid = malloc((size_t)s.ncell * sizeof(int *));
    s.phi = malloc((size_t)s.ncell * sizeof(double *));
    s.mu = malloc((size_t)s.ncell * sizeof(double *));
    for (int i = 0; i < s.ncell; ++i) {
        const ms_cell *cl = &m->cells.cell[i];
        s.n[i] = cl->n;
        s.vid[i] = malloc((size_t)cl->n * sizeof(int));
        memcpy(s.vid[i], cl->vid, (size_t)cl->n * sizeof(int));
        s.phi[i] = copy_of(cl->phi, (size_t)cl->n);
        s.mu[i] = copy_of(cl->mu, (size_t)cl->n);
    }
    return s;
}

static int cell_unchanged(const model_copy *s, const ms_model *m, int i)
{
    const ms_cell *cl = &m->cells.cell[i];
    return cl->n == s->n[i] && memcmp(cl->vid, s->vid[i], (size_t)cl->n * sizeof(int)) == 0 &&
           same(cl->phi, s->phi[i], (size_t)cl->n) && same(cl->mu, s->mu[i], (size_t)cl->n);
}

/* every part of the state equal (bitwise); names what differs */
static int model_equal(const model_copy *s, const ms_model *m)
{
    int ok = 1;
    if (s->t != m->t || s->step != m->step || s->cells_t != m->cells.t ||
        s->cells_step != m->cells.step) {
        ms_test_note("time/step differ: t %.17g vs %.17g, step %ld vs %ld", s->t, m->t, s->step,
                     m->step);
        ok = 0;
    }
    if (!same(s->x, m->surf.mesh.x, 3 * (size_t)m->surf.mesh.nv)) {
        ms_test_note("surface positions differ");
        ok = 0;
    }
    if (!same(s->fx, m->fm.mesh.x, 3 * (size_t)m->fm.mesh.nv)) {
        ms_test_note("fine mesh positions differ");
        ok = 0;
    }
    if (s->ncell != m->cells.n)
        return 0;
    for (int i = 0; i < s->ncell; ++i)
        if (!cell_unchanged(s, m, i)) {
            ms_test_note("cell %d differs", i);
            ok = 0;
        }
    return ok;
}

static void model_copy_free(model_copy *s)
{
    for (int i = 0; i < s->ncell; ++i) {
        free(s->vid[i]);
        free(s->phi[i]);
        free(s->mu[i]);
    }
    free(s->n);
    free(s->vid);
    free(s->phi);
    free(s->mu);
    free(s->x);
    free(s->fx);
}

/* a fresh temporary directory, and its removal (flat: runs write no
 * subdirectories) */
static char *tmpdir(char *buf, size_t n)
{
    snprintf(buf, n, "%s", "/tmp/ms_watchdogs_XXXXXX");
    return mkdtemp(buf);
}

static void rmdir_flat(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d)
        return;
    struct dirent *de;
    char p[4200];
    while ((de = readdir(d)))
        if (strcmp(de->d_name, ".") && strcmp(de->d_name, "..")) {
            snprintf(p, sizeof p, "%s/%s", dir, de->d_name);
            unlink(p);
        }
    closedir(d);
    rmdir(dir);
}

static int exists(const char *dir, const char *name)
{
    char p[4200];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    return access(p, F_OK) == 0;
}

/* load dir/last_good.h5 into *m (a model built from the configuration
 * stored in it) */
static int load_last_good(const char *dir, ms_model *m)
{
    char p[4200], ver[64];
    snprintf(p, sizeof p, "%s/last_good.h5", dir);
    ms_config c;
    ms_err e;
    int rc = ms_checkpoint_read_config(p, &c, ver, sizeof ver, &e);
    if (rc >= 0)
        rc = ms_model_init(m, &c, &e);
    if (rc >= 0 && (rc = ms_checkpoint_load(m, p, &e)) < 0)
        ms_model_free(m);
    if (rc < 0)
        ms_test_note("loading %s: %s", p, e.msg);
    return rc;
}

/* ---- the surface step ---------------------------------------------------- */

/* A time step far too large for a volume change at once (V_r 0.97 ->
 * 0.8 in one step of dt = 1): a triangle flips.  After three good steps at
 * fixed volume, so that the last good state is not the initial one. */
static void test_surface_absurd_dt(void)
{
    ms_helfrich h;
    ms_err e;
    CHECK_INT_EQ(surface(&h, 0.05, 0), MS_OK);
    for (int k = 0; k < 3; ++k)
        CHECK_INT_EQ(ms_helfrich_step(&h, 0.001, &e), MS_OK);
    h.opts.volume_end = 0.8 * pow(h.opts.area_target, 1.5) / (6 * sqrt(M_PI));
    h.opts.ramp_start = h.t;
    failing_step(&h, 1.0, MS_ERR_NUMERIC, &e);
    CHECK_MSG(e.msg, "step 4 (t = 1.003)", "triangle ", "inverted or degenerated", "(vertices ");
    CHECK_INT_EQ(h.step, 3);
    /* the flow goes on from the kept state at a sane step (and target) */
    h.opts.volume_end = h.opts.volume_start;
    CHECK_INT_EQ(ms_helfrich_step(&h, 0.001, &e), MS_OK);
    CHECK_INT_EQ(h.step, 4);
    ms_helfrich_free(&h);
}

/* Time steps far too small: the (H, X) system is so badly scaled that
 * GMRES does not converge even with a fresh factorisation, or the sparse
 * solve overflows. */
static void test_surface_solver_fails(void)
{
    ms_helfrich h;
    ms_err e;
    CHECK_INT_EQ(surface(&h, 0.05, 0.9), MS_OK);
    failing_step(&h, 1e-150, MS_ERR_SOLVE, &e);
    CHECK_MSG(e.msg, "step 1 (t = 1e-150)", "surface system", "did not converge",
              "fresh factorisation");
    failing_step(&h, 1e-300, MS_ERR_SOLVE, &e);
    CHECK_MSG(e.msg, "step 1 (t = 1e-300)", "surface system", "non-finite");
    /* the kept state goes on (the failed solves' useless initial guesses
     * are forgotten) */
    CHECK_INT_EQ(ms_helfrich_step(&h, 0.001, &e), MS_OK);
    ms_helfrich_free(&h);
}

/* Constraints that cannot be met: a reduced volume above the sphere's
 * (only through the API: the configuration refuses V_r > 1), and an exact
 * sphere asked to lose volume at fixed area (the CLI and ms_model_init
 * refuse it; the API does not). */
static void test_surface_constraints(void)
{
    ms_helfrich h;
    ms_err e;
    CHECK_INT_EQ(surface(&h, 0.05, 1.2), MS_OK);
    failing_step(&h, 0.01, MS_ERR_NUMERIC, &e);
    CHECK_MSG(e.msg, "step 1 (t = 0.01)", "area/volume constraint could not be met",
              "relative residuals", "Newton iterations");
    ms_helfrich_free(&h);
    CHECK_INT_EQ(surface(&h, 0.0, 0.9), MS_OK);
    failing_step(&h, 0.01, MS_ERR_NUMERIC, &e);
    CHECK(strstr(e.msg, "could not be met") || strstr(e.msg, "degenerate"));
    CHECK_MSG(e.msg, "step 1 (t = 0.01)", "constraint");
    ms_helfrich_free(&h);
}

/* NaN/Inf in the input of the surface step: kappa, a position. */
static void test_surface_nan_input(void)
{
    ms_helfrich h;
    ms_err e;
    CHECK_INT_EQ(surface(&h, 0.05, 0.9), MS_OK);
    CHECK_INT_EQ(ms_helfrich_step(&h, 0.001, &e), MS_OK);
    h.kappa[7] = NAN;
    failing_step(&h, 0.001, MS_ERR_NUMERIC, &e);
    CHECK_MSG(e.msg, "step 2 (t = 0.002)", "kappa = nan", "surface vertex 7");
    CHECK_INT_EQ(ms_watchdog_surface(&h, h.step, h.t, &e), MS_ERR_NUMERIC);
    ms_test_note("watchdog: %s", e.msg);
    CHECK_MSG(e.msg, "surface, step 1 (t = 0.001)", "kappa = nan at vertex 7");
    h.kappa[7] = 1;
    double y = h.mesh.x[3 * 9 + 1];
    h.mesh.x[3 * 9 + 1] = INFINITY;
    failing_step(&h, 0.001, MS_ERR_NUMERIC, &e);
    CHECK_MSG(e.msg, "step 2 (t = 0.002)", "surface vertex 9", "inf", "not finite");
    h.mesh.x[3 * 9 + 1] = y;
    CHECK_INT_EQ(ms_helfrich_step(&h, 0.001, &e), MS_OK);
    CHECK_INT_EQ(ms_watchdog_surface(&h, h.step, h.t, &e), MS_OK);
    ms_helfrich_free(&h);
}

/* A folded surface: one vertex pushed along an edge past its neighbour, so
 * that the triangles between them turn over.  The step compares every
 * triangle with Gamma^n, which is folded already; the state watchdog needs
 * no reference. */
static void test_surface_folded_triangle(void)
{
    ms_helfrich h;
    ms_err e;
    CHECK_INT_EQ(surface(&h, 0.05, 0.9), MS_OK);
    CHECK_INT_EQ(ms_watchdog_surface(&h, 0, 0, &e), MS_OK);
    const int v = 20, a = h.topo.adj[h.topo.adj_ptr[v]] != v ? h.topo.adj[h.topo.adj_ptr[v]]
                                                              : h.topo.adj[h.topo.adj_ptr[v] + 1];
    double *xv = h.mesh.x + 3 * v;
    const double *xa = h.mesh.x + 3 * a;
    for (int d = 0; d < 3; ++d)
        xv[d] += 1.6 * (xa[d] - xv[d]);
    CHECK_INT_EQ(ms_geom_refresh(&h.geom, &h.mesh, &e), MS_OK);
    int rc = ms_watchdog_surface(&h, 5, 0.05, &e);
    ms_test_note("vertex %d pushed past %d: %s", v, a, e.msg);
    CHECK_INT_EQ(rc, MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, "surface, step 5 (t = 0.05)", "triangle ", "is inverted", "vertices ");
    /* collapsed onto its neighbour: the geometry itself refuses it */
    for (int d = 0; d < 3; ++d)
        xv[d] = xa[d];
    rc = ms_geom_refresh(&h.geom, &h.mesh, &e);
    ms_test_note("vertex %d collapsed onto %d: %s", v, a, e.msg);
    CHECK_INT_EQ(rc, MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, "face ", "degenerate");
    ms_helfrich_free(&h);
}

/* ---- the cell step ------------------------------------------------------- */

/* Self-propulsion at v0 = 100 (the configuration's maximum; cells move
 * 50 interface widths per step): phi leaves [-1.5, 1.5] and the convex
 * splitting cannot save the step.  (An absurd time step alone does not
 * break the cell step on a fixed surface: it is implicit, and dt = 1e3
 * passes.) */
static void test_cells_absurd_speed(void)
{
    ms_config c;
    cells_config(&c, 0);
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(model(&m, &c), MS_OK);
    CHECK_INT_EQ(ms_model_step(&m, 0.01, &e), MS_OK);
    m.cells.p.v0 = 100;
    model_copy s = model_save(&m);
    int rc = ms_model_step(&m, 0.01, &e);
    ms_test_note("v0 = 100: %s: %s", ms_status_str(rc), e.msg);
    CHECK_INT_EQ(rc, MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, "cell ", ", step 2 (t = ", "): phi = ", " at fine vertex ",
              "also with the convex splitting");
    int bad = atoi(strstr(e.msg, "cell ") + 5);
    CHECK(bad >= 0 && bad < m.cells.n);
    if (bad >= 0 && bad < m.cells.n) {
        CHECK(cell_unchanged(&s, &m, bad));
        CHECK(m.cells.cell[bad].n_convex >= 1); /* the fallback was tried */
    }
    CHECK_INT_EQ(m.step, 1);
    CHECK_INT_EQ(m.cells.step, 1);
    int advanced = 0;
    for (int i = 0; i < m.cells.n; ++i)
        advanced += !cell_unchanged(&s, &m, i);
    ms_test_note("cells advanced in memory by the failed step: %d of %d (ms_cells_step does not "
                 "roll back the cells that succeeded; ms_model_run keeps last_good.h5)",
                 advanced, m.cells.n);
    model_copy_free(&s);
    ms_model_free(&m);
}

/* NaN in a cell's phi: the state watchdog names cell, field and vertex; the
 * step itself fails in the linear algebra of whichever cell overlaps the
 * NaN through the interaction sums (a singular factorisation, or a
 * non-finite solve with a reused one), and blames that cell. */
static void test_cells_nan_phi(void)
{
    ms_config c;
    cells_config(&c, 0);
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(model(&m, &c), MS_OK);
    CHECK_INT_EQ(ms_model_step(&m, 0.01, &e), MS_OK);
    CHECK_INT_EQ(ms_watchdog_model(&m, NULL, &e), MS_OK);
    ms_cell *cl = &m.cells.cell[1];
    cl->phi[10] = NAN;
    char want[64];
    snprintf(want, sizeof want, "phi is NaN at fine vertex %d", cl->vid[10]);
    CHECK_INT_EQ(ms_watchdog_model(&m, NULL, &e), MS_ERR_NUMERIC);
    ms_test_note("watchdog: %s", e.msg);
    CHECK_MSG(e.msg, "cell 1, step 1 (t = 0.01)", want);
    model_copy s = model_save(&m);
    int rc = ms_model_step(&m, 0.01, &e);
    ms_test_note("step: %s: %s", ms_status_str(rc), e.msg);
    CHECK(rc == MS_ERR_SOLVE || rc == MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, "cell ", "step 2");
    CHECK(cell_unchanged(&s, &m, 1));
    CHECK_INT_EQ(m.step, 1);
    model_copy_free(&s);
    ms_model_free(&m);
    /* the same before the first step, where every cell factorises afresh:
     * the NaN makes a neighbour's matrix singular */
    CHECK_INT_EQ(model(&m, &c), MS_OK);
    m.cells.cell[1].phi[10] = NAN;
    rc = ms_model_step(&m, 0.01, &e);
    ms_test_note("first step: %s: %s", ms_status_str(rc), e.msg);
    CHECK_INT_EQ(rc, MS_ERR_SOLVE);
    CHECK_MSG(e.msg, "cell ", "step 1 (t = 0.01): sparse ");
    CHECK(strstr(e.msg, "singular") || strstr(e.msg, "non-finite"));
    ms_model_free(&m);
}

/* NaN in mu (the initial guess of the next solve) and Inf in a direction. */
static void test_cells_nan_mu_e(void)
{
    ms_config c;
    cells_config(&c, 0);
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(model(&m, &c), MS_OK);
    CHECK_INT_EQ(ms_model_step(&m, 0.01, &e), MS_OK);
    ms_cell *cl = &m.cells.cell[2];
    cl->mu[4] = NAN;
    char want[64];
    snprintf(want, sizeof want, "mu is NaN at fine vertex %d", cl->vid[4]);
    CHECK_INT_EQ(ms_watchdog_cells(&m.cells, NULL, &e), MS_ERR_NUMERIC);
    ms_test_note("watchdog: %s", e.msg);
    CHECK_MSG(e.msg, "cell 2, step 1 (t = 0.01)", want);
    model_copy s = model_save(&m);
    int rc = ms_model_step(&m, 0.01, &e);
    ms_test_note("step: %s: %s", ms_status_str(rc), e.msg);
    CHECK(rc == MS_ERR_SOLVE || rc == MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, "cell 2, step 2");
    CHECK(cell_unchanged(&s, &m, 2));
    int advanced = 0;
    for (int i = 0; i < m.cells.n; ++i)
        advanced += !cell_unchanged(&s, &m, i);
    ms_test_note("the other cells advanced in memory: %d of %d", advanced, m.cells.n - 1);
    model_copy_free(&s);
    ms_model_free(&m);

    CHECK_INT_EQ(model(&m, &c), MS_OK);
    m.cells.cell[3].e[1] = INFINITY;
    CHECK_INT_EQ(ms_watchdog_cells(&m.cells, NULL, &e), MS_ERR_NUMERIC);
    ms_test_note("watchdog: %s", e.msg);
    CHECK_MSG(e.msg, "cell 3, step 0 (t = 0)", "the direction e is not finite", "inf");
    ms_model_free(&m);
}

/* Several failing cells, checked in parallel (more than 8 cells): the
 * lowest index is reported, as by a serial scan, whatever thread meets
 * which first. */
static void test_cells_lowest_failure(void)
{
    ms_config c;
    cells_config(&c, 0);
    c.cells.n = 12;
    c.cells.eps = 0.06;
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(model(&m, &c), MS_OK);
    CHECK_INT_EQ(ms_watchdog_cells(&m.cells, NULL, &e), MS_OK);
    const int planted[3] = {11, 9, 5}; /* NaN phi, Inf mu, NaN phi */
    for (int q = 0; q < 3; ++q) {
        ms_cell *cl = &m.cells.cell[planted[q]];
        if (q == 1)
            cl->mu[cl->n / 2] = INFINITY;
        else
            cl->phi[cl->n / 2] = NAN;
    }
    char want[64];
    snprintf(want, sizeof want, "phi is NaN at fine vertex %d", m.cells.cell[5].vid[m.cells.cell[5].n / 2]);
    for (int rep = 0; rep < 20; ++rep) { /* the threads' order varies */
        memset(&e, 0, sizeof e);
        CHECK_INT_EQ(ms_watchdog_cells(&m.cells, NULL, &e), MS_ERR_NUMERIC);
        CHECK_MSG(e.msg, "cell 5, step 0 (t = 0)", want);
    }
    ms_test_note("watchdog with cells 5, 9 and 11 broken: %s", e.msg);
    ms_model_free(&m);
}

/* A cell that loses mass: conserved to round-off by the scheme, so the
 * watchdog's 1e-8 is a bug signal.  Clean steps pass (and the drift is
 * measured); a leak planted in phi survives the next step and is caught. */
static void test_cells_mass_drift(void)
{
    ms_config c;
    cells_config(&c, 1);
    c.surface.reduced_volume = 0.9;
    c.surface.ramp_time = 1;
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(model(&m, &c), MS_OK);
    double worst = 0;
    for (int k = 0; k < 5; ++k) {
        CHECK_INT_EQ(ms_model_step(&m, 0.01, &e), MS_OK);
        CHECK_INT_EQ(ms_watchdog_model(&m, NULL, &e), MS_OK);
        for (int i = 0; i < m.cells.n; ++i) {
            const ms_cell *cl = &m.cells.cell[i];
            worst = fmax(worst, fabs(ms_watchdog_cell_area(cl) - cl->mass0) / cl->mass0);
        }
    }
    ms_test_note("5 coupled steps (volume ramp): largest relative area drift %.2e", worst);
    CHECK_LE(worst, 1e-12);
    ms_cell *cl = &m.cells.cell[2];
    int k = 0;
    while (k < cl->n && !(fabs(cl->phi[k]) < 0.5))
        ++k;
    CHECK(k < cl->n);
    cl->phi[k] += 0.05; /* a leak: mass appears at one interface vertex */
    /* the step goes through (unless ms_model_step calls the watchdog
     * itself, as proposed); the state after it fails the watchdog */
    int rc = ms_model_step(&m, 0.01, &e);
    if (rc == MS_OK)
        rc = ms_watchdog_model(&m, NULL, &e);
    ms_test_note("watchdog: %s", e.msg);
    CHECK_INT_EQ(rc, MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, "cell 2, step 6 (t = 0.06)", "area int (phi+1)/2 = ", "drifted from its initial",
              "> 1e-08");
    ms_model_free(&m);
}

/* A support covering the whole fine mesh: a cell whose outside sits at
 * -0.99 (above the core level -1 + 1e-3) everywhere gets the whole mesh as
 * support.  Relaxed cells of the same run pass. */
static void test_cells_support_runaway(void)
{
    ms_mesh mac;
    ms_err e;
    ms_finemesh fm;
    CHECK_INT_EQ(ms_mesh_icosphere(&mac, 2, 1.0, &e), MS_OK);
    CHECK_INT_EQ(ms_finemesh_build(&fm, &mac, 2, &e), MS_OK); /* 2562 vertices, h 0.075 */
    ms_mesh_free(&mac);
    ms_cell_params p;
    ms_cell_params_default(&p);
    p.eps = 0.075;
    p.margin = 3;
    ms_cells c;
    int rc = ms_cells_init(&c, &fm, &p, &e);
    CHECK_INT_EQ(rc, MS_OK);
    if (rc < 0) {
        ms_test_note("%s", e.msg);
        ms_finemesh_free(&fm);
        return;
    }
    const int nv = fm.mesh.nv;
    double *phi = malloc((size_t)nv * sizeof(double));
    for (int cell = 0; cell < 2; ++cell) {
        for (int v = 0; v < nv; ++v) { /* a disk of geodesic radius 0.35 about +-z */
            const double *x = fm.mesh.x + 3 * v;
            double th = acos(fmax(-1, fmin(1, (cell ? -x[2] : x[2]) / sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]))));
            phi[v] = tanh((0.35 - th) / (sqrt(2) * p.eps));
            if (cell == 1 && phi[v] < -0.99)
                phi[v] = -0.99; /* the outside lifted above the core level */
        }
        CHECK_INT_EQ(ms_cells_add(&c, phi, &e), MS_OK);
    }
    free(phi);
    ms_test_note("supports: cell 0 %d (expected %.0f), cell 1 %d of %d fine vertices",
                 c.cell[0].n, ms_watchdog_expected_support(&c, &c.cell[0]), c.cell[1].n, nv);
    ms_watchdog_opts o;
    ms_watchdog_opts_default(&o);
    rc = ms_watchdog_cells(&c, &o, &e);
    ms_test_note("watchdog: %s", e.msg);
    CHECK_INT_EQ(rc, MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, "cell 1, step 0 (t = 0)", "support ran away", "100 % of the fine mesh");
    /* by the multiple of the expected size alone (the cell is large for
     * this coarse mesh: its expected support is a quarter of it) */
    o.support_fraction = 0;
    CHECK_INT_EQ(ms_watchdog_cells(&c, &o, &e), MS_OK);
    o.support_factor = 3;
    CHECK_INT_EQ(ms_watchdog_cells(&c, &o, &e), MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, "cell 1, step 0 (t = 0)", "support ran away", "limits 3 x");
    /* with the support checks off only the area is checked, and it holds */
    o.support_factor = 0;
    CHECK_INT_EQ(ms_watchdog_cells(&c, &o, &e), MS_OK);
    ms_cells_free(&c);
    ms_finemesh_free(&fm);
}

/* ---- runs: ms_model_run keeps the last good state ------------------------ */

/* Fixed surface, v0 raised to 100 after two good steps: the run stops at
 * step 3 with the cell step's diagnosis; last_good.h5 holds the state
 * after step 2, cells_failed.vtp the failed one; no checkpoint or summary
 * is written. */
static void test_run_cells_last_good(void)
{
    char buf[64], *dir = tmpdir(buf, sizeof buf);
    CHECK(dir != NULL);
    if (!dir)
        return;
    ms_config c;
    cells_config(&c, 0);
    c.time.t_end = 1;
    ms_model m, g;
    ms_err e;
    CHECK_INT_EQ(model(&m, &c), MS_OK);
    CHECK_INT_EQ(ms_model_step(&m, 0.01, &e), MS_OK);
    CHECK_INT_EQ(ms_model_step(&m, 0.01, &e), MS_OK);
    m.cells.p.v0 = m.cfg.cells.v0 = 100;
    model_copy s = model_save(&m);
    int rc = ms_model_run(&m, dir, 1, &e);
    ms_test_note("run: %s: %s", ms_status_str(rc), e.msg);
    CHECK_INT_EQ(rc, MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, ", step 3 (t = ", "): phi = ", "fine vertex", "convex splitting");
    CHECK(exists(dir, "last_good.h5"));
    CHECK(exists(dir, "cells_failed.vtp"));
    CHECK(!exists(dir, "checkpoint.h5"));
    CHECK(!exists(dir, "summary.json"));
    if (load_last_good(dir, &g) == MS_OK) {
        CHECK(model_equal(&s, &g));
        CHECK_INT_EQ(g.step, 2);
        /* the kept state continues (at a sane speed) */
        g.cells.p.v0 = 0;
        CHECK_INT_EQ(ms_model_step(&g, 0.01, &e), MS_OK);
        ms_model_free(&g);
    }
    model_copy_free(&s);
    ms_model_free(&m);
    rmdir_flat(dir);
}

/* A coupled run whose volume drops to V_r = 0.6 within t = 1 at dt = 0.2:
 * the surface step succeeds, the cell step on the moved surface fails.  In
 * memory the surface is one step ahead of the cells; last_good.h5 holds the
 * state before the failing step (compared with a second model stepped by
 * hand to there). */
static void test_run_coupled_last_good(void)
{
    char buf[64], *dir = tmpdir(buf, sizeof buf);
    CHECK(dir != NULL);
    if (!dir)
        return;
    ms_config c;
    cells_config(&c, 1);
    c.surface.reduced_volume = 0.6;
    c.surface.ramp_time = 1;
    c.time.dt = 0.2;
    c.time.t_end = 3;
    ms_model m, h, g;
    ms_err e;
    CHECK_INT_EQ(model(&m, &c), MS_OK);
    int rc = ms_model_run(&m, dir, 1, &e);
    ms_test_note("run: %s: %s", ms_status_str(rc), e.msg);
    CHECK(rc == MS_ERR_NUMERIC || rc == MS_ERR_SOLVE);
    char want[32];
    snprintf(want, sizeof want, "step %ld", m.step + 1);
    CHECK_MSG(e.msg, want);
    ms_test_note("failed in step %ld; in memory the surface has taken %ld steps, the cells %ld",
                 m.step + 1, m.surf.step, m.cells.step);
    CHECK(m.step >= 1);
    CHECK(exists(dir, "last_good.h5"));
    /* the state before the failing step, by hand */
    CHECK_INT_EQ(model(&h, &c), MS_OK);
    for (long k = 0; k < m.step; ++k)
        CHECK_INT_EQ(ms_model_step(&h, c.time.dt, &e), MS_OK);
    model_copy s = model_save(&h);
    if (load_last_good(dir, &g) == MS_OK) {
        CHECK(model_equal(&s, &g));
        CHECK_INT_EQ(g.step, m.step);
        CHECK_INT_EQ(g.surf.step, m.step);
        ms_model_free(&g);
    }
    model_copy_free(&s);
    ms_model_free(&h);
    ms_model_free(&m);
    rmdir_flat(dir);
}

/* A coupled step whose surface step keeps failing however often
 * ms_model_step halves it (dt = 1e-150: the surface system cannot be
 * solved): the diagnosis of the surface step survives, and since the
 * surface step failed nothing has moved. */
static void test_model_step_split_message(void)
{
    ms_config c;
    cells_config(&c, 1);
    c.surface.reduced_volume = 0.9;
    ms_model m;
    ms_err e;
    CHECK_INT_EQ(model(&m, &c), MS_OK);
    model_copy s = model_save(&m);
    int rc = ms_model_step(&m, 1e-150, &e);
    ms_test_note("dt 1e-150: %s: %s", ms_status_str(rc), e.msg);
    CHECK_INT_EQ(rc, MS_ERR_SOLVE);
    CHECK_MSG(e.msg, "step 1 (t = ", "the surface system did not converge");
    CHECK(model_equal(&s, &m));
    model_copy_free(&s);
    ms_model_free(&m);
}

/* The surface-only run (ms_relax): the last good surface stays in memory. */
static void test_relax_keeps_surface(void)
{
    ms_helfrich h;
    ms_err e;
    CHECK_INT_EQ(surface(&h, 0.05, 0.8), MS_OK);
    ms_relax_opts o;
    ms_relax_opts_default(&o);
    o.dt = 1;
    o.t_end = 5;
    o.quiet = 1;
    o.outdir = NULL;
    surf_copy s = surf_save(&h);
    ms_relax_result r;
    int rc = ms_relax(&h, &o, &r, &e);
    ms_test_note("relax: %s: %s", ms_status_str(rc), e.msg);
    CHECK_INT_EQ(rc, MS_ERR_NUMERIC);
    CHECK_MSG(e.msg, "step 1 (t = 1)");
    CHECK(surf_unchanged(&s, &h));
    surf_free(&s);
    ms_helfrich_free(&h);
}

/* ---- status strings ------------------------------------------------------ */

static void test_status_strings(void)
{
    CHECK(strstr(ms_status_str(2), "open contour") != NULL);
    CHECK(strstr(ms_status_str(3), "empty contour") != NULL);
    CHECK(strcmp(ms_status_str(4), "unknown status") == 0);
    CHECK(strcmp(ms_status_str(MS_ERR_NUMERIC), "numerical failure") == 0);
    CHECK(strcmp(ms_status_str(MS_ERR_SOLVE), "linear solver failure") == 0);
}

int main(void)
{
    RUN(test_status_strings);
    RUN(test_surface_absurd_dt);
    RUN(test_surface_solver_fails);
    RUN(test_surface_constraints);
    RUN(test_surface_nan_input);
    RUN(test_surface_folded_triangle);
    RUN(test_cells_absurd_speed);
    RUN(test_cells_nan_phi);
    RUN(test_cells_nan_mu_e);
    RUN(test_cells_lowest_failure);
    RUN(test_cells_mass_drift);
    RUN(test_cells_support_runaway);
    RUN(test_run_cells_last_good);
    RUN(test_run_coupled_last_good);
    RUN(test_model_step_split_message);
    RUN(test_relax_keeps_surface);
    return ms_test_summary();
}
