#include "semvis/core/file.h"

#include <gtest/gtest.h>

#include <fstream>
#include <stdexcept>

#include "semvis/core/check.h"

namespace semvis {
namespace {

std::filesystem::path TempDir() {
  auto dir = std::filesystem::temp_directory_path() / ("semvis_file_test_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()));
  std::filesystem::create_directories(dir);
  return dir;
}

TEST(File, AtomicWriteRoundTrip) {
  const auto path = TempDir() / "a.txt";
  WriteFileAtomic(path, std::string_view("hello\n"));
  EXPECT_EQ(ReadFile(path), "hello\n");
}

TEST(File, FailedWriterLeavesOldFileAndNoTemporary) {
  const auto dir = TempDir() / "fail";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const auto path = dir / "b.txt";
  WriteFileAtomic(path, std::string_view("old"));
  EXPECT_THROW(WriteFileAtomic(path,
                               [](std::ostream& out) {
                                 out << "partial";
                                 throw std::runtime_error("interrupted");
                               }),
               std::runtime_error);
  EXPECT_EQ(ReadFile(path), "old");
  int files = 0;
  for ([[maybe_unused]] const auto& entry : std::filesystem::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1);
}

TEST(File, MissingFileNamesPath) {
  try {
    ReadFile("/nonexistent/semvis.txt");
    FAIL();
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/semvis.txt: no such file"), std::string::npos);
  }
}

TEST(File, SizeLimitIsEnforced) {
  const auto path = TempDir() / "c.txt";
  WriteFileAtomic(path, std::string_view("0123456789"));
  EXPECT_THROW(ReadFile(path, 5), IoError);
}

}  // namespace
}  // namespace semvis
