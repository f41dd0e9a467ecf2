#include "semvis/lie/se3.h"

#include <cmath>

#include "semvis/core/check.h"

namespace semvis {
namespace {

constexpr double kSmallAngle = 1e-4;

// V(w) = I + b W + c W^2, the left Jacobian of SO(3), maps v to the translation of Exp.
Eigen::Matrix3d LeftJacobianSO3(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  const double theta = std::sqrt(theta2);
  double b, c;
  if (theta < kSmallAngle) {
    b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0;
    c = 1.0 / 6.0 - theta2 / 120.0 + theta2 * theta2 / 5040.0;
  } else {
    const double s = std::sin(0.5 * theta);  // 1 - cos = 2 sin^2(theta/2), no cancellation
    b = 2.0 * s * s / theta2;
    c = (theta - std::sin(theta)) / (theta2 * theta);
  }
  const Eigen::Matrix3d W = SO3::Hat(w);
  return Eigen::Matrix3d::Identity() + b * W + c * W * W;
}

// V(w)^-1 = I - W/2 + d W^2, d = (1 - (theta/2) cot(theta/2)) / theta^2. The half-angle
// form matters: with theta sin / (2 (1 - cos)) the rounding of 1 - cos is amplified by
// 1/theta^4 and Exp(Log(H)) lost 1e-10 in translation at theta ~ 1e-3.
Eigen::Matrix3d LeftJacobianSO3Inverse(const Eigen::Vector3d& w) {
  const double theta2 = w.squaredNorm();
  const double theta = std::sqrt(theta2);
  double d;
  if (theta < kSmallAngle) {
    d = 1.0 / 12.0 + theta2 / 720.0;
  } else {
    const double half = 0.5 * theta;
    d = (1.0 - half * std::cos(half) / std::sin(half)) / theta2;
  }
  const Eigen::Matrix3d W = SO3::Hat(w);
  return Eigen::Matrix3d::Identity() - 0.5 * W + d * W * W;
}

}  // namespace

SE3 SE3::FromMatrix(const Eigen::Matrix4d& h, double tolerance) {
  SEMVIS_CHECK(h.allFinite(), "pose matrix has non-finite entries");
  SEMVIS_CHECK(std::abs(h(3, 0)) + std::abs(h(3, 1)) + std::abs(h(3, 2)) +
                       std::abs(h(3, 3) - 1.0) <= tolerance,
               "pose matrix bottom row must be [0 0 0 1]");
  return SE3(SO3::FromMatrix(h.topLeftCorner<3, 3>(), tolerance), h.topRightCorner<3, 1>());
}

Eigen::Matrix4d SE3::Hat(const Tangent& xi) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Zero();
  m.topLeftCorner<3, 3>() = SO3::Hat(xi.tail<3>());
  m.topRightCorner<3, 1>() = xi.head<3>();
  return m;
}

SE3::Tangent SE3::Vee(const Eigen::Matrix4d& m) {
  Tangent xi;
  xi.head<3>() = m.topRightCorner<3, 1>();
  xi.tail<3>() = SO3::Vee(m.topLeftCorner<3, 3>());
  return xi;
}

Eigen::Matrix4d SE3::Generator(int i) {
  SEMVIS_CHECK(i >= 0 && i < 6, "SE3 generator index must be 0..5, got " << i);
  return Hat(Tangent::Unit(i));
}

SE3 SE3::Exp(const Tangent& xi) {
  const Eigen::Vector3d w = xi.tail<3>();
  return SE3(SO3::Exp(w), LeftJacobianSO3(w) * xi.head<3>());
}

SE3::Tangent SE3::Log() const {
  Tangent xi;
  const Eigen::Vector3d w = rotation_.Log();
  xi.tail<3>() = w;
  xi.head<3>() = LeftJacobianSO3Inverse(w) * translation_;
  return xi;
}

Eigen::Matrix4d SE3::matrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = rotation_.matrix();
  m.topRightCorner<3, 1>() = translation_;
  return m;
}

SE3 SE3::Inverse() const {
  const SO3 r_inv = rotation_.Inverse();
  return SE3(r_inv, -(r_inv.matrix() * translation_));
}

SE3::AdjointMatrix SE3::Adjoint() const {
  AdjointMatrix ad = AdjointMatrix::Zero();
  const Eigen::Matrix3d& r = rotation_.matrix();
  ad.topLeftCorner<3, 3>() = r;
  ad.topRightCorner<3, 3>() = SO3::Hat(translation_) * r;
  ad.bottomRightCorner<3, 3>() = r;
  return ad;
}

SE3::AdjointMatrix SE3::AdjointInverse() const {
  AdjointMatrix ad = AdjointMatrix::Zero();
  const Eigen::Matrix3d rt = rotation_.matrix().transpose();
  ad.topLeftCorner<3, 3>() = rt;
  ad.topRightCorner<3, 3>() = -rt * SO3::Hat(translation_);
  ad.bottomRightCorner<3, 3>() = rt;
  return ad;
}

SE3 SE3::Interpolate(const SE3& a, const SE3& b, double s) {
  return a * Exp(s * (a.Inverse() * b).Log());
}

}  // namespace semvis
