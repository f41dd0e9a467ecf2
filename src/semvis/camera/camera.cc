#include "semvis/camera/camera.h"

#include <cmath>

namespace semvis {

bool PerspectiveCamera::Check() const {
  return std::isfinite(fu) && std::isfinite(fv) && std::isfinite(s) && std::isfinite(u0) &&
         std::isfinite(v0) && fu > 0.0 && fv > 0.0 && width > 0 && height > 0;
}

bool ParallelCamera::Check() const {
  return std::isfinite(k) && std::isfinite(s) && std::isfinite(u0) && std::isfinite(v0) &&
         k > 0.0 && width > 0 && height > 0;
}

bool CheckCamera(const Camera& cam) {
  return std::visit([](const auto& c) { return c.Check(); }, cam);
}

int Width(const Camera& cam) {
  return std::visit([](const auto& c) { return c.width; }, cam);
}

int Height(const Camera& cam) {
  return std::visit([](const auto& c) { return c.height; }, cam);
}

bool IsParallel(const Camera& cam) { return std::holds_alternative<ParallelCamera>(cam); }

double PixelSizeAt(const Camera& camera, const Eigen::Vector3d& p_in_camera) {
  if (const auto* parallel = std::get_if<ParallelCamera>(&camera)) return 1.0 / parallel->k;
  return std::abs(p_in_camera.z()) / std::get<PerspectiveCamera>(camera).fu;
}

}  // namespace semvis
