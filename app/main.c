/*
 * morphosurf: command-line entry point.  Subcommands live in cmd_*.c; this
 * file only dispatches and prints the top-level help.
 */
#include <stdio.h>
#include <string.h>

#include "checkpoint.h"
#include "cli.h"
#include "par_mpi.h"
#include "morphosurf.h"

static void usage(FILE *fp)
{
    fprintf(fp,
            "morphosurf %s — cells as phase fields on a closed, bending surface\n"
            "\n"
            "usage: morphosurf COMMAND [options]   (morphosurf COMMAND --help for details)\n"
            "\n"
            "commands:\n"
            "  shape     relax one Helfrich shape (kappa = 1) at a reduced volume\n"
            "  diagram   both branches of the energy / reduced-volume diagram\n"
            "  run       general run from an INI configuration file\n"
            "  config    print the configuration reference or the defaults\n"
            "  analyze   measure run directories: shape descriptors, curvature, neighbours,\n"
            "            velocity field; CSV tables and gnuplot figures\n"
            "  render    PNG pictures (and movies) of frames or run directories, no display\n"
            "\n"
            "options: --help, --version\n"
            "exit codes: 0 ok, 1 numerical failure (last good state kept), 2 bad input\n"
            "            (or an output directory with results, without --force),\n"
            "            3 file system error, 4 equilibrium not reached,\n"
            "            5 interrupted by SIGINT/SIGTERM (checkpoint written; run --restart)\n",
            ms_version());
}

int main(int argc, char **argv)
{
    ms_checkpoint_skip_hdf5_atexit(); /* before any HDF5 call (checkpoint.h) */
    if (argc < 2) {
        usage(stderr);
        return EXIT_USAGE;
    }
    const char *c = argv[1];
    if (!strcmp(c, "--version") || !strcmp(c, "version")) {
        printf("morphosurf %s\n", ms_version());
        printf("MPI: %s\n", app_par_built() ? "yes (mpirun -n P morphosurf run ...)" : "no");
        return 0;
    }
    if (!strcmp(c, "--help") || !strcmp(c, "-h") || !strcmp(c, "help")) {
        usage(stdout);
        return 0;
    }
    if (!strcmp(c, "shape"))
        return cmd_shape(argc - 1, argv + 1);
    if (!strcmp(c, "diagram"))
        return cmd_diagram(argc - 1, argv + 1);
    if (!strcmp(c, "run")) { /* the one command that runs under mpirun */
        int code = app_par_init(&argc, &argv);
        if (code != 0)
            return code;
        code = app_par_code(cmd_run(argc - 1, argv + 1));
        app_par_finalize();
        return code;
    }
    if (!strcmp(c, "config"))
        return cmd_config(argc - 1, argv + 1);
    if (!strcmp(c, "analyze"))
        return cmd_analyze(argc - 1, argv + 1);
    if (!strcmp(c, "render"))
        return cmd_render(argc - 1, argv + 1);
    cli_error("unknown command '%s' (see morphosurf --help)", c);
    return EXIT_USAGE;
}
