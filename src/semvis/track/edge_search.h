// 1D edge search along a sample's image normal (thesis sec. 4.2, Fig. 4.3), and the SEM
// edge-profile offsets that the tracker adds to it (below).
//
// The line p + k n, k = -L-1 .. L+1 pixels, is sampled bilinearly and convolved with the
// gradient kernel [-1 0 1]; the edge is the maximum |gradient| (or the nearest point to the
// sample above a threshold), refined to sub-pixel by a parabola through its neighbours.
// `distance_px` is signed along n: J alpha = d (eq. 4.10) moves the model point onto it.
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <utility>
#include <vector>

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

// SEM edge profile (thesis sec. 3.1: SE yield by tilt and at edges; issue 12). Across a body's
// outline a secondary-electron image shows a step and a bright rim on the body side that decays
// over the electron range; a grazing wall seen edge-on adds a line. The max-gradient peak of
// that profile is not the geometric edge: the rim's falling flank pushes it outward. The
// profile's shape is a property of the model edge, not of one sample, so it is fitted once to
// the mean profile of all of an edge's samples (the image's pixels along each search line, each
// sample normalised by its own far levels, aligned on its gradient peak, body side positive):
//   f(t) = c + s Phi(u / sigma) + r exp(sigma^2 / (2 lambda^2) - u / lambda) Phi(u / sigma - sigma / lambda)
//          [+ a exp(-u^2 / (2 sigma^2))],   u = t - offset,
// a step, a one-sided exponential rim exp(-u / lambda) (u > 0) [and a line], each blurred by a
// Gaussian of sigma (beam, pixel and the tracker's smoothing together). c, s, r (>= 0), a (>= 0)
// are linear and solved in closed form (variable projection); offset, sigma and lambda
// (>= sigma / 2) by a grid and a pattern search. Every sample of the edge then moves its located
// edge by `offset` toward the body, so each keeps the precision of the gradient peak.
// The line term is off by default: a line at the edge is a shifted step to first order
// (Phi(u - d) = Phi(u) - d G(u)), and on plain edges the fit traded a spurious line against the
// offset by 0.3-0.5 px (docs/tracker_defaults.md).
struct EdgeProfileOptions {
  bool enabled = true;
  double window_px = 6.0;    // the profile within +-window of the gradient peak
  double bin_px = 0.25;      // resolution of the mean profile
  int min_samples = 12;      // an edge with fewer samples pools with the body's other small edges
  // Evidence that the profile is not a plain step: a rim of at least this fraction of the step,
  // or a line of at least this fraction of the step times sigma. Below both, no offset.
  double min_feature_ratio = 0.1;
  double max_fit_rms = 0.05;  // residual RMS of the mean profile over |s|: the model explains it
  double max_offset_px = 1.5;
  // Fit the line term, on edges whose model has a grazing wall there (EdgeSample) only.
  bool line = false;
  std::string Problem() const;  // empty when valid, else the field and its value
  bool Check() const { return Problem().empty(); }
};

struct EdgeProfileFit {
  double offset_px = 0.0;  // geometric edge minus gradient peak, toward the body (px)
  double sigma_px = 0.0, rim_decay_px = 0.0;
  double base = 0.0, step = 0.0, rim = 0.0, line = 0.0;  // c, s, r, a (image units; a: x px)
  double rms = 0.0;        // residual RMS of the mean profile, image units
  int samples = 0;
  bool fitted = false;     // enough samples and bins to fit
  bool sem_profile = false;  // the evidence test passed: offset_px applies
};

// Mean profile of one edge's samples, binned at bin_px relative to each sample's gradient peak.
class EdgeProfileAccumulator {
 public:
  explicit EdgeProfileAccumulator(const EdgeProfileOptions& options = {});
  // The image's own pixels within half a pixel of the search line through `pixel`, each at its
  // distance along the normal from `peak_px` (the observation's distance), times `body_side`
  // (+1 when the body lies along +normal, -1 along -normal). Unlike bilinear samples at one
  // sub-pixel phase, which blur an edge along a row with a skewed two-tap kernel, they keep the
  // profile's symmetry. A sample whose window leaves the image is skipped.
  void AddPixels(const ImageView<float>& image, const Eigen::Vector2d& pixel, const Eigen::Vector2d& normal,
                 double peak_px, int body_side, bool grazing_wall = false);
  void Merge(const EdgeProfileAccumulator& other);
  int samples() const { return samples_; }
  // The mean profile: per non-empty bin its mean position, mean value and count.
  void MeanProfile(std::vector<double>* t, std::vector<double>* value, std::vector<double>* weight) const;
  EdgeProfileFit Fit() const;

 private:
  EdgeProfileOptions options_;
  std::vector<double> sum_;
  std::vector<std::pair<double, double>> points_;  // AddPixels: one sample's (t, value)
  int samples_ = 0;
  int grazing_ = 0;  // samples with a grazing wall
};

// The fit above on (t, mean, weight) points directly (tests, diagnostics).
EdgeProfileFit FitEdgeProfile(std::span<const double> t, std::span<const double> value,
                              std::span<const double> weight, const EdgeProfileOptions& options);

// The fitted model's value at t (relative to the gradient peak, body side positive).
double EvaluateEdgeProfile(const EdgeProfileFit& fit, double t);

struct EdgeSample;  // visible_edges.h

// The profiles of every body's model edges from one image: Add each searched sample, Fit, then
// Offset(sample) is the px to add to its located edge along its normal (0 for an edge whose
// profile is a plain step, failed the evidence test, or has no body side).
class EdgeProfileCalibration {
 public:
  // `edges_per_body[b]`: the size of body b's EdgeModel::edges.
  void Reset(std::span<const int> edges_per_body, const EdgeProfileOptions& options);
  void Add(const ImageView<float>& image, const EdgeSample& sample, const EdgeObservation& observation);
  // Each edge with min_samples or more on its own, the rest of a body pooled.
  void Fit();
  double Offset(const EdgeSample& sample) const;
  const EdgeProfileFit& FitOf(int body, int edge) const { return fits_[body][edge]; }
  const EdgeProfileAccumulator& ProfileOf(int body, int edge) const { return edges_[body][edge]; }
  bool calibrated() const { return calibrated_; }

 private:
  EdgeProfileOptions options_;
  std::vector<std::vector<EdgeProfileAccumulator>> edges_;
  std::vector<std::vector<EdgeProfileFit>> fits_;
  bool calibrated_ = false;
};

}  // namespace semvis
