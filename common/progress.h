// A progress bar on stderr when it is a terminal, silent otherwise (pipelines
// and CI logs get no control characters). Thread-safe: workers call advance().
#pragma once

#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>

#include <unistd.h>

#include "common/stats.h"

namespace loom {

class Progress {
 public:
  // `total` units of work; `label` is shown before the bar. `enabled` forces it
  // on or off; by default it is on exactly when stderr is a terminal.
  Progress(std::string label, uint64_t total);
  Progress(std::string label, uint64_t total, bool enabled);
  ~Progress();  // finishes the line
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // Whether stderr is a terminal (where a bar is drawn by default).
  static bool stderr_is_terminal() { return ::isatty(STDERR_FILENO) != 0; }

  void advance(uint64_t units = 1);
  void finish();
  uint64_t done() const { return done_.load(std::memory_order_relaxed); }
  bool enabled() const { return enabled_; }

 private:
  void draw(uint64_t done, bool final_line);
  std::string label_;
  uint64_t total_;
  bool enabled_;
  bool finished_ = false;
  std::atomic<uint64_t> done_{0};
  std::atomic<int64_t> last_draw_ms_{-1000000};
  std::mutex draw_mutex_;
  Timer timer_;
};

}  // namespace loom
