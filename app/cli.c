/* Argument parsing, exit codes and summary.json for the CLI (see cli.h). */
#include "cli.h"
#include "par.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "config.h"
#include "summary.h"

int cli_exit_code(int status)
{
    switch (status) {
    case MS_OK: return 0;
    case MS_WARN_NOT_CONVERGED: return EXIT_NOT_CONVERGED;
    case MS_ERR_IO: return EXIT_IO;
    case MS_ERR_PARSE:
    case MS_ERR_MESH:
    case MS_ERR_ARG: return EXIT_USAGE;
    default: return EXIT_NUMERIC;
    }
}

void cli_error(const char *fmt, ...)
{
    if (!ms_par_root()) /* distributed runs: rank 0 reports (the ranks agree on errors) */
        return;
    va_list ap;
    fputs("morphosurf: ", stderr);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
}

int cli_double(const char *opt, const char *s, double lo, double hi, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (end == s || *end != '\0' || errno == ERANGE || !isfinite(v)) {
        cli_error("%s: '%s' is not a number", opt, s);
        return 1;
    }
    if (v < lo || v > hi) {
        cli_error("%s: %s is out of range [%g, %g]", opt, s, lo, hi);
        return 1;
    }
    *out = v;
    return 0;
}

int cli_int(const char *opt, const char *s, int lo, int hi, int *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (end == s || *end != '\0' || errno == ERANGE) {
        cli_error("%s: '%s' is not an integer", opt, s);
        return 1;
    }
    if (v < lo || v > hi) {
        cli_error("%s: %s is out of range [%d, %d]", opt, s, lo, hi);
        return 1;
    }
    *out = (int)v;
    return 0;
}

int cli_check_outdir(const char *dir, int force)
{
    static const char *const results[] = {"summary.json", "checkpoint.h5", "diagram.csv"};
    if (force)
        return 0;
    for (size_t k = 0; k < sizeof results / sizeof results[0]; ++k) {
        char p[4200];
        struct stat st;
        snprintf(p, sizeof p, "%s/%s", dir, results[k]);
        if (stat(p, &st) == 0) {
            cli_error("%s already holds the results of a run (%s): give another --out, "
                      "--force to overwrite, or (run) --restart %s to continue it",
                      dir, results[k], dir);
            return EXIT_USAGE;
        }
    }
    return 0;
}

const char *cli_value(int argc, char **argv, int *i)
{
    if (*i + 1 >= argc) {
        cli_error("option %s needs a value", argv[*i]);
        return NULL;
    }
    return argv[++*i];
}

int cli_report_relax(int rc, const ms_err *err, const ms_relax_result *r, const char *dir)
{
    if (rc < 0) {
        cli_error("%s", err->msg);
        if (rc != MS_ERR_IO)
            cli_error("the last good surface is in %s/last_good.vtp", dir);
        return cli_exit_code(rc);
    }
    printf("F/8pi = %.8f  V_r = %.8f  area = %.10f  volume = %.10f  steps = %ld  "
           "seconds = %.2f  %s\n",
           r->energy_over_8pi, r->reduced_volume, r->area, r->volume, r->steps, r->wall_seconds,
           r->converged ? "(equilibrium)" : "(not at equilibrium by t_end)");
    return 0;
}

static int write_config(FILE *fp, const void *c, int indent)
{
    return ms_config_write_json(fp, c, indent);
}

int cli_write_summary(const char *dir, const char *command, const ms_helfrich *h,
                      const ms_relax_result *r, const void *config, ms_err *err)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/summary.json", dir);
    ms_json j;
    if (ms_json_open(&j, path, err) < 0)
        return err->code;
    ms_json_str(&j, "program", "morphosurf");
    ms_json_str(&j, "version", ms_version());
    ms_json_str(&j, "command", command);
    ms_json_num(&j, "energy_over_8pi", r->energy_over_8pi);
    ms_json_num(&j, "reduced_volume", r->reduced_volume);
    ms_json_num(&j, "area", r->area);
    ms_json_num(&j, "volume", r->volume);
    ms_json_int(&j, "steps", r->steps);
    ms_json_num(&j, "time", r->t);
    ms_json_num(&j, "wall_seconds", r->wall_seconds);
    ms_json_bool(&j, "converged", r->converged);
    ms_json_int(&j, "rejected_steps", r->rejected);
    ms_json_num(&j, "final_dt", r->dt);
    ms_json_num(&j, "lambda_area", h->lambda_A);
    ms_json_num(&j, "lambda_volume", h->lambda_V);
    ms_json_num(&j, "max_normal_velocity", ms_helfrich_vmax(h));
    ms_json_int(&j, "vertices", h->mesh.nv);
    ms_json_int(&j, "faces", h->mesh.nf);
    ms_json_int(&j, "factorisations", h->n_factor);
    ms_json_int(&j, "factorisations_ahead", h->n_prefactor);
    ms_json_begin(&j, "timers_seconds", 0);
    ms_json_num(&j, "assemble", h->timers.assemble);
    ms_json_num(&j, "factor", h->timers.factor);
    ms_json_num(&j, "factor_ahead", h->timers.prefactor);
    ms_json_num(&j, "solve", h->timers.solve);
    ms_json_num(&j, "constraints", h->timers.constraints);
    ms_json_num(&j, "geometry", h->timers.geometry);
    ms_json_end(&j, 0);
    if (config)
        ms_json_raw(&j, "config", write_config, config);
    return ms_json_close(&j, err);
}
