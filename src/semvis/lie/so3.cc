#include "semvis/lie/so3.h"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// Below this angle the Rodrigues coefficients switch to their Taylor series; the
// truncation error there is below 1e-17, under double rounding.
constexpr double kSmallAngle = 1e-4;

}  // namespace

SO3 SO3::FromMatrix(const Eigen::Matrix3d& r, double tolerance) {
  SEMVIS_CHECK(r.allFinite(), "rotation matrix has non-finite entries");
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d nearest = svd.matrixU() * d * svd.matrixV().transpose();
  SEMVIS_CHECK(d(2, 2) > 0, "matrix is a reflection (det < 0), not a rotation");
  const double error = (nearest - r).norm();
  SEMVIS_CHECK(error <= tolerance, "matrix is not a rotation: distance to SO(3) is "
                                       << error << " (tolerance " << tolerance << ")");
  return SO3(nearest, 0);
}

Eigen::Matrix3d SO3::Hat(const Tangent& w) {
  Eigen::Matrix3d m;
  m << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return m;
}

SO3::Tangent SO3::Vee(const Eigen::Matrix3d& m) { return {m(2, 1), m(0, 2), m(1, 0)}; }

Eigen::Matrix3d SO3::Generator(int i) {
  SEMVIS_CHECK(i >= 0 && i < 3, "SO3 generator index must be 0..2, got " << i);
  return Hat(Tangent::Unit(i));
}

SO3 SO3::Exp(const Tangent& w) {
  const double theta2 = w.squaredNorm();
  const double theta = std::sqrt(theta2);
  double a, b;  // R = I + a W + b W^2
  if (theta < kSmallAngle) {
    a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0;
    b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0;
  } else {
    // 1 - cos = 2 sin^2(theta/2) keeps full relative precision at small angles.
    const double s = std::sin(0.5 * theta);
    a = std::sin(theta) / theta;
    b = 2.0 * s * s / theta2;
  }
  const Eigen::Matrix3d W = Hat(w);
  return SO3(Eigen::Matrix3d::Identity() + a * W + b * W * W, 0);
}

SO3::Tangent SO3::Log() const {
  const Eigen::Matrix3d& r = rotation_;
  const Tangent skew = 0.5 * Tangent(r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1));
  const double sin_theta = skew.norm();
  const double cos_theta = 0.5 * (r.trace() - 1.0);
  const double theta = std::atan2(sin_theta, cos_theta);
  if (theta < kSmallAngle) {
    return skew * (1.0 + theta * theta / 6.0);
  }
  if (cos_theta > -0.7) {
    return skew * (theta / sin_theta);
  }
  // Near pi the skew part vanishes; take the axis from the symmetric part
  // B = (R + R^T)/2 - cos(theta) I = (1 - cos(theta)) n n^T, its largest column.
  const Eigen::Matrix3d b =
      0.5 * (r + r.transpose()) - cos_theta * Eigen::Matrix3d::Identity();
  int i = 0;
  b.diagonal().maxCoeff(&i);
  Tangent axis = b.col(i) / std::sqrt(b(i, i) * (1.0 - cos_theta));
  axis.normalize();
  if (axis.dot(skew) < 0) axis = -axis;
  return axis * theta;
}

Eigen::Matrix3d SO3::RightJacobian(const Tangent& w) {
  const double theta2 = w.squaredNorm();
  const double theta = std::sqrt(theta2);
  const Eigen::Matrix3d W = Hat(w);
  double b, c;  // Jr = I - b W + c W^2
  if (theta < kSmallAngle) {
    b = 0.5 - theta2 / 24.0;
    c = 1.0 / 6.0 - theta2 / 120.0;
  } else {
    const double s = std::sin(0.5 * theta);
    b = 2.0 * s * s / theta2;
    c = (theta - std::sin(theta)) / (theta2 * theta);
  }
  return Eigen::Matrix3d::Identity() - b * W + c * W * W;
}

Eigen::Matrix3d SO3::RightJacobianInverse(const Tangent& w) {
  const double theta2 = w.squaredNorm();
  const double theta = std::sqrt(theta2);
  const Eigen::Matrix3d W = Hat(w);
  double d;  // Jr^-1 = I + W/2 + d W^2
  if (theta < kSmallAngle) {
    d = 1.0 / 12.0 + theta2 / 720.0;
  } else {
    // (1 + cos) / sin = cot(theta/2): no 0/0 near pi, where sin and 1 + cos both vanish.
    const double half = 0.5 * theta;
    d = 1.0 / theta2 - std::cos(half) / (2.0 * theta * std::sin(half));
  }
  return Eigen::Matrix3d::Identity() + 0.5 * W + d * W * W;
}

}  // namespace semvis
