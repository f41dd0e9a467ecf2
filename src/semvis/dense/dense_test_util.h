// Test helpers for dense matching: a band-limited random texture (sum of sinusoids, fixed seed,
// wavelengths 4-24 px) that can be sampled anywhere, and scaled-orthographic views of a textured
// plane, rendered exactly (each pixel's ray meets the plane; the texture lives on the plane's
// world x, y).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <random>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/sfm/affine_camera.h"

namespace semvis::testing {

class Texture {
 public:
  explicit Texture(unsigned seed, int waves = 48) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> angle(0, 2 * 3.14159265358979323846);
    std::uniform_real_distribution<double> wavelength(4.0, 24.0);
    for (int k = 0; k < waves; ++k) {
      const double a = angle(rng), l = wavelength(rng);
      waves_.push_back({std::cos(a) * 2 * 3.14159265358979323846 / l,
                        std::sin(a) * 2 * 3.14159265358979323846 / l, angle(rng)});
    }
  }
  // Grey level around 128, about +-60.
  double operator()(double x, double y) const {
    double s = 0;
    for (const Eigen::Vector3d& w : waves_) s += std::sin(w.x() * x + w.y() * y + w.z());
    return 128.0 + 60.0 * s / std::sqrt(0.5 * waves_.size()) / 2.0;
  }

 private:
  std::vector<Eigen::Vector3d> waves_;
};

inline std::uint8_t ToGrey(double v) {
  return static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.0, 255.0)));
}

// The plane n . X = 0 (n not perpendicular to the viewing direction) seen by `camera`.
inline ImageU8 RenderPlane(const AffineCamera& camera, const Eigen::Vector3d& n,
                           const Texture& texture, int width, int height, double noise,
                           unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0.0, noise);
  const Eigen::Matrix<double, 2, 3> a = camera.Linear();
  const Eigen::Matrix<double, 3, 2> pinv = a.transpose() * (a * a.transpose()).inverse();
  const Eigen::Vector3d v = camera.camera_from_world.row(2).transpose();
  ImageU8 image(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const Eigen::Vector3d x0 = pinv * (Eigen::Vector2d(x, y) - camera.translation_px);
      const Eigen::Vector3d p = x0 - n.dot(x0) / n.dot(v) * v;
      image(x, y) = ToGrey(texture(p.x(), p.y()) + (noise > 0 ? gauss(rng) : 0.0));
    }
  }
  return image;
}

}  // namespace semvis::testing
