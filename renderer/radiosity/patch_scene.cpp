#include "renderer/radiosity/patch_scene.h"

#include <cmath>
#include <limits>
#include <map>
#include <utility>

#include "formats/mesh_io.h"
#include "common/stats.h"
#include "renderer/explicit_scene.h"
#include "renderer/radiosity/contacts.h"
#include "renderer/radiosity/radiosity.h"

namespace loom::render {

namespace {

// Takes raw pointers to the tables of a mapped, verified pack.
Result<RadiosityTexture> open_texture(std::shared_ptr<const PackReader> pack) {
  const int n = pack->header().bins_per_axis;
  RadiosityTexture tx(std::move(pack), n);
  tx.levels = tx.pack->header().levels;
  tx.count = tx.bins.count();
  for (int b = 0; b < tx.count; ++b) tx.proj.push_back(float(tx.bins.proj_solid_angle(b)));
  for (Side side : {Side::kFront, Side::kBack}) {
    const auto s = size_t(side);
    for (int l = 0; l < tx.levels; ++l) {
      auto brdf = tx.pack->brdf(side, l);
      if (!brdf) return brdf.status();
      auto btdf = tx.pack->btdf(side, l);
      if (!btdf) return btdf.status();
      auto transparency = tx.pack->transparency(side, l);
      if (!transparency) return transparency.status();
      tx.brdf[s].push_back(brdf->data().data());
      tx.btdf[s].push_back(btdf->data().data());
      tx.transparency[s].push_back(transparency->data().data());
      tx.table_bytes += (brdf->data().size() + btdf->data().size() + transparency->data().size()) * sizeof(float);
    }
  }
  return tx;
}

}  // namespace

Result<std::shared_ptr<const RadiosityTextures>> open_radiosity_textures(const Scene& scene, bool explicit_form) {
  const std::string source = scene.path.empty() ? std::string("scene") : scene.path.string();
  if (scene.textures.size() > kMaxRadiosityTextures)
    return error("{}: the scene defines {} textures, more than the {} radiosity and gathering handle", source,
                 scene.textures.size(), kMaxRadiosityTextures);
  auto textures = std::make_shared<RadiosityTextures>();
  textures->list.resize(scene.textures.size());
  PackCache packs;
  std::map<const PackReader*, std::shared_ptr<const RadiosityTexture>> by_pack;
  for (const SceneObject& obj : scene.objects) {
    if (obj.texture < 0 || explicit_form) continue;
    if (size_t(obj.texture) >= scene.textures.size())
      return error("{}: {}: the texture is out of range", source, obj.location);
    auto& slot = textures->list[size_t(obj.texture)];
    if (slot) continue;
    auto pack = packs.open(scene.textures[size_t(obj.texture)].pack);
    if (!pack) return error("{}: {}: {}", source, obj.location, pack.message());
    std::shared_ptr<const RadiosityTexture>& shared = by_pack[pack->get()];
    if (!shared) {
      auto tx = open_texture(*pack);
      if (!tx) return error("{}: {}: {}", source, obj.location, tx.message());
      textures->table_bytes += tx->table_bytes;
      shared = std::make_shared<const RadiosityTexture>(std::move(tx).value());
    }
    slot = shared;
  }
  textures->pack_files = packs.files();
  textures->mapped_bytes = packs.mapped_bytes();
  return std::shared_ptr<const RadiosityTextures>(std::move(textures));
}

uint32_t push_node(std::vector<RadiosityNode>& nodes, std::vector<Rgb>& radiance, RadiosityNode n) {
  n.offset = radiance.size();
  radiance.resize(radiance.size() + 2 * size_t(n.bins));
  nodes.push_back(n);
  return uint32_t(nodes.size() - 1);
}

Result<InitialPatches> make_initial_patches(const Scene& scene, const RadiosityOptions& options,
                                            const RadiosityTextures& textures, const std::string& source) {
  InitialPatches out;
  // Limits, before any patch is made: the count, and the memory of the initial
  // patches' nodes and radiance (radiance and gathered, both sides, per bin).
  const uint64_t budget = memory_budget_bytes(kMaxMemoryBytes);
  const uint64_t max_patches = std::min(options.max_patches, kMaxRadiosityPatches);
  uint64_t planned_patches = 0, planned_bytes = 0;
  auto plan = [&](uint64_t patches, uint64_t bins, const std::string& where) -> Status {
    planned_patches += patches;
    planned_bytes += patches * (sizeof(RadiosityNode) + 4 * bins * sizeof(Rgb));
    if (planned_patches > max_patches)
      return error("{}: {}: the scene has more than {} initial patches (quads, mesh triangles and texture tiles) for "
                   "{}; {}",
                   source, where, max_patches, options.max_patches < kMaxRadiosityPatches ? "this method" : "radiosity",
                   options.patch_limit_hint);
    if (planned_bytes > budget)
      return error("{}: {}: the initial radiosity patches alone would need {:.1f} GiB, more than the {:.1f} GiB limit "
                   "(this machine's memory, at most {} GiB); lower the repeat or simplify the meshes",
                   source, where, double(planned_bytes) / double(1u << 30), double(budget) / double(1u << 30),
                   kMaxMemoryBytes >> 30);
    return Status::ok();
  };
  // The opened texture an object names (null: none, or not opened).
  const auto texture_of = [&](const SceneObject& obj) -> const RadiosityTexture* {
    if (obj.texture < 0 || size_t(obj.texture) >= textures.list.size()) return nullptr;
    return textures.list[size_t(obj.texture)].get();
  };
  if (!options.explicit_form)
    for (const SceneObject& obj : scene.objects) {
      if (obj.type == ObjectType::kMesh) continue;  // counted when loaded
      const RadiosityTexture* tx = texture_of(obj);
      LOOM_RETURN_IF_ERROR(plan(tx ? uint64_t(obj.repeat_m) * uint64_t(obj.repeat_n) : 1,
                                tx ? uint64_t(tx->count) : 1, obj.location));
    }

  // Plain quads, mesh triangles and textured tiles, in scene order.
  auto add_patch = [&](const std::array<Vec3, 4>& corners, bool triangle, int texture, Rgb albedo, Rgb transmittance,
                       Rgb emission, TileRef tile = TileRef(), int32_t triangle_map = -1) {
    RadiosityNode n;
    n.corners = corners;
    n.triangle = triangle;
    n.area = quad_area(n.corners);
    if (!(n.area > 0)) return;  // degenerate: no area, nothing to exchange
    n.root = static_cast<uint32_t>(out.nodes.size());
    n.texture = int16_t(texture);
    n.bins = texture >= 0 ? uint16_t(textures.list[size_t(texture)]->count) : 1;
    n.albedo = albedo;
    n.transmittance = transmittance;
    n.emitted_exitance = emission * kPi;
    n.exitance = {n.emitted_exitance, Rgb()};
    init_node_geometry(n, corners);
    if (triangle_map >= 0) {
      // The tile frame's x is the texture's u axis in the triangle's plane.
      const Vec3 du = out.textured_triangles[size_t(triangle_map)].du;
      const Vec3 t = du - n.normal * dot(du, n.normal);
      if (length(t) > 0) n.tangent = normalize(t);
    }
    const uint32_t id = push_node(out.nodes, out.radiance, n);
    if (texture < 0) out.radiance[out.nodes[id].offset] = emission;
    if (tile.map >= 0) {
      out.tiles.resize(out.nodes.size());
      out.tiles[id] = tile;
    }
    if (triangle_map >= 0) {
      out.triangle_map.resize(out.nodes.size(), -1);
      out.triangle_map[id] = triangle_map;
    }
  };
  if (options.explicit_form) {
    // The explicit scene (renderer/explicit_scene.h): every triangle a patch.
    auto mesh = build_explicit_mesh(scene);
    if (!mesh) return mesh.status();
    LOOM_RETURN_IF_ERROR(plan(mesh->triangle_count(), 1, "the explicit scene"));
    for (size_t t = 0; t < mesh->triangle_count(); ++t) {
      const MeshMaterial& m = mesh->materials[mesh->face_materials[t]];
      const Vec3 p0 = mesh->positions[mesh->indices[3 * t]];
      const Vec3 p1 = mesh->positions[mesh->indices[3 * t + 1]];
      const Vec3 p2 = mesh->positions[mesh->indices[3 * t + 2]];
      add_patch({p0, p1, p2, p2}, true, -1, m.reflectance, m.transmittance, m.emission);
    }
    return out;
  }
  // Plain quads are cut where other quads meet them (renderer/radiosity/contacts.h).
  std::vector<Quad> contact_quads;
  float scale = 0;
  {
    constexpr float kInf = std::numeric_limits<float>::infinity();
    Vec3 lo(kInf, kInf, kInf), hi(-kInf, -kInf, -kInf);
    for (const SceneObject& obj : scene.objects)
      if (obj.type == ObjectType::kQuad) {
        contact_quads.push_back(obj.vertices);
        for (const Vec3& v : obj.vertices) {
          lo = min(lo, v);
          hi = max(hi, v);
        }
      }
    if (!contact_quads.empty()) scale = length(hi - lo);
  }
  for (const SceneObject& obj : scene.objects) {
    const size_t first_patch = out.nodes.size();
    const uint8_t off = uint8_t((obj.self_shadow ? 0 : kNoSelfShadow) | (obj.interreflection ? 0 : kNoInterreflection));
    // The object's switches on its patches, once they are made.
    const auto mark = [&] {
      if (off == 0) return;
      out.effects_off.resize(out.nodes.size(), 0);
      std::fill(out.effects_off.begin() + std::ptrdiff_t(first_patch), out.effects_off.end(), off);
    };
    if (obj.type == ObjectType::kMesh) {
      if (obj.material >= 0 && size_t(obj.material) >= scene.materials.size())
        return error("{}: {}: the mesh's material is out of range", source, obj.location);
      auto mesh = load_mesh(obj.file);
      if (!mesh) return error("{}: {}: {}", source, obj.location, mesh.message());
      if (const RadiosityTexture* tx = texture_of(obj)) {
        // Every triangle one patch, mapped to texture space by its UVs
        // (renderer/textured_mesh.h), its sub-patches reading the pack's
        // cells under them.
        auto mapped = map_textured_mesh(*mesh, obj.repeat_m, obj.repeat_n, obj.file.string());
        if (!mapped) return error("{}: {}: {}", source, obj.location, mapped.message());
        LOOM_RETURN_IF_ERROR(plan(mapped->size(), uint64_t(tx->count), obj.location));
        const size_t first_map = out.textured_triangles.size();
        std::vector<int32_t> patch_of(mapped->size(), -1);
        for (size_t k = 0; k < mapped->size(); ++k) {
          const TexturedTriangle& t = (*mapped)[k];
          const Vec3 p0 = mesh->positions[mesh->indices[3 * t.face]];
          const Vec3 p1 = mesh->positions[mesh->indices[3 * t.face + 1]];
          const Vec3 p2 = mesh->positions[mesh->indices[3 * t.face + 2]];
          out.textured_triangles.push_back(t);
          const size_t before = out.nodes.size();
          add_patch({p0, p1, p2, p2}, true, obj.texture, Rgb(), Rgb(), Rgb(), TileRef(),
                    int32_t(out.textured_triangles.size() - 1));
          if (out.nodes.size() > before) patch_of[k] = int32_t(before);
        }
        // Neighbours as patch ids, for virtual ray tracing's walk across triangles.
        for (size_t k = first_map; k < out.textured_triangles.size(); ++k)
          for (int32_t& nb : out.textured_triangles[k].neighbour)
            if (nb >= 0) nb = patch_of[size_t(nb)];
        mark();
        continue;
      }
      LOOM_RETURN_IF_ERROR(plan(mesh->triangle_count(), 1, obj.location));
      for (size_t t = 0; t < mesh->triangle_count(); ++t) {
        Rgb albedo, transmittance, emission;
        if (obj.material >= 0) {
          const SceneMaterial& m = scene.materials[size_t(obj.material)];
          albedo = m.albedo;
          emission = m.emission;
        } else {
          const MeshMaterial& m = mesh->materials[mesh->face_materials[t]];
          albedo = m.reflectance;
          transmittance = m.transmittance;
          emission = m.emission;
        }
        const Vec3 p0 = mesh->positions[mesh->indices[3 * t]];
        const Vec3 p1 = mesh->positions[mesh->indices[3 * t + 1]];
        const Vec3 p2 = mesh->positions[mesh->indices[3 * t + 2]];
        add_patch({p0, p1, p2, p2}, true, -1, albedo, transmittance, emission);
      }
      continue;
    }
    if (obj.texture >= 0) {
      // m x n tiles, each one period of the sample (docs/design.md §2).
      const auto first = uint32_t(out.nodes.size());
      out.tile_maps.emplace_back(obj.vertices, obj.repeat_m, obj.repeat_n);
      const TileMap& map = out.tile_maps.back();
      const auto map_index = int32_t(out.tile_maps.size() - 1);
      for (int j = 0; j < obj.repeat_n; ++j)
        for (int i = 0; i < obj.repeat_m; ++i)
          add_patch(map.tile_corners(i, j), false, obj.texture, Rgb(), Rgb(), Rgb(), TileRef{map_index, i, j});
      // Each tile's neighbours in the quad, for interpolation across tiles.
      if (out.nodes.size() - first == size_t(obj.repeat_m) * size_t(obj.repeat_n)) {
        out.neighbours.resize(out.nodes.size(), {-1, -1, -1, -1});
        for (int j = 0; j < obj.repeat_n; ++j)
          for (int i = 0; i < obj.repeat_m; ++i) {
            auto& nb = out.neighbours[first + uint32_t(j * obj.repeat_m + i)];
            if (i > 0) nb[0] = int32_t(first) + j * obj.repeat_m + i - 1;
            if (i + 1 < obj.repeat_m) nb[1] = int32_t(first) + j * obj.repeat_m + i + 1;
            if (j > 0) nb[2] = int32_t(first) + (j - 1) * obj.repeat_m + i;
            if (j + 1 < obj.repeat_n) nb[3] = int32_t(first) + (j + 1) * obj.repeat_m + i;
          }
      }
      mark();
      continue;
    }
    if (obj.material < 0 || size_t(obj.material) >= scene.materials.size())
      return error("{}: {}: a plain quad needs a material for --method radiosity", source, obj.location);
    const SceneMaterial& m = scene.materials[size_t(obj.material)];
    const std::vector<Quad> pieces =
        split_at_contacts(obj.vertices, contact_quads, kContactTolerance * scale, kContactMinWidth * scale);
    LOOM_RETURN_IF_ERROR(plan(pieces.size() - 1, 1, obj.location));
    for (const Quad& piece : pieces) add_patch(piece, false, -1, m.albedo, Rgb(), m.emission);
  }
  return out;
}

Result<std::shared_ptr<const PatchScene>> PatchScene::build(InitialPatches& patches,
                                                            std::shared_ptr<const RadiosityTextures> textures) {
  const std::vector<RadiosityNode>& nodes = patches.nodes;
  const size_t patch_count = nodes.size();
  auto scene = std::make_shared<PatchScene>();
  scene->textures_ = std::move(textures);
  scene->neighbours_ = std::move(patches.neighbours);
  scene->tile_maps_ = std::move(patches.tile_maps);
  scene->tiles_ = std::move(patches.tiles);
  scene->textured_triangles_ = std::move(patches.textured_triangles);
  scene->triangle_map_ = std::move(patches.triangle_map);
  scene->effects_off_ = std::move(patches.effects_off);
  scene->patches_.reserve(patch_count);
  for (size_t p = 0; p < patch_count; ++p) {
    const RadiosityNode& n = nodes[p];
    scene->patches_.push_back(Record{n.corners, n.normal, n.tangent, n.texture, n.triangle});
  }
  auto device = RayDevice::create();
  if (!device) return device.status();
  scene->rays_ = std::make_shared<RayScene>(*device);
  {
    std::vector<Vec3> positions;
    std::vector<uint32_t> indices;
    for (size_t p = 0; p < patch_count; ++p) {
      const auto base = static_cast<uint32_t>(positions.size());
      const auto& q = nodes[p].corners;
      if (nodes[p].triangle) {
        positions.insert(positions.end(), {q[0], q[1], q[2]});
        indices.insert(indices.end(), {base, base + 1, base + 2});
        scene->prim_patch_.push_back(uint32_t(p));
        scene->prim_second_.push_back(0);
      } else {
        positions.insert(positions.end(), {q[0], q[1], q[2], q[3]});
        indices.insert(indices.end(), {base, base + 1, base + 2, base, base + 2, base + 3});
        scene->prim_patch_.insert(scene->prim_patch_.end(), {uint32_t(p), uint32_t(p)});
        scene->prim_second_.insert(scene->prim_second_.end(), {0, 1});
      }
    }
    auto id = scene->rays_->add_triangles(positions, indices);
    if (!id) return id.status();
  }
  LOOM_RETURN_IF_ERROR(scene->rays_->commit());
  Vec3 lo = nodes[0].corners[0], hi = lo;
  for (size_t p = 0; p < patch_count; ++p)
    for (const Vec3& c : nodes[p].corners) {
      lo = min(lo, c);
      hi = max(hi, c);
    }
  scene->scale_ = std::max(length(hi - lo), 1e-6f);
  return std::shared_ptr<const PatchScene>(std::move(scene));
}

Vec2 PatchScene::hit_uv(const Hit& hit, const Ray& ray) const {
  const Record& root = patches_[prim_patch_[hit.prim_id]];
  const float b1 = std::clamp(hit.u, 0.0f, 1.0f), b2 = std::clamp(hit.v, 0.0f, 1.0f);
  if (root.triangle) {
    // Barycentrics (b1, b2) of p1, p2: P(u, v) = p0 + u (1 - v) e1 + v e2.
    return {b2 < 1 ? std::clamp(b1 / (1 - b2), 0.0f, 1.0f) : 0.0f, b2};
  }
  // Exact for parallelograms; a few Newton steps make it exact for any planar quad.
  const bool second = prim_second_[hit.prim_id] != 0;
  const Vec2 guess = second ? Vec2{b1, std::min(b1 + b2, 1.0f)} : Vec2{std::min(b1 + b2, 1.0f), b2};
  return invert_bilinear(root.corners, ray.origin + ray.dir * hit.t, guess);
}

float PatchScene::transparency_at(uint32_t patch, Vec2 uv, Vec3 toward_light) const {
  const Record& n = patches_[patch];
  const Vec3 bitangent = cross(n.normal, n.tangent);
  const Vec3 local{dot(toward_light, n.tangent), dot(toward_light, bitangent), dot(toward_light, n.normal)};
  const Vec2 cell = tile_uv(patch, uv);
  return textures_->list[size_t(n.texture)]->transparency_at(cell.x, cell.y, local);
}

size_t PatchScene::memory_bytes() const {
  return patches_.capacity() * sizeof(Record) + prim_patch_.capacity() * sizeof(uint32_t) +
         prim_second_.capacity() + neighbours_.capacity() * sizeof(std::array<int32_t, 4>) +
         tile_maps_.capacity() * sizeof(TileMap) + tiles_.capacity() * sizeof(TileRef) +
         textured_triangles_.capacity() * sizeof(TexturedTriangle) + triangle_map_.capacity() * sizeof(int32_t) +
         effects_off_.capacity();
}

}  // namespace loom::render
