// loom::parallel_for: tbb::parallel_for that tells ThreadSanitizer about its
// fork and join. libtbb is not instrumented, so TSan cannot see that a task
// starts after the code before the call and ends before the code after it, and
// would report every read of the caller's data in a task as a race. Under TSan
// the caller releases a fork clock that each task acquires first, and each task
// releases its loop's join clock that the caller acquires once tbb::parallel_for
// returns; nothing is ordered between the tasks, so races between them are
// still reported. The fork clock is one for all loops (a task must acquire it
// before it can read which loop it belongs to), so a task is also ordered after
// the start of every loop begun before it: a race between two threads that
// start loops at the same time and the other loop's tasks can be missed. Without TSan these are plain calls to tbb::parallel_for. Use it for
// every parallel loop in Loom (docs/sanitizers.md).
#pragma once

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#if defined(__SANITIZE_THREAD__)
#define LOOM_TSAN 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define LOOM_TSAN 1
#endif
#endif

#if defined(LOOM_TSAN)
#include <sanitizer/tsan_interface.h>  // __tsan_acquire, __tsan_release
#endif

namespace loom {
namespace detail {

#if defined(LOOM_TSAN)
// The clock every loop's caller releases before its loop and every task
// acquires before it reads anything of its loop's (its closure included).
inline char g_tsan_fork = 0;
#endif

// The fork and join edges of one parallel loop (nothing without TSan).
class ForkJoin {
 public:
#if defined(LOOM_TSAN)
  ForkJoin() { __tsan_release(&g_tsan_fork); }
  static void task_begins() { __tsan_acquire(&g_tsan_fork); }
  void task_ends() const { __tsan_release(const_cast<char*>(&join_)); }
  void joined() { __tsan_acquire(&join_); }

 private:
  char join_ = 0;
#else
  static void task_begins() {}
  void task_ends() const {}
  void joined() {}
#endif
};

}  // namespace detail

// tbb::parallel_for(range, body).
template <typename Range, typename Body>
void parallel_for(const Range& range, const Body& body) {
  detail::ForkJoin edges;
  tbb::parallel_for(range, [&](const Range& sub) {
    detail::ForkJoin::task_begins();
    body(sub);
    edges.task_ends();
  });
  edges.joined();
}

// tbb::parallel_for(first, last, body): body(i) for i in [first, last).
template <typename Index, typename Body>
void parallel_for(Index first, Index last, const Body& body) {
  detail::ForkJoin edges;
  tbb::parallel_for(first, last, [&](Index i) {
    detail::ForkJoin::task_begins();
    body(i);
    edges.task_ends();
  });
  edges.joined();
}

}  // namespace loom
