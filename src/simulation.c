/*
 * The time loop of a surface run (see simulation.h).
 *
 * Equilibrium criterion, checked after the volume ramp has ended:
 *   |F^{n+1} - F^n| / (dt F^n) < energy_rtol  and  max_i |v_n,i| < vmax_tol.
 * Adaptive step control (opt-in): a step that fails (solver, NaN, flipped
 * triangle, constraint) or, after the ramp, raises the energy by more than
 * 1e-6 relative is undone and retried with dt/2; after 10 accepted steps in
 * a row dt is doubled, up to dt_max.  Energy rises are tolerated at the
 * initial dt: the tangential mesh motion of the scheme is not proportional
 * to dt, so tiny changes of the discrete energy by mesh redistribution do
 * not vanish as dt -> 0.  dt changes in factors of two so that the factorisation of the
 * surface system (which depends on dt) is reused for long stretches.
 *
 * Checkpoints and restarts (`morphosurf run`, docs/checkpoint.md): the
 * controller (dt, the count of clean steps, rejections, convergence) and
 * the output schedule live in an ms_relax_state, which the caller's
 * checkpoint writer stores with the surface.  A checkpoint is taken after
 * the step's row and frame, when t reaches the next multiple of
 * checkpoint_interval (not at the last step: the one at the end replaces
 * it), at the end and on *stop; after each the factorisation is dropped,
 * as a loaded run has none, so that a run continued from a scheduled
 * checkpoint repeats the uninterrupted one bitwise.
 */
#include "simulation.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "meshio.h"
#include "render.h"
#include "status.h"

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

void ms_relax_opts_default(ms_relax_opts *o)
{
    memset(o, 0, sizeof *o);
    o->dt = 1e-3;
    o->t_end = 50;
    o->max_steps = 1000000;
    o->stop_at_equilibrium = 1;
    o->energy_rtol = 1e-6;
    o->vmax_tol = 1e-3;
    o->adaptive = 0;
    o->dt_max = 0.1;
    o->dt_min = 1e-8;
    o->frame_interval = 1.0;
    o->series_interval = 0.0;
}

int ms_mkdir_p(const char *path, ms_err *err)
{
    char buf[4096];
    size_t n = strlen(path);
    if (n == 0 || n >= sizeof buf)
        return ms_err_set(err, MS_ERR_ARG, "output directory name is empty or too long");
    memcpy(buf, path, n + 1);
    for (size_t i = 1; i <= n; ++i) {
        if (buf[i] == '/' || buf[i] == '\0') {
            char c = buf[i];
            buf[i] = '\0';
            if (mkdir(buf, 0777) != 0 && errno != EEXIST)
                return ms_err_set(err, MS_ERR_IO, "cannot create directory %s: %s", buf,
                                  strerror(errno));
            buf[i] = c;
        }
    }
    struct stat st;
    if (stat(path, &st) != 0 || !S_ISDIR(st.st_mode))
        return ms_err_set(err, MS_ERR_IO, "%s exists and is not a directory", path);
    return MS_OK;
}

int ms_start_shape(ms_mesh *m, int level, double radius, int branch, double perturbation,
                   ms_err *err)
{
    if (!(perturbation >= 0 && perturbation < 0.5))
        return ms_err_set(err, MS_ERR_ARG, "perturbation %g must be in [0, 0.5)", perturbation);
    MS_TRY(ms_mesh_icosphere(m, level, radius, err));
    double f = branch == 1 ? 1 - perturbation : 1 + perturbation;
    for (int i = 0; i < m->nv; ++i)
        m->x[3 * i + 2] *= f;
    double s = sqrt(4 * M_PI * radius * radius / ms_mesh_area(m));
    for (int i = 0; i < 3 * m->nv; ++i)
        m->x[i] *= s;
    return MS_OK;
}

int ms_surface_write_vtp(const ms_helfrich *h, const char *path, ms_err *err)
{
    ms_field pf[5] = {{"H", 1, h->geom.H},
                      {"kappa", 1, h->kappa},
                      {"v_n", 1, h->vn},
                      {"K", 1, h->geom.K},
                      {"normal", 3, h->geom.normal}};
    return ms_vtp_write(path, &h->mesh, pf, 5, NULL, 0, NULL, 0, NULL, 0, err);
}

void ms_shape_classify(const ms_helfrich *h, ms_shape_info *s)
{
    double c[3], e[3], v[9];
    ms_geom_gyration(&h->geom, &h->mesh, c, e, v);
    double span = e[2] - e[0];
    if (span <= 1e-9 * e[2]) {
        s->label = "sphere";
        s->axisymmetry_defect = 0;
        s->axis_ratio = 1;
        return;
    }
    int prolate = (e[1] - e[0]) < (e[2] - e[1]);
    s->label = prolate ? "prolate" : "oblate";
    s->axisymmetry_defect = fmin(e[1] - e[0], e[2] - e[1]) / span;
    s->axis_ratio = prolate ? sqrt(e[2] / e[1]) : sqrt(e[0] / e[1]);
}

int ms_surface_write_png(const ms_helfrich *h, const char *path, ms_err *err)
{
    ms_render_opts ro;
    ms_render_opts_default(&ro);
    ro.field_name = "mean curvature H";
    ro.colormap = MS_CMAP_SEQUENTIAL;
    char title[128];
    snprintf(title, sizeof title, "t = %.4g   F/8pi = %.6f   V_r = %.4f", h->t,
             h->energy / (8 * M_PI), ms_reduced_volume(h->geom.area, h->geom.volume));
    ro.title = title;
    return ms_render_png(path, &h->mesh, h->geom.H, NULL, &ro, err);
}

static int path_join(char *buf, size_t n, const char *dir, const char *file, ms_err *err)
{
    int k = snprintf(buf, n, "%s/%s", dir, file);
    if (k < 0 || (size_t)k >= n)
        return ms_err_set(err, MS_ERR_ARG, "output path too long: %s/%s", dir, file);
    return MS_OK;
}

static int write_last_good(const ms_helfrich *h, const char *dir)
{
    char p[4200];
    ms_err e;
    if (path_join(p, sizeof p, dir, "last_good.vtp", &e) < 0)
        return -1;
    ms_surface_write_vtp(h, p, &e);
    if (path_join(p, sizeof p, dir, "last_good.off", &e) < 0)
        return -1;
    return ms_mesh_write_off(p, &h->mesh, &e);
}

typedef struct run_out {
    FILE *series;
    ms_pvd pvd;
} run_out;

void ms_relax_state_free(ms_relax_state *s)
{
    free(s->frame_t);
    s->frame_t = NULL;
    s->frames = s->frame_cap = 0;
}

static int write_frame(ms_helfrich *h, const ms_relax_opts *o, run_out *out, ms_relax_state *st,
                       ms_err *err)
{
    char name[64], p[4200];
    if (st->frames == st->frame_cap) {
        int cap = st->frame_cap ? 2 * st->frame_cap : 16;
        double *q = realloc(st->frame_t, (size_t)cap * sizeof(double));
        if (!q)
            return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the frame list");
        st->frame_t = q;
        st->frame_cap = cap;
    }
    snprintf(name, sizeof name, "surface_%06d.vtp", st->frames);
    MS_TRY(path_join(p, sizeof p, o->outdir, name, err));
    MS_TRY(ms_surface_write_vtp(h, p, err));
    MS_TRY(ms_pvd_add(&out->pvd, h->t, name, err));
    st->frame_t[st->frames++] = h->t;
    return MS_OK;
}

static int write_row(const ms_helfrich *h, double dt, FILE *fp, ms_err *err)
{
    double F = h->energy / (8 * M_PI);
    int k = fprintf(fp, "%ld,%.10g,%.6g,%.12g,%.15g,%.15g,%.12g,%.15g,%.10g,%.10g,%.6g,%d,%ld,%.4g\n",
                    h->step, h->t, dt, F, h->geom.area, h->geom.volume,
                    ms_reduced_volume(h->geom.area, h->geom.volume),
                    ms_helfrich_volume_target(h, h->t), h->lambda_A, h->lambda_V,
                    ms_helfrich_vmax(h), h->gmres_iters, h->n_factor, h->geom.max_aspect);
    if (k < 0)
        return ms_err_set(err, MS_ERR_IO, "cannot write series.csv: %s", strerror(errno));
    return MS_OK;
}

/* series.csv: new with its header and the start row, or (restart) cut back
 * to its length at the checkpoint and opened for appending */
static int open_series(const ms_helfrich *h, const ms_relax_opts *o, const ms_relax_state *st,
                       run_out *out, ms_err *err)
{
    char p[4200];
    MS_TRY(path_join(p, sizeof p, o->outdir, "series.csv", err));
    if (st->restarted) {
        struct stat sb;
        if (stat(p, &sb) != 0)
            return ms_err_set(err, MS_ERR_IO, "cannot continue %s: %s", p, strerror(errno));
        if ((long long)sb.st_size < (long long)st->series_bytes)
            return ms_err_set(err, MS_ERR_IO,
                              "cannot continue %s: %lld bytes, shorter than at the checkpoint "
                              "(%ld bytes)",
                              p, (long long)sb.st_size, st->series_bytes);
        if (truncate(p, (off_t)st->series_bytes) != 0)
            return ms_err_set(err, MS_ERR_IO, "cannot truncate %s: %s", p, strerror(errno));
        if (!(out->series = fopen(p, "a")))
            return ms_err_set(err, MS_ERR_IO, "cannot open %s: %s", p, strerror(errno));
        return MS_OK;
    }
    out->series = fopen(p, "w");
    if (!out->series)
        return ms_err_set(err, MS_ERR_IO, "cannot create %s: %s", p, strerror(errno));
    fprintf(out->series, "step,time,dt,energy_over_8pi,area,volume,reduced_volume,"
                         "volume_target,lambda_A,lambda_V,vmax,gmres_iters,factorisations,max_aspect\n");
    return write_row(h, o->dt, out->series, err);
}

static int open_outputs(ms_helfrich *h, const ms_relax_opts *o, run_out *out, ms_relax_state *st,
                        ms_err *err)
{
    memset(out, 0, sizeof *out);
    if (!o->outdir)
        return MS_OK;
    MS_TRY(ms_mkdir_p(o->outdir, err));
    MS_TRY(open_series(h, o, st, out, err));
    if (o->frame_interval >= 0) {
        char p[4200];
        MS_TRY(path_join(p, sizeof p, o->outdir, "surface.pvd", err));
        MS_TRY(ms_pvd_init(&out->pvd, p, err));
        if (st->restarted) { /* the collection of the frames before the checkpoint */
            for (int k = 0; k < st->frames; ++k) {
                char name[64];
                snprintf(name, sizeof name, "surface_%06d.vtp", k);
                MS_TRY(ms_pvd_add(&out->pvd, st->frame_t[k], name, err));
            }
        } else if (o->frame_interval > 0) {
            MS_TRY(write_frame(h, o, out, st, err));
        }
    }
    return MS_OK;
}

static void close_outputs(run_out *out)
{
    if (out->series)
        fclose(out->series);
    ms_pvd_free(&out->pvd);
}

/* A checkpoint of the current state: series.csv synced and its length
 * recorded, the caller's writer, then the surface's factorisation dropped
 * (with its symbolic analysis, which UMFPACK computes from the values), as
 * a run loaded from this checkpoint starts without one: both runs then
 * factorise at the same step and stay bitwise equal. */
static int relax_checkpoint(ms_helfrich *h, const ms_relax_opts *o, run_out *out,
                            ms_relax_state *st, ms_err *err)
{
    if (out->series) {
        struct stat sb;
        if (fflush(out->series) != 0 || fsync(fileno(out->series)) != 0 ||
            fstat(fileno(out->series), &sb) != 0)
            return ms_err_set(err, MS_ERR_IO, "cannot write %s/series.csv: %s", o->outdir,
                              strerror(errno));
        st->series_bytes = (long)sb.st_size;
    }
    MS_TRY(o->checkpoint(h, st, o->checkpoint_user, err));
    ms_helfrich_reset_solver(h);
    ms_lu_free(&h->lu);
    return MS_OK;
}

double ms_next_step(double dt, double t, double t_end)
{
    const double left = t_end - t;
    return left < dt * (1 - 1e-9) ? left : dt;
}

int ms_relax(ms_helfrich *h, const ms_relax_opts *o, ms_relax_result *r, ms_err *err)
{
    memset(r, 0, sizeof *r);
    if (!(o->dt > 0) || !(o->t_end > 0) || o->max_steps < 1)
        return ms_err_set(err, MS_ERR_ARG, "invalid time stepping (dt %g, t_end %g, max_steps %ld)",
                          o->dt, o->t_end, o->max_steps);
    const int n3 = 3 * h->mesh.nv;
    double *xsave = malloc((size_t)n3 * sizeof(double));
    double *vsave = malloc((size_t)h->mesh.nv * 2 * sizeof(double));
    if (!xsave || !vsave) {
        free(xsave);
        free(vsave);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the run");
    }
    ms_relax_state local = {0}, *st = o->state ? o->state : &local;
    if (!st->restarted) { /* a fresh run: the controller and the schedule start here */
        ms_relax_state_free(st);
        memset(st, 0, sizeof *st);
        st->dt = o->dt;
        st->next_frame = h->t + o->frame_interval;
        st->next_row = h->t + o->series_interval;
        st->next_ckpt = h->t + o->checkpoint_interval;
    }
    const int ckpts = o->checkpoint && o->outdir;
    run_out out;
    int rc = open_outputs(h, o, &out, st, err);
    double t0 = wall(), last_print = t0;
#define RELAX_GOES_ON (h->t < o->t_end * (1 - 1e-12) && h->step < o->max_steps && !st->converged)
#define RELAX_STOPPED (o->stop && *o->stop)
    while (rc >= 0 && RELAX_GOES_ON && !RELAX_STOPPED) {
        double tstep = wall();
        double step_dt = ms_next_step(st->dt, h->t, o->t_end);
        double F0 = h->energy, t_before = h->t, lA = h->lambda_A, lV = h->lambda_V;
        long step_before = h->step;
        if (o->adaptive) {
            memcpy(xsave, h->mesh.x, (size_t)n3 * sizeof(double));
            memcpy(vsave, h->vn, (size_t)h->mesh.nv * sizeof(double));
            memcpy(vsave + h->mesh.nv, h->H, (size_t)h->mesh.nv * sizeof(double));
        }
        ms_err serr;
        int src = ms_helfrich_step(h, step_dt, &serr);
        int after_ramp = t_before >= h->opts.ramp_start + h->opts.ramp_time;
        /* an energy rise of more than 1e-6 at fixed targets is the explicit
         * cubic term going unstable at too large a step: undo and halve
         * (down to the initial dt, below which it is accepted: the
         * tangential mesh motion can change the discrete energy slightly
         * at any dt) */
        int spike = o->adaptive && src == MS_OK && after_ramp && step_dt > o->dt &&
                    h->energy > F0 * (1 + 1e-6);
        if (spike) {
            memcpy(h->mesh.x, xsave, (size_t)n3 * sizeof(double));
            memcpy(h->vn, vsave, (size_t)h->mesh.nv * sizeof(double));
            memcpy(h->H, vsave + h->mesh.nv, (size_t)h->mesh.nv * sizeof(double));
            ms_geom_refresh(&h->geom, &h->mesh, NULL);
            h->t = t_before;
            h->step = step_before;
            h->energy = F0;
            h->lambda_A = lA;
            h->lambda_V = lV;
        }
        if (o->adaptive && (src == MS_ERR_NUMERIC || src == MS_ERR_SOLVE || spike)) {
            /* the state is at t^n again: retry with dt/2 */
            st->rejected++;
            st->good = 0;
            st->dt *= 0.5;
            if (st->dt < o->dt_min) {
                rc = ms_err_set(err, src < 0 ? src : MS_ERR_NUMERIC,
                                "time step fell below %g at t = %g: %s", o->dt_min, h->t,
                                src < 0 ? serr.msg : "energy rises at every step size");
                break;
            }
            continue;
        }
        if (src < 0) {
            rc = src;
            if (err)
                *err = serr;
            break;
        }
        if (o->adaptive && ++st->good >= 10 && st->dt * 2 <= o->dt_max) {
            st->dt *= 2;
            st->good = 0;
        }
        /* outputs */
        if (out.series && (o->series_interval <= 0 || h->t >= st->next_row - 1e-12)) {
            rc = write_row(h, step_dt, out.series, err);
            st->next_row += o->series_interval;
        }
        int chosen = 0; /* a chosen frame time in (t - step_dt, t] */
        for (int k = 0; k < o->n_frame_times; ++k)
            chosen |= o->frame_times[k] > h->t - step_dt + 1e-12 &&
                      o->frame_times[k] <= h->t + 1e-12;
        const int interval_due = o->frame_interval > 0 && h->t >= st->next_frame - 1e-12;
        if (rc >= 0 && o->outdir && o->frame_interval >= 0 && (interval_due || chosen)) {
            rc = write_frame(h, o, &out, st, err);
            while (o->frame_interval > 0 && st->next_frame <= h->t + 1e-12)
                st->next_frame += o->frame_interval;
        }
        double tw = wall();
        if (o->verbose) {
            fprintf(stderr,
                    "step=%ld t=%.10g dt=%.6g F/8pi=%.10g V_r=%.8f lambda_A=%.6g lambda_V=%.6g "
                    "vmax=%.3e gmres=%d factorisations=%ld wall=%.4f\n",
                    h->step, h->t, step_dt, h->energy / (8 * M_PI),
                    ms_reduced_volume(h->geom.area, h->geom.volume), h->lambda_A, h->lambda_V,
                    ms_helfrich_vmax(h), h->gmres_iters, h->n_factor, tw - tstep);
        } else if (!o->quiet && tw - last_print > 2.0) {
            fprintf(stderr, "  step %ld  t = %.4g  dt = %.3g  F/8pi = %.8f  V_r = %.6f  vmax = %.2e\n",
                    h->step, h->t, step_dt, h->energy / (8 * M_PI),
                    ms_reduced_volume(h->geom.area, h->geom.volume), ms_helfrich_vmax(h));
            last_print = tw;
        }
        /* equilibrium (ends the loop) */
        if (o->stop_at_equilibrium && after_ramp) {
            double rate = fabs(h->energy - F0) / (step_dt * F0);
            if (rate < o->energy_rtol && ms_helfrich_vmax(h) < o->vmax_tol)
                st->converged = 1;
        }
        /* periodic checkpoints (the schedule advances first, so that the
         * stored one is the continuation's); at the last step the one at
         * the end, below, takes its place */
        if (rc >= 0 && ckpts && o->checkpoint_interval > 0 && h->t >= st->next_ckpt - 1e-12) {
            while (st->next_ckpt <= h->t + 1e-12)
                st->next_ckpt += o->checkpoint_interval;
            if (RELAX_GOES_ON && !RELAX_STOPPED)
                rc = relax_checkpoint(h, o, &out, st, err);
        }
    }
    r->interrupted = rc >= 0 && RELAX_STOPPED && RELAX_GOES_ON;
#undef RELAX_GOES_ON
#undef RELAX_STOPPED
    if (rc < 0 && o->outdir)
        write_last_good(h, o->outdir);
    if (out.series)
        fflush(out.series);
    /* the checkpoint at the end comes before the end frame, which is not on
     * the frame schedule: a continuation overwrites it and so writes the
     * same frames as the uninterrupted run */
    if (rc >= 0 && ckpts)
        rc = relax_checkpoint(h, o, &out, st, err);
    if (rc >= 0 && o->outdir) {
        char p[4200];
        if (o->frame_interval >= 0 &&
            (st->frames == 0 || o->frame_interval > 0 || st->frame_t[st->frames - 1] < h->t))
            rc = write_frame(h, o, &out, st, err);
        if (rc >= 0 && (rc = path_join(p, sizeof p, o->outdir, "final.vtp", err)) >= 0)
            rc = ms_surface_write_vtp(h, p, err);
        if (rc >= 0 && (rc = path_join(p, sizeof p, o->outdir, "final.off", err)) >= 0)
            rc = ms_mesh_write_off(p, &h->mesh, err);
        if (rc >= 0 && (rc = path_join(p, sizeof p, o->outdir, "final.png", err)) >= 0)
            rc = ms_surface_write_png(h, p, err);
    }
    close_outputs(&out);
    free(xsave);
    free(vsave);
    r->energy_over_8pi = h->energy / (8 * M_PI);
    r->area = h->geom.area;
    r->volume = h->geom.volume;
    r->reduced_volume = ms_reduced_volume(h->geom.area, h->geom.volume);
    r->t = h->t;
    r->steps = h->step;
    r->rejected = st->rejected;
    r->dt = st->dt;
    r->converged = st->converged;
    r->wall_seconds = wall() - t0;
    ms_relax_state_free(&local);
    return rc;
}

int ms_relax_to(ms_helfrich *h, double vr, double ramp_time, double t_budget,
                const ms_relax_opts *o, ms_relax_result *r, ms_err *err)
{
    if (!(vr > 0 && vr <= 1))
        return ms_err_set(err, MS_ERR_ARG, "reduced volume %g must be in (0, 1]", vr);
    double A = h->opts.area_target;
    h->opts.volume_start = h->geom.volume;
    h->opts.volume_end = vr * pow(A, 1.5) / (6 * sqrt(M_PI));
    h->opts.ramp_start = h->t;
    h->opts.ramp_time = ramp_time;
    ms_relax_opts oo = *o;
    oo.t_end = h->t + ramp_time + t_budget;
    return ms_relax(h, &oo, r, err);
}
