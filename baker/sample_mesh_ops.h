// The CGAL steps of sample preparation, in Loom's types (internal to baker/).
//
// sample_prepare.cpp orchestrates; these functions live in sample_clip.cpp and
// sample_remesh.cpp, the only files that include CGAL (they build in the small
// loom_baker_cgal library: CGAL is slow to compile and adds -frounding-math).
// Every function keeps a material per face and turns CGAL's exceptions into a
// Status naming `source`.
#pragma once

#include <cstddef>
#include <string>

#include "common/mesh.h"
#include "common/status.h"

namespace loom::bake::detail {

struct OrientStats {
  size_t closed_components = 0;
  size_t open_components = 0;
  size_t flipped_components = 0;       // components whose every face was reversed
  size_t duplicated_vertices = 0;      // added to cut non-manifold or non-orientable places
};

// Orients every connected component consistently (CGAL's orient_polygon_soup,
// which duplicates vertices where the surface is not a manifold), then turns
// each closed component outward (positive signed volume) and each open one so
// that its area-weighted normal points to +z (the front) when it has a clear
// facing (|mean normal z| > 0.1); other open components keep their orientation.
// The mesh must have no triangle with a repeated vertex.
Result<Mesh> orient_components(const Mesh& mesh, const std::string& source, OrientStats* stats);

struct ClipStats {
  size_t removed_degenerate = 0;  // degenerate faces removed before and after the cut
  bool clipped = false;           // false when the mesh already lay inside the tile prism
};

// Cuts the mesh to the tile prism [0,1]^2 x R and keeps the inside (the cut is
// left open: the tiling closes it), then removes degenerate faces. Vertices on
// the cut lie exactly on x or y = 0 or 1; every vertex is clamped to the tile.
// The mesh must be a manifold (orient_components' output is).
Result<Mesh> clip_to_tile(const Mesh& mesh, const std::string& source, ClipStats* stats);

// Isotropic remeshing (CGAL's isotropic_remeshing, with a tangential relaxation
// of our own) toward edges of `target_edge_length`, projecting onto the input
// surface. Boundary edges and edges between faces of different materials are
// protected: neither split, collapsed, flipped nor moved. Before that, runs of
// short boundary edges are coarsened (a seam vertex only with its partner on
// the opposite side), so seams that shared their vertices still do. The caller
// splits protected edges to at most `target_edge_length` beforehand (CGAL
// requires them shorter than 4/3 of the target). With feature_angle_deg > 0,
// edges whose faces' normals differ by more than that angle (CGAL's
// detect_sharp_edges) are protected too (sharp features: the caller splits them
// beforehand, split_long_edges with sharp_only_deg); feature_edges counts them.
Result<Mesh> remesh_isotropic(const Mesh& mesh, double target_edge_length, int iterations,
                              const std::string& source, double feature_angle_deg = 0,
                              size_t* feature_edges = nullptr);

}  // namespace loom::bake::detail
