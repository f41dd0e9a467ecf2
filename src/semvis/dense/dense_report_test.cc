#include "semvis/dense/dense_report.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "semvis/core/check.h"
#include "semvis/core/file.h"

namespace semvis {
namespace {

DenseResult Cloud() {
  DenseResult r;
  r.status = DenseStatus::kOk;
  for (int k = 0; k < 400; ++k) {
    DensePoint p;
    p.position = Eigen::Vector3d(k % 20, k / 20, 0.1 * (k % 7));
    p.grey = static_cast<std::uint8_t>(k % 250);
    r.points.push_back(p);
  }
  DensePairStats s;
  s.frame_b = 1;
  s.baseline_deg = 5;
  r.pairs.push_back(s);
  return r;
}

TEST(DenseReport, RendersAndOneSectionInReportMd) {
  const auto dir = std::filesystem::temp_directory_path() / "semvis_dense_report_test";
  std::filesystem::remove_all(dir);
  CreateDirectories(dir);
  WriteFileAtomic(dir / "report.md", "# Reconstruction\n\nsparse\n");
  Reconstruction rec;
  DenseReportOptions options;
  options.render_size = 64;
  for (int run = 0; run < 2; ++run) {
    const auto files = WriteDenseReport(dir, rec, Cloud(), options);
    EXPECT_EQ(files.size(), 4u);  // three views and dense.md
    for (const auto& f : files) EXPECT_GT(std::filesystem::file_size(f), 0u) << f;
  }
  const std::string report = ReadFile(dir / "report.md");
  EXPECT_EQ(report.find("# Reconstruction\n\nsparse\n"), 0u);
  const std::size_t first = report.find(kDenseSectionBegin);
  ASSERT_NE(first, std::string::npos);
  EXPECT_EQ(report.find(kDenseSectionBegin, first + 1), std::string::npos);  // replaced, not added
  EXPECT_NE(report.find("## Dense reconstruction"), std::string::npos);
  EXPECT_NE(report.find("dense_view_45.png"), std::string::npos);
  DenseReportOptions bad;
  bad.render_size = 4;
  EXPECT_THROW(WriteDenseReport(dir, rec, Cloud(), bad), InvalidArgument);
}

}  // namespace
}  // namespace semvis
