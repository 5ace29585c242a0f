// Shared by the libFuzzer targets: the readers under test take file paths
// (packs are memory-mapped), so each input is written to a file of this
// process's own first.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

namespace loom::fuzz {

// Writes `data` to /tmp/loom_fuzz_<pid><suffix> (replacing it) and returns the path.
inline std::string write_input(const uint8_t* data, size_t size, const char* suffix) {
  static const std::string base = "/tmp/loom_fuzz_" + std::to_string(::getpid());
  std::string path = base + suffix;
  if (FILE* f = std::fopen(path.c_str(), "wb")) {
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  return path;
}

}  // namespace loom::fuzz
