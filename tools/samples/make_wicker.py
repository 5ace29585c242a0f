#!/usr/bin/python3
"""Wickerwork sample (the paper's running example): a plain over-under weave.

Per tile, two warp strands run along y (at x = 0.25, 0.75) and two weft strands
along x (at y = 0.25, 0.75). Each strand is a closed tube of elliptic
cross-section (width 2 * HALF_WIDTH, thickness 2 * HALF_HEIGHT) whose centre
rises and falls as AMPLITUDE * cos(2 pi s): over at one crossing, under at the
next, so the pattern repeats with period 1. Square holes of side
0.5 - 2 * HALF_WIDTH open between the strands. Strands run one ring step past
both tile sides (rings sit exactly at 0 and 1), so the baker's clip cuts along
identical rings on opposite sides: the seams match exactly.

Writes assets/samples/wicker.obj + wicker.mtl (straw-coloured, two shades).
Usage: python3 tools/samples/make_wicker.py [OUT_FOLDER]
"""

import math
import os
import sys

import sample_mesh as sm

HALF_WIDTH = 0.17    # semi-axis across the strand, in the tile plane (tile units)
HALF_HEIGHT = 0.045  # semi-axis along z
AMPLITUDE = 0.055    # height of the over-under path; > HALF_HEIGHT keeps strands apart
STEPS = 40           # ring stations per tile along a strand
RING = 14            # vertices per ring


def warp_height(j, y):
    """Centre height of warp j (along y): over weft 0 at y = 0.25 when j is even."""
    return AMPLITUDE * math.cos(2 * math.pi * (y - 0.25) + math.pi * j)


def weft_height(i, x):
    """Centre height of weft i (along x): the opposite phase of the warps."""
    return -AMPLITUDE * math.cos(2 * math.pi * (x - 0.25) + math.pi * i)


def check_no_interpenetration(samples=61):
    """Samples every crossing square and checks that the lower strand's top stays
    below the upper strand's bottom (both cross-sections are vertical ellipses).
    Returns the smallest vertical gap, tile units."""
    offsets = [HALF_WIDTH * (2 * k / (samples - 1) - 1) for k in range(samples)]

    def half_thickness(d):
        return HALF_HEIGHT * math.sqrt(max(0.0, 1 - (d / HALF_WIDTH) ** 2))

    worst = math.inf
    for j in range(2):
        for i in range(2):
            over = math.copysign(1.0, warp_height(j, 0.25 + 0.5 * i) - weft_height(i, 0.25 + 0.5 * j))
            for dx in offsets:
                for dy in offsets:
                    warp = warp_height(j, 0.25 + 0.5 * i + dy)
                    weft = weft_height(i, 0.25 + 0.5 * j + dx)
                    gap = over * (warp - weft) - half_thickness(dx) - half_thickness(dy)
                    worst = min(worst, gap)
    if worst <= 0:
        raise AssertionError(f"strands interpenetrate (gap {worst})")
    return worst


def build():
    mesh = sm.MeshBuilder()
    warp_material = mesh.material(sm.Material("straw_warp", (0.75, 0.60, 0.35)))
    weft_material = mesh.material(sm.Material("straw_weft", (0.72, 0.56, 0.31)))
    stations = sm.periodic_stations(STEPS)
    for j in range(2):
        x = 0.25 + 0.5 * j
        centers = [(x, s, warp_height(j, s)) for s in stations]
        sm.add_swept_tube(mesh, centers, (1.0, 0.0, 0.0), HALF_WIDTH, HALF_HEIGHT, RING, warp_material)
    for i in range(2):
        y = 0.25 + 0.5 * i
        centers = [(s, y, weft_height(i, s)) for s in stations]
        sm.add_swept_tube(mesh, centers, (0.0, 1.0, 0.0), HALF_WIDTH, HALF_HEIGHT, RING, weft_material)
    return mesh


def main():
    folder = sm.output_folder(sys.argv)
    gap = check_no_interpenetration()
    mesh = build()
    z_min, z_max = mesh.z_range()
    obj = mesh.write_obj(os.path.join(folder, "wicker.obj"), [
        "Loom sample: wickerwork, plain over-under weave, 2 warp + 2 weft strands per tile.",
        "Tile units, period 1 in x and y, z up; written by tools/samples/make_wicker.py.",
    ])
    print(f"{obj}: {len(mesh.triangles)} triangles, z in [{z_min:.4f}, {z_max:.4f}], "
          f"strands at least {gap:.4f} apart")


if __name__ == "__main__":
    main()
