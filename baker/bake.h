// The whole bake: sample file in, complete pack out (docs/design.md §4-5).
//
// load -> prepare (clip, repair, seams, remesh) -> periodic ray scene ->
// BRDF/BTDF/transparency pyramids -> self-shadow maps -> F_i -> pack, written
// atomically. Every table is simulated over the infinite periodic tiling.
// Deterministic for a seed, whatever the thread count.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include "baker/sample.h"
#include "common/math.h"
#include "common/stats.h"
#include "common/status.h"

namespace loom::bake {

// Limits on options (absurd values are refused with a message, see --help).
// Each phase owns its options' limits, in its header: --levels, --bins,
// --samples, --bounces in baker/goniophotometer.h (kGonioMax*), --shadow-rays
// in baker/shadow_maps.h, --form-factor-rays in baker/interreflection.h,
// --microfacets in baker/sample.h. The bake itself owns these:
// Largest estimated peak memory of a bake (tables, tallies, shadow maps, F_i),
// lowered to the machine's physical memory where that is smaller: a bake over
// it is refused before it allocates, with the estimate.
// Seconds of work between two checkpoint saves (docs/resume.md), by default.
inline constexpr double kDefaultCheckpointIntervalS = 60;
inline constexpr double kMaxCheckpointIntervalS = 7 * 24 * 3600;

struct BakeOptions {
  int levels = 3;
  int bins_per_axis = 8;
  // Goniophotometer (baker/goniophotometer.h): per replica, escape rays per
  // finest row (cell, incident bin) and walks per surface point and side;
  // replicas until the per-entry errors meet target_error, within
  // [min_replicas, max_replicas] and max_seconds (0: no limit).
  int samples = 256;
  int walks = 16;
  int min_replicas = 16;
  int max_replicas = 256;
  double target_error = 0.01;
  double max_seconds = 0;
  int bounces = 16;            // most interactions per path
  uint64_t seed = 1;
  int threads = 0;             // 0: all cores
  int shadow_rays_per_bin = 5;  // odd: no ties in the majority vote
  int form_factor_rays = 256;  // per micro-patch, for F_i
  std::string vdb_grid;        // .vdb input: grid name ("" = first level set)
  std::optional<Rgb> reflectance_override;
  std::optional<Rgb> transmittance_override;
  PrepareOptions prepare;      // micro-patch target, seams, z-range, holes
  bool progress = true;
  // Checkpoints (baker/checkpoint.h, docs/resume.md): saved to PACK.checkpoint
  // every checkpoint_interval_s seconds of work (0: never), at the end of the
  // bsdf and shadow-map phases (when a tenth of the interval has passed since
  // the last save) and on a stop. `resume`: continue from that
  // file (without one: bake from the start, stats resume/note says so).
  double checkpoint_interval_s = kDefaultCheckpointIntervalS;
  bool resume = false;
  // Tests: called after each work unit ("bsdf" item, "shadow" patch,
  // "interreflection" patch of its ray-traced first step,
  // "interreflection_bounce" of its micro-radiosity) finishes,
  // with the count finished so far in this run, from any thread.
  std::function<void(std::string_view phase, uint64_t finished)> after_unit;
};

// Checks every option's range: the bake's own, then each phase's
// check_options() on the options the bake would give it (so that no phase
// refuses them later); the message names the option.
Status validate(const BakeOptions& options);

// The bake's peak memory, estimated from its options and micro-patch count.
struct BakeMemory {
  uint64_t bsdf_bytes = 0;             // BRDF/BTDF/transparency tables and per-item tallies
  uint64_t shadow_bytes = 0;           // self-shadow bit maps
  uint64_t interreflection_bytes = 0;  // F_i and its working buffers
  // A checkpoint save builds its file in memory (docs/resume.md): at most the
  // larger of the BSDF work and the F_i state; 0 with checkpoints off.
  uint64_t checkpoint_bytes = 0;
  uint64_t total() const { return bsdf_bytes + shadow_bytes + interreflection_bytes + checkpoint_bytes; }
};
BakeMemory estimate_bake_memory(const BakeOptions& options, uint64_t micro_patches);
// Refuses (naming `source`, the estimate and the options to lower) a bake whose
// estimate exceeds `budget_bytes` (memory_budget_bytes(kMaxMemoryBytes) by default).
Status check_bake_memory(const std::string& source, const BakeOptions& options, uint64_t micro_patches,
                         uint64_t budget_bytes = 0);

// Bakes `sample_path` into `pack_path`. On failure nothing is written (a previous
// file at `pack_path` stays as it was). On a stop (loom::interrupted(), polled
// throughout) it saves the checkpoint and returns interrupted_status(); stats
// resume/checkpoint_saved then names the file (absent when none could be saved).
// On success the checkpoint is removed. Fills `stats` with rays, rays per second,
// time per table, peak memory, preparation figures and error estimates.
Status bake(const std::filesystem::path& sample_path, const std::filesystem::path& pack_path,
            const BakeOptions& options, Stats& stats);

}  // namespace loom::bake
