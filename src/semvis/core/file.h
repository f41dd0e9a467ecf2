// Files: atomic writes (temp file in the same folder, then rename), so that an interrupted
// run never leaves a file that looks complete but is not.
#pragma once

#include <filesystem>
#include <functional>
#include <iosfwd>
#include <string>
#include <string_view>

namespace semvis {

// Writes `contents` to `path` atomically. Throws IoError naming the path on failure.
void WriteFileAtomic(const std::filesystem::path& path, std::string_view contents);

// Calls `write(stream)` on a temporary file next to `path`, then renames it over `path`.
// If `write` throws, the temporary is removed and `path` is left untouched.
void WriteFileAtomic(const std::filesystem::path& path,
                     const std::function<void(std::ostream&)>& write);

// Reads a whole file; throws IoError naming the path. `max_bytes` bounds memory use.
std::string ReadFile(const std::filesystem::path& path, std::size_t max_bytes = 1ull << 31);

// Creates a folder (and parents); throws IoError naming it when that fails.
void CreateDirectories(const std::filesystem::path& path);

}  // namespace semvis
