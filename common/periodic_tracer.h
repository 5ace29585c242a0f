// Ray tracing in the infinite periodic tiling of a sample (docs/design.md §2), shared by
// the baker (goniophotometer, shadow maps, F_i) and the renderer (virtual ray
// tracing into a pack's micro-geometry).
//
// Wrap-around rather than instancing: a ray is traced against the one tile's
// triangles inside the current cell's prism; when it leaves through a side it
// re-enters through the opposite side (translated by one period) and goes on,
// until it hits a triangle or leaves the slab through z_max (front) or z_min
// (back). Because a prepared sample lies inside the tile prism, this is exactly
// the infinite tiling, and both sides of a seam see the same world.
#pragma once

#include <cstdint>
#include <limits>
#include <memory>
#include <span>

#include "common/embree.h"
#include "common/math.h"
#include "common/status.h"

namespace loom {

enum class TraceEnd : uint8_t {
  kHit,        // hit a triangle
  kExitFront,  // left the slab upward (through z_max)
  kExitBack,   // left the slab downward (through z_min)
  kLost,       // ran along the slab for more cells than kMaxCellCrossings (grazing); counted as absorbed
  kExitSide,   // reached the caller's max_distance touching nothing: left a finite textured region through its side
};

struct PeriodicHit {
  TraceEnd end = TraceEnd::kLost;
  uint32_t triangle = kInvalidId;  // index into the sample's triangles (kHit only)
  Vec3 point;                      // hit point, x and y wrapped into [0,1) (kHit only)
  Vec3 normal;                     // unit geometric normal (v1-v0)x(v2-v0) of the triangle
  float distance = 0;              // length travelled along the ray (tile units, unit direction)
  uint32_t queries = 0;            // Embree queries made (one per cell the ray crossed)
};

class PeriodicTracer {
 public:
  // A grazing ray may cross this many cells before it is declared lost.
  static constexpr int kMaxCellCrossings = 4096;

  // One tile's triangles (tile units, inside [0,1]^2 x [z_min, z_max]; copied).
  static Result<PeriodicTracer> build(std::span<const Vec3> positions, std::span<const uint32_t> indices, float z_min,
                                      float z_max);

  // Traces from `origin` (tile space, any x and y: they are wrapped) along the
  // unit direction `dir`. The caller offsets origins off surfaces. A ray that
  // travels `max_distance` (tile units) touching nothing ends there, kExitSide:
  // the tiling of a finite quad ends at its edges.
  static constexpr float kUnbounded = std::numeric_limits<float>::infinity();
  PeriodicHit trace(Vec3 origin, Vec3 dir, float max_distance = kUnbounded) const;
  // Visibility only (Embree occlusion queries, cheaper than trace): kExitFront
  // or kExitBack when the ray leaves the slab touching nothing, kHit when it
  // hits something (no triangle or point is reported), kLost as for trace.
  struct Visibility {
    TraceEnd end = TraceEnd::kLost;
    uint32_t queries = 0;  // one per cell crossed
  };
  Visibility visibility(Vec3 origin, Vec3 dir, float max_distance = kUnbounded) const;
  // True when the ray leaves the slab (either way) without hitting anything.
  bool escapes(Vec3 origin, Vec3 dir) const;

  float z_min() const { return z_min_; }
  float z_max() const { return z_max_; }
  const RayScene& rays() const { return *rays_; }
  // A safe ray-origin offset for points of this sample (tile units).
  float epsilon() const { return epsilon_; }

 private:
  float z_min_ = 0, z_max_ = 0;
  float epsilon_ = 1e-5f;
  std::shared_ptr<RayDevice> device_;
  std::shared_ptr<RayScene> rays_;
};

}  // namespace loom
