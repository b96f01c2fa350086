/*
 * The public handle ms_sim (include/morphosurf.h): a run with cells for C
 * programs, as a thin layer over ms_model (model.h).
 *
 * An ms_sim holds the parameters (an ms_config, set through the config
 * table: config.c checks types and ranges and suggests names) and, once
 * ms_sim_init has run, the model built from them.  Everything physical is
 * ms_model's: the step is ms_model_step, the run ms_model_run, the writers
 * model.c's and checkpoint.c's, the observables are read from the model's
 * state as series.csv and summary.json report them (energy F/(8 pi) from
 * the surface, area and volume from its geometry cache, the cells' centres
 * of mass, areas and neighbour counts).  Nothing here computes anything
 * the model does not already hold, apart from copying it into the
 * caller's buffers.
 *
 * Buffers: the caller owns them.  An array getter returns the item count
 * n and copies min(n, cap) items, so (NULL, 0) is the count query.
 *
 * After ms_sim_init only the keys that do not touch the state may change
 * (the --restart keys of `morphosurf run`): a change is applied to a copy,
 * compared key by key with the old values through the table, validated,
 * and only then stored in the parameters and in the model's copy.
 */
#include "api.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "checkpoint.h"
#include "config.h"
#include "geometry.h"
#include "simulation.h"
#include "status.h"

struct ms_sim {
    ms_config cfg;           /* the parameters (the model's copy once built) */
    ms_model model;          /* valid when built */
    int built;               /* ms_sim_init or a checkpoint made the model */
    int ran;                 /* ms_sim_run was called */
    ms_sim_step_fn on_step;  /* optional progress callback of ms_sim_run */
    void *on_step_user;
};

/* keys that may change once the model is built (they do not alter it) */
static const char *const late_keys[] = {"time.t_end", "time.max_steps",
                                        "output.checkpoint_interval", "output.dir"};

static ms_sim *sim_new(ms_err *err)
{
    ms_sim *s = calloc(1, sizeof *s);
    if (!s) {
        ms_err_set(err, MS_ERR_NOMEM, "out of memory for a simulation");
        return NULL;
    }
    ms_config_defaults(&s->cfg);
    return s;
}

const ms_model *ms_sim_model(const ms_sim *sim)
{
    return sim && sim->built ? &sim->model : NULL;
}

const ms_config *ms_sim_config(const ms_sim *sim)
{
    return sim ? &sim->cfg : NULL;
}

int ms_sim_create_default(ms_sim **out, ms_err *err)
{
    if (!out)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_create_default: NULL output pointer");
    *out = sim_new(err);
    if (!*out)
        return MS_ERR_NOMEM;
    ms_err_clear(err);
    return MS_OK;
}

int ms_sim_create_from_file(ms_sim **out, const char *path, ms_err *err)
{
    if (!out || !path)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_create_from_file: NULL argument");
    *out = NULL;
    ms_sim *s = sim_new(err);
    if (!s)
        return MS_ERR_NOMEM;
    int rc = ms_config_load(&s->cfg, path, err);
    if (rc < 0) {
        free(s);
        return rc;
    }
    *out = s;
    return MS_OK;
}

int ms_sim_create_from_checkpoint(ms_sim **out, const char *path, ms_err *err)
{
    if (!out || !path)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_create_from_checkpoint: NULL argument");
    *out = NULL;
    ms_sim *s = sim_new(err);
    if (!s)
        return MS_ERR_NOMEM;
    int rc = ms_checkpoint_read_config(path, &s->cfg, NULL, 0, err);
    if (rc >= 0)
        rc = ms_config_validate(&s->cfg, err);
    if (rc >= 0 && (rc = ms_model_init_unseeded(&s->model, &s->cfg, err)) >= 0) {
        s->built = 1;
        rc = ms_checkpoint_load(&s->model, path, err);
    }
    if (rc < 0) {
        ms_sim_free(&s);
        return rc;
    }
    *out = s;
    ms_err_clear(err);
    return MS_OK;
}

int ms_sim_set(ms_sim *sim, const char *key, const char *value, ms_err *err)
{
    if (!sim)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_set: NULL simulation");
    ms_config c = sim->cfg;
    int rc = ms_config_set_value(&c, key, value, "ms_sim_set", err);
    if (rc < 0 || !sim->built) {
        if (rc >= 0)
            sim->cfg = c;
        return rc;
    }
    /* built: only the late keys may differ */
    size_t n;
    const ms_config_entry *e = ms_config_entries(&n);
    for (size_t k = 0; k < n; ++k) {
        char a[512], b[512], name[128];
        ms_config_format_value(&sim->cfg, &e[k], a, sizeof a);
        ms_config_format_value(&c, &e[k], b, sizeof b);
        if (strcmp(a, b) == 0)
            continue;
        snprintf(name, sizeof name, "%s.%s", e[k].section, e[k].key);
        int late = 0;
        for (size_t q = 0; q < sizeof late_keys / sizeof late_keys[0]; ++q)
            late |= strcmp(name, late_keys[q]) == 0;
        if (!late)
            return ms_err_set(err, MS_ERR_ARG,
                              "ms_sim_set: [%s] %s cannot change once the model is built "
                              "(ms_sim_init); only time.t_end, time.max_steps, "
                              "output.checkpoint_interval and output.dir can",
                              e[k].section, e[k].key);
    }
    if ((rc = ms_config_validate(&c, err)) < 0)
        return rc;
    sim->cfg = c;
    sim->model.cfg = c;
    return MS_OK;
}

int ms_sim_get(const ms_sim *sim, const char *key, char *buf, size_t n, ms_err *err)
{
    if (!sim || !key || !buf || n == 0)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_get: NULL argument or empty buffer");
    buf[0] = '\0';
    const char *dot = strchr(key, '.');
    char section[64];
    const ms_config_entry *e = NULL;
    if (dot && (size_t)(dot - key) < sizeof section) {
        snprintf(section, sizeof section, "%.*s", (int)(dot - key), key);
        e = ms_config_find(section, dot + 1);
    }
    if (!e) { /* the setter's message, with its suggestion, on a scratch copy */
        ms_config scratch = sim->cfg;
        int rc = ms_config_set_value(&scratch, key, "", "ms_sim_get", err);
        return rc < 0 ? rc
                      : ms_err_set(err, MS_ERR_PARSE, "ms_sim_get: unknown key %s "
                                                      "(expected section.key, no spaces)",
                                   key);
    }
    ms_config_format_value(&sim->cfg, e, buf, n);
    ms_err_clear(err);
    return MS_OK;
}

int ms_sim_load_config(ms_sim *sim, const char *path, ms_err *err)
{
    if (!sim || !path)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_load_config: NULL argument");
    if (sim->built)
        return ms_err_set(err, MS_ERR_ARG,
                          "ms_sim_load_config: the model is already built (ms_sim_init): "
                          "load the file before");
    return ms_config_load(&sim->cfg, path, err);
}

int ms_sim_init(ms_sim *sim, ms_err *err)
{
    if (!sim)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_init: NULL simulation");
    if (sim->built)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_init: the model is already built");
    MS_TRY(ms_config_validate(&sim->cfg, err));
    MS_TRY(ms_model_init(&sim->model, &sim->cfg, err));
    sim->built = 1;
    ms_err_clear(err);
    return MS_OK;
}

int ms_sim_is_built(const ms_sim *sim)
{
    return sim && sim->built;
}

/* the model of a built sim, or an error naming the function */
static int need_built(const ms_sim *sim, const char *fn, ms_err *err)
{
    if (!sim)
        return ms_err_set(err, MS_ERR_ARG, "%s: NULL simulation", fn);
    if (!sim->built)
        return ms_err_set(err, MS_ERR_ARG,
                          "%s: the simulation is not built (call ms_sim_init first)", fn);
    return MS_OK;
}

int ms_sim_step(ms_sim *sim, int n_steps, ms_err *err)
{
    MS_TRY(need_built(sim, "ms_sim_step", err));
    if (n_steps < 0)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_step: n_steps = %d must be >= 0", n_steps);
    for (int k = 0; k < n_steps; ++k)
        MS_TRY(ms_model_step(&sim->model, sim->cfg.time.dt, err));
    ms_err_clear(err);
    return MS_OK;
}

void ms_sim_on_step(ms_sim *sim, ms_sim_step_fn fn, void *user)
{
    if (!sim)
        return;
    sim->on_step = fn;
    sim->on_step_user = user;
}

static void step_trampoline(const ms_model *m, double dt, double seconds, void *user)
{
    (void)m;
    const ms_sim *sim = user;
    if (sim->on_step)
        sim->on_step(sim, dt, seconds, sim->on_step_user);
}

int ms_sim_run(ms_sim *sim, const char *dir, ms_err *err)
{
    MS_TRY(need_built(sim, "ms_sim_run", err));
    if (!dir || !dir[0])
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_run: no output directory");
    if (sim->ran)
        return ms_err_set(err, MS_ERR_ARG,
                          "ms_sim_run: this simulation has run already; continue it from its "
                          "checkpoint (ms_sim_create_from_checkpoint)");
    ms_model *m = &sim->model;
    /* a checkpoint without a run behind it (ms_sim_write_checkpoint before
     * any run) has no outputs to continue: start a new run directory */
    if (m->restarted && m->frames == 0)
        m->restarted = 0;
    /* as `run --restart`: a checkpoint interval given now starts from here */
    if (m->restarted && sim->cfg.output.checkpoint_interval > 0 && !(m->next_ckpt > m->t))
        m->next_ckpt = m->t + sim->cfg.output.checkpoint_interval;
    m->stop = NULL;
    m->on_step = sim->on_step ? step_trampoline : NULL;
    m->on_step_user = sim;
    sim->ran = 1;
    int rc = ms_model_run(m, dir, 1, err);
    m->on_step = NULL;
    m->on_step_user = NULL;
    if (rc >= 0)
        ms_err_clear(err);
    return rc < 0 ? rc : MS_OK;
}

/* ---- observables ----------------------------------------------------------- */

double ms_sim_time(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.t : NAN;
}

long ms_sim_steps(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.step : -1;
}

double ms_sim_dt(const ms_sim *sim)
{
    return sim ? sim->cfg.time.dt : NAN;
}

int ms_sim_cell_count(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.cells.n : -1;
}

double ms_sim_energy(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.surf.energy / (8 * M_PI) : NAN;
}

double ms_sim_area(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.surf.geom.area : NAN;
}

double ms_sim_volume(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.surf.geom.volume : NAN;
}

double ms_sim_reduced_volume(const ms_sim *sim)
{
    return sim && sim->built
               ? ms_reduced_volume(sim->model.surf.geom.area, sim->model.surf.geom.volume)
               : NAN;
}

double ms_sim_lambda_area(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.surf.lambda_A : NAN;
}

double ms_sim_lambda_volume(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.surf.lambda_V : NAN;
}

/* Argument check of an array getter: MS_OK or MS_ERR_ARG. */
static int check_out(const ms_sim *sim, const void *out, int cap)
{
    if (!sim || !sim->built || cap < 0 || (!out && cap > 0))
        return MS_ERR_ARG;
    return MS_OK;
}

static int min_int(int a, int b)
{
    return a < b ? a : b;
}

/* copy n rows of ncomp doubles (min(n, cap) of them) */
static int copy_doubles(double *out, int cap, const double *src, int n, int ncomp)
{
    int k = min_int(n, cap);
    if (k > 0)
        memcpy(out, src, (size_t)k * (size_t)ncomp * sizeof(double));
    return n;
}

int ms_sim_neighbour_counts(const ms_sim *sim, int *out, int cap)
{
    MS_TRY(check_out(sim, out, cap));
    const ms_cells *c = &sim->model.cells;
    for (int i = 0, k = min_int(c->n, cap); i < k; ++i)
        out[i] = c->cell[i].n_neigh;
    return c->n;
}

int ms_sim_cell_centres(const ms_sim *sim, double *out, int cap)
{
    MS_TRY(check_out(sim, out, cap));
    const ms_cells *c = &sim->model.cells;
    for (int i = 0, k = min_int(c->n, cap); i < k; ++i)
        memcpy(out + 3 * i, c->cell[i].com, 3 * sizeof(double));
    return c->n;
}

int ms_sim_cell_areas(const ms_sim *sim, double *out, int cap)
{
    MS_TRY(check_out(sim, out, cap));
    const ms_cells *c = &sim->model.cells;
    for (int i = 0, k = min_int(c->n, cap); i < k; ++i)
        out[i] = c->cell[i].mass;
    return c->n;
}

/* ---- fields ---------------------------------------------------------------- */

int ms_sim_surface_vertex_count(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.surf.mesh.nv : -1;
}

int ms_sim_surface_face_count(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.surf.mesh.nf : -1;
}

int ms_sim_surface_positions(const ms_sim *sim, double *out, int cap)
{
    MS_TRY(check_out(sim, out, cap));
    const ms_mesh *m = &sim->model.surf.mesh;
    return copy_doubles(out, cap, m->x, m->nv, 3);
}

int ms_sim_surface_faces(const ms_sim *sim, int *out, int cap)
{
    MS_TRY(check_out(sim, out, cap));
    const ms_mesh *m = &sim->model.surf.mesh;
    int k = min_int(m->nf, cap);
    if (k > 0)
        memcpy(out, m->f, (size_t)k * 3 * sizeof(int));
    return m->nf;
}

int ms_sim_surface_mean_curvature(const ms_sim *sim, double *out, int cap)
{
    MS_TRY(check_out(sim, out, cap));
    const ms_helfrich *h = &sim->model.surf;
    return copy_doubles(out, cap, h->geom.H, h->mesh.nv, 1);
}

int ms_sim_surface_kappa(const ms_sim *sim, double *out, int cap)
{
    MS_TRY(check_out(sim, out, cap));
    const ms_helfrich *h = &sim->model.surf;
    return copy_doubles(out, cap, h->kappa, h->mesh.nv, 1);
}

int ms_sim_fine_vertex_count(const ms_sim *sim)
{
    return sim && sim->built ? sim->model.fm.mesh.nv : -1;
}

int ms_sim_fine_positions(const ms_sim *sim, double *out, int cap)
{
    MS_TRY(check_out(sim, out, cap));
    const ms_mesh *m = &sim->model.fm.mesh;
    return copy_doubles(out, cap, m->x, m->nv, 3);
}

/* The two largest phi at every fine vertex (model.c), then the cell id
 * (ids != NULL) or the largest phi (phi != NULL) of the first k vertices. */
static int fine_fields(const ms_sim *sim, int *ids, double *phi, int cap)
{
    MS_TRY(check_out(sim, ids ? (const void *)ids : (const void *)phi, cap));
    const ms_model *m = &sim->model;
    const int nv = m->fm.mesh.nv, k = min_int(nv, cap);
    if (k == 0)
        return nv;
    double *p1 = malloc((size_t)nv * sizeof(double)), *p2 = malloc((size_t)nv * sizeof(double));
    int *c1 = malloc((size_t)nv * sizeof(int)), *c2 = malloc((size_t)nv * sizeof(int));
    int rc = nv;
    if (!p1 || !p2 || !c1 || !c2) {
        rc = MS_ERR_NOMEM;
    } else {
        ms_model_phi_top2(m, p1, c1, p2, c2);
        for (int v = 0; v < k; ++v) {
            if (ids)
                ids[v] = p1[v] > 0 ? c1[v] : -1;
            else
                phi[v] = p1[v];
        }
    }
    free(p1);
    free(p2);
    free(c1);
    free(c2);
    return rc;
}

int ms_sim_fine_cell_ids(const ms_sim *sim, int *out, int cap)
{
    if (!out && cap > 0)
        return MS_ERR_ARG;
    if (!out) { /* the count query */
        MS_TRY(check_out(sim, NULL, 0));
        return sim->model.fm.mesh.nv;
    }
    return fine_fields(sim, out, NULL, cap);
}

int ms_sim_fine_phi_max(const ms_sim *sim, double *out, int cap)
{
    if (!out && cap > 0)
        return MS_ERR_ARG;
    if (!out) {
        MS_TRY(check_out(sim, NULL, 0));
        return sim->model.fm.mesh.nv;
    }
    return fine_fields(sim, NULL, out, cap);
}

/* ---- outputs --------------------------------------------------------------- */

int ms_sim_write_surface_vtp(ms_sim *sim, const char *path, ms_err *err)
{
    MS_TRY(need_built(sim, "ms_sim_write_surface_vtp", err));
    if (!path)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_write_surface_vtp: NULL path");
    return ms_model_write_surface_vtp(&sim->model, path, err);
}

int ms_sim_write_cells_vtp(ms_sim *sim, const char *path, ms_err *err)
{
    MS_TRY(need_built(sim, "ms_sim_write_cells_vtp", err));
    if (!path)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_write_cells_vtp: NULL path");
    return ms_model_write_cells_vtp(&sim->model, path, err);
}

int ms_sim_write_png(ms_sim *sim, const char *path, ms_err *err)
{
    MS_TRY(need_built(sim, "ms_sim_write_png", err));
    if (!path)
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_write_png: NULL path");
    return ms_model_write_png(&sim->model, path, err);
}

int ms_sim_write_checkpoint(ms_sim *sim, const char *dir, ms_err *err)
{
    MS_TRY(need_built(sim, "ms_sim_write_checkpoint", err));
    if (!dir || !dir[0])
        return ms_err_set(err, MS_ERR_ARG, "ms_sim_write_checkpoint: no directory");
    MS_TRY(ms_mkdir_p(dir, err));
    MS_TRY(ms_checkpoint_write(&sim->model, dir, err));
    ms_model_reset_solvers(&sim->model);
    ms_err_clear(err);
    return MS_OK;
}

void ms_sim_free(ms_sim **sim)
{
    if (!sim || !*sim)
        return;
    if ((*sim)->built)
        ms_model_free(&(*sim)->model);
    free(*sim);
    *sim = NULL;
}
