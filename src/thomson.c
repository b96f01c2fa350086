/*
 * Thomson problem, PRNG and spherical convex hull (see thomson.h).
 *
 * ---- Energy and gradient -------------------------------------------------
 *   E(x) = sum_{i<j} 1/r_ij,   r_ij = |x_i - x_j|,   |x_i| = 1.
 *   Euclidean gradient  G_i = dE/dx_i = -sum_{j != i} (x_i - x_j) / r_ij^3.
 *   On the sphere only its tangential part counts:
 *       g_i = (I - x_i x_i^T) G_i,
 *   and a minimum has g_i = 0 for all i.  The convergence measure is
 *   max_i |g_i|.
 *
 * ---- Minimiser: L-BFGS on the scale-invariant lift ------------------------
 *   Minimise F(y) = E(y_1/|y_1|, ..., y_N/|y_N|) over y in R^{3N}, an
 *   unconstrained smooth function whose minima are the Thomson minima.
 *   With x_i = y_i/|y_i|:   dF/dy_i = g_i / |y_i|   (tangent to y_i).
 *   Standard L-BFGS (memory 8, initial Hessian (s.y)/(y.y)) on F.  Line
 *   search: backtracking from the unit step with quadratic interpolation,
 *   accepting a step on the Armijo condition phi(a) <= phi(0) + 1e-4 a phi'(0)
 *   or, once energy differences are at rounding level, on the approximate
 *   Wolfe condition of Hager & Zhang,
 *       phi(a) <= phi(0) + 1e-13 |phi(0)|,  -0.9 |phi'(0)| <= phi'(a) <= 0.8 |phi'(0)|,
 *   which uses the (accurate) directional derivative instead of the
 *   (rounded) energy, so the gradient can be driven down to ~1e-10.  A step
 *   moves no point by more than 0.3 |x|-units.  Since gradient steps are
 *   tangent, |y_i| drifts up slowly; when some | |y_i| - 1 | > 0.05 all y_i
 *   are renormalised and the L-BFGS memory is cleared.
 *
 *   Global search: `restarts` independent random starts (stream
 *   MS_RNG_STREAM_THOMSON + r), each minimised to max|g| <= 1e-6 (energy
 *   then exact to ~|g|^2, far below the gaps between local minima), the
 *   lowest kept (the first on ties) and then polished to max|g| <= 1e-11 n
 *   + 1e-10.
 *
 * ---- PRNG ------------------------------------------------------------------
 *   splitmix64 (Steele, Lea & Flood 2014): state z += 0x9e3779b97f4a7c15,
 *   output mix(z) with the bijective finaliser
 *       mix(z) = h(h(z ^ z>>30) * 0xbf58476d1ce4e5b9 ^ ...>>27) * 0x94d049bb133111eb ^ ...>>31.
 *   xoshiro256** (Blackman & Vigna 2018): output rotl(s1*5, 7)*9, then the
 *   linear state update  t = s1<<17; s2^=s0; s3^=s1; s1^=s2; s0^=s3; s2^=t;
 *   s3 = rotl(s3, 45).
 *   Seeding (seed, stream): z0 = mix(mix(seed) + (2 stream + 1) * C) with
 *   an odd constant C; the four state words are the next four splitmix64
 *   outputs from z0.  For a fixed seed, stream -> z0 is injective (affine
 *   with odd slope mod 2^64, then a bijection), so distinct streams start
 *   splitmix64 at scattered points; their 256-bit xoshiro states are then
 *   unrelated points on the 2^256 - 1 cycle, and overlap of any two streams
 *   within 2^64 draws has probability ~2^-128.
 *   uniform: (next >> 11) * 2^-53.  normal: Box-Muller,
 *   z = sqrt(-2 ln(1 - u1)) cos(2 pi u2).
 *
 * ---- Convex hull (= spherical Delaunay) ---------------------------------------
 *   Incremental hull.  Faces are triangles (v0, v1, v2), counter-clockwise
 *   seen from outside, with nb[k] the face across edge v_k -> v_{k+1}.
 *   orient(a, b, c, d) = ((b - a) x (c - a)) . (d - a) > 0 iff d sees face
 *   abc.  It is evaluated in floating point with an error bound of
 *   1e-14 * (sum of |products|) (Shewchuk's bound is 7.8e-16) and, when the
 *   sign is uncertain, exactly: orient = det(b,c,d) - det(a,c,d) +
 *   det(a,b,d) - det(a,b,c), 24 triple products of input coordinates, each
 *   split exactly into 4 doubles with fma(), summed exactly with Shewchuk's
 *   grow-expansion (nonoverlapping, zero-eliminated); the sign is that of
 *   the largest component.  So every decision is exact and the hull is the
 *   exact hull of the input doubles (assuming no underflow in the triple
 *   products, i.e. nonzero coordinates above ~1e-100 in magnitude).
 *   Insertion of p: locate a visible face by walking over the faces
 *   towards p (move across the edge a->b with p . (a x b) < 0, i.e. to the
 *   face whose cone from the origin contains p; for points on a sphere
 *   around the origin that face sees p), with a full scan as fallback;
 *   grow the visible region (orient > 0 strictly) by flood fill over
 *   neighbours; replace it by the cone from p over its boundary (horizon).
 *   Coplanar faces are not visible, so cocircular points give a valid
 *   triangulation of their common plane.  Points that see no face (inside
 *   the hull by rounding, e.g. 4 cocircular points) or that later fall
 *   inside it are inserted at the end into the face whose cone contains
 *   them (split into three).  Degrees then come from the edges; the face
 *   count 2n - 4 is checked.
 */
#include "thomson.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "par.h"
#include "status.h"

#define MS_THOMSON_NMAX 100000

/* ============================ PRNG ======================================== */

static uint64_t mix64(uint64_t z)
{
    z = (z ^ (z >> 30)) * UINT64_C(0xbf58476d1ce4e5b9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94d049bb133111eb);
    return z ^ (z >> 31);
}

static uint64_t splitmix64_next(uint64_t *z)
{
    *z += UINT64_C(0x9e3779b97f4a7c15);
    return mix64(*z);
}

static uint64_t rotl64(uint64_t v, int k)
{
    return (v << k) | (v >> (64 - k));
}

void ms_rng_seed(ms_rng *r, uint64_t seed, uint64_t stream)
{
    uint64_t z = mix64(mix64(seed) + (2 * stream + 1) * UINT64_C(0xd1b54a32d192ed03));
    for (int k = 0; k < 4; ++k)
        r->s[k] = splitmix64_next(&z);
    if (!(r->s[0] | r->s[1] | r->s[2] | r->s[3]))
        r->s[0] = UINT64_C(0x9e3779b97f4a7c15); /* all-zero state is a fixed point */
}

uint64_t ms_rng_next(ms_rng *r)
{
    uint64_t *s = r->s;
    uint64_t out = rotl64(s[1] * 5, 7) * 9;
    uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl64(s[3], 45);
    return out;
}

double ms_rng_uniform(ms_rng *r)
{
    return (double)(ms_rng_next(r) >> 11) * 0x1.0p-53;
}

double ms_rng_normal(ms_rng *r)
{
    double u1 = 1.0 - ms_rng_uniform(r); /* (0, 1] */
    double u2 = ms_rng_uniform(r);
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* ============================ random points =============================== */

static void fill_random_points(ms_rng *r, int n, double *x)
{
    for (int i = 0; i < n; ++i) {
        double z = 2.0 * ms_rng_uniform(r) - 1.0;
        double phi = 2.0 * M_PI * ms_rng_uniform(r);
        double s = sqrt(fmax(0.0, 1.0 - z * z));
        double p[3] = {s * cos(phi), s * sin(phi), z};
        double nrm = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        for (int k = 0; k < 3; ++k)
            x[3 * i + k] = p[k] / nrm;
    }
}

int ms_points_random(int n, uint64_t seed, double *x, ms_err *err)
{
    if (n < 2 || n > MS_THOMSON_NMAX)
        return ms_err_set(err, MS_ERR_ARG, "ms_points_random: n = %d outside [2, %d]", n,
                          MS_THOMSON_NMAX);
    if (!x)
        return ms_err_set(err, MS_ERR_ARG, "ms_points_random: x is NULL");
    ms_rng r;
    ms_rng_seed(&r, seed, MS_RNG_STREAM_THOMSON);
    fill_random_points(&r, n, x);
    ms_err_clear(err);
    return MS_OK;
}

/* ============================ energy ====================================== */

double ms_thomson_energy(int n, const double *x)
{
    /* Neumaier (improved Kahan) summation of the n(n-1)/2 terms. */
    double sum = 0.0, comp = 0.0;
    for (int i = 0; i < n; ++i) {
        const double *xi = x + 3 * i;
        for (int j = i + 1; j < n; ++j) {
            const double *xj = x + 3 * j;
            double dx = xi[0] - xj[0], dy = xi[1] - xj[1], dz = xi[2] - xj[2];
            double t = 1.0 / sqrt(dx * dx + dy * dy + dz * dz);
            double s = sum + t;
            if (fabs(sum) >= fabs(t))
                comp += (sum - s) + t;
            else
                comp += (t - s) + sum;
            sum = s;
        }
    }
    return sum + comp;
}

/* Energy of the unit vectors x and the Euclidean gradient G = dE/dx. */
static double energy_grad(int n, const double *x, double *G)
{
    double e = 0.0;
    memset(G, 0, sizeof(double) * 3 * (size_t)n);
    for (int i = 0; i < n; ++i) {
        const double *xi = x + 3 * i;
        double gx = 0, gy = 0, gz = 0;
        for (int j = i + 1; j < n; ++j) {
            const double *xj = x + 3 * j;
            double dx = xi[0] - xj[0], dy = xi[1] - xj[1], dz = xi[2] - xj[2];
            double r2 = dx * dx + dy * dy + dz * dz;
            double inv = 1.0 / sqrt(r2);
            double inv3 = inv * inv * inv;
            e += inv;
            dx *= inv3;
            dy *= inv3;
            dz *= inv3;
            gx -= dx;
            gy -= dy;
            gz -= dz;
            G[3 * j] += dx;
            G[3 * j + 1] += dy;
            G[3 * j + 2] += dz;
        }
        G[3 * i] += gx;
        G[3 * i + 1] += gy;
        G[3 * i + 2] += gz;
    }
    return e;
}

/* ============================ L-BFGS ====================================== */

#define LB_M 8

typedef struct lbfgs_ws {
    int n;
    double *s, *t;        /* [LB_M][3n] step and gradient-change pairs */
    double rho[LB_M], alpha[LB_M];
    double *g, *gn, *d, *yt, *xs, *G; /* [3n] each */
} lbfgs_ws;

static void lbfgs_free(lbfgs_ws *w)
{
    free(w->s);
    free(w->t);
    free(w->g);
    free(w->gn);
    free(w->d);
    free(w->yt);
    free(w->xs);
    free(w->G);
    memset(w, 0, sizeof *w);
}

static int lbfgs_alloc(lbfgs_ws *w, int n)
{
    size_t m = 3 * (size_t)n;
    memset(w, 0, sizeof *w);
    w->n = n;
    w->s = malloc(sizeof(double) * m * LB_M);
    w->t = malloc(sizeof(double) * m * LB_M);
    w->g = malloc(sizeof(double) * m);
    w->gn = malloc(sizeof(double) * m);
    w->d = malloc(sizeof(double) * m);
    w->yt = malloc(sizeof(double) * m);
    w->xs = malloc(sizeof(double) * m);
    w->G = malloc(sizeof(double) * m);
    if (!w->s || !w->t || !w->g || !w->gn || !w->d || !w->yt || !w->xs || !w->G) {
        lbfgs_free(w);
        return MS_ERR_NOMEM;
    }
    return MS_OK;
}

static double dot(size_t m, const double *a, const double *b)
{
    double s = 0.0;
    for (size_t i = 0; i < m; ++i)
        s += a[i] * b[i];
    return s;
}

/* F(y) and dF/dy into g; *gmax = max_i |g_i| of the tangential gradient on
 * the sphere (|dF/dy_i| * |y_i|).  Uses w->xs, w->G. */
static double lift_eval(lbfgs_ws *w, const double *y, double *g, double *gmax)
{
    int n = w->n;
    double *x = w->xs, *G = w->G;
    for (int i = 0; i < n; ++i) {
        const double *yi = y + 3 * i;
        double r = sqrt(yi[0] * yi[0] + yi[1] * yi[1] + yi[2] * yi[2]);
        for (int k = 0; k < 3; ++k)
            x[3 * i + k] = yi[k] / r;
    }
    double e = energy_grad(n, x, G);
    double gm = 0.0;
    for (int i = 0; i < n; ++i) {
        const double *yi = y + 3 * i;
        const double *xi = x + 3 * i;
        double *Gi = G + 3 * i;
        double r = sqrt(yi[0] * yi[0] + yi[1] * yi[1] + yi[2] * yi[2]);
        double gx = Gi[0] * xi[0] + Gi[1] * xi[1] + Gi[2] * xi[2];
        double t0 = Gi[0] - gx * xi[0], t1 = Gi[1] - gx * xi[1], t2 = Gi[2] - gx * xi[2];
        double a = sqrt(t0 * t0 + t1 * t1 + t2 * t2);
        if (a > gm || a != a)
            gm = a;
        g[3 * i] = t0 / r;
        g[3 * i + 1] = t1 / r;
        g[3 * i + 2] = t2 / r;
    }
    *gmax = gm;
    return e;
}

/* Largest per-point length of a vector v [n][3]. */
static double max_point_norm(int n, const double *v)
{
    double m = 0.0;
    for (int i = 0; i < n; ++i) {
        const double *vi = v + 3 * i;
        double a = vi[0] * vi[0] + vi[1] * vi[1] + vi[2] * vi[2];
        if (a > m)
            m = a;
    }
    return sqrt(m);
}

static int normalise_if_drifted(int n, double *y, double tol)
{
    int drift = 0;
    for (int i = 0; i < n && !drift; ++i) {
        const double *yi = y + 3 * i;
        double r = sqrt(yi[0] * yi[0] + yi[1] * yi[1] + yi[2] * yi[2]);
        if (fabs(r - 1.0) > tol)
            drift = 1;
    }
    if (!drift)
        return 0;
    for (int i = 0; i < n; ++i) {
        double *yi = y + 3 * i;
        double r = sqrt(yi[0] * yi[0] + yi[1] * yi[1] + yi[2] * yi[2]);
        for (int k = 0; k < 3; ++k)
            yi[k] /= r;
    }
    return 1;
}

/* Minimise from y (overwritten with the minimiser, points normalised) to
 * max|g| <= gtol.  Returns the energy; *gmax_out the final max|g|, *iters
 * the number of iterations.  Non-finite energies are rejected by the line
 * search (a trial with coinciding points is backtracked). */
static double lbfgs_minimise(lbfgs_ws *w, double *y, double gtol, int maxit, double *gmax_out,
                             int *iters)
{
    const int n = w->n;
    const size_t m = 3 * (size_t)n;
    const double max_disp = 0.3;
    double *g = w->g, *gn = w->gn, *d = w->d, *yt = w->yt;
    double gmax, gmax_t = 0.0;
    normalise_if_drifted(n, y, 0.0);
    double f = lift_eval(w, y, g, &gmax);
    int npair = 0, head = 0, fails = 0, it = 0;

    for (it = 0; it < maxit && gmax > gtol; ++it) {
        /* d = -H g by the two-loop recursion */
        for (size_t i = 0; i < m; ++i)
            d[i] = -g[i];
        for (int k = 0; k < npair; ++k) {
            int j = (head - 1 - k + 2 * LB_M) % LB_M;
            double a = w->rho[j] * dot(m, w->s + (size_t)j * m, d);
            w->alpha[j] = a;
            const double *tj = w->t + (size_t)j * m;
            for (size_t i = 0; i < m; ++i)
                d[i] -= a * tj[i];
        }
        if (npair > 0) {
            int j = (head - 1 + LB_M) % LB_M;
            const double *tj = w->t + (size_t)j * m;
            double gamma = 1.0 / (w->rho[j] * dot(m, tj, tj));
            for (size_t i = 0; i < m; ++i)
                d[i] *= gamma;
        }
        for (int k = npair - 1; k >= 0; --k) {
            int j = (head - 1 - k + 2 * LB_M) % LB_M;
            const double *tj = w->t + (size_t)j * m;
            const double *sj = w->s + (size_t)j * m;
            double b = w->rho[j] * dot(m, tj, d);
            double c = w->alpha[j] - b;
            for (size_t i = 0; i < m; ++i)
                d[i] += c * sj[i];
        }
        double gd = dot(m, g, d);
        if (!(gd < 0.0)) { /* not a descent direction: steepest descent */
            npair = 0;
            for (size_t i = 0; i < m; ++i)
                d[i] = -g[i];
            gd = -dot(m, g, g);
        }
        double dmax = max_point_norm(n, d);
        double a = 1.0;
        if (npair == 0) /* no curvature information: move ~0.05 spacing */
            a = 0.05 * sqrt(4.0 * M_PI / n) / dmax;
        if (a * dmax > max_disp)
            a = max_disp / dmax;

        /* backtracking line search */
        int ok = 0;
        double ft = 0.0;
        for (int ls = 0; ls < 40; ++ls) {
            for (size_t i = 0; i < m; ++i)
                yt[i] = y[i] + a * d[i];
            ft = lift_eval(w, yt, gn, &gmax_t);
            if (isfinite(ft)) {
                double dpt = dot(m, gn, d);
                if (ft <= f + 1e-4 * a * gd) {
                    ok = 1;
                    break;
                }
                if (ft <= f + 1e-13 * fabs(f) && dpt >= 0.9 * gd && dpt <= -0.8 * gd) {
                    ok = 1;
                    break;
                }
                /* minimiser of the quadratic through phi(0), phi'(0), phi(a) */
                double den = 2.0 * (ft - f - gd * a);
                double an = den > 0.0 ? -gd * a * a / den : 0.5 * a;
                if (!(an >= 0.1 * a))
                    an = 0.1 * a;
                if (an > 0.5 * a)
                    an = 0.5 * a;
                a = an;
            } else {
                a *= 0.1;
            }
        }
        if (!ok) {
            if (npair == 0 || ++fails >= 2)
                break; /* stalled at rounding level */
            npair = 0;
            continue;
        }
        fails = 0;
        /* store the pair s = yt - y, t = gn - g */
        double *sj = w->s + (size_t)head * m, *tj = w->t + (size_t)head * m;
        for (size_t i = 0; i < m; ++i) {
            sj[i] = yt[i] - y[i];
            tj[i] = gn[i] - g[i];
        }
        double st = dot(m, sj, tj), tt = dot(m, tj, tj);
        if (st > 1e-12 * sqrt(dot(m, sj, sj) * tt) && tt > 0.0) {
            w->rho[head] = 1.0 / st;
            head = (head + 1) % LB_M;
            if (npair < LB_M)
                npair++;
        }
        memcpy(y, yt, sizeof(double) * m);
        memcpy(g, gn, sizeof(double) * m);
        f = ft;
        gmax = gmax_t;
        if (normalise_if_drifted(n, y, 0.05)) {
            npair = 0;
            f = lift_eval(w, y, g, &gmax);
        }
    }
    normalise_if_drifted(n, y, 0.0);
    *gmax_out = gmax;
    *iters = it;
    return f;
}

int ms_thomson(int n, uint64_t seed, int restarts, double *x, double *energy, ms_err *err)
{
    if (n < 2 || n > MS_THOMSON_NMAX)
        return ms_err_set(err, MS_ERR_ARG, "ms_thomson: n = %d outside [2, %d]", n,
                          MS_THOMSON_NMAX);
    if (restarts < 1)
        return ms_err_set(err, MS_ERR_ARG, "ms_thomson: restarts = %d < 1", restarts);
    if (!x)
        return ms_err_set(err, MS_ERR_ARG, "ms_thomson: x is NULL");
    size_t m = 3 * (size_t)n;
    const double gtol_coarse = 1e-6, gtol_fine = 1e-11 * n + 1e-10;
    const int maxit = 20000;
    /* The restarts are independent: threads share them out, each keeps
     * the lowest minimum of its own restarts (the first on ties), and the
     * lowest of those over all threads (the lowest restart number on ties)
     * is the one a serial loop keeps, bitwise, for any thread count.  In a
     * distributed run the ranks share them out first (restart r on rank
     * r mod P) and agree on the lowest the same way (below). */
    const int P = ms_par_size(), me = ms_par_rank();
    double best = INFINITY;
    int best_r = -1, nomem = 0;
#pragma omp parallel
    {
        lbfgs_ws w;
        double *y = malloc(sizeof(double) * m), *mine = malloc(sizeof(double) * m);
        int ok = y && mine && lbfgs_alloc(&w, n) == MS_OK;
        double my_best = INFINITY;
        int my_r = -1;
        if (!ok) {
#pragma omp atomic write
            nomem = 1;
        }
#pragma omp for schedule(dynamic, 1)
        for (int r = 0; r < restarts; ++r) {
            if (!ok || r % P != me)
                continue;
            ms_rng rng;
            double gm;
            int its;
            ms_rng_seed(&rng, seed, MS_RNG_STREAM_THOMSON + (uint64_t)r);
            fill_random_points(&rng, n, y);
            double e = lbfgs_minimise(&w, y, gtol_coarse, maxit, &gm, &its);
            if (e < my_best || (e == my_best && r < my_r)) {
                my_best = e;
                my_r = r;
                memcpy(mine, y, sizeof(double) * m);
            }
        }
#pragma omp critical(ms_thomson_best)
        if (my_r >= 0 && (my_best < best || (my_best == best && my_r < best_r))) {
            best = my_best;
            best_r = my_r;
            memcpy(x, mine, sizeof(double) * m);
        }
        if (ok)
            lbfgs_free(&w);
        free(y);
        free(mine);
    }
    if (P > 1) {
        /* the lowest minimum over the ranks: energies are positive, so
         * their IEEE bit patterns order as integers (+inf last), one MIN
         * reduction finds it, a second the lowest restart that reached it,
         * whose rank then sends its points */
        long flag = nomem, key, r_key;
        ms_par_allreduce(&flag, 1, MS_PAR_MAX);
        nomem = (int)flag;
        uint64_t bits;
        memcpy(&bits, &best, sizeof bits);
        key = (long)bits;
        ms_par_allreduce(&key, 1, MS_PAR_MIN);
        r_key = (long)bits == key && best_r >= 0 ? best_r : restarts;
        ms_par_allreduce(&r_key, 1, MS_PAR_MIN);
        bits = (uint64_t)key;
        memcpy(&best, &bits, sizeof best);
        if (!nomem && r_key < restarts) {
            ms_par_bcast(x, sizeof(double) * m, (int)(r_key % P));
            best_r = (int)r_key;
        }
    }
    if (nomem)
        return ms_err_set(err, MS_ERR_NOMEM, "ms_thomson: out of memory for n = %d", n);
    if (!isfinite(best))
        return ms_err_set(err, MS_ERR_NUMERIC, "ms_thomson: no finite minimum found (n = %d)", n);
    lbfgs_ws w;
    if (lbfgs_alloc(&w, n) != MS_OK)
        return ms_err_set(err, MS_ERR_NOMEM, "ms_thomson: out of memory for n = %d", n);
    double gmax = 0.0;
    int iters = 0, rc = MS_OK;
    lbfgs_minimise(&w, x, gtol_fine, maxit, &gmax, &iters);
    double e = ms_thomson_energy(n, x);
    if (energy)
        *energy = e;
    if (!(gmax <= gtol_fine))
        rc = ms_err_set(err, MS_WARN_NOT_CONVERGED,
                        "ms_thomson: n = %d: max tangential gradient %.3g > %.3g", n, gmax,
                        gtol_fine);
    else
        ms_err_clear(err);
    lbfgs_free(&w);
    return rc;
}

/* ============================ exact orientation =========================== */

static void two_sum(double a, double b, double *s, double *e)
{
    double x = a + b;
    double bv = x - a;
    double av = x - bv;
    *s = x;
    *e = (a - av) + (b - bv);
}

/* h (length *len, nonoverlapping, increasing magnitude) += b, exactly. */
static void grow_expansion(double *h, int *len, double b)
{
    double q = b;
    int k = 0;
    for (int i = 0; i < *len; ++i) {
        double s, e;
        two_sum(q, h[i], &s, &e);
        if (e != 0.0)
            h[k++] = e;
        q = s;
    }
    if (q != 0.0 || k == 0)
        h[k++] = q;
    *len = k;
}

/* Add sign * u*v*w exactly to the expansion. */
static void add_triple(double *h, int *len, double sign, double u, double v, double w)
{
    double p = u * v, pe = fma(u, v, -p);
    double q1 = p * w, q1e = fma(p, w, -q1);
    double q2 = pe * w, q2e = fma(pe, w, -q2);
    grow_expansion(h, len, sign * q2e);
    grow_expansion(h, len, sign * q2);
    grow_expansion(h, len, sign * q1e);
    grow_expansion(h, len, sign * q1);
}

/* Add sign * det[a; b; c] (rows) exactly. */
static void add_det3(double *h, int *len, double sign, const double *a, const double *b,
                     const double *c)
{
    add_triple(h, len, sign, a[0], b[1], c[2]);
    add_triple(h, len, -sign, a[0], b[2], c[1]);
    add_triple(h, len, sign, a[1], b[2], c[0]);
    add_triple(h, len, -sign, a[1], b[0], c[2]);
    add_triple(h, len, sign, a[2], b[0], c[1]);
    add_triple(h, len, -sign, a[2], b[1], c[0]);
}

static int orient_exact(const double *a, const double *b, const double *c, const double *d)
{
    double h[128];
    int len = 0;
    add_det3(h, &len, 1.0, b, c, d);
    add_det3(h, &len, -1.0, a, c, d);
    add_det3(h, &len, 1.0, a, b, d);
    add_det3(h, &len, -1.0, a, b, c);
    double top = h[len - 1];
    return (top > 0.0) - (top < 0.0);
}

/* Sign of ((b - a) x (c - a)) . (d - a): filtered, exact when uncertain. */
static int orient(const double *a, const double *b, const double *c, const double *d)
{
    double ux = b[0] - a[0], uy = b[1] - a[1], uz = b[2] - a[2];
    double vx = c[0] - a[0], vy = c[1] - a[1], vz = c[2] - a[2];
    double wx = d[0] - a[0], wy = d[1] - a[1], wz = d[2] - a[2];
    double t1 = uy * vz, t2 = uz * vy, t3 = uz * vx, t4 = ux * vz, t5 = ux * vy, t6 = uy * vx;
    double det = (t1 - t2) * wx + (t3 - t4) * wy + (t5 - t6) * wz;
    double perm = (fabs(t1) + fabs(t2)) * fabs(wx) + (fabs(t3) + fabs(t4)) * fabs(wy) +
                  (fabs(t5) + fabs(t6)) * fabs(wz);
    double bound = 1e-14 * perm;
    if (det > bound)
        return 1;
    if (det < -bound)
        return -1;
    return orient_exact(a, b, c, d);
}

/* ============================ convex hull ================================== */

typedef struct hface {
    int v[3];  /* counter-clockwise seen from outside */
    int nb[3]; /* nb[k]: face across edge v[k] -> v[(k+1)%3] */
} hface;

typedef struct hull {
    int n;
    const double *x;
    hface *f;
    char *alive;
    int *state; /* flood-fill stamp: +stamp visible, -stamp tested not visible */
    int nf, cap;
    int *freelist;
    int nfree;
    int nalive;
} hull;

static int hull_new_face(hull *h, int a, int b, int c)
{
    int id;
    if (h->nfree > 0)
        id = h->freelist[--h->nfree];
    else if (h->nf < h->cap)
        id = h->nf++;
    else
        return -1;
    h->f[id].v[0] = a;
    h->f[id].v[1] = b;
    h->f[id].v[2] = c;
    h->f[id].nb[0] = h->f[id].nb[1] = h->f[id].nb[2] = -1;
    h->alive[id] = 1;
    h->state[id] = 0;
    h->nalive++;
    return id;
}

static void hull_kill_face(hull *h, int id)
{
    h->alive[id] = 0;
    h->freelist[h->nfree++] = id;
    h->nalive--;
}

static int face_sees(const hull *h, int id, int p)
{
    const int *v = h->f[id].v;
    const double *x = h->x;
    return orient(x + 3 * v[0], x + 3 * v[1], x + 3 * v[2], x + 3 * p) > 0;
}

/* p . (a x b): > 0 when p is on the inner side of the plane (O, a, b) for
 * an edge a -> b of a counter-clockwise face. */
static double cone_side(const double *a, const double *b, const double *p)
{
    return p[0] * (a[1] * b[2] - a[2] * b[1]) + p[1] * (a[2] * b[0] - a[0] * b[2]) +
           p[2] * (a[0] * b[1] - a[1] * b[0]);
}

/* Walk from face `start` to the face whose cone from the origin contains
 * p; returns the face reached (which may not contain p if the walk was
 * cut short).  *score: min over the three edges of cone_side. */
static int hull_walk(const hull *h, int start, int p, double *score)
{
    const double *x = h->x, *xp = x + 3 * p;
    int f = start;
    int maxsteps = h->nalive + 8;
    double sc = -INFINITY;
    for (int step = 0; step < maxsteps; ++step) {
        const int *v = h->f[f].v;
        int kmin = 0;
        double smin = INFINITY;
        for (int k = 0; k < 3; ++k) {
            double s = cone_side(x + 3 * v[k], x + 3 * v[(k + 1) % 3], xp);
            if (s < smin) {
                smin = s;
                kmin = k;
            }
        }
        sc = smin;
        if (smin >= 0.0)
            break;
        f = h->f[f].nb[kmin];
    }
    *score = sc;
    return f;
}

/* Link faces: make a the neighbour of b across b's edge (u -> v) reversed. */
static void link_pair(hull *h, int fa, int ka, int fb)
{
    h->f[fa].nb[ka] = fb;
    int u = h->f[fa].v[ka], v = h->f[fa].v[(ka + 1) % 3];
    for (int k = 0; k < 3; ++k)
        if (h->f[fb].v[k] == v && h->f[fb].v[(k + 1) % 3] == u)
            h->f[fb].nb[k] = fa;
}

typedef struct hedge {
    int a, b, g; /* horizon edge a -> b of a visible face, g the hidden face beyond */
} hedge;

/* Insert point p, visible face f0 known.  Work arrays: stack [cap], edges
 * [cap + 2], start_at / start_stamp [n]. */
static int hull_insert(hull *h, int p, int f0, int stamp, int *stack, int *vis, hedge *edges,
                       int *start_at, int *start_stamp, int *last_face)
{
    int nst = 0, nvis = 0, ne = 0;
    h->state[f0] = stamp;
    stack[nst++] = f0;
    while (nst > 0) {
        int f = stack[--nst];
        vis[nvis++] = f;
        for (int k = 0; k < 3; ++k) {
            int g = h->f[f].nb[k];
            if (h->state[g] == stamp || h->state[g] == -stamp)
                continue;
            if (face_sees(h, g, p)) {
                h->state[g] = stamp;
                stack[nst++] = g;
            } else {
                h->state[g] = -stamp;
            }
        }
    }
    for (int i = 0; i < nvis; ++i) {
        int f = vis[i];
        for (int k = 0; k < 3; ++k) {
            int g = h->f[f].nb[k];
            if (h->state[g] != stamp) {
                edges[ne].a = h->f[f].v[k];
                edges[ne].b = h->f[f].v[(k + 1) % 3];
                edges[ne].g = g;
                ne++;
            }
        }
    }
    /* The horizon must be one simple cycle (the visible region a disk;
     * vertices inside it leave the hull and are re-inserted at the end). */
    for (int i = 0; i < ne; ++i) {
        int a = edges[i].a;
        if (start_stamp[a] == stamp)
            return MS_ERR_INTERNAL; /* a vertex twice on the horizon */
        start_stamp[a] = stamp;
        start_at[a] = i;
    }
    {
        int v = edges[0].b, len = 1;
        while (v != edges[0].a && len <= ne) {
            if (start_stamp[v] != stamp)
                return MS_ERR_INTERNAL; /* horizon not closed */
            v = edges[start_at[v]].b;
            len++;
        }
        if (len != ne)
            return MS_ERR_INTERNAL; /* several horizon cycles */
    }
    for (int i = 0; i < nvis; ++i)
        hull_kill_face(h, vis[i]);
    for (int i = 0; i < ne; ++i) {
        int id = hull_new_face(h, edges[i].a, edges[i].b, p);
        if (id < 0)
            return MS_ERR_INTERNAL;
        link_pair(h, id, 0, edges[i].g);
        start_at[edges[i].a] = id;
        *last_face = id;
    }
    for (int i = 0; i < ne; ++i) {
        int id = start_at[edges[i].a];
        int nx = start_at[edges[i].b]; /* face (b, c, p): its edge 2 is p -> b */
        h->f[id].nb[1] = nx;
        h->f[nx].nb[2] = id;
    }
    return MS_OK;
}

/* Split face f by point p into (v0, v1, p), (v1, v2, p), (v2, v0, p). */
static int hull_split(hull *h, int f, int p)
{
    hface old = h->f[f];
    hull_kill_face(h, f);
    int id[3];
    for (int k = 0; k < 3; ++k) {
        id[k] = hull_new_face(h, old.v[k], old.v[(k + 1) % 3], p);
        if (id[k] < 0)
            return MS_ERR_INTERNAL;
    }
    for (int k = 0; k < 3; ++k) {
        link_pair(h, id[k], 0, old.nb[k]);
        h->f[id[k]].nb[1] = id[(k + 1) % 3];
        h->f[id[k]].nb[2] = id[(k + 2) % 3];
    }
    return MS_OK;
}

typedef struct sortpt {
    double c[3];
    int i;
} sortpt;

static int cmp_sortpt(const void *pa, const void *pb)
{
    const sortpt *a = pa, *b = pb;
    for (int k = 0; k < 3; ++k) {
        if (a->c[k] < b->c[k])
            return -1;
        if (a->c[k] > b->c[k])
            return 1;
    }
    return (a->i > b->i) - (a->i < b->i);
}

static int check_points(int n, const double *x, ms_err *err)
{
    for (int i = 0; i < 3 * n; ++i)
        if (!isfinite(x[i]))
            return ms_err_set(err, MS_ERR_ARG,
                              "ms_sphere_neighbour_counts: point %d is not finite", i / 3);
    sortpt *s = malloc(sizeof *s * (size_t)n);
    if (!s)
        return ms_err_set(err, MS_ERR_NOMEM, "ms_sphere_neighbour_counts: out of memory");
    for (int i = 0; i < n; ++i) {
        for (int k = 0; k < 3; ++k)
            s[i].c[k] = x[3 * i + k] + 0.0; /* -0 == +0 */
        s[i].i = i;
    }
    qsort(s, (size_t)n, sizeof *s, cmp_sortpt);
    int rc = MS_OK;
    for (int i = 1; i < n; ++i)
        if (s[i].c[0] == s[i - 1].c[0] && s[i].c[1] == s[i - 1].c[1] &&
            s[i].c[2] == s[i - 1].c[2]) {
            rc = ms_err_set(err, MS_ERR_ARG,
                            "ms_sphere_neighbour_counts: points %d and %d coincide",
                            s[i - 1].i, s[i].i);
            break;
        }
    free(s);
    return rc;
}

static double dist2(const double *a, const double *b)
{
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return dx * dx + dy * dy + dz * dz;
}

/* Initial tetrahedron: indices into t[4], with orient(t0,t1,t2,t3) < 0. */
static int initial_tetra(int n, const double *x, int t[4])
{
    int i0 = 0, i1 = -1, i2 = -1, i3 = -1;
    double best = -1.0;
    for (int i = 1; i < n; ++i) {
        double d = dist2(x, x + 3 * i);
        if (d > best) {
            best = d;
            i1 = i;
        }
    }
    best = -1.0;
    const double *a = x + 3 * i0, *b = x + 3 * i1;
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    for (int i = 0; i < n; ++i) {
        if (i == i0 || i == i1)
            continue;
        const double *c = x + 3 * i;
        double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double cx = u[1] * v[2] - u[2] * v[1], cy = u[2] * v[0] - u[0] * v[2],
               cz = u[0] * v[1] - u[1] * v[0];
        double s = cx * cx + cy * cy + cz * cz;
        if (s > best) {
            best = s;
            i2 = i;
        }
    }
    const double *c = x + 3 * i2;
    double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double nrm[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                     u[0] * v[1] - u[1] * v[0]};
    best = -1.0;
    for (int i = 0; i < n; ++i) {
        if (i == i0 || i == i1 || i == i2)
            continue;
        const double *d = x + 3 * i;
        double s = fabs(nrm[0] * (d[0] - a[0]) + nrm[1] * (d[1] - a[1]) + nrm[2] * (d[2] - a[2]));
        if (s > best) {
            best = s;
            i3 = i;
        }
    }
    int o = orient(a, b, c, x + 3 * i3);
    if (o == 0) {
        /* the floating-point choice may be noise: search exactly */
        for (int i = 0; i < n && o == 0; ++i) {
            if (i == i0 || i == i1 || i == i2)
                continue;
            o = orient(a, b, c, x + 3 * i);
            if (o != 0)
                i3 = i;
        }
        if (o == 0)
            return -1;
    }
    t[0] = i0;
    t[3] = i3;
    if (o < 0) {
        t[1] = i1;
        t[2] = i2;
    } else {
        t[1] = i2;
        t[2] = i1;
    }
    return 0;
}

int ms_sphere_neighbour_counts(int n, const double *x, int *out, ms_err *err)
{
    if (n < 2 || n > MS_THOMSON_NMAX)
        return ms_err_set(err, MS_ERR_ARG, "ms_sphere_neighbour_counts: n = %d outside [2, %d]",
                          n, MS_THOMSON_NMAX);
    if (!x || !out)
        return ms_err_set(err, MS_ERR_ARG, "ms_sphere_neighbour_counts: NULL %s",
                          !x ? "x" : "out");
    MS_TRY(check_points(n, x, err));
    if (n <= 3) {
        for (int i = 0; i < n; ++i)
            out[i] = n - 1;
        ms_err_clear(err);
        return MS_OK;
    }
    int t[4];
    if (initial_tetra(n, x, t) != 0)
        return ms_err_set(err, MS_ERR_ARG,
                          "ms_sphere_neighbour_counts: all %d points are coplanar", n);

    hull h;
    memset(&h, 0, sizeof h);
    h.n = n;
    h.x = x;
    h.cap = 2 * n + 8;
    size_t cap = (size_t)h.cap, nn = (size_t)n;
    h.f = malloc(sizeof *h.f * cap);
    h.alive = calloc(cap, 1);
    h.state = calloc(cap, sizeof(int));
    h.freelist = malloc(sizeof(int) * cap);
    int *stack = malloc(sizeof(int) * cap);
    int *vis = malloc(sizeof(int) * cap);
    hedge *edges = malloc(sizeof *edges * (cap + 2));
    int *start_at = malloc(sizeof(int) * nn);
    int *start_stamp = calloc(nn, sizeof(int));
    char *used = calloc(nn, 1);
    int *orphans = malloc(sizeof(int) * nn);
    int rc = MS_OK;
    if (!h.f || !h.alive || !h.state || !h.freelist || !stack || !vis || !edges || !start_at ||
        !start_stamp || !used || !orphans) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "ms_sphere_neighbour_counts: out of memory");
        goto done;
    }

    /* tetrahedron with orient(t0,t1,t2,t3) < 0: faces seen from outside */
    {
        int fv[4][3] = {{t[0], t[1], t[2]}, {t[0], t[3], t[1]}, {t[1], t[3], t[2]},
                        {t[2], t[3], t[0]}};
        for (int k = 0; k < 4; ++k)
            hull_new_face(&h, fv[k][0], fv[k][1], fv[k][2]);
        for (int a = 0; a < 4; ++a)
            for (int ka = 0; ka < 3; ++ka)
                for (int b = 0; b < 4; ++b)
                    if (b != a) {
                        int u = h.f[a].v[ka], v = h.f[a].v[(ka + 1) % 3];
                        for (int kb = 0; kb < 3; ++kb)
                            if (h.f[b].v[kb] == v && h.f[b].v[(kb + 1) % 3] == u)
                                h.f[a].nb[ka] = b;
                    }
    }
    int norph = 0, stamp = 0, last = 0;
    for (int p = 0; p < n; ++p) {
        if (p == t[0] || p == t[1] || p == t[2] || p == t[3])
            continue;
        double score;
        int f0 = hull_walk(&h, last, p, &score);
        if (!face_sees(&h, f0, p)) {
            f0 = -1;
            for (int f = 0; f < h.nf; ++f)
                if (h.alive[f] && face_sees(&h, f, p)) {
                    f0 = f;
                    break;
                }
        }
        if (f0 < 0) {
            orphans[norph++] = p; /* inside the current hull (rounding) */
            continue;
        }
        ++stamp;
        rc = hull_insert(&h, p, f0, stamp, stack, vis, edges, start_at, start_stamp, &last);
        if (rc < 0) {
            rc = ms_err_set(err, rc, "ms_sphere_neighbour_counts: hull update failed at point %d",
                            p);
            goto done;
        }
    }
    /* points that fell inside the hull later */
    for (int f = 0; f < h.nf; ++f)
        if (h.alive[f])
            for (int k = 0; k < 3; ++k)
                used[h.f[f].v[k]] = 1;
    for (int i = 0; i < norph; ++i)
        used[orphans[i]] = 1;
    for (int p = 0; p < n; ++p)
        if (!used[p])
            orphans[norph++] = p;
    /* insert them into the face whose cone contains them */
    for (int i = 0; i < norph; ++i) {
        int p = orphans[i];
        double score;
        int f0 = hull_walk(&h, last, p, &score);
        if (score < 0.0) {
            double bestsc = -INFINITY;
            for (int f = 0; f < h.nf; ++f) {
                if (!h.alive[f])
                    continue;
                const int *v = h.f[f].v;
                double s = INFINITY;
                for (int k = 0; k < 3; ++k) {
                    double c = cone_side(x + 3 * v[k], x + 3 * v[(k + 1) % 3], x + 3 * p);
                    if (c < s)
                        s = c;
                }
                if (s > bestsc) {
                    bestsc = s;
                    f0 = f;
                }
            }
        }
        rc = hull_split(&h, f0, p);
        if (rc < 0) {
            rc = ms_err_set(err, rc, "ms_sphere_neighbour_counts: split failed at point %d", p);
            goto done;
        }
        last = f0; /* hull_split reuses f0's slot for its first new face */
    }
    if (h.nalive != 2 * n - 4) {
        rc = ms_err_set(err, MS_ERR_INTERNAL,
                        "ms_sphere_neighbour_counts: %d faces for %d points (expected %d)",
                        h.nalive, n, 2 * n - 4);
        goto done;
    }
    memset(out, 0, sizeof(int) * nn);
    for (int f = 0; f < h.nf; ++f) {
        if (!h.alive[f])
            continue;
        for (int k = 0; k < 3; ++k)
            if (h.f[f].nb[k] > f || h.f[f].nb[k] < 0) {
                out[h.f[f].v[k]]++;
                out[h.f[f].v[(k + 1) % 3]]++;
            }
    }
    ms_err_clear(err);
done:
    free(h.f);
    free(h.alive);
    free(h.state);
    free(h.freelist);
    free(stack);
    free(vis);
    free(edges);
    free(start_at);
    free(start_stamp);
    free(used);
    free(orphans);
    return rc;
}
