// Triangle meshes and their loaders (OBJ+MTL, PLY).
//
// A mesh is indexed triangles with a material per face. OBJ materials come from
// the MTL's Kd (reflectance), Ke (emission) and Tf (diffuse transmittance of thin
// sheets); PLY faces take material 0 unless a per-face "material" property exists.
// Polygons with more than three vertices are fan-triangulated. Every error names
// the file and, where it has one, the line.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "common/math.h"
#include "common/status.h"

namespace loom {

struct MeshMaterial {
  std::string name;
  Rgb reflectance{0.8f, 0.8f, 0.8f};
  Rgb transmittance{0, 0, 0};
  Rgb emission{0, 0, 0};
};

struct Mesh {
  std::vector<Vec3> positions;
  std::vector<uint32_t> indices;         // 3 per triangle
  std::vector<uint32_t> face_materials;  // 1 per triangle, index into materials
  std::vector<MeshMaterial> materials;   // at least one when there are faces

  size_t triangle_count() const { return indices.size() / 3; }
};

// Limits every loader enforces before allocating (absurd files are refused).
inline constexpr size_t kMaxMeshVertices = size_t(1) << 26;
inline constexpr size_t kMaxMeshTriangles = size_t(1) << 26;

// Loads .obj (with its .mtl) or .ply by extension; refuses NaN/infinite
// coordinates and out-of-range indices.
Result<Mesh> load_mesh(const std::filesystem::path& path);
Result<Mesh> load_obj(const std::filesystem::path& path);
Result<Mesh> load_ply(const std::filesystem::path& path);

// Writes OBJ + MTL (mtl beside it, same stem), atomically.
Status write_obj(const std::filesystem::path& path, const Mesh& mesh);

}  // namespace loom
