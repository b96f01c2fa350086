/*
 * The common fine mesh of the cell scale: a uniform refinement of the
 * surface (macro) mesh whose vertices are barycentric points of macro
 * triangles, so that it follows the macro mesh when that moves.
 *
 * Every macro triangle is split `levels` times into four (edge midpoints,
 * no projection): the fine mesh has nf_macro * 4^levels triangles lying in
 * the planes of their macro triangles.  Fine vertex v sits at
 *     x_v = sum_k w[3v+k] X_macro[par[3v+k]]
 * with at most three macro parents (those of one macro triangle; a vertex
 * on a macro edge has two nonzero weights, a macro vertex one).  After the
 * macro mesh moved, ms_finemesh_update recomputes all fine positions and
 * the fine geometry.  Mesh size: h_fine = h_macro / 2^levels.
 *
 * The refinement hierarchy is kept for multigrid (multigrid.h): vertex
 * numbers nest, the vertices of level l are 0 .. nv_level[l] - 1 (level 0
 * the macro mesh, level `levels` the fine mesh), and a vertex created at
 * level l is the midpoint of the level-(l-1) edge (edge_par[2v],
 * edge_par[2v+1]); macro vertices have -1 there.
 */
#ifndef MS_FINEMESH_H
#define MS_FINEMESH_H

#include "geometry.h"
#include "mesh.h"

typedef struct ms_finemesh {
    int levels;
    ms_mesh mesh;    /* fine triangles and current positions */
    ms_topo topo;    /* fine topology; topo.adj is the P1 pattern */
    ms_geom geom;    /* fine geometry (areas, cotangents, normals) */
    int *par;        /* [nv][3] macro parent vertices (repeated where weight 0) */
    double *w;       /* [nv][3] barycentric weights, sum 1 */
    double h;        /* mean fine edge length at build time */
    int *edge_par;   /* [nv][2] the coarser-level edge a vertex is the midpoint of, -1 -1 */
    int nv_level[9]; /* vertices of levels 0 .. levels */
} ms_finemesh;

int ms_finemesh_build(ms_finemesh *fm, const ms_mesh *macro, int levels, ms_err *err);
/* Recompute positions (and geometry) from the moved macro mesh. */
int ms_finemesh_update(ms_finemesh *fm, const ms_mesh *macro, ms_err *err);
void ms_finemesh_free(ms_finemesh *fm);

/* Mean edge length of a mesh. */
double ms_mesh_mean_edge(const ms_mesh *m, const ms_topo *t);

#endif
