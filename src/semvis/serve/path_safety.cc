#include "semvis/serve/path_safety.h"

#include <system_error>

namespace semvis {
namespace {

// Refuses the spellings that could escape before anything touches the file system.
bool PlainRelative(std::string_view relative) {
  if (relative.empty() || relative.front() == '/') return false;
  if (relative.find('\\') != std::string_view::npos || relative.find('\0') != std::string_view::npos) return false;
  std::size_t start = 0;
  while (start <= relative.size()) {
    const std::size_t end = std::min(relative.find('/', start), relative.size());
    if (relative.substr(start, end - start) == "..") return false;
    start = end + 1;
  }
  return true;
}

bool Inside(const std::filesystem::path& root, const std::filesystem::path& path) {
  auto r = root.begin(), p = path.begin();
  for (; r != root.end(); ++r, ++p) {
    if (p == path.end() || *r != *p) return false;
  }
  return true;
}

}  // namespace

std::optional<std::filesystem::path> ResolveUnder(const std::filesystem::path& root, std::string_view relative) {
  if (!PlainRelative(relative)) return std::nullopt;
  std::error_code error;
  const std::filesystem::path canonical_root = std::filesystem::canonical(root, error);
  if (error) return std::nullopt;
  // weakly_canonical follows every symlink of the existing prefix, so a link to /etc lands there.
  const std::filesystem::path resolved =
      std::filesystem::weakly_canonical(canonical_root / std::filesystem::path(relative), error);
  if (error || !Inside(canonical_root, resolved)) return std::nullopt;
  return resolved;
}

}  // namespace semvis
