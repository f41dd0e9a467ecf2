// Row weights for the edge tracker's least squares (thesis sec. 4.3.1, eq. 4.13-4.14).
//
// The criteria multiply: false matches 1 / (c + |d|) with c a robust standard deviation of
// the displacements (1.4826 * MAD, after Drummond and Cipolla); multiple edges 1 / count;
// edge quality a linear ramp between two strength thresholds; and the largest
// `reject_fraction` of |d| get weight 0 (the thesis rejected 2-5%).
#pragma once

#include <span>
#include <vector>

#include "semvis/track/edge_search.h"

namespace semvis {

struct WeightOptions {
  bool false_matches = true;
  bool multiple_edges = true;
  bool edge_quality = true;
  // Strength ramp, as fractions of the median strength of the found edges, so the same
  // options work whatever the detector's brightness and contrast: weight 0 below
  // `quality_low`, 1 above `quality_high`, linear between.
  double quality_low = 0.2;
  double quality_high = 0.5;
  double reject_fraction = 0.05;
  // Lower bound on c in pixels, so that a perfect fit does not weight by 1/|d| alone.
  double min_sigma_px = 0.05;
  bool Check() const;
};

struct WeightStats {
  double sigma_px = 0.0;        // the robust standard deviation c
  double reject_above_px = 0.0;  // |d| above this got weight 0
  int used = 0;                 // samples with weight > 0
};

// Fills `weights` (same size as `observations`); samples without an edge get 0. `scratch`
// is reused between calls, so steady-state calls allocate nothing.
WeightStats ComputeWeights(std::span<const EdgeObservation> observations,
                           const WeightOptions& options, std::span<double> weights,
                           std::vector<double>* scratch);

}  // namespace semvis
