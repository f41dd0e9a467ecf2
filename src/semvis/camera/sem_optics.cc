#include "semvis/camera/sem_optics.h"

#include <cmath>
#include <limits>

#include "semvis/core/check.h"

namespace semvis {
namespace {

void CheckImagingArgs(const SemOptics& optics, double magnification, int width) {
  SEMVIS_CHECK(optics.Check(), "SemOptics: lambda_per_m and aperture_half_angle_rad must be "
                               "positive and finite, offset_m finite");
  SEMVIS_CHECK(std::isfinite(magnification) && magnification > 0,
               "magnification must be a positive number, got " << magnification);
  SEMVIS_CHECK(width > 0, "width must be positive, got " << width);
}

double PivotDistanceM(const SemOptics& optics, double wd_m) {
  SEMVIS_CHECK(std::isfinite(wd_m) && wd_m > 0,
               "working distance must be a positive number of metres, got " << wd_m);
  const double z0 = wd_m + optics.offset_m;
  SEMVIS_CHECK(z0 > 0, "working distance + offset must be positive, got " << z0 << " m");
  return z0;
}

// Distance (px) from the principal point ((w-1)/2, (h-1)/2) to a corner pixel centre.
double HalfDiagonalPx(int width, int height) {
  return 0.5 * std::hypot(width - 1.0, height - 1.0);
}

}  // namespace

bool SemOptics::Check() const {
  return std::isfinite(lambda_per_m) && lambda_per_m > 0 && std::isfinite(offset_m) &&
         std::isfinite(aperture_half_angle_rad) && aperture_half_angle_rad > 0;
}

double SemOptics::FocalLengthPx(double magnification, double wd_m, int width) const {
  CheckImagingArgs(*this, magnification, width);
  return lambda_per_m * magnification * PivotDistanceM(*this, wd_m) * width;  // Eq. 3.7
}

double SemOptics::PixelSizeM(double magnification, int width) const {
  CheckImagingArgs(*this, magnification, width);
  return 1.0 / (lambda_per_m * magnification * width);
}

PerspectiveCamera SemOptics::Perspective(double magnification, double wd_m, int width,
                                         int height) const {
  SEMVIS_CHECK(height > 0, "height must be positive, got " << height);
  const double f = FocalLengthPx(magnification, wd_m, width);
  PerspectiveCamera cam;
  cam.fu = f;
  cam.fv = f;
  cam.s = 0;
  cam.u0 = 0.5 * (width - 1);
  cam.v0 = 0.5 * (height - 1);
  cam.width = width;
  cam.height = height;
  return cam;
}

ParallelCamera SemOptics::Parallel(double magnification, double wd_m, int width,
                                   int height) const {
  SEMVIS_CHECK(height > 0, "height must be positive, got " << height);
  PivotDistanceM(*this, wd_m);  // same preconditions as the perspective model
  ParallelCamera cam;
  cam.k = 1.0 / PixelSizeM(magnification, width);
  cam.s = 0;
  cam.u0 = 0.5 * (width - 1);
  cam.v0 = 0.5 * (height - 1);
  cam.width = width;
  cam.height = height;
  return cam;
}

double SemOptics::DepthOfFieldM(double magnification, int width) const {
  return PixelSizeM(magnification, width) / aperture_half_angle_rad;
}

SemOptics::RegimeAnswer SemOptics::Regime(double magnification, double wd_m, int width, int height,
                                          double depth_range_m, double tolerance_px) const {
  CheckImagingArgs(*this, magnification, width);
  SEMVIS_CHECK(height > 0, "height must be positive, got " << height);
  SEMVIS_CHECK(std::isfinite(tolerance_px) && tolerance_px > 0,
               "tolerance_px must be a positive number, got " << tolerance_px);
  SEMVIS_CHECK(std::isfinite(depth_range_m),
               "depth range must be a finite number, got " << depth_range_m);
  const double z0 = PivotDistanceM(*this, wd_m);
  const double r_max = HalfDiagonalPx(width, height);

  RegimeAnswer answer;
  answer.depth_range_m = depth_range_m > 0 ? depth_range_m : DepthOfFieldM(magnification, width);
  const double half_range = 0.5 * answer.depth_range_m;
  // A point imaged at radius r at z0 sits at lateral offset r*z0/f; at depth z the
  // perspective image radius is r*z0/z and the parallel one stays r: error r*(z0-z)/z,
  // largest on the near side z = z0 - R/2.
  answer.max_error_px = half_range < z0 ? r_max * half_range / (z0 - half_range)
                                        : std::numeric_limits<double>::infinity();
  answer.parallel_ok = answer.max_error_px <= tolerance_px;
  answer.switch_magnification = (r_max + tolerance_px) /
                                (2.0 * tolerance_px * aperture_half_angle_rad * lambda_per_m *
                                 width * z0);
  return answer;
}

}  // namespace semvis
