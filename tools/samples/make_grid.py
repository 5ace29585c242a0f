#!/usr/bin/python3
"""Wire grid sample: mostly holes, the paper's case of "transparency" dominating.

One bar along x (centred on y = 0.5) and one along y (centred on x = 0.5) per
tile, both of square cross-section BAR x BAR centred on the macro plane z = 0.
They are welded at the centre: the solid is one closed, watertight surface (a
plus-shaped slab), not two boxes passing through each other. The arms run
MARGIN past the tile sides and are cut by vertices at exactly 0 and 1, so the
baker's clip leaves identical cross-sections on opposite sides. Holes cover
(1 - BAR)^2 of the tile.

Writes assets/samples/grid.obj + grid.mtl (metallic grey, Kd 0.5).
Usage: python3 tools/samples/make_grid.py [OUT_FOLDER]
"""

import os
import sys

import sample_mesh as sm

BAR = 0.08     # bar width and height, tile units
MARGIN = 0.05  # how far the arms run past the tile sides


def build():
    mesh = sm.MeshBuilder()
    metal = mesh.material(sm.Material("metal", (0.5, 0.5, 0.5)))
    lo, hi = 0.5 - BAR / 2, 0.5 + BAR / 2
    # Breakpoints of the plus shape along x and y: the arm ends, the tile sides,
    # the bar edges. Cell (i, j) of this 5 x 5 grid is solid when it lies in the
    # middle row or the middle column.
    cuts = [-MARGIN, 0.0, lo, hi, 1.0, 1.0 + MARGIN]
    cells = len(cuts) - 1
    middle = 2

    def solid(i, j):
        return 0 <= i < cells and 0 <= j < cells and (i == middle or j == middle)

    top, bottom = BAR / 2, -BAR / 2
    index = {}

    def vertex(i, j, z):
        key = (i, j, z)
        if key not in index:
            index[key] = mesh.add_vertices([(cuts[i], cuts[j], z)])
        return index[key]

    for i in range(cells):
        for j in range(cells):
            if not solid(i, j):
                continue
            # Top faces +z, bottom faces -z (counter-clockwise seen from outside).
            mesh.add_quad(vertex(i, j, top), vertex(i + 1, j, top), vertex(i + 1, j + 1, top),
                          vertex(i, j + 1, top), metal)
            mesh.add_quad(vertex(i, j, bottom), vertex(i, j + 1, bottom),
                          vertex(i + 1, j + 1, bottom), vertex(i + 1, j, bottom), metal)
            # Side walls where the neighbour is empty; each faces the empty cell.
            if not solid(i - 1, j):  # wall at x = cuts[i], facing -x
                mesh.add_quad(vertex(i, j, bottom), vertex(i, j, top), vertex(i, j + 1, top),
                              vertex(i, j + 1, bottom), metal)
            if not solid(i + 1, j):  # facing +x
                mesh.add_quad(vertex(i + 1, j, bottom), vertex(i + 1, j + 1, bottom),
                              vertex(i + 1, j + 1, top), vertex(i + 1, j, top), metal)
            if not solid(i, j - 1):  # facing -y
                mesh.add_quad(vertex(i, j, bottom), vertex(i + 1, j, bottom),
                              vertex(i + 1, j, top), vertex(i, j, top), metal)
            if not solid(i, j + 1):  # facing +y
                mesh.add_quad(vertex(i, j + 1, bottom), vertex(i, j + 1, top),
                              vertex(i + 1, j + 1, top), vertex(i + 1, j + 1, bottom), metal)
    if mesh.signed_volume() <= 0:
        raise AssertionError("the grid faces inward")
    return mesh


def main():
    folder = sm.output_folder(sys.argv)
    mesh = build()
    expected = BAR * BAR * (2 * (1 + 2 * MARGIN) - BAR)
    if abs(mesh.signed_volume() - expected) > 1e-9:
        raise AssertionError(f"volume {mesh.signed_volume()} != {expected}: not watertight")
    z_min, z_max = mesh.z_range()
    obj = mesh.write_obj(os.path.join(folder, "grid.obj"), [
        "Loom sample: wire grid, one square bar along x and one along y per tile, welded.",
        "Tile units, period 1 in x and y, z up; written by tools/samples/make_grid.py.",
    ])
    print(f"{obj}: {len(mesh.triangles)} triangles, z in [{z_min:.4f}, {z_max:.4f}], "
          f"holes {(1 - BAR) ** 2:.1%} of the tile")


if __name__ == "__main__":
    main()
