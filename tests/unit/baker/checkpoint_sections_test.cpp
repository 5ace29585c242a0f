// Tests of the phases' checkpoint sections (goniophotometer_checkpoint.cpp,
// shadow_maps_checkpoint.cpp, interreflection_checkpoint.cpp) through
// baker/checkpoint.h, without baking: work in progress encodes and decodes to
// itself, and payloads damaged inside a sealed container (so that the checksum
// does not catch them first) are refused or decoded, never a crash; every
// truncated or lengthened payload is refused with a sentence naming the file.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "baker/checkpoint.h"
#include "formats/checkpoint_file.h"

namespace loom::bake {
namespace {

const std::filesystem::path kPath = "grid.btfpack.checkpoint";  // parsed in memory: only named

CheckpointPhases tiny_phases() {
  CheckpointPhases p;
  p.bsdf.levels = 2;
  p.bsdf.bins_per_axis = 2;
  p.shadow.bins_per_axis = 2;
  p.interreflection.bins_per_axis = 2;
  p.patches = 4;
  return p;
}

// Work of every phase, some units done, with values that tell units apart.
struct Works {
  GonioWork bsdf;
  ShadowWork shadow;
  InterreflectionWork inter;
  Interreflection complete;
  CheckpointKey key;
};

Works make_works(const CheckpointPhases& p) {
  Works w;
  w.key.fields = {{"sample", "grid.obj"}, {"--seed", 7}};
  w.bsdf = GonioWork::empty_for(p.bsdf);
  w.bsdf.replicas_done = 3;
  for (size_t e = 0; e < w.bsdf.sum.size(); e += 7) {
    w.bsdf.sum[e] = 0.01 * double(e) + 0.5;
    w.bsdf.sum_sq[e] = 0.001 * double(e);
  }
  for (size_t e = 0; e < w.bsdf.transparency_sum.size(); ++e) w.bsdf.transparency_sum[e] = 0.25 * double(e);
  for (size_t e = 0; e < w.bsdf.albedo_sum.size(); e += 3) w.bsdf.albedo_sum_sq[e] = 0.125 * double(e);
  w.bsdf.tallies.assign(3 * kGonioTallyWords, 0);
  for (size_t g = 0; g < 3; ++g) w.bsdf.tallies[g * kGonioTallyWords + 3] = g * 1000 + 1;
  w.shadow = ShadowWork::empty_for(p.patches, p.shadow);
  for (size_t patch : {size_t(1), size_t(3)}) {
    w.shadow.words[patch * w.shadow.words_per_patch] = 0x5a5a00ffu + patch;
    w.shadow.done.mark_done(patch);
  }
  w.inter = InterreflectionWork::empty_for(p.patches, p.interreflection);
  for (size_t patch : {size_t(0), size_t(2)}) {
    w.inter.rays[patch] = 40 + patch;
    for (size_t b = 0; b < w.inter.bin_count; ++b) {
      w.inter.irradiance[patch * w.inter.bin_count + b] = 0.5f + float(b);
      w.inter.irradiance_var[patch * w.inter.bin_count + b] = 0.125f * float(b);
    }
    w.inter.hits[2 * patch] = {{1, 3}, {6, 2}};
    w.inter.hits[2 * patch + 1] = {{uint32_t(2 * p.patches - 1), 5}};
    w.inter.done.mark_done(patch);
  }
  const size_t n = p.patches * w.inter.bin_count * 3;
  w.inter.bounces_done = 1;
  w.inter.first_values.assign(n, 0.75f);
  w.inter.first_std_error.assign(n, 0.01f);
  w.inter.radiosity.assign(2 * n, 0.3f);
  w.inter.total.assign(n, 0.9f);
  w.complete.values.assign(n, 0.2f);
  w.complete.std_error.assign(n, 0.02f);
  w.complete.rays = 12345;
  w.complete.mean_std_error = 0.0625;
  return w;
}

// The file of `w` while F_i runs (sections 1, 2, 4, 5), or once it is complete (1, 2, 3).
std::string encode(const Works& w, bool fi_complete) {
  CheckpointContents c;
  c.key = &w.key;
  c.bsdf = &w.bsdf;
  c.shadow = &w.shadow;
  c.shadow_words = &w.shadow.words;
  if (fi_complete) {
    c.interreflection = &w.complete;
  } else {
    c.interreflection_work = &w.inter;
  }
  return encode_checkpoint(c);
}

Result<Checkpoint> load(std::string bytes, const CheckpointPhases& phases) {
  auto file = CheckpointFile::parse(kPath, std::move(bytes), kCheckpointVersion);
  if (!file) return file.status();
  return load_checkpoint(*file, phases);
}

// The checkpoint a decoded one would save: what it decoded, re-encoded.
std::string reencode(const Checkpoint& c, const CheckpointKey& key) {
  CheckpointContents out;
  out.key = &key;
  if (c.bsdf) out.bsdf = &*c.bsdf;
  if (c.shadow) {
    out.shadow = &*c.shadow;
    out.shadow_words = &c.shadow->words;
  }
  if (c.interreflection) out.interreflection = &*c.interreflection;
  if (c.interreflection_work) out.interreflection_work = &*c.interreflection_work;
  return encode_checkpoint(out);
}

// `file` rebuilt (and sealed anew) with section `tag`'s payload replaced by `payload`.
std::string with_payload(const CheckpointFile& file, std::string_view bytes, uint32_t tag, std::string_view payload) {
  CheckpointBuilder builder(file.version(), file.key());
  for (const CheckpointSection& s : file.sections()) {
    const std::string_view p = s.tag == tag ? payload : bytes.substr(s.offset, s.size);
    builder.add_section(s.tag, [&](CheckpointSectionWriter& out) {
      out.put_span(std::span<const char>(p.data(), p.size()));
    });
  }
  return std::move(builder).finish();
}

void expect_refused(const Status& s, const std::string& what) {
  ASSERT_FALSE(s.is_ok()) << what;
  EXPECT_NE(s.message().find(kPath.string()), std::string::npos) << what << ": " << s.message();
  EXPECT_NE(s.message().find("corrupt"), std::string::npos) << what << ": " << s.message();
  EXPECT_NE(s.message().find("bake without --resume"), std::string::npos) << what << ": " << s.message();
  EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
}

TEST(CheckpointSections, EveryPhaseDecodesToWhatItSaved) {
  const CheckpointPhases phases = tiny_phases();
  const Works w = make_works(phases);
  for (const bool complete : {false, true}) {
    const std::string bytes = encode(w, complete);
    auto c = load(bytes, phases);
    ASSERT_TRUE(c) << c.message();
    ASSERT_TRUE(c->bsdf && c->shadow);
    EXPECT_EQ(c->bsdf->replicas_done, 3u);
    EXPECT_EQ(c->bsdf->sum, w.bsdf.sum);
    EXPECT_EQ(c->bsdf->sum_sq, w.bsdf.sum_sq);
    EXPECT_EQ(c->bsdf->transparency_sum, w.bsdf.transparency_sum);
    EXPECT_EQ(c->bsdf->albedo_sum_sq, w.bsdf.albedo_sum_sq);
    EXPECT_EQ(c->bsdf->tallies, w.bsdf.tallies);
    EXPECT_EQ(c->shadow->words, w.shadow.words);
    EXPECT_EQ(c->shadow->done.count(), 2u);
    EXPECT_EQ(c->interreflection.has_value(), complete);
    EXPECT_EQ(c->interreflection_work.has_value(), !complete);
    if (complete) {
      EXPECT_EQ(c->interreflection->values, w.complete.values);
      EXPECT_EQ(c->interreflection->rays, w.complete.rays);
      EXPECT_EQ(c->interreflection->mean_std_error, w.complete.mean_std_error);
    } else {
      EXPECT_EQ(c->interreflection_work->rays, w.inter.rays);
      EXPECT_EQ(c->interreflection_work->irradiance_var, w.inter.irradiance_var);
      EXPECT_EQ(c->interreflection_work->bounces_done, 1);
      EXPECT_EQ(c->interreflection_work->radiosity, w.inter.radiosity);
      ASSERT_EQ(c->interreflection_work->hits[5].size(), 1u);
      EXPECT_EQ(c->interreflection_work->hits[5][0].key, 7u);
    }
    EXPECT_TRUE(reencode(*c, w.key) == bytes) << "a decoded checkpoint saves the same bytes";
  }
}

TEST(CheckpointSections, RefusesSectionsForAnotherBake) {
  const CheckpointPhases phases = tiny_phases();
  const std::string bytes = encode(make_works(phases), false);
  CheckpointPhases other = phases;
  other.patches = 5;
  expect_refused(load(bytes, other).status(), "other patches");
  other = phases;
  other.bsdf.levels = 3;
  expect_refused(load(bytes, other).status(), "other levels");
  other = phases;
  other.shadow.bins_per_axis = other.interreflection.bins_per_axis = 3;
  expect_refused(load(bytes, other).status(), "other bins");
}

TEST(CheckpointSections, RefusesEveryTruncatedOrLengthenedPayloadAndSurvivesEveryFlippedByte) {
  const CheckpointPhases phases = tiny_phases();
  const Works w = make_works(phases);
  for (const bool complete : {false, true}) {
    const std::string bytes = encode(w, complete);
    auto file = CheckpointFile::parse(kPath, bytes, kCheckpointVersion);
    ASSERT_TRUE(file) << file.message();
    for (const CheckpointSection& s : file->sections()) {
      const std::string payload = bytes.substr(s.offset, s.size);
      for (size_t n = 0; n < payload.size(); ++n)
        expect_refused(load(with_payload(*file, bytes, s.tag, payload.substr(0, n)), phases).status(),
                       "section " + std::to_string(s.tag) + " cut to " + std::to_string(n));
      expect_refused(load(with_payload(*file, bytes, s.tag, payload + '\0'), phases).status(),
                     "section " + std::to_string(s.tag) + " one byte longer");
      // A flipped bit: refused (a count, an index, a size) or decoded (a value); never a crash.
      int refused = 0;
      for (size_t at = 0; at < payload.size(); ++at) {
        std::string damaged = payload;
        damaged[at] = char(uint8_t(damaged[at]) ^ uint8_t(1u << (at % 8)));
        const auto c = load(with_payload(*file, bytes, s.tag, damaged), phases);
        if (!c) {
          expect_refused(c.status(), "section " + std::to_string(s.tag) + " flipped at " + std::to_string(at));
          ++refused;
        }
      }
      EXPECT_GT(refused, 0) << "section " << s.tag;
    }
  }
  // F_i's bounces without its step 1, and a section of no phase.
  const std::string running = encode(w, false);
  auto file = CheckpointFile::parse(kPath, running, kCheckpointVersion);
  ASSERT_TRUE(file);
  const CheckpointSection& bounces = file->sections().back();
  ASSERT_EQ(bounces.tag, kInterreflectionBouncesCheckpointTag);
  CheckpointBuilder without_step_1(kCheckpointVersion, file->key());
  without_step_1.add_section(bounces.tag, [&](CheckpointSectionWriter& out) {
    out.put_span(std::span<const char>(running.data() + bounces.offset, bounces.size));
  });
  expect_refused(load(std::move(without_step_1).finish(), phases).status(), "bounces without step 1");
  CheckpointBuilder unknown(kCheckpointVersion, file->key());
  unknown.add_section(99, [](CheckpointSectionWriter& out) { out.put(uint32_t(1)); });
  const Status s = load(std::move(unknown).finish(), phases).status();
  expect_refused(s, "unknown section");
  EXPECT_NE(s.message().find("unknown section 99"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace loom::bake
