// Target-free calibration from one tilt series (thesis sec. 3.4, after Cornille 2005): point
// tracks (tilt_matching.h), then a Ceres bundle adjustment over the intrinsics, the poses and
// the points, eq. 3.10-3.12, with the stage tilt as a prior.
//
// Model, in pixel units at the working plane (world unit = one pixel there, so f = z0):
//   p = R_j X + t_j,   (x, y) = (p_x, p_y) / (1 + kappa p_z),   pixel = (u0, v0) + D(x, y)
// with kappa = 1 / f (pixels^-1), D the distortion of calibration.h (identity unless asked).
// kappa = 0 is the parallel model (eq. 3.9), so both regimes are one model and the
// parallel fit is the perspective fit with kappa held at 0 (u0, v0 and t_z held too: a
// parallel camera cannot see them); the perspective fit keeps kappa >= 0 (the mirror
// solution -kappa, -z, -tilt gives the same images). Gauge: R_0 = I, t_0 = 0 (frame 0).
// Tilt prior: the rotation vector of R_j projected on the tilt axis equals theta_j - theta_0,
// sigma tilt_prior_sigma_deg; the other components are free. Convention: a positive tilt
// turns the specimen right-handedly about the axis (image +u for tilt_axis_deg 0; the camera
// z axis points along the beam, v down), as the simulator's "rotation" trajectory does.
// Without tilts, the axis is the normal of the first pair's affine epipolar lines, and the
// angles start from the best of `estimate_tilt_steps_deg` (constant steps, parallel fits) and
// both mirror starts (the parallel model's depth reversal) of the perspective fit.
//
// f and its sigma: sigma_f = sigma_kappa / kappa^2, sigma_kappa from the covariance of the final
// fit (no robust loss, outliers removed): (J^T J)^-1 of the camera parameters, the points
// eliminated by their 3x3 blocks (Schur complement; ceres::Covariance's sparse QR had declared
// the principal point's weak directions rank deficient), scaled by the residual variance.
// Regime (sec. 3.3): perspective when all of
//   kappa > 0 and f / sigma_f >= regime_min_f_over_sigma                 (f is resolved),
//   chi2_gain = (cost_parallel - cost_perspective) / sigma^2 >= regime_min_chi2_gain
//                                                   (the data reject the parallel model),
//   dof_error_px >= regime_tolerance_px: the perspective-parallel difference over the depth
//     of field, r_max (R/2) / (f_hi - R/2) with R = 1 / aperture_half_angle_rad pixels and
//     f_hi = f + 2 sigma_f (a motion that stays in focus must show the perspective);
// else parallel. The last test is SemOptics::Regime's rule evaluated at the measured f.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "semvis/calib/calibration.h"
#include "semvis/calib/tilt_matching.h"
#include "semvis/core/image.h"

namespace semvis {

struct TiltCalibrationOptions {
  TiltMatchOptions matching;
  int min_track_length = 3;  // frames; shorter tracks constrain no depth with the poses
  int min_tracks = 30;       // fewer: the calibration fails
  double tilt_prior_sigma_deg = 0.1;
  bool distortion = false;   // fit k1, k2, p1, p2
  // Prior on the principal point at the image centre, sigma this fraction of the larger side
  // (0: held at the centre). The scan is centred on the column axis; and a tilt series barely
  // sees the principal point: shifting it by d with the world by -d changes the image by
  // d kappa z / (1 + kappa z), about 1e-3 d at 100x, which the poses absorb (free, it wandered
  // 1300 px off and took f 80% off on the 500 px test series).
  double principal_point_sigma_fraction = 0.01;
  std::optional<double> initial_f_px;  // e.g. eq. 3.7 from the metadata; else start parallel
  double huber_px = 0.5;     // robust loss of the first fits
  double outlier_sigmas = 4;  // then observations beyond this many residual sigmas are dropped
  int max_iterations = 200;
  int threads = 2;
  double regime_min_f_over_sigma = 5;
  double regime_min_chi2_gain = 25;
  double regime_tolerance_px = 1.0;
  double aperture_half_angle_rad = 1e-3;  // SemOptics' default
  // Distortion is reported only when its fit lowers the cost by this chi-square and moves a
  // corner by at least this much; otherwise "none".
  double distortion_min_chi2_gain = 25;
  double distortion_min_corner_px = 0.05;
  // ... and when the corner displacement is this many of its own sigmas (covariance of k1..p2),
  // and the reprojection rms falls by this fraction. Why the last: matching errors that are
  // systematic but not a distortion pass the chi-square and sigma tests when thousands of
  // points see them (the simulated textured 1000 px series: a 4.7 +- 0.6 px corner fitted,
  // chi-square gain 83, rms 0.02496 -> 0.02496 px); a real distortion explains residuals.
  double distortion_min_corner_sigmas = 3;
  double distortion_min_rms_drop = 0.01;
  int grid_cols = 8, grid_rows = 8;  // residual map
  std::vector<double> estimate_tilt_steps_deg = {0.5, 1, 2, 3, 4, 6, 8};
  bool Check() const;  // throws InvalidArgument naming the field and value
};

enum class CalibrationStatus { kOk, kFailed };

struct TiltCalibrationResult {
  CalibrationStatus status = CalibrationStatus::kFailed;
  std::string reason;       // why it failed; empty when ok
  Calibration calibration;  // complete when ok
  std::vector<int> corners_per_frame;
  std::vector<int> links_per_pair;
  int tracks = 0;           // used in the fit
  int observations = 0;     // after the outlier removal
  int outliers_removed = 0;
};

// images: grey, one size, >= 3. tilts_deg: the stage tilt of each image (degrees), or empty
// to estimate them (tilt_source "estimated"); calibration.tilt_source is set to kGiven when
// tilts are passed (callers reading metadata set kMetadata). names: for frames[].file and
// messages ("image 2" when empty).
// Throws InvalidArgument for fewer than 3 images, different sizes, a flat image (grey std
// below 0.5), a tilt count that does not match, or bad options. A series whose tracks are too
// few or whose fit fails returns status kFailed with the reason.
TiltCalibrationResult CalibrateTiltSeries(const std::vector<ImageU8>& images,
                                          const std::vector<double>& tilts_deg,
                                          const TiltCalibrationOptions& options,
                                          const std::vector<std::string>& names = {});

// The fit alone, on tracks from any source (tests feed exact projections). epipolar_normal:
// the tilt axis direction in the image, used when the tilts are unknown.
TiltCalibrationResult CalibrateFromTracks(const std::vector<PointTrack>& tracks, int width,
                                          int height, const std::vector<double>& tilts_deg,
                                          const TiltCalibrationOptions& options,
                                          const std::vector<std::string>& names = {},
                                          const Eigen::Vector2d& epipolar_normal = {1, 0});

}  // namespace semvis
