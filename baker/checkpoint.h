// Checkpoints of a bake in progress, for `loom-bake --resume` (docs/resume.md):
// which phases' sections a checkpoint holds, the key that ties it to the bake's
// inputs, and when it is saved.
//
// While baking PACK, the bake saves the work units it has completed to
// PACK.checkpoint (checkpoint_path): goniophotometer items, shadow-map
// patches, inter-reflection patches' first step and bounces, and the
// inter-reflection phase once it is complete. A resumed bake computes only the
// missing units; since every unit draws from its own random stream, the pack is
// byte-identical to an uninterrupted bake.
//
// The file is a checkpoint container (formats/checkpoint_file.h: header, key,
// tagged sections, checksum; written atomically) of format kCheckpointVersion.
// Each phase encodes, decodes and validates its own sections, beside its code:
// goniophotometer.h (tag 1), shadow_maps.h (tag 2), interreflection.h (tags
// 3-5); docs/resume.md has the whole byte layout.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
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
#include "formats/checkpoint_file.h"

namespace loom::bake {

// The format version of loom-bake's checkpoints: the container's layout and
// every phase's sections. A change to any section's payload bumps it.
inline constexpr uint32_t kCheckpointVersion = 2;  // 2: the goniophotometer saves replicas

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

// Reads the checkpoint at `path` and validates its container for
// kCheckpointVersion (formats/checkpoint_file.h), its sections not decoded yet.
// Errors, one sentence naming the file and saying how to start over:
// unreadable, not a checkpoint, another format version, corrupt or truncated.
Result<CheckpointFile> read_checkpoint(const std::filesystem::path& path);

// The phases a checkpoint's sections must fit: the bake at hand's options.
struct CheckpointPhases {
  GonioOptions bsdf;
  ShadowOptions shadow;
  InterreflectionOptions interreflection;
  size_t patches = 0;  // micro-patches of the prepared sample
};

// The decoded work: a phase absent from the file is nullopt.
struct Checkpoint {
  std::optional<GonioWork> bsdf;
  std::optional<ShadowWork> shadow;
  std::optional<Interreflection> interreflection;
  std::optional<InterreflectionWork> interreflection_work;
};
// Each phase decodes its sections. Errors (naming the file, saying how to start
// over): a section of no phase, or one its phase refuses (it does not fit
// `phases`, or is malformed).
Result<Checkpoint> load_checkpoint(const CheckpointFile& file, const CheckpointPhases& phases);

// What a save writes: the done units of each phase so far (null: none).
struct CheckpointContents {
  const CheckpointKey* key = nullptr;
  const GonioWork* bsdf = nullptr;
  const ShadowWork* shadow = nullptr;
  const std::vector<uint64_t>* shadow_words = nullptr;  // the work's, then the maps'
  const Interreflection* interreflection = nullptr;
  const InterreflectionWork* interreflection_work = nullptr;  // while the phase runs
};
// The whole file, sections in tag order. Safe while workers run: reads only
// units marked done.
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
