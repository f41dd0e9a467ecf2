// Dense disparity of one rectified pair: pre-filter, cv::StereoSGBM, left-right check and
// sub-pixel refinement with a per-pixel sigma (options in dense/dense.h).
//
// Disparity d = x_a - x_b (rectified pixels; a is the left image), NaN where there is none.
// Refinement: Gauss-Newton on E(delta) = sum_w (A(x) - B(x - d - delta))^2 of the locally
// normalised images over a (2r+1)^2 window w (window sums by box filters, each pixel at its
// own d), from SGBM's d; sigma_d^2 = (E_min / (n - 1)) / sum_w g^2, g = dB/dx, the variance of
// a least-squares shift estimate. Pixels whose refinement moves d by more than
// max_refine_step_px, or whose sigma exceeds max_disparity_sigma_px, are dropped.
#pragma once

#include "semvis/core/image.h"
#include "semvis/dense/dense.h"
#include "semvis/dense/rectification.h"

namespace semvis {

// (x - mean) / sqrt(variance + 1) over a (2r+1)^2 box (reflected borders); grey levels.
ImageF32 LocalNormalize(const ImageU8& image, int radius_px);
// The number of pixels in the (2r+1)^2 box darker than the centre (reflected borders); r <= 7.
ImageU8 RankTransform(const ImageU8& image, int radius_px);

// One frame, pre-filtered once for all its pairs.
struct FilteredImage {
  ImageU8 sgbm;        // SGBM's input (the pre-filter's output as 8 bits)
  ImageF32 normalized; // LocalNormalize, for the refinement
};
FilteredImage FilterImage(const ImageU8& image, const DenseOptions& options);

struct RectifiedPair {
  ImageU8 a, b;                 // SGBM inputs on the canvas
  ImageF32 a_normalized, b_normalized;
  ImageU8 a_mask, b_mask;       // 255 where the canvas pixel lies inside the image
};
RectifiedPair WarpPair(const FilteredImage& a, const FilteredImage& b,
                       const Rectification& rectification);

struct DisparityMap {
  ImageF32 disparity;  // NaN: none
  ImageF32 sigma;      // pixels, where disparity is set
  long pixels = 0, sgbm_valid = 0, lr_consistent = 0, refined = 0;
  double median_sigma_px = 0.0;
};

// min_disparity any integer, num_disparities a positive multiple of 16.
DisparityMap MatchPair(const RectifiedPair& pair, int min_disparity, int num_disparities,
                       const DenseOptions& options);

}  // namespace semvis
