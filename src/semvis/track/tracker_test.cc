#include "semvis/track/tracker.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "semvis/track/track_test_util.h"

namespace semvis {
namespace {

using semvis::testing::MakeBox;
using semvis::testing::RenderSupersampled;
using semvis::testing::TestParallel;

constexpr double kUm = 1e-6;

// A 512x512 perspective SEM camera at about 500x (pixel ~0.45 um at 30 mm).
PerspectiveCamera TestPerspective() {
  PerspectiveCamera c;
  c.fu = c.fv = 0.03 / 0.45e-6;
  c.u0 = c.v0 = 255.5;
  c.width = c.height = 512;
  return c;
}

// A 60 x 40 x 10 um plate, slightly rotated so no edge is axis-aligned.
SE3 PlatePose(double z) {
  return SE3(SO3::Exp(Eigen::Vector3d(0.25, -0.2, 0.15)), Eigen::Vector3d(-30 * kUm, -20 * kUm, z));
}

TEST(Tracker, NormalDistanceJacobianMatchesFiniteDifferences) {
  const Camera camera = TestPerspective();
  const SE3 pose = PlatePose(0.03);
  const Eigen::Vector3d x(12 * kUm, 31 * kUm, 10 * kUm);
  const Eigen::Vector2d n = Eigen::Vector2d(0.6, -0.8);
  Eigen::Matrix<double, 2, 6> j = Eigen::Matrix<double, 2, 6>::Zero();
  const Eigen::Vector2d p0 = ProjectModelPoint(camera, pose, x, &j);
  const Eigen::Matrix<double, 1, 6> row = n.transpose() * j;
  for (int i = 0; i < 6; ++i) {
    const double h = i < 3 ? 1e-9 : 1e-6;
    SE3::Tangent e = SE3::Tangent::Zero();
    e(i) = h;
    const double dp = n.dot(ProjectModelPoint(camera, pose * SE3::Exp(e), x) - p0);
    const double dm = n.dot(ProjectModelPoint(camera, pose * SE3::Exp(-e), x) - p0);
    const double numeric = (dp - dm) / (2 * h);
    EXPECT_NEAR(row(i), numeric, 1e-6 * std::max(1.0, std::abs(numeric))) << i;
  }
}

TrackerOptions NoiseFreeOptions() {
  TrackerOptions options;
  options.max_iterations = 3;
  options.min_iterations = 1;
  options.weights.reject_fraction = 0.0;
  options.weights.edge_quality = false;
  options.sampling.spacing_px = 4.0;
  return options;
}

TEST(Tracker, RecoversSmallSE3MotionInFewIterations) {
  const Camera camera = TestPerspective();
  // A 40 um cube tilted so that three faces show, each some 25 px wide: every model edge is
  // an image edge, with no other edge within the search length.
  const TriangleMesh box = MakeBox(40 * kUm, 40 * kUm, 40 * kUm);
  const SE3 truth(SO3::Exp(Eigen::Vector3d(0.35, -0.3, 0.2)), Eigen::Vector3d(-20 * kUm, -20 * kUm, 0.03));
  const ImageU16 image = RenderSupersampled(camera, {{&box, truth, 0}}, 8);
  // Start 1.5 px off in x and y and 0.01 rad about the optical axis.
  SE3::Tangent delta;
  delta << 0.6 * kUm, -0.5 * kUm, 0.0, 0.0, 0.0, 0.01;
  const SE3 start = truth * SE3::Exp(delta);
  TrackerOptions options = NoiseFreeOptions();
  options.max_iterations = 3;
  options.search.half_length_px = 8;
  Tracker tracker(camera, {BuildEdgeModel(box)}, {start}, options);
  const TrackResult r = tracker.Track(image.view());
  ASSERT_EQ(r.bodies.size(), 1u);
  EXPECT_EQ(r.bodies[0].status, TrackStatus::kOk) << r.bodies[0].reason;
  EXPECT_LE(r.bodies[0].iterations, 3);
  const SE3 err = truth.Inverse() * r.bodies[0].camera_from_model;
  // Lateral accuracy well below a pixel (0.45 um); depth is weakly observable at 500x.
  const Eigen::Vector3d centre(20 * kUm, 20 * kUm, 20 * kUm);
  const Eigen::Vector2d lateral_px = Project(camera, r.bodies[0].camera_from_model * centre) -
                                     Project(camera, truth * centre);
  EXPECT_LT(lateral_px.norm(), 0.1);
  EXPECT_LT(std::abs(err.so3().Log().z()), 1e-3);
  EXPECT_LT(r.bodies[0].rms_px, 0.2);
}

TEST(Tracker, RecoversSmallSE2MotionWithParallelCamera) {
  const ParallelCamera camera = TestParallel();
  const TriangleMesh box = MakeBox(40 * kUm, 25 * kUm, 3 * kUm);
  const SE3 truth(SO3::Exp(Eigen::Vector3d(0, 0, 0.3)), Eigen::Vector3d(-15 * kUm, -14 * kUm, 0.01));
  const ImageU16 image = RenderSupersampled(camera, {{&box, truth, 0}}, 8);
  SE3::Tangent delta;
  delta << 0.3 * kUm, 0.25 * kUm, 0.0, 0.0, 0.0, 0.02;
  TrackerOptions options = NoiseFreeOptions();
  options.se2 = true;
  Tracker tracker(camera, {BuildEdgeModel(box)}, {truth * SE3::Exp(delta)}, options);
  const TrackResult r = tracker.Track(image.view());
  EXPECT_EQ(r.bodies[0].status, TrackStatus::kOk) << r.bodies[0].reason;
  EXPECT_LE(r.bodies[0].iterations, 3);
  const SE3& est = r.bodies[0].camera_from_model;
  EXPECT_LT((est.translation() - truth.translation()).head<2>().norm() * camera.k, 0.05);  // px
  EXPECT_LT(std::abs((truth.Inverse() * est).so3().Log().z()), 1e-3);
  EXPECT_NEAR(est.translation().z(), truth.translation().z(), 1e-15);
  ASSERT_EQ(r.bodies[0].covariance.rows(), 3);
  EXPECT_GT(r.bodies[0].covariance(0, 0), 0.0);
}

TEST(Tracker, InvisibleDiagonalsNeverProduceSamples) {
  const ParallelCamera camera = TestParallel();
  const TriangleMesh box = MakeBox(40 * kUm, 40 * kUm, 5 * kUm);
  // Seen straight down the z axis: only the square outline is an image edge; the top face's
  // diagonal (an invisible edge) runs corner to corner.
  const SE3 pose(SO3(), Eigen::Vector3d(-20 * kUm, -20 * kUm, 0.01));
  std::vector<EdgeModel> models;
  models.push_back(BuildEdgeModel(box));
  std::vector<SE3> poses = {pose};
  std::vector<double> spacing;
  std::vector<EdgeSample> samples;
  SamplingOptions options;
  options.spacing_px = 2.0;
  SampleVisibleEdges(camera, models, poses, options, &spacing, &samples);
  ASSERT_GT(samples.size(), 100u);
  for (const EdgeSample& s : samples) {
    // Every sample lies on the outline: x or y at 0 or 40 um.
    const double x = s.p_in_model.x() / kUm, y = s.p_in_model.y() / kUm;
    const bool on_outline = std::abs(x) < 1e-6 || std::abs(x - 40) < 1e-6 || std::abs(y) < 1e-6 ||
                            std::abs(y - 40) < 1e-6;
    EXPECT_TRUE(on_outline) << x << " " << y;
  }
  for (const MeshEdge& e : models[0].edges) EXPECT_NE(e.edge_class, EdgeClass::kInvisible);
}

TEST(Tracker, OccludedEdgesAreDropped) {
  const ParallelCamera camera = TestParallel();
  const TriangleMesh box = MakeBox(40 * kUm, 40 * kUm, 5 * kUm);
  const TriangleMesh cover = MakeBox(30 * kUm, 60 * kUm, 2 * kUm);
  // The cover lies nearer the beam (smaller z) over the left part of the box.
  const SE3 box_pose(SO3(), Eigen::Vector3d(-20 * kUm, -20 * kUm, 0.01));
  const SE3 cover_pose(SO3(), Eigen::Vector3d(-30 * kUm, -30 * kUm, 0.01 - 10 * kUm));
  std::vector<EdgeModel> models;
  models.push_back(BuildEdgeModel(box));
  models.push_back(BuildEdgeModel(cover));
  std::vector<SE3> poses = {box_pose, cover_pose};
  std::vector<double> spacing;
  std::vector<EdgeSample> samples;
  SamplingOptions options;
  options.spacing_px = 2.0;
  SampleVisibleEdges(camera, models, poses, options, &spacing, &samples);
  int box_samples = 0;
  for (const EdgeSample& s : samples) {
    if (s.body != 0) continue;
    ++box_samples;
    const Eigen::Vector3d p = box_pose * s.p_in_model;
    EXPECT_GE(p.x(), 0.0 - 1e-12) << "box sample under the cover at x = " << p.x() / kUm << " um";
  }
  EXPECT_GT(box_samples, 50);
}

TEST(Tracker, RejectsBadInput) {
  const ParallelCamera camera = TestParallel();
  const TriangleMesh box = MakeBox(40 * kUm, 40 * kUm, 5 * kUm);
  const SE3 away(SO3(), Eigen::Vector3d(1e-3, 0, 0.01));  // 1 mm off: outside the 100 um field
  EXPECT_THROW(Tracker(camera, {BuildEdgeModel(box)}, {away}, TrackerOptions{}), InvalidArgument);
  TrackerOptions se2;
  se2.se2 = true;
  EXPECT_THROW(Tracker(TestPerspective(), {BuildEdgeModel(box)},
                       {SE3(SO3(), Eigen::Vector3d(0, 0, 0.03))}, se2),
               InvalidArgument);
  const SE3 pose(SO3(), Eigen::Vector3d(-20 * kUm, -20 * kUm, 0.01));
  Tracker tracker(camera, {BuildEdgeModel(box)}, {pose}, TrackerOptions{});
  const ImageU16 small(100, 100);
  EXPECT_THROW(tracker.Track(small.view()), InvalidArgument);
  EXPECT_THROW(tracker.Track(ImageU16().view()), InvalidArgument);
}

TEST(Tracker, LostWhenTheBodyDisappears) {
  const ParallelCamera camera = TestParallel();
  const TriangleMesh box = MakeBox(40 * kUm, 30 * kUm, 5 * kUm);
  const SE3 pose(SO3::Exp(Eigen::Vector3d(0, 0, 0.2)), Eigen::Vector3d(-20 * kUm, -15 * kUm, 0.01));
  const ImageU16 image = RenderSupersampled(camera, {{&box, pose, 0}}, 4);
  Tracker tracker(camera, {BuildEdgeModel(box)}, {pose}, TrackerOptions{});
  for (int i = 0; i < 4; ++i) {
    const TrackResult r = tracker.Track(image.view());

    ASSERT_EQ(r.bodies[0].status, TrackStatus::kOk) << r.bodies[0].reason;
  }
  const ImageU16 empty(512, 512, 10000);  // the body is gone (flat background)
  const TrackResult r = tracker.Track(empty.view());
  EXPECT_EQ(r.bodies[0].status, TrackStatus::kLost);
  EXPECT_FALSE(r.bodies[0].reason.empty());
  // The last good pose is kept rather than a drifted one.
  // Lateral position within 0.05 px (0.2 um pixels); depth is unobservable under parallel
  // projection and held by the optical-axis constraint.
  EXPECT_LT((r.bodies[0].camera_from_model.translation() - pose.translation()).norm(), 0.05 * 0.2e-6);
}

}  // namespace
}  // namespace semvis

namespace semvis {
namespace {

// A flat plate seen frontally at 500x: rotating it about an in-plane axis while shifting it
// sideways barely changes the image, so noise drives plain Gauss-Newton along that direction.
// The weak-direction prior must hold the out-of-plane rotation near the truth.
TEST(Tracker, WeakDirectionPriorHoldsOutOfPlaneRotationOfAFlatPlate) {
  const Camera camera = TestPerspective();
  const TriangleMesh plate = MakeBox(120 * kUm, 90 * kUm, 20 * kUm);
  const SE3 truth(SO3::Exp(Eigen::Vector3d(0, 0, 0.1)), Eigen::Vector3d(-60 * kUm, -45 * kUm, 0.03));
  const ImageU16 clean = RenderSupersampled(camera, {{&plate, truth, 0}}, 4);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0.0, 4000.0);
  TrackerOptions options;
  Tracker tracker(camera, {BuildEdgeModel(plate)}, {truth}, options);
  double worst = 0.0;
  for (int f = 0; f < 10; ++f) {
    ImageU16 image = clean;
    for (int v = 0; v < image.height(); ++v) {
      for (int u = 0; u < image.width(); ++u) {
        image(u, v) = static_cast<std::uint16_t>(std::clamp(image(u, v) + noise(rng), 0.0, 65535.0));
      }
    }
    const TrackResult r = tracker.Track(image.view());
    ASSERT_EQ(r.bodies[0].status, TrackStatus::kOk) << f << ": " << r.bodies[0].reason;
    const Eigen::Vector3d w = (truth.so3().Inverse() * r.bodies[0].camera_from_model.so3()).Log();
    worst = std::max(worst, w.head<2>().norm());
    // Lateral position of the plate's centre within 0.1 px.
    const Eigen::Vector3d centre(60 * kUm, 45 * kUm, 0);
    EXPECT_LT((Project(camera, r.bodies[0].camera_from_model * centre) - Project(camera, truth * centre)).norm(), 0.1);
  }
  EXPECT_LT(worst, 0.01);  // rad; without the prior the estimate wanders by ~0.1 rad
}

TEST(Tracker, WeakDirectionSigmaIsValidated) {
  TrackerOptions options;
  options.weak_direction_sigma_px = -1.0;
  EXPECT_FALSE(options.Check());
  options.weak_direction_sigma_px = NAN;
  EXPECT_FALSE(options.Check());
  options.weak_direction_sigma_px = 0.0;
  EXPECT_TRUE(options.Check());
}

}  // namespace
}  // namespace semvis
