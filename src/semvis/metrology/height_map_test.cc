#include "semvis/metrology/height_map.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// A tilted world frame: the specimen plane z' = 0 rotated by 20 deg about (1, 2, 0) and moved.
Eigen::Isometry3d WorldFromSpecimen() {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(20 * M_PI / 180, Eigen::Vector3d(1, 2, 0).normalized()).toRotationMatrix() *
               Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();  // up = -z
  t.translation() = Eigen::Vector3d(5e-6, -3e-6, 40e-6);
  return t;
}

// Points on a 100 x 100 um specimen with height h(x, y), uniform positions, Gaussian noise.
template <typename Height>
std::vector<Eigen::Vector3d> Sample(int n, double noise_m, std::uint64_t seed, Height height) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> pos(-50e-6, 50e-6);
  std::normal_distribution<double> noise(0, noise_m);
  const Eigen::Isometry3d world_from_specimen = WorldFromSpecimen();
  std::vector<Eigen::Vector3d> points;
  for (int k = 0; k < n; ++k) {
    const double x = pos(rng), y = pos(rng);
    points.push_back(world_from_specimen * Eigen::Vector3d(x, y, height(x, y) + noise(rng)));
  }
  return points;
}

TEST(FitReferencePlane, RecoversATiltedPlaneWithOutliers) {
  std::vector<Eigen::Vector3d> points = Sample(5000, 20e-9, 1, [](double, double) { return 0.0; });
  // 30% gross outliers 1-20 um off the plane.
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> off(1e-6, 20e-6);
  const Eigen::Vector3d normal = WorldFromSpecimen().linear().col(2);
  for (int k = 0; k < 1500; ++k) points[k] += off(rng) * normal;
  const PlaneFit fit = FitReferencePlane(points);
  EXPECT_GT(std::abs(fit.plane.normal.dot(normal)), std::cos(0.01 * M_PI / 180));  // < 0.01 deg
  EXPECT_NEAR(fit.sigma_m, 20e-9, 3e-9);
  EXPECT_NEAR(fit.inlier_fraction, 0.70, 0.01);
  EXPECT_TRUE(fit.planar) << fit.warning;
}

TEST(FitReferencePlane, PadsOnNearlyHalfTheAreaDoNotTiltIt) {
  // 0.5 um pads over 45% of the area, 50 nm noise: a MAD scale (about 2.5 sigma here) would let
  // the pads into the Tukey support and tilt the plane towards them.
  const std::vector<Eigen::Vector3d> points =
      Sample(20000, 50e-9, 12, [](double x, double) { return x > 5e-6 ? 0.5e-6 : 0.0; });
  const PlaneFit fit = FitReferencePlane(points);
  const Eigen::Vector3d normal = WorldFromSpecimen().linear().col(2);
  // Over the 100 um specimen, 0.002 deg is 3.5 nm of height.
  EXPECT_GT(std::abs(fit.plane.normal.dot(normal)), std::cos(0.002 * M_PI / 180));
  EXPECT_NEAR(fit.sigma_m, 50e-9, 3e-9);
  EXPECT_NEAR(fit.inlier_fraction, 0.55, 0.02);
  EXPECT_TRUE(fit.planar) << fit.warning;
}

TEST(FitReferencePlane, WarnsOnAHemisphere) {
  const std::vector<Eigen::Vector3d> points = Sample(4000, 0, 3, [](double x, double y) {
    return std::sqrt(std::max(0.0, 60e-6 * 60e-6 - x * x - y * y));
  });
  const PlaneFit fit = FitReferencePlane(points);
  EXPECT_FALSE(fit.planar);
  EXPECT_NE(fit.warning.find("not planar"), std::string::npos);
}

TEST(FitReferencePlane, BadInput) {
  EXPECT_THROW(FitReferencePlane({Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX()}), InvalidArgument);
  EXPECT_THROW(FitReferencePlane({Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(), 2 * Eigen::Vector3d::UnitX(),
                                  3 * Eigen::Vector3d::UnitX()}),
               InvalidArgument);
  EXPECT_THROW(FitReferencePlane({Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitX(),
                                  Eigen::Vector3d(0, NAN, 0)}),
               InvalidArgument);
}

TEST(BuildHeightMap, StepOnATiltedPlane) {
  // A 1 um high pad over x > 20 um (30% of the area) on the substrate.
  const auto h = [](double x, double) { return x > 20e-6 ? 1e-6 : 0.0; };
  const std::vector<Eigen::Vector3d> points = Sample(40000, 10e-9, 4, h);
  HeightMapOptions options;
  const HeightMapResult r = BuildHeightMap(points, options);
  EXPECT_TRUE(r.plane.planar) << r.plane.warning;
  // About 2 points a pixel over 100 x 100 um: 100 um / sqrt(20000) = 0.707 um.
  EXPECT_NEAR(r.map.pixel_size_m, 0.707e-6, 0.02e-6);
  const ImageF32& z = r.map.height_m;
  // Each cell against the truth at its centre, away from the step edge.
  int checked = 0;
  for (int v = 0; v < z.height(); ++v) {
    for (int u = 0; u < z.width(); ++u) {
      if (!std::isfinite(z(u, v))) continue;
      const Eigen::Vector3d world =
          r.map.plane_from_world.inverse() * Eigen::Vector3d(r.map.PlaneXy(u, v).x(), r.map.PlaneXy(u, v).y(), 0);
      const Eigen::Vector3d specimen = WorldFromSpecimen().inverse() * world;
      if (std::abs(specimen.x() - 20e-6) < 2e-6) continue;
      EXPECT_NEAR(z(u, v), h(specimen.x(), specimen.y()), 60e-9) << u << "," << v;  // 6 sigma: a cell may hold one point
      ++checked;
    }
  }
  EXPECT_GT(checked, 0.9 * z.width() * z.height() * 0.9);
  // Uniform points leave some cells empty; enclosed ones are filled, none stays empty inside.
  EXPECT_GT(r.filled_pixels, 0);
}

TEST(BuildHeightMap, PlaneFromCellMediansWhenTheNoiseIsAsLargeAsTheRelief) {
  // 0.5 um pads on 45% of the area, 200 nm noise a point (a dense cloud at a 3 deg baseline):
  // fitted to the points the plane tilts towards the pads; to the medians of 64-point cells
  // (noise about 30 nm) it stays on the substrate.
  const auto pads = [](double x, double) { return x > 5e-6 ? 0.5e-6 : 0.0; };
  const std::vector<Eigen::Vector3d> points = Sample(400000, 200e-9, 13, pads);
  const Eigen::Vector3d normal = WorldFromSpecimen().linear().col(2);
  HeightMapOptions options;
  const HeightMapResult cells = BuildHeightMap(points, options);
  EXPECT_GT(std::abs(cells.plane.plane.normal.dot(normal)), std::cos(0.005 * M_PI / 180));
  options.plane_cell_points = 0;
  const HeightMapResult raw = BuildHeightMap(points, options);
  EXPECT_LT(std::abs(raw.plane.plane.normal.dot(normal)), std::cos(0.05 * M_PI / 180));
}

TEST(BuildHeightMap, UpFollowsTheViewer) {
  // A 1 um pad over 30% of the area: the substrate is the reference plane either way.
  const std::vector<Eigen::Vector3d> points =
      Sample(5000, 0, 5, [](double x, double) { return x > 20e-6 ? 1e-6 : 0.0; });
  HeightMapOptions options;
  options.pixel_size_m = 2e-6;
  const HeightMapResult up = BuildHeightMap(points, options);
  options.toward_viewer = -options.toward_viewer;
  const HeightMapResult down = BuildHeightMap(points, options);
  const auto range = [](const ImageF32& z) {
    Eigen::Vector2d r(1, -1);
    for (std::size_t k = 0; k < z.size(); ++k) {
      if (std::isfinite(z.data()[k])) r = Eigen::Vector2d(std::min<double>(r(0), z.data()[k]), std::max<double>(r(1), z.data()[k]));
    }
    return r;
  };
  // The specimen's +z is the viewer's side (WorldFromSpecimen turns it to world -z).
  EXPECT_NEAR(range(up.map.height_m)(0), 0, 1e-12);
  EXPECT_NEAR(range(up.map.height_m)(1), 1e-6, 1e-12);
  EXPECT_NEAR(range(down.map.height_m)(0), -1e-6, 1e-12);
  EXPECT_NEAR(range(down.map.height_m)(1), 0, 1e-12);
  EXPECT_EQ(up.map.pixel_size_m, 2e-6);
}

TEST(FillSmallHoles, FillsEnclosedHolesOnly) {
  ImageF32 z(20, 20, 1.0f);
  for (int v = 5; v < 8; ++v) {
    for (int u = 5; u < 8; ++u) z(u, v) = NAN;  // enclosed 9-cell hole
  }
  for (int v = 12; v < 20; ++v) z(3, v) = NAN;  // touches the border
  for (int v = 10; v < 19; ++v) {
    for (int u = 10; u < 19; ++u) z(u, v) = NAN;  // enclosed 81-cell hole: too large
  }
  EXPECT_EQ(FillSmallHoles(z, 64), 9);
  EXPECT_FLOAT_EQ(z(6, 6), 1.0f);
  EXPECT_TRUE(std::isnan(z(3, 15)));
  EXPECT_TRUE(std::isnan(z(14, 14)));
}

TEST(BuildHeightMap, BadOptions) {
  const std::vector<Eigen::Vector3d> points = Sample(100, 0, 6, [](double, double) { return 0.0; });
  HeightMapOptions options;
  options.pixel_size_m = -1;
  EXPECT_THROW(BuildHeightMap(points, options), InvalidArgument);
  options.pixel_size_m = 1e-12;  // a 1e8 pixel side
  EXPECT_THROW(BuildHeightMap(points, options), InvalidArgument);
}

}  // namespace
}  // namespace semvis
