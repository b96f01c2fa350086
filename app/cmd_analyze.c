/*
 * morphosurf analyze: the paper's measurements on finished run directories
 * (docs/analysis.md has every output file and formula).
 *
 * One run: surface.pvd -> per frame the mean curvature statistics and the
 * spherical-harmonic descriptors (src/shapesh.h; frames that are not
 * star-shaped about the origin are skipped with a warning); cells.csv ->
 * neighbour statistics, the six axes when exactly 12 cells have five
 * neighbours, the collective rotation of the centres (angular momentum and
 * a rigid-rotation fit), and the global velocity field over a lag (cells.pvd gives the
 * phase-field weights; without it a Gaussian of the cell radius is used).
 * Tidy CSV tables go to RUN_DIR/analysis/ (or --out), each figure as a
 * gnuplot script next to its PNG (gnuplot is run when installed).
 *
 * Several runs: each is analysed as above into its own RUN_DIR/analysis/,
 * and one row per run goes to runs.csv in --out (default "analysis-runs"),
 * with diagrams against V_r and v0.
 *
 * Exit codes (cli.h): 2 for a missing or malformed run directory or bad
 * options, 3 when outputs cannot be written, 0 otherwise (warnings go to
 * stderr).
 */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include "analysis.h"
#include "cli.h"
#include "config.h"
#include "geometry.h"
#include "contour.h"
#include "meshio.h"
#include "minkowski.h"
#include "shapesh.h"
#include "status.h"

#define PATH_LEN 4200

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: morphosurf analyze RUN_DIR [RUN_DIR...] [options]\n"
            "Measure a finished run directory (or several) as in the paper: shape\n"
            "descriptors q_l, shape change, <H> and <|grad H|>, neighbour statistics,\n"
            "<H> at 5- and 6-neighbour cells, the six axes of N = 32, the global velocity\n"
            "field; tidy CSV tables and gnuplot figures (docs/analysis.md).\n"
            "  --out DIR       output directory (one run: default RUN_DIR/analysis; several\n"
            "                  runs: runs.csv and diagrams, default analysis-runs, each run's\n"
            "                  own tables still in RUN_DIR/analysis)\n"
            "  --lmax L        largest degree of the shape descriptors (default 12)\n"
            "  --lag T         time lag of the velocity field (default 5)\n"
            "  --shape-lag T   lag of the relative shape change (default 0.125)\n"
            "  --t-start T     leave frames before T out of the run averages (default 0)\n"
            "  --no-plots      no gnuplot scripts or figures\n"
            "  --quiet         no progress lines\n"
            "exit codes: 0 ok, 2 missing/malformed run directory or bad option,\n"
            "            3 outputs cannot be written\n");
}

typedef struct anl_opts {
    const char *out;
    int lmax;
    double lag, shape_lag, t_start;
    int plots, quiet;
} anl_opts;

/* One row of runs.csv (time averages over the frames at t >= t_start). */
typedef struct run_row {
    const char *dir;
    int ok;
    int ncells;
    double v0, vr_target, final_time, final_vr, final_energy;
    double mean_H, mean_grad_H, mean_H5, mean_H6, neigh_mean, neigh_std;
    double qt0, qt2, qt3, rel_change, abs_change, mean_speed;
    double angular_momentum, rigid_fraction; /* rotation.csv means */
} run_row;

static int join(char *buf, const char *dir, const char *file)
{
    int k = snprintf(buf, PATH_LEN, "%s/%s", dir, file);
    if (k < 0 || k >= PATH_LEN) {
        cli_error("path too long: %s/%s", dir, file);
        return -1;
    }
    return 0;
}

/* ---- output files: written as name.tmp, renamed at the end --------------- */

typedef struct ofile {
    FILE *fp;
    char path[PATH_LEN], tmp[PATH_LEN + 8];
} ofile;

static int of_open(ofile *o, const char *dir, const char *name, const char *header)
{
    o->fp = NULL;
    if (join(o->path, dir, name) < 0)
        return EXIT_IO;
    snprintf(o->tmp, sizeof o->tmp, "%s.tmp", o->path);
    o->fp = fopen(o->tmp, "w");
    if (!o->fp) {
        cli_error("cannot create %s: %s", o->tmp, strerror(errno));
        return EXIT_IO;
    }
    if (header)
        fprintf(o->fp, "%s\n", header);
    return 0;
}

static int of_close(ofile *o)
{
    if (!o->fp)
        return 0;
    int bad = ferror(o->fp);
    bad |= fclose(o->fp) != 0;
    o->fp = NULL;
    if (bad || rename(o->tmp, o->path) != 0) {
        cli_error("cannot write %s: %s", o->path, strerror(errno));
        remove(o->tmp);
        return EXIT_IO;
    }
    return 0;
}

/* CSV number: %.10g, "nan" for NaN (pandas and gnuplot read it). */
static void csv_num(FILE *fp, double v, int last)
{
    if (isnan(v))
        fputs("nan", fp);
    else
        fprintf(fp, "%.10g", v);
    fputc(last ? '\n' : ',', fp);
}

/* ---- gnuplot ----------------------------------------------------------- */

/* 1 if gnuplot ran, 0 if it is not installed (warned once), -1 on failure. */
static int run_gnuplot(const char *dir, const char *script, int *missing)
{
    if (*missing)
        return 0;
    fflush(NULL);
    pid_t pid = fork();
    if (pid < 0)
        return -1;
    if (pid == 0) {
        if (chdir(dir) != 0)
            _exit(126);
        /* gnuplot's chatter (empty ranges, ...) goes to gnuplot.log */
        FILE *log = freopen("gnuplot.log", "a", stderr);
        if (log)
            dup2(fileno(log), STDOUT_FILENO);
        execlp("gnuplot", "gnuplot", script, (char *)NULL);
        _exit(127);
    }
    int st = 0;
    while (waitpid(pid, &st, 0) < 0)
        if (errno != EINTR)
            return -1;
    if (WIFEXITED(st) && WEXITSTATUS(st) == 127) {
        *missing = 1;
        fprintf(stderr, "morphosurf: warning: gnuplot not found; the .gp scripts are kept in "
                        "%s (run gnuplot NAME.gp there)\n", dir);
        return 0;
    }
    if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) {
        fprintf(stderr, "morphosurf: warning: gnuplot failed on %s/%s (see %s/gnuplot.log)\n",
                dir, script, dir);
        return -1;
    }
    return 1;
}

/* Write NAME.gp (common preamble + body) and run it to NAME.png. */
static int figure(const char *dir, const char *name, const char *title, const char *body,
                  int *missing)
{
    char gp[256];
    snprintf(gp, sizeof gp, "%s.gp", name);
    ofile o;
    int rc = of_open(&o, dir, gp, NULL);
    if (rc)
        return rc;
    fprintf(o.fp,
            "# %s -- written by morphosurf analyze; run: gnuplot %s\n"
            "set terminal pngcairo size 900,600 noenhanced\n"
            "set output '%s.png'\n"
            "set datafile separator ','\n"
            "set datafile missing 'nan'\n"
            "set key outside right top\n"
            "set grid\n"
            "set title \"%s\"\n"
            "%s",
            name, gp, name, title, body);
    if ((rc = of_close(&o)) != 0)
        return rc;
    run_gnuplot(dir, gp, missing);
    return 0;
}

/* ---- small readers --------------------------------------------------------- */

static int is_dir(const char *p)
{
    struct stat st;
    return stat(p, &st) == 0 && S_ISDIR(st.st_mode);
}

static int is_file(const char *p)
{
    struct stat st;
    return stat(p, &st) == 0 && S_ISREG(st.st_mode);
}

/* A top-level number of summary.json ("key": number at depth 1), NaN if
 * absent or not a number.  Strings are skipped with their escapes. */
static double json_top_number(const char *s, const char *key)
{
    size_t kl = strlen(key);
    int depth = 0;
    for (const char *p = s; p && *p; ++p) {
        if (*p == '{' || *p == '[')
            depth++;
        else if (*p == '}' || *p == ']')
            depth--;
        else if (*p == '"') {
            const char *q = p + 1;
            while (*q && *q != '"')
                q += (*q == '\\' && q[1]) ? 2 : 1;
            if (!*q)
                return NAN;
            if (depth == 1 && (size_t)(q - p - 1) == kl && !memcmp(p + 1, key, kl)) {
                const char *c = q + 1;
                while (*c == ' ' || *c == '\t' || *c == '\n' || *c == '\r')
                    ++c;
                if (*c == ':') {
                    char *end;
                    double v = strtod(c + 1, &end);
                    return end == c + 1 ? NAN : v;
                }
            }
            p = q;
        }
    }
    return NAN;
}

static char *slurp_text(const char *path, size_t limit)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return NULL;
    char *s = malloc(limit + 1);
    size_t n = s ? fread(s, 1, limit, fp) : 0;
    fclose(fp);
    if (s)
        s[n] = '\0';
    return s;
}

/* cells.csv: frames of (time, per-cell centre, area, neighbour count). */
typedef struct cells_series {
    int nt, ncell;
    double *t;    /* [nt] */
    double *c;    /* [nt][ncell][3] */
    double *area; /* [nt][ncell] */
    int *nn;      /* [nt][ncell] */
} cells_series;

static void cells_free(cells_series *s)
{
    free(s->t);
    free(s->c);
    free(s->area);
    free(s->nn);
    memset(s, 0, sizeof *s);
}

/* Parse cells.csv (header "time,cell,cx,cy,cz,area,n_neigh,..."): rows
 * are read into flat arrays, then grouped by time; the rows of one time
 * must list cells 0..n-1 in order, every frame the same n, times
 * increasing.  Returns 0, or EXIT_USAGE with a message naming file and line. */
static int cells_read(const char *path, cells_series *s)
{
    memset(s, 0, sizeof *s);
    FILE *fp = fopen(path, "r");
    if (!fp) {
        cli_error("%s: cannot open: %s", path, strerror(errno));
        return EXIT_USAGE;
    }
    char line[1024];
    long ln = 1;
    int rc = 0;
    size_t nrow = 0, cap = 0;
    double *rv = NULL; /* [nrow][7] */
    if (!fgets(line, sizeof line, fp) ||
        strncmp(line, "time,cell,cx,cy,cz,area,n_neigh", 31) != 0) {
        cli_error("%s:1: not a cells.csv (expected the header time,cell,cx,cy,cz,area,n_neigh,...)",
                  path);
        fclose(fp);
        return EXIT_USAGE;
    }
    while (!rc && fgets(line, sizeof line, fp)) {
        ln++;
        if (!strchr(line, '\n') && !feof(fp)) {
            cli_error("%s:%ld: line too long", path, ln);
            rc = EXIT_USAGE;
            break;
        }
        if (nrow == cap) {
            size_t nc = cap ? 2 * cap : 256;
            double *nr = realloc(rv, nc * 7 * sizeof *nr);
            if (!nr) {
                cli_error("%s: out of memory", path);
                rc = EXIT_NUMERIC;
                break;
            }
            rv = nr;
            cap = nc;
        }
        double *v = rv + 7 * nrow;
        char *p = line, *end;
        int k;
        for (k = 0; k < 7; ++k) {
            v[k] = strtod(p, &end);
            if (end == p || !isfinite(v[k]) ||
                (*end != ',' && *end != '\n' && *end != '\0' && *end != '\r'))
                break;
            p = *end == ',' ? end + 1 : end;
        }
        if (k < 7) {
            cli_error("%s:%ld: expected 7 leading numbers time,cell,cx,cy,cz,area,n_neigh", path,
                      ln);
            rc = EXIT_USAGE;
            break;
        }
        nrow++;
    }
    fclose(fp);
    /* group: count frames and check the cell numbering */
    size_t r = 0;
    int nt = 0, ncell = -1;
    while (!rc && r < nrow) {
        size_t r0 = r;
        while (r < nrow && rv[7 * r] == rv[7 * r0])
            ++r;
        int n = (int)(r - r0);
        if (ncell < 0)
            ncell = n;
        long line_of = (long)r0 + 2;
        if (n != ncell) {
            cli_error("%s:%ld: frame at t = %g has %d cells, the first had %d", path, line_of,
                      rv[7 * r0], n, ncell);
            rc = EXIT_USAGE;
        } else if (nt > 0 && !(rv[7 * r0] > rv[7 * (r0 - 1)])) {
            cli_error("%s:%ld: time %g is not after %g", path, line_of, rv[7 * r0],
                      rv[7 * (r0 - 1)]);
            rc = EXIT_USAGE;
        }
        for (int i = 0; !rc && i < n; ++i) {
            const double *v = rv + 7 * (r0 + (size_t)i);
            if (v[1] != i || v[6] < 0 || v[6] > MS_ANL_NEIGH_MAX || v[6] != floor(v[6])) {
                cli_error("%s:%ld: expected cell %d with an integer neighbour count in [0, %d]",
                          path, line_of + i, i, MS_ANL_NEIGH_MAX);
                rc = EXIT_USAGE;
            }
        }
        nt++;
    }
    if (!rc && nrow == 0) {
        cli_error("%s: no rows", path);
        rc = EXIT_USAGE;
    }
    if (!rc) {
        s->nt = nt;
        s->ncell = ncell;
        s->t = malloc((size_t)nt * sizeof *s->t);
        s->c = malloc(nrow * 3 * sizeof *s->c);
        s->area = malloc(nrow * sizeof *s->area);
        s->nn = malloc(nrow * sizeof *s->nn);
        if (!s->t || !s->c || !s->area || !s->nn) {
            cli_error("%s: out of memory", path);
            rc = EXIT_NUMERIC;
        }
    }
    for (size_t q = 0; !rc && q < nrow; ++q) {
        const double *v = rv + 7 * q;
        if (q % (size_t)ncell == 0)
            s->t[q / (size_t)ncell] = v[0];
        memcpy(s->c + 3 * q, v + 2, 3 * sizeof(double));
        s->area[q] = v[5];
        s->nn[q] = (int)v[6];
    }
    free(rv);
    if (rc)
        cells_free(s);
    return rc;
}

/* ---- per-frame results --------------------------------------------------- */

typedef struct frame_res {
    double t;
    int shape_ok;
    double mean_H, grad_H, H5, H6, area, volume, energy;
    double centre[3]; /* area-weighted centroid of the surface */
    double gyr[3];    /* eigenvalues of the surface's gyration tensor, ascending */
    double axis[3];   /* unit eigenvector of the largest: the long axis */
    double *ql, *qt;  /* [lmax+1] */
    double *re, *im;  /* [(lmax+1)^2] */
} frame_res;

/* Index of the entry of times[0..n) equal to t (to 1e-9 relative), or -1. */
static int find_time(int n, const double *times, double t)
{
    for (int i = 0; i < n; ++i)
        if (fabs(times[i] - t) <= 1e-9 * fmax(1.0, fabs(t)))
            return i;
    return -1;
}

static void pvd_path(char *buf, const char *pvd_dir, const char *file)
{
    if (file[0] == '/')
        snprintf(buf, PATH_LEN, "%s", file);
    else
        snprintf(buf, PATH_LEN, "%s/%s", pvd_dir, file);
}

/*
 * ---- HOOK: per-cell Minkowski tensors -----------------------------------
 * For every cell frame and cell i: phi_i at each fine vertex from the two
 * largest phase fields written there,
 *     phi_i = phi_max     where cell_max == i,
 *             phi_second  where cell_second == i,
 *             -1          elsewhere,
 * then the cell contour {phi_i = 0} (src/contour.h) and its irreducible
 * surface Minkowski measures mu_p (src/minkowski.h), tabulated as
 * minkowski.csv (time, cell, n_neigh, p, mu_p) with a figure of mu_p per
 * cell over time coloured by neighbour count (minkowski_frame and the
 * loop in analyze_run).
 */
static void cell_phi(const ms_vtp_field *cmax, const ms_vtp_field *pmax,
                     const ms_vtp_field *csec, const ms_vtp_field *psec, int nv, int cell,
                     double *phi)
{
    for (int v = 0; v < nv; ++v) {
        if (cmax->idata[v] == cell)
            phi[v] = pmax->data[v];
        else if (csec->idata[v] == cell)
            phi[v] = psec->data[v];
        else
            phi[v] = -1.0;
    }
}

#define MK_NP (MS_MINK_PMAX_DEFAULT + 1)

/* Per-cell mu_p (p = 0 .. MS_MINK_PMAX_DEFAULT) of one cell frame into
 * mu_out[cell * MK_NP + p] (minkowski.csv reports p >= MS_MINK_PMIN_DEFAULT): for cell
 * i the zero level set of phi_i (cell_phi) on the triangles where cell i is
 * one of the two largest fields, smoothed with the paper's 7-point mean,
 * and mu_p of its longest closed loop (curvature-compensated).  Cells
 * without a closed contour get NaN.  Returns 0, or an exit code. */
static int minkowski_frame(const ms_vtp *cf, int ncell, double *mu_out)
{
    const ms_vtp_field *cmax = NULL, *pmax = NULL, *csec = NULL, *psec = NULL;
    ms_err err = {0};
    if (ms_vtp_require(cf, 0, "cell_max", 1, 1, &cmax, &err) < 0 ||
        ms_vtp_require(cf, 0, "phi_max", 0, 1, &pmax, &err) < 0 ||
        ms_vtp_require(cf, 0, "cell_second", 1, 1, &csec, &err) < 0 ||
        ms_vtp_require(cf, 0, "phi_second", 0, 1, &psec, &err) < 0) {
        cli_error("%s", err.msg);
        return EXIT_USAGE;
    }
    const ms_mesh *m = &cf->mesh;
    ms_geom g = {0};
    if (ms_geom_init(&g, m, &err) < 0) {
        cli_error("%s: %s", cf->path, err.msg);
        return EXIT_USAGE;
    }
    double *phi = malloc((size_t)m->nv * sizeof *phi);
    int *tid = malloc((size_t)m->nf * sizeof *tid), *ltri = malloc((size_t)m->nf * 3 * sizeof *ltri);
    int rc = 0;
    if (!phi || !tid || !ltri) {
        cli_error("out of memory");
        rc = EXIT_NUMERIC;
    }
    for (int i = 0; i < ncell && !rc; ++i) {
        cell_phi(cmax, pmax, csec, psec, m->nv, i, phi);
        int nsub = 0;
        for (int tr = 0; tr < m->nf; ++tr) {
            const int *f = m->f + 3 * tr;
            if (phi[f[0]] > -1 || phi[f[1]] > -1 || phi[f[2]] > -1) {
                memcpy(ltri + 3 * nsub, f, 3 * sizeof(int)); /* field indexed globally */
                tid[nsub++] = tr;
            }
        }
        double *mu = mu_out + (size_t)i * MK_NP;
        for (int p = 0; p < MK_NP; ++p)
            mu[p] = NAN;
        ms_contour c = {0};
        int crc = nsub > 0 ? ms_contour_extract_subset(m->nv, m->x, m->nf, m->f, g.normal, nsub,
                                                       tid, ltri, m->nv, phi, &c, &err)
                           : MS_ERR_ARG;
        if (crc >= 0 && c.nclosed > 0 && ms_contour_smooth(&c, MS_CONTOUR_SMOOTH_WINDOW, &err) >= 0) {
            int best = -1;
            double bl = -1;
            for (int k = 0; k < c.nchain; ++k)
                if (c.closed[k] && ms_contour_length(&c, k) > bl) {
                    bl = ms_contour_length(&c, k);
                    best = k;
                }
            if (best >= 0 &&
                ms_minkowski_contour(&c, best, MS_MINK_PMAX_DEFAULT, 0, mu, NULL, &err) < 0)
                fprintf(stderr, "morphosurf: warning: %s: cell %d: %s\n", cf->path, i, err.msg);
        }
        ms_contour_free(&c);
    }
    free(phi);
    free(tid);
    free(ltri);
    ms_geom_free(&g);
    return rc;
}

/* ---- one run ------------------------------------------------------------- */

typedef struct run_ctx {
    const anl_opts *o;
    const char *dir;
    char out[PATH_LEN];
    int gnuplot_missing;
    int L; /* lmax + 1 */
    int ncell;
} run_ctx;

/* Read and measure the surface frames. */
static int surface_frames(run_ctx *x, const ms_pvd *pvd, frame_res *fr, int *nskip)
{
    const int L = x->L, lmax = x->o->lmax;
    *nskip = 0;
    for (int n = 0; n < pvd->n; ++n) {
        frame_res *f = &fr[n];
        char p[PATH_LEN];
        pvd_path(p, x->dir, pvd->file[n]);
        ms_err err = {0};
        ms_vtp v;
        int rc = ms_vtp_read(p, &v, &err);
        if (rc < 0) {
            cli_error("%s", err.msg);
            return rc == MS_ERR_NOMEM ? EXIT_NUMERIC : EXIT_USAGE;
        }
        ms_geom g = {0};
        if (v.mesh.nf < 4 || (rc = ms_geom_init(&g, &v.mesh, &err)) < 0) {
            cli_error("%s: not a closed surface%s%s", p, v.mesh.nf < 4 ? "" : ": ",
                      v.mesh.nf < 4 ? "" : err.msg);
            ms_vtp_free(&v);
            return EXIT_USAGE;
        }
        const ms_vtp_field *fH = ms_vtp_find(&v, 0, "H");
        const double *H = (fH && !fH->is_int && fH->ncomp == 1) ? fH->data : g.H;
        const ms_vtp_field *fk = ms_vtp_find(&v, 0, "kappa");
        const double *kap = (fk && !fk->is_int && fk->ncomp == 1) ? fk->data : NULL;
        f->area = g.area;
        f->volume = g.volume;
        double evec[9];
        ms_geom_gyration(&g, &v.mesh, f->centre, f->gyr, evec);
        for (int r = 0; r < 3; ++r)
            f->axis[r] = evec[3 * r + 2];
        f->energy = ms_geom_bending_energy(&g, kap) / (8 * M_PI);
        rc = ms_anl_surface_curvature(&v.mesh, H, &f->mean_H, &f->grad_H, NULL, &err);
        if (rc < 0) {
            cli_error("%s: %s", p, err.msg);
            ms_geom_free(&g);
            ms_vtp_free(&v);
            return EXIT_USAGE;
        }
        f->H5 = f->H6 = NAN;
        const ms_vtp_field *fn = ms_vtp_find(&v, 0, "n_neigh");
        if (fn && fn->is_int && fn->ncomp == 1) {
            ms_anl_class_mean(&v.mesh, H, fn->idata, 5, &f->H5, NULL, NULL);
            ms_anl_class_mean(&v.mesh, H, fn->idata, 6, &f->H6, NULL, NULL);
        }
        ms_sh sh;
        /* about the centroid: the descriptors do not change when the
         * vesicle as a whole drifts (the surface flow does not pin it) */
        rc = ms_sh_analyse(&v.mesh, f->centre, lmax, &sh, &err);
        if (rc < 0) {
            fprintf(stderr, "morphosurf: warning: %s (t = %g): %s; frame left out of the shape "
                            "descriptors\n", p, f->t, err.msg);
            f->shape_ok = 0;
            (*nskip)++;
        } else {
            f->shape_ok = 1;
            ms_sh_invariants(&sh, f->ql, f->qt);
            memcpy(f->re, sh.re, (size_t)L * (size_t)L * sizeof(double));
            memcpy(f->im, sh.im, (size_t)L * (size_t)L * sizeof(double));
            ms_sh_free(&sh);
        }
        ms_geom_free(&g);
        ms_vtp_free(&v);
        if (!x->o->quiet && (n + 1) % 50 == 0)
            fprintf(stderr, "  %s: %d of %d surface frames\n", x->dir, n + 1, pvd->n);
    }
    return 0;
}

static int write_shape_tables(run_ctx *x, int nt, const frame_res *fr, run_row *row)
{
    const int L = x->L;
    ofile a, b, c;
    int rc;
    if ((rc = of_open(&a, x->out, "shape_descriptors.csv", "time,l,q_l,q_tilde_l")))
        return rc;
    for (int l = 0; l < L; ++l)
        for (int n = 0; n < nt; ++n)
            if (fr[n].shape_ok) {
                fprintf(a.fp, "%.10g,%d,", fr[n].t, l);
                csv_num(a.fp, fr[n].ql[l], 0);
                csv_num(a.fp, fr[n].qt[l], 1);
            }
    if ((rc = of_close(&a)))
        return rc;
    if ((rc = of_open(&b, x->out, "shape_qlm.csv", "time,l,m,re,im,abs")))
        return rc;
    for (int l = 0; l < L; ++l)
        for (int m = -l; m <= l; ++m)
            for (int n = 0; n < nt; ++n)
                if (fr[n].shape_ok) {
                    int k = l * l + l + m;
                    fprintf(b.fp, "%.10g,%d,%d,", fr[n].t, l, m);
                    csv_num(b.fp, fr[n].re[k], 0);
                    csv_num(b.fp, fr[n].im[k], 0);
                    csv_num(b.fp, hypot(fr[n].re[k], fr[n].im[k]), 1);
                }
    if ((rc = of_close(&b)))
        return rc;
    /* shape change over the star-shaped frames at t >= t_start */
    int ns = 0;
    double *t = malloc((size_t)(nt ? nt : 1) * sizeof *t);
    double *qt = malloc((size_t)(nt ? nt : 1) * (size_t)L * sizeof *qt);
    double *rel = malloc((size_t)(nt ? nt : 1) * sizeof *rel);
    double *ab = malloc((size_t)(nt ? nt : 1) * sizeof *ab);
    if (!t || !qt || !rel || !ab) {
        free(t);
        free(qt);
        free(rel);
        free(ab);
        cli_error("out of memory");
        return EXIT_NUMERIC;
    }
    for (int n = 0; n < nt; ++n)
        if (fr[n].shape_ok && fr[n].t >= x->o->t_start - 1e-12) {
            t[ns] = fr[n].t;
            memcpy(qt + (size_t)ns * (size_t)L, fr[n].qt, (size_t)L * sizeof(double));
            ns++;
        }
    row->rel_change = row->abs_change = NAN;
    rc = 0;
    if (ns >= 1) {
        ms_err err = {0};
        if (ms_anl_shape_change_terms(ns, t, qt, x->o->lmax, x->o->shape_lag, rel, ab, &err) < 0) {
            cli_error("%s: %s", x->dir, err.msg);
            rc = EXIT_USAGE;
        }
        if (!rc && ns >= 2)
            ms_sh_shape_change(ns, t, qt, x->o->lmax, x->o->shape_lag, &row->rel_change,
                               &row->abs_change, NULL);
        if (!rc && (rc = of_open(&c, x->out, "shape_change.csv",
                                 "time,relative_change,absolute_change")) == 0) {
            for (int n = 0; n < ns; ++n) {
                fprintf(c.fp, "%.10g,", t[n]);
                csv_num(c.fp, rel[n], 0);
                csv_num(c.fp, ab[n], 1);
            }
            rc = of_close(&c);
        }
    }
    free(t);
    free(qt);
    free(rel);
    free(ab);
    return rc;
}

/* The velocity field of cells frame n (partner k) on the matching surface
 * frame; one row of velocity.csv and velocity_NNNNNN.vtp. */
static int velocity_frame(run_ctx *x, const cells_series *cs, int n, int k, const ms_pvd *spvd,
                          const ms_pvd *cpvd, FILE *csv, double *mean_speed_out)
{
    int s = find_time(spvd->n, spvd->time, cs->t[n]);
    if (s < 0) {
        fprintf(stderr, "morphosurf: warning: %s: no surface frame at t = %g for the velocity "
                        "field\n", x->dir, cs->t[n]);
        return 0;
    }
    const int nc = cs->ncell;
    double *vc = malloc((size_t)nc * 3 * sizeof *vc);
    if (!vc) {
        cli_error("out of memory");
        return EXIT_NUMERIC;
    }
    double lag = cs->t[k] - cs->t[n];
    ms_anl_cell_velocities(nc, cs->c + (size_t)n * (size_t)nc * 3, cs->c + (size_t)k * (size_t)nc * 3,
                           lag, vc);
    double am = 0, cell_speed = 0;
    for (int i = 0; i < nc; ++i) {
        am += cs->area[(size_t)n * (size_t)nc + (size_t)i] / nc;
        cell_speed += sqrt(vc[3 * i] * vc[3 * i] + vc[3 * i + 1] * vc[3 * i + 1] +
                           vc[3 * i + 2] * vc[3 * i + 2]) / nc;
    }
    double R = sqrt(fmax(am, 0) / M_PI);
    char p[PATH_LEN];
    pvd_path(p, x->dir, spvd->file[s]);
    ms_err err = {0};
    ms_vtp sv = {0}, cv = {0};
    double *vel = NULL, *vn = NULL, *vt = NULL, *mass = NULL;
    int rc = 0;
    const char *method = "gauss";
    if (ms_vtp_read(p, &sv, &err) < 0) {
        cli_error("%s", err.msg);
        rc = EXIT_USAGE;
        goto done;
    }
    const int nv = sv.mesh.nv;
    vel = malloc((size_t)nv * 3 * sizeof *vel);
    vn = malloc((size_t)nv * sizeof *vn);
    vt = malloc((size_t)nv * sizeof *vt);
    mass = malloc((size_t)nv * sizeof *mass);
    if (!vel || !vn || !vt || !mass) {
        cli_error("out of memory");
        rc = EXIT_NUMERIC;
        goto done;
    }
    const ms_vtp_field *fnrm = ms_vtp_find(&sv, 0, "normal");
    const double *nrm = (fnrm && !fnrm->is_int && fnrm->ncomp == 3) ? fnrm->data : NULL;
    int c = cpvd ? find_time(cpvd->n, cpvd->time, cs->t[n]) : -1;
    int done_phase = 0;
    if (c >= 0) {
        char cp[PATH_LEN];
        pvd_path(cp, x->dir, cpvd->file[c]);
        const ms_vtp_field *f1 = NULL, *p1 = NULL, *f2 = NULL, *p2 = NULL;
        if (ms_vtp_read(cp, &cv, &err) < 0 || ms_vtp_require(&cv, 0, "cell_max", 1, 1, &f1, &err) < 0 ||
            ms_vtp_require(&cv, 0, "phi_max", 0, 1, &p1, &err) < 0 ||
            ms_vtp_require(&cv, 0, "cell_second", 1, 1, &f2, &err) < 0 ||
            ms_vtp_require(&cv, 0, "phi_second", 0, 1, &p2, &err) < 0) {
            fprintf(stderr, "morphosurf: warning: %s; using Gaussian cell weights\n", err.msg);
        } else if (ms_anl_velocity_phase(&sv.mesh, nrm, nc, vc, R, &cv.mesh, f1->idata, p1->data,
                                         f2->idata, p2->data, vel, vn, vt, &err) < 0) {
            fprintf(stderr, "morphosurf: warning: %s: %s; using Gaussian cell weights\n", cp,
                    err.msg);
        } else {
            done_phase = 1;
            method = "phase";
        }
    }
    if (!done_phase &&
        ms_anl_velocity_gauss(&sv.mesh, nrm, nc, cs->c + (size_t)n * (size_t)nc * 3, vc, R, vel,
                              vn, vt, &err) < 0) {
        cli_error("%s: velocity field: %s", p, err.msg);
        rc = EXIT_USAGE;
        goto done;
    }
    if (ms_anl_vertex_areas(&sv.mesh, mass, &err) < 0) {
        cli_error("%s: %s", p, err.msg);
        rc = EXIT_USAGE;
        goto done;
    }
    double A = 0, ms = 0, mn = 0, mt = 0, tmax = 0;
    for (int i = 0; i < nv; ++i) {
        A += mass[i];
        ms += mass[i] * sqrt(vel[3 * i] * vel[3 * i] + vel[3 * i + 1] * vel[3 * i + 1] +
                             vel[3 * i + 2] * vel[3 * i + 2]);
        mn += mass[i] * fabs(vn[i]);
        mt += mass[i] * vt[i];
        tmax = fmax(tmax, vt[i]);
    }
    char name[64];
    snprintf(name, sizeof name, "velocity_%06d.vtp", s);
    char vp[PATH_LEN];
    if (join(vp, x->out, name) < 0) {
        rc = EXIT_IO;
        goto done;
    }
    ms_field pf[3] = {{"velocity", 3, vel}, {"v_normal", 1, vn}, {"v_tangential_magnitude", 1, vt}};
    if (ms_vtp_write(vp, &sv.mesh, pf, 3, NULL, 0, NULL, 0, NULL, 0, &err) < 0) {
        cli_error("%s", err.msg);
        rc = EXIT_IO;
        goto done;
    }
    fprintf(csv, "%.10g,%.10g,%s,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%s\n", cs->t[n], lag, method,
            R, cell_speed, ms / A, mn / A, mt / A, tmax, name);
    *mean_speed_out = ms / A;
done:
    free(vc);
    free(vel);
    free(vn);
    free(vt);
    free(mass);
    ms_vtp_free(&sv);
    ms_vtp_free(&cv);
    return rc;
}

static int cells_tables(run_ctx *x, const cells_series *cs, const ms_pvd *spvd,
                        const frame_res *fr,
                        const ms_pvd *cpvd, run_row *row)
{
    const int nt = cs->nt, nc = cs->ncell;
    int rc;
    ofile a, b;
    /* neighbour histogram per frame, rectangular over the counts seen */
    int kmin = MS_ANL_NEIGH_MAX, kmax = 0;
    for (size_t i = 0; i < (size_t)nt * (size_t)nc; ++i) {
        kmin = cs->nn[i] < kmin ? cs->nn[i] : kmin;
        kmax = cs->nn[i] > kmax ? cs->nn[i] : kmax;
    }
    int (*hist)[MS_ANL_NEIGH_MAX + 1] = malloc((size_t)nt * sizeof *hist);
    double *mean = malloc((size_t)nt * sizeof *mean), *sd = malloc((size_t)nt * sizeof *sd);
    if (!hist || !mean || !sd) {
        free(hist);
        free(mean);
        free(sd);
        cli_error("out of memory");
        return EXIT_NUMERIC;
    }
    for (int n = 0; n < nt; ++n)
        ms_anl_neighbour_stats(nc, cs->nn + (size_t)n * (size_t)nc, hist[n], &mean[n], &sd[n],
                               NULL);
    rc = of_open(&a, x->out, "neighbours.csv", "time,n_neigh,count");
    for (int k = kmin; !rc && k <= kmax; ++k)
        for (int n = 0; n < nt; ++n)
            fprintf(a.fp, "%.10g,%d,%d\n", cs->t[n], k, hist[n][k]);
    if (!rc)
        rc = of_close(&a);
    if (!rc && !(rc = of_open(&b, x->out, "neighbour_stats.csv", "time,mean,std"))) {
        for (int n = 0; n < nt; ++n)
            fprintf(b.fp, "%.10g,%.10g,%.10g\n", cs->t[n], mean[n], sd[n]);
        rc = of_close(&b);
    }
    double sm = 0, ss = 0;
    int cnt = 0;
    for (int n = 0; n < nt; ++n)
        if (cs->t[n] >= x->o->t_start - 1e-12) {
            sm += mean[n];
            ss += sd[n];
            cnt++;
        }
    row->neigh_mean = cnt ? sm / cnt : NAN;
    row->neigh_std = cnt ? ss / cnt : NAN;
    free(hist);
    free(mean);
    free(sd);
    if (rc)
        return rc;

    /* axes: frames with exactly 12 five-neighbour cells */
    int naxf = 0;
    for (int n = 0; n < nt; ++n) {
        int n5 = 0;
        for (int i = 0; i < nc; ++i)
            n5 += cs->nn[(size_t)n * (size_t)nc + (size_t)i] == 5;
        naxf += n5 == 12;
    }
    if (naxf > 0) {
        ms_anl_axes *ax = malloc((size_t)nt * sizeof *ax);
        int (*ids)[12] = malloc((size_t)nt * sizeof *ids);
        char *ok = calloc((size_t)nt, 1);
        if (!ax || !ids || !ok) {
            free(ax);
            free(ids);
            free(ok);
            cli_error("out of memory");
            return EXIT_NUMERIC;
        }
        for (int n = 0; n < nt; ++n) {
            double pos[36];
            int q = 0;
            for (int i = 0; i < nc && q <= 12; ++i)
                if (cs->nn[(size_t)n * (size_t)nc + (size_t)i] == 5) {
                    if (q < 12) {
                        memcpy(pos + 3 * q, cs->c + ((size_t)n * (size_t)nc + (size_t)i) * 3,
                               3 * sizeof(double));
                        ids[n][q] = i;
                    }
                    q++;
                }
            ok[n] = q == 12 && ms_anl_axes12(pos, &ax[n], NULL) == MS_OK;
        }
        rc = of_open(&a, x->out, "axes.csv",
                     "time,axis,cell_a,cell_b,length,mean_angle_deg,angle_to_long_axis_deg");
        for (int k = 0; !rc && k < MS_ANL_NAXES; ++k)
            for (int n = 0; n < nt; ++n)
                if (ok[n]) {
                    /* the angle between this axis and the surface's long
                     * axis (gyration.csv) at the same time, 0..90 degrees */
                    int s = find_time(spvd->n, spvd->time, cs->t[n]);
                    double ang = NAN;
                    if (s >= 0) {
                        const double *pa = cs->c + ((size_t)n * (size_t)nc + (size_t)ids[n][ax[n].a[k]]) * 3;
                        const double *pb = cs->c + ((size_t)n * (size_t)nc + (size_t)ids[n][ax[n].b[k]]) * 3;
                        double d[3] = {pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]};
                        double dl = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
                        const double *L = fr[s].axis;
                        if (dl > 0)
                            ang = acos(fmin(1.0, fabs(d[0] * L[0] + d[1] * L[1] + d[2] * L[2]) / dl)) *
                                  180 / M_PI;
                    }
                    fprintf(a.fp, "%.10g,%d,%d,%d,%.10g,%.10g,", cs->t[n], k,
                            ids[n][ax[n].a[k]], ids[n][ax[n].b[k]], ax[n].length[k],
                            ax[n].mean_angle_deg[k]);
                    csv_num(a.fp, ang, 1);
                }
        if (!rc)
            rc = of_close(&a);
        free(ax);
        free(ids);
        free(ok);
        if (rc)
            return rc;
    }

    /* collective rotation: centred differences of the centres over the
     * neighbouring frames, the rigid-rotation fit (analysis.h) */
    row->angular_momentum = row->rigid_fraction = NAN;
    if (nt >= 3) {
        double *v = malloc((size_t)nc * 3 * sizeof *v);
        if (!v) {
            cli_error("out of memory");
            return EXIT_NUMERIC;
        }
        double sl = 0, sr = 0;
        int nrot = 0;
        rc = of_open(&a, x->out, "rotation.csv",
                     "time,angular_momentum,omega_x,omega_y,omega_z,omega,rigid_fraction,"
                     "mean_cell_speed");
        for (int n = 1; !rc && n + 1 < nt; ++n) {
            double h = cs->t[n + 1] - cs->t[n - 1];
            if (!(h > 0))
                continue;
            ms_anl_cell_velocities(nc, cs->c + (size_t)(n - 1) * (size_t)nc * 3,
                                   cs->c + (size_t)(n + 1) * (size_t)nc * 3, h, v);
            double om[3], L, R2, sp = 0;
            ms_anl_rotation(nc, cs->c + (size_t)n * (size_t)nc * 3, v, om, &L, &R2);
            for (int i = 0; i < nc; ++i)
                sp += sqrt(v[3 * i] * v[3 * i] + v[3 * i + 1] * v[3 * i + 1] +
                           v[3 * i + 2] * v[3 * i + 2]) / nc;
            fprintf(a.fp, "%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g\n", cs->t[n], L, om[0],
                    om[1], om[2], sqrt(om[0] * om[0] + om[1] * om[1] + om[2] * om[2]), R2, sp);
            if (cs->t[n] >= x->o->t_start - 1e-12) {
                sl += L;
                sr += R2;
                nrot++;
            }
        }
        free(v);
        if (!rc)
            rc = of_close(&a);
        if (rc)
            return rc;
        if (nrot) {
            row->angular_momentum = sl / nrot;
            row->rigid_fraction = sr / nrot;
        }
    }

    /* velocity field over the lag */
    int nvel = 0;
    double speed_sum = 0;
    int speed_cnt = 0;
    for (int n = 0; n < nt; ++n)
        nvel += ms_anl_lag_partner(nt, cs->t, n, x->o->lag) >= 0;
    if (nvel == 0) {
        if (!x->o->quiet)
            fprintf(stderr, "  %s: no pair of frames %g apart (frames span %g): no velocity "
                            "field (see --lag)\n", x->dir, x->o->lag, cs->t[nt - 1] - cs->t[0]);
        row->mean_speed = NAN;
        return 0;
    }
    if ((rc = of_open(&a, x->out, "velocity.csv",
                      "time,lag,weights,kernel_radius,mean_cell_speed,mean_speed,"
                      "mean_abs_v_normal,mean_v_tangential,max_v_tangential,file")))
        return rc;
    for (int n = 0; n < nt && !rc; ++n) {
        int k = ms_anl_lag_partner(nt, cs->t, n, x->o->lag);
        if (k < 0)
            continue;
        double msp = NAN;
        rc = velocity_frame(x, cs, n, k, spvd, cpvd, a.fp, &msp);
        if (!rc && !isnan(msp) && cs->t[n] >= x->o->t_start - 1e-12) {
            speed_sum += msp;
            speed_cnt++;
        }
    }
    if (rc) {
        fclose(a.fp);
        remove(a.tmp);
        return rc;
    }
    row->mean_speed = speed_cnt ? speed_sum / speed_cnt : NAN;
    return of_close(&a);
}

static int run_figures(run_ctx *x, int have_shape, int have_cells, int have_axes, int have_mink,
                       int nhist_total)
{
    char body[4096];
    int L = x->L, rc;
    if (have_shape) {
        snprintf(body, sizeof body,
                 "set xlabel 'time'\nset ylabel 'q~_l = q_l / sum q_l'\nset logscale y\n"
                 "plot for [l=1:%d] 'shape_descriptors.csv' skip 1 using "
                 "(column(2)==l ? column(1) : NaN):(column(4) > 0 ? column(4) : NaN) "
                 "with linespoints title sprintf('l = %%d', l)\n", L - 1);
        if ((rc = figure(x->out, "shape_ql", "shape descriptors q~_l over time", body,
                         &x->gnuplot_missing)))
            return rc;
        if (L > 3) {
            snprintf(body, sizeof body,
                     "set xlabel 'time'\nset ylabel '|q_3^m|'\n"
                     "plot for [m=-3:3] 'shape_qlm.csv' skip 1 using "
                     "(column(2)==3 && column(3)==m ? column(1) : NaN):6 with linespoints "
                     "title sprintf('m = %%d', m)\n");
            if ((rc = figure(x->out, "shape_q3m", "|q_3^m| over time", body, &x->gnuplot_missing)))
                return rc;
        }
        snprintf(body, sizeof body,
                 "set xlabel 'time'\nset ylabel 'shape change'\n"
                 "plot 'shape_change.csv' skip 1 using 1:2 with linespoints title 'relative "
                 "(lag %g)', '' skip 1 using 1:3 with linespoints title 'absolute (to t_0)'\n",
                 x->o->shape_lag);
        if ((rc = figure(x->out, "shape_change", "shape change", body, &x->gnuplot_missing)))
            return rc;
    }
    snprintf(body, sizeof body,
             "set xlabel 'time'\nset ylabel 'mean curvature'\nset y2tics\n"
             "plot 'curvature.csv' skip 1 using 1:2 with linespoints title '<H>', "
             "'' skip 1 using 1:4 with linespoints title '<H> at 5-neighbour cells', "
             "'' skip 1 using 1:5 with linespoints title '<H> at 6-neighbour cells', "
             "'' skip 1 using 1:3 with linespoints axes x1y2 title '<|grad H|> (right axis)'\n");
    if ((rc = figure(x->out, "curvature", "<H> per neighbour class and <|grad H|>", body,
                     &x->gnuplot_missing)))
        return rc;
    if (have_cells && nhist_total > 0) {
        snprintf(body, sizeof body,
                 "set xlabel 'number of neighbours'\nset ylabel 'fraction of cells (all frames)'\n"
                 "set boxwidth 0.8\nset style fill solid 0.6\nset xtics 1\n"
                 "plot 'neighbours.csv' skip 1 using 2:(column(3)/%d.0) smooth frequency "
                 "with boxes title 'histogram'\n", nhist_total);
        if ((rc = figure(x->out, "neighbours", "neighbour histogram", body, &x->gnuplot_missing)))
            return rc;
        snprintf(body, sizeof body,
                 "set xlabel 'time'\nset ylabel 'neighbours'\n"
                 "plot 'neighbour_stats.csv' skip 1 using 1:2 with linespoints title 'mean', "
                 "'' skip 1 using 1:3 with linespoints title 'standard deviation'\n");
        if ((rc = figure(x->out, "neighbour_stats", "neighbour statistics", body,
                         &x->gnuplot_missing)))
            return rc;
    }
    if (have_mink) {
        /* one curve per cell and p, coloured by the neighbour count (the
         * paper's Fig. of mu_p per cell over time); a panel per p */
        int len = snprintf(body, sizeof body,
                           "set multiplot layout 2,2\nset xlabel 'time'\nset yrange [0:1]\n"
                           "set palette defined (3 'purple', 4 'blue', 5 'orange', 6 'forest-green', "
                           "7 'red', 8 'black')\nset cbrange [3:8]\nset cblabel 'neighbours'\n"
                           "unset key\n");
        static const int ps[4] = {4, 5, 6, 7};
        for (int k = 0; k < 4; ++k)
            len += snprintf(body + len, sizeof body - (size_t)len,
                            "set title 'mu_%d per cell'\nset ylabel 'mu_%d'\n"
                            "plot for [i=0:%d] 'minkowski.csv' skip 1 using "
                            "(column(2)==i && column(4)==%d ? column(1) : NaN):5:3 with lines "
                            "lc palette\n", ps[k], ps[k], x->ncell > 0 ? x->ncell - 1 : 0, ps[k]);
        snprintf(body + len, sizeof body - (size_t)len, "unset multiplot\n");
        if ((rc = figure(x->out, "minkowski", "Minkowski mu_p per cell", body,
                         &x->gnuplot_missing)))
            return rc;
    }
    if (have_axes) {
        snprintf(body, sizeof body,
                 "set multiplot layout 1,2\nset xlabel 'time'\nset ylabel 'axis length'\n"
                 "plot for [k=0:5] 'axes.csv' skip 1 using (column(2)==k ? column(1) : NaN):5 "
                 "with linespoints title sprintf('axis %%d', k)\n"
                 "set ylabel 'mean angle to the other axes (deg)'\n"
                 "plot for [k=0:5] 'axes.csv' skip 1 using (column(2)==k ? column(1) : NaN):6 "
                 "with linespoints title sprintf('axis %%d', k), 63.4349 dt 2 title 'icosahedron'\n"
                 "unset multiplot\n");
        if ((rc = figure(x->out, "axes", "axes joining opposite five-neighbour cells", body,
                         &x->gnuplot_missing)))
            return rc;
    }
    return 0;
}

static int analyze_run(const anl_opts *o, const char *dir, const char *outdir, run_row *row,
                       int *gnuplot_missing)
{
    memset(row, 0, sizeof *row);
    row->dir = dir;
    row->v0 = row->vr_target = row->final_time = row->final_vr = row->final_energy = NAN;
    row->mean_H = row->mean_grad_H = row->mean_H5 = row->mean_H6 = NAN;
    row->neigh_mean = row->neigh_std = row->qt0 = row->qt2 = row->qt3 = NAN;
    row->rel_change = row->abs_change = row->mean_speed = NAN;
    row->angular_momentum = row->rigid_fraction = NAN;
    if (!is_dir(dir)) {
        cli_error("%s: no such run directory", dir);
        return EXIT_USAGE;
    }
    run_ctx x = {.o = o, .dir = dir, .gnuplot_missing = *gnuplot_missing, .L = o->lmax + 1};
    if (outdir)
        snprintf(x.out, sizeof x.out, "%s", outdir);
    else if (join(x.out, dir, "analysis") < 0)
        return EXIT_USAGE;
    char p[PATH_LEN];
    if (join(p, dir, "surface.pvd") < 0)
        return EXIT_USAGE;
    if (!is_file(p)) {
        cli_error("%s: no surface.pvd: not a run directory (written by morphosurf run or "
                  "shape with frames)", dir);
        return EXIT_USAGE;
    }
    ms_err err = {0};
    ms_pvd spvd, cpvd = {0};
    if (ms_pvd_read(p, &spvd, &err) < 0) {
        cli_error("%s", err.msg);
        return EXIT_USAGE;
    }
    if (spvd.n == 0) {
        cli_error("%s: the collection has no frames", p);
        ms_pvd_free(&spvd);
        return EXIT_USAGE;
    }
    for (int n = 1; n < spvd.n; ++n)
        if (!(spvd.time[n] > spvd.time[n - 1])) {
            cli_error("%s: frame times not increasing (entry %d: %g after %g)", p, n,
                      spvd.time[n], spvd.time[n - 1]);
            ms_pvd_free(&spvd);
            return EXIT_USAGE;
        }
    if (ms_mkdir_p(x.out, &err) < 0) {
        cli_error("%s", err.msg);
        ms_pvd_free(&spvd);
        return EXIT_IO;
    }
    const int nt = spvd.n, L = x.L;
    frame_res *fr = calloc((size_t)nt, sizeof *fr);
    double *store = calloc((size_t)nt * (size_t)(2 * L + 2 * L * L), sizeof *store);
    cells_series cs = {0};
    int rc = 0, have_cells = 0, have_mink = 0, nskip = 0, nshape = 0;
    if (!fr || !store) {
        cli_error("out of memory");
        rc = EXIT_NUMERIC;
        goto done;
    }
    for (int n = 0; n < nt; ++n) {
        double *b = store + (size_t)n * (size_t)(2 * L + 2 * L * L);
        fr[n].t = spvd.time[n];
        fr[n].ql = b;
        fr[n].qt = b + L;
        fr[n].re = b + 2 * L;
        fr[n].im = b + 2 * L + L * L;
    }
    if (!o->quiet)
        fprintf(stderr, "  %s: %d surface frames\n", dir, nt);
    if ((rc = surface_frames(&x, &spvd, fr, &nskip)))
        goto done;
    for (int n = 0; n < nt; ++n)
        nshape += fr[n].shape_ok;
    if (nskip > 0)
        fprintf(stderr, "morphosurf: warning: %s: %d of %d frames not star-shaped about the "
                        "origin, left out of the shape descriptors\n", dir, nskip, nt);

    /* curvature.csv */
    ofile c;
    if ((rc = of_open(&c, x.out, "curvature.csv", "time,mean_H,mean_abs_grad_H,mean_H_5,mean_H_6")))
        goto done;
    for (int n = 0; n < nt; ++n) {
        fprintf(c.fp, "%.10g,", fr[n].t);
        csv_num(c.fp, fr[n].mean_H, 0);
        csv_num(c.fp, fr[n].grad_H, 0);
        csv_num(c.fp, fr[n].H5, 0);
        csv_num(c.fp, fr[n].H6, 1);
    }
    if ((rc = of_close(&c)))
        goto done;
    /* gyration.csv: the principal axes of the surface and how far the long
     * axis has turned since the first frame (0..90 degrees, the axis has no
     * sign) */
    if ((rc = of_open(&c, x.out, "gyration.csv",
                      "time,g1,g2,g3,axis_x,axis_y,axis_z,axis_turn_deg,centre_x,centre_y,"
                      "centre_z")))
        goto done;
    for (int n = 0; n < nt; ++n) {
        const double *a0 = fr[0].axis, *a = fr[n].axis;
        double cosang = fabs(a0[0] * a[0] + a0[1] * a[1] + a0[2] * a[2]);
        fprintf(c.fp, "%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g,%.10g\n",
                fr[n].t, fr[n].gyr[0], fr[n].gyr[1], fr[n].gyr[2], a[0], a[1], a[2],
                acos(fmin(1.0, cosang)) * 180 / M_PI, fr[n].centre[0], fr[n].centre[1],
                fr[n].centre[2]);
    }
    if ((rc = of_close(&c)))
        goto done;
    if (nshape > 0 && (rc = write_shape_tables(&x, nt, fr, row)))
        goto done;

    /* run averages over t >= t_start */
    {
        double s[7] = {0};
        int k[7] = {0};
        for (int n = 0; n < nt; ++n) {
            if (fr[n].t < o->t_start - 1e-12)
                continue;
            double v[7] = {fr[n].mean_H, fr[n].grad_H, fr[n].H5, fr[n].H6,
                           fr[n].shape_ok ? fr[n].qt[0] : NAN,
                           fr[n].shape_ok && L > 2 ? fr[n].qt[2] : NAN,
                           fr[n].shape_ok && L > 3 ? fr[n].qt[3] : NAN};
            for (int q = 0; q < 7; ++q)
                if (!isnan(v[q])) {
                    s[q] += v[q];
                    k[q]++;
                }
        }
        double *dst[7] = {&row->mean_H, &row->mean_grad_H, &row->mean_H5, &row->mean_H6,
                          &row->qt0, &row->qt2, &row->qt3};
        for (int q = 0; q < 7; ++q)
            *dst[q] = k[q] ? s[q] / k[q] : NAN;
        row->final_time = fr[nt - 1].t;
        row->final_vr = ms_reduced_volume(fr[nt - 1].area, fr[nt - 1].volume);
        row->final_energy = fr[nt - 1].energy;
    }

    /* summary.json / config.ini: v0, target V_r, number of cells */
    row->v0 = 0;
    if (join(p, dir, "config.ini") == 0 && is_file(p)) {
        ms_config cfg;
        ms_config_defaults(&cfg);
        if (ms_config_load(&cfg, p, &err) < 0) {
            fprintf(stderr, "morphosurf: warning: %s\n", err.msg);
            row->v0 = NAN;
        } else {
            row->v0 = cfg.cells.v0;
            row->vr_target = cfg.surface.reduced_volume;
            row->ncells = cfg.cells.n;
        }
    }
    if (join(p, dir, "summary.json") == 0 && is_file(p)) {
        char *js = slurp_text(p, (size_t)1 << 24);
        if (js) {
            double e = json_top_number(js, "energy_over_8pi");
            double vr = json_top_number(js, "reduced_volume");
            if (!isnan(e))
                row->final_energy = e;
            if (!isnan(vr))
                row->final_vr = vr;
            free(js);
        }
    }

    /* cells */
    if (join(p, dir, "cells.csv") == 0 && is_file(p)) {
        if ((rc = cells_read(p, &cs)))
            goto done;
        have_cells = 1;
        row->ncells = cs.ncell;
        x.ncell = cs.ncell;
        char cp[PATH_LEN];
        if (join(cp, dir, "cells.pvd") == 0 && is_file(cp) && ms_pvd_read(cp, &cpvd, &err) < 0) {
            fprintf(stderr, "morphosurf: warning: %s; using Gaussian cell weights\n", err.msg);
            ms_pvd_free(&cpvd);
        }
        if ((rc = cells_tables(&x, &cs, &spvd, fr, cpvd.n > 0 ? &cpvd : NULL, row)))
            goto done;
        /* HOOK: Minkowski tensors per cell frame (see minkowski_frame) */
        if (cpvd.n > 0) {
            /* mu[frame][cell][p], written cell-major (then p, then time) */
            const size_t per = (size_t)cs.ncell * MK_NP;
            double *mu = malloc((size_t)cpvd.n * per * sizeof *mu);
            int *fidx = malloc((size_t)cpvd.n * sizeof *fidx);
            if (!mu || !fidx) {
                free(mu);
                free(fidx);
                cli_error("out of memory");
                rc = EXIT_NUMERIC;
                goto done;
            }
            for (int n = 0; n < cpvd.n && !rc; ++n) {
                fidx[n] = find_time(cs.nt, cs.t, cpvd.time[n]);
                if (fidx[n] < 0)
                    continue;
                char fp[PATH_LEN];
                pvd_path(fp, dir, cpvd.file[n]);
                ms_vtp cv;
                if (ms_vtp_read(fp, &cv, &err) < 0) {
                    cli_error("%s", err.msg);
                    rc = EXIT_USAGE;
                    break;
                }
                rc = minkowski_frame(&cv, cs.ncell, mu + (size_t)n * per);
                ms_vtp_free(&cv);
            }
            ofile mk;
            if (!rc && !(rc = of_open(&mk, x.out, "minkowski.csv", "time,cell,n_neigh,p,mu_p"))) {
                for (int i = 0; i < cs.ncell; ++i)
                    for (int q = MS_MINK_PMIN_DEFAULT; q <= MS_MINK_PMAX_DEFAULT; ++q)
                        for (int n = 0; n < cpvd.n; ++n)
                            if (fidx[n] >= 0) {
                                fprintf(mk.fp, "%.10g,%d,%d,%d,", cpvd.time[n], i,
                                        cs.nn[(size_t)fidx[n] * (size_t)cs.ncell + (size_t)i], q);
                                csv_num(mk.fp, mu[(size_t)n * per + (size_t)i * MK_NP + (size_t)q], 1);
                            }
                rc = of_close(&mk);
            }
            free(mu);
            free(fidx);
            if (rc)
                goto done;
            have_mink = 1;
        }
    }
    if (o->plots) {
        int nh = have_cells ? cs.nt * cs.ncell : 0, have_axes = 0;
        char ap[PATH_LEN];
        if (join(ap, x.out, "axes.csv") == 0 && is_file(ap))
            have_axes = 1;
        if ((rc = run_figures(&x, nshape > 0, have_cells, have_axes, have_mink, nh)))
            goto done;
    }
    row->ok = 1;
    if (!o->quiet)
        fprintf(stderr, "  %s: done -> %s\n", dir, x.out);
done:
    *gnuplot_missing = x.gnuplot_missing;
    free(fr);
    free(store);
    cells_free(&cs);
    ms_pvd_free(&spvd);
    ms_pvd_free(&cpvd);
    return rc;
}

/* ---- several runs -------------------------------------------------------- */

static int cmp_rows(const void *a, const void *b)
{
    const run_row *x = a, *y = b;
    if (x->v0 != y->v0)
        return x->v0 < y->v0 ? -1 : 1;
    if (x->final_vr != y->final_vr)
        return x->final_vr < y->final_vr ? -1 : 1;
    return 0;
}

/* The numeric columns 3..21 of runs.csv: v[col - 3]. */
enum { RUN_NVAL = 19 };
static void row_values(const run_row *r, double v[RUN_NVAL])
{
    const double w[RUN_NVAL] = {r->v0, r->vr_target, r->final_time, r->final_vr,
                                r->final_energy, r->mean_H, r->mean_grad_H, r->mean_H5,
                                r->mean_H6, r->neigh_mean, r->neigh_std, r->qt0, r->qt2,
                                r->qt3, r->rel_change, r->abs_change, r->mean_speed,
                                r->angular_momentum, r->rigid_fraction};
    memcpy(v, w, sizeof w);
}

static void csv_string(FILE *fp, const char *s)
{
    fputc('"', fp);
    for (; *s; ++s) {
        if (*s == '"')
            fputc('"', fp);
        fputc((unsigned char)*s < 0x20 ? '?' : *s, fp);
    }
    fputs("\",", fp);
}

static int write_runs(const anl_opts *o, run_row *rows, int n, int *gnuplot_missing)
{
    const char *out = o->out ? o->out : "analysis-runs";
    ms_err err = {0};
    if (ms_mkdir_p(out, &err) < 0) {
        cli_error("%s", err.msg);
        return EXIT_IO;
    }
    qsort(rows, (size_t)n, sizeof *rows, cmp_rows);
    ofile f;
    int rc = of_open(&f, out, "runs.csv",
                     "run,n_cells,v0,reduced_volume_target,final_time,final_reduced_volume,"
                     "final_energy_over_8pi,mean_H,mean_abs_grad_H,mean_H_5,mean_H_6,"
                     "neighbours_mean,neighbours_std,q_tilde_0,q_tilde_2,q_tilde_3,"
                     "relative_shape_change,absolute_shape_change,mean_speed,"
                     "angular_momentum,rigid_fraction");
    if (rc)
        return rc;
    for (int i = 0; i < n; ++i) {
        const run_row *r = &rows[i];
        if (!r->ok)
            continue;
        csv_string(f.fp, r->dir);
        fprintf(f.fp, "%d,", r->ncells);
        double v[RUN_NVAL];
        row_values(r, v);
        for (int k = 0; k < RUN_NVAL; ++k)
            csv_num(f.fp, v[k], k == RUN_NVAL - 1);
    }
    if ((rc = of_close(&f)))
        return rc;
    if (!o->plots)
        return 0;
    /* distinct v0 values: one curve each against V_r */
    double v0s[64];
    int nv0 = 0;
    for (int i = 0; i < n; ++i) {
        if (!rows[i].ok || isnan(rows[i].v0))
            continue;
        int seen = 0;
        for (int k = 0; k < nv0; ++k)
            seen |= fabs(v0s[k] - rows[i].v0) <= 1e-12;
        if (!seen && nv0 < 64)
            v0s[nv0++] = rows[i].v0;
    }
    static const struct {
        int col;
        const char *name, *label;
    } q[] = {{8, "mean_H", "<H>"},
             {9, "mean_abs_grad_H", "<|grad H|>"},
             {10, "mean_H_5", "<H> at 5-neighbour cells"},
             {11, "mean_H_6", "<H> at 6-neighbour cells"},
             {12, "neighbours_mean", "mean number of neighbours"},
             {13, "neighbours_std", "standard deviation of the neighbour count"},
             {17, "relative_shape_change", "relative shape change"},
             {18, "absolute_shape_change", "absolute shape change"},
             {7, "final_energy_over_8pi", "F / 8 pi"},
             {15, "q_tilde_2", "q~_2"},
             {16, "q_tilde_3", "q~_3"},
             {20, "angular_momentum", "normalised angular momentum L"},
             {21, "rigid_fraction", "rigid-rotation fraction R2"}};
    char body[8192];
    for (size_t k = 0; k < sizeof q / sizeof q[0]; ++k) {
        int finite = 0;
        for (int i = 0; i < n; ++i) {
            double v[RUN_NVAL];
            row_values(&rows[i], v);
            finite += rows[i].ok && isfinite(v[q[k].col - 3]) && isfinite(v[3]);
        }
        if (!finite) {
            if (!o->quiet)
                fprintf(stderr, "  no run has a value of %s: no diagram\n", q[k].name);
            continue;
        }
        int len = snprintf(body, sizeof body, "set xlabel 'reduced volume V_r'\nset ylabel '%s'\n"
                                              "plot ", q[k].label);
        for (int j = 0; j < nv0 && len < (int)sizeof body - 300; ++j)
            len += snprintf(body + len, sizeof body - (size_t)len,
                            "%s'runs.csv' skip 1 using (abs(column(3)-(%.10g))<1e-9 ? "
                            "column(6) : NaN):%d with linespoints title 'v0 = %g'",
                            j ? ", " : "", v0s[j], q[k].col, v0s[j]);
        if (nv0 == 0)
            len += snprintf(body + len, sizeof body - (size_t)len,
                            "'runs.csv' skip 1 using 6:%d with points title '%s'", q[k].col,
                            q[k].name);
        snprintf(body + len, sizeof body - (size_t)len, "\n");
        char name[96], title[160];
        snprintf(name, sizeof name, "diagram_vr_%s", q[k].name);
        snprintf(title, sizeof title, "%s against V_r", q[k].label);
        if ((rc = figure(out, name, title, body, gnuplot_missing)))
            return rc;
        snprintf(body, sizeof body,
                 "set xlabel 'self-propulsion v0'\nset ylabel '%s'\n"
                 "plot 'runs.csv' skip 1 using 3:%d with points pt 7 title 'runs'\n",
                 q[k].label, q[k].col);
        snprintf(name, sizeof name, "diagram_v0_%s", q[k].name);
        snprintf(title, sizeof title, "%s against v0", q[k].label);
        if ((rc = figure(out, name, title, body, gnuplot_missing)))
            return rc;
    }
    return 0;
}

int cmd_analyze(int argc, char **argv)
{
    anl_opts o = {.out = NULL,
                  .lmax = MS_SH_LMAX_DEFAULT,
                  .lag = MS_ANL_LAG_DEFAULT,
                  .shape_lag = MS_SH_LAG_DEFAULT,
                  .t_start = 0,
                  .plots = 1,
                  .quiet = 0};
    const char **dirs = calloc((size_t)(argc > 0 ? argc : 1), sizeof *dirs);
    if (!dirs) {
        cli_error("out of memory");
        return EXIT_NUMERIC;
    }
    int nd = 0;
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i], *v;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            free(dirs);
            return 0;
        } else if (!strcmp(a, "--no-plots")) {
            o.plots = 0;
        } else if (!strcmp(a, "--quiet")) {
            o.quiet = 1;
        } else if (a[0] != '-' || a[1] == '\0') {
            dirs[nd++] = a;
        } else if (!(v = cli_value(argc, argv, &i))) {
            free(dirs);
            return EXIT_USAGE;
        } else if (!strcmp(a, "--out")) {
            o.out = v;
        } else if (!strcmp(a, "--lmax")) {
            if (cli_int(a, v, 0, 100, &o.lmax)) {
                free(dirs);
                return EXIT_USAGE;
            }
        } else if (!strcmp(a, "--lag")) {
            if (cli_double(a, v, 1e-9, 1e9, &o.lag)) {
                free(dirs);
                return EXIT_USAGE;
            }
        } else if (!strcmp(a, "--shape-lag")) {
            if (cli_double(a, v, 1e-9, 1e9, &o.shape_lag)) {
                free(dirs);
                return EXIT_USAGE;
            }
        } else if (!strcmp(a, "--t-start")) {
            if (cli_double(a, v, -1e9, 1e9, &o.t_start)) {
                free(dirs);
                return EXIT_USAGE;
            }
        } else {
            cli_error("analyze: unknown option %s (see morphosurf analyze --help)", a);
            free(dirs);
            return EXIT_USAGE;
        }
    }
    if (nd == 0) {
        cli_error("analyze: no run directory given (see morphosurf analyze --help)");
        free(dirs);
        return EXIT_USAGE;
    }
    run_row *rows = calloc((size_t)nd, sizeof *rows);
    if (!rows) {
        free(dirs);
        cli_error("out of memory");
        return EXIT_NUMERIC;
    }
    int status = 0, gnuplot_missing = 0, nok = 0;
    for (int i = 0; i < nd; ++i) {
        int rc = analyze_run(&o, dirs[i], nd == 1 ? o.out : NULL, &rows[i], &gnuplot_missing);
        if (rc && !status)
            status = rc;
        nok += rows[i].ok;
    }
    if (nd > 1 && nok > 0) {
        int rc = write_runs(&o, rows, nd, &gnuplot_missing);
        if (rc && !status)
            status = rc;
        if (!rc && !o.quiet)
            fprintf(stderr, "  %d of %d runs -> %s/runs.csv\n", nok, nd,
                    o.out ? o.out : "analysis-runs");
    }
    free(rows);
    free(dirs);
    return status;
}
