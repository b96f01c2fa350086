/*
 * Statistics of a run (see analysis.h for the API).
 *
 * Surface averages
 * ----------------
 * On the P1 surface Gamma_h with lumped vertex areas M_ii = sum_{T ni i} |T|/3,
 *   <H>          = sum_i M_ii H_i / sum_i M_ii                 (mass lumping of
 *                                                               int H / |Gamma|),
 *   <|grad H|>   = sum_T |T| |grad_Gamma H_h|_T / sum_T |T|,
 * with H_h the linear interpolant of the nodal H.  On triangle (x0, x1, x2)
 * with n = (x1 - x0) x (x2 - x0), |n| = 2|T|, the barycentric gradients are
 * grad lambda_k = n x (x_{k+2} - x_{k+1}) / |n|^2 (indices mod 3), so
 *   grad H_T = n x sum_k H_k (x_{k+2} - x_{k+1}) / |n|^2,
 * tangent to T.  For H from the cotangent formula (geometry.h) on a
 * quasi-uniform mesh of a smooth surface, <H> converges like h^2 and the
 * gradient average like h (a sphere: <|grad H|> -> 0).
 *
 * <H> per neighbour class: the same lumped average restricted to the
 * vertices whose nearest cell (the cell whose centre of mass is nearest,
 * which is the rule that sets kappa) has k neighbours.
 *
 * Neighbour statistics: mean and population standard deviation over the
 * cells of one frame, and the histogram.
 *
 * Axes of N = 32 (the paper's Fig. on symmetry breaking): the 12 five-
 * neighbour cells sit at the vertices of an icosahedron on the sphere.  About
 * their centroid g, directions u_i = (p_i - g)/|p_i - g|; pairs are formed
 * greedily by ascending u_i . u_j (most antipodal first), which on any
 * configuration close to centrally symmetric pairs every point with its
 * antipode.  Axis k joins p_a, p_b; the angle between axes k and l is the
 * angle between the lines, arccos |d_k . d_l| in [0, 90] degrees (d unit
 * directions); mean_angle_deg[k] is its mean over l != k.
 *
 * Lag partners: the same rule as ms_sh_shape_change (shapesh.c), so that
 * the per-time terms average to its relative change exactly.
 *
 * Global velocity field (the paper: "we compute a velocity for each cell
 * considering the centres of mass at t and t + 5, these are summed up with
 * the rescaled phase field of the cell as weight, then smoothed with a
 * linear interpolation kernel of the cell radius"):
 *   v_i = (c_i(t + lag) - c_i(t)) / lag,
 *   u(y) = sum_i chi_i(y) v_i,   chi_i = (phi_i + 1)/2,
 *   vel(x) = sum_y K(|x - y|) a_y u(y) / sum_y K(|x - y|) a_y sum_i chi_i(y),
 * K(d) = max(0, 1 - d/R), the sum over the sample points (fine mesh)
 * within R of the target vertex x, distances Euclidean (chords).  The
 * normalisation by the smoothed indicator (rather than by sum K a) makes
 * vel a weighted mean of the cell velocities: the gaps between cells do not
 * dilute it, and a rigid rotation of all centres gives back the rotation
 * field up to O(R^2) (the averaging of omega x c over a cap of radius R).
 * The points y with nearby cells are found with a uniform bucket grid of
 * cell size R (27 neighbouring buckets per query).
 * The Gaussian variant (no cell frames): vel(x) = sum_i g_i v_i / sum_i g_i,
 * g_i = exp(-|x - c_i|^2 / (2 R^2)).
 * Split: vn = vel . n, vel_t = vel - vn n, vt = |vel_t|.
 */
#include "analysis.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "geometry.h"
#include "status.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static void cross3(const double a[3], const double b[3], double c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static int check_mesh(const ms_mesh *m, const char *who, ms_err *err)
{
    if (!m || m->nv < 1 || m->nf < 1 || !m->x || !m->f)
        return ms_err_set(err, MS_ERR_ARG, "%s: NULL or empty mesh", who);
    for (long long k = 0; k < 3LL * m->nf; ++k)
        if (m->f[k] < 0 || m->f[k] >= m->nv)
            return ms_err_set(err, MS_ERR_ARG, "%s: triangle %lld has vertex index %d out of "
                              "range [0, %d]", who, k / 3, m->f[k], m->nv - 1);
    return MS_OK;
}

int ms_anl_vertex_areas(const ms_mesh *m, double *mass, ms_err *err)
{
    MS_TRY(check_mesh(m, "vertex areas", err));
    if (!mass)
        return ms_err_set(err, MS_ERR_ARG, "vertex areas: NULL output");
    memset(mass, 0, (size_t)m->nv * sizeof *mass);
    for (int t = 0; t < m->nf; ++t) {
        const int *f = m->f + 3 * t;
        const double *x0 = m->x + 3 * f[0], *x1 = m->x + 3 * f[1], *x2 = m->x + 3 * f[2];
        double e1[3] = {x1[0] - x0[0], x1[1] - x0[1], x1[2] - x0[2]};
        double e2[3] = {x2[0] - x0[0], x2[1] - x0[1], x2[2] - x0[2]};
        double n[3];
        cross3(e1, e2, n);
        double a3 = sqrt(dot3(n, n)) / 6.0;
        for (int k = 0; k < 3; ++k)
            mass[f[k]] += a3;
    }
    return MS_OK;
}

int ms_anl_surface_curvature(const ms_mesh *m, const double *H, double *mean_H,
                             double *mean_abs_grad_H, double *area, ms_err *err)
{
    MS_TRY(check_mesh(m, "surface curvature", err));
    if (!H)
        return ms_err_set(err, MS_ERR_ARG, "surface curvature: NULL field");
    for (int i = 0; i < m->nv; ++i)
        if (!isfinite(H[i]))
            return ms_err_set(err, MS_ERR_NUMERIC, "surface curvature: H is not finite at "
                              "vertex %d", i);
    double A = 0, sH = 0, sG = 0;
    for (int t = 0; t < m->nf; ++t) {
        const int *f = m->f + 3 * t;
        const double *x[3] = {m->x + 3 * f[0], m->x + 3 * f[1], m->x + 3 * f[2]};
        double e1[3], e2[3], n[3];
        for (int k = 0; k < 3; ++k) {
            e1[k] = x[1][k] - x[0][k];
            e2[k] = x[2][k] - x[0][k];
        }
        cross3(e1, e2, n);
        double nn = dot3(n, n);
        if (!(nn > 0) || !isfinite(nn))
            return ms_err_set(err, MS_ERR_NUMERIC, "surface curvature: triangle %d is "
                              "degenerate", t);
        double at = 0.5 * sqrt(nn);
        double s[3] = {0, 0, 0};
        for (int k = 0; k < 3; ++k) {
            const double *a = x[(k + 1) % 3], *b = x[(k + 2) % 3];
            for (int c = 0; c < 3; ++c)
                s[c] += H[f[k]] * (b[c] - a[c]);
        }
        double g[3];
        cross3(n, s, g);
        A += at;
        sG += at * sqrt(dot3(g, g)) / nn;
        sH += at * (H[f[0]] + H[f[1]] + H[f[2]]) / 3.0;
    }
    if (mean_H)
        *mean_H = sH / A;
    if (mean_abs_grad_H)
        *mean_abs_grad_H = sG / A;
    if (area)
        *area = A;
    return MS_OK;
}

int ms_anl_class_mean(const ms_mesh *m, const double *val, const int *cls, int k, double *mean,
                      double *area, ms_err *err)
{
    MS_TRY(check_mesh(m, "class mean", err));
    if (!val || !cls || !mean)
        return ms_err_set(err, MS_ERR_ARG, "class mean: NULL argument");
    double *mass = malloc((size_t)m->nv * sizeof *mass);
    if (!mass)
        return ms_err_set(err, MS_ERR_NOMEM, "class mean: out of memory");
    ms_anl_vertex_areas(m, mass, NULL);
    double s = 0, a = 0;
    for (int i = 0; i < m->nv; ++i)
        if (cls[i] == k) {
            s += mass[i] * val[i];
            a += mass[i];
        }
    free(mass);
    *mean = a > 0 ? s / a : NAN;
    if (area)
        *area = a;
    return MS_OK;
}

int ms_anl_nearest_cell(const ms_mesh *m, int ncell, const double *centre, int *nearest,
                        ms_err *err)
{
    if (!m || m->nv < 1 || !m->x || ncell < 1 || !centre || !nearest)
        return ms_err_set(err, MS_ERR_ARG, "nearest cell: empty mesh, no cells or NULL array");
    for (int i = 0; i < m->nv; ++i) {
        double best = INFINITY;
        int bi = 0;
        for (int c = 0; c < ncell; ++c) {
            double d[3] = {m->x[3 * i] - centre[3 * c], m->x[3 * i + 1] - centre[3 * c + 1],
                           m->x[3 * i + 2] - centre[3 * c + 2]};
            double dd = dot3(d, d);
            if (dd < best) {
                best = dd;
                bi = c;
            }
        }
        nearest[i] = bi;
    }
    return MS_OK;
}

int ms_anl_neighbour_stats(int n, const int *counts, int *hist, double *mean, double *std,
                           ms_err *err)
{
    if (n < 1 || !counts)
        return ms_err_set(err, MS_ERR_ARG, "neighbour statistics: no cells");
    for (int i = 0; i < n; ++i)
        if (counts[i] < 0 || counts[i] > MS_ANL_NEIGH_MAX)
            return ms_err_set(err, MS_ERR_ARG, "neighbour statistics: cell %d has %d "
                              "neighbours (outside [0, %d])", i, counts[i], MS_ANL_NEIGH_MAX);
    if (hist) {
        memset(hist, 0, (MS_ANL_NEIGH_MAX + 1) * sizeof *hist);
        for (int i = 0; i < n; ++i)
            hist[counts[i]]++;
    }
    double s = 0;
    for (int i = 0; i < n; ++i)
        s += counts[i];
    double mu = s / n, v = 0;
    for (int i = 0; i < n; ++i)
        v += (counts[i] - mu) * (counts[i] - mu);
    if (mean)
        *mean = mu;
    if (std)
        *std = sqrt(v / n);
    return MS_OK;
}

int ms_anl_axes12(const double *pos, ms_anl_axes *out, ms_err *err)
{
    enum { NP = 2 * MS_ANL_NAXES };
    if (!pos || !out)
        return ms_err_set(err, MS_ERR_ARG, "axes: NULL argument");
    double g[3] = {0, 0, 0}, u[NP][3];
    for (int i = 0; i < NP; ++i)
        for (int k = 0; k < 3; ++k) {
            if (!isfinite(pos[3 * i + k]))
                return ms_err_set(err, MS_ERR_ARG, "axes: point %d is not finite", i);
            g[k] += pos[3 * i + k] / NP;
        }
    for (int i = 0; i < NP; ++i) {
        for (int k = 0; k < 3; ++k)
            u[i][k] = pos[3 * i + k] - g[k];
        double L = sqrt(dot3(u[i], u[i]));
        if (!(L > 0))
            return ms_err_set(err, MS_ERR_ARG, "axes: point %d is at the centroid", i);
        for (int k = 0; k < 3; ++k)
            u[i][k] /= L;
    }
    int used[NP] = {0};
    for (int ax = 0; ax < MS_ANL_NAXES; ++ax) {
        double best = INFINITY;
        int ba = -1, bb = -1;
        for (int i = 0; i < NP; ++i)
            for (int j = i + 1; j < NP; ++j)
                if (!used[i] && !used[j] && dot3(u[i], u[j]) < best) {
                    best = dot3(u[i], u[j]);
                    ba = i;
                    bb = j;
                }
        used[ba] = used[bb] = 1;
        out->a[ax] = ba;
        out->b[ax] = bb;
    }
    double d[MS_ANL_NAXES][3];
    for (int ax = 0; ax < MS_ANL_NAXES; ++ax) {
        const double *pa = pos + 3 * out->a[ax], *pb = pos + 3 * out->b[ax];
        for (int k = 0; k < 3; ++k)
            d[ax][k] = pb[k] - pa[k];
        out->length[ax] = sqrt(dot3(d[ax], d[ax]));
        if (!(out->length[ax] > 0))
            return ms_err_set(err, MS_ERR_ARG, "axes: points %d and %d coincide", out->a[ax],
                              out->b[ax]);
        for (int k = 0; k < 3; ++k)
            d[ax][k] /= out->length[ax];
    }
    double all = 0;
    for (int ax = 0; ax < MS_ANL_NAXES; ++ax) {
        double s = 0;
        for (int o = 0; o < MS_ANL_NAXES; ++o)
            if (o != ax) {
                double c = fabs(dot3(d[ax], d[o]));
                s += acos(c > 1 ? 1 : c) * 180.0 / M_PI;
            }
        out->mean_angle_deg[ax] = s / (MS_ANL_NAXES - 1);
        all += out->mean_angle_deg[ax];
    }
    out->mean_angle_all = all / MS_ANL_NAXES;
    return MS_OK;
}

int ms_anl_lag_partner(int nt, const double *times, int n, double lag)
{
    if (nt < 2 || !times || n < 0 || n >= nt || !(lag > 0))
        return -1;
    double dt = (times[nt - 1] - times[0]) / (nt - 1);
    double target = times[n] + lag;
    int lo = 0, hi = nt - 1; /* first index with times[idx] >= target */
    if (times[hi] < target) {
        lo = hi;
    } else {
        while (lo < hi) {
            int mid = lo + (hi - lo) / 2;
            if (times[mid] >= target)
                hi = mid;
            else
                lo = mid + 1;
        }
    }
    int k = lo;
    if (k > 0 && fabs(times[k - 1] - target) <= fabs(times[k] - target))
        k = k - 1; /* the earlier one on a tie */
    if (k == n || fabs(times[k] - target) > 0.5 * dt * (1 + 1e-9))
        return -1;
    return k;
}

int ms_anl_shape_change_terms(int nt, const double *times, const double *qtilde, int lmax,
                              double lag, double *rel, double *abs_, ms_err *err)
{
    if (nt < 1 || !times || !qtilde || lmax < 0 || !rel || !abs_)
        return ms_err_set(err, MS_ERR_ARG, "shape change terms: bad arguments");
    if (!(lag > 0) || !isfinite(lag))
        return ms_err_set(err, MS_ERR_ARG, "shape change terms: lag %g must be positive", lag);
    for (int n = 1; n < nt; ++n)
        if (!(times[n] > times[n - 1]))
            return ms_err_set(err, MS_ERR_ARG, "shape change terms: times not strictly "
                              "increasing at sample %d", n);
    const int L = lmax + 1;
    for (int n = 0; n < nt; ++n) {
        double s = 0;
        for (int l = 0; l < L; ++l) {
            double d = qtilde[n * L + l] - qtilde[l];
            s += d * d;
        }
        abs_[n] = sqrt(s);
        int k = nt >= 2 ? ms_anl_lag_partner(nt, times, n, lag) : -1;
        if (k < 0) {
            rel[n] = NAN;
            continue;
        }
        s = 0;
        for (int l = 0; l < L; ++l) {
            double d = qtilde[k * L + l] - qtilde[n * L + l];
            s += d * d;
        }
        rel[n] = sqrt(s);
    }
    return MS_OK;
}

/* ---- velocity field ------------------------------------------------------ */

void ms_anl_cell_velocities(int ncell, const double *c0, const double *c1, double lag,
                            double *v)
{
    for (int i = 0; i < 3 * ncell; ++i)
        v[i] = (c1[i] - c0[i]) / lag;
}

void ms_anl_rotation(int ncell, const double *c, const double *v, double omega[3], double *L,
                     double *R2)
{
    double A[3][3] = {{0}}, b[3] = {0, 0, 0}, norm = 0, vv = 0;
    omega[0] = omega[1] = omega[2] = 0;
    *L = *R2 = 0;
    for (int i = 0; i < ncell; ++i) {
        const double *x = c + 3 * i, *u = v + 3 * i;
        double xx = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
        double uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
        for (int p = 0; p < 3; ++p)
            for (int q = 0; q < 3; ++q)
                A[p][q] += (p == q ? xx : 0) - x[p] * x[q];
        double xu[3];
        cross3(x, u, xu);
        for (int d = 0; d < 3; ++d)
            b[d] += xu[d];
        norm += sqrt(xx * uu);
        vv += uu;
    }
    if (!(norm > 0) || !(vv > 0))
        return;
    *L = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]) / norm;
    /* omega = A^{-1} b by the adjugate (A symmetric positive semidefinite) */
    double det = A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) -
                 A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0]) +
                 A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]);
    double tr = A[0][0] + A[1][1] + A[2][2];
    if (!(fabs(det) > 1e-12 * tr * tr * tr))
        return;
    double inv[3][3];
    for (int p = 0; p < 3; ++p)
        for (int q = 0; q < 3; ++q) {
            int p1 = (q + 1) % 3, p2 = (q + 2) % 3, q1 = (p + 1) % 3, q2 = (p + 2) % 3;
            inv[p][q] = (A[p1][q1] * A[p2][q2] - A[p1][q2] * A[p2][q1]) / det;
        }
    for (int p = 0; p < 3; ++p)
        omega[p] = inv[p][0] * b[0] + inv[p][1] * b[1] + inv[p][2] * b[2];
    double res = 0;
    for (int i = 0; i < ncell; ++i) {
        const double *x = c + 3 * i, *u = v + 3 * i;
        double w[3];
        cross3(omega, x, w);
        for (int d = 0; d < 3; ++d)
            res += (u[d] - w[d]) * (u[d] - w[d]);
    }
    *R2 = 1 - res / vv;
}

/* Normals of the target (given or computed), split into vn and vt. */
static int split_normal(const ms_mesh *target, const double *normal, double *vel, double *vn,
                        double *vt, ms_err *err)
{
    ms_geom g = {0};
    const double *nrm = normal;
    if (!nrm) {
        MS_TRY(ms_geom_init(&g, target, err));
        nrm = g.normal;
    }
    for (int i = 0; i < target->nv; ++i) {
        const double *n = nrm + 3 * i, *v = vel + 3 * i;
        double a = dot3(v, n);
        double t[3] = {v[0] - a * n[0], v[1] - a * n[1], v[2] - a * n[2]};
        if (vn)
            vn[i] = a;
        if (vt)
            vt[i] = sqrt(dot3(t, t));
    }
    if (!normal)
        ms_geom_free(&g);
    return MS_OK;
}

static int check_velocity_args(const ms_mesh *target, int ncell, const double *vcell, double R,
                               double *vel, const char *who, ms_err *err)
{
    MS_TRY(check_mesh(target, who, err));
    if (ncell < 1 || !vcell || !vel)
        return ms_err_set(err, MS_ERR_ARG, "%s: no cells or NULL array", who);
    if (!(R > 0) || !isfinite(R))
        return ms_err_set(err, MS_ERR_ARG, "%s: kernel radius %g must be positive", who, R);
    for (int i = 0; i < 3 * ncell; ++i)
        if (!isfinite(vcell[i]))
            return ms_err_set(err, MS_ERR_ARG, "%s: velocity of cell %d is not finite", who,
                              i / 3);
    return MS_OK;
}

/* Uniform bucket grid of points (cell size h) in CSR form. */
typedef struct bgrid {
    double lo[3], h;
    int n[3];
    int *start; /* [n0 n1 n2 + 1] */
    int *idx;   /* [np] point ids sorted by bucket */
} bgrid;

static int bgrid_cell(const bgrid *b, const double *x, int k)
{
    int c = (int)floor((x[k] - b->lo[k]) / b->h);
    return c < 0 ? 0 : (c >= b->n[k] ? b->n[k] - 1 : c);
}

static int bgrid_build(bgrid *b, int np, const double *x, double h)
{
    double hi[3];
    for (int k = 0; k < 3; ++k) {
        b->lo[k] = INFINITY;
        hi[k] = -INFINITY;
    }
    for (int i = 0; i < np; ++i)
        for (int k = 0; k < 3; ++k) {
            b->lo[k] = fmin(b->lo[k], x[3 * i + k]);
            hi[k] = fmax(hi[k], x[3 * i + k]);
        }
    double ext = fmax(hi[0] - b->lo[0], fmax(hi[1] - b->lo[1], hi[2] - b->lo[2]));
    b->h = fmax(h, ext / 128.0); /* at most 129^3 buckets */
    size_t nb = 1;
    for (int k = 0; k < 3; ++k) {
        b->n[k] = (int)floor((hi[k] - b->lo[k]) / b->h) + 1;
        nb *= (size_t)b->n[k];
    }
    b->start = calloc(nb + 1, sizeof *b->start);
    b->idx = malloc((size_t)(np > 0 ? np : 1) * sizeof *b->idx);
    int *pos = malloc((nb + 1) * sizeof *pos);
    if (!b->start || !b->idx || !pos) {
        free(b->start);
        free(b->idx);
        free(pos);
        return MS_ERR_NOMEM;
    }
    for (int i = 0; i < np; ++i) {
        const double *p = x + 3 * i;
        size_t c = ((size_t)bgrid_cell(b, p, 2) * (size_t)b->n[1] + (size_t)bgrid_cell(b, p, 1)) *
                       (size_t)b->n[0] + (size_t)bgrid_cell(b, p, 0);
        b->start[c + 1]++;
    }
    for (size_t c = 0; c < nb; ++c)
        b->start[c + 1] += b->start[c];
    memcpy(pos, b->start, (nb + 1) * sizeof *pos);
    for (int i = 0; i < np; ++i) {
        const double *p = x + 3 * i;
        size_t c = ((size_t)bgrid_cell(b, p, 2) * (size_t)b->n[1] + (size_t)bgrid_cell(b, p, 1)) *
                       (size_t)b->n[0] + (size_t)bgrid_cell(b, p, 0);
        b->idx[pos[c]++] = i;
    }
    free(pos);
    return MS_OK;
}

static void bgrid_free(bgrid *b)
{
    free(b->start);
    free(b->idx);
}

int ms_anl_velocity_phase(const ms_mesh *target, const double *normal, int ncell,
                          const double *vcell, double R, const ms_mesh *sample,
                          const int *cell1, const double *phi1, const int *cell2,
                          const double *phi2, double *vel, double *vn, double *vt, ms_err *err)
{
    const char *who = "velocity field";
    MS_TRY(check_velocity_args(target, ncell, vcell, R, vel, who, err));
    MS_TRY(check_mesh(sample, "velocity field (sample mesh)", err));
    if (!cell1 || !phi1 || (!cell2) != (!phi2))
        return ms_err_set(err, MS_ERR_ARG, "%s: missing cell indicator arrays", who);
    const int ns = sample->nv;
    for (int y = 0; y < ns; ++y) {
        if (cell1[y] >= ncell || (cell2 && cell2[y] >= ncell))
            return ms_err_set(err, MS_ERR_ARG, "%s: sample point %d refers to cell %d of %d",
                              who, y, cell1[y] >= ncell ? cell1[y] : cell2[y], ncell);
        if ((cell1[y] >= 0 && !isfinite(phi1[y])) || (cell2 && cell2[y] >= 0 && !isfinite(phi2[y])))
            return ms_err_set(err, MS_ERR_ARG, "%s: phase field not finite at sample point %d",
                              who, y);
    }
    double *mass = malloc((size_t)ns * sizeof *mass);
    double *u = malloc((size_t)ns * 4 * sizeof *u); /* sum chi v (3) and sum chi */
    bgrid b = {0};
    if (!mass || !u || bgrid_build(&b, ns, sample->x, R) < 0) {
        free(mass);
        free(u);
        return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", who);
    }
    ms_anl_vertex_areas(sample, mass, NULL);
    for (int y = 0; y < ns; ++y) {
        double *uy = u + 4 * y;
        uy[0] = uy[1] = uy[2] = uy[3] = 0;
        for (int s = 0; s < 2; ++s) {
            const int *cc = s ? cell2 : cell1;
            const double *pp = s ? phi2 : phi1;
            if (!cc || cc[y] < 0)
                continue;
            double chi = 0.5 * (pp[y] + 1.0);
            chi = chi < 0 ? 0 : (chi > 1 ? 1 : chi);
            for (int k = 0; k < 3; ++k)
                uy[k] += chi * vcell[3 * cc[y] + k];
            uy[3] += chi;
        }
    }
    for (int i = 0; i < target->nv; ++i) {
        const double *x = target->x + 3 * i;
        double acc[4] = {0, 0, 0, 0};
        int c0[3], c1[3];
        for (int k = 0; k < 3; ++k) {
            double lo = x[k] - R, hi = x[k] + R;
            c0[k] = (int)floor((lo - b.lo[k]) / b.h);
            c1[k] = (int)floor((hi - b.lo[k]) / b.h);
            c0[k] = c0[k] < 0 ? 0 : c0[k];
            c1[k] = c1[k] >= b.n[k] ? b.n[k] - 1 : c1[k];
        }
        for (int cz = c0[2]; cz <= c1[2]; ++cz)
            for (int cy = c0[1]; cy <= c1[1]; ++cy)
                for (int cx = c0[0]; cx <= c1[0]; ++cx) {
                    size_t c = ((size_t)cz * (size_t)b.n[1] + (size_t)cy) * (size_t)b.n[0] +
                               (size_t)cx;
                    for (int q = b.start[c]; q < b.start[c + 1]; ++q) {
                        int y = b.idx[q];
                        const double *py = sample->x + 3 * y;
                        double d[3] = {py[0] - x[0], py[1] - x[1], py[2] - x[2]};
                        double dist = sqrt(dot3(d, d));
                        if (dist >= R)
                            continue;
                        double w = (1.0 - dist / R) * mass[y];
                        for (int k = 0; k < 4; ++k)
                            acc[k] += w * u[4 * y + k];
                    }
                }
        for (int k = 0; k < 3; ++k)
            vel[3 * i + k] = acc[3] > 0 ? acc[k] / acc[3] : 0.0;
    }
    free(mass);
    free(u);
    bgrid_free(&b);
    return split_normal(target, normal, vel, vn, vt, err);
}

int ms_anl_velocity_gauss(const ms_mesh *target, const double *normal, int ncell,
                          const double *centre, const double *vcell, double R, double *vel,
                          double *vn, double *vt, ms_err *err)
{
    const char *who = "velocity field (Gaussian)";
    MS_TRY(check_velocity_args(target, ncell, vcell, R, vel, who, err));
    if (!centre)
        return ms_err_set(err, MS_ERR_ARG, "%s: NULL centres", who);
    for (int i = 0; i < 3 * ncell; ++i)
        if (!isfinite(centre[i]))
            return ms_err_set(err, MS_ERR_ARG, "%s: centre of cell %d is not finite", who, i / 3);
    for (int i = 0; i < target->nv; ++i) {
        const double *x = target->x + 3 * i;
        double acc[3] = {0, 0, 0}, wsum = 0, dmin = INFINITY;
        /* shift the exponents by the nearest centre so far-away targets do
         * not underflow to 0/0 */
        for (int c = 0; c < ncell; ++c) {
            double d[3] = {x[0] - centre[3 * c], x[1] - centre[3 * c + 1],
                           x[2] - centre[3 * c + 2]};
            dmin = fmin(dmin, dot3(d, d));
        }
        for (int c = 0; c < ncell; ++c) {
            double d[3] = {x[0] - centre[3 * c], x[1] - centre[3 * c + 1],
                           x[2] - centre[3 * c + 2]};
            double w = exp(-(dot3(d, d) - dmin) / (2 * R * R));
            for (int k = 0; k < 3; ++k)
                acc[k] += w * vcell[3 * c + k];
            wsum += w;
        }
        for (int k = 0; k < 3; ++k)
            vel[3 * i + k] = acc[k] / wsum;
    }
    return split_normal(target, normal, vel, vn, vt, err);
}
