/*
 * A run with cells (see model.h): set-up from the configuration, the time
 * loop and the outputs.
 *
 * Fine mesh: the surface mesh refined k times, k the smallest level with
 * 4.16 eps / (h_surface / 2^k) >= [cells] resolution (h the mean edge
 * length).  Seeds: Thomson minimum (64 restarts; fewer above N = 512) or uniform random points
 * on the unit sphere, scaled by the surface radius and snapped to the
 * nearest fine vertex; each cell gets the area packing * |Gamma| / n.
 * Neighbours are recomputed after every step (they are cheap: one pass over
 * the supports).
 *
 * The coupled step t^n -> t^{n+1} (operator splitting, MODEL.md s.1):
 *  1. neighbours of every cell from phi^n (computed after the last step);
 *  2. kappa^n on the surface vertices: kappa(n_j) of the cell j whose centre
 *     of mass is nearest, smoothed by one implicit heat step
 *     (M + s S) kappa = M kappa_raw (lumped M, cotangent S, s the pseudo
 *     time, default (cell radius)^2/4);  with kappa_mode = constant, kappa;
 *  3. surface step (helfrich.c) for v_n, H, X^{n+1} and the multipliers;
 *  4. the fine mesh follows (barycentric), giving the fine mesh velocity
 *     u = (X^{n+1} - X^n)/tau;
 *  5. cell step on Gamma^{n+1} with the relative material velocity
 *     w = v_n n - u and the old/new lumped masses (cells.c);
 *  6. every e_i is carried to the new tangent plane and rotated by its
 *     noise increment (in the cell step).
 * Neither F_CH + F_INT in the surface equations nor kappa's dependence on
 * phi in the cell equations is taken into account (as in the paper).
 */
#include "model.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <time.h>
#include <unistd.h>

#include "cellinit.h"
#include "checkpoint.h"
#include "meshio.h"
#include "render.h"
#include "simulation.h"
#include "par.h"
#include "status.h"
#include "thomson.h"
#include "watchdog.h"

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

double ms_kappa_of_neighbours(int n, double k_fac, double k_lower)
{
    return k_fac * (tanh(-fabs((double)n - 6)) + 1) + k_lower;
}

static int update_kappa(ms_model *m, ms_err *err);

void ms_model_free(ms_model *m)
{
    if (!m)
        return;
    free(m->kappa_raw);
    free(m->nearest);
    free(m->com);
    free(m->fine_prev);
    free(m->fine_vel);
    ms_csr_free(&m->smooth);
    free(m->smooth_slots);
    ms_lu_free(&m->smooth_lu);
    ms_gmres_ws_free(&m->smooth_ws);
    free(m->prev_com);
    free(m->frame_t);
    ms_cells_free(&m->cells);
    ms_finemesh_free(&m->fm);
    ms_helfrich_free(&m->surf);
    memset(m, 0, sizeof *m);
}

/* The cells' start: the lowest of the Thomson minima, a cell in each
 * point's Voronoi region (cellinit.c), each rank's own cells and halo, and
 * the neighbours (collective in a distributed run) */
static int seed_cells(ms_model *m, double area_each, ms_err *err)
{
    const ms_config_cells *cc = &m->cfg.cells;
    double *x = malloc((size_t)cc->n * 3 * sizeof(double));
    if (!x)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory for seed points");
    /* thomson: the lowest of 64 local minima of the Thomson energy (the
     * global one for N = 12, 32, 92); above N = 512 fewer, so that the
     * restarts (each O(N^2) per iteration, ~N^2.4 in all) cost about what
     * 64 cost at N = 512: 5 at N = 1472, where the lowest of 64 is not the
     * global minimum either (the minima then differ by ~1e-6 relative).  random: the local minimum reached
     * from one set of uniform random points.  Raw random points cannot be
     * used: their Voronoi regions are very unequal (for N = 92 the smallest
     * holds ~0.4 of the mean area, and even 200 Lloyd steps leave 0.885)
     * while every region must hold a cell of 0.94 of the mean; a single
     * local minimisation equalises the areas but keeps the defects its
     * random start falls into (for N = 92, 73 % of starts end away from the
     * global minimum) */
    int restarts = 1;
    if (cc->placement == MS_PLACEMENT_THOMSON) {
        restarts = cc->thomson_restarts;
        if (restarts == 0) {
            restarts = 64;
            if (cc->n > 512)
                restarts = (int)fmax(4.0, ceil(64.0 * pow(512.0 / cc->n, 2.4)));
        }
    }
    int rc = ms_thomson(cc->n, (uint64_t)cc->seed, restarts, x, NULL, err);
    if (rc == MS_WARN_NOT_CONVERGED)
        rc = MS_OK;
    if (rc >= 0) {
        double R = sqrt(m->surf.geom.area / (4 * M_PI));
        for (int i = 0; i < 3 * cc->n; ++i)
            x[i] *= R;
        rc = ms_cells_seed_voronoi(&m->cells, x, cc->n, area_each, err);
    }
    free(x);
    rc = ms_par_agree(rc, err); /* distributed runs: all ranks go on, or none */
    if (rc >= 0 && !m->cells.need) /* each rank keeps its cells and their halo (cells.h; the
                                      * Voronoi seeding distributes them itself) */
        rc = ms_cells_distribute(&m->cells, err);
    if (rc >= 0)
        rc = ms_cells_neighbours(&m->cells, err);
    return rc;
}

/* seed: the cells' start (Thomson points, Voronoi regions, their
 * distribution, neighbours and the first kappa); without it the cells are
 * left empty for ms_checkpoint_load, which replaces them, kappa, the
 * surface and the fine mesh with the checkpoint's */
static int model_init(ms_model *m, const ms_config *c, int seed, ms_err *err)
{
    memset(m, 0, sizeof *m);
    m->cfg = *c;
    const ms_config_cells *cc = &c->cells;
    if (cc->n < 2)
        return ms_err_set(err, MS_ERR_ARG, "[cells] n = %d: a run with cells needs n >= 2", cc->n);
    if (c->surface.kappa_mode == MS_KAPPA_NEIGHBOURS && !c->surface.evolve)
        return ms_err_set(err, MS_ERR_ARG,
                          "[surface] kappa_mode = neighbours on a fixed surface has no effect: "
                          "set evolve = true");
    if (c->surface.evolve && c->surface.reduced_volume < 1 && c->surface.perturbation == 0 &&
        !c->surface.mesh[0])
        return ms_err_set(err, MS_ERR_ARG,
                          "[surface] reduced_volume = %g < 1 needs perturbation > 0: an exact "
                          "sphere cannot lower its volume at fixed area",
                          c->surface.reduced_volume);
    ms_mesh mesh;
    int rc;
    if (c->surface.mesh[0]) {
        MS_TRY(ms_mesh_read(c->surface.mesh, &mesh, err));
        if ((rc = ms_mesh_validate(&mesh, err)) < 0) {
            ms_mesh_free(&mesh);
            return rc;
        }
    } else if (c->surface.evolve) {
        MS_TRY(ms_start_shape(&mesh, c->surface.level, c->surface.radius, c->surface.branch,
                              c->surface.perturbation, err));
    } else {
        MS_TRY(ms_mesh_icosphere(&mesh, c->surface.level, c->surface.radius, err));
    }
    double A0 = ms_mesh_area(&mesh);
    ms_helfrich_opts ho = {.area_target = A0,
                           .volume_start = ms_mesh_volume(&mesh),
                           .volume_end = c->surface.reduced_volume * pow(A0, 1.5) / (6 * sqrt(M_PI)),
                           .ramp_time = c->surface.ramp_time,
                           .exact_constraints = 1};
    rc = ms_helfrich_init(&m->surf, &mesh, &ho, err);
    if (rc < 0) {
        ms_mesh_free(&mesh);
        return rc;
    }
    m->surf.distributed = 1; /* under MPI every rank steps it: share the solves */
    for (int i = 0; i < mesh.nv; ++i)
        m->surf.kappa[i] = c->surface.kappa;
    m->surf.energy = ms_geom_bending_energy(&m->surf.geom, m->surf.kappa);
    /* fine level from the resolution */
    double h = ms_mesh_mean_edge(&m->surf.mesh, &m->surf.topo);
    int k = 0;
    while (k < 8 && 4.16 * cc->eps / (h / (double)(1 << k)) < cc->resolution)
        k++;
    double fine_h = h / (double)(1 << k);
    if (4.16 * cc->eps / fine_h < cc->resolution) {
        ms_mesh_free(&mesh);
        ms_model_free(m);
        return ms_err_set(err, MS_ERR_ARG,
                          "[cells] resolution %g with eps %g needs fine h %.3g: more than 8 "
                          "refinements of the surface mesh",
                          cc->resolution, cc->eps, 4.16 * cc->eps / cc->resolution);
    }
    double area_each = cc->packing * m->surf.geom.area / cc->n;
    if (area_each < 4 * M_PI * 16 * cc->eps * cc->eps) {
        ms_mesh_free(&mesh);
        ms_model_free(m);
        return ms_err_set(err, MS_ERR_ARG,
                          "[cells] n = %d: each cell would have area %.3g, less than a disk of "
                          "radius 8 eps: too many cells for this surface",
                          cc->n, area_each);
    }
    /* every rank goes on, or none (a rank without memory for its own state
     * must not leave the others in the collectives below) */
    /* lazy: the ranks other than the node's first compute the fine
     * positions and geometry only where their cells read them (finemesh.h,
     * ms_finemesh_ensure), from the start on; node rank 0 builds the whole
     * mesh */
    const int lazy = ms_par_size() > 1;
    if ((rc = ms_par_agree(ms_finemesh_build_shared(&m->fm, &mesh, k, lazy, err), err)) < 0) {
        ms_mesh_free(&mesh);
        ms_model_free(m);
        return rc;
    }
    /* a rank that moves the fine mesh lazily (model_substep) keeps resident
     * only what it brings up to date: rank 0 too, whose outputs compute the
     * rest on the side (write_cells_shared, the checkpoint's /fine/x, the
     * picture) */
    m->fm.release_stale = ms_par_size() > 1;
    m->fm.macro_x = m->surf.mesh.x; /* the same positions as mesh's, which goes */
    /* a run on one node: its ranks keep one copy of the fine positions,
     * masses and normals, each rank updating a share of it (finemesh.h,
     * ms_finemesh_share_state), instead of each the part its cells read.
     * Not with MORPHOSURF_TEST_SPARSE, which stands for many ranks (each
     * reading a small part), so that the tests keep the lazy path */
    if (ms_par_size() > 1 && ms_par_node_size() == ms_par_size() &&
        !getenv("MORPHOSURF_TEST_SPARSE")) {
        const int shared = ms_par_agree(ms_finemesh_share_state(&m->fm, &m->surf.mesh, err), err);
        if (shared < 0) {
            ms_mesh_free(&mesh);
            ms_model_free(m);
            return shared;
        }
    }
    ms_mesh_free(&mesh);
    ms_cell_params p;
    ms_cell_params_default(&p);
    p.eps = cc->eps;
    p.Ca = cc->Ca;
    p.In = cc->In;
    p.a_rep = cc->a_rep;
    p.a_att = cc->a_att;
    p.v0 = cc->v0;
    p.D_r = cc->D_r;
    p.delta = cc->delta;
    p.margin = cc->margin;
    p.solver_rtol = cc->solver_rtol;
    p.seed = (uint64_t)cc->seed;
    p.mu_form = cc->degennes_form;
    p.propulsion = cc->propulsion;
    p.interaction_sums = cc->interaction_sums;
    p.solver = cc->solver;
    p.coarse_reuse = cc->coarse_reuse;
    p.migrate_gap = cc->migrate_gap;
    p.share_work = cc->share_work;
    if ((rc = ms_cells_init(&m->cells, &m->fm, &p, err)) < 0) {
        ms_model_free(m);
        return rc;
    }
    if (seed)
        rc = seed_cells(m, area_each, err);
    if (rc >= 0 && !(m->prev_com = malloc((size_t)cc->n * 3 * sizeof(double))))
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory");
    if (rc < 0) {
        ms_model_free(m);
        return rc;
    }
    for (int i = 0; i < m->cells.n; ++i)
        memcpy(m->prev_com + 3 * i, m->cells.cell[i].com, 3 * sizeof(double));
    m->com = malloc((size_t)cc->n * 3 * sizeof(double));
    if (!(m->nearest = malloc((size_t)m->surf.mesh.nv * sizeof(int))) || !m->com) {
        ms_model_free(m);
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory");
    }
    if (c->surface.evolve) {
        const int nvs = m->surf.mesh.nv, nvm = m->fm.nv_level[0];
        const size_t nvel = (size_t)(nvm > nvs ? nvm : nvs) * 3; /* also update_kappa's scratch */
        m->kappa_raw = malloc((size_t)nvs * sizeof(double));
        m->fine_prev = malloc(nvel * sizeof(double));
        m->fine_vel = malloc(nvel * sizeof(double));
        if (!m->kappa_raw || !m->fine_prev || !m->fine_vel)
            rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the coupling");
        if (rc >= 0)
            rc = ms_fem_matrix(&m->smooth, &m->surf.topo, err);
        if (rc >= 0 && !(m->smooth_slots = ms_fem_slots(&m->smooth, &m->surf.mesh, err)))
            rc = MS_ERR_NOMEM;
        if (rc >= 0)
            rc = ms_gmres_ws_init(&m->smooth_ws, nvs, MS_MODEL_SMOOTH_ITERS, err);
        double rc_cell = sqrt(area_each / M_PI);
        m->smooth_time = c->surface.kappa_smoothing > 0 ? c->surface.kappa_smoothing
                                                        : rc_cell * rc_cell / 4;
        if (rc >= 0 && seed)
            rc = update_kappa(m, err);
        if (rc < 0) {
            ms_model_free(m);
            return rc;
        }
        m->surf.energy = ms_geom_bending_energy(&m->surf.geom, m->surf.kappa);
    }
    return MS_OK;
}

int ms_model_init(ms_model *m, const ms_config *c, ms_err *err)
{
    return model_init(m, c, 1, err);
}

int ms_model_init_unseeded(ms_model *m, const ms_config *c, ms_err *err)
{
    return model_init(m, c, 0, err);
}

void ms_model_nearest_cells(ms_model *m, int *nearest)
{
    /* a grid search over the centres (ms_nearest_points): O(nv + N) */
    for (int j = 0; j < m->cells.n; ++j)
        memcpy(m->com + 3 * j, m->cells.cell[j].com, 3 * sizeof(double));
    ms_nearest_points(m->surf.mesh.nv, m->surf.mesh.x, m->cells.n, m->com, nearest);
}

/* kappa on the surface vertices from the neighbour counts, smoothed */
static int update_kappa(ms_model *m, ms_err *err)
{
    ms_helfrich *h = &m->surf;
    const int nv = h->mesh.nv;
    if (m->cfg.surface.kappa_mode != MS_KAPPA_NEIGHBOURS) {
        for (int i = 0; i < nv; ++i)
            h->kappa[i] = m->cfg.surface.kappa;
        return MS_OK;
    }
    ms_model_nearest_cells(m, m->nearest);
    for (int i = 0; i < nv; ++i)
        m->kappa_raw[i] = ms_kappa_of_neighbours(m->cells.cell[m->nearest[i]].n_neigh,
                                                 m->cfg.surface.k_fac, m->cfg.surface.k_lower);
    /* one implicit heat step (M + s S) kappa = M kappa_raw, by GMRES
     * preconditioned with the factors of an earlier step's matrix: the
     * surface moves little in a step, so 5 to 8 iterations reach the
     * tolerance for 20 steps and more (N = 92, level 4: about 0.6 ms,
     * where the factorisation took 3.5 ms).  Factorised afresh where there
     * are no factors (the first step, after a restart or a checkpoint:
     * reset_solvers, so that both runs go on alike), after a step that took
     * more than MS_MODEL_SMOOTH_STALE iterations, and where GMRES did not
     * converge.  The start is kappa_raw, so the result depends only on the
     * state and the factors, as on every rank. */
    ms_fem_assemble(&m->smooth, &h->mesh, &h->geom, m->smooth_slots, m->smooth_time, NULL, 0.0);
    for (int i = 0; i < nv; ++i)
        m->smooth.val[ms_csr_slot(&m->smooth, i, i)] += h->geom.mass[i];
    double *rhs = m->fine_vel; /* scratch, overwritten below */
    for (int i = 0; i < nv; ++i)
        rhs[i] = h->geom.mass[i] * m->kappa_raw[i];
    int rc = MS_OK;
    for (int attempt = 0; attempt < 2; ++attempt) {
        const int fresh = !m->smooth_lu.numeric || m->smooth_refactor || attempt > 0;
        if (fresh) {
            if ((rc = ms_lu_factor(&m->smooth_lu, &m->smooth, err)) < 0)
                break;
            m->smooth_factorisations++;
            m->smooth_refactor = 0;
        }
        memcpy(h->kappa, m->kappa_raw, (size_t)nv * sizeof(double));
        int its = 0;
        rc = ms_gmres(&m->smooth, &m->smooth_lu, &m->smooth, rhs, h->kappa,
                      MS_MODEL_SMOOTH_RTOL, MS_MODEL_SMOOTH_ITERS, &its, &m->smooth_ws, err);
        if (rc == MS_WARN_NOT_CONVERGED && !fresh)
            continue;
        if (rc == MS_WARN_NOT_CONVERGED)
            rc = ms_err_set(err, MS_ERR_SOLVE, "GMRES did not converge in %d iterations with "
                            "fresh factors", MS_MODEL_SMOOTH_ITERS);
        if (its > MS_MODEL_SMOOTH_STALE)
            m->smooth_refactor = 1;
        break;
    }
    for (int i = 0; i < nv && rc >= 0; ++i)
        if (!isfinite(h->kappa[i]))
            rc = ms_err_set(err, MS_ERR_NUMERIC, "kappa = %g at surface vertex %d", h->kappa[i], i);
    if (rc < 0)
        return ms_err_prefix(err, rc, "step %ld (t = %.6g): smoothing the rigidity "
                                      "([surface] kappa_smoothing = %g)",
                             m->step + 1, m->t, m->smooth_time);
    return MS_OK;
}

static void surface_prefactor(void *ctx)
{
    ms_model *m = ctx;
    ms_helfrich_prefactor(&m->surf, m->prefactor_dt);
}

/*
 * One step of size dt without fallback.  *surface_failed is set when the
 * surface step failed: it then left the surface, the fine mesh and the cells
 * untouched (helfrich.c accepts a candidate only after its watchdogs), so
 * the caller may retry with a smaller step.
 */
static int model_substep(ms_model *m, double dt, int *surface_failed, ms_err *err)
{
    *surface_failed = 0;
    /* [surface] hold_time: the cells relax on the start shape first; the
     * surface's own clock (and its volume ramp) starts when it moves */
    const int hold = m->cfg.surface.evolve && m->t < m->cfg.surface.hold_time - 1e-12;
    if (hold) {
        MS_TRY(update_kappa(m, err));
        m->cells.mesh_velocity = NULL;
        /* the surface holds still, so no move would release the fine state
         * that this rank does not read (finemesh.h, release_stale): one
         * move to the same positions marks it stale; the cells bring their
         * part up to date, bitwise as it was */
        if (m->fm.release_stale && m->fm.all_current && ms_par_size() > 1 &&
            ms_cells_read_part_of_fine(&m->cells))
            MS_TRY(ms_finemesh_move(&m->fm, &m->surf.mesh, err));
    } else if (m->cfg.surface.evolve) {
        double t0 = wall();
        MS_TRY(update_kappa(m, err));
        double t1 = wall();
        int rc = ms_helfrich_step(&m->surf, dt, err);
        double t2 = wall();
        m->coupling_seconds += t1 - t0;
        m->kappa_seconds += t1 - t0;
        m->surface_seconds += t2 - t1;
        if (rc < 0) {
            *surface_failed = rc == MS_ERR_NUMERIC || rc == MS_ERR_SOLVE;
            return rc;
        }
        /* the mesh velocity at the macro vertices (the first fine ids), the
         * only ones the transport reads (cells.h, mesh_velocity) */
        const int nvm = m->fm.nv_level[0];
        memcpy(m->fine_prev, m->fm.mesh.x, (size_t)nvm * 3 * sizeof(double));
        /* lazily where a rank's cells read a small part of the fine mesh (a
         * distributed run): it then updates only the fine vertices they read
         * (finemesh.h, ms_finemesh_move; cells.c, ensure_geometry) */
        rc = ms_par_size() > 1 && ms_cells_read_part_of_fine(&m->cells)
                 ? ms_finemesh_move(&m->fm, &m->surf.mesh, err)
                 : ms_finemesh_update(&m->fm, &m->surf.mesh, err);
        if (rc < 0)
            return rc;
        m->fine_interpolated = 1;
        for (int k = 0; k < 3 * nvm; ++k)
            m->fine_vel[k] = (m->fm.mesh.x[k] - m->fine_prev[k]) / dt;
        m->cells.mesh_velocity = m->fine_vel;
        ms_cells_geometry_changed(&m->cells);
        m->coupling_seconds += wall() - t2;
    }
    /* the surface's next factorisation, if the next step needs one, on one
     * thread while the others solve cells (ms_helfrich_prefactor) */
    if (m->cfg.surface.evolve && !hold) {
        m->prefactor_dt = dt;
        m->cells.side_job = surface_prefactor;
        m->cells.side_ctx = m;
    }
    int rc_cells = ms_cells_step(&m->cells, dt, err);
    m->cells.side_job = NULL;
    m->cells.side_ctx = NULL;
    MS_TRY(rc_cells);
    /* what the steps do not check themselves (watchdog.h): finite fields,
     * conserved cell areas, supports that have not run away, the surface */
    MS_TRY(ms_watchdog_model(m, NULL, err));
    MS_TRY(ms_cells_neighbours(&m->cells, err));
    m->t += dt;
    return MS_OK;
}

/*
 * A step of size dt; if the surface step fails (a constraint that cannot be
 * met, an inverted triangle, a solver that does not converge), the step is
 * done as two of dt/2, recursively down to dt/2^MS_MODEL_MAX_SPLIT.  The
 * typical case: lowering the volume at fixed area close to a sphere, where
 * the area and volume responses are nearly parallel and the multipliers
 * large, so the constraint Newton iteration does not converge for the full
 * step.  Deterministic, so restarts reproduce it; counted in m->n_split.
 */
static int model_step_split(ms_model *m, double dt, int depth, ms_err *err)
{
    int surface_failed = 0;
    int rc = model_substep(m, dt, &surface_failed, err);
    if (rc >= 0 || !surface_failed)
        return rc;
    if (depth >= MS_MODEL_MAX_SPLIT) { /* the diagnosis, then what was tried */
        char msg[sizeof err->msg];
        snprintf(msg, sizeof msg, "%s", err ? err->msg : "");
        return ms_err_set(err, rc, "%s (also after halving the step %d times, to %g)", msg, depth,
                          dt);
    }
    m->n_split++;
    MS_TRY(model_step_split(m, 0.5 * dt, depth + 1, err));
    return model_step_split(m, 0.5 * dt, depth + 1, err);
}

int ms_model_step(ms_model *m, double dt, ms_err *err)
{
    if (!(dt > 0) || !isfinite(dt))
        return ms_err_set(err, MS_ERR_ARG, "time step %g must be positive", dt);
    double t_end = m->t + dt;
    MS_TRY(model_step_split(m, dt, 0, err));
    m->t = t_end; /* the same time as one full step, whatever the split */
    m->step++;
    return MS_OK;
}

double ms_model_angular_momentum(ms_model *m)
{
    double L[3] = {0, 0, 0}, norm = 0;
    for (int i = 0; i < m->cells.n; ++i) {
        const double *c = m->cells.cell[i].com, *q = m->prev_com + 3 * i;
        double d[3] = {c[0] - q[0], c[1] - q[1], c[2] - q[2]};
        L[0] += c[1] * d[2] - c[2] * d[1];
        L[1] += c[2] * d[0] - c[0] * d[2];
        L[2] += c[0] * d[1] - c[1] * d[0];
        norm += sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) *
                sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        memcpy(m->prev_com + 3 * i, c, 3 * sizeof(double));
    }
    return norm > 0 ? sqrt(L[0] * L[0] + L[1] * L[1] + L[2] * L[2]) / norm : 0.0;
}

void ms_model_neighbour_histogram(const ms_model *m, int hist[32])
{
    memset(hist, 0, 32 * sizeof(int));
    for (int i = 0; i < m->cells.n; ++i) {
        int k = m->cells.cell[i].n_neigh;
        hist[k < 31 ? k : 31]++;
    }
}

void ms_model_phi_top2(const ms_model *m, double *p1, int *c1, double *p2, int *c2)
{
    ms_cells_phi_top2(&m->cells, p1, c1, p2, c2, NULL); /* one rank: cannot fail */
}

/* The fields at every fine vertex (ms_cells_phi_top2), complete on rank 0,
 * for a run on one rank and the picture.  Collective in a distributed run:
 * the allocation is agreed on before any exchange. */
typedef struct {
    double *p1, *p2;
    int *c1, *c2;
} top2_fields;

static void top2_free(top2_fields *f)
{
    free(f->p1);
    free(f->p2);
    free(f->c1);
    free(f->c2);
    memset(f, 0, sizeof *f);
}

static int top2_compute(const ms_model *m, top2_fields *f, ms_err *err)
{
    /* every rank where each holds every cell (ms_cells_phi_top2) */
    const size_t nv = ms_par_root() || !m->cells.need ? (size_t)m->fm.mesh.nv : 0;
    f->p1 = malloc((nv + 1) * sizeof(double));
    f->p2 = malloc((nv + 1) * sizeof(double));
    f->c1 = malloc((nv + 1) * sizeof(int));
    f->c2 = malloc((nv + 1) * sizeof(int));
    long ok = f->p1 && f->p2 && f->c1 && f->c2;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    int rc = ok ? ms_cells_phi_top2(&m->cells, f->p1, f->c1, f->p2, f->c2, err)
                : ms_err_set(err, MS_ERR_NOMEM, "out of memory for the cells' fields");
    if (rc < 0)
        top2_free(f);
    return rc;
}

/* every fine vertex up to date for a frame on one rank (only a
 * distributed run's fine mesh follows the surface lazily, model_substep) */
static void fine_complete(ms_model *m)
{
    ms_finemesh_ensure_all(&m->fm);
}

/* the frame's per-vertex arrays of the cells, for the vertices
 * from .. to - 1: cell (that of phi_max where it is positive, else -1)
 * and its neighbour count */
static void cell_ids(const ms_model *m, const double *p1, const int *c1, int n, int *cell,
                     int *nn)
{
    for (int k = 0; k < n; ++k) {
        cell[k] = nn[k] = -1;
        if (p1[k] > 0) {
            cell[k] = c1[k];
            nn[k] = m->cells.cell[c1[k]].n_neigh;
        }
    }
}

/* " (N MB free on its file system)" for the folder of path, or "" (MPI-IO
 * reports a full disk as an input/output error) */
static const char *free_space_note(const char *path)
{
    static char note[96];
    char dir[4200];
    const char *slash = strrchr(path, '/');
    snprintf(dir, sizeof dir, "%.*s", slash ? (int)(slash - path) : 1, slash ? path : ".");
    struct statvfs fs;
    note[0] = '\0';
    if (statvfs(dir[0] ? dir : "/", &fs) == 0)
        snprintf(note, sizeof note, " (%.1f MB free on its file system)",
                 (double)fs.f_bavail * (double)fs.f_frsize / 1e6);
    return note;
}

static int file_sink(void *ctx, long long off, const char *buf, size_t n)
{
    return ms_par_file_write_at(ctx, off, buf, n);
}

/* A frame of the cells in a distributed run (collective), written by every
 * rank: each its share of the fine vertices and triangles (ms_par_share),
 * with the fields there (ms_cells_phi_top2_range) and the positions
 * computed where its lazy fine mesh is stale, into the one file -- byte for
 * byte the serial one (ms_vtp_part) -- as path.tmp, which rank 0 renames
 * into place once every rank has written.  No rank holds the whole frame. */
static int write_cells_shared(ms_model *m, const char *path, ms_err *err)
{
    const ms_finemesh *fm = &m->fm;
    const int P = ms_par_size(), me = ms_par_rank(), nv = fm->mesh.nv, nf = fm->mesh.nf;
    const int v0 = (int)ms_par_share(nv, me), v1 = (int)ms_par_share(nv, me + 1),
              n = v1 - v0;
    const size_t len = (size_t)n + 1;
    double *p1 = malloc(len * sizeof(double)), *p2 = malloc(len * sizeof(double)), *x = NULL,
           *leads = NULL;
    int *c1 = malloc(len * sizeof(int)), *c2 = malloc(len * sizeof(int)), *cell = NULL,
        *nn = NULL, *cnt = malloc((size_t)P * sizeof(int)), *dis = malloc((size_t)P * sizeof(int));
    char *tmp = malloc(strlen(path) + 5);
    long ok = p1 && p2 && c1 && c2 && cnt && dis && tmp;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN);
    int rc = ok ? MS_OK : ms_err_set(err, MS_ERR_NOMEM, "out of memory for the frame %s", path);
    if (rc == MS_OK)
        rc = ms_par_agree(ms_cells_phi_top2_range(&m->cells, v0, v1, p1, c1, p2, c2, err), err);
    if (rc == MS_OK) { /* after the exchange, which has its own peak */
        x = malloc(3 * len * sizeof(double));
        cell = malloc(len * sizeof(int));
        nn = malloc(len * sizeof(int));
        ok = x && cell && nn;
        ms_par_allreduce(&ok, 1, MS_PAR_MIN);
        if (!ok)
            rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the frame %s", path);
    }
    if (rc == MS_OK) {
        for (int v = v0; v < v1; ++v)
            ms_finemesh_position(fm, v, x + 3 * (size_t)(v - v0));
        cell_ids(m, p1, c1, n, cell, nn);
        const ms_field pf[2] = {{"phi_max", 1, p1}, {"phi_second", 1, p2}};
        const ms_ifield pif[4] = {
            {"cell", cell}, {"n_neigh", nn}, {"cell_max", c1}, {"cell_second", c2}};
        const int f0 = (int)ms_par_share(nf, me), f1 = (int)ms_par_share(nf, me + 1);
        const ms_vtp_part part = {nv, nf, v0, v1, f0, f1, x, fm->mesh.f + 3 * (size_t)f0,
                                  pf, 2, pif, 4, NULL, 0, NULL, 0};
        const int nl = ms_vtp_part_lead_size(&part);
        const long long size = ms_vtp_part_size(&part); /* the same on every rank */
        ok = size >= 0 && (leads = malloc((size_t)P * (size_t)nl * sizeof(double))) != NULL;
        ms_par_allreduce(&ok, 1, MS_PAR_MIN);
        ms_par_file *fp = NULL;
        int e = 0, failed = -1;
        if (ok) {
            for (int q = 0; q < P; ++q) {
                cnt[q] = nl;
                dis[q] = q * nl;
            }
            ms_vtp_part_lead(&part, leads + (size_t)me * (size_t)nl);
            ms_par_allgatherv(leads + (size_t)me * (size_t)nl, nl, leads, cnt, dis);
            sprintf(tmp, "%s.tmp", path);
            if (!(fp = ms_par_file_open(tmp, size, &e, &failed)))
                rc = ms_err_set(err, MS_ERR_IO, "%s: cannot create '%s' (rank %d): %s", path,
                                tmp, failed, strerror(e));
        } else {
            rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory for the frame %s", path);
        }
        if (fp) { /* every rank here, or none */
            int wrc = ms_vtp_part_write(&part, leads, P, me, file_sink, fp, err);
            if ((e = ms_par_file_close(fp, &failed)) != 0)
                rc = ms_err_set(err, MS_ERR_IO, "%s: write failed (rank %d): %s%s", path, failed,
                                strerror(e), free_space_note(path));
            else
                rc = wrc; /* a failing write is in e */
            rc = ms_par_agree(rc, err);
            if (rc == MS_OK && ms_par_root() && rename(tmp, path) != 0)
                rc = ms_err_set(err, MS_ERR_IO, "%s: cannot rename '%s' into place: %s", path,
                                tmp, strerror(errno));
            if (rc != MS_OK && ms_par_root())
                remove(tmp);
        }
        rc = ms_par_agree(rc, err);
    }
    free(p1);
    free(p2);
    free(x);
    free(leads);
    free(c1);
    free(c2);
    free(cell);
    free(nn);
    free(cnt);
    free(dis);
    free(tmp);
    return rc;
}

int ms_model_write_cells_vtp(ms_model *m, const char *path, ms_err *err)
{
    if (ms_par_size() > 1)
        return write_cells_shared(m, path, err);
    top2_fields f = {0};
    fine_complete(m);
    MS_TRY(top2_compute(m, &f, err));
    int rc = MS_OK;
    const int nv = m->fm.mesh.nv;
    int *cell = malloc((size_t)nv * sizeof(int)), *nn = malloc((size_t)nv * sizeof(int));
    if (!cell || !nn) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "out of memory writing cells");
        goto done;
    }
    cell_ids(m, f.p1, f.c1, nv, cell, nn);
    ms_field pf[2] = {{"phi_max", 1, f.p1}, {"phi_second", 1, f.p2}};
    ms_ifield pif[4] = {{"cell", cell}, {"n_neigh", nn}, {"cell_max", f.c1}, {"cell_second", f.c2}};
    rc = ms_vtp_write(path, &m->fm.mesh, pf, 2, pif, 4, NULL, 0, NULL, 0, err);
done:
    free(cell);
    free(nn);
    top2_free(&f);
    return rc;
}

int ms_model_write_surface_vtp(ms_model *m, const char *path, ms_err *err)
{
    const ms_helfrich *h = &m->surf;
    const int nv = h->mesh.nv;
    int *nn = malloc((size_t)nv * sizeof(int));
    if (!nn)
        return ms_err_set(err, MS_ERR_NOMEM, "out of memory writing the surface");
    ms_model_nearest_cells(m, m->nearest);
    for (int i = 0; i < nv; ++i)
        nn[i] = m->cells.cell[m->nearest[i]].n_neigh;
    ms_field pf[5] = {{"H", 1, h->geom.H},
                      {"kappa", 1, h->kappa},
                      {"v_n", 1, h->vn},
                      {"K", 1, h->geom.K},
                      {"normal", 3, h->geom.normal}};
    ms_ifield pif[2] = {{"nearest_cell", m->nearest}, {"n_neigh", nn}};
    int rc = ms_vtp_write(path, &h->mesh, pf, 5, pif, 2, NULL, 0, NULL, 0, err);
    free(nn);
    return rc;
}

int ms_model_write_png(ms_model *m, const char *path, ms_err *err)
{
    top2_fields f = {0};
    MS_TRY(top2_compute(m, &f, err));
    const ms_finemesh *fm = &m->fm;
    const int nv = fm->mesh.nv;
    /* the positions of a lazy fine mesh computed on the side, not made
     * resident (a distributed run's rank 0 holds only what its cells read) */
    ms_mesh pic = fm->mesh;
    double *id = ms_par_root() ? malloc((size_t)nv * sizeof(double)) : NULL,
           *x = id && !fm->all_current ? malloc((size_t)nv * 3 * sizeof(double)) : NULL;
    if (!id || (!fm->all_current && !x)) {
        top2_free(&f);
        free(id);
        return ms_par_root() ? ms_err_set(err, MS_ERR_NOMEM, "out of memory for the picture")
                             : MS_OK;
    }
    if (x) {
        ms_finemesh_interpolate_range(fm, fm->macro_x, 0, nv, x);
        pic.x = x;
    }
    for (int v = 0; v < nv; ++v) /* the cell with the largest phi, where it is positive */
        id[v] = f.p1[v] > 0 ? f.c1[v] : -1;
    top2_free(&f);
    int hist[32];
    ms_model_neighbour_histogram(m, hist);
    char title[160];
    int len = snprintf(title, sizeof title, "t = %.4g   %d cells   neighbours", m->t, m->cells.n);
    for (int q = 0; q < 32 && len < (int)sizeof title - 12; ++q)
        if (hist[q])
            len += snprintf(title + len, sizeof title - (size_t)len, " %d:%d", q, hist[q]);
    ms_render_opts ro;
    ms_render_opts_default(&ro);
    ro.colormap = MS_CMAP_CATEGORICAL;
    ro.field_name = "cell";
    ro.title = title;
    int rc = ms_render_png(path, &pic, id, NULL, &ro, err);
    free(id);
    free(x);
    return rc;
}

static int join(char *buf, size_t n, const char *dir, const char *file, ms_err *err)
{
    int k = snprintf(buf, n, "%s/%s", dir, file);
    if (k < 0 || (size_t)k >= n)
        return ms_err_set(err, MS_ERR_ARG, "output path too long: %s/%s", dir, file);
    return MS_OK;
}

/* a row of series.csv (rank 0), with the cell energies of every rank
 * (ms_cells_energy_parts_all, before) */
static int series_row(ms_model *m, FILE *fp, double Fch, double Fint, ms_err *err)
{
    double Lnorm = ms_model_angular_momentum(m);
    int hist[32];
    ms_model_neighbour_histogram(m, hist);
    double amin = INFINITY, amax = 0;
    for (int i = 0; i < m->cells.n; ++i) {
        amin = fmin(amin, m->cells.cell[i].mass);
        amax = fmax(amax, m->cells.cell[i].mass);
    }
    const ms_geom *g = &m->surf.geom;
    double kmin = INFINITY, kmax = -INFINITY;
    for (int i = 0; i < m->surf.mesh.nv; ++i) {
        kmin = fmin(kmin, m->surf.kappa[i]);
        kmax = fmax(kmax, m->surf.kappa[i]);
    }
    int k = fprintf(fp, "%ld,%.10g,%.12g,%.12g,%.15g,%.15g,%.12g,%.10g,%.10g,%.6g,%.6g,%.12g,%.12g,%.12g,%.12g",
                    m->step, m->t, m->surf.energy / (8 * M_PI),
                    ms_geom_bending_energy(g, NULL) / (8 * M_PI), g->area, g->volume,
                    ms_reduced_volume(g->area, g->volume), m->surf.lambda_A, m->surf.lambda_V,
                    kmin, kmax, Fch, Fint, amin, amax);
    for (int q = 3; q <= 9; ++q)
        fprintf(fp, ",%d", hist[q]);
    int other = 0;
    for (int q = 0; q < 32; ++q)
        if (q < 3 || q > 9)
            other += hist[q];
    if (k < 0 || fprintf(fp, ",%d,%.6f\n", other, Lnorm) < 0 || fflush(fp) != 0)
        return ms_err_set(err, MS_ERR_IO, "cannot write series.csv: %s", strerror(errno));
    return MS_OK;
}

static int cells_rows(const ms_model *m, FILE *fp, ms_err *err)
{
    for (int i = 0; i < m->cells.n; ++i) {
        const ms_cell *cl = &m->cells.cell[i];
        if (fprintf(fp, "%.10g,%d,%.10g,%.10g,%.10g,%.12g,%d,%.10g,%.10g,%.10g\n", m->t, i,
                    cl->com[0], cl->com[1], cl->com[2], cl->mass, cl->n_neigh, cl->e[0],
                    cl->e[1], cl->e[2]) < 0)
            return ms_err_set(err, MS_ERR_IO, "cannot write cells.csv: %s", strerror(errno));
    }
    return MS_OK;
}

/* A frame: the cells' and the surface's .vtp and their .pvd entries.  On
 * every rank of a distributed run: every rank writes its share of the
 * cells' file (write_cells_shared), rank 0 the surface and the .pvd. */
static int frame(ms_model *m, const char *dir, ms_pvd *pvd, ms_pvd *spvd, ms_err *err)
{
    char name[64], p[4200];
    snprintf(name, sizeof name, "cells_%06d.vtp", m->frames);
    MS_TRY(join(p, sizeof p, dir, name, err));
    MS_TRY(ms_model_write_cells_vtp(m, p, err));
    if (ms_par_root()) {
        if (m->frames == m->frame_cap) {
            int cap = m->frame_cap ? 2 * m->frame_cap : 16;
            double *q = realloc(m->frame_t, (size_t)cap * sizeof(double));
            if (!q)
                return ms_err_set(err, MS_ERR_NOMEM, "out of memory for the frame list");
            m->frame_t = q;
            m->frame_cap = cap;
        }
        MS_TRY(ms_pvd_add(pvd, m->t, name, err));
        snprintf(name, sizeof name, "surface_%06d.vtp", m->frames);
        MS_TRY(join(p, sizeof p, dir, name, err));
        MS_TRY(ms_model_write_surface_vtp(m, p, err));
        MS_TRY(ms_pvd_add(spvd, m->t, name, err));
        m->frame_t[m->frames] = m->t;
    }
    m->frames++;
    return MS_OK;
}

void ms_model_reset_solvers(ms_model *m)
{
    ms_cells_reset_solvers(&m->cells);
    ms_helfrich_reset_solver(&m->surf);
    /* also the symbolic analyses (UMFPACK may look at the values when it
     * orders), so that both runs start from nothing */
    ms_lu_free(&m->surf.lu);
    m->surf.lu_valid = 0;
    ms_lu_free(&m->smooth_lu);
}

/* Open series.csv or cells.csv: new with its header, or (restart) cut back
 * to its length at the checkpoint and opened for appending. */
static int open_csv(const ms_model *m, const char *dir, const char *name, const char *header,
                    long keep, FILE **fp, ms_err *err)
{
    char p[4200];
    *fp = NULL;
    MS_TRY(join(p, sizeof p, dir, name, err));
    if (m->restarted) {
        struct stat st;
        if (stat(p, &st) != 0)
            return ms_err_set(err, MS_ERR_IO, "cannot continue %s: %s", p, strerror(errno));
        if ((long long)st.st_size < (long long)keep)
            return ms_err_set(err, MS_ERR_IO,
                              "cannot continue %s: %lld bytes, shorter than at the checkpoint "
                              "(%ld bytes)",
                              p, (long long)st.st_size, keep);
        if (truncate(p, (off_t)keep) != 0)
            return ms_err_set(err, MS_ERR_IO, "cannot truncate %s: %s", p, strerror(errno));
        *fp = fopen(p, "a");
    } else {
        *fp = fopen(p, "w");
        if (*fp && fputs(header, *fp) < 0) {
            fclose(*fp);
            *fp = NULL;
        }
    }
    if (!*fp)
        return ms_err_set(err, MS_ERR_IO, "cannot create %s: %s", p, strerror(errno));
    return MS_OK;
}

/* flush and sync a csv file, return its length */
static int sync_csv(FILE *fp, const char *dir, const char *name, long *len, ms_err *err)
{
    struct stat st;
    if (fflush(fp) != 0 || fsync(fileno(fp)) != 0 || fstat(fileno(fp), &st) != 0)
        return ms_err_set(err, MS_ERR_IO, "cannot write %s/%s: %s", dir, name, strerror(errno));
    *len = (long)st.st_size;
    return MS_OK;
}

/* Is a time of [output] frame_times in (t0, t1], with the schedule's
 * tolerance 1e-12?  t0 is the time before the step, t1 after it: every
 * chosen time up to t0 was due at an earlier step (or is covered by the
 * start frame), so no index into the list needs to be kept. */
static int chosen_frame_due(const ms_config_output *o, double t0, double t1)
{
    for (size_t k = 0; k < o->frame_times.n && k < MS_CONFIG_LIST_MAX; ++k)
        if (o->frame_times.v[k] > t0 + 1e-12 && o->frame_times.v[k] <= t1 + 1e-12)
            return 1;
    return 0;
}

/* a checkpoint of the current state, then the solver reset (checkpoint.h).
 * Distributed runs: each rank writes its cells into a part of its own,
 * rank 0 the file that maps them (ms_checkpoint_write_dist, with scratch
 * for this rank's packs). */
static int checkpoint(ms_model *m, const char *dir, FILE *series, FILE *cells,
                      ms_cells_record *scratch, ms_err *err)
{
    const double t0 = wall();
    int rc = MS_OK;
    if (ms_par_root()) {
        rc = sync_csv(series, dir, "series.csv", &m->series_bytes, err);
        if (rc >= 0)
            rc = sync_csv(cells, dir, "cells.csv", &m->cells_bytes, err);
    }
    if (ms_par_size() > 1) {
        MS_TRY(ms_par_agree(rc, err));
        /* each rank writes its rows of /fine/x from the surface, no rank
         * completes its fine mesh for it (checkpoint.c, write_parts) */
        rc = ms_checkpoint_write_dist(m, dir, scratch, err);
    } else if (rc >= 0) {
        rc = ms_checkpoint_write(m, dir, err);
    }
    m->checkpoint_seconds += wall() - t0;
    MS_TRY(ms_par_agree(rc, err));
    ms_model_reset_solvers(m);
    return MS_OK;
}

/* the stop request of any rank (the signal may reach them at different
 * steps), so that all stop after the same step */
static int stop_requested(const ms_model *m)
{
    long s = m->stop && *m->stop;
    ms_par_allreduce(&s, 1, MS_PAR_MAX);
    return s != 0;
}

int ms_model_run(ms_model *m, const char *dir, int quiet, ms_err *err)
{
    const ms_config *c = &m->cfg;
    const ms_config_output *o = &c->output;
    double t0 = wall(), last = t0;
    int printed_tty = 0;
    const long step0 = m->step;
    char p[4200];
    FILE *series = NULL, *cells = NULL;
    ms_pvd pvd = {0}, spvd = {0};
    ms_checkpoint_snap *good = NULL; /* the state of the last completed step */
    /* distributed runs: the cells of that state, each rank its own
     * (cells.h); rank 0's recording then leaves the cells out */
    const int dist = ms_par_size() > 1;
    ms_cells_record crec = {0};
    int rec_ok = 0; /* this rank's part of the record is the last step's */
    /* distributed runs (par.h): every rank steps, rank 0 alone writes; the
     * ranks agree on the status after every output and on stop requests */
    const int io = ms_par_root();
    int rc = io ? ms_mkdir_p(dir, err) : MS_OK;
    if (rc >= 0 && io)
        rc = open_csv(m, dir, "series.csv",
                      "step,time,energy_over_8pi,energy_kappa1_over_8pi,area,volume,"
                      "reduced_volume,lambda_A,lambda_V,kappa_min,kappa_max,cell_energy_ch,"
                      "cell_energy_int,cell_area_min,cell_area_max,n3,n4,n5,n6,n7,n8,n9,"
                      "n_other,angular_momentum\n",
                      m->series_bytes, &series, err);
    if (rc >= 0 && io)
        rc = open_csv(m, dir, "cells.csv", "time,cell,cx,cy,cz,area,n_neigh,ex,ey,ez\n",
                      m->cells_bytes, &cells, err);
    if (rc >= 0 && io && (rc = join(p, sizeof p, dir, "cells.pvd", err)) >= 0)
        rc = ms_pvd_init(&pvd, p, err);
    if (rc >= 0 && io && (rc = join(p, sizeof p, dir, "surface.pvd", err)) >= 0)
        rc = ms_pvd_init(&spvd, p, err);
    if (m->restarted) { /* the collections of the frames before the checkpoint */
        for (int k = 0; k < m->frames && rc >= 0 && io; ++k) {
            char name[64];
            snprintf(name, sizeof name, "cells_%06d.vtp", k);
            rc = ms_pvd_add(&pvd, m->frame_t[k], name, err);
            snprintf(name, sizeof name, "surface_%06d.vtp", k);
            if (rc >= 0)
                rc = ms_pvd_add(&spvd, m->frame_t[k], name, err);
        }
    } else {
        m->frames = 0;
        double fch = 0, fint = 0;
        int rg = ms_cells_energy_parts_all(&m->cells, &fch, &fint, err);
        if (rc >= 0)
            rc = rg;
        if (rc >= 0 && io)
            rc = series_row(m, series, fch, fint, err);
        if (rc >= 0 && io)
            rc = cells_rows(m, cells, err);
        rc = ms_par_agree(rc, err); /* the frame is collective */
        if (rc >= 0)
            rc = frame(m, dir, &pvd, &spvd, err);
        m->last_frame_t = m->t;
        m->next_frame = m->t + o->frame_interval;
        m->next_row = m->t + o->series_interval;
        m->next_ckpt = m->t + o->checkpoint_interval;
    }
    rc = ms_par_agree(rc, err);
    const double dt = c->time.dt;
    int stop_now = rc >= 0 && stop_requested(m);
#define MS_RUN_GOES_ON (m->t < c->time.t_end * (1 - 1e-12) && m->step < c->time.max_steps)
    while (rc >= 0 && MS_RUN_GOES_ON && !stop_now) {
        double ti0 = wall();
        /* the record of the state before the step (rank 0).  Its status is
         * agreed on with the outputs' after the step: the other ranks go on
         * meanwhile instead of waiting for it, and if it failed the step is
         * computed in vain and the run stops after it (a failed record
         * leaves no last good state to write) */
        int rc_rec = MS_OK;
        ms_err err_rec = {0};
        double tg0 = wall();
        if (dist)
            rc_rec = ms_cells_record_take(&m->cells, &crec, &err_rec);
        m->last_good_seconds += wall() - tg0;
        if (io && rc_rec >= 0) {
            struct stat st1, st2; /* the record keeps the csv lengths of this state */
            if (fflush(series) == 0 && fflush(cells) == 0 && fstat(fileno(series), &st1) == 0 &&
                fstat(fileno(cells), &st2) == 0) {
                m->series_bytes = (long)st1.st_size;
                m->cells_bytes = (long)st2.st_size;
            }
            double tg = wall();
            rc_rec = dist ? ms_checkpoint_snap_take_without_cells(m, &good, &err_rec)
                          : ms_checkpoint_snap_take(m, &good, &err_rec);
            m->last_good_seconds += wall() - tg;
        }
        rec_ok = rc_rec >= 0;
        double step_dt = ms_next_step(dt, m->t, c->time.t_end), t_prev = m->t, tw0 = wall();
        rc = ms_model_step(m, step_dt, err);
        if (rc < 0)
            break;
        double step_seconds = wall() - tw0;
        stop_now = stop_requested(m);
        if (rc_rec < 0) {
            rc = rc_rec;
            if (err)
                *err = err_rec;
        }
        const int row_due = o->series_interval <= 0 || m->t >= m->next_row - 1e-12;
        const int interval_due = o->frame_interval > 0 && m->t >= m->next_frame - 1e-12;
        const int frame_due = interval_due || chosen_frame_due(o, t_prev, m->t);
        if (row_due) { /* the cell energies from every rank's own cells, then the row */
            double fch = 0, fint = 0;
            int re = ms_cells_energy_parts_all(&m->cells, &fch, &fint, err);
            if (rc >= 0)
                rc = re;
            if (io && rc >= 0)
                rc = series_row(m, series, fch, fint, err);
            m->next_row += o->series_interval;
        }
        if (frame_due) /* on every rank alike (the frame is collective) */
            rc = ms_par_agree(rc, err);
        if (rc >= 0 && frame_due) {
            rc = frame(m, dir, &pvd, &spvd, err);
            m->last_frame_t = m->t;
            if (rc >= 0 && io)
                rc = cells_rows(m, cells, err);
            while (o->frame_interval > 0 && m->next_frame <= m->t + 1e-12)
                m->next_frame += o->frame_interval;
        }
        if ((rc = ms_par_agree(rc, err)) < 0)
            break;
        /* periodic checkpoints (the schedule advances first, so that the
         * stored one is the continuation's); at the last step the one at
         * the end, below, takes its place */
        if (rc >= 0 && o->checkpoint_interval > 0 && m->t >= m->next_ckpt - 1e-12) {
            while (m->next_ckpt <= m->t + 1e-12)
                m->next_ckpt += o->checkpoint_interval;
            if (MS_RUN_GOES_ON && !stop_now)
                rc = checkpoint(m, dir, series, cells, &crec, err);
        }
        /* outputs: the in-memory record of the last good state, rows,
         * frames, checkpoints */
        m->io_seconds += (tw0 - ti0) + (wall() - tw0 - step_seconds);
        if (rc >= 0 && m->on_step)
            m->on_step(m, step_dt, step_seconds, m->on_step_user);
        double tw = wall();
        /* progress: on a terminal one line rewritten twice a second, otherwise a
         * plain line every 10 s; step, time, speed, remaining wall time, and
         * a few live observables */
        const int tty = isatty(fileno(stderr));
        if (!quiet && tw - last > (tty ? 0.5 : 10.0)) {
            int hist[32];
            ms_model_neighbour_histogram(m, hist);
            double rate = (double)(m->step - step0) / (tw - t0);
            double tleft = c->time.t_end - m->t, eta = rate > 0 ? tleft / (rate * dt) : 0;
            char line[320];
            int len = snprintf(line, sizeof line,
                               "  step %ld  t = %.4g/%.4g  %.2f steps/s  ETA %.0f:%02.0f:%02.0f  "
                               "F/8pi %.5g  V_r %.4f  neighbours",
                               m->step, m->t, c->time.t_end, rate, floor(eta / 3600),
                               floor(fmod(eta, 3600) / 60), floor(fmod(eta, 60)),
                               m->surf.energy / (8 * M_PI),
                               ms_reduced_volume(m->surf.geom.area, m->surf.geom.volume));
            for (int q = 0; q < 32 && len < (int)sizeof line - 12; ++q)
                if (hist[q])
                    len += snprintf(line + len, sizeof line - (size_t)len, " %d:%d", q, hist[q]);
            fprintf(stderr, tty ? "\r%s\033[K" : "%s\n", line);
            fflush(stderr);
            last = tw;
            printed_tty = tty;
        }
    }
    if (printed_tty)
        fprintf(stderr, "\n"); /* end the updating line */
    m->interrupted = rc >= 0 && stop_now && MS_RUN_GOES_ON;
#undef MS_RUN_GOES_ON
    if (rc < 0 && (rc == MS_ERR_NUMERIC || rc == MS_ERR_SOLVE)) {
        /* the state before the failing step, and the failed state itself
         * (distributed runs: every rank is here, the failure was agreed on;
         * rank 0 receives the recorded cells, then the current ones) */
        ms_err e2;
        void *img = NULL;
        size_t len = 0;
        if (dist) { /* the recorded cells streamed to rank 0 */
            long have = rec_ok && (!io || good);
            ms_par_allreduce(&have, 1, MS_PAR_MIN);
            if (have)
                ms_checkpoint_snap_write_dist(good, &crec, m->cells.n, dir, "last_good.h5", &e2);
        } else if (good && ms_checkpoint_snap_image(good, &img, &len, &e2) == MS_OK) {
            ms_checkpoint_write_bytes(dir, "last_good.h5", img, len, &e2);
        }
        free(img);
        /* the owners' cells: the halo copies are not the failed step's */
        if (ms_par_agree(ms_cells_gather_root(&m->cells, &e2), &e2) == MS_OK &&
            join(p, sizeof p, dir, "cells_failed.vtp", &e2) == MS_OK)
            ms_model_write_cells_vtp(m, p, &e2);
    }
    ms_checkpoint_snap_free(good);
    /* the checkpoint at the end comes before the end frame, which is not on
     * the frame schedule: a continuation overwrites it and so writes the
     * same frames as the uninterrupted run */
    if (rc >= 0) {
        const double tc = wall();
        rc = checkpoint(m, dir, series, cells, &crec, err);
        m->io_seconds += wall() - tc;
    }
    if (rc >= 0 && m->t > m->last_frame_t) { /* the final state is always a frame */
        rc = frame(m, dir, &pvd, &spvd, err);
        m->last_frame_t = m->t;
        if (rc >= 0 && io)
            rc = cells_rows(m, cells, err);
    }
    if (rc >= 0) /* the picture is collective */
        rc = ms_par_agree(rc, err);
    if (rc >= 0 && (rc = join(p, sizeof p, dir, "final.png", err)) >= 0)
        rc = ms_model_write_png(m, p, err);
    if (series && fclose(series) != 0 && rc >= 0)
        rc = ms_err_set(err, MS_ERR_IO, "cannot write %s/series.csv: %s", dir, strerror(errno));
    if (cells && fclose(cells) != 0 && rc >= 0)
        rc = ms_err_set(err, MS_ERR_IO, "cannot write %s/cells.csv: %s", dir, strerror(errno));
    ms_pvd_free(&pvd);
    ms_pvd_free(&spvd);
    ms_cells_record_free(&crec);
    rc = ms_par_agree(rc, err);
    m->wall_seconds = wall() - t0;
    return rc;
}
