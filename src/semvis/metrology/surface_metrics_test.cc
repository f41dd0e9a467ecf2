#include "semvis/metrology/surface_metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// A w x h map at 100 nm pixels, heights from f(x, y) on the plane coordinates.
template <typename F>
HeightMap MakeMap(int w, int h, F f) {
  HeightMap map;
  map.pixel_size_m = 100e-9;
  map.x_min_m = -5e-6;
  map.y_max_m = 4e-6;
  map.height_m.Resize(w, h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const Eigen::Vector2d xy = map.PlaneXy(u, v);
      map.height_m(u, v) = static_cast<float>(f(xy.x(), xy.y()));
    }
  }
  return map;
}

TEST(MeasureRoughness, GaussianNoiseOnATiltedPlane) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0, 50e-9);
  const HeightMap map = MakeMap(200, 150, [&](double x, double y) { return 0.02 * x - 0.01 * y + 3e-7 + noise(rng); });
  const Roughness r = MeasureRoughness(map, PixelRegion::All(map));
  EXPECT_EQ(r.pixels, 30000);
  // Gaussian: Sq = sigma, Sa = sigma sqrt(2 / pi); 30,000 samples: ~0.5% scatter.
  EXPECT_NEAR(r.sq_m, 50e-9, 1e-9);
  EXPECT_NEAR(r.sa_m, 50e-9 * std::sqrt(2 / M_PI), 1e-9);
  EXPECT_NEAR(r.ssk, 0, 0.05);
  EXPECT_NEAR(r.sku, 3, 0.1);
  EXPECT_NEAR(r.plane.x(), 0.02, 1e-4);
  EXPECT_NEAR(r.plane.y(), -0.01, 1e-4);
  EXPECT_GT(r.sz_m, 6 * 50e-9);
}

TEST(MeasureRoughness, CosineHasKnownSaSq) {
  // z = A cos(2 pi (x - x_c) / L) over whole periods, even about the map centre x_c so that the
  // removed plane is level: Sq = A / sqrt(2), Sa = 2 A / pi (sampled at 20 pixels a period:
  // 0.41% above, 0.33 nm), Sp = Sv = A cos(9 deg) (no sample on a crest: 0.98 nm below).
  const double a = 80e-9, period = 2e-6;
  HeightMap map = MakeMap(200, 40, [](double, double) { return 0.0; });
  const double x_c = map.PlaneXy(99.5, 0).x();
  map = MakeMap(200, 40, [&](double x, double) { return a * std::cos(2 * M_PI * (x - x_c) / period); });
  const Roughness r = MeasureRoughness(map, PixelRegion::All(map));
  EXPECT_NEAR(r.sq_m, a / std::sqrt(2), 0.05e-9);
  EXPECT_NEAR(r.sa_m, 2 * a / M_PI, 0.4e-9);
  EXPECT_NEAR(r.sp_m, a, 1.1e-9);
  EXPECT_NEAR(r.sv_m, a, 1.1e-9);
  EXPECT_NEAR(r.plane.x(), 0, 1e-9);
}

TEST(MeasureStepHeight, TiltedStepWithNoise) {
  std::mt19937_64 rng(8);
  std::normal_distribution<double> noise(0, 20e-9);
  // 500 nm step at x = 0 on a plane tilted 1% in x and 0.5% in y.
  const HeightMap map = MakeMap(100, 80, [&](double x, double y) {
    return (x > 0 ? 500e-9 : 0.0) + 0.01 * x + 0.005 * y + noise(rng);
  });
  // Region A left of the edge (x < -0.5 um: u < 45), B right of it (u > 55).
  const StepHeight s = MeasureStepHeight(map, {5, 5, 44, 74}, {56, 5, 95, 74});
  // Standard error: the offsets (20 nm / sqrt(2800) each: 0.53 nm for the difference) and the
  // common slope from the spread inside the 4 um wide regions (0.23 nm/um over the 5.1 um
  // between their centres: 1.18 nm); 1.29 nm together.
  EXPECT_NEAR(s.height_sigma_m, 1.29e-9, 0.05e-9);
  EXPECT_NEAR(s.height_m, 500e-9, 3 * 1.29e-9);
  EXPECT_NEAR(s.residual_sigma_m, 20e-9, 1e-9);
  // The plain mean difference carries the tilt: 1% of the 5.1 um between the regions' centres.
  EXPECT_NEAR(s.mean_difference_m, 500e-9 + 0.01 * 5.1e-6, 2e-9);
  EXPECT_EQ(s.pixels_a, 40 * 70);
}

TEST(MeasureStepHeight, PixelSetsEqualRectangles) {
  std::mt19937_64 rng(9);
  std::normal_distribution<double> noise(0, 20e-9);
  const HeightMap map = MakeMap(60, 40, [&](double x, double) { return (x > 0 ? 300e-9 : 0.0) + noise(rng); });
  std::vector<Eigen::Vector2i> a, b;
  for (int v = 2; v <= 37; ++v) {
    for (int u = 2; u <= 44; ++u) a.emplace_back(u, v);
    for (int u = 52; u <= 57; ++u) b.emplace_back(u, v);
  }
  const StepHeight sets = MeasureStepHeight(map, a, b);
  const StepHeight rects = MeasureStepHeight(map, {2, 2, 44, 37}, {52, 2, 57, 37});
  EXPECT_DOUBLE_EQ(sets.height_m, rects.height_m);
  EXPECT_NEAR(sets.height_m, 300e-9, 3 * sets.height_sigma_m);
  b.push_back(a.front());
  EXPECT_THROW(MeasureStepHeight(map, a, b), InvalidArgument);
  EXPECT_THROW(MeasureRoughness(map, std::vector<Eigen::Vector2i>{{0, 0}, {1, 0}, {60, 0}}), InvalidArgument);
}

TEST(MeasureStepHeight, BadRegions) {
  const HeightMap map = MakeMap(50, 50, [](double, double) { return 0.0; });
  EXPECT_THROW(MeasureStepHeight(map, {0, 0, 10, 10}, {5, 5, 20, 20}), InvalidArgument);   // overlap
  EXPECT_THROW(MeasureStepHeight(map, {0, 0, 10, 10}, {20, 20, 60, 30}), InvalidArgument);  // outside
  EXPECT_THROW(MeasureRoughness(map, {10, 10, 5, 20}), InvalidArgument);                    // inverted
  HeightMap empty = map;
  for (std::size_t k = 0; k < empty.height_m.size(); ++k) empty.height_m.data()[k] = NAN;
  EXPECT_THROW(MeasureRoughness(empty, PixelRegion::All(empty)), InvalidArgument);
}

TEST(ExtractProfile, BilinearOnAPlaneIsExact) {
  const HeightMap map = MakeMap(60, 40, [](double x, double y) { return 0.03 * x + 0.02 * y; });
  const std::vector<ProfileSample> p = ExtractProfile(map, {3.25, 5.5}, {51.25, 33.5}, 0.7);
  const double length = std::hypot(48.0, 28.0);
  ASSERT_EQ(p.size(), static_cast<std::size_t>(std::floor(length / 0.7)) + 1);
  for (const ProfileSample& s : p) {
    const Eigen::Vector2d xy = map.PlaneXy(s.u, s.v);
    EXPECT_NEAR(s.height_m, 0.03 * xy.x() + 0.02 * xy.y(), 1e-12);
  }
  EXPECT_NEAR(p.back().distance_m, (p.size() - 1) * 0.7 * 100e-9, 1e-15);
  // Ends on pixel centres of the last row and column are inside.
  EXPECT_EQ(ExtractProfile(map, {0, 0}, {59, 39}).front().u, 0);
  EXPECT_NO_THROW(ExtractProfile(map, {59, 39}, {59, 39}));
  EXPECT_THROW(ExtractProfile(map, {0, 0}, {60, 0}), InvalidArgument);
  EXPECT_THROW(ExtractProfile(map, {0, 0}, {10, 0}, 0), InvalidArgument);
}

TEST(ExtractProfile, EmptyCellsGiveNan) {
  HeightMap map = MakeMap(20, 20, [](double, double) { return 1e-6; });
  map.height_m(10, 10) = NAN;
  const std::vector<ProfileSample> p = ExtractProfile(map, {0, 10}, {19, 10}, 0.5);
  for (const ProfileSample& s : p) {
    if (s.u > 9 && s.u < 11) {
      EXPECT_TRUE(std::isnan(s.height_m)) << s.u;
    } else {
      EXPECT_NEAR(s.height_m, 1e-6, 1e-12) << s.u;
    }
  }
}

}  // namespace
}  // namespace semvis
