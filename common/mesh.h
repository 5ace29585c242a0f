// Triangle meshes in memory: indexed triangles with a material per face.
//
// What the mesh files (formats/mesh_io.h), the baker's sample preparation and
// the renderer's explicit scene share. A material is the Lambertian part Loom
// renders: reflectance, diffuse transmittance of thin sheets and emission.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "common/math.h"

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
  // Texture coordinates per triangle corner (3 per triangle, in the order of
  // `indices`) when the file gives every corner one (OBJ vt, PLY u v or s t);
  // empty otherwise, with the first triangle that lacks them here.
  std::vector<Vec2> corner_uvs;
  size_t first_triangle_without_uvs = 0;

  size_t triangle_count() const { return indices.size() / 3; }
  bool has_uvs() const { return !indices.empty() && corner_uvs.size() == indices.size(); }
};

}  // namespace loom
