/*
 * morphosurf render: pictures of frames without a display.
 *
 *   morphosurf render FRAME.vtp [options] -o out.png
 *   morphosurf render RUN_DIR [options] -o out.png      the last frame of the run
 *   morphosurf render RUN_DIR --movie DIR [options]     every frame: DIR/frame_NNNNNN.png
 *                                                        (and DIR/movie.mp4 if ffmpeg exists)
 *
 * Which frame: with a run directory, the field decides the collection — the
 * cell fields (cell, n_neigh, phi_max, ...) come from cells.pvd (the fine
 * mesh), the surface fields (H, kappa, v_n, K, nearest_cell) from
 * surface.pvd.  On a cell frame the cell contours (the zero level set of
 * phi_max, i.e. every cell's boundary) are drawn as lines.  Integer fields
 * (cell ids) use the categorical map, H and v_n the diverging one, the rest
 * the sequential one.  A movie uses one framing and one colour range for all
 * its frames (those of the first frame unless --range is given).
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli.h"
#include "meshio.h"
#include "render.h"

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: morphosurf render FRAME.vtp|RUN_DIR [options] -o OUT.png\n"
            "       morphosurf render RUN_DIR --movie DIR [options]\n"
            "  --field NAME     point field to colour by (default: cell on cell frames, H on\n"
            "                   surface frames); e.g. cell, n_neigh, phi_max, H, kappa, v_n, K\n"
            "  --view X,Y,Z     direction from the object to the camera (default 1,0.6,0.8)\n"
            "  --size WxH       picture size in pixels (default 900x700)\n"
            "  --range MIN,MAX  colour range (default: from the data)\n"
            "  --title TEXT     title (default: file and time)\n"
            "  -o OUT.png       the picture\n"
            "  --movie DIR      every frame of the run as DIR/frame_NNNNNN.png, and\n"
            "                   DIR/movie.mp4 when ffmpeg is installed\n"
            "exit codes: 0 ok, 2 bad input (missing frame or field), 3 cannot write\n");
}

static int is_cell_field(const char *f)
{
    return !strcmp(f, "cell") || !strcmp(f, "n_neigh") || !strncmp(f, "phi_", 4) ||
           !strcmp(f, "cell_max") || !strcmp(f, "cell_second");
}

static int parse_vec3(const char *s, double v[3])
{
    char *end;
    for (int k = 0; k < 3; ++k) {
        errno = 0;
        v[k] = strtod(s, &end);
        if (end == s || errno)
            return -1;
        s = end;
        if (k < 2) {
            if (*s != ',')
                return -1;
            s++;
        }
    }
    return *s ? -1 : 0;
}

/* one picture of one frame (field NULL: the frame's default); fit (if
 * non-NULL) fixes the framing */
static int render_frame(const char *vtp, const char *field, const ms_render_opts *base,
                        const char *title, const char *png, ms_render_opts *fit_out)
{
    ms_vtp v;
    ms_err e;
    if (ms_vtp_read(vtp, &v, &e) < 0) {
        cli_error("%s", e.msg);
        return EXIT_USAGE;
    }
    if (!field) /* cell frames have 'cell', surface frames 'H' */
        field = ms_vtp_find(&v, 0, "cell") ? "cell" : "H";
    const ms_vtp_field *f = ms_vtp_find(&v, 0, field);
    if (!f || f->ncomp != 1) {
        cli_error("render: %s has no scalar point field '%s'", vtp, field);
        ms_vtp_free(&v);
        return EXIT_USAGE;
    }
    const int nv = v.mesh.nv;
    double *val = malloc((size_t)nv * sizeof(double));
    if (!val) {
        ms_vtp_free(&v);
        cli_error("render: out of memory");
        return EXIT_NUMERIC;
    }
    for (int i = 0; i < nv; ++i)
        val[i] = f->is_int ? (double)f->idata[i] : f->data[i];
    ms_render_opts o = *base;
    o.field_name = field;
    o.title = title;
    o.colormap = f->is_int ? MS_CMAP_CATEGORICAL
                 : (!strcmp(field, "H") || !strcmp(field, "v_n")) ? MS_CMAP_DIVERGING
                                                                  : MS_CMAP_SEQUENTIAL;
    const ms_vtp_field *pm = ms_vtp_find(&v, 0, "phi_max");
    if (pm && !pm->is_int && pm->ncomp == 1)
        o.line_field = pm->data; /* the cells' boundaries */
    if (fit_out && fit_out->fit_radius <= 0) { /* first movie frame: freeze the framing */
        ms_render_camera cam;
        if (ms_render_camera_fit(&cam, &v.mesh, &o, &e) == MS_OK) {
            memcpy(fit_out->fit_center, cam.center, sizeof cam.center);
            fit_out->fit_radius = cam.radius;
        }
        if (fit_out->vmin >= fit_out->vmax && !f->is_int) {
            double lo = 1e300, hi = -1e300;
            for (int i = 0; i < nv; ++i)
                if (val[i] == val[i]) {
                    lo = val[i] < lo ? val[i] : lo;
                    hi = val[i] > hi ? val[i] : hi;
                }
            if (o.colormap == MS_CMAP_DIVERGING) {
                double mx = -lo > hi ? -lo : hi;
                lo = -mx;
                hi = mx;
            }
            if (lo < hi) {
                fit_out->vmin = lo;
                fit_out->vmax = hi;
            }
        }
        memcpy(o.fit_center, fit_out->fit_center, sizeof o.fit_center);
        o.fit_radius = fit_out->fit_radius;
        o.vmin = fit_out->vmin;
        o.vmax = fit_out->vmax;
    }
    int rc = ms_render_png(png, &v.mesh, val, NULL, &o, &e);
    free(val);
    ms_vtp_free(&v);
    if (rc < 0) {
        cli_error("%s", e.msg);
        return rc == MS_ERR_IO ? EXIT_IO : EXIT_USAGE;
    }
    return 0;
}

int cmd_render(int argc, char **argv)
{
    const char *in = NULL, *out = NULL, *movie = NULL, *field = NULL, *title = NULL;
    ms_render_opts o;
    ms_render_opts_default(&o);
    for (int i = 1; i < argc; ++i) {
        const char *a = argv[i];
        const char *val = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return 0;
        }
        if (a[0] == '-' && !val) {
            cli_error("render: %s needs a value (see morphosurf render --help)", a);
            return EXIT_USAGE;
        }
        if (!strcmp(a, "-o")) {
            out = argv[++i];
        } else if (!strcmp(a, "--movie")) {
            movie = argv[++i];
        } else if (!strcmp(a, "--field")) {
            field = argv[++i];
        } else if (!strcmp(a, "--title")) {
            title = argv[++i];
        } else if (!strcmp(a, "--view")) {
            if (parse_vec3(argv[++i], o.view) < 0 ||
                o.view[0] * o.view[0] + o.view[1] * o.view[1] + o.view[2] * o.view[2] == 0) {
                cli_error("render: --view %s: expected three numbers X,Y,Z, not all zero", argv[i]);
                return EXIT_USAGE;
            }
        } else if (!strcmp(a, "--size")) {
            int w, h;
            char extra;
            if (sscanf(argv[++i], "%dx%d%c", &w, &h, &extra) != 2 || w < 16 || h < 16 ||
                w > MS_RENDER_MAX_SIZE || h > MS_RENDER_MAX_SIZE) {
                cli_error("render: --size %s: expected WxH with 16 <= W, H <= %d", argv[i],
                          MS_RENDER_MAX_SIZE);
                return EXIT_USAGE;
            }
            o.width = w;
            o.height = h;
        } else if (!strcmp(a, "--range")) {
            char extra;
            if (sscanf(argv[++i], "%lf,%lf%c", &o.vmin, &o.vmax, &extra) != 2 ||
                !(o.vmin < o.vmax)) {
                cli_error("render: --range %s: expected MIN,MAX with MIN < MAX", argv[i]);
                return EXIT_USAGE;
            }
        } else if (a[0] == '-') {
            cli_error("render: unknown option %s (see morphosurf render --help)", a);
            return EXIT_USAGE;
        } else if (!in) {
            in = a;
        } else {
            cli_error("render: more than one input (%s and %s)", in, a);
            return EXIT_USAGE;
        }
    }
    if (!in || (!out && !movie) || (out && movie)) {
        cli_error("render: expected an input and one of -o OUT.png or --movie DIR "
                  "(see morphosurf render --help)");
        return EXIT_USAGE;
    }
    struct stat st;
    if (stat(in, &st) != 0) {
        cli_error("render: %s: %s", in, strerror(errno));
        return EXIT_USAGE;
    }
    char path[4200], ttl[600];
    if (!S_ISDIR(st.st_mode)) { /* one frame file */
        if (movie) {
            cli_error("render: --movie needs a run directory, not a file");
            return EXIT_USAGE;
        }
        snprintf(ttl, sizeof ttl, "%s", in);
        return render_frame(in, field, &o, title ? title : ttl, out, NULL);
    }
    if (!field)
        field = "cell";
    const char *coll = is_cell_field(field) ? "cells.pvd" : "surface.pvd";
    snprintf(path, sizeof path, "%s/%s", in, coll);
    ms_pvd pvd;
    ms_err e;
    if (ms_pvd_read(path, &pvd, &e) < 0) {
        cli_error("%s", e.msg);
        return EXIT_USAGE;
    }
    if (pvd.n == 0) {
        cli_error("render: %s lists no frames", path);
        ms_pvd_free(&pvd);
        return EXIT_USAGE;
    }
    int rc = 0;
    if (!movie) {
        snprintf(path, sizeof path, "%s/%s", in, pvd.file[pvd.n - 1]);
        snprintf(ttl, sizeof ttl, "%s  t = %.6g", in, pvd.time[pvd.n - 1]);
        rc = render_frame(path, field, &o, title ? title : ttl, out, NULL);
    } else {
        if (mkdir(movie, 0777) != 0 && errno != EEXIST) {
            cli_error("render: cannot create %s: %s", movie, strerror(errno));
            ms_pvd_free(&pvd);
            return EXIT_IO;
        }
        ms_render_opts fit = o;
        fit.fit_radius = 0;
        for (int k = 0; k < pvd.n && rc == 0; ++k) {
            char png[4300];
            snprintf(path, sizeof path, "%s/%s", in, pvd.file[k]);
            snprintf(png, sizeof png, "%s/frame_%06d.png", movie, k);
            snprintf(ttl, sizeof ttl, "%s  t = %.6g", title ? title : in, pvd.time[k]);
            rc = render_frame(path, field, &o, ttl, png, &fit);
        }
        if (rc == 0) {
            printf("render: %d frames in %s/frame_NNNNNN.png\n", pvd.n, movie);
            /* an MP4 when ffmpeg is available (optional; its absence is not an error) */
            char cmd[8800];
            snprintf(cmd, sizeof cmd,
                     "command -v ffmpeg >/dev/null 2>&1 && ffmpeg -y -loglevel error -framerate 10 "
                     "-i '%s/frame_%%06d.png' -pix_fmt yuv420p -vf 'pad=ceil(iw/2)*2:ceil(ih/2)*2' "
                     "'%s/movie.mp4' && echo 'render: %s/movie.mp4'",
                     movie, movie, movie);
            if (!strchr(movie, '\'') && system(cmd) != 0)
                printf("render: no MP4 (ffmpeg not installed or failed); the PNG frames are "
                       "complete\n");
        }
    }
    ms_pvd_free(&pvd);
    return rc;
}
