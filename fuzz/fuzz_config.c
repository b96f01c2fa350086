/*
 * Fuzz harness: the INI configuration loader and the --set parser, as the
 * program uses them (app/cmd_run.c): defaults, ms_config_load() of the
 * file, ms_config_set() of assignments, ms_config_validate().
 *
 * Input: the bytes of an INI file.  Besides being loaded as a file, each
 * of its first FUZZ_SET_LINES lines is also applied as one --set argument
 * ("section.key=value"), so the same corpus and dictionary drive both
 * parsers.  Checked on every input:
 *  - failure (load or set): a negative status, err.code equal to it, a
 *    non-empty message, and the configuration byte-for-byte unchanged
 *    ("loading is atomic", config.h);
 *  - a successful load: ms_config_validate() runs (any result), and the
 *    configuration written by ms_config_write_ini() loads back, onto the
 *    defaults, to the same value of every key (compared through
 *    ms_config_format_value, the writer's shortest exact form) -- the
 *    round trip config.h promises.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "config.h"
#include "fuzz.h"

#define FUZZ_SET_LINES 8
#define FUZZ_SET_LEN 1024

static void check_same(const ms_config *a, const ms_config *b, const char *what)
{
    size_t n = 0;
    const ms_config_entry *e = ms_config_entries(&n);
    for (size_t i = 0; i < n; ++i) {
        char va[2 * MS_CONFIG_STRLEN], vb[2 * MS_CONFIG_STRLEN];
        ms_config_format_value(a, &e[i], va, sizeof va);
        ms_config_format_value(b, &e[i], vb, sizeof vb);
        if (strcmp(va, vb) != 0)
            fuzz_fail("%s: [%s] %s was '%s', read back as '%s'", what, e[i].section,
                      e[i].key, va, vb);
    }
}

static void roundtrip(const ms_config *c)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *fp = open_memstream(&buf, &len);
    if (!fp)
        fuzz_fail("open_memstream failed");
    int rc = ms_config_write_ini(fp, c);
    if (fclose(fp) != 0)
        fuzz_fail("open_memstream: fclose failed");
    if (rc < 0)
        fuzz_fail("ms_config_write_ini of a loaded configuration failed (%d)", rc);
    const char *path = fuzz_scratch(1, buf, len);
    free(buf);
    ms_config back;
    ms_config_defaults(&back);
    ms_err err = {0};
    rc = ms_config_load(&back, path, &err);
    if (rc < 0)
        fuzz_fail("the written INI does not load back: %s", err.msg);
    check_same(c, &back, "INI round trip");
}

/* Apply line k of the input as a --set argument on a copy of *c. */
static void try_set(const ms_config *c, const char *line)
{
    ms_config s, before;
    memcpy(&s, c, sizeof s);
    memcpy(&before, c, sizeof before);
    ms_err err = {0};
    int rc = ms_config_set(&s, line, &err);
    if (rc < 0) {
        fuzz_check_error("ms_config_set", rc, &err);
        if (memcmp(&s, &before, sizeof s) != 0)
            fuzz_fail("ms_config_set failed (%s) but changed the configuration", err.msg);
        return;
    }
    rc = ms_config_validate(&s, &err);
    if (rc < 0)
        fuzz_check_error("ms_config_validate", rc, &err);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_scratch(0, data, size);
    ms_config c, before;
    ms_config_defaults(&c);
    memcpy(&before, &c, sizeof c);
    ms_err err = {0};
    int rc = ms_config_load(&c, path, &err);
    if (rc < 0) {
        fuzz_check_error("ms_config_load", rc, &err);
        if (memcmp(&c, &before, sizeof c) != 0)
            fuzz_fail("ms_config_load failed (%s) but changed the configuration", err.msg);
    } else {
        rc = ms_config_validate(&c, &err);
        if (rc < 0)
            fuzz_check_error("ms_config_validate", rc, &err);
        roundtrip(&c);
    }

    /* the lines as --set arguments (a NUL ends an argument, as in argv) */
    size_t pos = 0;
    for (int k = 0; k < FUZZ_SET_LINES && pos < size; ++k) {
        char line[FUZZ_SET_LEN];
        size_t n = 0;
        while (pos < size && data[pos] != '\n') {
            if (n + 1 < sizeof line)
                line[n++] = (char)data[pos];
            ++pos;
        }
        ++pos; /* the newline */
        line[n] = '\0';
        try_set(&c, line);
    }
    return 0;
}
