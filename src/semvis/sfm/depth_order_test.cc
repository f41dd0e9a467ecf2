#include "semvis/sfm/depth_order.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "semvis/core/check.h"
#include "semvis/mesh/generators.h"

namespace semvis {
namespace {

TEST(DepthOrder, TellsTheSeenSideFromTheMirroredOne) {
  SphereOptions sphere;
  sphere.diameter_m = 60.0;
  sphere.frequency = 12;
  const TriangleMesh mesh = MakeSphere(sphere);
  Reconstruction rec;
  for (int f = 0; f < 3; ++f) {
    ReconstructedFrame frame;
    frame.camera_from_world = Eigen::AngleAxisd(0.1 * f, Eigen::Vector3d::UnitY()).toRotationMatrix();
    frame.translation_px = Eigen::Vector2d(50, 50);
    rec.frames.push_back(frame);
  }
  // Points on the sphere's z < 0 half face the cameras (they look along +z); the mirror image
  // of that cloud is its z > 0 half.
  std::mt19937 rng(4);
  std::normal_distribution<double> normal(0.0, 1.0);
  Reconstruction mirrored = rec;
  for (int p = 0; p < 400; ++p) {
    Eigen::Vector3d x = 30 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    x.z() = -std::abs(x.z());
    ReconstructedPoint point;
    point.position = x;
    rec.points.push_back(point);
    point.position.z() = -x.z();
    mirrored.points.push_back(point);
  }
  const DepthOrder seen = CheckDepthOrder(mesh, rec, nullptr, 100, 100);
  const DepthOrder behind = CheckDepthOrder(mesh, mirrored, nullptr, 100, 100);
  EXPECT_GT(seen.tested, 350);
  EXPECT_GT(seen.Fraction(), 0.9);
  EXPECT_GT(behind.tested, 350);
  EXPECT_LT(behind.Fraction(), 0.15);  // only those near the rim, within the tolerance
  // With observations every frame is tested.
  MeasurementMatrix observations;
  observations.m = Eigen::MatrixXd::Zero(6, 400);
  observations.w = Eigen::MatrixXd::Ones(6, 400);
  const DepthOrder all = CheckDepthOrder(mesh, rec, &observations, 100, 100);
  EXPECT_GT(all.tested, 3 * 350);
  EXPECT_GT(all.Fraction(), 0.9);
  // A wide series without observations cannot be tested from one frame.
  rec.frames[2].camera_from_world = Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  EXPECT_EQ(CheckDepthOrder(mesh, rec, nullptr, 100, 100).tested, 0);
}

TEST(DepthOrder, RejectsObservationsOfAnotherShape) {
  Reconstruction rec;
  rec.frames.resize(2);
  ReconstructedPoint point;
  point.position = Eigen::Vector3d(0, 0, -1);
  rec.points.push_back(point);
  MeasurementMatrix observations;
  observations.m = Eigen::MatrixXd::Zero(6, 1);  // three frames' rows for two cameras
  observations.w = Eigen::MatrixXd::Ones(6, 1);
  EXPECT_THROW(CheckDepthOrder(MakeSphere(), rec, &observations, 100, 100), InvalidArgument);
  EXPECT_THROW(CheckDepthOrder(MakeSphere(), rec, nullptr, 0, 100), InvalidArgument);
}

}  // namespace
}  // namespace semvis
