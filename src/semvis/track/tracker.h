// Model-based rigid-body edge tracker in SE(3) and SE(2) (thesis ch. 4, Fig. 4.1, 4.4).
//
// Per image: smooth lightly; then iterate: sample visible model edges at the current pose
// (visible_edges.h), search each sample's normal for the image edge (edge_search.h), weight
// the rows (weights.h, sec. 4.3.1), solve the weighted least squares J alpha = d (eq. 4.9-4.13)
// for each body, and update H <- H * Exp(alpha) (eq. 4.12). SE(2) mode (sec. 4.5) needs the
// parallel camera and moves bodies in the camera's x-y plane: the pose is
// Embed(q) * tilt, with q in SE(2) updated by eq. 4.31-4.36 and `tilt` fixed from the initial pose.
//
// After the iterations each body gets a covariance sigma^2 (J^T W J)^-1 (sigma^2 the weighted
// residual variance, px^2), the residual RMS and a status. Loss detection (sec. 6.3 names its
// absence as the main gap): a body is `lost` when too few of its samples find a clear edge
// (left the field, occluded), its residuals jump, or its pose moves implausibly; the tracker
// then keeps the last good pose, says so in the result, and tries again from it next image.
//
// Steady state allocates nothing per iteration: all buffers live in the tracker.
#pragma once

#include <Eigen/Core>
#include <array>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/core/image.h"
#include "semvis/lie/se2.h"
#include "semvis/lie/se3.h"
#include "semvis/track/constraints.h"
#include "semvis/track/edge_search.h"
#include "semvis/track/leverage.h"
#include "semvis/track/visible_edges.h"
#include "semvis/track/pose_solver.h"
#include "semvis/track/weights.h"

namespace semvis {

// kUnscanned: the body is in view but a partial scan left out (nearly) all of its edges; its
// pose is the last good one, not measured in this image.
enum class TrackStatus { kOk, kLost, kUnscanned };
const char* TrackStatusName(TrackStatus status);

struct LossOptions {
  int min_samples = 12;              // fewer visible samples: lost (left the field)
  // A sample "finds" its edge when the peak stands out from its own search line: strength at
  // least `found_contrast` times the line's background (EdgeObservation::background). This
  // judges each image on its own, so an edge whose contrast changes (charging, a thin bright
  // facet that comes and goes) stays found while an occluded or vanished one does not. Below
  // `min_found_fraction` of found samples, or below `collapse_ratio` of the recent fraction: lost.
  double found_contrast = 6.0;
  double min_found_fraction = 0.3;
  double collapse_ratio = 0.5;
  // Weighted residual RMS above this: lost. 0 (default): off. On a real textured scene the RMS
  // at a correct pose (ViSP's castle: 4-5 px with a 12 px search) is that of chance matches,
  // so an absolute limit only fits clean edges; the jump test below judges against history.
  double max_rms_px = 0.0;
  double rms_jump_ratio = 4.0;       // or above this times the recent RMS (and > 1 px)
  double max_motion_px = 40.0;       // projected motion of the body centre between images
  bool Check() const;
};

struct TrackerOptions {
  bool se2 = false;                  // SE(2) with a parallel camera (sec. 4.5)
  // SE(3) only: forbid motion along the optical axis in the camera frame, c Ad(H) alpha = 0
  // with c = [0 0 1 0 0 0] (sec. 4.4.2, eq. 4.18-4.22). Under parallel projection that motion
  // is unobservable, so it is always fixed there. With a perspective camera it is observable
  // (weakly at SEM focal lengths) and a general scene moves along it, so it is opt-in: the
  // thesis applied it for its best SEM figures (Table 4.2), and a ConstraintSet can apply it
  // per body.
  bool optical_axis_constraint = false;
  // Prior toward the pose at the start of the image on the directions the data cannot
  // determine, decided per iteration from the information matrix: a direction of the update
  // whose standard deviation from the data, sqrt(s^2 / e_k) in pixels of motion on the body
  // (rotations times the model's radius; e_k an eigenvalue of J^T W J in that metric, s^2 the
  // weighted residual variance), exceeds this many pixels gets a Gaussian prior of this width,
  // ramped in by r^4 / (1 + r^4) with r the ratio, so that a well-determined direction keeps no
  // bias. A flat plate seen frontally barely constrains its out-of-plane rotations (Table 4.3's
  // ill-posed y at 200x), and plain Gauss-Newton would amplify noise along such a direction
  // until the pose lands where other edges show. 0: plain Gauss-Newton everywhere.
  double weak_direction_sigma_px = 1.0;
  // ... and only where e_k / e_max is below about this (kappa in tracker.cc): the direction is
  // degenerate, not merely noisy.
  double weak_direction_relative_info = 1e-4;
  // Coarse to fine: the first image after construction or ResetPose is searched over
  // +-coarse_half_length_px; after every iteration a body's search shrinks to
  // max(search.half_length_px, 3 x the largest sample motion of its last update), never
  // growing again, so once the pose has settled the search is the normal fine one. Starts
  // further off than the fine search (Figs. 4.9, 4.10) thus find their edges, and the robust
  // weights keep the wrong ones a wide line picks up out. On a coarse line the nearest edge
  // of at least search.multiple_edge_ratio times the strongest is taken. 0 (default): always
  // the fine search; a wide first search can pick a stronger neighbouring edge over a weak
  // correct one (a crease between two faces), so it is meant for starts known to be far off.
  // Until the search is fine and an update moves the body by < 0.1 px, the weak-direction
  // prior is off: it would pull a far start back toward where it began.
  int coarse_half_length_px = 0;
  // Constant-velocity prediction between images: the pose is extrapolated in the Lie algebra
  // from the last two good poses, H_k = H_{k-1} Exp(r Log(H_{k-2}^-1 H_{k-1})), r the ratio of
  // the image intervals (1 when Track gets no times).
  bool motion_prediction = false;
  // Given row times (Track), compensate the motion during the scan with the constant velocity
  // of the last two good images (first order in the velocity). Opt-in: it assumes the body
  // keeps moving while the frame is scanned, which a stage that steps and settles between
  // frames does not (the force demo's probe: +7% on the spring stiffness with it on).
  bool scan_compensation = false;
  // The velocity both use is the step between the last two good poses with its insignificant
  // directions removed: in the eigenbasis of the step's covariance (the sum of the two poses'
  // covariances, in pixels of motion on the body), a component is set to 0 when it is below
  // this many of its standard deviations, both in the last step and over the last (up to 3)
  // steps of consecutive good images in the same direction. A static body then predicts no
  // motion instead of the difference of two noisy poses (which raised the live loop's static
  // scatter 2.4x at 33 Hz), while a steady motion along a weakly determined direction, noisy
  // from one image to the next, is still followed. 0: the raw difference.
  double velocity_gate_sigma = 3.0;
  int max_iterations = 10;           // per image
  int min_iterations = 1;
  double convergence_px = 0.02;      // stop when the update moves no sample further than this
  // ... or when every group's update is below this many of its own standard deviations
  // (sqrt(u^T J^T W J u / s^2)): on cluttered real images the update keeps jittering by more than
  // convergence_px, but only within the pose's noise. 0: off.
  double convergence_sigma = 0.25;
  double smoothing_sigma_px = 1.0;   // Gaussian pre-smoothing ("lightly smoothed image")
  EdgeSearchOptions search;
  // The SEM edge-profile offsets (edge_search.h), calibrated on the first image.
  EdgeProfileOptions edge_profile;
  WeightOptions weights;
  SamplingOptions sampling;
  EdgeClassOptions edge_classes;
  LossOptions loss;
  bool Check() const;
};

struct BodyTrackResult {
  SE3 camera_from_model;
  Eigen::MatrixXd covariance;  // 6x6 [v w] (SE3) or 3x3 [v1 v2 w] (SE2), body frame
  int samples = 0;             // searched (their line in scanned pixels)
  int unscanned = 0;           // visible, but their search line leaves the scanned pixels
  int used = 0;                // weight > 0 in the last iteration
  int protected_samples = 0;
  int prior_directions = 0;    // directions the weak-direction prior held (last iteration)   // kept against reject_fraction for their leverage (weights.h)
  double found_fraction = 0.0;
  double rms_px = 0.0;         // weighted RMS of the normal residuals after the update
  int iterations = 0;
  TrackStatus status = TrackStatus::kOk;
  std::string reason;          // why lost; empty when ok
};

struct TrackResult {
  std::vector<BodyTrackResult> bodies;
  bool AllOk() const;
};

class Tracker {
 public:
  // `initial_camera_from_model[i]` poses `models[i]` at the first image. Throws
  // InvalidArgument for invalid options or camera, SE(2) without a parallel camera, a
  // non-finite pose, or a model that does not project into the image at its initial pose.
  // `constraints` (sec. 4.4, constraints.h) couple or restrict the bodies; throws
  // InvalidArgument when they name a missing body, leave no degree of freedom at the initial
  // poses, or contradict each other.
  Tracker(const Camera& camera, std::vector<EdgeModel> models,
          std::vector<SE3> initial_camera_from_model, const TrackerOptions& options,
          const ConstraintSet& constraints = {});
  ~Tracker();
  Tracker(Tracker&&) noexcept;
  Tracker& operator=(Tracker&&) noexcept;

  // Tracks one image (16-bit counts, the camera's size). Throws InvalidArgument for an empty
  // image or one whose size differs from the camera's.
  // `time_s` (optional): the image's scan time, e.g. its mid-frame line time, for the motion
  // prediction; without it images are taken as evenly spaced.
  // `row_times_s` (optional, one per image row, NaN where not scanned): the scan time of each
  // row, e.g. its line's dwell centre; with TrackerOptions::scan_compensation and a velocity
  // from the two previous good images, each sample is searched where the body was when its
  // row was scanned, so the pose refers to `time_s` without the scan's shear (sec. 4.7.3).
  // `mask` (optional, the image's size, non-zero where scanned: ScanResult::mask): on a partial
  // scan, samples whose search line leaves the scanned pixels are skipped, neither searched nor
  // counted against the loss tests (BodyTrackResult::unscanned).
  TrackResult Track(const ImageView<std::uint16_t>& image, double time_s = kNoTime,
                    std::span<const double> row_times_s = {}, const ImageView<std::uint8_t>& mask = {});
  static constexpr double kNoTime = -1e300;

  const std::vector<SE3>& poses() const { return poses_; }
  const std::vector<EdgeSample>& last_samples() const { return samples_; }
  const std::vector<double>& last_weights() const { return weights_; }
  // Per sample of the last iteration: 1 when its search line lay in scanned pixels (see mask).
  const std::vector<std::uint8_t>& last_scanned() const { return scanned_; }
  const std::vector<EdgeObservation>& last_observations() const { return observations_; }
  const std::vector<JacobianRow>& last_rows() const { return rows_; }  // eq. 4.9, per sample
  const std::vector<EdgeModel>& models() const { return models_; }
  const Camera& camera() const { return camera_; }
  const ConstraintSet& constraints() const { return constraints_; }
  struct GroupWorkspace;  // tracker.cc
  // Re-initialises a body (e.g. after a loss, from another localiser).
  void ResetPose(int body, const SE3& camera_from_model);
  // Image motion (px) of the body's centre over dt_s from its current pose at the constant
  // velocity the tracker predicts with (velocity_gate_sigma); zero unless its last two images
  // were good and timed.
  Eigen::Vector2d PredictedCentreMotionPx(int body, double dt_s) const;

 private:
  struct BodyState {
    SE3 last_good;
    SE2 planar;               // SE(2) mode
    SE3 tilt;                 // SE(2) mode: fixed plane_from_model
    double plane_z = 0.0;     // SE(2) mode: depth of the plane origin
    double recent_found_fraction = 0.0;
    int search_half_length = 0;  // coarse to fine, px
    bool acquiring = false;      // coarse to fine from a far start: no weak-direction prior
    // Motion prediction: the good poses (and planar poses, SE(2)) of the last two images.
    SE3 good_before;
    SE2 planar_good, planar_before;
    bool consecutive_good = false;  // good_before and last_good are of consecutive images
    bool last_image_good = false;
    double recent_rms_px = 0.0;
    int good_frames = 0;
    bool velocity_known = false;            // scan-time compensation
    Eigen::Matrix<double, 6, 1> velocity = Eigen::Matrix<double, 6, 1>::Zero();  // body, per s
    // Covariances of last_good and good_before (body twist; SE(2): the top-left 3x3), and the
    // gated step between them (GatedStep) with its time interval (0: untimed).
    Eigen::Matrix<double, 6, 6> cov_good = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 6> cov_before = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> step = Eigen::Matrix<double, 6, 1>::Zero();
    double step_dt_s = 0.0;
    // The good poses of the last kRun consecutive good images, oldest first, with their
    // covariances (the run restarts after a bad image or a reset): the long baseline that tells
    // a persistent motion along a weakly determined direction from noise (GatedStep).
    static constexpr int kRun = 4;
    std::array<SE3, kRun> run_pose;
    std::array<SE2, kRun> run_planar;
    std::array<Eigen::Matrix<double, 6, 6>, kRun> run_cov;
    int run_length = 0;
  };

  void Smooth(const ImageView<std::uint16_t>& image);
  void Predict(double time_s);
  void EstimateVelocities(double time_s, std::span<const double> row_times_s);
  Eigen::Matrix<double, 6, 1> GatedStep(int body) const;
  static void PushRun(BodyState* s);
  int InitialHalfLength() const;
  void Restore(int body, const SE3& camera_from_model);
  double Iterate(BodyTrackResult* results, bool last);
  void CorrectEdgeProfiles(const ImageView<float>& image);
  double SolveGroup(const std::vector<int>& group, BodyTrackResult* results, bool last);
  double PixelSizeAt(int body) const;  // metres per pixel at the body's centre
  bool LineScanned(const Eigen::Vector2d& pixel, const Eigen::Vector2d& normal, int half_length) const;
  void CheckConstraints();
  void Finish(std::vector<BodyTrackResult>* results);
  SE3 PoseFromPlanar(int body) const;
  // Columns: the twist directions body `body` may move in (6, 5 under the optical-axis
  // constraint, 3 in SE(2)); fixed capacity, so no allocation.
  using FreeBasis = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, 6>;
  FreeBasis FreeDirections(int body) const;
  Eigen::Vector2d ProjectCentre(int body, const SE3& pose) const;

  Camera camera_;
  TrackerOptions options_;
  std::vector<EdgeModel> models_;
  std::vector<SE3> poses_;
  std::vector<SE3> anchor_;          // pose at the start of the image (prior centre)
  std::vector<SE2> anchor_planar_;   // SE(2) mode
  std::vector<BodyState> state_;
  double last_time_s_ = kNoTime, time_before_s_ = kNoTime;

  ImageF32 smoothed_, scratch_image_;
  std::vector<float> kernel_;
  std::vector<float> row_scratch_;    // Smooth: one padded row
  std::vector<int> span_scratch_;     // Smooth on a partial scan: scanned spans per row
  std::vector<EdgeSample> samples_;
  std::vector<EdgeObservation> observations_;
  std::vector<double> weights_;
  std::vector<double> weight_scratch_;
  std::vector<double> leverage_;
  LeverageQr leverage_qr_;
  ConstraintSet constraints_;
  std::vector<std::vector<int>> groups_;         // bodies solved together (linked)
  std::vector<NormalEquations<6>> normal_;       // per body, this iteration
  std::vector<std::pair<std::size_t, std::size_t>> body_range_;  // samples_ of each body
  std::vector<SE2> planar_poses_;
  std::unique_ptr<GroupWorkspace> work_;
  double step_sigma_ = 0.0;
  std::span<const double> row_times_;  // of the image being tracked
  ImageView<std::uint8_t> mask_;       // of the image being tracked; empty: all scanned
  std::vector<std::uint8_t> scanned_;  // per sample of the last iteration
  double pose_time_s_ = 0.0;  // largest step / sigma of the last iteration's groups
  std::vector<double> spacing_;
  std::vector<Eigen::Matrix<double, 1, 6>> rows_;
  EdgeProfileCalibration edge_profile_;  // from the first image's first iteration
};

}  // namespace semvis
