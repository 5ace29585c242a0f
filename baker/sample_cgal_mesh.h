// Loom Mesh <-> CGAL Surface_mesh, for the two CGAL files of sample preparation
// (sample_clip.cpp, sample_remesh.cpp) and nothing else: it includes CGAL.
//
// The kernel is CGAL's exact predicates / inexact constructions one (what
// Polygon_mesh_processing's clipping and remeshing are built for); points are
// doubles, so Loom's floats convert exactly on the way in. Each face carries its
// material index in the property "f:loom_material".
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Surface_mesh.h>

#include "common/mesh.h"
#include "common/status.h"

namespace loom::bake::detail {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point3 = Kernel::Point_3;
using SurfaceMesh = CGAL::Surface_mesh<Point3>;
using VertexIndex = SurfaceMesh::Vertex_index;
using FaceIndex = SurfaceMesh::Face_index;
using MaterialMap = SurfaceMesh::Property_map<FaceIndex, uint32_t>;

// A face the material bookkeeping missed (a bug if it survives).
inline constexpr uint32_t kNoMaterial = std::numeric_limits<uint32_t>::max();

struct CgalMesh {
  SurfaceMesh mesh;
  MaterialMap material;
};

// Builds the surface mesh with faces in the mesh's order. Fails (naming `source`)
// where a triangle would make the surface non-manifold.
inline Result<CgalMesh> to_cgal_mesh(const Mesh& mesh, const std::string& source) {
  CgalMesh out;
  out.material = out.mesh.add_property_map<FaceIndex, uint32_t>("f:loom_material", kNoMaterial).first;
  out.mesh.reserve(static_cast<SurfaceMesh::size_type>(mesh.positions.size()),
                   static_cast<SurfaceMesh::size_type>(3 * mesh.triangle_count()),
                   static_cast<SurfaceMesh::size_type>(mesh.triangle_count()));
  for (const Vec3& p : mesh.positions) out.mesh.add_vertex(Point3(p.x, p.y, p.z));
  for (size_t t = 0; t < mesh.triangle_count(); ++t) {
    const FaceIndex f = out.mesh.add_face(VertexIndex(mesh.indices[3 * t]), VertexIndex(mesh.indices[3 * t + 1]),
                                          VertexIndex(mesh.indices[3 * t + 2]));
    if (f == SurfaceMesh::null_face())
      return error("{}: triangle {} makes the surface non-manifold (an edge shared by more than two "
                   "triangles, or two triangles with opposite orientations); it cannot be prepared",
                   source, t);
    out.material[f] = mesh.face_materials[t];
  }
  return out;
}

// Converts back (removed elements skipped), with `materials` as the table and
// each vertex transformed by `fix` (snapping, clamping). Faces the bookkeeping
// missed take material 0; `missed` counts them.
template <typename Fix>
Mesh from_cgal_mesh(const CgalMesh& in, const std::vector<MeshMaterial>& materials, Fix&& fix,
                    size_t* missed = nullptr) {
  Mesh out;
  out.materials = materials;
  std::vector<uint32_t> id(in.mesh.num_vertices(), std::numeric_limits<uint32_t>::max());
  out.positions.reserve(in.mesh.number_of_vertices());
  for (const VertexIndex v : in.mesh.vertices()) {
    const Point3& p = in.mesh.point(v);
    id[v.idx()] = static_cast<uint32_t>(out.positions.size());
    out.positions.push_back(fix(p.x(), p.y(), p.z()));
  }
  size_t missing = 0;
  out.indices.reserve(3 * in.mesh.number_of_faces());
  out.face_materials.reserve(in.mesh.number_of_faces());
  std::vector<uint32_t> corners;
  for (const FaceIndex f : in.mesh.faces()) {
    uint32_t m = in.material[f];
    if (m >= materials.size()) {
      m = 0;
      ++missing;
    }
    corners.clear();
    for (const VertexIndex v : CGAL::vertices_around_face(in.mesh.halfedge(f), in.mesh))
      corners.push_back(id[v.idx()]);
    // Both algorithms output triangles; a polygon would be fanned.
    for (size_t k = 2; k < corners.size(); ++k) {
      out.indices.insert(out.indices.end(), {corners[0], corners[k - 1], corners[k]});
      out.face_materials.push_back(m);
    }
  }
  if (missed) *missed = missing;
  return out;
}

}  // namespace loom::bake::detail
