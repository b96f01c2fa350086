/*
 * Tests of the mesh file I/O module (src/meshio.c).
 *
 *  - OFF and PLY round trips of an icosphere (level 2, radius 1.5) give
 *    bit-identical arrays ("%.17g" + strtod is exact), and the read-back
 *    mesh passes ms_mesh_validate; ms_mesh_read dispatches on extension.
 *  - Hand-written good files (comments, CRLF, colours, extra PLY
 *    properties and elements) read to the expected tetrahedron; an open
 *    mesh reads fine but fails validation.
 *  - Every malformed case gives the expected status, a message of the form
 *    "<path>:<line>: ..." with the expected line, and an empty mesh; the
 *    messages are printed with ms_test_note so the log shows them.
 *  - VTP: structural checks and an independent base64 decode of every
 *    DataArray, compared bit for bit (a NaN included).
 *  - VTP written in parts (ms_vtp_part): 200 splits of the points and
 *    triangles over 1 to 41 writers (even, random, empty and one-point
 *    writers) assemble to ms_vtp_write's file byte for byte, each byte
 *    written once; ranges that do not tile the mesh are refused, a
 *    failing sink is MS_ERR_IO; through ms_par_file (one rank, pwrite) the
 *    same bytes, and a missing folder refused with ENOENT.
 *  - PVD: after each of 3 adds the collection is complete, with k DataSet
 *    lines and exact timesteps.
 *  - Writes into a missing directory, and writes that hit a file-size limit
 *    (RLIMIT_FSIZE, standing in for a full disk), give MS_ERR_IO and leave
 *    no temporary file and the old target intact.
 * Temporary files live in a mkdtemp directory under /tmp, removed at the
 * end.
 */
#ifndef _XOPEN_SOURCE
#define _XOPEN_SOURCE 700
#endif

#include <dirent.h>
#include <errno.h>
#include <locale.h>
#include <math.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <unistd.h>

#include "harness.h"
#include "meshio.h"
#include "morphosurf.h"
#include "par.h"

static char g_dir[64];

/* Path of a file in the temporary directory (rotating static buffers). */
static const char *tp(const char *name)
{
    static char buf[8][512];
    static int k;
    char *b = buf[k++ & 7];
    snprintf(b, sizeof buf[0], "%s/%s", g_dir, name);
    return b;
}

static void write_bytes(const char *path, const char *data, size_t len)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) {
        ms_test_fail(__FILE__, __LINE__, "cannot create %s", path);
        return;
    }
    if (len && fwrite(data, 1, len, fp) != len)
        ms_test_fail(__FILE__, __LINE__, "cannot write %s", path);
    fclose(fp);
}

/* Whole file as a NUL-terminated string (NULL if missing). */
static char *slurp(const char *path, size_t *len)
{
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return NULL;
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    char *s = malloc((size_t)n + 1);
    if (s && fread(s, 1, (size_t)n, fp) != (size_t)n) {
        free(s);
        s = NULL;
    }
    if (s)
        s[n] = '\0';
    if (len)
        *len = (size_t)n;
    fclose(fp);
    return s;
}

static int file_exists(const char *path)
{
    FILE *fp = fopen(path, "rb");
    if (fp)
        fclose(fp);
    return fp != NULL;
}

static int count_substr(const char *s, const char *needle)
{
    int n = 0;
    for (const char *p = strstr(s, needle); p; p = strstr(p + 1, needle))
        n++;
    return n;
}

static int same_mesh(const ms_mesh *a, const ms_mesh *b)
{
    return a->nv == b->nv && a->nf == b->nf &&
           memcmp(a->x, b->x, (size_t)a->nv * 3 * sizeof(double)) == 0 &&
           memcmp(a->f, b->f, (size_t)a->nf * 3 * sizeof(int)) == 0;
}

/* ---- reference tetrahedron ------------------------------------------- */
static const double tet_x[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
static const int tet_f[12] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};

static int is_tet(const ms_mesh *m)
{
    ms_mesh ref = {4, 4, (double *)(uintptr_t)tet_x, (int *)(uintptr_t)tet_f};
    return same_mesh(m, &ref);
}

/* ---- round trips ------------------------------------------------------- */

static void test_roundtrip_off_ply(void)
{
    ms_err err = {0};
    ms_mesh ico = {0}, back = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&ico, 2, 1.5, &err), MS_OK);
    CHECK_INT_EQ(ico.nv, 162);
    CHECK_INT_EQ(ico.nf, 320);

    const char *names[] = {"ico.off", "ico.ply", "ico2.OFF", "ico2.PLY"};
    for (int k = 0; k < 4; ++k) {
        const char *p = tp(names[k]);
        int rc = (k % 2 == 0) ? ms_mesh_write_off(p, &ico, &err)
                              : ms_mesh_write_ply(p, &ico, &err);
        CHECK_INT_EQ(rc, MS_OK);
        if (rc)
            ms_test_note("write: %s", err.msg);
        CHECK(!file_exists(tp(k % 2 == 0 ? "ico.off.tmp" : "ico.ply.tmp")));
        rc = k < 2 ? ((k == 0) ? ms_mesh_read_off(p, &back, &err)
                               : ms_mesh_read_ply(p, &back, &err))
                   : ms_mesh_read(p, &back, &err);
        CHECK_INT_EQ(rc, MS_OK);
        if (rc)
            ms_test_note("read: %s", err.msg);
        CHECK(same_mesh(&ico, &back));
        CHECK_INT_EQ(ms_mesh_validate(&back, &err), MS_OK);
        ms_mesh_free(&back);
    }

    /* overwrite an existing file: still exact */
    ico.x[0] = 0.1 + 0.2;
    CHECK_INT_EQ(ms_mesh_write_off(tp("ico.off"), &ico, &err), MS_OK);
    CHECK_INT_EQ(ms_mesh_read(tp("ico.off"), &back, &err), MS_OK);
    CHECK(same_mesh(&ico, &back));
    ms_mesh_free(&back);

    /* dispatch refuses unknown extensions */
    CHECK_INT_EQ(ms_mesh_read(tp("ico.stl"), &back, &err), MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    CHECK_INT_EQ(ms_mesh_read(tp("noext"), &back, &err), MS_ERR_ARG);
    CHECK(back.nv == 0 && back.x == NULL && back.f == NULL);

    /* writers refuse what the readers would refuse */
    double keep = ico.x[4];
    ico.x[4] = NAN;
    CHECK_INT_EQ(ms_mesh_write_off(tp("nan.off"), &ico, &err), MS_ERR_NUMERIC);
    ms_test_note("%s", err.msg);
    CHECK_INT_EQ(ms_mesh_write_ply(tp("nan.ply"), &ico, &err), MS_ERR_NUMERIC);
    ico.x[4] = keep;
    int keepf = ico.f[7];
    ico.f[7] = ico.nv;
    CHECK_INT_EQ(ms_mesh_write_ply(tp("bad.ply"), &ico, &err), MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    ico.f[7] = keepf;
    CHECK(!file_exists(tp("nan.off")) && !file_exists(tp("bad.ply")));

    /* an icosphere with one triangle removed is a well-formed file of an
     * open surface: it reads fine and fails validation */
    CHECK_INT_EQ(ms_mesh_validate(&ico, &err), MS_OK);
    ico.nf--;
    CHECK_INT_EQ(ms_mesh_write_ply(tp("open.ply"), &ico, &err), MS_OK);
    CHECK_INT_EQ(ms_mesh_read(tp("open.ply"), &back, &err), MS_OK);
    CHECK(same_mesh(&ico, &back));
    CHECK_INT_EQ(ms_mesh_validate(&back, &err), MS_ERR_MESH);
    ms_test_note("open icosphere: %s", err.msg);
    ico.nf++;
    ms_mesh_free(&back);
    ms_mesh_free(&ico);
}

/* ---- good hand-written files ----------------------------------------- */

static const char tet_off[] = "OFF\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
                              "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

static void test_good_files(void)
{
    static const char *const good_off[] = {
        tet_off,
        /* comments, blank lines, CRLF, counts on the header line, face
         * colours, trailing comment, no final newline */
        "# a tetrahedron\r\nOFF 4 4 6 # counts here\r\n\r\n  0 0 0\r\n1.0 0 0 # v1\r\n"
        "0 1e0 0\r\n0 0 +1\r\n# faces\r\n3 0 2 1 255 0 0\r\n3 0 1 3 0.5 0.5 0.5 1\r\n"
        "3 0 3 2 7\r\n3\t1\t2\t3\r\n\r\n# end\r\n   \r\n# really",
        /* header keyword omitted */
        "4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3",
    };
    static const char *const good_ply[] = {
        "ply\nformat ascii 1.0\ncomment tet\nelement vertex 4\nproperty float x\n"
        "property float y\nproperty float z\nelement face 4\n"
        "property list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n",
        /* other elements before and after, extra vertex and face
         * properties (scalar and list), vertex_index, CRLF */
        "ply\r\nformat ascii 1.0\r\nobj_info made by hand\r\nelement material 2\r\n"
        "property uchar red\r\nproperty list uchar float coeffs\r\n"
        "element vertex 4\r\nproperty double nx\r\nproperty double x\r\n"
        "property float32 y\r\nproperty double z\r\nproperty uint8 alpha\r\n"
        "element face 4\r\nproperty uchar flags\r\nproperty list uint8 int32 vertex_index\r\n"
        "property list uchar float texcoord\r\nelement edge 2\r\nproperty int vertex1\r\n"
        "property int vertex2\r\nend_header\r\n"
        "255 3 1 2 3\r\n0 0\r\n"
        "0.5 0 0 0 255\r\n-1 1 0 0 0\r\n0 0 1 0 1\r\n1e300 0 0 1 2\r\n"
        "1 3 0 2 1 0\r\n0 3 0 1 3 2 0.5 0.5\r\n0 3 0 3 2 0\r\n0 3 1 2 3 1 nan\r\n"
        "0 1\r\n\r\n2 3\r\n",
        /* face element before the vertex element; integer coordinates */
        "ply\nformat ascii 1.0\nelement face 4\nproperty list uchar uint vertex_indices\n"
        "element vertex 4\nproperty short x\nproperty int y\nproperty uchar z\nend_header\n"
        "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n",
    };
    ms_err err = {0};
    ms_mesh m = {0};
    for (size_t i = 0; i < sizeof good_off / sizeof good_off[0]; ++i) {
        write_bytes(tp("good.off"), good_off[i], strlen(good_off[i]));
        int rc = ms_mesh_read_off(tp("good.off"), &m, &err);
        CHECK_INT_EQ(rc, MS_OK);
        if (rc)
            ms_test_note("good OFF %zu: %s", i, err.msg);
        CHECK(is_tet(&m));
        CHECK_INT_EQ(ms_mesh_validate(&m, &err), MS_OK);
        ms_mesh_free(&m);
    }
    for (size_t i = 0; i < sizeof good_ply / sizeof good_ply[0]; ++i) {
        write_bytes(tp("good.ply"), good_ply[i], strlen(good_ply[i]));
        int rc = ms_mesh_read_ply(tp("good.ply"), &m, &err);
        CHECK_INT_EQ(rc, MS_OK);
        if (rc)
            ms_test_note("good PLY %zu: %s", i, err.msg);
        CHECK(is_tet(&m));
        CHECK_INT_EQ(ms_mesh_validate(&m, &err), MS_OK);
        ms_mesh_free(&m);
    }

    /* an open surface (tetrahedron minus one face) reads fine but is not a
     * valid closed mesh: validation is the caller's job */
    const char open_off[] = "OFF\n4 3 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n";
    write_bytes(tp("open.off"), open_off, strlen(open_off));
    CHECK_INT_EQ(ms_mesh_read_off(tp("open.off"), &m, &err), MS_OK);
    CHECK_INT_EQ(m.nf, 3);
    CHECK_INT_EQ(ms_mesh_validate(&m, &err), MS_ERR_MESH);
    ms_test_note("open mesh: %s", err.msg);
    ms_mesh_free(&m);
}

/* ---- malformed input ------------------------------------------------- */

typedef struct bad_case {
    const char *what;
    const char *text;
    size_t len; /* 0: strlen(text) */
    int code;
    int line;
    const char *needle;
} bad_case;

#define V4 "0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
#define F4 "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"

static const bad_case bad_off[] = {
    {"empty file", "", 0, MS_ERR_PARSE, 1, "empty file"},
    {"only comments", "# nothing\n\n", 0, MS_ERR_PARSE, 2, "empty file"},
    {"COFF", "COFF\n4 4 6\n0 0 0 1 1 1 1\n", 0, MS_ERR_PARSE, 1, "unsupported OFF variant"},
    {"NOFF", "NOFF\n4 4 6\n", 0, MS_ERR_PARSE, 1, "unsupported OFF variant"},
    {"binary", "OFF BINARY\n", 0, MS_ERR_PARSE, 1, "binary OFF"},
    {"wrong keyword", "PLY\n4 4 6\n", 0, MS_ERR_PARSE, 1, "not an OFF file"},
    {"no counts", "OFF\n", 0, MS_ERR_PARSE, 1, "unexpected end of file"},
    {"two counts", "OFF\n4 4\n" V4 F4, 0, MS_ERR_PARSE, 2, "expected 3 counts"},
    {"negative count", "OFF\n-4 4 6\n" V4 F4, 0, MS_ERR_PARSE, 2, "negative vertex count"},
    {"negative faces", "OFF\n4 -1 6\n" V4 F4, 0, MS_ERR_PARSE, 2, "negative face count"},
    {"oversized", "OFF\n60000000 4 6\n" V4, 0, MS_ERR_PARSE, 2, "oversized"},
    {"overflowing count", "OFF\n4 99999999999999999999999 6\n", 0, MS_ERR_PARSE, 2,
     "oversized"},
    {"non-integer count", "OFF\n4.0 4 6\n" V4 F4, 0, MS_ERR_PARSE, 2, "invalid vertex count"},
    {"zero faces", "OFF\n4 0 0\n" V4, 0, MS_ERR_PARSE, 2, "no faces"},
    {"negative edges", "OFF\n4 4 -6\n" V4 F4, 0, MS_ERR_PARSE, 2, "edge count"},
    {"truncated vertices", "OFF\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n", 0, MS_ERR_PARSE, 5,
     "expected 4 vertices, got 3"},
    {"truncated faces", "OFF\n4 4 6\n" V4 "3 0 2 1\n3 0 1 3\n3 0 3 2\n", 0, MS_ERR_PARSE, 9,
     "expected 4 faces, got 3"},
    {"non-numeric coordinate", "OFF\n4 4 6\n0 0 0\n1 x 0\n0 1 0\n0 0 1\n" F4, 0,
     MS_ERR_PARSE, 4, "invalid number 'x'"},
    {"trailing garbage in number", "OFF\n4 4 6\n0 0 0\n1 0 0\n0 1.5q 0\n0 0 1\n" F4, 0,
     MS_ERR_PARSE, 5, "invalid number"},
    {"NaN coordinate", "OFF\n4 4 6\n0 0 0\n1 0 0\n0 nan 0\n0 0 1\n" F4, 0, MS_ERR_PARSE, 5,
     "non-finite"},
    {"Inf coordinate", "OFF\n4 4 6\n0 0 0\n1 0 0\n0 1 0\n0 0 -inf\n" F4, 0, MS_ERR_PARSE, 6,
     "non-finite"},
    {"overflowing coordinate", "OFF\n4 4 6\n1e400 0 0\n1 0 0\n0 1 0\n0 0 1\n" F4, 0,
     MS_ERR_PARSE, 3, "out-of-range"},
    {"4 coordinates", "OFF\n4 4 6\n0 0 0 1\n1 0 0\n0 1 0\n0 0 1\n" F4, 0, MS_ERR_PARSE, 3,
     "expected 3 vertex coordinates, got 4"},
    {"2 coordinates", "OFF\n4 4 6\n0 0 0\n1 0\n0 1 0\n0 0 1\n" F4, 0, MS_ERR_PARSE, 4,
     "expected 3 vertex coordinates, got 2"},
    {"index out of range", "OFF\n4 4 6\n" V4 "3 0 2 1\n3 0 1 4\n3 0 3 2\n3 1 2 3\n", 0,
     MS_ERR_PARSE, 8, "vertex index 4 out of range [0, 3]"},
    {"negative index", "OFF\n4 4 6\n" V4 "3 0 -1 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n", 0,
     MS_ERR_PARSE, 7, "out of range"},
    {"non-integer index", "OFF\n4 4 6\n" V4 "3 0 2 1\n3 0 1 3\n3 0 3.0 2\n3 1 2 3\n", 0,
     MS_ERR_PARSE, 9, "invalid vertex index"},
    {"quad", "OFF\n4 1 4\n" V4 "4 0 1 2 3\n", 0, MS_ERR_PARSE, 7,
     "only triangles are supported"},
    {"2 indices", "OFF\n4 4 6\n" V4 "3 0 2\n3 0 1 3\n3 0 3 2\n3 1 2 3\n", 0, MS_ERR_PARSE, 7,
     "expected 3 vertex indices, got 2"},
    {"too many face values", "OFF\n4 4 6\n" V4 "3 0 2 1 1 1 1 1 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n",
     0, MS_ERR_PARSE, 7, "too many values"},
    {"junk face colour", "OFF\n4 4 6\n" V4 "3 0 2 1 red\n3 0 1 3\n3 0 3 2\n3 1 2 3\n", 0,
     MS_ERR_PARSE, 7, "colour"},
    {"trailing junk", "OFF\n4 4 6\n" V4 F4 "\n# fine\njunk\n", 0, MS_ERR_PARSE, 13,
     "unexpected data after the last face"},
    {"more faces than declared", "OFF\n4 3 6\n" V4 F4, 0, MS_ERR_PARSE, 10,
     "unexpected data after the last face"},
    {"NUL byte", "OFF\n4 4 6\n0 0\0 0\n", 17, MS_ERR_PARSE, 3, "NUL byte"},
    /* a huge but allowed count with no data must fail as truncated, without
     * allocating for the declared size first */
    {"huge count, no data", "OFF\n49999999 49999999 0\n0 0 0\n", 0, MS_ERR_PARSE, 3,
     "expected 49999999 vertices, got 1"},
};

#define PH "ply\nformat ascii 1.0\ncomment t\nelement vertex 4\nproperty float x\n" \
           "property float y\nproperty float z\nelement face 4\n"                   \
           "property list uchar int vertex_indices\nend_header\n"

static const bad_case bad_ply[] = {
    {"empty file", "", 0, MS_ERR_PARSE, 1, "empty file"},
    {"no magic", "plyx\nformat ascii 1.0\n", 0, MS_ERR_PARSE, 1, "not a PLY file"},
    {"binary", "ply\nformat binary_little_endian 1.0\nelement vertex 4\n", 0, MS_ERR_PARSE, 2,
     "binary PLY"},
    {"big-endian binary", "ply\nformat binary_big_endian 1.0\n", 0, MS_ERR_PARSE, 2,
     "binary PLY"},
    {"version", "ply\nformat ascii 2.0\n", 0, MS_ERR_PARSE, 2, "version"},
    {"no end_header", "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n", 0,
     MS_ERR_PARSE, 4, "no 'end_header'"},
    {"unknown keyword", "ply\nformat ascii 1.0\nelemnt vertex 4\n", 0, MS_ERR_PARSE, 3,
     "unknown PLY header keyword"},
    {"property before element", "ply\nformat ascii 1.0\nproperty float x\n", 0, MS_ERR_PARSE,
     3, "before any 'element'"},
    {"unknown type", "ply\nformat ascii 1.0\nelement vertex 4\nproperty float128 x\n", 0,
     MS_ERR_PARSE, 4, "unknown property type"},
    {"negative count", "ply\nformat ascii 1.0\nelement vertex -4\n", 0, MS_ERR_PARSE, 3,
     "negative"},
    {"oversized", "ply\nformat ascii 1.0\nelement vertex 4\nelement face 70000000\n", 0,
     MS_ERR_PARSE, 4, "oversized"},
    {"missing z",
     "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
     "element face 4\nproperty list uchar int vertex_indices\nend_header\n",
     0, MS_ERR_PARSE, 8, "no property 'z'"},
    {"indices not a list",
     "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
     "property float z\nelement face 4\nproperty int vertex_indices\n",
     0, MS_ERR_PARSE, 8, "must be a list"},
    {"no face element",
     "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
     "property float z\nend_header\n" V4,
     0, MS_ERR_PARSE, 7, "no 'element face'"},
    {"non-numeric coordinate", PH "0 0 0\n1 a 0\n0 1 0\n0 0 1\n" F4, 0, MS_ERR_PARSE, 12,
     "invalid float value 'a'"},
    {"NaN coordinate", PH "0 0 0\n1 0 0\n0 1 NaN\n0 0 1\n" F4, 0, MS_ERR_PARSE, 13,
     "non-finite"},
    {"too many values", PH "0 0 0 7\n1 0 0\n0 1 0\n0 0 1\n" F4, 0, MS_ERR_PARSE, 11,
     "too many values"},
    {"too few values", PH "0 0 0\n1 0\n0 1 0\n0 0 1\n" F4, 0, MS_ERR_PARSE, 12,
     "too few values"},
    {"truncated", PH V4 "3 0 2 1\n3 0 1 3\n3 0 3 2\n", 0, MS_ERR_PARSE, 17,
     "expected 4 'face' elements, got 3"},
    {"quad", PH V4 "3 0 2 1\n4 0 1 3 2\n3 0 3 2\n3 1 2 3\n", 0, MS_ERR_PARSE, 16,
     "only triangles are supported"},
    {"2 indices", PH V4 "3 0 2 1\n3 0 1 3\n3 0 3\n3 1 2 3\n", 0, MS_ERR_PARSE, 17,
     "expected 3 vertex indices, got 2"},
    {"index out of range", PH V4 "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 33\n", 0, MS_ERR_PARSE, 18,
     "out of range"},
    {"uchar count out of range", PH V4 "300 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n", 0,
     MS_ERR_PARSE, 15, "out of range for uchar"},
    {"trailing junk", PH V4 F4 "junk\n", 0, MS_ERR_PARSE, 19, "after the last element"},
};

static void run_bad(const bad_case *cases, size_t n, const char *fname)
{
    ms_err err;
    for (size_t i = 0; i < n; ++i) {
        const bad_case *c = &cases[i];
        const char *p = tp(fname);
        write_bytes(p, c->text, c->len ? c->len : strlen(c->text));
        ms_mesh m = {1, 1, NULL, NULL}; /* must come back empty */
        memset(&err, 0, sizeof err);
        int rc = ms_mesh_read(p, &m, &err);
        ms_test_note("%-26s -> %s", c->what, err.msg);
        char where[600];
        snprintf(where, sizeof where, "%s:%d: ", p, c->line);
        if (rc != c->code || err.code != c->code || !strstr(err.msg, where) ||
            !strstr(err.msg, c->needle))
            ms_test_fail(__FILE__, __LINE__, "case '%s': rc %d (want %d), message '%s' "
                         "(want '%s' and '%s')", c->what, rc, c->code, err.msg, where,
                         c->needle);
        CHECK(m.nv == 0 && m.nf == 0 && m.x == NULL && m.f == NULL);
        ms_mesh_free(&m);
    }
}

static void test_bad_off(void) { run_bad(bad_off, sizeof bad_off / sizeof bad_off[0], "bad.off"); }
static void test_bad_ply(void) { run_bad(bad_ply, sizeof bad_ply / sizeof bad_ply[0], "bad.ply"); }

static void test_long_line(void)
{
    size_t n = ((size_t)1 << 20) + 100;
    char *text = malloc(n + 16);
    memcpy(text, "OFF\n", 4);
    memset(text + 4, '7', n);
    memcpy(text + 4 + n, "\n", 2);
    write_bytes(tp("long.off"), text, 4 + n + 1);
    free(text);
    ms_err err = {0};
    ms_mesh m = {0};
    CHECK_INT_EQ(ms_mesh_read(tp("long.off"), &m, &err), MS_ERR_PARSE);
    ms_test_note("%s", err.msg);
    CHECK(strstr(err.msg, "long.off:2: line longer than") != NULL);
    CHECK(m.x == NULL);
}

/* Under a locale with a decimal comma the text formats refuse to run. */
static void test_locale(void)
{
    static const char *const names[] = {"de_DE.UTF-8", "de_DE.utf8", "fr_FR.UTF-8",
                                        "de_DE", "fr_FR"};
    const char *got = NULL;
    for (size_t i = 0; i < sizeof names / sizeof names[0] && !got; ++i)
        got = setlocale(LC_NUMERIC, names[i]);
    if (!got || strcmp(localeconv()->decimal_point, ",") != 0) {
        setlocale(LC_NUMERIC, "C");
        ms_test_note("no decimal-comma locale installed; skipped");
        return;
    }
    ms_err err = {0};
    ms_mesh m = {0}, tet = {4, 4, (double *)(uintptr_t)tet_x, (int *)(uintptr_t)tet_f};
    CHECK_INT_EQ(ms_mesh_write_off(tp("loc.off"), &tet, &err), MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    write_bytes(tp("loc.off"), tet_off, strlen(tet_off));
    CHECK_INT_EQ(ms_mesh_read(tp("loc.off"), &m, &err), MS_ERR_ARG);
    setlocale(LC_NUMERIC, "C");
    CHECK_INT_EQ(ms_mesh_read(tp("loc.off"), &m, &err), MS_OK);
    ms_mesh_free(&m);
}

static void test_missing_and_unwritable(void)
{
    ms_err err = {0};
    ms_mesh m = {0};
    CHECK_INT_EQ(ms_mesh_read_off(tp("does-not-exist.off"), &m, &err), MS_ERR_IO);
    ms_test_note("%s", err.msg);
    CHECK(strstr(err.msg, tp("does-not-exist.off")) != NULL);
    CHECK(strstr(err.msg, strerror(ENOENT)) != NULL);
    CHECK_INT_EQ(ms_mesh_read(tp("does-not-exist.ply"), &m, &err), MS_ERR_IO);

    ms_mesh tet = {4, 4, (double *)(uintptr_t)tet_x, (int *)(uintptr_t)tet_f};
    const char *p = tp("no-such-dir/out.off");
    CHECK_INT_EQ(ms_mesh_write_off(p, &tet, &err), MS_ERR_IO);
    ms_test_note("%s", err.msg);
    CHECK(strstr(err.msg, p) != NULL);
    CHECK_INT_EQ(ms_mesh_write_ply(tp("no-such-dir/out.ply"), &tet, &err), MS_ERR_IO);
    CHECK_INT_EQ(ms_vtp_write(tp("no-such-dir/out.vtp"), &tet, NULL, 0, NULL, 0, NULL, 0,
                              NULL, 0, &err), MS_ERR_IO);
    ms_pvd pvd;
    CHECK_INT_EQ(ms_pvd_init(&pvd, tp("no-such-dir/out.pvd"), &err), MS_ERR_IO);
    ms_test_note("%s", err.msg);
    CHECK(pvd.path == NULL && pvd.n == 0);
    ms_pvd_free(&pvd);
}

/* A file-size limit makes write(2) fail with EFBIG, as a full disk fails
 * with ENOSPC: the writer must report it and keep the old file. */
static void test_write_failure(void)
{
    ms_err err = {0};
    ms_mesh ico = {0}, tet = {4, 4, (double *)(uintptr_t)tet_x, (int *)(uintptr_t)tet_f};
    CHECK_INT_EQ(ms_mesh_icosphere(&ico, 2, 1.5, &err), MS_OK);
    const char *p = tp("full.off");
    CHECK_INT_EQ(ms_mesh_write_off(p, &tet, &err), MS_OK);
    size_t len0 = 0;
    char *before = slurp(p, &len0);

    struct rlimit old, lim;
    CHECK_INT_EQ(getrlimit(RLIMIT_FSIZE, &old), 0);
    void (*oldsig)(int) = signal(SIGXFSZ, SIG_IGN);
    fflush(stdout);
    lim = old;
    lim.rlim_cur = 4096;
    int have_limit = setrlimit(RLIMIT_FSIZE, &lim) == 0;
    int rc_off = ms_mesh_write_off(p, &ico, &err);
    ms_err e_off = err;
    int rc_ply = ms_mesh_write_ply(tp("full.ply"), &ico, &err);
    ms_err e_ply = err;
    int rc_vtp = ms_vtp_write(tp("full.vtp"), &ico, NULL, 0, NULL, 0, NULL, 0, NULL, 0, &err);
    ms_err e_vtp = err;
    if (have_limit)
        setrlimit(RLIMIT_FSIZE, &old);
    signal(SIGXFSZ, oldsig);

    if (!have_limit) {
        ms_test_note("setrlimit(RLIMIT_FSIZE) unavailable; skipped");
    } else {
        CHECK_INT_EQ(rc_off, MS_ERR_IO);
        CHECK_INT_EQ(rc_ply, MS_ERR_IO);
        CHECK_INT_EQ(rc_vtp, MS_ERR_IO);
        ms_test_note("OFF: %s", e_off.msg);
        ms_test_note("PLY: %s", e_ply.msg);
        ms_test_note("VTP: %s", e_vtp.msg);
        CHECK(strstr(e_off.msg, p) != NULL);
        CHECK(!file_exists(tp("full.off.tmp")));
        CHECK(!file_exists(tp("full.ply.tmp")) && !file_exists(tp("full.ply")));
        CHECK(!file_exists(tp("full.vtp.tmp")) && !file_exists(tp("full.vtp")));
        size_t len1 = 0;
        char *after = slurp(p, &len1);
        CHECK(after && before && len0 == len1 && memcmp(before, after, len0) == 0);
        free(after);
    }
    free(before);
    ms_mesh_free(&ico);
}

/* ---- VTP ----------------------------------------------------------------- */

static int b64val(char c)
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

/* Decode base64 text [s, e) into a malloc'd buffer; NULL on bad input. */
static unsigned char *b64_decode(const char *s, const char *e, size_t *n)
{
    size_t len = (size_t)(e - s);
    if (len % 4)
        return NULL;
    unsigned char *out = malloc(len / 4 * 3 + 1);
    size_t k = 0;
    for (size_t i = 0; i < len; i += 4) {
        int v[4], pad = 0;
        for (size_t j = 0; j < 4; ++j) {
            if (s[i + j] == '=' && i + 4 == len && j >= 2) {
                v[j] = 0;
                pad++;
            } else if ((v[j] = b64val(s[i + j])) < 0 || pad) {
                free(out);
                return NULL;
            }
        }
        unsigned long w = ((unsigned long)v[0] << 18) | ((unsigned long)v[1] << 12) |
                          ((unsigned long)v[2] << 6) | (unsigned long)v[3];
        out[k++] = (unsigned char)(w >> 16);
        if (pad < 2)
            out[k++] = (unsigned char)(w >> 8);
        if (pad < 1)
            out[k++] = (unsigned char)w;
    }
    *n = k;
    return out;
}

static uint64_t le64(const unsigned char *p)
{
    uint64_t v = 0;
    for (int i = 7; i >= 0; --i)
        v = (v << 8) | p[i];
    return v;
}

/* Find <DataArray ... Name="name" ...>, check type and components, decode
 * and return the payload (header checked against nbytes). */
static unsigned char *vtp_array(const char *xml, const char *name, const char *type,
                                int ncomp, size_t nbytes)
{
    char key[128];
    snprintf(key, sizeof key, "Name=\"%s\"", name);
    const char *p = strstr(xml, key);
    if (!p) {
        ms_test_fail(__FILE__, __LINE__, "DataArray %s missing", name);
        return NULL;
    }
    const char *open = p;
    while (open > xml && strncmp(open, "<DataArray", 10) != 0)
        --open;
    const char *gt = strchr(p, '>');
    const char *end = gt ? strstr(gt, "</DataArray>") : NULL;
    if (!gt || !end) {
        ms_test_fail(__FILE__, __LINE__, "DataArray %s malformed", name);
        return NULL;
    }
    char tattr[64], cattr[64];
    snprintf(tattr, sizeof tattr, "type=\"%s\"", type);
    snprintf(cattr, sizeof cattr, "NumberOfComponents=\"%d\"", ncomp);
    size_t hlen = (size_t)(gt - open);
    char *head = malloc(hlen + 1);
    memcpy(head, open, hlen);
    head[hlen] = '\0';
    CHECK(strstr(head, tattr) != NULL);
    CHECK(strstr(head, "format=\"binary\"") != NULL);
    if (ncomp > 0)
        CHECK(strstr(head, cattr) != NULL);
    free(head);
    size_t n = 0;
    unsigned char *raw = b64_decode(gt + 1, end, &n);
    if (!raw) {
        ms_test_fail(__FILE__, __LINE__, "DataArray %s: bad base64", name);
        return NULL;
    }
    CHECK_INT_EQ(n, nbytes + 8);
    CHECK_INT_EQ(le64(raw), nbytes);
    if (n != nbytes + 8) {
        free(raw);
        return NULL;
    }
    return raw;
}

static int same_f64(const unsigned char *raw, const double *v, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        uint64_t a = le64(raw + 8 + 8 * i), b;
        memcpy(&b, &v[i], 8);
        if (a != b)
            return 0;
    }
    return 1;
}

static int same_i32(const unsigned char *raw, const int *v, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        const unsigned char *q = raw + 8 + 4 * i;
        uint32_t a = (uint32_t)q[0] | (uint32_t)q[1] << 8 | (uint32_t)q[2] << 16 |
                     (uint32_t)q[3] << 24;
        if ((int32_t)a != v[i])
            return 0;
    }
    return 1;
}

static void test_vtp(void)
{
    ms_err err = {0};
    ms_mesh ico = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&ico, 2, 1.5, &err), MS_OK);
    size_t nv = (size_t)ico.nv, nf = (size_t)ico.nf;
    double *phi = malloc(nv * sizeof *phi), *nrm = malloc(3 * nv * sizeof *nrm);
    double *fa = malloc(nf * sizeof *fa);
    int *vid = malloc(nv * sizeof *vid), *fid = malloc(nf * sizeof *fid);
    int *offs = malloc(nf * sizeof *offs);
    for (size_t i = 0; i < nv; ++i) {
        phi[i] = ico.x[3 * i] + 2 * ico.x[3 * i + 1] + 1.0 / 3.0;
        for (size_t k = 0; k < 3; ++k)
            nrm[3 * i + k] = ico.x[3 * i + k] / 1.5;
        vid[i] = (int)i - 50;
    }
    phi[0] = NAN; /* written and read back bit for bit */
    for (size_t i = 0; i < nf; ++i) {
        fa[i] = 0.1 * (double)i;
        fid[i] = (int)(i % 7);
        offs[i] = 3 * (int)(i + 1);
    }
    ms_field pf[2] = {{"phi", 1, phi}, {"normal", 3, nrm}};
    ms_ifield pif[1] = {{"vertex_id", vid}};
    ms_field cf[1] = {{"a<b&\"c\"", 1, fa}};
    ms_ifield cif[1] = {{"cell_id", fid}};
    const char *p = tp("ico.vtp");
    CHECK_INT_EQ(ms_vtp_write(p, &ico, pf, 2, pif, 1, cf, 1, cif, 1, &err), MS_OK);
    CHECK(!file_exists(tp("ico.vtp.tmp")));
    char *xml = slurp(p, NULL);
    CHECK(xml != NULL);
    if (xml) {
        CHECK(strncmp(xml, "<?xml version=\"1.0\"?>", 21) == 0);
        CHECK(strstr(xml, "<VTKFile type=\"PolyData\"") != NULL);
        CHECK(strstr(xml, "header_type=\"UInt64\"") != NULL);
        CHECK(strstr(xml, "byte_order=\"LittleEndian\"") != NULL);
        CHECK(strstr(xml, "NumberOfPoints=\"162\"") != NULL);
        CHECK(strstr(xml, "NumberOfPolys=\"320\"") != NULL);
        CHECK(strstr(xml, "Name=\"a&lt;b&amp;&quot;c&quot;\"") != NULL);
        CHECK(strstr(xml, "</VTKFile>") != NULL);
        CHECK_INT_EQ(count_substr(xml, "<DataArray"), 8);
        CHECK_INT_EQ(count_substr(xml, "</DataArray>"), 8);
        unsigned char *r;
        if ((r = vtp_array(xml, "Points", "Float64", 3, 3 * nv * 8)))
            CHECK(same_f64(r, ico.x, 3 * nv));
        free(r);
        if ((r = vtp_array(xml, "phi", "Float64", 1, nv * 8)))
            CHECK(same_f64(r, phi, nv));
        free(r);
        if ((r = vtp_array(xml, "normal", "Float64", 3, 3 * nv * 8)))
            CHECK(same_f64(r, nrm, 3 * nv));
        free(r);
        if ((r = vtp_array(xml, "vertex_id", "Int32", 1, nv * 4)))
            CHECK(same_i32(r, vid, nv));
        free(r);
        if ((r = vtp_array(xml, "a&lt;b&amp;&quot;c&quot;", "Float64", 1, nf * 8)))
            CHECK(same_f64(r, fa, nf));
        free(r);
        if ((r = vtp_array(xml, "cell_id", "Int32", 1, nf * 4)))
            CHECK(same_i32(r, fid, nf));
        free(r);
        if ((r = vtp_array(xml, "connectivity", "Int32", 0, 3 * nf * 4)))
            CHECK(same_i32(r, ico.f, 3 * nf));
        free(r);
        if ((r = vtp_array(xml, "offsets", "Int32", 0, nf * 4)))
            CHECK(same_i32(r, offs, nf));
        free(r);
        /* point data precede cell data, which precede points and polys */
        const char *pd = strstr(xml, "<PointData>"), *cd = strstr(xml, "<CellData>");
        const char *pts = strstr(xml, "<Points>"), *pol = strstr(xml, "<Polys>");
        CHECK(pd && cd && pts && pol && pd < cd && cd < pts && pts < pol);
    }
    free(xml);

    /* a mesh without fields is fine too */
    CHECK_INT_EQ(ms_vtp_write(tp("bare.vtp"), &ico, NULL, 0, NULL, 0, NULL, 0, NULL, 0, &err),
                 MS_OK);
    /* bad field lists are refused before anything is written */
    ms_field dup[2] = {{"phi", 1, phi}, {"phi", 3, nrm}};
    CHECK_INT_EQ(ms_vtp_write(tp("dup.vtp"), &ico, dup, 2, NULL, 0, NULL, 0, NULL, 0, &err),
                 MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    ms_ifield dup2[1] = {{"phi", vid}};
    CHECK_INT_EQ(ms_vtp_write(tp("dup.vtp"), &ico, pf, 1, dup2, 1, NULL, 0, NULL, 0, &err),
                 MS_ERR_ARG);
    ms_field zero[1] = {{"z", 0, phi}};
    CHECK_INT_EQ(ms_vtp_write(tp("dup.vtp"), &ico, NULL, 0, NULL, 0, zero, 1, NULL, 0, &err),
                 MS_ERR_ARG);
    ms_field noname[1] = {{"", 1, phi}};
    CHECK_INT_EQ(ms_vtp_write(tp("dup.vtp"), &ico, noname, 1, NULL, 0, NULL, 0, NULL, 0, &err),
                 MS_ERR_ARG);
    ms_field ctrl[1] = {{"a\nb", 1, phi}};
    CHECK_INT_EQ(ms_vtp_write(tp("dup.vtp"), &ico, ctrl, 1, NULL, 0, NULL, 0, NULL, 0, &err),
                 MS_ERR_ARG);
    CHECK(!file_exists(tp("dup.vtp")));

    free(phi);
    free(nrm);
    free(fa);
    free(vid);
    free(fid);
    free(offs);
    ms_mesh_free(&ico);
}

/* ---- PVD ----------------------------------------------------------------- */

/* a file assembled from the writers' pieces, each byte counted */
typedef struct assembly {
    char *file;
    unsigned char *cover;
    size_t len;
    int bad;
} assembly;

static int assembly_sink(void *ctx, long long off, const char *buf, size_t n)
{
    assembly *a = ctx;
    if (off < 0 || (size_t)off + n > a->len || n > (1u << 20)) {
        a->bad = 1;
        return 1;
    }
    memcpy(a->file + off, buf, n);
    for (size_t i = 0; i < n; ++i)
        a->cover[(size_t)off + i]++;
    return 0;
}

/* The writers' pieces of one split (points at pcut[0..nw], triangles at
 * fcut[0..nw]) assembled: every byte of the file exactly once, and the
 * bytes of ms_vtp_write's file (want, wlen).  Returns 1 where they are. */
static int parts_assemble(const ms_mesh *m, const double *phi, const double *nrm, int ncn,
                          const int *vid, const double *fa, const int *fid, const int *pcut,
                          const int *fcut, int nw, const char *want, size_t wlen)
{
    ms_err err = {0};
    ms_vtp_part *pt = calloc((size_t)nw, sizeof *pt);
    ms_field (*pf)[2] = calloc((size_t)nw, sizeof *pf), (*cf)[1] = calloc((size_t)nw, sizeof *cf);
    ms_ifield (*pif)[1] = calloc((size_t)nw, sizeof *pif), (*cif)[1] = calloc((size_t)nw, sizeof *cif);
    int ok = pt && pf && cf && pif && cif, nl = 0;
    for (int w = 0; ok && w < nw; ++w) {
        const int p0 = pcut[w], f0 = fcut[w];
        pf[w][0] = (ms_field){"phi", 1, phi + p0};
        pf[w][1] = (ms_field){"normal", ncn, nrm + (size_t)ncn * (size_t)p0};
        pif[w][0] = (ms_ifield){"vertex_id", vid + p0};
        cf[w][0] = (ms_field){"a<b&\"c\"", 1, fa + f0};
        cif[w][0] = (ms_ifield){"cell_id", fid + f0};
        pt[w] = (ms_vtp_part){m->nv, m->nf, p0, pcut[w + 1], f0, fcut[w + 1], m->x + 3 * p0,
                              m->f + 3 * f0, pf[w], 2, pif[w], 1, cf[w], 1, cif[w], 1};
        nl = ms_vtp_part_lead_size(&pt[w]);
        ok = ms_vtp_part_size(&pt[w]) == (long long)wlen;
    }
    double *leads = ok ? malloc((size_t)nw * (size_t)nl * sizeof(double)) : NULL;
    assembly a = {calloc(wlen + 1, 1), calloc(wlen + 1, 1), wlen, 0};
    ok = ok && leads && a.cover && a.file;
    for (int w = 0; ok && w < nw; ++w)
        ms_vtp_part_lead(&pt[w], leads + (size_t)w * (size_t)nl);
    for (int w = 0; ok && w < nw; ++w)
        if (ms_vtp_part_write(&pt[w], leads, nw, w, assembly_sink, &a, &err) != MS_OK) {
            ms_test_note("writer %d of %d: %s", w, nw, err.msg);
            ok = 0;
        }
    for (size_t i = 0; ok && i < wlen; ++i)
        ok = a.cover[i] == 1;
    ok = ok && !a.bad && memcmp(a.file, want, wlen) == 0;
    free(leads);
    free(a.cover);
    free(a.file);
    free(pt);
    free(pf);
    free(cf);
    free(pif);
    free(cif);
    return ok;
}

/* ms_vtp_part: writers that split the points and the triangles between
 * them give ms_vtp_write's file byte for byte, for every kind of split:
 * even, one writer, empty writers, one-point writers, random cuts (every
 * cut position mod 3 against the base64 groups); ranges that do not tile
 * are refused. */
static void test_vtp_parts(void)
{
    ms_err err = {0};
    ms_mesh ico = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&ico, 2, 1.5, &err), MS_OK);
    const int nv = ico.nv, nf = ico.nf;
    double *phi = malloc((size_t)nv * sizeof *phi), *nrm = malloc(3 * (size_t)nv * sizeof *nrm);
    double *fa = malloc((size_t)nf * sizeof *fa);
    int *vid = malloc((size_t)nv * sizeof *vid), *fid = malloc((size_t)nf * sizeof *fid);
    for (int i = 0; i < nv; ++i) {
        phi[i] = ico.x[3 * i] / 3.0 - i;
        for (int k = 0; k < 3; ++k)
            nrm[3 * i + k] = sin(i + 0.1 * k);
        vid[i] = 7 * i - 300;
    }
    phi[5] = NAN;
    for (int i = 0; i < nf; ++i) {
        fa[i] = 1.0 / (i + 1);
        fid[i] = -i;
    }
    ms_field pf[2] = {{"phi", 1, phi}, {"normal", 3, nrm}};
    ms_ifield pif[1] = {{"vertex_id", vid}};
    ms_field cf[1] = {{"a<b&\"c\"", 1, fa}};
    ms_ifield cif[1] = {{"cell_id", fid}};
    CHECK_INT_EQ(ms_vtp_write(tp("whole.vtp"), &ico, pf, 2, pif, 1, cf, 1, cif, 1, &err), MS_OK);
    size_t wlen = 0;
    char *want = slurp(tp("whole.vtp"), &wlen);
    CHECK(want != NULL);
    int pcut[42], fcut[42], splits = 0, good = 0;
    unsigned long long seed = 12345;
    for (int trial = 0; want && trial < 200; ++trial) {
        const int nw = trial < 6 ? (int[]){1, 2, 3, 4, 8, 40}[trial] : 1 + trial % 41;
        for (int w = 0; w <= nw; ++w) { /* even, then random cuts */
            pcut[w] = (int)((long long)nv * w / nw);
            fcut[w] = (int)((long long)nf * w / nw);
        }
        if (trial >= 6) {
            for (int w = 1; w < nw; ++w) {
                seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
                pcut[w] = (int)((seed >> 33) % (unsigned long long)(nv + 1));
                fcut[w] = (int)((seed >> 13) % (unsigned long long)(nf + 1));
                if (trial % 5 == 0) { /* clustered: empty and one-point writers */
                    pcut[w] = (int)((seed >> 33) % 4);
                    fcut[w] = nf - (int)((seed >> 13) % 3);
                }
            }
            for (int a = 1; a < nw; ++a) /* ascending */
                for (int b = a + 1; b < nw; ++b) {
                    if (pcut[b] < pcut[a]) { int t = pcut[a]; pcut[a] = pcut[b]; pcut[b] = t; }
                    if (fcut[b] < fcut[a]) { int t = fcut[a]; fcut[a] = fcut[b]; fcut[b] = t; }
                }
        }
        splits++;
        good += parts_assemble(&ico, phi, nrm, 3, vid, fa, fid, pcut, fcut, nw, want, wlen);
    }
    ms_test_note("%d of %d splits (1 to 41 writers) give the file byte for byte", good, splits);
    CHECK_INT_EQ(good, splits);
    free(want);

    /* streams of several 1 MiB pieces: a field of 60 components on a
     * level-5 sphere (10242 points, 6.6 MB of base64) */
    ms_mesh big = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&big, 5, 1.0, &err), MS_OK);
    const int bv = big.nv, bf = big.nf;
    double *bphi = malloc((size_t)bv * sizeof(double)), *bwide = malloc((size_t)bv * 60 * sizeof(double)),
           *bfa = malloc((size_t)bf * sizeof(double));
    int *bvid = malloc((size_t)bv * sizeof(int)), *bfid = malloc((size_t)bf * sizeof(int));
    for (int i = 0; i < bv; ++i) {
        bphi[i] = i * 0.5;
        bvid[i] = -i;
        for (int k = 0; k < 60; ++k)
            bwide[60 * i + k] = cos(i * 61.0 + k);
    }
    for (int i = 0; i < bf; ++i) {
        bfa[i] = i;
        bfid[i] = i ^ 5;
    }
    ms_field bpf[2] = {{"phi", 1, bphi}, {"normal", 60, bwide}};
    ms_ifield bpif[1] = {{"vertex_id", bvid}};
    ms_field bcf[1] = {{"a<b&\"c\"", 1, bfa}};
    ms_ifield bcif[1] = {{"cell_id", bfid}};
    CHECK_INT_EQ(ms_vtp_write(tp("big.vtp"), &big, bpf, 2, bpif, 1, bcf, 1, bcif, 1, &err), MS_OK);
    want = slurp(tp("big.vtp"), &wlen);
    int bgood = 0;
    for (int nw = 1; want && nw <= 3; ++nw) {
        for (int w = 0; w <= nw; ++w) {
            pcut[w] = (int)((long long)bv * w / nw);
            fcut[w] = (int)((long long)bf * w / nw);
        }
        bgood += parts_assemble(&big, bphi, bwide, 60, bvid, bfa, bfid, pcut, fcut, nw, want, wlen);
    }
    ms_test_note("a %zu-byte file in 1 MiB pieces: %d of 3 splits byte for byte", wlen, bgood);
    CHECK_INT_EQ(bgood, 3);
    CHECK(wlen > 5u << 20);
    free(bphi);
    free(bwide);
    free(bfa);
    free(bvid);
    free(bfid);
    ms_mesh_free(&big);

    /* ranges that do not tile the mesh are refused */
    ms_vtp_part a = {nv, nf, 0, 10, 0, 20, ico.x, ico.f, pf, 2, pif, 1, cf, 1, cif, 1};
    ms_vtp_part b = a;
    b.p0 = 11; /* a gap */
    b.p1 = nv;
    b.f0 = 20;
    b.f1 = nf;
    const int nl = ms_vtp_part_lead_size(&a);
    double *leads = malloc(2 * (size_t)nl * sizeof(double));
    assembly none = {NULL, NULL, 0, 0}; /* takes nothing */
    if (leads) {
        ms_vtp_part_lead(&a, leads);
        ms_vtp_part_lead(&b, leads + nl);
        CHECK_INT_EQ(ms_vtp_part_write(&a, leads, 2, 0, assembly_sink, &none, &err), MS_ERR_ARG);
        ms_test_note("%s", err.msg);
        b.p0 = 10; /* the last writer short of the end */
        b.f1 = nf - 1;
        ms_vtp_part_lead(&b, leads + nl);
        CHECK_INT_EQ(ms_vtp_part_write(&b, leads, 2, 1, assembly_sink, &none, &err), MS_ERR_ARG);
        ms_test_note("%s", err.msg);
        CHECK_INT_EQ(ms_vtp_part_write(&a, leads, 2, 2, assembly_sink, &none, &err), MS_ERR_ARG);
        CHECK(!none.bad); /* nothing was written */
        /* a sink that fails: MS_ERR_IO */
        b.f1 = nf;
        ms_vtp_part_lead(&b, leads + nl);
        CHECK_INT_EQ(ms_vtp_part_write(&a, leads, 2, 0, assembly_sink, &none, &err), MS_ERR_IO);
        ms_test_note("%s", err.msg);
        CHECK(none.bad);
        /* a triangle with a vertex outside the mesh */
        int badf[3] = {0, 1, nv};
        ms_vtp_part c = a;
        c.f = badf;
        c.f0 = 0;
        c.f1 = 1;
        ms_vtp_part_lead(&c, leads);
        CHECK_INT_EQ(ms_vtp_part_write(&c, leads, 2, 0, assembly_sink, &none, &err), MS_ERR_ARG);
        ms_test_note("%s", err.msg);
    }
    free(leads);
    free(want);
    free(phi);
    free(nrm);
    free(fa);
    free(vid);
    free(fid);
    ms_mesh_free(&ico);
}

static int par_sink(void *ctx, long long off, const char *buf, size_t n)
{
    return ms_par_file_write_at(ctx, off, buf, n);
}

/* The file of one writer through ms_par_file (src/par.h, the POSIX path of
 * a run without MPI): ms_vtp_write's bytes; a file in a missing folder is
 * refused at the open with the system's reason. */
static void test_vtp_par_file(void)
{
    ms_err err = {0};
    ms_mesh ico = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&ico, 3, 1.0, &err), MS_OK);
    double *phi = malloc((size_t)ico.nv * sizeof(double));
    for (int i = 0; phi && i < ico.nv; ++i)
        phi[i] = ico.x[3 * i + 2];
    ms_field pf[1] = {{"phi", 1, phi}};
    CHECK_INT_EQ(ms_vtp_write(tp("one.vtp"), &ico, pf, 1, NULL, 0, NULL, 0, NULL, 0, &err), MS_OK);
    ms_vtp_part p = {ico.nv, ico.nf, 0, ico.nv, 0, ico.nf, ico.x, ico.f, pf, 1, NULL, 0,
                     NULL, 0, NULL, 0};
    double lead[64];
    CHECK(ms_vtp_part_lead_size(&p) <= 64);
    ms_vtp_part_lead(&p, lead);
    int e = -1, failed = -2;
    ms_par_file *f = ms_par_file_open(tp("par.vtp"), ms_vtp_part_size(&p), &e, &failed);
    CHECK(f != NULL);
    if (f) {
        CHECK_INT_EQ(ms_vtp_part_write(&p, lead, 1, 0, par_sink, f, &err), MS_OK);
        CHECK_INT_EQ(ms_par_file_close(f, &failed), 0);
        size_t la = 0, lb = 0;
        char *a = slurp(tp("one.vtp"), &la), *b = slurp(tp("par.vtp"), &lb);
        CHECK(a && b && la == lb && memcmp(a, b, la) == 0);
        free(a);
        free(b);
    }
    CHECK(ms_par_file_open(tp("no-such-dir/par.vtp"), 10, &e, &failed) == NULL);
    CHECK_INT_EQ(e, ENOENT);
    CHECK_INT_EQ(failed, 0);
    ms_test_note("missing folder: %s (rank %d)", strerror(e), failed);
    free(phi);
    ms_mesh_free(&ico);
}

static void test_pvd(void)
{
    ms_err err = {0};
    ms_pvd pvd;
    const char *p = tp("run.pvd");
    CHECK_INT_EQ(ms_pvd_init(&pvd, p, &err), MS_OK);
    char *s = slurp(p, NULL);
    CHECK(s && strstr(s, "<VTKFile type=\"Collection\"") && count_substr(s, "<DataSet") == 0);
    free(s);

    const double times[3] = {0.0, 0.1, 2.5e-3 / 3.0};
    const char *files[3] = {"run_000000.vtp", "run_000001.vtp", "sub/run_&2.vtp"};
    for (int k = 0; k < 3; ++k) {
        CHECK_INT_EQ(ms_pvd_add(&pvd, times[k], files[k], &err), MS_OK);
        CHECK(!file_exists(tp("run.pvd.tmp")));
        s = slurp(p, NULL);
        CHECK(s != NULL);
        if (!s)
            continue;
        /* a complete collection after every add */
        CHECK(strncmp(s, "<?xml version=\"1.0\"?>", 21) == 0);
        CHECK(strstr(s, "<VTKFile type=\"Collection\"") != NULL);
        CHECK_INT_EQ(count_substr(s, "<Collection>"), 1);
        CHECK_INT_EQ(count_substr(s, "</Collection>"), 1);
        CHECK_INT_EQ(count_substr(s, "<DataSet "), k + 1);
        CHECK_INT_EQ(count_substr(s, "/>\n"), k + 1);
        size_t L = strlen(s);
        CHECK(L > 11 && strcmp(s + L - 11, "</VTKFile>\n") == 0);
        /* each DataSet line: exact timestep and the file name */
        const char *q = s;
        for (int j = 0; j <= k; ++j) {
            q = strstr(q, "<DataSet ");
            if (!q)
                break;
            const char *t = strstr(q, "timestep=\"");
            CHECK(t != NULL);
            if (t)
                CHECK(strtod(t + 10, NULL) == times[j]);
            q++;
        }
        if (k == 2) {
            ms_test_note("collection:\n%s", s);
            CHECK(strstr(s, "file=\"sub/run_&amp;2.vtp\"") != NULL);
            CHECK(strstr(s, "timestep=\"0.1\"") != NULL);
        }
        free(s);
    }
    CHECK_INT_EQ(pvd.n, 3);
    /* refused entries change nothing */
    CHECK_INT_EQ(ms_pvd_add(&pvd, NAN, "x.vtp", &err), MS_ERR_ARG);
    ms_test_note("%s", err.msg);
    CHECK_INT_EQ(ms_pvd_add(&pvd, 1.0, "", &err), MS_ERR_ARG);
    CHECK_INT_EQ(ms_pvd_add(&pvd, 1.0, "/abs/x.vtp", &err), MS_ERR_ARG);
    CHECK_INT_EQ(pvd.n, 3);
    s = slurp(p, NULL);
    CHECK(s && count_substr(s, "<DataSet ") == 3);
    free(s);

    /* many entries (array growth) */
    for (int k = 3; k < 40; ++k) {
        char name[32];
        snprintf(name, sizeof name, "run_%06d.vtp", k);
        CHECK_INT_EQ(ms_pvd_add(&pvd, 0.25 * k, name, &err), MS_OK);
    }
    s = slurp(p, NULL);
    CHECK(s && count_substr(s, "<DataSet ") == 40);
    free(s);
    ms_pvd_free(&pvd);
    CHECK(pvd.path == NULL && pvd.n == 0 && pvd.file == NULL);
    ms_pvd_free(&pvd);
    ms_pvd_free(NULL);
}

/* ---- setup / cleanup ------------------------------------------------------ */

static void remove_tree(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d)
        return;
    struct dirent *e;
    while ((e = readdir(d)) != NULL) {
        if (strcmp(e->d_name, ".") == 0 || strcmp(e->d_name, "..") == 0)
            continue;
        char p[600];
        snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
        if (remove(p) != 0)
            fprintf(stderr, "cannot remove %s: %s\n", p, strerror(errno));
    }
    closedir(d);
    rmdir(dir);
}

int main(void)
{
    snprintf(g_dir, sizeof g_dir, "/tmp/ms_meshio_XXXXXX");
    if (!mkdtemp(g_dir)) {
        perror("mkdtemp");
        return EXIT_FAILURE;
    }
    RUN(test_roundtrip_off_ply);
    RUN(test_good_files);
    RUN(test_bad_off);
    RUN(test_bad_ply);
    RUN(test_long_line);
    RUN(test_locale);
    RUN(test_missing_and_unwritable);
    RUN(test_write_failure);
    RUN(test_vtp);
    RUN(test_vtp_parts);
    RUN(test_vtp_par_file);
    RUN(test_pvd);
    if (getenv("MS_KEEP_TMP"))
        printf("kept %s\n", g_dir);
    else
        remove_tree(g_dir);
    return ms_test_summary();
}
