// Crash-safe output files.
//
// Every file Loom writes (pack, EXR, PNG, stats, CSV) goes to a temporary file in
// the same folder and is renamed over the final name only once complete, so a
// crash or a kill never leaves a half-written file under the final name, and a
// previous good file stays intact until the new one replaces it.
//
// The temporary file is `.NAME.tmp-XXXXXX` (a dot, the final name, a random
// suffix) in the final file's folder: hidden, never matching the final name or
// its extension. A SIGKILL or a power loss can leave one behind; nothing reads it
// and it is safe to delete (see docs/crash-safety.md).
//
// Test hook: when LOOM_TEST_STALL_WRITE is set and the final file name contains
// its value, commit() cuts the temporary file to half its bytes, says
// "stalled mid-write: ..." on stderr, and waits (at most 60 s) to be killed or
// interrupted; it never commits. The crash-safety tests kill a program there.
#pragma once

#include <cstdio>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>

#include "common/status.h"

namespace loom {

class AtomicFile {
 public:
  // Creates a unique temporary file beside `final_path`.
  static Result<AtomicFile> create(const std::filesystem::path& final_path);

  AtomicFile(AtomicFile&& other) noexcept;
  AtomicFile& operator=(AtomicFile&& other) noexcept;
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  // Removes the temporary file unless commit() succeeded.
  ~AtomicFile();

  // The temporary file's path, for libraries that want a file name (OpenEXR, stb).
  const std::filesystem::path& temp_path() const { return temp_path_; }
  const std::filesystem::path& final_path() const { return final_path_; }
  // An open stdio stream on the temporary file (binary).
  std::FILE* stream() { return file_; }

  Status write(std::span<const std::byte> bytes);
  Status write(std::string_view text);

  // Flushes, fsyncs and renames the temporary file over the final path.
  Status commit();

  // The prefix and infix of every temporary file name: `.` + final name +
  // kTempInfix + 6 random characters.
  static constexpr const char* kTempInfix = ".tmp-";

 private:
  AtomicFile() = default;
  void discard();
  Status stall_for_test();
  std::filesystem::path final_path_;
  std::filesystem::path temp_path_;
  std::FILE* file_ = nullptr;
  bool committed_ = false;
};

// Writes a whole text file atomically.
Status write_file_atomic(const std::filesystem::path& path, std::string_view text);

// Reads a whole file; an error names the file.
Result<std::string> read_file(const std::filesystem::path& path);

}  // namespace loom
