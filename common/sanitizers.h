// Which sanitizer this translation unit is compiled with (the asan and tsan
// presets, docs/sanitizers.md): LOOM_ASAN and LOOM_TSAN are defined to 1 under
// AddressSanitizer and ThreadSanitizer (gcc's __SANITIZE_*__ or clang's
// __has_feature), and left undefined otherwise.
#pragma once

#if defined(__SANITIZE_ADDRESS__)
#define LOOM_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define LOOM_ASAN 1
#endif
#endif

#if defined(__SANITIZE_THREAD__)
#define LOOM_TSAN 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define LOOM_TSAN 1
#endif
#endif
