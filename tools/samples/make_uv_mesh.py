#!/usr/bin/python3
"""Meshes with texture coordinates for textured-mesh scenes: a torus, an open
cylinder, a sphere and a wavy sheet (a curtain), as OBJ (v, vt, f v/vt), fronts
outward.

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
  sphere:   radius r about the origin, as a cube's six faces pushed onto the
            sphere (equal angles, so no tile is stretched more than about 1.4:1;
            a latitude-longitude sphere's tiles shrink to nothing at the poles).
            Face k takes u in [k/6, (k+1)/6] and all of v: give the scene repeat
            [6 m, m] for m x m tiles a face. The pattern breaks along the cube's
            edges (its faces meet turned), as on any cube-mapped sphere.
  sheet:    a curtain hanging in the x-y plane, width w and height h from
            x = -w/2, y = 0, waving along z with amplitude a and k waves across;
            u across, v up, its front facing +z.

Every shape may be moved by --at X Y Z (scene files place meshes as they are).

Usage: tools/samples/make_uv_mesh.py torus OUT.obj [--radii R r] [--segments U V]
       tools/samples/make_uv_mesh.py cylinder OUT.obj [--radius r] [--height h] [--segments U V]
       tools/samples/make_uv_mesh.py sphere OUT.obj [--radius r] [--segments N N]
       tools/samples/make_uv_mesh.py sheet OUT.obj [--width w] [--height h] [--waves a k] [--segments U V]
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


def normalized(p):
    n = math.sqrt(dot(p, p))
    return (p[0] / n, p[1] / n, p[2] / n)


def grid_mesh(point, outward, nu, nv, uv_of=lambda u, v: (u, v)):
    """Vertices on an (nu + 1) x (nv + 1) grid of (u, v); two triangles per cell,
    wound so that their normal points along outward(u, v); texture coordinates
    uv_of(u, v)."""
    verts, uvs = [], []
    for j in range(nv + 1):
        for i in range(nu + 1):
            u, v = i / nu, j / nv
            verts.append(point(u, v))
            uvs.append(uv_of(u, v))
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


def sphere_mesh(r, n):
    """Six n x n grids, one per cube face, pushed onto the sphere of radius r."""
    verts, uvs, faces = [], [], []
    axes = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    for k, normal in enumerate(axes):
        # e_u x e_v = normal: u, v counter-clockwise seen from outside.
        up = (0, 0, 1) if normal[1] != 0 else (0, 1, 0)
        e_v = up
        e_u = cross(e_v, normal)

        def point(u, v, normal=normal, e_u=e_u, e_v=e_v):
            a, b = math.tan((2 * u - 1) * math.pi / 4), math.tan((2 * v - 1) * math.pi / 4)
            c = tuple(normal[i] + a * e_u[i] + b * e_v[i] for i in range(3))
            return tuple(r * x for x in normalized(c))

        fv, fuv, ff = grid_mesh(point, lambda u, v, point=point: point(u, v), n, n,
                                lambda u, v, k=k: ((k + u) / 6, v))
        base = len(verts)
        verts += fv
        uvs += fuv
        faces += [(a + base, b + base, c + base) for a, b, c in ff]
    return verts, uvs, faces


def write_obj(path, verts, uvs, faces, comment, at=(0.0, 0.0, 0.0)):
    with open(path, "w") as f:
        f.write(f"# {comment}\n")
        for p in verts:
            f.write(f"v {p[0] + at[0]:.9g} {p[1] + at[1]:.9g} {p[2] + at[2]:.9g}\n")
        for t in uvs:
            f.write(f"vt {t[0]:.9g} {t[1]:.9g}\n")
        for a, b, c in faces:
            f.write(f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}\n")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("shape", choices=["torus", "cylinder", "sphere", "sheet"])
    p.add_argument("out")
    p.add_argument("--radii", type=float, nargs=2, default=[1.0, 0.35], metavar=("R", "r"))
    p.add_argument("--radius", type=float, default=0.5)
    p.add_argument("--height", type=float, default=None)
    p.add_argument("--width", type=float, default=2.0)
    p.add_argument("--waves", type=float, nargs=2, default=[0.08, 3.0], metavar=("a", "k"))
    p.add_argument("--segments", type=int, nargs=2, default=None, metavar=("U", "V"))
    p.add_argument("--at", type=float, nargs=3, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "Z"))
    a = p.parse_args()
    if not all(math.isfinite(c) for c in a.at):
        p.error("--at: expected three finite numbers")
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
    elif a.shape == "sphere":
        r = a.radius
        n, n2 = a.segments or (12, 12)
        if n != n2 or n < 1 or not r > 0:
            p.error("sphere: --segments N N (the same N, at least 1) and a positive --radius")
        verts, uvs, faces = sphere_mesh(r, n)
        comment = f"sphere r {r}, 6 cube faces of {n} x {n} segments, face k at u in [k/6, (k+1)/6]"
        write_obj(a.out, verts, uvs, faces, comment, a.at)
        print(f"make_uv_mesh: wrote {a.out}: {len(verts)} vertices, {len(faces)} triangles ({comment})")
        return
    elif a.shape == "sheet":
        w, h = a.width, a.height if a.height is not None else 2.0
        amp, k = a.waves
        nu, nv = a.segments or (48, 4)
        if not (w > 0 and h > 0):
            p.error("sheet: --width and --height must be positive")

        def point(u, v):
            return (w * (u - 0.5), h * v, amp * math.sin(2 * math.pi * k * u))

        def outward(u, v):
            return (-amp * 2 * math.pi * k * math.cos(2 * math.pi * k * u) / w, 0.0, 1.0)

        comment = f"wavy sheet {w} x {h}, amplitude {amp}, {k} waves, {nu} x {nv} segments, front +z"
    else:
        r, h = a.radius, a.height if a.height is not None else 1.5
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
    write_obj(a.out, verts, uvs, faces, comment, a.at)
    print(f"make_uv_mesh: wrote {a.out}: {len(verts)} vertices, {len(faces)} triangles ({comment})")


if __name__ == "__main__":
    main()
