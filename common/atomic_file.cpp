#include "common/atomic_file.h"

#include "common/interrupt.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <thread>
#include <fstream>
#include <sstream>

namespace loom {

Result<AtomicFile> AtomicFile::create(const std::filesystem::path& final_path) {
  AtomicFile f;
  f.final_path_ = final_path;
  std::filesystem::path dir = final_path.parent_path();
  if (dir.empty()) dir = ".";
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec))
    return error("{}: cannot write: folder {} does not exist", final_path.string(), dir.string());
  // Built piecewise: GCC 12 warns falsely (-Wrestrict) on a chained operator+ here.
  std::string name = ".";
  name += final_path.filename().string();
  name += kTempInfix;
  name += "XXXXXX";
  std::string pattern = (dir / name).string();
  const int fd = ::mkstemp(pattern.data());
  if (fd < 0)
    return error("{}: cannot create a temporary file: {}", final_path.string(), std::strerror(errno));
  ::fchmod(fd, 0644);
  f.temp_path_ = pattern;
  f.file_ = ::fdopen(fd, "wb");
  if (!f.file_) {
    ::close(fd);
    std::filesystem::remove(f.temp_path_, ec);
    return error("{}: cannot open a temporary file: {}", final_path.string(), std::strerror(errno));
  }
  return f;
}

AtomicFile::AtomicFile(AtomicFile&& other) noexcept { *this = std::move(other); }

AtomicFile& AtomicFile::operator=(AtomicFile&& other) noexcept {
  if (this != &other) {
    discard();
    final_path_ = std::move(other.final_path_);
    temp_path_ = std::move(other.temp_path_);
    file_ = other.file_;
    committed_ = other.committed_;
    other.file_ = nullptr;
    other.temp_path_.clear();
    other.committed_ = false;
  }
  return *this;
}

AtomicFile::~AtomicFile() { discard(); }

void AtomicFile::discard() {
  if (file_) {
    std::fclose(file_);
    file_ = nullptr;
  }
  if (!committed_ && !temp_path_.empty()) {
    std::error_code ec;
    std::filesystem::remove(temp_path_, ec);
  }
  temp_path_.clear();
}

Status AtomicFile::write(std::span<const std::byte> bytes) {
  if (!file_) return error("{}: write after close", final_path_.string());
  if (!bytes.empty() && std::fwrite(bytes.data(), 1, bytes.size(), file_) != bytes.size())
    return error("{}: write failed: {}", final_path_.string(), std::strerror(errno));
  return Status::ok();
}

Status AtomicFile::write(std::string_view text) {
  return write(std::as_bytes(std::span<const char>(text.data(), text.size())));
}

// The test hook (see the header): a kill or a stop while the temporary file
// holds half of what it would.
Status AtomicFile::stall_for_test() {
  std::fflush(file_);
  std::error_code ec;
  const auto size = std::filesystem::file_size(temp_path_, ec);
  const auto half = ec ? 0 : size / 2;
  if (::ftruncate(::fileno(file_), off_t(half)) != 0)
    return error("{}: test stall: cannot cut the temporary file", final_path_.string());
  std::fprintf(stderr, "stalled mid-write: %s holds %llu of %llu bytes of %s\n", temp_path_.c_str(),
               static_cast<unsigned long long>(half), static_cast<unsigned long long>(size), final_path_.c_str());
  std::fflush(stderr);
  for (int waited_ms = 0; waited_ms < 60000; waited_ms += 5) {
    if (interrupted()) return interrupted_status();
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return error("{}: test stall (LOOM_TEST_STALL_WRITE) timed out", final_path_.string());
}

Status AtomicFile::commit() {
  if (committed_) return Status::ok();
  if (const char* stall = std::getenv("LOOM_TEST_STALL_WRITE");
      stall && *stall && file_ && final_path_.filename().string().find(stall) != std::string::npos)
    return stall_for_test();
  if (file_) {
    const bool flushed = std::fflush(file_) == 0 && ::fsync(::fileno(file_)) == 0;
    const bool closed = std::fclose(file_) == 0;
    file_ = nullptr;
    if (!flushed || !closed)
      return error("{}: cannot finish writing: {}", final_path_.string(), std::strerror(errno));
  }
  if (::rename(temp_path_.c_str(), final_path_.c_str()) != 0)
    return error("{}: cannot move the finished file into place: {}", final_path_.string(),
                 std::strerror(errno));
  committed_ = true;
  return Status::ok();
}

Status write_file_atomic(const std::filesystem::path& path, std::string_view text) {
  auto file = AtomicFile::create(path);
  if (!file) return file.status();
  LOOM_RETURN_IF_ERROR(file->write(text));
  return file->commit();
}

Result<std::string> read_file(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return error("{}: no such file", path.string());
  if (std::filesystem::is_directory(path, ec)) return error("{}: is a folder, not a file", path.string());
  std::ifstream in(path, std::ios::binary);
  if (!in) return error("{}: cannot open for reading: {}", path.string(), std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return error("{}: read failed", path.string());
  return ss.str();
}

}  // namespace loom
