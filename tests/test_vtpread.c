/*
 * Tests of the .vtp and .pvd readers (ms_vtp_read, ms_pvd_read in
 * src/meshio.c).
 *
 *  - Round trip: an icosphere (level 2) with Float64 point fields of 1 and 3
 *    components (a NaN, an Inf and -0.0 included), Int32 point fields and
 *    Float64/Int32 cell fields, written by ms_vtp_write and read back: mesh
 *    and every value bit-identical, fields in file order, names with XML
 *    special characters decoded.
 *  - Hand-made files (the test's own base64 encoder): UInt32 headers,
 *    Float32/Int64 arrays and a concatenated (padded mid-stream) base64 read
 *    fine; quads, out-of-range indices, unsupported formats, compression
 *    and big endian are refused.
 *  - Corrupt inputs derived from a good file: truncated base64, a wrong
 *    NumberOfPoints, a missing Points section, bad characters, a lying
 *    byte-count header, duplicate names, NUL bytes, and every truncation of
 *    the file and 2000 seeded random byte mutations: each gives MS_ERR_PARSE
 *    (or, for mutations that keep the file valid, MS_OK) with a one-line
 *    message naming the file, and an empty result; never a crash.
 *  - PVD: a collection written by ms_pvd_init/add reads back to the same
 *    times (exact) and names (XML-escaped ones decoded); malformed
 *    collections give clear errors.
 * Temporary files live in a mkdtemp directory under /tmp, removed at the end.
 */
#ifndef _XOPEN_SOURCE
#define _XOPEN_SOURCE 700
#endif

#include <dirent.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "harness.h"
#include "meshio.h"
#include "morphosurf.h"
#include "thomson.h"

static char g_dir[64];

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

static int same_bits(const double *a, const double *b, size_t n)
{
    return memcmp(a, b, n * sizeof(double)) == 0;
}

static int is_empty(const ms_vtp *v)
{
    return v->path == NULL && v->mesh.nv == 0 && v->mesh.nf == 0 && v->mesh.x == NULL &&
           v->npf == 0 && v->ncf == 0 && v->pf == NULL && v->cf == NULL;
}

/* The message is one line and names the file. */
static int names_file(const ms_err *e, const char *path)
{
    return strstr(e->msg, path) != NULL && strchr(e->msg, '\n') == NULL;
}

/* ---- round trip ---------------------------------------------------------- */

static void test_roundtrip(void)
{
    ms_err err = {0};
    ms_mesh m = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 2, 1.25, &err), MS_OK);
    const int nv = m.nv, nf = m.nf;
    double *h = malloc((size_t)nv * sizeof *h), *nrm = malloc((size_t)nv * 3 * sizeof *nrm);
    double *area = malloc((size_t)nf * sizeof *area);
    int *id = malloc((size_t)nv * sizeof *id), *cnt = malloc((size_t)nv * sizeof *cnt);
    int *tid = malloc((size_t)nf * sizeof *tid);
    for (int i = 0; i < nv; ++i) {
        h[i] = -2.0 + 1e-3 * sin(i);
        for (int k = 0; k < 3; ++k)
            nrm[3 * i + k] = m.x[3 * i + k] / 1.25;
        id[i] = (i % 7) - 1; /* -1 included */
        cnt[i] = i * 1000003;
    }
    h[0] = NAN;
    h[1] = INFINITY;
    h[2] = -0.0;
    for (int t = 0; t < nf; ++t) {
        area[t] = t * 0.125;
        tid[t] = -t;
    }
    ms_field pf[2] = {{"H", 1, h}, {"normal <&\"'>", 3, nrm}};
    ms_ifield pif[2] = {{"cell", id}, {"n_neigh", cnt}};
    ms_field cf[1] = {{"area", 1, area}};
    ms_ifield cif[1] = {{"tri_id", tid}};
    const char *p = tp("rt.vtp");
    CHECK_INT_EQ(ms_vtp_write(p, &m, pf, 2, pif, 2, cf, 1, cif, 1, &err), MS_OK);

    ms_vtp v;
    int rc = ms_vtp_read(p, &v, &err);
    CHECK_INT_EQ(rc, MS_OK);
    if (rc != MS_OK) {
        ms_test_note("read: %s", err.msg);
    } else {
        CHECK_INT_EQ(v.mesh.nv, nv);
        CHECK_INT_EQ(v.mesh.nf, nf);
        CHECK(same_bits(v.mesh.x, m.x, (size_t)nv * 3));
        CHECK(memcmp(v.mesh.f, m.f, (size_t)nf * 3 * sizeof(int)) == 0);
        CHECK(strcmp(v.path, p) == 0);
        CHECK_INT_EQ(v.npf, 4);
        CHECK_INT_EQ(v.ncf, 2);
        if (v.npf == 4) {
            CHECK(strcmp(v.pf[0].name, "H") == 0 && !v.pf[0].is_int && v.pf[0].ncomp == 1);
            CHECK(same_bits(v.pf[0].data, h, (size_t)nv));
            CHECK(signbit(v.pf[0].data[2]) && isnan(v.pf[0].data[0]));
            CHECK(strcmp(v.pf[1].name, "normal <&\"'>") == 0 && v.pf[1].ncomp == 3);
            CHECK(same_bits(v.pf[1].data, nrm, (size_t)nv * 3));
            CHECK(v.pf[2].is_int && v.pf[2].idata && !v.pf[2].data);
            CHECK(memcmp(v.pf[2].idata, id, (size_t)nv * sizeof(int)) == 0);
            CHECK(memcmp(v.pf[3].idata, cnt, (size_t)nv * sizeof(int)) == 0);
        }
        if (v.ncf == 2) {
            CHECK(same_bits(v.cf[0].data, area, (size_t)nf));
            CHECK(memcmp(v.cf[1].idata, tid, (size_t)nf * sizeof(int)) == 0);
        }
        const ms_vtp_field *f = NULL;
        CHECK_INT_EQ(ms_vtp_require(&v, 0, "H", 0, 1, &f, &err), MS_OK);
        CHECK(f == &v.pf[0]);
        CHECK(ms_vtp_find(&v, 1, "area") == &v.cf[0]);
        CHECK(ms_vtp_find(&v, 0, "area") == NULL);
        CHECK_INT_EQ(ms_vtp_require(&v, 0, "kappa", 0, 1, &f, &err), MS_ERR_PARSE);
        CHECK(f == NULL && names_file(&err, p) && strstr(err.msg, "'kappa'"));
        ms_test_note("%s", err.msg);
        CHECK_INT_EQ(ms_vtp_require(&v, 0, "cell", 0, 1, &f, &err), MS_ERR_PARSE);
        CHECK(names_file(&err, p) && strstr(err.msg, "integer"));
        CHECK_INT_EQ(ms_vtp_require(&v, 0, "normal <&\"'>", 0, 1, &f, &err), MS_ERR_PARSE);
        ms_test_note("%s", err.msg);
    }
    ms_vtp_free(&v);
    CHECK(is_empty(&v));
    ms_vtp_free(&v); /* twice is fine */
    ms_vtp_free(NULL);

    /* a surface without fields and an empty mesh read back too */
    CHECK_INT_EQ(ms_vtp_write(p, &m, NULL, 0, NULL, 0, NULL, 0, NULL, 0, &err), MS_OK);
    CHECK_INT_EQ(ms_vtp_read(p, &v, &err), MS_OK);
    CHECK(v.npf == 0 && v.ncf == 0 && v.mesh.nf == nf);
    ms_vtp_free(&v);
    ms_mesh none = {0};
    CHECK_INT_EQ(ms_vtp_write(p, &none, NULL, 0, NULL, 0, NULL, 0, NULL, 0, &err), MS_OK);
    CHECK_INT_EQ(ms_vtp_read(p, &v, &err), MS_OK);
    CHECK(v.mesh.nv == 0 && v.mesh.nf == 0);
    ms_vtp_free(&v);
    free(h);
    free(nrm);
    free(area);
    free(id);
    free(cnt);
    free(tid);
    ms_mesh_free(&m);
}

/* ---- hand-made files ------------------------------------------------------- */

static const char b64a[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/* Append the base64 of n bytes to out (NUL-terminated). */
static void b64_cat(char *out, const unsigned char *p, size_t n)
{
    char *o = out + strlen(out);
    for (size_t i = 0; i < n; i += 3) {
        unsigned v = (unsigned)p[i] << 16;
        if (i + 1 < n)
            v |= (unsigned)p[i + 1] << 8;
        if (i + 2 < n)
            v |= p[i + 2];
        *o++ = b64a[(v >> 18) & 63];
        *o++ = b64a[(v >> 12) & 63];
        *o++ = i + 1 < n ? b64a[(v >> 6) & 63] : '=';
        *o++ = i + 2 < n ? b64a[v & 63] : '=';
    }
    *o = '\0';
}

/* Little-endian bytes of v (nb bytes). */
static size_t le(unsigned char *p, uint64_t v, int nb)
{
    for (int i = 0; i < nb; ++i)
        p[i] = (unsigned char)(v >> (8 * i));
    return (size_t)nb;
}

/* Base64 of header (hb bytes) + data; split: header and data as two
 * separately padded streams (as VTK itself may write them). */
static void b64_block(char *out, const unsigned char *data, size_t n, int hb, int split)
{
    unsigned char buf[4096];
    size_t k = le(buf, n, hb);
    if (split) {
        b64_cat(out, buf, k);
        b64_cat(out, data, n);
    } else {
        memcpy(buf + k, data, n);
        b64_cat(out, buf, k + n);
    }
}

/* A tetrahedron file: points as Float32 or Float64, connectivity/offsets as
 * Int32 or Int64, with the given header size, optional extra Piece
 * attributes and a replacement offsets array (quads). */
static void make_tet(const char *path, int hb, int f32, int i64, int split, int quad,
                     int bad_index)
{
    static const double x[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const int f[12] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    unsigned char pb[256], cb[256], ob[64];
    size_t np = 0, nc = 0, no = 0;
    for (int i = 0; i < 12; ++i) {
        if (f32) {
            float v = (float)x[i];
            uint32_t u;
            memcpy(&u, &v, 4);
            np += le(pb + np, u, 4);
        } else {
            uint64_t u;
            memcpy(&u, &x[i], 8);
            np += le(pb + np, u, 8);
        }
        int idx = (bad_index && i == 5) ? 4 : f[i];
        nc += le(cb + nc, (uint64_t)(int64_t)idx, i64 ? 8 : 4);
    }
    for (int t = 0; t < 4; ++t) {
        int o = quad && t == 1 ? 7 : 3 * (t + 1);
        no += le(ob + no, (uint64_t)o, i64 ? 8 : 4);
    }
    static char xml[16384];
    char a1[2048] = "", a2[2048] = "", a3[2048] = "";
    b64_block(a1, pb, np, hb, split);
    b64_block(a2, cb, nc, hb, split);
    b64_block(a3, ob, no, hb, split);
    snprintf(xml, sizeof xml,
             "<?xml version=\"1.0\"?>\n<!-- hand made -->\n"
             "<VTKFile type='PolyData' version=\"1.0\" byte_order=\"LittleEndian\"%s>\n"
             " <PolyData>\n  <Piece NumberOfPoints=\"4\" NumberOfPolys=\"4\">\n"
             "   <PointData/>\n   <FieldData><DataArray type=\"Int8\">junk</DataArray></FieldData>\n"
             "   <Points><DataArray type=\"%s\" NumberOfComponents=\"3\" format=\"binary\">\n"
             "    %s\n   </DataArray></Points>\n"
             "   <Polys><DataArray type=\"%s\" Name=\"connectivity\" format=\"binary\">%s"
             "</DataArray>\n"
             "   <DataArray type=\"%s\" Name=\"offsets\" format=\"binary\">%s</DataArray></Polys>\n"
             "  </Piece>\n </PolyData>\n</VTKFile>\n",
             hb == 8 ? " header_type=\"UInt64\"" : "", f32 ? "Float32" : "Float64", a1,
             i64 ? "Int64" : "Int32", a2, i64 ? "Int64" : "Int32", a3);
    write_bytes(path, xml, strlen(xml));
}

static int is_tet(const ms_mesh *m)
{
    static const double x[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const int f[12] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    return m->nv == 4 && m->nf == 4 && memcmp(m->x, x, sizeof x) == 0 &&
           memcmp(m->f, f, sizeof f) == 0;
}

static void test_handmade(void)
{
    ms_err err = {0};
    ms_vtp v;
    const char *p = tp("tet.vtp");
    /* header 4 or 8 bytes, Float32 or 64, Int32 or 64, one or two streams */
    for (int c = 0; c < 16; ++c) {
        make_tet(p, (c & 1) ? 4 : 8, (c >> 1) & 1, (c >> 2) & 1, (c >> 3) & 1, 0, 0);
        int rc = ms_vtp_read(p, &v, &err);
        CHECK_INT_EQ(rc, MS_OK);
        if (rc)
            ms_test_note("case %d: %s", c, err.msg);
        else
            CHECK(is_tet(&v.mesh));
        ms_vtp_free(&v);
    }
    make_tet(p, 8, 0, 0, 0, 1, 0);
    CHECK_INT_EQ(ms_vtp_read(p, &v, &err), MS_ERR_PARSE);
    CHECK(names_file(&err, p) && strstr(err.msg, "only triangles"));
    CHECK(is_empty(&v));
    ms_test_note("%s", err.msg);
    make_tet(p, 8, 0, 0, 0, 0, 1);
    CHECK_INT_EQ(ms_vtp_read(p, &v, &err), MS_ERR_PARSE);
    CHECK(names_file(&err, p) && strstr(err.msg, "out of range"));
    ms_test_note("%s", err.msg);
}

/* ---- corrupt files --------------------------------------------------------- */

typedef struct edit {
    const char *what;
    const char *find;    /* first occurrence replaced ... */
    const char *replace; /* ... by this */
    const char *expect;  /* substring of the message */
} edit;

static char *replace_once(const char *s, const char *find, const char *rep)
{
    const char *at = strstr(s, find);
    if (!at)
        return NULL;
    size_t a = (size_t)(at - s), lf = strlen(find), lr = strlen(rep), ls = strlen(s);
    char *o = malloc(ls - lf + lr + 1);
    memcpy(o, s, a);
    memcpy(o + a, rep, lr);
    memcpy(o + a + lr, at + lf, ls - a - lf + 1);
    return o;
}

static void test_corrupt(void)
{
    ms_err err = {0};
    ms_mesh m = {0};
    CHECK_INT_EQ(ms_mesh_icosphere(&m, 1, 1.0, &err), MS_OK);
    double *h = calloc((size_t)m.nv, sizeof *h);
    int *c = calloc((size_t)m.nv, sizeof *c);
    ms_field pf[1] = {{"H", 1, h}};
    ms_ifield pif[1] = {{"cell", c}};
    const char *good = tp("good.vtp");
    CHECK_INT_EQ(ms_vtp_write(good, &m, pf, 1, pif, 1, NULL, 0, NULL, 0, &err), MS_OK);
    size_t len = 0;
    char *txt = slurp(good, &len);
    CHECK(txt != NULL);
    if (!txt)
        return;
    /* Locate the first base64 character of the H array to cut it. */
    char *hstart = strstr(txt, "Name=\"H\"");
    hstart = hstart ? strchr(hstart, '>') + 1 : NULL;
    char hcut[16] = "";
    if (hstart)
        memcpy(hcut, hstart, 8);
    char hcut1[16] = "", hcut4[16] = "";
    memcpy(hcut1, hcut, 7); /* drop one char: not a multiple of 4 */
    memcpy(hcut4, hcut, 4); /* drop a whole group: header disagrees with data */
    char npts[64], npts_bad[64];
    snprintf(npts, sizeof npts, "NumberOfPoints=\"%d\"", m.nv);
    snprintf(npts_bad, sizeof npts_bad, "NumberOfPoints=\"%d\"", m.nv + 1);
    char bad_char[16];
    snprintf(bad_char, sizeof bad_char, "%.4s*%.3s", hcut, hcut + 5);
    const edit edits[] = {
        {"truncated base64", hcut, hcut1, "truncated or corrupt base64"},
        {"lying header", hcut, hcut4, "header declares"},
        {"wrong NumberOfPoints", npts, npts_bad, "expected 43 tuples"},
        {"negative count", npts, "NumberOfPoints=\"-1\"", "not an integer in"},
        {"huge count", npts, "NumberOfPoints=\"99999999999\"", "not an integer in"},
        {"renamed Points", "<Points>", "<Pxints>", "</Points> closes <Pxints>"},
        {"bad base64 char", hcut, bad_char, "invalid base64 character"},
        {"duplicate field", "Name=\"cell\"", "Name=\"H\"", "duplicate point field 'H'"},
        {"appended format", "format=\"binary\"", "format=\"appended\"", "not supported"},
        {"ascii format", "format=\"binary\"", "format=\"ascii\"", "not supported"},
        {"big endian", "LittleEndian", "BigEndian", "not supported"},
        {"compressed", "header_type=", "compressor=\"vtkZLibDataCompressor\" header_type=",
         "compressed"},
        {"unknown type", "type=\"Float64\"", "type=\"Float16\"", "unsupported type"},
        {"image data", "type=\"PolyData\"", "type=\"ImageData\"", "not supported"},
        {"verts", "NumberOfVerts=\"0\"", "NumberOfVerts=\"3\"", "only triangle"},
        {"missing end", "</PointData>", "", "</"},
        {"two pieces", "</Piece>", "</Piece><Piece NumberOfPoints=\"0\">", "only one Piece"},
        {"unquoted", "NumberOfPolys=\"80\"", "NumberOfPolys=80", "not quoted"},
        {"bad entity", "Name=\"H\"", "Name=\"&bogus;\"", "unsupported entity"},
        {"misplaced padding", hcut, "A=AAAAAA", "misplaced"},
        {"text in piece", "<Points>", "hello<Points>", "unexpected text"},
        {"trailing content", "</VTKFile>", "</VTKFile><x/>", "after </VTKFile>"},
        {"doctype", "<VTKFile", "<!DOCTYPE x><VTKFile", "DOCTYPE"},
        {"no connectivity", "Name=\"connectivity\"", "Name=\"conn\"", "neither connectivity"},
    };
    const char *bad = tp("bad.vtp");
    for (size_t k = 0; k < sizeof edits / sizeof edits[0]; ++k) {
        char *mod = replace_once(txt, edits[k].find, edits[k].replace);
        if (!mod) {
            ms_test_fail(__FILE__, __LINE__, "edit '%s': pattern not in the file", edits[k].what);
            continue;
        }
        write_bytes(bad, mod, strlen(mod));
        free(mod);
        ms_vtp v;
        int rc = ms_vtp_read(bad, &v, &err);
        int ok = rc == MS_ERR_PARSE && names_file(&err, bad) && strstr(err.msg, edits[k].expect);
        if (!ok)
            ms_test_fail(__FILE__, __LINE__, "edit '%s': rc %d, message '%s' (want '%s')",
                         edits[k].what, rc, err.msg, edits[k].expect);
        else
            ms_test_note("%-22s %s", edits[k].what, err.msg);
        CHECK(is_empty(&v));
        ms_vtp_free(&v);
    }

    /* the whole Points section removed */
    {
        char *p0 = strstr(txt, "      <Points>"), *p1 = strstr(txt, "</Points>\n");
        CHECK(p0 && p1);
        if (p0 && p1) {
            size_t a = (size_t)(p0 - txt), bpos = (size_t)(p1 - txt) + strlen("</Points>\n");
            char *cut = malloc(len);
            memcpy(cut, txt, a);
            memcpy(cut + a, txt + bpos, len - bpos);
            write_bytes(bad, cut, len - bpos + a);
            free(cut);
            ms_vtp v0;
            CHECK_INT_EQ(ms_vtp_read(bad, &v0, &err), MS_ERR_PARSE);
            CHECK(names_file(&err, bad) && strstr(err.msg, "no <Points> array"));
            ms_test_note("%-22s %s", "missing Points", err.msg);
        }
    }

    /* NUL byte, empty file, missing file */
    char *nul = malloc(len);
    memcpy(nul, txt, len);
    nul[len / 2] = '\0';
    write_bytes(bad, nul, len);
    free(nul);
    ms_vtp v;
    CHECK_INT_EQ(ms_vtp_read(bad, &v, &err), MS_ERR_PARSE);
    CHECK(names_file(&err, bad) && strstr(err.msg, "NUL"));
    write_bytes(bad, "", 0);
    CHECK_INT_EQ(ms_vtp_read(bad, &v, &err), MS_ERR_PARSE);
    CHECK(names_file(&err, bad) && strstr(err.msg, "missing <VTKFile>"));
    CHECK_INT_EQ(ms_vtp_read(tp("missing.vtp"), &v, &err), MS_ERR_IO);
    CHECK(names_file(&err, tp("missing.vtp")));
    ms_test_note("%s", err.msg);
    CHECK_INT_EQ(ms_vtp_read(NULL, &v, &err), MS_ERR_ARG);
    CHECK_INT_EQ(ms_vtp_read(good, NULL, &err), MS_ERR_ARG);

    /* every truncation of the file fails cleanly (one line naming the file) */
    int trunc_bad = 0;
    for (size_t n = 0; n < len; ++n) {
        /* the last characters are "</VTKFile>\n": only dropping the final
         * newline keeps the file complete */
        write_bytes(bad, txt, n);
        int rc = ms_vtp_read(bad, &v, &err);
        int want_ok = n + 1 == len;
        if ((want_ok ? rc != MS_OK : rc != MS_ERR_PARSE) ||
            (!want_ok && (!names_file(&err, bad) || !is_empty(&v))))
            trunc_bad++;
        ms_vtp_free(&v);
    }
    CHECK_INT_EQ(trunc_bad, 0);
    ms_test_note("%zu truncations checked", len);

    /* seeded random single-byte mutations: an error or a clean read */
    ms_rng rng;
    ms_rng_seed(&rng, 20240611u, 7u);
    int n_err = 0, n_ok = 0, n_badmsg = 0;
    char *mut = malloc(len);
    for (int trial = 0; trial < 2000; ++trial) {
        memcpy(mut, txt, len);
        for (int k = 0; k < 1 + trial % 3; ++k) {
            size_t at = (size_t)(ms_rng_next(&rng) % len);
            mut[at] = (char)(ms_rng_next(&rng) & 0xff);
        }
        write_bytes(bad, mut, len);
        int rc = ms_vtp_read(bad, &v, &err);
        if (rc == MS_OK) {
            n_ok++;
            CHECK(v.mesh.nv == m.nv && v.mesh.nf == m.nf);
        } else {
            n_err++;
            if (rc != MS_ERR_PARSE || !names_file(&err, bad) || !is_empty(&v))
                n_badmsg++;
        }
        ms_vtp_free(&v);
    }
    free(mut);
    CHECK_INT_EQ(n_badmsg, 0);
    CHECK(n_err > 1000); /* most mutations must be caught */
    ms_test_note("mutations: %d refused, %d still valid", n_err, n_ok);
    free(txt);
    free(h);
    free(c);
    ms_mesh_free(&m);
}

/* ---- PVD --------------------------------------------------------------------- */

static void test_pvd(void)
{
    ms_err err = {0};
    ms_pvd w, r;
    const char *p = tp("coll.pvd");
    CHECK_INT_EQ(ms_pvd_init(&w, p, &err), MS_OK);
    const double times[4] = {0.0, 0.1, 1.0 / 3.0, 1e-300};
    const char *files[4] = {"surface_000000.vtp", "a&b.vtp", "sub/c\"d.vtp", "e'f<g>.vtp"};
    CHECK_INT_EQ(ms_pvd_read(p, &r, &err), MS_OK);
    CHECK_INT_EQ(r.n, 0);
    ms_pvd_free(&r);
    for (int k = 0; k < 4; ++k)
        CHECK_INT_EQ(ms_pvd_add(&w, times[k], files[k], &err), MS_OK);
    int rc = ms_pvd_read(p, &r, &err);
    CHECK_INT_EQ(rc, MS_OK);
    if (rc)
        ms_test_note("%s", err.msg);
    CHECK_INT_EQ(r.n, 4);
    for (int k = 0; k < r.n && k < 4; ++k) {
        CHECK(r.time[k] == times[k]);
        CHECK(strcmp(r.file[k], files[k]) == 0);
    }
    CHECK(r.path && strcmp(r.path, p) == 0);
    ms_pvd_free(&r);
    ms_pvd_free(&w);

    struct {
        const char *xml, *expect;
    } bad[] = {
        {"<VTKFile type=\"Collection\"><Collection><DataSet file=\"a.vtp\"/></Collection>"
         "</VTKFile>", "without a timestep"},
        {"<VTKFile type=\"Collection\"><Collection><DataSet timestep=\"abc\" file=\"a\"/>"
         "</Collection></VTKFile>", "not a finite number"},
        {"<VTKFile type=\"Collection\"><Collection><DataSet timestep=\"nan\" file=\"a\"/>"
         "</Collection></VTKFile>", "not a finite number"},
        {"<VTKFile type=\"Collection\"><Collection><DataSet timestep=\"1\" file=\"\"/>"
         "</Collection></VTKFile>", "empty file name"},
        {"<VTKFile type=\"Collection\"><Collection><DataSet timestep=\"1\" file=\"a\"/>",
         "missing </Collection>"},
        {"<VTKFile type=\"PolyData\"><Collection></Collection></VTKFile>", "not supported"},
        {"<VTKFile type=\"Collection\"><Collection><DataSet timestep=\"1\" file=\"a\"",
         "unterminated"},
    };
    const char *bp = tp("bad.pvd");
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; ++k) {
        write_bytes(bp, bad[k].xml, strlen(bad[k].xml));
        rc = ms_pvd_read(bp, &r, &err);
        int ok = rc == MS_ERR_PARSE && names_file(&err, bp) && strstr(err.msg, bad[k].expect);
        if (!ok)
            ms_test_fail(__FILE__, __LINE__, "pvd case %zu: rc %d '%s' (want '%s')", k, rc,
                         err.msg, bad[k].expect);
        else
            ms_test_note("%s", err.msg);
        CHECK(r.n == 0 && r.time == NULL && r.path == NULL);
        ms_pvd_free(&r);
    }
    CHECK_INT_EQ(ms_pvd_read(tp("nope.pvd"), &r, &err), MS_ERR_IO);
    CHECK(names_file(&err, tp("nope.pvd")));
}

static void remove_tree(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d)
        return;
    struct dirent *e;
    while ((e = readdir(d))) {
        if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
            continue;
        char p[1024];
        snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
        remove(p);
    }
    closedir(d);
    rmdir(dir);
}

int main(void)
{
    snprintf(g_dir, sizeof g_dir, "/tmp/ms_vtpread_XXXXXX");
    if (!mkdtemp(g_dir)) {
        perror("mkdtemp");
        return 1;
    }
    RUN(test_roundtrip);
    RUN(test_handmade);
    RUN(test_corrupt);
    RUN(test_pvd);
    remove_tree(g_dir);
    return ms_test_summary();
}
