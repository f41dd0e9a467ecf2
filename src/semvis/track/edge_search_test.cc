#include "semvis/track/edge_search.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "semvis/track/visible_edges.h"
#include "semvis/track/weights.h"

namespace semvis {
namespace {

// A smooth vertical step edge at u = edge_u (an erf profile of width sigma).
ImageF32 StepImage(double edge_u, double sigma = 1.0, int w = 64, int h = 32) {
  ImageF32 image(w, h);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u)
      image(u, v) = static_cast<float>(0.2 + 0.5 * 0.5 * (1.0 + std::erf((u - edge_u) / (std::sqrt(2.0) * sigma))));
  return image;
}

TEST(EdgeSearch, FindsSubPixelStepAlongNormal) {
  for (double edge_u : {30.0, 30.25, 30.5, 31.8}) {
    const ImageF32 image = StepImage(edge_u);
    EdgeSearchOptions options;
    options.half_length_px = 10;
    const EdgeObservation o = SearchAlongNormal(image.view(), {28.0, 16.0}, {1.0, 0.0}, options);
    ASSERT_TRUE(o.found);
    EXPECT_NEAR(o.distance_px, edge_u - 28.0, 0.06) << edge_u;
    EXPECT_EQ(o.edge_count, 1);
    // Searching with the opposite normal gives the opposite sign.
    const EdgeObservation back = SearchAlongNormal(image.view(), {28.0, 16.0}, {-1.0, 0.0}, options);
    EXPECT_NEAR(back.distance_px, -(edge_u - 28.0), 0.06);
  }
}

TEST(EdgeSearch, DiagonalNormal) {
  const ImageF32 image = StepImage(32.0);
  const Eigen::Vector2d n = Eigen::Vector2d(1.0, 1.0).normalized();
  const EdgeObservation o = SearchAlongNormal(image.view(), {30.0, 10.0}, n, EdgeSearchOptions{});
  ASSERT_TRUE(o.found);
  EXPECT_NEAR(o.distance_px * n.x(), 2.0, 0.08);  // the edge is 2 px away along u
}

TEST(EdgeSearch, CountsMultipleEdgesAndSelectsNearest) {
  ImageF32 image(64, 8);
  for (int v = 0; v < 8; ++v)
    for (int u = 0; u < 64; ++u) image(u, v) = (u >= 25 && u < 37) ? 1.0f : 0.0f;  // edges at 24.5, 36.5
  EdgeSearchOptions options;
  options.half_length_px = 12;
  options.threshold = 0.1;
  EdgeObservation o = SearchAlongNormal(image.view(), {34.0, 4.0}, {1.0, 0.0}, options);
  ASSERT_TRUE(o.found);
  EXPECT_EQ(o.edge_count, 2);
  options.selection = EdgeSelection::kNearestAboveThreshold;
  o = SearchAlongNormal(image.view(), {34.0, 4.0}, {1.0, 0.0}, options);
  EXPECT_NEAR(o.distance_px, 2.5, 0.26);
}

TEST(EdgeSearch, FailsNearBorderAndOnFlatImage) {
  const ImageF32 image = StepImage(30.0);
  EXPECT_FALSE(SearchAlongNormal(image.view(), {3.0, 16.0}, {1.0, 0.0}, EdgeSearchOptions{}).found);
  const ImageF32 flat(64, 32, 0.5f);
  EdgeSearchOptions options;
  options.threshold = 0.01;
  EXPECT_FALSE(SearchAlongNormal(flat.view(), {30.0, 16.0}, {1.0, 0.0}, options).found);
}

// An SEM-like edge: substrate 0.25, body 0.5 on the side u > x0(v) = x0 + slope v, brightened by
// 1 + rim exp(-d / decay) with d the distance into the body and clipped beyond 6 px (as an electron
// range is finite), blurred by a Gaussian of sigma and averaged over each pixel's area (numerically,
// 1/8 px steps), plus Gaussian noise. The closed form of the fit is not used to render it.
ImageF32 SemEdgeImage(double x0, double slope, double rim, double decay, double sigma, double noise,
                      unsigned seed, int w = 48, int h = 160) {
  const auto unblurred = [&](double d) {
    if (d < 0) return 0.25;
    return 0.5 * (1.0 + (d < 6.0 ? rim * std::exp(-d / decay) : 0.0));
  };
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0.0, noise);
  ImageF32 image(w, h);
  constexpr int kSub = 8;
  const double step = 1.0 / kSub;
  const double cos_a = 1.0 / std::sqrt(1.0 + slope * slope);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      double sum = 0.0, wsum = 0.0;
      // Distance of the pixel's area samples to the slanted edge, then the Gaussian in 1D along it.
      for (int i = 0; i < kSub; ++i) {
        const double du = u - 0.5 + (i + 0.5) * step;
        const double d0 = (du - x0 - slope * v) * cos_a;
        for (int k = -5 * kSub; k <= 5 * kSub; ++k) {
          const double t = k * step;
          const double g = std::exp(-0.5 * (t / sigma) * (t / sigma));
          sum += g * unblurred(d0 - t);
          wsum += g;
        }
      }
      image(u, v) = static_cast<float>(sum / wsum + (noise > 0 ? gauss(rng) : 0.0));
    }
  }
  return image;
}

struct ProfileRun {
  double raw = 0.0;        // mean located distance along the normal from the true edge, px
  double corrected = 0.0;  // the same with the profile offsets
  EdgeProfileFit fit;
};

// Samples on the true edge every 6 px, normals into the body; the calibration as the tracker runs it.
ProfileRun LocateAlongEdge(const ImageF32& image, double x0, double slope) {
  const Eigen::Vector2d normal = Eigen::Vector2d(1.0, -slope).normalized();
  std::vector<EdgeSample> samples;
  for (int v = 16; v < image.height() - 16; v += 6) {
    EdgeSample s;
    s.p_in_model.setZero();
    s.pixel = {x0 + slope * v, static_cast<double>(v)};
    s.normal = normal;
    s.body_side = 1;
    s.edge = 0;
    samples.push_back(s);
  }
  EdgeSearchOptions search;
  search.half_length_px = 10;
  EdgeProfileCalibration calibration;
  const int edges[] = {1};
  calibration.Reset(edges, EdgeProfileOptions{});
  std::vector<EdgeObservation> obs;
  for (const EdgeSample& s : samples) {
    obs.push_back(SearchAlongNormal(image.view(), s.pixel, s.normal, search));
    calibration.Add(image.view(), s, obs.back());
  }
  calibration.Fit();
  ProfileRun run;
  int n = 0;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    if (!obs[i].found) continue;
    run.raw += obs[i].distance_px;
    run.corrected += obs[i].distance_px + calibration.Offset(samples[i]);
    ++n;
  }
  run.raw /= n;
  run.corrected /= n;
  run.fit = calibration.FitOf(0, 0);
  return run;
}

TEST(EdgeProfile, SemRimOffsetIsRecoveredWhereTheGradientPeakIsBiased) {
  // Rim of half the body's yield decaying over 0.7-1.5 px, blur 1.1-1.3 px (beam and smoothing),
  // noise 2% of the step on every pixel, 61 samples (a jaw edge of the 1000x gripper has 60); the
  // edge slanted so that the samples fall at all sub-pixel phases.
  int seed = 1;
  for (double decay : {0.7, 1.0, 1.5}) {
    for (double sigma : {1.1, 1.3}) {
      const double x0 = 20.3;
      const ImageF32 image = SemEdgeImage(x0, 0.03, 0.5, decay, sigma, 0.005, seed++, 48, 400);
      const ProfileRun run = LocateAlongEdge(image, x0, 0.03);
      // The rim's falling flank pushes the gradient peak outward, away from the body.
      EXPECT_LT(run.raw, -0.2) << "decay " << decay << " sigma " << sigma;
      EXPECT_TRUE(run.fit.sem_profile) << "decay " << decay << " sigma " << sigma;
      EXPECT_NEAR(run.corrected, 0.0, 0.05) << "decay " << decay << " sigma " << sigma << " raw " << run.raw
                                            << " fitted decay " << run.fit.rim_decay_px;
    }
  }
}

TEST(EdgeProfile, PlainStepGetsNoOffset) {
  for (double slope : {0.0, 0.03}) {
    const double x0 = 20.6;
    const ImageF32 image = SemEdgeImage(x0, slope, 0.0, 1.0, 1.2, 0.005, 7);
    const ProfileRun run = LocateAlongEdge(image, x0, slope);
    EXPECT_NEAR(run.raw, 0.0, 0.05) << slope;
    EXPECT_NEAR(run.corrected, 0.0, 0.05) << slope << " offset " << run.fit.offset_px;
    EXPECT_FALSE(run.fit.sem_profile) << slope << " rim " << run.fit.rim;
  }
}

TEST(EdgeProfile, OptionsNameTheBadField) {
  EdgeProfileOptions o;
  EXPECT_EQ(o.Problem(), "");
  o.bin_px = 0.0;
  EXPECT_EQ(o.Problem(), "bin_px 0");
  o = EdgeProfileOptions{};
  o.max_offset_px = 10.0;
  EXPECT_EQ(o.Problem(), "max_offset_px 10");
  EXPECT_FALSE(o.Check());
}

TEST(Weights, CombineCriteriaAndRejectLargest) {
  std::vector<EdgeObservation> obs(100);
  for (int i = 0; i < 100; ++i) {
    obs[i].found = true;
    obs[i].distance_px = 0.01 * (i - 50);  // -0.5 .. 0.49
    obs[i].strength = 1.0;
    obs[i].edge_count = 1;
  }
  obs[7].distance_px = 9.0;  // gross outliers
  obs[8].distance_px = -8.0;
  obs[9].edge_count = 2;
  obs[10].found = false;
  obs[11].strength = 0.1;  // below the low quality threshold (0.2 of the median)
  obs[12].strength = 0.35;  // half-way up the ramp
  WeightOptions options;
  options.reject_fraction = 0.05;
  std::vector<double> w(obs.size());
  std::vector<double> scratch;
  const WeightStats stats = ComputeWeights(obs, options, w, &scratch);
  EXPECT_EQ(w[7], 0.0);
  EXPECT_EQ(w[8], 0.0);
  EXPECT_EQ(w[10], 0.0);
  EXPECT_EQ(w[11], 0.0);
  // c = 1.4826 * MAD of d; uniform spacing 0.01 -> MAD about 0.25.
  EXPECT_NEAR(stats.sigma_px, 1.4826 * 0.25, 0.02);
  const double c = stats.sigma_px;
  EXPECT_NEAR(w[50], 1.0 / c, 1e-12);
  EXPECT_NEAR(w[9], 0.5 / (c + std::abs(obs[9].distance_px)), 1e-12);
  EXPECT_NEAR(w[12], 0.5 / (c + std::abs(obs[12].distance_px)), 1e-12);
  EXPECT_EQ(stats.used, 100 - 2 - 1 - 1 - 3);  // 3 more of the largest |d| rejected (5 of 99)
}

}  // namespace
}  // namespace semvis
