/*
 * morphosurf shape: relax one closed surface with kappa = 1 to equilibrium
 * at a given reduced volume, starting from a slightly prolate or oblate
 * sphere of area 4 pi (the paper's Fig. "Seifert", one point of it).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cli.h"
#include "meshio.h"
#include "status.h"

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: morphosurf shape --vr V [options]\n"
            "Relax a closed surface (kappa = 1, area 4 pi) to the Helfrich equilibrium at\n"
            "reduced volume V and print F/(8 pi).\n"
            "  --vr V            target reduced volume, 0.3 < V <= 1 (required)\n"
            "  --branch B        prolate (default) or oblate start\n"
            "  --level L         icosphere level 0..7 (default 4: 2562 vertices)\n"
            "  --out DIR         output directory (default shape-<branch>-<V>)\n"
            "  --perturbation P  relative stretch of the start sphere (default 0.05)\n"
            "  --ramp T          time over which the volume is lowered (default 0.1)\n"
            "  --dt DT           initial time step (default 0.01; adaptive)\n"
            "  --dt-max DT       largest time step (default 0.25)\n"
            "  --t-end T         give up after this time (default 100)\n"
            "  --tol R           equilibrium: |dF/dt|/F < R (default 1e-5)\n"
            "  --frames DT       write a .vtp frame every DT (default: final state only)\n"
            "  --vtol V          equilibrium: max |v_n| < V (default 1e-4)\n"
            "  --fixed-dt        no adaptive step control\n"
            "  --force           overwrite a directory that holds the results of a run\n"
            "  --quiet           no progress lines\n");
}

/* Shared with `diagram`: build the flow for a start shape. */
int cli_shape_flow(ms_helfrich *h, int level, int branch, double pert, double vr, double ramp,
                   ms_err *err);

int cli_shape_flow(ms_helfrich *h, int level, int branch, double pert, double vr, double ramp,
                   ms_err *err)
{
    ms_mesh m;
    MS_TRY(ms_start_shape(&m, level, 1.0, branch, pert, err));
    ms_helfrich_opts o = {.area_target = 4 * M_PI,
                          .volume_start = ms_mesh_volume(&m),
                          .volume_end = vr * pow(4 * M_PI, 1.5) / (6 * sqrt(M_PI)),
                          .ramp_time = ramp,
                          .exact_constraints = 1};
    int rc = ms_helfrich_init(h, &m, &o, err);
    ms_mesh_free(&m);
    return rc;
}

int cmd_shape(int argc, char **argv)
{
    double vr = -1, pert = 0.05, ramp = 0.1;
    int level = 4, branch = 0, force = 0;
    const char *out = NULL;
    ms_relax_opts ro;
    ms_relax_opts_default(&ro);
    ro.adaptive = 1;
    ro.dt = 1e-2;
    ro.dt_max = 0.25;
    ro.t_end = 100;
    ro.energy_rtol = 1e-5;
    ro.vmax_tol = 1e-4;
    ro.frame_interval = 0; /* final frame only */
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i], *v;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "--quiet")) {
            ro.quiet = 1;
        } else if (!strcmp(a, "--fixed-dt")) {
            ro.adaptive = 0;
        } else if (!strcmp(a, "--force")) {
            force = 1;
        } else if (!(v = cli_value(argc, argv, &i))) {
            return EXIT_USAGE;
        } else if (!strcmp(a, "--vr")) {
            if (cli_double(a, v, 0.3, 1.0, &vr) || vr <= 0.3)
                return EXIT_USAGE;
        } else if (!strcmp(a, "--branch")) {
            if (!strcmp(v, "prolate"))
                branch = 0;
            else if (!strcmp(v, "oblate"))
                branch = 1;
            else {
                cli_error("--branch: '%s' is not prolate or oblate", v);
                return EXIT_USAGE;
            }
        } else if (!strcmp(a, "--level")) {
            if (cli_int(a, v, 0, 7, &level))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--out")) {
            out = v;
        } else if (!strcmp(a, "--perturbation")) {
            if (cli_double(a, v, 0, 0.49, &pert))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--ramp")) {
            if (cli_double(a, v, 0, 1e6, &ramp))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--dt")) {
            if (cli_double(a, v, 1e-9, 10, &ro.dt))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--dt-max")) {
            if (cli_double(a, v, 1e-9, 10, &ro.dt_max))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--t-end")) {
            if (cli_double(a, v, 1e-9, 1e9, &ro.t_end))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--frames")) {
            if (cli_double(a, v, 1e-6, 1e6, &ro.frame_interval))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--tol")) {
            if (cli_double(a, v, 1e-15, 1, &ro.energy_rtol))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--vtol")) {
            if (cli_double(a, v, 1e-15, 1e3, &ro.vmax_tol))
                return EXIT_USAGE;
        } else {
            cli_error("shape: unknown option %s (see morphosurf shape --help)", a);
            return EXIT_USAGE;
        }
    }
    if (vr < 0) {
        cli_error("shape: --vr is required (see morphosurf shape --help)");
        return EXIT_USAGE;
    }
    if (vr < 1 && pert == 0) {
        cli_error("shape: an exact sphere cannot lower its volume at fixed area; "
                  "use --perturbation > 0");
        return EXIT_USAGE;
    }
    if (ro.dt > ro.dt_max)
        ro.dt_max = ro.dt;
    char dflt[256];
    if (!out) {
        snprintf(dflt, sizeof dflt, "shape-%s-%.4g", branch ? "oblate" : "prolate", vr);
        out = dflt;
    }
    ro.outdir = out;
    if (cli_check_outdir(out, force) != 0)
        return EXIT_USAGE;
    ms_err err = {0};
    ms_helfrich h;
    int rc = cli_shape_flow(&h, level, branch, pert, vr, ramp, &err);
    if (rc < 0) {
        cli_error("%s", err.msg);
        return cli_exit_code(rc);
    }
    ms_relax_result r;
    rc = ms_relax(&h, &ro, &r, &err);
    if ((rc = cli_report_relax(rc, &err, &r, out)) != 0) {
        ms_helfrich_free(&h);
        return rc;
    }
    char cmd[128];
    snprintf(cmd, sizeof cmd, "shape --vr %.6g --branch %s --level %d", vr,
             branch ? "oblate" : "prolate", level);
    rc = cli_write_summary(out, cmd, &h, &r, NULL, &err);
    ms_helfrich_free(&h);
    if (rc < 0) {
        cli_error("%s", err.msg);
        return cli_exit_code(rc);
    }
    return r.converged ? 0 : EXIT_NOT_CONVERGED;
}
