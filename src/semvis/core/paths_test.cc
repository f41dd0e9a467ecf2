#include "semvis/core/paths.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <string>

#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

class PathsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() / ("semvis_paths_test_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_ / "folder");
    WriteFileAtomic(root_ / "file", std::string_view("x"));
  }
  void TearDown() override { fs::remove_all(root_); }

  std::string ErrorOf(void (*check)(const fs::path&), const fs::path& path) {
    try {
      check(path);
    } catch (const IoError& e) {
      return e.what();
    }
    return "";
  }
  fs::path root_;
};

TEST_F(PathsTest, InputFilesAreRegularFiles) {
  EXPECT_EQ(ErrorOf(CheckInputFile, root_ / "file"), "");
  EXPECT_THAT(ErrorOf(CheckInputFile, root_ / "none"), HasSubstr("none: no such file"));
  EXPECT_THAT(ErrorOf(CheckInputFile, root_ / "folder"), HasSubstr("folder: is a folder, expected a file"));
  EXPECT_THAT(ErrorOf(CheckInputFile, "/dev/zero"), HasSubstr("/dev/zero: not a regular file"));
}

TEST_F(PathsTest, OutputsAreCheckedBeforeWork) {
  EXPECT_EQ(ErrorOf(CheckOutputFile, root_ / "new.json"), "");
  EXPECT_THAT(ErrorOf(CheckOutputFile, root_ / "folder"), HasSubstr("is a folder, expected a file"));
  EXPECT_THAT(ErrorOf(CheckOutputFile, root_ / "file" / "x.json"),
              HasSubstr("x.json: cannot write here:"));
  EXPECT_THAT(ErrorOf(CheckOutputFile, root_ / "no" / "x.json"), HasSubstr("is not an existing folder"));
  EXPECT_EQ(ErrorOf(CheckOutputFolder, root_ / "folder"), "");
  EXPECT_EQ(ErrorOf(CheckOutputFolder, root_ / "a" / "b" / "c"), "");  // created later
  EXPECT_THAT(ErrorOf(CheckOutputFolder, root_ / "file"), HasSubstr("exists and is not a folder"));
  EXPECT_THAT(ErrorOf(CheckOutputFolder, root_ / "file" / "sub"), HasSubstr("sub: cannot write here"));
}

TEST_F(PathsTest, PartialFileTakesItsNameOnlyWhenCommitted) {
  const fs::path path = root_ / "poses.jsonl";
  {
    PartialFile out(path);
    out.WriteLine("{\"frame\": 0}");
    EXPECT_TRUE(fs::exists(path.string() + ".partial"));
    EXPECT_FALSE(fs::exists(path));
  }  // a failed run: destroyed uncommitted
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path.string() + ".partial"));
  {
    PartialFile out(path);
    out.WriteLine("a");
    out.WriteLine("b");
    out.Commit();
  }
  EXPECT_EQ(ReadFile(path), "a\nb\n");
  EXPECT_FALSE(fs::exists(path.string() + ".partial"));
}

TEST_F(PathsTest, PartialFolderMovesItsEntriesInOnlyWhenCommitted) {
  const fs::path out = root_ / "out";
  {
    PartialFolder folder(out);
    WriteFileAtomic(folder.dir() / "frame_0.tif", std::string_view("1"));
    EXPECT_FALSE(fs::exists(out));
  }
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(std::distance(fs::directory_iterator(root_), fs::directory_iterator()), 2);  // file, folder
  fs::create_directories(out);
  WriteFileAtomic(out / "keep.txt", std::string_view("k"));
  WriteFileAtomic(out / "frame_0.tif", std::string_view("old"));
  {
    PartialFolder folder(out);
    WriteFileAtomic(folder.dir() / "frame_0.tif", std::string_view("new"));
    folder.Commit();
  }
  EXPECT_EQ(ReadFile(out / "frame_0.tif"), "new");
  EXPECT_EQ(ReadFile(out / "keep.txt"), "k");
  EXPECT_EQ(std::distance(fs::directory_iterator(root_), fs::directory_iterator()), 3);
}

}  // namespace
}  // namespace semvis
