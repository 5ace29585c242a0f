// Orientation and clipping of a raw sample to the tile prism (CGAL).
//
// One of the two CGAL files of sample preparation (see sample_mesh_ops.h); it
// costs a minute to compile, so nothing else lives here.
//
// Clipping uses Polygon_mesh_processing's corefinement against the box
// [0,1]^2 x [z_min - 1, z_max + 1], with self-intersections allowed (woven strands
// interpenetrate) and the volume not closed (the tiling closes the cut). A
// corefinement visitor copies a face's material to the pieces it is split into.
// Where the clipped result would not be a manifold CGAL only refines the mesh
// along the box; faces whose centroid lies outside the tile are then removed
// here, so both cases end the same way.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <exception>
#include <numeric>
#include <unordered_map>
#include <vector>

#include <CGAL/Polygon_mesh_processing/bbox.h>
#include <CGAL/Polygon_mesh_processing/clip.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/repair_degeneracies.h>

#include "baker/sample_cgal_mesh.h"
#include "baker/sample_mesh_ops.h"

namespace loom::bake::detail {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;

// Which connected component each polygon of an oriented soup belongs to
// (polygons sharing an edge are connected), and whether the component is closed
// (every edge shared by exactly two of its polygons).
struct Components {
  std::vector<uint32_t> of_face;
  std::vector<bool> closed;
};

uint32_t find_root(std::vector<uint32_t>& parent, uint32_t i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];
    i = parent[i];
  }
  return i;
}

Components connected_components(const std::vector<std::array<size_t, 3>>& polygons) {
  const auto n = static_cast<uint32_t>(polygons.size());
  std::vector<uint32_t> parent(n);
  std::iota(parent.begin(), parent.end(), 0u);
  struct EdgeUse {
    uint32_t first_face;
    uint32_t count;
  };
  std::unordered_map<uint64_t, EdgeUse> edges;
  edges.reserve(3 * size_t(n));
  for (uint32_t f = 0; f < n; ++f) {
    for (int k = 0; k < 3; ++k) {
      const uint64_t a = polygons[f][k], b = polygons[f][(k + 1) % 3];
      const uint64_t key = (std::min(a, b) << 32) | std::max(a, b);
      auto [it, inserted] = edges.try_emplace(key, EdgeUse{f, 0});
      ++it->second.count;
      if (!inserted) parent[find_root(parent, f)] = find_root(parent, it->second.first_face);
    }
  }
  Components c;
  c.of_face.resize(n);
  std::vector<uint32_t> label(n, UINT32_MAX);
  uint32_t count = 0;
  for (uint32_t f = 0; f < n; ++f) {
    const uint32_t r = find_root(parent, f);
    if (label[r] == UINT32_MAX) label[r] = count++;
    c.of_face[f] = label[r];
  }
  c.closed.assign(count, true);
  for (const auto& [key, use] : edges)
    if (use.count != 2) c.closed[c.of_face[use.first_face]] = false;
  return c;
}

// Removes degenerate faces (collinear corners) and returns how many faces went.
size_t remove_degenerates(CgalMesh& m) {
  const size_t before = m.mesh.number_of_faces();
  PMP::remove_degenerate_faces(m.mesh);
  return before - std::min(before, size_t(m.mesh.number_of_faces()));
}

// Gives faces that have no material yet (made by a repair step that has no
// visitor) the material of a neighbour.
void inherit_missing_materials(CgalMesh& m) {
  for (bool changed = true; changed;) {
    changed = false;
    for (const FaceIndex f : m.mesh.faces()) {
      if (m.material[f] != kNoMaterial) continue;
      for (const FaceIndex g : CGAL::faces_around_face(m.mesh.halfedge(f), m.mesh)) {
        if (g != SurfaceMesh::null_face() && m.material[g] != kNoMaterial) {
          m.material[f] = m.material[g];
          changed = true;
          break;
        }
      }
    }
  }
}

// Copies a face's material to the faces it is split into by the corefinement.
// The visitor is copied by value inside CGAL, so its state lives outside it.
struct MaterialTracker {
  const SurfaceMesh* mesh = nullptr;
  MaterialMap material;
  uint32_t current = kNoMaterial;
};

class MaterialVisitor : public PMP::Corefinement::Default_visitor<SurfaceMesh> {
 public:
  explicit MaterialVisitor(MaterialTracker* tracker) : tracker_(tracker) {}
  void before_subface_creations(FaceIndex f_old, SurfaceMesh& tm) {
    if (&tm == tracker_->mesh) tracker_->current = tracker_->material[f_old];
  }
  void after_subface_created(FaceIndex f_new, SurfaceMesh& tm) {
    if (&tm == tracker_->mesh) tracker_->material[f_new] = tracker_->current;
  }

 private:
  MaterialTracker* tracker_;
};

// Cut vertices come out of the corefinement on the box's planes up to rounding;
// they are put exactly on the tile's sides, and every vertex inside the tile.
float snap_to_tile(double v) {
  constexpr double kSnap = 1e-7;
  if (v <= kSnap) return 0.0f;
  if (v >= 1.0 - kSnap) return 1.0f;
  return std::clamp(static_cast<float>(v), 0.0f, 1.0f);
}

}  // namespace

Result<Mesh> orient_components(const Mesh& mesh, const std::string& source, OrientStats* stats) {
  std::vector<Point3> points;
  points.reserve(mesh.positions.size());
  for (const Vec3& p : mesh.positions) points.emplace_back(p.x, p.y, p.z);
  std::vector<std::array<size_t, 3>> polygons(mesh.triangle_count());
  for (size_t t = 0; t < polygons.size(); ++t)
    polygons[t] = {mesh.indices[3 * t], mesh.indices[3 * t + 1], mesh.indices[3 * t + 2]};
  try {
    PMP::orient_polygon_soup(points, polygons);
  } catch (const std::exception& e) {
    return error("{}: orienting the sample's faces failed: {}", source, e.what());
  }

  // Closed components turn outward (positive signed volume, taken about the
  // component's mean vertex to keep the sum well conditioned); open ones toward
  // the front when they clearly face one way. Both sums in double.
  const Components comps = connected_components(polygons);
  const size_t n_comp = comps.closed.size();
  std::vector<std::array<double, 3>> centre(n_comp, {0, 0, 0});
  std::vector<double> corner_count(n_comp, 0);
  for (size_t f = 0; f < polygons.size(); ++f) {
    for (const size_t v : polygons[f]) {
      auto& c = centre[comps.of_face[f]];
      c[0] += points[v].x();
      c[1] += points[v].y();
      c[2] += points[v].z();
    }
    corner_count[comps.of_face[f]] += 3;
  }
  for (size_t c = 0; c < n_comp; ++c)
    for (double& x : centre[c]) x /= corner_count[c];
  std::vector<double> volume(n_comp, 0), normal_z(n_comp, 0), area(n_comp, 0);
  for (size_t f = 0; f < polygons.size(); ++f) {
    const size_t c = comps.of_face[f];
    std::array<std::array<double, 3>, 3> q;
    for (int k = 0; k < 3; ++k) {
      const Point3& p = points[polygons[f][k]];
      q[k] = {p.x() - centre[c][0], p.y() - centre[c][1], p.z() - centre[c][2]};
    }
    const std::array<double, 3> e1{q[1][0] - q[0][0], q[1][1] - q[0][1], q[1][2] - q[0][2]};
    const std::array<double, 3> e2{q[2][0] - q[0][0], q[2][1] - q[0][1], q[2][2] - q[0][2]};
    const std::array<double, 3> n{e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                                  e1[0] * e2[1] - e1[1] * e2[0]};
    volume[c] += (q[0][0] * n[0] + q[0][1] * n[1] + q[0][2] * n[2]) / 6.0;
    normal_z[c] += 0.5 * n[2];
    area[c] += 0.5 * std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
  }
  std::vector<bool> flip(n_comp, false);
  OrientStats local;
  for (size_t c = 0; c < n_comp; ++c) {
    if (comps.closed[c]) {
      ++local.closed_components;
      flip[c] = volume[c] < 0;
    } else {
      ++local.open_components;
      flip[c] = normal_z[c] < -0.1 * area[c];
    }
    if (flip[c]) ++local.flipped_components;
  }
  local.duplicated_vertices = points.size() - mesh.positions.size();
  if (stats) *stats = local;

  Mesh out;
  out.materials = mesh.materials;
  out.face_materials = mesh.face_materials;
  out.positions.reserve(points.size());
  for (const Point3& p : points)
    out.positions.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
  out.indices.reserve(3 * polygons.size());
  for (size_t f = 0; f < polygons.size(); ++f) {
    const auto& p = polygons[f];
    const bool r = flip[comps.of_face[f]];
    out.indices.insert(out.indices.end(), {static_cast<uint32_t>(p[0]), static_cast<uint32_t>(r ? p[2] : p[1]),
                                           static_cast<uint32_t>(r ? p[1] : p[2])});
  }
  return out;
}

Result<Mesh> clip_to_tile(const Mesh& mesh, const std::string& source, ClipStats* stats) {
  auto built = to_cgal_mesh(mesh, source);
  if (!built) return built.status();
  CgalMesh& m = *built;
  ClipStats local;
  try {
    local.removed_degenerate += remove_degenerates(m);
    const CGAL::Bbox_3 box = PMP::bbox(m.mesh);
    if (m.mesh.number_of_faces() > 0 &&
        (box.xmin() < 0 || box.xmax() > 1 || box.ymin() < 0 || box.ymax() > 1)) {
      local.clipped = true;
      const Kernel::Iso_cuboid_3 prism(0, 0, box.zmin() - 1, 1, 1, box.zmax() + 1);
      MaterialTracker tracker{&m.mesh, m.material};
      PMP::clip(m.mesh, prism,
                CGAL::parameters::allow_self_intersections(true).visitor(MaterialVisitor(&tracker)));
      // What CGAL could not cut away (see the top of the file).
      constexpr double kOutside = 1e-9;
      std::vector<FaceIndex> outside;
      for (const FaceIndex f : m.mesh.faces()) {
        double cx = 0, cy = 0;
        for (const VertexIndex v : CGAL::vertices_around_face(m.mesh.halfedge(f), m.mesh)) {
          cx += m.mesh.point(v).x() / 3.0;
          cy += m.mesh.point(v).y() / 3.0;
        }
        if (cx < -kOutside || cx > 1 + kOutside || cy < -kOutside || cy > 1 + kOutside) outside.push_back(f);
      }
      for (const FaceIndex f : outside) CGAL::Euler::remove_face(m.mesh.halfedge(f), m.mesh);
      inherit_missing_materials(m);
      local.removed_degenerate += remove_degenerates(m);
    }
    inherit_missing_materials(m);
    m.mesh.collect_garbage();
  } catch (const std::exception& e) {
    return error("{}: clipping the sample to the tile failed in CGAL: {}", source, e.what());
  }
  if (stats) *stats = local;
  return from_cgal_mesh(m, mesh.materials, [](double x, double y, double z) {
    return Vec3(snap_to_tile(x), snap_to_tile(y), static_cast<float>(z));
  });
}

}  // namespace loom::bake::detail
