#include "common/interrupt.h"

#include <atomic>
#include <csignal>

#include <unistd.h>

namespace loom {
namespace {

std::atomic<int> g_signal{0};
static_assert(std::atomic<int>::is_always_lock_free, "the signal handler needs a lock-free flag");

extern "C" void on_stop_signal(int signal_number) {
  int expected = 0;
  if (!g_signal.compare_exchange_strong(expected, signal_number)) {
    // A second signal: the first stop is taking too long. Async-signal-safe only.
    static const char kMessage[] = "interrupted again: stopping at once\n";
    [[maybe_unused]] const ssize_t n = ::write(STDERR_FILENO, kMessage, sizeof(kMessage) - 1);
    ::_exit(128 + signal_number);
  }
}

}  // namespace

void install_interrupt_handlers() {
  struct sigaction action = {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = 0;  // no SA_RESTART: blocking reads return EINTR
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

bool interrupted() { return g_signal.load(std::memory_order_relaxed) != 0; }

int interrupt_signal() { return g_signal.load(std::memory_order_relaxed); }

void request_interrupt(int signal_number) {
  int expected = 0;
  g_signal.compare_exchange_strong(expected, signal_number);
}

void clear_interrupt() { g_signal.store(0, std::memory_order_relaxed); }

Status interrupted_status() {
  const int s = interrupt_signal();
  return Status::error(s == SIGTERM ? "interrupted by SIGTERM" : "interrupted by SIGINT");
}

namespace {
std::string joined(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}
}  // namespace

std::string interrupted_message(const std::vector<std::string>& written, const std::vector<std::string>& not_written) {
  std::string message = interrupted_status().message();
  if (!written.empty()) message += " after writing " + joined(written);
  if (!not_written.empty()) message += "; nothing written to " + joined(not_written);
  return message;
}

int interrupted_exit_code() {
  const int s = interrupt_signal();
  return 128 + (s != 0 ? s : SIGINT);
}

}  // namespace loom
