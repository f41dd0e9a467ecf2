// Dense reconstruction from a sparse result (issue 17, items 3 and 5): pair selection from the
// cameras, rectification, SGBM disparity with a pre-filter, left-right check and sub-pixel
// refinement, triangulation with per-point sigmas, and multi-view fusion into one cloud.
//
// Input: a Reconstruction (sfm/reconstruction.h; scaled-orthographic or perspective cameras) and
// the images it was computed from, indexed as frames[f].image_index indexes them (8-bit grey, all
// of one size). Output positions are in the reconstruction's world frame and units (metres when
// reconstruction.units == "m", i.e. world_unit_m > 0; pixels at the mean magnification
// otherwise). Pixel (0, 0) is the centre of the top-left pixel.
//
// Per pair (a, b): the rectified images put corresponding points on one row; disparity
// d = x_a - x_b in rectified pixels (OpenCV's convention, a is the left image). Affine cameras:
// rectified a is a rotation of image a, rectified b an affine map of image b that agrees with it
// on the plane through the sparse centroid perpendicular to the mean viewing direction, so that
// d is proportional to the height above that plane (dense/rectification.h).
// Fusion: a point is kept when at least `min_agreeing_pairs` pairs (its own included) measure it
// within the consistency tolerance; it is the inverse-variance mean of those measurements.
//
// Bad input (throws InvalidArgument): options that fail Check(), images missing for a frame or
// of different sizes. Expected outcomes are a status with a reason: fewer than 2 frames, no pair
// inside the baseline window, no point left after fusion.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

// Before SGBM, both rectified images are transformed so that SEM contrast drift and charging
// (slowly varying gain and offset) cost nothing: local normalisation (x - mean) / std over a
// (2r+1)^2 box, or the rank transform (the number of pixels in the box darker than the centre,
// Zabih & Woodfill 1994), a non-parametric transform like the census.
enum class DensePrefilter { kNone, kLocalNormalization, kRank };

enum class DenseStatus { kOk, kTooFewFrames, kNoBaseline, kNoPoints };

struct DenseOptions {
  // Pair selection: frames i < j (in series order) at most max_frame_gap apart, with the angle
  // between their viewing directions in [min_baseline_deg, max_baseline_deg]; each frame is the
  // left image of at most max_pairs_per_frame pairs (the nearest first).
  double min_baseline_deg = 2.5;
  double max_baseline_deg = 15.0;
  int max_frame_gap = 2;
  int max_pairs_per_frame = 2;

  DensePrefilter prefilter = DensePrefilter::kLocalNormalization;
  int prefilter_radius_px = 7;

  // cv::StereoSGBM: block size (odd), smoothness P1 = p1 * block^2, P2 = p2 * block^2.
  int block_size = 5;
  int p1 = 8;
  int p2 = 32;
  int uniqueness_ratio = 10;
  int speckle_window = 100;  // 0: no speckle filter
  int speckle_range_px = 2;
  // Disparity search range: the sparse points' disparities (0.5th-99.5th percentile), widened by
  // range_margin_fraction of their span and range_margin_px on each side; at most max_disparities.
  double range_margin_fraction = 0.2;
  double range_margin_px = 8.0;
  int max_disparities = 512;

  double lr_max_diff_px = 1.0;  // left-right check: |d_ab(x) - d_ba(x - d_ab)|

  // Sub-pixel refinement: Gauss-Newton on the SSD of the pre-filtered images over a
  // (2r+1)^2 window; sigma_d^2 = residual variance / sum of squared x gradients.
  int refine_radius_px = 3;
  int refine_iterations = 1;  // more diverge: each window mixes its neighbours' updates
  double max_refine_step_px = 1.0;  // a larger total change rejects the pixel
  double max_disparity_sigma_px = 0.5;

  // Fusion: measurements agree when their distance is below
  // max(consistency_sigmas * sqrt(sigma_1^2 + sigma_2^2), consistency_min_px / scale).
  double consistency_sigmas = 3.0;
  double consistency_min_px = 0.5;
  int min_agreeing_pairs = 2;
  int normal_radius_px = 2;  // PCA over the fused points in a (2r+1)^2 grid window

  int threads = 0;  // OpenCV and fusion threads; 0: the hardware's

  std::string Problem() const;  // empty when valid, else the field and its value
  bool Check() const { return Problem().empty(); }
};

struct DensePoint {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // world units
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();    // unit, towards the cameras; 0: unknown
  std::uint8_t grey = 0;                               // mean over the frames that see it
  float sigma = 0.0f;  // world units: standard deviation along the depth, from the disparity sigmas
  std::uint8_t pairs = 0;  // agreeing pairs
  std::uint8_t views = 0;  // distinct frames of those pairs
};

struct DensePairStats {
  int frame_a = 0, frame_b = 0;  // indices into reconstruction.frames
  double baseline_deg = 0.0;
  int min_disparity = 0, num_disparities = 0;
  long pixels = 0;              // rectified pixels inside both images
  long sgbm_valid = 0;          // after SGBM's uniqueness and speckle filters
  long lr_consistent = 0;       // after the left-right check
  long refined = 0;             // after sub-pixel refinement and the sigma bound
  double median_sigma_px = 0.0; // disparity sigma of the refined pixels
  long fused = 0;               // measurements that entered a kept point
  double consistency_px = 0.0;  // mean |projection of the fused point - this pair's pixel|, both views
  double seconds = 0.0;         // wall clock, rectification to refinement
};

struct DenseResult {
  DenseStatus status = DenseStatus::kNoPoints;
  std::string reason;  // why not kOk, or notes
  std::vector<DensePoint> points;
  std::vector<DensePairStats> pairs;
  double mean_consistency_px = 0.0;  // over the pairs' fused measurements
  long measurements = 0;             // refined pixels over all pairs
  long inconsistent = 0;             // measurements no other pair confirmed
  long redundant = 0;                // measurements confirmed only by ones already in a point
  double fusion_seconds = 0.0;
  bool ok() const { return status == DenseStatus::kOk; }
};

const char* ToString(DenseStatus status);
const char* ToString(DensePrefilter prefilter);

DenseResult RunDense(const Reconstruction& reconstruction, const std::vector<ImageU8>& images,
                     const DenseOptions& options);

}  // namespace semvis
