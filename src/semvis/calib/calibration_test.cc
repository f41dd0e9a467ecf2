#include "semvis/calib/calibration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "semvis/core/check.h"

namespace semvis {
namespace {

Calibration Sample() {
  Calibration c;
  c.regime = Regime::kPerspective;
  c.f_px = 48612.5;
  c.f_sigma_px = 31.25;
  c.principal_point_px = {499.25, 500.5};
  c.pixel_size_m = 1.143e-6;
  c.magnification = 100;
  c.width = 1000;
  c.height = 1000;
  c.reprojection_rms_px = 0.0625;
  c.distortion.model = DistortionModel::kRadialTangential;
  c.distortion.k1 = 1e-3;
  c.distortion.max_corner_px = 0.71;
  c.tilt_source = TiltSource::kGiven;
  for (int j = 0; j < 3; ++j) {
    CalibrationFrame f;
    f.file = std::string("f").append(std::to_string(j)).append(".tif");
    f.tilt_deg = 3.0 * j;
    f.tilt_sigma_deg = 0.01;
    f.camera_from_world = SE3(SO3::Exp(Eigen::Vector3d(0.05 * j, 0, 0)), Eigen::Vector3d(0, 0, 1));
    c.frames.push_back(f);
  }
  c.points = 1234;
  c.residual_grid = ComputeResidualGrid({{10, 10}, {990, 990}}, {{0.1, 0}, {0, -0.2}}, 1000, 1000,
                                        2, 2);
  return c;
}

TEST(Calibration, JsonRoundTripKeepsEveryField) {
  const Calibration a = Sample();
  const Calibration b = CalibrationFromJson(CalibrationToJson(a), "test");
  EXPECT_EQ(b.regime, Regime::kPerspective);
  EXPECT_DOUBLE_EQ(b.f_px, a.f_px);
  EXPECT_DOUBLE_EQ(b.f_sigma_px, a.f_sigma_px);
  EXPECT_DOUBLE_EQ(b.principal_point_px.x(), 499.25);
  ASSERT_TRUE(b.pixel_size_m.has_value());
  EXPECT_DOUBLE_EQ(*b.pixel_size_m, 1.143e-6);
  EXPECT_FALSE(b.working_distance_m.has_value());
  EXPECT_EQ(b.width, 1000);
  EXPECT_EQ(b.distortion.model, DistortionModel::kRadialTangential);
  EXPECT_DOUBLE_EQ(b.distortion.k1, 1e-3);
  EXPECT_EQ(b.tilt_source, TiltSource::kGiven);
  ASSERT_EQ(b.frames.size(), 3u);
  EXPECT_EQ(b.frames[2].file, "f2.tif");
  EXPECT_DOUBLE_EQ(b.frames[2].tilt_deg, 6.0);
  EXPECT_NEAR((b.frames[2].camera_from_world.so3().Log() - Eigen::Vector3d(0.1, 0, 0)).norm(), 0,
              1e-12);
  EXPECT_EQ(b.points, 1234);
  EXPECT_EQ(b.residual_grid.count, (std::vector<int>{1, 0, 0, 1}));
  EXPECT_DOUBLE_EQ(b.residual_grid.mean_v_px[3], -0.2);
}

TEST(Calibration, BadJsonNamesTheKey) {
  std::string text = CalibrationToJson(Sample());
  const auto at = text.find("\"regime\": \"perspective\"");
  ASSERT_NE(at, std::string::npos);
  std::string bad = text;
  bad.replace(at, 23, "\"regime\": \"fisheye\"");
  try {
    CalibrationFromJson(bad, "c.json");
    FAIL() << "no throw";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("c.json: regime"), std::string::npos) << e.what();
  }
  std::string unknown = text;
  unknown.replace(0, 1, std::string("{\"f_mm\": 3,"));
  EXPECT_THROW(CalibrationFromJson(unknown, "c.json"), InvalidArgument);
  EXPECT_THROW(CalibrationFromJson("{", "c.json"), InvalidArgument);
}

TEST(Calibration, RadialDistortionAtTheCorner) {
  Distortion d;
  d.model = DistortionModel::kRadialTangential;
  d.k1 = 1e-3;
  const Eigen::Vector2d pp(499.5, 499.5);
  // Corner at r = 1 (half-diagonal units, up to the half-pixel): displacement k1 * r_n.
  const double r_n = 0.5 * std::hypot(1000, 1000);
  const double r = (Eigen::Vector2d(0, 0) - pp).norm() / r_n;
  EXPECT_NEAR(MaxCornerDisplacementPx(d, pp, 1000, 1000), 1e-3 * r * r * r * r_n, 1e-9);
  d.model = DistortionModel::kNone;
  EXPECT_EQ(MaxCornerDisplacementPx(d, pp, 1000, 1000), 0.0);
}

TEST(Calibration, ParallelCameraNeedsAPixelSize) {
  Calibration c = Sample();
  c.regime = Regime::kParallel;
  const Camera cam = c.ToCamera();
  ASSERT_TRUE(IsParallel(cam));
  EXPECT_NEAR(std::get<ParallelCamera>(cam).k, 1.0 / 1.143e-6, 1e-3);
  c.pixel_size_m.reset();
  EXPECT_THROW(c.ToCamera(), InvalidArgument);
}

TEST(Calibration, ResidualStats) {
  const ResidualStats s = ComputeResidualStats({{3, 4}, {0, 0}, {-3, -4}});
  EXPECT_EQ(s.count, 3);
  EXPECT_NEAR(s.rms_px, std::sqrt(50.0 / 3), 1e-12);
  EXPECT_NEAR(s.mean_u_px, 0, 1e-12);
  EXPECT_NEAR(s.median_px, 5, 1e-12);
  EXPECT_NEAR(s.max_px, 5, 1e-12);
}

}  // namespace
}  // namespace semvis
