// The result of structure from motion (sfm/pipeline.h fills it): cameras, points, the kept
// observations and the pipeline's statistics; plus the operations on it that every stage
// shares (the depth mirror, the rotation axis, the points' position sigmas).
//
// Cameras are scaled orthographic: u_f = s_f R_f.topRows<2>() X + t_f (pixels). World frame:
// frame 0's camera frame (R_0 = I), origin where the factorization's translation gauge
// leaves it (not the centroid); scale fixed by mean(s_f) = 1, so a world unit is one pixel at
// the mean magnification, or pixel_size_m metres when the pixel size is known. The depth-reversal
// (Necker) ambiguity of affine cameras remains: the mirrored cloud with mirrored rotations fits
// equally well. Rotation axis: the principal direction of the consecutive relative rotation vectors
// Log(R_f R_{f-1}^T), sign chosen so that the series turns positively; angles accumulate the
// consecutive rotations' components along it, so series beyond 180 degrees unwrap.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "semvis/core/image.h"
#include "semvis/features/matching.h"
#include "semvis/sfm/affine_camera.h"
#include "semvis/sfm/measurement_matrix.h"

namespace semvis {

// A frame's camera: camera_from_world, scale (pixels per world unit; world units: see `units`)
// and translation_px (the image of the world origin) from AffineCamera; a perspective
// reconstruction uses camera_from_world and `translation` with its focal length instead.
struct ReconstructedFrame : AffineCamera {
  int image_index = 0;  // index into the input images
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();     // perspective: p = R X + T (units)
  double angle_rad = 0.0;  // about the fitted axis, relative to the first frame
  int observations = 0;
  double rms_px = 0.0;
};

struct ReconstructedPoint {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // world units
  Rgb8 colour;                                         // mean grey value over the observations
  double reprojection_error_px = 0.0;                  // RMS over its observations
  int track_length = 0;                                // frames
  int first_frame = 0;  // its first kept observation: index into `frames`
  Eigen::Vector2d first_xy_px = Eigen::Vector2d::Zero();  // the measured position there
};

struct StageTime {
  std::string stage;
  double seconds = 0.0;  // wall clock
};

struct OutlierRound {
  double threshold_px = 0.0;
  int observations_removed = 0;
  int points_removed = 0;
  double rms_px = 0.0;  // affine factorization after the round's refit
};

struct Reconstruction {
  bool ok = false;
  bool no_overlap = false;    // not ok because no 3 images are connected by matches
  std::string message;        // why not ok, or notes (frames left out, units)
  std::string units = "px";   // "m" with a pixel size, else "px"
  double world_unit_m = 0.0;  // metres per world unit (0: unknown)
  std::vector<ReconstructedFrame> frames;
  std::vector<ReconstructedPoint> points;
  std::vector<int> left_out_frames;  // input images not connected to the largest part
  std::vector<int> point_columns;    // column of the measurement matrix of every point
  Eigen::Vector3d axis = Eigen::Vector3d::UnitY();   // world frame (= first frame's camera)
  double axis_rms_rad = 0.0;                         // RMS of the relative rotations off the axis
  double rms_px = 0.0;                               // final, metric cameras, all kept observations
  double affine_rms_px = 0.0;                        // rank-4 factorization after the outlier loop
  double metric_rms_px = 0.0;                        // upgraded + refined, before BA
  double scaled_orthographic_rms_px = 0.0;           // after the scaled-orthographic BA
  std::string camera_model = "scaled orthographic";  // or "perspective"
  double focal_length_px = 0.0;                      // perspective
  std::string bundle_adjustment_message;
  double orthonormality_rms = 0.0;  // metric upgrade residual
  std::vector<OutlierRound> rounds;
  // Stage statistics.
  std::vector<int> keypoints_per_frame;
  std::vector<PairMatches> pairs;  // matches cleared to save memory; counts kept
  int tracks = 0;
  int tracks_rejected_conflicting = 0;
  double missing_fraction = 0.0;
  std::vector<StageTime> stage_times;  // in pipeline order
  // The kept observations (after the outlier loop), pixels: rows 2f, 2f+1 are frames[f],
  // column k is points[k]; for the report, the COLMAP tracks and the depth-order check.
  MeasurementMatrix observations;
};

// The other solution of the affine depth-reversal (Necker) ambiguity, with D = diag(1, 1, -1):
// X -> D X, R_f -> D R_f D (the image rows of R_f X are unchanged, so every reprojection error
// is too); then the axis is refitted (the series turns the other way). Applying it twice restores
// the reconstruction. Scaled-orthographic reconstructions only: perspective cameras see the
// difference, so a perspective reconstruction throws InvalidArgument.
void MirrorDepth(Reconstruction& reconstruction);

// Per point k (column k of `observations`, rows 2f, 2f+1 for reconstruction.frames[f]): the
// largest standard deviation of its triangulated position for 1 px of image noise with the
// cameras held, sqrt(lambda_max((sum_f A_f^T A_f)^-1)), A_f = s_f R_f.topRows<2>(); world units
// per pixel (infinity for a point its views do not determine). Scaled-orthographic cameras.
// Throws InvalidArgument when the shapes do not match.
std::vector<double> PositionSigmas(const Reconstruction& reconstruction,
                                   const MeasurementMatrix& observations);

// Fits the rotation axis to a series of camera_from_world rotations (see the file comment);
// fills axis, axis_rms_rad and every frame's angle_rad.
void FitRotationAxis(Reconstruction& reconstruction);

}  // namespace semvis
