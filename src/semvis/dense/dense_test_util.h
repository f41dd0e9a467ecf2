// Test helpers for dense matching: a band-limited random texture (sum of sinusoids, fixed seed,
// wavelengths 4-24 px) that can be sampled anywhere; scaled-orthographic views of a textured
// plane, rendered exactly (each pixel's ray meets the plane; the texture lives on the plane's
// world x, y); a rectified pair of a tilted plane with known disparities (optionally with a
// charging-like gain and offset ramp) and its disparity errors. For tests and benchmarks.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/dense/disparity.h"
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

// A rectified pair of a tilted textured plane: disparity d(x, y) = d0 + gx x + gy y in a's
// pixels; b (optionally with a gain and offset ramp, as charging makes) shows at x - d what a
// shows at x.
struct PlanePair {
  RectifiedPair pair;
  double d0 = 3.0, gx = 0.02, gy = -0.01;
  double Truth(int x, int y) const { return d0 + gx * x + gy * y; }
};

inline PlanePair MakePlanePair(int w, int h, double noise, bool charging, const DenseOptions& options) {
  PlanePair out;
  const Texture texture(3);
  std::mt19937 rng(11);
  std::normal_distribution<double> gauss(0.0, noise);
  ImageU8 a(w, h), b(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      a(x, y) = ToGrey(texture(x, y) + gauss(rng));
      const double xa = (x + out.d0 + out.gy * y) / (1 - out.gx);  // where a shows it
      const double gain = charging ? 0.6 + 0.8 * x / w : 1.0;
      const double offset = charging ? 30.0 * y / h - 15.0 : 0.0;
      b(x, y) = ToGrey(gain * (texture(xa, y) - 128) + 128 + offset + gauss(rng));
    }
  }
  const FilteredImage fa = FilterImage(a, options), fb = FilterImage(b, options);
  out.pair.a = fa.sgbm;
  out.pair.b = fb.sgbm;
  out.pair.a_normalized = fa.normalized;
  out.pair.b_normalized = fb.normalized;
  out.pair.a_mask = ImageU8(w, h, 255);
  out.pair.b_mask = ImageU8(w, h, 255);
  return out;
}

struct Errors {
  double mean_abs = 0, median_abs = 0, rms = 0, coverage = 0;
};

inline Errors Measure(const PlanePair& p, const DisparityMap& m, int margin) {
  Errors e;
  long n = 0, inside = 0;
  std::vector<double> abs_errors;
  for (int y = margin; y < m.disparity.height() - margin; ++y) {
    for (int x = margin + 32; x < m.disparity.width() - margin; ++x) {
      ++inside;
      const float d = m.disparity(x, y);
      if (!std::isfinite(d)) continue;
      const double err = d - p.Truth(x, y);
      e.mean_abs += std::abs(err);
      abs_errors.push_back(std::abs(err));
      e.rms += err * err;
      ++n;
    }
  }
  e.mean_abs /= n;
  e.rms = std::sqrt(e.rms / n);
  e.coverage = static_cast<double>(n) / inside;
  std::nth_element(abs_errors.begin(), abs_errors.begin() + n / 2, abs_errors.end());
  e.median_abs = abs_errors[n / 2];
  return e;
}

}  // namespace semvis::testing
