/*
 * Derived geometry of a triangle mesh: a cache with an explicit refresh.
 *
 * After vertices move, call ms_geom_refresh(); every field below is then
 * consistent with the positions.  Quantities (P1, piecewise-linear surface):
 *   face_area[t]   |T|
 *   face_normal[t] unit normal nu_T = (x1-x0)x(x2-x0)/|..| (outward)
 *   cot[3t+k]      cotangent of the interior angle at corner k of face t
 *   mass[i]        lumped (barycentric) mass  M_ii = sum_{T ni i} |T|/3
 *   omega[i]       the weighted vertex normal of Barrett-Garcke-Nurnberg,
 *                  omega_i = sum_T |T| nu_T / sum_T |T|  (NOT unit length);
 *                  M_ii omega_i = dV/dx_i exactly, so a normal displacement
 *                  v tau omega changes the volume by tau (v, 1)_h + O(tau^2)
 *   normal[i]      omega_i / |omega_i| (unit vertex normal)
 *   K[i]           Gaussian curvature from the angle defect,
 *                  K_i = (2 pi - sum of angles at i) / M_ii;
 *                  sum_i M_ii K_i = 2 pi chi exactly (Gauss-Bonnet)
 *   curv[i]        mean-curvature vector (Delta_Gamma X)_i = -(A X)_i / M_ii
 *                  with A the cotangent stiffness matrix
 *   H[i]           scalar mean curvature curv_i . normal_i (unit sphere: -2)
 *   area, volume   total area and enclosed volume (1/6) sum x0.(x1 x x2)
 * Energies use F = 1/2 sum_i M_ii kappa_i H_i^2 (sphere: 8 pi).
 */
#ifndef MS_GEOMETRY_H
#define MS_GEOMETRY_H

#include "morphosurf.h"

typedef struct ms_geom {
    int nv, nf;
    double *face_area;   /* [nf] */
    double *face_normal; /* [nf][3] */
    double *cot;         /* [nf][3] */
    double *mass;        /* [nv] */
    double *omega;       /* [nv][3] */
    double *normal;      /* [nv][3] */
    double *K;           /* [nv] */
    double *curv;        /* [nv][3] */
    double *H;           /* [nv] */
    double area, volume;
    double min_face_area; /* smallest |T| (mesh-quality watchdog) */
    double max_aspect;    /* largest longest-edge^2 / (2 |T|) over faces */
    double *scratch;      /* [nf][4] corner angles and face volumes (ms_geom_refresh) */
    int *vstatus;         /* [nv] per-vertex check of ms_geom_refresh */
    int lite;             /* 1: K, curv and H are not computed (NULL) */
} ms_geom;

/* Allocate for m's sizes and compute everything.  On failure *g is empty. */
int ms_geom_init(ms_geom *g, const ms_mesh *m, ms_err *err);
/* The same without the curvatures (K, curv, H stay NULL): what the cells'
 * flat geometry needs (areas, normals, lumped masses, cotangents), without the
 * corner angles' atan2 and the curvature sums. */
int ms_geom_init_lite(ms_geom *g, const ms_mesh *m, ms_err *err);
/* Recompute all fields after the vertices of m moved (same connectivity).
 * Returns MS_ERR_NUMERIC if a face is degenerate or a value is not finite.
 * The per-face and per-vertex work runs in OpenMP threads on large meshes;
 * the sums over faces stay serial in face order, so the result does not
 * depend on the number of threads (bitwise). */
int ms_geom_refresh(ms_geom *g, const ms_mesh *m, ms_err *err);
void ms_geom_free(ms_geom *g);

/* F = 1/2 sum M_ii kappa_i H_i^2; kappa may be NULL (kappa = 1). */
double ms_geom_bending_energy(const ms_geom *g, const double *kappa);
/* Gyration tensor of the surface, G = (1/A) sum_i M_ii (x_i - c)(x_i - c)^T
 * with c the area-weighted centre: eigenvalues ascending in eval[3], unit
 * eigenvectors as columns of evec[3][3] (evec[3*r + k] = component r of
 * vector k).  Two equal small eigenvalues mean a prolate, two equal large
 * ones an oblate axisymmetric shape. */
void ms_geom_gyration(const ms_geom *g, const ms_mesh *m, double centre[3], double eval[3],
                      double evec[9]);
/* Symmetric 3x3 eigen-decomposition by cyclic Jacobi rotations (a is
 * row-major and is destroyed); eigenvalues ascending. */
void ms_sym3_eigen(double a[9], double eval[3], double evec[9]);

/* out[i] = the index of the point p[j] (np points, [np][3]) nearest to query
 * point q[i] ([nq][3]): the first of the smallest (q - p).(q - p), as a scan
 * of all points gives it, bit for bit (points with a non-finite coordinate
 * are never nearest; 0 where no point is finite).  A uniform grid makes it
 * O(nq + np) for points spread over a surface instead of O(nq np). */
void ms_nearest_points(int nq, const double *q, int np, const double *p, int *out);

/* V_r = 6 sqrt(pi) V / A^{3/2} */
double ms_reduced_volume(double area, double volume);

#endif
