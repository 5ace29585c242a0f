// The input matrix of docs/limits.md, baker side: material overrides outside
// [0, 1] (and NaN) are refused naming the option; a bake whose estimated memory
// exceeds the budget is refused up front with the estimate; a level set with
// more active voxels than allowed is refused before it is meshed.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>
#include <string>

#include <fmt/format.h>

#include "baker/bake.h"
#include "baker/goniophotometer.h"
#include "baker/interreflection.h"
#include "baker/vdb_input.h"

namespace loom::bake {
namespace {

namespace fs = std::filesystem;

void expect_words(const Status& s, std::initializer_list<std::string_view> words) {
  ASSERT_FALSE(s.is_ok()) << "accepted";
  EXPECT_EQ(s.message().find('\n'), std::string::npos) << s.message();
  for (std::string_view w : words) EXPECT_NE(s.message().find(w), std::string::npos) << "'" << w << "' not in: " << s.message();
}

TEST(BakeInputMatrix, OverridesOutsideTheUnitIntervalNameTheOption) {
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  BakeOptions o;
  o.reflectance_override = Rgb(1.5f, 0.5f, 0.5f);
  expect_words(validate(o), {"--reflectance 1.5 0.5 0.5", "expected three values in [0, 1]"});
  o.reflectance_override = Rgb(0.5f, -0.1f, 0.5f);
  expect_words(validate(o), {"--reflectance", "out of range"});
  o.reflectance_override = Rgb(0.5f, 0.5f, nan);
  expect_words(validate(o), {"--reflectance", "nan"});
  o.reflectance_override.reset();
  o.transmittance_override = Rgb(inf, 0, 0);
  expect_words(validate(o), {"--transmittance", "inf"});
  o.transmittance_override = Rgb(0.6f, 0, 0);
  o.reflectance_override = Rgb(0.5f, 0, 0);
  expect_words(validate(o), {"--reflectance + --transmittance exceeds 1"});
  o.reflectance_override = Rgb(0.4f, 1, 0);
  EXPECT_TRUE(validate(o).is_ok()) << validate(o).message();
}

TEST(BakeInputMatrix, NonFiniteSlabIsRefused) {
  BakeOptions o;
  o.prepare.z_min = -std::numeric_limits<float>::infinity();
  o.prepare.z_max = 1.0f;
  expect_words(validate(o), {"--z-range", "not finite"});
}

TEST(BakeInputMatrix, MemoryEstimateAddsUpItsParts) {
  BakeOptions o;  // defaults: 3 levels, 8 x 8 bins
  const uint64_t patches = 2048;
  const BakeMemory m = estimate_bake_memory(o, patches);
  // The tables alone: 2 sides x sum over levels of 4^l cells x (2 x 64^2 x 3 + 64) floats.
  const uint64_t table_floats = 2 * (1 + 4 + 16) * (2 * 64 * 64 * 3 + 64);
  // The work's sums: 16 finest cells x 128 x 128 sphere-bin pairs x 3 channels,
  // as doubles (sums of N, N^2, N W), one replica's total (int64) and one int64
  // accumulator per thread; per row (16 x 128) a few more.
  const uint64_t entries = 16 * 128 * 128 * 3;
  const uint64_t threads = std::max(1u, std::thread::hardware_concurrency());
  EXPECT_GE(m.bsdf_bytes, table_floats * sizeof(float) + entries * (4 + threads) * 8);
  EXPECT_LT(m.bsdf_bytes, table_floats * sizeof(float) + entries * (4 + threads) * 8 + 16 * 128 * 128);
  // F_i alone holds values and standard errors: patches x 128 sphere bins x 6 floats.
  EXPECT_GE(m.interreflection_bytes, patches * 128 * 6 * sizeof(float));
  EXPECT_GT(m.shadow_bytes, 0u);
  // A checkpoint save's in-memory copy: the larger of the two big parts; none with checkpoints off.
  EXPECT_EQ(m.checkpoint_bytes, std::max(m.bsdf_bytes, m.interreflection_bytes));
  EXPECT_EQ(m.total(), m.bsdf_bytes + m.shadow_bytes + m.interreflection_bytes + m.checkpoint_bytes);
  BakeOptions no_checkpoints = o;
  no_checkpoints.checkpoint_interval_s = 0;
  EXPECT_EQ(estimate_bake_memory(no_checkpoints, patches).checkpoint_bytes, 0u);
  // Linear in the patch count beyond the tables.
  const BakeMemory twice = estimate_bake_memory(o, 2 * patches);
  EXPECT_EQ(twice.bsdf_bytes, m.bsdf_bytes);
  EXPECT_EQ(twice.interreflection_bytes, 2 * m.interreflection_bytes);
  // The default bake is far inside any budget.
  EXPECT_LT(m.total(), uint64_t(1) << 30);
  EXPECT_TRUE(check_bake_memory("s.obj", o, patches).is_ok());
}

TEST(BakeInputMatrix, AbsurdMemoryIsRefusedWithTheEstimate) {
  BakeOptions o;
  o.levels = kGonioMaxLevels;
  o.bins_per_axis = kGonioMaxBinsPerAxis;  // each in range, the tables ~800 GiB together
  expect_words(check_bake_memory("s.obj", o, 2048), {"s.obj", "--levels 8 --bins 32", "estimated", "GiB",
                                                      "limit", "lower --levels"});
  o.levels = 1;
  o.prepare.target_micro_patches = kMaxTargetMicroPatches;  // F_i: 2^20 patches x 2048 bins
  expect_words(check_bake_memory("s.obj", o, uint64_t(kMaxTargetMicroPatches)), {"1048576 micro-patches", "F_i"});
  // A budget given explicitly: the same bake in and out of it.
  BakeOptions small;
  const uint64_t need = estimate_bake_memory(small, 100).total();
  EXPECT_TRUE(check_bake_memory("s.obj", small, 100, need).is_ok());
  expect_words(check_bake_memory("s.obj", small, 100, need - 1), {"s.obj", "more than the"});
}

TEST(BakeInputMatrix, BakeRefusesAbsurdMemoryBeforeReadingTheSample) {
  // The sample does not exist: the up-front estimate must refuse first.
  BakeOptions o;
  o.bins_per_axis = kGonioMaxBinsPerAxis;
  o.prepare.target_micro_patches = kMaxTargetMicroPatches;
  Stats stats;
  const Status s = bake("/nonexistent/sample.obj", "/nonexistent/out.btfpack", o, stats);
  expect_words(s, {"/nonexistent/sample.obj", "estimated", "GiB"});
}

TEST(BakeInputMatrix, LevelSetOverTheVoxelLimitIsRefused) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("loom_bake_matrix_{}", ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path path = dir / "sphere.vdb";
  ASSERT_TRUE(write_test_level_set(path, TestGrid::kSphereLevelSet, Vec3(0.5f, 0.5f, 0.5f), 0.2f, 0.02f));
  auto all = load_vdb_level_set(path);
  ASSERT_TRUE(all.is_ok()) << all.message();
  auto limited = load_vdb_level_set(path, "", 100);
  ASSERT_FALSE(limited.is_ok());
  EXPECT_NE(limited.message().find(path.string()), std::string::npos) << limited.message();
  EXPECT_NE(limited.message().find("active voxels, more than the limit of 100"), std::string::npos)
      << limited.message();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace loom::bake
