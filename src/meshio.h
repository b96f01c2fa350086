/*
 * Mesh file I/O: ASCII OFF and PLY meshes, VTK XML PolyData (.vtp) output
 * with point and cell fields, and ParaView .pvd time-series collections.
 *
 * Readers (OFF, PLY) treat their input as hostile: every count is checked
 * against the content and against MS_MESHIO_MAX_COUNT, every token must be
 * a complete number of the expected kind, coordinates must be finite, face
 * indices must lie in [0, nv), and only triangles are accepted.  A failure
 * returns MS_ERR_IO (cannot open/read, message names the path and
 * strerror), MS_ERR_PARSE (malformed content, message "file:line: reason"),
 * MS_ERR_NOMEM or MS_ERR_ARG, and leaves *m empty ({0}); on success *m owns
 * new arrays (any previous content of *m is overwritten, not freed).
 * Readers do not call ms_mesh_validate(): a well-formed file of an open or
 * non-manifold surface reads fine, and the caller decides.
 *
 * Writers write "path.tmp", check every write, fflush and fclose, and then
 * rename() it over path, so path is either the old file or the complete new
 * one (atomic against an interrupted or failing run; no fsync, so not
 * against power loss).  A full disk or an unwritable directory gives
 * MS_ERR_IO naming the path and the system's reason, and removes the
 * temporary file.
 *
 * Text formats use the C library's number formatting; they refuse to run
 * (MS_ERR_ARG) if the LC_NUMERIC locale does not use '.' as the decimal
 * point, instead of writing "1,5" or misreading "1.5".
 */
#ifndef MS_MESHIO_H
#define MS_MESHIO_H

#include "morphosurf.h"

/* Largest vertex or face count (and any PLY element count) a reader
 * accepts; larger declared counts are refused as oversized. */
#define MS_MESHIO_MAX_COUNT 50000000

/* ASCII OFF, triangles only (see meshio.c for the accepted dialect). */
int ms_mesh_read_off(const char *path, ms_mesh *m, ms_err *err);
int ms_mesh_write_off(const char *path, const ms_mesh *m, ms_err *err);

/* ASCII PLY 1.0: element vertex with x y z (other scalar or list
 * properties ignored), element face with a list property vertex_indices
 * (or vertex_index) of exactly 3 entries; other elements are skipped. */
int ms_mesh_read_ply(const char *path, ms_mesh *m, ms_err *err);
int ms_mesh_write_ply(const char *path, const ms_mesh *m, ms_err *err);

/* Dispatch on the extension (.off / .ply, case-insensitive); any other
 * extension gives MS_ERR_ARG. */
int ms_mesh_read(const char *path, ms_mesh *m, ms_err *err);

/* A Float64 field with ncomp components per point or per triangle:
 * data[i*ncomp + c].  Names must be non-empty, unique within the point or
 * the cell fields, and free of control characters. */
typedef struct ms_field {
    const char *name;
    int ncomp;
    const double *data; /* [n][ncomp] */
} ms_field;

/* An Int32 scalar field (ids, counts): data[i]. */
typedef struct ms_ifield {
    const char *name;
    const int *data;
} ms_ifield;

/* VTK XML PolyData, version 1.0, header_type UInt64, byte_order
 * LittleEndian, every DataArray format="binary" (inline base64 of the
 * 8-byte little-endian byte count followed by the little-endian values, as
 * one base64 stream).  Points and fields are Float64, connectivity/offsets
 * and integer fields Int32.  Point fields have m->nv tuples, cell fields
 * m->nf (cell i is triangle i).  Non-finite values are written as they
 * are.  Arrays may be NULL when their count is 0. */
int ms_vtp_write(const char *path, const ms_mesh *m,
                 const ms_field *pf, int npf, const ms_ifield *pif, int npif,
                 const ms_field *cf, int ncf, const ms_ifield *cif, int ncif,
                 ms_err *err);

/*
 * A .vtp written by several writers together (the frames of a distributed
 * run): the bytes ms_vtp_write writes for the whole mesh, split by
 * contiguous ranges of the points, [p0, p1), and of the triangles,
 * [f0, f1): writer 0 from 0, writer w + 1 where writer w ends, the last to
 * nv and nf.  A writer's arrays hold only its own tuples: x [p1 - p0][3],
 * f [f1 - f0][3] (global point numbers), the point fields p1 - p0 tuples,
 * the cell fields f1 - f0.  Every writer passes the same field names and
 * component numbers.
 *
 * Each writer contributes ms_vtp_part_lead_size values (ms_vtp_part_lead:
 * its ranges and the first bytes of each of its arrays); with those of all
 * writers, in writer order, ms_vtp_part_write sends the writer's pieces of
 * the file to sink(ctx, off, buf, n): n bytes at file offset off, disjoint
 * from the other writers' and together the whole file of
 * ms_vtp_part_size bytes (-1: out of memory).  A piece is at most 1 MiB.
 * Writer 0 writes the XML text too.  Ranges that do not tile the mesh are
 * MS_ERR_ARG, a sink that returns nonzero MS_ERR_IO (the sink knows why).
 */
typedef struct ms_vtp_part {
    int nv, nf;         /* the whole mesh's points and triangles */
    int p0, p1, f0, f1; /* this writer's */
    const double *x;
    const int *f;
    const ms_field *pf;
    int npf;
    const ms_ifield *pif;
    int npif;
    const ms_field *cf;
    int ncf;
    const ms_ifield *cif;
    int ncif;
} ms_vtp_part;

typedef int (*ms_vtp_sink)(void *ctx, long long off, const char *buf, size_t n);

int ms_vtp_part_lead_size(const ms_vtp_part *p);
void ms_vtp_part_lead(const ms_vtp_part *p, double *lead);
long long ms_vtp_part_size(const ms_vtp_part *p);
int ms_vtp_part_write(const ms_vtp_part *p, const double *leads, int nw, int me,
                      ms_vtp_sink sink, void *ctx, ms_err *err);

/* ParaView collection (.pvd) for a time series: an in-memory list of
 * (time, file name relative to the .pvd), rewritten completely (path.tmp,
 * then rename) by ms_pvd_init (empty collection) and after each add, so an
 * interrupted run always leaves a valid collection.  Times must be finite;
 * entries are written in the order added. */
typedef struct ms_pvd {
    char *path;
    int n, cap;
    double *time;
    char **file;
} ms_pvd;

/* On failure *p is left empty ({0}). */
int ms_pvd_init(ms_pvd *p, const char *path, ms_err *err);
/* On failure the entry is not added (the list and the file are unchanged,
 * except that a failed rewrite may leave the previous file). */
int ms_pvd_add(ms_pvd *p, double time, const char *relative_file, ms_err *err);
/* Free the list and reset *p to {0}; accepts NULL and an empty *p.  The
 * file stays on disk. */
void ms_pvd_free(ms_pvd *p);

/* ---- readers of our own .vtp / .pvd (see meshio.c for the dialect) ---- */

/* A point or cell field read from a .vtp: Float32/Float64 arrays come as
 * double (data), Int32/Int64 arrays as int (idata); the other pointer is
 * NULL.  data/idata[i * ncomp + c]. */
typedef struct ms_vtp_field {
    char *name;
    int ncomp;
    int is_int;
    double *data;
    int *idata;
} ms_vtp_field;

/* A .vtp surface: the triangle mesh and its named fields (point fields
 * have mesh.nv tuples, cell fields mesh.nf), in file order.  path is a copy
 * of the file name, used in messages. */
typedef struct ms_vtp {
    char *path;
    ms_mesh mesh;
    int npf, ncf;
    ms_vtp_field *pf, *cf;
} ms_vtp;

/* Read a VTK XML PolyData file as ms_vtp_write writes it (inline base64
 * "binary" DataArrays, UInt64 or UInt32 headers, little endian; Float32/64
 * and Int32/64 arrays; Polys triangles only; one Piece; no Verts, Lines or
 * Strips).  Hostile input: every size is checked against the declared
 * counts and MS_MESHIO_MAX_COUNT, base64 must be well formed, indices in
 * range, coordinates finite.  Field values are returned as stored (NaN
 * included).  Errors: MS_ERR_IO (cannot open/read), MS_ERR_PARSE ("file:line:
 * reason", one line), MS_ERR_NOMEM, MS_ERR_ARG; *out is then empty ({0}).
 * Success: *out owns everything; free with ms_vtp_free().  The mesh is not
 * validated (ms_mesh_validate is the caller's choice). */
int ms_vtp_read(const char *path, ms_vtp *out, ms_err *err);
/* Free and reset to {0}; accepts NULL and an empty *v. */
void ms_vtp_free(ms_vtp *v);
/* The point (cell = 0) or cell (cell = 1) field of that name, or NULL. */
const ms_vtp_field *ms_vtp_find(const ms_vtp *v, int cell, const char *name);
/* The same, but a missing field or one of another kind (integer or float)
 * or component count is an MS_ERR_PARSE naming the file and the field. */
int ms_vtp_require(const ms_vtp *v, int cell, const char *name, int is_int, int ncomp,
                   const ms_vtp_field **out, ms_err *err);

/* Read a .pvd collection into *p (path, n, time[], file[] in file order;
 * file names as written, relative to the .pvd's directory).  Every
 * <DataSet> needs a finite timestep and a non-empty file; other attributes
 * are ignored.  Same error conventions as ms_vtp_read; free with
 * ms_pvd_free().  (ms_pvd_add on a read collection rewrites the file.) */
int ms_pvd_read(const char *path, ms_pvd *p, ms_err *err);

#endif
