#include "renderer/explicit_scene.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <utility>

#include "common/interrupt.h"
#include "formats/micro_geometry.h"
#include "formats/pack.h"
#include "formats/pack_cache.h"
#include "renderer/textured_mesh.h"
#include "renderer/tile_map.h"

namespace loom::render {

namespace {

// A texture's micro-geometry, read from its pack.
struct MicroGeometry {
  std::vector<Vec3> vertices;
  std::vector<uint32_t> triangles;
  std::vector<uint32_t> materials;  // per triangle, offset into the explicit mesh's materials
};

// Appends its materials to `out` (named texture/index). The pack comes from
// the scene's PackCache, so every blob's checksum was verified, not only those
// of the micro-geometry read here: a corrupt pack is refused whatever the
// method reads from it (3 to 10 ms for the demo's 7 to 12 MB packs).
Result<MicroGeometry> load_texture_micro_geometry(const SceneTexture& texture, const PackReader& pack, Mesh& out) {
  if (pack.header().triangle_count == 0)
    return error("{}: the pack has no micro-geometry, so it has no explicit form", texture.pack.string());
  auto mesh = loom::read_micro_geometry(pack);
  if (!mesh) return mesh.status();
  MicroGeometry g;
  g.vertices = std::move(mesh->positions);
  g.triangles = std::move(mesh->indices);
  const auto base = static_cast<uint32_t>(out.materials.size());
  for (MeshMaterial& mat : mesh->materials) {
    mat.name = texture.name + "/" + mat.name;
    out.materials.push_back(std::move(mat));
  }
  for (uint32_t fm : mesh->face_materials) g.materials.push_back(base + fm);
  return g;
}

void append_triangle(Mesh& mesh, Vec3 a, Vec3 b, Vec3 c, uint32_t material) {
  const auto base = static_cast<uint32_t>(mesh.positions.size());
  mesh.positions.insert(mesh.positions.end(), {a, b, c});
  mesh.indices.insert(mesh.indices.end(), {base, base + 1, base + 2});
  mesh.face_materials.push_back(material);
}

}  // namespace

Result<Mesh> build_explicit_mesh(const Scene& scene, size_t max_triangles, const std::string& limit_reason) {
  max_triangles = std::min(max_triangles, kMaxExplicitTriangles);
  const std::string why = limit_reason.empty() ? std::string() : " (" + limit_reason + ")";
  Mesh out;
  const std::string source = scene.path.empty() ? std::string("scene") : scene.path.string();
  for (const SceneMaterial& m : scene.materials) {
    MeshMaterial mat;
    mat.name = m.name;
    mat.reflectance = m.albedo;
    mat.emission = m.emission;
    out.materials.push_back(mat);
  }
  // By pack file (formats/pack_cache.h: by device and inode), read once however
  // many textures name it and however often they are used.
  PackCache packs;
  std::map<const PackReader*, MicroGeometry> micro;
  // A texture's micro-geometry, read once per pack file.
  const auto micro_of = [&](const SceneObject& obj) -> Result<const MicroGeometry*> {
    const SceneTexture& texture = scene.textures[size_t(obj.texture)];
    auto pack = packs.open(texture.pack);
    if (!pack) return error("{}: {}: {}", source, obj.location, pack.message());
    auto it = micro.find(pack->get());
    if (it == micro.end()) {
      auto g = load_texture_micro_geometry(texture, **pack, out);
      if (!g) return error("{}: {}: {}", source, obj.location, g.message());
      it = micro.emplace(pack->get(), std::move(g).value()).first;
    }
    return &it->second;
  };
  for (const SceneObject& obj : scene.objects) {
    if (obj.type == ObjectType::kMesh && obj.texture >= 0) {
      auto mesh = load_mesh(obj.file);
      if (!mesh) return error("{}: {}: {}", source, obj.location, mesh.message());
      auto mapped = map_textured_mesh(*mesh, obj.repeat_m, obj.repeat_n, obj.file.string());
      if (!mapped) return error("{}: {}: {}", source, obj.location, mapped.message());
      auto g = micro_of(obj);
      if (!g) return g.status();
      double most = double(out.triangle_count());
      for (const TexturedTriangle& t : *mapped) most += tiles_overlapped(t) * double((*g)->triangles.size() / 3);
      if (most > double(max_triangles))
        return error("{}: {}: the explicit form could have up to {:.3g} triangles here, more than {}{}", source,
                     obj.location, most, max_triangles, why);
      for (const TexturedTriangle& t : *mapped) {
        if (interrupted()) return interrupted_status();
        lay_micro_geometry(t, (*g)->vertices, (*g)->triangles, (*g)->materials, out);
      }
    } else if (obj.type == ObjectType::kMesh) {
      auto mesh = load_mesh(obj.file);
      if (!mesh) return error("{}: {}: {}", source, obj.location, mesh.message());
      if (out.triangle_count() + mesh->triangle_count() > max_triangles)
        return error("{}: {}: the scene would have more than {} triangles with this mesh's {}{}", source, obj.location,
                     max_triangles, mesh->triangle_count(), why);
      const auto base = static_cast<uint32_t>(out.materials.size());
      if (obj.material < 0) out.materials.insert(out.materials.end(), mesh->materials.begin(), mesh->materials.end());
      for (size_t t = 0; t < mesh->triangle_count(); ++t) {
        const uint32_t material = obj.material >= 0 ? uint32_t(obj.material) : base + mesh->face_materials[t];
        append_triangle(out, mesh->positions[mesh->indices[3 * t]], mesh->positions[mesh->indices[3 * t + 1]],
                        mesh->positions[mesh->indices[3 * t + 2]], material);
      }
    } else if (obj.texture < 0) {
      const auto& v = obj.vertices;
      append_triangle(out, v[0], v[1], v[2], uint32_t(obj.material));
      append_triangle(out, v[0], v[2], v[3], uint32_t(obj.material));
    } else {
      auto micro_geometry = micro_of(obj);
      if (!micro_geometry) return micro_geometry.status();
      const MicroGeometry& g = **micro_geometry;
      const size_t tiles = size_t(obj.repeat_m) * size_t(obj.repeat_n);
      if (out.triangle_count() + tiles * (g.triangles.size() / 3) > max_triangles)
        return error("{}: {}: the explicit form would have more than {} triangles ({} tiles of {}){}", source,
                     obj.location, max_triangles, tiles, g.triangles.size() / 3, why);
      const TileMap map(obj.vertices, obj.repeat_m, obj.repeat_n);
      std::vector<Vec3> placed(g.vertices.size());
      for (int j = 0; j < obj.repeat_n; ++j) {
        if (interrupted()) return interrupted_status();  // a row of tiles at a time
        for (int i = 0; i < obj.repeat_m; ++i) {
          for (size_t k = 0; k < g.vertices.size(); ++k) placed[k] = map.world_from_tile(i, j, g.vertices[k]);
          for (size_t f = 0; f + 2 < g.triangles.size(); f += 3)
            append_triangle(out, placed[g.triangles[f]], placed[g.triangles[f + 1]], placed[g.triangles[f + 2]],
                            g.materials[f / 3]);
        }
      }
    }
  }
  return out;
}

}  // namespace loom::render
