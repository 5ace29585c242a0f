// tsan_canary: shows that the tsan tree reports a real race between TBB tasks and
// no false one (tests/sanitizers/CMakeLists.txt runs both modes under ctest).
//   tsan_canary clean  the caller fills a vector, tasks update disjoint elements,
//                      the caller reuses its stack and reads the vector back; also
//                      inside an explicit arena and with nested loops. No report.
//   tsan_canary race   two tasks that run at once add into one counter without a
//                      lock: TSan must report a data race (and so exit non-zero).
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <thread>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

namespace {

// Writes over the stack that the last loop's task tree used.
__attribute__((noinline)) long scribble_stack() {
  volatile char block[16384];
  for (size_t i = 0; i < sizeof(block); ++i) block[i] = char(i);
  return block[100];
}

long clean_loops() {
  long total = 0;
  for (int round = 0; round < 100; ++round) {
    std::vector<long> values(4096, round);
    tbb::parallel_for(size_t{0}, values.size(), [&](size_t i) { values[i] += long(i % 7); });
    total += scribble_stack();
    for (long v : values) total += v;
  }
  tbb::task_arena arena(2);
  arena.execute([&] {
    std::vector<std::vector<long>> rows(64, std::vector<long>(256, 1));
    tbb::parallel_for(tbb::blocked_range<size_t>(0, rows.size()), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t row = r.begin(); row != r.end(); ++row)
        tbb::parallel_for(size_t{0}, rows[row].size(), [&](size_t i) { rows[row][i] *= long(row + 1); });
    });
    total += scribble_stack();
    for (const auto& row : rows)
      for (long v : row) total += v;
  });
  return total;
}

// One unsynchronized read-modify-write, kept out of line so that the compiler
// cannot fold a loop of them into one.
__attribute__((noinline)) void bump(long& value, long by) { value += by; }

// Two tasks, each waiting (up to 30 s) until both have started, so that two
// threads really run them at once whatever the machine's load (a loop of many
// small tasks ran on one thread under a loaded ctest, and nothing raced). The
// wait uses relaxed atomics, which order nothing for TSan.
long racy_loop() {
  long shared = 0;
  std::atomic<int> started{0};
  tbb::parallel_for(
      tbb::blocked_range<int>(0, 2, 1),
      [&](const tbb::blocked_range<int>& r) {
        started.fetch_add(1, std::memory_order_relaxed);
        const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(30);
        while (started.load(std::memory_order_relaxed) < 2 && std::chrono::steady_clock::now() < give_up)
          std::this_thread::yield();
        for (int i = 0; i < 1000; ++i) bump(shared, long(r.size()));  // the planted race
      },
      tbb::simple_partitioner());
  return shared;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 2 && std::strcmp(argv[1], "clean") == 0) {
    std::printf("clean loops: %ld\n", clean_loops());
    return 0;
  }
  if (argc == 2 && std::strcmp(argv[1], "race") == 0) {
    // Up to 50 rounds: on this project's 2-core machines TSan missed the
    // race between the two tasks in about half of the single runs (a lost
    // update showed they did overlap); the first report ends the program.
    long total = 0;
    for (int round = 0; round < 50; ++round) total += racy_loop();
    std::printf("racy loops: %ld\n", total);
    return 0;
  }
  std::fprintf(stderr, "usage: tsan_canary clean|race\n");
  return 2;
}
