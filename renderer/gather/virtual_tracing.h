// Virtual ray tracing's geometry (paper §2; docs/design.md §2, §6): a world ray
// traced through the slab of a textured tile into the sample's periodic
// micro-geometry, placed by the one tile map (renderer/tile_map.h) that also
// places the explicit scene, so that both see the same surfaces.
#pragma once

#include <algorithm>
#include <cstdint>

#include "common/embree.h"
#include "common/periodic_tracer.h"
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
};

// The slab is entered and left this far outside its faces: kSlabPad times
// its thickness, or tile units for a slab thinner than one (slab_pad).
inline constexpr float kSlabPad = 1e-3f;
inline float slab_pad(const PeriodicTracer& micro) {
  return kSlabPad * std::max(micro.z_max() - micro.z_min(), 1.0f);
}

// Traces `ray` (world; its origin before or inside the slab, tmin honoured)
// through the slab over tile (i, j) of `map`: from where it enters the slab
// (its top from the front, its bottom from the back, padded by kSlabPad) to
// where it would leave it on the other face, both points mapped exactly, along the straight
// texture-space segment between them.
VirtualHit trace_virtual(const TileMap& map, int i, int j, const PeriodicTracer& micro, const Ray& ray);

}  // namespace loom::render
