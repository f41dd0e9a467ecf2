// Tracker behaviours added for issue 4's open acceptance items: the tracker's own edge
// bias on a noise-free image, loss detection that judges each image on its own, coarse-to-
// fine search from far starts, constant-velocity prediction, and their options in JSON.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "semvis/track/smoothing.h"
#include "semvis/track/track_test_util.h"
#include "semvis/track/tracker.h"
#include "semvis/track/tracker_io.h"

namespace semvis {
namespace {

using semvis::testing::MakeBox;
using semvis::testing::RenderSupersampled;
using semvis::testing::TestParallel;

constexpr double kUm = 1e-6;

// A 40 x 30 um plate, rotated so no edge is axis-aligned, its corner off the pixel grid.
SE3 PlatePose(double du_px = 0, double dv_px = 0, double angle = 0) {
  return SE3(SO3::Exp(Eigen::Vector3d(0, 0, 0.2 + angle)),
             Eigen::Vector3d((-20.13 + 0.2 * du_px) * kUm, (-15.07 + 0.2 * dv_px) * kUm, 0.01));
}

ImageU16 AddNoise(ImageU16 image, double sigma, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  for (int v = 0; v < image.height(); ++v) {
    for (int u = 0; u < image.width(); ++u) {
      image(u, v) = static_cast<std::uint16_t>(std::clamp(image(u, v) + noise(rng), 0.0, 65535.0));
    }
  }
  return image;
}

// Largest image displacement of the plate's corners between two poses (px).
double CornerErrorPx(const Camera& camera, const SE3& a, const SE3& b) {
  double worst = 0;
  for (const Eigen::Vector3d& c : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(40 * kUm, 0, 0),
                                   Eigen::Vector3d(0, 30 * kUm, 0), Eigen::Vector3d(40 * kUm, 30 * kUm, 0)}) {
    worst = std::max(worst, (Project(camera, a * c) - Project(camera, b * c)).norm());
  }
  return worst;
}

// The tracker's own bias: on an anti-aliased, noise-free render (8x8 supersampling, so each
// step edge sits at its true sub-pixel position) the search at the true pose finds every edge
// at distance ~0, and tracking from the truth stays there.
TEST(TrackerBias, NoiseFreeStepEdgesAreFoundWhereTheModelSaysAndTheTruthIsAFixedPoint) {
  const Camera camera = TestParallel();
  const TriangleMesh box = MakeBox(40 * kUm, 30 * kUm, 3 * kUm);
  const SE3 truth = PlatePose();
  const ImageU16 image = RenderSupersampled(camera, {{&box, truth, 0}}, 8);
  TrackerOptions options;
  options.se2 = true;
  ImageF32 smoothed, scratch;
  std::vector<float> row;
  SmoothCounts(image.view(), GaussianKernel(options.smoothing_sigma_px), 1.0f / 65535.0f, &row, &scratch,
               &smoothed);
  std::vector<EdgeModel> models;
  models.push_back(BuildEdgeModel(box));
  std::vector<double> spacing;
  std::vector<EdgeSample> samples;
  const std::vector<SE3> poses = {truth};
  SampleVisibleEdges(camera, models, poses, options.sampling, &spacing, &samples);
  ASSERT_GT(samples.size(), 50u);
  double sum = 0, worst = 0;
  for (const EdgeSample& s : samples) {
    const EdgeObservation o = SearchAlongNormal(smoothed.view(), s.pixel, s.normal, options.search);
    ASSERT_TRUE(o.found);
    sum += o.distance_px;
    worst = std::max(worst, std::abs(o.distance_px));
  }
  EXPECT_LT(std::abs(sum / samples.size()), 0.02);  // px: no systematic offset
  EXPECT_LT(worst, 0.1);                            // px: 8x8 supersampling quantises to 1/8 px
  Tracker tracker(camera, {BuildEdgeModel(box)}, {truth}, options);
  TrackResult r;
  for (int i = 0; i < 3; ++i) r = tracker.Track(image.view());
  EXPECT_LT(CornerErrorPx(camera, r.bodies[0].camera_from_model, truth), 0.03);
}

// A thin bright facet that comes and goes, charging or a brightness change can halve an
// edge's contrast between two images; the fit is as good as before, so the body is not lost.
// The edge vanishing (a flat image) still is.
TEST(TrackerLoss, EdgeContrastHalvingIsNotALossButAVanishedEdgeIs) {
  const Camera camera = TestParallel();
  const TriangleMesh box = MakeBox(40 * kUm, 30 * kUm, 3 * kUm);
  const SE3 truth = PlatePose();
  const ImageU16 strong = AddNoise(RenderSupersampled(camera, {{&box, truth, 0}}, 4, 40000, 10000), 1500, 5);
  const ImageU16 weak = AddNoise(RenderSupersampled(camera, {{&box, truth, 0}}, 4, 22000, 10000), 1500, 6);
  const ImageU16 flat = AddNoise(ImageU16(512, 512, 10000), 1500, 7);
  TrackerOptions options;
  options.se2 = true;
  Tracker tracker(camera, {BuildEdgeModel(box)}, {truth}, options);
  for (int i = 0; i < 5; ++i) ASSERT_EQ(tracker.Track(strong.view()).bodies[0].status, TrackStatus::kOk);
  for (int i = 0; i < 3; ++i) {
    const TrackResult r = tracker.Track(weak.view());
    EXPECT_EQ(r.bodies[0].status, TrackStatus::kOk) << r.bodies[0].reason;
    EXPECT_GT(r.bodies[0].found_fraction, 0.8);
  }
  const TrackResult r = tracker.Track(flat.view());
  EXPECT_EQ(r.bodies[0].status, TrackStatus::kLost);
  EXPECT_LT(r.bodies[0].found_fraction, 0.3);
}

// Starts 20 px off and 0.03 rad turned, beyond the fine +-10 px search: coarse to fine brings
// them to the truth. The fine search alone gets there from (-17, 18) since the absolute RMS loss
// test is off by default (it used to reset such a start every image), but not from (20, -14).
TEST(TrackerCoarseToFine, FarStartsConvergeOnlyWithTheCoarseSearch) {
  const Camera camera = TestParallel();
  const TriangleMesh box = MakeBox(40 * kUm, 30 * kUm, 3 * kUm);
  const SE3 truth = PlatePose();
  const ImageU16 image = AddNoise(RenderSupersampled(camera, {{&box, truth, 0}}, 4), 1500, 9);
  TrackerOptions options;
  options.se2 = true;
  options.search.half_length_px = 10;
  options.sampling.border_px = 12;
  options.max_iterations = options.min_iterations = 1;
  options.loss.max_motion_px = 1e3;
  for (const auto& [du, dv, angle] : {std::tuple{20.0, -14.0, 0.03}, std::tuple{-17.0, 18.0, -0.03}}) {
    const SE3 start = PlatePose(du, dv, angle);
    double error[2];
    for (int coarse : {40, 0}) {
      options.coarse_half_length_px = coarse;
      Tracker tracker(camera, {BuildEdgeModel(box)}, {start}, options);
      TrackResult r;
      for (int it = 0; it < 15; ++it) r = tracker.Track(image.view());
      error[coarse == 0] = CornerErrorPx(camera, r.bodies[0].camera_from_model, truth);
    }
    EXPECT_LT(error[0], 0.1) << du << " " << dv;
    if (du > 0) {
      EXPECT_GT(error[1], 1.0) << du << " " << dv;
    }
  }
}

// A plate moving 9 px per image with a +-6 px search: the prediction from the last two good
// poses keeps it; without it the motion exceeds the search.
TEST(TrackerPrediction, ConstantVelocityKeepsAFastTarget) {
  const Camera camera = TestParallel();
  const TriangleMesh box = MakeBox(40 * kUm, 30 * kUm, 3 * kUm);
  for (bool predict : {true, false}) {
    TrackerOptions options;
    options.se2 = true;
    options.search.half_length_px = 6;
    options.coarse_half_length_px = 0;
    options.sampling.border_px = 8;
    options.motion_prediction = predict;
    // Two slow images first (1 px each) give the velocity; then 9 px per image.
    std::vector<double> shift = {0, 1, 2, 11, 20, 29, 38, 47};
    Tracker tracker(camera, {BuildEdgeModel(box)}, {PlatePose()}, options);
    double worst = 0;
    for (std::size_t f = 0; f < shift.size(); ++f) {
      // Uneven image times: the 9 px steps take 9 time units, so the prediction scales.
      const double t = f < 3 ? static_cast<double>(f) : 2.0 + 9.0 * (f - 2);
      const SE3 truth = PlatePose(shift[f], 0.4 * shift[f]);
      const ImageU16 image = AddNoise(RenderSupersampled(camera, {{&box, truth, 0}}, 2), 1000, 20 + f);
      const TrackResult r = tracker.Track(image.view(), t);
      worst = std::max(worst, CornerErrorPx(camera, r.bodies[0].camera_from_model, truth));
    }
    if (predict) {
      EXPECT_LT(worst, 0.3);
    } else {
      EXPECT_GT(worst, 3.0);
    }
  }
}

TEST(TrackerOptionsJson, NewOptionsAreReadAndValidated) {
  const TrackerOptions o = TrackerOptionsFromJson(
      R"({"coarse_half_length_px": 30, "motion_prediction": true, "loss": {"found_contrast": 5},
          "weights": {"min_sigma_px": 0.1}, "sampling": {"min_spacing_px": 2}})",
      "test.json");
  EXPECT_EQ(o.coarse_half_length_px, 30);
  EXPECT_TRUE(o.motion_prediction);
  EXPECT_EQ(o.loss.found_contrast, 5.0);
  EXPECT_EQ(o.weights.min_sigma_px, 0.1);
  EXPECT_EQ(o.sampling.min_spacing_px, 2.0);
  // Coarse shorter than the fine search, or beyond the longest line: out of range.
  EXPECT_THROW(TrackerOptionsFromJson(R"({"coarse_half_length_px": 5})", "t.json"), InvalidArgument);
  EXPECT_THROW(TrackerOptionsFromJson(R"({"coarse_half_length_px": 65})", "t.json"), InvalidArgument);
  EXPECT_THROW(TrackerOptionsFromJson(R"({"loss": {"found_contrast": 0}})", "t.json"), InvalidArgument);
  EXPECT_THROW(TrackerOptionsFromJson(R"({"motion_prediction": 1})", "t.json"), InvalidArgument);
  // 4294967297 would wrap to 1 in an int and pass the range check.
  try {
    TrackerOptionsFromJson(R"({"max_iterations": 4294967297})", "t.json");
    ADD_FAILURE() << "no error";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("t.json: max_iterations: expected an integer"), std::string::npos) << e.what();
  }
  EXPECT_THROW(TrackerOptionsFromJson(R"({"search": {"half_length_px": -4294967284}})", "t.json"), InvalidArgument);
  TrackerOptions off;
  off.coarse_half_length_px = 0;
  EXPECT_TRUE(off.Check());
}

}  // namespace
}  // namespace semvis
