// Checks of input and output paths before any work starts, and outputs that take their final
// name only when complete (issue 16, item 7): a run that fails leaves nothing under a final
// name that looks complete but is not.
#pragma once

#include <filesystem>
#include <iosfwd>
#include <memory>
#include <string_view>

namespace semvis {

// Throws IoError naming the path unless it is an existing regular file ("no such file", "is a
// folder", "not a regular file" for a device, FIFO or socket such as /dev/zero).
void CheckInputFile(const std::filesystem::path& path);

// Output paths checked before any work starts (issue 16, item 7): a file to write must not be a
// folder and its folder must exist and be writable; a folder to write must be a writable folder
// if it exists, else its nearest existing ancestor must be one. Throw IoError naming the path.
void CheckOutputFile(const std::filesystem::path& path);
void CheckOutputFolder(const std::filesystem::path& path);

// A text file streamed line by line to PATH.partial (flushed per line, so a reader can follow
// it) and renamed to PATH by Commit(). Destroyed uncommitted, as when a run fails, it removes
// the partial file: nothing is left under the final name that looks complete but is not.
class PartialFile {
 public:
  explicit PartialFile(std::filesystem::path path);
  PartialFile(const PartialFile&) = delete;
  PartialFile& operator=(const PartialFile&) = delete;
  ~PartialFile();
  void WriteLine(std::string_view line);
  void Commit();
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_, partial_;
  std::unique_ptr<std::ofstream> out_;
  bool committed_ = false;
};

// A folder of outputs filled in a hidden sibling (.NAME.partial-PID) and moved into PATH by
// Commit(), entry by entry (PATH is created if needed; entries of the same name are replaced,
// others in PATH are left alone). Destroyed uncommitted, it removes the sibling, so a run that
// fails leaves no output under a final name.
class PartialFolder {
 public:
  explicit PartialFolder(std::filesystem::path path);
  PartialFolder(const PartialFolder&) = delete;
  PartialFolder& operator=(const PartialFolder&) = delete;
  ~PartialFolder();
  const std::filesystem::path& dir() const { return partial_; }  // write here
  void Commit();

 private:
  std::filesystem::path path_, partial_;
  bool committed_ = false;
};

}  // namespace semvis
