// Sparse bundle adjustment (Ceres) over camera poses, points and, optionally, intrinsics, for
// the two SEM projection models (thesis ch. 5, Fig. 5.8: the last stage of the affine SfM
// pipeline; ch. 3.4-3.5: calibration of the perspective intrinsics by bundle adjustment).
//
//   scaled orthographic (parallel, eq. 3.9 with s = 0):  u = s_c R_c.topRows<2>() X + t_c
//                                                  (sfm/affine_camera.h)
//   perspective (eq. 3.5-3.8):   p = R_c X + t_c,  u = fu p_x/p_z + s p_y/p_z + u0,
//                                                  v = fv p_y/p_z + v0
// R_c = camera_from_world (rotation), X in world units, pixels as everywhere (0, 0 = centre of
// the top-left pixel). Minimised: sum over observations of rho(|u(c, X_p) - pixel|^2), rho the
// robust loss (Huber / Cauchy with scale loss_scale_px, applied to the 2D error of one
// observation), with Levenberg-Marquardt and a Schur-complement solver (points eliminated).
//
// Parametrisation: rotations as unit quaternions on the SO(3) manifold (3 local dof per
// camera), translations t (2 for the parallel model: the depth translation is unobservable
// and not a parameter; 3 for perspective), the parallel scale s (pixels per world unit; one
// block (t_x, t_y, s) with the translation), perspective intrinsics (fu, fv, u0, v0; the skew
// s is held fixed), points X (3).
//
// Gauge (fix_first_camera): the gauge camera is the lowest-index camera with observations.
//   parallel (7 dof: rotation, translation, scale of the world): its rotation, t and s are
//     held fixed (6) and one coordinate of the most-observed point, the world axis closest
//     to the gauge camera's optical axis (1: the translation along that axis).
//   perspective (7 dof: a similarity): its rotation and t are held fixed (6) and one
//     coordinate of the most-observed point, the one along which the point lies farthest
//     from the gauge camera's centre (1: the scale about that centre).
// With these the normal equations have full rank when every camera sees >= 3 non-collinear
// points and the points are seen from >= 2 directions. Rotations, scales relative to the gauge
// camera, and intrinsics are gauge invariant. Without fix_first_camera nothing is held and
// only the Levenberg-Marquardt damping regularises the 7 null directions.
//
// Focal lengths (refine_intrinsics) need views about two axes: about a single axis, a stretch
// of the world along the axis trades against the focal length of the image direction along it
// (a critical motion, Sturm 2002; the thesis calibrates with eucentric tilts, sec. 3.4.1).
//
// Ambiguities bundle adjustment does not resolve: with parallel cameras the depth reversal
// (Necker): X' = diag(1, 1, -1) X, R_c' = diag(1, 1, -1) R_c diag(1, 1, -1) gives the same
// residuals; since diag(1, 1, -1) = Rz(pi) (-I), the reversed cloud is the point-reflected
// cloud turned by 180 degrees about the gauge camera's optical axis, and a series that turns
// one way about an axis turns the other way in it. BA stays in the basin it is started in; the
// choice is the caller's (metric upgrade, or perspective cues where they are measurable).
//
// Cost functions use automatic differentiation: the residuals are 2-vectors of a few
// parameter blocks, where autodiff costs about the same as hand-written Jacobians and leaves
// no derivative to get wrong; the quaternion manifold supplies the local Jacobian.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <string>
#include <vector>

#include "semvis/sfm/measurement_matrix.h"
#include "semvis/sfm/reconstruction.h"

namespace semvis {

struct BundleAdjustmentOptions {
  enum class Model { kScaledOrthographic, kPerspective };
  enum class Loss { kTrivial, kHuber, kCauchy };
  Model model = Model::kScaledOrthographic;
  Loss loss = Loss::kHuber;
  double loss_scale_px = 1.0;  // where the robust loss leaves the quadratic (~3 sigma)
  // Perspective: fu, fv, u0, v0 become parameters (the skew s stays fixed). Parallel: nothing extra
  // (the scale is always a parameter).
  bool refine_intrinsics = false;
  // With refine_intrinsics: also u0, v0. At SEM fields of view (a few degrees) a principal
  // point shift du moves the image like a rotation by du / f and is only weakly determined;
  // false keeps the given one (SemOptics puts it at the image centre).
  bool refine_principal_point = true;
  // Perspective with refine_intrinsics: one intrinsics block for all cameras (a series at one
  // magnification and working distance; they must agree at the start), else one per camera.
  bool shared_intrinsics = true;
  bool fix_first_camera = true;  // the gauge, see the file comment
  // Observations whose reprojection error at the start exceeds this are left out (the pipeline
  // passes its last outlier threshold); +inf keeps all.
  double max_initial_error_px = std::numeric_limits<double>::infinity();
  // Rotation covariance of every camera at the solution (Cramer-Rao bound of the linearised
  // problem, gauge as fixed above; Check() requires fix_first_camera): sigma^2 (J^T J)^-1 by sparse
  // QR, sigma^2 = sum |e|^2 / (2 observations - free parameters).
  bool compute_covariance = false;
  int max_iterations = 100;
  double function_tolerance = 1e-10;
  int threads = 2;
  bool Check() const;
};

// One camera. Parallel model: camera_from_world, translation.head<2>() (pixels), scale (pixels
// per world unit), as in AffineCamera (sfm/affine_camera.h); translation.z() is ignored and kept. Perspective: camera_from_world,
// translation (world units), fu, fv, s, u0, v0 (pixels; the names of camera/camera.h's
// PerspectiveCamera); scale is ignored and kept.
struct BaCamera {
  Eigen::Matrix3d camera_from_world = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  double scale = 1.0;
  double fu = 0, fv = 0, s = 0, u0 = 0, v0 = 0;
};

struct BaObservation {
  int camera = 0;
  int point = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
};

struct BundleAdjustmentResult {
  bool converged = false;  // Ceres reached a tolerance (not the iteration limit, not a failure)
  int iterations = 0;
  double initial_rms_px = 0;  // RMS of |reprojection error| over the used observations
  double final_rms_px = 0;
  double initial_cost = 0;  // robustified, Ceres' 1/2 sum rho
  double final_cost = 0;
  int observations_used = 0;
  int observations_left_out = 0;         // by max_initial_error_px
  std::vector<double> camera_rms_px;     // per camera over its used observations (0: none)
  std::vector<int> camera_observations;  // used observations per camera
  std::vector<double> point_rms_px;      // per point
  std::vector<int> point_observations;   // used observations per point
  std::vector<char> observation_used;    // per input observation
  // compute_covariance: per camera, 3x3 in rad^2 of d in camera_from_world <- Exp(d)
  // camera_from_world (left perturbation, d in camera coordinates); zero for the gauge camera
  // and cameras without observations. Empty when not asked for or when the covariance could not
  // be computed (message says so).
  std::vector<Eigen::Matrix3d> rotation_covariance;
  double sigma_px = 0;  // residual std per coordinate behind the covariance
  std::string message;  // Ceres' brief report
};

// Refines cameras and points in place. Throws InvalidArgument naming the problem for invalid
// options, no observations, an observation whose camera or point index is out of range or
// whose pixel is not finite, a non-finite or non-rotation camera, a scale or focal length <= 0,
// a non-finite point, a perspective observation with the point behind the camera, or
// shared_intrinsics with cameras that disagree. Cameras and points without observations are
// left as they are.
BundleAdjustmentResult BundleAdjust(const std::vector<BaObservation>& observations,
                                    const BundleAdjustmentOptions& options,
                                    std::vector<BaCamera>& cameras,
                                    std::vector<Eigen::Vector3d>& points);

// Pipeline adapter (parallel model only; Reconstruction holds scaled-orthographic cameras).
// Frame f of rec is rows 2f, 2f+1 of data; point k is column rec.point_columns[k]. Cameras from
// rec.frames (camera_from_world, translation_px, scale), points from rec.points[k].position;
// both are updated in place and frames' observations/rms_px, points' track_length and
// reprojection_error_px, rec.rms_px, the axis and angles (FitRotationAxis) are recomputed.
// The units convention is kept: the mean scale is restored to its value before (a gauge
// change), and the gauge frame is the first frame as in the pipeline. Observations left out by
// max_initial_error_px count in no statistic. Throws InvalidArgument for mismatched sizes
// (frames vs data rows, points vs point_columns, a column out of range), a perspective model,
// or what BundleAdjust rejects.
BundleAdjustmentResult BundleAdjustReconstruction(const MeasurementMatrix& data,
                                                  const BundleAdjustmentOptions& options,
                                                  Reconstruction& rec);

}  // namespace semvis
