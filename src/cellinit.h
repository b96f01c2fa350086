/*
 * Initial cells: geodesic Voronoi regions of seed points on the fine mesh,
 * each shrunk to the cell area with a tanh profile.
 *
 * Distances are graph distances along fine-mesh edges (multi-source
 * Dijkstra), an upper bound of the geodesic distance within a few percent
 * on these meshes.  For cell i with region R_i, the signed distance s_i to
 * the boundary of R_i (positive inside) is computed by Dijkstra from the
 * region's boundary edges, inside R_i and in a band of `band` outside it;
 * the field is phi_i = tanh((s_i - s0_i) / (sqrt(2) eps)), with s0_i >= 0
 * found by bisection so that int (phi_i + 1)/2 = area (lumped).  A region
 * smaller than the requested area is an error ("cells cannot fit").
 *
 * Cost: O(nv log nv) for the regions plus O(region + band) per cell; the
 * seeds are snapped through a uniform grid (ms_nearest_vertices), and each
 * cell's support is built from the vertices its distance field touched, so
 * no step scans the whole mesh once per cell.  The per-cell scratch is in
 * local numbering (a hash of the touched vertices), so apart from the
 * regions (two ints per fine vertex) nothing is an array over the fine
 * mesh.  In a distributed run node rank 0 finds the regions and every
 * cell's placeholder into memory the node's ranks share (par.h); the
 * other ranks only build their own cells and halo, reading the fine
 * positions and masses there alone (the fine mesh follows the surface
 * lazily on them from the start: finemesh.h).
 */
#ifndef MS_CELLINIT_H
#define MS_CELLINIT_H

#include "cells.h"

/* out[i] = the vertex of m nearest to q[3i..3i+2] (Euclidean; ties to the
 * lowest index), for i < nq: a uniform grid of about nv cubes, O(nv + nq)
 * for queries near the mesh.  Any query point is allowed. */
int ms_nearest_vertices(const ms_mesh *m, const double *q, int nq, int *out, ms_err *err);

/* Seed one cell per point (pts[3*i+k], need not lie on the surface: each
 * is snapped to the nearest fine vertex) with the given area each.  In a
 * distributed run (collective) each rank builds only its own cells and
 * their halo, the others stay placeholders with the owners' values
 * (cells.h, ms_cells_distribute_loading); the cells are those of the
 * serial run, bitwise. */
int ms_cells_seed_voronoi(ms_cells *c, const double *pts, int n, double area, ms_err *err);

#endif
