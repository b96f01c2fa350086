/*
 * The cell scale: N cells as phase fields phi_i on the surface, each stored
 * only on its support of the common fine mesh (finemesh.h).  See cells.c
 * for the equations and the discretisation.
 *
 * Life cycle: ms_cells_init (parameters, fine mesh) -> ms_cells_add_cell
 * (initial phi on a vertex set) for every cell -> ms_cells_step many times
 * -> ms_cells_free.  The fine mesh is borrowed and must outlive the cells;
 * when it moves, its geometry must be refreshed before the next step.
 */
#ifndef MS_CELLS_H
#define MS_CELLS_H

#include <stdint.h>

#include "finemesh.h"
#include "multigrid.h"
#include "sparse.h"
#include "thomson.h"

/* How mu is discretised (cells.c): the variational derivative with the
 * gradient part of the b' term at its equilibrium value, the full one, or
 * the de Gennes form multiplied through by g = 1/b. */
enum { MS_MU_EQUILIBRIUM = 0, MS_MU_FULL = 1, MS_MU_MULTIPLIED = 2 };

/* The self-propulsion term: v0 div(e (phi + 1)) (conserves the cell's area)
 * or the paper's v0 e . grad phi (cells.c). */
enum { MS_PROPULSION_CONSERVATIVE = 0, MS_PROPULSION_ADVECTIVE = 1 };

/* The other cells' phi in the interaction sums S1, S2 (cells.c): the mean
 * (phi^n + phi^{n-1})/2 (default), which cancels the step-to-step
 * alternation of touching interfaces that the explicit coupling with phi^n
 * (MODEL.md's recommendation) causes (docs/model.md, "Interface flicker"). */
enum { MS_INTERACTION_TN = 0, MS_INTERACTION_MEAN = 1 };

/* The preconditioner of the cells' GMRES solves (cells.c): a multigrid
 * V-cycle set up every step, or the LU factorisation of an earlier step. */
enum { MS_CELL_SOLVER_MULTIGRID = 0, MS_CELL_SOLVER_LU = 1 };

typedef struct ms_cell_params {
    double eps;     /* interface width parameter epsilon */
    double Ca;      /* capillary number */
    double In;      /* interaction number */
    double a_rep;   /* repulsion strength */
    double a_att;   /* attraction strength */
    double v0;      /* self-propulsion speed */
    double D_r;     /* rotational diffusion of e_i */
    double delta;   /* de Gennes regularisation: b = 1/(G + delta) */
    int margin;     /* support margin in fine-mesh hops beyond phi > -1 + 1e-3 */
    double solver_rtol; /* GMRES stops at |r| <= solver_rtol |b| (default 3e-7) */
    uint64_t seed;  /* run seed (one stream per cell: (seed, cell id)) */
    int extrapolate; /* 1: coefficients at phi* = 2 phi^n - phi^{n-1} (clipped to [-1, 1]):
                        free cells then move at 0.97 v0 instead of 0.39 v0 at tau = 0.005,
                        but relaxing packings blow up within ~40 steps; 0 (default): phi^n */
    int mu_form;     /* MS_MU_MULTIPLIED (default), MS_MU_FULL or MS_MU_EQUILIBRIUM (cells.c) */
    int propulsion;  /* MS_PROPULSION_CONSERVATIVE (default) or MS_PROPULSION_ADVECTIVE (cells.c) */
    int solver;      /* MS_CELL_SOLVER_MULTIGRID (default) or MS_CELL_SOLVER_LU */
    int coarse_reuse; /* multigrid: coarse levels recomputed every this many steps (default
                         4; 1: every step), only the finest level's smoother in between */
    int interaction_sums; /* MS_INTERACTION_MEAN (default) or MS_INTERACTION_TN */
    double migrate_gap; /* distributed runs: a cell moves when that shortens the predicted
                           time of the next steps by more than this fraction of a rank's
                           mean load in one step (default 0.03; < 0: at every chance, for
                           tests; >= 1: never; cells.c, migrate) */
    int share_work; /* distributed runs: a rank that runs out of cells in a step solves
                       another rank's (1, default; 0: never; cells.c, "Work sharing") */
} ms_cell_params;

/* The paper's parameters (MODEL.md s.6): eps 0.01, Ca 10, In 0.05,
 * a_rep 0.0625, a_att 0.48, v0 0, D_r 0.005, delta 1e-2, margin 8. */
void ms_cell_params_default(ms_cell_params *p);

typedef struct ms_cell {
    int n;          /* support vertices */
    int *vid;       /* [n] fine vertex ids, ascending */
    int nt;         /* triangles with all three vertices in the support */
    int *tri;       /* [nt] fine triangle ids */
    int *ltri;      /* [nt][3] local vertex indices */
    double *phi;    /* [n] phase field, -1 outside the support */
    double *mu;     /* [n] chemical potential */
    double *mloc;   /* [n] lumped mass on the support's triangles (current surface) */
    double *mold;   /* [n] the same on the surface of the previous step */
    double *phi_old; /* [n] phi at the previous step (the extrapolated linearisation, and
                        the direction of the solver's line search) */
    double *mu_old;  /* [n] mu at the previous step (the line search) */
    int have_old;    /* phi_old and mu_old valid (not right after a support rebuild) */
    double e[3];    /* self-propulsion direction (unit, tangent at the centre) */
    double centre[3];  /* centre of mass projected to the nearest support vertex */
    double com[3];     /* centre of mass int X (phi+1) / int (phi+1), unprojected */
    double mass;    /* int (phi + 1)/2 = area of the cell */
    double mass0;   /* at creation */
    int n_neigh;
    int *hop;       /* [n] hop distance from the core at the last rebuild */
    ms_rng rng;
    /* linear algebra on the support: unknowns (phi_k, mu_k) interleaved */
    ms_csr A;
    unsigned char *slot; /* [nt][3][3] block of each corner pair (a, b) within a's vertex
                            row: its (phi, phi) entry is at A.ptr[2 la] + 2 slot, the
                            (phi, mu) entry follows it, the (mu, phi) entry is as far
                            into the next row (rows 2k, 2k + 1 share their columns) */
    int *dslot;     /* [n] slot of the diagonal entry (2k, 2k) */
    ms_lu lu;       /* factorisation of an earlier step's matrix (GMRES preconditioner) */
    ms_mg mg;       /* multigrid hierarchy of the support (solver = multigrid) */
    int mg_age;     /* steps since mg's coarse levels were computed (0: never) */
    double lu_dt, lu_cost;
    int lu_age;
    long n_factor, n_solves; /* LU factorisations, preconditioner applications */
    long n_mg_setup, n_mg_fallback; /* multigrid set-ups (of fresh coarse levels); steps it
                                       did not converge (LU used) */
    double t_assemble, t_factor, t_gmres; /* this step's thread-seconds (ms_cells_step sums them) */
    /* distributed runs (cells.c, migrate): the last step's thread-seconds on
     * the owner, their running mean, whether the next solve starts from
     * fresh multigrid levels without an LU (so that the cell may move), and
     * whether it sets up a whole new hierarchy (after a support update) --
     * shared by the owner with every rank after the support updates */
    double t_step, cost; /* t_step < 0: a step with a new hierarchy, not counted */
    int movable, full_setup, setup_due;
    int support_updates;
    long n_convex;      /* steps redone with the convex splitting (cells.c) */
    double bad_value;   /* the out-of-range value of the last rejected solve, and where */
    int bad_vertex;
    /* distributed runs (cells.c, "Halo"): a rank holds the support arrays
     * and fields only of its own cells and of the cells whose supports may
     * meet theirs; for the others absent = 1 and n = nt = 0.  size and
     * sphere (a ball around the support's vertices: centre, radius) are
     * shared by the owner with every rank. */
    int absent;
    int size;
    double sphere[4];
    unsigned geo_epoch; /* the fine mesh's epoch at which the positions, masses and normals
                           at this support were last brought up to date (finemesh.h,
                           ms_finemesh_ensure; 0: never, as after a new support) */
} ms_cell;

/* |phi| beyond this is a failed step (cells.c) */
#define MS_CELL_PHI_LIMIT 1.5

/* Wall seconds of the phases of ms_cells_step (solve: the parallel loop
 * over the cells, everything in it; interaction: the sums S1, S2 and the
 * per-triangle transport geometry before it) and, inside it, the thread-seconds
 * summed over the cells of assembly, factorisations and GMRES (their sum
 * exceeds solve on several threads). */
typedef struct ms_cells_timers {
    double assemble, solve, interaction, neighbours, support;
    double factor, gmres;
    double centres;  /* the cells' centres and directions after the support updates */
    double exchange; /* distributed runs: agreeing on failures and sending phi, mu to the holders */
    long long solved_vertices; /* support vertices of the cells this rank solved, summed over
                                  the steps (the load balance of docs/performance.md) */
} ms_cells_timers;

/* Scratch of a support build: marks and the BFS over the fine mesh, and
 * the rebuilt cell's old field scattered to the fine vertices (-1 and 0
 * between uses). */
typedef struct ms_support_scratch {
    int *mark, *loc, *queue, *tmark; /* [nv], [nv], [nv], [nf] */
    double *scatter_phi, *scatter_mu; /* [nv] */
    int stamp;
} ms_support_scratch;

/* supports are rebuilt on at most this many threads (each holds a
 * scratch of about 36 bytes per fine vertex) */
#define MS_CELLS_REBUILD_THREADS 4

typedef struct ms_cells {
    ms_cell_params p;
    const ms_finemesh *fm; /* borrowed */
    int n, cap;
    ms_cell *cell;
    double *S1;     /* [nv_fine] sum_j (phi_j + 1)^2 */
    double *S2;     /* [nv_fine] sum_j (phi_j^2 - 1)^2 */
    int *nb_ptr, *nb; /* neighbour lists (CSR over cells), from ms_cells_neighbours */
    int *vt; /* [nv_fine][2] ms_cells_neighbours' table of the cells at each vertex (start,
                count; one cache line): the counts are zero, and reset to zero after use,
                except where a held cell has phi > -0.5, so the cost follows the held cells,
                not the fine mesh (allocated on first use) */
    const double *mesh_velocity; /* [nv_macro][3] (X^{n+1} - X^n)/tau of the macro vertices
                                    (the first fine vertex ids) for the coming step, NULL on
                                    a fixed surface (borrowed).  The transport takes it
                                    linear on every macro triangle, as the fine mesh's own
                                    motion is (ms_finemesh_update; cells.c) */
    /* scratch of the support builds, one per thread that rebuilds supports
     * (scr[0] also for the serial set-up); allocated on first use */
    ms_support_scratch scr[MS_CELLS_REBUILD_THREADS];
    double *tri_geo; /* [nf_macro][9] per-step transport geometry (cells.c) */
    int tri_geo_fixed; /* tri_geo is that of the current fine mesh without mesh velocity
                          (kept until ms_cells_geometry_changed) */
    /* a job for one thread of the next ms_cells_step, run in its parallel
     * region while the other threads start on the cells (NULL: none; the
     * model puts the surface's next factorisation here).  It must not touch
     * the cells, and it runs on any number of threads, so results stay
     * independent of the thread count. */
    void (*side_job)(void *ctx);
    void *side_ctx;
    double t;
    long step;
    ms_cells_timers timers;
    /* distributed runs (par.h): owner[i] is the rank that solves cell i;
     * balanced by support size at the first step, by the measured costs
     * after every ms_cells_reset_solvers, and changed by migrate in between
     * (NULL / 0 before) */
    int *owner;
    int owner_n;
    long n_moves; /* cells moved to another rank to balance the load (cells.c, migrate) */
    long n_shared; /* cells solved by another rank than their owner within a step (all
                      ranks, cells.c, "Work sharing") */
    long n_shared_here; /* of those, the cells this rank took */
    /* distributed runs (cells.c, "Halo"): need[i] = 1 for the cells this
     * rank holds after the last halo update; for its own cells, the other
     * ranks that hold them (CSR over the cells, empty for the others) */
    unsigned char *need;
    int *holders_ptr, *holders;
    int spheres_valid; /* every cell's size and sphere are current */
    long long halo_cells_received; /* cells received whole from other ranks (halo updates,
                                      rank 0's gathers) */
    /* the first distribution's source of placeholders' cells
     * (ms_cells_distribute_loading) */
    int (*load)(void *ctx, int i, double **pack, ms_err *err);
    void *load_ctx;
    int held_last, held_min, held_max; /* cells this rank held after the last halo update,
                                          at least, at most */
} ms_cells;

int ms_cells_init(ms_cells *c, const ms_finemesh *fm, const ms_cell_params *p, ms_err *err);
/* Whether the cells this rank holds read so small a part of the fine mesh
 * that it pays to bring only that part up to date after a move (finemesh.h,
 * ms_finemesh_move; under half of it, or MORPHOSURF_TEST_SPARSE set) */
int ms_cells_read_part_of_fine(const ms_cells *c);
void ms_cells_free(ms_cells *c);

/* Add a cell whose initial field is phi_all[v] for every fine vertex v
 * (values <= -1 + 1e-3 count as outside); its direction angle theta0 is
 * drawn from its own random stream. */
int ms_cells_add(ms_cells *c, const double *phi_all, ms_err *err);
/* The same, where phi_all > -1 + 1e-3 only at the ncand vertices cand[]
 * (any order, repeats allowed): O(support) instead of a scan of the mesh. */
int ms_cells_add_from(ms_cells *c, const double *phi_all, const int *cand, int ncand, ms_err *err);
/* The same from the values phi[k] at the ascending fine vertices vid[k]
 * (-1 elsewhere): no array over the fine mesh. */
int ms_cells_add_values(ms_cells *c, const int *vid, const double *phi, int n, ms_err *err);

/* The fine mesh moved (its geometry was refreshed): update the cells'
 * lumped masses (the previous ones are kept for the time derivative).
 * Call before the next step, with c->mesh_velocity set for it. */
void ms_cells_geometry_changed(ms_cells *c);

/* One step of size dt for every cell on the current fine geometry. */
int ms_cells_step(ms_cells *c, double dt, ms_err *err);

/* Neighbour relation from the current fields: i ~ j iff some fine vertex
 * has phi_i > -0.5 and phi_j > -0.5.  Fills nb_ptr/nb and n_neigh. */
int ms_cells_neighbours(ms_cells *c, ms_err *err);

/* Free energies: F_CH + F_INT (v0 = 0 Lyapunov functional); the parts
 * separately through ms_cells_energy_parts (either pointer may be NULL). */
double ms_cells_energy(const ms_cells *c);
void ms_cells_energy_parts(const ms_cells *c, double *F_ch, double *F_int);
/* The same in a distributed run, from each rank's own cells (collective;
 * the parts are summed per cell, then in cell order, so the result is the
 * serial one bitwise); without MPI, ms_cells_energy_parts. */
int ms_cells_energy_parts_all(const ms_cells *c, double *F_ch, double *F_int, ms_err *err);

/* The fields of a frame: at every fine vertex the largest and the second
 * largest phi_i (p1, p2; -1 where there are none) and their cells (c1, c2;
 * -1), over the cells in index order, the first cell winning a tie.  In a
 * distributed run (collective) each rank passes a range of the fine
 * vertices, [from, to), the ranges of ranks 0, 1, ... following on from
 * each other from 0 to nv, and receives the values there (p1[v - from]
 * ...): each vertex comes from the owner of its lowest covering cell, the
 * serial values bitwise, without moving any cell; a rank that holds a
 * small part of the fine mesh works over its held supports only.  On one
 * rank (or with every cell on every rank) any range, computed here. */
int ms_cells_phi_top2_range(const ms_cells *c, int from, int to, double *p1, int *c1,
                            double *p2, int *c2, ms_err *err);
/* The same, complete on rank 0 (the other ranks' arrays are not touched
 * and may be NULL). */
int ms_cells_phi_top2(const ms_cells *c, double *p1, int *c1, double *p2, int *c2, ms_err *err);

/* Forget every cell's stored factorisation (the GMRES preconditioner kept
 * from an earlier step), so that the next step factorises afresh.  Used at
 * checkpoints: a restarted run cannot have the old factorisation, so the
 * continuing run drops it too and both stay bitwise identical. */
void ms_cells_reset_solvers(ms_cells *c);

/* Distributed runs (collective; no-ops on one rank): rank 0 receives every
 * cell it does not own from its owner (its halo copies are replaced: after
 * a failed step they lack the step's last exchange), for the failed state's
 * frame (model.c, cells_failed.vtp).  The extra cells are dropped at the
 * start of the next step. */
int ms_cells_gather_root(ms_cells *c, ms_err *err);

/* The record of the last good state in a distributed run: each rank keeps
 * a copy of its own cells (ms_cells_record_take, before the step), c->t and
 * c->step of the recorded state included: a pack per cell, read with
 * ms_cells_record_next.  Each rank writes such a record into its part of
 * a checkpoint (checkpoint.c), the last good state after a failure too. */
typedef struct ms_cells_record {
    double *buf;
    size_t len, cap;
    double t;
    long step;
} ms_cells_record;
int ms_cells_record_take(const ms_cells *c, ms_cells_record *r, ms_err *err);
/* One cell of a record: its per-cell values and its per-vertex arrays as
 * doubles, n each: vid, hop, phi, mu, phi_old, mu_old (phi and mu where
 * have_old is 0), mloc, mold -- the checkpoint's /cells arrays. */
typedef struct ms_cell_packed {
    int index, n, have_old, support_updates, n_neigh;
    double e[3], centre[3], com[3], mass, mass0;
    long n_factor, n_solves;
    uint64_t rng[4];
    const double *vertex[8];
} ms_cell_packed;
/* The cell at buf[*at] of a record of len doubles into *v, *at moved past
 * it: 1, or 0 at the end, -1 for a truncated pack. */
int ms_cells_record_next(const double *buf, size_t len, size_t *at, ms_cell_packed *v);
void ms_cells_record_free(ms_cells_record *r);

/* Distributed runs (collective; no-ops on one rank): give every rank its
 * cells and their halo, dropping the others (every cell built on every
 * rank before). */
int ms_cells_distribute(ms_cells *c, ms_err *err);
/* The same without any rank building or reading every cell (the set-up,
 * cellinit.c, and a restart, checkpoint.c): the cells are appended as
 * placeholders (ms_cells_add_absent: the per-cell values of a pack, its
 * support size and a ball that holds its support, ms_cells_support_ball),
 * and the distribution asks load for the pack (ms_cells_pack_make,
 * ms_cells_pack_new) of each cell this rank needs; *pack is then freed
 * here, and the pack's per-cell values replace the placeholder's. */
int ms_cells_add_absent(ms_cells *c, const ms_cell_packed *v, const double ball[4], ms_err *err);
void ms_cells_support_ball(const ms_cells *c, const int *vid, int n, double ball[4]);
double *ms_cells_pack_make(const ms_cell_packed *v);
/* A fresh start without any rank building every cell (cellinit.c): cell
 * number index built from the values phi at the ascending vertices vid as
 * ms_cells_add_values would (its random stream from index), returned as a
 * pack; and after the distribution the
 * owners' per-cell values (centres, directions, random streams, balls) on
 * every rank, in place of the placeholders' estimates (collective). */
int ms_cells_pack_new(ms_cells *c, int index, const int *vid, const double *phi, int n,
                      double **pack, ms_err *err);
int ms_cells_share_values(ms_cells *c, ms_err *err);
int ms_cells_distribute_loading(ms_cells *c,
                                int (*load)(void *ctx, int i, double **pack, ms_err *err),
                                void *ctx, ms_err *err);

/* Distributed runs (collective): the failure of the lowest cell index over
 * the ranks (bad: the first failing cell here, < 0 for none; rc and err its
 * status and message), in err on every rank; MS_OK when no cell failed. */
int ms_cells_agree_failure(const ms_cells *c, int bad, int rc, ms_err *err);

/* 1 when this rank solves cell i (always on one rank) */
int ms_cells_owns(const ms_cells *c, int i);

/* phi of cell i at fine vertex v (-1 outside its support). */
double ms_cell_phi_at(const ms_cell *cl, int v);

#endif
