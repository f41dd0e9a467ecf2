// Affine structure from motion of an SEM image series, up to a metric point cloud
// (thesis secs. 5.1 and 5.3, Fig. 5.8 without the bundle adjustment).
//
// images -> features (SIFT + AKAZE) -> pairwise matches within a window, RANSAC on the
// (affine) fundamental matrix, distance filter -> tracks (union-find) -> measurement matrix
// M, W -> rank-4 affine factorization (CBC start + VarPro refinement, eq. 5.6) -> outlier loop
// (sec. 5.3: observations whose reprojection error exceeds a threshold shrinking 8 -> 4 -> 2
// -> 1 px are dropped, the factorization is refined from the previous cameras after each round)
// -> metric upgrade (eqs. 5.4-5.5) -> scaled-orthographic refinement (alternating the points
// and each frame's rotation, scale and translation; no joint bundle adjustment yet) -> per-point
// triangulation with the metric cameras. Reconstruct then completes and merges tracks guided by
// the cameras (sfm/track_completion.h, one round), and refines and extends every observation
// by least-squares matching (sfm/observation_refinement.h, two rounds, dropping points off
// their neighbours' surface), each round followed by triangulation and the 1 px filter; BA
// after the last round.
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

#include "semvis/camera/sem_optics.h"
#include "semvis/core/image.h"
#include "semvis/sfm/factorization.h"
#include "semvis/features/features.h"
#include "semvis/features/matching.h"
#include "semvis/sfm/measurement_matrix.h"
#include "semvis/features/tracks.h"

namespace semvis {

enum class CameraChoice {
  kParallel,     // affine fundamental matrix for the two-view filter
  kAuto,         // general fundamental matrix for the filter (valid for either projection)
  kPerspective,  // general F for the filter; the affine result refined as perspective cameras
};

// What the pipeline passes to sfm/bundle_adjustment.h (Huber loss; the model is the
// pipeline's choice).
struct BundleSettings {
  double loss_scale_px = 1.0;  // where the Huber loss leaves the quadratic
  int max_iterations = 50;
  int threads = 2;
  bool Check() const { return loss_scale_px > 0 && max_iterations >= 1 && threads >= 1; }
};

// Track completion and merging after the first BA (sfm/track_completion.h says why and how).
struct TrackCompletionOptions {
  int rounds = 1;                     // completion + refit rounds (Reconstruct); 0: off
  double radius_px = 2.0;             // projection to keypoint, after the first BA
  double search_factor = 2.5;         // the ratio test's neighbourhood, in radius_px
  double max_view_angle_deg = 30.0;   // from the nearest observing frame (per round)
  double ratio = 0.9;                 // best descriptor distance < ratio x second best
  // and < distance_factor x the largest distance between consecutive observations of the track
  double distance_factor = 3.0;
  bool Check() const;
};

// Least-squares matching of the observations after track completion
// (sfm/observation_refinement.h says why and how).
struct ObservationRefinementOptions {
  int rounds = 2;               // refine + refit rounds (Reconstruct); 0: off
  int half_width_px = 4;        // patch of (2 h + 1)^2 samples in the reference view
  int normal_neighbours = 24;   // k of the jet-fitted normals
  int max_iterations = 12;      // Gauss-Newton steps per observation
  double max_shift_px = 1.0;    // farther from the measurement: not refined
  double min_ncc = 0.8;         // lower final correlation: not refined
  double max_foreshortening = 3.0;  // singular values of H_f within [1/x, x], else not refined
  // An observation that is not refined is dropped (true) or kept as measured (false).
  bool drop_unmatched = true;
  // Radiometry: a gain that varies linearly across the patch (true) or a uniform gain.
  bool gain_ramp = true;
  // A track's reference view: the one that sees its tangent plane most squarely among the
  // frames whose largest angle to the track's others is within this of the smallest (0: the
  // view closest to all the others, ties to the more frontal; 180: the most frontal).
  double reference_margin_deg = 10.0;
  // Frames that miss a point, within this angle of its reference view, are searched from
  // the point's projection; a match of correlation >= extend_min_ncc adds an observation.
  double extend_max_angle_deg = 60.0;  // 0: refine only
  double extend_min_ncc = 0.8;
  // An added frame is at least this far from the track's other frames: views closer than a
  // few degrees add little baseline but cost matching and bundle adjustment (a 3.6 degree
  // series would otherwise add every frame of a 60 degree window).
  double extend_min_step_deg = 6.0;
  // After each round, points farther from the plane through their surface_neighbours nearest
  // points than this times the median such distance are dropped (0: keep all).
  double surface_outlier_factor = 5.0;
  int surface_neighbours = 16;
  // After the last round, points whose position moves more per pixel of image noise (along
  // their views' worst-determined direction) than this times the median point's are dropped
  // (0: keep all).
  double point_sigma_factor = 4.0;
  int threads = 2;
  bool Check() const;
};

struct ReconstructionOptions {
  FeatureOptions features;
  MatchOptions matching;
  TrackOptions tracks;
  FactorizationOptions factorization;
  CameraChoice camera = CameraChoice::kParallel;
  bool match_wraparound = true;  // also match the last `window` frames with the first ones
  TrackCompletionOptions completion;  // Reconstruct only (needs the keypoints)
  ObservationRefinementOptions refinement;  // Reconstruct only (needs the images)
  std::vector<double> outlier_thresholds_px = {8.0, 4.0, 2.0, 1.0};  // sec. 5.3
  int min_point_frames = 2;                // a point needs this many frames after filtering
  int min_frame_points = 8;                // a frame needs this many points
  double pixel_size_m = 0.0;               // > 0: output in metres; 0: in pixels
  int metric_refinement_iterations = 200;  // points/cameras alternation after the upgrade; 0: off
  bool bundle_adjustment = true;  // sparse BA (Ceres, robust loss) after the metric refinement
  // Loss, iterations, threads of both BAs; the model is set by the pipeline.
  BundleSettings bundle;
  // kPerspective: focal length in pixels; 0: from `optics` (eq. 3.7) with the magnification
  // and working distance below (both needed then; the CLI takes them from the SEM metadata).
  double focal_length_px = 0.0;
  double magnification = 0.0;
  double working_distance_m = 0.0;
  SemOptics optics;
  // Image size (principal point at its centre for kPerspective); Reconstruct sets it.
  int image_width = 0;
  int image_height = 0;
  bool Check() const;
};

struct ReconstructedFrame {
  int image_index = 0;  // index into the input images
  Eigen::Matrix3d camera_from_world = Eigen::Matrix3d::Identity();
  Eigen::Vector2d translation_px = Eigen::Vector2d::Zero();  // image of the world origin
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();     // perspective: p = R X + T (units)
  double scale = 1.0;      // pixels per world unit (world units: see `units`)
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

// The back half, from a measurement matrix: factorization, outlier loop, metric upgrade,
// triangulation, axis. Points carry no colour. Throws InvalidArgument for malformed data or
// options; a failed factorization or upgrade comes back with ok = false and the reason.
Reconstruction ReconstructFromMeasurements(const MeasurementMatrix& data,
                                           const ReconstructionOptions& options);

// The whole pipeline on grey images of one size. Throws InvalidArgument for fewer than 3
// images, an empty image, different sizes or invalid options; a series that does not overlap
// (no three frames connected by matches) comes back with ok = false. Frames not connected to
// the largest connected part are left out and named in `left_out_frames` and `message`.
Reconstruction Reconstruct(const std::vector<ImageU8>& images,
                           const ReconstructionOptions& options);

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
