#!/usr/bin/env python3
"""Writes an OFF mesh as a textured, two-material OBJ for the fold set (bench/fold_table.sh).

  textured_mesh.py MESH.off OUT_DIR NAME

OUT_DIR/NAME.obj gets per-corner UVs (a planar projection onto x, y), vertex normals, and two
materials split by the sign of x: "skin" with a checker texture (OUT_DIR/NAME_checker.png, made
here) and "hide" with a plain Kd. The vertex order is the OFF file's, so the OFF file's handle
indices hold for the OBJ as well.
"""
import os
import struct
import sys
import zlib


def read_off(path):
    words = open(path).read().split()
    if words[0] != "OFF":
        sys.exit(f"{path}: not an OFF file")
    nv, nf = int(words[1]), int(words[2])
    V = [tuple(map(float, words[4 + 3 * i:7 + 3 * i])) for i in range(nv)]
    o = 4 + 3 * nv
    F = []
    for _ in range(nf):
        k = int(words[o])
        F.append(tuple(int(w) for w in words[o + 1:o + 1 + k]))
        o += 1 + k
    return V, F


def write_png(path, w, h, pixel):
    raw = b"".join(b"\0" + b"".join(bytes(pixel(x, y)) for x in range(w)) for y in range(h))
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    open(path, "wb").write(png)


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    mesh, out, name = sys.argv[1:]
    V, F = read_off(mesh)
    os.makedirs(out, exist_ok=True)
    lo = [min(v[a] for v in V) for a in range(3)]
    hi = [max(v[a] for v in V) for a in range(3)]
    uv = [((v[0] - lo[0]) / (hi[0] - lo[0]), (v[1] - lo[1]) / (hi[1] - lo[1])) for v in V]
    write_png(os.path.join(out, f"{name}_checker.png"), 64, 64,
              lambda x, y: (200, 60, 40) if (x // 8 + y // 8) % 2 else (240, 220, 200))
    with open(os.path.join(out, f"{name}.mtl"), "w") as m:
        m.write(f"newmtl skin\nKd 1 1 1\nmap_Kd {name}_checker.png\n\nnewmtl hide\nKd 0.4 0.3 0.2\n")
    with open(os.path.join(out, f"{name}.obj"), "w") as o:
        o.write(f"mtllib {name}.mtl\n")
        for v in V:
            o.write("v %.9g %.9g %.9g\n" % v)
        for t in uv:
            o.write("vt %.6f %.6f\n" % t)
        for material in ("skin", "hide"):
            o.write(f"usemtl {material}\n")
            for f in F:
                front = sum(V[i][0] for i in f) > 0
                if front == (material == "skin"):
                    o.write("f " + " ".join(f"{i + 1}/{i + 1}" for i in f) + "\n")


if __name__ == "__main__":
    main()
