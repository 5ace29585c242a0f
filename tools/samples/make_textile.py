#!/usr/bin/python3
"""Translucent textile sample: a plain weave of thin ribbons (single sheets).

Four warp ribbons run along y (centred at x = 1/8, 3/8, 5/8, 7/8) and four weft
ribbons along x (at the same y), each a zero-thickness sheet of width
2 * HALF_WIDTH, slightly crowned across its width, whose height follows
AMPLITUDE * cos(4 pi s): over one crossing, under the next, period 1/2 along the
ribbon and 1 for the whole pattern. Narrow square gaps (side
0.25 - 2 * HALF_WIDTH) let light straight through; the sheets themselves are
translucent (Tf, diffuse transmittance), so most transmitted light is
scattered. Ribbons run one row past the tile sides with rows at exactly 0 and
1, so clipping yields matching seams. Faces point to +z.

Writes assets/samples/textile.obj + textile.mtl.
Usage: python3 tools/samples/make_textile.py [OUT_FOLDER]
"""

import math
import os
import sys

import sample_mesh as sm

HALF_WIDTH = 0.105  # half the ribbon width, tile units (< 1/8 keeps ribbons apart)
AMPLITUDE = 0.03    # height of the over-under path
CROWN = 0.008       # extra height at a ribbon's middle, falling to 0 at its edges
STEPS = 40          # rows per tile along a ribbon
ACROSS = 6          # segments across a ribbon
COUNT = 4           # ribbons per tile in each direction (even: the weave repeats)


def centre(k):
    return (k + 0.5) / COUNT


def warp_height(j, y):
    """Height of warp j (along y) on its centre line: over weft 0 when j is even."""
    return AMPLITUDE * math.cos(2 * math.pi * (COUNT / 2) * (y - centre(0)) + math.pi * j)


def weft_height(i, x):
    return -AMPLITUDE * math.cos(2 * math.pi * (COUNT / 2) * (x - centre(0)) + math.pi * i)


def crown(offset):
    """Extra height at `offset` across a ribbon from its centre line."""
    u = offset / HALF_WIDTH
    return CROWN * (1 - u * u)


def check_no_intersection(samples=41):
    """At every crossing the upper ribbon stays above the lower one; returns
    the smallest vertical gap between them."""
    offsets = [HALF_WIDTH * (2 * k / (samples - 1) - 1) for k in range(samples)]
    worst = math.inf
    for j in range(COUNT):
        for i in range(COUNT):
            over = math.copysign(1.0, warp_height(j, centre(i)) - weft_height(i, centre(j)))
            for dx in offsets:
                for dy in offsets:
                    warp = warp_height(j, centre(i) + dy) + crown(dx)
                    weft = weft_height(i, centre(j) + dx) + crown(dy)
                    worst = min(worst, over * (warp - weft))
    if worst <= 0:
        raise AssertionError(f"ribbons intersect (gap {worst})")
    return worst


def build():
    mesh = sm.MeshBuilder()
    warp_material = mesh.material(sm.Material("linen_warp", (0.62, 0.60, 0.55), (0.25, 0.25, 0.25)))
    weft_material = mesh.material(sm.Material("linen_weft", (0.58, 0.56, 0.52), (0.25, 0.25, 0.25)))
    stations = sm.periodic_stations(STEPS)
    across = [HALF_WIDTH * (2 * k / ACROSS - 1) for k in range(ACROSS + 1)]
    for j in range(COUNT):
        # Rows advance along +y, points along +x: the front normal is +z.
        rows = [[(centre(j) + d, s, warp_height(j, s) + crown(d)) for d in across] for s in stations]
        mesh.add_grid(rows, warp_material)
    for i in range(COUNT):
        # Rows advance along +x, points along -y: the front normal is +z.
        rows = [[(s, centre(i) - d, weft_height(i, s) + crown(d)) for d in across] for s in stations]
        mesh.add_grid(rows, weft_material)
    p = mesh.positions
    for a, b, c, _ in mesh.triangles:
        assert sm.cross(sm.sub(p[b], p[a]), sm.sub(p[c], p[a]))[2] > 0, "a face points down"
    return mesh


def main():
    folder = sm.output_folder(sys.argv)
    gap = check_no_intersection()
    mesh = build()
    z_min, z_max = mesh.z_range()
    obj = mesh.write_obj(os.path.join(folder, "textile.obj"), [
        "Loom sample: translucent textile, plain weave of thin ribbons, 4 x 4 per tile.",
        "Tile units, period 1 in x and y, z up; written by tools/samples/make_textile.py.",
    ])
    print(f"{obj}: {len(mesh.triangles)} triangles, z in [{z_min:.4f}, {z_max:.4f}], "
          f"ribbons at least {gap:.4f} apart, gaps {(1 - 2 * COUNT * HALF_WIDTH) ** 2:.1%} of the tile")


if __name__ == "__main__":
    main()
