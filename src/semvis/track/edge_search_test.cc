#include "semvis/track/edge_search.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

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
