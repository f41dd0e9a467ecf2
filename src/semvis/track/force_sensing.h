// Vision-based force sensing (thesis sec. 4.9.1, Figs. 4.16-4.17): a probe holds one end of a
// spring whose other end is clamped to a cantilever of known stiffness k_c; both bodies are
// tracked. Along the pulling axis u (a unit vector in the camera's x-y plane), with p and c the
// camera-frame positions of a chosen point of the probe and of the cantilever (its tip) and
// p0, c0 their rest positions:
//   deflection  delta = u . (c - c0),   force F = k_c delta (N),
//   elongation  e     = u . (p - p0) - delta   (the change of the probe-to-cantilever distance),
// and the spring stiffness k_s is the slope of the load curve F = k_s e + F0, fitted by York's
// errors-in-variables least squares (York et al. 2004) with each frame's variances of e and F
// and their covariance (-k_c var(delta): both use the cantilever's position).
//
// Per-frame variances come from the pose covariances of the tracker (tracker.h): a covariance
// of the body-frame twist xi (H <- H Exp(xi)) moves the camera-frame point R q + t, q the point
// in the model frame, by R (v + w x q) in SE(3) (6x6, [v w]); in SE(2) (3x3, [v1 v2 w] of the
// planar pose, camera_from_model = Embed(planar) * tilt, tracker.h) by R_z(theta) (v + w J y)
// with theta = atan2(R(1,0), R(0,0)), y = R_z(theta)^T R q and J the 90 degree rotation.
// The two bodies are solved separately by the tracker, so their errors are taken as
// independent.
//
// Rest state: the mean positions over the first `rest_frames` used frames (the scenario or
// experiment starts unloaded). An error in the rest state shifts every e and F by the same
// amounts, which moves only the offset F0, never the slope; so its uncertainty is left out of
// the per-frame variances (a common-mode error breaks the independence York's method assumes).
//
// Confidence interval: k_s +- t_{n-2} sigma_b sqrt(max(1, S / (n - 2))), with sigma_b York's
// slope standard error from the per-frame variances and S the weighted sum of squared residuals
// (S / (n - 2) is the reduced chi-square, or MSWD). Where the points scatter more than their
// stated errors allow (unmodelled errors, such as the scan-time lag of a body that moves while it
// is scanned), the errors are inflated by sqrt(S / (n - 2)); where they scatter less, the stated
// errors stand (the usual convention for York fits): a small scatter may be chance as well as
// overstated covariances, and the tracker's systematic errors, which no scatter shows, should
// not meet an ever narrower interval. Student's t with n - 2 degrees of freedom, as for an
// estimated scale.
//
// Units: SI (metres, newtons, N/m). Throws InvalidArgument for invalid options, a body that is
// not in the poses, too few usable frames or a load curve without spread in e.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/core/stats.h"  // StudentTQuantile, used by the line fit
#include "semvis/lie/se3.h"
#include "semvis/track/tracker.h"

namespace semvis {

// One line of POSES.jsonl (tracker_io.h): the pose of one body in one frame.
struct TrackedPose {
  int frame = 0;
  int body = 0;
  SE3 camera_from_model;
  Eigen::MatrixXd covariance;  // 6x6 [v w] (SE3) or 3x3 [v1 v2 w] (SE2), body frame
  TrackStatus status = TrackStatus::kOk;
};

// Parses POSES.jsonl text (the lines TrackLineJson writes; other keys ignored, blank lines
// skipped). Throws InvalidArgument naming `source`, the line number and the problem (not JSON,
// missing frame/body, a bad pose, a covariance that is not a finite symmetric 3x3 or 6x6
// matrix, an unknown status). ReadTrackedPoses throws IoError for an unreadable file.
std::vector<TrackedPose> ParseTrackedPoses(std::string_view text, std::string_view source);
std::vector<TrackedPose> ReadTrackedPoses(const std::filesystem::path& path);
TrackedPose ToTrackedPose(int frame, int body, const BodyTrackResult& result);

// Camera-frame x-y position of `point_in_model` and its 2x2 covariance from the pose
// covariance (first order, see the top of this file).
struct PlanarPosition {
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
};
PlanarPosition PointInCamera(const TrackedPose& pose, const Eigen::Vector3d& point_in_model);

// A point (x, y) with the variances of its errors and their covariance.
struct ErrorPoint {
  double x = 0, y = 0;
  double var_x = 0, var_y = 0, cov_xy = 0;
};

struct LineFitOptions {
  double confidence = 0.90;    // two-sided, of the slope's interval
  int max_iterations = 100;
  double tolerance = 1e-12;    // relative change of the slope that ends the iterations
  // Returns an empty string when valid, otherwise the field and its value.
  std::string Problem() const;
  bool Check() const { return Problem().empty(); }
};

enum class FitStatus { kOk, kNotConverged };
const char* FitStatusName(FitStatus status);

struct LineFit {
  FitStatus status = FitStatus::kOk;
  std::string reason;               // why not ok; empty when ok
  double slope = 0, intercept = 0;
  double slope_sigma = 0;           // York's, from the stated errors alone
  double intercept_sigma = 0;
  double slope_intercept_covariance = 0;  // York's, -mean(adjusted x) slope_sigma^2
  double reduced_chi2 = 0;          // S / (n - 2)
  double slope_ci_lo = 0, slope_ci_hi = 0;  // scaled by sqrt(ErrorScale()), Student t_{n-2}
  double t_quantile = 0;            // the t_{n-2} used
  double residual_rms_y = 0;        // unweighted RMS of y - (slope x + intercept)
  int iterations = 0;
  // max(1, reduced_chi2): the factor on the stated variances (see the top of this file).
  double ErrorScale() const { return reduced_chi2 > 1 ? reduced_chi2 : 1.0; }
  // Half width of the confidence band of the line at x: t_{n-2} sqrt(ErrorScale() var(a + b x)).
  double BandHalfWidth(double x) const;
};

// York's iteration (York et al. 2004, with correlated errors): W_i = 1 / (var_y + b^2 var_x -
// 2 b cov_xy), b = sum W beta V / sum W beta U with U, V the deviations from the W-weighted
// means and beta_i = W_i (U var_y + b V var_x - (b U + V) cov_xy), from the ordinary least
// squares slope. Needs at least 3 points, finite values, var_x, var_y >= 0 with a positive
// residual variance at every point (var_y + b^2 var_x - 2 b cov_xy > 0), and spread in x;
// throws InvalidArgument otherwise.
LineFit FitLineWithErrors(const std::vector<ErrorPoint>& points, const LineFitOptions& options = {});

enum class PullAxis { kX, kY, kAuto };

struct ForceSensingOptions {
  double cantilever_stiffness_n_per_m = 0;  // k_c, > 0
  int probe_body = 0;
  int cantilever_body = 1;
  // The tracked points, model frame (metres): the probe's end that holds the spring and the
  // cantilever's point where the spring is clamped (its tip). The deflection of a cantilever
  // that bends is that of its tip, not of the model origin at the chip.
  Eigen::Vector3d probe_point_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d cantilever_point_m = Eigen::Vector3d::Zero();
  // kAuto: the principal direction of the probe point's positions. The axis is oriented so
  // that the probe's mean displacement from rest is positive: pulling counts as positive load.
  PullAxis axis = PullAxis::kAuto;
  int rest_frames = 3;  // the first used frames, unloaded
  // Position sigmas below this are raised to it, so that a degenerate covariance cannot give a
  // frame infinite weight (0.1 nm, far below any SEM's precision).
  double min_position_sigma_m = 1e-10;
  LineFitOptions fit;
  std::string Problem() const;
  bool Check() const { return Problem().empty(); }
};

struct ForceSample {
  int frame = 0;
  double deflection_m = 0, deflection_sigma_m = 0;
  double elongation_m = 0, elongation_sigma_m = 0;
  double force_n = 0, force_sigma_n = 0;
  double force_elongation_covariance = 0;  // N m
};

struct ForceSensingResult {
  std::vector<ForceSample> samples;  // used frames, in frame order
  Eigen::Vector2d axis = Eigen::Vector2d::UnitX();  // pulling axis in the camera's x-y plane
  LineFit fit;                       // F = slope e + intercept: slope = k_s (N/m), intercept F0 (N)
  int frames_used = 0;
  int frames_skipped = 0;            // frames where either body is lost or missing
  double stiffness_n_per_m() const { return fit.slope; }
};

// Both bodies must appear in `poses`; frames where either is `lost` (or absent) are skipped
// and counted. Needs at least max(3, rest_frames) used frames.
ForceSensingResult RunForceSensing(const std::vector<TrackedPose>& poses,
                                   const ForceSensingOptions& options);

}  // namespace semvis
