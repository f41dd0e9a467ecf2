#include "semvis/track/edge_search.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace semvis {

bool EdgeSearchOptions::Check() const {
  return half_length_px >= 1 && half_length_px <= kMaxHalfLength && std::isfinite(threshold) &&
         threshold >= 0.0 && multiple_edge_ratio > 0.0 && multiple_edge_ratio <= 1.0;
}

EdgeObservation SearchAlongNormal(const ImageView<float>& image, const Eigen::Vector2d& pixel,
                                  const Eigen::Vector2d& normal, const EdgeSearchOptions& options) {
  EdgeObservation out;
  const int L = options.half_length_px;
  const double umax = image.width() - 1.0;
  const double vmax = image.height() - 1.0;
  // Both ends of the line inside the image means every sample is (the line is straight).
  const Eigen::Vector2d first = pixel - (L + 1) * normal;
  const Eigen::Vector2d last = pixel + (L + 1) * normal;
  if (image.width() < 2 || image.height() < 2 || !(first.x() >= 0 && first.x() <= umax) ||
      !(first.y() >= 0 && first.y() <= vmax) || !(last.x() >= 0 && last.x() <= umax) ||
      !(last.y() >= 0 && last.y() <= vmax)) {
    return out;
  }
  constexpr int kMaxSamples = 2 * EdgeSearchOptions::kMaxHalfLength + 3;
  float samples[kMaxSamples];
  float gradient[2 * EdgeSearchOptions::kMaxHalfLength + 1];
  const int n = 2 * L + 3;
  // Bilinear() along the line, split into loops the compiler vectorises (positions and
  // weights, then the four taps, then the blend); every element is computed with the same
  // operations in the same order as Bilinear(), so the values are identical.
  {
    float fa[kMaxSamples], fb[kMaxSamples];
    float c00[kMaxSamples], c01[kMaxSamples], c10[kMaxSamples], c11[kMaxSamples];
    std::ptrdiff_t offset[kMaxSamples];
    const int ulast = image.width() - 1, vlast = image.height() - 1;
    const std::ptrdiff_t stride = image.stride();
    for (int i = 0; i < n; ++i) {
      const double u = first.x() + static_cast<double>(i) * normal.x();
      const double v = first.y() + static_cast<double>(i) * normal.y();
      int u0 = static_cast<int>(u);
      int v0 = static_cast<int>(v);
      if (u0 >= ulast) u0 = ulast - 1;
      if (v0 >= vlast) v0 = vlast - 1;
      fa[i] = static_cast<float>(u - u0);
      fb[i] = static_cast<float>(v - v0);
      offset[i] = v0 * stride + u0;
    }
    const float* data = image.row(0);
    for (int i = 0; i < n; ++i) {
      const float* r0 = data + offset[i];
      c00[i] = r0[0];
      c01[i] = r0[1];
      c10[i] = r0[stride];
      c11[i] = r0[stride + 1];
    }
    for (int i = 0; i < n; ++i) {
      const float a = fa[i], b = fb[i];
      samples[i] = (1 - b) * ((1 - a) * c00[i] + a * c01[i]) + b * ((1 - a) * c10[i] + a * c11[i]);
    }
  }
  // gradient[j] is at offset k = j - L; the [-1 0 1] kernel spans samples j and j + 2.
  int best = -1;
  float best_strength = 0.0f;
  const int m = 2 * L + 1;
  double gradient_sum = 0.0;
  for (int j = 0; j < m; ++j) {
    gradient[j] = std::abs(samples[j + 2] - samples[j]);
    gradient_sum += gradient[j];
    if (gradient[j] > best_strength) {
      best_strength = gradient[j];
      best = j;
    }
  }
  if (best < 0 || best_strength <= options.threshold) return out;

  const float level =
      std::max(static_cast<float>(options.threshold),
               static_cast<float>(options.multiple_edge_ratio) * best_strength);
  int chosen = best;
  int nearest_offset = m;
  int edge_count = 0;
  for (int j = 0; j < m; ++j) {
    const float g = gradient[j];
    // Most of the line is below the level: test that first, the peak shape only then.
    if (g < level) continue;
    const bool peak = (j == 0 || g >= gradient[j - 1]) && (j == m - 1 || g > gradient[j + 1]);
    if (!peak) continue;
    ++edge_count;
    const int offset = std::abs(j - L);
    if (options.selection == EdgeSelection::kNearestAboveThreshold && offset < nearest_offset) {
      nearest_offset = offset;
      chosen = j;
    }
  }
  double sub = 0.0;
  if (chosen > 0 && chosen < m - 1) {
    const double a = gradient[chosen - 1], b = gradient[chosen], c = gradient[chosen + 1];
    const double denom = a - 2.0 * b + c;
    if (denom < 0.0) sub = 0.5 * (a - c) / denom;
  }
  {
    const int w = EdgeObservation::kPeakHalfWidth;
    const int lo = std::max(0, chosen - w), hi = std::min(m - 1, chosen + w);
    double peak_sum = 0.0;
    for (int j = lo; j <= hi; ++j) peak_sum += gradient[j];
    const int rest = m - (hi - lo + 1);
    out.background = rest > 0 ? std::max(0.0, gradient_sum - peak_sum) / rest : 0.0;
  }
  out.distance_px = (chosen - L) + sub;
  out.strength = gradient[chosen];
  out.found = true;
  out.edge_count = edge_count == 0 ? 1 : edge_count;
  return out;
}

}  // namespace semvis
