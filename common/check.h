// Checks for bugs (not for bad input: that is a Status, see status.h).
//
// A failed check prints the expression, both values where there are two, and the
// source location, then aborts. Checks stay on in Release builds: they guard
// invariants whose violation would otherwise read out of bounds.
#pragma once

#include <cstdio>
#include <cstdlib>

#include <fmt/format.h>

namespace loom::detail {
[[noreturn]] inline void check_failed(const char* file, int line, const std::string& what) {
  std::fprintf(stderr, "%s:%d: internal check failed: %s\n", file, line, what.c_str());
  std::fflush(stderr);
  std::abort();
}
}  // namespace loom::detail

#define LOOM_CHECK(cond)                                                   \
  do {                                                                     \
    if (!(cond)) ::loom::detail::check_failed(__FILE__, __LINE__, #cond);  \
  } while (0)

#define LOOM_CHECK_OP(a, op, b)                                                          \
  do {                                                                                   \
    const auto& loom_a_ = (a);                                                           \
    const auto& loom_b_ = (b);                                                           \
    if (!(loom_a_ op loom_b_))                                                           \
      ::loom::detail::check_failed(__FILE__, __LINE__,                                   \
                                   fmt::format("{} {} {} ({} vs {})", #a, #op, #b,       \
                                               loom_a_, loom_b_));                       \
  } while (0)

#define LOOM_CHECK_EQ(a, b) LOOM_CHECK_OP(a, ==, b)
#define LOOM_CHECK_NE(a, b) LOOM_CHECK_OP(a, !=, b)
#define LOOM_CHECK_LT(a, b) LOOM_CHECK_OP(a, <, b)
#define LOOM_CHECK_LE(a, b) LOOM_CHECK_OP(a, <=, b)
#define LOOM_CHECK_GT(a, b) LOOM_CHECK_OP(a, >, b)
#define LOOM_CHECK_GE(a, b) LOOM_CHECK_OP(a, >=, b)
