// The periodic seams of a clipped sample (docs/design.md §2), internal to baker/.
//
// Clipping leaves the surface open where it crossed the tile's sides. In the
// infinite tiling the cut on x = 0 meets the cut on x = 1 of the neighbouring
// tile, so the two must coincide once moved by one period (and y = 0 with
// y = 1); otherwise the tiled surface has cracks or steps, i.e. the sample is
// not periodic. measure_seams() says by how much they differ;
// refine_boundaries() makes matching seams share their vertices (so the tiled
// surface is watertight up to float rounding) and splits long constrained edges
// ahead of the remesher, identically on both sides of a seam.
#pragma once

#include <array>
#include <cstddef>

#include "common/mesh.h"

namespace loom::bake::detail {

// A vertex this close to a tile side (tile units) lies on it.
inline constexpr double kOnSide = 1e-6;

struct SeamReport {
  // Largest distance from a point of the cut on one side, moved by one period,
  // to the cut on the opposite side, both ways (tile units). Infinite when
  // geometry is cut on one side only.
  double mismatch_x = 0;  // x = 0 against x = 1
  double mismatch_y = 0;  // y = 0 against y = 1
  // Boundary edges on x = 0, x = 1, y = 0, y = 1 (an edge lying in a side's
  // plane with its triangle inside the tile).
  std::array<size_t, 4> cut_edges{};
  // Boundary edges on no side: rims of holes and of thin sheets.
  size_t interior_boundary_edges = 0;
};

SeamReport measure_seams(const Mesh& mesh);

// Makes opposite seams share their vertices: a vertex of the cut on x = 1 (y = 1)
// within `seam_tolerance` of one on x = 0 (y = 0), moved by one period, takes its
// coordinates; every cut edge then gains the opposite cut's vertices (moved by
// one period) that lie on it within `seam_tolerance`. Then, when
// `max_edge_length` > 0, splits every boundary edge and every edge between two
// materials into equal parts no longer than that. Points on an edge are computed
// from its endpoints taken in lexicographic order, so matching edges on opposite
// sides get bitwise the same points (but for the side coordinate). Triangles
// that gain points are fanned: from the opposite corner when one edge gained
// points, otherwise from their centroid. Materials are kept.
Mesh refine_boundaries(const Mesh& mesh, double seam_tolerance, double max_edge_length);

// Split-only refinement (sample_split.cpp): bisects edges shared by exactly two
// triangles that are longer than `max_edge_length`, longest first (so each
// split edge is the longest of both its triangles: longest-edge bisection,
// which keeps the smallest angle above half the input's), until none is left
// or the next split would exceed `max_triangles`. Boundary edges, non-manifold
// edges and edges lying in a tile side are never split (refine_boundaries
// handles the boundary, identically on both sides of a seam). New vertices are
// edge midpoints and new triangles lie in their parent's plane: the surface is
// unchanged. With sharp_only_deg > 0, only edges whose triangles' normals
// differ by more than that angle (feature edges) are split (ahead of
// remeshing with those edges protected). Materials are kept.
Mesh split_long_edges(const Mesh& mesh, double max_edge_length, size_t max_triangles, double sharp_only_deg = 0);

// The smallest altitude of a triangle whose three vertices all lie on edges the
// remesher protects (boundary, material border, or feature edges: normals
// differing by more than feature_angle_deg); infinite when there is none. A
// strip narrower than the target edge between protected lines (a thin slat's
// face, a thin strand's flank) cannot be remeshed isotropically: CGAL's
// remesher then spends its time on collapses it may not make (minutes) and
// rounds what it can.
double narrowest_protected_triangle(const Mesh& mesh, double feature_angle_deg);

}  // namespace loom::bake::detail
