#include "common/progress.h"

#include <algorithm>
#include <cstdio>

#include <fmt/format.h>

namespace loom {
namespace {
constexpr int64_t kRedrawMs = 100;  // at most ~10 redraws a second
constexpr int kBarWidth = 30;
}  // namespace

Progress::Progress(std::string label, uint64_t total)
    : Progress(std::move(label), total, stderr_is_terminal()) {}

Progress::Progress(std::string label, uint64_t total, bool enabled)
    : label_(std::move(label)), total_(total), enabled_(enabled) {}

Progress::~Progress() { finish(); }

void Progress::advance(uint64_t units) {
  done_.fetch_add(units, std::memory_order_relaxed);
  if (!enabled_) return;
  const auto now_ms = static_cast<int64_t>(timer_.seconds() * 1000.0);
  if (now_ms - last_draw_ms_.load(std::memory_order_relaxed) < kRedrawMs) return;
  // Workers never wait: whoever holds the lock is drawing already.
  std::unique_lock lock(draw_mutex_, std::try_to_lock);
  if (!lock.owns_lock() || finished_) return;
  if (now_ms - last_draw_ms_.load(std::memory_order_relaxed) < kRedrawMs) return;
  last_draw_ms_.store(now_ms, std::memory_order_relaxed);
  draw(done(), false);
}

void Progress::finish() {
  std::lock_guard lock(draw_mutex_);
  if (finished_) return;
  finished_ = true;
  if (enabled_) draw(done(), true);
}

// Called with draw_mutex_ held.
void Progress::draw(uint64_t done, bool final_line) {
  const double fraction =
      total_ == 0 ? 1.0 : std::min(1.0, static_cast<double>(done) / static_cast<double>(total_));
  const int filled = std::clamp(static_cast<int>(fraction * kBarWidth), 0, kBarWidth);
  const std::string bar = std::string(size_t(filled), '#') + std::string(size_t(kBarWidth - filled), '.');
  const int percent = static_cast<int>(fraction * 100.0);
  const double elapsed_s = timer_.seconds();
  std::string line = fmt::format("\r{} [{}] {:3d}% {:.1f}s", label_, bar, percent, elapsed_s);
  if (!final_line) {
    if (fraction > 0 && fraction < 1)
      line += fmt::format(" eta {:.1f}s", elapsed_s * (1.0 - fraction) / fraction);
    else
      line += " eta ?";
  }
  line += "      ";  // covers the tail of a longer previous line
  if (final_line) line += '\n';
  std::fwrite(line.data(), 1, line.size(), stderr);
  std::fflush(stderr);
}

}  // namespace loom
