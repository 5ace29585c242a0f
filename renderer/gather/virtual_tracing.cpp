// Final gathering, virtual ray tracing (paper §2; docs/design.md §6): below
// the pyramid's bottom a ray enters the sample's slab mapped onto its tile and
// traces the periodic micro-geometry; a hit is shaded by its micro-material
// from the leaf's incoming radiance per direction bin, gated by the pack's
// self-shadow bit of that bin, plus F_i for texture-scale inter-reflection; a
// ray that crosses the slab through a hole goes on behind.
#include <algorithm>
#include <cmath>

#include "renderer/gather/gatherer.h"
#include "renderer/gather/virtual_tracing.h"

namespace loom::render {

VirtualHit trace_virtual(const TileMap& map, int i, int j, const PeriodicTracer& micro, const Ray& ray) {
  VirtualHit out;
  // Heights along the ray, in tile units: h(t) = h0 + dh t.
  const Vec3 origin = map.quad()[0];
  const float h0 = dot(ray.origin - origin, map.normal()) / map.tile_size();
  const float dh = dot(ray.dir, map.normal()) / map.tile_size();
  if (!(dh != 0) || !std::isfinite(dh)) return out;
  // Enter the slab where the ray reaches its top (from the front) or bottom
  // (from the back), or where it starts if it starts inside; leave it on the
  // other face.
  // The slab padded by a hair: a face lying on z_max (a flat top, a wire's
  // upper side) would otherwise sit at the segment's very start, where the
  // rounding of the mapped entry point can put it behind the ray, which then
  // sees the sample from inside.
  const float pad = kSlabPad * std::max(micro.z_max() - micro.z_min(), 1.0f);
  const float entry_z = dh < 0 ? micro.z_max() + pad : micro.z_min() - pad;
  const float exit_z = dh < 0 ? micro.z_min() - pad : micro.z_max() + pad;
  const float t_entry = std::max((entry_z - h0) / dh, std::max(ray.tmin, 0.0f));
  const float t_exit = (exit_z - h0) / dh;
  out.t = t_entry;
  const TraceEnd far_face = dh < 0 ? TraceEnd::kExitBack : TraceEnd::kExitFront;
  out.end = far_face;
  out.through = true;
  if (!(t_exit > t_entry)) return out;
  const Vec3 a = map.tile_from_world(i, j, ray.origin + ray.dir * t_entry);
  const Vec3 b = map.tile_from_world(i, j, ray.origin + ray.dir * t_exit);
  const Vec3 segment = b - a;
  const float length_tile = length(segment);
  if (!(length_tile > 0)) return out;
  const Vec3 d = segment / length_tile;
  const PeriodicHit h = micro.trace(a, d);
  out.queries = h.queries;
  out.end = h.end;
  out.through = h.end == far_face;
  out.t = t_entry + (t_exit - t_entry) * std::min(h.distance / length_tile, 1.0f);
  if (h.end != TraceEnd::kHit) return out;
  out.triangle = h.triangle;
  out.tile_point = a + d * h.distance;
  out.point = map.world_from_tile(i, j, out.tile_point);
  out.normal = map.normal_to_world(i, j, out.tile_point, h.normal);
  return out;
}

Rgb Gatherer::shade_virtual(uint32_t patch, const Ray& ray, float spread, int depth,
                            Rng& rng, GatherScratch& scratch) const {
  const RadiosityNode& root = nodes_[patch];
  const GatherTexture& tx = textures_[size_t(root.texture)];
  const PeriodicTracer& micro = *tx.micro;
  int tile_i = 0, tile_j = 0;
  const TileMap* map = patches_.tile_map(patch, tile_i, tile_j);
  if (!map) return Rgb(0.0f);
  const VirtualHit h = trace_virtual(*map, tile_i, tile_j, micro, ray);
  scratch.counters.virtual_queries += h.queries;
  if (h.end == TraceEnd::kHit) {
    const Vec3 unwrapped = h.tile_point;
    const Vec3 x = h.point;
    // The tile (of this quad) the hit lies over, and (u, v) there.
    uint32_t over = patch;
    float u = unwrapped.x - std::floor(unwrapped.x), v = unwrapped.y - std::floor(unwrapped.y);
    const int step_u = int(std::floor(unwrapped.x)), step_v = int(std::floor(unwrapped.y));
    if (step_u != 0 || step_v != 0) {
      int32_t q = int32_t(patch);
      if (std::abs(step_u) == 1 && q >= 0)
        if (const std::array<int32_t, 4>* nb = patches_.neighbours(uint32_t(q))) q = (*nb)[step_u < 0 ? 0 : 1];
      if (std::abs(step_u) > 1) q = -1;
      if (std::abs(step_v) == 1 && q >= 0)
        if (const std::array<int32_t, 4>* nb = patches_.neighbours(uint32_t(q))) q = (*nb)[step_v < 0 ? 2 : 3];
      if (std::abs(step_v) > 1) q = -1;
      if (q >= 0) {
        over = uint32_t(q);
      } else {
        u = std::clamp(unwrapped.x, 0.0f, 1.0f);
        v = std::clamp(unwrapped.y, 0.0f, 1.0f);
      }
    }
    const uint32_t leaf_id = sol_.leaf_at(over, u, v);
    const RadiosityNode& leaf = nodes_[leaf_id];
    const LeafGather& g = gathered(leaf_id, scratch.counters);
    Rgb* incoming = scratch.incoming.data();
    interpolate(leaf, g, {u, v}, incoming);
    // The micro-surface's side facing the viewer, in the tile's orthonormal frame.
    const Vec3 n_world = h.normal;
    const bool front_seen = dot(n_world, ray.dir) < 0;
    const Vec3 facing = front_seen ? n_world : -n_world;
    const uint32_t tri = h.triangle;
    const bool shadows = options_.self_shadow && tx.shadows.patch_count() > tri;
    const HemisphereBins& hb = tx.tables->bins;
    // The gathering list at the micro-surface itself: facing side [0], far side [1].
    Rgb listed[2];
    add_gathering(leaf, nullptr, over, g, x, facing, listed, rng, scratch.counters, [&](Vec3 wd) {
      return !shadows || tx.shadows.unoccluded(tri, hb.sphere_bin_of(to_local(leaf, wd)));
    });
    const Vec3 facing_local = to_local(leaf, facing);
    const Rgb rho = tx.reflectance[tri] * kInvPi, tau = tx.transmittance[tri] * kInvPi;
    const bool fi = options_.interreflection && front_seen && tx.interreflection.patch_count() > tri;
    const auto sphere = 2 * size_t(tx.tables->count);
    const uint64_t* bits = shadows ? tx.shadows.words().data() + size_t(tri) * tx.shadows.words_per_patch() : nullptr;
    const float* f = fi ? tx.interreflection.data().data() + size_t(tri) * sphere * 3 : nullptr;
    // Sums over the incoming bins of the mean radiance times the bin's
    // cosine-weighted solid angle on the micro-surface's facing side and on its
    // far side (exact for a bin wholly on one side), and times the bin's solid
    // angle by F_i (which is per unit irradiance on a plane facing the bin).
    Rgb lit(0.0f), behind(0.0f), inter(0.0f);
    const float omega = tx.bin_solid_angle;
    for (size_t s = 0; s < sphere; ++s) {
      const Rgb& e = incoming[s];
      if (e.is_black()) continue;
      if (bits && !((bits[s / 64] >> (s % 64)) & 1u)) continue;
      const Rgb radiance = e * tx.inv_proj[s];
      const float c = dot(facing_local, tx.bin_vector[s]);
      if (c > 0)
        lit += radiance * c;
      else
        behind += radiance * -c;
      if (f) inter += radiance * Rgb(f[3 * s], f[3 * s + 1], f[3 * s + 2]) * omega;
    }
    const Rgb l = rho * (listed[0] + lit) + tau * (listed[1] + behind) + inter;
    return l;
  }
  if (!h.through || depth + 1 >= kMaxTextureCrossings) return Rgb(0.0f);
  Ray behind = ray;
  behind.tmin = h.t + 1e-5f * patches_.scale();
  behind.tmax = std::numeric_limits<float>::infinity();
  ++scratch.counters.behind;
  return radiance(behind, spread, depth + 1, rng, scratch);
}

}  // namespace loom::render
