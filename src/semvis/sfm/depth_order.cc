#include "semvis/sfm/depth_order.h"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/core/check.h"
#include "semvis/lie/se3.h"
#include "semvis/lie/so3.h"
#include "semvis/render/raster.h"

namespace semvis {

DepthOrder CheckDepthOrder(const TriangleMesh& mesh, const Reconstruction& rec,
                           const MeasurementMatrix* observations, int image_width,
                           int image_height, double tolerance) {
  SEMVIS_CHECK(!mesh.empty() && !rec.frames.empty() && !rec.points.empty(),
               "CheckDepthOrder: empty mesh or reconstruction");
  SEMVIS_CHECK(image_width > 0 && image_height > 0 && tolerance >= 0,
               "CheckDepthOrder: image " << image_width << "x" << image_height << ", tolerance "
                                         << tolerance);
  if (observations != nullptr) {
    SEMVIS_CHECK(observations->Rows() == 2 * static_cast<int>(rec.frames.size()) &&
                     observations->Cols() == static_cast<int>(rec.points.size()) &&
                     observations->w.rows() == observations->m.rows() &&
                     observations->w.cols() == observations->m.cols(),
                 "CheckDepthOrder: observations are " << observations->Rows() << "x"
                     << observations->Cols() << ", the reconstruction needs "
                     << 2 * rec.frames.size() << "x" << rec.points.size());
  }
  Eigen::Vector3d lo = rec.points[0].position, hi = lo;
  for (const ReconstructedPoint& p : rec.points) {
    lo = lo.cwiseMin(p.position);
    hi = hi.cwiseMax(p.position);
  }
  const double tolerance_units = tolerance * (hi - lo).norm();
  DepthOrder result;
  int frames = static_cast<int>(rec.frames.size());
  if (observations == nullptr) {
    for (const ReconstructedFrame& f : rec.frames) {
      const Eigen::AngleAxisd relative(f.camera_from_world *
                                       rec.frames[0].camera_from_world.transpose());
      if (relative.angle() > std::numbers::pi / 4) return result;
    }
    frames = 1;
  }
  RenderBuffers buffers;
  for (int f = 0; f < frames; ++f) {
    const ReconstructedFrame& frame = rec.frames[f];
    const ParallelCamera camera = frame.Parallel(image_width, image_height);
    const std::vector<RenderBody> bodies = {
        {&mesh, SE3(SO3::FromMatrix(frame.camera_from_world), Eigen::Vector3d::Zero()), 0}};
    Rasterize(camera, bodies, RasterOptions{}, &buffers);
    for (std::size_t p = 0; p < rec.points.size(); ++p) {
      if (observations != nullptr && observations->w(2 * f, p) == 0) continue;
      const Eigen::Vector3d x = frame.camera_from_world * rec.points[p].position;
      const int u = static_cast<int>(std::lround(frame.scale * x.x() + camera.u0));
      const int v = static_cast<int>(std::lround(frame.scale * x.y() + camera.v0));
      if (!buffers.depth.Contains(u, v) || buffers.IsBackground(u, v)) continue;
      ++result.tested;
      result.in_front += x.z() <= buffers.depth(u, v) + tolerance_units;
    }
  }
  return result;
}

}  // namespace semvis
