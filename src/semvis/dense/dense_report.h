// Figures of a dense cloud for the report: orthographic renders (sfm/report.h's
// RenderPointCloud) about the reconstruction's rotation axis, and a short dense.md.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "semvis/dense/dense.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

inline constexpr const char* kDenseSectionBegin = "<!-- semvis dense: begin -->";
inline constexpr const char* kDenseSectionEnd = "<!-- semvis dense: end -->";

struct DenseReportOptions {
  int render_size = 800;                            // pixels, square
  std::vector<double> view_angles_deg = {0.0, 45.0, 90.0};  // about reconstruction.axis
  std::string Problem() const;
  bool Check() const { return Problem().empty(); }
};

// Writes dir/dense_view_<angle>.png and dir/dense.md (atomically; dir created); returns the files.
// When dir/report.md exists (semvis reconstruct's report), a section linking them is added to it,
// or replaces the one an earlier run added (between the markers kDenseSectionBegin / End).
std::vector<std::filesystem::path> WriteDenseReport(const std::filesystem::path& dir,
                                                    const Reconstruction& reconstruction,
                                                    const DenseResult& result,
                                                    const DenseReportOptions& options = {});

}  // namespace semvis
