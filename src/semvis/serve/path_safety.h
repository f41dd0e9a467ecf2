// Request paths resolved inside a served folder. A path that would leave the folder is refused,
// whatever its spelling: `..` segments, an absolute path, a backslash or NUL, or a symlink
// (anywhere along it) that points outside. The folder itself is canonicalised, so a root given
// through a symlink is fine. The caller decodes percent-encoding first (httplib does): a
// still-encoded "%2e%2e" is then an ordinary name, which cannot leave the folder.
#pragma once

#include <filesystem>
#include <optional>
#include <string_view>

namespace semvis {

// The canonical path of `relative` under `root` (which must exist), or std::nullopt when it is
// empty, absolute, has a `..` segment, a backslash or NUL, or resolves outside `root`. The path
// need not exist (a folder to create): its existing part is resolved with its symlinks.
std::optional<std::filesystem::path> ResolveUnder(const std::filesystem::path& root, std::string_view relative);

}  // namespace semvis
