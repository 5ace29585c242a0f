// Isotropic remeshing of a clipped sample into micro-patches (CGAL).
//
// One of the two CGAL files of sample preparation (see sample_mesh_ops.h).
// Each iteration is one step of Polygon_mesh_processing's isotropic_remeshing
// (split long edges, collapse short ones, flip toward valence 6, project onto
// the input surface) followed by a tangential relaxation of our own, with:
// - the edges on the surface's boundary (the cuts on the tile's sides, and the
//   rims of holes and sheets) and the edges between faces of different
//   materials constrained and protected, so the seams keep exactly the vertices
//   the caller gave them and stay straight and matching across the tiling;
// - the material as the face patch map, which CGAL carries onto new faces;
// - projection onto the input surface of the vertex's own material (what CGAL
//   does by default), through one AABB tree per material built once.
// Why our own relaxation: CGAL 5.5's tangential_relaxation dereferences a null
// halfedge when a trial move leaves every face around a vertex degenerate
// (CGAL issue #7345); on voxel-lattice input (OpenVDB level sets) that happens,
// and it crashes. Ours is the same area-free "uniform weights" relaxation
// (move each free vertex toward the mean of its neighbours, within its tangent
// plane, then back onto the surface), with every trial move checked face by
// face and halved until no face flips or degenerates.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <optional>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Polygon_mesh_processing/detect_features.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>

#include "baker/sample_cgal_mesh.h"
#include "baker/sample_mesh_ops.h"

namespace loom::bake::detail {

namespace PMP = CGAL::Polygon_mesh_processing;

namespace {

using Vector3 = Kernel::Vector_3;
using Halfedge = SurfaceMesh::Halfedge_index;
using Edge = SurfaceMesh::Edge_index;
using ConstrainedMap = SurfaceMesh::Property_map<Edge, bool>;
using Primitive = CGAL::AABB_face_graph_triangle_primitive<SurfaceMesh>;
using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;

// How far (in target edge lengths) coarsening may move a boundary polyline:
// about the chordal error of the remeshed surface itself.
constexpr double kBoundaryDeviation = 0.05;

// Closest points on the input surface, per material.
class SurfaceProjector {
 public:
  SurfaceProjector(const CgalMesh& input, size_t material_count) : input_(input.mesh) {
    std::vector<std::vector<FaceIndex>> faces(material_count);
    for (const FaceIndex f : input_.faces()) faces[input.material[f]].push_back(f);
    trees_.resize(material_count);
    for (size_t k = 0; k < material_count; ++k) {
      if (faces[k].empty()) continue;
      trees_[k] = std::make_unique<Tree>(faces[k].begin(), faces[k].end(), input_);
      trees_[k]->accelerate_distance_queries();
    }
  }

  // Onto the surface of `material` (unchanged if it has none).
  Point3 operator()(const Point3& p, uint32_t material) const {
    if (material >= trees_.size() || !trees_[material]) return p;
    return trees_[material]->closest_point(p);
  }

 private:
  SurfaceMesh input_;  // the trees point into it
  std::vector<std::unique_ptr<Tree>> trees_;
};

Vector3 face_normal(const SurfaceMesh& mesh, FaceIndex f) {
  const Halfedge h = mesh.halfedge(f);
  const Point3& a = mesh.point(mesh.source(h));
  const Point3& b = mesh.point(mesh.target(h));
  const Point3& c = mesh.point(mesh.target(mesh.next(h)));
  return CGAL::cross_product(b - a, c - a);
}

// A vertex that must not move: on the boundary or on a constrained edge.
bool is_fixed(const CgalMesh& m, const ConstrainedMap& constrained, VertexIndex v) {
  for (const Halfedge h : CGAL::halfedges_around_target(v, m.mesh))
    if (m.mesh.is_border(h) || m.mesh.is_border(m.mesh.opposite(h)) || constrained[m.mesh.edge(h)]) return true;
  return false;
}

// One Gauss-Seidel sweep of tangential relaxation (see the top of the file).
void relax_tangentially(CgalMesh& m, const ConstrainedMap& constrained, const SurfaceProjector& project) {
  constexpr int kHalvings = 5;
  std::vector<FaceIndex> around;
  std::vector<Vector3> before;
  for (const VertexIndex v : m.mesh.vertices()) {
    if (m.mesh.is_isolated(v) || is_fixed(m, constrained, v)) continue;
    Vector3 sum(0, 0, 0), normal(0, 0, 0);
    int count = 0;
    around.clear();
    before.clear();
    for (const Halfedge h : CGAL::halfedges_around_target(v, m.mesh)) {
      sum = sum + (m.mesh.point(m.mesh.source(h)) - CGAL::ORIGIN);
      ++count;
      const FaceIndex f = m.mesh.face(h);
      around.push_back(f);
      before.push_back(face_normal(m.mesh, f));
      normal = normal + before.back();
    }
    const double normal_len2 = normal.squared_length();
    if (count == 0 || !(normal_len2 > 0)) continue;
    const Vector3 n = normal / std::sqrt(normal_len2);
    const Point3 p = m.mesh.point(v);
    const Point3 mean = CGAL::ORIGIN + sum / count;
    const Point3 goal = mean + ((p - mean) * n) * n;
    const uint32_t material = m.material[m.mesh.face(m.mesh.halfedge(v))];
    double frac = 1.0;
    bool moved = false;
    for (int attempt = 0; attempt < kHalvings && !moved; ++attempt, frac *= 0.5) {
      m.mesh.point(v) = project(p + frac * (goal - p), material);
      moved = true;
      for (size_t k = 0; k < around.size() && moved; ++k) {
        const Vector3 now = face_normal(m.mesh, around[k]);
        // Neither flipped nor (nearly) degenerate.
        moved = now * before[k] > 0 && now.squared_length() > 1e-6 * before[k].squared_length();
      }
    }
    if (!moved) m.mesh.point(v) = p;
  }
}

// The remesher's flips can join three collinear vertices of a straight seam
// into a flat triangle (a "cap"). Flipping the cap's longest edge gives two
// proper triangles and keeps every seam vertex, where removing the cap would
// drop its middle vertex from one side of the seam only. Caps whose longest
// edge is a boundary or a material border stay (they are dropped later).
void flip_away_caps(CgalMesh& m) {
  for (int pass = 0; pass < 4; ++pass) {
    bool changed = false;
    for (const FaceIndex f : m.mesh.faces()) {
      const Halfedge h0 = m.mesh.halfedge(f);
      const Halfedge h1 = m.mesh.next(h0), h2 = m.mesh.next(h1);
      const Point3& a = m.mesh.point(m.mesh.source(h0));
      const Point3& b = m.mesh.point(m.mesh.target(h0));
      const Point3& c = m.mesh.point(m.mesh.target(h1));
      if (!CGAL::collinear(a, b, c)) continue;
      Halfedge longest = h0;
      double best = CGAL::squared_distance(a, b);
      if (const double d = CGAL::squared_distance(b, c); d > best) {
        best = d;
        longest = h1;
      }
      if (const double d = CGAL::squared_distance(c, a); d > best) longest = h2;
      const Halfedge twin = m.mesh.opposite(longest);
      if (m.mesh.is_border(twin) || m.material[m.mesh.face(twin)] != m.material[f]) continue;
      const VertexIndex apex = m.mesh.target(m.mesh.next(longest));
      const VertexIndex other = m.mesh.target(m.mesh.next(twin));
      if (apex == other || m.mesh.halfedge(apex, other) != SurfaceMesh::null_halfedge()) continue;
      CGAL::Euler::flip_edge(longest, m.mesh);
      changed = true;
    }
    if (!changed) break;
  }
}

// Boundary polylines out of a fine mesh's clip carry many short edges (cut
// points 1e-4 apart where mesh edges fan out of a vertex beside a side). They
// are protected, so the remesher would keep them and fill the tile's rim with
// slivers. This coarsens them first: a boundary vertex between neighbours a and
// c goes (merged into the nearer one) when |a - c| <= max_edge and it lies within
// max_deviation of segment ac. A seam vertex goes only together with its
// partner on the opposite side (same y, z at x = 1 for x = 0, and so on), both
// merged toward partnered neighbours, so the seams keep sharing their vertices;
// corners stay. Collapses that would break the link condition or flip a
// triangle are skipped, for both partners alike.
size_t simplify_boundaries(CgalMesh& m, double max_edge, double max_deviation) {
  using Key = std::array<double, 3>;
  struct KeyHash {
    size_t operator()(const Key& k) const {
      size_t h = 0;
      for (const double v : k) h = h * 0x9e3779b97f4a7c15ULL ^ std::hash<double>()(v);
      return h;
    }
  };
  const auto key_of = [](const Point3& p) { return Key{p.x(), p.y(), p.z()}; };
  const auto sides_of = [](const Point3& p) {
    return unsigned(p.x() == 0) | unsigned(p.x() == 1) << 1 | unsigned(p.y() == 0) << 2 | unsigned(p.y() == 1) << 3;
  };
  struct Link {
    Halfedge in;  // the border halfedge ending at the vertex
    VertexIndex prev, next;
  };
  size_t removed = 0;
  for (int pass = 0; pass < 64; ++pass) {
    std::unordered_map<Key, VertexIndex, KeyHash> by_position;
    std::unordered_map<uint32_t, Link> links;  // vertex index -> its border neighbours
    std::unordered_map<uint32_t, int> border_in;
    for (const Halfedge h : m.mesh.halfedges()) {
      if (!m.mesh.is_border(h)) continue;
      const VertexIndex v = m.mesh.target(h);
      ++border_in[v.idx()];
      links[v.idx()] = {h, m.mesh.source(h), m.mesh.target(m.mesh.next(h))};
      by_position[key_of(m.mesh.point(v))] = v;
    }
    // The collapse of b into k, if it is allowed: the edge's halfedge from b to k.
    const auto collapsible = [&](VertexIndex b, VertexIndex& k) -> std::optional<Halfedge> {
      const auto it = links.find(b.idx());
      if (it == links.end() || border_in[b.idx()] != 1) return std::nullopt;
      const Link& l = it->second;
      const Point3 &pa = m.mesh.point(l.prev), &pb = m.mesh.point(b), &pc = m.mesh.point(l.next);
      const unsigned sb = sides_of(pb);
      if (sb != 0 && ((sb & (sb - 1)) != 0 || !(sides_of(pa) & sb) || !(sides_of(pc) & sb))) return std::nullopt;
      if (l.prev == l.next || CGAL::squared_distance(pa, pc) > max_edge * max_edge) return std::nullopt;
      if (CGAL::squared_distance(pb, Kernel::Segment_3(pa, pc)) > max_deviation * max_deviation) return std::nullopt;
      const double da = CGAL::squared_distance(pb, pa), dc = CGAL::squared_distance(pb, pc);
      k = (da < dc || (da == dc && key_of(pa) < key_of(pc))) ? l.prev : l.next;
      const auto [h, found] = CGAL::halfedge(b, k, m.mesh);
      if (!found || !CGAL::Euler::does_satisfy_link_condition(m.mesh.edge(h), m.mesh)) return std::nullopt;
      // No triangle around b may flip or degenerate when b moves onto k.
      const Point3 pk = m.mesh.point(k);
      for (const Halfedge g : CGAL::halfedges_around_target(b, m.mesh)) {
        const FaceIndex f = m.mesh.face(g);
        if (f == SurfaceMesh::null_face()) continue;
        const Point3 p1 = m.mesh.point(m.mesh.source(g));
        const Point3 p2 = m.mesh.point(m.mesh.target(m.mesh.next(g)));
        if (m.mesh.source(g) == k || m.mesh.target(m.mesh.next(g)) == k) continue;  // removed by the collapse
        const Vector3 before = CGAL::cross_product(pb - p1, p2 - p1);
        const Vector3 after = CGAL::cross_product(pk - p1, p2 - p1);
        if (!(before * after > 0) || !(after.squared_length() > 1e-6 * before.squared_length())) return std::nullopt;
      }
      return h;
    };
    const auto partner = [&](VertexIndex v) -> std::optional<VertexIndex> {
      Point3 p = m.mesh.point(v);
      const unsigned s = sides_of(p);
      Key k = key_of(p);
      if (s & 1u) k[0] = 1;
      else if (s & 4u) k[1] = 1;
      else return std::nullopt;
      const auto it = by_position.find(k);
      if (it == by_position.end()) return std::nullopt;
      return it->second;
    };
    // Candidates in a canonical (positional) order, so that both sides of a
    // seam decide alike.
    std::vector<VertexIndex> candidates;
    for (const auto& [idx, link] : links) {
      const unsigned s = sides_of(m.mesh.point(VertexIndex(idx)));
      if (s == 0 || s == 1u || s == 4u) candidates.push_back(VertexIndex(idx));  // rims, x = 0, y = 0
    }
    std::sort(candidates.begin(), candidates.end(), [&](VertexIndex a, VertexIndex b) {
      return key_of(m.mesh.point(a)) < key_of(m.mesh.point(b));
    });
    // A collapse changes the faces around its vertex: collapses of one pass
    // keep out of each other's one-rings, so the halfedges found stay valid.
    std::unordered_set<uint32_t> touched;
    const auto touch = [&](VertexIndex v) {
      touched.insert(v.idx());
      for (const VertexIndex w : CGAL::vertices_around_target(m.mesh.halfedge(v), m.mesh)) touched.insert(w.idx());
    };
    std::vector<std::pair<Halfedge, Point3>> collapses;  // halfedge b -> k, k's position
    for (const VertexIndex b : candidates) {
      if (touched.count(b.idx())) continue;
      VertexIndex k;
      const auto h = collapsible(b, k);
      if (!h || touched.count(k.idx())) continue;
      const bool on_seam = sides_of(m.mesh.point(b)) != 0;
      if (on_seam) {
        const auto b2 = partner(b), k2 = partner(k);
        if (!b2 || !k2 || touched.count(b2->idx()) || touched.count(k2->idx())) continue;
        VertexIndex k2_chosen;
        const auto h2 = collapsible(*b2, k2_chosen);
        if (!h2 || k2_chosen != *k2) continue;
        touch(*b2);
        collapses.emplace_back(*h2, m.mesh.point(*k2));
      }
      touch(b);
      collapses.emplace_back(*h, m.mesh.point(k));
    }
    if (collapses.empty()) break;
    for (const auto& [h, keep] : collapses) {
      const VertexIndex kept = CGAL::Euler::collapse_edge(m.mesh.edge(h), m.mesh);
      m.mesh.point(kept) = keep;
      ++removed;
    }
  }
  return removed;
}

}  // namespace

Result<Mesh> remesh_isotropic(const Mesh& mesh, double target_edge_length, int iterations,
                              const std::string& source, double feature_angle_deg, size_t* feature_edges) {
  if (!(target_edge_length > 0) || iterations < 1)
    return error("{}: remeshing needs a positive edge length and iteration count (got {} and {})", source,
                 target_edge_length, iterations);
  auto built = to_cgal_mesh(mesh, source);
  if (!built) return built.status();
  CgalMesh& m = *built;
  try {
    simplify_boundaries(m, target_edge_length, kBoundaryDeviation * target_edge_length);
  } catch (const std::exception& e) {
    return error("{}: coarsening the sample's boundary failed in CGAL: {}", source, e.what());
  }
  ConstrainedMap constrained = m.mesh.add_property_map<Edge, bool>("e:loom_constrained", false).first;
  for (const Edge e : m.mesh.edges()) {
    const Halfedge h = m.mesh.halfedge(e);
    const Halfedge o = m.mesh.opposite(h);
    constrained[e] = m.mesh.is_border(h) || m.mesh.is_border(o) ||
                     m.material[m.mesh.face(h)] != m.material[m.mesh.face(o)];
  }
  size_t features = 0;
  if (feature_angle_deg > 0) {
    try {
      auto sharp = m.mesh.add_property_map<Edge, bool>("e:loom_sharp", false).first;
      PMP::detect_sharp_edges(m.mesh, feature_angle_deg, sharp);
      for (const Edge e : m.mesh.edges())
        if (sharp[e] && !constrained[e]) {
          constrained[e] = true;
          ++features;
        }
      m.mesh.remove_property_map(sharp);
    } catch (const std::exception& e) {
      return error("{}: detecting the sample's feature edges failed in CGAL: {}", source, e.what());
    }
  }
  if (feature_edges) *feature_edges = features;
  try {
    const SurfaceProjector project(m, mesh.materials.size());
    const auto project_vertex = [&](VertexIndex v) {
      return project(m.mesh.point(v), m.material[m.mesh.face(m.mesh.halfedge(v))]);
    };
    for (int it = 0; it < iterations; ++it) {
      PMP::isotropic_remeshing(faces(m.mesh), target_edge_length, m.mesh,
                               CGAL::parameters::number_of_iterations(1)
                                   .number_of_relaxation_steps(0)
                                   .protect_constraints(true)
                                   .edge_is_constrained_map(constrained)
                                   .face_patch_map(m.material)
                                   .projection_functor(project_vertex));
      relax_tangentially(m, constrained, project);
    }
    flip_away_caps(m);
    m.mesh.collect_garbage();
  } catch (const std::exception& e) {
    return error("{}: remeshing the sample failed in CGAL: {}", source, e.what());
  }
  return from_cgal_mesh(m, mesh.materials, [](double x, double y, double z) {
    return Vec3(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
  });
}

}  // namespace loom::bake::detail
