#include "semvis/dense/disparity.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>
#include <algorithm>

#include "semvis/dense/dense_test_util.h"

namespace semvis {
namespace {

// A rectified pair of a tilted textured plane: disparity d(x, y) = d0 + gx x + gy y in a's
// pixels; b (optionally with a gain and offset ramp, as charging makes) shows at x - d what a
// shows at x.
struct PlanePair {
  RectifiedPair pair;
  double d0 = 3.0, gx = 0.02, gy = -0.01;
  double Truth(int x, int y) const { return d0 + gx * x + gy * y; }
};

PlanePair MakePlanePair(int w, int h, double noise, bool charging, const DenseOptions& options) {
  PlanePair out;
  const testing::Texture texture(3);
  std::mt19937 rng(11);
  std::normal_distribution<double> gauss(0.0, noise);
  ImageU8 a(w, h), b(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      a(x, y) = testing::ToGrey(texture(x, y) + gauss(rng));
      const double xa = (x + out.d0 + out.gy * y) / (1 - out.gx);  // where a shows it
      const double gain = charging ? 0.6 + 0.8 * x / w : 1.0;
      const double offset = charging ? 30.0 * y / h - 15.0 : 0.0;
      b(x, y) = testing::ToGrey(gain * (texture(xa, y) - 128) + 128 + offset + gauss(rng));
    }
  }
  const FilteredImage fa = FilterImage(a, options), fb = FilterImage(b, options);
  out.pair.a = fa.sgbm;
  out.pair.b = fb.sgbm;
  out.pair.a_normalized = fa.normalized;
  out.pair.b_normalized = fb.normalized;
  out.pair.a_mask = ImageU8(w, h, 255);
  out.pair.b_mask = ImageU8(w, h, 255);
  return out;
}

struct Errors {
  double mean_abs = 0, median_abs = 0, rms = 0, coverage = 0;
};

Errors Measure(const PlanePair& p, const DisparityMap& m, int margin) {
  Errors e;
  long n = 0, inside = 0;
  std::vector<double> abs_errors;
  for (int y = margin; y < m.disparity.height() - margin; ++y) {
    for (int x = margin + 32; x < m.disparity.width() - margin; ++x) {
      ++inside;
      const float d = m.disparity(x, y);
      if (!std::isfinite(d)) continue;
      const double err = d - p.Truth(x, y);
      e.mean_abs += std::abs(err);
      abs_errors.push_back(std::abs(err));
      e.rms += err * err;
      ++n;
    }
  }
  e.mean_abs /= n;
  e.rms = std::sqrt(e.rms / n);
  e.coverage = static_cast<double>(n) / inside;
  std::nth_element(abs_errors.begin(), abs_errors.begin() + n / 2, abs_errors.end());
  e.median_abs = abs_errors[n / 2];
  return e;
}

// Noise 3 grey levels on a texture of 30 (SNR 10): 7 x 7 windows give about 0.06 px.
TEST(Disparity, TiltedPlaneWithinATenthOfAPixel) {
  DenseOptions options;
  const PlanePair p = MakePlanePair(320, 240, 3.0, false, options);
  const DisparityMap m = MatchPair(p.pair, -8, 32, options);
  const Errors e = Measure(p, m, 8);
  EXPECT_GT(e.coverage, 0.9);
  EXPECT_LT(e.median_abs, 0.07);
  EXPECT_LT(e.rms, 0.11);
  // The sigma estimate is of the size of the actual error.
  EXPECT_GT(m.median_sigma_px, 0.2 * e.rms);
  EXPECT_LT(m.median_sigma_px, 5.0 * e.rms);
  EXPECT_GE(m.sgbm_valid, m.lr_consistent);
  EXPECT_GE(m.lr_consistent, m.refined);
}

// The refinement is what brings SGBM's parabola bias (pixel locking) and 1/16 px steps down:
// measured rms 0.144 -> 0.094 px, median 0.110 -> 0.056 px.
TEST(Disparity, RefinementImprovesOnSgbm) {
  DenseOptions raw;
  raw.refine_iterations = 0;
  raw.max_disparity_sigma_px = 1e3;
  DenseOptions refined;
  const PlanePair p = MakePlanePair(320, 240, 3.0, false, refined);
  const Errors e_raw = Measure(p, MatchPair(p.pair, -8, 32, raw), 8);
  const Errors e_refined = Measure(p, MatchPair(p.pair, -8, 32, refined), 8);
  EXPECT_LT(e_refined.rms, 0.75 * e_raw.rms);
  EXPECT_LT(e_refined.median_abs, 0.6 * e_raw.median_abs);
}

// A gain ramp of 0.6-1.4 and an offset ramp of +-15 grey levels in one image (charging):
// local normalisation and the rank transform keep the plane.
TEST(Disparity, ChargingRampWithPrefilter) {
  for (DensePrefilter f : {DensePrefilter::kLocalNormalization, DensePrefilter::kRank}) {
    DenseOptions options;
    options.prefilter = f;
    const PlanePair p = MakePlanePair(320, 240, 3.0, true, options);
    const Errors e = Measure(p, MatchPair(p.pair, -8, 32, options), 8);
    EXPECT_GT(e.coverage, 0.85) << ToString(f);
    EXPECT_LT(e.rms, 0.13) << ToString(f);
    EXPECT_LT(e.median_abs, 0.08) << ToString(f);
  }
}

TEST(Disparity, RankTransformCountsDarkerNeighbours) {
  ImageU8 image(5, 5, 10);
  image(2, 2) = 20;
  image(1, 1) = 30;
  const ImageU8 rank = RankTransform(image, 1);
  EXPECT_EQ(rank(2, 2), 7);  // 8 neighbours, one brighter
  EXPECT_EQ(rank(1, 1), 8);
  EXPECT_EQ(rank(3, 3), 0);
}

TEST(Disparity, BadRangeThrows) {
  DenseOptions options;
  const PlanePair p = MakePlanePair(64, 48, 0.0, false, options);
  EXPECT_THROW(MatchPair(p.pair, 0, 20, options), InvalidArgument);
}

}  // namespace
}  // namespace semvis
