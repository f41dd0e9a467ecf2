#include "semvis/core/check.h"

#include <cstring>

namespace semvis {

const char* WithoutLocation(const char* what) {
  if (std::strncmp(what, "semvis/", 7) != 0) return what;
  const char* colon = std::strstr(what, ".cc:");
  if (!colon) colon = std::strstr(what, ".h:");
  if (!colon) return what;
  const char* rest = std::strstr(colon, ": ");
  return rest ? rest + 2 : what;
}

namespace internal {
namespace {

std::string Where(const char* file, int line, const std::string& message) {
  // Keep the path from "semvis/" on, so messages do not leak build-machine paths.
  const char* tail = std::strstr(file, "semvis/");
  return std::string(tail ? tail : file) + ":" + std::to_string(line) + ": " + message;
}

}  // namespace

void ThrowInvalidArgument(const char* file, int line, const std::string& message) {
  throw InvalidArgument(Where(file, line, message));
}

void ThrowIoError(const char* file, int line, const std::string& message) {
  throw IoError(Where(file, line, message));
}

void ThrowRuntimeError(const char* file, int line, const std::string& message) {
  throw RuntimeError(Where(file, line, message));
}

}  // namespace internal
}  // namespace semvis
