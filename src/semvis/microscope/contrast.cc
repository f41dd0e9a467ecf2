#include "semvis/microscope/contrast.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/core/hash.h"

namespace semvis {
namespace {

constexpr double kElementaryCharge = 1.602176634e-19;  // C
constexpr double kPi = 3.14159265358979323846;

bool Finite(double x) { return std::isfinite(x); }


}  // namespace

bool ContrastOptions::Check() const {
  return Finite(tilt_exponent) && tilt_exponent >= 0 && Finite(max_tilt_rad) && max_tilt_rad >= 0 &&
         max_tilt_rad < 0.5 * kPi && Finite(edge_gain) && edge_gain >= 0 && Finite(edge_decay_px) &&
         edge_decay_px > 0 && Finite(edge_max_distance_px) && edge_max_distance_px >= 1 &&
         edge_max_distance_px <= 64 && Finite(sharp_edge_angle_rad) && sharp_edge_angle_rad > 0 &&
         Finite(detector_shading) && detector_shading >= 0 && detector_direction.allFinite() &&
         std::abs(detector_direction.norm() - 1.0) < 1e-6 && Finite(blur_sigma_px) &&
         blur_sigma_px >= 0 && blur_sigma_px <= 16 && Finite(blur_sigma_m) && blur_sigma_m >= 0 &&
         Finite(background_yield) && background_yield >= 0;
}

double TiltYield(double delta0, double cos_theta, const ContrastOptions& options) {
  return TiltYield(delta0, cos_theta, std::cos(options.max_tilt_rad), options.tilt_exponent);
}

double EdgeFactor(double distance_px, const ContrastOptions& options) {
  const double dmax = options.edge_max_distance_px;
  if (options.edge_gain == 0 || distance_px >= dmax) return 1.0;
  const double lambda = options.edge_decay_px;
  const double floor = std::exp(-dmax / lambda);
  return 1.0 + options.edge_gain * (std::exp(-distance_px / lambda) - floor) / (1.0 - floor);
}

double DetectorShading(const Eigen::Vector3d& normal_toward_beam, const ContrastOptions& options) {
  if (options.detector_shading == 0) return 1.0;
  return std::max(0.2, 1.0 + options.detector_shading * normal_toward_beam.dot(options.detector_direction));
}

bool NoiseOptions::Check() const {
  return Finite(beam_current_a) && beam_current_a > 0 && Finite(detector_noise_se) &&
         detector_noise_se >= 0 && Finite(offset_counts) && Finite(gain_counts_per_yield) &&
         gain_counts_per_yield > 0 && (bit_depth == 8 || bit_depth == 16);
}

double PrimaryElectrons(double beam_current_a, double dwell_s) {
  return beam_current_a * dwell_s / kElementaryCharge;
}

double RoseRatio(double delta_body, double delta_substrate, double dwell_s,
                 const NoiseOptions& options) {
  const double n = PrimaryElectrons(options.beam_current_a, dwell_s);
  return (delta_body - delta_substrate) * n /
         std::sqrt(n * delta_substrate + options.detector_noise_se * options.detector_noise_se);
}

std::uint64_t PixelRng::Key(std::uint64_t seed, std::uint64_t scan_index, int u, int v) {
  std::uint64_t k = SplitMix64(seed + 0x9E3779B97F4A7C15ull);
  k = SplitMix64(k ^ (scan_index * 0xD1B54A32D192ED03ull));
  const std::uint64_t pixel = (static_cast<std::uint64_t>(static_cast<std::uint32_t>(v)) << 32) |
                              static_cast<std::uint32_t>(u);
  return SplitMix64(k ^ SplitMix64(pixel + 0x632BE59BD9B4E019ull));
}

std::uint64_t PixelRng::Next() {
  state_ += 0x9E3779B97F4A7C15ull;
  return SplitMix64(state_);
}

double PixelRng::Uniform() {
  // 53 random bits, offset by half a step: never 0 or 1.
  return (static_cast<double>(Next() >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

double PixelRng::Normal() {
  // Marsaglia's polar method: no trigonometry.
  for (;;) {
    const double x = 2.0 * Uniform() - 1.0, y = 2.0 * Uniform() - 1.0;
    const double r2 = x * x + y * y;
    if (r2 < 1.0 && r2 > 0.0) return x * std::sqrt(-2.0 * std::log(r2) / r2);
  }
}

std::uint32_t SamplePoisson(double mean, PixelRng* rng) {
  if (!(mean > 0)) return 0;
  if (mean < 10.0) {
    const double limit = std::exp(-mean);
    std::uint32_t k = 0;
    double p = rng->Uniform();
    while (p > limit) {
      ++k;
      p *= rng->Uniform();
    }
    return k;
  }
  // W. Hormann, "The transformed rejection method for generating Poisson random variables",
  // Insurance: Mathematics and Economics 12 (1993), algorithm PTRS.
  const double smu = std::sqrt(mean);
  const double b = 0.931 + 2.53 * smu;
  const double a = -0.059 + 0.02483 * b;
  const double inv_alpha = 1.1239 + 1.1328 / (b - 3.4);
  const double vr = 0.9277 - 3.6224 / (b - 2.0);
  double log_mean = 0;  // only the (rare) slow path needs it
  for (;;) {
    const double u = rng->Uniform() - 0.5;
    const double v = rng->Uniform();
    const double us = 0.5 - std::abs(u);
    const double k = std::floor((2.0 * a / us + b) * u + mean + 0.43);
    if (us >= 0.07 && v <= vr) return static_cast<std::uint32_t>(k);
    if (k < 0 || (us < 0.013 && v > us)) continue;
    if (log_mean == 0) log_mean = std::log(mean);
    if (std::log(v) + std::log(inv_alpha) - std::log(a / (us * us) + b) <=
        -mean + k * log_mean - std::lgamma(k + 1.0)) {
      return static_cast<std::uint32_t>(k);
    }
  }
}

std::uint16_t SampleGrey(double yield, double n_primaries, double charging_gain,
                         double charging_offset, const NoiseOptions& options, PixelRng* rng) {
  double recorded = yield;
  if (options.shot_noise && n_primaries > 0) {
    double count = SamplePoisson(n_primaries * yield, rng);
    if (options.detector_noise_se > 0) count += options.detector_noise_se * rng->Normal();
    recorded = count / n_primaries;
  }
  const double g = options.offset_counts +
                   options.gain_counts_per_yield * (charging_gain * recorded + charging_offset);
  if (options.bit_depth == 8) {
    return static_cast<std::uint16_t>(std::clamp(g / 257.0, 0.0, 255.0) + 0.5);
  }
  // Round half up (values are clamped non-negative first).
  return static_cast<std::uint16_t>(std::clamp(g, 0.0, 65535.0) + 0.5);
}

void GaussianBlur(double sigma_px, int u0, int v0, int u1, int v1, ImageF32* image) {
  if (sigma_px <= 0.05 || u1 <= u0 || v1 <= v0) return;
  SEMVIS_CHECK(u0 >= 0 && v0 >= 0 && u1 <= image->width() && v1 <= image->height(),
               "blur rectangle outside the image");
  const int radius = static_cast<int>(std::ceil(3.0 * sigma_px));
  std::vector<float> kernel(2 * radius + 1);
  double sum = 0;
  for (int i = -radius; i <= radius; ++i) {
    kernel[i + radius] = static_cast<float>(std::exp(-0.5 * i * i / (sigma_px * sigma_px)));
    sum += kernel[i + radius];
  }
  for (float& k : kernel) k = static_cast<float>(k / sum);

  const int w = u1 - u0, h = v1 - v0;
  std::vector<float> line(std::max(w, h));
  for (int v = v0; v < v1; ++v) {
    float* row = image->row(v);
    for (int u = 0; u < w; ++u) line[u] = row[u0 + u];
    for (int u = 0; u < w; ++u) {
      float acc = 0;
      for (int i = -radius; i <= radius; ++i) acc += kernel[i + radius] * line[std::clamp(u + i, 0, w - 1)];
      row[u0 + u] = acc;
    }
  }
  for (int u = u0; u < u1; ++u) {
    for (int v = 0; v < h; ++v) line[v] = (*image)(u, v0 + v);
    for (int v = 0; v < h; ++v) {
      float acc = 0;
      for (int i = -radius; i <= radius; ++i) acc += kernel[i + radius] * line[std::clamp(v + i, 0, h - 1)];
      (*image)(u, v0 + v) = acc;
    }
  }
}

double EdgePointDistance(const EdgePoint& e, double u, double v) {
  if (!e.valid) return std::numeric_limits<double>::infinity();
  const double du = u - e.x, dv = v - e.y;
  const double dn = du * e.nx + dv * e.ny;
  const double dt = std::max(0.0, std::abs(du * e.ny - dv * e.nx) - 0.5);
  return std::sqrt(dn * dn + dt * dt);
}

void PropagateEdgePoints(int u0, int v0, int u1, int v1, double max_px, Image<EdgePoint>* points) {
  SEMVIS_CHECK(points != nullptr && u0 >= 0 && v0 >= 0 && u1 <= points->width() &&
                   v1 <= points->height(),
               "edge point rectangle outside the image");
  if (u1 <= u0 || v1 <= v0) return;
  Image<EdgePoint>& p = *points;
  auto offer = [&](int u, int v, int un, int vn, double* best) {
    const EdgePoint& c = p(un, vn);
    if (!c.valid) return;
    const double d = EdgePointDistance(c, u, v);
    if (d < *best && d < max_px) {
      *best = d;
      p(u, v) = c;
    }
  };
  // Forward: from the row above and the left, then a right-to-left sweep of the row.
  for (int v = v0; v < v1; ++v) {
    for (int u = u0; u < u1; ++u) {
      double best = EdgePointDistance(p(u, v), u, v);
      if (u > u0) offer(u, v, u - 1, v, &best);
      if (v > v0) {
        if (u > u0) offer(u, v, u - 1, v - 1, &best);
        offer(u, v, u, v - 1, &best);
        if (u + 1 < u1) offer(u, v, u + 1, v - 1, &best);
      }
    }
    for (int u = u1 - 2; u >= u0; --u) {
      double best = EdgePointDistance(p(u, v), u, v);
      offer(u, v, u + 1, v, &best);
    }
  }
  // Backward: from the row below and the right, then a left-to-right sweep.
  for (int v = v1 - 1; v >= v0; --v) {
    for (int u = u1 - 1; u >= u0; --u) {
      double best = EdgePointDistance(p(u, v), u, v);
      if (u + 1 < u1) offer(u, v, u + 1, v, &best);
      if (v + 1 < v1) {
        if (u + 1 < u1) offer(u, v, u + 1, v + 1, &best);
        offer(u, v, u, v + 1, &best);
        if (u > u0) offer(u, v, u - 1, v + 1, &best);
      }
    }
    for (int u = u0 + 1; u < u1; ++u) {
      double best = EdgePointDistance(p(u, v), u, v);
      offer(u, v, u - 1, v, &best);
    }
  }
}

}  // namespace semvis
