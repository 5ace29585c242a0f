// Shared by the fuzz targets: the readers under test take file paths (packs
// are memory-mapped, OBJ files name their MTL), so each input is written to a
// file in a folder of this process's own first.
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

namespace loom::fuzz {

// /tmp/loom_fuzz_<pid>/, created on first use and removed at exit.
inline const std::filesystem::path& process_dir() {
  struct Dir {
    std::filesystem::path path;
    Dir() : path(std::filesystem::temp_directory_path() / ("loom_fuzz_" + std::to_string(::getpid()))) {
      std::error_code ec;
      std::filesystem::create_directories(path, ec);
    }
    ~Dir() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  };
  static const Dir dir;
  return dir.path;
}

// Writes `size` bytes to process_dir()/name (replacing it) and returns the path.
inline std::string write_input(const void* data, size_t size, const char* name) {
  std::string path = (process_dir() / name).string();
  if (FILE* f = std::fopen(path.c_str(), "wb")) {
    if (size > 0) std::fwrite(data, 1, size, f);
    std::fclose(f);
  }
  return path;
}

}  // namespace loom::fuzz
