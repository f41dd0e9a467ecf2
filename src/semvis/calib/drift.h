// Drift of the field of view over a time series of one field (thesis sec. 3.5, Fig. 3.13).
//
// The shift s_k of frame k: a specimen point at pixel x in the first frame is at x + s_k in
// frame k (pixels; +u right, +v down). Each shift is measured in two steps: phase correlation
// (OpenCV's, Hann window) for the displacement, then Gauss-Newton on
//   sum_x w(x) (I_k(x + s) - a I_0(x) - b)^2
// over the region (bilinear I_k, Hann weights w, both images smoothed alike), whose gain a and
// offset b absorb slow brightness changes (charging). It is measured over the whole frame
// (the drift), against the first frame and against the previous one, and over each tile of a
// grid (the uniformity). The shift against the first frame is predicted from the previous
// frame's plus the step (a tile's from its own previous shift plus the frame's step), so the
// drift may exceed half a tile; a phase-correlation peak farther than search_radius_px from
// the prediction is not trusted and the refinement starts from the prediction.
//
// Rate: the least-squares line s_k = s_0 + v t_k per axis (px/min; nm/min when the pixel size
// is known), with its standard error from the residual. Linear: the line's residual RMS is at
// most linearity_tolerance_px; the quadratic term of a second fit is reported beside it.
// Uniform: an affine rate field v(x) = v_c + G (x - c) fitted to the tiles' rates (c the image
// centre; tiles whose line residual is an outlier left out); the drift is uniform when |G (x_i - c)| at every tile centre x_i stays within the
// tolerance max(uniformity_fraction |v_c|, uniformity_floor_px / series duration), i.e. the
// field differs from one translation by less than a fraction of the rate and by less than
// uniformity_floor_px over the whole series. G's antisymmetric part is the rotation rate
// (rad/min, +u towards +v), half its trace the rate of scale (1/min, a magnification drift).
//
// Correction: each frame resampled onto the first frame's grid, I'_k(x) = I_k(x + s_k(x)),
// with s_k(x) the frame's translation, or its affine field fitted to the tiles' shifts when the
// drift is not uniform; pixels that come from outside frame k are 0.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/microscope/sem_metadata.h"

namespace semvis {

struct DriftOptions {
  int tiles_x = 4;                       // uniformity grid, >= 2 each way
  int tiles_y = 4;
  int min_tile_px = 32;                  // smallest tile side
  double smoothing_sigma_px = 1.0;       // Gaussian on both images before matching (0: none)
  int max_iterations = 30;               // Gauss-Newton, per shift
  double convergence_px = 1e-3;          // ... stops when a step is shorter than this
  double min_response = 0.02;            // phase-correlation peak below this: no match
  double search_radius_px = 2.0;         // a peak this far from the prediction is not trusted
  double tile_outlier_factor = 4.0;      // tile line residual over this x the median: outlier
  double linearity_tolerance_px = 0.25;  // line residual RMS for "linear"
  double uniformity_fraction = 0.1;      // of the mean rate
  double uniformity_floor_px = 0.25;     // over the whole series
  std::optional<double> pixel_size_m;    // of the images, at the specimen: rates in nm/min too
  std::string Problem() const;           // the first bad field and its value; empty when valid
  bool Check() const { return Problem().empty(); }
};

// One frame's shifts against the first frame (shift) and the previous one (step).
struct DriftFrame {
  double time_s = 0;
  Eigen::Vector2d shift_px = Eigen::Vector2d::Zero();
  Eigen::Vector2d step_px = Eigen::Vector2d::Zero();   // zero for the first frame
  double response = 1;                                 // phase-correlation peak against frame 0
  double gain = 1, offset = 0;                         // photometric fit a, b against frame 0
  // The affine field fitted to the tiles' shifts: s(x) = translation + gradient (x - c).
  Eigen::Vector2d field_translation_px = Eigen::Vector2d::Zero();
  Eigen::Matrix2d field_gradient = Eigen::Matrix2d::Zero();
};

struct DriftTile {
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();
  Eigen::Vector2i origin_px = Eigen::Vector2i::Zero();  // top-left pixel of the tile
  Eigen::Vector2i size_px = Eigen::Vector2i::Zero();
  std::vector<Eigen::Vector2d> shifts_px;               // per frame, against frame 0
  Eigen::Vector2d rate_px_per_min = Eigen::Vector2d::Zero();
  double residual_rms_px = 0;                           // of the tile's line fit
  double min_response = 1;  // phase-correlation peak, least over frames 1.. (OpenCV's, may pass 1)
  // matched: every frame's phase-correlation peak reached min_response (else shifts_px stops
  // at the last frame that did). outlier: not matched, or a line residual above
  // tile_outlier_factor x the matched tiles' median; outliers are not in the field fit.
  bool matched = true;
  bool outlier = false;
};

struct DriftResult {
  std::vector<DriftFrame> frames;
  double duration_s = 0;                                // last time - first time
  Eigen::Vector2d rate_px_per_min = Eigen::Vector2d::Zero();
  Eigen::Vector2d rate_sigma_px_per_min = Eigen::Vector2d::Zero();
  double speed_px_per_min = 0;                          // |rate|
  std::optional<Eigen::Vector2d> rate_nm_per_min;       // with the pixel size
  std::optional<double> speed_nm_per_min;
  std::optional<double> pixel_size_m;
  // Linearity of the whole-frame shifts.
  double line_residual_rms_px = 0;
  double line_residual_max_px = 0;
  Eigen::Vector2d acceleration_px_per_min2 = Eigen::Vector2d::Zero();  // 2 x quadratic term
  bool linear = true;
  // Uniformity over the tiles.
  std::vector<DriftTile> tiles;
  Eigen::Vector2d field_rate_px_per_min = Eigen::Vector2d::Zero();  // v_c
  Eigen::Matrix2d field_gradient_per_min = Eigen::Matrix2d::Zero();  // G
  double rotation_rad_per_min = 0;
  double scale_per_min = 0;
  double translation_only_rms_px_per_min = 0;   // tiles' rates about their mean
  double affine_rms_px_per_min = 0;             // ... about the affine field
  double max_deviation_px_per_min = 0;          // max |G (x_i - c)| over the tile centres
  double uniformity_tolerance_px_per_min = 0;
  bool uniform = true;
};

// images: one field, all of one size, at least 3; times_s: strictly increasing, one per image.
// Throws InvalidArgument for bad options, too few images, different sizes, images too small for
// the grid, bad times, or an image without texture (constant); RuntimeError when a frame does
// not correlate with the first (response below min_response: the field changed or has no
// texture), naming the frame, or when fewer than 3 tiles match in every frame.
DriftResult MeasureDrift(const std::vector<ImageU16>& images, const std::vector<double>& times_s,
                         const DriftOptions& options = {});

// Frame `k` of the series resampled onto the first frame's grid (see the file comment): the
// affine field when `result.uniform` is false, the translation otherwise.
ImageU16 CorrectDrift(const ImageU16& image, const DriftResult& result, int k);

// The acquisition time of an image from its vendor metadata, seconds since 1970-01-01 in the
// instrument's clock (UTC assumed; only differences matter): Zeiss AP_DATE "Date :8 Mar 2016" and
// AP_TIME "Time :10:44:48". nullopt when absent or unreadable (FEI files: not read).
std::optional<double> AcquisitionTimeS(const SemMetadata& metadata);

// drift.json: every field above, rates per minute, with the options' tolerances.
std::string DriftResultToJson(const DriftResult& result);

}  // namespace semvis
