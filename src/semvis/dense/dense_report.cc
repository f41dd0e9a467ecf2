#include "semvis/dense/dense_report.h"

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <sstream>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"
#include "semvis/sfm/report.h"

namespace semvis {

std::string DenseReportOptions::Problem() const {
  std::ostringstream s;
  if (render_size < 16 || render_size > 8192)
    s << "render_size must be in [16, 8192], got " << render_size;
  for (double a : view_angles_deg)
    if (!std::isfinite(a)) s << "view_angles_deg must be finite";
  return s.str();
}

std::vector<std::filesystem::path> WriteDenseReport(const std::filesystem::path& dir,
                                                    const Reconstruction& rec,
                                                    const DenseResult& result,
                                                    const DenseReportOptions& options) {
  SEMVIS_CHECK(options.Check(), options.Problem());
  CreateDirectories(dir);
  std::vector<Eigen::Vector3d> positions;
  std::vector<std::uint8_t> grey;
  positions.reserve(result.points.size());
  grey.reserve(result.points.size());
  for (const DensePoint& p : result.points) {
    positions.push_back(p.position);
    grey.push_back(p.grey);
  }
  std::vector<std::filesystem::path> files;
  std::ostringstream md;
  md << "# Dense reconstruction\n\n" << result.points.size() << " points (" << rec.units
     << "), mean reprojection consistency " << result.mean_consistency_px << " px over "
     << result.pairs.size() << " pairs; " << result.inconsistent << " of " << result.measurements
     << " seed measurements unconfirmed.\n\n| pair | baseline (deg) | disparities | refined | median sigma (px) | fused | consistency (px) | s |\n|---|---|---|---|---|---|---|---|\n";
  char line[256];
  for (const DensePairStats& p : result.pairs) {
    std::snprintf(line, sizeof(line), "| %d-%d | %.2f | [%d, %d) | %ld | %.3f | %ld | %.3f | %.1f |\n",
                  p.frame_a, p.frame_b, p.baseline_deg, p.min_disparity,
                  p.min_disparity + p.num_disparities, p.refined, p.median_sigma_px, p.fused,
                  p.consistency_px, p.seconds);
    md << line;
  }
  md << "\n";
  if (!positions.empty()) {
    for (double angle : options.view_angles_deg) {
      const Eigen::Matrix3d view_from_world =
          Eigen::AngleAxisd(angle * std::numbers::pi / 180.0, rec.axis.normalized()).toRotationMatrix();
      const PointCloudView view = RenderPointCloud(positions, grey, view_from_world, options.render_size);
      const std::string name = "dense_view_" + std::to_string(std::lround(angle)) + ".png";
      WriteImage(dir / name, view.image);
      files.push_back(dir / name);
      md << "![" << angle << " deg](" << name << ")\n";
    }
  }
  WriteFileAtomic(dir / "dense.md", md.str());
  files.push_back(dir / "dense.md");
  if (std::filesystem::is_regular_file(dir / "report.md")) {
    std::string report = ReadFile(dir / "report.md");
    const std::size_t begin = report.find(kDenseSectionBegin);
    const std::size_t end = report.find(kDenseSectionEnd);
    if (begin != std::string::npos && end != std::string::npos && end > begin) {
      report.erase(begin, end + std::strlen(kDenseSectionEnd) - begin);
    }
    while (!report.empty() && report.back() == '\n') report.pop_back();
    // dense.md's own heading one level down, inside the markers.
    report += "\n\n" + std::string(kDenseSectionBegin) + "\n#" + md.str() + kDenseSectionEnd + "\n";
    WriteFileAtomic(dir / "report.md", report);
  }
  return files;
}

}  // namespace semvis
