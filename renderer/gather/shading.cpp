// Final gathering, shading a hit (paper §2, §5): a plain patch by its albedo
// and transmittance from the leaf's interpolated light plus its gathering
// list; a textured one at the continuous pyramid level of the sub-pixel's
// footprint (two BRDF/BTDF levels blended, the bottom level blended with
// virtual ray tracing across [bottom, bottom + 1), virtual ray tracing alone
// below), going on behind by the level's transparency.
#include <algorithm>
#include <cmath>

#include "renderer/gather/gatherer.h"

namespace loom::render {

Rgb Gatherer::shade_level(const RadiosityNode& node, const GatherTexture& tx, int level, Vec2 uv, Vec3 d,
                          const Rgb* incoming, float& transparency) const {
  const RadiosityTexture& t = *tx.tables;
  const size_t b = size_t(t.count);
  Side view_side;
  const int out = t.bins.bin_of(to_local(node, -d), &view_side);
  const auto sv = size_t(view_side), so = 1 - sv;
  const size_t cell = t.cell(level, uv.x, uv.y);
  const float* brdf = t.brdf[sv][size_t(level)] + cell * b * b * 3;
  const float* btdf = t.btdf[so][size_t(level)] + cell * b * b * 3;
  Rgb l(0.0f);
  const Rgb* in_same = incoming + sv * b;
  const Rgb* in_other = incoming + so * b;
  for (size_t i = 0; i < b; ++i) {
    const float* f = brdf + (i * b + size_t(out)) * 3;
    const float* g = btdf + (i * b + size_t(out)) * 3;
    l += Rgb(f[0], f[1], f[2]) * in_same[i] + Rgb(g[0], g[1], g[2]) * in_other[i];
  }
  Side behind;
  const int bin = t.bins.bin_of(to_local(node, d), &behind);
  transparency = t.transparency[size_t(behind)][size_t(level)][cell * b + size_t(bin)];
  return l;
}

float Gatherer::footprint_tiles(uint32_t patch, float distance, const Ray& ray, float spread) const {
  const float cosine = std::max(std::fabs(dot(nodes_[patch].normal, ray.dir)), 0.02f);
  return std::max(distance * spread / std::sqrt(cosine) / patches_.tile_size(patch), 1e-12f);
}

Rgb Gatherer::shade_textured(uint32_t patch, const Hit& hit, const Ray& ray, float spread, int depth,
                             Rng& rng, GatherScratch& scratch) const {
  const RadiosityNode& root = nodes_[patch];
  const GatherTexture& tx = textures_[size_t(root.texture)];
  GatherTextureUse& use = scratch.use[size_t(root.texture)];
  const Vec2 uv = patches_.hit_uv(hit, ray);
  const float footprint = footprint_tiles(patch, hit.t, ray, spread);
  const float lambda = std::log2(1.0f / footprint);
  const int bottom = tx.levels - 1;
  use.samples += 1;
  use.finest = std::min(use.finest, footprint);

  // Below the pyramid: virtual ray tracing, entered stochastically across the
  // transition [bottom, bottom + 1) so that its mean blends into the bottom level.
  if (tx.micro && lambda > float(bottom)) {
    const float w = std::min(lambda - float(bottom), 1.0f);
    if (w >= 1.0f || rng.uniform() < w) {
      use.virtual_weight += 1;
      return shade_virtual(patch, ray, spread, depth, rng, scratch);
    }
  }
  int l0 = std::clamp(int(std::floor(lambda)), 0, bottom);
  float f = std::clamp(lambda - float(l0), 0.0f, 1.0f);
  if (l0 == bottom) f = 0;

  const uint32_t leaf_id = sol_.leaf_at(patch, uv.x, uv.y);
  const RadiosityNode& leaf = nodes_[leaf_id];
  const LeafGather& g = gathered(leaf_id, scratch.counters);
  Rgb* incoming = scratch.incoming.data();
  interpolate(leaf, g, uv, incoming);
  const Vec3 x = ray.origin + ray.dir * hit.t;
  add_gathering(leaf, &tx.tables->bins, g, x, leaf.normal, incoming, rng,
                [&](Vec3 normal, Vec3, Vec3 y, uint32_t emitter_root) {
                  return scene_visibility(x, normal, y, patch, emitter_root, scratch.counters);
                });

  float t0 = 0, t1 = 0;
  const Vec2 cell_uv = patches_.tile_uv(patch, uv);
  Rgb l = shade_level(leaf, tx, l0, cell_uv, ray.dir, incoming, t0) * (1 - f);
  use.level_weight[size_t(l0)] += double(1 - f);
  if (f > 0) {
    l += shade_level(leaf, tx, l0 + 1, cell_uv, ray.dir, incoming, t1) * f;
    use.level_weight[size_t(l0) + 1] += double(f);
  }
  const float transparency = t0 * (1 - f) + t1 * f;
  if (transparency > 1e-4f && depth + 1 < kMaxTextureCrossings) {
    Ray behind = ray;
    behind.tmin = hit.t + 1e-5f * patches_.scale();
    behind.tmax = std::numeric_limits<float>::infinity();
    ++scratch.counters.behind;
    l += radiance(behind, spread, depth + 1, rng, scratch) * transparency;
  }
  return l;
}

Rgb Gatherer::shade_plain(uint32_t patch, const Hit& hit, const Ray& ray, Rng& rng, GatherScratch& scratch,
                          bool emission) const {
  const Vec2 uv = patches_.hit_uv(hit, ray);
  const uint32_t leaf_id = sol_.leaf_at(patch, uv.x, uv.y);
  const RadiosityNode& leaf = nodes_[leaf_id];
  const LeafGather& g = gathered(leaf_id, scratch.counters);
  Rgb incoming[2];
  interpolate(leaf, g, uv, incoming);
  const Vec3 x = ray.origin + ray.dir * hit.t;
  add_gathering(leaf, nullptr, g, x, leaf.normal, incoming, rng, [&](Vec3 normal, Vec3, Vec3 y, uint32_t emitter_root) {
    return scene_visibility(x, normal, y, patch, emitter_root, scratch.counters);
  });
  const int side = dot(leaf.normal, ray.dir) < 0 ? 0 : 1;
  Rgb l = (leaf.albedo * incoming[side] + leaf.transmittance * incoming[1 - side]) * kInvPi;
  if (side == 0 && emission) l += nodes_[patch].emitted_exitance * kInvPi;
  return l;
}

int64_t Gatherer::entered_top(const Ray& ray, float spread, const Hit& hit, float& footprint) const {
  if (!tops_) return -1;
  // A textured mesh's slab top met first: where the footprint is below the
  // pyramid (virtual ray tracing alone), the ray enters the micro-geometry
  // there, over that triangle, whether or not it goes on to meet the base
  // mesh (at an outline it need not).
  const Hit top = tops_->intersect(ray);
  if (!top.valid() || (hit.valid() && top.t >= hit.t)) return -1;
  const uint32_t patch = top_patch_[top.prim_id];
  // From the front only: a ray leaving a slab upward must not re-enter it.
  if (dot(nodes_[patch].normal, ray.dir) >= 0) return -1;
  footprint = footprint_tiles(patch, top.t, ray, spread);
  const GatherTexture& tx = textures_[size_t(nodes_[patch].texture)];
  return std::log2(1.0f / footprint) >= float(tx.levels) ? int64_t(patch) : -1;
}

Rgb Gatherer::emission_seen(const Ray& ray, float spread, int64_t& emitter) const {
  emitter = -1;
  const Hit hit = patches_.rays().intersect(ray);
  float footprint = 0;
  if (!hit.valid() || entered_top(ray, spread, hit, footprint) >= 0) return Rgb(0.0f);
  const uint32_t patch = patches_.patch_of(hit);
  const RadiosityNode& node = nodes_[patch];
  if (node.texture >= 0 || node.emitted_exitance.is_black()) return Rgb(0.0f);
  const Vec2 uv = patches_.hit_uv(hit, ray);
  if (dot(nodes_[sol_.leaf_at(patch, uv.x, uv.y)].normal, ray.dir) >= 0) return Rgb(0.0f);
  emitter = int64_t(patch);
  return node.emitted_exitance * kInvPi;
}

Rgb Gatherer::radiance(Ray ray, float spread, int depth, Rng& rng, GatherScratch& scratch, bool emission) const {
  const Hit hit = patches_.rays().intersect(ray);
  float footprint = 0;
  const int64_t top = entered_top(ray, spread, hit, footprint);
  if (top >= 0) {
    const auto patch = uint32_t(top);
    GatherTextureUse& use = scratch.use[size_t(nodes_[patch].texture)];
    use.samples += 1;
    use.virtual_weight += 1;
    use.finest = std::min(use.finest, footprint);
    return shade_virtual(patch, ray, spread, depth, rng, scratch);
  }
  if (!hit.valid()) return Rgb(0.0f);
  const uint32_t patch = patches_.patch_of(hit);
  if (nodes_[patch].texture >= 0) return shade_textured(patch, hit, ray, spread, depth, rng, scratch);
  return shade_plain(patch, hit, ray, rng, scratch, emission || depth > 0);
}

}  // namespace loom::render
