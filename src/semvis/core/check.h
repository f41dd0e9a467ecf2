// Errors and checks at library boundaries (STYLE.md, Errors).
//
// Caller mistakes throw semvis::InvalidArgument; unreadable or unwritable files throw
// semvis::IoError; failures of a computation that the caller could not have foreseen
// throw semvis::RuntimeError. All carry "file:line: message". Expected outcomes (tracking
// lost, not converged) are values in a Result, never exceptions.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace semvis {

class InvalidArgument : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

class IoError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class RuntimeError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The message of a semvis exception without its "semvis/x.cc:NN: " prefix (for people: one
// line naming the input and the problem); other messages unchanged. Points into `what`.
const char* WithoutLocation(const char* what);

namespace internal {

[[noreturn]] void ThrowInvalidArgument(const char* file, int line, const std::string& message);
[[noreturn]] void ThrowIoError(const char* file, int line, const std::string& message);
[[noreturn]] void ThrowRuntimeError(const char* file, int line, const std::string& message);

// Builds the message with operator<< only when a check fails.
class MessageBuilder {
 public:
  template <typename T>
  MessageBuilder& operator<<(const T& value) {
    stream_ << value;
    return *this;
  }
  std::string str() const { return stream_.str(); }

 private:
  std::ostringstream stream_;
};

}  // namespace internal
}  // namespace semvis

// SEMVIS_CHECK(x > 0, "x must be positive, got " << x);
#define SEMVIS_CHECK(condition, message)                                                  \
  do {                                                                                    \
    if (!(condition)) {                                                                   \
      ::semvis::internal::ThrowInvalidArgument(                                           \
          __FILE__, __LINE__, (::semvis::internal::MessageBuilder() << message).str());   \
    }                                                                                     \
  } while (false)

#define SEMVIS_CHECK_IO(condition, message)                                               \
  do {                                                                                    \
    if (!(condition)) {                                                                   \
      ::semvis::internal::ThrowIoError(                                                   \
          __FILE__, __LINE__, (::semvis::internal::MessageBuilder() << message).str());   \
    }                                                                                     \
  } while (false)

#define SEMVIS_CHECK_RUNTIME(condition, message)                                          \
  do {                                                                                    \
    if (!(condition)) {                                                                   \
      ::semvis::internal::ThrowRuntimeError(                                              \
          __FILE__, __LINE__, (::semvis::internal::MessageBuilder() << message).str());   \
    }                                                                                     \
  } while (false)
