// Checkpoints of a bake in progress, for `loom-bake --resume` (docs/resume.md).
//
// While baking PACK, the bake saves the work units it has completed to
// PACK.checkpoint (checkpoint_path): goniophotometer items (side, finest cell,
// incident bin) with their table slices and tallies, shadow-map patches with
// their words, inter-reflection patches' ray-traced first step (form-factor
// hits, direct irradiance), and the inter-reflection phase once it is complete. A resumed
// bake computes only the missing units; since every unit draws from its own
// random stream, the pack is byte-identical to an uninterrupted bake.
//
// File layout (little-endian, as the machine writes it; Loom builds for x86-64):
//   "LOOMCKPT" | u32 version | u32 0 | u64 key length | key JSON
//   sections, each: u32 tag | u64 payload bytes | payload
//     1 bsdf:   u64 items_per_side | u32 B | u64 done | done x (u64 item | B*3 f32 brdf | B*3 f32 btdf |
//               f32 transparency | kGonioTallyWords u64 tally)
//     2 shadow: u64 patches | u64 words_per_patch | u64 done | done x (u64 patch | words_per_patch u64)
//     3 interreflection: u64 n | n f32 values | n f32 std_error | u64 rays | f64 mean_std_error
//     4 interreflection step 1 (while the phase runs): u64 patches | u64 bins | u64 done | done x
//               (u64 patch | u64 rays | bins f32 irradiance | bins f32 variance | 2 x (u64 n | n x (u32 key, u32 count)))
//     5 interreflection bounces (after 4, once step 3 runs): i32 bounces done | u64 n | n f32 step-2 values |
//               n f32 step-2 errors | 2n f32 radiosity | n f32 front total
//   u64 XXH64 (seed 0) of every byte before it.
// Written whole through AtomicFile, so a kill mid-save leaves the previous
// checkpoint as it was.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "baker/bake.h"
#include "baker/goniophotometer.h"
#include "baker/interreflection.h"
#include "baker/sample.h"
#include "baker/shadow_maps.h"
#include "common/status.h"

namespace loom::bake {

inline constexpr uint32_t kCheckpointVersion = 1;

// PACK + ".checkpoint", beside the pack.
std::filesystem::path checkpoint_path(const std::filesystem::path& pack_path);

// What a checkpoint is valid for: the sample file's name and bytes, the
// prepared sample (mesh, materials: catches an edited .mtl), and every option
// that changes the pack, named as loom-bake's options. Not --threads, -q or
// --checkpoint-interval.
struct CheckpointKey {
  nlohmann::json fields = nlohmann::json::object();
};
Result<CheckpointKey> make_checkpoint_key(const std::filesystem::path& sample_path, const Sample& prepared,
                                          const BakeOptions& options);
// What differs, in words ("--samples 64 there, 32 here"), or "" when nothing does.
std::string describe_key_difference(const CheckpointKey& saved, const CheckpointKey& now);

// A checkpoint file read and verified (magic, version, checksum, key), its
// sections not decoded yet.
struct CheckpointFile {
  std::filesystem::path path;
  CheckpointKey key;
  std::string bytes;
  size_t sections_offset = 0;
};
// Errors (one sentence naming the file): unreadable, not a checkpoint, another
// format version, corrupt or truncated (checksum).
Result<CheckpointFile> read_checkpoint_file(const std::filesystem::path& path);

// The sizes a checkpoint's sections must have for the bake at hand.
struct CheckpointLayout {
  uint64_t bsdf_items_per_side = 0;
  int bsdf_bins = 0;
  uint64_t patches = 0;
  uint64_t shadow_words_per_patch = 0;
  uint64_t interreflection_values = 0;
  uint64_t sphere_bins = 0;
};

// The decoded work: a phase absent from the file is nullopt.
struct Checkpoint {
  std::optional<GonioWork> bsdf;
  std::optional<ShadowWork> shadow;
  std::optional<Interreflection> interreflection;
  std::optional<InterreflectionWork> interreflection_work;
};
// Errors: a section that does not fit `layout` or runs past its end (corrupt).
Result<Checkpoint> decode_checkpoint(const CheckpointFile& file, const CheckpointLayout& layout);

// What a save writes: the done units of each phase so far. `bsdf_tables` is
// the finest level per side (brdf, btdf, transparency): the work's while the
// phase runs, the tables' once it is over (the work's are moved out then).
struct CheckpointContents {
  const CheckpointKey* key = nullptr;
  const GonioWork* bsdf = nullptr;
  std::array<const std::vector<float>*, 6> bsdf_tables{};  // brdf 0, brdf 1, btdf 0, btdf 1, transparency 0, 1
  const ShadowWork* shadow = nullptr;
  const std::vector<uint64_t>* shadow_words = nullptr;
  const Interreflection* interreflection = nullptr;
  const InterreflectionWork* interreflection_work = nullptr;  // while the phase runs
};
// Safe while workers run: reads only units marked done.
std::string encode_checkpoint(const CheckpointContents& contents);

// Saves a bake's checkpoints: when a unit finishes and `interval_s` has passed
// since the last save (one worker saves, the others go on), and when told.
// interval_s = 0: never. Thread-safe.
class CheckpointWriter {
 public:
  CheckpointWriter(std::filesystem::path path, double interval_s);
  bool enabled() const { return interval_s_ > 0; }
  const std::filesystem::path& path() const { return path_; }
  // What the next saves encode; set between phases (no save runs then).
  void set_contents(const CheckpointContents& contents);
  // From workers after each unit.
  void save_if_due();
  // Saves now (stops). Ok and nothing written when not enabled.
  Status save_now();
  // Phase ends: saves when a tenth of the interval has passed since the last
  // save (or the start), so that a short bake does not pay for saves it would
  // never resume from (a stop still saves).
  Status save_at_phase_end();

  int saves() const { return saves_; }
  double seconds() const { return seconds_; }
  uint64_t last_bytes() const { return last_bytes_; }
  // The first failed save (periodic saves go on trying), ok when none failed.
  Status first_error() const;

 private:
  Status save_locked();
  std::filesystem::path path_;
  double interval_s_;
  CheckpointContents contents_;
  std::mutex mutex_;
  std::atomic<int64_t> next_due_ns_{0};
  int64_t last_save_ns_ = 0;  // or the start
  int saves_ = 0;
  double seconds_ = 0;
  uint64_t last_bytes_ = 0;
  std::optional<std::string> first_error_;
};

}  // namespace loom::bake
