// SEM contrast and noise of the simulated microscope (thesis secs. 3.1, 4.8).
//
// Contrast. The secondary-electron (SE) yield of a surface rises with its tilt,
//   delta = delta0 / cos^n(theta),  theta between the surface normal and the beam, clamped
//   at max_tilt_rad (so grazing faces stay finite), n = tilt_exponent ~ 1;
// near an edge more SEs escape: delta *= 1 + A exp(-d / lambda_e), d the distance (pixels, to
// a sub-pixel edge point, EdgePoint below) to the body's outline or to a sharp crease of its
// surface (edge_gain A, edge_decay_px lambda_e);
// optional detector-side shading delta *= max(0.2, 1 + s n.d) with d the direction to the
// Everhart-Thornley detector (facet orientation only, no cast shadows); a Gaussian beam blur
// of blur_sigma_px (and blur_sigma_m at the working plane, in quadrature) smooths the yield.
//
// Noise. Primary electrons per pixel N = I_beam dwell / e; the SE count is Poisson with mean
// N delta (so SNR grows as sqrt(dwell)); the detector adds Gaussian noise of
// detector_noise_se SE-equivalents. The detector chain averages over the dwell, so the
// recorded yield is (count + noise) / N and the grey value is
//   g = offset_counts + gain_counts_per_yield * (charging_gain * yield_rec + charging_offset),
// rounded and clamped to 0..65535 (16 bit) or, for 8 bit, g / 257 to 0..255 (stored in ImageU16).
//
// DEFAULTS (tungsten-filament Zeiss DSM 962 at 20 kV, 500 ns dwell): I_beam = 32 pA ->
// N = 99.9 primaries per pixel; substrate delta0 = 0.25 (carbon/silicon), body flat face
// delta0 = 0.5 (metal-coated silicon gripper), detector noise 0.5 SE. The step at a body
// edge is N (0.5 - 0.25) = 25.0 SE against a substrate noise of sqrt(N 0.25 + 0.5^2) = 5.02 SE:
// Rose ratio 4.97 at 500 ns (the visibility limit of 5), 3.51 at 250 ns, 7.05 at 1 us
// (RoseRatio() below; measured in contrast_test / simulated_sem_test).
//
// Randomness is counter based: every pixel draws from its own stream keyed by (seed, scan
// index, u, v), so a region scan and a full frame with the same seed and scan index draw the
// same noise for the same pixel, and results never depend on the order of evaluation.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>

#include "semvis/core/image.h"

namespace semvis {

struct ContrastOptions {
  double tilt_exponent = 1.0;                             // n
  double max_tilt_rad = 80.0 * 3.14159265358979323846 / 180.0;
  double edge_gain = 0.5;                                 // A
  double edge_decay_px = 1.0;                             // lambda_e
  double edge_max_distance_px = 6.0;                      // beyond this: no brightening
  bool sharp_edges = true;                                // creases brighten too
  double sharp_edge_angle_rad = 30.0 * 3.14159265358979323846 / 180.0;
  double detector_shading = 0.0;                          // s; 0 = off
  Eigen::Vector3d detector_direction = Eigen::Vector3d(-0.7071067811865476, 0, -0.7071067811865476);
  double blur_sigma_px = 0.5;
  double blur_sigma_m = 0.0;
  double background_yield = 0.02;                         // where neither body nor substrate
  bool Check() const;
};

// Eq.: delta0 / max(cos_theta, cos(max_tilt))^n, cos_theta = |n . beam|.
double TiltYield(double delta0, double cos_theta, const ContrastOptions& options);
// The same with min_cos = cos(max_tilt_rad) precomputed (per-pixel loops).
inline double TiltYield(double delta0, double cos_theta, double min_cos, double exponent);
// 1 + A (exp(-d/lambda) - exp(-dmax/lambda)) / (1 - exp(-dmax/lambda)) for d < dmax, else 1:
// the exponential, shifted to reach exactly 1 at edge_max_distance_px (so a distance clamped
// there is exact and region renders match full frames).
double EdgeFactor(double distance_px, const ContrastOptions& options);
// Facet shading towards the detector; 1 when detector_shading == 0.
double DetectorShading(const Eigen::Vector3d& normal_toward_beam, const ContrastOptions& options);

struct NoiseOptions {
  bool shot_noise = true;            // false: expected values only (tests, ground truth)
  double beam_current_a = 32e-12;
  double detector_noise_se = 0.5;
  double offset_counts = 4000;
  double gain_counts_per_yield = 40000;
  int bit_depth = 16;                // 8 or 16
  bool Check() const;
};

// N = I dwell / e.
double PrimaryElectrons(double beam_current_a, double dwell_s);
// Predicted (delta_body - delta_substrate) N / sqrt(N delta_substrate + sigma_det^2).
double RoseRatio(double delta_body, double delta_substrate, double dwell_s,
                 const NoiseOptions& options);

// Counter-based generator (SplitMix64 stream): cheap to seed per pixel.
class PixelRng {
 public:
  explicit PixelRng(std::uint64_t key) : state_(key) {}
  static std::uint64_t Key(std::uint64_t seed, std::uint64_t scan_index, int u, int v);
  std::uint64_t Next();
  double Uniform();  // (0, 1)
  double Normal();   // N(0, 1), Box-Muller
 private:
  std::uint64_t state_;
};

// Exact Poisson draw: inversion for mean < 10, Hormann's PTRS (transformed rejection) above.
std::uint32_t SamplePoisson(double mean, PixelRng* rng);

// Grey value of one pixel of yield `yield` scanned with `n_primaries` (file comment).
std::uint16_t SampleGrey(double yield, double n_primaries, double charging_gain,
                         double charging_offset, const NoiseOptions& options, PixelRng* rng);

// In-place separable Gaussian blur of the rectangle [u0, u1) x [v0, v1) of `image`, reading
// only inside it (edges clamped). sigma <= 0.05 px: no-op.
void GaussianBlur(double sigma_px, int u0, int v0, int u1, int v1, ImageF32* image);

// Sub-pixel edge distance for the edge brightening (issue 12 item 6). A distance transform
// from seed pixels is quantised to whole pixels: both pixels beside an outline read 0
// wherever the outline lies between their centres, so the brightening jumps as a scene
// drifts by a fraction of a pixel. Instead each seed pixel holds the point of the edge nearest its centre
// (pixel coordinates) and the edge's unit normal there; PropagateEdgePoints hands every pixel
// the point of the seed nearest to it, and EdgePointDistance measures from that point's edge.
struct EdgePoint {
  float x = 0, y = 0;    // point on the edge (pixels)
  float nx = 0, ny = 0;  // unit normal of the edge
  bool valid = false;    // false: no edge in reach
};

// Distance (pixels) from (u, v) to the edge through `e`: sqrt(dn^2 + max(0, |dt| - 0.5)^2)
// with dn, dt the components of (u, v) - e along and across the normal, i.e. to a segment of
// one pixel along the edge around e (seeds are a pixel apart along an edge, so the true foot
// lies within half a pixel of some seed's point; beyond a corner this is the distance to the
// corner). +inf when !e.valid.
double EdgePointDistance(const EdgePoint& e, double u, double v);

// Two raster passes over the rectangle [u0, u1) x [v0, v1) of `points` (8-neighbour
// propagation, as in Danielsson's vector distance transform): every pixel within max_px of a
// seed's edge ends with the valid point of a nearby seed that is nearest by
// EdgePointDistance among those its neighbours offer (for a straight edge, within 0.02 px of
// the exact distance more than 7 px inside the rectangle). Pixels farther away keep theirs
// (invalid unless a seed), so the cost beyond max_px is a validity test. Reads and writes
// only inside the rectangle.
void PropagateEdgePoints(int u0, int v0, int u1, int v1, double max_px, Image<EdgePoint>* points);

inline double TiltYield(double delta0, double cos_theta, double min_cos, double exponent) {
  const double c = std::max(cos_theta < 0 ? -cos_theta : cos_theta, min_cos);
  return exponent == 1.0 ? delta0 / c : delta0 / std::pow(c, exponent);
}

}  // namespace semvis
