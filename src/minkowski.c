/*
 * Irreducible surface Minkowski tensors of closed polygons (see minkowski.h).
 *
 * ---- Planar formula ---------------------------------------------------------
 * The irreducible rank-p Minkowski tensor of a closed planar polygon with
 * edges of length L_k and outward unit normals (cos theta_k, sin theta_k)
 * is represented by the complex number
 *     psi_p = sum_k L_k exp(i p theta_k),
 * and mu_p = |psi_p| / sum_k L_k in [0, 1] (equality iff all edges' normals
 * agree mod 2 pi / p, e.g. a regular p-gon; a circle has mu_p -> 0).  Only
 * |psi_p| is used, so theta may be shifted by any constant: normal angles
 * and tangent angles (theta + pi/2) give the same mu_p, and so does any
 * choice of theta_0.
 *
 * ---- Angles by accumulated turning ------------------------------------------
 * At vertex k, with the unit surface normal nu_k there, the incoming edge
 * e_{k-1} and the outgoing e_k are projected into the tangent plane,
 *     u = e_{k-1} - (e_{k-1}.nu_k) nu_k,   w = e_k - (e_k.nu_k) nu_k,
 * and the signed turning angle is
 *     alpha_k = atan2(nu_k . (u x w), u . w)  in (-pi, pi],
 * positive for a left turn seen from outside (nu_k towards the viewer).
 * Then theta_0 = 0 and theta_k = theta_{k-1} + s alpha_k (k = 1..n-1), with
 *     s = 2 pi / T,   T = sum_{k=0}^{n-1} alpha_k       (compensated),
 *     s = 1                                            (MS_MINK_UNCOMPENSATED).
 * For a planar polygon with one normal, alpha_k is the exterior angle, T =
 * 2 pi (counter-clockwise, turning number 1) and s = 1 up to rounding: the
 * theta_k are the planar edge-normal angles up to one constant, i.e. the
 * planar formula.  (A clockwise polygon has T = -2 pi, s = -1: the mirror
 * image, same mu_p.)
 *
 * ---- Curved surfaces ---------------------------------------------------------
 * On a surface the tangent planes along a closed curve are related by
 * parallel transport, and the total turning of the curve is
 *     T = 2 pi - int_enclosed K dA          (Gauss-Bonnet; for the polygon of
 * chords with the normals at its vertices, the discrete analogue).  Summing
 * the raw alpha_k therefore misses the rotation of the frame by the angle
 * defect int K, and theta_{n} = theta_0 + T != theta_0 + 2 pi: the "planar"
 * formula on the raw angles measures the polygon against the wrong full
 * turn.  Rescaling all turning angles by 2 pi / T distributes the defect
 * along the curve in proportion to the turning (one consistent choice,
 * MODEL.md s.7).  For a regular geodesic p-gon all alpha_k are equal by
 * symmetry (the polygon of chords between its corners: in the tangent
 * plane at a corner a chord points along the great circle), so the rescaled
 * angles are 2 pi / p each and mu_p = 1 exactly.  Without the rescaling a
 * face of the spherical dodecahedron (int K = pi/3, alpha = pi/3 at each
 * corner) reads as five edges of a hexagon: mu_5 = 1/5, mu_6 = 1.
 * The compensation is refused when |T| < MS_MINK_TURNING_MIN (a curve that
 * encloses half of the total curvature, a great circle on a sphere: s would
 * amplify rounding without bound).
 *
 * Normals: the caller's per-point normals (the contour module interpolates
 * the fine mesh's vertex normals along the cut edges), or for normal = NULL
 * the Newell normal N = sum_k x_k x x_{k+1} of the polygon at every point.
 *
 * Zero-length edges (repeated points) have no direction; points within
 * 1e-13 times the polygon's bounding-box diagonal of the previous kept point
 * are merged before anything else.
 */
#include "minkowski.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "status.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define MK_MERGE_REL 1e-13

static void mk_fill_nan(double *mu, int pmax)
{
    if (mu && pmax >= 0 && pmax <= MS_MINK_PMAX_MAX)
        for (int p = 0; p <= pmax; ++p)
            mu[p] = NAN;
}

static double mk_dot(const double *a, const double *b)
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void mk_cross(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

int ms_minkowski(int n, const double *x, const double *normal, int pmax, unsigned flags,
                 double *mu, ms_mink_info *info, ms_err *err)
{
    if (info)
        memset(info, 0, sizeof *info);
    if (!x || !mu)
        return ms_err_set(err, MS_ERR_ARG, "minkowski: NULL argument (x or mu)");
    if (pmax < 1 || pmax > MS_MINK_PMAX_MAX)
        return ms_err_set(err, MS_ERR_ARG, "minkowski: pmax = %d outside [1, %d]", pmax,
                          MS_MINK_PMAX_MAX);
    mk_fill_nan(mu, pmax);
    if (flags & ~MS_MINK_UNCOMPENSATED)
        return ms_err_set(err, MS_ERR_ARG, "minkowski: unknown flags 0x%x", flags);
    if (n < 3)
        return ms_err_set(err, MS_ERR_ARG, "minkowski: a closed polygon needs 3 points, got %d",
                          n);
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int k = 0; k < n; ++k)
        for (int d = 0; d < 3; ++d) {
            double v = x[3 * k + d];
            if (!isfinite(v) || (normal && !isfinite(normal[3 * k + d])))
                return ms_err_set(err, MS_ERR_NUMERIC,
                                  "minkowski: point %d has a non-finite coordinate or normal", k);
            lo[d] = fmin(lo[d], v);
            hi[d] = fmax(hi[d], v);
        }
    double diag = sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                       (hi[2] - lo[2]) * (hi[2] - lo[2]));
    double tol = MK_MERGE_REL * diag;

    /* kept points: idx[0..m-1] */
    int *idx = malloc((size_t)n * sizeof(int));
    double *nu = malloc((size_t)n * 3 * sizeof(double));
    double *th = malloc((size_t)n * sizeof(double));
    double *len = malloc((size_t)n * sizeof(double));
    int rc = MS_OK;
    if (!idx || !nu || !th || !len) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "minkowski: out of memory for %d points", n);
        goto done;
    }
    int m = 0;
    for (int k = 0; k < n; ++k) {
        if (m > 0) {
            const double *a = x + 3 * idx[m - 1], *b = x + 3 * k;
            double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
            if (!(sqrt(dx * dx + dy * dy + dz * dz) > tol))
                continue;
        }
        idx[m++] = k;
    }
    while (m > 1) { /* closing edge */
        const double *a = x + 3 * idx[m - 1], *b = x + 3 * idx[0];
        double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
        if (sqrt(dx * dx + dy * dy + dz * dz) > tol)
            break;
        m--;
    }
    if (m < 3) {
        rc = ms_err_set(err, MS_ERR_ARG,
                        "minkowski: the polygon has %d distinct points (at least 3 needed)", m);
        goto done;
    }

    /* normals */
    if (normal) {
        for (int j = 0; j < m; ++j) {
            const double *q = normal + 3 * idx[j];
            double l = sqrt(mk_dot(q, q));
            if (!(l > 0)) {
                rc = ms_err_set(err, MS_ERR_ARG, "minkowski: zero normal at point %d", idx[j]);
                goto done;
            }
            for (int d = 0; d < 3; ++d)
                nu[3 * j + d] = q[d] / l;
        }
    } else {
        double N[3] = {0, 0, 0}, c[3];
        for (int j = 0; j < m; ++j) {
            mk_cross(x + 3 * idx[j], x + 3 * idx[(j + 1) % m], c);
            for (int d = 0; d < 3; ++d)
                N[d] += c[d];
        }
        double l = sqrt(mk_dot(N, N));
        if (!(l > 0)) {
            rc = ms_err_set(err, MS_ERR_ARG,
                            "minkowski: no normals given and the polygon has zero area vector");
            goto done;
        }
        for (int j = 0; j < m; ++j)
            for (int d = 0; d < 3; ++d)
                nu[3 * j + d] = N[d] / l;
    }

    /* edge lengths and raw turning angles (th[j] = alpha at kept point j) */
    double perim = 0.0, turn = 0.0;
    for (int j = 0; j < m; ++j) {
        const double *p0 = x + 3 * idx[(j + m - 1) % m], *p1 = x + 3 * idx[j],
                     *p2 = x + 3 * idx[(j + 1) % m], *v = nu + 3 * j;
        double ein[3], eout[3];
        for (int d = 0; d < 3; ++d) {
            ein[d] = p1[d] - p0[d];
            eout[d] = p2[d] - p1[d];
        }
        len[j] = sqrt(mk_dot(eout, eout));
        perim += len[j];
        double a = mk_dot(ein, v), b = mk_dot(eout, v), u[3], w[3], c[3];
        for (int d = 0; d < 3; ++d) {
            u[d] = ein[d] - a * v[d];
            w[d] = eout[d] - b * v[d];
        }
        mk_cross(u, w, c);
        th[j] = atan2(mk_dot(v, c), mk_dot(u, w));
        turn += th[j];
    }
    double s = 1.0;
    if (!(flags & MS_MINK_UNCOMPENSATED)) {
        if (!(fabs(turn) >= MS_MINK_TURNING_MIN)) {
            rc = ms_err_set(err, MS_ERR_NUMERIC,
                            "minkowski: total turning %.3g rad of the contour is below %g: it "
                            "encloses about half of the total curvature (a great circle?), the "
                            "angle-defect compensation 2 pi / turning is undefined",
                            turn, MS_MINK_TURNING_MIN);
            goto done;
        }
        s = 2.0 * M_PI / turn;
    }
    /* accumulate: theta of edge j (from kept point j to j+1) */
    double acc = 0.0;
    for (int j = 1; j < m; ++j) {
        acc += s * th[j];
        th[j] = acc;
    }
    th[0] = 0.0;
    mu[0] = 1.0;
    for (int p = 1; p <= pmax; ++p) {
        double re = 0.0, im = 0.0;
        for (int j = 0; j < m; ++j) {
            double ph = (double)p * th[j];
            re += len[j] * cos(ph);
            im += len[j] * sin(ph);
        }
        mu[p] = sqrt(re * re + im * im) / perim;
    }
    if (info) {
        info->nedge = m;
        info->perimeter = perim;
        info->turning = turn;
        info->scale = s;
    }
done:
    free(idx);
    free(nu);
    free(th);
    free(len);
    return rc;
}

int ms_minkowski_contour(const ms_contour *c, int k, int pmax, unsigned flags, double *mu,
                         ms_mink_info *info, ms_err *err)
{
    if (info)
        memset(info, 0, sizeof *info);
    if (!c || !mu)
        return ms_err_set(err, MS_ERR_ARG, "minkowski: NULL argument (contour or mu)");
    mk_fill_nan(mu, pmax);
    if (k < 0 || k >= c->nchain)
        return ms_err_set(err, MS_ERR_ARG, "minkowski: chain %d outside [0, %d)", k, c->nchain);
    if (!c->closed[k])
        return ms_err_set(err, MS_ERR_ARG, "minkowski: chain %d is open, not a closed loop", k);
    return ms_minkowski(c->ptr[k + 1] - c->ptr[k], c->x + 3 * c->ptr[k],
                        c->normal + 3 * c->ptr[k], pmax, flags, mu, info, err);
}

int ms_cell_minkowski(const ms_finemesh *fm, const ms_cell *cl, int pmax, double *mu,
                      int *nloops, ms_err *err)
{
    if (nloops)
        *nloops = 0;
    if (!fm || !cl || !mu)
        return ms_err_set(err, MS_ERR_ARG, "cell minkowski: NULL argument (fm, cell or mu)");
    if (pmax < 1 || pmax > MS_MINK_PMAX_MAX)
        return ms_err_set(err, MS_ERR_ARG, "cell minkowski: pmax = %d outside [1, %d]", pmax,
                          MS_MINK_PMAX_MAX);
    mk_fill_nan(mu, pmax);
    ms_contour c;
    int rc = ms_contour_extract_subset(fm->mesh.nv, fm->mesh.x, fm->mesh.nf, fm->mesh.f,
                                       fm->geom.normal, cl->nt, cl->tri, cl->ltri, cl->n,
                                       cl->phi, &c, err);
    if (rc < 0)
        return rc;
    int open = c.nopen;
    int r2 = ms_contour_smooth(&c, MS_CONTOUR_SMOOTH_WINDOW, err);
    if (r2 < 0) {
        ms_contour_free(&c);
        return r2;
    }
    int best = -1;
    double bestlen = -1.0;
    for (int k = 0; k < c.nchain; ++k)
        if (c.closed[k]) {
            double l = ms_contour_length(&c, k);
            if (l > bestlen) {
                bestlen = l;
                best = k;
            }
        }
    if (nloops)
        *nloops = c.nclosed;
    if (best < 0) {
        ms_contour_free(&c);
        return ms_err_set(err, MS_WARN_CONTOUR_EMPTY,
                          "cell minkowski: the zero level set has no closed loop (%d open "
                          "chains)",
                          open);
    }
    rc = ms_minkowski_contour(&c, best, pmax, 0, mu, NULL, err);
    ms_contour_free(&c);
    if (rc < 0)
        return rc;
    if (open > 0)
        return ms_err_set(err, MS_WARN_CONTOUR_OPEN,
                          "cell minkowski: %d chains of the zero level set reach the border of "
                          "the support; mu from the longest closed loop",
                          open);
    return MS_OK;
}
