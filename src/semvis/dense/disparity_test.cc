#include "semvis/dense/disparity.h"

#include <gtest/gtest.h>

#include <cmath>

#include "semvis/dense/dense_test_util.h"

namespace semvis {
namespace {

using testing::Errors;
using testing::MakePlanePair;
using testing::Measure;
using testing::PlanePair;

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
