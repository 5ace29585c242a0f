// Step 2 of hierarchical radiosity (paper §3, Fig. 4a; docs/design.md §2, §6),
// the patch scene: the initial patches, the packs their textures read, and the
// initial patches as rays see them.
//
// Initial patches: every plain quad (its bilinear map P(u, v) over the four
// corners), every mesh triangle (p0, p1, p2) as the degenerate quad
// (p0, p1, p2, p2), and every tile of a textured quad: a quad with repeat (m, n)
// gives m x n patches, tile (i, j) covering [i/m, (i+1)/m] x [j/n, (j+1)/n] of
// the quad, exactly one period of its sample. They are made in scene order:
// each plain quad, each mesh's triangles in file order (those without area are
// left out), each textured quad's tiles (i fastest, then j).
//
// Transmission through textured patches: a ray between two points is
// attenuated by the transparency of every textured patch it crosses (finest
// pyramid level, the cell crossed, in the crossing direction) and stopped by
// any plain patch; that is how light passes through holes (the paper's fourth
// kind of transfer).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/bins.h"
#include "common/embree.h"
#include "common/math.h"
#include "common/status.h"
#include "formats/pack.h"
#include "formats/pack_cache.h"
#include "formats/scene.h"
#include "renderer/radiosity/hierarchy.h"
#include "renderer/textured_mesh.h"
#include "renderer/tile_map.h"

namespace loom::render {

struct RadiosityOptions;

// One scene texture as radiosity and gathering read it: the mapped, verified
// pack and raw pointers to its per-level tables (checked once, at open).
struct RadiosityTexture {
  RadiosityTexture(std::shared_ptr<const PackReader> p, int n) : pack(std::move(p)), bins(n) {}
  std::shared_ptr<const PackReader> pack;
  HemisphereBins bins;
  int levels = 0;
  int count = 0;                                   // bins per hemisphere
  std::array<std::vector<const float*>, 2> brdf;   // [incident side][level]
  std::array<std::vector<const float*>, 2> btdf;
  std::array<std::vector<const float*>, 2> transparency;
  std::vector<float> proj;                         // projected solid angle per bin
  uint64_t table_bytes = 0;                        // BRDF + BTDF + transparency bytes of every level

  // Cell of level `level` holding (u, v) of the tile.
  size_t cell(int level, float u, float v) const {
    const int cells = 1 << level;
    const int cu = std::clamp(int(u * float(cells)), 0, cells - 1);
    const int cv = std::clamp(int(v * float(cells)), 0, cells - 1);
    return size_t(cv) * size_t(cells) + size_t(cu);
  }
  // Fraction of light arriving from `toward_light_local` (tile frame; its z sign
  // picks the side) that crosses the finest cell at (u, v) untouched.
  float transparency_at(float u, float v, Vec3 toward_light_local) const {
    Side side;
    const int bin = bins.bin_of(toward_light_local, &side);
    const int level = levels - 1;
    return transparency[size_t(side)][size_t(level)][cell(level, u, v) * size_t(count) + size_t(bin)];
  }
};

// Most textures a scene may define for radiosity and gathering (a node keeps its
// texture's index in 16 bits); many textures may name one pack, mapped once.
inline constexpr size_t kMaxRadiosityTextures = 32767;

// The packs of one scene, each file mapped and verified once (formats/pack_cache.h).
struct RadiosityTextures {
  // Per scene texture; empty where unused. Textures naming the same pack file
  // share one mapping and one set of table pointers.
  std::vector<std::shared_ptr<const RadiosityTexture>> list;
  size_t pack_files = 0;  // distinct packs mapped
  uint64_t mapped_bytes = 0;
  uint64_t table_bytes = 0;
};

// Opens the packs the scene's textured quads name (none for `explicit_form`),
// verifying every blob's checksum once per file. Errors name the scene and the
// object.
Result<std::shared_ptr<const RadiosityTextures>> open_radiosity_textures(const Scene& scene, bool explicit_form);

// A node's outgoing radiance toward `world_dir` (unit, away from the surface on
// the side `side_radiance` belongs to): plain patches ignore the direction.
inline Rgb node_radiance_toward(const RadiosityNode& n, const Rgb* side_radiance, const RadiosityTextures& textures,
                                Vec3 world_dir) {
  if (n.bins == 1) return side_radiance[0];
  return side_radiance[textures.list[size_t(n.texture)]->bins.bin_of(to_local(n, world_dir))];
}

// Which tile of which textured quad an initial patch is (map -1: not a tile).
struct TileRef {
  int32_t map = -1;  // index into the tile maps, one per textured quad
  int32_t i = 0, j = 0;
};

// The initial patches, their radiance storage (2 * bins values per node, at
// Node::offset), per textured tile its -u, +u, -v, +v tiles in its quad (-1:
// none), the tile maps of the textured quads with, per patch, its tile, and
// the maps of textured mesh triangles (renderer/textured_mesh.h) with, per
// patch, its map (-1: none).
struct InitialPatches {
  std::vector<RadiosityNode> nodes;
  std::vector<Rgb> radiance;
  std::vector<std::array<int32_t, 4>> neighbours;
  std::vector<TileMap> tile_maps;
  std::vector<TileRef> tiles;
  std::vector<TexturedTriangle> textured_triangles;
  std::vector<int32_t> triangle_map;
  std::vector<uint8_t> effects_off;  // per patch (empty: none): kNoSelfShadow | kNoInterreflection
};

// A textured object's switches (SceneObject::self_shadow, ::interreflection), per initial patch.
inline constexpr uint8_t kNoSelfShadow = 1, kNoInterreflection = 2;

// The texture-space point (UVs times the repeat) of a textured triangle patch
// at (u, v) of its root: the degenerate quad's P(u, v) = p0 + u (1 - v) e1 +
// v e2 has barycentrics u (1 - v) and v of p1 and p2.
inline Vec2 texture_point(const TexturedTriangle& t, Vec2 root_uv) {
  const float b1 = root_uv.x * (1 - root_uv.y), b2 = root_uv.y;
  return {t.uv[0].x + (t.uv[1].x - t.uv[0].x) * b1 + (t.uv[2].x - t.uv[0].x) * b2,
          t.uv[0].y + (t.uv[1].y - t.uv[0].y) * b1 + (t.uv[2].y - t.uv[0].y) * b2};
}
// Its inverse: the root's (u, v) of texture point `tp` (clamped to the triangle).
inline Vec2 root_uv_of_texture_point(const TexturedTriangle& t, Vec2 tp) {
  const float ax = t.uv[1].x - t.uv[0].x, ay = t.uv[1].y - t.uv[0].y;
  const float bx = t.uv[2].x - t.uv[0].x, by = t.uv[2].y - t.uv[0].y;
  const float det = ax * by - ay * bx;  // > 0: map_textured_mesh refuses the others
  const float px = tp.x - t.uv[0].x, py = tp.y - t.uv[0].y;
  float b1 = (px * by - py * bx) / det, b2 = (ax * py - ay * px) / det;
  b1 = std::max(b1, 0.0f);
  b2 = std::max(b2, 0.0f);
  if (b1 + b2 > 1) {
    const float s = b1 + b2;
    b1 /= s;
    b2 /= s;
  }
  const float v = std::clamp(b2, 0.0f, 1.0f);
  return {v < 1 ? std::clamp(b1 / (1 - v), 0.0f, 1.0f) : 0.0f, v};
}
// The point of the unit tile (the pack's cell coordinates) a texture point lies at.
inline Vec2 wrap_to_tile(Vec2 tp) { return {tp.x - std::floor(tp.x), tp.y - std::floor(tp.y)}; }

// Makes the initial patches of `scene` (its explicit form when
// options.explicit_form), refusing before anything is allocated a scene over
// options.max_patches patches or over the memory budget. `source` names the
// scene in errors.
Result<InitialPatches> make_initial_patches(const Scene& scene, const RadiosityOptions& options,
                                            const RadiosityTextures& textures, const std::string& source);

// Appends node `n` (geometry set) with zeroed radiance storage; returns its index.
uint32_t push_node(std::vector<RadiosityNode>& nodes, std::vector<Rgb>& radiance, RadiosityNode n);

// Surfaces a visibility ray may meet (textured patches, skipped patches) before
// it stops looking further (PatchScene::transmission).
inline constexpr int kMaxPassThrough = 64;

// The initial patches as rays see them: two triangles per quad patch, one per
// triangle patch, in one Embree scene.
class PatchScene {
 public:
  // Builds the ray scene of the initial patches (all of `patches`' nodes),
  // taking their neighbours and tile maps.
  static Result<std::shared_ptr<const PatchScene>> build(InitialPatches& patches,
                                                         std::shared_ptr<const RadiosityTextures> textures);

  const RayScene& rays() const { return *rays_; }
  // The initial patch a hit in rays() belongs to.
  uint32_t patch_of(const Hit& hit) const { return prim_patch_[hit.prim_id]; }
  // (u, v) on its initial patch of a hit in rays() along `ray`.
  Vec2 hit_uv(const Hit& hit, const Ray& ray) const;
  // Transparency of textured initial patch `patch` at (u, v) (finest cell) for
  // light arriving from `toward_light` (world; its side picks the table).
  float transparency_at(uint32_t patch, Vec2 uv, Vec3 toward_light) const;
  // How much of the light travelling from `to` to `from` (world points)
  // arrives: 0 past a plain patch, times the transparency of every textured
  // patch crossed (finest cell, in the crossing direction); the initial
  // patches `skip(root)` names are passed through (`any_skip`: whether it may
  // name any; without textures or skips one occlusion query answers). Sets
  // `crossed` when a textured patch attenuated the ray; counts Embree queries
  // in `queries`.
  template <typename Skip>
  float transmission(Vec3 from, Vec3 to, const Skip& skip, bool any_skip, bool& crossed, uint64_t& queries) const;

  // Bounding-box diagonal of the initial patches (ray offsets scale with it).
  float scale() const { return scale_; }
  const RadiosityTextures& textures() const { return *textures_; }
  // A textured tile's -u, +u, -v, +v neighbours in its quad; nullptr for other patches.
  const std::array<int32_t, 4>* neighbours(uint32_t patch) const {
    return patch < neighbours_.size() ? &neighbours_[patch] : nullptr;
  }
  // The map of textured mesh triangle `patch`; nullptr for other patches.
  const TexturedTriangle* textured_triangle(uint32_t patch) const {
    if (patch >= triangle_map_.size() || triangle_map_[patch] < 0) return nullptr;
    return &textured_triangles_[size_t(triangle_map_[patch])];
  }
  // The same for a patch known to be one (textured_triangle(patch) != nullptr).
  const TexturedTriangle& mesh_triangle(uint32_t patch) const {
    return textured_triangles_[size_t(triangle_map_[patch])];
  }
  // The point of the unit tile (pack cells) at (u, v) of textured patch
  // `patch`: (u, v) itself on a tile of a quad, the wrapped texture point on a
  // mesh triangle.
  Vec2 tile_uv(uint32_t patch, Vec2 uv) const {
    const TexturedTriangle* t = textured_triangle(patch);
    return t ? wrap_to_tile(texture_point(*t, uv)) : uv;
  }
  // Which of virtual ray tracing's effects the object of `patch` turns off.
  uint8_t effects_off(uint32_t patch) const { return patch < effects_off_.size() ? effects_off_[patch] : 0; }
  // World length of one tile (one unit of texture space) on textured patch `patch`.
  float tile_size(uint32_t patch) const {
    const TexturedTriangle* t = textured_triangle(patch);
    return t ? t->tile_size : TileMap::tile_size_of(patches_[patch].corners);
  }
  // The tile map of textured tile `patch` and its tile (i, j); nullptr for
  // other patches.
  const TileMap* tile_map(uint32_t patch, int& i, int& j) const {
    if (patch >= tiles_.size() || tiles_[patch].map < 0) return nullptr;
    i = tiles_[patch].i;
    j = tiles_[patch].j;
    return &tile_maps_[size_t(tiles_[patch].map)];
  }
  size_t memory_bytes() const;

 private:
  // What rays need of an initial patch.
  struct Record {
    std::array<Vec3, 4> corners{};
    Vec3 normal, tangent;
    int16_t texture = -1;
    bool triangle = false;
  };
  std::vector<Record> patches_;
  std::shared_ptr<const RadiosityTextures> textures_;
  std::shared_ptr<RayScene> rays_;
  std::vector<uint32_t> prim_patch_;  // primitive -> initial patch
  std::vector<uint8_t> prim_second_;  // 1: the primitive is its quad's triangle (v0, v2, v3)
  std::vector<std::array<int32_t, 4>> neighbours_;
  std::vector<TileMap> tile_maps_;
  std::vector<TileRef> tiles_;
  std::vector<TexturedTriangle> textured_triangles_;
  std::vector<int32_t> triangle_map_;
  std::vector<uint8_t> effects_off_;
  float scale_ = 1;
};

template <typename Skip>
float PatchScene::transmission(Vec3 from, Vec3 to, const Skip& skip, bool any_skip, bool& crossed,
                               uint64_t& queries) const {
  Ray ray;
  ray.origin = from;
  ray.dir = to - from;
  ray.tmin = 0;
  ray.tmax = 1.0f;
  const bool textured = textures_ && !textures_->list.empty();
  if (!textured && !any_skip) {
    ++queries;
    return rays_->occluded(ray) ? 0.0f : 1.0f;
  }
  const float step = 1e-5f * scale_ / std::max(length(ray.dir), 1e-30f);
  float t = 1.0f;
  for (int k = 0; k < kMaxPassThrough; ++k) {
    ++queries;
    const Hit hit = rays_->intersect(ray);
    if (!hit.valid()) return t;
    const uint32_t root = prim_patch_[hit.prim_id];
    if (!skip(root)) {
      if (patches_[root].texture < 0) return 0.0f;
      crossed = true;
      t *= transparency_at(root, hit_uv(hit, ray), ray.dir);
      if (!(t > 1e-6f)) return 0.0f;
    }
    ray.tmin = hit.t + step + 1e-6f * hit.t;
    if (ray.tmin >= ray.tmax) return t;
  }
  return t;
}

}  // namespace loom::render
