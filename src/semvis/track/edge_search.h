// 1D edge search along a sample's image normal (thesis sec. 4.2, Fig. 4.3).
//
// The line p + k n, k = -L-1 .. L+1 pixels, is sampled bilinearly and convolved with the
// gradient kernel [-1 0 1]; the edge is the maximum |gradient| (or the nearest point to the
// sample above a threshold), refined to sub-pixel by a parabola through its neighbours.
// `distance_px` is signed along n: J alpha = d (eq. 4.10) moves the model point onto it.
#pragma once

#include <Eigen/Core>

#include "semvis/core/image.h"

namespace semvis {

enum class EdgeSelection {
  kMaxGradient,            // strongest gradient on the search line
  kNearestAboveThreshold,  // the local maximum nearest to the sample above `threshold`
};

struct EdgeSearchOptions {
  int half_length_px = 12;  // L; the thesis used 10-16 (sec. 4.7)
  EdgeSelection selection = EdgeSelection::kMaxGradient;
  // Minimum |gradient| (image units per 2 px) for an edge to count; also the level above
  // which local maxima count as separate edges on the line.
  double threshold = 0.0;
  // A local maximum counts as another edge when it reaches this fraction of the strongest.
  double multiple_edge_ratio = 0.5;
  static constexpr int kMaxHalfLength = 64;
  bool Check() const;
};

struct EdgeObservation {
  double distance_px = 0.0;  // signed along the normal
  double strength = 0.0;     // |gradient| at the edge
  int edge_count = 0;        // local maxima above the threshold and ratio on the line
  // Mean |gradient| on the line outside the chosen peak's +-kPeakHalfWidth points: the
  // line's own clutter and noise level, against which the peak's contrast is judged.
  double background = 0.0;
  bool found = false;
  static constexpr int kPeakHalfWidth = 3;
};

// `normal` must be unit length. Samples outside the image make the search fail
// (found = false) rather than read clamped values. Allocates nothing.
EdgeObservation SearchAlongNormal(const ImageView<float>& image, const Eigen::Vector2d& pixel,
                                  const Eigen::Vector2d& normal, const EdgeSearchOptions& options);

// Bilinear interpolation at a real pixel position; the caller guarantees
// 0 <= u <= width-1 and 0 <= v <= height-1.
inline float Bilinear(const ImageView<float>& image, double u, double v) {
  int u0 = static_cast<int>(u);
  int v0 = static_cast<int>(v);
  if (u0 >= image.width() - 1) u0 = image.width() - 2;
  if (v0 >= image.height() - 1) v0 = image.height() - 2;
  const float a = static_cast<float>(u - u0);
  const float b = static_cast<float>(v - v0);
  const float* r0 = image.row(v0) + u0;
  const float* r1 = image.row(v0 + 1) + u0;
  return (1 - b) * ((1 - a) * r0[0] + a * r0[1]) + b * ((1 - a) * r1[0] + a * r1[1]);
}

}  // namespace semvis
