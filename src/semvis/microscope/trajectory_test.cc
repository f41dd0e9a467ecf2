#include "semvis/microscope/trajectory.h"

#include <gtest/gtest.h>

#include <cmath>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Vector3d At(const Motion& m, double t) { return MotionPose(m, t).translation(); }

TEST(Trajectory, RectanglePathVisitsCornersAtConstantSpeed) {
  RectanglePath r;
  r.width_m = 100e-6;
  r.height_m = 50e-6;
  r.speed_m_per_s = 25e-6;  // 4 s along the width, 2 s along the height
  EXPECT_TRUE(At(r, 0).isZero(1e-15));
  EXPECT_TRUE(At(r, 2).isApprox(Eigen::Vector3d(50e-6, 0, 0), 1e-12));
  EXPECT_TRUE(At(r, 4).isApprox(Eigen::Vector3d(100e-6, 0, 0), 1e-12));
  EXPECT_TRUE(At(r, 5).isApprox(Eigen::Vector3d(100e-6, 25e-6, 0), 1e-12));
  EXPECT_TRUE(At(r, 8).isApprox(Eigen::Vector3d(50e-6, 50e-6, 0), 1e-12));
  EXPECT_TRUE(At(r, 11).isApprox(Eigen::Vector3d(0, 25e-6, 0), 1e-12));
  EXPECT_TRUE(At(r, 12 + 2).isApprox(Eigen::Vector3d(50e-6, 0, 0), 1e-12));  // loops
  // Speed by finite differences anywhere off the corners.
  for (double t : {0.7, 4.3, 6.9, 10.1}) {
    EXPECT_NEAR((At(r, t + 1e-4) - At(r, t)).norm() / 1e-4, 25e-6, 1e-12) << t;
  }
}

TEST(Trajectory, CirclePathHasRadiusAndSpeed) {
  CirclePath c;
  c.radius_m = 40e-6;
  c.speed_m_per_s = 55e-6;
  c.start_s = 1.0;
  EXPECT_TRUE(At(c, 0.5).isZero(1e-15));  // at rest before the start
  const double quarter = 0.5 * kPi * c.radius_m / c.speed_m_per_s;
  EXPECT_TRUE(At(c, 1.0 + quarter).isApprox(Eigen::Vector3d(-40e-6, 40e-6, 0), 1e-9));
  const Eigen::Vector3d centre(-40e-6, 0, 0);
  for (double t : {1.3, 2.0, 3.7}) {
    EXPECT_NEAR((At(c, t) - centre).norm(), 40e-6, 1e-15);
    EXPECT_NEAR((At(c, t + 1e-5) - At(c, t)).norm() / 1e-5, 55e-6, 1e-10);
  }
}

TEST(Trajectory, OpeningPeriodicAndRamp) {
  OpeningMotion o;
  o.axis = -Eigen::Vector3d::UnitX();
  o.amplitude_m = 20e-6;
  o.period_s = 4;
  EXPECT_NEAR(At(o, 0).x(), 0, 1e-18);
  EXPECT_NEAR(At(o, 2).x(), -20e-6, 1e-15);
  EXPECT_NEAR(At(o, 1).x(), -10e-6, 1e-15);
  o.profile = OpeningMotion::Profile::kRamp;
  o.rate_m_per_s = 5e-6;
  o.start_s = 1;
  EXPECT_NEAR(At(o, 0.5).x(), 0, 1e-18);
  EXPECT_NEAR(At(o, 3).x(), -10e-6, 1e-15);
  EXPECT_NEAR(At(o, 100).x(), -20e-6, 1e-15);  // clamped at the amplitude
}

TEST(Trajectory, GoniometerTurns171Point3DegreesPerMicrometre) {
  GoniometerMotion g;
  g.axis = Eigen::Vector3d::UnitY();
  g.point_m = Eigen::Vector3d(5e-6, 0, 2e-6);
  g.rate_m_per_s = 0.5e-6;  // 0.5 um/s
  EXPECT_NEAR(GoniometerAngle(g, 2.0), 171.3 * kPi / 180.0, 1e-12);
  const SE3 pose = MotionPose(g, 2.0);
  EXPECT_NEAR(pose.so3().Log().norm(), 171.3 * kPi / 180.0, 1e-9);
  // Points on the axis stay put.
  const Eigen::Vector3d on_axis = g.point_m + 7e-6 * Eigen::Vector3d::UnitY();
  EXPECT_TRUE((pose * on_axis).isApprox(on_axis, 1e-12));
  // Stepped: 10 degrees once per second, for a 36-frame 360 degree series.
  g.rate_m_per_s = 0;
  g.step_m = 10.0 / 171.3 * 1e-6;
  g.step_period_s = 1.0;
  EXPECT_NEAR(GoniometerAngle(g, 0.99), 0, 1e-15);
  EXPECT_NEAR(GoniometerAngle(g, 35.5) * 180 / kPi, 350.0, 1e-9);
}

TEST(Trajectory, WaypointsInterpolateAndClamp) {
  WaypointMotion w;
  w.waypoints = {{1.0, SE3(SO3(), Eigen::Vector3d(0, 0, 0))},
                 {3.0, SE3(SO3::Exp(Eigen::Vector3d(0, 0, 0.2)), Eigen::Vector3d(2e-6, 0, 0))}};
  EXPECT_TRUE(At(w, 0).isZero(1e-15));
  EXPECT_NEAR(MotionPose(w, 2.0).so3().Log().z(), 0.1, 1e-12);
  EXPECT_TRUE(At(w, 5).isApprox(Eigen::Vector3d(2e-6, 0, 0), 1e-12));
}

TEST(Trajectory, ComposesBaseThenLocal) {
  const SE3 pose(SO3::Exp(Eigen::Vector3d(0, 0, kPi / 2)), Eigen::Vector3d(1e-6, 0, 0));
  OpeningMotion open;
  open.axis = Eigen::Vector3d::UnitX();
  open.profile = OpeningMotion::Profile::kRamp;
  open.rate_m_per_s = 1e-6;
  open.amplitude_m = 1;
  RectanglePath path;
  path.width_m = 10e-6;
  path.height_m = 10e-6;
  path.speed_m_per_s = 2e-6;
  Trajectory t(pose);
  t.Then(open).After(path);
  EXPECT_FALSE(t.IsStatic());
  EXPECT_TRUE(Trajectory(pose).IsStatic());
  // At t = 1: path moved 2 um along world x; the opening moved 1 um along the model x axis,
  // which the pose turns onto world y.
  EXPECT_TRUE(t.Pose(1.0).translation().isApprox(Eigen::Vector3d(3e-6, 1e-6, 0), 1e-9));
}

TEST(Trajectory, RejectsBadMotions) {
  OpeningMotion o;
  o.axis = Eigen::Vector3d(1, 1, 0);
  EXPECT_THROW(CheckMotion(o), InvalidArgument);
  CirclePath c;
  EXPECT_THROW(CheckMotion(c), InvalidArgument);  // radius 0
  WaypointMotion w;
  w.waypoints = {{1.0, SE3()}, {1.0, SE3()}};
  EXPECT_THROW(Trajectory().Then(w), InvalidArgument);
}

}  // namespace
}  // namespace semvis
