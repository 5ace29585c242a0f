// Stats: '/' keys nest, add() accumulates, write() gives JSON that reads back.
#include "common/stats.h"

#include <unistd.h>

#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "common/atomic_file.h"

namespace loom {
namespace {

TEST(Stats, SlashKeysNest) {
  Stats stats;
  stats.set("time/render_s", 1.5);
  stats.set("time/bake/shadow_s", 2);
  stats.set("scene", "cornell");
  const nlohmann::json expected = {
      {"time", {{"render_s", 1.5}, {"bake", {{"shadow_s", 2}}}}}, {"scene", "cornell"}};
  EXPECT_EQ(stats.json(), expected);
  stats.set("time/bake", "replaced");  // a leaf may replace a subtree
  EXPECT_EQ(stats.json()["time"]["bake"], "replaced");
}

TEST(Stats, AddAccumulates) {
  Stats stats;
  stats.add("rays/shadow", 2);
  stats.add("rays/shadow", 3.5);
  stats.set("count", 4);
  stats.add("count", 1);
  EXPECT_DOUBLE_EQ(stats.json()["rays"]["shadow"].get<double>(), 5.5);
  EXPECT_DOUBLE_EQ(stats.json()["count"].get<double>(), 5.0);
  {
    ScopedPhase phase(stats, "time/phase_s");
  }
  EXPECT_GE(stats.json()["time"]["phase_s"].get<double>(), 0.0);
}

TEST(StatsDeathTest, BadKeysAreBugs) {
  Stats stats;
  stats.set("a", 1);
  EXPECT_DEATH(stats.set("a/b", 2), "not an object");
  EXPECT_DEATH(stats.set("x//y", 2), "empty part");
  stats.set("name", "text");
  EXPECT_DEATH(stats.add("name", 1), "not a number");
}

TEST(Stats, WriteReadsBack) {
  Stats stats;
  stats.set("mesh/triangles", 12);
  stats.set("mesh/file", "cube.obj");
  stats.add("time/load_s", 0.25);
  stats.set("memory/peak_bytes", peak_resident_bytes());
  const std::filesystem::path path =
      std::filesystem::path(::testing::TempDir()) / fmt::format("loom_stats_{}.json", ::getpid());
  ASSERT_TRUE(stats.write(path).is_ok());
  const Result<std::string> text = read_file(path);
  ASSERT_TRUE(text.is_ok()) << text.message();
  EXPECT_EQ(nlohmann::json::parse(*text), stats.json());
  EXPECT_NE(text->find("\n  \"mesh\": {"), std::string::npos) << "not pretty: " << *text;
  std::filesystem::remove(path);
  // A folder that does not exist is a Status, not a crash.
  EXPECT_FALSE(stats.write(path.parent_path() / "no_such_folder" / "s.json").is_ok());
}

TEST(Stats, MemoryFigures) {
  // Linux batches per-thread RSS counters (64 pages each) before the figures
  // agree, so peak and current may differ by that much per thread.
  constexpr uint64_t kCounterLag = 8 * 64 * 4096;
  const uint64_t before = current_resident_bytes();
  EXPECT_GT(before, 0u);
  constexpr size_t kTouched = size_t(32) << 20;
  // Every page written through a volatile pointer: clang drops the fill of a
  // vector whose contents are never read back, so std::vector<char>(n, 1) alone
  // left the pages untouched in clang builds (the tsan preset failed here).
  std::vector<char> block(kTouched);
  volatile char* pages = block.data();
  for (size_t i = 0; i < kTouched; i += 4096) pages[i] = 1;
  const uint64_t during = current_resident_bytes();
  const uint64_t peak = peak_resident_bytes();
  EXPECT_GE(during + kCounterLag, before + kTouched);
  EXPECT_GE(peak + kCounterLag, during);
  EXPECT_GE(peak + kCounterLag, kTouched);
  EXPECT_EQ(block[kTouched / 2], 1);
}

}  // namespace
}  // namespace loom
