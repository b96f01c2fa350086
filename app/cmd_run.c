/*
 * morphosurf run CONFIG.ini [--set section.key=value]... [--out DIR] [--force]
 *                           [--quiet | --verbose]
 * morphosurf run --restart DIR [--set time.t_end=T]... [--quiet | --verbose]
 *
 * The general entry point: read the configuration (defaults < file < --set),
 * validate it, build the surface, run, and write the run directory with the
 * effective configuration (config.ini) and summary.json.
 *
 * Runs write checkpoints (checkpoint.h5, docs/checkpoint.md): runs with
 * cells (run_cells, ms_model_run) and surface-only runs with an evolving
 * surface (run_surface, ms_relax; [cells] n = 0); --restart continues
 * either, by the configuration stored in the checkpoint (its [cells] n
 * picks the kind, the loader checks the file's `kind`), of which only the
 * keys in `restart_keys` may be changed.  SIGINT/SIGTERM finish
 * the current step, write a checkpoint and the end outputs, and exit with
 * EXIT_INTERRUPTED; the handler only sets a flag.
 *
 * --verbose: one diagnostic line per step on stderr (surface-only runs: ms_relax's own)
 * instead of the progress line, from the model's counters and timers
 * (ms_model.on_step): the step's differences of the cumulative counts
 * (convex-splitting fallbacks, solves, factorisations of the cells) and
 * of the phase timers (cells.h, helfrich.h).
 *
 * --restart DIR reads DIR/checkpoint.h5: a missing directory or checkpoint,
 * or one that cannot be read, is bad input (exit 2, like a missing
 * configuration file); exit 3 stays for the outputs that cannot be written.
 */
#include <math.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "checkpoint.h"
#include "cli.h"
#include "config.h"
#include "meshio.h"
#include "model.h"
#include "status.h"
#include "par.h"
#include "summary.h"

static void usage(FILE *fp)
{
    fprintf(fp, "usage: morphosurf run CONFIG.ini [--set section.key=value]... [--out DIR] "
                "[--force] [--threads N] [--quiet | --verbose]\n"
                "       morphosurf run --restart DIR [--set time.t_end=T]... [--threads N] "
                "[--quiet | --verbose]\n"
                "  CONFIG.ini may be '-' for the built-in defaults.\n"
                "  Every key is documented in docs/config.md (morphosurf config --markdown).\n"
                "  --force        overwrite a directory that holds the results of a run\n"
                "  --restart DIR  continue the run in DIR (with cells or surface-only) from\n"
                "                 DIR/checkpoint.h5\n"
                "                 (its configuration; only time.t_end, time.max_steps,\n"
                "                 output.checkpoint_interval, cells.migrate_gap and\n"
                "                 cells.share_work may be changed with --set)\n"
                "  --threads N    OpenMP threads (default: OMP_NUM_THREADS, else all\n"
                "                 cores); the results do not depend on N (bitwise)\n"
                "  --quiet        no progress lines\n"
                "  --verbose      one line per step on stderr instead of the\n"
                "                 progress line: step, t, dt, F/8pi, V_r, lambda_A, lambda_V,\n"
                "                 convex (cell steps redone with the convex splitting), solves\n"
                "                 and factorisations of the cells in the step, and wall seconds\n"
                "                 of the step and of its phases (cells: solve, interaction,\n"
                "                 neighbours, support, and the thread-seconds of assembly,\n"
                "                 factorisation and GMRES inside solve; a moving surface:\n"
                "                 assemble, factor, solve, constraints, geometry, and its GMRES\n"
                "                 iterations); surface-only runs: step, t, dt, F/8pi, V_r,\n"
                "                 lambda_A, lambda_V, vmax, GMRES iterations, factorisations\n"
                "                 so far, wall seconds\n"
                "  SIGINT/SIGTERM: the step is finished, a checkpoint and the end outputs are\n"
                "  written, exit code 5 (docs/checkpoint.md).\n");
}

/* keys that may change on --restart (they do not alter the state) */
static const char *const restart_keys[] = {"time.t_end", "time.max_steps",
                                           "output.checkpoint_interval", "cells.migrate_gap",
                                           "cells.share_work",
                                           "output.dir"};

/* set by the signal handler, read between steps */
static volatile sig_atomic_t stop_flag = 0, stop_signal = 0;

static void on_signal(int sig)
{
    stop_flag = 1;
    stop_signal = sig;
}

static void install_handlers(void)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    /* mpirun passes SIGUSR1 on to the processes but answers SIGTERM with
     * SIGKILL after a short grace time: SIGUSR1 is the way to stop a
     * distributed run cleanly (README) */
    sigaction(SIGUSR1, &sa, NULL);
}

static int write_config_json(FILE *fp, const void *c, int indent)
{
    return ms_config_write_json(fp, c, indent);
}

static int write_config_ini(const ms_config *c, ms_err *err)
{
    char p[4200];
    snprintf(p, sizeof p, "%s/config.ini", c->output.dir);
    FILE *fp = fopen(p, "w");
    if (!fp || fprintf(fp, "; effective configuration of this run (morphosurf %s)\n",
                       ms_version()) < 0 ||
        ms_config_write_ini(fp, c) < 0 || fclose(fp) != 0)
        return ms_err_set(err, MS_ERR_IO, "cannot write %s", p);
    return MS_OK;
}

/* bytes sent through MPI by all ranks together (run_cells, before the summary) */
static long mpi_bytes_sent;

/* distributed runs: every rank's own timers (run_cells, before the summary),
 * RANK_FIELDS doubles per rank in rank order, for the load balance */
enum { RANK_VERTICES, RANK_SOLVE, RANK_THREAD, RANK_EXCHANGE, RANK_SURFACE, RANK_OUTPUT,
       RANK_HELD, RANK_HELD_MIN, RANK_HELD_MAX, RANK_RECEIVED, RANK_TAKEN, RANK_PEAK_MB,
       RANK_RSS_MB, RANK_PSS_MB, RANK_SURFACE_LU_MB, RANK_FIELDS };

/* the peak resident memory of this process in MB (0 where unknown) */
static double peak_rss_mb(void)
{
    struct rusage ru;
    return getrusage(RUSAGE_SELF, &ru) == 0 ? (double)ru.ru_maxrss / 1024.0 : 0.0;
}

/* the resident memory of this process now in MB (Linux; 0 where unknown),
 * after handing the free heap back to the system (glibc) */
static double rss_mb(void)
{
#ifdef __GLIBC__
    malloc_trim(0);
#endif
    FILE *fp = fopen("/proc/self/statm", "r");
    long pages = 0, res = 0;
    int ok = fp && fscanf(fp, "%ld %ld", &pages, &res) == 2;
    if (fp)
        fclose(fp);
    long psz = sysconf(_SC_PAGESIZE);
    return ok && psz > 0 ? (double)res * (double)psz / (1024.0 * 1024.0) : 0.0;
}

/* the proportional set size now in MB (Linux; 0 where unknown): resident
 * memory with each page shared by k processes counted 1/k (the fine mesh's
 * structure shared within a node, finemesh.h); call after rss_mb */
static double pss_mb(void)
{
    FILE *fp = fopen("/proc/self/smaps_rollup", "r");
    char line[256];
    double kb = 0;
    while (fp && fgets(line, sizeof line, fp))
        if (sscanf(line, "Pss: %lf kB", &kb) == 1)
            break;
    if (fp)
        fclose(fp);
    return kb / 1024.0;
}

static double *rank_timers;

static void gather_rank_timers(const ms_model *m)
{
    const int P = ms_par_size();
    free(rank_timers);
    rank_timers = NULL;
    if (P < 2)
        return;
    const ms_cells_timers *ct = &m->cells.timers;
    double mine[RANK_FIELDS] = {
        [RANK_VERTICES] = (double)ct->solved_vertices,
        [RANK_SOLVE] = ct->solve,
        [RANK_THREAD] = ct->assemble + ct->factor + ct->gmres,
        [RANK_EXCHANGE] = ct->exchange,
        [RANK_SURFACE] = m->surf.timers.solve + m->surf.timers.prefactor,
        [RANK_OUTPUT] = m->io_seconds,
        [RANK_HELD] = m->cells.held_last,
        [RANK_HELD_MIN] = m->cells.held_min,
        [RANK_HELD_MAX] = m->cells.held_max,
        [RANK_RECEIVED] = (double)m->cells.halo_cells_received,
        [RANK_TAKEN] = (double)m->cells.n_shared_here,
        [RANK_PEAK_MB] = peak_rss_mb(),
        [RANK_RSS_MB] = rss_mb(),
        [RANK_PSS_MB] = pss_mb(),
        [RANK_SURFACE_LU_MB] = m->surf.lu_bytes_max / (1024.0 * 1024.0)};
    double *all = malloc((size_t)P * RANK_FIELDS * sizeof(double));
    int *counts = malloc((size_t)P * sizeof(int)), *displs = malloc((size_t)P * sizeof(int));
    long ok = all && counts && displs;
    ms_par_allreduce(&ok, 1, MS_PAR_MIN); /* all ranks gather, or none */
    if (ok) {
        for (int r = 0; r < P; ++r) {
            counts[r] = RANK_FIELDS;
            displs[r] = r * RANK_FIELDS;
        }
        ms_par_allgatherv(mine, RANK_FIELDS, all, counts, displs);
        rank_timers = all;
        all = NULL;
    }
    free(all);
    free(counts);
    free(displs);
}

/* summary.json of a run with cells (rank 0), with the cells' energies
 * F_CH and F_INT from every rank (ms_cells_energy_parts_all) */
static int model_summary(const ms_model *m, double Fch, double Fint, ms_err *err)
{
    char p[4200];
    snprintf(p, sizeof p, "%s/summary.json", m->cfg.output.dir);
    ms_json j;
    MS_TRY(ms_json_open(&j, p, err));
    const ms_geom *g = &m->surf.geom;
    ms_json_str(&j, "program", "morphosurf");
    ms_json_str(&j, "version", ms_version());
    ms_json_str(&j, "command", "run");
    ms_json_num(&j, "energy_over_8pi", m->surf.energy / (8 * M_PI));
    ms_json_num(&j, "energy_kappa1_over_8pi", ms_geom_bending_energy(g, NULL) / (8 * M_PI));
    ms_json_num(&j, "area", g->area);
    ms_json_num(&j, "volume", g->volume);
    ms_json_num(&j, "reduced_volume", ms_reduced_volume(g->area, g->volume));
    ms_json_int(&j, "steps", m->step);
    ms_json_num(&j, "time", m->t);
    ms_json_num(&j, "wall_seconds", m->wall_seconds);
    int hist[32];
    ms_model_neighbour_histogram(m, hist);
    ms_json_begin(&j, "neighbour_histogram", 0);
    for (int q = 0; q < 32; ++q)
        if (hist[q]) {
            char key[16];
            snprintf(key, sizeof key, "%d", q);
            ms_json_int(&j, key, hist[q]);
        }
    ms_json_end(&j, 0);
    ms_json_begin(&j, "neighbour_counts", 1);
    for (int i = 0; i < m->cells.n; ++i)
        ms_json_int(&j, NULL, m->cells.cell[i].n_neigh);
    ms_json_end(&j, 1);
    ms_json_begin(&j, "cell_areas", 1);
    for (int i = 0; i < m->cells.n; ++i)
        ms_json_num(&j, NULL, m->cells.cell[i].mass);
    ms_json_end(&j, 1);
    ms_json_num(&j, "cell_energy_ch", Fch);
    ms_json_num(&j, "cell_energy_int", Fint);
    ms_json_begin(&j, "fine_mesh", 0);
    ms_json_int(&j, "vertices", m->fm.mesh.nv);
    ms_json_int(&j, "triangles", m->fm.mesh.nf);
    ms_json_int(&j, "levels", m->fm.levels);
    ms_json_num(&j, "h", m->fm.h);
    ms_json_num(&j, "points_across_interface", 4.16 * m->cells.p.eps / m->fm.h);
    /* rank 0's node: how many ranks hold one copy of the structure */
    ms_json_num(&j, "structure_mb_per_copy",
                (double)ms_finemesh_structure_bytes(&m->fm) / (1024.0 * 1024.0));
    ms_json_int(&j, "structure_shared_by", m->fm.structure_shared ? ms_par_node_size() : 1);
    ms_json_int(&j, "state_shared_by", m->fm.state ? ms_par_node_size() : 1);
    ms_json_end(&j, 0);
    long total = 0, convex = 0, nfac = 0, nsol = 0, nmg = 0, nfall = 0;
    for (int i = 0; i < m->cells.n; ++i) {
        total += m->cells.cell[i].size; /* n, and known for the cells of other ranks */
        convex += m->cells.cell[i].n_convex;
        nfac += m->cells.cell[i].n_factor;
        nsol += m->cells.cell[i].n_solves;
        nmg += m->cells.cell[i].n_mg_setup;
        nfall += m->cells.cell[i].n_mg_fallback;
    }
    ms_json_int(&j, "support_vertices_total", total);
    ms_json_int(&j, "convex_steps", convex);
    ms_json_int(&j, "cell_factorisations", nfac);
    ms_json_int(&j, "cell_solves", nsol);
    ms_json_int(&j, "cell_multigrid_setups", nmg);
    ms_json_int(&j, "cell_multigrid_fallbacks", nfall);
    ms_json_int(&j, "dt_splits", m->n_split);
    ms_json_int(&j, "mpi_ranks", ms_par_size());
#ifdef _OPENMP
    ms_json_int(&j, "omp_threads", omp_get_max_threads());
#else
    ms_json_int(&j, "omp_threads", 1);
#endif
    if (m->cfg.surface.evolve) {
        ms_json_int(&j, "surface_factorisations", m->surf.n_factor);
        ms_json_int(&j, "surface_factorisations_ahead", m->surf.n_prefactor);
        ms_json_int(&j, "kappa_smoothing_factorisations", m->smooth_factorisations);
    }
    if (ms_par_size() > 1) { /* summed over the ranks, the whole run (docs/performance.md) */
        ms_json_int(&j, "mpi_bytes_sent", mpi_bytes_sent);
        ms_json_int(&j, "cell_moves", m->cells.n_moves);
        ms_json_int(&j, "cells_shared", m->cells.n_shared);
    }
    /* wall seconds per phase; *_thread: thread-seconds summed over the
     * cells inside cells_solve (docs/output.md) */
    const ms_cells_timers *ct = &m->cells.timers;
    ms_json_begin(&j, "timers_seconds", 0);
    ms_json_num(&j, "cells_solve", ct->solve);
    ms_json_num(&j, "cells_assemble_thread", ct->assemble);
    ms_json_num(&j, "cells_factor_thread", ct->factor);
    ms_json_num(&j, "cells_gmres_thread", ct->gmres);
    ms_json_num(&j, "cells_interaction", ct->interaction);
    ms_json_num(&j, "cells_neighbours", ct->neighbours);
    ms_json_num(&j, "cells_support", ct->support);
    ms_json_num(&j, "cells_centres", ct->centres);
    if (ms_par_size() > 1) /* rank 0's: the wait for the other ranks' solves is in it */
        ms_json_num(&j, "cells_exchange", ct->exchange);
    if (m->cfg.surface.evolve) {
        const ms_helfrich_timers *ht = &m->surf.timers;
        ms_json_num(&j, "surface_assemble", ht->assemble);
        ms_json_num(&j, "surface_factor", ht->factor);
        ms_json_num(&j, "surface_factor_ahead", ht->prefactor); /* inside cells_solve */
        ms_json_num(&j, "surface_solve", ht->solve);
        ms_json_num(&j, "surface_constraints", ht->constraints);
        ms_json_num(&j, "surface_geometry", ht->geometry);
        ms_json_num(&j, "coupling", m->coupling_seconds);
    }
    ms_json_num(&j, "output", m->io_seconds);
    ms_json_num(&j, "output_last_good", m->last_good_seconds); /* inside output */
    ms_json_num(&j, "output_checkpoint", m->checkpoint_seconds); /* inside output */
    ms_json_end(&j, 0);
    if (rank_timers) { /* distributed runs: each rank's own (docs/output.md) */
        ms_json_begin(&j, "ranks", 1);
        for (int r = 0; r < ms_par_size(); ++r) {
            const double *v = rank_timers + (size_t)r * RANK_FIELDS;
            ms_json_begin(&j, NULL, 0);
            ms_json_int(&j, "rank", r);
            ms_json_num(&j, "solved_support_vertices", v[RANK_VERTICES]);
            ms_json_num(&j, "cells_solve", v[RANK_SOLVE]);
            ms_json_num(&j, "cells_thread", v[RANK_THREAD]);
            ms_json_num(&j, "cells_exchange", v[RANK_EXCHANGE]);
            ms_json_num(&j, "surface_solve", v[RANK_SURFACE]);
            ms_json_num(&j, "output", v[RANK_OUTPUT]);
            ms_json_int(&j, "cells_held", (long)v[RANK_HELD]);
            ms_json_int(&j, "cells_held_min", (long)v[RANK_HELD_MIN]);
            ms_json_int(&j, "cells_held_max", (long)v[RANK_HELD_MAX]);
            ms_json_int(&j, "cells_received", (long)v[RANK_RECEIVED]);
            ms_json_int(&j, "cells_taken", (long)v[RANK_TAKEN]);
            ms_json_num(&j, "peak_rss_mb", v[RANK_PEAK_MB]);
            ms_json_num(&j, "rss_mb", v[RANK_RSS_MB]);
            ms_json_num(&j, "pss_mb", v[RANK_PSS_MB]);
            ms_json_num(&j, "surface_lu_mb_max", v[RANK_SURFACE_LU_MB]);
            ms_json_end(&j, 0);
        }
        ms_json_end(&j, 1);
    }
    ms_json_raw(&j, "config", write_config_json, &m->cfg);
    return ms_json_close(&j, err);
}

/* --verbose: the cumulative counters and timers at the previous step */
typedef struct verbose_state {
    long convex, solves, factor;
    ms_cells_timers cells;
    ms_helfrich_timers surf;
} verbose_state;

static void verbose_take(const ms_model *m, verbose_state *v)
{
    v->convex = v->solves = v->factor = 0;
    for (int i = 0; i < m->cells.n; ++i) {
        v->convex += m->cells.cell[i].n_convex;
        v->solves += m->cells.cell[i].n_solves;
        v->factor += m->cells.cell[i].n_factor;
    }
    v->cells = m->cells.timers;
    v->surf = m->surf.timers;
}

/* one line per step (ms_model.on_step) */
static void verbose_step(const ms_model *m, double dt, double seconds, void *user)
{
    verbose_state *prev = user, now;
    verbose_take(m, &now);
    const ms_cells_timers *c = &now.cells, *pc = &prev->cells;
    fprintf(stderr,
            "step=%ld t=%.10g dt=%.6g F/8pi=%.10g V_r=%.8f lambda_A=%.6g lambda_V=%.6g "
            "convex=%ld solves=%ld factorisations=%ld wall=%.4f cells[solve=%.4f "
            "interaction=%.4f neighbours=%.4f support=%.4f; thread-seconds assemble=%.4f "
            "factor=%.4f gmres=%.4f]",
            m->step, m->t, dt, m->surf.energy / (8 * M_PI),
            ms_reduced_volume(m->surf.geom.area, m->surf.geom.volume), m->surf.lambda_A,
            m->surf.lambda_V, now.convex - prev->convex, now.solves - prev->solves,
            now.factor - prev->factor, seconds, c->solve - pc->solve,
            c->interaction - pc->interaction, c->neighbours - pc->neighbours,
            c->support - pc->support, c->assemble - pc->assemble, c->factor - pc->factor,
            c->gmres - pc->gmres);
    if (m->cfg.surface.evolve) {
        const ms_helfrich_timers *h = &now.surf, *ph = &prev->surf;
        fprintf(stderr,
                " surface[assemble=%.4f factor=%.4f solve=%.4f constraints=%.4f "
                "geometry=%.4f gmres=%d]",
                h->assemble - ph->assemble, h->factor - ph->factor, h->solve - ph->solve,
                h->constraints - ph->constraints, h->geometry - ph->geometry,
                m->surf.gmres_iters);
    }
    fputc('\n', stderr);
    *prev = now;
}

/* A run with cells: fresh (restart == NULL) or continued from restart's
 * checkpoint (c is then the checkpoint's configuration with the allowed
 * changes). */
static int run_cells(const ms_config *c, const char *restart, int quiet, int verbose)
{
    ms_err err = {0};
    ms_model m;
    /* a restart loads the cells: no start to build first */
    int own = restart ? ms_model_init_unseeded(&m, c, &err) : ms_model_init(&m, c, &err);
    int rc = ms_par_agree(own, &err); /* distributed runs: all ranks go on, or none */
    if (rc < 0) {
        if (own >= 0)
            ms_model_free(&m);
        cli_error("%s", err.msg);
        return rc == MS_ERR_NOMEM ? EXIT_NUMERIC : EXIT_USAGE;
    }
    if (restart) {
        char p[4200];
        snprintf(p, sizeof p, "%s/%s", restart, MS_CHECKPOINT_FILE);
        if ((rc = ms_par_agree(ms_checkpoint_load(&m, p, &err), &err)) < 0) {
            cli_error("--restart: %s", err.msg);
            ms_model_free(&m);
            return rc == MS_ERR_NOMEM ? EXIT_NUMERIC : EXIT_USAGE; /* bad input */
        }
        if (c->output.checkpoint_interval > 0 && !(m.next_ckpt > m.t))
            m.next_ckpt = m.t + c->output.checkpoint_interval;
        if (!quiet)
            fprintf(stderr, "morphosurf: continuing %s from t = %.6g (step %ld) to t_end = %g\n",
                    restart, m.t, m.step, c->time.t_end);
    } else if (!quiet) {
        fprintf(stderr, "morphosurf: %d cells on a %s surface, fine mesh %d vertices "
                        "(h = %.4g, %.1f points across the interface)\n",
                m.cells.n, c->surface.evolve ? "moving" : "fixed", m.fm.mesh.nv, m.fm.h,
                4.16 * m.cells.p.eps / m.fm.h);
    }
    rc = MS_OK;
    if (ms_par_root() && ((rc = ms_mkdir_p(c->output.dir, &err)) < 0 ||
                          (rc = write_config_ini(c, &err)) < 0))
        rc = rc < 0 ? rc : MS_ERR_IO;
    if ((rc = ms_par_agree(rc, &err)) < 0) {
        cli_error("%s", err.msg);
        ms_model_free(&m);
        return EXIT_IO;
    }
    m.stop = &stop_flag;
    verbose_state vs;
    if (verbose) {
        verbose_take(&m, &vs);
        m.on_step = verbose_step;
        m.on_step_user = &vs;
    }
    install_handlers();
    rc = ms_model_run(&m, c->output.dir, quiet || verbose, &err);
    if (rc < 0) {
        cli_error("%s", err.msg);
        if (rc == MS_ERR_NUMERIC || rc == MS_ERR_SOLVE)
            cli_error("the last good state is in %s/last_good.h5, the failed one in "
                      "%s/cells_failed.vtp",
                      c->output.dir, c->output.dir);
        ms_model_free(&m);
        return cli_exit_code(rc);
    }
    int hist[32];
    ms_model_neighbour_histogram(&m, hist);
    mpi_bytes_sent = (long)ms_par_bytes_sent();
    ms_par_allreduce(&mpi_bytes_sent, 1, MS_PAR_SUM);
    gather_rank_timers(&m);
    double fch = 0, fint = 0;
    rc = ms_cells_energy_parts_all(&m.cells, &fch, &fint, &err);
    if (rc >= 0 && ms_par_root()) {
        printf("cells = %d  t = %.4g  steps = %ld  seconds = %.2f  neighbours:", m.cells.n, m.t,
               m.step, m.wall_seconds);
        for (int q = 0; q < 32; ++q)
            if (hist[q])
                printf(" %d:%d", q, hist[q]);
        printf("\n");
        rc = model_summary(&m, fch, fint, &err);
    }
    rc = ms_par_agree(rc, &err);
    int interrupted = m.interrupted;
    double t = m.t;
    long step = m.step;
    ms_model_free(&m);
    free(rank_timers);
    rank_timers = NULL;
    if (rc < 0) {
        cli_error("%s", err.msg);
        return cli_exit_code(rc);
    }
    if (interrupted) {
        cli_error("interrupted by signal %d at t = %.6g (step %ld): checkpoint written, "
                  "continue with: morphosurf run --restart %s",
                  (int)stop_signal, t, step, c->output.dir);
        return EXIT_INTERRUPTED;
    }
    if (ms_par_root())
        printf("output: %s (summary.json, series.csv, cells.csv, cells.pvd, checkpoint.h5)\n",
               c->output.dir);
    return 0;
}

/* The configuration of a restart: the checkpoint's, with the --set
 * assignments on top; only restart_keys may differ. */
static int restart_config(const char *dir, char **sets, int nsets, ms_config *c, int quiet)
{
    char p[4200], ver[64] = "";
    ms_err err = {0};
    if (strlen(dir) >= sizeof c->output.dir) {
        cli_error("--restart: directory name too long");
        return EXIT_USAGE;
    }
    /* the checkpoint is the input of a restart: missing or unreadable is
     * bad input (exit 2, as a missing configuration file) */
    struct stat st;
    if (stat(dir, &st) != 0 || !S_ISDIR(st.st_mode)) {
        cli_error("--restart %s: %s (give the directory of a run)", dir,
                  stat(dir, &st) != 0 ? "no such directory" : "not a directory");
        return EXIT_USAGE;
    }
    snprintf(p, sizeof p, "%s/%s", dir, MS_CHECKPOINT_FILE);
    if (stat(p, &st) != 0) {
        cli_error("--restart %s: %s does not exist (not the directory of a run, or the run "
                  "has written no checkpoint yet)",
                  dir, p);
        return EXIT_USAGE;
    }
    ms_config orig;
    int rc = ms_checkpoint_read_config(p, &orig, ver, sizeof ver, &err);
    if (rc < 0) {
        cli_error("--restart: %s", err.msg);
        return rc == MS_ERR_NOMEM ? EXIT_NUMERIC : EXIT_USAGE;
    }
    if (!quiet && strcmp(ver, ms_version()) != 0)
        cli_error("warning: %s was written by morphosurf %s, this is %s: the continuation "
                  "need not be bitwise identical",
                  p, ver, ms_version());
    snprintf(orig.output.dir, sizeof orig.output.dir, "%s", dir);
    *c = orig;
    for (int k = 0; k < nsets; ++k)
        if ((rc = ms_config_set(c, sets[k], &err)) < 0) {
            cli_error("%s", err.msg);
            return EXIT_USAGE;
        }
    snprintf(c->output.dir, sizeof c->output.dir, "%s", dir);
    size_t n;
    const ms_config_entry *e = ms_config_entries(&n);
    for (size_t k = 0; k < n; ++k) {
        char a[512], b[512], key[128];
        ms_config_format_value(&orig, &e[k], a, sizeof a);
        ms_config_format_value(c, &e[k], b, sizeof b);
        snprintf(key, sizeof key, "%s.%s", e[k].section, e[k].key);
        int allowed = 0;
        for (size_t q = 0; q < sizeof restart_keys / sizeof restart_keys[0]; ++q)
            allowed |= !strcmp(key, restart_keys[q]);
        if (strcmp(a, b) != 0 && !allowed) {
            cli_error("--restart: [%s] %s cannot change on restart (checkpoint: %s, given: %s); "
                      "only time.t_end, time.max_steps, output.checkpoint_interval, "
                      "cells.migrate_gap and cells.share_work can",
                      e[k].section, e[k].key, a, b);
            return EXIT_USAGE;
        }
    }
    return 0;
}

static int build_surface(const ms_config *c, ms_mesh *m, ms_err *err)
{
    if (c->surface.mesh[0]) {
        MS_TRY(ms_mesh_read(c->surface.mesh, m, err));
        int rc = ms_mesh_validate(m, err);
        if (rc < 0) {
            ms_mesh_free(m);
            return ms_err_prefix(err, rc, "%s", c->surface.mesh);
        }
        return MS_OK;
    }
    return ms_start_shape(m, c->surface.level, c->surface.radius, c->surface.branch,
                          c->surface.perturbation, err);
}

/* the checkpoint writer of a surface-only run (ms_relax_opts.checkpoint) */
typedef struct surface_ckpt {
    const ms_config *c;
} surface_ckpt;

static int surface_checkpoint(const ms_helfrich *h, const ms_relax_state *st, void *user,
                              ms_err *err)
{
    const surface_ckpt *k = user;
    return ms_checkpoint_surface_write(h, st, k->c, k->c->output.dir, err);
}

/* A surface-only run (ms_relax): fresh (restart == NULL) or continued from
 * restart's checkpoint (c is then the checkpoint's configuration with the
 * allowed changes).  With an evolving surface it writes checkpoints like a
 * run with cells (docs/checkpoint.md) and stops on SIGINT/SIGTERM. */
static int run_surface(const ms_config *c, const char *restart, int quiet, int verbose)
{
    ms_err err = {0};
    ms_mesh m;
    int rc;
    if ((rc = build_surface(c, &m, &err)) < 0) {
        cli_error("%s", err.msg);
        return rc == MS_ERR_NOMEM ? EXIT_NUMERIC : EXIT_USAGE;
    }
    double A = ms_mesh_area(&m);
    ms_helfrich_opts ho = {.area_target = A,
                           .volume_start = ms_mesh_volume(&m),
                           .volume_end = c->surface.reduced_volume * pow(A, 1.5) / (6 * sqrt(M_PI)),
                           .ramp_time = c->surface.ramp_time,
                           .exact_constraints = 1};
    ms_helfrich h;
    rc = ms_helfrich_init(&h, &m, &ho, &err);
    ms_mesh_free(&m);
    if (rc < 0) {
        cli_error("%s", err.msg);
        return cli_exit_code(rc);
    }
    for (int i = 0; i < h.mesh.nv; ++i)
        h.kappa[i] = c->surface.kappa;
    h.energy = ms_geom_bending_energy(&h.geom, h.kappa);
    ms_relax_state st = {0};
    char p[4200];
    if (restart) {
        snprintf(p, sizeof p, "%s/%s", restart, MS_CHECKPOINT_FILE);
        if ((rc = ms_checkpoint_surface_load(&h, &st, p, &err)) < 0) {
            cli_error("--restart: %s", err.msg);
            ms_relax_state_free(&st);
            ms_helfrich_free(&h);
            return rc == MS_ERR_NOMEM ? EXIT_NUMERIC : EXIT_USAGE; /* bad input */
        }
        if (c->output.checkpoint_interval > 0 && !(st.next_ckpt > h.t))
            st.next_ckpt = h.t + c->output.checkpoint_interval;
        if (!quiet)
            fprintf(stderr, "morphosurf: continuing %s from t = %.6g (step %ld) to t_end = %g\n",
                    restart, h.t, h.step, c->time.t_end);
    }

    if ((rc = ms_mkdir_p(c->output.dir, &err)) < 0) {
        cli_error("%s", err.msg);
        ms_relax_state_free(&st);
        ms_helfrich_free(&h);
        return cli_exit_code(rc);
    }
    if ((rc = write_config_ini(c, &err)) < 0) {
        cli_error("%s", err.msg);
        ms_relax_state_free(&st);
        ms_helfrich_free(&h);
        return EXIT_IO;
    }

    ms_relax_opts ro;
    ms_relax_opts_default(&ro);
    ro.dt = c->time.dt;
    ro.t_end = c->time.t_end;
    ro.max_steps = c->time.max_steps;
    ro.stop_at_equilibrium = c->time.stop_at_equilibrium;
    ro.energy_rtol = c->time.energy_rtol;
    ro.vmax_tol = c->time.vmax_tol;
    ro.adaptive = c->time.adaptive;
    ro.dt_max = c->time.dt_max > c->time.dt ? c->time.dt_max : c->time.dt;
    ro.frame_interval = c->output.frame_interval;
    ro.frame_times = c->output.frame_times.v;
    ro.n_frame_times = (int)c->output.frame_times.n;
    ro.verbose = verbose;
    ro.series_interval = c->output.series_interval;
    ro.outdir = c->output.dir;
    ro.quiet = quiet;
    surface_ckpt ck = {c};
    ro.checkpoint_interval = c->output.checkpoint_interval;
    ro.checkpoint = surface_checkpoint;
    ro.checkpoint_user = &ck;
    ro.stop = &stop_flag;
    ro.state = &st;
    if (!c->surface.evolve)
        ro.t_end = 0; /* fixed surface: nothing moves until cells exist */
    ms_relax_result r;
    if (c->surface.evolve) {
        install_handlers();
        rc = ms_relax(&h, &ro, &r, &err);
    } else {
        memset(&r, 0, sizeof r);
        r.energy_over_8pi = h.energy / (8 * M_PI);
        r.area = h.geom.area;
        r.volume = h.geom.volume;
        r.reduced_volume = ms_reduced_volume(r.area, r.volume);
        r.converged = 1;
        snprintf(p, sizeof p, "%s/final.vtp", c->output.dir);
        rc = ms_surface_write_vtp(&h, p, &err);
    }
    ms_relax_state_free(&st);
    if ((rc = cli_report_relax(rc, &err, &r, c->output.dir)) != 0) {
        ms_helfrich_free(&h);
        return rc;
    }
    rc = cli_write_summary(c->output.dir, "run", &h, &r, c, &err);
    ms_helfrich_free(&h);
    if (rc < 0) {
        cli_error("%s", err.msg);
        return cli_exit_code(rc);
    }
    if (r.interrupted) {
        cli_error("interrupted by signal %d at t = %.6g (step %ld): checkpoint written, "
                  "continue with: morphosurf run --restart %s",
                  (int)stop_signal, r.t, r.steps, c->output.dir);
        return EXIT_INTERRUPTED;
    }
    printf("output: %s (summary.json, series.csv, surface.pvd%s)\n", c->output.dir,
           c->surface.evolve ? ", checkpoint.h5" : "");
    return 0;
}

/* surface-only runs are serial: refuse them under mpirun */
static int serial_only(void)
{
    if (ms_par_size() > 1) {
        cli_error("run: a run without cells ([cells] n = 0) is serial; start it without "
                  "mpirun (MPI distributes the cells, par.h)");
        return 1;
    }
    return 0;
}

int cmd_run(int argc, char **argv)
{
    ms_config c;
    ms_config_defaults(&c);
    ms_err err = {0};
    const char *path = NULL, *out = NULL, *restart = NULL;
    int quiet = 0, verbose = 0, force = 0, nsets = 0;
    char **sets = calloc((size_t)argc + 1, sizeof *sets);
    if (!sets) {
        cli_error("out of memory");
        return EXIT_NUMERIC;
    }
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i], *v;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            free(sets);
            return 0;
        } else if (!strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (!strcmp(a, "--verbose")) {
            verbose = 1;
        } else if (!strcmp(a, "--force")) {
            force = 1;
        } else if (!strcmp(a, "--threads")) {
            int nt = 0;
            if (!(v = cli_value(argc, argv, &i)) || cli_int("--threads", v, 1, 4096, &nt) != 0) {
                free(sets);
                return EXIT_USAGE;
            }
#ifdef _OPENMP
            omp_set_num_threads(nt);
#endif
        } else if (!strcmp(a, "--set") || !strcmp(a, "--out") || !strcmp(a, "--restart")) {
            if (!(v = cli_value(argc, argv, &i))) {
                free(sets);
                return EXIT_USAGE;
            }
            if (!strcmp(a, "--out"))
                out = v;
            else if (!strcmp(a, "--restart"))
                restart = v;
            else if (!path && !restart) {
                cli_error("run: give the configuration file (or --restart DIR) before --set");
                free(sets);
                return EXIT_USAGE;
            } else
                sets[nsets++] = argv[i];
        } else if (a[0] == '-' && a[1] != '\0') {
            cli_error("run: unknown option %s (see morphosurf run --help)", a);
            free(sets);
            return EXIT_USAGE;
        } else if (!path) {
            path = a;
        } else {
            cli_error("run: more than one configuration file given ('%s')", a);
            free(sets);
            return EXIT_USAGE;
        }
    }
    if (quiet && verbose) {
        cli_error("run: --quiet and --verbose exclude each other");
        free(sets);
        return EXIT_USAGE;
    }
    if (!ms_par_root()) /* distributed runs: rank 0 reports */
        quiet = 1, verbose = 0;
    int rc;
    if (restart) {
        if (path || out) {
            cli_error("run: --restart DIR takes its configuration from DIR/checkpoint.h5 and "
                      "writes into DIR: no configuration file or --out");
            free(sets);
            return EXIT_USAGE;
        }
        rc = restart_config(restart, sets, nsets, &c, quiet);
        free(sets);
        if (rc != 0)
            return rc;
        if ((rc = ms_config_validate(&c, &err)) < 0) {
            cli_error("%s", err.msg);
            return EXIT_USAGE;
        }
        if (c.cells.n == 0)
            return serial_only() ? EXIT_USAGE : run_surface(&c, restart, quiet, verbose);
        return run_cells(&c, restart, quiet, verbose);
    }
    if (!path) {
        free(sets);
        usage(stderr);
        return EXIT_USAGE;
    }
    if (strcmp(path, "-") != 0 && (rc = ms_config_load(&c, path, &err)) < 0) {
        cli_error("%s", err.msg);
        free(sets);
        return EXIT_USAGE; /* unreadable input is bad input */
    }
    for (int k = 0; k < nsets; ++k)
        if ((rc = ms_config_set(&c, sets[k], &err)) < 0) {
            cli_error("%s", err.msg);
            free(sets);
            return EXIT_USAGE;
        }
    free(sets);
    if (out) {
        if (strlen(out) >= sizeof c.output.dir) {
            cli_error("--out: directory name too long");
            return EXIT_USAGE;
        }
        snprintf(c.output.dir, sizeof c.output.dir, "%s", out);
    }
    rc = ms_config_validate(&c, &err);
    if (rc < 0) {
        cli_error("%s", err.msg);
        return EXIT_USAGE;
    }
    if (c.surface.reduced_volume < 1 && c.surface.perturbation == 0 && !c.surface.mesh[0]) {
        cli_error("[surface] reduced_volume = %g < 1 needs perturbation > 0: an exact "
                  "sphere cannot lower its volume at fixed area",
                  c.surface.reduced_volume);
        return EXIT_USAGE;
    }
    if (c.cells.n == 0 && serial_only())
        return EXIT_USAGE;
    long code = 0;
    if (ms_par_root() && (code = cli_check_outdir(c.output.dir, force)) == 0) {
        /* a stale checkpoint must not be continued against the new outputs */
        char p[4200];
        snprintf(p, sizeof p, "%s/%s", c.output.dir, MS_CHECKPOINT_FILE);
        unlink(p);
        snprintf(p, sizeof p, "%s/last_good.h5", c.output.dir);
        unlink(p);
    }
    ms_par_bcast(&code, sizeof code, 0); /* the other ranks follow rank 0's verdict */
    if (code != 0)
        return (int)code;
    if (c.cells.n > 0)
        return run_cells(&c, NULL, quiet, verbose);
    return run_surface(&c, NULL, quiet, verbose);
}
