/*
 * morphosurf — cells as phase fields on a closed, bending surface.
 *
 * Public C API: status codes, triangle meshes, and ms_sim, a run with cells
 * behind an opaque handle (build it from parameters, step it, read its
 * observables and fields, write frames and checkpoints).  The library keeps
 * no global mutable state, so several simulations can live in one process.
 * This header is self-contained (installed alone by `make install`); link
 * with pkg-config (`pkg-config --cflags --libs --static morphosurf`) or
 * CMake (`find_package(morphosurf)`, target morphosurf::morphosurf).
 *
 * Conventions (docs/model.md): n is the outward unit normal, H = tr(-grad n)
 * (the unit sphere has H = -2), energies are reported as F/(8 pi) with
 * kappa = 1, reduced volume V_r = 6 sqrt(pi) V / A^(3/2).
 *
 * Errors: functions that can fail return an ms_status (0 = success,
 * negative = error, positive = warning) and, where an ms_err is passed,
 * fill it with a one-line human-readable message.  Passing NULL for the
 * ms_err is allowed.  Constructors either succeed fully or leave nothing to
 * free; destructors take the address of the pointer, set it to NULL and
 * accept NULL.
 */
#ifndef MORPHOSURF_H
#define MORPHOSURF_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- status codes ------------------------------------------------------- */
typedef enum ms_status {
    MS_OK = 0,
    MS_ERR_NOMEM = -1,     /* allocation failed */
    MS_ERR_IO = -2,        /* file could not be opened, read or written */
    MS_ERR_PARSE = -3,     /* malformed input file or value */
    MS_ERR_MESH = -4,      /* mesh is not closed, oriented or manifold */
    MS_ERR_ARG = -5,       /* argument or parameter out of range */
    MS_ERR_SOLVE = -6,     /* linear solver failed (singular matrix, ...) */
    MS_ERR_NUMERIC = -7,   /* NaN/Inf, inverted triangle, constraint lost */
    MS_ERR_INTERNAL = -8,  /* an invariant of the library broke (a bug) */
    MS_WARN_NOT_CONVERGED = 1 /* finished, but a tolerance was not reached */
} ms_status;

/* Error report: a status code and a one-line message. */
typedef struct ms_err {
    int code;
    char msg[512];
} ms_err;

/* Human-readable name of a status code ("out of memory", ...). */
const char *ms_status_str(int code);

/* Program version string, e.g. "0.1.0". */
const char *ms_version(void);

/* ---- triangle meshes ---------------------------------------------------- */
/*
 * A triangulated surface as plain arrays (libigl's V/F interchange form).
 *   x: [nv][3] vertex positions, row-major (x[3*i + k]).
 *   f: [nf][3] vertex indices of each triangle, counter-clockwise when seen
 *      from outside, so that (x1-x0)x(x2-x0) points outward.
 * The mesh owns both arrays; free them with ms_mesh_free().
 */
typedef struct ms_mesh {
    int nv;
    int nf;
    double *x;
    int *f;
} ms_mesh;

/* Allocate arrays for nv vertices and nf faces (contents uninitialised).
 * On failure *m is left empty ({0}) and MS_ERR_NOMEM is returned. */
int ms_mesh_alloc(ms_mesh *m, int nv, int nf);
/* Free the arrays and reset *m to {0}.  Accepts an empty mesh. */
void ms_mesh_free(ms_mesh *m);
/* Deep copy src into *dst (which must be empty or freed). */
int ms_mesh_copy(ms_mesh *dst, const ms_mesh *src);

/* Subdivided icosahedron: level L in 0..7 (20*4^L faces, 10*4^L+2
 * vertices), vertices projected to the sphere of the given radius about the
 * origin.  The mesh is mirror-symmetric in the three coordinate planes. */
int ms_mesh_icosphere(ms_mesh *m, int level, double radius, ms_err *err);

/* Check that the mesh is a closed, consistently oriented, 2-manifold
 * triangle mesh with valid indices, no degenerate (zero-area) triangles,
 * no unused vertices, and positive enclosed volume (outward orientation).
 * Returns MS_OK or MS_ERR_MESH with the first problem found in err. */
int ms_mesh_validate(const ms_mesh *m, ms_err *err);

/* ---- simulations with cells: the ms_sim handle ----------------------------
 *
 * A run of the model of `morphosurf run` with cells ([cells] n >= 2): the
 * surface, its fine mesh and the cells, on a fixed surface
 * ([surface] evolve = false) or in the coupled two-scale step.  Life cycle:
 *
 *     ms_sim *sim;
 *     ms_sim_create_default(&sim, &err);            parameters at their defaults
 *     ms_sim_set(sim, "cells.n", "12", &err);       ... any key of docs/config.md
 *     ms_sim_init(sim, &err);                       build surface, fine mesh, cells
 *     ms_sim_step(sim, 10, &err);                   ten steps of [time] dt
 *     ms_sim_energy(sim), ms_sim_cell_centres(sim, buf, cap), ...
 *     ms_sim_write_cells_vtp(sim, "cells.vtp", &err);
 *     ms_sim_free(&sim);
 *
 * Parameters are the keys of the configuration ("section.key", the tables
 * of docs/config.md), given as text exactly as in an INI file or after
 * `morphosurf run --set`.  Until ms_sim_init every key may be set; after it
 * only time.t_end, time.max_steps, output.checkpoint_interval and
 * output.dir (they do not change the state; the others would need a new
 * model).
 *
 * Units are the model's (docs/model.md, docs/config.md): lengths in the
 * unit of [surface] radius (default 1), times in the unit of [time] dt,
 * the bending energy as F/(8 pi) (dimensionless: 1 for a sphere with
 * kappa = 1), rigidities kappa in the energy unit.  Arrays are filled into caller-provided
 * buffers: a function `int ms_sim_xxx(sim, out, cap)` returns the number of
 * items n (cells or vertices) and writes the first min(n, cap) of them, so
 * ms_sim_xxx(sim, NULL, 0) asks for n; an item of a [n][3] array is three
 * doubles.  Such functions return MS_ERR_ARG (negative) when sim is NULL or
 * not built, or cap < 0, or out is NULL with cap > 0.  Scalar getters
 * return NaN (doubles) or -1 (counts) when sim is NULL or not built.
 *
 * One ms_sim is not safe to use from two threads at once; different ones
 * are independent (the library keeps no global state).  OpenMP threads are
 * used inside a step (OMP_NUM_THREADS). */
typedef struct ms_sim ms_sim;

/* New simulation with every parameter at its default (unbuilt).  On
 * failure *out is NULL. */
int ms_sim_create_default(ms_sim **out, ms_err *err);

/* New simulation with the defaults, then the INI file at path on top
 * (unbuilt); errors name the file and line ("run.ini:5: unknown key ...").
 * On failure *out is NULL. */
int ms_sim_create_from_file(ms_sim **out, const char *path, ms_err *err);

/* New simulation continued from a checkpoint file (`DIR/checkpoint.h5` of a
 * run, or one written by ms_sim_write_checkpoint): its configuration and
 * its complete state, built.  Stepping it gives bitwise the same states as
 * the run it was written by.  On failure *out is NULL. */
int ms_sim_create_from_checkpoint(ms_sim **out, const char *path, ms_err *err);

/* Set one parameter: key "section.key" (e.g. "surface.level"), value its
 * text ("3").  Type and range are checked at once, unknown names get a
 * suggestion ("ms_sim_set: unknown key [surface] levle (did you mean
 * level?)").  On error nothing changes. */
int ms_sim_set(ms_sim *sim, const char *key, const char *value, ms_err *err);

/* The current value of one parameter (key exactly "section.key") as text,
 * as written to an INI file,
 * into buf of size n (truncated to fit, always NUL-terminated).  Returns
 * MS_OK or MS_ERR_PARSE for an unknown key (with a suggestion), MS_ERR_ARG
 * if buf is NULL or n is 0. */
int ms_sim_get(const ms_sim *sim, const char *key, char *buf, size_t n, ms_err *err);

/* Apply the INI file at path on top of the current parameters (before
 * ms_sim_init).  On error nothing changes. */
int ms_sim_load_config(ms_sim *sim, const char *path, ms_err *err);

/* Validate the parameters (ranges, cross-field rules) and build the model:
 * the surface, the fine mesh refined to [cells] resolution and the seeded
 * cells (seconds for a few thousand fine vertices; the Thomson seeding of
 * large n takes longer).  Needs [cells] n >= 2.  On error the simulation
 * stays unbuilt and its parameters may be changed and ms_sim_init called
 * again.  Calling it on a built simulation is MS_ERR_ARG. */
int ms_sim_init(ms_sim *sim, ms_err *err);

/* Whether ms_sim_init (or ms_sim_create_from_checkpoint) has built it: 1/0. */
int ms_sim_is_built(const ms_sim *sim);

/* n_steps (>= 0) steps of size [time] dt each; time.t_end and
 * time.max_steps do not apply here.  On a numerical failure
 * (MS_ERR_NUMERIC, MS_ERR_SOLVE, with the diagnosis in err) the state is
 * that of the failed step: write it for diagnosis, but do not step it
 * further. */
int ms_sim_step(ms_sim *sim, int n_steps, ms_err *err);

/* Called after every step of ms_sim_run (with the step size used and the
 * wall seconds of the step), e.g. for a progress line; NULL switches it
 * off.  user is passed through. */
typedef void (*ms_sim_step_fn)(const ms_sim *sim, double dt, double seconds, void *user);
void ms_sim_on_step(ms_sim *sim, ms_sim_step_fn fn, void *user);

/* Run from the current state to time.t_end (or time.max_steps) writing
 * the run directory dir as `morphosurf run` does (docs/output.md:
 * series.csv, cells.csv, the .vtp frames and .pvd collections, checkpoints,
 * final.png; not config.ini or summary.json, which the program writes).
 * A simulation from ms_sim_create_from_checkpoint of a run's checkpoint
 * continues the outputs of that run directory (as `run --restart`): pass
 * that directory; one from a checkpoint of ms_sim_write_checkpoint taken
 * before any run starts a new run directory.  Without progress lines.
 * Once per simulation: a second call is MS_ERR_ARG.  File errors are
 * MS_ERR_IO naming the file; a numerical failure leaves last_good.h5. */
int ms_sim_run(ms_sim *sim, const char *dir, ms_err *err);

/* ---- observables (built simulations) ---- */

/* Simulated time. */
double ms_sim_time(const ms_sim *sim);
/* Steps taken since the start (a continued run counts the earlier ones). */
long ms_sim_steps(const ms_sim *sim);
/* The step size, the parameter [time] dt (also before ms_sim_init). */
double ms_sim_dt(const ms_sim *sim);
/* Number of cells. */
int ms_sim_cell_count(const ms_sim *sim);
/* Bending energy F/(8 pi), F = sum_i 1/2 M_ii kappa_i H_i^2 with the
 * current rigidity field (a unit sphere with kappa = 1 has 1). */
double ms_sim_energy(const ms_sim *sim);
/* Surface area (length^2), enclosed volume (length^3), reduced volume
 * V_r = 6 sqrt(pi) V / A^(3/2) (1 for a sphere). */
double ms_sim_area(const ms_sim *sim);
double ms_sim_volume(const ms_sim *sim);
double ms_sim_reduced_volume(const ms_sim *sim);
/* Lagrange multipliers of the area and volume constraints of the last
 * surface step (0 on a fixed surface). */
double ms_sim_lambda_area(const ms_sim *sim);
double ms_sim_lambda_volume(const ms_sim *sim);

/* Per cell i: neighbour count (cells whose phi > -0.5 somewhere where
 * cell i's is), centre of mass [n][3] (length; int X (phi+1) / int (phi+1),
 * not projected to the surface) and area int (phi+1)/2 (length^2). */
int ms_sim_neighbour_counts(const ms_sim *sim, int *out, int cap);
int ms_sim_cell_centres(const ms_sim *sim, double *out, int cap);
int ms_sim_cell_areas(const ms_sim *sim, double *out, int cap);

/* ---- fields (built simulations) ---- */

/* The surface mesh: vertex count, triangle count, positions [nv][3]
 * (length), triangles [nf][3] (vertex indices, counter-clockwise seen
 * from outside), mean curvature H per vertex (1/length; unit sphere -2)
 * and bending rigidity kappa per vertex (energy). */
int ms_sim_surface_vertex_count(const ms_sim *sim);
int ms_sim_surface_face_count(const ms_sim *sim);
int ms_sim_surface_positions(const ms_sim *sim, double *out, int cap);
int ms_sim_surface_faces(const ms_sim *sim, int *out, int cap);
int ms_sim_surface_mean_curvature(const ms_sim *sim, double *out, int cap);
int ms_sim_surface_kappa(const ms_sim *sim, double *out, int cap);

/* The cells' fine mesh (the surface refined, docs/model.md): vertex count,
 * positions [nv][3], and per fine vertex the cell there (the cell with the
 * largest phi if that phi > 0, else -1: the field `cell` of the frames) and
 * that largest phi (-1 where no cell has support: `phi_max`).  The last two
 * take a scratch allocation of the size of the fine mesh: MS_ERR_NOMEM if
 * it fails. */
int ms_sim_fine_vertex_count(const ms_sim *sim);
int ms_sim_fine_positions(const ms_sim *sim, double *out, int cap);
int ms_sim_fine_cell_ids(const ms_sim *sim, int *out, int cap);
int ms_sim_fine_phi_max(const ms_sim *sim, double *out, int cap);

/* ---- outputs (built simulations) ---- */

/* The surface as VTK .vtp with the point fields of the frames (H, kappa,
 * v_n, K, normal, nearest_cell, n_neigh), the cells on the fine mesh as
 * .vtp (cell, n_neigh, phi_max, cell_max, phi_second, cell_second), and a
 * PNG picture of the cells (coloured by cell, gaps grey), each to path
 * (written to path.tmp and renamed).  docs/output.md has the fields. */
int ms_sim_write_surface_vtp(ms_sim *sim, const char *path, ms_err *err);
int ms_sim_write_cells_vtp(ms_sim *sim, const char *path, ms_err *err);
int ms_sim_write_png(ms_sim *sim, const char *path, ms_err *err);

/* A checkpoint of the complete state as dir/checkpoint.h5 (written
 * atomically; dir is created if missing), readable by
 * ms_sim_create_from_checkpoint.
 * Writing it drops the kept factorisations (as a run does at its
 * checkpoints), so the simulation and one continued from the file stay
 * bitwise identical.  `morphosurf run --restart` needs a run directory
 * (series.csv, cells.csv): use it for checkpoints written by ms_sim_run. */
int ms_sim_write_checkpoint(ms_sim *sim, const char *dir, ms_err *err);

/* Free everything and set *sim to NULL; accepts NULL and a pointer to NULL. */
void ms_sim_free(ms_sim **sim);

#ifdef __cplusplus
}
#endif
#endif /* MORPHOSURF_H */
