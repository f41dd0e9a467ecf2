// The reconstruction report: PNG figures drawn with OpenCV (or, for the two plots, by
// ReportExtras::draw_figure: the CLI's matplotlib) and a markdown summary.
//
// DIR/reprojection_errors.json {"errors_px": [...], "per_observation": bool, "bins": n,
//                              "rms_px": r, "title": "..."}: the histogram's data
// DIR/reprojection_errors.png  histogram of the reprojection error of every kept observation
//                              (thesis Fig. 5.15), pixels; per-point RMS when no observations
// DIR/visibility.png           the visibility mask W, frames (rows) x points (columns, sorted by
//                              first frame, then last), blue = observed (Fig. 5.1)
// DIR/matches.json            {"per_frame": [...], "per_pair": [...], "title": "..."}
// DIR/matches.png              points per frame and points shared by consecutive frames (Fig. 5.14)
// DIR/view_<angle>.png         the point cloud seen orthographically by a camera turned by
//                              <angle> degrees about the fitted axis from the first frame:
//                              z-buffered disc splats, brightness = grey value x depth shading
// DIR/mesh_view_<angle>.png    the surface mesh (when given) in the same framing, shaded
// DIR/report.md                frames, points, RMS, units, angle per frame, relative rotations
//                              between consecutive frames, outlier rounds, pairs, mesh, files
// Every file is written atomically. Reprojection uses the reconstruction's scaled-orthographic
// cameras: u = scale_f R_f.topRows<2>() X + t_f (pixels; X in world units).
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "semvis/core/image.h"
#include "semvis/sfm/depth_order.h"
#include "semvis/sfm/measurement_matrix.h"
#include "semvis/sfm/reconstruction.h"
#include "semvis/sfm/surface_mesh.h"

namespace semvis {

struct ReportOptions {
  int histogram_bins = 40;
  double histogram_max_px = 0.0;  // right end of the histogram; 0: the 99.5th percentile
  int plot_width = 960;           // pixels, histogram and matches figure
  int plot_height = 540;
  int visibility_max_columns = 1600;  // more points than this are binned (grey = fraction seen)
  int render_size = 800;              // point-cloud views are render_size x render_size
  std::vector<double> view_angles_deg = {0.0, 90.0};  // about the fitted axis
  bool Check() const;
};

// What the report can show beyond the Reconstruction itself; all optional.
struct ReportExtras {
  // Kept observations: rows 2f, 2f+1 are reconstruction.frames[f], column k is
  // reconstruction.points[k] (pixels). Without them the histogram shows per-point RMS errors,
  // the visibility figure is left out and shared points come from the pairwise match counts.
  const MeasurementMatrix* observations = nullptr;
  std::vector<std::string> image_names;  // indexed by ReconstructedFrame::image_index
  const SurfaceMeshResult* mesh = nullptr;
  const DepthOrder* depth_order = nullptr;  // CheckDepthOrder of the mesh
  // Draws a plot from its data file: kind "reprojection" (reprojection_errors.json) or
  // "matches" (matches.json), to `png`. Returns false to have the raster figure drawn instead;
  // empty: the raster figures. (The library draws no plots itself beyond the raster ones.)
  std::function<bool(const std::string& kind, const std::filesystem::path& data,
                     const std::filesystem::path& png)>
      draw_figure;
};

struct ReportResult {
  std::vector<std::filesystem::path> files;  // everything written, report.md last
  std::vector<double> errors_px;             // what the histogram shows
  bool per_observation = false;              // errors_px per observation (else per point)
};

// |observed - projected| for every observed entry of `observations` (same shape rules as
// ReportExtras::observations), frame-major. Throws InvalidArgument when the shapes differ.
std::vector<double> ReprojectionErrors(const Reconstruction& reconstruction,
                                       const MeasurementMatrix& observations);

// Histogram with axes: x = error (px), y = count; bars (RGB (40, 110, 180)) of `bins` equal
// widths over [0, max_px], the last bar also holding everything beyond.
ImageRgb8 DrawErrorHistogram(const std::vector<double>& errors_px, const std::string& title,
                             const ReportOptions& options);

// W (2F x P; only the even rows are read) as frames x points, columns sorted by first frame;
// observed cells RGB (10, 30, 110), white where unseen, blends where points are binned.
ImageRgb8 DrawVisibility(const Eigen::MatrixXd& w, const ReportOptions& options);

// Two bar panels, one above the other (plot_height each, bars RGB (40, 110, 180)): per_frame[f]
// points in frame f; per_pair[f] points shared by f and f + 1.
ImageRgb8 DrawMatchCounts(const std::vector<int>& per_frame, const std::vector<int>& per_pair,
                          const ReportOptions& options);

struct PointCloudView {
  ImageRgb8 image;                 // background kViewBackground, points grey (r = g = b)
  double pixels_per_unit = 0.0;    // image pixels per world unit
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();  // where the cloud's centroid lands
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();     // that centroid, world units
  int splat_radius_px = 1;
};
inline constexpr Rgb8 kViewBackground{24, 32, 64};

// Orthographic render: (u, v) = centre + pixels_per_unit * view_from_world.topRows<2>() (X - c),
// depth = row 2 (looking along +z), c the centroid; the 99.5th percentile of the projected
// radii fills 90% of half the image (points beyond the border are clipped). grey: one value per point (empty: all 200).
PointCloudView RenderPointCloud(const std::vector<Eigen::Vector3d>& points,
                                const std::vector<std::uint8_t>& grey,
                                const Eigen::Matrix3d& view_from_world, int size_px);

// The mesh in the same framing as `framing` (a RenderPointCloud result for the same view),
// z-buffered by render/raster.h with a parallel camera, Lambert-shaded by a light at the
// viewer: grey = 30 + 210 |n_z|; background kViewBackground.
ImageRgb8 RenderMeshView(const TriangleMesh& mesh, const Eigen::Matrix3d& view_from_world,
                         const PointCloudView& framing);

// Writes every figure and report.md into `dir` (created if missing).
ReportResult WriteReport(const std::filesystem::path& dir, const Reconstruction& reconstruction,
                         const ReportOptions& options, const ReportExtras& extras = {});

// The markdown text of report.md (figures listed as `files`).
std::string ReportMarkdown(const Reconstruction& reconstruction, const ReportExtras& extras,
                           const std::vector<double>& errors_px, bool per_observation,
                           const std::vector<std::filesystem::path>& files);

}  // namespace semvis
