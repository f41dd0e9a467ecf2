// SEM camera models (thesis sec. 3.3, 4.1, 4.5): a perspective (pinhole) camera for low
// magnification and a parallel (orthographic, scaled) camera above roughly 1000x.
//
// Frames: points `p_in_camera` are in the camera frame (metres; z along the optical axis,
// away from the detector toward the specimen); `camera_from_model` maps model points into
// it. Pixels: (0, 0) is the centre of the top-left pixel, u to the right, v down.
// Jacobians w.r.t. motion use the body-frame generators, H <- H * Exp(alpha), alpha = [v w]
// (eq. 4.12), so J_pixel_twist = J_pixel_point * R * [I, -hat(x)] (eq. 4.7-4.8, 4.36).
// Hot-path functions are inline (camera_inl.h): fixed-size Eigen, no allocation.
#pragma once

#include <Eigen/Core>
#include <variant>

#include "semvis/lie/se2.h"
#include "semvis/lie/se3.h"

namespace semvis {

// Eq. 3.5-3.8: u = fu*x/z + s*y/z + u0, v = fv*y/z + v0 ; pixels; point in camera frame,
// metres, z > 0.
struct PerspectiveCamera {
  double fu = 0, fv = 0, s = 0, u0 = 0, v0 = 0;
  int width = 0, height = 0;
  bool Check() const;  // finite, fu > 0, fv > 0, width > 0, height > 0
};

// Eq. 3.9 / 4.34 (with principal point): u = k*x + s*y + u0, v = k*y + v0 ; k in pixels
// per metre.
struct ParallelCamera {
  double k = 0, s = 0, u0 = 0, v0 = 0;
  int width = 0, height = 0;
  bool Check() const;  // finite, k > 0, width > 0, height > 0
};

using Camera = std::variant<PerspectiveCamera, ParallelCamera>;

bool CheckCamera(const Camera&);  // finite, positive focal/k, positive size
int Width(const Camera&);
int Height(const Camera&);
bool IsParallel(const Camera&);
// Metres per pixel at a point of the camera frame: |z| / fu (perspective), 1 / k (parallel).
double PixelSizeAt(const Camera&, const Eigen::Vector3d& p_in_camera);

// Projection of a point in the camera frame; optional J_pixel_point (2x3). Perspective
// needs z > 0 (caller's duty; returns a NaN pixel, and leaves J untouched, when z <= 0 so
// callers can test std::isfinite).
Eigen::Vector2d Project(const PerspectiveCamera&, const Eigen::Vector3d& p_in_camera,
                        Eigen::Matrix<double, 2, 3>* J_pixel_point = nullptr);
Eigen::Vector2d Project(const ParallelCamera&, const Eigen::Vector3d& p_in_camera,
                        Eigen::Matrix<double, 2, 3>* J_pixel_point = nullptr);
Eigen::Vector2d Project(const Camera&, const Eigen::Vector3d& p_in_camera,
                        Eigen::Matrix<double, 2, 3>* J_pixel_point = nullptr);

// Projection of a model point through camera_from_model, with the Jacobian w.r.t. the
// body-frame generators (H <- H*Exp(alpha), alpha = [v w]): eq. 4.7-4.8 (perspective),
// 4.36 (parallel). J_pixel_twist = J_pixel_point * R * [I, -hat(x)].
Eigen::Vector2d ProjectModelPoint(const Camera&, const SE3& camera_from_model,
                                  const Eigen::Vector3d& p_in_model,
                                  Eigen::Matrix<double, 2, 6>* J_pixel_twist = nullptr);

// SE(2) with the parallel model (sec. 4.5, eq. 4.34-4.36): model point in the model plane
// (metres), camera_from_model in SE(2) acting in the camera's x-y plane; J w.r.t. [v1 v2 w].
Eigen::Vector2d ProjectPlanar(const ParallelCamera&, const SE2& camera_from_model,
                              const Eigen::Vector2d& p_in_model,
                              Eigen::Matrix<double, 2, 3>* J_pixel_twist = nullptr);

// Viewing ray of a pixel in the camera frame (for ray casting): perspective: origin 0, unit
// direction through the pixel; parallel: origin (x, y, 0) with k*x + s*y + u0 = u etc.,
// direction (0, 0, 1).
struct Ray {
  Eigen::Vector3d origin, direction;
};
Ray PixelRay(const Camera&, const Eigen::Vector2d& pixel);

}  // namespace semvis

#include "semvis/camera/camera_inl.h"
