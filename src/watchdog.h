/*
 * Watchdogs on the state of a run: checks that stop a run with a
 * diagnosis (which quantity, where, when) when the state has become
 * unphysical or a conserved quantity has drifted (docs/robustness.md,
 * "Watchdogs").  The maths of each check is in watchdog.c.
 *
 * The steps check their own work (helfrich.c: NaN, inverted or degenerate
 * triangles, constraints, solver; cells.c: phi out of range also with the
 * convex splitting, solver); these functions check what the steps do not:
 *   ms_watchdog_cells    every cell: phi, mu, the lumped masses, e and the
 *                        centre finite; |phi| <= MS_CELL_PHI_LIMIT; its
 *                        area int (phi + 1)/2 at its initial value mass0
 *                        (conserved to round-off by construction: a drift
 *                        is a bug); its support not run away;
 *   ms_watchdog_surface  positions, kappa, H finite; no triangle degenerate
 *                        or folded against the normals of its corners;
 *   ms_watchdog_model    both (the surface only where it moves).
 * They only read the state and return MS_OK or MS_ERR_NUMERIC with a
 * one-line message; the first problem found is reported (cells in id
 * order, then the surface).
 *
 * When to call: where phi and the lumped masses refer to the same surface,
 * i.e. after ms_cells_step (or ms_model_step), before the next step, after
 * ms_model_init or ms_checkpoint_load — not between
 * ms_cells_geometry_changed and ms_cells_step.  Called right after every
 * step of ms_model_step, a failure stops ms_model_run before the failed
 * state is taken as the last good one (model.c keeps that one as a
 * checkpoint image and writes it as last_good.h5).
 */
#ifndef MS_WATCHDOG_H
#define MS_WATCHDOG_H

#include "cells.h"
#include "helfrich.h"
#include "model.h"

typedef struct ms_watchdog_opts {
    double mass_rtol;        /* |M_i - M_i^0| / M_i^0 above this fails (default 1e-8;
                                measured drift 1e-14 over 40 steps); <= 0: off */
    double support_factor;   /* a support of more than this multiple of the expected
                                size for the cell's area fails (default 8); <= 0: off */
    double support_fraction; /* a support of more than this fraction of the fine mesh
                                fails when the expected size is at most half of it
                                (default 0.9); <= 0: off */
} ms_watchdog_opts;

void ms_watchdog_opts_default(ms_watchdog_opts *o);

/* The support size (vertices) expected for a cell of area mass0 (see
 * watchdog.c): a geodesic disk of that area, widened by the tail of the
 * interface profile down to phi = -1 + 1e-3 and by margin fine edges,
 * divided by the mean vertex area; at most the fine mesh. */
double ms_watchdog_expected_support(const ms_cells *c, const ms_cell *cl);

/* Area of a cell, int (phi + 1)/2 with the lumped masses on its support,
 * computed afresh (not the cached cl->mass). */
double ms_watchdog_cell_area(const ms_cell *cl);

/* The cells (o may be NULL: defaults).  "When" is c->step and c->t: the
 * number of steps the cells have taken and their time. */
int ms_watchdog_cells(const ms_cells *c, const ms_watchdog_opts *o, ms_err *err);

/* The surface h at step `step`, time t (only for the message). */
int ms_watchdog_surface(const ms_helfrich *h, long step, double t, ms_err *err);

/* ms_watchdog_cells, then (with [surface] evolve) ms_watchdog_surface at the
 * cells' step and time. */
int ms_watchdog_model(const ms_model *m, const ms_watchdog_opts *o, ms_err *err);

#endif
