#include "semvis/dense/rectification.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "semvis/core/check.h"

namespace semvis {
namespace {

Eigen::Matrix3d Rotation(double about_x_deg, double about_z_deg) {
  constexpr double kRadPerDeg = 3.14159265358979323846 / 180.0;
  return (Eigen::AngleAxisd(about_z_deg * kRadPerDeg, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(about_x_deg * kRadPerDeg, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

ViewCamera Affine(const Eigen::Matrix3d& r, double scale, const Eigen::Vector2d& t) {
  ViewCamera c;
  c.P.topLeftCorner<2, 3>() = scale * r.topRows<2>();
  c.P.topRightCorner<2, 1>() = t;
  c.P(2, 3) = 1;
  c.viewing_direction = r.row(2).transpose();
  return c;
}

ViewCamera Perspective(const Eigen::Matrix3d& r, const Eigen::Vector3d& t, double f, int w, int h) {
  Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
  k(0, 0) = k(1, 1) = f;
  k(0, 2) = 0.5 * (w - 1);
  k(1, 2) = 0.5 * (h - 1);
  ViewCamera c;
  c.P << k * r, k * t;
  c.affine = false;
  c.viewing_direction = r.row(2).transpose();
  return c;
}

std::vector<Eigen::Vector3d> Points(int n, double extent) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-extent, extent);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < n; ++i) points.emplace_back(u(rng), u(rng), 0.3 * u(rng));
  return points;
}

// Tilt about x (epipolar lines vertical in the image) with a different scale and an in-plane
// rotation in the second view: corresponding points share a row within 0.05 px.
TEST(Rectification, AffinePairSharesRows) {
  const ViewCamera a = Affine(Rotation(-3, 0), 1.0, {400, 300});
  const ViewCamera b = Affine(Rotation(4, 10), 1.03, {420, 280});
  const Eigen::Vector3d reference(5, -3, 2);
  const Rectification r = RectifyPair(a, b, 800, 600, reference);
  double worst = 0;
  for (const Eigen::Vector3d& x : Points(500, 250)) {
    const Eigen::Vector2d ra = r.ToRectifiedA(a.Project(x)), rb = r.ToRectifiedB(b.Project(x));
    worst = std::max(worst, std::abs(ra.y() - rb.y()));
  }
  EXPECT_LT(worst, 0.05);
  EXPECT_LT(worst, 1e-9);  // exact for affine cameras, up to rounding
  // Rectified a is a rotation of image a.
  const Eigen::Matrix2d m = r.rectified_from_a.topLeftCorner<2, 2>();
  EXPECT_NEAR((m * m.transpose() - Eigen::Matrix2d::Identity()).norm(), 0, 1e-12);
  EXPECT_NEAR(m.determinant(), 1, 1e-12);
  // Zero disparity at the reference point, and disparity linear in the height off the plane
  // perpendicular to the mean viewing direction.
  const auto disparity = [&](const Eigen::Vector3d& x) {
    return r.ToRectifiedA(a.Project(x)).x() - r.ToRectifiedB(b.Project(x)).x();
  };
  EXPECT_NEAR(disparity(reference), 0, 1e-9);
  const Eigen::Vector3d w = (a.viewing_direction + b.viewing_direction).normalized();
  const Eigen::Vector3d e = w.unitOrthogonal();
  EXPECT_NEAR(disparity(reference + 100 * e), 0, 1e-9);
  EXPECT_NEAR(disparity(reference + 100 * w.cross(e)), 0, 1e-9);
  EXPECT_GT(std::abs(disparity(reference + 100 * w)), 5.0);  // 7 deg baseline: ~12 px
  EXPECT_NEAR(disparity(reference + 200 * w), 2 * disparity(reference + 100 * w), 1e-9);
  // The canvas holds both images (rotated by about 90 deg here: the tilt is about x).
  EXPECT_GE(std::min(r.width, r.height), 600);
  EXPECT_GE(std::max(r.width, r.height), 800);
}

TEST(Rectification, PerspectivePairSharesRows) {
  const int w = 640, h = 480;
  const double f = 8000;
  const Eigen::Matrix3d ra = Rotation(-2.5, 0), rb = Rotation(2.5, 0);
  // Both cameras look at the origin from a distance 4000 (world units).
  const Eigen::Vector3d ta(0, 0, 4000), tb(1.5, -2, 4000);
  const ViewCamera a = Perspective(ra, ta, f, w, h), b = Perspective(rb, tb, f, w, h);
  const Rectification r = RectifyPair(a, b, w, h, Eigen::Vector3d::Zero());
  double worst = 0;
  for (const Eigen::Vector3d& x : Points(500, 100)) {
    const Eigen::Vector2d ra2 = r.ToRectifiedA(a.Project(x)), rb2 = r.ToRectifiedB(b.Project(x));
    worst = std::max(worst, std::abs(ra2.y() - rb2.y()));
  }
  EXPECT_LT(worst, 0.05);
  const Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  EXPECT_NEAR(r.ToRectifiedA(a.Project(origin)).x() - r.ToRectifiedB(b.Project(origin)).x(), 0, 1e-6);
}

TEST(Rectification, TriangulateRecoversPoints) {
  const ViewCamera a = Affine(Rotation(-3, 0), 1.0, {400, 300});
  const ViewCamera b = Affine(Rotation(4, 10), 1.03, {420, 280});
  const ViewCamera pa = Perspective(Rotation(-2.5, 0), {0, 0, 4000}, 8000, 640, 480);
  const ViewCamera pb = Perspective(Rotation(2.5, 0), {1.5, -2, 4000}, 8000, 640, 480);
  const PairTriangulator affine(a, b), perspective(pa, pb);
  for (const Eigen::Vector3d& x : Points(50, 100)) {
    EXPECT_LT((Triangulate(a, b, a.Project(x), b.Project(x)) - x).norm(), 1e-8);
    EXPECT_LT((Triangulate(pa, pb, pa.Project(x), pb.Project(x)) - x).norm(), 1e-6);
    EXPECT_LT((affine(a.Project(x), b.Project(x)) - x).norm(), 1e-8);
    EXPECT_LT((perspective(pa.Project(x), pb.Project(x)) - x).norm(), 1e-6);
    // Off the epipolar line: the least-squares point of both.
    const Eigen::Vector2d u_b = b.Project(x) + Eigen::Vector2d(0.3, -0.2);
    EXPECT_LT((affine(a.Project(x), u_b) - Triangulate(a, b, a.Project(x), u_b)).norm(), 1e-8);
  }
}

TEST(Rectification, NoBaselineThrows) {
  const ViewCamera a = Affine(Rotation(2, 0), 1.0, {400, 300});
  const ViewCamera b = Affine(Rotation(2, 0), 1.0, {410, 300});
  EXPECT_THROW(RectifyPair(a, b, 800, 600, Eigen::Vector3d::Zero()), InvalidArgument);
  const ViewCamera p = Perspective(Rotation(2, 0), {0, 0, 100}, 1000, 800, 600);
  EXPECT_THROW(RectifyPair(a, p, 800, 600, Eigen::Vector3d::Zero()), InvalidArgument);
}

}  // namespace
}  // namespace semvis
