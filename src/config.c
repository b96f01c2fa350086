/*
 * Run configuration (see config.h for the rules and the API).
 *
 * Design: one static table, `entries`, describes every parameter; all
 * behaviour is a loop over it:
 *   defaults      parse each row's default text with the same parser as files
 *   load / set    find the row, parse + range-check the text, store it
 *   validate      re-check every stored value, then the cross-field rules
 *                 (`cross_rules`, also a table)
 *   write_*       INI / JSON / Markdown from the rows
 * Values are copied in and out of struct ms_config with memcpy at the row's
 * offset, so the struct stays plain C and the table stays plain data.
 *
 * INI reading uses inih.  inih's handler does not get line numbers in the
 * default build, so ms_config_load() drives ini_parse_stream() with its own
 * fgets-style reader that counts physical lines: the handler then knows the
 * line of every key (needed for "first given on line N"), over-long lines
 * (which inih would silently split) are detected, and parsing stops at the
 * first error by ending the stream.  inih's own syntax errors (a line
 * without '=', an unclosed '[') come back as ini_parse_stream()'s return
 * value; the earlier of that and our first error is reported.  Loading works
 * on a copy, so a failed load leaves the caller's struct untouched.
 */
#include "config.h"

#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <ini.h>

#include "status.h"

/* Longest INI line (characters, without the line end) we write or accept.
 * inih needs 3 more bytes in its buffer ('\r', '\n', '\0'); 200 is its
 * default INI_MAX_LINE.  Fixed here (not taken from ini.h) so that the
 * documented limits do not depend on the installed inih. */
#define LINE_MAX_CHARS 197
_Static_assert(INI_MAX_LINE >= LINE_MAX_CHARS + 3, "inih line buffer too small");

/* Width of the comment lines written by ms_config_write_ini(). */
#define COMMENT_WIDTH 78
/* Longest user-supplied value or name echoed in a message. */
#define SHOW_MAX 60

/* ---- the table ------------------------------------------------------------ */

#define FIELD(sec, name)                                                      \
    .offset = offsetof(ms_config, sec.name), .size = sizeof(((ms_config *)0)->sec.name)
#define GT(x) .lo = {MS_CFG_OPEN, (x)}
#define GE(x) .lo = {MS_CFG_CLOSED, (x)}
#define LT(x) .hi = {MS_CFG_OPEN, (x)}
#define LE(x) .hi = {MS_CFG_CLOSED, (x)}

static const char *const branch_names[] = {"prolate", "oblate", NULL};
static const char *const placement_names[] = {"thomson", "random", NULL};
static const char *const kappa_mode_names[] = {"constant", "neighbours", NULL};
static const char *const degennes_names[] = {"equilibrium", "full", "multiplied", NULL};
static const char *const propulsion_names[] = {"conservative", "advective", NULL};
static const char *const interaction_sums_names[] = {"tn", "mean", NULL};
static const char *const cell_solver_names[] = {"multigrid", "lu", NULL};

static const ms_config_section sections[] = {
    {"surface", "The closed membrane surface: start shape, volume target, bending."},
    {"time", "Time stepping and when to stop."},
    {"output", "What is written, where and how often."},
    {"cells", "The cells: multiphase fields on the surface (n = 0: no cells). Defaults are the "
              "paper's parameters."},
};

static const ms_config_entry entries[] = {
    /* [surface] */
    {.section = "surface", .key = "mesh", .type = MS_CFG_STRING, FIELD(surface, mesh),
     .def = "", .flags = MS_CFG_EMPTY_OK, .unit = "",
     .doc = "start mesh, an OFF or PLY file; empty = generate an icosphere (level, radius)"},
    {.section = "surface", .key = "level", .type = MS_CFG_INT, FIELD(surface, level),
     .def = "4", GE(0), LE(7), .unit = "",
     .doc = "icosphere subdivision level (20*4^level triangles)"},
    {.section = "surface", .key = "radius", .type = MS_CFG_DOUBLE, FIELD(surface, radius),
     .def = "1.0", GT(0), .unit = "length", .doc = "radius of the generated icosphere"},
    {.section = "surface", .key = "branch", .type = MS_CFG_ENUM, FIELD(surface, branch),
     .def = "prolate", .choices = branch_names, .unit = "",
     .doc = "direction of the initial perturbation of the sphere"},
    {.section = "surface", .key = "perturbation", .type = MS_CFG_DOUBLE,
     FIELD(surface, perturbation), .def = "0.02", GE(0), LT(0.5), .unit = "",
     .doc = "relative stretch of the start shape along the branch direction"},
    {.section = "surface", .key = "reduced_volume", .type = MS_CFG_DOUBLE,
     FIELD(surface, reduced_volume), .def = "1.0", GT(0), LE(1), .unit = "",
     .doc = "target reduced volume V_r = 6 sqrt(pi) V / A^(3/2) (1 = sphere)"},
    {.section = "surface", .key = "ramp_time", .type = MS_CFG_DOUBLE,
     FIELD(surface, ramp_time), .def = "5.0", GE(0), .unit = "time",
     .doc = "time over which the volume target ramps linearly from the start value "
            "to reduced_volume (0 = at once)"},
    {.section = "surface", .key = "hold_time", .type = MS_CFG_DOUBLE, FIELD(surface, hold_time),
     .def = "0", GE(0), .unit = "time",
     .doc = "runs with cells and evolve = true: the surface is held at its start shape for "
            "this long while the cells relax on it (kappa is still updated), then it evolves "
            "and the volume ramp starts (the paper's protocol: relax on the sphere, then lower "
            "V_r)"},
    {.section = "surface", .key = "kappa", .type = MS_CFG_DOUBLE, FIELD(surface, kappa),
     .def = "1.0", GT(0), .unit = "energy", .doc = "bending rigidity"},
    {.section = "surface", .key = "kappa_mode", .type = MS_CFG_ENUM, FIELD(surface, kappa_mode),
     .def = "constant", .choices = kappa_mode_names, .unit = "",
     .doc = "bending rigidity: constant (the value of kappa) or from the cells' neighbour "
            "counts, k_fac (tanh(-|n-6|) + 1) + k_lower, smoothed (needs [cells])"},
    {.section = "surface", .key = "k_fac", .type = MS_CFG_DOUBLE, FIELD(surface, k_fac),
     .def = "0.022", GE(0), .unit = "energy", .doc = "range of the neighbour-dependent rigidity"},
    {.section = "surface", .key = "k_lower", .type = MS_CFG_DOUBLE, FIELD(surface, k_lower),
     .def = "0.008", GT(0), .unit = "energy", .doc = "minimum of the neighbour-dependent rigidity"},
    {.section = "surface", .key = "kappa_smoothing", .type = MS_CFG_DOUBLE,
     FIELD(surface, kappa_smoothing), .def = "0", GE(0), LE(1e6), .unit = "length^2",
     .doc = "pseudo time of the one implicit heat step that smooths the rigidity; 0 = "
            "(cell radius)^2 / 4 (values far above the surface's area smooth it to its mean)"},
    {.section = "surface", .key = "evolve", .type = MS_CFG_BOOL, FIELD(surface, evolve),
     .def = "true", .unit = "", .doc = "whether the surface moves (false = fixed shape)"},

    /* [time] */
    {.section = "time", .key = "dt", .type = MS_CFG_DOUBLE, FIELD(time, dt), .def = "1e-3",
     GT(0), LE(1), .unit = "time", .doc = "time step"},
    {.section = "time", .key = "t_end", .type = MS_CFG_DOUBLE, FIELD(time, t_end),
     .def = "50", GT(0), .unit = "time", .doc = "final time"},
    {.section = "time", .key = "max_steps", .type = MS_CFG_INT, FIELD(time, max_steps),
     .def = "1000000", GE(1), .unit = "",
     .doc = "maximum number of time steps (a run ends at t_end or after max_steps, "
            "whichever comes first)"},
    {.section = "time", .key = "stop_at_equilibrium", .type = MS_CFG_BOOL,
     FIELD(time, stop_at_equilibrium), .def = "true", .unit = "",
     .doc = "end the run early once the surface is relaxed (energy_rtol, vmax_tol)"},
    {.section = "time", .key = "energy_rtol", .type = MS_CFG_DOUBLE,
     FIELD(time, energy_rtol), .def = "1e-6", GT(0), .unit = "1/time",
     .doc = "relative energy change per unit time below which the surface counts "
            "as relaxed"},
    {.section = "time", .key = "vmax_tol", .type = MS_CFG_DOUBLE, FIELD(time, vmax_tol),
     .def = "1e-3", GT(0), .unit = "length/time",
     .doc = "largest normal speed max |v_n| below which the surface counts as relaxed"},
    {.section = "time", .key = "adaptive", .type = MS_CFG_BOOL, FIELD(time, adaptive),
     .def = "false", .unit = "",
     .doc = "adaptive step control: halve dt on a failed step (or, after the ramp, an "
            "energy increase), double it after 10 clean steps, up to dt_max"},
    {.section = "time", .key = "dt_max", .type = MS_CFG_DOUBLE, FIELD(time, dt_max),
     .def = "0.05", GT(0), LE(1), .unit = "time", .doc = "largest time step when adaptive"},

    /* [cells] */
    {.section = "cells", .key = "n", .type = MS_CFG_INT, FIELD(cells, n), .def = "0", GE(0),
     LE(20000), .unit = "", .doc = "number of cells (0 = surface only)"},
    {.section = "cells", .key = "placement", .type = MS_CFG_ENUM, FIELD(cells, placement),
     .def = "thomson", .choices = placement_names, .unit = "",
     .doc = "seed points of the cells: thomson = the lowest of thomson_restarts local minima "
            "of the Thomson energy; random = the local minimum reached from one set of uniform "
            "random points (equal enough Voronoi areas for the packing, keeps that start's "
            "defects)"},
    {.section = "cells", .key = "thomson_restarts", .type = MS_CFG_INT,
     FIELD(cells, thomson_restarts), .def = "0", GE(0), LE(100000), .unit = "",
     .doc = "random starts of the Thomson minimiser for placement = thomson; 0 = automatic: "
            "64 up to n = 512 (the global minimum for n = 12, 32, 92), above that fewer, "
            "64 (512/n)^2.4 but at least 4, so that the set-up stays at about the cost of "
            "n = 512 (docs/performance.md)"},
    {.section = "cells", .key = "packing", .type = MS_CFG_DOUBLE, FIELD(cells, packing),
     .def = "0.94", GT(0), LT(1), .unit = "",
     .doc = "total cell area / surface area; each cell gets packing * |Gamma| / n"},
    {.section = "cells", .key = "v0", .type = MS_CFG_DOUBLE, FIELD(cells, v0), .def = "0",
     GE(0), LE(100), .unit = "length/time", .doc = "self-propulsion speed"},
    {.section = "cells", .key = "eps", .type = MS_CFG_DOUBLE, FIELD(cells, eps), .def = "0.01",
     GT(0), LE(1), .unit = "length",
     .doc = "interface width parameter epsilon (the band -0.9 < phi < 0.9 is 4.16 eps wide)"},
    {.section = "cells", .key = "ca", .type = MS_CFG_DOUBLE, FIELD(cells, Ca), .def = "10",
     GT(0), .unit = "", .doc = "capillary number (cell deformability)"},
    {.section = "cells", .key = "in", .type = MS_CFG_DOUBLE, FIELD(cells, In), .def = "0.05",
     GT(0), .unit = "", .doc = "interaction number (1/In scales the interaction energy)"},
    {.section = "cells", .key = "a_rep", .type = MS_CFG_DOUBLE, FIELD(cells, a_rep),
     .def = "0.0625", GE(0), .unit = "", .doc = "repulsion strength"},
    {.section = "cells", .key = "a_att", .type = MS_CFG_DOUBLE, FIELD(cells, a_att),
     .def = "0.48", GE(0), .unit = "", .doc = "attraction strength"},
    {.section = "cells", .key = "d_r", .type = MS_CFG_DOUBLE, FIELD(cells, D_r),
     .def = "0.005", GE(0), .unit = "1/time",
     .doc = "rotational diffusion of the self-propulsion direction"},
    {.section = "cells", .key = "delta", .type = MS_CFG_DOUBLE, FIELD(cells, delta),
     .def = "0.01", GT(0), LE(1), .unit = "",
     .doc = "regularisation of the de Gennes factor, b = 1/(G + delta)"},
    {.section = "cells", .key = "degennes_form", .type = MS_CFG_ENUM,
     FIELD(cells, degennes_form), .def = "multiplied", .choices = degennes_names, .unit = "",
     .doc = "how mu carries the de Gennes factor b = 1/(G + delta): multiplied (the mu equation "
            "multiplied through by G + delta; moving cells keep their speed), full (the "
            "variational derivative of int b (W/eps + eps|grad phi|^2/2), b lagged: pins moving "
            "interfaces) or equilibrium (full with the gradient part of the b' term at its "
            "equilibrium value); src/cells.c"},
    {.section = "cells", .key = "propulsion", .type = MS_CFG_ENUM, FIELD(cells, propulsion),
     .def = "conservative", .choices = propulsion_names, .unit = "",
     .doc = "form of the self-propulsion term: conservative (v0 div(e (phi + 1)), keeps the "
            "cell's area on a curved surface) or advective (the paper's v0 e . grad phi; the "
            "area change it causes is removed by the mass correction after each solve); "
            "src/cells.c"},
    {.section = "cells", .key = "interaction_sums", .type = MS_CFG_ENUM,
     FIELD(cells, interaction_sums), .def = "mean", .choices = interaction_sums_names,
     .unit = "",
     .doc = "the other cells' phi in the interaction: mean ((phi^n + phi^(n-1))/2) or tn "
            "(phi at t^n, MODEL.md's recommendation, whose explicit coupling makes touching "
            "interfaces alternate from step to step and biases the interaction energy at "
            "dt = 0.005; docs/model.md, Interface flicker)"},
    {.section = "cells", .key = "resolution", .type = MS_CFG_DOUBLE, FIELD(cells, resolution),
     .def = "4", GE(4), LE(20), .unit = "",
     .doc = "fine-mesh points across the interface (4.16 eps / h); the fine mesh is the "
            "surface mesh refined until it reaches this (the paper: 7)"},
    {.section = "cells", .key = "margin", .type = MS_CFG_INT, FIELD(cells, margin), .def = "8",
     GE(2), LE(64), .unit = "",
     .doc = "support margin in fine-mesh hops beyond phi > -1 + 1e-3"},
    {.section = "cells", .key = "solver", .type = MS_CFG_ENUM, FIELD(cells, solver),
     .def = "multigrid", .choices = cell_solver_names, .unit = "",
     .doc = "preconditioner of the cells' GMRES solves: multigrid (a V-cycle on the support's "
            "refinement levels, set up every step; falls back to lu for a step where it does "
            "not converge) or lu (UMFPACK factorisation of an earlier step, renewed when "
            "solves get costly); src/multigrid.c, docs/performance.md"},
    {.section = "cells", .key = "coarse_reuse", .type = MS_CFG_INT, FIELD(cells, coarse_reuse),
     .def = "4", GE(1), LE(50), .unit = "steps",
     .doc = "solver = multigrid: a cell's coarse multigrid operators and coarsest factorisation "
            "are recomputed every this many steps (1: every step) and kept in between, when "
            "only the finest level's smoother follows the matrix; a step whose GMRES does not "
            "converge with kept ones is redone with fresh ones (docs/performance.md, session "
            "11)"},
    {.section = "cells", .key = "migrate_gap", .type = MS_CFG_DOUBLE, FIELD(cells, migrate_gap),
     .def = "0.03", GE(-1), LE(1e9), .unit = "",
     .doc = "distributed runs (mpirun): after each step a cell moves from the rank with the "
            "largest to the one with the smallest predicted load when that shortens the "
            "predicted time of the next coarse_reuse steps (at least 2: the most loaded "
            "rank's seconds summed over them, each cell's measured seconds scaled by what its "
            "solve sets up at each step, a new multigrid hierarchy, fresh coarse levels or "
            "kept ones) by more than this fraction of a rank's mean load in one step; only a "
            "cell whose next solve starts from fresh multigrid levels moves, so the results "
            "stay bitwise the same (0: whenever a move shortens it; 1 or more: never; "
            "negative: at every chance, also where that lengthens it, which tests the bitwise "
            "independence); docs/performance.md, session 25"},
    {.section = "cells", .key = "share_work", .type = MS_CFG_INT, FIELD(cells, share_work),
     .def = "1", GE(0), LE(1), .unit = "",
     .doc = "distributed runs (mpirun): 1, a rank whose cells of a step are done solves cells "
            "of another rank that has not started them (cells it holds whose next solve "
            "starts from fresh multigrid levels, so the results stay bitwise the same; they "
            "then belong to it); 0, never (docs/performance.md, session 23)"},
    {.section = "cells", .key = "solver_rtol", .type = MS_CFG_DOUBLE, FIELD(cells, solver_rtol),
     .def = "3e-7", GE(1e-12), LE(1e-3), .unit = "",
     .doc = "relative residual |r|/|b| at which a cell's GMRES solve stops; the cell's area is "
            "restored exactly after the solve, so this sets only the error of phi, mu "
            "(docs/performance.md)"},
    {.section = "cells", .key = "seed", .type = MS_CFG_INT, FIELD(cells, seed), .def = "1",
     GE(0), .unit = "",
     .doc = "run seed: placement and one random stream per cell, (seed, cell id)"},

    /* [output] */
    {.section = "output", .key = "dir", .type = MS_CFG_STRING, FIELD(output, dir),
     .def = "morphosurf-out", .unit = "", .doc = "output directory"},
    {.section = "output", .key = "frame_interval", .type = MS_CFG_DOUBLE,
     FIELD(output, frame_interval), .def = "1.0", GE(0), .unit = "time",
     .doc = "time between .vtp frames; 0 = only the final state"},
    {.section = "output", .key = "frame_times", .type = MS_CFG_DOUBLE_LIST,
     FIELD(output, frame_times), .def = "", GE(0), .flags = MS_CFG_EMPTY_OK | MS_CFG_INCREASING,
     .unit = "time",
     .doc = "extra frames at these times (e.g. 0.5, 1, 2.5), each written at the first step "
            "whose time reaches it, in addition to the frame_interval ones (0 there: only these "
            "and the end, and for runs with cells the start); see docs/output.md"},
    {.section = "output", .key = "series_interval", .type = MS_CFG_DOUBLE,
     FIELD(output, series_interval), .def = "0.0", GE(0), .unit = "time",
     .doc = "time between rows of series.csv; 0 = every step"},
    {.section = "output", .key = "checkpoint_interval", .type = MS_CFG_DOUBLE,
     FIELD(output, checkpoint_interval), .def = "0.0", GE(0), .unit = "time",
     .doc = "time between checkpoints (checkpoint.h5 of `run`, with or without cells; see "
            "docs/checkpoint.md); 0 = only at the end"},
};

#define N_SECTIONS (sizeof sections / sizeof sections[0])
#define N_ENTRIES (sizeof entries / sizeof entries[0])

/* Cross-field rules between two numeric entries: a <= b (or a < b). */
typedef struct cross_rule {
    const char *sa, *ka; /* section, key of the left side */
    int strict;          /* 1: a < b, 0: a <= b */
    const char *sb, *kb; /* right side */
    const char *why;     /* for the reference */
} cross_rule;

static const cross_rule cross_rules[] = {
    {"time", "dt", 0, "time", "t_end", "at least one step must fit in the run"},
};

#define N_CROSS (sizeof cross_rules / sizeof cross_rules[0])

/* ---- small helpers ------------------------------------------------------- */

typedef union cfg_value {
    int i;
    double d;
    bool b;
    ms_config_list l;
} cfg_value;

static void *field_ptr(ms_config *c, const ms_config_entry *e)
{
    return (char *)c + e->offset;
}

static const void *field_cptr(const ms_config *c, const ms_config_entry *e)
{
    return (const char *)c + e->offset;
}

static int get_int(const ms_config *c, const ms_config_entry *e)
{
    int v;
    memcpy(&v, field_cptr(c, e), sizeof v);
    return v;
}

static double get_double(const ms_config *c, const ms_config_entry *e)
{
    double v;
    memcpy(&v, field_cptr(c, e), sizeof v);
    return v;
}

static bool get_bool(const ms_config *c, const ms_config_entry *e)
{
    bool v;
    memcpy(&v, field_cptr(c, e), sizeof v);
    return v;
}

static ms_config_list get_list(const ms_config *c, const ms_config_entry *e)
{
    ms_config_list v;
    memcpy(&v, field_cptr(c, e), sizeof v);
    return v;
}

/* Numeric value of an int or double entry. */
static double get_number(const ms_config *c, const ms_config_entry *e)
{
    return e->type == MS_CFG_DOUBLE ? get_double(c, e) : (double)get_int(c, e);
}

static void store(ms_config *c, const ms_config_entry *e, const cfg_value *v, const char *s)
{
    char *p = field_ptr(c, e);
    switch (e->type) {
    case MS_CFG_INT:
    case MS_CFG_ENUM: memcpy(p, &v->i, sizeof v->i); break;
    case MS_CFG_DOUBLE: memcpy(p, &v->d, sizeof v->d); break;
    case MS_CFG_BOOL: memcpy(p, &v->b, sizeof v->b); break;
    case MS_CFG_DOUBLE_LIST: memcpy(p, &v->l, sizeof v->l); break;
    case MS_CFG_STRING: {
        size_t len = strlen(s);
        if (len >= e->size) /* cannot happen after parse_value */
            len = e->size - 1;
        memset(p, 0, e->size);
        memcpy(p, s, len);
        break;
    }
    }
}

static int lower(int ch) { return tolower((unsigned char)ch); }

static int str_ieq(const char *a, const char *b)
{
    for (; *a && *b; ++a, ++b)
        if (lower(*a) != lower(*b))
            return 0;
    return *a == *b;
}

static size_t nchoices(const ms_config_entry *e)
{
    size_t n = 0;
    if (e->choices)
        while (e->choices[n])
            n++;
    return n;
}

/* Shortest "%.*g" form of v that reads back to exactly v; a longer form
 * without exponent is preferred when it is at most 2 characters longer
 * ("50", not "5e+01"; "1000000", not "1e+06"). */
static int fmt_double(char *buf, size_t n, double v)
{
    int len = 0, prec = 1;
    for (; prec <= 17; ++prec) {
        len = snprintf(buf, n, "%.*g", prec, v);
        if (strtod(buf, NULL) == v)
            break;
    }
    if (strchr(buf, 'e') && isfinite(v)) {
        char alt[40];
        for (int q = prec + 1; q <= 17; ++q) {
            int alen = snprintf(alt, sizeof alt, "%.*g", q, v);
            if (alen > len + 2)
                break;
            if (!strchr(alt, 'e') && strtod(alt, NULL) == v) {
                len = snprintf(buf, n, "%s", alt);
                break;
            }
        }
    }
    return len;
}

/* "0.5, 1, 2.5": the values of l in fmt_double's form, joined by ", ";
 * returns the length as snprintf does (buf may be NULL when n is 0). */
static int fmt_list(char *buf, size_t n, const ms_config_list *l)
{
    size_t len = 0;
    if (n)
        buf[0] = '\0';
    for (size_t k = 0; k < l->n && k < MS_CONFIG_LIST_MAX; ++k) {
        char one[40];
        fmt_double(one, sizeof one, l->v[k]);
        int w = snprintf(len < n ? buf + len : NULL, len < n ? n - len : 0, "%s%s",
                         k ? ", " : "", one);
        if (w > 0)
            len += (size_t)w;
    }
    return (int)len;
}

/* A user-supplied text for a message: at most SHOW_MAX characters (then
 * "..."), control characters shown as '?'.  buf needs SHOW_BUF bytes. */
#define SHOW_BUF (SHOW_MAX + 4)
static const char *show(const char *s, char *buf)
{
    size_t i = 0;
    for (; s[i] && i < SHOW_MAX; ++i) {
        unsigned char ch = (unsigned char)s[i];
        buf[i] = (ch < 0x20 || ch == 0x7f) ? '?' : (char)ch;
    }
    if (s[i]) {
        memcpy(buf + i, "...", 3);
        i += 3;
    }
    buf[i] = '\0';
    return buf;
}

/* Restricted Damerau-Levenshtein (optimal string alignment) distance,
 * case-insensitive; SIZE_MAX for names longer than 63 characters. */
static size_t edit_distance(const char *a, const char *b)
{
    enum { M = 64 };
    size_t d[M + 1][M + 1];
    size_t la = strlen(a), lb = strlen(b);
    if (la >= M || lb >= M)
        return SIZE_MAX;
    for (size_t i = 0; i <= la; ++i)
        d[i][0] = i;
    for (size_t j = 0; j <= lb; ++j)
        d[0][j] = j;
    for (size_t i = 1; i <= la; ++i) {
        for (size_t j = 1; j <= lb; ++j) {
            size_t cost = lower(a[i - 1]) != lower(b[j - 1]);
            size_t best = d[i - 1][j] + 1;
            if (d[i][j - 1] + 1 < best)
                best = d[i][j - 1] + 1;
            if (d[i - 1][j - 1] + cost < best)
                best = d[i - 1][j - 1] + cost;
            if (i > 1 && j > 1 && lower(a[i - 1]) == lower(b[j - 2]) &&
                lower(a[i - 2]) == lower(b[j - 1]) && d[i - 2][j - 2] + 1 < best)
                best = d[i - 2][j - 2] + 1;
            d[i][j] = best;
        }
    }
    return d[la][lb];
}

/* Is candidate close enough to what was typed to be suggested? */
static int is_close(const char *typed, const char *candidate)
{
    size_t n = strlen(candidate);
    size_t limit = n <= 3 ? 1 : n <= 6 ? 2 : 3;
    return edit_distance(typed, candidate) <= limit;
}

static const ms_config_section *find_section(const char *name)
{
    for (size_t i = 0; i < N_SECTIONS; ++i)
        if (strcmp(sections[i].name, name) == 0)
            return &sections[i];
    return NULL;
}

/* Nearest section name to typed, or NULL if none is close. */
static const char *suggest_section(const char *typed)
{
    const char *best = NULL;
    size_t bestd = SIZE_MAX;
    for (size_t i = 0; i < N_SECTIONS; ++i) {
        size_t d = edit_distance(typed, sections[i].name);
        if (d < bestd && is_close(typed, sections[i].name)) {
            bestd = d;
            best = sections[i].name;
        }
    }
    return best;
}

/* Nearest key of section to typed, or NULL. */
static const char *suggest_key(const char *section, const char *typed)
{
    const char *best = NULL;
    size_t bestd = SIZE_MAX;
    for (size_t i = 0; i < N_ENTRIES; ++i) {
        if (strcmp(entries[i].section, section) != 0)
            continue;
        size_t d = edit_distance(typed, entries[i].key);
        if (d < bestd && is_close(typed, entries[i].key)) {
            bestd = d;
            best = entries[i].key;
        }
    }
    return best;
}

/* The only section that has key (exact match), or NULL if none or several. */
static const char *home_section(const char *key)
{
    const char *home = NULL;
    for (size_t i = 0; i < N_ENTRIES; ++i) {
        if (strcmp(entries[i].key, key) == 0) {
            if (home && strcmp(home, entries[i].section) != 0)
                return NULL;
            home = entries[i].section;
        }
    }
    return home;
}

/* Append s to the NUL-terminated buf of size n, cutting what does not fit. */
static void append(char *buf, size_t n, const char *s)
{
    size_t len = strlen(buf), add = strlen(s);
    if (len + 1 >= n)
        return;
    if (add > n - 1 - len)
        add = n - 1 - len;
    memcpy(buf + len, s, add);
    buf[len + add] = '\0';
}

/* "a, b, c" */
static void join_choices(char *buf, size_t n, const ms_config_entry *e, const char *sep)
{
    buf[0] = '\0';
    for (size_t i = 0; e->choices && e->choices[i]; ++i) {
        if (i)
            append(buf, n, sep);
        append(buf, n, e->choices[i]);
    }
}

/* "(0, 1]", "> 0", ">= 1", "" when unbounded. */
static void range_text(char *buf, size_t n, const ms_config_entry *e)
{
    char lo[32], hi[32];
    fmt_double(lo, sizeof lo, e->lo.value);
    fmt_double(hi, sizeof hi, e->hi.value);
    if (e->lo.kind && e->hi.kind)
        snprintf(buf, n, "%c%s, %s%c", e->lo.kind == MS_CFG_OPEN ? '(' : '[', lo, hi,
                 e->hi.kind == MS_CFG_OPEN ? ')' : ']');
    else if (e->lo.kind)
        snprintf(buf, n, "%s %s", e->lo.kind == MS_CFG_OPEN ? ">" : ">=", lo);
    else if (e->hi.kind)
        snprintf(buf, n, "%s %s", e->hi.kind == MS_CFG_OPEN ? "<" : "<=", hi);
    else
        buf[0] = '\0';
}

static const char *type_name(ms_config_type t)
{
    switch (t) {
    case MS_CFG_INT: return "int";
    case MS_CFG_DOUBLE: return "double";
    case MS_CFG_BOOL: return "bool";
    case MS_CFG_STRING: return "string";
    case MS_CFG_ENUM: return "enum";
    case MS_CFG_DOUBLE_LIST: return "list";
    }
    return "?";
}

/* What a value of e looks like, for "expected ..." messages. */
static void expected_text(char *buf, size_t n, const ms_config_entry *e)
{
    char list[256];
    switch (e->type) {
    case MS_CFG_INT: snprintf(buf, n, "an integer"); break;
    case MS_CFG_DOUBLE: snprintf(buf, n, "a number"); break;
    case MS_CFG_BOOL: snprintf(buf, n, "true/false, yes/no or 1/0"); break;
    case MS_CFG_STRING: snprintf(buf, n, "a non-empty string"); break;
    case MS_CFG_DOUBLE_LIST: snprintf(buf, n, "comma-separated numbers"); break;
    case MS_CFG_ENUM:
        join_choices(list, sizeof list, e, ", ");
        snprintf(buf, n, "one of %s", list);
        break;
    }
}

size_t ms_config_string_max(const ms_config_entry *e)
{
    if (!e || (e->type != MS_CFG_STRING && e->type != MS_CFG_DOUBLE_LIST) || e->size == 0)
        return 0;
    size_t room = strlen(e->key) + 3 < LINE_MAX_CHARS ? LINE_MAX_CHARS - strlen(e->key) - 3 : 0;
    if (e->type == MS_CFG_DOUBLE_LIST)
        return room; /* "key = v1, v2, ..." fits a line */
    return room < e->size - 1 ? room : e->size - 1; /* "key = value" fits a line */
}

/* Length of s, reading at most n bytes (strnlen is not C11). */
static size_t bounded_len(const char *s, size_t n)
{
    size_t len = 0;
    while (len < n && s[len])
        len++;
    return len;
}

/* Can string s (NUL-terminated) be a value of e and survive an INI round
 * trip?  0, or an error code with the reason in why. */
static int string_problem(const ms_config_entry *e, const char *s, size_t maxlen, char *why,
                          size_t n)
{
    size_t len = strlen(s);
    if (len > maxlen) {
        snprintf(why, n, "longer than %zu characters (%zu)", maxlen, len);
        return MS_ERR_ARG;
    }
    if (len == 0 && !(e->flags & MS_CFG_EMPTY_OK)) {
        snprintf(why, n, "empty value (expected a non-empty string)");
        return MS_ERR_PARSE;
    }
    for (size_t i = 0; i < len; ++i) {
        unsigned char ch = (unsigned char)s[i];
        if (ch < 0x20 || ch == 0x7f) {
            snprintf(why, n, "contains a control character (code %u)", (unsigned)ch);
            return MS_ERR_PARSE;
        }
        if (ch == ';' && (i == 0 || isspace((unsigned char)s[i - 1]))) {
            snprintf(why, n, "contains \" ;\", which would start a comment in an INI file");
            return MS_ERR_ARG;
        }
    }
    if (len && (isspace((unsigned char)s[0]) || isspace((unsigned char)s[len - 1]))) {
        snprintf(why, n, "has leading or trailing whitespace, which INI files drop");
        return MS_ERR_ARG;
    }
    return 0;
}

/* Range check of a number against e's bounds; 0 or MS_ERR_ARG + why. */
static int check_range(const ms_config_entry *e, double v, char *why, size_t n)
{
    int ok = 1;
    if (e->lo.kind == MS_CFG_CLOSED && !(v >= e->lo.value))
        ok = 0;
    if (e->lo.kind == MS_CFG_OPEN && !(v > e->lo.value))
        ok = 0;
    if (e->hi.kind == MS_CFG_CLOSED && !(v <= e->hi.value))
        ok = 0;
    if (e->hi.kind == MS_CFG_OPEN && !(v < e->hi.value))
        ok = 0;
    if (ok)
        return 0;
    char r[96];
    range_text(r, sizeof r, e);
    snprintf(why, n, "must be %s%s", (e->lo.kind && e->hi.kind) ? "in " : "", r);
    return MS_ERR_ARG;
}

/* Can list l be a value of e (count, every value finite and in range,
 * increasing if required, and written on one INI line)?  0, or an error
 * code with the reason in why. */
static int list_problem(const ms_config_entry *e, const ms_config_list *l, char *why, size_t n)
{
    char sub[200], a[40], b[40];
    if (l->n > MS_CONFIG_LIST_MAX) {
        snprintf(why, n, "more than %d values", MS_CONFIG_LIST_MAX);
        return MS_ERR_ARG;
    }
    if (l->n == 0 && !(e->flags & MS_CFG_EMPTY_OK)) {
        snprintf(why, n, "empty list (expected comma-separated numbers)");
        return MS_ERR_PARSE;
    }
    for (size_t k = 0; k < l->n; ++k) {
        fmt_double(a, sizeof a, l->v[k]);
        if (!isfinite(l->v[k])) {
            snprintf(why, n, "value %zu (%s): must be a finite number (not NaN or Inf)", k + 1, a);
            return MS_ERR_ARG;
        }
        if (check_range(e, l->v[k], sub, sizeof sub)) {
            snprintf(why, n, "value %zu (%s): %s", k + 1, a, sub);
            return MS_ERR_ARG;
        }
        if ((e->flags & MS_CFG_INCREASING) && k > 0 && !(l->v[k] > l->v[k - 1])) {
            fmt_double(b, sizeof b, l->v[k - 1]);
            snprintf(why, n, "value %zu (%s) is not larger than value %zu (%s): the list must be "
                     "increasing", k + 1, a, k, b);
            return MS_ERR_ARG;
        }
    }
    size_t len = (size_t)fmt_list(NULL, 0, l), max = ms_config_string_max(e);
    if (len > max) {
        snprintf(why, n, "too long for one line of an INI file (%zu characters as written, at "
                 "most %zu): give fewer values", len, max);
        return MS_ERR_ARG;
    }
    return 0;
}

/* Parse text (already trimmed) as a double: 0, or an error code with the
 * reason in why.  No range check. */
static int parse_double(const char *text, double *out, char *why, size_t n)
{
    char *end = NULL;
    errno = 0;
    double v = strtod(text, &end);
    if (end == text || *end != '\0' || isspace((unsigned char)text[0])) {
        snprintf(why, n, "not a number%s",
                 strchr(text, '#') ? " (inline comments start with ' ;', not '#')" : "");
        return MS_ERR_PARSE;
    }
    if (errno == ERANGE && isinf(v)) {
        snprintf(why, n, "too large for a double");
        return MS_ERR_ARG;
    }
    if (!isfinite(v)) {
        snprintf(why, n, "must be a finite number (not NaN or Inf)");
        return MS_ERR_ARG;
    }
    if (errno == ERANGE || fpclassify(v) == FP_SUBNORMAL) {
        snprintf(why, n, "too small in magnitude for a double (underflow)");
        return MS_ERR_ARG;
    }
    *out = v;
    return 0;
}

/* Parse text (already trimmed) as a list of doubles "v1, v2, ..." into *l
 * (unused slots 0), then check it with list_problem. */
static int parse_list(const ms_config_entry *e, const char *text, ms_config_list *l, char *why,
                      size_t n)
{
    char shown[SHOW_BUF], sub[200], item[64];
    memset(l, 0, sizeof *l);
    for (const char *p = text; *text;) {
        const char *comma = strchr(p, ',');
        const char *b = p, *en = comma ? comma : p + strlen(p);
        while (b < en && isspace((unsigned char)*b))
            ++b;
        while (en > b && isspace((unsigned char)en[-1]))
            --en;
        size_t k = l->n;
        if (b == en) {
            snprintf(why, n, "value %zu of the list is empty (expected comma-separated numbers)",
                     k + 1);
            return MS_ERR_PARSE;
        }
        if (k >= MS_CONFIG_LIST_MAX) {
            snprintf(why, n, "more than %d values", MS_CONFIG_LIST_MAX);
            return MS_ERR_ARG;
        }
        snprintf(item, sizeof item, "%.*s", (int)(en - b), b);
        if ((size_t)(en - b) >= sizeof item) {
            snprintf(why, n, "value %zu (%s): not a number", k + 1, show(item, shown));
            return MS_ERR_PARSE;
        }
        int rc = parse_double(item, &l->v[k], sub, sizeof sub);
        if (rc) {
            snprintf(why, n, "value %zu (%s): %s", k + 1, show(item, shown), sub);
            return rc;
        }
        l->n = k + 1;
        if (!comma)
            break;
        p = comma + 1;
    }
    return list_problem(e, l, why, n);
}

/* Parse text (already trimmed) as a value of e.  Strings go to sbuf
 * (MS_CONFIG_STRLEN bytes).  Returns 0, or an error code with the reason
 * in why. */
static int parse_value(const ms_config_entry *e, const char *text, cfg_value *out, char *sbuf,
                       char *why, size_t n)
{
    char exp[300];
    char *end = NULL;
    if (text[0] == '\0' &&
        !((e->type == MS_CFG_STRING || e->type == MS_CFG_DOUBLE_LIST) &&
          (e->flags & MS_CFG_EMPTY_OK))) {
        expected_text(exp, sizeof exp, e);
        snprintf(why, n, "empty value (expected %s)", exp);
        return MS_ERR_PARSE;
    }
    switch (e->type) {
    case MS_CFG_INT: {
        errno = 0;
        long v = strtol(text, &end, 10);
        if (end == text || *end != '\0' || isspace((unsigned char)text[0])) {
            snprintf(why, n, "not an integer%s",
                     strchr(text, '#') ? " (inline comments start with ' ;', not '#')" : "");
            return MS_ERR_PARSE;
        }
        if (errno == ERANGE || v > INT_MAX || v < INT_MIN) {
            snprintf(why, n, "integer out of range (an int holds %d .. %d)", INT_MIN, INT_MAX);
            return MS_ERR_ARG;
        }
        out->i = (int)v;
        return check_range(e, (double)out->i, why, n);
    }
    case MS_CFG_DOUBLE: {
        int rc = parse_double(text, &out->d, why, n);
        return rc ? rc : check_range(e, out->d, why, n);
    }
    case MS_CFG_DOUBLE_LIST: return parse_list(e, text, &out->l, why, n);
    case MS_CFG_BOOL:
        if (str_ieq(text, "true") || str_ieq(text, "yes") || strcmp(text, "1") == 0) {
            out->b = true;
            return 0;
        }
        if (str_ieq(text, "false") || str_ieq(text, "no") || strcmp(text, "0") == 0) {
            out->b = false;
            return 0;
        }
        snprintf(why, n, "not a bool (use true/false, yes/no or 1/0)");
        return MS_ERR_PARSE;
    case MS_CFG_ENUM: {
        const char *best = NULL;
        for (size_t i = 0; e->choices[i]; ++i) {
            if (str_ieq(text, e->choices[i])) {
                out->i = (int)i;
                return 0;
            }
            if (!best && is_close(text, e->choices[i]))
                best = e->choices[i];
        }
        join_choices(exp, sizeof exp, e, ", ");
        if (best)
            snprintf(why, n, "unknown value (valid: %s; did you mean %s?)", exp, best);
        else
            snprintf(why, n, "unknown value (valid: %s)", exp);
        return MS_ERR_PARSE;
    }
    case MS_CFG_STRING: {
        int rc = string_problem(e, text, ms_config_string_max(e), why, n);
        if (rc)
            return rc;
        snprintf(sbuf, MS_CONFIG_STRLEN, "%s", text);
        return 0;
    }
    }
    snprintf(why, n, "internal error: unknown type");
    return MS_ERR_INTERNAL;
}

/* "where: [section] key = value: why" */
static int entry_error(ms_err *err, int code, const char *where, const ms_config_entry *e,
                       const char *value, const char *why)
{
    char shown[SHOW_BUF];
    const char *sep = where[0] ? ": " : "";
    if (!value || !value[0])
        return ms_err_set(err, code, "%s%s[%s] %s: %s", where, sep, e->section, e->key, why);
    return ms_err_set(err, code, "%s%s[%s] %s = %s: %s", where, sep, e->section, e->key,
                      show(value, shown), why);
}

/* Unknown section or key.  where_section is used for an unknown section
 * (the line of the [section] header), where_key otherwise. */
static int unknown_error(ms_err *err, const char *where_section, const char *where_key,
                         const char *section, const char *key)
{
    char shown[SHOW_BUF];
    if (!section[0]) {
        const char *home = home_section(key);
        if (home)
            return ms_err_set(err, MS_ERR_PARSE,
                              "%s: key %s outside any section (put it under [%s])",
                              where_key, show(key, shown), home);
        return ms_err_set(err, MS_ERR_PARSE,
                          "%s: key %s outside any section (add a [section] line above it)",
                          where_key, show(key, shown));
    }
    if (!find_section(section)) {
        const char *best = suggest_section(section);
        char hint[400] = "";
        if (best) {
            snprintf(hint, sizeof hint, " (did you mean [%s]?)", best);
        } else {
            snprintf(hint, sizeof hint, " (sections:");
            for (size_t i = 0; i < N_SECTIONS; ++i) {
                append(hint, sizeof hint, " [");
                append(hint, sizeof hint, sections[i].name);
                append(hint, sizeof hint, "]");
            }
            append(hint, sizeof hint, ")");
        }
        return ms_err_set(err, MS_ERR_PARSE, "%s: unknown section [%s]%s", where_section,
                          show(section, shown), hint);
    }
    if (!key[0])
        return ms_err_set(err, MS_ERR_PARSE, "%s: [%s]: missing key name before '='", where_key,
                          section);
    const char *best = suggest_key(section, key);
    const char *home = home_section(key);
    char hint[400] = "";
    if (best) {
        snprintf(hint, sizeof hint, " (did you mean %s?)", best);
    } else if (home) {
        snprintf(hint, sizeof hint, " (%s is a key of [%s])", key, home);
    } else {
        snprintf(hint, sizeof hint, " (keys of [%s]:", section);
        for (size_t i = 0; i < N_ENTRIES; ++i) {
            if (strcmp(entries[i].section, section) != 0)
                continue;
            append(hint, sizeof hint, " ");
            append(hint, sizeof hint, entries[i].key);
        }
        append(hint, sizeof hint, ")");
    }
    return ms_err_set(err, MS_ERR_PARSE, "%s: unknown key [%s] %s%s", where_key, section,
                      show(key, shown), hint);
}

/* Parse value for e and store it in c; errors prefixed by where. */
static int assign(ms_config *c, const ms_config_entry *e, const char *value, const char *where,
                  ms_err *err)
{
    cfg_value v = {0};
    char sbuf[MS_CONFIG_STRLEN];
    char why[400];
    sbuf[0] = '\0';
    int rc = parse_value(e, value, &v, sbuf, why, sizeof why);
    if (rc)
        return entry_error(err, rc, where, e, value, why);
    store(c, e, &v, sbuf);
    return MS_OK;
}

/* ---- public: table access ------------------------------------------------- */

const ms_config_entry *ms_config_entries(size_t *n)
{
    if (n)
        *n = N_ENTRIES;
    return entries;
}

const ms_config_section *ms_config_sections(size_t *n)
{
    if (n)
        *n = N_SECTIONS;
    return sections;
}

const ms_config_entry *ms_config_find(const char *section, const char *key)
{
    if (!section || !key)
        return NULL;
    for (size_t i = 0; i < N_ENTRIES; ++i)
        if (strcmp(entries[i].section, section) == 0 && strcmp(entries[i].key, key) == 0)
            return &entries[i];
    return NULL;
}

int ms_config_format_value(const ms_config *c, const ms_config_entry *e, char *buf, size_t n)
{
    switch (e->type) {
    case MS_CFG_INT: return snprintf(buf, n, "%d", get_int(c, e));
    case MS_CFG_DOUBLE: return fmt_double(buf, n, get_double(c, e));
    case MS_CFG_BOOL: return snprintf(buf, n, "%s", get_bool(c, e) ? "true" : "false");
    case MS_CFG_ENUM: {
        int v = get_int(c, e);
        if (v >= 0 && (size_t)v < nchoices(e))
            return snprintf(buf, n, "%s", e->choices[v]);
        return snprintf(buf, n, "%d", v);
    }
    case MS_CFG_STRING: {
        const char *s = field_cptr(c, e);
        size_t len = bounded_len(s, e->size);
        return snprintf(buf, n, "%.*s", (int)len, s);
    }
    case MS_CFG_DOUBLE_LIST: {
        ms_config_list l = get_list(c, e);
        return fmt_list(buf, n, &l);
    }
    }
    return snprintf(buf, n, "?");
}

int ms_config_check_table(ms_err *err)
{
    char why[400];
    for (size_t i = 0; i < N_SECTIONS; ++i) {
        int used = 0;
        for (size_t j = 0; j < N_ENTRIES; ++j)
            used |= strcmp(entries[j].section, sections[i].name) == 0;
        if (!used || !sections[i].doc || !sections[i].doc[0])
            return ms_err_set(err, MS_ERR_INTERNAL, "config table: section [%s] %s",
                              sections[i].name, used ? "has no description" : "has no keys");
        for (size_t j = 0; j < i; ++j)
            if (strcmp(sections[i].name, sections[j].name) == 0)
                return ms_err_set(err, MS_ERR_INTERNAL, "config table: section [%s] twice",
                                  sections[i].name);
    }
    for (size_t i = 0; i < N_ENTRIES; ++i) {
        const ms_config_entry *e = &entries[i];
        size_t want = 0;
        if (!find_section(e->section))
            return ms_err_set(err, MS_ERR_INTERNAL, "config table: [%s] %s: section not listed",
                              e->section, e->key);
        for (const char *p = e->key; *p; ++p)
            if (!(islower((unsigned char)*p) || isdigit((unsigned char)*p) || *p == '_'))
                return ms_err_set(err, MS_ERR_INTERNAL,
                                  "config table: [%s] %s: key not [a-z0-9_]", e->section, e->key);
        for (size_t j = 0; j < i; ++j) {
            const ms_config_entry *f = &entries[j];
            if (strcmp(e->section, f->section) == 0 && strcmp(e->key, f->key) == 0)
                return ms_err_set(err, MS_ERR_INTERNAL, "config table: [%s] %s twice",
                                  e->section, e->key);
            if (e->offset < f->offset + f->size && f->offset < e->offset + e->size)
                return ms_err_set(err, MS_ERR_INTERNAL,
                                  "config table: [%s] %s and [%s] %s share storage", e->section,
                                  e->key, f->section, f->key);
        }
        switch (e->type) {
        case MS_CFG_INT:
        case MS_CFG_ENUM: want = sizeof(int); break;
        case MS_CFG_DOUBLE: want = sizeof(double); break;
        case MS_CFG_BOOL: want = sizeof(bool); break;
        case MS_CFG_STRING: want = e->size >= 2 ? e->size : 0; break;
        case MS_CFG_DOUBLE_LIST: want = sizeof(ms_config_list); break;
        }
        if (e->size != want || e->offset + e->size > sizeof(ms_config))
            return ms_err_set(err, MS_ERR_INTERNAL,
                              "config table: [%s] %s: field size/offset wrong for %s",
                              e->section, e->key, type_name(e->type));
        if (!e->doc || !e->doc[0] || !e->unit || !e->def)
            return ms_err_set(err, MS_ERR_INTERNAL,
                              "config table: [%s] %s: doc, unit and default are required",
                              e->section, e->key);
        if (e->type == MS_CFG_ENUM && nchoices(e) == 0)
            return ms_err_set(err, MS_ERR_INTERNAL, "config table: [%s] %s: enum without names",
                              e->section, e->key);
        if ((e->type == MS_CFG_INT || e->type == MS_CFG_DOUBLE ||
             e->type == MS_CFG_DOUBLE_LIST) &&
            e->lo.kind && e->hi.kind &&
            !(e->lo.value < e->hi.value))
            return ms_err_set(err, MS_ERR_INTERNAL, "config table: [%s] %s: empty range",
                              e->section, e->key);
        if (e->type == MS_CFG_STRING && ms_config_string_max(e) == 0)
            return ms_err_set(err, MS_ERR_INTERNAL, "config table: [%s] %s: no room for a value",
                              e->section, e->key);
        cfg_value v = {0};
        char sbuf[MS_CONFIG_STRLEN];
        if (parse_value(e, e->def, &v, sbuf, why, sizeof why))
            return ms_err_set(err, MS_ERR_INTERNAL, "config table: [%s] %s: default \"%s\": %s",
                              e->section, e->key, e->def, why);
    }
    for (size_t i = 0; i < N_CROSS; ++i) {
        const ms_config_entry *a = ms_config_find(cross_rules[i].sa, cross_rules[i].ka);
        const ms_config_entry *b = ms_config_find(cross_rules[i].sb, cross_rules[i].kb);
        if (!a || !b || a->type == MS_CFG_STRING || b->type == MS_CFG_STRING ||
            a->type == MS_CFG_BOOL || b->type == MS_CFG_BOOL || a->type == MS_CFG_ENUM ||
            b->type == MS_CFG_ENUM)
            return ms_err_set(err, MS_ERR_INTERNAL,
                              "config table: cross rule %zu needs two numeric keys", i);
    }
    ms_err_clear(err);
    return MS_OK;
}

/* ---- public: defaults, set, validate -------------------------------------- */

void ms_config_defaults(ms_config *c)
{
    memset(c, 0, sizeof *c);
    for (size_t i = 0; i < N_ENTRIES; ++i)
        assign(c, &entries[i], entries[i].def, "default", NULL); /* checked by check_table */
}

static void trim_span(const char **begin, const char **end)
{
    while (*begin < *end && isspace((unsigned char)**begin))
        ++*begin;
    while (*end > *begin && isspace((unsigned char)(*end)[-1]))
        --*end;
}

/* The name "section.key" in [n0, n1) and the value in [v0, v1) of an
 * assignment; messages start with where and show `whole` (what was typed),
 * `form` is the expected shape ("section.key=value"). */
static int set_spans(ms_config *c, const char *n0, const char *n1, const char *v0,
                     const char *v1, const char *where, const char *whole, const char *form,
                     ms_err *err)
{
    char shown[SHOW_BUF];
    const char *dot = memchr(n0, '.', (size_t)(n1 - n0));
    if (!dot)
        return ms_err_set(err, MS_ERR_PARSE,
                          "%s %s: missing '.' between section and key (expected %s)", where,
                          show(whole, shown), form);
    const char *s0 = n0, *s1 = dot, *k0 = dot + 1, *k1 = n1;
    trim_span(&s0, &s1);
    trim_span(&k0, &k1);
    trim_span(&v0, &v1);
    char section[64], key[64], value[1024];
    if (s1 == s0 || k1 == k0)
        return ms_err_set(err, MS_ERR_PARSE, "%s %s: expected %s (empty %s name)", where,
                          show(whole, shown), form, s1 == s0 ? "section" : "key");
    if ((size_t)(s1 - s0) >= sizeof section || (size_t)(k1 - k0) >= sizeof key)
        return ms_err_set(err, MS_ERR_PARSE, "%s %s: section or key name too long", where,
                          show(whole, shown));
    snprintf(section, sizeof section, "%.*s", (int)(s1 - s0), s0);
    snprintf(key, sizeof key, "%.*s", (int)(k1 - k0), k0);
    const ms_config_entry *e = ms_config_find(section, key);
    if (!e)
        return unknown_error(err, where, where, section, key);
    if ((size_t)(v1 - v0) >= sizeof value)
        return ms_err_set(err, MS_ERR_ARG, "%s: [%s] %s: value longer than %zu characters",
                          where, section, key, sizeof value - 1);
    snprintf(value, sizeof value, "%.*s", (int)(v1 - v0), v0);
    int rc = assign(c, e, value, where, err);
    if (rc == MS_OK)
        ms_err_clear(err);
    return rc;
}

int ms_config_set(ms_config *c, const char *assignment, ms_err *err)
{
    char shown[SHOW_BUF];
    if (!c || !assignment)
        return ms_err_set(err, MS_ERR_ARG, "ms_config_set: NULL argument");
    const char *eq = strchr(assignment, '=');
    if (!eq)
        return ms_err_set(err, MS_ERR_PARSE,
                          "--set %s: missing '=' (expected section.key=value)",
                          show(assignment, shown));
    return set_spans(c, assignment, eq, eq + 1, eq + strlen(eq), "--set", assignment,
                     "section.key=value", err);
}

int ms_config_set_value(ms_config *c, const char *key, const char *value, const char *where,
                        ms_err *err)
{
    char shown[SHOW_BUF];
    if (!where)
        where = "ms_config_set_value";
    if (!c || !key || !value)
        return ms_err_set(err, MS_ERR_ARG, "%s: NULL argument", where);
    if (strchr(key, '='))
        return ms_err_set(err, MS_ERR_PARSE,
                          "%s %s: the name holds '=' (give \"section.key\" and the value apart)",
                          where, show(key, shown));
    return set_spans(c, key, key + strlen(key), value, value + strlen(value), where, key,
                     "section.key", err);
}

int ms_config_validate(const ms_config *c, ms_err *err)
{
    char why[400], val[MS_CONFIG_STRLEN + 8];
    if (!c)
        return ms_err_set(err, MS_ERR_ARG, "ms_config_validate: NULL argument");
    for (size_t i = 0; i < N_ENTRIES; ++i) {
        const ms_config_entry *e = &entries[i];
        int rc = 0;
        switch (e->type) {
        case MS_CFG_INT: rc = check_range(e, (double)get_int(c, e), why, sizeof why); break;
        case MS_CFG_DOUBLE: {
            double v = get_double(c, e);
            if (!isfinite(v)) {
                snprintf(why, sizeof why, "must be a finite number (not NaN or Inf)");
                rc = MS_ERR_ARG;
            } else {
                rc = check_range(e, v, why, sizeof why);
            }
            break;
        }
        case MS_CFG_BOOL: break;
        case MS_CFG_DOUBLE_LIST: {
            ms_config_list l = get_list(c, e);
            rc = list_problem(e, &l, why, sizeof why) ? MS_ERR_ARG : 0;
            break;
        }
        case MS_CFG_ENUM: {
            int v = get_int(c, e);
            if (v < 0 || (size_t)v >= nchoices(e)) {
                char list[256];
                join_choices(list, sizeof list, e, ", ");
                snprintf(why, sizeof why, "not a valid value (valid: %s)", list);
                rc = MS_ERR_ARG;
            }
            break;
        }
        case MS_CFG_STRING: {
            const char *s = field_cptr(c, e);
            if (bounded_len(s, e->size) == e->size) {
                snprintf(why, sizeof why, "not NUL-terminated within %zu bytes", e->size);
                rc = MS_ERR_ARG;
            } else if (string_problem(e, s, ms_config_string_max(e), why, sizeof why)) {
                rc = MS_ERR_ARG;
            }
            break;
        }
        }
        if (rc) {
            ms_config_format_value(c, e, val, sizeof val);
            return entry_error(err, rc, "", e, val, why);
        }
    }
    for (size_t i = 0; i < N_CROSS; ++i) {
        const cross_rule *r = &cross_rules[i];
        const ms_config_entry *a = ms_config_find(r->sa, r->ka);
        const ms_config_entry *b = ms_config_find(r->sb, r->kb);
        double va = get_number(c, a), vb = get_number(c, b);
        if (r->strict ? !(va < vb) : !(va <= vb)) {
            char sa[32], sb[32];
            fmt_double(sa, sizeof sa, va);
            fmt_double(sb, sizeof sb, vb);
            return ms_err_set(err, MS_ERR_ARG, "[%s] %s = %s: must be %s [%s] %s = %s (%s)",
                              a->section, a->key, sa, r->strict ? "<" : "<=", b->section,
                              b->key, sb, r->why);
        }
    }
    ms_err_clear(err);
    return MS_OK;
}

/* ---- public: load -------------------------------------------------------- */

typedef struct load_ctx {
    ms_config cfg;          /* the copy being filled */
    FILE *fp;
    const char *path;
    int line;               /* physical line of the last line handed to inih */
    int section_line;       /* line of the last [section] header */
    int indented;           /* the last line started with whitespace */
    int io_errno;           /* errno of a read error, 0 = none */
    int err_line;           /* line of our first error, 0 = none */
    int seen[N_ENTRIES];    /* line where each key was set in this file */
    ms_err e;
} load_ctx;

/* fgets-style reader for ini_parse_stream: counts lines, spots over-long
 * ones, and ends the stream after the first error. */
static char *load_reader(char *str, int num, void *stream)
{
    load_ctx *x = stream;
    if (x->err_line || x->io_errno)
        return NULL;
    errno = 0;
    if (!fgets(str, num, x->fp)) {
        if (ferror(x->fp))
            x->io_errno = errno ? errno : EIO;
        return NULL;
    }
    x->line++;
    size_t len = strlen(str);
    if (num > 1 && len == (size_t)num - 1 && str[len - 1] != '\n') {
        int ch = getc(x->fp);
        if (ch != EOF) {
            x->err_line = x->line;
            ms_err_set(&x->e, MS_ERR_PARSE,
                       "%s:%d: line longer than %d characters: '%.30s...' (shorten it, or "
                       "give the value with --set)",
                       x->path, x->line, num - 3 < LINE_MAX_CHARS ? num - 3 : LINE_MAX_CHARS,
                       str);
            return NULL;
        }
    }
    const char *p = str;
    if (x->line == 1 && (unsigned char)p[0] == 0xEF && (unsigned char)p[1] == 0xBB &&
        (unsigned char)p[2] == 0xBF)
        p += 3; /* UTF-8 byte order mark */
    x->indented = *p == ' ' || *p == '\t';
    while (*p == ' ' || *p == '\t')
        ++p;
    if (*p == '[')
        x->section_line = x->line;
    return str;
}

static int load_handler(void *user, const char *section, const char *name, const char *value)
{
    load_ctx *x = user;
    char where[600], where_sec[600];
    if (x->err_line)
        return 0;
    snprintf(where, sizeof where, "%s:%d", x->path, x->line);
    const ms_config_entry *e = ms_config_find(section, name);
    if (!e) {
        int line = section[0] && !find_section(section) && x->section_line ? x->section_line
                                                                           : x->line;
        snprintf(where_sec, sizeof where_sec, "%s:%d", x->path, line);
        unknown_error(&x->e, where_sec, where, section, name);
        x->err_line = line;
        return 0;
    }
    size_t i = (size_t)(e - entries);
    if (x->seen[i]) {
        ms_err_set(&x->e, MS_ERR_PARSE, "%s: [%s] %s given twice (first on line %d)%s", where,
                   e->section, e->key, x->seen[i],
                   x->indented ? "; an indented line continues the previous value" : "");
        x->err_line = x->line;
        return 0;
    }
    x->seen[i] = x->line;
    if (assign(&x->cfg, e, value ? value : "", where, &x->e)) {
        x->err_line = x->line;
        return 0;
    }
    return 1;
}

/* Text of line lineno of path (for syntax error messages), trimmed. */
static void fetch_line(const char *path, int lineno, char *buf, size_t n)
{
    char chunk[512];
    int line = 1;
    buf[0] = '\0';
    FILE *fp = fopen(path, "r");
    if (!fp)
        return;
    while (line <= lineno && fgets(chunk, sizeof chunk, fp)) {
        if (line == lineno) {
            append(buf, n, chunk);
        }
        if (strchr(chunk, '\n'))
            line++;
    }
    fclose(fp);
    const char *b = buf, *e = buf + strlen(buf);
    if (lineno == 1 && strncmp(buf, "\xEF\xBB\xBF", 3) == 0)
        b += 3; /* UTF-8 byte order mark */
    trim_span(&b, &e);
    memmove(buf, b, (size_t)(e - b));
    buf[e - b] = '\0';
}

int ms_config_load(ms_config *c, const char *path, ms_err *err)
{
    char shown[SHOW_BUF];
    if (!c || !path)
        return ms_err_set(err, MS_ERR_ARG, "ms_config_load: NULL argument");
    load_ctx *x = calloc(1, sizeof *x);
    if (!x)
        return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
    x->fp = fopen(path, "r");
    if (!x->fp) {
        int e = errno;
        free(x);
        return ms_err_set(err, MS_ERR_IO, "%s: cannot open: %s", path, strerror(e));
    }
    x->cfg = *c;
    x->path = path;
    int ret = ini_parse_stream(load_reader, x, load_handler, x);
    fclose(x->fp);

    int rc = MS_OK;
    if (ret == -2) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory while parsing", path);
    } else if (ret > 0 && (x->err_line == 0 || ret < x->err_line)) {
        char text[256];
        fetch_line(path, ret, text, sizeof text);
        rc = ms_err_set(err, MS_ERR_PARSE, "%s:%d: syntax error: '%s' (%s)", path, ret,
                        show(text, shown),
                        text[0] == '[' ? "section header without closing ']'"
                                       : "expected [section], key = value or a ; comment");
    } else if (x->err_line) {
        rc = x->e.code;
        if (err)
            *err = x->e;
    } else if (x->io_errno) {
        rc = ms_err_set(err, MS_ERR_IO, "%s:%d: read error: %s", path, x->line + 1,
                        strerror(x->io_errno));
    } else if (ret != 0) {
        rc = ms_err_set(err, MS_ERR_PARSE, "%s: INI parser failed (code %d)", path, ret);
    }
    if (rc == MS_OK) {
        *c = x->cfg;
        ms_err_clear(err);
    }
    free(x);
    return rc;
}

/* ---- public: writers ----------------------------------------------------- */

/* Word-wrapped "; text" comment lines. */
static void write_comment(FILE *fp, const char *text)
{
    const char *p = text;
    while (*p) {
        while (*p == ' ')
            ++p;
        const char *line_end = p, *q = p;
        while (*q) {
            const char *w = q;
            while (*w && *w != ' ')
                ++w;
            if (line_end != p && (size_t)(w - p) > COMMENT_WIDTH - 2)
                break;
            line_end = w;
            q = w;
            while (*q == ' ')
                ++q;
        }
        if (line_end == p)
            break;
        fprintf(fp, "; %.*s\n", (int)(line_end - p), p);
        p = line_end;
    }
}

/* "int, [0, 7], default 4" etc. for the INI comments and the docs. */
static void describe(char *buf, size_t n, const ms_config_entry *e, int markdown)
{
    char r[256];
    switch (e->type) {
    case MS_CFG_INT:
    case MS_CFG_DOUBLE: range_text(r, sizeof r, e); break;
    case MS_CFG_BOOL: snprintf(r, sizeof r, "true/false"); break;
    case MS_CFG_ENUM: join_choices(r, sizeof r, e, markdown ? ", " : " | "); break;
    case MS_CFG_STRING:
        snprintf(r, sizeof r, "%s%zu characters",
                 (e->flags & MS_CFG_EMPTY_OK) ? "may be empty, <= " : "<= ",
                 ms_config_string_max(e));
        break;
    case MS_CFG_DOUBLE_LIST: {
        char each[96];
        range_text(each, sizeof each, e);
        snprintf(r, sizeof r, "comma-separated%s%s%s%s, at most %d values%s",
                 each[0] ? ", each " : "", each,
                 (e->flags & MS_CFG_INCREASING) ? ", increasing" : "",
                 (e->flags & MS_CFG_EMPTY_OK) ? ", may be empty" : "", MS_CONFIG_LIST_MAX,
                 markdown ? "" : " (on one line)");
        break;
    }
    }
    if (!r[0])
        snprintf(r, sizeof r, "any");
    snprintf(buf, n, "%s", r);
}

int ms_config_write_ini(FILE *fp, const ms_config *c)
{
    char val[MS_CONFIG_STRLEN + 8], r[300], text[1024], why[300];
    int rc = MS_OK;
    fprintf(fp, "; morphosurf configuration: the effective value of every key.\n"
                "; This file can be loaded again as a configuration (see docs/config.md).\n");
    for (size_t s = 0; s < N_SECTIONS; ++s) {
        fprintf(fp, "\n[%s]\n", sections[s].name);
        write_comment(fp, sections[s].doc);
        for (size_t i = 0; i < N_ENTRIES; ++i) {
            const ms_config_entry *e = &entries[i];
            if (strcmp(e->section, sections[s].name) != 0)
                continue;
            describe(r, sizeof r, e, 0);
            snprintf(text, sizeof text, "%s, %s%s%s, default %s%s%s", type_name(e->type), r,
                     e->unit[0] ? ", unit " : "", e->unit, e->type == MS_CFG_STRING ? "\"" : "",
                     e->def, e->type == MS_CFG_STRING ? "\"" : "");
            fprintf(fp, "\n");
            write_comment(fp, e->doc);
            write_comment(fp, text);
            ms_config_format_value(c, e, val, sizeof val);
            if (e->type == MS_CFG_STRING &&
                (bounded_len(field_cptr(c, e), e->size) == e->size ||
                 string_problem(e, val, ms_config_string_max(e), why, sizeof why)))
                rc = MS_ERR_ARG;
            if (e->type == MS_CFG_DOUBLE_LIST) {
                ms_config_list l = get_list(c, e);
                if (list_problem(e, &l, why, sizeof why))
                    rc = MS_ERR_ARG;
            }
            if (val[0])
                fprintf(fp, "%s = %s\n", e->key, val);
            else
                fprintf(fp, "%s =\n", e->key);
        }
    }
    if (fflush(fp) != 0 || ferror(fp))
        return MS_ERR_IO;
    return rc;
}

static void json_string(FILE *fp, const char *s)
{
    fputc('"', fp);
    for (; *s; ++s) {
        unsigned char ch = (unsigned char)*s;
        if (ch == '"' || ch == '\\')
            fprintf(fp, "\\%c", ch);
        else if (ch < 0x20 || ch == 0x7f)
            fprintf(fp, "\\u%04x", (unsigned)ch);
        else
            fputc(ch, fp);
    }
    fputc('"', fp);
}

int ms_config_write_json(FILE *fp, const ms_config *c, int indent)
{
    char val[MS_CONFIG_STRLEN + 8];
    int pretty = indent >= 0;
    const char *nl = pretty ? "\n" : "";
    int in1 = pretty ? indent + 2 : 0, in2 = pretty ? indent + 4 : 0;
    fprintf(fp, "{%s", nl);
    for (size_t s = 0; s < N_SECTIONS; ++s) {
        fprintf(fp, "%*s\"%s\": {%s", in1, "", sections[s].name, nl);
        int first = 1;
        for (size_t i = 0; i < N_ENTRIES; ++i) {
            const ms_config_entry *e = &entries[i];
            if (strcmp(e->section, sections[s].name) != 0)
                continue;
            fprintf(fp, "%s%*s\"%s\": ", first ? "" : (pretty ? ",\n" : ", "), in2, "", e->key);
            first = 0;
            ms_config_format_value(c, e, val, sizeof val);
            if (e->type == MS_CFG_STRING || e->type == MS_CFG_ENUM) {
                json_string(fp, val);
            } else if (e->type == MS_CFG_DOUBLE_LIST) {
                ms_config_list l = get_list(c, e);
                fputc('[', fp);
                for (size_t k = 0; k < l.n && k < MS_CONFIG_LIST_MAX; ++k) {
                    char one[40];
                    fmt_double(one, sizeof one, l.v[k]);
                    fprintf(fp, "%s%s", k ? ", " : "", isfinite(l.v[k]) ? one : "null");
                }
                fputc(']', fp);
            } else if (e->type == MS_CFG_DOUBLE && !isfinite(get_double(c, e))) {
                fprintf(fp, "null"); /* JSON has no NaN/Inf; validate rejects them */
            } else {
                fprintf(fp, "%s", val);
            }
        }
        fprintf(fp, "%s%*s}%s%s", nl, in1, "", s + 1 < N_SECTIONS ? "," : "",
                pretty ? "\n" : (s + 1 < N_SECTIONS ? " " : ""));
    }
    fprintf(fp, "%*s}", pretty ? indent : 0, "");
    if (fflush(fp) != 0 || ferror(fp))
        return MS_ERR_IO;
    return MS_OK;
}

/* A Markdown table cell: '|' escaped. */
static void md_cell(FILE *fp, const char *s)
{
    for (; *s; ++s) {
        if (*s == '|')
            fputc('\\', fp);
        fputc(*s, fp);
    }
}

void ms_config_write_markdown(FILE *fp)
{
    char r[300];
    fprintf(fp,
            "# Configuration reference\n"
            "\n"
            "<!-- Generated by ms_config_write_markdown() from the table in src/config.c.\n"
            "     Do not edit by hand; regenerate from the build directory with\n"
            "     MS_WRITE_DOCS=1 ./test_config -->\n"
            "\n"
            "A run is configured by an INI file and by command-line overrides\n"
            "`--set section.key=value`.  Keys that are not given keep their defaults;\n"
            "the file is applied on top of the defaults and each `--set` on top of\n"
            "that, in order.\n"
            "\n"
            "## Syntax and rules\n"
            "\n"
            "- INI: `[section]` headers, `key = value` lines (`key: value` also works),\n"
            "  comment lines starting with `;` or `#`, and inline comments after ` ;`\n"
            "  (a semicolon preceded by whitespace).  Whitespace around keys and values\n"
            "  is ignored.  A line holds at most %d characters.\n"
            "- Section and key names are case-sensitive; bool and enum values are not.\n"
            "- bool: `true`/`false`, `yes`/`no` or `1`/`0`.  int: decimal, no fraction,\n"
            "  must fit a C `int`.  double: C syntax (`1e-3`, `0.5`), finite.  string:\n"
            "  no control characters and no ` ;`; the length limit keeps `key = value`\n"
            "  within one line.  enum: one of the listed names.  list: numbers separated\n"
            "  by commas (`0.5, 1, 2.5`), each a double in the given range; the list as\n"
            "  written must fit one line.\n"
            "- Every value is checked when it is read.  Trailing junk (`0.8x`), empty\n"
            "  values (unless \"may be empty\"), NaN/Inf, integer overflow, out-of-range\n"
            "  values, unknown sections and unknown keys are errors, reported on one\n"
            "  line as `file:line: [section] key = value: reason`, with the nearest\n"
            "  valid name suggested for a misspelt section or key.\n"
            "- A key given twice in one file is an error.  So is an indented line after\n"
            "  a key: INI reads it as a continuation of that key's value.\n"
            "- Ranges: `(a, b]` excludes a and includes b; `> 0` means strictly\n"
            "  positive.  Numbers use the C locale (decimal point `.`).\n"
            "- Checked after all values are applied:\n",
            LINE_MAX_CHARS);
    for (size_t i = 0; i < N_CROSS; ++i)
        fprintf(fp, "  - `[%s] %s` %s `[%s] %s` (%s)\n", cross_rules[i].sa, cross_rules[i].ka,
                cross_rules[i].strict ? "<" : "<=", cross_rules[i].sb, cross_rules[i].kb,
                cross_rules[i].why);
    for (size_t s = 0; s < N_SECTIONS; ++s) {
        fprintf(fp, "\n## [%s]\n\n%s\n\n", sections[s].name, sections[s].doc);
        fprintf(fp, "| key | type | default | range | unit | meaning |\n"
                    "|-----|------|---------|-------|------|---------|\n");
        for (size_t i = 0; i < N_ENTRIES; ++i) {
            const ms_config_entry *e = &entries[i];
            if (strcmp(e->section, sections[s].name) != 0)
                continue;
            describe(r, sizeof r, e, 1);
            fprintf(fp, "| `%s` | %s | ", e->key, type_name(e->type));
            if (e->type == MS_CFG_STRING)
                fprintf(fp, "`\"%s\"`", e->def);
            else if (e->type == MS_CFG_DOUBLE_LIST && !e->def[0])
                fprintf(fp, "(none)");
            else
                fprintf(fp, "`%s`", e->def);
            fprintf(fp, " | ");
            md_cell(fp, r);
            fprintf(fp, " | ");
            md_cell(fp, e->unit[0] ? e->unit : "-");
            fprintf(fp, " | ");
            md_cell(fp, e->doc);
            fprintf(fp, " |\n");
        }
    }
}
