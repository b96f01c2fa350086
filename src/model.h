/*
 * The model of a `run` with cells: the surface, its fine mesh and the
 * cells, built from a configuration, stepped in time, with its outputs.
 *
 * With [surface] evolve = false the cells evolve on a fixed surface; with
 * evolve = true every step is the coupled two-scale step (model.c).
 *
 * Outputs in the run directory (docs/output.md):
 *   cells.pvd, cells_NNNNNN.vtp   fine mesh with the cells' fields (below)
 *   surface.pvd, surface_NNNNNN.vtp  the surface with H, kappa, nearest cell
 *   series.csv   per step: time, cell energy, neighbour histogram columns
 *   cells.csv    per frame and cell: centre, area, neighbour count
 */
#ifndef MS_MODEL_H
#define MS_MODEL_H

#include <signal.h>
#include <stdio.h>

#include "cells.h"
#include "config.h"
#include "helfrich.h"

typedef struct ms_model {
    ms_config cfg;
    ms_helfrich surf;
    ms_finemesh fm;
    ms_cells cells;
    double t;
    long step;
    double wall_seconds;
    double *prev_com;  /* [n][3] centres at the last series row */
    double prev_t;
    /* coupling */
    int *nearest;          /* [nv_surface] cell whose centre of mass is nearest */
    double *com;           /* [n][3] the cells' centres of mass, gathered for that search */
    double *kappa_raw;     /* [nv_surface] rigidity before smoothing */
    double *fine_prev;     /* [nv_macro][3] the macro vertices' positions before the surface
                              step (the first fine vertex ids) */
    double *fine_vel;      /* [nv_macro][3] their velocity over the step */
    ms_csr smooth;         /* M + s S on the surface pattern */
    int *smooth_slots;
    ms_lu smooth_lu;       /* the factors of an earlier step's M + s S (update_kappa) */
    ms_gmres_ws smooth_ws; /* GMRES preconditioned with them */
    int smooth_refactor;   /* 1: factorise M + s S at the next step */
    long smooth_factorisations;
    double smooth_time;    /* s, the smoothing pseudo time */
    /* output schedule of ms_model_run (kept in checkpoints, checkpoint.h) */
    double next_frame, next_row, next_ckpt; /* times of the next frame, row, checkpoint */
    double last_frame_t;   /* time of the last frame */
    int frames, frame_cap; /* frames written so far */
    double *frame_t;       /* [frames] their times (to rebuild the .pvd collections) */
    long series_bytes, cells_bytes; /* lengths of series.csv, cells.csv at the last checkpoint */
    int restarted;         /* loaded from a checkpoint: ms_model_run continues its outputs */
    int fine_interpolated; /* the fine positions are those of the surface's
                              (ms_finemesh_interpolate; after the first move):
                              the record of the last good state derives them */
    const volatile sig_atomic_t *stop; /* optional (borrowed): when *stop becomes nonzero,
                                          ms_model_run finishes the step, writes a checkpoint
                                          and the end outputs and returns MS_OK */
    int interrupted;       /* ms_model_run returned because of *stop */
    long n_split;          /* steps (or half steps) redone as two halves after the surface
                              step failed (ms_model_step) */
    double coupling_seconds; /* wall seconds of kappa from the neighbours (with its
                              smoothing) and of moving the fine mesh with the surface */
    double kappa_seconds;  /* the kappa part of coupling_seconds (nearest cells, kappa of
                              the neighbour counts, its smoothing solve); the rest of
                              coupling_seconds is the fine mesh following the surface */
    double surface_seconds; /* wall seconds of the surface steps (ms_helfrich_step, failed
                              attempts included), counted where coupling_seconds is */
    double prefactor_dt;   /* time step of the surface factorisation done ahead in the
                              cells' step (model.c, ms_helfrich_prefactor) */
    double io_seconds;     /* wall seconds of ms_model_run's outputs (rows, frames,
                              checkpoints, the in-memory record of the last good state;
                              the checkpoint at the end included) */
    double last_good_seconds; /* of which the record of the last good state */
    double checkpoint_seconds; /* of which the checkpoints (the one at the end included) */
    /* optional (borrowed): called by ms_model_run after every completed step
     * (and its outputs) with the step size and the wall seconds of
     * ms_model_step; for progress reports (`run --verbose`, ms_sim) */
    void (*on_step)(const struct ms_model *m, double dt, double seconds, void *user);
    void *on_step_user;
} ms_model;

/* Drop every factorisation kept as a preconditioner or for reuse (surface,
 * cells, kappa smoothing), so the next step factorises afresh; called after
 * every checkpoint is written and after one is loaded (checkpoint.h). */
void ms_model_reset_solvers(ms_model *m);

/* One step of the model: on a fixed surface the cell step; with a moving
 * surface the coupled step (neighbours -> kappa -> surface -> fine mesh ->
 * cells -> directions).  If the surface step fails, the step is done as
 * two halves, recursively up to MS_MODEL_MAX_SPLIT times (m->n_split
 * counts them); any other failure, or one that persists, is returned with
 * the state of the last completed (sub)step kept. */
int ms_model_step(ms_model *m, double dt, ms_err *err);
#define MS_MODEL_MAX_SPLIT 6

/* the rigidity's smoothing solve (update_kappa, model.c): GMRES to this
 * relative residual in at most this many iterations, and the iterations
 * after which the next step factorises afresh */
#define MS_MODEL_SMOOTH_RTOL 1e-13
#define MS_MODEL_SMOOTH_ITERS 30
#define MS_MODEL_SMOOTH_STALE 12

/* kappa(n) = k_fac (tanh(-|n - 6|) + 1) + k_lower */
double ms_kappa_of_neighbours(int n, double k_fac, double k_lower);

/* Normalised angular momentum of the cell centres over the interval since
 * the previous call, |sum c_i x dc_i| / sum |c_i| |dc_i| (1: rigid
 * rotation about one axis, ~0: no collective rotation); 0 if nothing
 * moved.  Updates the stored centres. */
double ms_model_angular_momentum(ms_model *m);

/* Build surface, fine mesh (refined until [cells] resolution points lie
 * across the interface) and the seeded cells.  Validates everything before
 * any heavy work; on error nothing is left to free. */
int ms_model_init(ms_model *m, const ms_config *c, ms_err *err);
/* The same without the cells (no Thomson points, no seeding, kappa the
 * configured constant): the model a checkpoint is loaded into
 * (ms_checkpoint_load replaces the cells, kappa, surface and fine mesh), so
 * that a restart does not first build a start it throws away.  Not to be
 * stepped before the load. */
int ms_model_init_unseeded(ms_model *m, const ms_config *c, ms_err *err);
void ms_model_free(ms_model *m);

/* Run until [time] t_end or max_steps (or *m->stop), writing the outputs
 * into outdir (progress lines on stderr unless quiet), a checkpoint every
 * [output] checkpoint_interval and at the end (checkpoint.h).
 * Frames: at the start, every [output] frame_interval, at every time of
 * [output] frame_times (at the first step whose time reaches it, within
 * 1e-12; one frame where both schedules meet) and at the end.  The
 * frame_times part needs no state of its own: the next one due is the
 * first time after m->t, so a restart continues it.  With
 * m->restarted the outputs of the checkpoint are continued: series.csv and
 * cells.csv are cut back to their length at the checkpoint and appended,
 * the .pvd collections rebuilt with the earlier frames.
 * On a numerical failure (MS_ERR_NUMERIC, MS_ERR_SOLVE) the state of the
 * last completed step, recorded in memory before every step
 * (ms_checkpoint_snap), is written as last_good.h5 (checkpoint layout; restartable when
 * copied to checkpoint.h5), and the state at the failure as
 * cells_failed.vtp for diagnosis; checkpoint.h5 stays the last periodic
 * one.  File errors (MS_ERR_IO) name the file. */
int ms_model_run(ms_model *m, const char *outdir, int quiet, ms_err *err);

/* Histogram of neighbour counts: hist[k] cells with k neighbours, k < 32
 * (larger counts in hist[31]). */
void ms_model_neighbour_histogram(const ms_model *m, int hist[32]);

/* A picture of the cells (coloured by cell, gaps grey) as PNG. */
int ms_model_write_png(ms_model *m, const char *path, ms_err *err);

/* The largest and the second largest phi_i at every fine vertex and their
 * cells: p1/c1 and p2/c2 ([nv_fine] each; -1 and cell -1 where no cell has
 * a support).  The cell at v is c1[v] where p1[v] > 0, else none. */
void ms_model_phi_top2(const ms_model *m, double *p1, int *c1, double *p2, int *c2);

/* Write the cells' fields on the fine mesh as .vtp: cell (phi > 0 there, else
 * -1), n_neigh (of that cell), phi_max / cell_max (largest phi_i and its
 * cell), phi_second / cell_second (the second largest: with the largest it
 * gives every phi_i wherever at most two cells overlap, enough for the
 * contours of the analysis). */
int ms_model_write_cells_vtp(ms_model *m, const char *path, ms_err *err);

/* Write the surface as .vtp: H, kappa, v_n, K, normal, nearest_cell (the
 * cell whose centre of mass is nearest), n_neigh (its neighbour count).
 * Updates m->nearest. */
int ms_model_write_surface_vtp(ms_model *m, const char *path, ms_err *err);

/* nearest[i] = the cell whose centre of mass is nearest to surface vertex i. */
void ms_model_nearest_cells(ms_model *m, int *nearest);

#endif
