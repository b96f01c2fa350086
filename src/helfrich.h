/*
 * The tissue scale: L2 gradient flow of the Canham/Helfrich energy
 * F = int 1/2 kappa(x) H^2 with area and enclosed volume held by Lagrange
 * multipliers (docs/model.md, MODEL.md s.3-4).  See helfrich.c for the
 * equations and the discretisation.
 *
 * Life cycle: ms_helfrich_init (takes a copy of the mesh) -> set kappa and
 * targets -> ms_helfrich_step many times -> ms_helfrich_free.
 */
#ifndef MS_HELFRICH_H
#define MS_HELFRICH_H

#include "fem.h"
#include "geometry.h"
#include "mesh.h"
#include "sparse.h"

typedef struct ms_helfrich_opts {
    double area_target;    /* A_0 (<= 0: the initial area) */
    double volume_start;   /* V at t = 0 of the ramp (<= 0: initial volume) */
    double volume_end;     /* V target after the ramp (<= 0: volume_start) */
    double ramp_start;     /* time at which the ramp begins (default 0) */
    double ramp_time;      /* linear ramp from volume_start to volume_end */
    int exact_constraints; /* 1: Newton on (lambda_A, lambda_V) so that A and
                              V hit their targets to round-off every step;
                              0: only the linearised drift-correcting rows */
} ms_helfrich_opts;

/* Wall-clock seconds spent per phase (accumulated over steps). */
typedef struct ms_helfrich_timers {
    double assemble, factor, solve, constraints, geometry;
    double prefactor; /* ms_helfrich_prefactor (assembly and factorisation, outside the steps) */
} ms_helfrich_timers;

typedef struct ms_helfrich {
    ms_mesh mesh;   /* current surface X^n (owned) */
    ms_topo topo;
    ms_geom geom;   /* geometry of mesh, always fresh */
    ms_helfrich_opts opts;
    double *kappa;  /* [nv] bending rigidity, caller may write (default 1) */
    double *H;      /* [nv] mean curvature from the last solve (BGN variable) */
    double *vn;     /* [nv] normal velocity of the last step */
    double t;       /* time */
    long step;
    double lambda_A, lambda_V;
    int newton_iters;      /* iterations of the last constraint solve */
    double energy;         /* F at the current state */
    /* linear algebra */
    ms_csr S;              /* cotangent stiffness, vertex pattern */
    int *S_slots;          /* [nf][9] */
    ms_csr L;              /* the (H, X) system, 4 unknowns per vertex */
    int *hh, *xx;          /* per adjacency entry p: slot of (H_i,H_j), (X_i,d X_j,d)[3] */
    int *hx, *xh;          /* per vertex: slots (H_i, X_i,d)[3], (X_i,d, H_i)[3] */
    ms_lu lu;              /* factorisation of L at an earlier step (its numeric factors
                              only on a rank that solves: see lu_valid) */
    int lu_valid;          /* a factorisation is in use.  In a distributed step with more
                              than three ranks, the ranks that solve no right-hand side
                              keep its bookkeeping (lu_dt, lu_age, lu_cost, lu_kappa,
                              the counts) but no factors (helfrich.c, solves_none) */
    double lu_dt;          /* time step the factorised matrix was built with */
    double *lu_kappa;      /* [nv] the rigidity the factorised matrix was built with */
    double *kappa_ratio;   /* [nv] lu_kappa / kappa of the current step (scratch) */
    int kappa_rescale;     /* 1 (default): the preconditioner rescales the H unknowns
                              by lu_kappa / kappa (helfrich.c); 0: the factorisation
                              as it is (for comparisons) */
    int lu_age;            /* steps since the last factorisation */
    int max_lu_age;        /* refactor at least every so many steps (default 200) */
    double lu_cost;        /* cost since the last factorisation, in solves */
    int gmres_iters;       /* largest GMRES iteration count of the last step */
    long n_factor;         /* factorisations so far (also those of ms_helfrich_prefactor) */
    long n_prefactor;      /* of them, done ahead by ms_helfrich_prefactor */
    double lu_bytes_max;   /* the largest factors held on this rank (ms_lu_bytes) */
    ms_gmres_ws gmres;     /* GMRES of the first right-hand side; n_solves counts all three */
    ms_gmres_ws gmres_more[2]; /* the other two, solved concurrently */
    int distributed;       /* 1: every MPI rank steps this surface alike (the coupled model,
                              par.h), and the three solves are shared out over the ranks */
    double *work;          /* scratch: rhs, 3 solutions, positions, 2 more rhs */
    ms_helfrich_timers timers;
} ms_helfrich;

int ms_helfrich_init(ms_helfrich *s, const ms_mesh *m, const ms_helfrich_opts *o, ms_err *err);
void ms_helfrich_free(ms_helfrich *s);

/* Volume target at time t (the ramp). */
double ms_helfrich_volume_target(const ms_helfrich *s, double t);

/* Forget the stored factorisation (see ms_cells_reset_solvers): the next
 * step factorises afresh, as a restarted run must. */
void ms_helfrich_reset_solver(ms_helfrich *s);

/* One step of size dt from s->t.  On failure (solver, NaN, inverted or
 * degenerate triangle, constraint lost) the state is left unchanged (the
 * last good surface) and an error with a diagnosis is returned. */
int ms_helfrich_step(ms_helfrich *s, double dt, ms_err *err);

/* If the next step, of size dt, would factorise afresh (no factorisation
 * yet, another dt, or the renewal rule asked for one), factorise now the
 * system of the current surface and kappa, and return 1 (else 0).  The
 * next step then uses it as its GMRES preconditioner like one it made
 * itself.  Meant to run while the cells step, on another thread (the model
 * passes it to ms_cells_step as a side job): the factorisation is the
 * serial part of the surface step.  The matrix lags the step's own by the
 * rigidity update in between (kappa changes where neighbour counts
 * change), which only a preconditioner sees.  A failed factorisation is
 * dropped (0): the step then factorises and reports. */
int ms_helfrich_prefactor(ms_helfrich *s, double dt);

/* max_i |v_n,i| of the last step */
double ms_helfrich_vmax(const ms_helfrich *s);

#endif
