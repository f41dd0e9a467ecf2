// Point tracks through a tilt series for the calibration (thesis sec. 3.4.2): Harris corners
// with sub-pixel refinement (cv::cornerSubPix) in each frame, followed from frame to frame by
// normalised cross-correlation (NCC) inside a window around a predicted position, the NCC peak
// refined to sub-pixel by a parabola in u and in v; matches that violate the two-view
// epipolar geometry (RANSAC on the affine fundamental matrix) are cut from their tracks.
//
// Prediction of frame k+1 from frame k: an affine map x_{k+1} = A x_k + b. With stage tilts,
// A is the foreshortening of a plane tilted about `tilt_axis_deg` (cos theta_{k+1} / cos
// theta_k across the axis, about the image centre) and b the shift that phase correlation
// finds between the frames; without tilts, A and b are fitted to SIFT + AKAZE matches
// (features/) and the window widens to the spread of their residuals.
// Pixels: (0, 0) the centre of the top-left pixel.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "semvis/core/image.h"

namespace semvis {

struct TiltMatchOptions {
  double smoothing_sigma_px = 1.0;  // Gaussian before corners and NCC (SEM shot noise)
  int max_corners = 4000;           // per frame
  double corner_quality = 0.002;    // of the strongest Harris response
  double corner_min_distance_px = 8;
  int corner_block_size = 5;
  double harris_k = 0.04;
  int subpix_half_window = 4;
  // Template (2h+1)^2. On the simulated 100x specimen (500 px, 100 us), the displacement
  // between two scans of one view scatters by 0.19 px at h = 7 and 0.08 px at h = 15.
  int ncc_half_window = 15;
  double ncc_min = 0.7;          // peak NCC of a match
  double ncc_margin = 0.03;      // the best peak beats any other (> 2 px away) by this
  double search_radius_px = 6;   // around the prediction (stage-tilt prediction)
  // Templates come from the track's first frame (errors stay independent across frames) rather
  // than from the previous frame (errors would add up along the track as a random walk).
  bool match_to_first_frame = true;
  // Refine the NCC peak by least-squares matching (translation, gain, offset), else a parabola.
  bool least_squares_refinement = true;
  // Then take the Harris corner of the next frame nearest to the peak, within this radius, as
  // the observation (0: the peak itself). A corner is where facet edges meet, a point of the
  // surface; the peak of a template also follows the shading inside it, which the tilt changes.
  double snap_to_corner_px = 0;
  double epipolar_threshold_px = 1.0;  // RANSAC inlier distance
  double tilt_axis_deg = 0;      // tilt axis in the image, from +u toward +v
  bool Check() const;            // throws InvalidArgument naming the field
};

struct PointTrack {
  int first_frame = 0;
  std::vector<Eigen::Vector2d> pixels;  // frames first_frame, first_frame + 1, ...
  int last_frame() const { return first_frame + static_cast<int>(pixels.size()) - 1; }
};

struct PairPrediction {
  Eigen::Matrix2d a = Eigen::Matrix2d::Identity();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  double radius_px = 0;
  Eigen::Vector2d Apply(const Eigen::Vector2d& x) const { return a * x + b; }
};

struct TiltTracks {
  std::vector<PointTrack> tracks;          // at least two frames each
  std::vector<int> corners_per_frame;
  std::vector<int> links_per_pair;         // matches k -> k+1 after the epipolar test
  std::vector<int> epipolar_rejected_per_pair;
  std::vector<PairPrediction> predictions;  // k -> k+1
  // Per pair, the direction (unit, image) of the affine epipolar lines' normal in frame k:
  // the tilt axis in the image for a rotation about an in-plane axis.
  std::vector<Eigen::Vector2d> epipolar_normal;
};

// images: grey, one size, at least 2. tilts_deg: empty or one per image.
// Throws InvalidArgument for bad options or sizes; expected shortfalls (few matches) are counts.
TiltTracks TrackTiltSeries(const std::vector<ImageU8>& images,
                           const std::vector<double>& tilts_deg, const TiltMatchOptions& options);

// Grey-level standard deviation, for the flat-field check.
double GreyStd(const ImageU8& image);

}  // namespace semvis
