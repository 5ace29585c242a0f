// Expected failures as values.
//
// A bad file, a corrupt pack or an absurd option is not a bug: it is reported as a
// Status carrying one sentence that names the file and what is wrong, and the
// program's main turns it into a message on stderr and a non-zero exit. Bugs are
// LOOM_CHECKs (see check.h), which abort.
#pragma once

#include <optional>
#include <string>
#include <utility>
#include <variant>

#include <fmt/format.h>

namespace loom {

// Success, or one human-readable sentence explaining a failure.
class [[nodiscard]] Status {
 public:
  Status() = default;
  static Status ok() { return Status(); }
  static Status error(std::string message) {
    Status s;
    s.message_ = std::move(message);
    return s;
  }
  bool is_ok() const { return !message_.has_value(); }
  explicit operator bool() const { return is_ok(); }
  // The failure's sentence; empty for success.
  const std::string& message() const {
    static const std::string kEmpty;
    return message_ ? *message_ : kEmpty;
  }

 private:
  std::optional<std::string> message_;
};

// Formats an error Status: `return error("{}: truncated at byte {}", path, n);`
template <typename... Args>
Status error(fmt::format_string<Args...> format, Args&&... args) {
  return Status::error(fmt::format(format, std::forward<Args>(args)...));
}

// A value, or the Status saying why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : data_(std::move(value)) {}  // NOLINT(google-explicit-constructor)
  Result(Status status) : data_(std::move(status)) {  // NOLINT(google-explicit-constructor)
    if (std::get<Status>(data_).is_ok())
      data_ = Status::error("internal error: a Result was built from a success Status");
  }

  bool is_ok() const { return std::holds_alternative<T>(data_); }
  explicit operator bool() const { return is_ok(); }

  const Status& status() const {
    static const Status kOk;
    return is_ok() ? kOk : std::get<Status>(data_);
  }
  const std::string& message() const { return status().message(); }

  T& value() & { return std::get<T>(data_); }
  const T& value() const& { return std::get<T>(data_); }
  T&& value() && { return std::get<T>(std::move(data_)); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

 private:
  std::variant<T, Status> data_;
};

inline const Status& status_of(const Status& s) { return s; }
template <typename T>
const Status& status_of(const Result<T>& r) { return r.status(); }

}  // namespace loom

// Propagates a failed Status/Result from the enclosing function.
#define LOOM_RETURN_IF_ERROR(expr)                   \
  do {                                               \
    if (auto loom_status_ = (expr); !loom_status_) { \
      return ::loom::status_of(loom_status_);          \
    }                                                \
  } while (0)
