// The virtual goniophotometer (docs/design.md §4-5, paper §2): BRDF, BTDF and
// transparency pyramids of a sample, simulated over its infinite periodic tiling.
//
// Tables, exactly as docs/design.md §4 defines them, per finest-level cell and
// incident bin i (front: light from +z; back: from -z), constant radiance over
// the bin, the incident energy the power crossing the cell's part of the macro
// plane z = 0:
//   brdf(i,o)  = energy leaving to the incident side in bin o / incident energy / projsolid(o)
//   btdf(i,o)  = the same for light leaving on the other side after >= 1 interaction
//   transparency(i) = fraction of the incident energy crossing the slab touching nothing
// A parent cell's tables are the mean of its four children.
//
// Estimator (docs/design.md §5; the file's top comment has the derivation).
// The micro-materials are Lambertian, so light that lands on a micro-surface
// point leaves it the same way however it arrived: the tables factor into where
// incident light lands (entry) times how the light a point scatters leaves the
// slab (response). Both come from the same escape rays: a surface point traces
// two rays into every sphere bin; one that escapes the tiling says both that
// light from that bin reaches the point (entry, attributed to the cell where
// its line crosses z = 0) and that the point's scattered light leaves through
// that bin (single scattering, for every incident bin at once). Walks from the
// point add the multiply scattered rest. So every (incident, exit) pair of
// every cell is served by every point. Transparency is straight rays, as
// before; each row is normalized to its landing energy 1 - transparency. The
// work runs as independent replicas (each a stratified point set
// with its own random streams); a table comes from their sums and each
// entry's standard error from their spread, so the errors reported are what two
// bakes with different seeds differ by, whatever the stratification does.
// Replicas are added until the per-entry errors meet target_error (or
// max_replicas, or max_seconds).
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include <nlohmann/json.hpp>

#include "baker/periodic_tracer.h"
#include "common/bins.h"
#include "common/progress.h"
#include "common/status.h"

namespace loom {
class CheckpointBuilder;
class CheckpointFile;
}  // namespace loom

namespace loom::bake {

// Option ranges bake_bsdf accepts (anything else is refused with a Status);
// loom-bake's --bins, --levels, --samples, --walks, --bounces, --min-replicas,
// --max-replicas, --target-error and --max-time are these ranges.
inline constexpr int kGonioMaxBinsPerAxis = 32;  // and at least kMinBinsPerAxis
inline constexpr int kGonioMaxLevels = 8;        // and at least 1 (formats/pack.h reads up to kPackMaxLevels)
inline constexpr int kGonioMaxSamples = 1 << 20; // and at least 1
inline constexpr int kGonioMaxWalks = 1 << 16;   // and at least 1
inline constexpr int kGonioMaxBounces = 1000;    // and at least 1
inline constexpr int kGonioMaxReplicas = 4096;   // and at least 2 (a spread needs two)
inline constexpr double kGonioMaxSeconds = 30 * 24 * 3600;
// Largest total size of the tables (all sides, levels and standard errors), bytes.
inline constexpr uint64_t kGonioMaxTableBytes = uint64_t(8) << 30;
// Escape rays per surface point and sphere bin: two, drawn independently, so
// that the pair (light from bin i, leaving into the same bin i) is estimated
// without bias by pairing each ray with the other one.
inline constexpr int kGonioRaysPerBin = 2;

struct GonioWork;

struct GonioOptions {
  int levels = 3;         // pyramid levels L (level l has 2^l x 2^l cells), in [1, kGonioMaxLevels]
  int bins_per_axis = 8;  // N, in [kMinBinsPerAxis, kGonioMaxBinsPerAxis]
  // Per replica: escape rays per finest row (cell, incident sphere bin), so
  // samples * cells / kGonioRaysPerBin surface points, and as many straight
  // rays per row for the transparency; in [1, kGonioMaxSamples].
  int samples = 256;
  int walks = 16;         // inter-reflection walks per surface point and side, in [1, kGonioMaxWalks]
  int bounces = 16;       // most interactions a path may have, in [1, kGonioMaxBounces]
  // Replicas: at least min_replicas, then more until every table's median
  // per-entry relative standard error is at most target_error and its 95th
  // percentile at most 3 * target_error (0: run max_replicas), or until
  // max_seconds of this phase have passed (0: no limit; a bake stopped by it
  // is not reproducible). 2 <= min_replicas <= max_replicas <= kGonioMaxReplicas.
  int min_replicas = 16;
  int max_replicas = 256;
  double target_error = 0.01;
  double max_seconds = 0;
  uint64_t seed = 1;
  Progress* progress = nullptr;  // advanced once per replica (of max_replicas)
  // Also return the finest level's per-entry standard errors (BsdfTables::*_se).
  bool keep_standard_errors = false;
  // Resumable bakes (bake --resume, baker/checkpoint.h): null, or the work
  // done so far; bake_bsdf goes on from its replicas.
  GonioWork* work = nullptr;
};

// A replica's tally beyond its tables (ray counts, absorbed energy), as words,
// so that a checkpoint stores it bit for bit.
inline constexpr size_t kGonioTallyWords = 8;

// The goniophotometer's work in progress, what a checkpoint saves: the sums
// and sums of squares of the finished replicas' finest-level estimates and
// their tallies. Replicas run one after the other (each on all threads), so
// the work is always `replicas_done` whole replicas; after_item is called
// after each, from the thread that called bake_bsdf.
struct GonioWork {
  int bins = 0;         // B = bins_per_axis^2
  uint64_t cells = 0;   // finest-level cells, 4^(levels-1)
  // [cell][incident sphere bin 2B][exit sphere bin 2B][3]: sphere bin =
  // side * B + bin (common/bins.h); brdf_front is (front, front), btdf_front
  // (front, back), brdf_back (back, back), btdf_back (back, front).
  // Of each replica's raw estimate N (before the row's normalization, docs/design.md
  // §5.3): sums of N, N^2 and N times the row's landing weight W.
  std::vector<double> sum, sum_sq, sum_nw;
  // [cell][incident sphere bin]: the row's landing weight W (sums of W and W^2)
  // and its transparency T (sums of T and T^2).
  std::vector<double> weight_sum, weight_sum_sq;
  std::vector<double> transparency_sum, transparency_sum_sq;
  // [cell][incident sphere bin][reflected, transmitted][3]: the directional
  // albedo's raw estimate (sums of A, A^2, A W).
  std::vector<double> albedo_sum, albedo_sum_sq, albedo_sum_aw;
  std::vector<uint64_t> tallies;  // [replica][kGonioTallyWords], replicas_done of them
  uint32_t replicas_done = 0;
  std::function<void()> after_item;

  // Sized for `options`, nothing done.
  static GonioWork empty_for(const GonioOptions& options);
  uint64_t items() const { return replicas_done; }
};

// Tables in the pack's layouts (formats/pack.h): per side (0 front, 1 back) and level.
struct BsdfTables {
  int levels = 0, bins_per_axis = 0;
  // [side][level]: [2^l, 2^l, B, B, 3] (rows along y), 1/sr
  std::array<std::vector<std::vector<float>>, 2> brdf, btdf;
  // [side][level]: [2^l, 2^l, B]
  std::array<std::vector<std::vector<float>>, 2> transparency;
  // Embree queries made (PeriodicHit::queries summed: a path segment that
  // crosses several tile cells makes one query per cell).
  uint64_t rays = 0;
  uint64_t paths = 0;            // surface points, over all replicas
  uint64_t lost_paths = 0;       // rays the tracer lost (grazing along the slab); absorbed
  uint64_t truncated_paths = 0;  // walks stopped at `bounces` interactions; absorbed
  // Per incident side: energy of lost / truncated walks over the incident energy.
  std::array<double, 2> lost_fraction{}, truncated_fraction{};
  int replicas = 0;           // replicas run
  bool target_met = false;    // the per-entry errors met target_error
  bool stopped_by_time = false;  // max_seconds ended the phase first
  double seconds = 0;  // wall time of bake_bsdf
  // Monte Carlo errors of the finest level, from the replicas' spread: per
  // table (brdf_front, btdf_front, brdf_back, btdf_back, transparency_front,
  // transparency_back) {"median_rel", "p95_rel", "entries"}: the relative
  // standard errors of the entries that are at least a tenth of their row's
  // mean (row: cell, incident bin and channel; for the transparency: cell);
  // also "mean_abs", "max_abs" of every entry, and the same for the
  // directional albedo (albedo_*, transmitted_albedo_*); the lost and
  // truncated energy fractions, replica and path counts. It goes into the
  // pack's error_summary.
  nlohmann::json error_summary;

  // Only with GonioOptions::keep_standard_errors, else empty: the finest level's
  // standard errors, [side] in the layouts of brdf/btdf/transparency[side][levels-1],
  // and of the directional albedo sum_o brdf(i,o) * projsolid(o) and its BTDF
  // counterpart, [2^l, 2^l, B, 3]: the standard deviation of the replicas'
  // estimates over sqrt(replicas).
  std::array<std::vector<float>, 2> brdf_se, btdf_se, transparency_se, albedo_se, transmitted_albedo_se;
};

// Peak bytes bake_bsdf allocates for `options`: the tables of every side and
// level (and the standard errors when kept), the work's sums, and one replica
// accumulator per worker thread (`threads`; 0: this machine's). The tables alone
// are bounded by kGonioMaxTableBytes.
uint64_t bsdf_memory_bytes(const GonioOptions& options, int threads = 0);

// The ranges above, one sentence naming the option (its loom-bake flag too).
// bake_bsdf checks them, then the tables' size; BakeOptions::validate too.
Status check_options(const GonioOptions& options);

// Runs the whole simulation on all cores (TBB), deterministic for (seed, options)
// whatever the thread count, and whatever a resumed GonioWork had done (unless
// max_seconds stopped it). Polls loom::interrupted() and returns
// interrupted_status() soon after a stop is requested (options.work then holds
// the replicas finished). Fails (a Status) on options outside the ranges
// above, on tables larger than kGonioMaxTableBytes, and on a sample whose faces
// lack materials or whose materials are not physical (reflectance and
// transmittance in [0,1], their sum at most 1 per channel).
Result<BsdfTables> bake_bsdf(const PeriodicScene& scene, const GonioOptions& options);

// --- The goniophotometer's checkpoint section (goniophotometer_checkpoint.cpp;
// the container is formats/checkpoint_file.h, the layout docs/resume.md):
//   tag 1: u32 B | u64 cells | u32 replicas_done | when replicas_done > 0:
//          f64 sum, sum_sq, sum_nw (cells*2B*2B*3 each) | f64 weight_sum,
//          weight_sum_sq, transparency_sum, transparency_sum_sq (cells*2B each) |
//          f64 albedo_sum, albedo_sum_sq, albedo_sum_aw (cells*2B*2*3 each) |
//          replicas_done x kGonioTallyWords u64
inline constexpr uint32_t kGonioCheckpointTag = 1;

// Appends the section of `work`'s finished replicas.
void save_bsdf_checkpoint(CheckpointBuilder& file, const GonioWork& work);

// The work `file` saved, sized for `options`; nullopt when it has no section.
// Refuses (CheckpointFile::corrupt) a section for other levels or bins, more
// replicas than kGonioMaxReplicas, or a payload of the wrong size.
Result<std::optional<GonioWork>> load_bsdf_checkpoint(const CheckpointFile& file, const GonioOptions& options);

// A direction in bin `bin` of hemisphere `side` (pointing away from the
// surface) with density proportional to |cos theta| inside the bin, from
// (u1, u2) in [0,1]^2 by inversion, so that stratified inputs stay stratified.
Vec3 sample_bin_cosine(const HemisphereBins& bins, int bin, Side side, double u1, double u2);

}  // namespace loom::bake
