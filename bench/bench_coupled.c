/*
 * Benchmark of the coupled two-scale step (ms_model_step with a moving
 * surface), per phase.
 *
 *   bench_coupled [--warmup W] [--steps S] [--quick] [--case N RES] [--threads T]
 *                 [--no-io] [--set section.key=value ...]
 *
 * Cases: N = 12, 32, 92 cells on the unit sphere at the default resolution
 * ([cells] resolution = 4 fine-mesh points across the interface) and at the
 * paper's (7); --case N RES runs one; --quick runs N = 12 and 32 at
 * resolution 4 with 1 warm-up and 2 timed steps (a self-check, seconds to a
 * minute).  The model is built as `morphosurf run` builds it: the defaults
 * of the configuration table (the paper's parameters), then "section.key=
 * value" overrides through ms_config_set, ms_config_validate, ms_model_init.
 * The overrides make it a coupled run whose surface moves from the first
 * step: surface.evolve = true, kappa_mode = neighbours, perturbation = 0.05,
 * reduced_volume = 0.97 reached by a linear ramp over 1 time unit
 * (ramp_time = 1, the examples use 1-5), hold_time = 0, surface level 3
 * (N = 12, 32) or 4 (N = 92) as in examples/coupled_*.ini, Thomson seeds,
 * v0 = 0, dt = 0.005.  --set adds further overrides after these (e.g.
 * --set cells.v0=0.2 for the active N = 92 experiment); each case builds its
 * model in a child process, so the peak memory printed is that case's.
 *
 * W warm-up steps (not timed: the first factorisations, the first support
 * rebuilds), then S timed steps, each timed around ms_model_step.  Wall
 * seconds per step of the phases, from the model's and the cells' timers
 * (model.h, cells.h, helfrich.h):
 *   kappa      m.kappa_seconds: nearest cell of every surface vertex, kappa
 *              of the neighbour counts, its smoothing solve;
 *   surface    m.surface_seconds: ms_helfrich_step (split into assembly,
 *              factorisation, GMRES, constraint Newton, geometry);
 *   fine mesh  m.coupling_seconds - m.kappa_seconds: the fine mesh follows
 *              the surface, its velocity, the cells' new lumped masses;
 *   cells      the cell step: solve (the parallel loop over the cells, with
 *              the thread-seconds of assembly, factorisation, GMRES),
 *              interaction sums, support updates, neighbours;
 *   other      the step minus all of the above (the cells' centres and
 *              directions, the model's watchdogs);
 *   I/O        (not part of the step; --no-io skips it) one frame of the
 *              cells and the surface (.vtp) written to a temporary directory
 *              after the timed steps, then removed; and the record of the
 *              last good state that `morphosurf run` keeps before every step
 *              (ms_checkpoint_snap_take, the mean of 3 recordings after two
 *              that grow and first touch its buffer), checked against the
 *              direct checkpoint image byte for
 *              byte; the projection is also given with it (a whole run).
 * The surface step's share of the step is printed (the goal: a small fraction
 * at N = 92), and the throughput in cell degrees of freedom x steps per
 * second (2 unknowns per support vertex, the support averaged over the timed
 * steps), the peak resident memory (getrusage), and the projected wall time
 * of the paper's run of that N on this machine from the measured time per
 * step (N = 92: 100 time units, N = 12 and 32: 50, at dt = 0.005; the
 * paper's runs are at resolution 7).
 *
 * Self-check, over the timed steps (exit status 1 if one fails): every
 * cell's area int (phi + 1)/2, computed afresh, conserved to 1e-8 relative;
 * the surface area at its target and the volume at the ramp's target to
 * 1e-10 relative (the tolerance of the surface step's constraint Newton
 * iteration), both finite; phi, mu, the surface positions, H and kappa
 * finite.  A checksum of the final state (sum of phi over the supports plus
 * the sum of the surface coordinates) is printed so that two runs can be
 * compared.
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "checkpoint.h"
#include "config.h"
#include "model.h"
#include "watchdog.h"

#define MAX_SETS 32

typedef struct bench_opts {
    int warmup, steps, threads, io;
    int nsets;
    const char *sets[MAX_SETS];
} bench_opts;

/* what a case measured (passed from the child through a pipe) */
typedef struct bench_result {
    int n, ok, ran;
    double res, step, kappa, surface, finemesh, solve, interaction, support, neighbours, other;
    double io, record; /* frame; the run's record of the last good state per step */
    double dofs_rate;
    double flicker_rms, flicker_ratio; /* interface band: see the timed loop */
    long peak_kb;
} bench_result;

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static long peak_rss_kb(void)
{
    struct rusage ru;
    return getrusage(RUSAGE_SELF, &ru) == 0 ? ru.ru_maxrss : -1; /* KB on Linux */
}

static long total_support(const ms_model *m)
{
    long s = 0;
    for (int i = 0; i < m->cells.n; ++i)
        s += m->cells.cell[i].n;
    return s;
}

/* steps of the paper's run of n cells at dt = 0.005 (examples/coupled_*.ini) */
static double paper_time(int n)
{
    return n >= 92 ? 100.0 : 50.0;
}

static void print_duration(double s)
{
    if (s < 3600)
        printf("%.0f s", s);
    else if (s < 2 * 86400)
        printf("%.1f h", s / 3600);
    else
        printf("%.1f days", s / 86400);
}

static int set(ms_config *c, const char *a)
{
    ms_err e;
    if (ms_config_set(c, a, &e) < 0) {
        fprintf(stderr, "bench_coupled: %s\n", e.msg);
        return -1;
    }
    return 0;
}

/* One frame of the cells and the surface into a fresh temporary directory,
 * timed, then removed; returns the seconds or -1. */
static double write_frame(ms_model *m, long *bytes)
{
    char dir[] = "/tmp/bench_coupled.XXXXXX";
    if (!mkdtemp(dir)) {
        fprintf(stderr, "bench_coupled: mkdtemp: %s\n", strerror(errno));
        return -1;
    }
    char pc[64], ps[64];
    snprintf(pc, sizeof pc, "%s/cells_000000.vtp", dir);
    snprintf(ps, sizeof ps, "%s/surface_000000.vtp", dir);
    ms_err e;
    double t0 = wall();
    int rc = ms_model_write_cells_vtp(m, pc, &e);
    if (rc >= 0)
        rc = ms_model_write_surface_vtp(m, ps, &e);
    double t = wall() - t0;
    struct stat st;
    *bytes = 0;
    if (stat(pc, &st) == 0)
        *bytes += (long)st.st_size;
    if (stat(ps, &st) == 0)
        *bytes += (long)st.st_size;
    if (rc < 0)
        fprintf(stderr, "bench_coupled: writing a frame: %s\n", e.msg);
    unlink(pc);
    unlink(ps);
    rmdir(dir);
    return rc < 0 ? -1 : t;
}

/* The record of the last good state that ms_model_run takes before every
 * step: seconds per recording (the mean of 3 after two that allocate and
 * first touch the buffer: on this project's machines the first touch of
 * fresh memory is slow, 0.07-0.1 s for 90 MB), -1 on failure or if its
 * image is not the direct image. */
static double time_record(const ms_model *m, long *bytes)
{
    ms_checkpoint_snap *s = NULL;
    ms_err e;
    double t = -1;
    void *a = NULL, *b = NULL;
    size_t la = 0, lb = 0;
    if (ms_checkpoint_snap_take(m, &s, &e) == MS_OK &&
        ms_checkpoint_snap_take(m, &s, &e) == MS_OK) {
        double t0 = wall();
        int ok = 1;
        for (int k = 0; k < 3 && ok; ++k)
            ok = ms_checkpoint_snap_take(m, &s, &e) == MS_OK;
        t = ok ? (wall() - t0) / 3 : -1;
        if (ok && (ms_checkpoint_snap_image(s, &a, &la, &e) < 0 ||
                   ms_checkpoint_image(m, &b, &lb, &e) < 0 || la != lb || memcmp(a, b, la))) {
            fprintf(stderr, "bench_coupled: the recorded last good state is not the checkpoint "
                            "image\n");
            t = -1;
        }
    }
    if (t < 0 && e.msg[0])
        fprintf(stderr, "bench_coupled: recording the last good state: %s\n", e.msg);
    *bytes = (long)lb;
    free(a);
    free(b);
    ms_checkpoint_snap_free(s);
    return t;
}

static int finite_state(const ms_model *m)
{
    for (int i = 0; i < m->cells.n; ++i) {
        const ms_cell *cl = &m->cells.cell[i];
        for (int k = 0; k < cl->n; ++k)
            if (!isfinite(cl->phi[k]) || !isfinite(cl->mu[k]))
                return 0;
    }
    const ms_helfrich *h = &m->surf;
    for (int i = 0; i < h->mesh.nv; ++i)
        if (!isfinite(h->mesh.x[3 * i]) || !isfinite(h->mesh.x[3 * i + 1]) ||
            !isfinite(h->mesh.x[3 * i + 2]) || !isfinite(h->H[i]) || !isfinite(h->kappa[i]))
            return 0;
    return 1;
}

static void run_case(int n, double res, const bench_opts *o, bench_result *r)
{
    memset(r, 0, sizeof *r);
    r->n = n;
    r->res = res;
    ms_config c;
    ms_config_defaults(&c);
    char a[6][64];
    snprintf(a[0], sizeof a[0], "cells.n=%d", n);
    snprintf(a[1], sizeof a[1], "cells.resolution=%g", res);
    snprintf(a[2], sizeof a[2], "surface.level=%d", n >= 92 ? 4 : 3);
    const char *fixed[] = {"surface.evolve=true",     "surface.kappa_mode=neighbours",
                           "surface.perturbation=0.05", "surface.reduced_volume=0.97",
                           "surface.ramp_time=1.0",   "surface.hold_time=0",
                           "cells.placement=thomson", "cells.v0=0",
                           "time.dt=0.005",           a[0],
                           a[1],                      a[2]};
    for (size_t k = 0; k < sizeof fixed / sizeof fixed[0]; ++k)
        if (set(&c, fixed[k]) < 0)
            return;
    for (int k = 0; k < o->nsets; ++k)
        if (set(&c, o->sets[k]) < 0)
            return;
    ms_err e;
    if (ms_config_validate(&c, &e) < 0) {
        fprintf(stderr, "bench_coupled: %s\n", e.msg);
        return;
    }
#ifdef _OPENMP
    if (o->threads > 0)
        omp_set_num_threads(o->threads);
    const int threads = omp_get_max_threads();
#else
    const int threads = 1;
#endif
    ms_model m;
    double t0 = wall();
    if (ms_model_init(&m, &c, &e) < 0) {
        fprintf(stderr, "bench_coupled: N = %d: %s\n", n, e.msg);
        return;
    }
    const double tset = wall() - t0, dt = c.time.dt;
    printf("N %d  resolution %g: surface level %d (%d vertices), fine mesh %d vertices "
           "(%.1f points across the interface), %d thread(s), set-up %.1f s\n",
           n, res, c.surface.level, m.surf.mesh.nv, m.fm.mesh.nv,
           4.16 * m.cells.p.eps / m.fm.h, threads, tset);
    fflush(stdout);
    const double tw0 = wall();
    for (int k = 0; k < o->warmup; ++k)
        if (ms_model_step(&m, dt, &e) < 0) {
            fprintf(stderr, "bench_coupled: N = %d, warm-up step %d: %s\n", n, k + 1, e.msg);
            ms_model_free(&m);
            return;
        }
    const double twarm = wall() - tw0;
    /* the state at the start of the timed steps */
    const int nvs = m.surf.mesh.nv;
    double *M0 = malloc((size_t)m.cells.n * sizeof(double));
    double *X0 = malloc((size_t)nvs * 3 * sizeof(double));
    if (!M0 || !X0) {
        fprintf(stderr, "bench_coupled: out of memory\n");
        free(M0);
        free(X0);
        ms_model_free(&m);
        return;
    }
    for (int i = 0; i < m.cells.n; ++i)
        M0[i] = ms_watchdog_cell_area(&m.cells.cell[i]);
    memcpy(X0, m.surf.mesh.x, (size_t)nvs * 3 * sizeof(double));
    const double vr0 = ms_reduced_volume(m.surf.geom.area, m.surf.geom.volume);
    long nf0 = 0, ns0 = 0;
    for (int i = 0; i < m.cells.n; ++i) {
        nf0 += m.cells.cell[i].n_factor;
        ns0 += m.cells.cell[i].n_solves;
    }
    const long sup0 = total_support(&m), split0 = m.n_split, hf0 = m.surf.n_factor,
               hp0 = m.surf.n_prefactor;
    m.coupling_seconds = m.kappa_seconds = m.surface_seconds = 0;
    m.cells.timers = (ms_cells_timers){0};
    m.surf.timers = (ms_helfrich_timers){0};
    double tstep = 0, vmax = 0;
    int failed = 0;
    /* the flicker of the interfaces (outside the timing): on the band
     * |phi^n| < 0.5 of every cell whose support did not change, the one-step
     * change phi^{n+1} - phi^n against the two-step change phi^{n+1} -
     * phi^{n-1}; their rms ratio is 2 for a steady drift and 0 when phi
     * alternates from step to step (docs/model.md, "Interface flicker") */
    double *snap = malloc((size_t)sup0 * sizeof(double)), one = 0, two = 0;
    long *supd = malloc((size_t)m.cells.n * 2 * sizeof(long)), band_n = 0;
    for (int k = 0; k < o->steps && !failed; ++k) {
        if (snap && supd)
            for (int i = 0, off = 0; i < m.cells.n; off += m.cells.cell[i].n, ++i) {
                const ms_cell *cl = &m.cells.cell[i];
                supd[2 * i] = cl->have_old && off + cl->n <= sup0 ? cl->support_updates : -1;
                supd[2 * i + 1] = off;
                if (supd[2 * i] >= 0)
                    memcpy(snap + off, cl->phi_old, (size_t)cl->n * sizeof(double));
            }
        double ts = wall();
        if (ms_model_step(&m, dt, &e) < 0) {
            fprintf(stderr, "bench_coupled: N = %d, timed step %d: %s\n", n, k + 1, e.msg);
            failed = 1;
        }
        tstep += wall() - ts;
        vmax = fmax(vmax, ms_helfrich_vmax(&m.surf));
        if (snap && supd)
            for (int i = 0; i < m.cells.n; ++i) {
                const ms_cell *cl = &m.cells.cell[i];
                const long off = supd[2 * i + 1];
                if (supd[2 * i] < 0 || cl->support_updates != supd[2 * i] || !cl->have_old)
                    continue; /* its support was rebuilt: not the same vertices */
                for (int q = 0; q < cl->n; ++q)
                    if (fabs(cl->phi_old[q]) < 0.5) {
                        double d1 = cl->phi[q] - cl->phi_old[q], d2 = cl->phi[q] - snap[off + q];
                        one += d1 * d1;
                        two += d2 * d2;
                        band_n++;
                    }
            }
    }
    free(snap);
    free(supd);
    r->flicker_rms = band_n ? sqrt(one / (double)band_n) : NAN;
    r->flicker_ratio = one > 0 ? sqrt(two / one) : NAN;
    if (failed) {
        free(M0);
        free(X0);
        ms_model_free(&m);
        return;
    }
    const double S = o->steps;
    const ms_cells_timers *T = &m.cells.timers;
    const ms_helfrich_timers *H = &m.surf.timers;
    r->step = tstep / S;
    r->kappa = m.kappa_seconds / S;
    r->surface = m.surface_seconds / S;
    r->finemesh = (m.coupling_seconds - m.kappa_seconds) / S;
    r->solve = T->solve / S;
    r->interaction = T->interaction / S;
    r->support = T->support / S;
    r->neighbours = T->neighbours / S;
    r->other = r->step - (r->kappa + r->surface + r->finemesh + r->solve + r->interaction +
                          r->support + r->neighbours);
    const long sup1 = total_support(&m);
    r->dofs_rate = 2.0 * 0.5 * (double)(sup0 + sup1) / r->step;
    long nf = -nf0, ns = -ns0, nfall = 0;
    for (int i = 0; i < m.cells.n; ++i) {
        nf += m.cells.cell[i].n_factor;
        ns += m.cells.cell[i].n_solves;
        nfall += m.cells.cell[i].n_mg_fallback;
    }
    /* self-check */
    double mass_drift = 0;
    for (int i = 0; i < m.cells.n; ++i)
        mass_drift = fmax(mass_drift, fabs(ms_watchdog_cell_area(&m.cells.cell[i]) - M0[i]) /
                                          fabs(M0[i]));
    const ms_geom *g = &m.surf.geom;
    const double A0 = m.surf.opts.area_target, Vt = ms_helfrich_volume_target(&m.surf, m.surf.t);
    const double area_err = fabs(g->area - A0) / A0, vol_err = fabs(g->volume - Vt) / fabs(Vt);
    double moved = 0;
    for (int i = 0; i < nvs; ++i) {
        double d2 = 0;
        for (int d = 0; d < 3; ++d)
            d2 += (m.surf.mesh.x[3 * i + d] - X0[3 * i + d]) *
                  (m.surf.mesh.x[3 * i + d] - X0[3 * i + d]);
        moved = fmax(moved, sqrt(d2));
    }
    double checksum = 0;
    for (int i = 0; i < m.cells.n; ++i)
        for (int k = 0; k < m.cells.cell[i].n; ++k)
            checksum += m.cells.cell[i].phi[k];
    for (int k = 0; k < 3 * nvs; ++k)
        checksum += m.surf.mesh.x[k];
    const int fin = finite_state(&m) && isfinite(g->area) && isfinite(g->volume);
    const int ok_mass = mass_drift <= 1e-8, ok_surf = area_err <= 1e-10 && vol_err <= 1e-10;
    r->ok = fin && ok_mass && ok_surf && isfinite(checksum);
    r->io = r->record = -1;
    long io_bytes = 0, rec_bytes = 0;
    if (o->io) {
        r->io = write_frame(&m, &io_bytes);
        r->record = time_record(&m, &rec_bytes);
        if (r->io < 0 || r->record < 0)
            r->ok = 0;
    }
    r->peak_kb = peak_rss_kb();
    const double st = r->step;
    printf("  %d warm-up steps %.1f s, %d timed steps, %.3f s/step; surface split %ld times, "
           "surface factorisations %ld (%ld of them ahead, during the cells)\n",
           o->warmup, twarm, o->steps, st, m.n_split - split0, m.surf.n_factor - hf0,
           m.surf.n_prefactor - hp0);
    printf("  per step [s]: kappa %.4f  surface %.4f (assemble %.4f factor %.4f gmres %.4f "
           "constraints %.4f geometry %.4f; ahead during the cells %.4f)  fine mesh %.4f\n",
           r->kappa, r->surface, H->assemble / S, H->factor / S, H->solve / S,
           H->constraints / S, H->geometry / S, H->prefactor / S, r->finemesh);
    printf("                cells: solve %.3f (thread-s assemble %.3f factor %.3f gmres %.3f) "
           "interaction %.4f support %.4f neighbours %.4f  other %.4f\n",
           r->solve, T->assemble / S, T->factor / S, T->gmres / S, r->interaction, r->support,
           r->neighbours, r->other);
    printf("  shares of the step: surface %.2f %%, kappa + fine mesh %.2f %%, cells %.1f %%, "
           "other %.2f %%\n",
           100 * r->surface / st, 100 * (r->kappa + r->finemesh) / st,
           100 * (r->solve + r->interaction + r->support + r->neighbours) / st,
           100 * r->other / st);
    if (o->io)
        printf("  I/O: one frame (cells + surface .vtp, %.1f MB) %.3f s; the record of the last "
               "good state that `run` keeps before every step (%.1f MB, its image checked) %.4f s "
               "per step\n",
               (double)io_bytes / 1e6, r->io, (double)rec_bytes / 1e6, r->record);
    printf("  support %ld -> %ld vertices (%.2f x fine); %.3g dof*steps/s; solver %s: "
           "factorisations/cell/step %.2f, preconditioner applications/cell/step %.1f, multigrid "
           "fallbacks to LU over the run %ld; peak RSS %.0f MB\n",
           sup0, sup1, (double)sup1 / m.fm.mesh.nv, r->dofs_rate,
           m.cells.p.solver == MS_CELL_SOLVER_LU ? "lu" : "multigrid", (double)nf / (S * n),
           (double)ns / (S * n), nfall, (double)r->peak_kb / 1024);
    printf("  surface: V_r %.6f -> %.6f, max |dX| %.3g, max |v_n| %.3g; |A - A0|/A0 %.1e, "
           "|V - V_target|/V %.1e\n",
           vr0, ms_reduced_volume(g->area, g->volume), moved, vmax, area_err, vol_err);
    printf("  check: cell area drift %.1e (<= 1e-8 %s), surface constraints %s, fields %s; "
           "checksum %.12e\n",
           mass_drift, ok_mass ? "ok" : "FAILED", ok_surf ? "ok" : "FAILED",
           fin ? "finite" : "NOT FINITE", checksum);
    printf("  interface band |phi| < 0.5: rms change of phi per step %.3g; two-step / one-step "
           "change %.2f (2: steady drift, 0: alternating from step to step)\n",
           r->flicker_rms, r->flicker_ratio);
    const double steps_paper = paper_time(n) / dt;
    printf("  projected: the paper's N = %d run (%.0f time units, %.0f steps) at this "
           "resolution: ",
           n, paper_time(n), steps_paper);
    print_duration(steps_paper * st);
    if (r->record >= 0) {
        printf(", with the record of `run` ");
        print_duration(steps_paper * (st + r->record));
    }
    printf("%s\n", res >= 7 ? "" : " (the paper's runs are at resolution 7)");
    fflush(stdout);
    r->ran = 1;
    free(M0);
    free(X0);
    ms_model_free(&m);
}

/* Run a case in a child process (its own peak memory); inline if fork fails. */
static void run_isolated(int n, double res, const bench_opts *o, bench_result *r)
{
    int fd[2];
    fflush(stdout);
    fflush(stderr);
    if (pipe(fd) != 0) {
        run_case(n, res, o, r);
        return;
    }
    pid_t pid = fork();
    if (pid < 0) {
        close(fd[0]);
        close(fd[1]);
        run_case(n, res, o, r);
        return;
    }
    if (pid == 0) {
        close(fd[0]);
        bench_result cr;
        run_case(n, res, o, &cr);
        fflush(stdout);
        ssize_t w = write(fd[1], &cr, sizeof cr);
        close(fd[1]);
        _exit(w == (ssize_t)sizeof cr && cr.ran && cr.ok ? 0 : 1);
    }
    close(fd[1]);
    memset(r, 0, sizeof *r);
    r->n = n;
    r->res = res;
    ssize_t got = read(fd[0], r, sizeof *r);
    close(fd[0]);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR)
        ;
    if (got != (ssize_t)sizeof *r) {
        memset(r, 0, sizeof *r);
        r->n = n;
        r->res = res;
        fprintf(stderr, "bench_coupled: the case N = %d, resolution %g died (status %d)\n", n,
                res, status);
    }
}

int main(int argc, char **argv)
{
    bench_opts o = {.warmup = 2, .steps = 3, .threads = 0, .io = 1};
    int quick = 0, one_n = 0, warmup_set = 0, steps_set = 0;
    double one_res = 4;
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--steps") && i + 1 < argc) {
            o.steps = atoi(argv[++i]);
            steps_set = 1;
        } else if (!strcmp(argv[i], "--warmup") && i + 1 < argc) {
            o.warmup = atoi(argv[++i]);
            warmup_set = 1;
        } else if (!strcmp(argv[i], "--threads") && i + 1 < argc)
            o.threads = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--quick"))
            quick = 1;
        else if (!strcmp(argv[i], "--no-io"))
            o.io = 0;
        else if (!strcmp(argv[i], "--set") && i + 1 < argc && o.nsets < MAX_SETS)
            o.sets[o.nsets++] = argv[++i];
        else if (!strcmp(argv[i], "--case") && i + 2 < argc) {
            one_n = atoi(argv[++i]);
            one_res = atof(argv[++i]);
        } else {
            fprintf(stderr, "usage: bench_coupled [--warmup W] [--steps S] [--quick] "
                            "[--case N RESOLUTION] [--threads T] [--no-io] "
                            "[--set section.key=value ...]\n");
            return 2;
        }
    }
    if (quick) {
        if (!steps_set)
            o.steps = 2;
        if (!warmup_set)
            o.warmup = 1;
    }
    if (o.steps < 1 || o.warmup < 0 || (one_n && (one_n < 2 || !(one_res > 0)))) {
        fprintf(stderr, "bench_coupled: need --steps >= 1, --warmup >= 0, --case N >= 2 and "
                        "RESOLUTION > 0\n");
        return 2;
    }
    bench_result res[8];
    int nres = 0;
    if (one_n)
        run_isolated(one_n, one_res, &o, &res[nres++]);
    else {
        const int ns[3] = {12, 32, 92};
        for (int r = 0; r < (quick ? 1 : 2); ++r)
            for (int k = 0; k < (quick ? 2 : 3); ++k)
                run_isolated(ns[k], r ? 7 : 4, &o, &res[nres++]);
    }
    int bad = 0;
    printf("\n   N  res  s/step   kappa  surface  finemesh   cells   other  surface %%  "
           "dof*steps/s  peak MB  paper run\n");
    for (int k = 0; k < nres; ++k) {
        const bench_result *r = &res[k];
        if (!r->ran || !r->ok) {
            printf("%4d  %3g  FAILED\n", r->n, r->res);
            bad = 1;
            continue;
        }
        printf("%4d  %3g  %6.3f  %6.4f  %7.4f  %8.4f  %6.3f  %6.4f  %8.2f  %11.3g  %7.0f  ", r->n,
               r->res, r->step, r->kappa, r->surface, r->finemesh,
               r->solve + r->interaction + r->support + r->neighbours, r->other,
               100 * r->surface / r->step, r->dofs_rate, (double)r->peak_kb / 1024);
        print_duration(paper_time(r->n) / 0.005 * r->step);
        printf("\n");
    }
    for (int k = 0; k < nres; ++k)
        if (res[k].ran && res[k].ok && res[k].res >= 7 && (res[k].n == 92 || res[k].n == 12)) {
            printf("projected wall time of the paper's run, N = %d, %.0f time units at dt "
                   "0.005 (%.0f steps), resolution 7, on this machine: ",
                   res[k].n, paper_time(res[k].n), paper_time(res[k].n) / 0.005);
            print_duration(paper_time(res[k].n) / 0.005 * res[k].step);
            printf("\n");
        }
    printf("%s\n", bad ? "BENCH FAILED" : "bench ok");
    return bad;
}
