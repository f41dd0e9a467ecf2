#include "semvis/track/weights.h"

#include <algorithm>
#include <cmath>

#include "semvis/core/check.h"

namespace semvis {
namespace {

// Median of values[0, n) by partial sort, in place.
double MedianInPlace(double* values, int n) {
  if (n == 0) return 0.0;
  double* mid = values + n / 2;
  std::nth_element(values, mid, values + n);
  if (n % 2 == 1) return *mid;
  const double upper = *mid;
  const double lower = *std::max_element(values, mid);
  return 0.5 * (lower + upper);
}

// Median strength of the found edges (0 without edge_quality or without found edges).
double MedianStrength(std::span<const EdgeObservation> observations, const WeightOptions& options,
                      double* buffer) {
  if (!options.edge_quality) return 0.0;
  int found = 0;
  for (const EdgeObservation& o : observations) {
    if (o.found) buffer[found++] = o.strength;
  }
  return MedianInPlace(buffer, found);
}

// Multiple-edge x edge-quality factor of one found observation.
double EdgeFactor(const EdgeObservation& o, const WeightOptions& options, double median_strength) {
  double w = 1.0;
  if (options.multiple_edges) w *= 1.0 / std::max(1, o.edge_count);
  const double low = options.quality_low * median_strength;
  const double high = options.quality_high * median_strength;
  if (options.edge_quality && high > 0.0) {
    if (o.strength <= low) return 0.0;
    if (o.strength < high) w *= (o.strength - low) / (high - low);
  }
  return w;
}

}  // namespace

bool WeightOptions::Check() const {
  return quality_low >= 0.0 && quality_high > quality_low && reject_fraction >= 0.0 &&
         reject_fraction < 0.5 && min_sigma_px > 0.0 && std::isfinite(protect_leverage) &&
         protect_leverage >= 0.0;
}

void EdgeWeights(std::span<const EdgeObservation> observations, const WeightOptions& options,
                 std::span<double> weights, std::vector<double>* scratch) {
  SEMVIS_CHECK(weights.size() == observations.size(), "weights and observations differ in size");
  scratch->resize(observations.size());
  const double median_strength = MedianStrength(observations, options, scratch->data());
  for (std::size_t i = 0; i < observations.size(); ++i) {
    const EdgeObservation& o = observations[i];
    weights[i] = o.found ? EdgeFactor(o, options, median_strength) : 0.0;
  }
}

WeightStats ComputeWeights(std::span<const EdgeObservation> observations,
                           const WeightOptions& options, std::span<double> weights,
                           std::vector<double>* scratch, std::span<const double> leverage,
                           int rank) {
  SEMVIS_CHECK(weights.size() == observations.size(), "weights and observations differ in size");
  SEMVIS_CHECK(leverage.empty() || leverage.size() == observations.size(),
               "leverage and observations differ in size");
  WeightStats stats;
  const int n = static_cast<int>(observations.size());
  scratch->resize(observations.size());
  double* buffer = scratch->data();

  int found = 0;
  for (const EdgeObservation& o : observations) {
    if (o.found) buffer[found++] = o.distance_px;
  }
  if (found == 0) {
    std::fill(weights.begin(), weights.end(), 0.0);
    return stats;
  }
  const double median_d = MedianInPlace(buffer, found);
  found = 0;
  for (const EdgeObservation& o : observations) {
    if (o.found) buffer[found++] = std::abs(o.distance_px - median_d);
  }
  stats.sigma_px = std::max(options.min_sigma_px, 1.4826 * MedianInPlace(buffer, found));

  stats.reject_above_px = INFINITY;
  if (options.reject_fraction > 0.0) {
    found = 0;
    for (const EdgeObservation& o : observations) {
      if (o.found) buffer[found++] = std::abs(o.distance_px);
    }
    const int keep = static_cast<int>(std::floor((1.0 - options.reject_fraction) * found));
    if (keep >= 1 && keep < found) {
      std::nth_element(buffer, buffer + keep, buffer + found);
      // Everything strictly above the keep-th smallest |d| is rejected.
      stats.reject_above_px = *std::max_element(buffer, buffer + keep);
    }
  }

  const double median_strength = MedianStrength(observations, options, buffer);
  // Leverage is judged among the samples that can carry weight at all.
  double protect_above = INFINITY;
  if (!leverage.empty() && options.protect_leverage > 0.0 && rank > 0) {
    int carrying = 0;
    for (const double h : leverage) carrying += h > 0.0;
    if (carrying > 0) protect_above = options.protect_leverage * rank / carrying;  // x mean h
  }

  for (int i = 0; i < n; ++i) {
    const EdgeObservation& o = observations[i];
    double w = 0.0;
    const bool protect = !leverage.empty() && leverage[i] > protect_above;
    if (o.found && (std::abs(o.distance_px) <= stats.reject_above_px || protect)) {
      w = EdgeFactor(o, options, median_strength);
      if (options.false_matches) w *= 1.0 / (stats.sigma_px + std::abs(o.distance_px));
      if (w > 0.0 && std::abs(o.distance_px) > stats.reject_above_px) ++stats.protected_from_rejection;
    }
    weights[i] = w;
    if (w > 0.0) ++stats.used;
  }
  return stats;
}

}  // namespace semvis
