// Measurements on a height map (height_map.h): areal roughness (ISO 25178-2), step height
// (ISO 5436-1 type A), and profiles along a line. Regions and line ends are in pixels of the
// map; heights and lengths in metres. NaN cells are left out everywhere.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "semvis/metrology/height_map.h"

namespace semvis {

// Pixel rectangle [u0, u1] x [v0, v1], inclusive, in map pixels. u0 <= u1, v0 <= v1.
struct PixelRegion {
  int u0 = 0, v0 = 0, u1 = 0, v1 = 0;
  // The whole map.
  static PixelRegion All(const HeightMap& map) {
    return {0, 0, map.height_m.width() - 1, map.height_m.height() - 1};
  }
};

// Throws InvalidArgument naming the region when it is inverted or leaves the map.
void CheckRegion(const HeightMap& map, const PixelRegion& region, const std::string& name);

// ISO 25178-2 field parameters of the scale-limited surface: the least-squares plane of the
// region's heights is removed first (the F-operator, form removal), then over the region's
// N valid cells with residual z: Sa = mean |z|, Sq = sqrt(mean z^2), Sp = max z, Sv = -min z,
// Sz = Sp + Sv, Ssk = mean z^3 / Sq^3, Sku = mean z^4 / Sq^4.
struct Roughness {
  int pixels = 0;  // valid cells used
  double sa_m = 0, sq_m = 0, sp_m = 0, sv_m = 0, sz_m = 0, ssk = 0, sku = 0;
  Eigen::Vector3d plane = Eigen::Vector3d::Zero();  // z = a x + b y + c removed (x, y metres)
};

// Throws InvalidArgument for a bad region or fewer than 3 valid cells in it.
Roughness MeasureRoughness(const HeightMap& map, const PixelRegion& region);
// The same over any set of pixels (u, v) of the map; a pixel outside it throws.
Roughness MeasureRoughness(const HeightMap& map, const std::vector<Eigen::Vector2i>& pixels);

// ISO 5436-1 style step height between a reference region A and a region B: one plane slope
// fitted to both regions jointly with an offset each, z = a x + b y + c_A [in A] + c_B [in B],
// so that a tilt of the map does not enter; height = c_B - c_A (B above A: positive). Also the
// plain difference of the regions' mean heights and the residual scatter.
struct StepHeight {
  double height_m = 0;
  double mean_difference_m = 0;  // mean(B) - mean(A), without the common slope
  double residual_sigma_m = 0;   // RMS of the joint fit's residuals
  double height_sigma_m = 0;     // standard error of height_m from the fit
  int pixels_a = 0, pixels_b = 0;
};

// Throws InvalidArgument for a bad region, overlapping regions, or fewer than 3 valid cells in
// either region (or too few in both for the slope).
StepHeight MeasureStepHeight(const HeightMap& map, const PixelRegion& a, const PixelRegion& b);
// The same over any two disjoint sets of pixels (regions that are not rectangles).
StepHeight MeasureStepHeight(const HeightMap& map, const std::vector<Eigen::Vector2i>& a,
                             const std::vector<Eigen::Vector2i>& b);

struct ProfileSample {
  double distance_m = 0;  // along the line from `from`
  double u = 0, v = 0;    // pixel position
  double height_m = 0;    // NaN where one of the four cells around is empty
};

// Samples every step_px pixels (default 1) from `from` to `to` (both included when the length
// is a multiple of the step), heights by bilinear interpolation of the four cell centres around.
// Throws InvalidArgument when an end leaves the map or step_px <= 0.
std::vector<ProfileSample> ExtractProfile(const HeightMap& map, const Eigen::Vector2d& from_px,
                                          const Eigen::Vector2d& to_px, double step_px = 1.0);

// Bilinear height at pixel (u, v) of the map; NaN outside or next to an empty cell.
double InterpolateHeight(const HeightMap& map, double u, double v);

}  // namespace semvis
