// Progress: silent when disabled, counts from many threads, one final line.
#include "common/progress.h"

#include <algorithm>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

namespace loom {
namespace {

TEST(Progress, DisabledPrintsNothingAndCountsFromThreads) {
  constexpr int kThreads = 8;
  constexpr int kPerThread = 10000;
  testing::internal::CaptureStderr();
  {
    Progress progress("work", uint64_t(kThreads) * kPerThread, /*enabled=*/false);
    EXPECT_FALSE(progress.enabled());
    std::vector<std::thread> workers;
    workers.reserve(kThreads);
    for (int t = 0; t < kThreads; ++t)
      workers.emplace_back([&progress] {
        for (int i = 0; i < kPerThread; ++i) progress.advance();
      });
    for (std::thread& w : workers) w.join();
    EXPECT_EQ(progress.done(), uint64_t(kThreads) * kPerThread);
    progress.advance(5);
    EXPECT_EQ(progress.done(), uint64_t(kThreads) * kPerThread + 5);
    progress.finish();
  }
  EXPECT_EQ(testing::internal::GetCapturedStderr(), "");
}

TEST(Progress, EnabledDrawsABarAndOneFinalLine) {
  testing::internal::CaptureStderr();
  {
    Progress progress("bake", 1000, /*enabled=*/true);
    std::vector<std::thread> workers;
    workers.reserve(4);
    for (int t = 0; t < 4; ++t)
      workers.emplace_back([&progress] {
        for (int i = 0; i < 250; ++i) progress.advance();
      });
    for (std::thread& w : workers) w.join();
    EXPECT_EQ(progress.done(), 1000u);
    progress.finish();
    progress.finish();  // and the destructor: still one final line
  }
  const std::string out = testing::internal::GetCapturedStderr();
  EXPECT_NE(out.find("bake ["), std::string::npos) << out;
  EXPECT_NE(out.find("] 100% "), std::string::npos) << out;
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 1) << out;
  EXPECT_EQ(out.back(), '\n');
  // The first advance draws; the rest of this fast loop falls inside 100 ms.
  EXPECT_LE(std::count(out.begin(), out.end(), '\r'), 4) << out;
}

}  // namespace
}  // namespace loom
