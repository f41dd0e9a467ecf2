// SO(2): planar rotations, stored as the angle's cosine and sine. Tangent: the angle in
// radians; Log returns it in (-pi, pi].
#pragma once

#include <Eigen/Core>
#include <cmath>

namespace semvis {

class SO2 {
 public:
  static constexpr int kDoF = 1;

  SO2() = default;
  static SO2 Exp(double theta) { return SO2(std::cos(theta), std::sin(theta)); }
  // From a 2x2 matrix; throws InvalidArgument when it is not a rotation within `tolerance`.
  static SO2 FromMatrix(const Eigen::Matrix2d& r, double tolerance = 1e-6);
  double Log() const { return std::atan2(sin_, cos_); }
  static Eigen::Matrix2d Hat(double theta);
  static double Vee(const Eigen::Matrix2d& theta_hat) { return theta_hat(1, 0); }
  static Eigen::Matrix2d Generator() { return Hat(1.0); }

  Eigen::Matrix2d matrix() const;
  SO2 Inverse() const { return SO2(cos_, -sin_); }
  double Adjoint() const { return 1.0; }

  SO2 operator*(const SO2& o) const {
    // Renormalise so that long chains of products stay on the circle.
    const double c = cos_ * o.cos_ - sin_ * o.sin_;
    const double s = sin_ * o.cos_ + cos_ * o.sin_;
    const double n = std::sqrt(c * c + s * s);
    return SO2(c / n, s / n);
  }
  Eigen::Vector2d operator*(const Eigen::Vector2d& p) const {
    return {cos_ * p.x() - sin_ * p.y(), sin_ * p.x() + cos_ * p.y()};
  }

 private:
  SO2(double c, double s) : cos_(c), sin_(s) {}
  double cos_ = 1.0;
  double sin_ = 0.0;
};

}  // namespace semvis
