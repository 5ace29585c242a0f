// Virtual ray tracing's geometry (paper §2; docs/design.md §2, §6): a world ray
// traced through the slab of a textured tile into the sample's periodic
// micro-geometry, placed by the one tile map (renderer/tile_map.h) that also
// places the explicit scene, so that both see the same surfaces.
#pragma once

#include <algorithm>
#include <cstdint>

#include "common/embree.h"
#include "common/periodic_tracer.h"
#include "renderer/radiosity/patch_scene.h"
#include "renderer/textured_mesh.h"
#include "renderer/tile_map.h"

namespace loom::render {

struct VirtualHit {
  // kHit, kExitFront or kExitBack (the ray crossed the slab through a hole),
  // kExitSide (it left the quad's tiles through an edge), or kLost (a grazing
  // ray absorbed, or a ray parallel to the slab).
  TraceEnd end = TraceEnd::kLost;
  uint32_t triangle = kInvalidId;  // the sample's triangle (kHit)
  Vec3 tile_point;                 // texture space of the ray's tile, x and y not wrapped (kHit)
  Vec3 point;                      // world (kHit)
  Vec3 normal;                     // world, unit, the triangle's geometric orientation (kHit)
  Vec3 tile_normal;                // the same in texture space (kHit)
  bool through = false;            // left the slab on its far face (through a hole) or through the quad's edge
  float t = 0;                     // ray parameter of the hit, or of where the ray left the slab
  uint32_t queries = 0;            // Embree queries made
  uint32_t patch = kInvalidId;     // over a mesh: the triangle whose texture space tile_point is in
};

// The slab is entered and left this far outside its faces: kSlabPad times
// its thickness, or tile units for a slab thinner than one (slab_pad).
inline constexpr float kSlabPad = 1e-3f;
inline float slab_pad(const PeriodicTracer& micro) {
  return kSlabPad * std::max(micro.z_max() - micro.z_min(), 1.0f);
}

// The slab of one textured surface as virtual ray tracing sees it, through
// one interface: tile (i, j) of a textured quad's tile map (texture points
// relative to the tile; the tiling ends at the quad's edges), or a textured
// mesh triangle (texture points absolute; a ray walks across its sides into
// its neighbours' slabs, each in its own frame, and ends at the mesh's
// boundary). `at(patch)` is the slab of the patch a hit was found over.
struct QuadSlab {
  const TileMap& map;
  int i = 0, j = 0;
  Vec3 origin() const { return map.quad()[0]; }
  Vec3 normal() const { return map.normal(); }
  float tile_size() const { return map.tile_size(); }
  Vec3 to_texture(Vec3 p) const { return map.tile_from_world_unclamped(i, j, p); }
  Vec3 to_world(Vec3 t) const { return map.world_from_tile(i, j, t); }
  Vec3 normal_to_world(Vec3 t, Vec3 n) const { return map.normal_to_world(i, j, t, n); }
  QuadSlab at(uint32_t) const { return *this; }
};
struct TriangleSlab {
  const PatchScene& scene;
  uint32_t patch = 0;  // a textured mesh triangle
  const TexturedTriangle& tri() const { return scene.mesh_triangle(patch); }
  Vec3 origin() const { return tri().origin; }
  Vec3 normal() const { return tri().normal; }
  float tile_size() const { return tri().tile_size; }
  Vec3 to_texture(Vec3 p) const { return tri().local_from_world(p); }  // TexturedTriangle's local coordinates
  Vec3 to_world(Vec3 t) const { return tri().world_from_local(t); }
  Vec3 normal_to_world(Vec3, Vec3 n) const { return tri().normal_to_world(n); }
  TriangleSlab at(uint32_t p) const { return {scene, p}; }
};

// Most triangle sides one walk across a textured mesh crosses (a ray along
// an edge could otherwise bounce between its two triangles): past them it is
// absorbed, as a grazing ray is (TraceEnd::kLost).
inline constexpr int kMaxWalkSteps = 256;

// A world ray through the micro-geometry over a textured mesh: from world
// point p (in the slab of `patch`'s triangle) along the unit world direction
// w, in each triangle's own frame, crossing into the neighbour across the
// side it leaves through (TexturedTriangle::neighbour) until it hits, leaves
// the slab on a face, or leaves the mesh through its boundary (kExitSide).
struct MeshWalk {
  TraceEnd end = TraceEnd::kLost;
  uint32_t patch = 0;     // the triangle it ended in (the hit's frame)
  PeriodicHit hit;        // kHit: in that triangle's local coordinates (point unwrapped below)
  Vec3 texture_point;     // kHit: unwrapped, that triangle's local coordinates
  float distance = 0;     // world distance travelled
  // World distance at which the line has left the slab of every triangle it
  // crossed, on the face it headed for in each (the ray goes on from there
  // after a face exit).
  float beyond = 0;
  uint32_t queries = 0;
};
// `start`, when given, is p in `patch`'s local coordinates (an occlusion ray
// leaving a micro-surface: mapped to the world and back it could land behind it).
MeshWalk walk_mesh(const PatchScene& scene, uint32_t patch, const PeriodicTracer& micro, Vec3 p, Vec3 w,
                   bool visibility_only, const Vec3* start = nullptr);
// The triangle over which world point p + w * distance lies, walking from
// `patch` (whose prism holds p) across sides only (no micro-geometry): where
// a ray entering the slab over a neighbour of the triangle it hits starts.
uint32_t locate_on_mesh(const PatchScene& scene, uint32_t patch, Vec3 p, Vec3 w, float distance);

// Traces `ray` (world; its origin before or inside the slab, tmin honoured)
// through `slab`: from where it enters the slab (its top from the front, its
// bottom from the back, padded by kSlabPad) until it hits, leaves the slab's
// other face, or leaves the surface through a side. Over a quad both points
// are mapped exactly and the straight texture-space segment between them
// traced; over a mesh the ray walks across its triangles (walk_mesh).
VirtualHit trace_virtual(const QuadSlab& slab, const PeriodicTracer& micro, const Ray& ray);
VirtualHit trace_virtual(const TriangleSlab& slab, const PeriodicTracer& micro, const Ray& ray);

// Tile (i, j) of a textured quad.
inline VirtualHit trace_virtual(const TileMap& map, int i, int j, const PeriodicTracer& micro, const Ray& ray) {
  return trace_virtual(QuadSlab{map, i, j}, micro, ray);
}

}  // namespace loom::render
