/*
 * Benchmark of the cell step on a fixed unit sphere.
 *
 *   bench_cells [--steps S] [--quick] [--threads T] [--scaling] [--warmup W]
 *               [--margin M] [--case N R LEVEL RES]
 *
 * --case: one case only, N cells on a sphere of radius R, surface level,
 * resolution (points across the interface); --warmup W: W steps of
 * relaxation from the Voronoi start before the timed steps (the solver
 * counts of a running simulation rather than of its start); --margin M:
 * the support margin in hops.  Besides wall times per phase it prints the
 * thread-seconds of assembly, factorisations and GMRES summed over cells.
 *
 * For N = 12, 32, 92 cells (paper parameters, eps = 0.01, Thomson seeds) at
 * the default resolution (4 fine-mesh points across the interface) and the
 * paper's (7): fine-mesh size, total support (memory and work scale with it,
 * not with N x mesh), time per step split into the cell solves (assembly,
 * factorisation, GMRES), interaction sums, neighbours and support updates,
 * throughput in degrees of freedom x steps per second, and the peak
 * resident memory.  Then the thread speed-up for N = 32 at the default
 * resolution.  --scaling: the cost per step against N = 23 ... 512 at a
 * fixed cell size (the sphere grows with N).  Self-check: every cell's area is conserved to 1e-10 and the
 * fields stay finite; a checksum of the final fields is printed (the 1- and
 * 2-thread runs of N = 32 must print the same one).  --quick: N = 12 and 32 at the default resolution, 3 steps.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#ifdef _OPENMP
#include <omp.h>
#endif

#include "model.h"

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static long peak_kb(void)
{
    FILE *fp = fopen("/proc/self/status", "r");
    char line[256];
    long kb = -1;
    while (fp && fgets(line, sizeof line, fp))
        if (!strncmp(line, "VmHWM:", 6))
            kb = atol(line + 6);
    if (fp)
        fclose(fp);
    return kb;
}

static int g_warmup = 0; /* --warmup W: relaxation steps before the timed ones */
static int g_margin = 0; /* --margin M: support margin in hops (0: the default) */

static int run_case_r(int n, double radius, int level, double resolution, int steps, int threads,
                      double *sec_per_step, long *support_out)
{
    ms_config c;
    ms_config_defaults(&c);
    c.surface.level = level;
    c.surface.radius = radius;
    c.surface.evolve = false;
    c.cells.n = n;
    c.cells.resolution = resolution;
    if (g_margin > 0)
        c.cells.margin = g_margin;
    ms_model m;
    ms_err e;
    double t0 = wall();
    if (ms_model_init(&m, &c, &e) < 0) {
        fprintf(stderr, "N = %d: %s\n", n, e.msg);
        return 1;
    }
    double tset = wall() - t0;
#ifdef _OPENMP
    omp_set_num_threads(threads);
#endif
    long support = 0;
    for (int i = 0; i < m.cells.n; ++i)
        support += m.cells.cell[i].n;
    /* warm-up steps (first factorisations; with --warmup W the cells relax
     * from their Voronoi start first), then the timed steps */
    for (int k = 0; k < 1 + g_warmup; ++k)
        if (ms_cells_step(&m.cells, 0.005, &e) < 0) {
            fprintf(stderr, "N = %d: %s\n", n, e.msg);
            ms_model_free(&m);
            return 1;
        }
    m.cells.timers = (ms_cells_timers){0};
    long nf0 = 0, ns0 = 0;
    for (int i = 0; i < m.cells.n; ++i) {
        nf0 += m.cells.cell[i].n_factor;
        ns0 += m.cells.cell[i].n_solves;
    }
    t0 = wall();
    for (int k = 0; k < steps; ++k) {
        if (ms_cells_step(&m.cells, 0.005, &e) < 0 || ms_cells_neighbours(&m.cells, &e) < 0) {
            fprintf(stderr, "N = %d: %s\n", n, e.msg);
            ms_model_free(&m);
            return 1;
        }
    }
    double tt = (wall() - t0) / steps;
    *sec_per_step = tt;
    *support_out = support;
    const ms_cells_timers *T = &m.cells.timers;
    double worst = 0, sum = 0;
    long nf = 0, ns = 0;
    for (int i = 0; i < m.cells.n; ++i) {
        const ms_cell *cl = &m.cells.cell[i];
        worst = fmax(worst, fabs(cl->mass - cl->mass0) / cl->mass0);
        for (int k = 0; k < cl->n; ++k)
            sum += cl->phi[k] * (double)(1 + k % 5);
        nf += cl->n_factor;
        ns += cl->n_solves;
    }
    nf -= nf0;
    ns -= ns0;
    int hist[32];
    ms_model_neighbour_histogram(&m, hist);
    printf("N %3d  R %.2f  res %.0f  fine %7d vertices (h %.4f, %.1f pts)  support %8ld (%.2f x fine)  "
           "set-up %.1f s  %d thr  step %7.3f s [solve %.3f interaction %.4f neighbours %.4f "
           "support %.4f; thread-s assemble %.3f factor %.3f gmres %.3f]  %.3g dof*steps/s  "
           "factorisations/cell/step %.2f solves/cell/step %.1f  "
           "peak %ld MB  max mass drift %.1e  checksum %.10e\n",
           n, radius, resolution, m.fm.mesh.nv, m.fm.h, 4.16 * 0.01 / m.fm.h, support,
           (double)support / m.fm.mesh.nv, tset, threads, tt, T->solve / steps,
           T->interaction / steps, T->neighbours / steps, T->support / steps,
           T->assemble / steps, T->factor / steps, T->gmres / steps, 2.0 * (double)support / tt,
           (double)nf / (double)(steps * n), (double)ns / (double)(steps * n), peak_kb() / 1024,
           worst, sum);
    fflush(stdout);
    (void)hist;
    int bad = worst > 1e-10 || !isfinite(sum);
    ms_model_free(&m);
    return bad;
}

static int run_case(int n, double resolution, int steps, int threads, double *sec_per_step)
{
    long sup;
    return run_case_r(n, 1.0, n >= 92 ? 4 : 3, resolution, steps, threads, sec_per_step, &sup);
}

/* Cost per step against N at a fixed cell size: the sphere radius grows as
 * sqrt(N / 92), so every cell has the area of the N = 92 cells on the unit
 * sphere.  The fine mesh is a dyadic refinement of the icosphere, so its h
 * is the same only where R 2^-level is: N = 23, 92, 368 (R = 1/2, 1, 2 at
 * levels 3, 4, 5); N = 512 (R = 2.36, level 5) has a 1.18 x coarser fine
 * mesh.  Printed: time per cell and step, and per support vertex and step
 * (the work measure that is independent of h). */
static int scaling(int steps, int threads)
{
    const int ns[4] = {23, 92, 368, 512};
    const int levels[4] = {3, 4, 5, 5};
    int bad = 0;
    for (int k = 0; k < 4; ++k) {
        double R = sqrt(ns[k] / 92.0), t = 0;
        long support = 0;
        bad |= run_case_r(ns[k], R, levels[k], 4, steps, threads, &t, &support);
        printf("scaling N %3d: R %.2f  %.3f s/step  %.4f s per cell and step  %.3g s per support "
               "vertex and step\n",
               ns[k], R, t, t / ns[k], t / (double)support);
        fflush(stdout);
    }
    return bad;
}

int main(int argc, char **argv)
{
    int steps = 10, quick = 0, threads = 2, scal = 0, one_n = 0, one_level = 3;
    double one_r = 1, one_res = 4;
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--steps") && i + 1 < argc)
            steps = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--threads") && i + 1 < argc)
            threads = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--margin") && i + 1 < argc)
            g_margin = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--warmup") && i + 1 < argc)
            g_warmup = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--quick"))
            quick = 1;
        else if (!strcmp(argv[i], "--scaling"))
            scal = 1;
        else if (!strcmp(argv[i], "--case") && i + 4 < argc) {
            one_n = atoi(argv[++i]);
            one_r = atof(argv[++i]);
            one_level = atoi(argv[++i]);
            one_res = atof(argv[++i]);
        }
        else {
            fprintf(stderr, "usage: bench_cells [--steps S] [--threads T] [--quick] [--scaling] "
                            "[--warmup W] [--margin M] [--case N R LEVEL RESOLUTION]\n");
            return 2;
        }
    }
    if (quick)
        steps = 3;
    if (one_n > 0) { /* one case: N cells on a sphere of radius R, surface level, resolution */
        double t;
        long sup;
        int bad = one_n < 2 || !(one_r > 0) || one_level < 0 || !(one_res > 0) ||
                  run_case_r(one_n, one_r, one_level, one_res, steps, threads, &t, &sup);
        printf("%s\n", bad ? "BENCH FAILED" : "bench ok");
        return bad;
    }
    if (scal) {
        int bad = scaling(steps, threads);
        printf("%s\n", bad ? "BENCH FAILED" : "bench ok");
        return bad;
    }
    int bad = 0;
    double s1, s2;
    const int ns[3] = {12, 32, 92};
    for (int r = 0; r < (quick ? 1 : 2); ++r)
        for (int k = 0; k < (quick ? 2 : 3); ++k)
            bad |= run_case(ns[k], r ? 7 : 4, steps, threads, &s2);
    if (!quick) {
        bad |= run_case(32, 4, steps, 1, &s1);
        bad |= run_case(32, 4, steps, 2, &s2);
        printf("thread speed-up N = 32: %.2f on 2 threads (efficiency %.0f %%)\n", s1 / s2,
               50 * s1 / s2);
    }
    printf("%s\n", bad ? "BENCH FAILED" : "bench ok");
    return bad;
}
