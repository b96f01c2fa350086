/*
 * Triangle meshes: construction, topology and validation (internal API).
 *
 * The mesh itself is the public ms_mesh (plain V/F arrays, morphosurf.h).
 * Connectivity that several modules need is derived once per connectivity
 * into an ms_topo:
 *   - the unique undirected edges, sorted by (a, b) with a < b;
 *   - for each face the edge of each of its sides: face_edge[3f + k] is the
 *     edge from f[k] to f[(k+1)%3];
 *   - for each edge its two faces (closed meshes), edge_face[2e + s];
 *   - the vertex adjacency in CSR form including the vertex itself, sorted:
 *     the sparsity pattern of every P1 operator on the mesh.
 * A topology is valid for as long as the faces do not change; moving
 * vertices does not invalidate it.
 */
#ifndef MS_MESH_H
#define MS_MESH_H

#include "morphosurf.h"

typedef struct ms_topo {
    int nv, nf, ne;
    int *edge;      /* [ne][2] vertex pairs, edge[2e] < edge[2e+1] */
    int *face_edge; /* [nf][3] edge index of side (f[k], f[k+1]) */
    int *edge_face; /* [ne][2] adjacent faces; -1 where missing (open mesh) */
    int *adj_ptr;   /* [nv+1] CSR row pointers of vertex adjacency */
    int *adj;       /* [adj_ptr[nv]] sorted neighbour lists incl. the vertex */
} ms_topo;

/* Build the topology of m.  Edges shared by more than two faces make it fail
 * with MS_ERR_MESH (non-manifold).  On failure *t is left empty. */
int ms_topo_build(ms_topo *t, const ms_mesh *m, ms_err *err);
void ms_topo_free(ms_topo *t);

/* Loop subdivision without smoothing: every triangle into four through its
 * edge midpoints.  New vertices are numbered nv + edge index.  If radius > 0
 * every vertex is projected to the sphere |x| = radius afterwards. */
int ms_mesh_subdivide(ms_mesh *out, const ms_mesh *in, double radius, ms_err *err);

/* Enclosed volume (1/6) sum x0 . (x1 x x2) and total area; cheap helpers
 * used by validation and tests (the FEM geometry cache has the full set). */
double ms_mesh_volume(const ms_mesh *m);
double ms_mesh_area(const ms_mesh *m);

/* The faces at each vertex, ascending: faces f[3 t .. 3 t + 2] (t < nf,
 * corners < nv); ptr [nv + 1] (zeroed by the caller), at [3 nf].  A
 * counting sort, O(nv + nf). */
void ms_vertex_faces(int nv, const int *f, int nf, int *ptr, int *at);

#endif
