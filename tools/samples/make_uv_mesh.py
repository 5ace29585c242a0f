#!/usr/bin/python3
"""Meshes with texture coordinates for textured-mesh scenes: a torus and an
open cylinder, as OBJ (v, vt, f v/vt), fronts outward.

Texture coordinates run over [0, 1] along each parameter; the seams (u = 0 and
u = 1, and the torus's v = 0 and v = 1) repeat their vertices with the other
coordinate, so a scene's integer "repeat" makes the two sides whole tiles
apart. Every triangle winds counter-clockwise in texture space seen from its
front (the outward side), as Loom's textured meshes require.

  torus:    centre radius R, tube radius r, about the y axis; u along the big
            circle, v around the tube. Its tiles are stretched (R + r) / (R - r)
            between the outer and inner equator, in the u direction only: give
            the scene repeat [m, n] with m / n about R / r.
  cylinder: radius r, height h, about the y axis from y = 0; u around, v up.

Usage: tools/samples/make_uv_mesh.py torus OUT.obj [--radii R r] [--segments U V]
       tools/samples/make_uv_mesh.py cylinder OUT.obj [--radius r] [--height h] [--segments U V]
"""

import argparse
import math
import sys


def torus_point(R, r, u, v):
    a, b = 2 * math.pi * u, 2 * math.pi * v
    ring = R + r * math.cos(b)
    return (ring * math.cos(a), r * math.sin(b), ring * math.sin(a))


def cylinder_point(r, h, u, v):
    a = 2 * math.pi * u
    return (r * math.cos(a), h * v, r * math.sin(a))


def sub(p, q):
    return (p[0] - q[0], p[1] - q[1], p[2] - q[2])


def cross(p, q):
    return (p[1] * q[2] - p[2] * q[1], p[2] * q[0] - p[0] * q[2], p[0] * q[1] - p[1] * q[0])


def dot(p, q):
    return p[0] * q[0] + p[1] * q[1] + p[2] * q[2]


def grid_mesh(point, outward, nu, nv):
    """Vertices on an (nu + 1) x (nv + 1) grid of (u, v); two triangles per cell,
    wound so that their normal points along outward(u, v)."""
    verts, uvs = [], []
    for j in range(nv + 1):
        for i in range(nu + 1):
            u, v = i / nu, j / nv
            verts.append(point(u, v))
            uvs.append((u, v))
    # (u, v) counter-clockwise: (i, j) (i+1, j) (i+1, j+1). Check which way the
    # surface's du x dv points, and mirror u in the winding if it points inward.
    p00, p10, p01 = point(0.3, 0.3), point(0.3 + 1e-4, 0.3), point(0.3, 0.3 + 1e-4)
    normal = cross(sub(p10, p00), sub(p01, p00))
    if dot(normal, outward(0.3, 0.3)) < 0:
        sys.exit("make_uv_mesh: the parameterization's front faces inward; swap u for 1 - u")
    faces = []
    for j in range(nv):
        for i in range(nu):
            a = j * (nu + 1) + i
            b, c, d = a + 1, a + nu + 2, a + nu + 1
            faces += [(a, b, c), (a, c, d)]
    return verts, uvs, faces


def write_obj(path, verts, uvs, faces, comment):
    with open(path, "w") as f:
        f.write(f"# {comment}\n")
        for p in verts:
            f.write(f"v {p[0]:.9g} {p[1]:.9g} {p[2]:.9g}\n")
        for t in uvs:
            f.write(f"vt {t[0]:.9g} {t[1]:.9g}\n")
        for a, b, c in faces:
            f.write(f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}\n")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("shape", choices=["torus", "cylinder"])
    p.add_argument("out")
    p.add_argument("--radii", type=float, nargs=2, default=[1.0, 0.35], metavar=("R", "r"))
    p.add_argument("--radius", type=float, default=0.5)
    p.add_argument("--height", type=float, default=1.5)
    p.add_argument("--segments", type=int, nargs=2, default=None, metavar=("U", "V"))
    a = p.parse_args()
    if a.shape == "torus":
        R, r = a.radii
        if not (0 < r < R):
            p.error("--radii: expected 0 < r < R")
        nu, nv = a.segments or (48, 24)

        def point(u, v):
            # u runs so that du x dv points out of the tube: the big circle clockwise seen from +y.
            return torus_point(R, r, -u, v)

        def outward(u, v):
            c = torus_point(R, 0, -u, v)
            return sub(point(u, v), c)

        comment = f"torus R {R} r {r}, {nu} x {nv} segments, u along the big circle, v around the tube"
    else:
        r, h = a.radius, a.height
        nu, nv = a.segments or (48, 8)

        def point(u, v):
            return cylinder_point(r, h, -u, v)

        def outward(u, v):
            q = point(u, v)
            return (q[0], 0.0, q[2])

        comment = f"open cylinder r {r} h {h}, {nu} x {nv} segments, u around, v up"
    if nu < 3 or nv < 1:
        p.error("--segments: at least 3 around and 1 along")
    verts, uvs, faces = grid_mesh(point, outward, nu, nv)
    write_obj(a.out, verts, uvs, faces, comment)
    print(f"make_uv_mesh: wrote {a.out}: {len(verts)} vertices, {len(faces)} triangles ({comment})")


if __name__ == "__main__":
    main()
