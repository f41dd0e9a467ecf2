// SO(3): rotations of 3-space, stored as an orthonormal 3x3 matrix with det +1.
//
// Tangent: w = axis * angle in radians, exp via Rodrigues (Taylor near 0), log stable
// near 0 and near pi. hat(w) is the skew matrix with hat(w) x = w x x (thesis eq. 4.2,
// upper-left block). Frames: a rotation `target_from_source` maps source coordinates to
// target coordinates.
#pragma once

#include <Eigen/Core>

namespace semvis {

class SO3 {
 public:
  using Tangent = Eigen::Vector3d;
  static constexpr int kDoF = 3;

  SO3() : rotation_(Eigen::Matrix3d::Identity()) {}
  // Projects `r` onto SO(3) (nearest rotation by SVD); throws InvalidArgument when `r` is
  // not finite or is further than `tolerance` (Frobenius) from a rotation.
  static SO3 FromMatrix(const Eigen::Matrix3d& r, double tolerance = 1e-6);

  static SO3 Exp(const Tangent& w);
  Tangent Log() const;
  static Eigen::Matrix3d Hat(const Tangent& w);
  static Tangent Vee(const Eigen::Matrix3d& w_hat);
  // The i-th generator hat(e_i), i in 0..2.
  static Eigen::Matrix3d Generator(int i);

  // Right Jacobian: Exp(w + dw) ~= Exp(w) Exp(Jr(w) dw); and its inverse.
  static Eigen::Matrix3d RightJacobian(const Tangent& w);
  static Eigen::Matrix3d RightJacobianInverse(const Tangent& w);

  const Eigen::Matrix3d& matrix() const { return rotation_; }
  SO3 Inverse() const { return SO3(rotation_.transpose(), 0); }
  // Ad(R) = R: maps tangents of the source frame to the target frame.
  const Eigen::Matrix3d& Adjoint() const { return rotation_; }

  SO3 operator*(const SO3& other) const { return SO3(rotation_ * other.rotation_, 0); }
  Eigen::Vector3d operator*(const Eigen::Vector3d& p) const { return rotation_ * p; }

 private:
  // Tag constructor: trusts that `r` is a rotation.
  SO3(const Eigen::Matrix3d& r, int /*trusted*/) : rotation_(r) {}
  Eigen::Matrix3d rotation_;
};

}  // namespace semvis
