// Resumable bakes (docs/resume.md): a bake stopped by a request_interrupt()
// after K work units leaves PACK.checkpoint and no pack; --resume then computes
// only the missing units and writes a pack byte-identical to an uninterrupted
// bake, on any thread count. A checkpoint for other options or another sample,
// or a corrupt or truncated one, is refused with one sentence naming it.
#include <gtest/gtest.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "baker/bake.h"
#include "baker/checkpoint.h"
#include "common/interrupt.h"

namespace loom::bake {
namespace {

namespace fs = std::filesystem;

std::string read_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  if (in) text << in.rdbuf();
  return text.str();
}

void write_bytes(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

// A tiny bake of the wire grid: 16 bsdf replicas, ~40 patches, a few ms.
BakeOptions tiny_options(int threads) {
  BakeOptions o;
  o.levels = 2;
  o.bins_per_axis = 2;
  o.samples = 16;
  o.walks = 4;
  o.min_replicas = 16;
  o.max_replicas = 16;
  o.bounces = 4;
  o.seed = 7;
  o.threads = threads;
  o.shadow_rays_per_bin = 1;
  o.form_factor_rays = 8;
  o.prepare.target_micro_patches = 8;
  o.progress = false;
  o.checkpoint_interval_s = 3600;  // saves at phase ends and on the stop only (fsyncs are slow)
  return o;
}

class Resume : public ::testing::Test {
 protected:
  void SetUp() override {
    clear_interrupt();
    dir_ = fs::path(::testing::TempDir()) /
           ("loom_resume_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    const fs::path assets = fs::path(LOOM_SOURCE_DIR) / "assets" / "samples";
    fs::copy_file(assets / "grid.obj", dir_ / "grid.obj");
    fs::copy_file(assets / "grid.mtl", dir_ / "grid.mtl");
    sample_ = dir_ / "grid.obj";
    pack_ = dir_ / "grid.btfpack";
    checkpoint_ = checkpoint_path(pack_);
  }
  void TearDown() override {
    clear_interrupt();
    fs::remove_all(dir_);
  }

  // An uninterrupted bake's bytes (baked aside, so that pack_ stays free).
  std::string reference(const BakeOptions& options) {
    Stats stats;
    const fs::path path = dir_ / "reference.btfpack";
    const Status s = bake(sample_, path, options, stats);
    EXPECT_TRUE(s.is_ok()) << s.message();
    EXPECT_FALSE(fs::exists(checkpoint_path(path))) << "a finished bake removes its checkpoint";
    return read_bytes(path);
  }

  // Bakes into pack_, stopping (request_interrupt) when `phase` has finished `after` units.
  Stats interrupted_bake(BakeOptions options, const std::string& phase, uint64_t after) {
    options.after_unit = [phase, after](std::string_view p, uint64_t finished) {
      if (p == phase && finished == after) request_interrupt(SIGINT);
    };
    Stats stats;
    const Status s = bake(sample_, pack_, options, stats);
    EXPECT_FALSE(s.is_ok());
    EXPECT_TRUE(interrupted());
    EXPECT_EQ(s.message(), "interrupted by SIGINT");
    EXPECT_FALSE(fs::exists(pack_)) << "a stopped bake writes no pack";
    clear_interrupt();
    return stats;
  }

  Status resume(BakeOptions options, Stats& stats) {
    options.resume = true;
    return bake(sample_, pack_, options, stats);
  }

  fs::path dir_, sample_, pack_, checkpoint_;
};

struct Split {
  const char* name;
  const char* phase;
  uint64_t after;
  int threads_before, threads_after;
};

class ResumeSplit : public Resume, public ::testing::WithParamInterface<Split> {};

TEST_P(ResumeSplit, GivesTheUninterruptedPackByteForByte) {
  const Split& split = GetParam();
  const std::string expected = reference(tiny_options(1));
  ASSERT_GT(expected.size(), 1000u);

  const Stats stopped = interrupted_bake(tiny_options(split.threads_before), split.phase, split.after);
  ASSERT_TRUE(fs::exists(checkpoint_));
  EXPECT_EQ(stopped.json()["resume"]["checkpoint_saved"], checkpoint_.string());

  Stats stats;
  const Status s = resume(tiny_options(split.threads_after), stats);
  ASSERT_TRUE(s.is_ok()) << s.message();
  EXPECT_TRUE(read_bytes(pack_) == expected) << "the resumed pack differs from the uninterrupted one";
  EXPECT_FALSE(fs::exists(checkpoint_)) << "a finished bake removes its checkpoint";

  const auto& r = stats.json()["resume"];
  EXPECT_TRUE(r["resumed"].get<bool>());
  const uint64_t bsdf_items = r["bsdf_items"].get<uint64_t>(), patches = r["shadow_patches"].get<uint64_t>();
  EXPECT_EQ(bsdf_items, 16u);
  const uint64_t bsdf_reused = r["bsdf_items_reused"].get<uint64_t>();
  const uint64_t shadow_reused = r["shadow_patches_reused"].get<uint64_t>();
  const uint64_t fi_reused = r["interreflection_patches_reused"].get<uint64_t>();
  // The phases before the stopped one are reused whole; of the stopped one at
  // least the K units finished before the stop, never all (the stop came
  // first); nothing after it.
  const std::string phase = split.phase;
  const auto expect_reused = [&](const char* name, uint64_t reused, uint64_t all, int order) {
    const int stopped_at = phase == "bsdf" ? 0 : phase == "shadow" ? 1 : phase == "interreflection" ? 2 : 3;
    if (order < stopped_at) {
      EXPECT_EQ(reused, all) << name;
    } else if (order == stopped_at) {
      EXPECT_GE(reused, split.after) << name;
      EXPECT_LT(reused, all) << name;
    } else {
      EXPECT_EQ(reused, 0u) << name;
    }
  };
  expect_reused("bsdf", bsdf_reused, bsdf_items, 0);
  expect_reused("shadow", shadow_reused, patches, 1);
  expect_reused("interreflection", fi_reused, patches, 2);
  // Bounces of the micro-radiosity: --bounces 4 iterates 3.
  expect_reused("interreflection_bounce", r["interreflection_bounces_reused"].get<uint64_t>(), 3, 3);
  EXPECT_FALSE(r["interreflection_reused"].get<bool>());
  EXPECT_EQ(r["units_reused"].get<uint64_t>(), bsdf_reused + shadow_reused + fi_reused);
  EXPECT_NE(r["summary"].get<std::string>().find("reused"), std::string::npos);
}

INSTANTIATE_TEST_SUITE_P(Cases, ResumeSplit,
                         ::testing::Values(Split{"bsdf_1_to_2_threads", "bsdf", 5, 1, 2},
                                           Split{"bsdf_2_to_1_threads", "bsdf", 11, 2, 1},
                                           Split{"shadow_1_to_2_threads", "shadow", 3, 1, 2},
                                           Split{"shadow_2_to_1_threads", "shadow", 7, 2, 1},
                                           Split{"interreflection_1_to_2_threads", "interreflection", 4, 1, 2},
                                           Split{"interreflection_2_to_1_threads", "interreflection", 9, 2, 1},
                                           Split{"bounce_1_to_2_threads", "interreflection_bounce", 1, 1, 2},
                                           Split{"bounce_2_to_1_threads", "interreflection_bounce", 2, 2, 1}),
                         [](const ::testing::TestParamInfo<Split>& param_info) { return std::string(param_info.param.name); });

TEST_F(Resume, ResumingTwiceFromSuccessiveStops) {
  const std::string expected = reference(tiny_options(2));
  interrupted_bake(tiny_options(2), "bsdf", 4);
  BakeOptions again = tiny_options(1);
  again.resume = true;
  interrupted_bake(again, "shadow", 2);  // the second run keeps the first one's items and adds its own
  Stats stats;
  ASSERT_TRUE(resume(tiny_options(2), stats).is_ok());
  EXPECT_TRUE(read_bytes(pack_) == expected);
  EXPECT_EQ(stats.json()["resume"]["bsdf_items_reused"].get<uint64_t>(), 16u);
}

TEST_F(Resume, RefusesACheckpointForOtherOptionsAndSaysWhich) {
  interrupted_bake(tiny_options(1), "bsdf", 3);
  BakeOptions other = tiny_options(2);  // threads do not matter
  other.samples = 25;
  Stats stats;
  const Status s = resume(other, stats);
  ASSERT_FALSE(s.is_ok());
  EXPECT_NE(s.message().find(checkpoint_.string()), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("--samples 16 there, 25 here"), std::string::npos) << s.message();
  EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
  EXPECT_FALSE(fs::exists(pack_));
  EXPECT_TRUE(fs::exists(checkpoint_)) << "a refused resume leaves the checkpoint alone";

  BakeOptions seed = tiny_options(1);
  seed.seed = 8;
  const Status by_seed = resume(seed, stats);
  EXPECT_NE(by_seed.message().find("--seed 7 there, 8 here"), std::string::npos) << by_seed.message();
}

TEST_F(Resume, RefusesACheckpointForAnotherSample) {
  interrupted_bake(tiny_options(1), "bsdf", 3);
  write_bytes(sample_, read_bytes(sample_) + "# edited\n");  // same geometry, other bytes
  Stats stats;
  const Status s = resume(tiny_options(1), stats);
  ASSERT_FALSE(s.is_ok());
  EXPECT_NE(s.message().find(checkpoint_.string()), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("the sample file's bytes differ"), std::string::npos) << s.message();
}

TEST_F(Resume, RefusesACheckpointWhoseMaterialsChanged) {
  interrupted_bake(tiny_options(1), "bsdf", 3);
  BakeOptions other = tiny_options(1);
  other.reflectance_override = Rgb(0.25f, 0.25f, 0.25f);
  Stats stats;
  const Status s = resume(other, stats);
  ASSERT_FALSE(s.is_ok());
  EXPECT_NE(s.message().find("--reflectance null there"), std::string::npos) << s.message();
}

TEST_F(Resume, RefusesACorruptOrTruncatedCheckpointNamingIt) {
  interrupted_bake(tiny_options(1), "bsdf", 6);
  const std::string good = read_bytes(checkpoint_);
  ASSERT_GT(good.size(), 200u);
  struct Damage {
    const char* name;
    std::string bytes;
    const char* must_contain;
  };
  std::string flipped = good;
  flipped[good.size() / 2] = char(flipped[good.size() / 2] ^ 0x10);
  std::string flipped_key = good;
  flipped_key[30] = char(flipped_key[30] ^ 0x01);
  const Damage cases[] = {
      {"flipped", flipped, "corrupt"},
      {"flipped_key", flipped_key, "corrupt"},
      {"truncated", good.substr(0, good.size() - 100), "corrupt"},
      {"truncated_to_magic", good.substr(0, 12), "corrupt"},
      {"empty", "", "not a loom-bake checkpoint"},
      {"other_file", "# an OBJ\nv 0 0 0\n", "not a loom-bake checkpoint"},
  };
  for (const Damage& d : cases) {
    write_bytes(checkpoint_, d.bytes);
    Stats stats;
    const Status s = resume(tiny_options(1), stats);
    ASSERT_FALSE(s.is_ok()) << d.name;
    EXPECT_NE(s.message().find(checkpoint_.string()), std::string::npos) << d.name << ": " << s.message();
    EXPECT_NE(s.message().find(d.must_contain), std::string::npos) << d.name << ": " << s.message();
    EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
    EXPECT_FALSE(fs::exists(pack_)) << d.name;
  }
  // Sweep: every truncation refuses, none crashes.
  for (size_t length = 0; length < good.size(); length += 97) {
    write_bytes(checkpoint_, good.substr(0, length));
    Stats stats;
    EXPECT_FALSE(resume(tiny_options(1), stats).is_ok()) << "truncated to " << length;
  }
}

TEST_F(Resume, WithoutACheckpointBakesFromTheStartWithANote) {
  const std::string expected = reference(tiny_options(1));
  Stats stats;
  ASSERT_TRUE(resume(tiny_options(2), stats).is_ok());
  EXPECT_TRUE(read_bytes(pack_) == expected);
  const auto& r = stats.json()["resume"];
  EXPECT_FALSE(r["resumed"].get<bool>());
  EXPECT_EQ(r["units_reused"].get<uint64_t>(), 0u);
  EXPECT_NE(r["note"].get<std::string>().find("baked from the start"), std::string::npos);
}

TEST_F(Resume, WithoutResumeAnOldCheckpointIsIgnoredAndOverwritten) {
  BakeOptions old_options = tiny_options(1);
  old_options.samples = 9;
  interrupted_bake(old_options, "bsdf", 3);
  const std::string old_checkpoint = read_bytes(checkpoint_);
  // A bake with other options, not resuming: ignores it, then saves its own over it
  // at its first periodic save.
  BakeOptions periodic = tiny_options(1);
  periodic.checkpoint_interval_s = 1e-9;
  interrupted_bake(periodic, "bsdf", 3);
  EXPECT_NE(read_bytes(checkpoint_), old_checkpoint);
  Stats stats;
  ASSERT_TRUE(resume(tiny_options(1), stats).is_ok());  // the new checkpoint fits the new options
  EXPECT_GE(stats.json()["resume"]["bsdf_items_reused"].get<uint64_t>(), 3u);
}

TEST_F(Resume, NoCheckpointsWhenTheIntervalIsZero) {
  BakeOptions off = tiny_options(1);
  off.checkpoint_interval_s = 0;
  const Stats stopped = interrupted_bake(off, "bsdf", 3);
  EXPECT_FALSE(fs::exists(checkpoint_));
  EXPECT_FALSE(stopped.json().contains("resume") && stopped.json()["resume"].contains("checkpoint_saved"));
}

TEST_F(Resume, SavesPeriodicallyAndAtPhaseEnds) {
  // A flat tile (a few patches): ~50 units, each a save (fsync) here.
  write_bytes(dir_ / "flat.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n");
  BakeOptions always = tiny_options(1);
  always.checkpoint_interval_s = 1e-9;
  always.prepare.has_holes = true;
  Stats stats;
  ASSERT_TRUE(bake(dir_ / "flat.obj", pack_, always, stats).is_ok());
  // One save per unit (the interval is ~0) plus the two phase ends.
  const auto& c = stats.json()["checkpoint"];
  EXPECT_GE(c["saves"].get<int>(), 32 + 2);
  EXPECT_GT(c["last_bytes"].get<uint64_t>(), 0u);
  EXPECT_FALSE(c.contains("error"));

  // An hour's interval: a bake of milliseconds saves nothing, not even at the
  // phase ends (less than a tenth of the interval after the start).
  Stats none;
  ASSERT_TRUE(bake(sample_, pack_, tiny_options(1), none).is_ok());
  EXPECT_EQ(none.json()["checkpoint"]["saves"].get<int>(), 0);
}

TEST_F(Resume, RefusesAnAbsurdInterval) {
  BakeOptions o = tiny_options(1);
  o.checkpoint_interval_s = -1;
  Stats stats;
  const Status s = bake(sample_, pack_, o, stats);
  ASSERT_FALSE(s.is_ok());
  EXPECT_NE(s.message().find("--checkpoint-interval -1"), std::string::npos) << s.message();
}

}  // namespace
}  // namespace loom::bake
