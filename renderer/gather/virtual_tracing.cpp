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

namespace {

// Where a ray crosses the slab of a surface of unit normal n through `origin`,
// tile size s: the ray parameters where it enters (its top from the front,
// its bottom from the back, or where it starts if it starts inside) and
// where it would leave on the other face, the face it leaves through, and
// false for a ray parallel to the slab. The slab is padded by a hair: a face
// lying on z_max (a flat top, a wire's upper side) would otherwise sit at the
// segment's very start, where the rounding of the mapped entry point can put
// it behind the ray, which then sees the sample from inside.
struct SlabSpan {
  float t_entry = 0, t_exit = 0;
  float t_base = 0;  // where the ray meets the surface itself (height 0)
  TraceEnd far_face = TraceEnd::kExitBack;
};
bool slab_span(Vec3 origin, Vec3 n, float s, const PeriodicTracer& micro, const Ray& ray, SlabSpan& span) {
  // Heights along the ray, in tile units: h(t) = h0 + dh t.
  const float h0 = dot(ray.origin - origin, n) / s;
  const float dh = dot(ray.dir, n) / s;
  if (!(dh != 0) || !std::isfinite(dh)) return false;
  const float pad = slab_pad(micro);
  const float entry_z = dh < 0 ? micro.z_max() + pad : micro.z_min() - pad;
  const float exit_z = dh < 0 ? micro.z_min() - pad : micro.z_max() + pad;
  span.t_entry = std::max((entry_z - h0) / dh, std::max(ray.tmin, 0.0f));
  span.t_exit = (exit_z - h0) / dh;
  span.t_base = -h0 / dh;
  span.far_face = dh < 0 ? TraceEnd::kExitBack : TraceEnd::kExitFront;
  return true;
}

// The ray's span through `slab` into `span`, and `out` as for a ray that
// crosses it touching nothing; false when there is nothing to trace (a ray
// parallel to the slab: kLost; or past it already: through).
template <typename Slab>
bool start_trace(const Slab& slab, const PeriodicTracer& micro, const Ray& ray, SlabSpan& span, VirtualHit& out) {
  if (!slab_span(slab.origin(), slab.normal(), slab.tile_size(), micro, ray, span)) return false;
  out.t = span.t_entry;
  out.end = span.far_face;
  out.through = true;
  return span.t_exit > span.t_entry;
}

// A hit on the sample's `triangle` at `tile_point` of `at` (unwrapped), its
// normal there `tile_normal`: the hit's world point and normal.
template <typename Slab>
void finish_hit(const Slab& at, uint32_t triangle, Vec3 tile_point, Vec3 tile_normal, VirtualHit& out) {
  out.triangle = triangle;
  out.tile_point = tile_point;
  out.point = at.to_world(tile_point);
  out.tile_normal = tile_normal;
  out.normal = at.normal_to_world(tile_point, tile_normal);
}

}  // namespace

VirtualHit trace_virtual(const QuadSlab& slab, const PeriodicTracer& micro, const Ray& ray) {
  VirtualHit out;
  SlabSpan span;
  if (!start_trace(slab, micro, ray, span, out)) return out;
  const Vec3 a = slab.map.tile_from_world(slab.i, slab.j, ray.origin + ray.dir * span.t_entry);
  const Vec3 b = slab.to_texture(ray.origin + ray.dir * span.t_exit);
  const Vec3 segment = b - a;
  const float length_tile = length(segment);
  if (!(length_tile > 0)) return out;
  const Vec3 d = segment / length_tile;
  // The tiling ends at the quad's edges: a ray that runs past one before
  // touching anything leaves through the side and goes on in the scene.
  const PeriodicHit h = micro.trace(a, d, slab.map.distance_to_edge(slab.i, slab.j, a, d));
  out.queries = h.queries;
  out.end = h.end;
  out.through = h.end == span.far_face || h.end == TraceEnd::kExitSide;
  out.t = span.t_entry + (span.t_exit - span.t_entry) * std::min(h.distance / length_tile, 1.0f);
  if (h.end == TraceEnd::kHit) finish_hit(slab, h.triangle, a + d * h.distance, h.normal, out);
  return out;
}

namespace {

// The side of triangle `t` shared with patch `from` (-1: none). A walk does
// not leave a triangle back through the side it came in by: where the two
// frames disagree about which way the ray crosses it (the line runs steeply
// over a fold), it goes on in the new triangle's frame rather than bouncing
// between the two.
int entry_side(const TexturedTriangle& t, uint32_t from) {
  for (int e = 0; e < 3; ++e)
    if (t.neighbour[e] == int32_t(from)) return e;
  return -1;
}

}  // namespace

MeshWalk walk_mesh(const PatchScene& scene, uint32_t patch, const PeriodicTracer& micro, Vec3 p, Vec3 w,
                   bool visibility_only, const Vec3* start) {
  MeshWalk out;
  out.patch = patch;
  int came_through = -1;
  const float pad = slab_pad(micro);
  for (int step = 0; step < kMaxWalkSteps; ++step) {
    const TexturedTriangle& t = scene.mesh_triangle(out.patch);
    const Vec3 x = p + w * out.distance;
    const Vec3 a = step == 0 && start ? *start : t.local_from_world(x);
    Vec3 d = t.local_from_world(x + w) - t.local_from_world(x);  // texture units per unit of world distance
    const float rate = length(d);
    if (!(rate > 0)) return out;
    d = d / rate;
    // Where the line leaves this triangle's slab on the face it heads for.
    if (d.z != 0) {
      const float face = d.z < 0 ? micro.z_min() - pad : micro.z_max() + pad;
      out.beyond = std::max(out.beyond, out.distance + std::max((face - a.z) / d.z, 0.0f) / rate);
    }
    int edge = -1;
    const float to_side = t.distance_to_side(a, d, edge, came_through);
    PeriodicHit h;
    if (visibility_only) {
      const PeriodicTracer::Visibility v = micro.visibility(a, d, to_side);
      h.end = v.end;
      h.queries = v.queries;
    } else {
      h = micro.trace(a, d, to_side);
    }
    out.queries += h.queries;
    const TraceEnd end = h.end;
    if (end != TraceEnd::kExitSide) {
      out.end = end;
      if (end == TraceEnd::kHit && !visibility_only) {
        out.hit = h;
        out.texture_point = a + d * h.distance;
        out.distance += h.distance / rate;
      }
      return out;
    }
    // Through side `edge` into the neighbour, or out of the mesh.
    out.distance += to_side / rate;
    const int32_t next = edge >= 0 ? t.neighbour[edge] : -1;
    if (next < 0 || !scene.textured_triangle(uint32_t(next))) {
      out.end = TraceEnd::kExitSide;
      return out;
    }
    came_through = entry_side(scene.mesh_triangle(uint32_t(next)), out.patch);
    out.patch = uint32_t(next);
  }
  out.end = TraceEnd::kLost;
  return out;
}

uint32_t locate_on_mesh(const PatchScene& scene, uint32_t patch, Vec3 p, Vec3 w, float distance) {
  float travelled = 0;
  int came_through = -1;
  for (int step = 0; step < kMaxWalkSteps; ++step) {
    const TexturedTriangle& t = scene.mesh_triangle(patch);
    const Vec3 x = p + w * travelled;
    const Vec3 a = t.local_from_world(x);
    Vec3 d = t.local_from_world(x + w) - a;
    d.z = 0;  // across the surface only
    const float rate = length(d);
    if (!(rate > 0)) return patch;
    int edge = -1;
    const float to_side = t.distance_to_side(a, d / rate, edge, came_through) / rate;
    if (travelled + to_side >= distance || edge < 0) return patch;
    travelled += to_side;
    const int32_t next = t.neighbour[edge];
    if (next < 0 || !scene.textured_triangle(uint32_t(next))) return patch;
    came_through = entry_side(scene.mesh_triangle(uint32_t(next)), patch);
    patch = uint32_t(next);
  }
  return patch;
}

VirtualHit trace_virtual(const TriangleSlab& slab, const PeriodicTracer& micro, const Ray& ray) {
  VirtualHit out;
  SlabSpan span;
  if (!start_trace(slab, micro, ray, span, out)) return out;
  // Where the ray enters the slab: over the triangle (a ray that met its
  // slab top), or, for a ray that met the triangle's plane (h = 0) inside it,
  // over whichever triangle lies that far back across the surface.
  const Vec3 entry = ray.origin + ray.dir * span.t_entry;
  uint32_t start = slab.patch;
  if (!slab.tri().contains(slab.to_texture(entry))) {
    const Vec3 base = ray.origin + ray.dir * span.t_base;
    const float back = span.t_base - span.t_entry;
    start = back > 0 ? locate_on_mesh(slab.scene, slab.patch, base, -ray.dir, back)
                     : locate_on_mesh(slab.scene, slab.patch, base, ray.dir, -back);
  }
  const float scale = length(ray.dir);
  const Vec3 w = ray.dir / scale;
  const MeshWalk walk = walk_mesh(slab.scene, start, micro, entry, w, false);
  out.queries = walk.queries;
  out.end = walk.end;
  const bool face = walk.end == TraceEnd::kExitFront || walk.end == TraceEnd::kExitBack;
  out.through = face || walk.end == TraceEnd::kExitSide;
  // Through a face: on past the slab of every triangle the walk crossed, so
  // that the ray going on in the scene does not meet one of their base
  // triangles again and trace its micro-geometry twice (over a fold, a point
  // below one triangle's slab may still be inside its neighbour's).
  out.t = span.t_entry + (face ? std::max(walk.distance, walk.beyond) : walk.distance) / scale;
  out.patch = walk.patch;
  if (walk.end == TraceEnd::kHit)
    finish_hit(slab.at(walk.patch), walk.hit.triangle, walk.texture_point, walk.hit.normal, out);
  return out;
}

Rgb Gatherer::shade_virtual(uint32_t patch, const Ray& ray, float spread, int depth,
                            Rng& rng, GatherScratch& scratch) const {
  int tile_i = 0, tile_j = 0;
  if (const TileMap* map = patches_.tile_map(patch, tile_i, tile_j))
    return shade_virtual(QuadSlab{*map, tile_i, tile_j}, patch, ray, spread, depth, rng, scratch);
  if (patches_.textured_triangle(patch))
    return shade_virtual(TriangleSlab{patches_, patch}, patch, ray, spread, depth, rng, scratch);
  return Rgb(0.0f);
}

uint32_t Gatherer::patch_under(const QuadSlab&, uint32_t patch, Vec3 unwrapped, Vec2& uv) const {
  // The tile (of this quad) the point lies over, and (u, v) there.
  uint32_t over = patch;
  uv = {unwrapped.x - std::floor(unwrapped.x), unwrapped.y - std::floor(unwrapped.y)};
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
      uv = {std::clamp(unwrapped.x, 0.0f, 1.0f), std::clamp(unwrapped.y, 0.0f, 1.0f)};
    }
  }
  return over;
}

uint32_t Gatherer::patch_under(const TriangleSlab& slab, uint32_t patch, Vec3 unwrapped, Vec2& uv) const {
  // The triangle itself, at the nearest point of it (a hit of its map's
  // extension lies just beyond a side).
  const TexturedTriangle& t = slab.tri();
  uv = root_uv_of_texture_point(t, {unwrapped.x + t.base.x, unwrapped.y + t.base.y});
  return patch;
}

namespace {

// Occlusion through the micro-geometry from texture point `from` of `slab`
// (already off the micro-surface) along the unit texture-space direction d,
// world direction wd: over a quad, to its edge; over a mesh, walking across
// its triangles.
PeriodicTracer::Visibility slab_visibility(const QuadSlab& slab, const PeriodicTracer& micro, Vec3 from, Vec3 d,
                                           Vec3) {
  return micro.visibility(from, d, slab.map.distance_to_edge(slab.i, slab.j, from, d));
}
PeriodicTracer::Visibility slab_visibility(const TriangleSlab& slab, const PeriodicTracer& micro, Vec3 from, Vec3,
                                           Vec3 wd) {
  const MeshWalk walk = walk_mesh(slab.scene, slab.patch, micro, slab.to_world(from), wd, true, &from);
  return {walk.end, walk.queries};
}

}  // namespace

template <typename Slab>
Rgb Gatherer::shade_virtual(const Slab& slab, uint32_t patch, const Ray& ray, float spread, int depth, Rng& rng,
                            GatherScratch& scratch) const {
  const RadiosityNode& root = nodes_[patch];
  const GatherTexture& tx = textures_[size_t(root.texture)];
  const PeriodicTracer& micro = *tx.micro;
  const VirtualHit h = trace_virtual(slab, micro, ray);
  scratch.counters.virtual_queries += h.queries;
  if (h.end == TraceEnd::kHit) {
    const Vec3 unwrapped = h.tile_point;
    const Vec3 x = h.point;
    // The slab of the surface the hit lies over (a mesh's walk may end in a
    // neighbouring triangle, whose texture space the hit is given in).
    const uint32_t frame = h.patch == kInvalidId ? patch : h.patch;
    const Slab at = slab.at(frame);
    Vec2 uv;
    const uint32_t over = patch_under(at, frame, unwrapped, uv);
    const float u = uv.x, v = uv.y;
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
    const uint8_t off = patches_.effects_off(patch);
    const bool shadows = options_.self_shadow && (off & kNoSelfShadow) == 0;
    // Self-shadowing at the hit itself: whether light from world direction wd
    // gets there through the periodic micro-geometry (one occlusion ray from
    // the hit, off the side of the micro-surface wd lies on).
    auto micro_visible = [&](Vec3 wd) {
      const Vec3 ahead = at.to_texture(x + wd * at.tile_size());
      Vec3 d = ahead - at.to_texture(x);
      const float len = length(d);
      if (!(len > 0)) return true;
      d = d / len;
      const float side = dot(h.tile_normal, d) >= 0 ? 1.0f : -1.0f;
      const Vec3 from = unwrapped + h.tile_normal * (side * micro.epsilon());
      const PeriodicTracer::Visibility vis = slab_visibility(at, micro, from, d, wd);
      scratch.counters.self_shadow += vis.queries;
      return vis.end != TraceEnd::kHit && vis.end != TraceEnd::kLost;
    };
    const Rgb rho = tx.reflectance[tri] * kInvPi, tau = tx.transmittance[tri] * kInvPi;
    const bool fi = options_.interreflection && (off & kNoInterreflection) == 0 && front_seen &&
                    tx.interreflection.patch_count() > tri;
    const auto sphere = 2 * size_t(tx.tables->count);
    const float* f = fi ? tx.interreflection.data().data() + size_t(tri) * sphere * 3 : nullptr;
    // What arrives from the scene along wd at y, from where the line leaves
    // the slab: starting at the micro-surface, a grazing ray would cross the
    // neighbouring tiles' patches and be shadowed twice (by the micro-geometry
    // it traced and by their transparency).
    const float pad = slab_pad(micro);
    const float hx = dot(x - at.origin(), at.normal()) / at.tile_size();
    auto scene_transmission = [&](Vec3 wd, Vec3 y, uint32_t emitter_root) {
      const float dh = dot(wd, at.normal()) / at.tile_size();
      Vec3 from = offset_ray_origin(x, dh >= 0 ? at.normal() : -at.normal(), patches_.scale());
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
    // F_i of the listed light: F_i is per unit irradiance on a plane facing
    // the light, so an element brings the integral of its radiance times F_i
    // over the solid angle it fills. Points drawn by the form factor toward
    // either side of the tile's plane (F_i covers the sphere: light through
    // holes inter-reflects too) weigh each direction by its cosine there,
    // which the estimate divides out; F_i falls to 0 at the plane's horizon,
    // so the ratio stays bounded.
    auto add_listed_fi = [&](int, Vec3 plane, Vec3 wd, Vec3 y, uint32_t emitter_root, const Rgb& l, float ff) {
      const float cosine = dot(plane, wd);
      if (!(cosine > 0)) return;
      const float seen = scene_transmission(wd, y, emitter_root);
      if (!(seen > 0)) return;
      // F_i was baked at the bins' centre directions: read between them.
      const HemisphereBins::Bilinear b = tx.tables->bins.sphere_bilinear(to_local(leaf, wd));
      Rgb fd(0.0f);
      for (int c = 0; c < 4; ++c) {
        const float* fs = f + 3 * size_t(b.bins[c]);
        fd += Rgb(fs[0], fs[1], fs[2]) * b.weights[c];
      }
      inter += l * fd * (kPi * ff * seen / (cosine * float(list_rays)));
    };
    if (f) sample_list(g, x, leaf.normal, fi_rng, add_listed_fi);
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
        // The bin, by its weight: ray r draws from the r-th of `rays` equal
        // parts of the weights' sum (stratified), so that two rays do not
        // both land among the low bins the micro-geometry hides.
        float pick = (float(r) + shadow_rng.uniform()) / float(rays) * total;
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
