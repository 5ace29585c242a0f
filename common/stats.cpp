#include "common/stats.h"

#include <sys/resource.h>
#include <unistd.h>

#include <fstream>

#include <fmt/format.h>

#include "common/atomic_file.h"
#include "common/check.h"

namespace loom {
namespace {

// The node for a '/'-separated key, creating objects on the way. A key with an
// empty part, or one that goes through a value that is not an object, is a bug
// in the caller (keys are literals in the code).
nlohmann::json& node_at(nlohmann::json& root, const std::string& key) {
  nlohmann::json* node = &root;
  size_t begin = 0;
  while (true) {
    const size_t slash = key.find('/', begin);
    const std::string part =
        key.substr(begin, slash == std::string::npos ? std::string::npos : slash - begin);
    if (part.empty())
      detail::check_failed(__FILE__, __LINE__, fmt::format("stats key '{}' has an empty part", key));
    if (!node->is_object() && !node->is_null())
      detail::check_failed(__FILE__, __LINE__,
                           fmt::format("stats key '{}': '{}' is under a value that is not an object",
                                       key, part));
    node = &(*node)[part];
    if (slash == std::string::npos) return *node;
    begin = slash + 1;
  }
}

}  // namespace

void Stats::set(const std::string& key, nlohmann::json value) { node_at(root_, key) = std::move(value); }

void Stats::add(const std::string& key, double amount) {
  nlohmann::json& node = node_at(root_, key);
  if (node.is_null()) {
    node = amount;
    return;
  }
  if (!node.is_number())
    detail::check_failed(__FILE__, __LINE__,
                         fmt::format("stats key '{}' holds {}, not a number", key, node.dump()));
  node = node.get<double>() + amount;
}

Status Stats::write(const std::filesystem::path& path) const {
  // Invalid UTF-8 in a string (a file name, say) is replaced rather than thrown.
  std::string text = root_.dump(2, ' ', false, nlohmann::json::error_handler_t::replace);
  text += '\n';
  return write_file_atomic(path, text);
}

uint64_t peak_resident_bytes() {
  rusage usage{};
  if (::getrusage(RUSAGE_SELF, &usage) != 0 || usage.ru_maxrss < 0) return 0;
  return static_cast<uint64_t>(usage.ru_maxrss) * 1024;  // Linux reports KiB
}

uint64_t physical_memory_bytes() {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page_bytes = ::sysconf(_SC_PAGESIZE);
  return pages > 0 && page_bytes > 0 ? uint64_t(pages) * uint64_t(page_bytes) : 0;
}

uint64_t memory_budget_bytes(uint64_t cap) {
  const uint64_t physical = physical_memory_bytes();
  return physical > 0 && physical < cap ? physical : cap;
}

uint64_t current_resident_bytes() {
  std::ifstream statm("/proc/self/statm");
  uint64_t size_pages = 0, resident_pages = 0;
  if (!(statm >> size_pages >> resident_pages)) return 0;
  const long page_bytes = ::sysconf(_SC_PAGESIZE);
  return page_bytes > 0 ? resident_pages * static_cast<uint64_t>(page_bytes) : 0;
}

}  // namespace loom
