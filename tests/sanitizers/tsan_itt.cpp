// loom_tsan_itt: tells ThreadSanitizer what oneTBB synchronises (tsan preset only).
//
// Debian's libtbb is not instrumented, so TSan cannot see a task handed from one
// thread to another, nor the end of a parallel loop: it reported the caller's
// data read in a task, and TBB's task-tree counters on the caller's stack reused
// after the loop, as races. oneTBB announces those hand-offs to analysis tools
// through Intel's ITT API, the way Intel Inspector sees them: libtbb itself and,
// with TBB_USE_PROFILING_TOOLS=2 (set by the tsan preset), its header templates'
// spawn, fold and wait call __itt_sync_releasing(p) where a thread publishes work
// or completion and __itt_sync_acquired(p) where another takes it. libtbb's ITT loader dlopen()s the collector named by
// INTEL_LIBITTNOTIFY64 and binds these by name; this library is that collector,
// and each notification becomes __tsan_release(p) / __tsan_acquire(p). With
// TBB_USE_ASSERT=1 the wait ends with an acquire load of its counter, which
// orders the last task's final decrement too. Races between tasks are still
// reported: only the edges TBB really creates are added.
//
// Every program of the tsan tree links this library; its constructor sets the
// two variables (unless already set) before TBB starts, so the programs and the
// tests need nothing in their environment. Not instrumented itself; the
// __tsan_* functions come from the TSan runtime of the program that loads it.
#include <dlfcn.h>

#include <cstdlib>

extern "C" {
void __tsan_acquire(void* addr);
void __tsan_release(void* addr);

// ITT's loader reads a collector as version 1 (bind each function by name) when
// it exports __itt_api_version.
__attribute__((visibility("default"))) const char* __itt_api_version() { return "loom-tsan-itt 1"; }
__attribute__((visibility("default"))) void __itt_sync_acquired(void* addr) { __tsan_acquire(addr); }
__attribute__((visibility("default"))) void __itt_sync_releasing(void* addr) { __tsan_release(addr); }
}

namespace {

__attribute__((constructor)) void name_this_collector() {
  Dl_info self{};
  if (dladdr(reinterpret_cast<void*>(&__itt_sync_acquired), &self) == 0 || self.dli_fname == nullptr) return;
  setenv("INTEL_LIBITTNOTIFY64", self.dli_fname, 0);
  // ITT binds only the groups named here; the collector implements "sync".
  setenv("INTEL_ITTNOTIFY_GROUPS", "sync", 0);
}

}  // namespace
