#!/usr/bin/env python3
"""Writes a self-contained edit case: a horned sphere (OFF) and an edit specification for it.

For checks that run where neither ../shared/cases nor the CGAL meshes of scripts/setup.sh are
(a bare GPU machine, a fresh clone): scripts/gpu-check.sh edits it then. Standard library only.

  scripts/make_edit_case.py OUT_DIR [--levels 6]

OUT_DIR/horned_sphere.off: an octahedron subdivided LEVELS times (8·4^LEVELS faces; 6 gives
32,768), projected onto the unit sphere and pushed out into a horn around +y.
OUT_DIR/horned_sphere.json: the horn's tip (vertex 2) pulled sideways and down, the region a sphere
around the horn, geometry-only by default (gpu-check.sh's iteration_bench adds the prior).
"""
import argparse
import json
import math
import os
import sys


def horned_sphere(levels):
    V = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    F = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]
    for _ in range(levels):
        mid = {}

        def midpoint(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                V.append(tuple(0.5 * (V[a][k] + V[b][k]) for k in range(3)))
                mid[key] = len(V) - 1
            return mid[key]

        G = []
        for a, b, c in F:
            ab, bc, ca = midpoint(a, b), midpoint(b, c), midpoint(c, a)
            G += [(a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca)]
        F = G
    out = []
    for p in V:
        r = math.sqrt(sum(x * x for x in p))
        u = [x / r for x in p]
        d2 = u[0] ** 2 + (u[1] - 1) ** 2 + u[2] ** 2  # squared distance to the north pole
        scale = 1 + 0.6 * math.exp(-d2 / 0.15)
        out.append([x * scale for x in u])
    return out, F


def write_atomic(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir")
    parser.add_argument("--levels", type=int, default=6, help="subdivisions (default 6: 32,768 faces)")
    args = parser.parse_args()
    if not 1 <= args.levels <= 8:
        sys.exit(f"make_edit_case.py: --levels = {args.levels}: expected 1 to 8")
    os.makedirs(args.out_dir, exist_ok=True)
    V, F = horned_sphere(args.levels)
    lines = ["OFF", f"{len(V)} {len(F)} 0"]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in V]
    lines += [f"3 {a} {b} {c}" for a, b, c in F]
    mesh = os.path.join(args.out_dir, "horned_sphere.off")
    write_atomic(mesh, "\n".join(lines) + "\n")
    spec = {
        "description": "A horned sphere's tip pulled sideways and down (made by scripts/make_edit_case.py).",
        "mesh": "horned_sphere.off",
        "prompt": "a horn",
        "handles": [{"vertex": 2, "offset": [0.35, -0.15, 0.0]}],
        "region": {"sphere": {"center": [0.0, 1.2, 0.0], "radius": 0.9}},
        "prior": "none",
        "iterations": 200,
    }
    write_atomic(os.path.join(args.out_dir, "horned_sphere.json"), json.dumps(spec, indent=2) + "\n")
    print(f"{mesh}: {len(V)} vertices, {len(F)} faces")


if __name__ == "__main__":
    main()
