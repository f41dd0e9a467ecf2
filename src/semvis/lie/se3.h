// SE(3): rigid motions, H = [R t; 0 1] (thesis eq. 4.19), stored as an SO3 and a
// translation in metres.
//
// Twist coordinates are ordered xi = [v1 v2 v3 w1 w2 w3] (eq. 4.3); hat(xi) is eq. 4.2.
// Motion updates multiply on the right, in the body frame: H <- H * Exp(alpha) (eq. 4.12).
// Name poses `target_from_source` (camera_from_model) so that chains cancel.
#pragma once

#include <Eigen/Core>

#include "semvis/lie/so3.h"

namespace semvis {

class SE3 {
 public:
  using Tangent = Eigen::Matrix<double, 6, 1>;
  using AdjointMatrix = Eigen::Matrix<double, 6, 6>;
  static constexpr int kDoF = 6;

  SE3() : translation_(Eigen::Vector3d::Zero()) {}
  SE3(const SO3& rotation, const Eigen::Vector3d& translation)
      : rotation_(rotation), translation_(translation) {}
  // From a 4x4 homogeneous matrix; throws InvalidArgument when it is not a rigid motion.
  static SE3 FromMatrix(const Eigen::Matrix4d& h, double tolerance = 1e-6);

  static SE3 Exp(const Tangent& xi);
  Tangent Log() const;
  static Eigen::Matrix4d Hat(const Tangent& xi);  // eq. 4.2
  static Tangent Vee(const Eigen::Matrix4d& xi_hat);  // eq. 4.3
  // The i-th generator hat(e_i), i in 0..5: translations along x, y, z, then rotations
  // about x, y, z of the current (body) frame. (Eq. 4.4 as printed is garbled; these are
  // the standard six unit generators.)
  static Eigen::Matrix4d Generator(int i);

  const SO3& so3() const { return rotation_; }
  const Eigen::Matrix3d& rotation() const { return rotation_.matrix(); }
  const Eigen::Vector3d& translation() const { return translation_; }
  Eigen::Matrix4d matrix() const;

  SE3 Inverse() const;
  // Ad(H) = [R hat(t) R; 0 R] (eq. 4.20): twist in source (body) frame -> target frame.
  AdjointMatrix Adjoint() const;
  // Ad^-1(H) = [R^T -R^T hat(t); 0 R^T] (eq. 4.21).
  AdjointMatrix AdjointInverse() const;

  SE3 operator*(const SE3& other) const {
    return SE3(rotation_ * other.rotation_, rotation_.matrix() * other.translation_ + translation_);
  }
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const {
    return rotation_.matrix() * p + translation_;
  }

  // Geodesic interpolation a * Exp(s * Log(a^-1 b)), s in [0, 1].
  static SE3 Interpolate(const SE3& a, const SE3& b, double s);

 private:
  SO3 rotation_;
  Eigen::Vector3d translation_;
};

}  // namespace semvis
