#include "semvis/core/paths.h"

#include <unistd.h>

#include <fstream>
#include <string>
#include <system_error>

#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {

void CheckInputFile(const std::filesystem::path& path) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  SEMVIS_CHECK_IO(std::filesystem::exists(status), path.string() << ": no such file");
  SEMVIS_CHECK_IO(!std::filesystem::is_directory(status),
                  path.string() << ": is a folder, expected a file");
  SEMVIS_CHECK_IO(std::filesystem::is_regular_file(status),
                  path.string() << ": not a regular file (a device, FIFO or socket)");
}

namespace {

// `folder`, where a new entry for `path` would go, must exist, be a folder and be writable.
void CheckFolderWritable(const std::filesystem::path& path, const std::filesystem::path& folder) {
  std::error_code ec;
  SEMVIS_CHECK_IO(std::filesystem::is_directory(folder, ec),
                  path.string() << ": cannot write here: " << folder.string()
                                << " is not an existing folder");
  SEMVIS_CHECK_IO(::access(folder.c_str(), W_OK) == 0,
                  path.string() << ": cannot write here: " << folder.string() << " is not writable");
}

std::filesystem::path FolderOf(const std::filesystem::path& path) {
  return path.has_parent_path() ? path.parent_path() : std::filesystem::path(".");
}

}  // namespace

void CheckOutputFile(const std::filesystem::path& path) {
  SEMVIS_CHECK_IO(!path.empty(), "empty output path");
  std::error_code ec;
  SEMVIS_CHECK_IO(!std::filesystem::is_directory(path, ec),
                  path.string() << ": is a folder, expected a file to write");
  CheckFolderWritable(path, FolderOf(path));
}

void CheckOutputFolder(const std::filesystem::path& path) {
  SEMVIS_CHECK_IO(!path.empty(), "empty output folder");
  std::error_code ec;
  if (std::filesystem::exists(path, ec)) {
    SEMVIS_CHECK_IO(std::filesystem::is_directory(path, ec),
                    path.string() << ": exists and is not a folder");
    SEMVIS_CHECK_IO(::access(path.c_str(), W_OK) == 0, path.string() << ": folder is not writable");
    return;
  }
  // The nearest ancestor that exists is where the folders will be created.
  std::filesystem::path existing = path.parent_path();
  while (!existing.empty() && !std::filesystem::exists(existing, ec)) existing = existing.parent_path();
  CheckFolderWritable(path, existing.empty() ? std::filesystem::path(".") : existing);
}

PartialFile::PartialFile(std::filesystem::path path)
    : path_(std::move(path)), partial_(path_.string() + ".partial") {
  CheckOutputFile(path_);
  out_ = std::make_unique<std::ofstream>(partial_, std::ios::trunc);
  SEMVIS_CHECK_IO(out_->good(), partial_.string() << ": cannot write");
}

PartialFile::~PartialFile() {
  if (committed_) return;
  out_->close();
  std::error_code ignored;
  std::filesystem::remove(partial_, ignored);
}

void PartialFile::WriteLine(std::string_view line) {
  *out_ << line << '\n';
  out_->flush();
  SEMVIS_CHECK_IO(out_->good(), partial_.string() << ": write failed (disk full?)");
}

void PartialFile::Commit() {
  out_->close();
  SEMVIS_CHECK_IO(!out_->fail(), partial_.string() << ": write failed (disk full?)");
  std::error_code ec;
  std::filesystem::rename(partial_, path_, ec);
  SEMVIS_CHECK_IO(!ec, path_.string() << ": cannot rename " << partial_.string() << " to it: "
                                      << ec.message());
  committed_ = true;
}

PartialFolder::PartialFolder(std::filesystem::path path) : path_(std::move(path)) {
  CheckOutputFolder(path_);
  const std::filesystem::path name = path_.filename().empty() ? path_.parent_path().filename()
                                                              : path_.filename();
  // Built with append(): GCC 12 warns falsely (-Wrestrict) on "." + std::string.
  std::string hidden(".");
  hidden.append(name.string()).append(".partial-").append(std::to_string(getpid()));
  partial_ = FolderOf(path_.filename().empty() ? path_.parent_path() : path_) / hidden;
  std::error_code ignored;
  std::filesystem::remove_all(partial_, ignored);
  CreateDirectories(partial_);
}

PartialFolder::~PartialFolder() {
  if (committed_) return;
  std::error_code ignored;
  std::filesystem::remove_all(partial_, ignored);
}

void PartialFolder::Commit() {
  CreateDirectories(path_);
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(partial_, ec)) {
    const std::filesystem::path target = path_ / entry.path().filename();
    if (std::filesystem::is_directory(target) && entry.is_directory()) {
      std::filesystem::remove_all(target, ec);
    }
    std::filesystem::rename(entry.path(), target, ec);
    SEMVIS_CHECK_IO(!ec, target.string() << ": cannot move the output into place: " << ec.message());
  }
  SEMVIS_CHECK_IO(!ec, partial_.string() << ": cannot list: " << ec.message());
  std::filesystem::remove_all(partial_, ec);
  committed_ = true;
}

}  // namespace semvis
