// The virtual goniophotometer (DESIGN §4-5, paper §2): BRDF, BTDF and
// transparency pyramids of a sample, simulated over its infinite periodic tiling.
//
// For each finest-level cell and incident bin i (front: light from +z; back:
// from -z), K rays enter: stratified points on the macro plane z = 0 inside the
// cell, stratified directions inside bin i weighted by cos(theta) (constant
// radiance over the bin), each starting just outside the slab on the line that
// crosses z = 0 at its point (the cell that "receives" it). Paths bounce on the
// Lambertian micro-materials (reflection, and diffuse transmission through thin
// sheets) with Russian roulette, up to `bounces` interactions; each exit is
// attributed to (cell, exit bin, side). Then, exactly as DESIGN §4 defines:
//   brdf(i,o)  = energy leaving to the incident side in bin o / incident energy / projsolid(o)
//   btdf(i,o)  = the same for light leaving on the other side after >= 1 interaction
//   transparency(i) = fraction crossing the slab touching nothing
// A parent cell's tables are the mean of its four children.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <nlohmann/json.hpp>

#include "baker/periodic_tracer.h"
#include "common/progress.h"
#include "common/status.h"

namespace loom::bake {

struct GonioOptions {
  int levels = 3;         // pyramid levels L (level l has 2^l x 2^l cells)
  int bins_per_axis = 8;  // N
  int samples = 256;      // rays per finest cell and incident bin
  int bounces = 16;       // most interactions a path may have
  uint64_t seed = 1;
  Progress* progress = nullptr;  // advanced once per (side, finest cell, incident bin)
};

// Tables in the pack's layouts (formats/pack.h): per side (0 front, 1 back) and level.
struct BsdfTables {
  int levels = 0, bins_per_axis = 0;
  // [side][level]: [2^l, 2^l, B, B, 3] (rows along y), 1/sr
  std::array<std::vector<std::vector<float>>, 2> brdf, btdf;
  // [side][level]: [2^l, 2^l, B]
  std::array<std::vector<std::vector<float>>, 2> transparency;
  uint64_t rays = 0;  // rays traced (every segment Embree saw)
  // Monte Carlo standard errors, finest level: {"brdf_front": {"mean_abs":..,"max_abs":..,
  // "mean_rel":..}, ...} and the directional albedo's; goes into the pack's error_summary.
  nlohmann::json error_summary;
};

// Runs the whole simulation on all cores (TBB), deterministic for (seed, options)
// whatever the thread count.
Result<BsdfTables> bake_bsdf(const PeriodicScene& scene, const GonioOptions& options);

}  // namespace loom::bake
