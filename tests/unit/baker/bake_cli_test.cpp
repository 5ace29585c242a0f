// loom-bake stopped by Ctrl-C, run as a program (as a user would): SIGINT once
// the bake has saved its first checkpoint; the program must exit within a
// second with status 130 and one line saying that --resume continues, leave no
// pack, and `--resume` must then finish the pack byte-identical to an
// uninterrupted bake.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include "tests/unit/cli_support.h"

namespace loom::bake {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

const fs::path& kBake = test::kBakeProgram;
using test::read_text;

// Starts loom-bake with `args`, stdout and stderr to files; returns its pid.
pid_t start(const std::vector<std::string>& args, const fs::path& out, const fs::path& err) {
  std::vector<std::string> all = {kBake.string()};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int out_fd = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err_fd = ::open(err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (out_fd < 0 || err_fd < 0) ::_exit(126);
    ::dup2(out_fd, STDOUT_FILENO);
    ::dup2(err_fd, STDERR_FILENO);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

// Waits up to `limit` for `pid`; its exit status, or -1 (killed by a signal), or -2 (still running: killed).
int wait_for(pid_t pid, std::chrono::milliseconds limit) {
  const auto until = Clock::now() + limit;
  int status = 0;
  while (::waitpid(pid, &status, WNOHANG) == 0) {
    if (Clock::now() > until) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      return -2;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(BakeCli, CtrlCStopsWithinASecondAndResumeFinishesTheSamePack) {
  if (!fs::exists(kBake)) GTEST_SKIP() << "loom-bake is not built";
  const fs::path dir = fs::path(::testing::TempDir()) / fmt::format("loom_bake_cli_{}", ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path sample = fs::path(LOOM_SOURCE_DIR) / "assets" / "samples" / "grid.obj";
  // ~0.5 s of bsdf work on 2 threads (16 replicas): long beside the first
  // checkpoint, saved after the first replica.
  const std::vector<std::string> settings = {sample.string(), "--levels", "3", "--bins", "4", "--samples", "400",
                                             "--max-replicas", "16", "--bounces", "4", "--microfacets", "8", "--shadow-rays", "1",
                                             "--form-factor-rays", "8", "--threads", "2", "-q"};
  const auto with = [&](const fs::path& pack, std::vector<std::string> more) {
    std::vector<std::string> args = settings;
    args.insert(args.end(), {"-o", pack.string()});
    args.insert(args.end(), more.begin(), more.end());
    return args;
  };
  const fs::path out = dir / "stdout.txt", err = dir / "stderr.txt";

  const fs::path reference = dir / "reference.btfpack";
  ASSERT_EQ(wait_for(start(with(reference, {}), out, err), std::chrono::seconds(60)), 0) << read_text(err);

  const fs::path pack = dir / "grid.btfpack";
  const fs::path checkpoint = dir / "grid.btfpack.checkpoint";
  const pid_t pid = start(with(pack, {"--checkpoint-interval", "0.02"}), out, err);
  const auto give_up = Clock::now() + std::chrono::seconds(30);
  while (!fs::exists(checkpoint) && Clock::now() < give_up) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  ASSERT_TRUE(fs::exists(checkpoint)) << "no checkpoint appeared: " << read_text(err);
  ::kill(pid, SIGINT);
  const auto sent = Clock::now();
  const int code = wait_for(pid, std::chrono::seconds(10));
  const double seconds = std::chrono::duration<double>(Clock::now() - sent).count();
  ASSERT_EQ(code, 130) << read_text(err);
  EXPECT_LT(seconds, 1.0) << "loom-bake took that long to stop";
  const std::string message = read_text(err);
  EXPECT_EQ(message.rfind("loom-bake: interrupted by SIGINT; nothing written to " + pack.string() +
                              "; the work done is saved in " + checkpoint.string(),
                          0),
            0u)
      << message;
  EXPECT_NE(message.find("--resume"), std::string::npos) << message;
  EXPECT_EQ(message.find('\n'), message.size() - 1) << "one line: " << message;
  EXPECT_FALSE(fs::exists(pack));
  ASSERT_TRUE(fs::exists(checkpoint));

  ASSERT_EQ(wait_for(start(with(pack, {"--resume"}), out, err), std::chrono::seconds(60)), 0) << read_text(err);
  EXPECT_NE(read_text(out).find("loom-bake: resumed from " + checkpoint.string() + ": reused "), std::string::npos)
      << read_text(out);
  EXPECT_TRUE(read_text(pack) == read_text(reference)) << "the resumed pack differs from the uninterrupted one";
  EXPECT_FALSE(fs::exists(checkpoint));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace loom::bake
