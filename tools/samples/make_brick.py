#!/usr/bin/python3
"""Brick wall sample: running bond, two courses per tile, as one height relief.

Courses run along x; each tile holds two courses of height 0.5 and one brick
length (1) per course, the upper course shifted by half a brick, so the tile is
the smallest period of a running bond. Brick faces lie on the macro plane
z = 0; the mortar joints (width 2 * HALF_JOINT) are grooves at z = -DEPTH. The
surface is a single sheet over the whole tile (no holes): flat tops at the two
heights joined by vertical walls, front side up. It spans [-MARGIN, 1 + MARGIN]
with vertices at exactly 0 and 1, so clipping to the tile cuts along matching
lines on opposite sides.

Writes assets/samples/brick.obj + brick.mtl (reddish brick, light grey mortar).
Usage: python3 tools/samples/make_brick.py [OUT_FOLDER]
"""

import math
import os
import sys

import sample_mesh as sm

HALF_JOINT = 0.025  # half the mortar joint width, tile units
DEPTH = 0.04        # mortar groove depth below the brick faces
MARGIN = 0.05       # how far the relief runs past the tile sides
COURSE = 0.5        # course height (two courses per tile)


def is_mortar(x, y):
    """Whether the tile point (x, y) (any real numbers, wrapped) is a joint."""
    yy = y % 1.0
    course_phase = yy % COURSE
    if min(course_phase, COURSE - course_phase) < HALF_JOINT:
        return True  # bed joint between courses
    course = int(yy // COURSE)
    xx = (x - 0.5 * course) % 1.0  # head joints of course c sit at x = c/2 (mod 1)
    return min(xx, 1.0 - xx) < HALF_JOINT


def breakpoints(offsets):
    points = {round(v, 9) for v in (-MARGIN, 0.0, 1.0, 1.0 + MARGIN)}
    for k in range(-1, 3):
        for o in offsets:
            v = k + o
            if -MARGIN < v < 1.0 + MARGIN:
                points.add(round(v, 9))
    return sorted(points)


def build():
    mesh = sm.MeshBuilder()
    brick = mesh.material(sm.Material("brick", (0.55, 0.25, 0.18)))
    mortar = mesh.material(sm.Material("mortar", (0.7, 0.7, 0.7)))
    joints = [0.0, 0.5]
    xs = breakpoints([j + s * HALF_JOINT for j in joints for s in (-1, 1)])
    ys = breakpoints([j + s * HALF_JOINT for j in (0.0, COURSE) for s in (-1, 1)])
    nx, ny = len(xs) - 1, len(ys) - 1

    def height(i, j):
        return -DEPTH if is_mortar(0.5 * (xs[i] + xs[i + 1]), 0.5 * (ys[j] + ys[j + 1])) else 0.0

    index = {}

    def vertex(i, j, z):
        key = (i, j, z)
        if key not in index:
            index[key] = mesh.add_vertices([(xs[i], ys[j], z)])
        return index[key]

    for i in range(nx):
        for j in range(ny):
            z = height(i, j)
            material = mortar if z < 0 else brick
            mesh.add_quad(vertex(i, j, z), vertex(i + 1, j, z), vertex(i + 1, j + 1, z),
                          vertex(i, j + 1, z), material)
            # Walls where this (brick) cell is higher than its neighbour, facing
            # the lower neighbour (the air side of the sheet).
            if z == 0.0:
                low = -DEPTH
                if i + 1 < nx and height(i + 1, j) < 0:  # wall at x = xs[i+1], facing +x
                    mesh.add_quad(vertex(i + 1, j, low), vertex(i + 1, j + 1, low),
                                  vertex(i + 1, j + 1, z), vertex(i + 1, j, z), brick)
                if i > 0 and height(i - 1, j) < 0:  # facing -x
                    mesh.add_quad(vertex(i, j, low), vertex(i, j, z), vertex(i, j + 1, z),
                                  vertex(i, j + 1, low), brick)
                if j + 1 < ny and height(i, j + 1) < 0:  # facing +y
                    mesh.add_quad(vertex(i, j + 1, low), vertex(i, j + 1, z),
                                  vertex(i + 1, j + 1, z), vertex(i + 1, j + 1, low), brick)
                if j > 0 and height(i, j - 1) < 0:  # facing -y
                    mesh.add_quad(vertex(i, j, low), vertex(i + 1, j, low), vertex(i + 1, j, z),
                                  vertex(i, j, z), brick)
    return mesh, xs, ys


def main():
    folder = sm.output_folder(sys.argv)
    mesh, xs, ys = build()
    # The relief must not depend on which period it is read in.
    for x in xs[:-1]:
        for y in ys[:-1]:
            assert is_mortar(x + 1e-6, y + 1e-6) == is_mortar(x + 1 + 1e-6, y + 1e-6)
    mortar_fraction = sum(
        is_mortar((a + 0.5) / 400, (b + 0.5) / 400) for a in range(400) for b in range(400)) / 160000
    z_min, z_max = mesh.z_range()
    obj = mesh.write_obj(os.path.join(folder, "brick.obj"), [
        "Loom sample: brick wall, running bond, 2 courses per tile, mortar grooves.",
        "Tile units, period 1 in x and y, z up; written by tools/samples/make_brick.py.",
    ])
    print(f"{obj}: {len(mesh.triangles)} triangles, z in [{z_min:.4f}, {z_max:.4f}], "
          f"mortar {mortar_fraction:.1%} of the tile")
    assert math.isclose(z_min, -DEPTH) and z_max == 0.0


if __name__ == "__main__":
    main()
