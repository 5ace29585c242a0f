// Self-shadow maps (DESIGN §4, paper §2 Fig. 3): per micro-patch sample point,
// one bit per sphere bin: 1 when a ray from the point in that bin's direction
// leaves the slab (through the periodic tiling) without hitting geometry.
#pragma once

#include <cstdint>
#include <vector>

#include "baker/periodic_tracer.h"
#include "common/progress.h"
#include "common/status.h"

namespace loom::bake {

struct ShadowOptions {
  int bins_per_axis = 8;
  int rays_per_bin = 4;   // jittered rays per bin; the bit is set when most of them escape
  uint64_t seed = 1;
  Progress* progress = nullptr;  // advanced once per micro-patch
};

struct ShadowMaps {
  // [patch][shadow_words_per_patch(N)] u64: sphere bin s is bit s%64 of word s/64.
  std::vector<uint64_t> words;
  std::vector<Vec3> sample_points;  // one per micro-patch (its centroid), tile units
  uint64_t rays = 0;
};

Result<ShadowMaps> bake_shadow_maps(const PeriodicScene& scene, const ShadowOptions& options);

}  // namespace loom::bake
