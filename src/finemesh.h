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
 * the fine geometry (or ms_finemesh_move marks them stale and
 * ms_finemesh_ensure recomputes them vertex by vertex, for a rank that
 * reads only part of the mesh).  Mesh size: h_fine = h_macro / 2^levels.
 *
 * Fine geometry from the macro triangles (ms_finemesh_geometry): the 4^L
 * fine triangles of macro triangle T (L = levels) are congruent copies of
 * T scaled by 2^-L, each translated, and the middle one of every split also
 * turned by 180 degrees in the plane of T.  So every one of them has
 *     area |T| 4^-L,   unit normal n_T,   cot at corner k = cot_T(k + s),
 * with s in {0, 1, 2} the rotation of its corners against T's: children
 * 0..3 of a split (faces 4f .. 4f + 3, mesh.h) have s = 0, 1, 2, 2, and s
 * adds up mod 3 over the levels.  A fine vertex's lumped mass and normal
 * are sums over its incident fine triangles, grouped by macro triangle:
 *     m_v = sum_T c_vT |T| 4^-L / 3,   omega_v = sum_T c_vT |T| 4^-L n_T,
 * with c_vT the number of fine triangles of T at v (6 inside T).  This is
 * exactly the geometry of the fine positions (up to rounding), computed in
 * O(macro) plus one pass over the fine vertices instead of cross products
 * of short, cancelling fine edges.  The face quantities are not copied to
 * the fine faces: ms_fine_face_area, ms_fine_face_normal and ms_fine_cot
 * read them from T's (at N = 92 and the paper's resolution, 1.3 M faces,
 * the copy was half the cost of following a moving surface).  The same holds for the hat
 * function gradients, 2|t| grad psi_a = n x (x_{a+2} - x_{a+1}): on fine
 * face t they are sigma 2^-L times T's at corner a + s, with sigma = -1
 * where the fine face is turned (an odd number of middle children), and a
 * field that is linear on T (the mesh velocity) has at t's centroid the
 * macro corner values weighted by that centroid's barycentric coordinates
 * in T.  ms_fine_face_of / ms_fine_sub give T and the position within T;
 * the tables below give s, sigma 2^-L and the centroid.
 *
 * Memory: the structure (faces, adjacency, parents and weights, the
 * incidence tables) never changes after the build; the per-vertex state
 * (positions, masses, normals, stamps) follows the surface.  The ranks of
 * one node of a distributed run share one copy of the structure
 * (ms_finemesh_build_shared: node rank 0 builds it into shared memory, the
 * others map it read-only and compute their own state from it, bitwise
 * the same, only where they read it: lazily from the start); the edge list
 * of the fine topology is dropped after the build.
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
    ms_topo topo;    /* fine topology: only topo.adj_ptr / topo.adj (the P1 pattern);
                        the edge arrays are freed after the build (topo.ne = 0) */
    ms_geom geom;    /* fine geometry: only mass, normal, area, volume, min_face_area and
                        max_aspect (the face arrays are NULL: ms_fine_face_area etc.) */
    int *par;        /* [nv][3] macro parent vertices (repeated where weight 0) */
    double *w;       /* [nv][3] barycentric weights, sum 1 */
    double h;        /* mean fine edge length at build time */
    int *edge_par;   /* [nv][2] the coarser-level edge a vertex is the midpoint of, -1 -1 */
    int nv_level[9]; /* vertices of levels 0 .. levels */
    /* the macro triangles and what the fine geometry is made of */
    int nf_macro;
    int *macro_f;              /* [nf_macro][3] macro triangles (fine vertex ids = macro ids) */
    unsigned char *sub_shift;  /* [4^levels] corner rotation s of a fine face within T */
    int *vf_ptr;               /* [nv + 1] incident macro triangles of a fine vertex */
    int *vf_face;              /* [vf_ptr[nv]] ... ascending */
    unsigned char *vf_count;   /* [vf_ptr[nv]] c_vT */
    int *face_ptr;             /* [nv + 1] the fine faces at a fine vertex */
    int *face_at;              /* [3 nf] ... ascending */
    double *sub_scale;         /* [4^levels] sigma 2^-L */
    double *sub_bary;          /* [4^levels][3] centroid in T's barycentric coordinates */
    double *macro_geo;         /* [nf_macro][MS_FINE_GEO], offsets MS_FG_* */
    /* lazy per-vertex data (ms_finemesh_move, ms_finemesh_ensure): the
     * position, mass and normal of vertex v are those of the current macro
     * positions where all_current or stamp[v] == epoch */
    int all_current;
    unsigned epoch;            /* advanced by every ms_finemesh_move */
    unsigned *stamp;           /* [nv] */
    const double *macro_x;     /* [nv_macro][3] the macro positions of this epoch (borrowed) */
    int release_stale;         /* 1: a move hands the memory of stale positions, masses and
                                  normals back to the system (at the first move and every
                                  MS_FINE_RELEASE_EVERY-th), so that a rank that brings only
                                  part of the mesh up to date keeps only that part resident */
    /* where it is not NULL, the structure's arrays (mesh.f, topo.adj_ptr,
     * topo.adj, par, w, edge_par, vf_ptr, vf_face, vf_count, face_ptr,
     * face_at) lie in this block of structure_bytes, not in allocations of
     * their own; structure_shared: it is this rank's read-only mapping of
     * the node's copy (ms_finemesh_build_shared), unmapped by
     * ms_finemesh_free, which otherwise leaves the block to its owner */
    void *structure;
    size_t structure_bytes;
    int structure_shared;
    /* where it is not NULL, the per-vertex state (mesh.x, geom.mass,
     * geom.normal) lies in this block of state_bytes, shared and writable by
     * the ranks of a node, each of which computes the vertices state_from
     * .. state_to - 1 at every update (ms_finemesh_share_state) */
    void *state;
    size_t state_bytes;
    int state_from, state_to;
} ms_finemesh;

/* per macro triangle T (ms_finemesh_geometry): the area of each of its fine
 * faces, the unit normal, the cotangents of T's corners, the aspect of T,
 * and n_T x (X_{c+2} - X_{c+1}) for its corners c (2|T| grad psi_c) */
enum { MS_FG_AREA = 0, MS_FG_NORMAL = 1, MS_FG_COT = 4, MS_FG_ASPECT = 7, MS_FG_GRAD = 8,
       MS_FINE_GEO = 17 };

/* the macro triangle of fine face t, and t's position within it */
static inline int ms_fine_face_of(const ms_finemesh *fm, int t)
{
    return t >> (2 * fm->levels);
}
static inline int ms_fine_sub(const ms_finemesh *fm, int t)
{
    return t & ((1 << (2 * fm->levels)) - 1);
}

/* the geometry of fine face t, that of its macro triangle T: the area
 * |T| 4^-L, the unit normal n_T, and the cotangent at t's corner k */
static inline const double *ms_fine_macro_geo(const ms_finemesh *fm, int t)
{
    return fm->macro_geo + (size_t)MS_FINE_GEO * (size_t)ms_fine_face_of(fm, t);
}
static inline double ms_fine_face_area(const ms_finemesh *fm, int t)
{
    return ms_fine_macro_geo(fm, t)[MS_FG_AREA];
}
static inline const double *ms_fine_face_normal(const ms_finemesh *fm, int t)
{
    return ms_fine_macro_geo(fm, t) + MS_FG_NORMAL;
}
static inline double ms_fine_cot(const ms_finemesh *fm, int t, int k)
{
    return ms_fine_macro_geo(fm, t)[MS_FG_COT + (k + fm->sub_shift[ms_fine_sub(fm, t)]) % 3];
}

int ms_finemesh_build(ms_finemesh *fm, const ms_mesh *macro, int levels, ms_err *err);
/* The same, collective over the ranks of a node (par.h): one copy of the
 * structure per node where the node can share memory (ms_par_node_alloc),
 * else ms_finemesh_build on every rank.  The result is that of
 * ms_finemesh_build bitwise; lazy: on the ranks that attach to the node's
 * copy, only as after ms_finemesh_move (below): every vertex but the probes
 * is stale until ms_finemesh_ensure, and takes no memory until then. */
int ms_finemesh_build_shared(ms_finemesh *fm, const ms_mesh *macro, int levels, int lazy,
                             ms_err *err);
/* The two halves of the sharing, usable without ranks: the bytes of the
 * structure of a built fine mesh, its move into `block` (which then holds
 * it; fm's own copies are freed), and the attachment of another fine mesh
 * to such a block, with its own per-vertex state computed for the macro
 * mesh (lazy: as ms_finemesh_move leaves it). */
size_t ms_finemesh_structure_bytes(const ms_finemesh *fm);
void ms_finemesh_structure_move(ms_finemesh *fm, void *block);
int ms_finemesh_structure_attach(ms_finemesh *fm, void *block, const ms_mesh *macro, int lazy,
                                 ms_err *err);
/* Recompute positions (and geometry) from the moved macro mesh. */
int ms_finemesh_update(ms_finemesh *fm, const ms_mesh *macro, ms_err *err);

/*
 * One copy of the per-vertex state for the ranks of a node, computed in
 * shares: collective over the node (par.h).  The positions, masses and
 * normals move into memory that the node's ranks share
 * (ms_par_node_alloc_writable); from then on every update
 * (ms_finemesh_update, ms_finemesh_move, ms_finemesh_geometry) is
 * collective over the node: node rank q computes the vertices of its
 * share, an even split of their numbering, between two barriers of the
 * node (so that no rank writes while another still reads the old state,
 * and none reads before all have written), and every vertex is current
 * afterwards (no lazy vertices, no release_stale).  The values are those
 * of ms_finemesh_update, bitwise.  Where a node's ranks together read
 * most of the mesh (a run on one node) this replaces one update per rank
 * by one per node and one copy per rank by one per node.  Returns 1
 * where the state is shared, 0 where the node cannot share memory (fm
 * unchanged), < 0 on an error of the first update (on every rank).
 */
int ms_finemesh_share_state(ms_finemesh *fm, const ms_mesh *macro, ms_err *err);

/*
 * The same, lazily, for a rank that reads only part of the fine mesh (a
 * distributed run, where it holds some of the cells): ms_finemesh_move
 * updates what is O(macro) (the macro vertices, fm->macro_geo, the totals
 * of fm->geom) and marks every other fine vertex stale; ms_finemesh_ensure
 * brings the listed vertices up to date and ms_finemesh_ensure_all the
 * rest, with the arithmetic of ms_finemesh_update, so the values are the
 * same bitwise.  macro->x must stay unchanged until the next move.  The
 * zero-normal check is made in the move, exactly: a fine vertex's normal is
 * that of its macro vertex, of its macro edge's two triangles (the same for
 * every vertex of the edge; level 1 holds one vertex per macro edge) or of
 * its macro triangle (checked nondegenerate).
 */
int ms_finemesh_move(ms_finemesh *fm, const ms_mesh *macro, ms_err *err);
enum { MS_FINE_RELEASE_EVERY = 64 };
void ms_finemesh_ensure(const ms_finemesh *fm, const int *vid, int n);
void ms_finemesh_ensure_all(ms_finemesh *fm);
/* vertices from .. to - 1 */
void ms_finemesh_ensure_range(const ms_finemesh *fm, int from, int to);
/* The fine positions for macro positions X ([nv_macro][3]) into x
 * ([nv][3]): the ones ms_finemesh_update computes, bitwise. */
void ms_finemesh_interpolate(const ms_finemesh *fm, const double *X, double *x);
/* The position x[0 .. 2] of fine vertex v from the macro positions X: the
 * one formula of every fine position (build, update, move, restart) */
static inline void ms_finemesh_interpolate_one(const ms_finemesh *fm, const double *X, int v,
                                               double *x)
{
    const int *p = fm->par + 3 * v;
    const double *w = fm->w + 3 * v;
    for (int d = 0; d < 3; ++d)
        x[d] = w[0] * X[3 * p[0] + d] + w[1] * X[3 * p[1] + d] + w[2] * X[3 * p[2] + d];
}
/* The current position of fine vertex v, computed where it is stale
 * without bringing it up to date (reads only: nothing becomes resident) */
static inline void ms_finemesh_position(const ms_finemesh *fm, int v, double *x)
{
    if (fm->all_current || fm->stamp[v] == fm->epoch)
        for (int d = 0; d < 3; ++d)
            x[d] = fm->mesh.x[3 * v + d];
    else
        ms_finemesh_interpolate_one(fm, fm->macro_x, v, x);
}
/* The same for the vertices from .. to - 1, into x[3 (v - from) ..] */
void ms_finemesh_interpolate_range(const ms_finemesh *fm, const double *X, int from, int to,
                                   double *x);
/* The fine geometry (fm->macro_geo per macro triangle; fm->geom: lumped
 * masses, vertex normals, total area and volume, smallest face and largest
 * aspect) from the current fine positions of the macro vertices,
 * as described above.  Fails (MS_ERR_NUMERIC) on a degenerate or
 * non-finite macro triangle or a vertex without area or normal. */
int ms_finemesh_geometry(ms_finemesh *fm, ms_err *err);
void ms_finemesh_free(ms_finemesh *fm);

/* Mean edge length of a mesh. */
double ms_mesh_mean_edge(const ms_mesh *m, const ms_topo *t);

#endif
