/*
 * Initial cell positions from the Thomson problem, a seeded PRNG, and the
 * vertex degrees of the convex hull of points on a sphere.
 *
 *   Thomson problem: N points x_i on the unit sphere minimising the Coulomb
 *   energy E = sum_{i<j} 1 / |x_i - x_j|.  Reference minima: N = 12:
 *   49.165253058, N = 32: 412.261274651, N = 92: 3745.291636241.
 *
 *   PRNG: xoshiro256** (period 2^256 - 1) seeded through splitmix64 from a
 *   pair (seed, stream); different stream ids give independent streams (one
 *   per cell, per restart, ...).  See thomson.c for the construction.
 *
 * Everything is deterministic: the same arguments give bitwise the same
 * results on the same build.  No global state.
 */
#ifndef MS_THOMSON_H
#define MS_THOMSON_H

#include <stdint.h>

#include "morphosurf.h"

/* ---- random numbers ------------------------------------------------------ */
typedef struct ms_rng {
    uint64_t s[4]; /* xoshiro256** state, never all zero */
} ms_rng;

/* Seed from (seed, stream).  For a fixed seed, distinct stream ids give
 * distinct, statistically independent generators. */
void ms_rng_seed(ms_rng *r, uint64_t seed, uint64_t stream);
/* Next raw 64-bit output. */
uint64_t ms_rng_next(ms_rng *r);
/* Uniform double in [0, 1), a multiple of 2^-53. */
double ms_rng_uniform(ms_rng *r);
/* Standard normal N(0, 1) (Box-Muller, two uniforms per draw, |z| < 8.6). */
double ms_rng_normal(ms_rng *r);

/* Stream ids reserved by this module; ms_points_random(n, seed) uses stream
 * MS_RNG_STREAM_THOMSON, restart r of ms_thomson() uses
 * MS_RNG_STREAM_THOMSON + r (so restart 0 starts from ms_points_random()). */
#define MS_RNG_STREAM_THOMSON UINT64_C(0x54686f6d00000000)

/* ---- points on the sphere ------------------------------------------------ */
/* n points uniform on the unit sphere, x[3*i + k] (z uniform in [-1, 1],
 * azimuth uniform).  2 <= n <= 100000. */
int ms_points_random(int n, uint64_t seed, double *x /* [n][3] */, ms_err *err);

/* Default number of random starts of ms_thomson().  For N = 92 about 27%
 * of random starts end in the global minimum (110 of 400 tried), so 64
 * starts miss it with probability ~1e-9; about 0.4 s for N = 92 on one
 * core.  Larger N has more local minima and needs more starts. */
#define MS_THOMSON_DEFAULT_RESTARTS 64

/* Thomson minimiser: `restarts` random starts, each minimised locally by
 * L-BFGS (see thomson.c), the lowest kept and polished.  The points (on the
 * unit sphere to rounding) go to x[3*i + k], the energy to *energy (may be
 * NULL).  Cost: restarts * (~2.5 n, at least ~40) evaluations of the
 * n(n-1)/2 pair interactions (N = 92: ~6 ms per start on one core).
 * 2 <= n <= 100000, restarts >= 1.  Returns MS_OK, or MS_WARN_NOT_CONVERGED
 * if the best minimum did not reach the gradient tolerance (it is still
 * returned).  The result is bitwise the same on any number of threads and,
 * in a distributed run (par.h; then collective), of ranks, which share the
 * restarts out. */
int ms_thomson(int n, uint64_t seed, int restarts, double *x, double *energy, ms_err *err);

/* E = sum_{i<j} 1/|x_i - x_j| (compensated summation; +inf if two points
 * coincide).  Points are used as given (not normalised). */
double ms_thomson_energy(int n, const double *x);

/* Vertex degrees of the convex hull triangulation of n points on (or near)
 * a sphere about the origin, which is their spherical Delaunay
 * triangulation: out[i] = number of hull edges at point i.  Exact
 * orientation predicates; cocircular (coplanar) subsets are triangulated
 * in some valid way, and a point that rounding puts just inside the hull
 * is joined to the hull face it lies under (degree 3).  The degrees always
 * sum to 6n - 12.  n = 2, 3 give 1 and 2.  Errors: MS_ERR_ARG for bad
 * arguments, non-finite or duplicate points, or all points coplanar
 * (n >= 4).  O(n^1.5) expected for points in random order. */
int ms_sphere_neighbour_counts(int n, const double *x, int *out, ms_err *err);

#endif
