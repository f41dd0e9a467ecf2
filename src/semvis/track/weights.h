// Row weights for the edge tracker's least squares (thesis sec. 4.3.1, eq. 4.13-4.14).
//
// The criteria multiply: false matches 1 / (c + |d|) with c a robust standard deviation of
// the displacements (1.4826 * MAD, after Drummond and Cipolla); multiple edges 1 / count;
// edge quality a linear ramp between two strength thresholds; and the largest
// `reject_fraction` of |d| get weight 0 (the thesis rejected 2-5%), except the samples of high
// leverage (leverage.h): those alone pin some direction of the pose, so a large residual there
// says the pose is off in that direction, not that the edge is false.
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
  // Samples whose leverage exceeds this many times the mean leverage (rank / m) are never
  // rejected by `reject_fraction` (2: Montgomery's high-leverage cut-off). 0: no protection.
  double protect_leverage = 2.0;
  // Lower bound on c in pixels, so that a perfect fit does not weight by 1/|d| alone.
  double min_sigma_px = 0.05;
  bool Check() const;
};

struct WeightStats {
  double sigma_px = 0.0;        // the robust standard deviation c
  double reject_above_px = 0.0;  // |d| above this got weight 0
  int used = 0;                 // samples with weight > 0
  int protected_from_rejection = 0;  // above reject_above_px but kept for their leverage
};

// The weights that do not depend on the residual (multiple edges x edge quality; 0 where no
// edge was found), as the leverage of each sample is judged with them.
void EdgeWeights(std::span<const EdgeObservation> observations, const WeightOptions& options,
                 std::span<double> weights, std::vector<double>* scratch);

// Fills `weights` (same size as `observations`); samples without an edge get 0. `scratch`
// is reused between calls, so steady-state calls allocate nothing. `leverage` (empty, or one
// h_ii per observation, with `rank` the problem's rank) enables options.protect_leverage.
WeightStats ComputeWeights(std::span<const EdgeObservation> observations,
                           const WeightOptions& options, std::span<double> weights,
                           std::vector<double>* scratch, std::span<const double> leverage = {},
                           int rank = 0);

}  // namespace semvis
