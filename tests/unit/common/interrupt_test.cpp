// The stop flag and what the programs say after a stop (common/interrupt.h), and
// that an AtomicFile abandoned by a stop leaves nothing behind.
#include <gtest/gtest.h>

#include <csignal>
#include <filesystem>
#include <string>

#include <fmt/format.h>
#include <unistd.h>

#include "common/atomic_file.h"
#include "common/interrupt.h"

namespace loom {
namespace {

namespace fs = std::filesystem;

class Interrupt : public ::testing::Test {
 protected:
  void SetUp() override { clear_interrupt(); }
  void TearDown() override { clear_interrupt(); }
};

TEST_F(Interrupt, FlagStatusAndExitCodeFollowTheSignal) {
  EXPECT_FALSE(interrupted());
  request_interrupt(SIGTERM);
  EXPECT_TRUE(interrupted());
  EXPECT_EQ(interrupted_status().message(), "interrupted by SIGTERM");
  EXPECT_EQ(interrupted_exit_code(), 128 + SIGTERM);
  request_interrupt(SIGINT);  // the first request wins
  EXPECT_EQ(interrupt_signal(), SIGTERM);
  clear_interrupt();
  request_interrupt(SIGINT);
  EXPECT_EQ(interrupted_exit_code(), 130);
}

TEST_F(Interrupt, MessageNamesWhatWasAndWasNotWritten) {
  request_interrupt(SIGINT);
  EXPECT_EQ(interrupted_message({}, {"a.exr", "a.png"}), "interrupted by SIGINT; nothing written to a.exr, a.png");
  EXPECT_EQ(interrupted_message({"a.exr"}, {"a.png", "s.json"}),
            "interrupted by SIGINT after writing a.exr; nothing written to a.png, s.json");
  EXPECT_EQ(interrupted_message({"a.exr", "a.png"}, {}), "interrupted by SIGINT after writing a.exr, a.png");
}

// A computation stopped mid-write drops its AtomicFile: the temporary file goes,
// the previous file under the final name stays.
TEST_F(Interrupt, AbandonedAtomicFileLeavesThePreviousFile) {
  const fs::path folder = fs::path(::testing::TempDir()) / fmt::format("loom_interrupt_{}", ::getpid());
  fs::create_directories(folder);
  const fs::path out = folder / "out.json";
  ASSERT_TRUE(write_file_atomic(out, "previous").is_ok());
  {
    auto file = AtomicFile::create(out);
    ASSERT_TRUE(file.is_ok()) << file.message();
    EXPECT_EQ(file->temp_path().filename().string().rfind(".out.json.tmp-", 0), 0u) << file->temp_path();
    ASSERT_TRUE(file->write("half of the new").is_ok());
    EXPECT_TRUE(fs::exists(file->temp_path()));
  }  // no commit: a stop returned before it
  size_t entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(folder)) ++entries;
  EXPECT_EQ(entries, 1u);
  auto text = read_file(out);
  ASSERT_TRUE(text.is_ok());
  EXPECT_EQ(*text, "previous");
  fs::remove_all(folder);
}

}  // namespace
}  // namespace loom
