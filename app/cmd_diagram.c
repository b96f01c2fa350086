/*
 * morphosurf diagram: the bending energy F/(8 pi) of relaxed shapes against
 * the reduced volume, on the prolate and the oblate branch, by
 * continuation: each V_r starts from the relaxed shape of the previous one
 * (paper Fig. "Seifert").  Writes diagram.csv, diagram.gp and diagram.png
 * (gnuplot) and the relaxed shapes as .vtp.
 *
 * The prolate branch is followed downward from --from, the oblate branch
 * upward from --to (starting from a strongly flattened sphere): the 3D
 * oblate is unstable to non-axisymmetric modes at larger V_r, and going up
 * shows where it falls onto the prolate branch.  Each relaxed shape is
 * classified by its gyration tensor (ms_shape_classify): the column
 * `shape` says what it became, `branch` where it was started.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "status.h"

int cli_shape_flow(ms_helfrich *h, int level, int branch, double pert, double vr, double ramp,
                   ms_err *err);

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: morphosurf diagram [options]\n"
            "Relaxed Helfrich energies F/(8 pi) (kappa = 1) of the prolate and oblate branch\n"
            "by continuation in the reduced volume.\n"
            "  --from V      first reduced volume (default 1.0; V >= 0.999 is the sphere)\n"
            "  --to V        last reduced volume (default 0.6)\n"
            "  --step S      decrement (default 0.025)\n"
            "  --level L     icosphere level (default 4)\n"
            "  --branch B    prolate, oblate or both (default both)\n"
            "  --t-max T     time budget per point (default 60)\n"
            "  --tol R       equilibrium |dF/dt|/F < R (default 1e-5)\n"
            "  --out DIR     output directory (default diagram)\n"
            "  --force       overwrite a directory that holds the results of a run\n"
            "  --quiet       no progress lines\n");
}

int cmd_diagram(int argc, char **argv)
{
    double from = 1.0, to = 0.6, step = 0.025, tmax = 60, tol = 1e-5;
    int level = 4, which = 2;
    const char *out = "diagram";
    int quiet = 0, force = 0;
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i], *v;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        } else if (!strcmp(a, "--quiet")) {
            quiet = 1;
        } else if (!strcmp(a, "--force")) {
            force = 1;
        } else if (!(v = cli_value(argc, argv, &i))) {
            return EXIT_USAGE;
        } else if (!strcmp(a, "--from")) {
            if (cli_double(a, v, 0.5, 1.0, &from))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--to")) {
            if (cli_double(a, v, 0.5, 1.0, &to))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--step")) {
            if (cli_double(a, v, 1e-4, 0.5, &step))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--level")) {
            if (cli_int(a, v, 0, 7, &level))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--t-max")) {
            if (cli_double(a, v, 1e-3, 1e6, &tmax))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--tol")) {
            if (cli_double(a, v, 1e-12, 1, &tol))
                return EXIT_USAGE;
        } else if (!strcmp(a, "--branch")) {
            if (!strcmp(v, "prolate"))
                which = 0;
            else if (!strcmp(v, "oblate"))
                which = 1;
            else if (!strcmp(v, "both"))
                which = 2;
            else {
                cli_error("--branch: '%s' is not prolate, oblate or both", v);
                return EXIT_USAGE;
            }
        } else if (!strcmp(a, "--out")) {
            out = v;
        } else {
            cli_error("diagram: unknown option %s (see morphosurf diagram --help)", a);
            return EXIT_USAGE;
        }
    }
    if (to > from) {
        cli_error("diagram: --to %g is above --from %g", to, from);
        return EXIT_USAGE;
    }
    if (cli_check_outdir(out, force) != 0)
        return EXIT_USAGE;
    ms_err err = {0};
    int rc = ms_mkdir_p(out, &err);
    if (rc < 0) {
        cli_error("%s", err.msg);
        return cli_exit_code(rc);
    }
    char path[4200];
    snprintf(path, sizeof path, "%s/diagram.csv", out);
    FILE *csv = fopen(path, "w");
    if (!csv) {
        cli_error("cannot create %s", path);
        return EXIT_IO;
    }
    fprintf(csv, "v,branch,energy_over_8pi,reduced_volume,shape,axisymmetry_defect,"
                 "axis_ratio,converged,steps,wall_seconds\n");
    snprintf(path, sizeof path, "%s/notes.txt", out);
    FILE *notes = fopen(path, "w");
    int status = 0;
    const int nsteps = (int)floor((from - to) / step + 1e-9);
    for (int b = 0; b < 2; ++b) {
        if (which != 2 && which != b)
            continue;
        const char *bname = b ? "oblate" : "prolate";
        /* prolate: downward from `from`, starting from a slightly stretched
         * sphere; oblate: upward from `to`, starting from a strongly
         * flattened sphere (the 3D oblate is unstable near V_r = 1, so a
         * continuation from the sphere would fall onto the prolate branch;
         * going up shows where it does) */
        double vfirst = b ? to : (from >= 0.999 ? from - step : from);
        ms_helfrich h;
        rc = cli_shape_flow(&h, level, b, b ? 0.35 : 0.05, vfirst, b ? 2.0 : 1.0, &err);
        if (rc < 0) {
            cli_error("%s", err.msg);
            fclose(csv);
            return cli_exit_code(rc);
        }
        if (!b && from >= 0.999) { /* the sphere: energy of the unperturbed icosphere */
            ms_mesh s;
            ms_geom g;
            if (ms_mesh_icosphere(&s, level, 1.0, &err) == MS_OK &&
                ms_geom_init(&g, &s, &err) == MS_OK) {
                fprintf(csv, "1,sphere,%.10f,%.10f,sphere,0,1,1,0,0\n",
                        ms_geom_bending_energy(&g, NULL) / (8 * M_PI),
                        ms_reduced_volume(g.area, g.volume));
                ms_geom_free(&g);
            }
            ms_mesh_free(&s);
        }
        for (int k = 0; k <= nsteps; ++k) {
            double v = b ? to + k * step : from - k * step;
            if (v >= 0.999)
                continue;
            ms_relax_opts ro;
            ms_relax_opts_default(&ro);
            ro.adaptive = 1;
            ro.dt = 1e-3;
            ro.dt_max = 0.25;
            ro.energy_rtol = tol;
            ro.vmax_tol = 1e-4;
            ro.frame_interval = -1;
            ro.quiet = 1;
            ms_relax_result r;
            rc = ms_relax_to(&h, v, k == 0 ? (b ? 2.0 : 1.0) : 0.25, tmax, &ro, &r, &err);
            if (rc < 0) {
                /* a branch ends where the flow cannot follow it (the oblate
                 * shape turning unstable, a neck too thin for the mesh):
                 * report it and go on with the other branch */
                fprintf(stderr, "  %-7s branch ends at V_r = %.4g: %s\n", bname, v, err.msg);
                if (notes)
                    fprintf(notes, "%s branch ends at V_r = %.4g: %s\n", bname, v, err.msg);
                break;
            }
            ms_shape_info si;
            ms_shape_classify(&h, &si);
            const char *shape = si.label;
            double defect = si.axisymmetry_defect, ratio = si.axis_ratio;
            fprintf(csv, "%.6g,%s,%.10f,%.10f,%s,%.4g,%.4g,%d,%ld,%.3f\n", v, bname,
                    r.energy_over_8pi, r.reduced_volume, shape, defect, ratio, r.converged,
                    r.steps, r.wall_seconds);
            fflush(csv);
            if (!quiet)
                fprintf(stderr, "  %-7s V_r = %.4f  F/8pi = %.6f  shape %s (defect %.2g)  %s  %.1f s\n",
                        bname, r.reduced_volume, r.energy_over_8pi, shape, defect,
                        r.converged ? "relaxed" : "t-max reached", r.wall_seconds);
            snprintf(path, sizeof path, "%s/shape_%s_%.4f.vtp", out, bname, v);
            if ((rc = ms_surface_write_vtp(&h, path, &err)) < 0) {
                cli_error("%s", err.msg);
                status = EXIT_IO;
                break;
            }
        }
        ms_helfrich_free(&h);
    }
    if (notes)
        fclose(notes);
    if (fclose(csv) != 0) {
        cli_error("cannot write %s/diagram.csv", out);
        return EXIT_IO;
    }
    snprintf(path, sizeof path, "%s/diagram.gp", out);
    FILE *gp = fopen(path, "w");
    if (gp) {
        fprintf(gp, "# gnuplot script written by morphosurf diagram; run: gnuplot diagram.gp\n"
                    "set terminal pngcairo size 900,650 font ',12'\n"
                    "set output 'diagram.png'\n"
                    "set datafile separator ','\n"
                    "set xlabel 'reduced volume V_r'\n"
                    "set ylabel 'F / (8 {/Symbol p})'\n"
                    "set key top right\n"
                    "set grid\n"
                    "set title 'Helfrich energy of relaxed shapes (kappa = 1)'\n"
                    "plot 'diagram.csv' using ($4):(strcol(5) eq 'prolate' ? $3 : 1/0) "
                    "with points pt 7 ps 1.2 title 'prolate shapes', \\\n"
                    "     'diagram.csv' using ($4):(strcol(5) eq 'oblate' ? $3 : 1/0) "
                    "with points pt 5 ps 1.2 title 'oblate shapes', \\\n"
                    "     'diagram.csv' using ($4):(strcol(5) eq 'sphere' ? $3 : 1/0) "
                    "with points pt 9 ps 1.5 title 'sphere'\n");
        fclose(gp);
        char cmd[4400];
        snprintf(cmd, sizeof cmd, "cd '%s' && gnuplot diagram.gp 2>/dev/null", out);
        if (system(cmd) != 0)
            fprintf(stderr, "morphosurf: gnuplot not available: diagram.png not drawn "
                            "(install gnuplot-nox, then run gnuplot diagram.gp in %s)\n",
                    out);
    }
    printf("diagram: %s/diagram.csv, %s/diagram.png, shapes %s/shape_*.vtp\n", out, out, out);
    return status;
}
