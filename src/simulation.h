/*
 * A run of the surface model: start shapes, the time loop with its stop
 * criteria and adaptive step control, and the outputs of a run directory.
 *
 * Output directory layout (docs/output.md):
 *   series.csv        one row per step (or per series_interval)
 *   surface.pvd       ParaView collection of the frames
 *   surface_NNNNNN.vtp frames: point fields H, kappa, v_n, K
 *   final.vtp, final.off  the last accepted surface
 *   final.png         a picture of it coloured by the mean curvature
 *   summary.json      final scalars, written by the caller (ms_summary_write)
 *   checkpoint.h5     with opts.checkpoint (`run`): the state for --restart
 * A run that fails (NaN, inverted triangle, lost constraint, solver) writes
 * last_good.vtp / last_good.off with the last accepted surface and returns
 * the error with its diagnosis.
 */
#ifndef MS_SIMULATION_H
#define MS_SIMULATION_H

#include <signal.h>
#include <stdio.h>

#include "helfrich.h"

/* The state of the relaxation loop besides the surface (ms_helfrich): the
 * adaptive step controller and the output schedule.  With the surface it
 * determines the continuation completely, so a surface checkpoint stores
 * both (checkpoint.h, docs/checkpoint.md) and a run continued from it
 * repeats the uninterrupted one bitwise. */
typedef struct ms_relax_state {
    double dt;             /* current step of the controller (before t_end cuts it) */
    int good;              /* accepted steps in a row since dt last changed */
    long rejected;         /* steps undone and retried with dt/2 so far */
    int converged;         /* the equilibrium criterion was met: nothing more to do */
    double next_frame, next_row, next_ckpt; /* times of the next frame, row, checkpoint */
    int frames, frame_cap; /* surface_NNNNNN.vtp frames written so far */
    double *frame_t;       /* [frames] their times (to rebuild surface.pvd) */
    long series_bytes;     /* length of series.csv at the last checkpoint */
    int restarted;         /* loaded from a checkpoint: ms_relax continues it */
} ms_relax_state;

/* Free frame_t (the state stays usable as an empty one). */
void ms_relax_state_free(ms_relax_state *s);

/* Writes a checkpoint of (h, s) (ms_relax_opts.checkpoint); MS_OK or an
 * error. */
typedef int (*ms_relax_checkpoint_fn)(const ms_helfrich *h, const ms_relax_state *s,
                                      void *user, ms_err *err);

typedef struct ms_relax_opts {
    double dt;             /* (initial) time step */
    double t_end;          /* stop at this time */
    long max_steps;        /* hard cap on steps */
    int stop_at_equilibrium;
    double energy_rtol;    /* relaxed: |dF/dt| / F below this ... */
    double vmax_tol;       /* ... and max |v_n| below this, after the ramp */
    int adaptive;          /* 1: double dt after 10 clean steps, halve on failure */
    double dt_max, dt_min; /* adaptive bounds */
    double frame_interval; /* time between frames; 0: final only; < 0: none */
    const double *frame_times; /* borrowed, increasing: extra frames, each at the first
                                  step whose time reaches it (frame_interval >= 0) */
    int n_frame_times;
    int verbose;           /* one diagnostic line per step on stderr (instead of the
                              progress line every 2 s) */
    double series_interval;/* time between series rows; 0: every step */
    const char *outdir;    /* NULL: write nothing */
    int quiet;             /* no progress lines on stderr */
    /* checkpoints (all optional; `morphosurf run` sets them, shape and
     * diagram do not): with checkpoint set and outdir, a checkpoint every
     * checkpoint_interval (0: none but the one at the end), at the end and
     * when *stop becomes nonzero; after each the surface's factorisation is
     * dropped (ms_helfrich_reset_solver), as after loading one */
    double checkpoint_interval;
    ms_relax_checkpoint_fn checkpoint;
    void *checkpoint_user;
    const volatile sig_atomic_t *stop; /* borrowed: nonzero -> finish the step, stop */
    ms_relax_state *state; /* borrowed, in/out; NULL: a private fresh state.  With
                              state->restarted the run continues it: series.csv is cut
                              back to series_bytes and appended to, surface.pvd rebuilt
                              from frame_t, no start row or frame */
} ms_relax_opts;

typedef struct ms_relax_result {
    double energy_over_8pi; /* F/(8 pi), kappa as set */
    double area, volume, reduced_volume, t, wall_seconds, dt;
    long steps, rejected;
    int converged;          /* reached the equilibrium criterion */
    int interrupted;        /* stopped by *opts.stop before t_end/max_steps/equilibrium */
} ms_relax_result;

/* Default options (documented values in docs/config.md). */
void ms_relax_opts_default(ms_relax_opts *o);

/* Start shape: icosphere of the given level stretched along z by
 * (1 + perturbation) (branch 0, prolate) or squashed by (1 - perturbation)
 * (branch 1, oblate), then scaled to the area 4 pi radius^2. */
int ms_start_shape(ms_mesh *m, int level, double radius, int branch, double perturbation,
                   ms_err *err);

/* Run the flow in h until t_end, max_steps, equilibrium or *o->stop.  On a
 * numerical failure the last good state is kept in h (and written, if
 * outdir). */
int ms_relax(ms_helfrich *h, const ms_relax_opts *o, ms_relax_result *r, ms_err *err);

/* The size of the next step of a run to t_end with steps of dt, at time t:
 * dt, or the time left when that is shorter -- unless it falls short of dt
 * only by the rounding of t (t_end a multiple of dt).  Such a last step of
 * dt (1 - 1e-15) would compute the same state with a matrix of another dt,
 * and the solvers would factorise afresh for it (surface: 40 ms at level 4;
 * cells on the LU path: every cell). */
double ms_next_step(double dt, double t, double t_end);

/* Continuation step: ramp the volume target from the current volume to the
 * reduced volume vr (at the current area target) over ramp_time starting
 * now, then relax with the options o for at most t_budget after the ramp
 * (o->t_end is ignored). */
int ms_relax_to(ms_helfrich *h, double vr, double ramp_time, double t_budget,
                const ms_relax_opts *o, ms_relax_result *r, ms_err *err);

/* Shape class from the gyration tensor (eigenvalues g1 <= g2 <= g3):
 * "prolate" if g2 - g1 < g3 - g2 (the two small axes alike), else "oblate"
 * ("sphere" if all equal); axisymmetry_defect = min(g2-g1, g3-g2)/(g3-g1)
 * is 0 for an axisymmetric shape; axis_ratio = sqrt(g3/g2) (prolate) or
 * sqrt(g1/g2) (oblate). */
typedef struct ms_shape_info {
    const char *label;
    double axisymmetry_defect, axis_ratio;
} ms_shape_info;
void ms_shape_classify(const ms_helfrich *h, ms_shape_info *s);

/* Write the surface of h as .vtp with its fields. */
int ms_surface_write_vtp(const ms_helfrich *h, const char *path, ms_err *err);

/* A picture of the surface coloured by H (PNG, no display needed). */
int ms_surface_write_png(const ms_helfrich *h, const char *path, ms_err *err);

/* Create directory path (and parents) if missing. */
int ms_mkdir_p(const char *path, ms_err *err);

#endif
