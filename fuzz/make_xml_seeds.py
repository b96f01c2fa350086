#!/usr/bin/env python3
"""Write the hand-made seeds of fuzz/corpus/vtp and fuzz/corpus/pvd.

The other seeds there are real frames of the program (docs/robustness.md,
"Fuzzing"); these cover the rest of the dialect that src/meshio.c reads
(UInt32 headers, Float32 and Int64 arrays, comments, skipped elements,
entities, quotes, empty sections) and near-valid files that must be refused
(quads, indices out of range, NaN points, bad base64, wrong byte counts,
two pieces, appended data, absolute or empty names, NaN times).
Usage: python3 fuzz/make_xml_seeds.py [fuzz/corpus]
"""
import base64
import os
import struct
import sys

OUT = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "corpus")

TET_X = [0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1]
TET_F = [0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3]


def arr(name, typ, values, ncomp=1, hdr="Q", fmt=None, extra=""):
    code = {"Float64": "d", "Float32": "f", "Int32": "i", "Int64": "q"}[typ]
    body = struct.pack("<%d%s" % (len(values), code), *values)
    raw = struct.pack("<" + hdr, len(body)) + body if fmt is None else fmt
    nc = ' NumberOfComponents="%d"' % ncomp if ncomp != 1 else ""
    nm = ' Name="%s"' % name if name is not None else ""
    return '<DataArray type="%s"%s%s format="binary"%s>%s</DataArray>\n' % (
        typ, nm, nc, extra, base64.b64encode(raw).decode())


def vtp(nv, nf, pdata="", cdata="", points=None, polys=None, hdr="UInt64", head="", tail="",
        piece_extra=""):
    h = "Q" if hdr == "UInt64" else "I"
    if points is None:
        points = arr("Points", "Float64", TET_X[:3 * nv], 3, h)
    if polys is None:
        polys = arr("connectivity", "Int32", TET_F[:3 * nf], 1, h) + \
            arr("offsets", "Int32", [3 * (i + 1) for i in range(nf)], 1, h)
    return ('<?xml version="1.0"?>\n%s<VTKFile type="PolyData" version="1.0" '
            'byte_order="LittleEndian" header_type="%s">\n<PolyData>\n'
            '<Piece NumberOfPoints="%d" NumberOfPolys="%d"%s>\n<PointData>\n%s</PointData>\n'
            '<CellData>\n%s</CellData>\n<Points>\n%s</Points>\n<Polys>\n%s</Polys>\n</Piece>\n'
            '</PolyData>\n</VTKFile>\n%s' % (head, hdr, nv, nf, piece_extra, pdata, cdata, points,
                                             polys, tail))


def write(sub, name, text):
    os.makedirs(os.path.join(OUT, sub), exist_ok=True)
    with open(os.path.join(OUT, sub, name), "wb") as f:
        f.write(text.encode("latin-1") if isinstance(text, str) else text)


# a cells frame (the field names of cells_NNNNNN.vtp) on a tetrahedron
write("vtp", "cells_tet.vtp", vtp(4, 4,
      pdata=arr("cell", "Int32", [0, 1, -1, 1]) + arr("phi_max", "Float64", [0.9, 0.1, -1, 0.3]) +
      arr("cell_second", "Int32", [-1, 0, -1, -1]) +
      arr("phi_second", "Float64", [-1, -0.5, -1, -1]),
      cdata=arr("cell_max", "Int32", [0, 1, 1, 0]) + arr("n_neigh", "Int32", [1, 1, 1, 1])))
# UInt32 headers, Float32 points and fields, Int64 polys, comments, FieldData, entities, quotes,
# CRLF, empty sections, declared-empty Verts
h = "I"
pts = arr("Points", "Float32", TET_X, 3, h)
polys = arr("connectivity", "Int64", TET_F, 1, h) + arr("offsets", "Int64", [3, 6, 9, 12], 1, h)
t = vtp(4, 4, pdata=arr("a&amp;b &lt;&#65;&#x42;&gt;", "Float32", [1, 2, 3, 4, 5, 6, 7, 8], 2, h),
        cdata="", points=pts, polys=polys, hdr="UInt32",
        head="<!-- a comment -->\n", piece_extra=" NumberOfVerts='0' NumberOfLines=\"0\"")
t = t.replace("<PolyData>\n", "<PolyData>\n<FieldData><DataArray type=\"Float64\" Name=\"TIME\" "
              "NumberOfTuples=\"1\" format=\"ascii\">0.5</DataArray></FieldData>\n")
t = t.replace("<CellData>\n</CellData>", "<CellData/>\n<Verts></Verts>").replace("\n", "\r\n")
write("vtp", "tet_uint32_float32_int64.vtp", t)
# an empty surface
write("vtp", "empty.vtp", vtp(0, 0, points="", polys=""))
# refused: a quad, an index out of range, NaN point, bad base64, wrong byte count, two pieces,
# appended data, an Int64 value beyond int
write("vtp", "bad_quad.vtp", vtp(4, 2, polys=arr("connectivity", "Int32", [0, 1, 2, 3, 0, 1]) +
                                 arr("offsets", "Int32", [4, 6])))
write("vtp", "bad_index.vtp", vtp(4, 1, polys=arr("connectivity", "Int32", [0, 1, 4]) +
                                  arr("offsets", "Int32", [3])))
write("vtp", "bad_nan_point.vtp", vtp(4, 4, points=arr("Points", "Float64",
                                                       TET_X[:11] + [float("nan")], 3)))
good = vtp(4, 4)
write("vtp", "bad_base64.vtp", good.replace("</DataArray>", "A=B=</DataArray>", 1))
write("vtp", "bad_byte_count.vtp", vtp(4, 4, pdata=arr("k", "Float64", [1, 2, 3],
                                                       fmt=struct.pack("<Q", 32) + b"\0" * 24)))
write("vtp", "bad_two_pieces.vtp",
      good.replace("</Piece>\n", "</Piece>\n<Piece NumberOfPoints=\"0\"></Piece>\n"))
write("vtp", "bad_appended.vtp", good.replace('format="binary"', 'format="appended" offset="0"', 1))
write("vtp", "bad_int64_range.vtp", vtp(4, 4, pdata=arr("big", "Int64", [0, 1, 2, 1 << 40])))

# .pvd
PVD = ('<?xml version="1.0"?>\n'
       '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
       '  <Collection>\n%s  </Collection>\n</VTKFile>\n')


def ds(t, f, extra=' group="" part="0"'):
    return '    <DataSet timestep="%s"%s file="%s"/>\n' % (t, extra, f)


write("pvd", "empty.pvd", PVD % "")
write("pvd", "dialect.pvd", (PVD % (ds("1e-3", "a&amp;b&#x2F;c.vtp") + "    <!-- skipped -->\n" +
                                    "    <DataSet timestep='2.5' file='d&quot;e.vtp'></DataSet>\n" +
                                    "    <Other x=\"1\"><DataSet/></Other>\n" +
                                    ds("-0", "sub/dir/f.vtp", ""))).replace("\n", "\r\n"))
write("pvd", "absolute.pvd", PVD % (ds("0", "x.vtp") + ds("1", "/abs/y.vtp")))
write("pvd", "bad_nan_time.pvd", PVD % ds("nan", "x.vtp"))
write("pvd", "bad_empty_file.pvd", PVD % ds("0", ""))
write("pvd", "bad_no_timestep.pvd", PVD % '    <DataSet file="x.vtp"/>\n')
write("pvd", "bad_truncated.pvd", (PVD % ds("0", "x.vtp"))[:120])
