// Constraint builders (eq. 4.16-4.30), the constraints JSON and the tracker under constraints.
#include "semvis/track/constraints.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <Eigen/SVD>
#include <random>

#include "semvis/core/check.h"
#include "semvis/track/track_test_util.h"
#include "semvis/track/tracker.h"
#include "semvis/track/tracker_io.h"

namespace semvis {
namespace {

using testing::MakeBox;
using testing::RenderSupersampled;
using testing::TestParallel;
using Twist = Eigen::Matrix<double, 6, 1>;

constexpr double kUm = 1e-6;

SE3 RandomPose(std::mt19937* rng) {
  std::normal_distribution<double> n;
  return SE3(SO3::Exp(Eigen::Vector3d(n(*rng), n(*rng), n(*rng))),
             Eigen::Vector3d(n(*rng), n(*rng), n(*rng)) * 1e-4);
}

TEST(Constraints, LinkedRowsLetBothBodiesMoveAsOneExceptAlongTheFreeDirection) {
  std::mt19937 rng(5);
  const std::vector<SE3> poses = {RandomPose(&rng), RandomPose(&rng)};
  ConstraintSet set;
  TrackConstraint c;
  c.type = ConstraintType::kLinked;
  c.body = 0;
  c.other_body = 1;
  Eigen::VectorXd free = Eigen::VectorXd::Zero(6);
  free(0) = 1.0;
  c.free = {free};
  set.constraints = {c};
  const std::vector<int> group = {0, 1};
  ConstraintRows rows;
  BuildConstraintRows(set, group, false, false, poses, {}, &rows);
  const Eigen::MatrixXd eq = rows.equality;
  ASSERT_EQ(eq.rows(), 5);
  // A common motion (body 1's twist is body 0's carried by Ad(H_0^-1 H_1)^-1) plus an opening
  // along x of body 0 satisfies every row; a relative rotation does not.
  const Eigen::Matrix<double, 6, 6> ad = (poses[0].Inverse() * poses[1]).Adjoint();
  Twist a0;
  a0 << 1e-6, -2e-6, 3e-7, 1e-3, -2e-3, 5e-4;
  Eigen::VectorXd x(12);
  x << a0, ad.inverse() * a0;
  x(0) += 4e-6;  // opening
  EXPECT_LT((eq * x).norm(), 1e-15);
  x(9) += 1e-3;  // body 1 alone rotates
  EXPECT_GT((eq * x).norm(), 1e-4);
  // The optical axis (option, or a constraint on each body) gives one row for the linked pair:
  // a second would lock the opening once body 0 tilts out of the image plane.
  TrackConstraint axis0, axis1;
  axis1.body = 1;
  set.constraints = {c, axis0, axis1};
  for (const bool option : {false, true}) {
    BuildConstraintRows(set, group, false, option, poses, {}, &rows);
    EXPECT_EQ(rows.equality.rows(), 6) << option;
  }
}

TEST(Constraints, PlanarOpticalAxisKinematicsAndDirectionRows) {
  const std::vector<SE3> poses = {SE3(SO3::Exp(Eigen::Vector3d(0.1, -0.2, 0.3)), Eigen::Vector3d(1e-4, 2e-4, 0.01))};
  ConstraintSet set;
  TrackConstraint planar;
  planar.type = ConstraintType::kPlanar;
  TrackConstraint kin;
  kin.type = ConstraintType::kKinematics;
  kin.station_from_model = SE3(SO3::Exp(Eigen::Vector3d(0, 0, 0.4)), Eigen::Vector3d(0, 2e-3, 0));
  for (int i : {0, 1}) {
    Joint j;
    j.twist(i) = 1.0;
    j.position = 1e-4 * (i + 1);
    kin.joints.push_back(j);
  }
  Joint rz;
  rz.twist(5) = 1.0;
  rz.position = 0.2;
  kin.joints.push_back(rz);
  TrackConstraint dir;
  dir.type = ConstraintType::kDirection;
  dir.twist = Eigen::VectorXd::Zero(6);
  dir.twist(0) = -2.0;
  dir.twist(5) = 0.5;
  const std::vector<int> group = {0};
  for (const TrackConstraint& c : {planar, kin, dir}) {
    set.constraints = {c};
    ConstraintRows rows;
    BuildConstraintRows(set, group, false, true, poses, {}, &rows);
    const Eigen::MatrixXd eq = rows.equality, ineq = rows.inequality;
    // The optical-axis row (eq. 4.22): motion along camera z through the adjoint.
    EXPECT_TRUE(eq.row(0).transpose().isApprox(poses[0].Adjoint().row(2).transpose()));
    if (c.type == ConstraintType::kPlanar) {
      ASSERT_EQ(eq.rows(), 4);  // eq. 4.16: z translation, x and y rotations
      Twist in_plane;
      in_plane << 1, 2, 0, 0, 0, 3;
      EXPECT_LT((eq.bottomRows(3) * in_plane).norm(), 1e-12);
      EXPECT_GT(eq.bottomRows(3).rowwise().norm().minCoeff(), 0.99);
    } else if (c.type == ConstraintType::kKinematics) {
      ASSERT_EQ(eq.rows(), 1 + 3);  // six minus the three joints' span
      for (const Twist& column : BodyJacobianColumns(c.joints, c.station_from_model)) {
        EXPECT_LT((eq.bottomRows(3) * column).norm(), 1e-12);
      }
      // Eq. 4.28 by hand for the last joint: Ad^-1(e^{xi_3 theta_3} H) xi_3.
      const SE3 tail = SE3::Exp(rz.twist * rz.position) * c.station_from_model;
      EXPECT_TRUE(BodyJacobianColumns(c.joints, c.station_from_model)[2].isApprox(tail.AdjointInverse() * rz.twist));
    } else {
      ASSERT_EQ(ineq.rows(), 2);  // eq. 4.30: x and w3 components only
      Twist a = Twist::Zero();
      a(0) = -1.0;
      a(5) = 1.0;
      EXPECT_LE((ineq * a).maxCoeff(), 0.0);
      a(0) = 1.0;
      EXPECT_GT((ineq * a).maxCoeff(), 0.0);
    }
  }
}

// Two boxes seen at 1000x (parallel camera), linked except along x: the tracker recovers a true
// opening along x and keeps both poses consistent with the link.
TEST(Constraints, TrackerFollowsAnOpeningOfLinkedBodies) {
  const Camera camera = TestParallel();
  const TriangleMesh left = MakeBox(30 * kUm, 60 * kUm, 10 * kUm);
  const TriangleMesh right = MakeBox(30 * kUm, 60 * kUm, 10 * kUm);
  const SE3 left_pose(SO3(), Eigen::Vector3d(-40 * kUm, -30 * kUm, 0.01));
  const SE3 right_start(SO3(), Eigen::Vector3d(10 * kUm, -30 * kUm, 0.01));
  ConstraintSet set;
  TrackConstraint link;
  link.type = ConstraintType::kLinked;
  link.body = 0;
  link.other_body = 1;
  link.free = {Eigen::VectorXd::Unit(6, 0)};
  set.constraints = {link};
  Tracker tracker(camera, {BuildEdgeModel(left), BuildEdgeModel(right)}, {left_pose, right_start},
                  TrackerOptions{}, set);
  for (const double opening_um : {0.4, 0.8, 1.2}) {
    const SE3 right_pose(SO3(), right_start.translation() + Eigen::Vector3d(opening_um * kUm, 0, 0));
    const ImageU16 image = RenderSupersampled(camera, {{&left, left_pose, 0}, {&right, right_pose, 1}}, 4);
    TrackResult r;
    for (int i = 0; i < 3; ++i) r = tracker.Track(image.view());
    ASSERT_TRUE(r.AllOk());
    const Eigen::Vector3d dl = r.bodies[0].camera_from_model.translation() - left_pose.translation();
    const Eigen::Vector3d dr = r.bodies[1].camera_from_model.translation() - right_pose.translation();
    EXPECT_LT(dl.head<2>().norm(), 0.02 * 0.2 * kUm) << opening_um;  // 0.02 px
    EXPECT_LT(dr.head<2>().norm(), 0.02 * 0.2 * kUm) << opening_um;
    // The link holds: no relative rotation.
    const SE3 relative = r.bodies[0].camera_from_model.Inverse() * r.bodies[1].camera_from_model;
    EXPECT_LT(relative.so3().Log().norm(), 1e-9);
  }
}

TEST(Constraints, NoFreedomAndContradictionsAreClearErrors) {
  const Camera camera = TestParallel();
  const TriangleMesh box = MakeBox(30 * kUm, 60 * kUm, 10 * kUm);
  const SE3 pose(SO3(), Eigen::Vector3d(-15 * kUm, -30 * kUm, 0.01));
  ConstraintSet planar;
  TrackConstraint p;
  p.type = ConstraintType::kPlanar;
  planar.constraints = {p};
  for (int i = 0; i < 3; ++i) {
    TrackConstraint in;
    in.type = ConstraintType::kInequality;
    in.twist = Eigen::VectorXd::Unit(6, i == 2 ? 5 : i);
    in.max = 0.0;
    planar.constraints.push_back(in);
    in.twist = -in.twist;
    planar.constraints.push_back(in);
  }
  // Planar + the camera's z leave x, y, w3; equalities only are checked for freedom, so
  // replace the inequalities by a kinematic chain of one joint along z: nothing left.
  ConstraintSet none = planar;
  none.constraints.resize(1);
  TrackConstraint k;
  k.type = ConstraintType::kKinematics;
  Joint j;
  j.twist(2) = 1.0;
  k.joints = {j};
  none.constraints.push_back(k);
  try {
    Tracker t(camera, {BuildEdgeModel(box)}, {pose}, TrackerOptions{}, none);
    FAIL() << "no error";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("no degree of freedom"), std::string::npos) << e.what();
  }
  ConstraintSet contradiction;
  TrackConstraint a;
  a.type = ConstraintType::kInequality;
  a.twist = Eigen::VectorXd::Unit(6, 0);
  a.max = -1e-6;  // x <= -1 um
  TrackConstraint b = a;
  b.twist = -a.twist;  // x >= 1 um
  contradiction.constraints = {a, b};
  try {
    Tracker t(camera, {BuildEdgeModel(box)}, {pose}, TrackerOptions{}, contradiction);
    FAIL() << "no error";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("contradict"), std::string::npos) << e.what();
  }
}

TEST(ConstraintsJson, ParsesTheDocumentedFormatAndNamesBadValuesByPath) {
  const std::vector<std::string> bodies = {"left", "right"};
  const ConstraintSet set = ConstraintsFromJson(
      R"({"constraints": [{"type": "linked", "body": "left", "other": 1, "free": [[1,0,0,0,0,0]]},
                          {"type": "optical_axis", "body": "right"},
                          {"type": "direction", "body": 0, "twist": [0,1,0,0,0,0]}]})",
      "c.json", bodies, false);
  ASSERT_EQ(set.constraints.size(), 3u);
  EXPECT_EQ(set.constraints[0].other_body, 1);
  EXPECT_EQ(set.constraints[1].body, 1);
  auto error = [&](const char* text) {
    try {
      ConstraintsFromJson(text, "c.json", bodies, false);
    } catch (const InvalidArgument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error(R"({"constraints": [{"type": "planar", "body": "middle"}]})").find("c.json: constraints[0].body: no body named \"middle\""), std::string::npos);
  EXPECT_NE(error(R"({"constraints": [{"type": "direction", "body": 0, "twist": [1,0,0,0,0,1e999]}]})").find("c.json: not valid JSON"), std::string::npos);
  EXPECT_NE(error(R"({"constraints": [{"type": "linked", "body": 0, "other": 1, "free": [[0,0,0,0,0,0]]}]})").find("constraints[0].free[0]"), std::string::npos);
  EXPECT_NE(error(R"({"constraints": [{"type": "planar", "body": 0, "normals": [0,0,1]}]})").find("constraints[0].normals: unknown key"), std::string::npos);
  EXPECT_NE(error(R"({"constraints": [{"type": "glue", "body": 0}]})").find("unknown constraint type"), std::string::npos);
  EXPECT_NE(error(R"({"constraints": [{"type": "kinematics", "body": 0, "joints": [{"twist": [1,0,0,0,0,"x"]}]}]})").find("constraints[0].joints[0].twist[5]"), std::string::npos);
  EXPECT_NE(error(R"({"constraints": [{"type": "direction", "body": 0, "twist": [1,0,0]}]})").find("constraints[0].twist: expected an array of 6"), std::string::npos);
  EXPECT_EQ(error(R"({"constraints": [{"type": "planar", "body": 0}]})"), "no error");
}

}  // namespace
}  // namespace semvis
