// Checkpoints of a bake in progress: the key, which phases' sections a checkpoint
// holds, and the saves (see checkpoint.h).
#include "baker/checkpoint.h"

#include <xxhash.h>

#include <chrono>
#include <fstream>
#include <memory>
#include <span>
#include <string_view>

#include <fmt/format.h>

#include "common/atomic_file.h"
#include "common/stats.h"

namespace loom::bake {
namespace {

std::string hex64(uint64_t v) { return fmt::format("{:016x}", v); }

// The prepared sample's bytes, hashed for its key.
template <typename T>
void put(std::string& out, const T& value) {
  static_assert(std::is_trivially_copyable_v<T>);
  out.append(reinterpret_cast<const char*>(&value), sizeof(T));
}

template <typename T>
void put_span(std::string& out, std::span<const T> values) {
  out.append(reinterpret_cast<const char*>(values.data()), values.size_bytes());
}

Result<uint64_t> hash_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return error("{}: cannot read the sample to key its checkpoint", path.string());
  std::unique_ptr<XXH64_state_t, decltype(&XXH64_freeState)> state(XXH64_createState(), &XXH64_freeState);
  XXH64_reset(state.get(), 0);
  std::vector<char> buffer(size_t(1) << 20);
  while (in) {
    in.read(buffer.data(), std::streamsize(buffer.size()));
    XXH64_update(state.get(), buffer.data(), size_t(in.gcount()));
  }
  if (in.bad()) return error("{}: cannot read the sample to key its checkpoint", path.string());
  return XXH64_digest(state.get());
}

uint64_t hash_prepared(const Sample& sample) {
  std::string bytes;
  const Mesh& m = sample.mesh;
  put(bytes, uint64_t(m.positions.size()));
  put_span(bytes, std::span<const Vec3>(m.positions));
  put(bytes, uint64_t(m.indices.size()));
  put_span(bytes, std::span<const uint32_t>(m.indices));
  put(bytes, uint64_t(m.face_materials.size()));
  put_span(bytes, std::span<const uint32_t>(m.face_materials));
  for (const MeshMaterial& material : m.materials) {
    bytes += material.name;
    bytes += '\0';
    for (const Rgb& c : {material.reflectance, material.transmittance, material.emission})
      for (int ch = 0; ch < 3; ++ch) put(bytes, c[ch]);
  }
  put(bytes, sample.z_min);
  put(bytes, sample.z_max);
  return XXH64(bytes.data(), bytes.size(), 0);
}

nlohmann::json rgb_or_null(const std::optional<Rgb>& c) {
  if (!c) return nullptr;
  return nlohmann::json::array({c->r, c->g, c->b});
}

// A refusal of the checkpoint, with the way to start over.
Status refused(const Status& s) { return error("{}; delete it or bake without --resume to start over", s.message()); }

}  // namespace

std::filesystem::path checkpoint_path(const std::filesystem::path& pack_path) {
  std::filesystem::path p = pack_path;
  p += ".checkpoint";
  return p;
}

Result<CheckpointKey> make_checkpoint_key(const std::filesystem::path& sample_path, const Sample& prepared,
                                          const BakeOptions& o) {
  auto sample_hash = hash_file(sample_path);
  if (!sample_hash) return sample_hash.status();
  CheckpointKey key;
  nlohmann::json& f = key.fields;
  f["sample"] = sample_path.filename().string();
  f["sample_xxh64"] = hex64(*sample_hash);
  f["prepared_xxh64"] = hex64(hash_prepared(prepared));
  f["--levels"] = o.levels;
  f["--bins"] = o.bins_per_axis;
  f["--samples"] = o.samples;
  f["--walks"] = o.walks;
  f["--bounces"] = o.bounces;
  f["--seed"] = o.seed;
  f["--shadow-rays"] = o.shadow_rays_per_bin;
  f["--form-factor-rays"] = o.form_factor_rays;
  f["--vdb-grid"] = o.vdb_grid;
  f["--reflectance"] = rgb_or_null(o.reflectance_override);
  f["--transmittance"] = rgb_or_null(o.transmittance_override);
  f["--microfacets"] = o.prepare.target_micro_patches;
  f["--no-remesh"] = !o.prepare.remesh;
  f["--seam-tolerance"] = o.prepare.seam_tolerance;
  f["--allow-seam-mismatch"] = o.prepare.allow_seam_mismatch;
  f["--z-range"] = o.prepare.z_min ? nlohmann::json::array({*o.prepare.z_min, *o.prepare.z_max}) : nlohmann::json();
  f["--has-holes"] = o.prepare.has_holes;
  return key;
}

std::string describe_key_difference(const CheckpointKey& saved, const CheckpointKey& now) {
  std::string out;
  const auto add = [&out](const std::string& text) { out += (out.empty() ? "" : ", ") + text; };
  for (const auto& [name, value] : now.fields.items()) {
    const auto there = saved.fields.find(name);
    if (there != saved.fields.end() && *there == value) continue;
    const std::string old_value = there == saved.fields.end() ? "nothing" : there->dump();
    if (name == "sample_xxh64") {
      add("the sample file's bytes differ");
    } else if (name == "prepared_xxh64") {
      add("the prepared sample differs (its materials or the code that prepares it changed)");
    } else if (name == "sample") {
      add(fmt::format("sample {} there, {} here", old_value, value.dump()));
    } else {
      add(fmt::format("{} {} there, {} here", name, old_value, value.dump()));
    }
  }
  for (const auto& [name, value] : saved.fields.items())
    if (!now.fields.contains(name)) add(fmt::format("{} {} there, nothing here", name, value.dump()));
  return out;
}

Result<CheckpointFile> read_checkpoint(const std::filesystem::path& path) {
  auto file = CheckpointFile::read(path, kCheckpointVersion);
  if (!file) return refused(file.status());
  return file;
}

Result<Checkpoint> load_checkpoint(const CheckpointFile& file, const CheckpointPhases& phases) {
  constexpr uint32_t kTags[] = {kGonioCheckpointTag, kShadowCheckpointTag, kInterreflectionCheckpointTag,
                                kInterreflectionWorkCheckpointTag, kInterreflectionBouncesCheckpointTag};
  if (Status s = file.check_tags(kTags); !s) return refused(s);
  Checkpoint out;
  auto bsdf = load_bsdf_checkpoint(file, phases.bsdf);
  if (!bsdf) return refused(bsdf.status());
  out.bsdf = std::move(*bsdf);
  auto shadow = load_shadow_checkpoint(file, phases.patches, phases.shadow);
  if (!shadow) return refused(shadow.status());
  out.shadow = std::move(*shadow);
  auto inter = load_interreflection_checkpoint(file, phases.patches, phases.interreflection);
  if (!inter) return refused(inter.status());
  out.interreflection = std::move(inter->result);
  out.interreflection_work = std::move(inter->work);
  return out;
}

std::string encode_checkpoint(const CheckpointContents& c) {
  CheckpointBuilder file(kCheckpointVersion, c.key != nullptr ? c.key->fields : nlohmann::json::object());
  if (c.bsdf != nullptr) save_bsdf_checkpoint(file, *c.bsdf);
  if (c.shadow != nullptr) save_shadow_checkpoint(file, *c.shadow, *c.shadow_words);
  if (c.interreflection != nullptr) save_interreflection_checkpoint(file, *c.interreflection);
  if (c.interreflection_work != nullptr) save_interreflection_work_checkpoint(file, *c.interreflection_work);
  return std::move(file).finish();
}

// --- CheckpointWriter --------------------------------------------------------

namespace {
int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}
}  // namespace

CheckpointWriter::CheckpointWriter(std::filesystem::path path, double interval_s)
    : path_(std::move(path)), interval_s_(interval_s) {
  last_save_ns_ = now_ns();
  next_due_ns_.store(last_save_ns_ + int64_t(interval_s_ * 1e9), std::memory_order_relaxed);
}

void CheckpointWriter::set_contents(const CheckpointContents& contents) {
  const std::lock_guard lock(mutex_);
  contents_ = contents;
}

void CheckpointWriter::save_if_due() {
  if (!enabled() || now_ns() < next_due_ns_.load(std::memory_order_relaxed)) return;
  const std::unique_lock lock(mutex_, std::try_to_lock);
  if (!lock.owns_lock() || now_ns() < next_due_ns_.load(std::memory_order_relaxed)) return;
  (void)save_locked();
}

Status CheckpointWriter::save_now() {
  if (!enabled()) return Status::ok();
  const std::lock_guard lock(mutex_);
  return save_locked();
}

Status CheckpointWriter::save_at_phase_end() {
  if (!enabled()) return Status::ok();
  const std::lock_guard lock(mutex_);
  if (now_ns() - last_save_ns_ < int64_t(interval_s_ * 0.1e9)) return Status::ok();
  return save_locked();
}

Status CheckpointWriter::save_locked() {
  const Timer timer;
  const std::string bytes = encode_checkpoint(contents_);
  Status s = write_checkpoint_file(path_, bytes);
  seconds_ += timer.seconds();
  last_save_ns_ = now_ns();
  next_due_ns_.store(last_save_ns_ + int64_t(interval_s_ * 1e9), std::memory_order_relaxed);
  if (!s) {
    if (!first_error_) first_error_ = s.message();
    return s;
  }
  ++saves_;
  last_bytes_ = bytes.size();
  return Status::ok();
}

Status CheckpointWriter::first_error() const {
  return first_error_ ? Status::error(*first_error_) : Status::ok();
}

}  // namespace loom::bake
