#include "semvis/lie/se2.h"

#include <cmath>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kSmallAngle = 1e-4;

// sin(t)/t and (1 - cos(t))/t, with Taylor series near 0.
void Coefficients(double theta, double* a, double* b) {
  if (std::abs(theta) < kSmallAngle) {
    const double t2 = theta * theta;
    *a = 1.0 - t2 / 6.0;
    *b = theta / 2.0 - theta * t2 / 24.0;
  } else {
    const double s = std::sin(0.5 * theta);  // 1 - cos = 2 sin^2(theta/2), no cancellation
    *a = std::sin(theta) / theta;
    *b = 2.0 * s * s / theta;
  }
}

}  // namespace

SO2 SO2::FromMatrix(const Eigen::Matrix2d& r, double tolerance) {
  SEMVIS_CHECK(r.allFinite(), "rotation matrix has non-finite entries");
  const double theta = std::atan2(r(1, 0) - r(0, 1), r(0, 0) + r(1, 1));
  const SO2 nearest = Exp(theta);
  const double error = (nearest.matrix() - r).norm();
  SEMVIS_CHECK(error <= tolerance, "matrix is not a 2D rotation: distance is "
                                       << error << " (tolerance " << tolerance << ")");
  return nearest;
}

Eigen::Matrix2d SO2::Hat(double theta) {
  Eigen::Matrix2d m;
  m << 0, -theta, theta, 0;
  return m;
}

Eigen::Matrix2d SO2::matrix() const {
  Eigen::Matrix2d m;
  m << cos_, -sin_, sin_, cos_;
  return m;
}

SE2 SE2::FromMatrix(const Eigen::Matrix3d& h, double tolerance) {
  SEMVIS_CHECK(h.allFinite(), "pose matrix has non-finite entries");
  SEMVIS_CHECK(std::abs(h(2, 0)) + std::abs(h(2, 1)) + std::abs(h(2, 2) - 1.0) <= tolerance,
               "pose matrix bottom row must be [0 0 1]");
  return SE2(SO2::FromMatrix(h.topLeftCorner<2, 2>(), tolerance), h.topRightCorner<2, 1>());
}

Eigen::Matrix3d SE2::Hat(const Tangent& xi) {
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  m.topLeftCorner<2, 2>() = SO2::Hat(xi(2));
  m(0, 2) = xi(0);
  m(1, 2) = xi(1);
  return m;
}

SE2::Tangent SE2::Vee(const Eigen::Matrix3d& m) { return {m(0, 2), m(1, 2), m(1, 0)}; }

Eigen::Matrix3d SE2::Generator(int i) {
  SEMVIS_CHECK(i >= 0 && i < 3, "SE2 generator index must be 0..2, got " << i);
  return Hat(Tangent::Unit(i));
}

SE2 SE2::Exp(const Tangent& xi) {
  double a, b;
  Coefficients(xi(2), &a, &b);
  const Eigen::Vector2d t(a * xi(0) - b * xi(1), b * xi(0) + a * xi(1));
  return SE2(SO2::Exp(xi(2)), t);
}

SE2::Tangent SE2::Log() const {
  const double theta = rotation_.Log();
  double a, b;
  Coefficients(theta, &a, &b);
  // Inverse of V = [a -b; b a]: [a b; -b a] / (a^2 + b^2); a^2 + b^2 > 0 for |theta| <= pi.
  const double n = a * a + b * b;
  const Eigen::Vector2d& t = translation_;
  return {(a * t.x() + b * t.y()) / n, (-b * t.x() + a * t.y()) / n, theta};
}

Eigen::Matrix3d SE2::matrix() const {
  Eigen::Matrix3d m = Eigen::Matrix3d::Identity();
  m.topLeftCorner<2, 2>() = rotation_.matrix();
  m.topRightCorner<2, 1>() = translation_;
  return m;
}

SE2 SE2::Inverse() const {
  const SO2 r_inv = rotation_.Inverse();
  return SE2(r_inv, -(r_inv * translation_));
}

Eigen::Matrix3d SE2::Adjoint() const {
  Eigen::Matrix3d ad = Eigen::Matrix3d::Identity();
  ad.topLeftCorner<2, 2>() = rotation_.matrix();
  ad(0, 2) = translation_.y();
  ad(1, 2) = -translation_.x();
  return ad;
}

Eigen::Matrix3d SE2::AdjointInverse() const {
  Eigen::Matrix3d ad = Eigen::Matrix3d::Identity();
  const Eigen::Matrix2d rt = rotation_.matrix().transpose();
  ad.topLeftCorner<2, 2>() = rt;
  ad.topRightCorner<2, 1>() = -rt * Eigen::Vector2d(translation_.y(), -translation_.x());
  return ad;
}

}  // namespace semvis
