// Shared fixtures for tracker tests: simple meshes and anti-aliased, noise-free renders made
// by supersampling the z-buffer (so edges sit at their true sub-pixel positions).
#pragma once

#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/core/image.h"
#include "semvis/mesh/mesh.h"
#include "semvis/render/raster.h"

namespace semvis::testing {

// A 512x512 parallel (high-magnification) SEM camera with 0.2 um pixels.
inline ParallelCamera TestParallel() {
  ParallelCamera c;
  c.k = 1.0 / 0.2e-6;
  c.u0 = c.v0 = 255.5;
  c.width = c.height = 512;
  return c;
}

// Axis-aligned box [0,sx] x [0,sy] x [0,sz] (metres), 12 outward triangles.
inline TriangleMesh MakeBox(double sx, double sy, double sz) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i) {
    m.vertices.emplace_back((i & 1) ? sx : 0.0, (i & 2) ? sy : 0.0, (i & 4) ? sz : 0.0);
  }
  const int f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                        {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  for (const auto& t : f) m.triangles.emplace_back(t[0], t[1], t[2]);
  return m;
}

// Renders bodies bright (`body_level`, brighter on faces tilted from the beam) on a dark
// background with `factor` x `factor` supersampling per pixel; returns 16-bit counts. Body
// ids must index `bodies`.
inline ImageU16 RenderSupersampled(const Camera& camera, const std::vector<RenderBody>& bodies,
                                   int factor, double body_level = 40000.0,
                                   double background_level = 10000.0) {
  Camera fine = camera;
  // Scale the camera so that fine pixel centres subdivide the coarse pixels evenly:
  // coarse u = (fine u - (factor - 1) / 2) / factor.
  const double shift = 0.5 * (factor - 1);
  if (auto* p = std::get_if<PerspectiveCamera>(&fine)) {
    p->fu *= factor; p->fv *= factor; p->s *= factor;
    p->u0 = p->u0 * factor + shift; p->v0 = p->v0 * factor + shift;
    p->width *= factor; p->height *= factor;
  } else if (auto* q = std::get_if<ParallelCamera>(&fine)) {
    q->k *= factor; q->s *= factor;
    q->u0 = q->u0 * factor + shift; q->v0 = q->v0 * factor + shift;
    q->width *= factor; q->height *= factor;
  }
  RenderBuffers buffers;
  Rasterize(fine, bodies, RasterOptions{}, &buffers);
  ImageU16 out(Width(camera), Height(camera));
  for (int v = 0; v < out.height(); ++v) {
    for (int u = 0; u < out.width(); ++u) {
      double sum = 0.0;
      for (int j = 0; j < factor; ++j) {
        for (int i = 0; i < factor; ++i) {
          const int fu = u * factor + i, fv = v * factor + j;
          if (buffers.IsBackground(fu, fv)) {
            sum += background_level;
            continue;
          }
          // SEM-like: faces tilted away from the beam are brighter (yield ~ 1 / cos).
          const RenderBody& body = bodies[buffers.body_id(fu, fv)];
          const Eigen::Vector3d n =
              body.camera_from_model.rotation() * TriangleNormal(*body.mesh, buffers.triangle_id(fu, fv));
          const double tilt = std::min(1.0, 1.0 - std::abs(n.z()));
          sum += body_level + tilt * 0.5 * (body_level - background_level);
        }
      }
      out(u, v) = static_cast<std::uint16_t>(std::min(65535.0, sum / (factor * factor) + 0.5));
    }
  }
  return out;
}

}  // namespace semvis::testing
