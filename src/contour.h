/*
 * Zero level sets of P1 fields on triangle meshes (cell contours).
 *
 * Marching triangles: a nodal field f, linear on every triangle, is cut
 * along {f = 0}; every triangle whose corners do not all have one sign
 * contributes one straight segment between the crossing points of its two
 * sign-changing edges.  Segments are chained through shared mesh edges into
 * closed loops, or into open chains where the level set leaves the set of
 * triangles (a support subset of a larger mesh).  See contour.c for the
 * details (sign convention, orientation, degenerate cases).
 *
 * Conventions
 *   - A vertex with f == 0 counts as f > 0 (symbolic perturbation
 *     f -> f + epsilon), so the sign pattern, and with it the topology of
 *     the level set, is always well defined; a loop may then pass exactly
 *     through such a vertex (crossing parameter 0 or 1).
 *   - Orientation: triangles are counter-clockwise seen from outside
 *     (morphosurf.h); every loop runs with {f > 0} on its left seen from
 *     outside, i.e. counter-clockwise around the positive region.
 *   - Every point carries the mesh edge (a, b), a < b (vertex ids of the
 *     mesh, not local ids) it lies on and the parameter t in [0, 1] with
 *     x = (1 - t) x_a + t x_b, and a unit surface normal (see contour.c).
 *
 * Ownership: ms_contour_extract*() fill a caller-provided ms_contour which
 * must be freed with ms_contour_free(); on failure it is left empty.
 */
#ifndef MS_CONTOUR_H
#define MS_CONTOUR_H

#include "morphosurf.h"

/* Warnings of this module (positive, like MS_WARN_NOT_CONVERGED; not in
 * the public ms_status enum, but ms_status_str() names them). */
#define MS_WARN_CONTOUR_OPEN 2  /* some chain ends on the border of the triangle set */
#define MS_WARN_CONTOUR_EMPTY 3 /* no closed loop to measure (ms_cell_minkowski) */

#define MS_CONTOUR_SMOOTH_WINDOW 7 /* the paper's smoothing: mean of 7 points */

typedef struct ms_contour {
    int nchain;    /* number of chains (closed loops + open chains) */
    int nclosed;   /* closed loops among them */
    int nopen;     /* open chains among them (then MS_WARN_CONTOUR_OPEN) */
    int ndropped;  /* degenerate loops dropped (fewer than 3 distinct points,
                      e.g. an isolated vertex with f == 0) */
    int *ptr;      /* [nchain + 1] chain c has points ptr[c] .. ptr[c+1]-1 */
    int *closed;   /* [nchain] 1: closed loop (last point joins the first), 0: open */
    double *x;     /* [np][3] points, np = ptr[nchain] */
    double *normal;/* [np][3] unit surface normal at each point */
    int *edge;     /* [np][2] mesh edge (a < b) of each point */
    double *t;     /* [np] x = (1 - t) x_a + t x_b (before smoothing) */
} ms_contour;

/*
 * Zero level set of f on the whole mesh: nv vertices x[nv][3], nt triangles
 * tri[nt][3] (counter-clockwise from outside), normal[nv][3] unit vertex
 * normals or NULL (then triangle normals are used), f[nv].
 * Returns MS_OK, MS_WARN_CONTOUR_OPEN if some chain is open (an open mesh),
 * MS_ERR_ARG (NULL pointers, nv or nt < 1, indices out of range),
 * MS_ERR_NUMERIC (f not finite at a vertex of a triangle), MS_ERR_MESH
 * (an edge crossed by the level set in more than two triangles, or two
 * triangles of an edge with inconsistent orientation), MS_ERR_NOMEM.
 * An empty level set is not an error: nchain = 0.
 */
int ms_contour_extract(int nv, const double *x, int nt, const int *tri, const double *normal,
                       const double *f, ms_contour *out, ms_err *err);

/*
 * The same on a subset of the triangles of the mesh (a cell's support):
 * triangles tid[0..nsub-1] of tri (0 <= tid[k] < nt), with the field given
 * locally: the value at corner a of triangle tid[k] (mesh vertex
 * tri[3 tid[k] + a]) is fl[ltri[3k + a]], 0 <= ltri[.] < nloc.  This is
 * the layout of ms_cell (tri, ltri, phi).  A level set reaching an edge
 * that only one subset triangle has ends there: an open chain and
 * MS_WARN_CONTOUR_OPEN.  Only the field values that the subset references
 * are read (and must be finite).
 */
int ms_contour_extract_subset(int nv, const double *x, int nt, const int *tri,
                              const double *normal, int nsub, const int *tid, const int *ltri,
                              int nloc, const double *fl, ms_contour *out, ms_err *err);

/*
 * Smooth every chain in place: each point (and its normal, renormalised)
 * becomes the mean of `window` consecutive points centred on it (odd
 * window >= 1; the paper: 7), cyclically for closed loops.  Open chains use
 * the largest centred window that fits (their end points stay fixed).  A
 * closed loop with at most `window` points is left unchanged (the mean
 * would collapse it to its centroid).  The points are NOT projected back
 * onto the surface: they lie within O(h^2 kappa) of it, below what the
 * Minkowski measures (lengths and turning angles) resolve.  edge and t keep
 * describing the unsmoothed point each smoothed point came from.
 * Returns MS_OK, MS_ERR_ARG (bad window), MS_ERR_NOMEM.
 */
int ms_contour_smooth(ms_contour *c, int window, ms_err *err);

/* Length of chain k (closing segment included for closed loops); 0 if k is
 * out of range. */
double ms_contour_length(const ms_contour *c, int k);

/* Free the arrays and reset *c to {0}.  Accepts NULL and an empty contour. */
void ms_contour_free(ms_contour *c);

#endif
