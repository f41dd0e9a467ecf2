// Inline definitions of the hot-path functions declared in camera.h (projection, Jacobians,
// pixel rays). Include camera.h, not this file.
#pragma once

#include <cmath>
#include <limits>
#include <type_traits>

#include "semvis/camera/camera.h"

namespace semvis {

inline Eigen::Vector2d Project(const PerspectiveCamera& cam, const Eigen::Vector3d& p_in_camera,
                               Eigen::Matrix<double, 2, 3>* J_pixel_point) {
  const double z = p_in_camera.z();
  if (!(z > 0.0)) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return {nan, nan};
  }
  const double inv_z = 1.0 / z;
  const double xn = p_in_camera.x() * inv_z;
  const double yn = p_in_camera.y() * inv_z;
  if (J_pixel_point) {
    // Eq. 4.7: d(x/z)/dp = [1 0 -x/z] / z, d(y/z)/dp = [0 1 -y/z] / z.
    (*J_pixel_point) << cam.fu * inv_z, cam.s * inv_z, -(cam.fu * xn + cam.s * yn) * inv_z,  //
        0.0, cam.fv * inv_z, -cam.fv * yn * inv_z;
  }
  return {cam.fu * xn + cam.s * yn + cam.u0, cam.fv * yn + cam.v0};  // Eq. 3.8
}

inline Eigen::Vector2d Project(const ParallelCamera& cam, const Eigen::Vector3d& p_in_camera,
                               Eigen::Matrix<double, 2, 3>* J_pixel_point) {
  if (J_pixel_point) {
    (*J_pixel_point) << cam.k, cam.s, 0.0,  //
        0.0, cam.k, 0.0;
  }
  // Eq. 3.9 / 4.34: depth does not enter.
  return {cam.k * p_in_camera.x() + cam.s * p_in_camera.y() + cam.u0,
          cam.k * p_in_camera.y() + cam.v0};
}

inline Eigen::Vector2d Project(const Camera& cam, const Eigen::Vector3d& p_in_camera,
                               Eigen::Matrix<double, 2, 3>* J_pixel_point) {
  return std::visit([&](const auto& c) { return Project(c, p_in_camera, J_pixel_point); }, cam);
}

inline Eigen::Vector2d ProjectModelPoint(const Camera& cam, const SE3& camera_from_model,
                                         const Eigen::Vector3d& p_in_model,
                                         Eigen::Matrix<double, 2, 6>* J_pixel_twist) {
  const Eigen::Vector3d p_in_camera = camera_from_model * p_in_model;
  if (!J_pixel_twist) return Project(cam, p_in_camera, nullptr);
  Eigen::Matrix<double, 2, 3> J_pixel_point;
  const Eigen::Vector2d pixel = Project(cam, p_in_camera, &J_pixel_point);
  if (!std::isfinite(pixel.x())) return pixel;
  // d/dalpha (R (Exp(alpha) x) + t) at 0 = R [I, -hat(x)] (eq. 4.5-4.8).
  const Eigen::Matrix<double, 2, 3> J_pixel_model = J_pixel_point * camera_from_model.rotation();
  const Eigen::Vector3d& x = p_in_model;
  J_pixel_twist->leftCols<3>() = J_pixel_model;
  // Column i of -hat(x) is e_i x x, so J * (-hat(x)) columns are J * (e_i x x).
  J_pixel_twist->col(3) = J_pixel_model.col(2) * x.y() - J_pixel_model.col(1) * x.z();
  J_pixel_twist->col(4) = J_pixel_model.col(0) * x.z() - J_pixel_model.col(2) * x.x();
  J_pixel_twist->col(5) = J_pixel_model.col(1) * x.x() - J_pixel_model.col(0) * x.y();
  return pixel;
}

inline Eigen::Vector2d ProjectPlanar(const ParallelCamera& cam, const SE2& camera_from_model,
                                     const Eigen::Vector2d& p_in_model,
                                     Eigen::Matrix<double, 2, 3>* J_pixel_twist) {
  const Eigen::Vector2d p = camera_from_model * p_in_model;
  if (J_pixel_twist) {
    // Eq. 4.36: J = A R [I, (-y, x)^T], A = [k s; 0 k] the parallel projection's 2x2 part.
    Eigen::Matrix2d a;
    a << cam.k, cam.s, 0.0, cam.k;
    const Eigen::Matrix2d a_r = a * camera_from_model.rotation();
    J_pixel_twist->leftCols<2>() = a_r;
    J_pixel_twist->col(2) = a_r * Eigen::Vector2d(-p_in_model.y(), p_in_model.x());
  }
  return {cam.k * p.x() + cam.s * p.y() + cam.u0, cam.k * p.y() + cam.v0};
}

inline Ray PixelRay(const Camera& cam, const Eigen::Vector2d& pixel) {
  return std::visit(
      [&](const auto& c) -> Ray {
        using T = std::decay_t<decltype(c)>;
        if constexpr (std::is_same_v<T, PerspectiveCamera>) {
          const double yn = (pixel.y() - c.v0) / c.fv;
          const double xn = (pixel.x() - c.u0 - c.s * yn) / c.fu;
          return {Eigen::Vector3d::Zero(), Eigen::Vector3d(xn, yn, 1.0).normalized()};
        } else {
          const double y = (pixel.y() - c.v0) / c.k;
          const double x = (pixel.x() - c.u0 - c.s * y) / c.k;
          return {Eigen::Vector3d(x, y, 0.0), Eigen::Vector3d::UnitZ()};
        }
      },
      cam);
}

}  // namespace semvis
