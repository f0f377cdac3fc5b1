#!/usr/bin/env python3
"""Writes the glTF 2.0 models of scenes/models/ (used by scenes/datasets/*.yaml).

Pure Python (no numpy): each model is an indexed triangle mesh with per-vertex normals, in
metres, centred on its bounding box, one primitive with the buffer embedded as base64.
Usage: scripts/make_models.py [OUT_DIR]   (default: scenes/models beside this script)
"""
import base64
import json
import math
import os
import struct
import sys


def write_gltf(path, positions, normals, indices, name):
    pos = b"".join(struct.pack("<3f", *p) for p in positions)
    nrm = b"".join(struct.pack("<3f", *n) for n in normals)
    idx = b"".join(struct.pack("<I", i) for i in indices)
    buf = pos + nrm + idx
    lo = [min(p[k] for p in positions) for k in range(3)]
    hi = [max(p[k] for p in positions) for k in range(3)]
    doc = {
        "asset": {"version": "2.0", "generator": "sltwin scripts/make_models.py"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": name}],
        "meshes": [{"name": name, "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2, "mode": 4}]}],
        "buffers": [{"byteLength": len(buf), "uri": "data:application/octet-stream;base64," + base64.b64encode(buf).decode()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(pos), "target": 34962},
            {"buffer": 0, "byteOffset": len(pos), "byteLength": len(nrm), "target": 34962},
            {"buffer": 0, "byteOffset": len(pos) + len(nrm), "byteLength": len(idx), "target": 34963},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(positions), "type": "VEC3", "min": lo, "max": hi},
            {"bufferView": 1, "componentType": 5126, "count": len(normals), "type": "VEC3"},
            {"bufferView": 2, "componentType": 5125, "count": len(indices), "type": "SCALAR"},
        ],
    }
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    os.replace(tmp, path)


def torus(R, r, nu, nv):
    P, N, I = [], [], []
    for i in range(nu):
        u = 2 * math.pi * i / nu
        for j in range(nv):
            v = 2 * math.pi * j / nv
            n = (math.cos(u) * math.cos(v), math.sin(u) * math.cos(v), math.sin(v))
            P.append(((R + r * math.cos(v)) * math.cos(u), (R + r * math.cos(v)) * math.sin(u), r * math.sin(v)))
            N.append(n)
    for i in range(nu):
        for j in range(nv):
            a, b = i * nv + j, ((i + 1) % nu) * nv + j
            c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
            I += [a, b, c, a, c, d]
    return P, N, I


def extrude(profile, depth):
    """A prism of a counter-clockwise polygon (convex pieces not needed: fan from vertex 0 is
    only used for the L, whose fan triangles stay inside). Flat normals: each face has its
    own vertices."""
    P, N, I = [], [], []
    h = depth / 2
    n = len(profile)
    for k in range(n):  # sides
        (x0, y0), (x1, y1) = profile[k], profile[(k + 1) % n]
        ex, ey = x1 - x0, y1 - y0
        L = math.hypot(ex, ey)
        nx, ny = ey / L, -ex / L
        base = len(P)
        P += [(x0, y0, -h), (x1, y1, -h), (x1, y1, h), (x0, y0, h)]
        N += [(nx, ny, 0)] * 4
        I += [base, base + 1, base + 2, base, base + 2, base + 3]
    return P, N, I


def l_bracket():
    # An L profile, 80 x 60 mm, 12 mm thick, 40 mm deep; caps triangulated by hand.
    prof = [(0, 0), (0.08, 0), (0.08, 0.012), (0.012, 0.012), (0.012, 0.06), (0, 0.06)]
    P, N, I = extrude(prof, 0.04)
    caps = [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]]
    for z, nz in ((0.02, 1), (-0.02, -1)):
        base = len(P)
        P += [(x, y, z) for x, y in prof]
        N += [(0, 0, nz)] * len(prof)
        for t in caps:
            I += [base + t[0], base + t[1], base + t[2]] if nz > 0 else [base + t[0], base + t[2], base + t[1]]
    return P, N, I


def centred(P):
    c = [(min(p[k] for p in P) + max(p[k] for p in P)) / 2 for k in range(3)]
    return [tuple(p[k] - c[k] for k in range(3)) for p in P]


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenes", "models")
    os.makedirs(out, exist_ok=True)
    P, N, I = torus(0.05, 0.016, 64, 24)
    write_gltf(os.path.join(out, "torus.gltf"), centred(P), N, I, "torus")
    P, N, I = l_bracket()
    write_gltf(os.path.join(out, "bracket.gltf"), centred(P), N, I, "bracket")


if __name__ == "__main__":
    main()
