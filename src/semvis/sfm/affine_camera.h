// The scaled-orthographic (affine) camera of structure from motion (thesis eq. 3.9 with s = 0,
// in world units; secs. 5.1-5.3): u = scale R.topRows<2>() X + t.
//
// R = camera_from_world (a rotation; its third row is the viewing direction), X in world
// units, u and t in pixels ((0, 0) the centre of the top-left pixel), scale in pixels per
// world unit. It is camera/camera.h's ParallelCamera with k = scale, (u0, v0) = t and no skew,
// posed by R; the depth translation does not change the image and is not stored. The
// factorization's camera rows (A_f = scale R_f.topRows<2>(), eq. 5.3), the metric upgrade,
// bundle adjustment, track completion, observation refinement, export and the report all
// project through this one definition.
#pragma once

#include <Eigen/Core>

#include "semvis/camera/camera.h"

namespace semvis {

struct AffineCamera {
  Eigen::Matrix3d camera_from_world = Eigen::Matrix3d::Identity();
  double scale = 1.0;                                        // pixels per world unit
  Eigen::Vector2d translation_px = Eigen::Vector2d::Zero();  // image of the world origin

  // scale R.topRows<2>(): pixels per world unit; also the image of a direction.
  Eigen::Matrix<double, 2, 3> Linear() const { return scale * camera_from_world.topRows<2>(); }
  Eigen::Vector2d Project(const Eigen::Vector3d& x_in_world) const {
    return Linear() * x_in_world + translation_px;
  }
  // camera.h's model of the same projection, for images of width x height pixels; it sees
  // points in this camera's frame, camera_from_world * X (with any depth).
  ParallelCamera Parallel(int width, int height) const {
    ParallelCamera camera;
    camera.k = scale;
    camera.u0 = translation_px.x();
    camera.v0 = translation_px.y();
    camera.width = width;
    camera.height = height;
    return camera;
  }
};

}  // namespace semvis
