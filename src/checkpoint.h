/*
 * Checkpoints of a run with cells: the complete state of an ms_model in one
 * HDF5 file, DIR/checkpoint.h5, from which `morphosurf run --restart DIR`
 * continues bitwise identically to the uninterrupted run.  Surface-only
 * runs ([cells] n = 0, ms_relax) have checkpoints of their own kind in the
 * same file and format (at the end of this header); the root attribute
 * `kind` says which ("cells" or "surface"; absent: cells).  The layout
 * (groups, datasets, shapes, types) is documented for h5py users in
 * docs/checkpoint.md; MS_CHECKPOINT_FORMAT is bumped whenever it changes.
 *
 * What is stored (everything that influences a later step):
 *   surface   positions, triangles (checked against the configuration),
 *             kappa, the BGN curvature H, v_n, the multipliers, the energy,
 *             the helfrich options (area and volume targets, ramp), t, step,
 *             and the three previous GMRES solutions of the surface step
 *             (its initial guesses, kept in ms_helfrich.work);
 *   fine mesh positions (its barycentric structure is rebuilt from the
 *             configuration, deterministically);
 *   cells     per cell its support (vid, hop), phi, mu, phi_old/mu_old/have_old,
 *             the lumped masses mloc/mold, e, centre, com, mass, mass0,
 *             n_neigh, its random stream, its solver counters; t, step;
 *   model     t, step, prev_com/prev_t (angular momentum column), and the
 *             output schedule of ms_model_run (next frame/row/checkpoint
 *             times, the frame times for the .pvd collections, the lengths
 *             of series.csv and cells.csv at the checkpoint);
 *   the effective configuration as INI text, the program version and the
 *   format version.
 * What is recomputed on loading: geometry caches (a pure function of the
 * positions), neighbour lists (from phi; n_neigh is checked against them),
 * the cells' matrices and patterns (from the supports), the interaction
 * sums, kappa_raw/nearest (recomputed at the start of every coupled step).
 * What is reset in BOTH runs (ms_model_reset_solvers, called right after
 * every checkpoint is written and after one is loaded): the UMFPACK
 * factorisations kept as GMRES preconditioners (surface, cells, kappa
 * smoothing) with their age and cost bookkeeping, so the continuing and
 * the restarted run refactorise at the same step.  Timers are not stored.
 *
 * Writing: the file is built in memory (HDF5 core driver), written to
 * DIR/checkpoint.h5.tmp, fsync'ed and renamed over DIR/checkpoint.h5 (the
 * directory is fsync'ed too): a crash at any moment leaves either the
 * previous or the new complete checkpoint.  Reading: every problem (not
 * HDF5, truncated, missing or mis-sized dataset, other format version,
 * state that does not fit the configuration) is a one-line error naming
 * the file and the dataset; HDF5's own error printing is switched off.
 */
#ifndef MS_CHECKPOINT_H
#define MS_CHECKPOINT_H

#include <stddef.h>

#include "config.h"
#include "model.h"
#include "simulation.h"

#define MS_CHECKPOINT_FORMAT 1
#define MS_CHECKPOINT_FILE "checkpoint.h5"
#define MS_CHECKPOINT_KIND_CELLS "cells"
#define MS_CHECKPOINT_KIND_SURFACE "surface"

/* Serialise the state of m into a malloc'ed HDF5 file image (*buf, *len;
 * the caller frees *buf).  The state is not changed. */
int ms_checkpoint_image(const ms_model *m, void **buf, size_t *len, ms_err *err);

/* A recorded checkpoint: the state of a model kept in memory as the
 * writer's calls with copies of their data, in one buffer reused from one
 * recording to the next (no HDF5 work, one copy of the state).  It is the
 * last good state of ms_model_run, written as last_good.h5 only when a step
 * fails.  Its image is byte for byte ms_checkpoint_image of the recorded
 * state. */
typedef struct ms_checkpoint_snap ms_checkpoint_snap;

/* Record the state of m into *snap (allocated on first use; a failed
 * recording leaves *snap without a state). */
int ms_checkpoint_snap_take(const ms_model *m, ms_checkpoint_snap **snap, ms_err *err);
/* The HDF5 image of the recorded state (malloc'ed; the caller frees *buf). */
int ms_checkpoint_snap_image(const ms_checkpoint_snap *s, void **buf, size_t *len, ms_err *err);
/* Distributed runs: the same without the cells (each rank records its own,
 * ms_cells_record_take). */
int ms_checkpoint_snap_take_without_cells(const ms_model *m, ms_checkpoint_snap **snap,
                                          ms_err *err);
/* Distributed runs (collective): write such a recording (rank 0's s) with
 * every rank's record of its cells (mine) to dir/name atomically, each
 * rank's cells into a part of its own (dir/STEM.parts, checkpoint.c,
 * write_parts); the datasets of ms_checkpoint_snap_image of the whole
 * state.  Agreed on. */
int ms_checkpoint_snap_write_dist(const ms_checkpoint_snap *s, const ms_cells_record *mine,
                                  int ncells, const char *dir, const char *name, ms_err *err);
/* Bytes held by the recording. */
size_t ms_checkpoint_snap_bytes(const ms_checkpoint_snap *s);
void ms_checkpoint_snap_free(ms_checkpoint_snap *s);

/* Write len bytes to dir/name atomically: dir/name.tmp, fsync, rename,
 * fsync of dir; then the parts of an earlier distributed dir/name are
 * deleted.  Errors (MS_ERR_IO) name the file; the previous dir/name is
 * then untouched. */
int ms_checkpoint_write_bytes(const char *dir, const char *name, const void *buf, size_t len,
                              ms_err *err);

/* The checkpoint of m to dir/checkpoint.h5 atomically (as
 * ms_checkpoint_write_bytes does), written straight to the file: byte for
 * byte ms_checkpoint_image. */
int ms_checkpoint_write(const ms_model *m, const char *dir, ms_err *err);

/* HDF5's clean-up at exit closes the files still open.  After a close that
 * failed on a full disk HDF5 (1.10) keeps a half-closed file and may crash
 * there (close_durable); every file this library opens it also closes, so
 * a program can turn that clean-up off.  Call it before any other HDF5
 * call (the morphosurf program does, first thing); later it does nothing. */
void ms_checkpoint_skip_hdf5_atexit(void);
/* Distributed runs (collective): the checkpoint of m to dir/checkpoint.h5,
 * each rank's own cells packed into scratch (ms_cells_record_take) and
 * written by that rank into dir/checkpoint.parts/stepS.K.rankR.h5; rank 0
 * writes dir/checkpoint.h5 with the rest, the cells' per-vertex datasets
 * virtual (HDF5 VDS) over the parts: no rank holds or sends the whole
 * state.  The datasets are ms_checkpoint_write's (h5diff), the bytes not.
 * Agreed on. */
int ms_checkpoint_write_dist(const ms_model *m, const char *dir, ms_cells_record *scratch,
                             ms_err *err);

/* The configuration stored in the checkpoint at path (parsed into *c,
 * after ms_config_defaults) and its program version (may be NULL). */
int ms_checkpoint_read_config(const char *path, ms_config *c, char *version, size_t nversion,
                              ms_err *err);

/* The kind of the checkpoint at path into kind[n]: MS_CHECKPOINT_KIND_CELLS
 * (also when the attribute is absent) or MS_CHECKPOINT_KIND_SURFACE. */
int ms_checkpoint_read_kind(const char *path, char *kind, size_t n, ms_err *err);

/* Replace the state of m, freshly built by ms_model_init_unseeded (or ms_model_init) from the
 * checkpoint's configuration, by the state in the checkpoint at path, and
 * reset the solvers (see above).  Sets m->restarted.  A surface-only
 * checkpoint is refused.  On error m may be half-loaded: free it. */
int ms_checkpoint_load(ms_model *m, const char *path, ms_err *err);

/*
 * Surface-only runs (`morphosurf run` with [cells] n = 0: ms_relax).
 * Stored: /surface exactly as above (positions, triangles, kappa, H, v_n,
 * t, step, multipliers, energy, targets and ramp, the GMRES initial
 * guesses, counters); /relax the adaptive step controller of ms_relax
 * (current dt, clean steps in a row, rejected steps, converged); /run the
 * output schedule (next frame, row and checkpoint times, the frame times
 * for surface.pvd, the length of series.csv); the configuration, the
 * program and format versions, kind = "surface".  Recomputed on loading:
 * the geometry (a function of the positions).  Reset in both runs (after
 * every checkpoint is written, simulation.c, and after one is loaded):
 * the factorisation of the surface system with its symbolic analysis, so
 * that both factorise at the same step.  Timers are not stored.
 */

/* Serialise (h, st) with the configuration c into a malloc'ed HDF5 image;
 * nothing is changed. */
int ms_checkpoint_surface_image(const ms_helfrich *h, const ms_relax_state *st,
                                const ms_config *c, void **buf, size_t *len, ms_err *err);

/* ms_checkpoint_surface_image + ms_checkpoint_write_bytes to
 * dir/checkpoint.h5. */
int ms_checkpoint_surface_write(const ms_helfrich *h, const ms_relax_state *st,
                                const ms_config *c, const char *dir, ms_err *err);

/* Load the surface checkpoint at path into h, freshly built by
 * ms_helfrich_init from the checkpoint's configuration (the stored
 * triangles must be its mesh's), and st (zeroed or freed by the caller
 * with ms_relax_state_free); drops h's factorisation and sets
 * st->restarted.  A checkpoint of a run with cells is refused.  On error
 * h and st may be half-loaded: free them. */
int ms_checkpoint_surface_load(ms_helfrich *h, ms_relax_state *st, const char *path,
                               ms_err *err);

#endif
