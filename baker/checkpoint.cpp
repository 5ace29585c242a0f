// Checkpoint files of a bake in progress (see checkpoint.h for the layout).
#include "baker/checkpoint.h"

#include <xxhash.h>

#include <chrono>
#include <cstring>
#include <fstream>
#include <memory>
#include <span>
#include <string_view>

#include <fmt/format.h>

#include "common/atomic_file.h"
#include "common/stats.h"

namespace loom::bake {
namespace {

constexpr char kMagic[8] = {'L', 'O', 'O', 'M', 'C', 'K', 'P', 'T'};
constexpr uint32_t kTagBsdf = 1, kTagShadow = 2, kTagInterreflection = 3, kTagInterreflectionWork = 4,
                   kTagInterreflectionBounces = 5;

std::string hex64(uint64_t v) { return fmt::format("{:016x}", v); }

template <typename T>
void put(std::string& out, const T& value) {
  static_assert(std::is_trivially_copyable_v<T>);
  out.append(reinterpret_cast<const char*>(&value), sizeof(T));
}

template <typename T>
void put_span(std::string& out, std::span<const T> values) {
  out.append(reinterpret_cast<const char*>(values.data()), values.size_bytes());
}

// Appends tag, a length placeholder and the payload `write` appends; fills the length in.
template <typename Write>
void put_section(std::string& out, uint32_t tag, Write&& write) {
  put(out, tag);
  const size_t length_at = out.size();
  put(out, uint64_t(0));
  const size_t start = out.size();
  write();
  const uint64_t length = out.size() - start;
  std::memcpy(out.data() + length_at, &length, sizeof(length));
}

// Appends the count of done units, then for each done unit its index and what
// `write_unit(unit)` appends.
template <typename WriteUnit>
void put_done_units(std::string& out, const DoneFlags& done, WriteUnit&& write_unit) {
  const size_t count_at = out.size();
  put(out, uint64_t(0));
  uint64_t count = 0;
  for (size_t unit = 0; unit < done.size(); ++unit) {
    if (!done.is_done(unit)) continue;
    put(out, uint64_t(unit));
    write_unit(unit);
    ++count;
  }
  std::memcpy(out.data() + count_at, &count, sizeof(count));
}

// Bounds-checked reads from a byte range; any overrun sets failed().
class Reader {
 public:
  explicit Reader(std::string_view bytes) : bytes_(bytes) {}
  template <typename T>
  T get() {
    T value{};
    if (!take(sizeof(T))) return value;
    std::memcpy(&value, bytes_.data() + at_ - sizeof(T), sizeof(T));
    return value;
  }
  template <typename T>
  bool get_into(T* out, size_t count) {
    if (count > (bytes_.size() - std::min(at_, bytes_.size())) / sizeof(T) || !take(count * sizeof(T))) {
      failed_ = true;
      return false;
    }
    std::memcpy(out, bytes_.data() + at_ - count * sizeof(T), count * sizeof(T));
    return true;
  }
  std::string_view view(size_t size) {
    if (!take(size)) return {};
    return bytes_.substr(at_ - size, size);
  }
  bool failed() const { return failed_; }
  bool at_end() const { return at_ == bytes_.size(); }
  size_t remaining() const { return bytes_.size() - at_; }

 private:
  bool take(size_t size) {
    if (failed_ || size > bytes_.size() - at_) {
      failed_ = true;
      return false;
    }
    at_ += size;
    return true;
  }
  std::string_view bytes_;
  size_t at_ = 0;
  bool failed_ = false;
};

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

std::string corrupt(const std::filesystem::path& path, std::string_view what) {
  return fmt::format("{}: the checkpoint is corrupt ({}); delete it or bake without --resume to start over",
                     path.string(), what);
}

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

Result<CheckpointFile> read_checkpoint_file(const std::filesystem::path& path) {
  auto bytes = read_file(path);
  if (!bytes) return bytes.status();
  CheckpointFile file;
  file.path = path;
  file.bytes = std::move(*bytes);
  const std::string_view all = file.bytes;
  if (all.size() < sizeof(kMagic) || std::memcmp(all.data(), kMagic, sizeof(kMagic)) != 0)
    return error("{}: not a loom-bake checkpoint (no LOOMCKPT magic); delete it or bake without --resume",
                 path.string());
  if (all.size() < sizeof(kMagic) + 8 + 8 + 8) return Status::error(corrupt(path, "truncated"));
  uint64_t stored = 0;
  std::memcpy(&stored, all.data() + all.size() - 8, 8);
  if (XXH64(all.data(), all.size() - 8, 0) != stored)
    return Status::error(corrupt(path, "checksum mismatch: truncated or damaged"));
  Reader r(all.substr(0, all.size() - 8));
  r.view(sizeof(kMagic));
  const uint32_t version = r.get<uint32_t>();
  r.get<uint32_t>();
  if (version != kCheckpointVersion)
    return error("{}: checkpoint format version {}, but this loom-bake reads version {}; bake without --resume to "
                 "start over",
                 path.string(), version, kCheckpointVersion);
  const uint64_t key_length = r.get<uint64_t>();
  const std::string_view key_text = r.view(key_length > r.remaining() ? r.remaining() + 1 : size_t(key_length));
  if (r.failed()) return Status::error(corrupt(path, "its key runs past the end"));
  nlohmann::json key = nlohmann::json::parse(key_text, nullptr, false);
  if (key.is_discarded() || !key.is_object()) return Status::error(corrupt(path, "its key is not a JSON object"));
  file.key.fields = std::move(key);
  file.sections_offset = all.size() - 8 - r.remaining();
  return file;
}

Result<Checkpoint> decode_checkpoint(const CheckpointFile& file, const CheckpointLayout& layout) {
  const std::string_view all = file.bytes;
  Reader r(all.substr(file.sections_offset, all.size() - 8 - file.sections_offset));
  Checkpoint out;
  while (!r.failed() && !r.at_end()) {
    const uint32_t tag = r.get<uint32_t>();
    const uint64_t length = r.get<uint64_t>();
    if (r.failed() || length > r.remaining()) return Status::error(corrupt(file.path, "a section runs past the end"));
    Reader s(r.view(size_t(length)));
    if (tag == kTagBsdf) {
      const uint64_t items_per_side = s.get<uint64_t>();
      const int bins = int(s.get<uint32_t>());
      const uint64_t done = s.get<uint64_t>();
      if (s.failed() || items_per_side != layout.bsdf_items_per_side || bins != layout.bsdf_bins ||
          done > 2 * items_per_side)
        return Status::error(corrupt(file.path, "its bsdf section does not fit the options"));
      GonioWork work;
      work.items_per_side = items_per_side;
      work.bins = bins;
      const size_t slice = size_t(bins) * 3;
      for (size_t side = 0; side < 2; ++side) {
        work.brdf[side].assign(items_per_side * slice, 0.0f);
        work.btdf[side].assign(items_per_side * slice, 0.0f);
        work.transparency[side].assign(items_per_side, 0.0f);
      }
      work.tallies.assign(2 * items_per_side * kGonioTallyWords, 0);
      work.done.reset(2 * items_per_side);
      for (uint64_t n = 0; n < done; ++n) {
        const uint64_t item = s.get<uint64_t>();
        if (s.failed() || item >= 2 * items_per_side || work.done.is_done(item))
          return Status::error(corrupt(file.path, "a bsdf item is out of range or repeated"));
        const size_t side = size_t(item / items_per_side), local = size_t(item % items_per_side);
        s.get_into(work.brdf[side].data() + local * slice, slice);
        s.get_into(work.btdf[side].data() + local * slice, slice);
        s.get_into(work.transparency[side].data() + local, 1);
        s.get_into(work.tallies.data() + item * kGonioTallyWords, kGonioTallyWords);
        work.done.mark_done(item);
      }
      if (s.failed() || !s.at_end()) return Status::error(corrupt(file.path, "its bsdf section has the wrong size"));
      out.bsdf = std::move(work);
    } else if (tag == kTagShadow) {
      const uint64_t patches = s.get<uint64_t>();
      const uint64_t words_per_patch = s.get<uint64_t>();
      const uint64_t done = s.get<uint64_t>();
      if (s.failed() || patches != layout.patches || words_per_patch != layout.shadow_words_per_patch ||
          done > patches)
        return Status::error(corrupt(file.path, "its shadow-map section does not fit the options"));
      ShadowWork work;
      work.words_per_patch = size_t(words_per_patch);
      work.words.assign(size_t(patches * words_per_patch), 0);
      work.done.reset(size_t(patches));
      for (uint64_t n = 0; n < done; ++n) {
        const uint64_t patch = s.get<uint64_t>();
        if (s.failed() || patch >= patches || work.done.is_done(patch))
          return Status::error(corrupt(file.path, "a shadow-map patch is out of range or repeated"));
        s.get_into(work.words.data() + patch * words_per_patch, size_t(words_per_patch));
        work.done.mark_done(patch);
      }
      if (s.failed() || !s.at_end())
        return Status::error(corrupt(file.path, "its shadow-map section has the wrong size"));
      out.shadow = std::move(work);
    } else if (tag == kTagInterreflection) {
      const uint64_t n = s.get<uint64_t>();
      if (s.failed() || n != layout.interreflection_values)
        return Status::error(corrupt(file.path, "its inter-reflection section does not fit the options"));
      Interreflection inter;
      inter.values.resize(size_t(n));
      inter.std_error.resize(size_t(n));
      s.get_into(inter.values.data(), size_t(n));
      s.get_into(inter.std_error.data(), size_t(n));
      inter.rays = s.get<uint64_t>();
      inter.mean_std_error = s.get<double>();
      if (s.failed() || !s.at_end())
        return Status::error(corrupt(file.path, "its inter-reflection section has the wrong size"));
      out.interreflection = std::move(inter);
    } else if (tag == kTagInterreflectionWork) {
      const uint64_t patches = s.get<uint64_t>();
      const uint64_t bins = s.get<uint64_t>();
      const uint64_t done = s.get<uint64_t>();
      if (s.failed() || patches != layout.patches || bins != layout.sphere_bins || done > patches)
        return Status::error(corrupt(file.path, "its inter-reflection work section does not fit the options"));
      InterreflectionWork work;
      work.bin_count = size_t(bins);
      work.hits.resize(size_t(2 * patches));
      work.irradiance.assign(size_t(patches * bins), 0.0f);
      work.irradiance_var.assign(size_t(patches * bins), 0.0f);
      work.rays.assign(size_t(patches), 0);
      work.done.reset(size_t(patches));
      for (uint64_t n = 0; n < done; ++n) {
        const uint64_t patch = s.get<uint64_t>();
        if (s.failed() || patch >= patches || work.done.is_done(patch))
          return Status::error(corrupt(file.path, "an inter-reflection patch is out of range or repeated"));
        work.rays[patch] = s.get<uint64_t>();
        s.get_into(work.irradiance.data() + patch * bins, size_t(bins));
        s.get_into(work.irradiance_var.data() + patch * bins, size_t(bins));
        for (size_t side = 0; side < 2; ++side) {
          const uint64_t count = s.get<uint64_t>();
          if (s.failed() || count > s.remaining() / (2 * sizeof(uint32_t)))
            return Status::error(corrupt(file.path, "an inter-reflection hit list runs past the end"));
          std::vector<FormFactorHits>& list = work.hits[2 * patch + side];
          list.resize(size_t(count));
          for (FormFactorHits& h : list) {
            h.key = s.get<uint32_t>();
            h.count = s.get<uint32_t>();
            if (h.key >= 2 * patches)
              return Status::error(corrupt(file.path, "an inter-reflection hit names a patch out of range"));
          }
        }
        work.done.mark_done(patch);
      }
      if (s.failed() || !s.at_end())
        return Status::error(corrupt(file.path, "its inter-reflection work section has the wrong size"));
      out.interreflection_work = std::move(work);
    } else if (tag == kTagInterreflectionBounces) {
      const int32_t bounces_done = s.get<int32_t>();
      const uint64_t n = s.get<uint64_t>();
      if (s.failed() || !out.interreflection_work || bounces_done < 0 || n != layout.interreflection_values)
        return Status::error(corrupt(file.path, "its inter-reflection bounce section does not fit the options"));
      InterreflectionWork& work = *out.interreflection_work;
      work.bounces_done = bounces_done;
      for (std::vector<float>* v : {&work.first_values, &work.first_std_error, &work.radiosity, &work.total}) {
        v->resize(size_t(v == &work.radiosity ? 2 * n : n));
        s.get_into(v->data(), v->size());
      }
      if (s.failed() || !s.at_end())
        return Status::error(corrupt(file.path, "its inter-reflection bounce section has the wrong size"));
    } else {
      return Status::error(corrupt(file.path, fmt::format("unknown section {}", tag)));
    }
  }
  if (r.failed()) return Status::error(corrupt(file.path, "a section header runs past the end"));
  return out;
}

std::string encode_checkpoint(const CheckpointContents& c) {
  std::string out;
  out.append(kMagic, sizeof(kMagic));
  put(out, kCheckpointVersion);
  put(out, uint32_t(0));
  const std::string key = c.key != nullptr ? c.key->fields.dump() : std::string("{}");
  put(out, uint64_t(key.size()));
  out += key;
  if (c.bsdf != nullptr) {
    const GonioWork& w = *c.bsdf;
    put_section(out, kTagBsdf, [&] {
      put(out, w.items_per_side);
      put(out, uint32_t(w.bins));
      const size_t slice = size_t(w.bins) * 3;
      put_done_units(out, w.done, [&](size_t item) {
        const size_t side = item / w.items_per_side, local = item % w.items_per_side;
        put_span(out, std::span<const float>(c.bsdf_tables[0 + side]->data() + local * slice, slice));
        put_span(out, std::span<const float>(c.bsdf_tables[2 + side]->data() + local * slice, slice));
        put(out, (*c.bsdf_tables[4 + side])[local]);
        put_span(out, std::span<const uint64_t>(w.tallies.data() + item * kGonioTallyWords, kGonioTallyWords));
      });
    });
  }
  if (c.shadow != nullptr) {
    const ShadowWork& w = *c.shadow;
    put_section(out, kTagShadow, [&] {
      put(out, uint64_t(w.patches()));
      put(out, uint64_t(w.words_per_patch));
      put_done_units(out, w.done, [&](size_t patch) {
        put_span(out, std::span<const uint64_t>(c.shadow_words->data() + patch * w.words_per_patch,
                                                w.words_per_patch));
      });
    });
  }
  if (c.interreflection != nullptr) {
    const Interreflection& inter = *c.interreflection;
    put_section(out, kTagInterreflection, [&] {
      put(out, uint64_t(inter.values.size()));
      put_span(out, std::span<const float>(inter.values));
      put_span(out, std::span<const float>(inter.std_error));
      put(out, inter.rays);
      put(out, inter.mean_std_error);
    });
  }
  if (c.interreflection_work != nullptr) {
    const InterreflectionWork& w = *c.interreflection_work;
    put_section(out, kTagInterreflectionWork, [&] {
      put(out, uint64_t(w.patches()));
      put(out, uint64_t(w.bin_count));
      put_done_units(out, w.done, [&](size_t patch) {
        put(out, w.rays[patch]);
        put_span(out, std::span<const float>(w.irradiance.data() + patch * w.bin_count, w.bin_count));
        put_span(out, std::span<const float>(w.irradiance_var.data() + patch * w.bin_count, w.bin_count));
        for (size_t side = 0; side < 2; ++side) {
          const std::vector<FormFactorHits>& list = w.hits[2 * patch + side];
          put(out, uint64_t(list.size()));
          for (const FormFactorHits& h : list) {
            put(out, h.key);
            put(out, h.count);
          }
        }
      });
    });
    if (w.bounces_done >= 0) {
      put_section(out, kTagInterreflectionBounces, [&] {
        put(out, int32_t(w.bounces_done));
        put(out, uint64_t(w.first_values.size()));
        for (const std::vector<float>* v : {&w.first_values, &w.first_std_error, &w.radiosity, &w.total})
          put_span(out, std::span<const float>(*v));
      });
    }
  }
  put(out, uint64_t(XXH64(out.data(), out.size(), 0)));
  return out;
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
  Status s = write_file_atomic(path_, bytes);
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
