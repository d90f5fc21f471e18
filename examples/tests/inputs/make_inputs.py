#!/usr/bin/env python3
"""Writes the small input files of the CLI catalogue test (cli_cases.txt) into this folder.

Run once; the outputs are committed. Every file is generated from closed forms (no copied data):
a bumpy, asymmetric surface patch z = 0.1 sin(3x) + 0.05 y^2 + 0.02 xy on [0, 1]^2, sampled on
an 11 x 9 grid, written in every cloud format, and as a mesh; plus deliberately bad files.
"""
import math
import struct
import zlib
from pathlib import Path

here = Path(__file__).resolve().parent


def surface(nx=11, ny=9):
    pts = []
    for j in range(ny):
        for i in range(nx):
            x, y = i / (nx - 1), j / (ny - 1)
            pts.append((x, y, 0.1 * math.sin(3 * x) + 0.05 * y * y + 0.02 * x * y))
    tris = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a = j * nx + i
            tris += [(a, a + 1, a + nx + 1), (a, a + nx + 1, a + nx)]
    return pts, tris


def fmt(v):
    return "%.9g" % v


def write(name, text, mode="w"):
    p = here / name
    p.parent.mkdir(parents=True, exist_ok=True)
    if mode == "w":
        p.write_text(text)
    else:
        p.write_bytes(text)


pts, tris = surface()
n = len(pts)
rows = [" ".join(map(fmt, p)) for p in pts]
write("surface.xyz", "\n".join(rows) + "\n")
write("surface.csv", "x,y,z\n" + "\n".join(",".join(map(fmt, p)) for p in pts) + "\n")
write("surface.ply", "ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n" % n + "\n".join(rows) + "\n")
write("surface.pcd", "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
      "COUNT 1 1 1\nWIDTH %d\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\nDATA ascii\n" % (n, n)
      + "\n".join(rows) + "\n")
write("surface.obj", "".join("v %s\n" % r for r in rows)
      + "".join("f %d %d %d\n" % (a + 1, b + 1, c + 1) for a, b, c in tris))
write("surface.off", "OFF\n%d %d 0\n" % (n, len(tris)) + "\n".join(rows) + "\n"
      + "".join("3 %d %d %d\n" % t for t in tris))
write("surface.vtk", "# vtk DataFile Version 3.0\nsurface\nASCII\nDATASET POLYDATA\n"
      "POINTS %d float\n" % n + "\n".join(rows) + "\n")
stl = ["solid surface"]
for a, b, c in tris:
    stl.append("facet normal 0 0 1\nouter loop")
    for k in (a, b, c):
        stl.append("vertex " + " ".join(map(fmt, pts[k])))
    stl.append("endloop\nendfacet")
stl.append("endsolid surface")
write("surface.stl", "\n".join(stl) + "\n")
# The same patch in millimetres (a wrong-units pair with surface.xyz).
write("surface_mm.xyz", "\n".join(" ".join(fmt(1000 * v) for v in p) for p in pts) + "\n")
# The same patch 100 m away (nothing within any small gate).
write("surface_far.xyz", "\n".join(" ".join(fmt(v + 100) for v in p) for p in pts) + "\n")
# Non-finite points among finite ones: 99 finite, 3 with a NaN or an infinity.
write("surface_nan.xyz", "\n".join(rows) + "\nnan 0 0\n0 inf 0\n0 0 -inf\n")
# Fewer than 3 distinct points.
write("two_points.xyz", "1 2 3\n1 2 3\n1 2 3\n4 5 6\n")
# Two identical points; and points that are all non-finite.
write("identical_points.xyz", "0.5 0.5 0.5\n0.5 0.5 0.5\n")
write("all_nan.xyz", "nan nan nan\nnan 0 0\n")
# A point list with an extension no reader knows.
write("surface.points", "\n".join(rows) + "\n")
# Model folders: a good mesh and a corrupt one (declares 8 vertices, holds 2).
write("models/surface.off", (here / "surface.off").read_text())
write("models/broken.off", "OFF\n8 12 0\n0 0 0\n1 0 0\n")
write("bad_models/broken.off", "OFF\n8 12 0\n0 0 0\n1 0 0\n")
write("rgbd_models/surface/surface.off", (here / "surface.off").read_text())
write("rgbd_models/surface/broken.off", "OFF\n8 12 0\n0 0 0\n1 0 0\n")
write("no_meshes/README.txt", "A folder with no mesh in it (cadfit-retrieve must say so).\n")
# An empty rules file for cadfit-planes.
write("empty_rules.txt", "")
write("names.txt", "surface\n")
write("detections.txt", "0 0.5 0.5 0.5 0.5\n")


def png(width, height, bit_depth, rows_bytes):
    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xffffffff))
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, 0, 0, 0, 0)
    raw = b"".join(b"\0" + r for r in rows_bytes)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw))
            + chunk(b"IEND", b""))


# A 16-bit depth image of 64 x 48 pixels: 800 mm everywhere.
write("depth.png", png(64, 48, 16, [struct.pack(">H", 800) * 64] * 48), "wb")
# A valid header declaring 100000 x 100000 pixels, with one tiny IDAT (57 bytes in all).
huge = png(1, 1, 8, [b"\0"])
ihdr = struct.pack(">IIBBBBB", 100000, 100000, 8, 0, 0, 0, 0)
huge = (huge[:8] + struct.pack(">I", 13) + b"IHDR" + ihdr
        + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr) & 0xffffffff) + huge[33:])
write("huge.png", huge, "wb")


# --- the binary encodings (issue 14: one case per format) ---
def floats(fmt_char, values):
    return struct.pack(fmt_char + "%df" % len(values), *values)


flat = [v for p in pts for v in p]
ply_header = ("ply\nformat %s 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
              "property float z\nend_header\n")
write("surface_le.ply", (ply_header % ("binary_little_endian", n)).encode() + floats("<", flat),
      "wb")
write("surface_be.ply", (ply_header % ("binary_big_endian", n)).encode() + floats(">", flat), "wb")
# Cut inside the vertex data: 99 vertices declared, 50 present.
write("truncated_le.ply", (ply_header % ("binary_little_endian", n)).encode()
      + floats("<", flat[:150]), "wb")
# Normals in the PLY and as six columns of a point list (all (0, 0, 1)).
rows_n = [r + " 0 0 1" for r in rows]
write("surface_normals.ply", "ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\n"
      "property float y\nproperty float z\nproperty float nx\nproperty float ny\n"
      "property float nz\nend_header\n" % n + "\n".join(rows_n) + "\n")
write("surface_normals.xyz", "\n".join(rows_n) + "\n")
# Binary STL: 80-byte header, triangle count, 50 bytes a triangle.
stl_bin = b"binary surface".ljust(80, b"\0") + struct.pack("<I", len(tris))
for a, b, c in tris:
    stl_bin += floats("<", [0, 0, 1] + list(pts[a]) + list(pts[b]) + list(pts[c])) + b"\0\0"
write("surface_bin.stl", stl_bin, "wb")
pcd_header = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
              "WIDTH %d\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS %d\nDATA %s\n")
write("surface_bin.pcd", (pcd_header % (n, n, "binary")).encode() + floats("<", flat), "wb")
# binary_compressed: the fields one after another (all x, all y, all z), LZF-coded with literal
# runs only (a control byte L < 32 followed by L + 1 bytes is a valid LZF block).
soa = floats("<", [p[k] for k in range(3) for p in pts])
lzf = b"".join(bytes([len(soa[i:i + 32]) - 1]) + soa[i:i + 32] for i in range(0, len(soa), 32))
write("surface_lzf.pcd", (pcd_header % (n, n, "binary_compressed")).encode()
      + struct.pack("<II", len(lzf), len(soa)) + lzf, "wb")
# The patch scaled by 1e12 and by 1e-12 (issue 14: a scale stuck at a bound must not pass).
write("surface_1e12.xyz", "\n".join(" ".join(fmt(1e12 * v) for v in p) for p in pts) + "\n")
write("surface_1e-12.xyz", "\n".join(" ".join(fmt(1e-12 * v) for v in p) for p in pts) + "\n")
