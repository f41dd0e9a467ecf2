// SE(2): planar rigid motions [R t; 0 1]. Twist coordinates [v1 v2 w] (thesis eq. 4.31);
// updates multiply on the right (body frame), as in SE(3).
#pragma once

#include <Eigen/Core>

#include "semvis/lie/so2.h"

namespace semvis {

class SE2 {
 public:
  using Tangent = Eigen::Vector3d;
  static constexpr int kDoF = 3;

  SE2() : translation_(Eigen::Vector2d::Zero()) {}
  SE2(const SO2& rotation, const Eigen::Vector2d& translation)
      : rotation_(rotation), translation_(translation) {}
  SE2(double theta, const Eigen::Vector2d& translation)
      : rotation_(SO2::Exp(theta)), translation_(translation) {}
  static SE2 FromMatrix(const Eigen::Matrix3d& h, double tolerance = 1e-6);

  static SE2 Exp(const Tangent& xi);
  Tangent Log() const;
  static Eigen::Matrix3d Hat(const Tangent& xi);
  static Tangent Vee(const Eigen::Matrix3d& xi_hat);  // eq. 4.31
  // The i-th generator hat(e_i), i in 0..2 (eq. 4.35).
  static Eigen::Matrix3d Generator(int i);

  const SO2& so2() const { return rotation_; }
  Eigen::Matrix2d rotation() const { return rotation_.matrix(); }
  double angle() const { return rotation_.Log(); }
  const Eigen::Vector2d& translation() const { return translation_; }
  Eigen::Matrix3d matrix() const;

  SE2 Inverse() const;
  // Ad(M) = [R  [0 1; -1 0] t; 0 1] (eq. 4.32).
  Eigen::Matrix3d Adjoint() const;
  // Ad^-1(M) = [R^T  -R^T [0 1; -1 0] t; 0 1] (eq. 4.33).
  Eigen::Matrix3d AdjointInverse() const;

  SE2 operator*(const SE2& o) const {
    return SE2(rotation_ * o.rotation_, rotation_ * o.translation_ + translation_);
  }
  Eigen::Vector2d operator*(const Eigen::Vector2d& p) const { return rotation_ * p + translation_; }

 private:
  SO2 rotation_;
  Eigen::Vector2d translation_;
};

}  // namespace semvis
