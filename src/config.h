/*
 * Run configuration: INI file + command-line overrides.
 *
 * Design
 * ------
 * Everything about a parameter -- section, key, C type, where it lives in
 * struct ms_config, default, allowed range, unit, one-line description,
 * enum names -- is written once, in the static table in config.c.  The
 * defaults, the INI parser, the --set parser, the range checks in
 * ms_config_validate(), the INI/JSON writers and the Markdown reference
 * (docs/config.md) are all loops over that table, so they cannot drift
 * apart; tests/test_config.c regenerates docs/config.md and fails when the
 * committed file differs.  Adding a parameter is one row in the table plus
 * one field in the struct below; adding a section is one row in the section
 * table, one sub-struct here and its rows.  ms_config_check_table() checks
 * the table itself (defaults parse and lie in range, no duplicate keys, every
 * section documented, fields inside the struct) and is run by the tests.
 *
 * Syntax and rules (also printed at the top of docs/config.md)
 * ------------------------------------------------------------
 *  - INI as read by inih: `[section]`, `key = value` (or `key: value`),
 *    comment lines starting with ';' or '#', inline comments after " ;".
 *    Whitespace around keys and values is ignored.
 *  - Section and key names are case-sensitive; bool and enum values are not.
 *  - bool: true/false/yes/no/1/0.  int: decimal, no fraction, must fit an
 *    int.  double: C syntax ("1e-3", "0.5"), finite.  string: at most the
 *    length that still fits one INI line (see the reference), no control
 *    characters, no " ;" (it would start a comment).  enum: one of the names.
 *    list (of doubles): comma-separated doubles ("0.5, 1, 2.5"), each as a
 *    double above and within the entry's range; with MS_CFG_INCREASING
 *    strictly increasing; at most MS_CONFIG_LIST_MAX values, and the list as
 *    written must fit one INI line; empty only with MS_CFG_EMPTY_OK.
 *  - Every value is checked when it is read: no trailing junk ("0.8x"), no
 *    empty values (except strings documented as "empty allowed"), no
 *    NaN/Inf, no out-of-range values.
 *  - A key given twice in one file is an error (so is an indented line after
 *    a key, which inih treats as a continuation of the previous value):
 *    silently using one of two values is a classic source of wrong runs.
 *    Overriding is explicit instead: ms_config_load() applies a file on top
 *    of the current values (so several files can be layered) and
 *    ms_config_set() applies one "section.key=value" on top of that.
 *  - Loading is atomic: when a file has an error, *c is left unchanged.
 *  - Numbers are read and written in the C locale (strtod/printf); a program
 *    using this module must not change LC_NUMERIC.
 *
 * Errors: one-line messages naming the place, the key and the reason,
 *     run.ini:12: [surface] reduced_volume = 1.7: must be in (0, 1]
 *     run.ini:5: unknown key [surface] reduce_volume (did you mean reduced_volume?)
 *     --set: unknown section [surfce] (did you mean [surface]?)
 * Codes: MS_ERR_IO (cannot open/read the file), MS_ERR_PARSE (not a valid
 * value of the type, unknown section/key, duplicate key, INI syntax),
 * MS_ERR_ARG (well-formed but not allowed: out of range, NaN/Inf, integer
 * overflow, a string too long or not representable in INI, cross-field
 * conflicts; ms_config_validate() reports everything as MS_ERR_ARG),
 * MS_ERR_NOMEM.
 *
 * Typical use (the app):
 *     ms_config c; ms_config_defaults(&c);
 *     if (path) rc = ms_config_load(&c, path, &err);
 *     for each --set: rc = ms_config_set(&c, arg, &err);
 *     rc = ms_config_validate(&c, &err);      cross-field checks, after all
 */
#ifndef MS_CONFIG_H
#define MS_CONFIG_H

#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>

#include "morphosurf.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Storage size of string parameters (bytes, including the terminating NUL).
 * The accepted length is smaller: a value must fit one INI line (see
 * ms_config_string_max()). */
#define MS_CONFIG_STRLEN 256

/* Most values of a list parameter (MS_CFG_DOUBLE_LIST). */
#define MS_CONFIG_LIST_MAX 32

/* A list of doubles, e.g. [output] frame_times: v[0 .. n-1] hold the
 * values, the unused slots are 0 (so that two lists compare equal with
 * memcmp).  size_t before the doubles: the struct has no padding. */
typedef struct ms_config_list {
    size_t n;
    double v[MS_CONFIG_LIST_MAX];
} ms_config_list;

/* Direction of the initial perturbation of the sphere ([surface] branch). */
typedef enum ms_branch {
    MS_BRANCH_PROLATE = 0, /* stretched along z: towards prolate/dumbbell shapes */
    MS_BRANCH_OBLATE = 1   /* squashed along z: towards oblate/discocyte shapes */
} ms_branch;

/* Bending rigidity ([surface] kappa_mode). */
typedef enum ms_kappa_mode { MS_KAPPA_CONSTANT = 0, MS_KAPPA_NEIGHBOURS = 1 } ms_kappa_mode;

/* [surface]: the closed membrane surface. */
typedef struct ms_config_surface {
    char mesh[MS_CONFIG_STRLEN]; /* OFF/PLY start mesh; "" = generate an icosphere */
    int level;                   /* icosphere subdivision level, 0..7 */
    double radius;               /* icosphere radius (length unit), > 0 */
    int branch;                  /* ms_branch: direction of the start perturbation */
    double perturbation;         /* relative stretch of the start shape, [0, 0.5) */
    double reduced_volume;       /* target reduced volume V_r, (0, 1] */
    double ramp_time;            /* time to ramp the volume target linearly, >= 0 */
    double hold_time;            /* surface held fixed this long at the start (cells relax) */
    double kappa;                /* bending rigidity (energy unit), > 0 */
    int kappa_mode;              /* ms_kappa_mode */
    double k_fac, k_lower;       /* neighbour-dependent rigidity */
    double kappa_smoothing;      /* pseudo time of the smoothing step, 0 = auto */
    bool evolve;                 /* whether the surface moves */
} ms_config_surface;

/* [time]: time stepping and stopping. */
typedef struct ms_config_time {
    double dt;                /* time step, (0, 1], <= t_end */
    double t_end;             /* final time, > 0 */
    int max_steps;            /* hard cap on the number of steps, >= 1 */
    bool stop_at_equilibrium; /* stop early once relaxed (energy_rtol, vmax_tol) */
    double energy_rtol;       /* relative energy change per unit time counted as relaxed, > 0 */
    double vmax_tol;          /* max |v_n| counted as relaxed, > 0 */
    bool adaptive;            /* adaptive step control */
    double dt_max;            /* largest step when adaptive, (0, 1] */
} ms_config_time;

/* [output]: what is written where. */
typedef struct ms_config_output {
    char dir[MS_CONFIG_STRLEN]; /* output directory */
    double frame_interval;      /* time between .vtp frames, >= 0; 0 = final state only */
    double series_interval;     /* time between series.csv rows, >= 0; 0 = every step */
    double checkpoint_interval; /* time between checkpoints (runs with cells), >= 0; 0 = at the end only */
    ms_config_list frame_times; /* extra frames at these times (runs with cells), increasing, >= 0 */
} ms_config_output;

/* Seed points of the cells ([cells] placement). */
typedef enum ms_placement { MS_PLACEMENT_THOMSON = 0, MS_PLACEMENT_RANDOM = 1 } ms_placement;

/* [cells]: the multiphase-field cells. */
typedef struct ms_config_cells {
    int n;             /* number of cells, 0 = none */
    int placement;     /* ms_placement */
    int thomson_restarts; /* random starts for thomson placement, 0 = automatic */
    double packing;    /* total cell area / surface area */
    double v0;         /* self-propulsion speed */
    double eps;        /* interface width */
    double Ca, In;     /* capillary and interaction numbers */
    double a_rep, a_att;
    double D_r;        /* rotational diffusion */
    double delta;      /* de Gennes regularisation */
    int degennes_form; /* cells.h mu_form: 0 equilibrium, 1 full, 2 multiplied */
    int propulsion;    /* cells.h propulsion: 0 conservative, 1 advective (paper) */
    int interaction_sums; /* cells.h interaction_sums: 0 tn, 1 mean */
    double resolution; /* fine-mesh points across the interface */
    int margin;        /* support margin (hops) */
    double solver_rtol; /* relative residual of the cells' GMRES solves */
    int solver;        /* cells.h solver: 0 multigrid, 1 lu */
    int coarse_reuse;  /* steps a cell's coarse multigrid levels are kept */
    double migrate_gap; /* distributed runs: load gap of the ranks above which cells move */
    int share_work;    /* distributed runs: ranks take each other's cells within a step */
    int seed;          /* run seed */
} ms_config_cells;

/* The whole run configuration: one sub-struct per INI section. */
typedef struct ms_config {
    ms_config_surface surface;
    ms_config_time time;
    ms_config_output output;
    ms_config_cells cells;
} ms_config;

/* ---- main API ------------------------------------------------------------ */

/* Set every parameter to its documented default. */
void ms_config_defaults(ms_config *c);

/* Read the INI file at path and apply it on top of the current values of *c.
 * Each value is checked (type and range) as it is read; cross-field checks
 * are left to ms_config_validate().  On error *c is unchanged and err says
 * "path:line: ...".  Returns MS_OK or a negative status. */
int ms_config_load(ms_config *c, const char *path, ms_err *err);

/* Apply one "section.key=value" assignment (the argument of --set);
 * whitespace around the parts is ignored.  On error *c is unchanged. */
int ms_config_set(ms_config *c, const char *assignment, ms_err *err);

/* The same with the name and the value apart: key is "section.key", value
 * its text; messages start with `where` (e.g. "ms_sim_set") instead of
 * "--set".  On error *c is unchanged. */
int ms_config_set_value(ms_config *c, const char *key, const char *value, const char *where,
                        ms_err *err);

/* Check every value against its range (also catches values assigned
 * directly in C) and the cross-field rules.  Call after all loads/--set. */
int ms_config_validate(const ms_config *c, ms_err *err);

/* Write the effective configuration as INI: every key of every section,
 * each preceded by a comment line with its meaning, range and default.
 * The output loads back (ms_config_load) to an identical struct.
 * Returns MS_OK, MS_ERR_IO on a write error, or MS_ERR_ARG (after writing
 * everything) if some string value cannot be represented in INI (only
 * possible if it was assigned directly in C; ms_config_validate rejects it). */
int ms_config_write_ini(FILE *fp, const ms_config *c);

/* Write the configuration as a JSON object {"surface": {"mesh": "", ...},
 * ...}, for embedding in summary.json.  indent >= 0: pretty-printed, the
 * caller having already written `indent` columns on the line of the opening
 * brace (members are indented by indent+2 and indent+4, the closing brace by
 * indent); indent < 0: on one line.  No trailing newline.  Enums are written
 * as their names, bools as true/false.  Returns MS_OK or MS_ERR_IO. */
int ms_config_write_json(FILE *fp, const ms_config *c, int indent);

/* Write the Markdown reference (docs/config.md): the syntax rules and, per
 * section, a table key | type | default | range | unit | meaning. */
void ms_config_write_markdown(FILE *fp);

/* ---- the parameter table (read-only introspection) ------------------------ */

typedef enum ms_config_type {
    MS_CFG_INT,
    MS_CFG_DOUBLE,
    MS_CFG_BOOL,
    MS_CFG_STRING,
    MS_CFG_ENUM, /* stored as int: index into choices */
    MS_CFG_DOUBLE_LIST /* stored as ms_config_list; lo/hi bound every value */
} ms_config_type;

typedef enum ms_config_bound_kind {
    MS_CFG_NONE = 0, /* unbounded on this side */
    MS_CFG_CLOSED,   /* value may equal the bound */
    MS_CFG_OPEN      /* value must differ from the bound */
} ms_config_bound_kind;

typedef struct ms_config_bound {
    ms_config_bound_kind kind;
    double value;
} ms_config_bound;

/* Entry flags */
#define MS_CFG_EMPTY_OK 1u    /* string or list: the empty value is allowed */
#define MS_CFG_INCREASING 2u  /* list: the values must be strictly increasing */

typedef struct ms_config_entry {
    const char *section;        /* "surface" */
    const char *key;            /* "reduced_volume" */
    ms_config_type type;
    size_t offset;              /* offsetof(ms_config, surface.reduced_volume) */
    size_t size;                /* sizeof the field */
    const char *def;            /* default, as text in the syntax of the file */
    ms_config_bound lo, hi;     /* for int and double */
    unsigned flags;             /* MS_CFG_EMPTY_OK */
    const char *unit;           /* "" when dimensionless or not a quantity */
    const char *doc;            /* one-line meaning */
    const char *const *choices; /* enum: NULL-terminated names, index = value */
} ms_config_entry;

typedef struct ms_config_section {
    const char *name; /* "surface" */
    const char *doc;  /* one-line description */
} ms_config_section;

/* The table, in documentation order; *n receives the number of rows. */
const ms_config_entry *ms_config_entries(size_t *n);
/* The sections, in documentation order. */
const ms_config_section *ms_config_sections(size_t *n);
/* The row for section.key, or NULL. */
const ms_config_entry *ms_config_find(const char *section, const char *key);
/* Longest accepted value of a string entry, or longest text of a list entry
 * as written (characters, without the NUL). */
size_t ms_config_string_max(const ms_config_entry *e);
/* Format the current value of entry e in c as it is written to an INI file
 * (doubles in the shortest form that reads back exactly).  Returns the
 * length as snprintf does. */
int ms_config_format_value(const ms_config *c, const ms_config_entry *e, char *buf,
                           size_t n);
/* Consistency check of the table itself (for the tests): every default
 * parses and lies in range, keys are unique, every section is documented,
 * fields lie inside ms_config with the right size for their type. */
int ms_config_check_table(ms_err *err);

#ifdef __cplusplus
}
#endif
#endif /* MS_CONFIG_H */
