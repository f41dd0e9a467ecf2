// lambda and d_o of the SEM focal model from calibrations at several (M, d_w) (thesis eq. 3.7,
// Fig. 3.14; camera/sem_optics.h for the units).
//
// f_px,i = lambda M_i (d_w,i + d_o) w_i is linear in (a, b) = (lambda, lambda d_o) once divided
// by M_i w_i:  y_i = f_px,i / (M_i w_i) = a d_w,i + b,  sigma_y,i = f_sigma_px,i / (M_i w_i).
// The fit is weighted least squares on y (the same minimum as the weighted fit of f itself in
// lambda, d_o), its covariance carried to (lambda, d_o = b / a) by the Jacobian, and scaled by
// the reduced chi-square when that exceeds 1 (the calibrations scatter more than their sigmas
// say). Intervals: estimate +- t sigma, t the two-sided Student quantile with n - 2 degrees of
// freedom at `confidence`.
//
// Outliers: a least-median start over every pair of calibrations (the line through the pair
// whose median |y_i - line| / sigma_y,i is least), a robust scale s = 1.4826 median of those
// normalised residuals (at least 1: sigmas are not shrunk), then calibrations whose
// |normalised residual| / s exceeds outlier_threshold are flagged, the rest refitted by
// weighted least squares, and the flagging repeated on the refit until it settles.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "semvis/camera/sem_optics.h"

namespace semvis {

// One calibration: its focal length and the setting it was made at.
struct OpticsSample {
  std::string source;        // names it in messages and the output (a file name)
  double f_px = 0;
  double f_sigma_px = 0;     // > 0
  double magnification = 0;  // > 0
  double working_distance_m = 0;
  int width = 0;             // image width, pixels
};

struct OpticsFitOptions {
  int min_samples = 12;            // the thesis's twelve calibrations (sec. 3.5)
  double confidence = 0.95;
  double outlier_threshold = 3.0;  // |normalised residual| / robust scale
  int max_rounds = 10;             // flag-and-refit rounds
  std::string Problem() const;     // the first bad field and its value; empty when valid
  bool Check() const { return Problem().empty(); }
};

struct OpticsResidual {
  std::string source;
  double f_px = 0, f_sigma_px = 0, magnification = 0, working_distance_m = 0;
  int width = 0;
  double f_model_px = 0;     // lambda M (d_w + d_o) w at the fit
  double residual_px = 0;    // f_px - f_model_px
  double normalised = 0;     // residual_px / f_sigma_px
  bool outlier = false;
};

struct OpticsFitResult {
  double lambda_per_m = 0;
  double offset_m = 0;       // d_o
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();  // (lambda, d_o), scaled (see above)
  double lambda_sigma_per_m = 0, offset_sigma_m = 0;
  double lambda_lo_per_m = 0, lambda_hi_per_m = 0;       // the confidence interval
  double offset_lo_m = 0, offset_hi_m = 0;
  double correlation = 0;
  double reduced_chi2 = 0;   // of the inliers, before scaling
  double robust_scale = 1;   // s above, at the last round
  double t_quantile = 0;
  double confidence = 0;
  int dof = 0;               // inliers - 2
  int inliers = 0, outliers = 0;
  std::vector<OpticsResidual> residuals;  // one per sample, in input order

  // The fitted model; the aperture (not fitted) from `base`.
  SemOptics Optics(const SemOptics& base = {}) const;
};

// Throws InvalidArgument for bad options, fewer than min_samples samples, a sample with
// non-positive or non-finite values (named by its source), working distances all alike (d_o
// and lambda not separable), or fewer than 3 inliers left.
OpticsFitResult FitOptics(const std::vector<OpticsSample>& samples, const OpticsFitOptions& options = {});

// optics.json: {"lambda_per_m", "offset_m", their sigmas and intervals ("lambda_ci_per_m",
// "offset_ci_m": [lo, hi]), "covariance" [[...], [...]], "correlation", "confidence",
// "t_quantile", "dof", "reduced_chi2", "robust_scale", "inliers", "outliers",
// "calibrations": [{"file", "f_px", "f_sigma_px", "magnification", "working_distance_m",
// "width", "f_model_px", "residual_px", "normalised_residual", "outlier"}],
// "tool": {"name": "semvis optics-fit"}}.
std::string OpticsFitToJson(const OpticsFitResult& result);
void WriteOpticsFitFile(const std::filesystem::path& path, const OpticsFitResult& result);

}  // namespace semvis
