/*
 * Mesh file I/O (see meshio.h for the API and the error conventions).
 *
 * Formats
 * -------
 * OFF (Geomview "Object File Format", ASCII only), line oriented:
 *     OFF                      optional header keyword (may also carry the
 *     nv nf ne                 counts on the same line: "OFF nv nf ne")
 *     x y z                    nv vertex lines, exactly 3 finite numbers
 *     3 i j k [colour]         nf face lines, 0-based indices in [0, nv)
 *   '#' starts a comment that runs to the end of the line, anywhere; blank
 *   and comment-only lines are skipped.  ne is read (non-negative integer)
 *   and ignored.  A face line may carry up to 4 trailing numbers (a face
 *   colour, as Geomview allows); they are ignored.
 *   Rejected, with MS_ERR_PARSE "file:line: reason": the variants COFF,
 *   NOFF, CNOFF, STOFF, 4OFF, nOFF, ... (anything else ending in "OFF": we
 *   do not guess the per-vertex layout), "OFF BINARY", any other first
 *   keyword; counts that are missing, not integers, negative, zero (nv = 0
 *   or nf = 0: not a surface) or above MS_MESHIO_MAX_COUNT (oversized);
 *   vertex lines with other than 3 values, non-numeric tokens, NaN/Inf or
 *   overflowing coordinates; faces with other than 3 vertices ("only
 *   triangles are supported"), missing indices, indices out of range; a
 *   file that ends before the declared counts (truncated); and any
 *   non-comment data after the last face (counts smaller than the content
 *   are an error, not a warning).  Vertex and face numbers in messages are
 *   0-based.
 *
 * PLY (Turk/Stanford), ASCII only:
 *   first line "ply", then "format ascii 1.0" (binary_little_endian and
 *   binary_big_endian are refused with a clear message, other versions
 *   too), "comment"/"obj_info" lines, "element <name> <count>", "property
 *   <type> <name>" and "property list <count type> <item type> <name>"
 *   with the types char uchar short ushort int uint float double and their
 *   int8 ... float64 aliases, then "end_header".  Elements are read in
 *   header order, one instance per line (whitespace-only lines skipped).
 *   Required: element vertex with scalar properties x, y, z (any numeric
 *   type; other properties, scalar or list, are parsed and ignored) and
 *   element face with an integer list property vertex_indices or
 *   vertex_index, of length exactly 3 on every face (other face properties
 *   ignored).  Every other element is parsed against its declared
 *   properties and skipped.  Each value must fit its declared type
 *   (e.g. a uchar count of 300 is refused); coordinates must be finite.
 *   Counts follow the OFF rules (limits, zero, truncation); too few or too
 *   many values on a line and data after the last element are errors.
 *
 * Every reader line is at most 1 MiB; a NUL byte is refused as binary
 * data.  '\r' counts as whitespace, so CRLF files read fine.
 *
 * Writers
 * -------
 * OFF and PLY are written with "%.17g", which round-trips every double
 * exactly through strtod.  The writers refuse (MS_ERR_ARG / MS_ERR_NUMERIC)
 * what their reader would refuse: empty meshes, out-of-range indices and
 * non-finite coordinates.  The OFF edge count is written as 0 (it is
 * informational; Geomview ignores it).
 *
 * VTP: VTK XML PolyData, version="1.0" header_type="UInt64"
 * byte_order="LittleEndian".  Encoding: every DataArray is format="binary",
 * i.e. inline base64.  The bytes encoded are an 8-byte little-endian
 * UInt64 holding the number of data bytes, immediately followed by the data
 * (little endian), both in ONE base64 stream (as vtkXMLWriter writes
 * uncompressed data; no line breaks).  This keeps the file valid XML text
 * and needs no offset bookkeeping; the cost is 4/3 of raw size.  Doubles
 * are serialised through their IEEE-754 bit pattern, so values (NaN
 * included) are reproduced exactly.  Points: Float64 x3; Polys:
 * connectivity and offsets Int32 (3 nf must fit in Int32); fields Float64
 * with NumberOfComponents = ncomp, integer fields Int32.
 *
 * PVD: <VTKFile type="Collection" version="0.1"> with one
 *   <DataSet timestep="t" group="" part="0" file="name"/>
 * per entry, timestep in the shortest "%.{15,16,17}g" form that reads back
 * to the same double.  Names and file names are XML-escaped (& < > " ');
 * control characters are refused.
 *
 * VTP and PVD readers (ms_vtp_read, ms_pvd_read): see the block before
 * them at the end of this file.
 */
#include "meshio.h"

#include <errno.h>
#include <limits.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "status.h"

_Static_assert(sizeof(double) == 8, "Float64 output needs 8-byte doubles");
_Static_assert(INT_MAX == INT32_MAX, "Int32 output needs 32-bit int");

/* ======================================================================== */
/* small helpers                                                            */
/* ======================================================================== */

#define QBUF 48

/* A printable, bounded copy of a (hostile) token for messages. */
static const char *quote_tok(const char *s, char buf[QBUF])
{
    size_t i = 0;
    for (; s[i] && i < QBUF - 4; ++i) {
        unsigned char c = (unsigned char)s[i];
        buf[i] = (c >= 0x20 && c < 0x7f) ? (char)c : '?';
    }
    if (s[i]) {
        buf[i++] = '.';
        buf[i++] = '.';
        buf[i++] = '.';
    }
    buf[i] = '\0';
    return buf;
}

static const char *errstr(int e) { return e ? strerror(e) : "unknown error"; }

/* The text formats rely on '.' as the decimal point of printf/strtod. */
static int check_locale(ms_err *err, const char *what)
{
    const struct lconv *lc = localeconv();
    if (lc && lc->decimal_point && strcmp(lc->decimal_point, ".") != 0) {
        char qb[QBUF];
        return ms_err_set(err, MS_ERR_ARG,
                          "%s: the LC_NUMERIC locale uses '%s' as decimal point; "
                          "mesh text I/O needs '.' (setlocale(LC_NUMERIC, \"C\"))",
                          what, quote_tok(lc->decimal_point, qb));
    }
    return MS_OK;
}

static char *dup_str(const char *s)
{
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d)
        memcpy(d, s, n);
    return d;
}

static int is_ws(char c)
{
    return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

enum { NUM_OK = 0, NUM_BAD = 1, NUM_RANGE = 2 };

/* A complete decimal (or C hex-float) number; NUM_RANGE for NaN, Inf and
 * overflow.  Underflow to a denormal or zero is accepted. */
static int parse_real(const char *s, double *v)
{
    char *end;
    errno = 0;
    double d = strtod(s, &end);
    if (end == s || *end != '\0')
        return NUM_BAD;
    if (!isfinite(d))
        return NUM_RANGE;
    *v = d;
    return NUM_OK;
}

/* A complete base-10 integer; NUM_RANGE if it does not fit long long. */
static int parse_integer(const char *s, long long *v)
{
    char *end;
    errno = 0;
    long long x = strtoll(s, &end, 10);
    if (end == s || *end != '\0')
        return NUM_BAD;
    if (errno == ERANGE)
        return NUM_RANGE;
    *v = x;
    return NUM_OK;
}

/* Grow an array to hold at least `need` elements (never above `limit`,
 * which is >= need); returns the new pointer or NULL (p left intact). */
static void *grow_to(void *p, size_t *cap, size_t need, size_t limit, size_t elsz)
{
    if (need <= *cap)
        return p;
    size_t nc = *cap ? *cap : 3072;
    while (nc < need)
        nc *= 2;
    if (nc > limit)
        nc = limit;
    void *q = realloc(p, nc * elsz);
    if (!q)
        return NULL;
    *cap = nc;
    return q;
}

/* ======================================================================== */
/* line reader and tokenizer                                                */
/* ======================================================================== */

#define LR_CHUNK 65536
#define LR_MAX_LINE ((size_t)1 << 20)

typedef struct lreader {
    FILE *fp;
    const char *path;
    ms_err *err;
    char *chunk;
    size_t pos, len;
    int eof;
    char *line;
    size_t llen, lcap;
    long lineno;
    char **tok;
    size_t ntok, tokcap;
} lreader;

/* "path:line: reason" as MS_ERR_PARSE. */
static int perr(const lreader *r, const char *fmt, ...) MS_PRINTF(2, 3);
static int perr(const lreader *r, const char *fmt, ...)
{
    char reason[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(reason, sizeof reason, fmt, ap);
    va_end(ap);
    return ms_err_set(r->err, MS_ERR_PARSE, "%s:%ld: %s", r->path,
                      r->lineno > 0 ? r->lineno : 1L, reason);
}

static int lr_nomem(const lreader *r)
{
    return ms_err_set(r->err, MS_ERR_NOMEM, "%s:%ld: out of memory", r->path,
                      r->lineno > 0 ? r->lineno : 1L);
}

static void lr_close(lreader *r)
{
    if (r->fp)
        fclose(r->fp);
    free(r->chunk);
    free(r->line);
    free(r->tok);
    memset(r, 0, sizeof *r);
}

static int lr_open(lreader *r, const char *path, ms_err *err)
{
    memset(r, 0, sizeof *r);
    r->path = path;
    r->err = err;
    errno = 0;
    r->fp = fopen(path, "rb");
    if (!r->fp) {
        int e = errno;
        return ms_err_set(err, MS_ERR_IO, "%s: cannot open for reading: %s", path,
                          errstr(e));
    }
    r->chunk = malloc(LR_CHUNK);
    r->lcap = 256;
    r->line = malloc(r->lcap);
    r->tokcap = 16;
    r->tok = malloc(r->tokcap * sizeof *r->tok);
    if (!r->chunk || !r->line || !r->tok) {
        lr_close(r);
        return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
    }
    return MS_OK;
}

/* Next raw line (without '\n') into r->line: 1 = line, 0 = end of file,
 * negative = error (err filled). */
static int lr_next(lreader *r)
{
    r->llen = 0;
    for (;;) {
        if (r->pos == r->len) {
            if (r->eof)
                break;
            errno = 0;
            r->len = fread(r->chunk, 1, LR_CHUNK, r->fp);
            r->pos = 0;
            if (r->len == 0) {
                if (ferror(r->fp)) {
                    int e = errno;
                    return ms_err_set(r->err, MS_ERR_IO, "%s:%ld: read error: %s",
                                      r->path, r->lineno + 1, errstr(e));
                }
                r->eof = 1;
            }
            continue;
        }
        const char *start = r->chunk + r->pos;
        size_t avail = r->len - r->pos;
        const char *nl = memchr(start, '\n', avail);
        size_t seg = nl ? (size_t)(nl - start) : avail;
        if (memchr(start, '\0', seg)) {
            r->lineno++;
            return perr(r, "NUL byte in a text file (binary data?)");
        }
        if (r->llen + seg > LR_MAX_LINE) {
            r->lineno++;
            return perr(r, "line longer than %zu bytes", LR_MAX_LINE);
        }
        if (r->llen + seg + 1 > r->lcap) {
            size_t nc = r->lcap;
            while (nc < r->llen + seg + 1)
                nc *= 2;
            char *nl2 = realloc(r->line, nc);
            if (!nl2)
                return lr_nomem(r);
            r->line = nl2;
            r->lcap = nc;
        }
        memcpy(r->line + r->llen, start, seg);
        r->llen += seg;
        r->pos += seg + (nl ? 1 : 0);
        if (nl) {
            r->line[r->llen] = '\0';
            r->lineno++;
            return 1;
        }
    }
    if (r->llen > 0) { /* last line without a newline */
        r->line[r->llen] = '\0';
        r->lineno++;
        return 1;
    }
    return 0;
}

/* Split r->line in place into r->tok[0 .. ntok); with strip_hash, a '#'
 * ends the line.  Returns MS_OK or MS_ERR_NOMEM. */
static int lr_tokenize(lreader *r, int strip_hash)
{
    char *s = r->line;
    if (strip_hash) {
        char *h = strchr(s, '#');
        if (h)
            *h = '\0';
    }
    r->ntok = 0;
    for (;;) {
        while (*s && is_ws(*s))
            ++s;
        if (!*s)
            break;
        if (r->ntok == r->tokcap) {
            char **nt = realloc(r->tok, 2 * r->tokcap * sizeof *nt);
            if (!nt)
                return lr_nomem(r);
            r->tok = nt;
            r->tokcap *= 2;
        }
        r->tok[r->ntok++] = s;
        while (*s && !is_ws(*s))
            ++s;
        if (*s)
            *s++ = '\0';
    }
    return MS_OK;
}

/* Next line with at least one token: 1 = found, 0 = end of file, <0 error. */
static int lr_content(lreader *r, int strip_hash)
{
    for (;;) {
        int rc = lr_next(r);
        if (rc <= 0)
            return rc;
        MS_TRY(lr_tokenize(r, strip_hash));
        if (r->ntok > 0)
            return 1;
    }
}

/* An element/vertex/face count in [min, MS_MESHIO_MAX_COUNT]. */
static int parse_count(const lreader *r, const char *s, const char *what,
                       long long min, long long *out)
{
    char qb[QBUF];
    long long v = 0;
    int pc = parse_integer(s, &v);
    if (pc == NUM_BAD)
        return perr(r, "invalid %s '%s' (expected an integer)", what, quote_tok(s, qb));
    if (pc == NUM_RANGE || v > MS_MESHIO_MAX_COUNT)
        return perr(r, "%s %s exceeds the limit of %d (refusing oversized mesh)", what,
                    quote_tok(s, qb), MS_MESHIO_MAX_COUNT);
    if (v < 0)
        return perr(r, "negative %s %lld", what, v);
    if (v < min)
        return perr(r, "%s is %lld: the mesh has no %s", what, v,
                    strstr(what, "face") ? "faces" : "vertices");
    *out = v;
    return MS_OK;
}

/* Copy the parsed arrays into a freshly allocated mesh. */
static int build_mesh(const lreader *r, ms_mesh *m, const double *x, long long nv,
                      const int *f, long long nf)
{
    if (ms_mesh_alloc(m, (int)nv, (int)nf) < 0)
        return ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory for %lld vertices, "
                          "%lld faces", r->path, nv, nf);
    memcpy(m->x, x, (size_t)nv * 3 * sizeof(double));
    memcpy(m->f, f, (size_t)nf * 3 * sizeof(int));
    return MS_OK;
}

/* ======================================================================== */
/* OFF reader                                                               */
/* ======================================================================== */

static int starts_numeric(const char *s)
{
    return (*s >= '0' && *s <= '9') || *s == '+' || *s == '-' || *s == '.';
}

static int off_parse(lreader *r, ms_mesh *m)
{
    char qb[QBUF];
    double *x = NULL;
    int *f = NULL;
    size_t capx = 0, capf = 0;
    long long nv = 0, nf = 0, ne = 0;

    int rc = lr_content(r, 1);
    if (rc < 0)
        return rc;
    if (rc == 0)
        return perr(r, "empty file (expected an 'OFF' header)");
    size_t first = 0; /* index of the first count token on this line */
    const char *kw = r->tok[0];
    if (!starts_numeric(kw)) {
        if (strcmp(kw, "OFF") != 0) {
            size_t L = strlen(kw);
            if (L >= 3 && strcmp(kw + L - 3, "OFF") == 0)
                return perr(r, "unsupported OFF variant '%s': only plain 'OFF' is "
                            "supported (no colours, normals, texture coordinates or "
                            "other dimensions)", quote_tok(kw, qb));
            return perr(r, "not an OFF file: expected 'OFF' header, got '%s'",
                        quote_tok(kw, qb));
        }
        if (r->ntok >= 2 && strcmp(r->tok[1], "BINARY") == 0)
            return perr(r, "binary OFF ('OFF BINARY') is not supported, only ASCII");
        if (r->ntok == 1) {
            rc = lr_content(r, 1);
            if (rc < 0)
                return rc;
            if (rc == 0)
                return perr(r, "unexpected end of file: expected the counts 'nv nf ne'");
        } else {
            first = 1;
        }
    }
    if (r->ntok - first != 3)
        return perr(r, "expected 3 counts 'nv nf ne', got %zu values", r->ntok - first);
    MS_TRY(parse_count(r, r->tok[first], "vertex count", 1, &nv));
    MS_TRY(parse_count(r, r->tok[first + 1], "face count", 1, &nf));
    {
        int pc = parse_integer(r->tok[first + 2], &ne);
        if (pc != NUM_OK || ne < 0)
            return perr(r, "invalid edge count '%s' (expected a non-negative integer)",
                        quote_tok(r->tok[first + 2], qb));
    }

    for (long long i = 0; i < nv; ++i) {
        rc = lr_content(r, 1);
        if (rc < 0)
            goto fail;
        if (rc == 0) {
            rc = perr(r, "unexpected end of file: expected %lld vertices, got %lld", nv, i);
            goto fail;
        }
        if (r->ntok != 3) {
            rc = perr(r, "expected 3 vertex coordinates, got %zu", r->ntok);
            goto fail;
        }
        void *q = grow_to(x, &capx, (size_t)(3 * (i + 1)), (size_t)(3 * nv), sizeof *x);
        if (!q) {
            rc = lr_nomem(r);
            goto fail;
        }
        x = q;
        for (int k = 0; k < 3; ++k) {
            int pc = parse_real(r->tok[k], &x[3 * i + k]);
            if (pc == NUM_BAD) {
                rc = perr(r, "invalid number '%s' in vertex %lld",
                          quote_tok(r->tok[k], qb), i);
                goto fail;
            }
            if (pc == NUM_RANGE) {
                rc = perr(r, "non-finite or out-of-range coordinate '%s' in vertex %lld",
                          quote_tok(r->tok[k], qb), i);
                goto fail;
            }
        }
    }

    for (long long i = 0; i < nf; ++i) {
        rc = lr_content(r, 1);
        if (rc < 0)
            goto fail;
        if (rc == 0) {
            rc = perr(r, "unexpected end of file: expected %lld faces, got %lld", nf, i);
            goto fail;
        }
        long long k = 0;
        int pc = parse_integer(r->tok[0], &k);
        if (pc != NUM_OK) {
            rc = perr(r, "invalid face vertex count '%s' in face %lld",
                      quote_tok(r->tok[0], qb), i);
            goto fail;
        }
        if (k != 3) {
            rc = perr(r, "only triangles are supported: face %lld has %lld vertices", i, k);
            goto fail;
        }
        size_t nidx = r->ntok - 1;
        if (nidx < 3) {
            rc = perr(r, "expected 3 vertex indices, got %zu", nidx);
            goto fail;
        }
        if (nidx > 3 + 4) {
            rc = perr(r, "too many values on face line: 3 vertex indices and at most 4 "
                      "colour components expected, got %zu values", nidx);
            goto fail;
        }
        void *q = grow_to(f, &capf, (size_t)(3 * (i + 1)), (size_t)(3 * nf), sizeof *f);
        if (!q) {
            rc = lr_nomem(r);
            goto fail;
        }
        f = q;
        for (int c = 0; c < 3; ++c) {
            long long v = 0;
            pc = parse_integer(r->tok[1 + c], &v);
            if (pc != NUM_OK) {
                rc = perr(r, "invalid vertex index '%s' in face %lld",
                          quote_tok(r->tok[1 + c], qb), i);
                goto fail;
            }
            if (v < 0 || v >= nv) {
                rc = perr(r, "vertex index %lld out of range [0, %lld] in face %lld", v,
                          nv - 1, i);
                goto fail;
            }
            f[3 * i + c] = (int)v;
        }
        for (size_t c = 4; c < r->ntok; ++c) { /* optional face colour */
            double col;
            if (parse_real(r->tok[c], &col) != NUM_OK) {
                rc = perr(r, "invalid face colour value '%s' in face %lld",
                          quote_tok(r->tok[c], qb), i);
                goto fail;
            }
        }
    }

    rc = lr_content(r, 1);
    if (rc < 0)
        goto fail;
    if (rc > 0) {
        rc = perr(r, "unexpected data after the last face: '%s' (the header declares %lld "
                  "vertices and %lld faces)", quote_tok(r->tok[0], qb), nv, nf);
        goto fail;
    }
    rc = build_mesh(r, m, x, nv, f, nf);
fail:
    free(x);
    free(f);
    return rc;
}

int ms_mesh_read_off(const char *path, ms_mesh *m, ms_err *err)
{
    static const ms_mesh empty = {0};
    if (!m)
        return ms_err_set(err, MS_ERR_ARG, "ms_mesh_read_off: mesh is NULL");
    *m = empty;
    if (!path)
        return ms_err_set(err, MS_ERR_ARG, "ms_mesh_read_off: path is NULL");
    MS_TRY(check_locale(err, path));
    lreader r;
    MS_TRY(lr_open(&r, path, err));
    int rc = off_parse(&r, m);
    lr_close(&r);
    if (rc < 0)
        *m = empty;
    return rc;
}

/* ======================================================================== */
/* PLY reader                                                               */
/* ======================================================================== */

enum { PT_CHAR, PT_UCHAR, PT_SHORT, PT_USHORT, PT_INT, PT_UINT, PT_FLOAT, PT_DOUBLE };
static const char *const ply_type_name[] = {"char", "uchar", "short", "ushort",
                                            "int", "uint", "float", "double"};
static const long long ply_type_lo[] = {-128, 0, -32768, 0, INT32_MIN, 0, 0, 0};
static const long long ply_type_hi[] = {127, 255, 32767, 65535, INT32_MAX, UINT32_MAX, 0, 0};

static int ply_type(const char *s)
{
    static const struct { const char *name; int type; } tab[] = {
        {"char", PT_CHAR},     {"int8", PT_CHAR},     {"uchar", PT_UCHAR},
        {"uint8", PT_UCHAR},   {"short", PT_SHORT},   {"int16", PT_SHORT},
        {"ushort", PT_USHORT}, {"uint16", PT_USHORT}, {"int", PT_INT},
        {"int32", PT_INT},     {"uint", PT_UINT},     {"uint32", PT_UINT},
        {"float", PT_FLOAT},   {"float32", PT_FLOAT}, {"double", PT_DOUBLE},
        {"float64", PT_DOUBLE},
    };
    for (size_t i = 0; i < sizeof tab / sizeof tab[0]; ++i)
        if (strcmp(s, tab[i].name) == 0)
            return tab[i].type;
    return -1;
}

static int ply_is_int(int t) { return t != PT_FLOAT && t != PT_DOUBLE; }

enum { ROLE_OTHER, ROLE_X, ROLE_Y, ROLE_Z, ROLE_VIDX };
enum { EL_OTHER, EL_VERTEX, EL_FACE };
#define PLY_MAX_ELEMS 32
#define PLY_MAX_PROPS 64

typedef struct ply_prop {
    char name[32]; /* truncated copy, for messages */
    int is_list, type, count_type, role;
} ply_prop;

typedef struct ply_elem {
    char name[32];
    long long count;
    int kind, nprop;
    ply_prop prop[PLY_MAX_PROPS];
} ply_elem;

static void copy_name(char dst[32], const char *src)
{
    char qb[QBUF];
    quote_tok(src, qb);
    size_t n = strlen(qb);
    if (n > 31)
        n = 31;
    memcpy(dst, qb, n);
    dst[n] = '\0';
}

/* Parse one value of type t.  Integers must be integer tokens within the
 * type's range; floats any number (non-finite reported as NUM_RANGE). */
static int ply_value(const lreader *r, const char *s, int t, const ply_elem *e,
                     const char *pname, double *v)
{
    char qb[QBUF];
    if (ply_is_int(t)) {
        long long iv = 0;
        int pc = parse_integer(s, &iv);
        if (pc == NUM_BAD)
            return perr(r, "invalid %s value '%s' for property '%s' of element '%s'",
                        ply_type_name[t], quote_tok(s, qb), pname, e->name);
        if (pc == NUM_RANGE || iv < ply_type_lo[t] || iv > ply_type_hi[t])
            return perr(r, "value '%s' out of range for %s property '%s' of element '%s'",
                        quote_tok(s, qb), ply_type_name[t], pname, e->name);
        *v = (double)iv;
        return NUM_OK;
    }
    int pc = parse_real(s, v);
    if (pc == NUM_BAD)
        return perr(r, "invalid %s value '%s' for property '%s' of element '%s'",
                    ply_type_name[t], quote_tok(s, qb), pname, e->name);
    if (pc == NUM_RANGE)
        *v = NAN;
    return pc; /* NUM_OK or NUM_RANGE */
}

static int ply_header(lreader *r, ply_elem *el, int *nel_out)
{
    char qb[QBUF], qb2[QBUF];
    int nel = 0, have_format = 0;
    int rc = lr_next(r);
    if (rc < 0)
        return rc;
    if (rc == 0)
        return perr(r, "empty file (expected 'ply')");
    MS_TRY(lr_tokenize(r, 0));
    if (r->ntok != 1 || strcmp(r->tok[0], "ply") != 0)
        return perr(r, "not a PLY file: the first line must be 'ply'");
    for (;;) {
        rc = lr_next(r);
        if (rc < 0)
            return rc;
        if (rc == 0)
            return perr(r, "unexpected end of file in the header (no 'end_header')");
        MS_TRY(lr_tokenize(r, 0));
        if (r->ntok == 0)
            continue;
        const char *kw = r->tok[0];
        if (strcmp(kw, "comment") == 0 || strcmp(kw, "obj_info") == 0)
            continue;
        if (strcmp(kw, "format") == 0) {
            if (have_format)
                return perr(r, "duplicate 'format' line");
            if (r->ntok != 3)
                return perr(r, "expected 'format ascii 1.0'");
            if (strcmp(r->tok[1], "binary_little_endian") == 0 ||
                strcmp(r->tok[1], "binary_big_endian") == 0)
                return perr(r, "binary PLY ('%s') is not supported, only 'format ascii 1.0'",
                            r->tok[1]);
            if (strcmp(r->tok[1], "ascii") != 0)
                return perr(r, "unknown PLY format '%s'", quote_tok(r->tok[1], qb));
            if (strcmp(r->tok[2], "1.0") != 0)
                return perr(r, "unsupported PLY version '%s' (only 1.0)",
                            quote_tok(r->tok[2], qb));
            have_format = 1;
        } else if (strcmp(kw, "element") == 0) {
            if (!have_format)
                return perr(r, "'element' before the 'format' line");
            if (r->ntok != 3)
                return perr(r, "expected 'element <name> <count>'");
            if (nel == PLY_MAX_ELEMS)
                return perr(r, "more than %d elements", PLY_MAX_ELEMS);
            ply_elem *e = &el[nel];
            memset(e, 0, sizeof *e);
            copy_name(e->name, r->tok[1]);
            e->kind = strcmp(r->tok[1], "vertex") == 0 ? EL_VERTEX
                      : strcmp(r->tok[1], "face") == 0 ? EL_FACE : EL_OTHER;
            for (int j = 0; j < nel; ++j)
                if (e->kind != EL_OTHER && el[j].kind == e->kind)
                    return perr(r, "duplicate element '%s'", e->name);
            char what[64];
            snprintf(what, sizeof what, "'%s' count", e->name);
            MS_TRY(parse_count(r, r->tok[2], what, 0, &e->count));
            nel++;
        } else if (strcmp(kw, "property") == 0) {
            if (nel == 0)
                return perr(r, "'property' before any 'element'");
            ply_elem *e = &el[nel - 1];
            if (e->nprop == PLY_MAX_PROPS)
                return perr(r, "element '%s' has more than %d properties", e->name,
                            PLY_MAX_PROPS);
            ply_prop *p = &e->prop[e->nprop];
            memset(p, 0, sizeof *p);
            const char *name;
            if (r->ntok >= 2 && strcmp(r->tok[1], "list") == 0) {
                if (r->ntok != 5)
                    return perr(r, "expected 'property list <count type> <item type> <name>'");
                p->is_list = 1;
                p->count_type = ply_type(r->tok[2]);
                p->type = ply_type(r->tok[3]);
                if (p->count_type < 0 || p->type < 0)
                    return perr(r, "unknown property type '%s'",
                                quote_tok(p->count_type < 0 ? r->tok[2] : r->tok[3], qb));
                if (!ply_is_int(p->count_type))
                    return perr(r, "list count type '%s' must be an integer type",
                                r->tok[2]);
                name = r->tok[4];
            } else {
                if (r->ntok != 3)
                    return perr(r, "expected 'property <type> <name>'");
                p->type = ply_type(r->tok[1]);
                if (p->type < 0)
                    return perr(r, "unknown property type '%s'", quote_tok(r->tok[1], qb));
                name = r->tok[2];
            }
            copy_name(p->name, name);
            if (e->kind == EL_VERTEX && name[0] >= 'x' && name[0] <= 'z' && !name[1]) {
                p->role = ROLE_X + (name[0] - 'x');
                if (p->is_list)
                    return perr(r, "property '%s' of element 'vertex' must be a scalar", name);
            } else if (e->kind == EL_FACE && (strcmp(name, "vertex_indices") == 0 ||
                                              strcmp(name, "vertex_index") == 0)) {
                p->role = ROLE_VIDX;
                if (!p->is_list)
                    return perr(r, "property '%s' of element 'face' must be a list", name);
                if (!ply_is_int(p->type))
                    return perr(r, "property '%s' of element 'face' must have an integer "
                                "item type, not '%s'", name, ply_type_name[p->type]);
            }
            for (int j = 0; j < e->nprop; ++j)
                if (p->role != ROLE_OTHER && e->prop[j].role == p->role)
                    return perr(r, "duplicate property '%s' in element '%s'",
                                quote_tok(name, qb), quote_tok(e->name, qb2));
            e->nprop++;
        } else if (strcmp(kw, "end_header") == 0) {
            if (r->ntok != 1)
                return perr(r, "unexpected text after 'end_header'");
            break;
        } else {
            return perr(r, "unknown PLY header keyword '%s'", quote_tok(kw, qb));
        }
    }
    /* consistency of the header, reported at the end_header line */
    if (!have_format)
        return perr(r, "missing 'format ascii 1.0' line");
    const ply_elem *ev = NULL, *ef = NULL;
    for (int j = 0; j < nel; ++j) {
        if (el[j].nprop == 0 && el[j].count > 0)
            return perr(r, "element '%s' has no properties", el[j].name);
        if (el[j].kind == EL_VERTEX)
            ev = &el[j];
        if (el[j].kind == EL_FACE)
            ef = &el[j];
    }
    if (!ev)
        return perr(r, "no 'element vertex' in the header");
    if (!ef)
        return perr(r, "no 'element face' in the header");
    static const char *const xyz[] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k) {
        int found = 0;
        for (int j = 0; j < ev->nprop; ++j)
            found |= ev->prop[j].role == ROLE_X + k;
        if (!found)
            return perr(r, "element 'vertex' has no property '%s'", xyz[k]);
    }
    int found = 0;
    for (int j = 0; j < ef->nprop; ++j)
        found |= ef->prop[j].role == ROLE_VIDX;
    if (!found)
        return perr(r, "element 'face' has no list property 'vertex_indices'");
    if (ev->count == 0)
        return perr(r, "'vertex' count is 0: the mesh has no vertices");
    if (ef->count == 0)
        return perr(r, "'face' count is 0: the mesh has no faces");
    *nel_out = nel;
    return MS_OK;
}

static int ply_body(lreader *r, const ply_elem *el, int nel, ms_mesh *m)
{
    char qb[QBUF];
    double *x = NULL;
    int *f = NULL;
    size_t capx = 0, capf = 0;
    long long nv = 0, nf = 0;
    int rc = MS_OK;
    for (int j = 0; j < nel; ++j) {
        if (el[j].kind == EL_VERTEX)
            nv = el[j].count;
        if (el[j].kind == EL_FACE)
            nf = el[j].count;
    }
    for (int j = 0; j < nel; ++j) {
        const ply_elem *e = &el[j];
        for (long long i = 0; i < e->count; ++i) {
            rc = lr_content(r, 0);
            if (rc < 0)
                goto fail;
            if (rc == 0) {
                rc = perr(r, "unexpected end of file: expected %lld '%s' elements, got %lld",
                          e->count, e->name, i);
                goto fail;
            }
            if (e->kind == EL_VERTEX) {
                void *q = grow_to(x, &capx, (size_t)(3 * (i + 1)), (size_t)(3 * nv), sizeof *x);
                if (!q) {
                    rc = lr_nomem(r);
                    goto fail;
                }
                x = q;
            } else if (e->kind == EL_FACE) {
                void *q = grow_to(f, &capf, (size_t)(3 * (i + 1)), (size_t)(3 * nf), sizeof *f);
                if (!q) {
                    rc = lr_nomem(r);
                    goto fail;
                }
                f = q;
            }
            size_t ti = 0;
            for (int k = 0; k < e->nprop; ++k) {
                const ply_prop *p = &e->prop[k];
                double v;
                if (!p->is_list) {
                    if (ti >= r->ntok) {
                        rc = perr(r, "too few values for element '%s': expected property "
                                  "'%s' after %zu values", e->name, p->name, ti);
                        goto fail;
                    }
                    int pc = ply_value(r, r->tok[ti], p->type, e, p->name, &v);
                    if (pc < 0) {
                        rc = pc;
                        goto fail;
                    }
                    if (p->role >= ROLE_X && p->role <= ROLE_Z) {
                        if (pc == NUM_RANGE) {
                            rc = perr(r, "non-finite or out-of-range coordinate '%s' in "
                                      "vertex %lld", quote_tok(r->tok[ti], qb), i);
                            goto fail;
                        }
                        x[3 * i + (p->role - ROLE_X)] = v;
                    }
                    ti++;
                    continue;
                }
                if (ti >= r->ntok) {
                    rc = perr(r, "too few values for element '%s': expected the length of "
                              "list '%s'", e->name, p->name);
                    goto fail;
                }
                int pc = ply_value(r, r->tok[ti], p->count_type, e, p->name, &v);
                if (pc < 0) {
                    rc = pc;
                    goto fail;
                }
                ti++;
                long long cnt = (long long)v;
                if (cnt < 0) {
                    rc = perr(r, "negative length %lld of list '%s'", cnt, p->name);
                    goto fail;
                }
                if (p->role == ROLE_VIDX && cnt != 3) {
                    rc = perr(r, "only triangles are supported: face %lld has %lld vertices",
                              i, cnt);
                    goto fail;
                }
                if ((long long)(r->ntok - ti) < cnt) {
                    if (p->role == ROLE_VIDX)
                        rc = perr(r, "expected 3 vertex indices, got %zu", r->ntok - ti);
                    else
                        rc = perr(r, "too few values for list '%s' of element '%s': "
                                  "expected %lld, got %zu", p->name, e->name, cnt,
                                  r->ntok - ti);
                    goto fail;
                }
                for (long long c = 0; c < cnt; ++c, ++ti) {
                    pc = ply_value(r, r->tok[ti], p->type, e, p->name, &v);
                    if (pc < 0) {
                        rc = pc;
                        goto fail;
                    }
                    if (p->role == ROLE_VIDX) {
                        if (v < 0 || v >= (double)nv) {
                            rc = perr(r, "vertex index %s out of range [0, %lld] in face %lld",
                                      quote_tok(r->tok[ti], qb), nv - 1, i);
                            goto fail;
                        }
                        f[3 * i + c] = (int)v;
                    }
                }
            }
            if (ti < r->ntok) {
                rc = perr(r, "too many values for element '%s': unexpected '%s' after %zu "
                          "values", e->name, quote_tok(r->tok[ti], qb), ti);
                goto fail;
            }
        }
    }
    rc = lr_content(r, 0);
    if (rc < 0)
        goto fail;
    if (rc > 0) {
        rc = perr(r, "unexpected data after the last element: '%s'",
                  quote_tok(r->tok[0], qb));
        goto fail;
    }
    rc = build_mesh(r, m, x, nv, f, nf);
fail:
    free(x);
    free(f);
    return rc;
}

int ms_mesh_read_ply(const char *path, ms_mesh *m, ms_err *err)
{
    static const ms_mesh empty = {0};
    if (!m)
        return ms_err_set(err, MS_ERR_ARG, "ms_mesh_read_ply: mesh is NULL");
    *m = empty;
    if (!path)
        return ms_err_set(err, MS_ERR_ARG, "ms_mesh_read_ply: path is NULL");
    MS_TRY(check_locale(err, path));
    ply_elem *el = calloc(PLY_MAX_ELEMS, sizeof *el);
    if (!el)
        return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
    lreader r;
    int rc = lr_open(&r, path, err);
    if (rc < 0) {
        free(el);
        return rc;
    }
    int nel = 0;
    rc = ply_header(&r, el, &nel);
    if (rc >= 0)
        rc = ply_body(&r, el, nel, m);
    lr_close(&r);
    free(el);
    if (rc < 0)
        *m = empty;
    return rc;
}

static int ieq(const char *a, const char *b)
{
    for (; *a && *b; ++a, ++b) {
        char ca = (*a >= 'A' && *a <= 'Z') ? (char)(*a - 'A' + 'a') : *a;
        char cb = (*b >= 'A' && *b <= 'Z') ? (char)(*b - 'A' + 'a') : *b;
        if (ca != cb)
            return 0;
    }
    return *a == *b;
}

int ms_mesh_read(const char *path, ms_mesh *m, ms_err *err)
{
    static const ms_mesh empty = {0};
    if (!m)
        return ms_err_set(err, MS_ERR_ARG, "ms_mesh_read: mesh is NULL");
    *m = empty;
    if (!path)
        return ms_err_set(err, MS_ERR_ARG, "ms_mesh_read: path is NULL");
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    const char *dot = strrchr(base, '.');
    if (dot && ieq(dot, ".off"))
        return ms_mesh_read_off(path, m, err);
    if (dot && ieq(dot, ".ply"))
        return ms_mesh_read_ply(path, m, err);
    char qb[QBUF];
    return ms_err_set(err, MS_ERR_ARG,
                      "%s: unknown mesh file extension '%s' (expected .off or .ply)", path,
                      dot ? quote_tok(dot, qb) : "");
}

/* ======================================================================== */
/* atomic, checked file writing                                             */
/* ======================================================================== */

typedef struct wfile {
    FILE *fp;
    const char *path;
    char *tmp;
    int failed, err_no;
} wfile;

static int wf_open(wfile *w, const char *path, ms_err *err)
{
    memset(w, 0, sizeof *w);
    w->path = path;
    size_t L = strlen(path);
    w->tmp = malloc(L + 5);
    if (!w->tmp)
        return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
    memcpy(w->tmp, path, L);
    memcpy(w->tmp + L, ".tmp", 5);
    errno = 0;
    w->fp = fopen(w->tmp, "wb");
    if (!w->fp) {
        int e = errno;
        int rc = ms_err_set(err, MS_ERR_IO, "%s: cannot create temporary file '%s': %s",
                            path, w->tmp, errstr(e));
        free(w->tmp);
        w->tmp = NULL;
        return rc;
    }
    return MS_OK;
}

static void wf_fail(wfile *w)
{
    if (!w->failed) {
        w->failed = 1;
        w->err_no = errno;
    }
}

static void wf_printf(wfile *w, const char *fmt, ...) MS_PRINTF(2, 3);
static void wf_printf(wfile *w, const char *fmt, ...)
{
    if (w->failed)
        return;
    va_list ap;
    va_start(ap, fmt);
    errno = 0;
    int n = vfprintf(w->fp, fmt, ap);
    va_end(ap);
    if (n < 0)
        wf_fail(w);
}

static void wf_write(wfile *w, const void *buf, size_t n)
{
    if (w->failed || n == 0)
        return;
    errno = 0;
    if (fwrite(buf, 1, n, w->fp) != n)
        wf_fail(w);
}

/* Finish: flush, close and rename into place, or clean up and report. */
static int wf_close(wfile *w, ms_err *err)
{
    int rc = MS_OK;
    errno = 0;
    if (!w->failed && fflush(w->fp) != 0)
        wf_fail(w);
    if (!w->failed && ferror(w->fp))
        wf_fail(w);
    errno = 0;
    if (fclose(w->fp) != 0)
        wf_fail(w);
    w->fp = NULL;
    if (w->failed) {
        remove(w->tmp);
        rc = ms_err_set(err, MS_ERR_IO, "%s: write failed: %s", w->path, errstr(w->err_no));
    } else {
        errno = 0;
        if (rename(w->tmp, w->path) != 0) {
            int e = errno;
            remove(w->tmp);
            rc = ms_err_set(err, MS_ERR_IO, "%s: cannot rename '%s' into place: %s",
                            w->path, w->tmp, errstr(e));
        }
    }
    free(w->tmp);
    w->tmp = NULL;
    return rc;
}

/* Argument checks shared by the writers.  text: OFF/PLY rules (non-empty,
 * finite coordinates). */
static int check_mesh(const ms_mesh *m, const char *path, int text, ms_err *err)
{
    if (!m || !path)
        return ms_err_set(err, MS_ERR_ARG, "mesh writer: %s is NULL", m ? "path" : "mesh");
    if (m->nv < 0 || m->nf < 0 || (m->nv > 0 && !m->x) || (m->nf > 0 && !m->f))
        return ms_err_set(err, MS_ERR_ARG, "%s: invalid mesh (nv = %d, nf = %d, arrays %s)",
                          path, m->nv, m->nf, (m->x && m->f) ? "set" : "missing");
    if (text && (m->nv == 0 || m->nf == 0))
        return ms_err_set(err, MS_ERR_ARG, "%s: refusing to write an empty mesh (nv = %d, "
                          "nf = %d)", path, m->nv, m->nf);
    for (long long i = 0; i < 3LL * m->nf; ++i)
        if (m->f[i] < 0 || m->f[i] >= m->nv)
            return ms_err_set(err, MS_ERR_ARG, "%s: face %lld has vertex index %d out of "
                              "range [0, %d]", path, i / 3, m->f[i], m->nv - 1);
    if (text)
        for (long long i = 0; i < 3LL * m->nv; ++i)
            if (!isfinite(m->x[i]))
                return ms_err_set(err, MS_ERR_NUMERIC, "%s: vertex %lld has a non-finite "
                                  "coordinate", path, i / 3);
    return MS_OK;
}

/* ======================================================================== */
/* OFF and PLY writers                                                      */
/* ======================================================================== */

static void write_vertices(wfile *w, const ms_mesh *m)
{
    for (int i = 0; i < m->nv && !w->failed; ++i)
        wf_printf(w, "%.17g %.17g %.17g\n", m->x[3 * i], m->x[3 * i + 1], m->x[3 * i + 2]);
}

static void write_faces(wfile *w, const ms_mesh *m)
{
    for (int i = 0; i < m->nf && !w->failed; ++i)
        wf_printf(w, "3 %d %d %d\n", m->f[3 * i], m->f[3 * i + 1], m->f[3 * i + 2]);
}

int ms_mesh_write_off(const char *path, const ms_mesh *m, ms_err *err)
{
    MS_TRY(check_mesh(m, path, 1, err));
    MS_TRY(check_locale(err, path));
    wfile w;
    MS_TRY(wf_open(&w, path, err));
    wf_printf(&w, "OFF\n%d %d 0\n", m->nv, m->nf);
    write_vertices(&w, m);
    write_faces(&w, m);
    return wf_close(&w, err);
}

int ms_mesh_write_ply(const char *path, const ms_mesh *m, ms_err *err)
{
    MS_TRY(check_mesh(m, path, 1, err));
    MS_TRY(check_locale(err, path));
    wfile w;
    MS_TRY(wf_open(&w, path, err));
    wf_printf(&w,
              "ply\nformat ascii 1.0\ncomment written by morphosurf %s\n"
              "element vertex %d\nproperty double x\nproperty double y\n"
              "property double z\nelement face %d\n"
              "property list uchar int vertex_indices\nend_header\n",
              ms_version(), m->nv, m->nf);
    write_vertices(&w, m);
    write_faces(&w, m);
    return wf_close(&w, err);
}

/* ======================================================================== */
/* VTK XML PolyData                                                         */
/* ======================================================================== */

/*
 * The file is a sequence of text pieces and base64 streams: text 0, stream
 * 0, text 1, ..., stream ns - 1, text ns.  Stream k holds the 8-byte count
 * and the little-endian bytes of its n_k tuples of s_k bytes each, L_k = 8 +
 * s_k n_k bytes in 4 ceil(L_k / 3) characters: base64 group g (bytes 3g ..
 * 3g + 2 of the stream) is characters 4g .. 4g + 3.  Every position in the
 * file follows from the counts, the names and the component numbers alone,
 * so writers that hold contiguous ranges of the points and triangles can
 * each encode their own characters (ms_vtp_part_write): a writer encodes
 * the groups that begin in its bytes, the first writer (points and
 * triangles from 0) the texts and the counts too, and a group that runs
 * over the end of a writer's bytes takes the one or two bytes it lacks from
 * the next writer's lead.  The characters go out in pieces of B64_CHUNK
 * (through a sink: a file, or a writer's share of one); ms_vtp_write is the
 * one-writer case.
 */

typedef struct b64 {
    ms_vtp_sink sink;   /* where the characters go: sink(ctx, off, out, nout) */
    void *ctx;
    long long off;      /* the file offset of out[0] */
    char *out;          /* cap characters (a multiple of 4) */
    size_t nout, cap;
    size_t skip;        /* bytes still to be dropped before encoding (a part's first
                           bytes, which belong to the previous writer's group) */
    unsigned char *raw; /* raw capture (the lead): the first rawcap bytes, no encoding */
    size_t rawn, rawcap;
    unsigned char in[3];
    int nin, failed;    /* failed: the sink refused */
    size_t total;       /* characters produced */
} b64;

static const char b64_alphabet[] =
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

static void b64_flush(b64 *b)
{
    if (b->nout && !b->failed && b->sink(b->ctx, b->off, b->out, b->nout) != 0)
        b->failed = 1;
    b->off += (long long)b->nout;
    b->nout = 0;
}

static void b64_group(b64 *b, int n)
{
    if (b->nout + 4 > b->cap)
        b64_flush(b);
    unsigned long v = (unsigned long)b->in[0] << 16;
    if (n > 1)
        v |= (unsigned long)b->in[1] << 8;
    if (n > 2)
        v |= b->in[2];
    char *o = b->out + b->nout;
    o[0] = b64_alphabet[(v >> 18) & 63];
    o[1] = b64_alphabet[(v >> 12) & 63];
    o[2] = n > 1 ? b64_alphabet[(v >> 6) & 63] : '=';
    o[3] = n > 2 ? b64_alphabet[v & 63] : '=';
    b->nout += 4;
    b->total += 4;
}

static void b64_put(b64 *b, const unsigned char *p, size_t n)
{
    if (b->raw) {
        for (size_t i = 0; i < n && b->rawn < b->rawcap; ++i)
            b->raw[b->rawn++] = p[i];
        return;
    }
    size_t i = 0;
    if (b->skip) {
        i = b->skip < n ? b->skip : n;
        b->skip -= i;
    }
    for (; i < n && b->nin; ++i) { /* complete a started group */
        b->in[b->nin++] = p[i];
        if (b->nin == 3) {
            b64_group(b, 3);
            b->nin = 0;
        }
    }
    for (size_t ng = (n - i) / 3; ng > 0;) { /* whole groups, straight into out */
        if (b->nout + 4 > b->cap)
            b64_flush(b);
        size_t room = (b->cap - b->nout) / 4;
        room = room < ng ? room : ng;
        char *o = b->out + b->nout;
        for (size_t g = 0; g < room; ++g, i += 3, o += 4) {
            const unsigned long v =
                (unsigned long)p[i] << 16 | (unsigned long)p[i + 1] << 8 | p[i + 2];
            o[0] = b64_alphabet[v >> 18];
            o[1] = b64_alphabet[(v >> 12) & 63];
            o[2] = b64_alphabet[(v >> 6) & 63];
            o[3] = b64_alphabet[v & 63];
        }
        b->nout += 4 * room;
        b->total += 4 * room;
        ng -= room;
    }
    for (; i < n; ++i)
        b->in[b->nin++] = p[i];
}

static void b64_end(b64 *b)
{
    if (b->nin)
        b64_group(b, b->nin);
    b->nin = 0;
    b64_flush(b);
}

static void b64_u64(b64 *b, uint64_t v)
{
    unsigned char t[8];
    for (int i = 0; i < 8; ++i)
        t[i] = (unsigned char)(v >> (8 * i));
    b64_put(b, t, 8);
}

/* A growable text piece. */
typedef struct tbuf {
    char *s;
    size_t n, cap;
    int failed;
} tbuf;

static void tb_add(tbuf *t, const char *s, size_t n)
{
    if (t->failed)
        return;
    if (t->n + n + 1 > t->cap) {
        size_t cap = t->cap ? t->cap : 256;
        while (cap < t->n + n + 1)
            cap *= 2;
        char *q = realloc(t->s, cap);
        if (!q) {
            t->failed = 1;
            return;
        }
        t->s = q;
        t->cap = cap;
    }
    memcpy(t->s + t->n, s, n);
    t->n += n;
    t->s[t->n] = '\0';
}

static void tb_str(tbuf *t, const char *s) { tb_add(t, s, strlen(s)); }

static void tb_printf(tbuf *t, const char *fmt, ...) MS_PRINTF(2, 3);
static void tb_printf(tbuf *t, const char *fmt, ...)
{
    char buf[256];
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(buf, sizeof buf, fmt, ap); /* short formats only */
    va_end(ap);
    if (n < 0 || (size_t)n >= sizeof buf)
        t->failed = 1;
    else
        tb_add(t, buf, (size_t)n);
}

/* the XML entity of c, or NULL where c stands for itself */
static const char *xml_entity(char c)
{
    switch (c) {
    case '&': return "&amp;";
    case '<': return "&lt;";
    case '>': return "&gt;";
    case '"': return "&quot;";
    case '\'': return "&apos;";
    default: return NULL;
    }
}

static void tb_escaped(tbuf *t, const char *s)
{
    for (; *s; ++s) {
        const char *e = xml_entity(*s);
        if (e)
            tb_str(t, e);
        else
            tb_add(t, s, 1);
    }
}

static void xml_escaped(wfile *w, const char *s)
{
    for (; *s && !w->failed; ++s) {
        const char *e = xml_entity(*s);
        wf_write(w, e ? e : s, e ? strlen(e) : 1);
    }
}

/* Non-empty and without control characters (invalid in XML 1.0). */
static int xml_text_ok(const char *s)
{
    if (!s || !*s)
        return 0;
    for (; *s; ++s)
        if ((unsigned char)*s < 0x20 || *s == 0x7f)
            return 0;
    return 1;
}

/* The streams of a file, in file order: the point fields (Float64, then
 * Int32), the cell fields, the points, the triangles' connectivity and
 * offsets.  sec: the XML section (PointData, CellData, Points, Polys). */
typedef enum { ST_F64, ST_I32, ST_CONN, ST_OFFS } st_kind;
typedef struct vstream {
    st_kind kind;
    const char *name;
    int ncomp, cell, sec;
    const void *data; /* the writer's tuples, from its first */
} vstream;

/* bytes per tuple */
static uint64_t st_size(const vstream *s)
{
    return s->kind == ST_F64 ? 8u * (uint64_t)s->ncomp : s->kind == ST_CONN ? 12u : 4u;
}

/* The streams of p (malloc'ed, *ns of them), or NULL */
static vstream *part_streams(const ms_vtp_part *p, int *ns)
{
    vstream *s = malloc((size_t)(p->npf + p->npif + p->ncf + p->ncif + 3) * sizeof *s);
    int n = 0;
    *ns = 0;
    if (!s)
        return NULL;
    for (int i = 0; i < p->npf; ++i)
        s[n++] = (vstream){ST_F64, p->pf[i].name, p->pf[i].ncomp, 0, 0, p->pf[i].data};
    for (int i = 0; i < p->npif; ++i)
        s[n++] = (vstream){ST_I32, p->pif[i].name, 1, 0, 0, p->pif[i].data};
    for (int i = 0; i < p->ncf; ++i)
        s[n++] = (vstream){ST_F64, p->cf[i].name, p->cf[i].ncomp, 1, 1, p->cf[i].data};
    for (int i = 0; i < p->ncif; ++i)
        s[n++] = (vstream){ST_I32, p->cif[i].name, 1, 1, 1, p->cif[i].data};
    s[n++] = (vstream){ST_F64, "Points", 3, 0, 2, p->x};
    s[n++] = (vstream){ST_CONN, "connectivity", 1, 1, 3, p->f};
    s[n++] = (vstream){ST_OFFS, "offsets", 1, 1, 3, NULL};
    *ns = n;
    return s;
}

/* Text piece k (0 .. ns) into t: the end of stream k - 1, the sections
 * between, and the start of stream k. */
static void vtp_text(tbuf *t, const vstream *s, int ns, int k, int nv, int nf)
{
    static const char *const next_sec[4] = {
        "      </PointData>\n      <CellData>\n", "      </CellData>\n      <Points>\n",
        "      </Points>\n      <Polys>\n",
        "      </Polys>\n    </Piece>\n  </PolyData>\n</VTKFile>\n"};
    t->n = 0;
    tb_add(t, "", 0);
    int sec = 0;
    if (k == 0) {
        tb_printf(t, "<?xml version=\"1.0\"?>\n"
                     "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" "
                     "header_type=\"UInt64\">\n");
        tb_printf(t, "  <PolyData>\n"
                     "    <Piece NumberOfPoints=\"%d\" NumberOfVerts=\"0\" NumberOfLines=\"0\" "
                     "NumberOfStrips=\"0\" NumberOfPolys=\"%d\">\n",
                  nv, nf);
        tb_str(t, "      <PointData>\n");
    } else {
        tb_str(t, "</DataArray>\n");
        sec = s[k - 1].sec;
    }
    for (const int to = k < ns ? s[k].sec : 4; sec < to; ++sec)
        tb_str(t, next_sec[sec]);
    if (k == ns)
        return;
    if (s[k].kind == ST_CONN || s[k].kind == ST_OFFS) {
        tb_printf(t, "        <DataArray type=\"Int32\" Name=\"%s\" format=\"binary\">", s[k].name);
    } else {
        tb_printf(t, "        <DataArray type=\"%s\" Name=\"",
                  s[k].kind == ST_F64 ? "Float64" : "Int32");
        tb_escaped(t, s[k].name);
        tb_printf(t, "\" NumberOfComponents=\"%d\" format=\"binary\">", s[k].ncomp);
    }
}

/* the bytes of tuples from .. to - 1 of the writer's (g0: the global number
 * of its first tuple), little endian, through a buffer of whole values */
static void st_put(b64 *b, const vstream *s, size_t from, size_t to, size_t g0)
{
    enum { STAGE = 3 * 4096 };
    unsigned char stage[STAGE];
    const size_t vsize = s->kind == ST_F64 ? 8 : 4, per = STAGE / vsize,
                 nval = s->kind == ST_F64 ? (size_t)s->ncomp : s->kind == ST_CONN ? 3 : 1;
    for (size_t i = from * nval; i < to * nval;) {
        const size_t k = to * nval - i < per ? to * nval - i : per;
        if (s->kind == ST_F64) {
            const double *d = (const double *)s->data + i;
            for (size_t j = 0; j < k; ++j) {
                uint64_t u;
                memcpy(&u, d + j, 8);
                for (int q = 0; q < 8; ++q)
                    stage[8 * j + (size_t)q] = (unsigned char)(u >> (8 * q));
            }
        } else {
            const int *d = (const int *)s->data + i;
            for (size_t j = 0; j < k; ++j) {
                const uint32_t u = s->kind == ST_OFFS ? (uint32_t)(3 * (g0 + i + j + 1))
                                                      : (uint32_t)d[j];
                for (int q = 0; q < 4; ++q)
                    stage[4 * j + (size_t)q] = (unsigned char)(u >> (8 * q));
            }
        }
        b64_put(b, stage, k * vsize);
        i += k;
    }
}

/* Check one group of fields (point or cell): names, sizes, uniqueness. */
static int check_fields(const char *path, const char *where, size_t n,
                        const ms_field *ff, int nff, const ms_ifield *fi, int nfi,
                        ms_err *err)
{
    char qb[QBUF];
    if (nff < 0 || nfi < 0 || (nff > 0 && !ff) || (nfi > 0 && !fi))
        return ms_err_set(err, MS_ERR_ARG, "%s: invalid %s field list", path, where);
    for (int i = 0; i < nff + nfi; ++i) {
        const char *name = i < nff ? ff[i].name : fi[i - nff].name;
        if (!xml_text_ok(name))
            return ms_err_set(err, MS_ERR_ARG, "%s: %s field %d has an empty name or one "
                              "with control characters", path, where, i);
        if (i < nff) {
            if (ff[i].ncomp < 1 ||
                (uint64_t)n * (uint64_t)ff[i].ncomp > UINT64_MAX / 8 / 2)
                return ms_err_set(err, MS_ERR_ARG, "%s: %s field '%s' has invalid "
                                  "ncomp %d", path, where, quote_tok(name, qb), ff[i].ncomp);
            if (n > 0 && !ff[i].data)
                return ms_err_set(err, MS_ERR_ARG, "%s: %s field '%s' has no data", path,
                                  where, quote_tok(name, qb));
        } else if (n > 0 && !fi[i - nff].data) {
            return ms_err_set(err, MS_ERR_ARG, "%s: %s field '%s' has no data", path, where,
                              quote_tok(name, qb));
        }
        for (int j = 0; j < i; ++j) {
            const char *other = j < nff ? ff[j].name : fi[j - nff].name;
            if (strcmp(name, other) == 0)
                return ms_err_set(err, MS_ERR_ARG, "%s: duplicate %s field name '%s'", path,
                                  where, quote_tok(name, qb));
        }
    }
    return MS_OK;
}

/* the characters of a base64 stream sent through at most this many at a time */
enum { B64_CHUNK = 1 << 20 };

/* ms_vtp_write's sink: the file, in order */
static int wf_sink(void *ctx, long long off, const char *buf, size_t n)
{
    wfile *w = ctx;
    (void)off;
    wf_write(w, buf, n);
    return w->failed;
}

int ms_vtp_write(const char *path, const ms_mesh *m,
                 const ms_field *pf, int npf, const ms_ifield *pif, int npif,
                 const ms_field *cf, int ncf, const ms_ifield *cif, int ncif,
                 ms_err *err)
{
    MS_TRY(check_mesh(m, path, 0, err));
    if ((long long)m->nf * 3 > INT32_MAX)
        return ms_err_set(err, MS_ERR_ARG, "%s: %d faces: Int32 offsets would overflow",
                          path, m->nf);
    size_t nv = (size_t)m->nv, nf = (size_t)m->nf;
    MS_TRY(check_fields(path, "point", nv, pf, npf, pif, npif, err));
    MS_TRY(check_fields(path, "cell", nf, cf, ncf, cif, ncif, err));
    const ms_vtp_part p = {m->nv, m->nf, 0, m->nv, 0, m->nf, m->x, m->f,
                           pf, npf, pif, npif, cf, ncf, cif, ncif};
    int ns;
    vstream *s = part_streams(&p, &ns);
    char *out = malloc(B64_CHUNK);
    if (!s || !out) {
        free(s);
        free(out);
        return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
    }
    wfile w;
    int rc = wf_open(&w, path, err);
    tbuf t = {0};
    for (int k = 0; rc == MS_OK && k <= ns && !w.failed; ++k) {
        vtp_text(&t, s, ns, k, m->nv, m->nf);
        if (t.failed)
            break;
        wf_write(&w, t.s, t.n);
        if (k == ns)
            break;
        const size_t n = s[k].cell ? nf : nv;
        b64 b = {.sink = wf_sink, .ctx = &w, .out = out, .cap = B64_CHUNK};
        b64_u64(&b, (uint64_t)n * st_size(&s[k]));
        st_put(&b, &s[k], 0, n, 0);
        b64_end(&b);
    }
    if (rc == MS_OK && t.failed) {
        errno = ENOMEM;
        wf_fail(&w);
    }
    if (rc == MS_OK)
        rc = wf_close(&w, err);
    free(t.s);
    free(out);
    free(s);
    return rc;
}

/* ---- a file written by several writers together ---- */

int ms_vtp_part_lead_size(const ms_vtp_part *p)
{
    return 4 + 3 * (p->npf + p->npif + p->ncf + p->ncif + 3);
}

void ms_vtp_part_lead(const ms_vtp_part *p, double *lead)
{
    lead[0] = p->p0;
    lead[1] = p->p1;
    lead[2] = p->f0;
    lead[3] = p->f1;
    int ns;
    vstream *s = part_streams(p, &ns);
    for (int k = 0; k < (ms_vtp_part_lead_size(p) - 4) / 3; ++k) {
        double *l = lead + 4 + 3 * k;
        l[0] = l[1] = l[2] = 0;
        if (!s || (s[k].cell ? p->f1 == p->f0 : p->p1 == p->p0))
            continue; /* (out of memory: ms_vtp_part_write fails too) */
        unsigned char first[2];
        b64 b = {.raw = first, .rawcap = 2};
        st_put(&b, &s[k], 0, 1, (size_t)(s[k].cell ? p->f0 : p->p0));
        l[0] = 1;
        l[1] = first[0];
        l[2] = first[1];
    }
    free(s);
}

/* the characters writer `me` encodes of stream k: groups g0 .. g1 - 1, from
 * byte lo of the stream to hi (its last own byte + 1) */
typedef struct st_share {
    uint64_t L, lo, hi, g0, g1;
} st_share;

static st_share share_of(const ms_vtp_part *p, const vstream *s, int first)
{
    const uint64_t sz = st_size(s), n = (uint64_t)(s->cell ? p->nf : p->nv),
                   w0 = (uint64_t)(s->cell ? p->f0 : p->p0),
                   w1 = (uint64_t)(s->cell ? p->f1 : p->p1);
    st_share h = {8 + sz * n, first ? 0 : 8 + sz * w0, 8 + sz * w1, 0, 0};
    h.g0 = (h.lo + 2) / 3;
    h.g1 = (h.hi + 2) / 3;
    if (h.g1 < h.g0)
        h.g1 = h.g0;
    return h;
}

/* where every text and stream of p begins (toff[2k]: text k, toff[2k + 1]:
 * stream k; toff[2 ns + 1] the file's size); 0 where out of memory */
static int part_layout(const ms_vtp_part *p, const vstream *s, int ns, tbuf *t, long long *toff)
{
    long long pos = 0;
    for (int k = 0; k <= ns && !t->failed; ++k) {
        vtp_text(t, s, ns, k, p->nv, p->nf);
        toff[2 * k] = pos;
        pos += (long long)t->n;
        if (k < ns) {
            toff[2 * k + 1] = pos;
            pos += 4 * (long long)((share_of(p, &s[k], 1).L + 2) / 3);
        }
    }
    toff[2 * ns + 1] = pos;
    return !t->failed;
}

long long ms_vtp_part_size(const ms_vtp_part *p)
{
    int ns;
    vstream *s = part_streams(p, &ns);
    long long *toff = malloc((size_t)(2 * ns + 2) * sizeof(long long)), size = -1;
    tbuf t = {0};
    if (s && toff && part_layout(p, s, ns, &t, toff))
        size = toff[2 * ns + 1];
    free(t.s);
    free(toff);
    free(s);
    return size;
}

int ms_vtp_part_write(const ms_vtp_part *p, const double *leads, int nw, int me,
                      ms_vtp_sink sink, void *ctx, ms_err *err)
{
    if (!p || !leads || !sink || nw < 1 || me < 0 || me >= nw)
        return ms_err_set(err, MS_ERR_ARG, "vtp part: invalid arguments");
    if (p->nv < 0 || p->nf < 0 || p->p0 < 0 || p->p0 > p->p1 || p->p1 > p->nv ||
        p->f0 < 0 || p->f0 > p->f1 || p->f1 > p->nf || (p->p1 > p->p0 && !p->x) ||
        (p->f1 > p->f0 && !p->f))
        return ms_err_set(err, MS_ERR_ARG, "vtp part: invalid ranges (points %d..%d of %d, "
                          "triangles %d..%d of %d) or arrays", p->p0, p->p1, p->nv, p->f0,
                          p->f1, p->nf);
    if ((long long)p->nf * 3 > INT32_MAX)
        return ms_err_set(err, MS_ERR_ARG, "vtp part: %d faces: Int32 offsets would overflow",
                          p->nf);
    MS_TRY(check_fields("vtp part", "point", (size_t)(p->p1 - p->p0), p->pf, p->npf, p->pif,
                        p->npif, err));
    MS_TRY(check_fields("vtp part", "cell", (size_t)(p->f1 - p->f0), p->cf, p->ncf, p->cif,
                        p->ncif, err));
    for (long long i = 0; i < 3LL * (p->f1 - p->f0); ++i)
        if (p->f[i] < 0 || p->f[i] >= p->nv)
            return ms_err_set(err, MS_ERR_ARG, "vtp part: triangle %lld has vertex %d, not "
                              "in [0, %d)", p->f0 + i / 3, p->f[i], p->nv);
    const int nl = ms_vtp_part_lead_size(p);
    for (int w = 0; w < nw; ++w) { /* the ranges tile the mesh in writer order */
        const double *l = leads + (size_t)w * nl, *prev = l - nl;
        const int ok = (w == 0 ? l[0] == 0 && l[2] == 0 : l[0] == prev[1] && l[2] == prev[3]) &&
                       l[1] >= l[0] && l[3] >= l[2] &&
                       (w < nw - 1 || (l[1] == p->nv && l[3] == p->nf)) &&
                       (w != me || (l[0] == p->p0 && l[1] == p->p1 && l[2] == p->f0 &&
                                    l[3] == p->f1));
        if (!ok)
            return ms_err_set(err, MS_ERR_ARG, "vtp part: writer %d's ranges (points "
                              "%.0f..%.0f, triangles %.0f..%.0f) do not follow on from the "
                              "ones before it", w, l[0], l[1], l[2], l[3]);
    }
    int ns;
    vstream *s = part_streams(p, &ns);
    long long *toff = malloc((size_t)(2 * ns + 2) * sizeof(long long));
    char *out = malloc(B64_CHUNK);
    tbuf t = {0};
    int rc = MS_OK;
    if (!s || !toff || !out || !part_layout(p, s, ns, &t, toff)) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "vtp part: out of memory");
        goto done;
    }
    for (int k = 0; k <= ns && rc == MS_OK; ++k) {
        if (me == 0) { /* the texts */
            vtp_text(&t, s, ns, k, p->nv, p->nf);
            if (sink(ctx, toff[2 * k], t.s, t.n) != 0) {
                rc = MS_ERR_IO;
                break;
            }
        }
        if (k == ns)
            break;
        const st_share h = share_of(p, &s[k], me == 0);
        if (h.g1 == h.g0)
            continue;
        const size_t w0 = (size_t)(s[k].cell ? p->f0 : p->p0),
                     n = (size_t)(s[k].cell ? p->f1 - p->f0 : p->p1 - p->p0);
        b64 b = {.sink = sink, .ctx = ctx, .off = toff[2 * k + 1] + 4 * (long long)h.g0,
                 .out = out, .cap = B64_CHUNK, .skip = (size_t)(3 * h.g0 - h.lo)};
        if (me == 0)
            b64_u64(&b, (h.L - 8));
        st_put(&b, &s[k], 0, n, w0);
        if (h.hi < h.L) { /* the bytes of the last group from the next writer */
            const uint64_t have = h.hi - 3 * h.g0, need = have % 3 ? 3 - have % 3 : 0;
            int w = me + 1;
            while (w < nw && leads[(size_t)w * nl + 4 + 3 * k] == 0)
                ++w;
            if (need > 0 && w == nw) {
                rc = ms_err_set(err, MS_ERR_INTERNAL, "vtp part: stream %d ends early", k);
                break;
            }
            for (uint64_t j = 0; j < need; ++j) {
                const unsigned char c =
                    (unsigned char)leads[(size_t)w * nl + 4 + 3 * k + 1 + (size_t)j];
                b64_put(&b, &c, 1);
            }
        }
        b64_end(&b);
        if (b.failed)
            rc = MS_ERR_IO;
        else if (b.total != 4 * (h.g1 - h.g0))
            rc = ms_err_set(err, MS_ERR_INTERNAL, "vtp part: stream %d: %zu characters, "
                            "expected %llu", k, b.total,
                            (unsigned long long)(4 * (h.g1 - h.g0)));
    }
    if (rc == MS_ERR_IO)
        rc = ms_err_set(err, MS_ERR_IO, "vtp part: the sink refused to write");
done:
    free(t.s);
    free(toff);
    free(out);
    free(s);
    return rc;
}


/* ======================================================================== */
/* PVD collection                                                           */
/* ======================================================================== */

/* Shortest of %.15g/%.16g/%.17g that reads back to the same double. */
static void format_time(char buf[40], double t)
{
    for (int prec = 15; prec <= 17; ++prec) {
        snprintf(buf, 40, "%.*g", prec, t);
        if (strtod(buf, NULL) == t)
            return;
    }
}

static int pvd_write(const ms_pvd *p, ms_err *err)
{
    MS_TRY(check_locale(err, p->path));
    wfile w;
    MS_TRY(wf_open(&w, p->path, err));
    wf_printf(&w, "<?xml version=\"1.0\"?>\n"
                  "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
                  "  <Collection>\n");
    for (int i = 0; i < p->n && !w.failed; ++i) {
        char tb[40];
        format_time(tb, p->time[i]);
        wf_printf(&w, "    <DataSet timestep=\"%s\" group=\"\" part=\"0\" file=\"", tb);
        xml_escaped(&w, p->file[i]);
        wf_printf(&w, "\"/>\n");
    }
    wf_printf(&w, "  </Collection>\n</VTKFile>\n");
    return wf_close(&w, err);
}

int ms_pvd_init(ms_pvd *p, const char *path, ms_err *err)
{
    static const ms_pvd empty = {0};
    if (!p)
        return ms_err_set(err, MS_ERR_ARG, "ms_pvd_init: collection is NULL");
    *p = empty;
    if (!path || !*path)
        return ms_err_set(err, MS_ERR_ARG, "ms_pvd_init: path is NULL or empty");
    p->path = dup_str(path);
    if (!p->path)
        return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
    int rc = pvd_write(p, err);
    if (rc < 0)
        ms_pvd_free(p);
    return rc;
}

int ms_pvd_add(ms_pvd *p, double time, const char *relative_file, ms_err *err)
{
    if (!p || !p->path)
        return ms_err_set(err, MS_ERR_ARG, "ms_pvd_add: collection not initialised");
    if (!isfinite(time))
        return ms_err_set(err, MS_ERR_ARG, "%s: non-finite time for '%s'", p->path,
                          relative_file && xml_text_ok(relative_file) ? relative_file : "?");
    if (!xml_text_ok(relative_file))
        return ms_err_set(err, MS_ERR_ARG, "%s: data set file name is NULL, empty or has "
                          "control characters", p->path);
    if (relative_file[0] == '/' || relative_file[0] == '\\')
        return ms_err_set(err, MS_ERR_ARG, "%s: data set file '%s' must be relative to the "
                          "collection", p->path, relative_file);
    if (p->n == p->cap) {
        if (p->cap > INT_MAX / 2)
            return ms_err_set(err, MS_ERR_NOMEM, "%s: too many entries", p->path);
        int nc = p->cap ? 2 * p->cap : 16;
        double *nt = realloc(p->time, (size_t)nc * sizeof *nt);
        if (!nt)
            return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", p->path);
        p->time = nt;
        char **nfl = realloc(p->file, (size_t)nc * sizeof *nfl);
        if (!nfl)
            return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", p->path);
        p->file = nfl;
        p->cap = nc;
    }
    char *name = dup_str(relative_file);
    if (!name)
        return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", p->path);
    p->time[p->n] = time;
    p->file[p->n] = name;
    p->n++;
    int rc = pvd_write(p, err);
    if (rc < 0) { /* roll back: the list stays as it was */
        p->n--;
        free(p->file[p->n]);
        p->file[p->n] = NULL;
    }
    return rc;
}

void ms_pvd_free(ms_pvd *p)
{
    static const ms_pvd empty = {0};
    if (!p)
        return;
    for (int i = 0; i < p->n; ++i)
        free(p->file[i]);
    free(p->file);
    free(p->time);
    free(p->path);
    *p = empty;
}

/* ======================================================================== */
/* VTP and PVD readers                                                      */
/* ======================================================================== */
/*
 * The whole file is read into memory (at most XR_MAX_FILE bytes, no NUL
 * byte) and scanned by a small XML tokenizer that knows start, end and
 * empty-element tags, attributes in single or double quotes with the five
 * predefined entities and numeric character references (ASCII only),
 * "<?...?>" declarations and "<!-- -->" comments (skipped); DOCTYPE and
 * CDATA are refused.  The element structure is checked against the VTK
 * layout (VTKFile > PolyData > Piece > PointData | CellData | Points |
 * Polys | Verts | Lines | Strips > DataArray); other elements (FieldData,
 * ...) are skipped whole, also between <PolyData> and <Piece>.  A
 * DataArray's character data is base64 in groups of four characters
 * (whitespace between characters allowed, '=' padding at the end of any
 * group, so concatenated streams decode too);
 * anything else is "truncated or corrupt base64".  Its decoded bytes are a
 * UInt64 (or UInt32 with header_type="UInt32") byte count N followed by
 * exactly N data bytes, and N must be ntuple * ncomp * element size of the
 * declared type.  Element types Float32/Float64 (read into double) and
 * Int32/Int64 (read into int, range-checked); compressed, appended and
 * ascii data and big-endian files are refused with a message.
 */

#define XR_MAX_FILE ((size_t)1 << 31) /* largest .vtp/.pvd read (2 GiB) */
#define XR_MAX_ATTR 32                /* attributes per tag */
#define XR_MAX_NCOMP 64               /* components per DataArray */
#define XR_MAX_FIELDS 4096            /* point or cell fields per file */

enum { XT_EOF, XT_START, XT_END, XT_EMPTY };

typedef struct xattr {
    const char *name, *val;
    size_t nlen, vlen;
} xattr;

typedef struct xtag {
    int kind;
    const char *name;
    size_t nlen;
    int nattr;
    xattr attr[XR_MAX_ATTR];
    const char *text; /* character data between the previous tag and this one */
    size_t tlen;
    size_t at;        /* offset of '<' (for messages) */
} xtag;

typedef struct xreader {
    const char *path;
    ms_err *err;
    char *buf;
    size_t len, pos;
} xreader;

/* "path:line: reason" as MS_ERR_PARSE, line of byte offset `at`. */
static int xr_err(const xreader *r, size_t at, const char *fmt, ...) MS_PRINTF(3, 4);
static int xr_err(const xreader *r, size_t at, const char *fmt, ...)
{
    char reason[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(reason, sizeof reason, fmt, ap);
    va_end(ap);
    long line = 1;
    for (size_t i = 0; i < at && i < r->len; ++i)
        line += r->buf[i] == '\n';
    return ms_err_set(r->err, MS_ERR_PARSE, "%s:%ld: %s", r->path, line, reason);
}

static int xr_open(xreader *r, const char *path, ms_err *err)
{
    memset(r, 0, sizeof *r);
    r->path = path;
    r->err = err;
    errno = 0;
    FILE *fp = fopen(path, "rb");
    if (!fp) {
        int e = errno;
        return ms_err_set(err, MS_ERR_IO, "%s: cannot open for reading: %s", path, errstr(e));
    }
    size_t cap = 0;
    for (;;) {
        if (r->len + LR_CHUNK + 1 > cap) {
            size_t nc = cap ? 2 * cap : (size_t)LR_CHUNK * 4;
            if (nc > XR_MAX_FILE + LR_CHUNK + 1)
                nc = XR_MAX_FILE + LR_CHUNK + 1;
            char *nb = realloc(r->buf, nc);
            if (!nb) {
                fclose(fp);
                free(r->buf);
                r->buf = NULL;
                return ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
            }
            r->buf = nb;
            cap = nc;
        }
        errno = 0;
        size_t got = fread(r->buf + r->len, 1, LR_CHUNK, fp);
        r->len += got;
        if (r->len > XR_MAX_FILE) {
            fclose(fp);
            free(r->buf);
            r->buf = NULL;
            return ms_err_set(err, MS_ERR_PARSE, "%s: file larger than %zu bytes (refusing "
                              "oversized input)", path, XR_MAX_FILE);
        }
        if (got < LR_CHUNK) {
            int e = errno, bad = ferror(fp);
            fclose(fp);
            if (bad) {
                free(r->buf);
                r->buf = NULL;
                return ms_err_set(err, MS_ERR_IO, "%s: read error: %s", path, errstr(e));
            }
            break;
        }
    }
    r->buf[r->len] = '\0';
    const char *nul = memchr(r->buf, '\0', r->len);
    if (nul) {
        int rc = xr_err(r, (size_t)(nul - r->buf), "NUL byte in an XML file (binary data?)");
        free(r->buf);
        r->buf = NULL;
        return rc;
    }
    return MS_OK;
}

static void xr_close(xreader *r)
{
    free(r->buf);
    memset(r, 0, sizeof *r);
}

static int xml_ws(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

static int xml_name_start(char c)
{
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || c == '_' || c == ':';
}

static int xml_name_char(char c)
{
    return xml_name_start(c) || (c >= '0' && c <= '9') || c == '-' || c == '.';
}

/* Printable, bounded copy of n bytes for messages. */
static const char *quote_n(const char *s, size_t n, char buf[QBUF])
{
    char tmp[QBUF];
    size_t k = n < QBUF - 1 ? n : QBUF - 1;
    memcpy(tmp, s, k);
    tmp[k] = '\0';
    quote_tok(tmp, buf);
    if (n > k && strlen(buf) + 3 < QBUF)
        strcat(buf, "...");
    return buf;
}

static int name_is(const char *s, size_t n, const char *lit)
{
    return strlen(lit) == n && memcmp(s, lit, n) == 0;
}

static int tag_is(const xtag *t, const char *lit) { return name_is(t->name, t->nlen, lit); }

static const xattr *tag_attr(const xtag *t, const char *name)
{
    for (int i = 0; i < t->nattr; ++i)
        if (name_is(t->attr[i].name, t->attr[i].nlen, name))
            return &t->attr[i];
    return NULL;
}

/* Next tag; character data before it in t->text. */
static int xr_next(xreader *r, xtag *t)
{
    char qb[QBUF], qb2[QBUF];
    memset(t, 0, sizeof *t);
    size_t text0 = r->pos;
    for (;;) {
        const char *lt = memchr(r->buf + r->pos, '<', r->len - r->pos);
        if (!lt) {
            t->kind = XT_EOF;
            t->text = r->buf + text0;
            t->tlen = r->len - text0;
            t->at = r->len;
            r->pos = r->len;
            return MS_OK;
        }
        size_t at = (size_t)(lt - r->buf);
        t->text = r->buf + text0;
        t->tlen = at - text0;
        t->at = at;
        const char *p = lt + 1;
        const char *end = r->buf + r->len;
        if (*p == '?' || (*p == '!' && p[1] == '-' && p[2] == '-')) {
            const char *close = *p == '?' ? "?>" : "-->";
            const char *q = strstr(p, close);
            if (!q)
                return xr_err(r, at, "unterminated %s", *p == '?' ? "'<?' declaration"
                                                                  : "comment");
            r->pos = (size_t)(q - r->buf) + strlen(close);
            text0 = r->pos;
            continue;
        }
        if (*p == '!')
            return xr_err(r, at, "DOCTYPE and CDATA sections are not supported");
        t->kind = XT_START;
        if (*p == '/') {
            t->kind = XT_END;
            ++p;
        }
        if (!xml_name_start(*p))
            return xr_err(r, at, "malformed tag '%s'", quote_n(lt, (size_t)(end - lt), qb));
        t->name = p;
        while (xml_name_char(*p))
            ++p;
        t->nlen = (size_t)(p - t->name);
        for (;;) {
            const char *s = p;
            while (xml_ws(*p))
                ++p;
            if (*p == '>') {
                ++p;
                break;
            }
            if (*p == '/' && p[1] == '>' && t->kind == XT_START) {
                t->kind = XT_EMPTY;
                p += 2;
                break;
            }
            if (*p == '\0')
                return xr_err(r, at, "unterminated tag <%s", quote_n(t->name, t->nlen, qb));
            if (t->kind == XT_END || p == s || !xml_name_start(*p))
                return xr_err(r, at, "malformed tag <%s%s", t->kind == XT_END ? "/" : "",
                              quote_n(t->name, t->nlen, qb));
            if (t->nattr == XR_MAX_ATTR)
                return xr_err(r, at, "more than %d attributes in <%s>", XR_MAX_ATTR,
                              quote_n(t->name, t->nlen, qb));
            xattr *a = &t->attr[t->nattr++];
            a->name = p;
            while (xml_name_char(*p))
                ++p;
            a->nlen = (size_t)(p - a->name);
            while (xml_ws(*p))
                ++p;
            if (*p != '=')
                return xr_err(r, at, "attribute '%s' of <%s> has no value",
                              quote_n(a->name, a->nlen, qb), quote_n(t->name, t->nlen, qb2));
            ++p;
            while (xml_ws(*p))
                ++p;
            char quote = *p;
            if (quote != '"' && quote != '\'')
                return xr_err(r, at, "attribute '%s' value is not quoted",
                              quote_n(a->name, a->nlen, qb));
            a->val = ++p;
            while (*p && *p != quote && *p != '<')
                ++p;
            if (*p != quote)
                return xr_err(r, at, "unterminated value of attribute '%s'",
                              quote_n(a->name, a->nlen, qb));
            a->vlen = (size_t)(p - a->val);
            ++p;
            for (int i = 0; i + 1 < t->nattr; ++i)
                if (t->attr[i].nlen == a->nlen && !memcmp(t->attr[i].name, a->name, a->nlen))
                    return xr_err(r, at, "duplicate attribute '%s'",
                                  quote_n(a->name, a->nlen, qb));
        }
        r->pos = (size_t)(p - r->buf);
        return MS_OK;
    }
}

static int text_blank(const char *s, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!xml_ws(s[i]))
            return 0;
    return 1;
}

/* Decoded copy of an attribute value (entities resolved), NUL-terminated,
 * malloc'd into *out.  Control characters are refused. */
static int attr_string(const xreader *r, const xtag *t, const xattr *a, char **out)
{
    char qb[QBUF];
    char *s = malloc(a->vlen + 1);
    if (!s)
        return ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
    size_t k = 0;
    for (size_t i = 0; i < a->vlen; ++i) {
        char c = a->val[i];
        if ((unsigned char)c < 0x20 || c == 0x7f) {
            free(s);
            return xr_err(r, t->at, "control character in attribute '%s'",
                          quote_n(a->name, a->nlen, qb));
        }
        if (c != '&') {
            s[k++] = c;
            continue;
        }
        const char *e = memchr(a->val + i, ';', a->vlen - i);
        size_t el = e ? (size_t)(e - (a->val + i)) + 1 : 0;
        const char *ent = a->val + i;
        long code = -1;
        if (el == 5 && !memcmp(ent, "&amp;", 5))
            code = '&';
        else if (el == 4 && !memcmp(ent, "&lt;", 4))
            code = '<';
        else if (el == 4 && !memcmp(ent, "&gt;", 4))
            code = '>';
        else if (el == 6 && !memcmp(ent, "&quot;", 6))
            code = '"';
        else if (el == 6 && !memcmp(ent, "&apos;", 6))
            code = '\'';
        else if (el >= 4 && el <= 8 && ent[1] == '#') {
            char num[8];
            int hex = ent[2] == 'x';
            size_t nd = el - 3 - (size_t)hex;
            memcpy(num, ent + 2 + hex, nd);
            num[nd] = '\0';
            char *endp;
            code = nd ? strtol(num, &endp, hex ? 16 : 10) : -1;
            if (nd == 0 || *endp != '\0' || num[0] == '-' || num[0] == '+')
                code = -1;
        }
        if (code < 0x20 || code > 0x7e) {
            free(s);
            return xr_err(r, t->at, "unsupported entity in attribute '%s'",
                          quote_n(a->name, a->nlen, qb));
        }
        s[k++] = (char)code;
        i += el - 1;
    }
    s[k] = '\0';
    *out = s;
    return MS_OK;
}

/* A whole integer attribute in [lo, hi]; a missing one gives dflt, or an
 * error if dflt < lo. */
static int attr_long(const xreader *r, const xtag *t, const char *name, long long lo,
                     long long hi, long long dflt, long long *v)
{
    char qb[QBUF], vb[QBUF], nb[32];
    const xattr *a = tag_attr(t, name);
    if (!a) {
        if (dflt < lo)
            return xr_err(r, t->at, "<%s> has no %s attribute", quote_n(t->name, t->nlen, qb),
                          name);
        *v = dflt;
        return MS_OK;
    }
    long long x = 0;
    int pc = NUM_BAD;
    if (a->vlen < sizeof nb) {
        memcpy(nb, a->val, a->vlen);
        nb[a->vlen] = '\0';
        pc = parse_integer(nb, &x);
    }
    if (pc != NUM_OK || x < lo || x > hi)
        return xr_err(r, t->at, "<%s> attribute %s=\"%s\" is not an integer in [%lld, %lld]",
                      quote_n(t->name, t->nlen, qb), name, quote_n(a->val, a->vlen, vb), lo, hi);
    *v = x;
    return MS_OK;
}

/* An attribute that must be absent or have exactly one of the values. */
static int attr_expect(const xreader *r, const xtag *t, const char *name, const char *want,
                       int required)
{
    char qb[QBUF], vb[QBUF];
    const xattr *a = tag_attr(t, name);
    if (!a) {
        if (required)
            return xr_err(r, t->at, "<%s> has no %s attribute (expected \"%s\")",
                          quote_n(t->name, t->nlen, qb), name, want);
        return MS_OK;
    }
    if (!name_is(a->val, a->vlen, want))
        return xr_err(r, t->at, "<%s> %s=\"%s\" is not supported (expected \"%s\")",
                      quote_n(t->name, t->nlen, qb), name, quote_n(a->val, a->vlen, vb), want);
    return MS_OK;
}

/* Skip the content of element t (a start tag) up to its end tag. */
static int xr_skip(xreader *r, const xtag *t)
{
    char qb[QBUF], qb2[QBUF];
    int depth = 1;
    xtag u;
    while (depth > 0) {
        MS_TRY(xr_next(r, &u));
        if (u.kind == XT_EOF)
            return xr_err(r, t->at, "element <%s> is not closed", quote_n(t->name, t->nlen, qb));
        if (u.kind == XT_START)
            depth++;
        else if (u.kind == XT_END)
            depth--;
    }
    if (u.nlen != t->nlen || memcmp(u.name, t->name, t->nlen) != 0)
        return xr_err(r, u.at, "</%s> closes <%s>", quote_n(u.name, u.nlen, qb),
                      quote_n(t->name, t->nlen, qb2));
    return MS_OK;
}

static int b64_value(char c)
{
    if (c >= 'A' && c <= 'Z')
        return c - 'A';
    if (c >= 'a' && c <= 'z')
        return c - 'a' + 26;
    if (c >= '0' && c <= '9')
        return c - '0' + 52;
    if (c == '+')
        return 62;
    if (c == '/')
        return 63;
    return -1;
}

/* Strict base64 decode of s[0..n) (whitespace skipped) into a new buffer. */
static int b64_decode_text(const xreader *r, size_t at, const char *what, const char *s,
                           size_t n, unsigned char **out, size_t *outlen)
{
    char qb[QBUF];
    unsigned char *d = malloc(n / 4 * 3 + 3);
    if (!d)
        return ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory decoding %s", r->path, what);
    size_t k = 0, nchar = 0;
    int q[4], nq = 0;
    char qc[4];
    for (size_t i = 0; i < n; ++i) {
        char c = s[i];
        if (xml_ws(c))
            continue;
        nchar++;
        int v = c == '=' ? 64 : b64_value(c);
        if (v < 0) {
            free(d);
            char cb[2] = {c, '\0'};
            return xr_err(r, at, "%s: invalid base64 character '%s'", what, quote_tok(cb, qb));
        }
        qc[nq] = c;
        q[nq++] = v;
        if (nq < 4)
            continue;
        nq = 0;
        int pad = (qc[3] == '=') + (qc[2] == '=');
        if (q[0] == 64 || q[1] == 64 || (qc[2] == '=' && qc[3] != '=')) {
            free(d);
            return xr_err(r, at, "%s: corrupt base64 (misplaced '=' padding)", what);
        }
        unsigned long v24 = ((unsigned long)q[0] << 18) | ((unsigned long)q[1] << 12) |
                            ((unsigned long)(q[2] & 63) << 6) | (unsigned long)(q[3] & 63);
        d[k++] = (unsigned char)(v24 >> 16);
        if (pad < 2)
            d[k++] = (unsigned char)((v24 >> 8) & 0xff);
        if (pad < 1)
            d[k++] = (unsigned char)(v24 & 0xff);
    }
    if (nq != 0) {
        free(d);
        return xr_err(r, at, "%s: truncated or corrupt base64 (%zu characters, not a multiple "
                      "of 4)", what, nchar);
    }
    *out = d;
    *outlen = k;
    return MS_OK;
}

enum { DT_F32, DT_F64, DT_I32, DT_I64 };

typedef struct xarray {
    char *name;     /* decoded Name (NULL if none) */
    int type;       /* DT_* */
    int ncomp;
    double *d;      /* float types */
    int *i;         /* integer types */
} xarray;

static void xarray_free(xarray *a)
{
    free(a->name);
    free(a->d);
    free(a->i);
    memset(a, 0, sizeof *a);
}

static uint64_t rd_le(const unsigned char *p, int nbytes)
{
    uint64_t v = 0;
    for (int b = nbytes - 1; b >= 0; --b)
        v = (v << 8) | p[b];
    return v;
}

/* Read the DataArray started by tag t with ntuple tuples, header of hsize
 * bytes, into *a.  `where` names the section for messages. */
static int xr_array(xreader *r, const xtag *t, int hsize, long long ntuple, const char *where,
                    xarray *a)
{
    char qb[QBUF], what[160];
    memset(a, 0, sizeof *a);
    const xattr *an = tag_attr(t, "Name");
    if (an)
        MS_TRY(attr_string(r, t, an, &a->name));
    snprintf(what, sizeof what, "%s DataArray '%s'", where,
             a->name ? quote_tok(a->name, qb) : "(unnamed)");
    int rc = MS_OK;
    long long nc = 1;
    const xattr *ty = tag_attr(t, "type");
    const xattr *fm = tag_attr(t, "format");
    if (!ty) {
        rc = xr_err(r, t->at, "%s has no type", what);
        goto fail;
    }
    if (name_is(ty->val, ty->vlen, "Float64"))
        a->type = DT_F64;
    else if (name_is(ty->val, ty->vlen, "Float32"))
        a->type = DT_F32;
    else if (name_is(ty->val, ty->vlen, "Int32"))
        a->type = DT_I32;
    else if (name_is(ty->val, ty->vlen, "Int64"))
        a->type = DT_I64;
    else {
        rc = xr_err(r, t->at, "%s has unsupported type \"%s\" (Float32, Float64, Int32, Int64)",
                    what, quote_n(ty->val, ty->vlen, qb));
        goto fail;
    }
    if (!fm || !name_is(fm->val, fm->vlen, "binary")) {
        rc = xr_err(r, t->at, "%s: format \"%s\" is not supported (only inline "
                    "format=\"binary\", as morphosurf writes)", what,
                    fm ? quote_n(fm->val, fm->vlen, qb) : "(none)");
        goto fail;
    }
    if ((rc = attr_long(r, t, "NumberOfComponents", 1, XR_MAX_NCOMP, 1, &nc)) < 0)
        goto fail;
    a->ncomp = (int)nc;
    if (t->kind == XT_EMPTY) {
        rc = xr_err(r, t->at, "%s has no data", what);
        goto fail;
    }
    xtag e;
    if ((rc = xr_next(r, &e)) < 0)
        goto fail;
    if (e.kind != XT_END || !tag_is(&e, "DataArray")) {
        rc = xr_err(r, e.at, "%s: expected </DataArray>%s", what,
                    e.kind == XT_EOF ? " (file truncated?)" : "");
        goto fail;
    }
    unsigned char *raw = NULL;
    size_t nraw = 0;
    if ((rc = b64_decode_text(r, t->at, what, e.text, e.tlen, &raw, &nraw)) < 0)
        goto fail;
    int esz = (a->type == DT_F64 || a->type == DT_I64) ? 8 : 4;
    uint64_t nval = (uint64_t)ntuple * (uint64_t)nc;
    uint64_t want = nval * (uint64_t)esz;
    if (nraw < (size_t)hsize) {
        free(raw);
        rc = xr_err(r, t->at, "%s: truncated data (%zu bytes, shorter than the %d-byte "
                    "header)", what, nraw, hsize);
        goto fail;
    }
    uint64_t declared = rd_le(raw, hsize);
    if (declared != nraw - (size_t)hsize) {
        free(raw);
        rc = xr_err(r, t->at, "%s: header declares %llu bytes but %zu follow (truncated or "
                    "corrupt)", what, (unsigned long long)declared, nraw - (size_t)hsize);
        goto fail;
    }
    if (declared != want) {
        free(raw);
        rc = xr_err(r, t->at, "%s: %llu bytes, expected %lld tuples x %d components x %d "
                    "bytes = %llu", what, (unsigned long long)declared, ntuple, a->ncomp, esz,
                    (unsigned long long)want);
        goto fail;
    }
    size_t n = (size_t)nval;
    const unsigned char *p = raw + hsize;
    if (a->type == DT_F32 || a->type == DT_F64) {
        a->d = malloc((n ? n : 1) * sizeof(double));
        if (!a->d) {
            free(raw);
            rc = ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
            goto fail;
        }
        for (size_t k = 0; k < n; ++k) {
            if (a->type == DT_F64) {
                uint64_t u = rd_le(p + 8 * k, 8);
                memcpy(&a->d[k], &u, 8);
            } else {
                uint32_t u = (uint32_t)rd_le(p + 4 * k, 4);
                float f;
                memcpy(&f, &u, 4);
                a->d[k] = (double)f;
            }
        }
    } else {
        a->i = malloc((n ? n : 1) * sizeof(int));
        if (!a->i) {
            free(raw);
            rc = ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
            goto fail;
        }
        for (size_t k = 0; k < n; ++k) {
            int64_t v;
            if (a->type == DT_I32)
                v = (int32_t)(uint32_t)rd_le(p + 4 * k, 4);
            else
                v = (int64_t)rd_le(p + 8 * k, 8);
            if (v < INT_MIN || v > INT_MAX) {
                free(raw);
                rc = xr_err(r, t->at, "%s: value %lld at index %zu does not fit a 32-bit int",
                            what, (long long)v, k);
                goto fail;
            }
            a->i[k] = (int)v;
        }
    }
    free(raw);
    return MS_OK;
fail:
    xarray_free(a);
    return rc;
}

static void vtp_fields_free(ms_vtp_field *f, int n)
{
    for (int i = 0; i < n; ++i) {
        free(f[i].name);
        free(f[i].data);
        free(f[i].idata);
    }
    free(f);
}

void ms_vtp_free(ms_vtp *v)
{
    static const ms_vtp empty = {0};
    if (!v)
        return;
    ms_mesh_free(&v->mesh);
    vtp_fields_free(v->pf, v->npf);
    vtp_fields_free(v->cf, v->ncf);
    free(v->path);
    *v = empty;
}

/* The DataArrays of a PointData/CellData section t into *list. */
static int xr_field_section(xreader *r, const xtag *t, int hsize, long long ntuple,
                            ms_vtp_field **list, int *n)
{
    char qb[QBUF], qb2[QBUF];
    const char *where = tag_is(t, "PointData") ? "point" : "cell";
    if (*n > 0)
        return xr_err(r, t->at, "second <%s> section", quote_n(t->name, t->nlen, qb));
    int cap = 0;
    for (;;) {
        xtag u;
        MS_TRY(xr_next(r, &u));
        if (u.kind == XT_EOF)
            return xr_err(r, t->at, "<%s> is not closed", quote_n(t->name, t->nlen, qb));
        if (!text_blank(u.text, u.tlen))
            return xr_err(r, u.at, "unexpected text in <%s>", quote_n(t->name, t->nlen, qb));
        if (u.kind == XT_END) {
            if (u.nlen != t->nlen || memcmp(u.name, t->name, t->nlen))
                return xr_err(r, u.at, "</%s> closes <%s>", quote_n(u.name, u.nlen, qb),
                              quote_n(t->name, t->nlen, qb2));
            return MS_OK;
        }
        if (!tag_is(&u, "DataArray")) {
            if (u.kind == XT_START)
                MS_TRY(xr_skip(r, &u));
            continue;
        }
        xarray a;
        MS_TRY(xr_array(r, &u, hsize, ntuple, where, &a));
        if (!a.name || !*a.name) {
            xarray_free(&a);
            return xr_err(r, u.at, "%s field without a Name", where);
        }
        for (int i = 0; i < *n; ++i)
            if (!strcmp((*list)[i].name, a.name)) {
                int rc = xr_err(r, u.at, "duplicate %s field '%s'", where, quote_tok(a.name, qb));
                xarray_free(&a);
                return rc;
            }
        if (*n == cap) {
            if (cap >= XR_MAX_FIELDS) {
                xarray_free(&a);
                return xr_err(r, u.at, "more than %d %s fields", XR_MAX_FIELDS, where);
            }
            int nc = cap ? 2 * cap : 8;
            ms_vtp_field *nl = realloc(*list, (size_t)nc * sizeof *nl);
            if (!nl) {
                xarray_free(&a);
                return ms_err_set(r->err, MS_ERR_NOMEM, "%s: out of memory", r->path);
            }
            *list = nl;
            cap = nc;
        }
        ms_vtp_field *f = &(*list)[(*n)++];
        f->name = a.name;
        f->ncomp = a.ncomp;
        f->is_int = a.i != NULL;
        f->data = a.d;
        f->idata = a.i;
    }
}

/* Expect the next tag to be a start (or, with allow_empty, an empty) tag
 * named `name`, only blank text before it. */
static int xr_expect_start(xreader *r, xtag *t, const char *name)
{
    char qb[QBUF];
    MS_TRY(xr_next(r, t));
    if (!text_blank(t->text, t->tlen))
        return xr_err(r, t->at, "unexpected text before <%s>", name);
    if (t->kind == XT_EOF)
        return xr_err(r, t->at, "missing <%s> (file truncated?)", name);
    if (t->kind != XT_START || !tag_is(t, name))
        return xr_err(r, t->at, "expected <%s>, found <%s%s>", name,
                      t->kind == XT_END ? "/" : "", quote_n(t->name, t->nlen, qb));
    return MS_OK;
}

/* As xr_expect_start, but elements before it (FieldData, ...) are skipped
 * whole, as VTK allows between <PolyData> and <Piece>. */
static int xr_expect_start_skip(xreader *r, xtag *t, const char *name)
{
    char qb[QBUF];
    for (;;) {
        MS_TRY(xr_next(r, t));
        if (!text_blank(t->text, t->tlen))
            return xr_err(r, t->at, "unexpected text before <%s>", name);
        if (t->kind == XT_EOF)
            return xr_err(r, t->at, "missing <%s> (file truncated?)", name);
        if (t->kind == XT_START && tag_is(t, name))
            return MS_OK;
        if (t->kind == XT_START) {
            MS_TRY(xr_skip(r, t));
            continue;
        }
        if (t->kind == XT_EMPTY && !tag_is(t, name))
            continue;
        return xr_err(r, t->at, "expected <%s>, found <%s%s>", name,
                      t->kind == XT_END ? "/" : "", quote_n(t->name, t->nlen, qb));
    }
}

static int xr_expect_end(xreader *r, const char *name)
{
    char qb[QBUF];
    xtag t;
    for (;;) {
        MS_TRY(xr_next(r, &t));
        if (t.kind == XT_EOF)
            return xr_err(r, t.at, "missing </%s> (file truncated?)", name);
        if (t.kind == XT_START && !tag_is(&t, name) && !tag_is(&t, "Piece")) {
            MS_TRY(xr_skip(r, &t)); /* e.g. FieldData */
            continue;
        }
        if (t.kind == XT_EMPTY && !tag_is(&t, "Piece"))
            continue;
        if (t.kind != XT_END || !tag_is(&t, name))
            return xr_err(r, t.at, "expected </%s>, found <%s%s>%s", name,
                          t.kind == XT_END ? "/" : "", quote_n(t.name, t.nlen, qb),
                          tag_is(&t, "Piece") ? " (only one Piece is supported)" : "");
        return MS_OK;
    }
}

/* The VTKFile start tag: type, byte order, header type (-> hsize). */
static int xr_vtkfile(xreader *r, const char *type, int *hsize)
{
    char qb[QBUF];
    xtag t;
    MS_TRY(xr_expect_start(r, &t, "VTKFile"));
    MS_TRY(attr_expect(r, &t, "type", type, 1));
    if (tag_attr(&t, "compressor"))
        return xr_err(r, t.at, "compressed data (compressor attribute) is not supported");
    MS_TRY(attr_expect(r, &t, "byte_order", "LittleEndian", 0));
    if (hsize) {
        const xattr *h = tag_attr(&t, "header_type");
        if (!h || name_is(h->val, h->vlen, "UInt32"))
            *hsize = 4;
        else if (name_is(h->val, h->vlen, "UInt64"))
            *hsize = 8;
        else
            return xr_err(r, t.at, "header_type=\"%s\" is not supported (UInt32 or UInt64)",
                          quote_n(h->val, h->vlen, qb));
    }
    return MS_OK;
}

/* Triangles from Polys connectivity and offsets. */
static int vtp_triangles(xreader *r, size_t at, const xarray *conn, const xarray *offs,
                         long long nf, long long nv, ms_mesh *m)
{
    if (!conn->i || !offs->i)
        return xr_err(r, at, "<Polys> needs integer 'connectivity' and 'offsets' arrays");
    if (conn->ncomp != 1 || offs->ncomp != 1)
        return xr_err(r, at, "<Polys> arrays must have one component");
    long long prev = 0;
    for (long long i = 0; i < nf; ++i) {
        long long o = offs->i[i];
        if (o - prev != 3)
            return xr_err(r, at, "polygon %lld has %lld vertices: only triangles are supported",
                          i, o - prev);
        prev = o;
    }
    for (long long k = 0; k < 3 * nf; ++k) {
        int v = conn->i[k];
        if (v < 0 || v >= nv)
            return xr_err(r, at, "triangle %lld has vertex index %d out of range [0, %lld]",
                          k / 3, v, nv - 1);
        m->f[k] = v;
    }
    return MS_OK;
}

/* The DataArrays of a <Points> or <Polys> section t: Points needs one
 * Float array of nv tuples x 3, Polys 'connectivity' (3 nf) and 'offsets'
 * (nf) integer arrays. */
static int xr_geometry_section(xreader *r, const xtag *t, int hsize, long long nv,
                               long long nf, xarray *pts, xarray *conn, xarray *offs)
{
    char qb[QBUF];
    int is_pts = tag_is(t, "Points");
    const char *sec = is_pts ? "Points" : "Polys";
    for (;;) {
        xtag u;
        MS_TRY(xr_next(r, &u));
        if (u.kind == XT_EOF)
            return xr_err(r, t->at, "<%s> is not closed (file truncated?)", sec);
        if (!text_blank(u.text, u.tlen))
            return xr_err(r, u.at, "unexpected text in <%s>", sec);
        if (u.kind == XT_END) {
            if (!tag_is(&u, sec))
                return xr_err(r, u.at, "</%s> closes <%s>", quote_n(u.name, u.nlen, qb), sec);
            return MS_OK;
        }
        if (!tag_is(&u, "DataArray")) {
            if (u.kind == XT_START)
                MS_TRY(xr_skip(r, &u));
            continue;
        }
        const xattr *an = tag_attr(&u, "Name");
        xarray *dst;
        long long n;
        if (is_pts) {
            dst = pts;
            n = nv;
        } else if (an && name_is(an->val, an->vlen, "connectivity")) {
            dst = conn;
            n = 3 * nf;
        } else if (an && name_is(an->val, an->vlen, "offsets")) {
            dst = offs;
            n = nf;
        } else {
            return xr_err(r, u.at, "<Polys> DataArray '%s' is neither connectivity nor offsets",
                          an ? quote_n(an->val, an->vlen, qb) : "(unnamed)");
        }
        if (dst->d || dst->i)
            return xr_err(r, u.at, "second %s DataArray%s%s in <%s>", is_pts ? "points" : "",
                          is_pts ? "" : " ", is_pts ? "" : quote_n(an->val, an->vlen, qb), sec);
        MS_TRY(xr_array(r, &u, hsize, n, sec, dst));
        if (is_pts && (dst->ncomp != 3 || !dst->d))
            return xr_err(r, u.at, "<Points> must be a Float array with 3 components "
                          "(found %d components of an %s type)", dst->ncomp,
                          dst->d ? "float" : "integer");
    }
}

int ms_vtp_read(const char *path, ms_vtp *out, ms_err *err)
{
    static const ms_vtp empty = {0};
    char qb[QBUF];
    if (!out)
        return ms_err_set(err, MS_ERR_ARG, "ms_vtp_read: output is NULL");
    *out = empty;
    if (!path)
        return ms_err_set(err, MS_ERR_ARG, "ms_vtp_read: path is NULL");
    xreader r;
    MS_TRY(xr_open(&r, path, err));
    ms_vtp v = empty;
    xarray pts = {0}, conn = {0}, offs = {0};
    int hsize = 8, rc;
    long long nv = 0, nf = 0, zero = 0;
    size_t piece_at = 0;
    xtag t;
    if ((rc = xr_vtkfile(&r, "PolyData", &hsize)) < 0 ||
        (rc = xr_expect_start(&r, &t, "PolyData")) < 0 ||
        (rc = xr_expect_start_skip(&r, &t, "Piece")) < 0)
        goto done;
    piece_at = t.at;
    if ((rc = attr_long(&r, &t, "NumberOfPoints", 0, MS_MESHIO_MAX_COUNT, -1, &nv)) < 0 ||
        (rc = attr_long(&r, &t, "NumberOfPolys", 0, MS_MESHIO_MAX_COUNT, 0, &nf)) < 0)
        goto done;
    static const char *const other[3] = {"NumberOfVerts", "NumberOfLines", "NumberOfStrips"};
    for (int k = 0; k < 3; ++k) {
        if ((rc = attr_long(&r, &t, other[k], 0, LLONG_MAX, 0, &zero)) < 0)
            goto done;
        if (zero != 0) {
            rc = xr_err(&r, t.at, "%s=\"%lld\": only triangle surfaces (Polys) are supported",
                        other[k], zero);
            goto done;
        }
    }
    for (;;) {
        if ((rc = xr_next(&r, &t)) < 0)
            goto done;
        if (t.kind == XT_EOF) {
            rc = xr_err(&r, t.at, "missing </Piece> (file truncated?)");
            goto done;
        }
        if (!text_blank(t.text, t.tlen)) {
            rc = xr_err(&r, t.at, "unexpected text in <Piece>");
            goto done;
        }
        if (t.kind == XT_END) {
            if (!tag_is(&t, "Piece")) {
                rc = xr_err(&r, t.at, "</%s> closes <Piece>", quote_n(t.name, t.nlen, qb));
                goto done;
            }
            break;
        }
        if (t.kind == XT_EMPTY)
            continue; /* an empty section, e.g. <CellData/> */
        if (tag_is(&t, "PointData"))
            rc = xr_field_section(&r, &t, hsize, nv, &v.pf, &v.npf);
        else if (tag_is(&t, "CellData"))
            rc = xr_field_section(&r, &t, hsize, nf, &v.cf, &v.ncf);
        else if (tag_is(&t, "Points") || tag_is(&t, "Polys"))
            rc = xr_geometry_section(&r, &t, hsize, nv, nf, &pts, &conn, &offs);
        else
            rc = xr_skip(&r, &t); /* Verts, Lines, Strips (declared empty), unknown */
        if (rc < 0)
            goto done;
    }
    if ((rc = xr_expect_end(&r, "PolyData")) < 0 || (rc = xr_expect_end(&r, "VTKFile")) < 0)
        goto done;
    if ((rc = xr_next(&r, &t)) < 0)
        goto done;
    if (t.kind != XT_EOF || !text_blank(t.text, t.tlen)) {
        rc = xr_err(&r, t.at, "content after </VTKFile>");
        goto done;
    }
    if (!pts.d && nv > 0) {
        rc = xr_err(&r, piece_at, "no <Points> array (NumberOfPoints=\"%lld\")", nv);
        goto done;
    }
    if (nf > 0 && (!conn.i || !offs.i)) {
        rc = xr_err(&r, piece_at, "NumberOfPolys=\"%lld\" but <Polys> lacks %s", nf,
                    !conn.i ? "its connectivity array" : "its offsets array");
        goto done;
    }
    for (long long k = 0; k < 3 * nv; ++k)
        if (!isfinite(pts.d[k])) {
            rc = xr_err(&r, piece_at, "point %lld has a non-finite coordinate", k / 3);
            goto done;
        }
    if (ms_mesh_alloc(&v.mesh, (int)nv, (int)nf) < 0) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory for %lld points, %lld triangles",
                        path, nv, nf);
        goto done;
    }
    if (nv > 0)
        memcpy(v.mesh.x, pts.d, (size_t)nv * 3 * sizeof(double));
    if (nf > 0 && (rc = vtp_triangles(&r, piece_at, &conn, &offs, nf, nv, &v.mesh)) < 0)
        goto done;
    if (!(v.path = dup_str(path))) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
        goto done;
    }
    rc = MS_OK;
done:
    xarray_free(&pts);
    xarray_free(&conn);
    xarray_free(&offs);
    xr_close(&r);
    if (rc < 0) {
        ms_vtp_free(&v);
        return rc;
    }
    *out = v;
    return MS_OK;
}

const ms_vtp_field *ms_vtp_find(const ms_vtp *v, int cell, const char *name)
{
    if (!v || !name)
        return NULL;
    const ms_vtp_field *f = cell ? v->cf : v->pf;
    int n = cell ? v->ncf : v->npf;
    for (int i = 0; i < n; ++i)
        if (!strcmp(f[i].name, name))
            return &f[i];
    return NULL;
}

int ms_vtp_require(const ms_vtp *v, int cell, const char *name, int is_int, int ncomp,
                   const ms_vtp_field **out, ms_err *err)
{
    char qb[QBUF];
    const char *file = v && v->path ? v->path : "(vtp)";
    const char *where = cell ? "cell" : "point";
    const ms_vtp_field *f = ms_vtp_find(v, cell, name);
    if (out)
        *out = NULL;
    if (!name)
        return ms_err_set(err, MS_ERR_ARG, "%s: field name is NULL", file);
    if (!f)
        return ms_err_set(err, MS_ERR_PARSE, "%s: no %s field '%s' (%s, %d component%s)", file,
                          where, quote_tok(name, qb), is_int ? "integer" : "Float", ncomp,
                          ncomp == 1 ? "" : "s");
    if (f->is_int != is_int || f->ncomp != ncomp)
        return ms_err_set(err, MS_ERR_PARSE, "%s: %s field '%s' is %s with %d component%s, "
                          "expected %s with %d", file, where, quote_tok(name, qb),
                          f->is_int ? "integer" : "Float", f->ncomp, f->ncomp == 1 ? "" : "s",
                          is_int ? "integer" : "Float", ncomp);
    if (out)
        *out = f;
    return MS_OK;
}

int ms_pvd_read(const char *path, ms_pvd *p, ms_err *err)
{
    static const ms_pvd empty = {0};
    char qb[QBUF];
    if (!p)
        return ms_err_set(err, MS_ERR_ARG, "ms_pvd_read: collection is NULL");
    *p = empty;
    if (!path)
        return ms_err_set(err, MS_ERR_ARG, "ms_pvd_read: path is NULL");
    MS_TRY(check_locale(err, path));
    xreader r;
    MS_TRY(xr_open(&r, path, err));
    ms_pvd q = empty;
    int rc;
    xtag t;
    char *tstr = NULL, *fstr = NULL;
    if ((rc = xr_vtkfile(&r, "Collection", NULL)) < 0 ||
        (rc = xr_expect_start(&r, &t, "Collection")) < 0)
        goto done;
    for (;;) {
        if ((rc = xr_next(&r, &t)) < 0)
            goto done;
        if (t.kind == XT_EOF) {
            rc = xr_err(&r, t.at, "missing </Collection> (file truncated?)");
            goto done;
        }
        if (!text_blank(t.text, t.tlen)) {
            rc = xr_err(&r, t.at, "unexpected text in <Collection>");
            goto done;
        }
        if (t.kind == XT_END) {
            if (!tag_is(&t, "Collection")) {
                rc = xr_err(&r, t.at, "</%s> closes <Collection>", quote_n(t.name, t.nlen, qb));
                goto done;
            }
            break;
        }
        if (!tag_is(&t, "DataSet")) {
            if (t.kind == XT_START && (rc = xr_skip(&r, &t)) < 0)
                goto done;
            continue;
        }
        if (t.kind == XT_START && (rc = xr_skip(&r, &t)) < 0)
            goto done;
        const xattr *at = tag_attr(&t, "timestep"), *af = tag_attr(&t, "file");
        if (!at || !af) {
            rc = xr_err(&r, t.at, "<DataSet> without a %s attribute", at ? "file" : "timestep");
            goto done;
        }
        if ((rc = attr_string(&r, &t, at, &tstr)) < 0 || (rc = attr_string(&r, &t, af, &fstr)) < 0)
            goto done;
        double time = 0;
        if (parse_real(tstr, &time) != NUM_OK) {
            rc = xr_err(&r, t.at, "<DataSet> timestep \"%s\" is not a finite number",
                        quote_tok(tstr, qb));
            goto done;
        }
        if (!*fstr) {
            rc = xr_err(&r, t.at, "<DataSet> with an empty file name");
            goto done;
        }
        if (q.n == q.cap) {
            if (q.cap >= MS_MESHIO_MAX_COUNT) {
                rc = xr_err(&r, t.at, "more than %d data sets", MS_MESHIO_MAX_COUNT);
                goto done;
            }
            int nc = q.cap ? 2 * q.cap : 16;
            double *nt = realloc(q.time, (size_t)nc * sizeof *nt);
            if (nt)
                q.time = nt;
            char **nfl = nt ? realloc(q.file, (size_t)nc * sizeof *nfl) : NULL;
            if (!nt || !nfl) {
                rc = ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
                goto done;
            }
            q.file = nfl;
            q.cap = nc;
        }
        q.time[q.n] = time;
        q.file[q.n++] = fstr;
        fstr = NULL;
        free(tstr);
        tstr = NULL;
    }
    if ((rc = xr_expect_end(&r, "VTKFile")) < 0)
        goto done;
    if ((rc = xr_next(&r, &t)) < 0)
        goto done;
    if (t.kind != XT_EOF || !text_blank(t.text, t.tlen)) {
        rc = xr_err(&r, t.at, "content after </VTKFile>");
        goto done;
    }
    if (!(q.path = dup_str(path))) {
        rc = ms_err_set(err, MS_ERR_NOMEM, "%s: out of memory", path);
        goto done;
    }
    rc = MS_OK;
done:
    free(tstr);
    free(fstr);
    xr_close(&r);
    if (rc < 0) {
        ms_pvd_free(&q);
        return rc;
    }
    *p = q;
    return MS_OK;
}
