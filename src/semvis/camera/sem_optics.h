// The SEM focal model (thesis sec. 3.3, eq. 3.7): f = lambda * M * (d_w + d_o).
//
// Units: the vendor's magnification M refers to a display of width D_ref (metres), so the
// horizontal field width at the working plane is D_ref / M and
//   f_px = lambda_per_m * M * (d_w + d_o) * width_px,   lambda_per_m = 1 / D_ref,
//   pixel size at the working plane = 1 / (lambda_per_m * M * width_px) metres.
// d_w: working distance (metres), d_o: offset from the final lens to the virtual pivot of the
// scan (metres, to be calibrated). Depths z are measured from that pivot: z0 = d_w + d_o.
#pragma once

#include "semvis/camera/camera.h"

namespace semvis {

struct SemOptics {
  // Zeiss sample in shared/data/real: HFW 114.3 um at 1000x over 2048 px -> D_ref 0.1143 m.
  double lambda_per_m = 1.0 / 0.1143;
  // Typical lens-to-pivot offset; calibrate per instrument (sec. 3.4).
  double offset_m = 0.040;
  // Beam convergence half-angle: a 30 um aperture at ~15 mm.
  double aperture_half_angle_rad = 1e-3;

  bool Check() const;  // finite, lambda > 0, aperture > 0

  // Eq. 3.7, in pixels. Preconditions (checked): M > 0, wd_m + offset_m > 0, width > 0.
  double FocalLengthPx(double magnification, double wd_m, int width) const;
  // 1 / (lambda * M * width): metres per pixel at the working plane.
  double PixelSizeM(double magnification, int width) const;
  // fu = fv = f, s = 0, principal point at the image centre ((w-1)/2, (h-1)/2).
  PerspectiveCamera Perspective(double magnification, double wd_m, int width, int height) const;
  // k = 1 / pixel size (= f / z0), principal point at the image centre.
  ParallelCamera Parallel(double magnification, double wd_m, int width, int height) const;
  // Depth range over which the beam spreads over less than one pixel: pixel size / half-angle
  // (the beam diameter grows by 2*alpha per unit defocus, one pixel at +-DOF/2).
  double DepthOfFieldM(double magnification, int width) const;

  // Sec. 3.3: when may the parallel model replace the perspective one?
  struct RegimeAnswer {
    // Largest image-plane difference (px) between perspective and parallel (k = f / z0) for
    // points anywhere in the image with depth z0 +- R/2: r_max * (R/2) / (z0 - R/2), r_max
    // the distance from the principal point to the corner pixel centres. Infinite when
    // R/2 >= z0.
    double max_error_px = 0;
    bool parallel_ok = false;  // max_error_px <= tolerance_px
    // Magnification above which points within the depth of field move less than the
    // tolerance. With R = DOF = 1/(lambda M w alpha) and error = tol:
    //   M_switch = (r_max + tol) / (2 * tol * alpha * lambda * w * z0).
    double switch_magnification = 0;
    double depth_range_m = 0;  // R actually used
  };
  // depth_range_m <= 0: use DepthOfFieldM(M, width). tolerance_px > 0.
  RegimeAnswer Regime(double magnification, double wd_m, int width, int height,
                      double depth_range_m, double tolerance_px = 1.0) const;
};

}  // namespace semvis
