/*
 * Fuzz harness: the argument parsers of `morphosurf run` and `morphosurf
 * shape` (app/cmd_run.c, app/cmd_shape.c and app/cli.c, compiled
 * unchanged into this harness), stopped before any simulation.
 *
 * Input: an argument vector, arguments separated by NUL bytes (at most
 * FUZZ_MAXARGS).  The first argument names the command as main() passes
 * it ("run" or "shape"); anything else picks one by its first byte.
 *
 * How the run is stopped: the harness is linked with
 *   -Wl,--wrap=ms_start_shape,--wrap=ms_model_init,--wrap=ms_mesh_read,
 *   --wrap=ms_config_load
 * so the app's calls to those functions land in the __wrap_ functions
 * below.  The first three are the first heavy step after parsing and
 * validation; they check what the parsers hand over (the contract) and
 * return MS_ERR_ARG, which the command reports as a usage error (exit 2)
 * before it creates any directory or file.  __wrap_ms_config_load keeps
 * the fuzzer away from the file system: the configuration names
 * "cfg.ini", "cells.ini" and "bad.ini" load fixed texts (a valid surface
 * run, a valid cell run, a file with an error) through the real loader;
 * any other name fails as a missing file would.
 *
 * Checked: the command returns 0 (--help), 2 (usage error, including
 * the stop) or 3 (`run --restart DIR` reads DIR/checkpoint.h5 through the
 * real file system and reports a missing one as a file system error),
 * never crashes; a shape start gets level 0..7, branch 0/1,
 * perturbation in [0, 0.5) and a finite radius > 0; a cell run gets a
 * configuration that passes ms_config_validate().
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "config.h"
#include "fuzz.h"
#include "meshio.h"
#include "model.h"
#include "status.h"

#define FUZZ_MAXARGS 64
#define FUZZ_MAXBYTES 8192

int __wrap_ms_start_shape(ms_mesh *m, int level, double radius, int branch,
                          double perturbation, ms_err *err);
int __wrap_ms_model_init(ms_model *m, const ms_config *c, ms_err *err);
int __wrap_ms_mesh_read(const char *path, ms_mesh *m, ms_err *err);
int __wrap_ms_config_load(ms_config *c, const char *path, ms_err *err);
int __real_ms_config_load(ms_config *c, const char *path, ms_err *err);

static const char stop_msg[] = "fuzz: stopped before the simulation";

int __wrap_ms_start_shape(ms_mesh *m, int level, double radius, int branch,
                          double perturbation, ms_err *err)
{
    if (level < 0 || level > 7 || (branch != 0 && branch != 1) || !(perturbation >= 0) ||
        !(perturbation < 0.5) || !isfinite(radius) || !(radius > 0))
        fuzz_fail("ms_start_shape(level %d, radius %g, branch %d, perturbation %g) "
                  "after parsing", level, radius, branch, perturbation);
    memset(m, 0, sizeof *m);
    return ms_err_set(err, MS_ERR_ARG, "%s", stop_msg);
}

int __wrap_ms_model_init(ms_model *m, const ms_config *c, ms_err *err)
{
    ms_err verr = {0};
    if (ms_config_validate(c, &verr) < 0)
        fuzz_fail("ms_model_init got an invalid configuration: %s", verr.msg);
    memset(m, 0, sizeof *m);
    return ms_err_set(err, MS_ERR_ARG, "%s", stop_msg);
}

int __wrap_ms_mesh_read(const char *path, ms_mesh *m, ms_err *err)
{
    if (!path || !path[0])
        fuzz_fail("ms_mesh_read with an empty path");
    memset(m, 0, sizeof *m);
    return ms_err_set(err, MS_ERR_ARG, "%s", stop_msg);
}

static const char cfg_surface[] = "[surface]\nlevel = 2\nbranch = prolate\n"
                                  "perturbation = 0.05\nreduced_volume = 0.8\n"
                                  "[time]\ndt = 1e-2\nt_end = 1\n[output]\ndir = fuzz-out\n";
static const char cfg_cells[] = "[surface]\nlevel = 3\nevolve = false\n"
                                "[cells]\nn = 12\npacking = 0.9\n[output]\ndir = fuzz-out\n";
static const char cfg_bad[] = "[surface]\nlevel = 2\nreduced_volume = 1.7\n";

int __wrap_ms_config_load(ms_config *c, const char *path, ms_err *err)
{
    const char *text = NULL;
    if (strcmp(path, "cfg.ini") == 0)
        text = cfg_surface;
    else if (strcmp(path, "cells.ini") == 0)
        text = cfg_cells;
    else if (strcmp(path, "bad.ini") == 0)
        text = cfg_bad;
    if (!text)
        return ms_err_set(err, MS_ERR_IO, "%s: cannot open: No such file or directory", path);
    return __real_ms_config_load(c, fuzz_scratch(0, text, strlen(text)), err);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static char buf[FUZZ_MAXBYTES + 1];
    char *argv[FUZZ_MAXARGS + 1];
    if (size > FUZZ_MAXBYTES)
        size = FUZZ_MAXBYTES;
    memcpy(buf, data, size);
    buf[size] = '\0';
    int argc = 0;
    size_t pos = 0;
    while (argc < FUZZ_MAXARGS && pos <= size) {
        argv[argc++] = buf + pos;
        pos += strlen(buf + pos) + 1;
    }
    argv[argc] = NULL;

    int rc;
    if (strcmp(argv[0], "shape") == 0)
        rc = cmd_shape(argc, argv);
    else if (strcmp(argv[0], "run") == 0)
        rc = cmd_run(argc, argv);
    else if ((unsigned char)argv[0][0] & 1u)
        rc = cmd_shape(argc, argv);
    else
        rc = cmd_run(argc, argv);
    if (rc != 0 && rc != EXIT_USAGE && rc != EXIT_IO)
        fuzz_fail("%s returned exit code %d (expected 0, %d or %d)", argv[0], rc, EXIT_USAGE,
                  EXIT_IO);
    return 0;
}
