/*
 * Irreducible (surface) Minkowski tensors of closed contours: the cell-shape
 * measure mu_p of the paper (MODEL.md s.7, q_p there).
 *
 * For a closed polygon x_0 .. x_{n-1} with edges e_k = x_{k+1} - x_k of
 * length L_k and outward edge-normal angles theta_k,
 *     psi_p = sum_k L_k exp(i p theta_k),     mu_p = |psi_p| / sum_k L_k,
 * so 0 <= mu_p <= 1 and a regular p-gon has mu_p = 1.  On a curved surface
 * the theta_k are accumulated from the turning angles alpha_k at the
 * vertices, measured in the tangent plane of the surface normal there, and
 * (by default) rescaled so that they sum to 2 pi: the turning of a closed
 * curve on a surface is 2 pi - int K, and the rescaling compensates that
 * angle defect, so that a regular geodesic p-gon has mu_p = 1 (a face of the
 * spherical dodecahedron: mu_5 = 1).  For a planar curve with turning number
 * +-1 the result is the planar formula (the scale factor is 1 up to
 * rounding).  The maths and conventions are at the top of minkowski.c.
 *
 * All functions are reentrant; mu is caller-provided.
 */
#ifndef MS_MINKOWSKI_H
#define MS_MINKOWSKI_H

#include "cells.h"
#include "contour.h"
#include "finemesh.h"
#include "morphosurf.h"

#define MS_MINK_PMIN_DEFAULT 2 /* the analysis reports mu_2 .. mu_8 */
#define MS_MINK_PMAX_DEFAULT 8
#define MS_MINK_PMAX_MAX 4096   /* largest pmax accepted */
#define MS_MINK_TURNING_MIN 1e-3 /* |total turning| below this: compensation refused */

/* flags */
#define MS_MINK_UNCOMPENSATED 1u /* use the raw turning angles (no rescaling to 2 pi);
                                    for comparison only */

typedef struct ms_mink_info {
    int nedge;        /* edges used (zero-length edges merged away) */
    double perimeter; /* sum L_k */
    double turning;   /* sum of the raw turning angles alpha_k (2 pi - int K
                         for a smooth curve, + for counter-clockwise) */
    double scale;     /* factor applied to the alpha_k: 2 pi / turning (1 if
                         MS_MINK_UNCOMPENSATED) */
} ms_mink_info;

/*
 * mu[p] for p = 0 .. pmax (mu[0] = 1; 1 <= pmax <= MS_MINK_PMAX_MAX) of the
 * closed polygon x[n][3] (the closing edge x_{n-1} -> x_0 implied) with
 * surface normals normal[n][3] at its points (any nonzero length; they are
 * normalised), or normal = NULL for a planar polygon: then its Newell normal
 * (area vector) is used at every point.  flags: 0 or MS_MINK_UNCOMPENSATED.
 * info may be NULL.  Consecutive points closer than 1e-13 times the
 * polygon's extent are merged.
 * Errors: MS_ERR_ARG (NULL, pmax out of range, fewer than 3 distinct
 * points, normal = NULL for a polygon of zero area), MS_ERR_NUMERIC (a
 * non-finite coordinate, or |turning| < MS_MINK_TURNING_MIN with the
 * compensation on: a curve that nearly bisects the total curvature, e.g. a
 * great circle, has no defined compensation).  On failure mu is filled
 * with NaN.
 */
int ms_minkowski(int n, const double *x, const double *normal, int pmax, unsigned flags,
                 double *mu, ms_mink_info *info, ms_err *err);

/* The same for closed loop k of a contour (with the contour's normals).
 * MS_ERR_ARG if k is out of range or chain k is open. */
int ms_minkowski_contour(const ms_contour *c, int k, int pmax, unsigned flags, double *mu,
                         ms_mink_info *info, ms_err *err);

/*
 * The paper's pipeline for one cell: the zero level set of cl->phi on its
 * support (cl->tri, cl->ltri) of the fine mesh, with the fine mesh's unit
 * vertex normals (fm->geom.normal, which must be current), smoothed with
 * the 7-point mean, and mu[0..pmax] of its longest closed loop (compensated).
 * *nloops (may be NULL) receives the number of closed loops (normally 1).
 * Returns MS_OK; MS_WARN_CONTOUR_OPEN if some chain reached the border of
 * the support (mu still from the longest closed loop if there is one);
 * MS_WARN_CONTOUR_EMPTY if there is no closed loop, open chains or not (mu
 * all NaN, *nloops = 0); or an error of ms_contour_extract_subset() / ms_minkowski().
 */
int ms_cell_minkowski(const ms_finemesh *fm, const ms_cell *cl, int pmax, double *mu,
                      int *nloops, ms_err *err);

#endif
