/*
 * Statistics of a run on in-memory data (the paper's analysis, MODEL.md
 * section 7, docs/analysis.md): surface averages of the mean curvature and
 * its gradient, neighbour-count statistics, <H> per neighbour class, the
 * six axes of a 32-cell configuration, a global velocity field from cell
 * displacements, and the per-time shape-change terms.  No file I/O here
 * (app/cmd_analyze.c reads the run directory); all functions are reentrant.
 * See analysis.c for the formulas.
 *
 * Arrays follow the mesh conventions of morphosurf.h: x[3 i + k], f[3 t + k],
 * per-vertex fields [nv], vectors [nv][3].  Functions validate their
 * arguments (MS_ERR_ARG with a message) and never abort.
 */
#ifndef MS_ANALYSIS_H
#define MS_ANALYSIS_H

#include "morphosurf.h"

#define MS_ANL_NEIGH_MAX 31 /* largest neighbour count in a histogram */
#define MS_ANL_NAXES 6      /* axes joining the 12 five-neighbour cells */
#define MS_ANL_LAG_DEFAULT 5.0 /* the paper's lag of the velocity field */

/* Lumped vertex areas M_ii = sum_{T ni i} |T| / 3 into mass[nv].
 * MS_ERR_ARG for NULL/empty meshes or out-of-range indices. */
int ms_anl_vertex_areas(const ms_mesh *m, double *mass, ms_err *err);

/* Surface averages of a P1 field H (the mean curvature):
 *   mean_H          = sum_i M_ii H_i / sum_i M_ii,
 *   mean_abs_grad_H = sum_T |T| |grad_Gamma H|_T / sum_T |T|,
 * grad_Gamma H on T the gradient of the linear interpolant (constant per
 * triangle).  Either output may be NULL; area (may be NULL) gets sum |T|.
 * MS_ERR_NUMERIC for a degenerate triangle or a non-finite H. */
int ms_anl_surface_curvature(const ms_mesh *m, const double *H, double *mean_H,
                             double *mean_abs_grad_H, double *area, ms_err *err);

/* Area-weighted mean of val over the vertices with cls[i] == k:
 * sum_{cls_i = k} M_ii val_i / sum_{cls_i = k} M_ii; NaN (and area 0) if no
 * vertex has class k.  area may be NULL. */
int ms_anl_class_mean(const ms_mesh *m, const double *val, const int *cls, int k, double *mean,
                      double *area, ms_err *err);

/* nearest[i] = the cell whose centre (centre[ncell][3]) is nearest to
 * vertex i (Euclidean; the lower index on a tie). */
int ms_anl_nearest_cell(const ms_mesh *m, int ncell, const double *centre, int *nearest,
                        ms_err *err);

/* Neighbour statistics of n cells with counts[n] in [0, MS_ANL_NEIGH_MAX]:
 * hist[0..MS_ANL_NEIGH_MAX] (may be NULL), mean and the population standard
 * deviation sqrt(mean (k - mean)^2) (either may be NULL).  n >= 1. */
int ms_anl_neighbour_stats(int n, const int *counts, int *hist, double *mean, double *std,
                           ms_err *err);

/* The six axes of 12 points (the five-neighbour cells of N = 32): about the
 * centroid of the points, every point is paired with the most antipodal
 * one (greedy matching by ascending cosine of the angle between the
 * directions, i.e. the most antipodal pair first), an axis is the segment
 * between a pair.  length[k] = |p_a - p_b|; mean_angle_deg[k] the mean over
 * the other five axes of the angle between the two lines (0..90 degrees);
 * mean_angle_all the mean over the six.  Regular icosahedron: all angles
 * arccos(1/sqrt 5) = 63.4349 degrees.  a[k], b[k] are indices into pos. */
typedef struct ms_anl_axes {
    int a[MS_ANL_NAXES], b[MS_ANL_NAXES];
    double length[MS_ANL_NAXES];
    double mean_angle_deg[MS_ANL_NAXES];
    double mean_angle_all;
} ms_anl_axes;

int ms_anl_axes12(const double *pos /* [12][3] */, ms_anl_axes *out, ms_err *err);

/* Index k of the sample paired with sample n at lag: the time closest to
 * times[n] + lag (the earlier on a tie), accepted if k != n and
 * |times[k] - times[n] - lag| <= dt/2 (1 + 1e-9), dt the mean sampling
 * interval (the rule of ms_sh_shape_change); -1 otherwise.  times strictly
 * increasing, nt >= 2, lag > 0. */
int ms_anl_lag_partner(int nt, const double *times, int n, double lag);

/* Per-time terms of the paper's shape-change measures (their means are
 * ms_sh_shape_change): rel[n] = |qtilde(t_k) - qtilde(t_n)|_2 with k the
 * partner of n at lag (NaN without partner), abs_[n] = |qtilde(t_n) -
 * qtilde(t_0)|_2.  qtilde[n * (lmax + 1) + l]. */
int ms_anl_shape_change_terms(int nt, const double *times, const double *qtilde, int lmax,
                              double lag, double *rel, double *abs_, ms_err *err);

/* ---- global velocity field --------------------------------------------
 * Cell velocities v_i = (c_i(t + lag) - c_i(t)) / lag, spread onto the
 * target surface and split there into normal and tangential parts:
 *   vel[i][3], vn[i] = vel . n_i, vt[i] = |vel - vn n_i|
 * (normal[nv][3] unit vertex normals of the target; NULL: computed from the
 * target mesh).  Two ways to weight the cells (analysis.c, docs/analysis.md):
 *
 * ms_anl_velocity_phase: the paper's.  On a sample mesh (the fine mesh of
 * the cell frames) every point y carries up to two cells with indicators
 * chi = (phi + 1)/2 in [0, 1] (cell1/phi1, cell2/phi2 as written in the cell
 * frames as cell_max/phi_max, cell_second/phi_second; cell < 0: none).
 * With the linear kernel K(d) = max(0, 1 - d / R) of the cell radius R and
 * lumped sample areas a_y,
 *   vel(x) = sum_y K(|x - y|) a_y sum_i chi_i(y) v_i
 *            / sum_y K(|x - y|) a_y sum_i chi_i(y)
 * (0 where no cell is within R).
 *
 * ms_anl_velocity_gauss: without cell frames, chi_i is replaced by a
 * Gaussian of the cell radius about the centre:
 *   vel(x) = sum_i g_i(x) v_i / sum_i g_i(x),  g_i = exp(-|x - c_i|^2 / (2 R^2)).
 */
void ms_anl_cell_velocities(int ncell, const double *c0, const double *c1, double lag,
                            double *v /* [ncell][3] */);

/* Collective rotation of the cell centres c_i with velocities v_i about
 * the origin:
 *   angular momentum  L = |sum_i c_i x v_i| / sum_i |c_i| |v_i|
 *   rigid fit         omega = argmin sum_i |v_i - omega x c_i|^2, i.e.
 *                     [sum_i (|c_i|^2 I - c_i c_i^T)] omega = sum_i c_i x v_i
 *   rigid fraction    R2 = 1 - sum_i |v_i - omega x c_i|^2 / sum_i |v_i|^2
 * L is 1 only for velocities all perpendicular to their c_i about one
 * axis; a rigid rotation of 12 icosahedral centres gives 8 / sum_i sin
 * theta_i <= 0.894.  R2 is 1 for any rigid rotation and ~3/N for
 * independent random velocities.  All three are 0 when nothing moves;
 * omega and R2 are 0 when the fit is singular (all centres on one line
 * through the origin). */
void ms_anl_rotation(int ncell, const double *c /* [ncell][3] */, const double *v /* [ncell][3] */,
                     double omega[3], double *L, double *R2);

int ms_anl_velocity_phase(const ms_mesh *target, const double *normal, int ncell,
                          const double *vcell, double R, const ms_mesh *sample,
                          const int *cell1, const double *phi1, const int *cell2,
                          const double *phi2, double *vel, double *vn, double *vt, ms_err *err);

int ms_anl_velocity_gauss(const ms_mesh *target, const double *normal, int ncell,
                          const double *centre, const double *vcell, double R, double *vel,
                          double *vn, double *vt, ms_err *err);

#endif
