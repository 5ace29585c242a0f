// Crash safety of loom-bake and loom-render, run as programs (docs/crash-safety.md):
//
// - Ctrl-C (SIGINT) during a render or a bake: exit status 130 within a second,
//   "interrupted by SIGINT; nothing written to ..." on stderr, no temporary file
//   left, and a previous good output under the final name byte-identical.
// - SIGKILL and SIGINT mid-write, at a deterministic moment: the test hook
//   LOOM_TEST_STALL_WRITE (common/atomic_file.h) stalls a program with its
//   temporary file half written. A kill leaves the final name untouched (and the
//   `.NAME.tmp-XXXXXX` sibling, which the documented cleanup removes); a SIGINT
//   removes the temporary file too.
// - Load: a scene naming one pack from hundreds of textures maps it once; a scene
//   naming hundreds of packs maps each once, its peak memory bounded by what it
//   maps; several bakes into one folder at once (two of them to the same name)
//   all succeed and leave complete packs.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "common/sanitizers.h"
#include "formats/pack.h"
#include "tests/unit/cli_support.h"

namespace loom::render {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

const fs::path& kRender = test::kRenderProgram;
const fs::path& kBake = test::kBakeProgram;
const fs::path kGrid = fs::path(LOOM_SOURCE_DIR) / "assets" / "samples" / "grid.obj";
// The tiny bake of the grid sample (about 0.1 s).
const char* const kTinyBake =
    "--levels 1 --bins 2 --samples 4 --bounces 2 --microfacets 8 --shadow-rays 1 --form-factor-rays 1 -q";

// ASan and TSan builds (their memory figures are the instrumentation's).
#if defined(LOOM_ASAN) || defined(LOOM_TSAN)
constexpr bool kSanitizedBuild = true;
#else
constexpr bool kSanitizedBuild = false;
#endif

// How long a stop may take after the signal: the issue's "within a second", on a
// loaded 2-core CI machine (the programs poll every few milliseconds of work).
constexpr double kStopSeconds = 1.0;
// Longer than any run here takes; a program still running then is killed and the
// test fails (it never hangs the suite).
constexpr double kHangSeconds = 20.0;

using test::read_text;
using test::write_text;

// A program started in the background, its stdout and stderr in files. One
// still running when it goes out of scope (a failed assertion) is killed.
struct Child {
  pid_t pid = -1;
  fs::path out, err;
  Child() = default;
  Child(Child&& o) noexcept : pid(o.pid), out(std::move(o.out)), err(std::move(o.err)) { o.pid = -1; }
  Child& operator=(Child&&) = delete;
  ~Child() {
    if (pid > 0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, nullptr, 0);
    }
  }
};

Child start(const fs::path& folder, const std::string& tag, const fs::path& binary, const std::vector<std::string>& args,
            const std::string& stall = "") {
  Child c;
  c.out = folder / (tag + ".stdout");
  c.err = folder / (tag + ".stderr");
  std::vector<std::string> argv{binary.string()};
  argv.insert(argv.end(), args.begin(), args.end());
  // execv's argument array, built before the fork: the child of a threaded
  // process should not allocate.
  std::vector<char*> raw;
  raw.reserve(argv.size() + 1);
  for (std::string& a : argv) raw.push_back(a.data());
  raw.push_back(nullptr);
  // Opened (emptied) here, before the fork: nothing of an earlier run's output
  // can be read as this one's.
  const int out = ::open(c.out.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  const int err = ::open(c.err.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  const pid_t pid = ::fork();
  if (pid == 0) {
    if (out < 0 || err < 0) ::_exit(127);
    ::dup2(out, STDOUT_FILENO);
    ::dup2(err, STDERR_FILENO);
    if (!stall.empty()) ::setenv("LOOM_TEST_STALL_WRITE", stall.c_str(), 1);
    else ::unsetenv("LOOM_TEST_STALL_WRITE");
    ::execv(raw[0], raw.data());
    ::_exit(127);
  }
  if (out >= 0) ::close(out);
  if (err >= 0) ::close(err);
  c.pid = pid;
  return c;
}

// The wait status once `c` has ended, or nothing after `seconds` (it is then
// killed and reaped, so no test leaves a process behind).
std::optional<int> wait_for(Child& c, double seconds) {
  const auto deadline = Clock::now() + std::chrono::duration<double>(seconds);
  for (;;) {
    int status = 0;
    const pid_t r = ::waitpid(c.pid, &status, WNOHANG);
    if (r == c.pid) {
      c.pid = -1;
      return status;
    }
    if (r < 0) return std::nullopt;
    if (Clock::now() > deadline) {
      ::kill(c.pid, SIGKILL);
      ::waitpid(c.pid, &status, 0);
      c.pid = -1;
      return std::nullopt;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

int exit_code(std::optional<int> status) {
  if (!status) return -2;                  // hung
  if (!WIFEXITED(*status)) return -1;      // killed by a signal
  return WEXITSTATUS(*status);
}

// Waits until `c`'s stderr holds `text`; false when it ends or `seconds` pass first.
bool wait_for_stderr(const Child& c, const std::string& text, double seconds) {
  const auto deadline = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < deadline) {
    if (read_text(c.err).find(text) != std::string::npos) return true;
    siginfo_t info = {};
    if (::waitid(P_PID, id_t(c.pid), &info, WEXITED | WNOHANG | WNOWAIT) == 0 && info.si_pid == c.pid &&
        read_text(c.err).find(text) == std::string::npos)
      return false;  // it ended without stalling
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return false;
}

// The CPU time `pid` has used so far (all its threads), from /proc/PID/stat.
double cpu_seconds(pid_t pid) {
  const std::string stat = read_text(fmt::format("/proc/{}/stat", pid));
  const size_t close = stat.rfind(')');  // after the command name, which may hold spaces
  if (close == std::string::npos) return 0;
  std::istringstream in(stat.substr(close + 2));
  std::string field;
  unsigned long long utime = 0, stime = 0;
  for (int k = 3; k <= 13; ++k) in >> field;  // state .. cmajflt
  in >> utime >> stime;
  return double(utime + stime) / double(::sysconf(_SC_CLK_TCK));
}

// Waits until `c` has used `seconds` of CPU: a moment in its work that does not
// depend on how loaded the machine is. False when it ends first.
bool wait_for_cpu(const Child& c, double seconds) {
  const auto deadline = Clock::now() + std::chrono::duration<double>(kHangSeconds);
  while (Clock::now() < deadline) {
    siginfo_t info = {};
    if (::waitid(P_PID, id_t(c.pid), &info, WEXITED | WNOHANG | WNOWAIT) == 0 && info.si_pid == c.pid) return false;
    if (cpu_seconds(c.pid) >= seconds) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return false;
}

// Runs a program to its end (at most kHangSeconds): its exit code, -1 when a
// signal ended it, -2 when it hung.
int run_to_end(const fs::path& folder, const std::string& tag, const fs::path& binary,
               const std::vector<std::string>& args) {
  Child c = start(folder, tag, binary, args);
  return exit_code(wait_for(c, kHangSeconds));
}

// The temporary files in `folder` (AtomicFile's `.NAME.tmp-XXXXXX`).
std::vector<std::string> temps_in(const fs::path& folder) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(folder))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) out.push_back(e.path().filename().string());
  return out;
}

std::vector<std::string> split(const std::string& options) {
  std::vector<std::string> out;
  std::istringstream in(options);
  for (std::string word; in >> word;) out.push_back(word);
  return out;
}

// A closed room (5 walls lit by a ceiling lamp) with a floor of `floor_tiles` x
// `floor_tiles` tiles of texture "floor" (pack `pack`).
std::string room_scene(const fs::path& pack, int floor_tiles, int size) {
  return fmt::format(R"({{
    "camera": {{"eye": [0.5, 0.5, 0.05], "look_at": [0.5, 0.3, 1], "fov_y_deg": 70, "width": {2}, "height": {2}}},
    "materials": {{"wall": {{"albedo": [0.6, 0.6, 0.6]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [5, 5, 5]}}}},
    "textures": {{"floor": {{"pack": "{0}"}}}},
    "objects": [
      {{"type": "quad", "texture": "floor", "repeat": [{1}, {1}], "vertices": [[0,0,0],[0,0,1],[1,0,1],[1,0,0]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,1,0],[1,1,0],[1,1,1],[0,1,1]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,0,1],[0,1,1],[1,1,1],[1,0,1]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,0,0],[1,0,0],[1,1,0],[0,1,0]]}},
      {{"type": "quad", "material": "wall", "vertices": [[0,0,0],[0,1,0],[0,1,1],[0,0,1]]}},
      {{"type": "quad", "material": "wall", "vertices": [[1,0,0],[1,0,1],[1,1,1],[1,1,0]]}},
      {{"type": "quad", "material": "lamp", "vertices": [[0.4,0.99,0.4],[0.6,0.99,0.4],[0.6,0.99,0.6],[0.4,0.99,0.6]]}}
    ]}})", pack.string(), floor_tiles, size);
}

class CrashSafetyCli : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kRender) || !fs::exists(kBake)) GTEST_SKIP() << "loom-render or loom-bake is not built";
    folder_ = test::fresh_test_folder("loom_crash_cli");
    std::vector<std::string> args{kGrid.string(), "-o", pack().string()};
    for (const std::string& a : split(kTinyBake)) args.push_back(a);
    ASSERT_EQ(run_to_end(folder_, "setup_bake", kBake, args), 0) << read_text(folder_ / "setup_bake.stderr");
    write_text(scene(), room_scene(pack(), 4, 16));
  }
  void TearDown() override {
    if (!folder_.empty()) fs::remove_all(folder_);
  }
  fs::path pack() const { return folder_ / "grid.btfpack"; }
  fs::path scene() const { return folder_ / "room.json"; }

  // Renders the room once (tiny), leaving good outputs out.exr, out.png, out.json.
  void render_good_outputs() {
    const std::vector<std::string> args{scene().string(), "-o", (folder_ / "out.exr").string(), "--preview",
                                        (folder_ / "out.png").string(), "--stats", (folder_ / "out.json").string(),
                                        "--method", "path", "--spp", "1", "-q"};
    ASSERT_EQ(run_to_end(folder_, "good", kRender, args), 0) << read_text(folder_ / "good.stderr");
    for (const char* name : {"out.exr", "out.png", "out.json"}) {
      good_[name] = read_text(folder_ / name);
      ASSERT_FALSE(good_[name].empty()) << name;
    }
  }

  // Starts `binary`, sends SIGINT once it has used `cpu_s` of CPU, and checks the stop: exit 130
  // within `bound_s` of the signal, the message naming `output`, no temporary
  // file, and `unchanged` (final name -> previous bytes) as they were.
  void expect_clean_sigint(const fs::path& binary, const std::vector<std::string>& args, double cpu_s, double bound_s,
                           const std::string& program, const std::string& output,
                           const std::map<std::string, std::string>& unchanged) {
    Child c = start(folder_, "run", binary, args);
    if (!wait_for_cpu(c, cpu_s)) {
      wait_for(c, kHangSeconds);
      FAIL() << "the run ended before the signal; make it longer:\n" << read_text(c.err);
    }
    const auto sent = Clock::now();
    ASSERT_EQ(::kill(c.pid, SIGINT), 0);
    const std::optional<int> status = wait_for(c, kHangSeconds);
    const double stop_s = std::chrono::duration<double>(Clock::now() - sent).count();
    const std::string err = read_text(c.err);
    EXPECT_EQ(exit_code(status), 130) << err;
    EXPECT_LT(stop_s, bound_s) << "stopped " << stop_s << " s after SIGINT";
    EXPECT_NE(err.find(program + ": interrupted by SIGINT; nothing written to " + output), std::string::npos) << err;
    EXPECT_TRUE(temps_in(folder_).empty()) << fmt::format("{}", fmt::join(temps_in(folder_), ", "));
    for (const auto& [name, bytes] : unchanged) EXPECT_EQ(read_text(folder_ / name), bytes) << name << " changed";
    std::printf("stopped %.3f s after SIGINT\n", stop_s);
  }

  // Starts a tiny render (or bake) with the write of `stalled` stalled half-way,
  // waits for the stall, and returns the running child.
  Child start_stalled(const fs::path& binary, const std::vector<std::string>& args, const std::string& stalled) {
    Child c = start(folder_, "stalled", binary, args, stalled);
    EXPECT_TRUE(wait_for_stderr(c, "stalled mid-write", kHangSeconds)) << read_text(c.err);
    return c;
  }

  std::vector<std::string> tiny_render_args() const {
    return {scene().string(), "-o", (folder_ / "out.exr").string(), "--preview", (folder_ / "out.png").string(),
            "--stats", (folder_ / "out.json").string(), "--method", "path", "--spp", "2", "-q"};
  }

  fs::path folder_;
  std::map<std::string, std::string> good_;
};

// ---------------------------------------------------------------------------
// Ctrl-C during the work.

TEST_F(CrashSafetyCli, SigintDuringPathTracingStopsWithinASecondAndWritesNothing) {
  render_good_outputs();
  const std::vector<std::string> args{scene().string(), "-o", (folder_ / "out.exr").string(), "--preview",
                                      (folder_ / "out.png").string(), "--stats", (folder_ / "out.json").string(),
                                      "--method", "path", "--spp", "100000", "--width", "64", "--height", "64",
                                      "--threads", "2", "-q"};
  expect_clean_sigint(kRender, args, 0.3, kStopSeconds, "loom-render", (folder_ / "out.exr").string(), good_);
}

TEST_F(CrashSafetyCli, SigintDuringGatheringStopsWithinASecondAndWritesNothing) {
  render_good_outputs();
  const std::vector<std::string> args{scene().string(), "-o", (folder_ / "out.exr").string(), "--stats",
                                      (folder_ / "out.json").string(), "--method", "gather", "--spp", "100000",
                                      "--width", "64", "--height", "64", "--threads", "2", "-q"};
  expect_clean_sigint(kRender, args, 0.3, kStopSeconds, "loom-render", (folder_ / "out.exr").string(),
                      {{"out.exr", good_["out.exr"]}, {"out.json", good_["out.json"]}});
}

TEST_F(CrashSafetyCli, SigintDuringTheRadiositySolveStopsWithinASecondAndWritesNothing) {
  render_good_outputs();
  // A fine floor and a tiny refinement bound: a solve of many seconds.
  write_text(scene(), room_scene(pack(), 64, 16));
  const std::vector<std::string> args{scene().string(), "-o", (folder_ / "out.exr").string(), "--method",
                                      "radiosity", "--eps", "1e-9", "--iterations", "10000", "--threads", "2", "-q"};
  expect_clean_sigint(kRender, args, 0.3, kStopSeconds, "loom-render", (folder_ / "out.exr").string(),
                      {{"out.exr", good_["out.exr"]}});
}

// A bake stops at the end of its current phase at least (baker/bake.cpp); the
// pack under the final name stays the previous one.
TEST_F(CrashSafetyCli, SigintDuringABakeExits130AndKeepsThePreviousPack) {
  const std::string previous = read_text(pack());
  // About 1 s of CPU, nearly all of it the BSDF tables; the signal comes 0.3 s in.
  const std::vector<std::string> args{kGrid.string(), "-o", pack().string(), "--levels", "2", "--bins", "8",
                                      "--samples", "4096", "--microfacets", "64", "--form-factor-rays", "16",
                                      "--shadow-rays", "1", "--threads", "2", "-q"};
  expect_clean_sigint(kBake, args, 0.3, kHangSeconds, "loom-bake", pack().string(), {{"grid.btfpack", previous}});
}

// The issue's bound for a bake: a stop within a second in the middle of the BSDF tables.
TEST_F(CrashSafetyCli, SigintDuringBakeTablesStopsWithinASecond) {
  const std::string previous = read_text(pack());
  // About 3 s of CPU in the BSDF tables; the signal comes 1 s in.
  const std::vector<std::string> args{kGrid.string(), "-o", pack().string(), "--levels", "2", "--bins", "8",
                                      "--samples", "16384", "--microfacets", "64", "--form-factor-rays", "16",
                                      "--shadow-rays", "1", "--threads", "2", "-q"};
  expect_clean_sigint(kBake, args, 1.0, kStopSeconds, "loom-bake", pack().string(), {{"grid.btfpack", previous}});
}

// ---------------------------------------------------------------------------
// SIGKILL and SIGINT mid-write.

// Kills loom-render while each of its outputs is half written: the final name
// holds the previous good file; only the temporary sibling is left, and it is
// not mistaken for output (it is removed by the documented cleanup).
TEST_F(CrashSafetyCli, SigkillMidWriteOfEachRenderOutputKeepsThePreviousFile) {
  render_good_outputs();
  for (const char* stalled : {"out.exr", "out.png", "out.json"}) {
    SCOPED_TRACE(stalled);
    Child c = start_stalled(kRender, tiny_render_args(), stalled);
    const std::vector<std::string> temps = temps_in(folder_);
    ASSERT_EQ(temps.size(), 1u);
    EXPECT_EQ(temps[0].rfind(std::string(".") + stalled + ".tmp-", 0), 0u) << temps[0];
    // "stalled mid-write: TEMP holds H of N bytes of FINAL": the temporary file is partial.
    unsigned long long held = 0, total = 0;
    const std::string err = read_text(c.err);
    const size_t at = err.find(" holds ");
    ASSERT_NE(at, std::string::npos) << err;
    ASSERT_EQ(std::sscanf(err.c_str() + at, " holds %llu of %llu", &held, &total), 2) << err;
    EXPECT_LT(held, total);
    EXPECT_EQ(fs::file_size(folder_ / temps[0]), held);
    ASSERT_EQ(::kill(c.pid, SIGKILL), 0);
    const std::optional<int> status = wait_for(c, kHangSeconds);
    ASSERT_TRUE(status && WIFSIGNALED(*status) && WTERMSIG(*status) == SIGKILL);
    EXPECT_EQ(read_text(folder_ / stalled), good_[stalled]) << stalled << " is not the previous good file";
    // Outputs written before the stalled one are complete new files.
    if (std::string(stalled) != "out.exr") {
      EXPECT_GT(fs::file_size(folder_ / "out.exr"), 0u);
    }
    // The cleanup of docs/crash-safety.md: remove `.*.tmp-??????` siblings.
    for (const std::string& t : temps_in(folder_)) fs::remove(folder_ / t);
    EXPECT_TRUE(temps_in(folder_).empty());
    for (const char* name : {"out.exr", "out.png", "out.json"}) good_[name] = read_text(folder_ / name);
  }
}

TEST_F(CrashSafetyCli, SigkillMidWriteOfAPackKeepsThePreviousPack) {
  const std::string previous = read_text(pack());
  std::vector<std::string> args{kGrid.string(), "-o", pack().string(), "--seed", "7"};
  for (const std::string& a : split(kTinyBake)) args.push_back(a);
  Child c = start_stalled(kBake, args, "grid.btfpack");
  ASSERT_EQ(temps_in(folder_).size(), 1u);
  ASSERT_EQ(::kill(c.pid, SIGKILL), 0);
  const std::optional<int> status = wait_for(c, kHangSeconds);
  ASSERT_TRUE(status && WIFSIGNALED(*status));
  EXPECT_EQ(read_text(pack()), previous);
  auto reader = PackReader::open(pack());
  ASSERT_TRUE(reader.is_ok()) << reader.message();
  EXPECT_TRUE(reader->verify().is_ok());
  // The leftover temporary file is no pack a reader accepts under its own name.
  const std::vector<std::string> temps = temps_in(folder_);
  ASSERT_EQ(temps.size(), 1u);
  EXPECT_EQ(temps[0].rfind(".grid.btfpack.tmp-", 0), 0u) << temps[0];
  EXPECT_FALSE(PackReader::open(folder_ / temps[0]).is_ok());
}

// SIGINT while an output is half written: the stop removes the temporary file.
TEST_F(CrashSafetyCli, SigintMidWriteRemovesTheTemporaryFile) {
  render_good_outputs();
  {
    Child c = start_stalled(kRender, tiny_render_args(), "out.exr");
    ASSERT_EQ(::kill(c.pid, SIGINT), 0);
    const std::string exr = (folder_ / "out.exr").string(), png = (folder_ / "out.png").string(),
                      json = (folder_ / "out.json").string();
    EXPECT_EQ(exit_code(wait_for(c, kHangSeconds)), 130);
    EXPECT_NE(read_text(c.err).find(fmt::format("loom-render: interrupted by SIGINT; nothing written to {}, {}, {}",
                                                exr, png, json)),
              std::string::npos)
        << read_text(c.err);
  }
  {
    // The EXR in place, the PNG half written: the message says which is which.
    Child c = start_stalled(kRender, tiny_render_args(), "out.png");
    ASSERT_EQ(::kill(c.pid, SIGINT), 0);
    EXPECT_EQ(exit_code(wait_for(c, kHangSeconds)), 130);
    EXPECT_NE(read_text(c.err).find(fmt::format("interrupted by SIGINT after writing {}; nothing written to {}, {}",
                                                (folder_ / "out.exr").string(), (folder_ / "out.png").string(),
                                                (folder_ / "out.json").string())),
              std::string::npos)
        << read_text(c.err);
    EXPECT_EQ(read_text(folder_ / "out.png"), good_["out.png"]);
    EXPECT_EQ(read_text(folder_ / "out.json"), good_["out.json"]);
  }
  EXPECT_TRUE(temps_in(folder_).empty());
  {
    const std::string previous = read_text(pack());
    std::vector<std::string> args{kGrid.string(), "-o", pack().string(), "--seed", "7"};
    for (const std::string& a : split(kTinyBake)) args.push_back(a);
    Child c = start_stalled(kBake, args, "grid.btfpack");
    ASSERT_EQ(::kill(c.pid, SIGINT), 0);
    EXPECT_EQ(exit_code(wait_for(c, kHangSeconds)), 130);
    EXPECT_NE(read_text(c.err).find("loom-bake: interrupted by SIGINT; nothing written to " + pack().string()),
              std::string::npos)
        << read_text(c.err);
    EXPECT_EQ(read_text(pack()), previous);
  }
  EXPECT_TRUE(temps_in(folder_).empty());
}

// ---------------------------------------------------------------------------
// Load.

// A scene of `count` textured quads side by side on the floor, quad k using
// texture "t<k>" whose pack is packs[k].
std::string many_textures_scene(const std::vector<fs::path>& packs) {
  std::string textures, objects;
  const int count = int(packs.size());
  for (int k = 0; k < count; ++k) {
    textures += fmt::format(R"({}"t{}": {{"pack": "{}"}})", k ? ", " : "", k, packs[size_t(k)].string());
    const float x0 = float(k % 20) / 20.0f, x1 = x0 + 0.05f;
    const int row = k / 20;  // 20 quads a row
    const float z0 = float(row) / 20.0f, z1 = z0 + 0.05f;
    objects += fmt::format(R"(, {{"type": "quad", "texture": "t{}", "vertices": [[{},0,{}],[{},0,{}],[{},0,{}],[{},0,{}]]}})",
                           k, x0, z0, x0, z1, x1, z1, x1, z0);
  }
  return fmt::format(R"({{
    "camera": {{"eye": [0.5, 0.5, 0.05], "look_at": [0.5, 0.3, 1], "fov_y_deg": 70, "width": 8, "height": 8}},
    "materials": {{"wall": {{"albedo": [0.6, 0.6, 0.6]}}, "lamp": {{"albedo": [0, 0, 0], "emission": [5, 5, 5]}}}},
    "textures": {{{}}},
    "objects": [
      {{"type": "quad", "material": "lamp", "vertices": [[0.4,0.99,0.4],[0.6,0.99,0.4],[0.6,0.99,0.6],[0.4,0.99,0.6]]}}{}
    ]}})", textures, objects);
}

struct LoadRun {
  int code = -1;
  uint64_t peak_rss = 0, mapped = 0, files = 0, tracers = 0;
  std::string err;
};

LoadRun render_many(const fs::path& folder, const std::string& tag, const std::vector<fs::path>& packs) {
  const fs::path scene = folder / (tag + ".json"), stats = folder / (tag + ".stats.json");
  write_text(scene, many_textures_scene(packs));
  LoadRun r;
  r.code = run_to_end(folder, tag, kRender,
                      {scene.string(), "-o", (folder / (tag + ".exr")).string(), "--stats", stats.string(), "--method",
                       "gather", "--spp", "1", "--clustering", "on", "--eps", "1", "--iterations", "1", "--threads",
                       "2", "-q"});
  r.err = read_text(folder / (tag + ".stderr"));
  if (r.code != 0) return r;
  const nlohmann::json j = nlohmann::json::parse(read_text(stats), nullptr, false);
  r.peak_rss = j["memory"]["peak_rss_bytes"].get<uint64_t>();
  r.mapped = j["memory"]["packs"]["mapped_bytes"].get<uint64_t>();
  r.files = j["memory"]["packs"]["files"].get<uint64_t>();
  r.tracers = j["memory"]["gather"]["micro_tracers"].get<uint64_t>();
  return r;
}

constexpr int kManyTextures = 300;

TEST_F(CrashSafetyCli, HundredsOfTexturesOfOnePackAndHundredsOfPacksRenderInBoundedMemory) {
  const uint64_t pack_bytes = fs::file_size(pack());
  std::vector<fs::path> same(kManyTextures, pack()), distinct;
  for (int k = 0; k < kManyTextures; ++k) {
    distinct.push_back(folder_ / fmt::format("copy{}.btfpack", k));
    fs::copy_file(pack(), distinct.back());
  }
  // One texture, one quad: the baseline of the process itself.
  const LoadRun one = render_many(folder_, "one", {pack()});
  ASSERT_EQ(one.code, 0) << one.err;
  const LoadRun shared = render_many(folder_, "shared", same);
  ASSERT_EQ(shared.code, 0) << shared.err;
  const LoadRun many = render_many(folder_, "many", distinct);
  ASSERT_EQ(many.code, 0) << many.err;

  // The same pack named 300 times is mapped (and its tracer built) once.
  EXPECT_EQ(shared.files, 1u);
  EXPECT_EQ(shared.mapped, pack_bytes);
  EXPECT_EQ(shared.tracers, 1u);
  EXPECT_EQ(many.files, uint64_t(kManyTextures));
  EXPECT_EQ(many.mapped, uint64_t(kManyTextures) * pack_bytes);
  EXPECT_EQ(many.tracers, uint64_t(kManyTextures));

  // Peak memory: the one-texture run's, plus what is mapped, plus bookkeeping:
  // per textured quad its radiosity node, radiances and cluster records (the
  // solver reports ~1.3 KiB a patch here) and its gathering record, well under
  // 8 KiB; per pack file its reader and its micro-geometry tracer (an Embree
  // scene of a few triangles), well under 64 KiB; plus 6 MiB for the variation of
  // the allocator's and TBB's arenas between runs. Mapping the shared pack once
  // per texture instead (300 readers and tracers) would exceed the first bound.
  std::printf("peak RSS: 1 texture %.1f MiB; %d textures of one pack %.1f MiB; %d packs %.1f MiB (%.1f MiB mapped)\n",
              double(one.peak_rss) / (1 << 20), kManyTextures, double(shared.peak_rss) / (1 << 20), kManyTextures,
              double(many.peak_rss) / (1 << 20), double(many.mapped) / (1 << 20));
  if (kSanitizedBuild)
    GTEST_SKIP() << "the peak-RSS bounds hold for uninstrumented builds: under ASan/TSan every allocation carries "
                    "shadow memory and freed blocks sit in a quarantine (the mapping counts above still hold)";
  constexpr uint64_t kPerTexture = 8 << 10, kPerPackFile = 64 << 10, kSlack = 6ull << 20;
  const uint64_t shared_bound = one.peak_rss + kManyTextures * kPerTexture + pack_bytes + kSlack;
  const uint64_t many_bound = one.peak_rss + many.mapped + kManyTextures * (kPerTexture + kPerPackFile) + kSlack;
  EXPECT_LT(shared.peak_rss, shared_bound);
  EXPECT_LT(many.peak_rss, many_bound);
}

// More textures than a radiosity node's 16-bit texture index holds is refused
// with one sentence, not wrapped around (all naming the one pack: cheap).
TEST_F(CrashSafetyCli, MoreTexturesThanRadiosityIndexesAreRefused) {
  const std::vector<fs::path> packs(32768, pack());
  write_text(folder_ / "huge.json", many_textures_scene(packs));
  const int code = run_to_end(folder_, "huge", kRender,
                              {(folder_ / "huge.json").string(), "-o", (folder_ / "huge.exr").string(), "--method",
                               "radiosity", "-q"});
  EXPECT_EQ(code, 1);
  EXPECT_NE(read_text(folder_ / "huge.stderr").find("defines 32768 textures, more than the 32767"), std::string::npos)
      << read_text(folder_ / "huge.stderr");
  EXPECT_FALSE(fs::exists(folder_ / "huge.exr"));
}

// Four bakes at once into one folder: two to their own names (seeds 1 and 2), two
// to the SAME name with those seeds. All succeed, no temporary file is left, and
// the shared name holds one complete pack: byte for byte one of the two bakes
// (a bake is deterministic for its seed).
TEST_F(CrashSafetyCli, ConcurrentBakesIntoOneFolderDoNotClobberEachOther) {
  const std::string options = "--levels 2 --bins 4 --samples 64 --bounces 4 --microfacets 64 --threads 1 -q";
  struct Job {
    std::string output;
    int seed;
  };
  const std::vector<Job> jobs{{"seed1.btfpack", 1}, {"seed2.btfpack", 2}, {"same.btfpack", 1}, {"same.btfpack", 2}};
  std::vector<Child> children;
  for (size_t k = 0; k < jobs.size(); ++k) {
    std::vector<std::string> args{kGrid.string(), "-o", (folder_ / jobs[k].output).string(), "--seed",
                                  std::to_string(jobs[k].seed)};
    for (const std::string& a : split(options)) args.push_back(a);
    children.push_back(start(folder_, fmt::format("bake{}", k), kBake, args));
  }
  for (size_t k = 0; k < children.size(); ++k)
    EXPECT_EQ(exit_code(wait_for(children[k], kHangSeconds)), 0) << read_text(children[k].err);
  EXPECT_TRUE(temps_in(folder_).empty()) << fmt::format("{}", fmt::join(temps_in(folder_), ", "));
  for (const char* name : {"seed1.btfpack", "seed2.btfpack", "same.btfpack"}) {
    auto reader = PackReader::open(folder_ / name);
    ASSERT_TRUE(reader.is_ok()) << reader.message();
    EXPECT_TRUE(reader->verify().is_ok()) << name;
  }
  const std::string same = read_text(folder_ / "same.btfpack");
  const std::string one = read_text(folder_ / "seed1.btfpack"), two = read_text(folder_ / "seed2.btfpack");
  EXPECT_NE(one, two) << "the seeds should give different packs";
  EXPECT_TRUE(same == one || same == two) << "same.btfpack is neither bake's pack";
}

}  // namespace
}  // namespace loom::render
