#include "semvis/dense/dense.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "semvis/dense/dense_test_util.h"

namespace semvis {
namespace {

constexpr int kWidth = 256, kHeight = 200;
const Eigen::Vector3d kNormal = Eigen::Vector3d(-0.15, 0.05, 1).normalized();  // n . X = 0

// Three scaled-orthographic views of a textured tilted plane, tilted -5, 0, +5 deg about x,
// with 200 sparse points on it.
struct PlaneSeries {
  Reconstruction rec;
  std::vector<ImageU8> images;
  explicit PlaneSeries(const std::vector<double>& tilts_deg) {
    const testing::Texture texture(5);
    for (std::size_t f = 0; f < tilts_deg.size(); ++f) {
      ReconstructedFrame frame;
      frame.image_index = static_cast<int>(f);
      frame.camera_from_world =
          Eigen::AngleAxisd(tilts_deg[f] * 3.14159265358979323846 / 180, Eigen::Vector3d::UnitX())
              .toRotationMatrix();
      frame.scale = 1.0;
      frame.translation_px = Eigen::Vector2d(0.5 * (kWidth - 1), 0.5 * (kHeight - 1));
      rec.frames.push_back(frame);
      images.push_back(testing::RenderPlane(frame, kNormal, texture, kWidth, kHeight, 2.0, 20 + f));
    }
    for (int i = 0; i < 200; ++i) {
      ReconstructedPoint p;
      const double x = -100 + (i % 20) * 10, y = -80 + (i / 20) * 16;
      p.position = Eigen::Vector3d(x, y, -(kNormal.x() * x + kNormal.y() * y) / kNormal.z());
      rec.points.push_back(p);
    }
    rec.ok = true;
  }
};

TEST(Dense, TexturedPlaneEndToEnd) {
  const PlaneSeries s({-5, 0, 5});
  DenseOptions options;
  options.max_frame_gap = 2;
  options.max_pairs_per_frame = 2;  // (0, 1), (0, 2), (1, 2)
  const DenseResult r = RunDense(s.rec, s.images, options);
  ASSERT_TRUE(r.ok()) << r.reason;
  ASSERT_EQ(r.pairs.size(), 3u);
  EXPECT_NEAR(r.pairs[0].baseline_deg, 5.0, 1e-9);
  EXPECT_NEAR(r.pairs[1].baseline_deg, 10.0, 1e-9);
  // Most of the image becomes points, on the plane without bias: 0.05 px of disparity is 0.57
  // units of height at 5 deg, 0.29 at 10 deg (measured: mean e 0.009, mean |e| 0.32, rms 0.41).
  EXPECT_GT(r.points.size(), 0.6 * kWidth * kHeight);
  double sum = 0, sum2 = 0, signed_sum = 0;
  std::vector<double> sigmas;
  for (const DensePoint& p : r.points) {
    const double e = kNormal.dot(p.position);
    sum += std::abs(e);
    signed_sum += e;
    sum2 += e * e;
    sigmas.push_back(p.sigma);
  }
  std::nth_element(sigmas.begin(), sigmas.begin() + sigmas.size() / 2, sigmas.end());
  const double mean_abs = sum / r.points.size(), rms = std::sqrt(sum2 / r.points.size());
  std::printf("plane: mean e %.4f, mean |e| %.4f, rms %.4f, median sigma %.4f, consistency %.4f px\n", signed_sum / r.points.size(), mean_abs,
              rms, sigmas[sigmas.size() / 2], r.mean_consistency_px);
  EXPECT_LT(std::abs(signed_sum / r.points.size()), 0.05);
  EXPECT_LT(mean_abs, 0.4);
  EXPECT_LT(rms, 0.5);
  EXPECT_LT(rms, 3.0 * sigmas[sigmas.size() / 2]);  // the sigmas are of the right size
  EXPECT_LT(r.mean_consistency_px, 0.1);
  for (const DensePairStats& p : r.pairs) {
    EXPECT_GT(p.refined, 0.7 * kWidth * kHeight);
    EXPECT_LT(p.median_sigma_px, 0.1);
  }
}

// The same plane seen by perspective cameras (f 4000 px, 3000 units away, tilts -5, 0, 5 deg
// about x: a vertical baseline, so stereoRectify's canvas is transposed).
TEST(Dense, PerspectivePlaneEndToEnd) {
  const testing::Texture texture(5);
  Reconstruction rec;
  rec.camera_model = "perspective";
  rec.focal_length_px = 4000;
  std::vector<ImageU8> images;
  const Eigen::Vector2d c(0.5 * (kWidth - 1), 0.5 * (kHeight - 1));
  for (int f = 0; f < 3; ++f) {
    ReconstructedFrame frame;
    frame.image_index = f;
    frame.camera_from_world =
        Eigen::AngleAxisd((f - 1) * 5.0 * 3.14159265358979323846 / 180, Eigen::Vector3d::UnitX())
            .toRotationMatrix();
    frame.translation = Eigen::Vector3d(0, 0, 3000);  // the world origin 3000 in front
    frame.scale = rec.focal_length_px / 3000;
    rec.frames.push_back(frame);
    // Each pixel's ray from the centre -R^T T meets the plane n . X = 0.
    const Eigen::Vector3d centre = -frame.camera_from_world.transpose() * frame.translation;
    std::mt19937 rng(30 + f);
    std::normal_distribution<double> gauss(0.0, 2.0);
    ImageU8 image(kWidth, kHeight);
    for (int y = 0; y < kHeight; ++y) {
      for (int x = 0; x < kWidth; ++x) {
        const Eigen::Vector3d ray = frame.camera_from_world.transpose() *
                                    Eigen::Vector3d((x - c.x()) / 4000, (y - c.y()) / 4000, 1);
        const Eigen::Vector3d p = centre - kNormal.dot(centre) / kNormal.dot(ray) * ray;
        image(x, y) = testing::ToGrey(texture(p.x() * frame.scale, p.y() * frame.scale) + gauss(rng));
      }
    }
    images.push_back(image);
  }
  for (int i = 0; i < 200; ++i) {
    ReconstructedPoint p;
    const double x = (-100 + (i % 20) * 10) / 1.3, y = (-80 + (i / 20) * 16) / 1.3;
    p.position = Eigen::Vector3d(x, y, -(kNormal.x() * x + kNormal.y() * y) / kNormal.z());
    rec.points.push_back(p);
  }
  DenseOptions options;
  const DenseResult r = RunDense(rec, images, options);
  ASSERT_TRUE(r.ok()) << r.reason;
  EXPECT_EQ(r.pairs.size(), 3u);
  EXPECT_GT(r.points.size(), 0.6 * kWidth * kHeight);
  double sum2 = 0, signed_sum = 0;
  for (const DensePoint& p : r.points) {
    const double e = kNormal.dot(p.position) * 4000 / 3000;  // in pixels at the plane
    sum2 += e * e;
    signed_sum += e;
  }
  const double rms_px = std::sqrt(sum2 / r.points.size());
  std::printf("perspective plane: mean %.4f rms %.4f px, consistency %.4f px\n",
              signed_sum / r.points.size(), rms_px, r.mean_consistency_px);
  EXPECT_LT(std::abs(signed_sum / r.points.size()), 0.1);
  EXPECT_LT(rms_px, 0.6);
  EXPECT_LT(r.mean_consistency_px, 0.1);
}

TEST(Dense, TooFewFramesAndNoBaselineAreResults) {
  const PlaneSeries one({0});
  EXPECT_EQ(RunDense(one.rec, one.images, DenseOptions{}).status, DenseStatus::kTooFewFrames);
  const PlaneSeries close({0, 1, 2});  // steps of 1 deg, window 3-15 deg, gap 2
  DenseOptions gap1;
  gap1.max_frame_gap = 1;
  const DenseResult r = RunDense(close.rec, close.images, gap1);
  EXPECT_EQ(r.status, DenseStatus::kNoBaseline);
  EXPECT_NE(r.reason.find("baseline"), std::string::npos);
}

TEST(Dense, BadInputThrows) {
  const PlaneSeries s({-5, 0, 5});
  DenseOptions bad;
  bad.block_size = 4;
  EXPECT_THROW(RunDense(s.rec, s.images, bad), InvalidArgument);
  EXPECT_NE(bad.Problem().find("block_size"), std::string::npos);
  std::vector<ImageU8> two(s.images.begin(), s.images.begin() + 2);
  EXPECT_THROW(RunDense(s.rec, two, DenseOptions{}), InvalidArgument);
}

// Same inputs, 1 and 2 threads: identical clouds.
TEST(Dense, ThreadCountDoesNotChangeTheResult) {
  const PlaneSeries s({-5, 0, 5});
  DenseOptions one, two;
  one.threads = 1;
  two.threads = 2;
  const DenseResult a = RunDense(s.rec, s.images, one), b = RunDense(s.rec, s.images, two);
  ASSERT_EQ(a.points.size(), b.points.size());
  for (std::size_t k = 0; k < a.points.size(); ++k)
    ASSERT_EQ(a.points[k].position, b.points[k].position) << k;
}

}  // namespace
}  // namespace semvis
