/*
 * The morphosurf library from C: twelve passive cells on a fixed unit sphere
 * at a coarse resolution (a few seconds), stepped, measured and written.
 *
 *   build against an installed morphosurf (make install, see README.md):
 *     cc minimal.c -o minimal $(pkg-config --cflags --libs --static morphosurf)
 *   or with CMake: the CMakeLists.txt next to this file (find_package).
 *   run:  ./minimal [OUTPUT_DIR]     (default: minimal-out)
 *
 * Every parameter is a key of docs/config.md set as text; every function is
 * documented in morphosurf.h.  Exit status 0 on success, 1 on any error.
 */
#include <stdio.h>
#include <stdlib.h>

#include <morphosurf.h>

/* report a failed call and leave */
static int fail(const char *what, const ms_err *err)
{
    fprintf(stderr, "minimal: %s: %s\n", what, err->msg);
    return 1;
}

int main(int argc, char **argv)
{
    const char *dir = argc > 1 ? argv[1] : "minimal-out";
    static const char *const params[][2] = {
        {"cells.n", "12"},          {"cells.eps", "0.05"},     {"surface.level", "2"},
        {"surface.evolve", "false"}, {"time.dt", "0.005"},
    };
    ms_err err = {0};
    ms_sim *sim = NULL;
    if (ms_sim_create_default(&sim, &err) < 0)
        return fail("create", &err);
    for (size_t k = 0; k < sizeof params / sizeof params[0]; ++k)
        if (ms_sim_set(sim, params[k][0], params[k][1], &err) < 0) {
            ms_sim_free(&sim);
            return fail("set", &err);
        }
    if (ms_sim_init(sim, &err) < 0 || ms_sim_step(sim, 5, &err) < 0) {
        ms_sim_free(&sim);
        return fail("run", &err);
    }

    printf("morphosurf %s: %d cells, t = %g after %ld steps\n", ms_version(),
           ms_sim_cell_count(sim), ms_sim_time(sim), ms_sim_steps(sim));
    printf("F/8pi = %.6f  area = %.6f  volume = %.6f  V_r = %.6f\n", ms_sim_energy(sim),
           ms_sim_area(sim), ms_sim_volume(sim), ms_sim_reduced_volume(sim));

    /* per-cell arrays: ask for the count, then fill a buffer of that size */
    int n = ms_sim_cell_count(sim);
    int *nn = malloc((size_t)n * sizeof *nn);
    double *c = malloc((size_t)n * 3 * sizeof *c), *a = malloc((size_t)n * sizeof *a);
    if (!nn || !c || !a) {
        fprintf(stderr, "minimal: out of memory\n");
        free(nn), free(c), free(a), ms_sim_free(&sim);
        return 1;
    }
    ms_sim_neighbour_counts(sim, nn, n);
    ms_sim_cell_centres(sim, c, n);
    ms_sim_cell_areas(sim, a, n);
    for (int i = 0; i < n; ++i)
        printf("cell %2d  centre (%+.4f, %+.4f, %+.4f)  area %.4f  neighbours %d\n", i,
               c[3 * i], c[3 * i + 1], c[3 * i + 2], a[i], nn[i]);
    free(nn);
    free(c);
    free(a);

    /* one frame: the surface, the cells on the fine mesh, a picture */
    char p[1024];
    int rc = ms_sim_write_checkpoint(sim, dir, &err); /* also creates dir */
    snprintf(p, sizeof p, "%s/surface.vtp", dir);
    if (rc >= 0)
        rc = ms_sim_write_surface_vtp(sim, p, &err);
    snprintf(p, sizeof p, "%s/cells.vtp", dir);
    if (rc >= 0)
        rc = ms_sim_write_cells_vtp(sim, p, &err);
    snprintf(p, sizeof p, "%s/cells.png", dir);
    if (rc >= 0)
        rc = ms_sim_write_png(sim, p, &err);
    ms_sim_free(&sim);
    if (rc < 0)
        return fail("write", &err);
    printf("wrote %s/{checkpoint.h5,surface.vtp,cells.vtp,cells.png}\n", dir);
    return 0;
}
