// The result of a target-free SEM calibration (thesis sec. 3.4-3.5) and its JSON file.
//
// calib.json (written atomically; unknown keys are errors on read, nulls mean unknown):
//   {"regime": "perspective" | "parallel",
//    "f_px", "f_sigma_px",                 focal length (eq. 3.6, fu = fv, s = 0) and its
//                                          standard deviation from the BA covariance, pixels
//    "principal_point_px": [u0, v0],
//    "pixel_size_m": number | null,        at the working plane, when known (metadata / flags)
//    "magnification": number | null, "working_distance_m": number | null,
//    "image_size_px": [w, h],
//    "reprojection_rms_px",                of the chosen regime's bundle adjustment
//    "residual_stats": {"count", "rms_px", "mean_u_px", "mean_v_px", "std_u_px", "std_v_px",
//                       "median_px", "p95_px", "max_px"},
//    "residual_grid": {"cols", "rows", "cell_w_px", "cell_h_px", "count": [...],
//                      "mean_u_px": [...], "mean_v_px": [...]}   (row-major, Fig. 3.12),
//    "regime_evidence": {"perspective_rms_px", "parallel_rms_px", "chi2_gain",
//                        "f_relative_sigma", "dof_error_px", "reason"},
//    "distortion": {"model": "none" | "radial_tangential", "k1", "k2", "p1", "p2",
//                   "max_corner_px"},
//    "tilt_source": "metadata" | "given" | "estimated",
//    "frames": [{"file", "tilt_deg", "tilt_sigma_deg", "camera_from_world": pose}],
//    "points": count, "tool": {"name": "semvis calibrate", "version"}}
// Poses are camera_io.h's pose objects; the world frame is the first camera's, moved along its
// optical axis to the specimen (camera_from_world of frame 0 = [I | (0, 0, z0)]). Its unit is
// the metre when pixel_size_m is known, else one pixel at the working plane. tilt_deg is the
// rotation of frame j relative to frame 0 about the tilt axis.
//
// Distortion acts on the ideal pixel offset from the principal point, normalised by the
// half-diagonal r_n = sqrt(w^2 + h^2) / 2: x = (u - u0) / r_n, r^2 = x^2 + y^2,
//   x_d = x (1 + k1 r^2 + k2 r^4) + 2 p1 x y + p2 (r^2 + 2 x^2),
//   y_d = y (1 + k1 r^2 + k2 r^4) + p1 (r^2 + 2 y^2) + 2 p2 x y,
// u_d = u0 + r_n x_d. So k1 = 0.001 moves the corner by about 0.001 r_n pixels, in either
// regime. max_corner_px: the largest |(u_d, v_d) - (u, v)| over the four corner pixels.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/lie/se3.h"

namespace semvis {

enum class Regime { kPerspective, kParallel };
enum class TiltSource { kMetadata, kGiven, kEstimated };
enum class DistortionModel { kNone, kRadialTangential };

const char* RegimeName(Regime regime);
const char* TiltSourceName(TiltSource source);

struct Distortion {
  DistortionModel model = DistortionModel::kNone;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0;
  double max_corner_px = 0;
};

// Applies the model above to an ideal pixel; identity for kNone.
Eigen::Vector2d Distort(const Distortion& distortion, const Eigen::Vector2d& pixel,
                        const Eigen::Vector2d& principal_point, double half_diagonal_px);
// Largest displacement of the four corner pixels (0, 0) .. (w-1, h-1).
double MaxCornerDisplacementPx(const Distortion& distortion, const Eigen::Vector2d& principal_point,
                               int width, int height);

struct ResidualStats {
  int count = 0;
  double rms_px = 0;  // sqrt(mean |r|^2)
  double mean_u_px = 0, mean_v_px = 0, std_u_px = 0, std_v_px = 0;
  double median_px = 0, p95_px = 0, max_px = 0;  // of |r|
};

// Mean residual (observed - predicted) per cell of a cols x rows grid over the image.
struct ResidualGrid {
  int cols = 0, rows = 0;
  double cell_w_px = 0, cell_h_px = 0;
  std::vector<int> count;                  // rows * cols, row-major
  std::vector<double> mean_u_px, mean_v_px;
};

// residuals[i] = observed - predicted at pixels[i].
ResidualStats ComputeResidualStats(const std::vector<Eigen::Vector2d>& residuals);
ResidualGrid ComputeResidualGrid(const std::vector<Eigen::Vector2d>& pixels,
                                 const std::vector<Eigen::Vector2d>& residuals, int width,
                                 int height, int cols, int rows);

// Why the regime was chosen (sec. 3.3 and TiltCalibrationOptions).
struct RegimeEvidence {
  double perspective_rms_px = 0;
  double parallel_rms_px = 0;
  // (cost_parallel - cost_perspective) / sigma^2 with sigma the perspective fit's residual
  // sigma: a chi-square with one degree of freedom when the parallel model is true.
  double chi2_gain = 0;
  double f_relative_sigma = 0;  // f_sigma_px / f_px
  // Perspective-minus-parallel image difference over the depth of field at f + 2 sigma_f.
  double dof_error_px = 0;
  std::string reason;
};

struct CalibrationFrame {
  std::string file;
  double tilt_deg = 0;        // about the tilt axis, relative to frame 0
  double tilt_sigma_deg = 0;  // from the covariance
  SE3 camera_from_world;
};

struct Calibration {
  Regime regime = Regime::kPerspective;
  double f_px = 0;
  double f_sigma_px = 0;
  Eigen::Vector2d principal_point_px = Eigen::Vector2d::Zero();
  std::optional<double> pixel_size_m;
  std::optional<double> magnification;
  std::optional<double> working_distance_m;
  int width = 0, height = 0;
  double reprojection_rms_px = 0;
  ResidualStats residual_stats;
  ResidualGrid residual_grid;
  RegimeEvidence evidence;
  Distortion distortion;
  TiltSource tilt_source = TiltSource::kEstimated;
  std::vector<CalibrationFrame> frames;
  int points = 0;
  std::string tool_version;

  // The camera of the regime: perspective (fu = fv = f_px, s = 0, the principal point) or
  // parallel (k = 1 / pixel_size_m). Throws InvalidArgument for a parallel calibration
  // without a pixel size.
  Camera ToCamera() const;
};

std::string CalibrationToJson(const Calibration& calibration);
// Throws InvalidArgument naming `source` and the key for a missing or bad field.
Calibration CalibrationFromJson(std::string_view text, std::string_view source);
void WriteCalibrationFile(const std::filesystem::path& path, const Calibration& calibration);
// IoError when unreadable, InvalidArgument when malformed.
Calibration ReadCalibrationFile(const std::filesystem::path& path);

}  // namespace semvis
