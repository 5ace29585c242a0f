// Final gathering, virtual ray tracing (paper §2; docs/design.md §6): below
// the pyramid's bottom a ray enters the sample's slab mapped onto its tile and
// traces the periodic micro-geometry; a hit is shaded by its micro-material
// from the leaf's incoming radiance per direction bin and its gathering list
// (emitters always among it on textured leaves), self-shadowed by occlusion
// rays traced from the hit through the micro-geometry, plus F_i for
// texture-scale inter-reflection; a ray that crosses the slab through a hole
// goes on behind.
#include <algorithm>
#include <cmath>

#include "renderer/gather/gatherer.h"
#include "renderer/gather/virtual_tracing.h"
#include "renderer/radiosity/form_factor.h"

namespace loom::render {
namespace {

constexpr uint64_t kInterreflectionStream = 0x46495f73616d706cULL;
constexpr uint64_t kSelfShadowStream = 0x73656c6673686477ULL;

}  // namespace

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
  const float pad = slab_pad(micro);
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
  const Vec3 b = map.tile_from_world_unclamped(i, j, ray.origin + ray.dir * t_exit);
  const Vec3 segment = b - a;
  const float length_tile = length(segment);
  if (!(length_tile > 0)) return out;
  const Vec3 d = segment / length_tile;
  // The tiling ends at the quad's edges: a ray that runs past one before
  // touching anything leaves through the side and goes on in the scene.
  const PeriodicHit h = micro.trace(a, d, map.distance_to_edge(i, j, a, d));
  out.queries = h.queries;
  out.end = h.end;
  out.through = h.end == far_face || h.end == TraceEnd::kExitSide;
  out.t = t_entry + (t_exit - t_entry) * std::min(h.distance / length_tile, 1.0f);
  if (h.end != TraceEnd::kHit) return out;
  out.triangle = h.triangle;
  out.tile_point = a + d * h.distance;
  out.point = map.world_from_tile(i, j, out.tile_point);
  out.tile_normal = h.normal;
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
    const bool shadows = options_.self_shadow;
    // Self-shadowing at the hit itself: whether light from world direction wd
    // gets there through the periodic micro-geometry (one occlusion ray from
    // the hit, off the side of the micro-surface wd lies on).
    auto micro_visible = [&](Vec3 wd) {
      const Vec3 ahead = map->tile_from_world_unclamped(tile_i, tile_j, x + wd * map->tile_size());
      Vec3 d = ahead - map->tile_from_world_unclamped(tile_i, tile_j, x);
      const float len = length(d);
      if (!(len > 0)) return true;
      d = d / len;
      const float side = dot(h.tile_normal, d) >= 0 ? 1.0f : -1.0f;
      const Vec3 from = unwrapped + h.tile_normal * (side * micro.epsilon());
      const PeriodicTracer::Visibility vis = micro.visibility(from, d, map->distance_to_edge(tile_i, tile_j, from, d));
      scratch.counters.self_shadow += vis.queries;
      return vis.end != TraceEnd::kHit && vis.end != TraceEnd::kLost;
    };
    const Rgb rho = tx.reflectance[tri] * kInvPi, tau = tx.transmittance[tri] * kInvPi;
    const bool fi = options_.interreflection && front_seen && tx.interreflection.patch_count() > tri;
    const auto sphere = 2 * size_t(tx.tables->count);
    const float* f = fi ? tx.interreflection.data().data() + size_t(tri) * sphere * 3 : nullptr;
    // What arrives from the scene along wd at y, from where the line leaves
    // the slab: starting at the micro-surface, a grazing ray would cross the
    // neighbouring tiles' patches and be shadowed twice (by the micro-geometry
    // it traced and by their transparency).
    const float pad = slab_pad(micro);
    const float hx = dot(x - map->quad()[0], map->normal()) / map->tile_size();
    auto scene_transmission = [&](Vec3 wd, Vec3 y, uint32_t emitter_root) {
      const float dh = dot(wd, map->normal()) / map->tile_size();
      Vec3 from = offset_ray_origin(x, dh >= 0 ? map->normal() : -map->normal(), patches_.scale());
      if (dh != 0) {
        const float top = dh > 0 ? std::max(micro.z_max(), 0.0f) + pad : std::min(micro.z_min(), 0.0f) - pad;
        const float t = (top - hx) / dh;
        if (t > 0 && dot(y - x, wd) > t) from = x + wd * t;
      }
      return transmission(from, y, over, emitter_root, scratch.counters.gathering);
    };
    // The gathering list at the micro-surface itself: its light on the facing
    // side [0] and the far side [1] through the micro-geometry, and for F_i
    // (per unit irradiance on a plane facing the light, the micro-geometry's
    // shadowing inside it) its light on a plane facing it.
    Rgb listed[2], inter(0.0f);
    const int list_rays = std::max(options_.gather_rays, 1);
    // F_i's samples and the occlusion rays' bins draw from streams of their
    // own, seeded from the main one whether they run or not: switching either
    // off leaves every other random number of the image where it was.
    Rng fi_rng(rng.next_u64(), kInterreflectionStream);
    Rng shadow_rng(rng.next_u64(), kSelfShadowStream);
    add_gathering(leaf, nullptr, g, x, facing, listed, rng, [&](Vec3, Vec3 wd, Vec3 y, uint32_t emitter_root) {
      return shadows && !micro_visible(wd) ? 0.0f : scene_transmission(wd, y, emitter_root);
    });
    for (size_t k = 0; f && k < g.list.size(); ++k) {
      const uint32_t j = g.list[k];
      const RadiosityNode& em = nodes_[j];
      const Vec3 centre = node_centroid(nodes_, em);
      const Vec3 away = x - centre;
      const Rgb l = sol_.radiance_toward(j, dot(away, em.normal) >= 0 ? 0 : 1, normalize(away));
      if (!(l.max_component() > 0)) continue;
      const Vec3 facing_it = normalize(centre - x);
      ElementCells cells;
      element_cells(em, centre, x, facing_it, cells);
      const float toward = cells.total;
      if (!(toward > 0)) continue;
      for (int r = 0; r < list_rays; ++r) {
        Vec3 y;
        if (!point_by_form_factor(em, cells, x, facing_it, fi_rng, y)) continue;
        const Vec3 wd = normalize(y - x);
        const float seen = scene_transmission(wd, y, em.root);
        if (!(seen > 0)) continue;
        // F_i was baked at the bins' centre directions: read between them.
        const HemisphereBins::Bilinear b = tx.tables->bins.sphere_bilinear(to_local(leaf, wd));
        Rgb fd(0.0f);
        for (int c = 0; c < 4; ++c) {
          const float* fs = f + 3 * size_t(b.bins[c]);
          fd += Rgb(fs[0], fs[1], fs[2]) * b.weights[c];
        }
        inter += l * fd * (kPi * toward * seen / float(list_rays));
      }
    }
    const Vec3 facing_local = to_local(leaf, facing);
    // Sums over the incoming bins of the mean radiance times the bin's
    // cosine-weighted solid angle on the micro-surface's facing side and on its
    // far side (exact for a bin wholly on one side), and times the bin's solid
    // angle by F_i (which is per unit irradiance on a plane facing the bin).
    // With self-shadowing, the facing and far sums are estimated by
    // self_shadow_rays occlusion rays from the hit, into bins drawn in
    // proportion to what they bring and to random directions inside them.
    Rgb lit(0.0f), behind(0.0f);
    const float omega = tx.bin_solid_angle;
    std::vector<float>& weight = scratch.bin_weight;
    float total = 0;
    const float rho_max = rho.max_component(), tau_max = tau.max_component();
    for (size_t s = 0; s < sphere; ++s) {
      weight[s] = 0;
      const Rgb& e = incoming[s];
      if (e.is_black()) continue;
      const Rgb radiance = e * tx.inv_proj[s];
      const float c = dot(facing_local, tx.bin_vector[s]);
      if (f) inter += radiance * Rgb(f[3 * s], f[3 * s + 1], f[3 * s + 2]) * omega;
      if (!shadows) {
        if (c > 0)
          lit += radiance * c;
        else
          behind += radiance * -c;
        continue;
      }
      weight[s] = radiance.max_component() * std::fabs(c) * (c > 0 ? rho_max : tau_max);
      total += weight[s];
    }
    if (shadows && total > 0) {
      const int rays = std::max(options_.self_shadow_rays, 1);
      for (int r = 0; r < rays; ++r) {
        // The bin, by its weight.
        float pick = shadow_rng.uniform() * total;
        size_t s = 0;
        while (s + 1 < sphere && (weight[s] <= 0 || pick >= weight[s])) {
          pick -= weight[s];
          ++s;
        }
        if (!(weight[s] > 0)) continue;  // rounding ran past the last bin with weight
        const float bv = shadow_rng.uniform();  // second coordinate first, as in every build (see rng.h)
        const float bu = shadow_rng.uniform();
        const Vec3 wd = from_local(leaf, tx.tables->bins.sphere_direction(int(s), bu, bv));
        if (!micro_visible(wd)) continue;
        const float c = dot(facing_local, tx.bin_vector[s]);
        const Rgb value = incoming[s] * (tx.inv_proj[s] * std::fabs(c) * total / (weight[s] * float(rays)));
        if (c > 0)
          lit += value;
        else
          behind += value;
      }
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
