#include "semvis/dense/fusion.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

namespace semvis {
namespace {

constexpr int kWidth = 120, kHeight = 100;

ViewCamera Tilted(double deg) {
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(deg * 3.14159265358979323846 / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  ViewCamera c;
  c.P.topLeftCorner<2, 3>() = r.topRows<2>();
  c.P.topRightCorner<2, 1>() = Eigen::Vector2d(60, 50);
  c.P(2, 3) = 1;
  c.viewing_direction = r.row(2).transpose();
  return c;
}

const Eigen::Vector3d kPlaneNormal = Eigen::Vector3d(-0.1, 0.05, 1).normalized();  // n . X = 0

// Exact disparities of the plane for the pair (a, b), sigma 0.05 px.
PairMeasurements PlanePair(int frame_a, int frame_b, const std::vector<ViewCamera>& cameras) {
  PairMeasurements p;
  p.frame_a = frame_a;
  p.frame_b = frame_b;
  p.camera_a = cameras[frame_a];
  p.camera_b = cameras[frame_b];
  p.rectification = RectifyPair(p.camera_a, p.camera_b, kWidth, kHeight, Eigen::Vector3d::Zero());
  const int w = p.rectification.width, h = p.rectification.height;
  p.disparity = ImageF32(w, h, NAN);
  p.disparity_sigma = ImageF32(w, h, NAN);
  const Eigen::Matrix<double, 2, 3> a = p.camera_a.P.topLeftCorner<2, 3>();
  const Eigen::Matrix<double, 3, 2> pinv = a.transpose() * (a * a.transpose()).inverse();
  const auto inside = [](const Eigen::Vector2d& u) {
    return u.x() >= 0 && u.y() >= 0 && u.x() <= kWidth - 1 && u.y() <= kHeight - 1;
  };
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const Eigen::Vector2d u_a = p.rectification.FromRectifiedA(Eigen::Vector2d(x, y));
      if (!inside(u_a)) continue;
      const Eigen::Vector3d x0 = pinv * (u_a - p.camera_a.P.topRightCorner<2, 1>());
      const Eigen::Vector3d v = p.camera_a.viewing_direction;
      const Eigen::Vector3d on_plane = x0 - kPlaneNormal.dot(x0) / kPlaneNormal.dot(v) * v;
      const Eigen::Vector2d u_b = p.camera_b.Project(on_plane);
      if (!inside(u_b)) continue;
      p.disparity(x, y) = static_cast<float>(x - p.rectification.ToRectifiedB(u_b).x());
      p.disparity_sigma(x, y) = 0.05f;
    }
  }
  return p;
}

struct Scene {
  std::vector<ViewCamera> cameras{Tilted(-4), Tilted(0), Tilted(4)};
  std::vector<ImageU8> images{ImageU8(kWidth, kHeight, 100), ImageU8(kWidth, kHeight, 100),
                              ImageU8(kWidth, kHeight, 100)};
  std::vector<const ImageU8*> image_pointers{&images[0], &images[1], &images[2]};
  std::vector<PairMeasurements> pairs;
  long corrupted = 0;

  // Pairs (0, 1), (1, 2), (0, 2); in the second, a 21 x 21 block of disparities 3 px off.
  explicit Scene(bool corrupt) {
    pairs = {PlanePair(0, 1, cameras), PlanePair(1, 2, cameras), PlanePair(0, 2, cameras)};
    if (corrupt) {
      PairMeasurements& p = pairs[1];
      for (int y = 40; y <= 60; ++y) {
        for (int x = 50; x <= 70; ++x) {
          if (std::isfinite(p.disparity(x, y))) {
            p.disparity(x, y) += 3.0f;
            ++corrupted;
          }
        }
      }
    }
    for (PairMeasurements& p : pairs) TriangulatePair(p, Eigen::Vector3d::Zero());
  }
};

double MaxPlaneDistance(const FusionResult& r) {
  double worst = 0;
  for (const DensePoint& p : r.points) worst = std::max(worst, std::abs(kPlaneNormal.dot(p.position)));
  return worst;
}

TEST(Fusion, ConsistentPlaneFusesExactly) {
  const Scene scene(false);
  const FusionResult r = FuseMeasurements(scene.pairs, scene.image_pointers, 1.0, DenseOptions{});
  ASSERT_GT(r.points.size(), 5000u);
  EXPECT_LT(MaxPlaneDistance(r), 1e-6);
  int with_normal = 0;
  for (const DensePoint& p : r.points) {
    EXPECT_EQ(p.grey, 100);
    EXPECT_GE(p.pairs, 2);
    EXPECT_GE(p.views, 2);
    if (p.normal.squaredNorm() == 0) continue;
    ++with_normal;
    EXPECT_NEAR(std::abs(p.normal.cast<double>().dot(kPlaneNormal)), 1.0, 1e-5);
    EXPECT_LT(p.normal.cast<double>().dot(scene.cameras[0].viewing_direction), 0);  // towards it
  }
  EXPECT_GT(with_normal, static_cast<int>(0.9 * r.points.size()));
  for (double c : r.consistency_px) EXPECT_LT(c, 1e-6);
  // Each point stands for at least two measurements.
  long fused = 0;
  for (long f : r.fused) fused += f;
  EXPECT_GE(fused, 2 * static_cast<long>(r.points.size()));
}

TEST(Fusion, DropsInconsistentMeasurements) {
  const Scene scene(true);
  ASSERT_GT(scene.corrupted, 400);
  const FusionResult r = FuseMeasurements(scene.pairs, scene.image_pointers, 1.0, DenseOptions{});
  const Scene clean(false);
  const FusionResult reference =
      FuseMeasurements(clean.pairs, clean.image_pointers, 1.0, DenseOptions{});
  // No fused point took a corrupted measurement (3 px of disparity is ~40 units of height):
  // at the block's border the bilinear disparity mixes in a fraction of it, within the tolerance
  // of 0.5 units ...
  EXPECT_LT(MaxPlaneDistance(r), 0.5);
  long off = 0;
  for (const DensePoint& p : r.points) off += std::abs(kPlaneNormal.dot(p.position)) > 1e-6;
  EXPECT_LT(off, 4 * 21 * 2);
  // ... and the corrupted ones, confirmed by no other pair, are dropped (besides the image
  // borders that only one pair sees, as in the clean scene).
  EXPECT_NEAR(r.inconsistent - reference.inconsistent, scene.corrupted, 60);
  EXPECT_LT(r.points.size(), reference.points.size() + 60);
  // Keeping single-pair points lets them through: the check is what removes them.
  DenseOptions single;
  single.min_agreeing_pairs = 1;
  const FusionResult loose = FuseMeasurements(scene.pairs, scene.image_pointers, 1.0, single);
  EXPECT_GT(MaxPlaneDistance(loose), 10.0);
  EXPECT_EQ(loose.inconsistent, 0);
}

TEST(Fusion, OnePairGivesNoPoints) {
  const Scene scene(false);
  const std::vector<PairMeasurements> one{scene.pairs[0]};
  const FusionResult r = FuseMeasurements(one, scene.image_pointers, 1.0, DenseOptions{});
  EXPECT_TRUE(r.points.empty());
  EXPECT_GT(r.inconsistent, 5000);
}

}  // namespace
}  // namespace semvis
