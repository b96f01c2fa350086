/*
 * Shared pieces of the command-line program: strict argument parsing and
 * exit codes.
 *
 * Exit codes (documented in the README and --help):
 *   0  success (for relaxations: finished, equilibrium reached or t_end)
 *   1  the run failed numerically (NaN, inverted triangle, lost constraint,
 *      solver failure); the last good state is in the output directory
 *   2  bad command line, configuration or input file
 *   3  file system error (cannot create or write outputs)
 *   4  finished without reaching equilibrium where it was required
 *   5  interrupted by SIGINT/SIGTERM (`run`: the step was
 *      finished, a checkpoint and the end outputs written; continue with
 *      morphosurf run --restart DIR)
 */
#ifndef MS_CLI_H
#define MS_CLI_H

#include "morphosurf.h"
#include "simulation.h"

enum {
    EXIT_NUMERIC = 1,
    EXIT_USAGE = 2,
    EXIT_IO = 3,
    EXIT_NOT_CONVERGED = 4,
    EXIT_INTERRUPTED = 5
};

/* Map a library status to an exit code. */
int cli_exit_code(int status);
/* Print "morphosurf: <msg>" to stderr. */
void cli_error(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

/* Parse a whole string as a finite double / int in [lo, hi]; print a clear
 * message naming the option and return nonzero on failure. */
int cli_double(const char *opt, const char *s, double lo, double hi, double *out);
int cli_int(const char *opt, const char *s, int lo, int hi, int *out);
/* Refuse an output directory that already holds results (summary.json,
 * checkpoint.h5 or diagram.csv) unless force: returns 0, or EXIT_USAGE
 * after a one-line message. */
int cli_check_outdir(const char *dir, int force);
/* Fetch the value following option argv[*i]; error if missing. */
const char *cli_value(int argc, char **argv, int *i);

/* After a relaxation: on failure print the diagnosis (and where the last good
 * surface is) and return the exit code; on success print the result line
 * and return 0. */
int cli_report_relax(int rc, const ms_err *err, const ms_relax_result *r, const char *dir);

/* Write summary.json of a relaxation into dir. */
int cli_write_summary(const char *dir, const char *command, const ms_helfrich *h,
                      const ms_relax_result *r, const void *config, ms_err *err);

int cmd_shape(int argc, char **argv);
int cmd_diagram(int argc, char **argv);
int cmd_run(int argc, char **argv);
int cmd_config(int argc, char **argv);
int cmd_analyze(int argc, char **argv);
int cmd_render(int argc, char **argv);

#endif
