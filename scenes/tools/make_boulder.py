#!/usr/bin/env python3
"""Writes scenes/meshes/boulder.obj: a lumpy closed boulder of 20 480 triangles.

    python3 scenes/tools/make_boulder.py > scenes/meshes/boulder.obj
    python3 scenes/tools/make_boulder.py 3 > small_boulder.obj   # 1 280 triangles

An icosahedron subdivided 5 times (or as many times as the first argument says) (20 * 4^5 triangles) on the unit sphere, each vertex
pushed out along its direction by a smooth deterministic bump field (radius 0.8-1.2),
faces counter-clockwise seen from outside (outward normals). Units are arbitrary; the
scene scales it.
"""
import math
import sys

t = (1 + 5 ** 0.5) / 2
verts = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t),
         (0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
verts = [tuple(c / math.sqrt(sum(x * x for x in v)) for c in v) for v in verts]
faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
for _ in range(int(sys.argv[1]) if len(sys.argv) > 1 else 5):
    cache = {}
    def mid(a, b):
        key = (min(a, b), max(a, b))
        if key not in cache:
            p = [(verts[a][i] + verts[b][i]) / 2 for i in range(3)]
            n = math.sqrt(sum(x * x for x in p))
            verts.append(tuple(x / n for x in p))
            cache[key] = len(verts) - 1
        return cache[key]
    new = []
    for a, b, c in faces:
        ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
        new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
    faces = new

def radius(x, y, z):
    return 1 + 0.12 * math.sin(3 * x + 1) * math.sin(2 * y + 2) * math.sin(4 * z + 0.5) \
             + 0.06 * math.sin(7 * x - 2 * z) * math.cos(5 * y + 3 * x)

print("\n".join("# " + l if l else "#" for l in __doc__.strip().splitlines()))
print("o boulder")
for x, y, z in verts:
    r = radius(x, y, z)
    print(f"v {r * x:.6f} {r * y:.6f} {r * z:.6f}")
for a, b, c in faces:
    print(f"f {a + 1} {b + 1} {c + 1}")
