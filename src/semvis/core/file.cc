#include "semvis/core/file.h"

#include <unistd.h>

#include <fstream>
#include <random>
#include <system_error>

#include "semvis/core/check.h"
#include "semvis/core/paths.h"

namespace semvis {
namespace {

std::filesystem::path TempPathNextTo(const std::filesystem::path& path) {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  const std::filesystem::path dir =
      path.has_parent_path() ? path.parent_path() : std::filesystem::path(".");
  // Built with append(): GCC 12 warns falsely (-Wrestrict) on "." + std::string.
  std::string name(".");
  name.append(path.filename().string()).append(".tmp").append(std::to_string(getpid()));
  name.append("_").append(std::to_string(rng() % 1000000));
  return dir / name;
}

}  // namespace

void WriteFileAtomic(const std::filesystem::path& path,
                     const std::function<void(std::ostream&)>& write) {
  const std::filesystem::path temp = TempPathNextTo(path);
  try {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    SEMVIS_CHECK_IO(out.good(), path.string() << ": cannot open for writing");
    write(out);
    out.flush();
    SEMVIS_CHECK_IO(out.good(), path.string() << ": write failed (disk full?)");
    out.close();
    std::error_code ec;
    std::filesystem::rename(temp, path, ec);
    SEMVIS_CHECK_IO(!ec, path.string() << ": cannot rename temporary file: " << ec.message());
  } catch (...) {
    std::error_code ignored;
    std::filesystem::remove(temp, ignored);
    throw;
  }
}

void WriteFileAtomic(const std::filesystem::path& path, std::string_view contents) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
  });
}

std::string ReadFile(const std::filesystem::path& path, std::size_t max_bytes) {
  CheckInputFile(path);
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  SEMVIS_CHECK_IO(!ec, path.string() << ": cannot read size: " << ec.message());
  SEMVIS_CHECK_IO(size <= max_bytes,
                  path.string() << ": file too large (" << size << " bytes, limit " << max_bytes
                                << ")");
  std::ifstream in(path, std::ios::binary);
  SEMVIS_CHECK_IO(in.good(), path.string() << ": cannot open for reading");
  std::string data(size, '\0');
  in.read(data.data(), static_cast<std::streamsize>(size));
  SEMVIS_CHECK_IO(static_cast<std::size_t>(in.gcount()) == size,
                  path.string() << ": short read");
  return data;
}

void CreateDirectories(const std::filesystem::path& path) {
  std::error_code ec;
  std::filesystem::create_directories(path, ec);
  SEMVIS_CHECK_IO(!ec && std::filesystem::is_directory(path),
                  path.string() << ": cannot create folder: " << ec.message());
}

}  // namespace semvis
