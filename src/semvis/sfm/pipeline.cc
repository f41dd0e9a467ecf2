#include "semvis/sfm/pipeline.h"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>

#include "semvis/core/check.h"
#include "semvis/core/log.h"
#include "semvis/sfm/bundle_adjustment.h"
#include "semvis/sfm/metric_upgrade.h"
#include "semvis/sfm/observation_refinement.h"
#include "semvis/sfm/surface_mesh.h"
#include "semvis/sfm/track_completion.h"

namespace semvis {

bool ReconstructionOptions::Check() const {
  if (!features.Check() || !matching.Check() || !tracks.Check() || !factorization.Check() ||
      !completion.Check() || !refinement.Check()) {
    return false;
  }
  for (std::size_t k = 0; k < outlier_thresholds_px.size(); ++k) {
    if (!(outlier_thresholds_px[k] > 0)) return false;
  }
  const bool finite = std::isfinite(pixel_size_m) && std::isfinite(focal_length_px) &&
                      std::isfinite(magnification) && std::isfinite(working_distance_m);
  return finite && bundle.Check() && optics.Check() && image_width >= 0 && image_height >= 0 &&
         min_point_frames >= 2 && min_frame_points >= 4 &&
         metric_refinement_iterations >= 0 &&
         pixel_size_m >= 0 && focal_length_px >= 0 && magnification >= 0 && working_distance_m >= 0;
}

namespace {

// See coarse_options in ReconstructFromMeasurements.
constexpr double kOutlierRoundTolerance = 1e-6;
// RefineMetricCameras' relative cost decrease at which it stops: before bundle adjustment
// (which finishes the joint solve) and without it.
constexpr double kMetricToleranceBeforeBa = 1e-4;
constexpr double kMetricToleranceAlone = 1e-7;
// Relative cost change at which the affine BA stops. It starts at the refined metric cameras,
// a few iterations from the minimum; at 1e-10 it spent 7 iterations (18 s on the 100-frame
// bench series) on changes in the 6th digit of the cost, 1e-6 reaches the same cost in 3.
constexpr double kAffineBaFunctionTolerance = 1e-6;

// Wall-clock seconds since the last call (or construction), for the per-stage times.
class StageClock {
 public:
  double Lap() {
    const auto now = std::chrono::steady_clock::now();
    const double s = std::chrono::duration<double>(now - last_).count();
    last_ = now;
    return s;
  }

 private:
  std::chrono::steady_clock::time_point last_ = std::chrono::steady_clock::now();
};

// |m - a b^T| over frame f's two rows of column p (an observed entry).
double ObservationError(const MeasurementMatrix& data, const Eigen::MatrixXd& a,
                        const Eigen::MatrixXd& b, int f, int p) {
  const double du = data.m(2 * f, p) - a.row(2 * f).dot(b.row(p));
  const double dv = data.m(2 * f + 1, p) - a.row(2 * f + 1).dot(b.row(p));
  return std::sqrt(du * du + dv * dv);
}

// Per observation (frame f, column p): ObservationError; 0 where unobserved. Only observed
// entries are evaluated: a dense W .* (M - A B^T) of a 100-frame series is 185 MB.
Eigen::MatrixXd ObservationErrors(const MeasurementMatrix& data, const Eigen::MatrixXd& a,
                                  const Eigen::MatrixXd& b) {
  Eigen::MatrixXd errors = Eigen::MatrixXd::Zero(data.Frames(), data.Cols());
  for (int p = 0; p < data.Cols(); ++p) {
    for (int f = 0; f < data.Frames(); ++f) {
      if (data.w(2 * f, p) != 0) errors(f, p) = ObservationError(data, a, b, f, p);
    }
  }
  return errors;
}

MeasurementMatrix KeepColumns(const MeasurementMatrix& data, const std::vector<int>& columns) {
  MeasurementMatrix out;
  out.m.resize(data.Rows(), static_cast<int>(columns.size()));
  out.w.resize(data.Rows(), static_cast<int>(columns.size()));
  for (int k = 0; k < static_cast<int>(columns.size()); ++k) {
    out.m.col(k) = data.m.col(columns[k]);
    out.w.col(k) = data.w.col(columns[k]);
  }
  return out;
}

// KeepColumns in place (`columns` ascending): no second copy of the two dense matrices.
void KeepColumnsInPlace(MeasurementMatrix& data, const std::vector<int>& columns) {
  for (int k = 0; k < static_cast<int>(columns.size()); ++k) {
    if (columns[k] == k) continue;
    data.m.col(k) = data.m.col(columns[k]);
    data.w.col(k) = data.w.col(columns[k]);
  }
  data.m.conservativeResize(Eigen::NoChange, static_cast<Eigen::Index>(columns.size()));
  data.w.conservativeResize(Eigen::NoChange, static_cast<Eigen::Index>(columns.size()));
}

// Frames with fewer than `min_points` observed points, as text ("" when none). Counted column
// by column: a row of the column-major mask is a cache miss per entry.
std::string SparseFrames(const MeasurementMatrix& data, int min_points) {
  std::vector<int> seen(data.Frames(), 0);
  for (int p = 0; p < data.Cols(); ++p) {
    for (int f = 0; f < data.Frames(); ++f) seen[f] += data.w(2 * f, p) != 0;
  }
  std::ostringstream out;
  for (int f = 0; f < data.Frames(); ++f) {
    if (seen[f] >= min_points) continue;
    out << (out.tellp() > 0 ? ", " : "") << f << " (" << seen[f] << " points)";
  }
  return out.str();
}

Eigen::MatrixXd MetricCameras(const std::vector<Eigen::Matrix3d>& rotations,
                              const std::vector<double>& scales,
                              const std::vector<Eigen::Vector2d>& translations) {
  const int frames = static_cast<int>(rotations.size());
  Eigen::MatrixXd a(2 * frames, 4);
  for (int f = 0; f < frames; ++f) {
    a.block<2, 3>(2 * f, 0) = AffineCamera{rotations[f], scales[f], translations[f]}.Linear();
    a.block<2, 1>(2 * f, 3) = translations[f];
  }
  return a;
}

// Scaled-orthographic refinement of the upgraded cameras: alternate the points (linear, given
// the cameras) and every frame's (R_f, s_f, t_f) (Gauss-Newton, given the points), since the
// nearest scaled rotation to each upgraded affine camera is not the least-squares metric
// camera. Stops when an alternation lowers the cost by less than `tolerance` (relative).
// Returns the sum of squared residuals; `iterations` gets the alternations run. The gauge is
// restored afterwards (R_0 = I, mean scale 1).
double RefineMetricCameras(const MeasurementMatrix& data, std::vector<Eigen::Matrix3d>& rotations,
                           std::vector<double>& scales, std::vector<Eigen::Vector2d>& translations,
                           int max_iterations, double tolerance, int* iterations) {
  const int frames = data.Frames();
  // Each frame's observed columns, listed once: scanning a row of the column-major mask costs a
  // cache miss per entry, and a 100-frame series has ~100,000 columns but ~4 observations each.
  std::vector<std::vector<int>> observed(frames);
  for (int p = 0; p < data.Cols(); ++p) {
    for (int f = 0; f < frames; ++f) {
      if (data.w(2 * f, p) != 0) observed[f].push_back(p);
    }
  }
  double cost = std::numeric_limits<double>::infinity();
  *iterations = 0;
  for (int it = 0; it < max_iterations; ++it) {
    ++*iterations;
    const Eigen::MatrixXd b =
        SolveStructure(data, MetricCameras(rotations, scales, translations), true);
    double new_cost = 0;
    for (int f = 0; f < frames; ++f) {
      for (int step = 0; step < 2; ++step) {
        Eigen::Matrix<double, 6, 6> h = Eigen::Matrix<double, 6, 6>::Zero();
        Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
        double frame_cost = 0;
        for (const int p : observed[f]) {
          const Eigen::Vector3d rx = rotations[f] * b.row(p).head<3>().transpose();
          const Eigen::Vector2d r =
              scales[f] * rx.head<2>() + translations[f] - data.m.block<2, 1>(2 * f, p);
          frame_cost += r.squaredNorm();
          // Parameters: left rotation increment w (R <- Exp(w) R), log scale, translation.
          Eigen::Matrix<double, 2, 6> j;
          j(0, 0) = 0;
          j(0, 1) = scales[f] * rx.z();
          j(0, 2) = -scales[f] * rx.y();
          j(1, 0) = -scales[f] * rx.z();
          j(1, 1) = 0;
          j(1, 2) = scales[f] * rx.x();
          j.col(3) = scales[f] * rx.head<2>();
          j.block<2, 2>(0, 4).setIdentity();
          h += j.transpose() * j;
          g += j.transpose() * r;
        }
        if (step == 1) new_cost += frame_cost;
        const Eigen::Matrix<double, 6, 1> delta = -h.ldlt().solve(g);
        if (!delta.allFinite()) break;
        rotations[f] = Eigen::AngleAxisd(delta.head<3>().norm(),
                                         delta.head<3>().norm() > 0
                                             ? Eigen::Vector3d(delta.head<3>().normalized())
                                             : Eigen::Vector3d::UnitX())
                           .toRotationMatrix() *
                       rotations[f];
        scales[f] *= std::exp(delta(3));
        translations[f] += delta.tail<2>();
      }
    }
    const bool converged = new_cost > (1 - tolerance) * cost;
    cost = new_cost;
    if (converged) break;
  }
  const Eigen::Matrix3d r0 = rotations[0];
  double mean_scale = 0;
  for (int f = 0; f < frames; ++f) {
    rotations[f] = rotations[f] * r0.transpose();
    mean_scale += scales[f] / frames;
  }
  for (int f = 0; f < frames; ++f) scales[f] /= mean_scale;
  return cost;
}

BundleAdjustmentOptions BaOptions(const BundleSettings& settings) {
  BundleAdjustmentOptions ba;
  ba.loss = BundleAdjustmentOptions::Loss::kHuber;
  ba.loss_scale_px = settings.loss_scale_px;
  ba.max_iterations = settings.max_iterations;
  ba.threads = settings.threads;
  return ba;
}

// Fig. 5.8's last stage on the scaled-orthographic cameras: robust sparse BA from the upgraded
// cameras. Point k of rec is column k of `data` here (the kept observations).
void BundleAdjustAffine(const MeasurementMatrix& data, const ReconstructionOptions& options,
                        Reconstruction& rec) {
  const std::vector<int> columns = std::move(rec.point_columns);
  rec.point_columns.resize(rec.points.size());
  for (std::size_t k = 0; k < rec.points.size(); ++k) rec.point_columns[k] = static_cast<int>(k);
  BundleAdjustmentOptions ba = BaOptions(options.bundle);
  ba.model = BundleAdjustmentOptions::Model::kScaledOrthographic;
  ba.function_tolerance = kAffineBaFunctionTolerance;
  StageClock clock;
  const BundleAdjustmentResult result = BundleAdjustReconstruction(data, ba, rec);
  rec.point_columns = columns;
  rec.bundle_adjustment_message = result.message;
  LogInfo("bundle adjustment: rms " + std::to_string(result.initial_rms_px) + " -> " +
          std::to_string(result.final_rms_px) + " px in " + std::to_string(result.iterations) +
          " iterations, " + std::to_string(data.Observed() / 2) + " observations, " +
          std::to_string(clock.Lap()) + " s");
}

// Perspective refinement (sec. 3.3, eq. 3.5-3.8) from the scaled-orthographic result: each
// camera becomes p = R X + T, u = f p_x / p_z + u0 with the principal point at the image
// centre and the depth z_f = f / s_f that gives the same magnification (so the start
// reprojects as the affine cameras do, to first order); then BA with the perspective model,
// intrinsics held. False (rec.message says why) without a focal length.
bool RefinePerspective(const MeasurementMatrix& data, const ReconstructionOptions& options,
                       Reconstruction& rec) {
  double focal_px = options.focal_length_px;
  if (focal_px <= 0 && options.magnification > 0 && options.working_distance_m > 0 &&
      options.image_width > 0) {
    focal_px = options.optics.FocalLengthPx(options.magnification, options.working_distance_m,
                                            options.image_width);
  }
  if (!(focal_px > 0) || options.image_width <= 0 || options.image_height <= 0) {
    rec.message =
        "perspective reconstruction needs a focal length (or the magnification and "
        "working distance) and the image size";
    return false;
  }
  const Eigen::Vector2d centre(0.5 * (options.image_width - 1), 0.5 * (options.image_height - 1));
  const int frames = static_cast<int>(rec.frames.size());
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const ReconstructedPoint& p : rec.points) centroid += p.position / rec.points.size();
  std::vector<BaCamera> cameras(frames);
  for (int f = 0; f < frames; ++f) {
    const ReconstructedFrame& frame = rec.frames[f];
    BaCamera& c = cameras[f];
    c.camera_from_world = frame.camera_from_world;
    // The cloud's centroid at depth f / s: there the perspective magnification is s.
    c.translation << (frame.translation_px - centre) / frame.scale,
        focal_px / frame.scale - (frame.camera_from_world * centroid).z();
    c.fu = c.fv = focal_px;
    c.u0 = centre.x();
    c.v0 = centre.y();
  }
  std::vector<BaObservation> observations;
  std::vector<Eigen::Vector3d> points(rec.points.size());
  for (int k = 0; k < static_cast<int>(rec.points.size()); ++k) {
    points[k] = rec.points[k].position;
    for (int f = 0; f < frames; ++f) {
      if (data.w(2 * f, k) != 0) observations.push_back({f, k, data.m.block<2, 1>(2 * f, k)});
    }
  }
  BundleAdjustmentOptions ba = BaOptions(options.bundle);
  ba.model = BundleAdjustmentOptions::Model::kPerspective;
  // The start is the affine solution, several pixels off where the scene is nearly planar
  // (its depth scale and rotation angles trade off): allow more steps than the affine BA.
  ba.max_iterations = 4 * options.bundle.max_iterations;
  const BundleAdjustmentResult result = BundleAdjust(observations, ba, cameras, points);
  centroid.setZero();
  for (const Eigen::Vector3d& p : points) centroid += p / points.size();
  for (int f = 0; f < frames; ++f) {
    ReconstructedFrame& frame = rec.frames[f];
    const Eigen::Vector3d& t = cameras[f].translation;
    frame.camera_from_world = cameras[f].camera_from_world;
    frame.translation = t;
    frame.scale = focal_px / (frame.camera_from_world * centroid + t).z();  // at the centroid
    frame.translation_px = centre + focal_px * t.head<2>() / t.z();

    frame.observations = result.camera_observations[f];
    frame.rms_px = result.camera_rms_px[f];
  }
  for (std::size_t k = 0; k < points.size(); ++k) {
    rec.points[k].position = points[k];
    rec.points[k].track_length = result.point_observations[k];
    rec.points[k].reprojection_error_px = result.point_rms_px[k];
  }
  rec.camera_model = "perspective";
  rec.focal_length_px = focal_px;
  rec.rms_px = result.final_rms_px;
  FitRotationAxis(rec);
  LogInfo("perspective bundle adjustment (f = " + std::to_string(focal_px) + " px): rms " +
          std::to_string(result.initial_rms_px) + " -> " + std::to_string(result.final_rms_px) +
          " px");
  return true;
}

// Points (triangulated with the metric cameras), per-frame statistics and the rotation axis of
// rec from the kept observations `current` (pixel units); column k of `current` is point k.
void FillAffine(const MeasurementMatrix& current, const std::vector<int>& columns,
                const std::vector<Eigen::Matrix3d>& rotations, const std::vector<double>& scales,
                const std::vector<Eigen::Vector2d>& translations, Reconstruction& rec) {
  const int frames = current.Frames();
  const Eigen::MatrixXd a_metric = MetricCameras(rotations, scales, translations);
  const Eigen::MatrixXd b_metric = SolveStructure(current, a_metric, true);
  const Eigen::MatrixXd errors = ObservationErrors(current, a_metric, b_metric);

  // Statistics and points in pixel units first (BA works there); metres at the end.
  std::vector<double> frame_sq(frames, 0.0);
  std::vector<int> frame_count(frames, 0);
  double total_sq = 0;
  long total = 0;
  rec.points.assign(current.Cols(), ReconstructedPoint());
  for (int p = 0; p < current.Cols(); ++p) {
    ReconstructedPoint& point = rec.points[p];
    point.position = b_metric.row(p).head<3>().transpose();
    double sq = 0;
    for (int f = 0; f < frames; ++f) {
      if (current.w(2 * f, p) == 0) continue;
      if (point.track_length == 0) {
        point.first_frame = f;
        point.first_xy_px = current.m.block<2, 1>(2 * f, p);
      }
      const double e2 = errors(f, p) * errors(f, p);
      sq += e2;
      frame_sq[f] += e2;
      ++frame_count[f];
      ++point.track_length;
    }
    point.reprojection_error_px = std::sqrt(sq / std::max(1, point.track_length));
    total_sq += sq;
    total += point.track_length;
  }
  rec.point_columns = columns;
  rec.rms_px = std::sqrt(total_sq / std::max<long>(1, total));
  rec.metric_rms_px = rec.rms_px;
  rec.frames.assign(frames, ReconstructedFrame());
  for (int f = 0; f < frames; ++f) {
    ReconstructedFrame& frame = rec.frames[f];
    frame.image_index = f;
    frame.camera_from_world = rotations[f];
    frame.translation_px = translations[f];
    frame.scale = scales[f];
    frame.observations = frame_count[f];
    frame.rms_px = std::sqrt(frame_sq[f] / std::max(1, frame_count[f]));
  }
  FitRotationAxis(rec);
}

// Keeps the points k of rec (and their columns of `current`) with keep[k], and refills rec;
// `what` says in the log why the others went.
void KeepPoints(const std::vector<char>& keep, const std::string& what, MeasurementMatrix& current,
                std::vector<int>& columns, const std::vector<Eigen::Matrix3d>& rotations,
                const std::vector<double>& scales,
                const std::vector<Eigen::Vector2d>& translations, Reconstruction& rec) {
  std::vector<int> kept, kept_columns;
  for (std::size_t k = 0; k < keep.size(); ++k) {
    if (!keep[k]) continue;
    kept.push_back(static_cast<int>(k));
    kept_columns.push_back(columns[k]);
  }
  if (kept.size() == keep.size()) return;
  LogInfo("dropped " + std::to_string(keep.size() - kept.size()) + " point(s) " + what);
  current = KeepColumns(current, kept);
  columns = std::move(kept_columns);
  FillAffine(current, columns, rotations, scales, translations, rec);
}

// Keeps the points of rec (and their columns of `current`) whose value is at most factor times
// the median value, and refills rec; `what` says why in the log.
void DropPointsAbove(const std::vector<double>& value, double factor, const std::string& what,
                     MeasurementMatrix& current, std::vector<int>& columns,
                     const std::vector<Eigen::Matrix3d>& rotations,
                     const std::vector<double>& scales,
                     const std::vector<Eigen::Vector2d>& translations, Reconstruction& rec) {
  const int n = static_cast<int>(value.size());
  std::vector<double> sorted = value;
  std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
  const double limit = factor * sorted[n / 2];
  std::vector<char> keep(n);
  for (int k = 0; k < n; ++k) keep[k] = value[k] <= limit;
  KeepPoints(keep, what, current, columns, rotations, scales, translations, rec);
}

// Drops all but the first of the points at exactly the same position: two tracks that the
// least-squares matching moved onto the same texture in every frame they share (their columns
// then agree entry for entry). Counted once, they would weigh twice in BA and in the cloud.
void DropDuplicatePoints(MeasurementMatrix& current, std::vector<int>& columns,
                         const std::vector<Eigen::Matrix3d>& rotations,
                         const std::vector<double>& scales,
                         const std::vector<Eigen::Vector2d>& translations, Reconstruction& rec) {
  std::vector<Eigen::Vector3d> positions;
  for (const ReconstructedPoint& p : rec.points) positions.push_back(p.position);
  const std::vector<char> keep = FirstOccurrences(positions);
  KeepPoints(keep, "at exactly another point's position", current, columns, rotations, scales,
             translations, rec);
}

// Drops the points of rec (and their columns of `current`) farther from the cloud's median
// point than far_factor times the median such distance, and refills rec. Why: a track whose
// frames nearly share a view direction has an unconstrained depth, and least squares puts it
// anywhere (measured: one point 198,000 px deep in a cloud 5,000 px deep on the 100x specimen
// tilt series); it says nothing about the surface and spoils a perspective start.
void DropFarPoints(MeasurementMatrix& current, std::vector<int>& columns,
                   const std::vector<Eigen::Matrix3d>& rotations, const std::vector<double>& scales,
                   const std::vector<Eigen::Vector2d>& translations, Reconstruction& rec) {
  constexpr double far_factor = 10.0;
  const int n = static_cast<int>(rec.points.size());
  if (n < 10) return;
  Eigen::Vector3d median;
  std::vector<double> values(n);
  for (int axis = 0; axis < 3; ++axis) {
    for (int k = 0; k < n; ++k) values[k] = rec.points[k].position[axis];
    std::nth_element(values.begin(), values.begin() + n / 2, values.end());
    median[axis] = values[n / 2];
  }
  std::vector<double> distance(n);
  for (int k = 0; k < n; ++k) distance[k] = (rec.points[k].position - median).norm();
  DropPointsAbove(distance, far_factor,
                  "farther than " + std::to_string(far_factor) +
                      " median distances from the cloud's median",
                  current, columns, rotations, scales, translations, rec);
}

// Drops the points of rec (and their columns of `current`) that lie farther from the plane
// through their nearest neighbours than factor times the median such distance, and refills
// rec. Why: a track seen in two or three frames a few degrees apart is not checked along the
// epipolar direction by its reprojection error, so a wrong match there triangulates anywhere
// along it; on the simulated pollen series such points (~2% of them) lie microns off the
// surface, ten times the rest.
void DropOffSurfacePoints(double factor, int neighbours, MeasurementMatrix& current,
                          std::vector<int>& columns, const std::vector<Eigen::Matrix3d>& rotations,
                          const std::vector<double>& scales,
                          const std::vector<Eigen::Vector2d>& translations, Reconstruction& rec) {
  const int n = static_cast<int>(rec.points.size());
  if (factor <= 0 || n <= 4 * neighbours) return;
  std::vector<Eigen::Vector3d> positions(n);
  for (int k = 0; k < n; ++k) positions[k] = rec.points[k].position;
  DropPointsAbove(LocalPlaneDistances(positions, neighbours), factor,
                  "off the local surface (over " + std::to_string(factor) +
                      " median plane distances)",
                  current, columns, rotations, scales, translations, rec);
}

// Drops the points whose position is poorly determined by their views: sigma_k, the largest
// standard deviation of the triangulated point for 1 px of image noise, sqrt(lambda_max((sum_f
// A_f^T A_f)^-1)) with A_f = s_f R_f.topRows<2>() (pixels per pixel), above factor times the
// median sigma. Why: on the simulated 100 x 3.6 degree pollen series at 1024 px (median sigma
// ~1 px) the points above 4 px lie 130-170 nm from the surface on average, those below 1 px
// 16-35 nm. Relative to the median, so that a narrow-baseline series (four views over 11
// degrees, every sigma large) keeps all but its own worst points.
void DropUndeterminedPoints(double factor, MeasurementMatrix& current, std::vector<int>& columns,
                            const std::vector<Eigen::Matrix3d>& rotations,
                            const std::vector<double>& scales,
                            const std::vector<Eigen::Vector2d>& translations, Reconstruction& rec) {
  if (factor <= 0 || rec.points.size() < 10) return;
  const std::vector<double> sigma = PositionSigmas(rec, current);
  DropPointsAbove(sigma, factor,
                  "whose position sigma exceeds " + std::to_string(factor) + " x the median",
                  current, columns, rotations, scales, translations, rec);
}

// After the scaled-orthographic BA: the optional perspective refinement, then metres.
void FinishReconstruction(const ReconstructionOptions& options, Reconstruction& rec) {
  rec.scaled_orthographic_rms_px = rec.rms_px;
  StageClock clock;
  if (options.camera == CameraChoice::kPerspective) {
    // The affine depth reversal is invisible to the scaled-orthographic cameras but not to
    // perspective ones: refine from both solutions and keep the one that fits better (a
    // start on the wrong side converges to a worse local minimum, measured 0.53 against
    // 0.44 px on the 100x specimen tilt series).
    Reconstruction mirrored = rec;
    MirrorDepth(mirrored);
    if (!RefinePerspective(rec.observations, options, rec)) {
      rec.ok = false;
      return;
    }
    bool mirrored_ok = false;
    try {
      mirrored_ok = RefinePerspective(mirrored.observations, options, mirrored);
    } catch (const InvalidArgument& e) {  // a point behind a camera: that start is invalid
      LogInfo(std::string("perspective refinement from the mirrored start skipped: ") +
              WithoutLocation(e.what()));
    }
    if (mirrored_ok && mirrored.rms_px < rec.rms_px) rec = std::move(mirrored);
    rec.stage_times.push_back({"perspective bundle adjustment", clock.Lap()});
  }
  const double unit_m = options.pixel_size_m;
  rec.units = unit_m > 0 ? "m" : "px";
  rec.world_unit_m = unit_m;
  if (unit_m > 0) {
    for (ReconstructedPoint& point : rec.points) point.position *= unit_m;
    for (ReconstructedFrame& frame : rec.frames) {
      frame.scale /= unit_m;
      frame.translation *= unit_m;
    }
  }
  if (unit_m <= 0) {
    rec.message = "no pixel size known: positions are in pixels at the mean magnification";
  }
}

// Everything up to the scaled-orthographic BA, in pixel units; ok when it got that far.
Reconstruction ReconstructAffine(const MeasurementMatrix& data, const ReconstructionOptions& options) {
  CheckMeasurementMatrix(data, true);
  Reconstruction rec;
  rec.missing_fraction = data.MissingFraction();
  rec.tracks = data.Cols();
  const int frames = data.Frames();
  if (frames < 3) {
    rec.message = "needs at least 3 frames, got " + std::to_string(frames);
    return rec;
  }
  std::vector<int> columns;
  for (int p = 0; p < data.Cols(); ++p) {
    if (data.w.col(p).sum() >= 2 * options.min_point_frames) columns.push_back(p);
  }
  MeasurementMatrix current = KeepColumns(data, columns);
  if (const std::string sparse = SparseFrames(current, options.min_frame_points); !sparse.empty()) {
    rec.message = "too few tracked points in frame(s) " + sparse;
    return rec;
  }

  FactorizationOptions factor_options = options.factorization;
  factor_options.rank = 4;
  factor_options.affine = true;
  // Every fit but the last only decides which observations exceed a threshold of pixels: a
  // relative cost decrease of 1e-6 moves the errors by ~1e-6 of their size, so those fits stop
  // there and only the last one runs to options.factorization.tolerance.
  FactorizationOptions coarse_options = factor_options;
  coarse_options.tolerance = std::max(factor_options.tolerance, kOutlierRoundTolerance);
  StageClock clock;
  LogInfo("factorization: " + std::to_string(frames) + " frames, " +
          std::to_string(current.Cols()) + " tracks, " +
          std::to_string(static_cast<int>(100 * current.MissingFraction() + 0.5)) + "% missing");
  FactorizationResult fact = Factorize(
      current, options.outlier_thresholds_px.empty() ? factor_options : coarse_options);
  if (!std::isfinite(fact.rms)) {
    rec.message = "factorization failed: " + fact.message;
    return rec;
  }

  rec.stage_times.push_back({"factorization", clock.Lap()});
  LogInfo("factorization: start rms " + std::to_string(fact.start_rms) + " px -> " +
          std::to_string(fact.rms) + " px, " + std::to_string(fact.iterations) +
          " LM iterations in " + std::to_string(rec.stage_times.back().seconds) + " s");
  // Sec. 5.3: shrinking reprojection threshold, refit from the previous cameras.
  bool fit_is_coarse = !options.outlier_thresholds_px.empty();
  for (std::size_t k = 0; k < options.outlier_thresholds_px.size(); ++k) {
    const double threshold = options.outlier_thresholds_px[k];
    const bool last = k + 1 == options.outlier_thresholds_px.size();
    OutlierRound round;
    round.threshold_px = threshold;
    for (int p = 0; p < current.Cols(); ++p) {
      for (int f = 0; f < frames; ++f) {
        if (current.w(2 * f, p) != 0 &&
            ObservationError(current, fact.a, fact.b, f, p) > threshold) {
          current.w(2 * f, p) = current.w(2 * f + 1, p) = 0;
          current.m(2 * f, p) = current.m(2 * f + 1, p) = 0;
          ++round.observations_removed;
        }
      }
    }
    std::vector<int> keep, kept_columns;
    for (int p = 0; p < current.Cols(); ++p) {
      if (current.w.col(p).sum() >= 2 * options.min_point_frames) {
        keep.push_back(p);
        kept_columns.push_back(columns[p]);
      } else {
        ++round.points_removed;
      }
    }
    if (round.observations_removed > 0 || (last && fit_is_coarse)) {
      KeepColumnsInPlace(current, keep);
      columns = std::move(kept_columns);
      if (const std::string sparse = SparseFrames(current, options.min_frame_points);
          !sparse.empty()) {
        rec.message = "after the " + std::to_string(threshold) +
                      " px outlier round, too few points in frame(s) " + sparse;
        return rec;
      }
      fact = RefineFactorization(current, fact.a, last ? factor_options : coarse_options);
      fit_is_coarse = !last;
    }
    round.rms_px = fact.rms;
    rec.rounds.push_back(round);
    LogInfo("outlier round " + std::to_string(threshold) + " px: removed " +
            std::to_string(round.observations_removed) + " observations, " +
            std::to_string(round.points_removed) + " points; rms " + std::to_string(fact.rms) +
            " px (" + std::to_string(fact.iterations) + " LM iterations)");
  }
  rec.affine_rms_px = fact.rms;
  rec.stage_times.push_back({"outlier loop", clock.Lap()});

  const MetricUpgradeResult upgrade = MetricUpgrade(fact.a, fact.b);
  if (!upgrade.ok) {
    rec.message = "metric upgrade failed: " + upgrade.message;
    return rec;
  }
  rec.orthonormality_rms = upgrade.orthonormality_rms;
  std::vector<Eigen::Matrix3d> rotations = upgrade.camera_from_world;
  std::vector<double> scales = upgrade.scales;
  std::vector<Eigen::Vector2d> translations = upgrade.translations;
  if (options.metric_refinement_iterations > 0) {
    // The alternation is block coordinate descent: its first steps remove most of the error of
    // the upgrade, later ones creep (on the 100-frame bench series alternations 20 to 191
    // bought the last 0.03% of the cost). Bundle adjustment minimises the same error jointly, with
    // second-order steps, so with it the alternation stops early and leaves the rest to BA.
    const double tolerance =
        options.bundle_adjustment ? kMetricToleranceBeforeBa : kMetricToleranceAlone;
    int iterations = 0;
    const double cost = RefineMetricCameras(current, rotations, scales, translations,
                                            options.metric_refinement_iterations, tolerance,
                                            &iterations);
    long observed = 0;
    for (int p = 0; p < current.Cols(); ++p) observed += static_cast<long>(current.w.col(p).sum());
    const double rms = std::sqrt(cost / static_cast<double>(std::max(1L, observed / 2)));
    LogInfo("metric refinement: rms " + std::to_string(rms) + " px in " +
            std::to_string(iterations) + " alternations");
  }
  rec.stage_times.push_back({"metric upgrade + refinement", clock.Lap()});
  FillAffine(current, columns, rotations, scales, translations, rec);
  DropFarPoints(current, columns, rotations, scales, translations, rec);
  if (options.bundle_adjustment) {
    BundleAdjustAffine(current, options, rec);
    rec.stage_times.push_back({"bundle adjustment", clock.Lap()});
  }
  rec.point_columns = columns;
  rec.observations = std::move(current);
  rec.ok = true;
  return rec;
}

// After track completion: start from the cameras of `previous`, triangulate every completed
// track, drop observations beyond the last outlier threshold (sec. 5.3's final 1 px) and
// points left with too few frames, bundle adjust, then filter and triangulate once more with
// the adjusted cameras. Keeps the earlier stages' statistics of `previous`.
Reconstruction RefitWithCameras(const MeasurementMatrix& data, const Reconstruction& previous,
                                const ReconstructionOptions& options, double surface_factor = 0,
                                double sigma_factor = 0) {
  const int frames = data.Frames();
  std::vector<Eigen::Matrix3d> rotations(frames);
  std::vector<double> scales(frames);
  std::vector<Eigen::Vector2d> translations(frames);
  const auto take_cameras = [&](const Reconstruction& r) {
    for (int f = 0; f < frames; ++f) {
      rotations[f] = r.frames[f].camera_from_world;
      scales[f] = r.frames[f].scale;
      translations[f] = r.frames[f].translation_px;
    }
  };
  take_cameras(previous);
  Reconstruction rec;
  rec.rounds = previous.rounds;
  rec.affine_rms_px = previous.affine_rms_px;
  rec.orthonormality_rms = previous.orthonormality_rms;
  rec.missing_fraction = data.MissingFraction();
  const double threshold = options.outlier_thresholds_px.empty()
                               ? std::numeric_limits<double>::infinity()
                               : options.outlier_thresholds_px.back();
  MeasurementMatrix current = data;
  std::vector<int> columns(data.Cols());
  for (int p = 0; p < data.Cols(); ++p) columns[p] = p;
  for (int pass = 0; pass < 2; ++pass) {
    const Eigen::MatrixXd a = MetricCameras(rotations, scales, translations);
    const Eigen::MatrixXd errors = ObservationErrors(current, a, SolveStructure(current, a, true));
    std::vector<int> keep, kept_columns;
    for (int p = 0; p < current.Cols(); ++p) {
      for (int f = 0; f < frames; ++f) {
        if (current.w(2 * f, p) != 0 && errors(f, p) > threshold) {
          current.w(2 * f, p) = current.w(2 * f + 1, p) = 0;
          current.m(2 * f, p) = current.m(2 * f + 1, p) = 0;
        }
      }
      if (current.w.col(p).sum() >= 2 * options.min_point_frames) {
        keep.push_back(p);
        kept_columns.push_back(columns[p]);
      }
    }
    current = KeepColumns(current, keep);
    columns = std::move(kept_columns);
    FillAffine(current, columns, rotations, scales, translations, rec);
    DropFarPoints(current, columns, rotations, scales, translations, rec);
    DropDuplicatePoints(current, columns, rotations, scales, translations, rec);
    DropOffSurfacePoints(surface_factor, options.refinement.surface_neighbours, current, columns,
                         rotations, scales, translations, rec);
    DropUndeterminedPoints(sigma_factor, current, columns, rotations, scales, translations, rec);
    if (pass == 1 || !options.bundle_adjustment) break;
    BundleAdjustAffine(current, options, rec);
    take_cameras(rec);
  }
  rec.observations = std::move(current);
  rec.ok = true;
  return rec;
}

// The observations of every point of rec that survived the filters: tracks[column] restricted
// to the frames where rec.observations keeps it.
std::vector<Track> KeptTracks(const Reconstruction& rec, const std::vector<Track>& tracks) {
  std::vector<Track> kept(rec.points.size());
  for (std::size_t k = 0; k < rec.points.size(); ++k) {
    for (const Observation& o : tracks[rec.point_columns[k]].observations) {
      if (rec.observations.w(2 * o.frame, static_cast<int>(k)) != 0) kept[k].observations.push_back(o);
    }
  }
  return kept;
}

double MeanTrackLength(const Reconstruction& rec) {
  double sum = 0;
  for (const ReconstructedPoint& p : rec.points) sum += p.track_length;
  return rec.points.empty() ? 0.0 : sum / rec.points.size();
}

}  // namespace

Reconstruction ReconstructFromMeasurements(const MeasurementMatrix& data,
                                           const ReconstructionOptions& options) {
  SEMVIS_CHECK(options.Check(), "ReconstructFromMeasurements: invalid ReconstructionOptions");
  Reconstruction rec = ReconstructAffine(data, options);
  if (rec.ok) FinishReconstruction(options, rec);
  return rec;
}

Reconstruction Reconstruct(const std::vector<ImageU8>& images,
                           const ReconstructionOptions& options) {
  SEMVIS_CHECK(options.Check(), "Reconstruct: invalid ReconstructionOptions");
  SEMVIS_CHECK(images.size() >= 3, "Reconstruct: needs at least 3 images, got " << images.size());
  for (std::size_t i = 0; i < images.size(); ++i) {
    SEMVIS_CHECK(!images[i].empty(), "Reconstruct: image " << i << " is empty");
    SEMVIS_CHECK(images[i].width() == images[0].width() && images[i].height() == images[0].height(),
                 "Reconstruct: image " << i << " is " << images[i].width() << "x"
                                       << images[i].height() << ", image 0 is " << images[0].width()
                                       << "x" << images[0].height());
  }
  const int n = static_cast<int>(images.size());
  StageClock clock;
  std::vector<StageTime> front_times;
  std::vector<FrameFeatures> features = DetectSeriesFeatures(images, options.features);
  std::vector<int> counts(n);
  for (int i = 0; i < n; ++i) counts[i] = features[i].size();
  front_times.push_back({"features", clock.Lap()});
  MatchOptions match_options = options.matching;
  match_options.model = options.camera == CameraChoice::kParallel ? TwoViewModel::kAffine
                                                                  : TwoViewModel::kPerspective;
  std::vector<PairMatches> pairs = MatchSeries(features, match_options);
  // A full turn (nanohelix, 360 degrees) brings the last frames back to the first: matching
  // them closes the loop, so the drift of a chain of short tracks cannot accumulate. Pairs
  // that do not overlap (a tilt series) fail the filters and are dropped like any other.
  if (options.match_wraparound && n > 2 * match_options.window) {
    for (int i = n - match_options.window; i < n; ++i) {
      for (int j = 0; j + n - i <= match_options.window; ++j) {
        PairMatches pair = MatchPair(features[i], features[j], match_options);
        pair.frame_a = i;
        pair.frame_b = j;
        if (!pair.ok) pair.matches.clear();
        pairs.push_back(std::move(pair));
      }
    }
  }
  front_times.push_back({"matching", clock.Lap()});

  // Largest set of frames connected by usable pairs.
  UnionFind connected(n);
  for (const PairMatches& pair : pairs) {
    if (pair.ok) connected.Union(pair.frame_a, pair.frame_b);
  }
  int best_root = 0;
  for (int i = 0; i < n; ++i) {
    if (connected.SetSize(i) > connected.SetSize(best_root)) best_root = connected.Find(i);
  }
  best_root = connected.Find(best_root);
  std::vector<int> local_of(n, -1), image_of;
  std::vector<int> left_out;
  for (int i = 0; i < n; ++i) {
    if (connected.Find(i) == best_root) {
      local_of[i] = static_cast<int>(image_of.size());
      image_of.push_back(i);
    } else {
      left_out.push_back(i);
    }
  }
  Reconstruction rec;
  const auto keep_stats = [&](Reconstruction& r) {
    r.keypoints_per_frame = counts;
    r.pairs = pairs;
    for (PairMatches& pair : r.pairs) pair.matches.clear();
    r.left_out_frames = left_out;
  };
  if (image_of.size() < 3) {
    std::ostringstream msg;
    msg << "the series does not overlap: the largest set of images connected by matches has "
        << image_of.size() << " image(s), at least 3 are needed";
    rec.message = msg.str();
    rec.no_overlap = true;
    keep_stats(rec);
    return rec;
  }
  std::vector<FrameFeatures> used;
  std::vector<int> used_counts;
  for (int i : image_of) {
    used.push_back(std::move(features[i]));
    used_counts.push_back(counts[i]);
  }
  std::vector<PairMatches> used_pairs;
  for (const PairMatches& pair : pairs) {
    if (!pair.ok || local_of[pair.frame_a] < 0 || local_of[pair.frame_b] < 0) continue;
    PairMatches local = pair;
    local.frame_a = local_of[pair.frame_a];
    local.frame_b = local_of[pair.frame_b];
    used_pairs.push_back(std::move(local));
  }
  const TrackSet tracks = BuildTracks(used_counts, used_pairs, options.tracks);
  const MeasurementMatrix data = BuildMeasurementMatrix(tracks.tracks, used);
  front_times.push_back({"tracks", clock.Lap()});
  LogInfo("tracks: " + std::to_string(tracks.tracks.size()) + " (" +
          std::to_string(tracks.rejected_conflicting) + " rejected: two keypoints in one frame)");

  ReconstructionOptions back_options = options;
  back_options.image_width = images[0].width();
  back_options.image_height = images[0].height();
  rec = ReconstructAffine(data, back_options);
  std::vector<Track> final_tracks = tracks.tracks;  // column c of rec's data is final_tracks[c]
  // One more bundle adjustment, after the last refinement round (or the last completion round
  // without refinement): the rounds before it move and add observations and re-triangulate
  // with the cameras of the first BA. On the 100 x 3.6 degree series at 1024 px a BA in each
  // refit cost 3-5 s and changed the worst rotation by under 0.005 degree.
  ReconstructionOptions no_ba_options = back_options;
  no_ba_options.bundle_adjustment = false;
  for (int round = 0; rec.ok && round < options.completion.rounds; ++round) {
    StageClock round_clock;
    const TrackCompletionResult completed =
        CompleteTracks(rec, KeptTracks(rec, final_tracks), used, options.completion);
    Reconstruction next =
        RefitWithCameras(BuildMeasurementMatrix(completed.tracks, used), rec,
                         round + 1 == options.completion.rounds && options.refinement.rounds == 0
                             ? back_options
                             : no_ba_options);
    next.stage_times = rec.stage_times;
    next.stage_times.push_back({"track completion " + std::to_string(round + 1), round_clock.Lap()});
    LogInfo("track completion " + std::to_string(round + 1) + ": " +
            std::to_string(completed.observations_added) + " observations added, " +
            std::to_string(completed.points_merged) + " points merged; " +
            std::to_string(next.points.size()) + " points, mean track " +
            std::to_string(MeanTrackLength(next)) + " frames, rms " + std::to_string(next.rms_px) +
            " px");
    rec = std::move(next);
    final_tracks = completed.tracks;
  }
  std::vector<const ImageU8*> used_images;
  for (int i : image_of) used_images.push_back(&images[i]);
  const ObservationRefinementOptions& ro = options.refinement;
  for (int round = 0; rec.ok && round < ro.rounds; ++round) {
    StageClock round_clock;
    const ObservationRefinementResult refined =
        RefineObservations(rec, used_images, ro);
    const double match_s = round_clock.Lap();
    Reconstruction next =
        RefitWithCameras(refined.observations, rec,
                         round + 1 == ro.rounds ? back_options : no_ba_options,
                         ro.surface_outlier_factor,
                         round + 1 == ro.rounds ? ro.point_sigma_factor : 0.0);
    // next's columns index rec's points; map them back to the tracks.
    for (int& column : next.point_columns) column = rec.point_columns[column];
    next.stage_times = rec.stage_times;
    const double refit_s = round_clock.Lap();
    next.stage_times.push_back({"observation refinement " + std::to_string(round + 1),
                                match_s + refit_s});
    LogInfo("observation refinement " + std::to_string(round + 1) + ": " +
            std::to_string(refined.refined) + " observations moved (mean " +
            std::to_string(refined.mean_shift_px) + " px), not confirmed " +
            std::to_string(refined.rejected_ncc) + " (correlation) + " +
            std::to_string(refined.rejected_shift) + " (shift) + " +
            std::to_string(refined.rejected_geometry) + " (geometry), " +
            std::to_string(refined.unconfirmed_tracks) + " tracks with none confirmed (" +
            (refined.unconfirmed_dropped ? "dropped" : "kept") + "), " +
            std::to_string(refined.dropped) + " observations dropped, " +
            std::to_string(refined.added) + " added; " +
            std::to_string(next.points.size()) + " points, rms " + std::to_string(next.rms_px) +
            " px; matching " + std::to_string(match_s) + " s, refit " + std::to_string(refit_s) +
            " s");
    rec = std::move(next);
  }
  if (rec.ok) FinishReconstruction(back_options, rec);
  rec.stage_times.insert(rec.stage_times.begin(), front_times.begin(), front_times.end());
  keep_stats(rec);
  rec.tracks = static_cast<int>(tracks.tracks.size());
  rec.tracks_rejected_conflicting = tracks.rejected_conflicting;
  for (ReconstructedFrame& frame : rec.frames) frame.image_index = image_of[frame.image_index];
  for (std::size_t k = 0; k < rec.points.size(); ++k) {
    const Track& track = final_tracks[rec.point_columns[k]];
    double sum = 0;
    for (const Observation& o : track.observations) {
      const Eigen::Vector2d& xy = used[o.frame].keypoints[o.keypoint].xy;
      const ImageU8& image = images[image_of[o.frame]];
      const int u = std::clamp(static_cast<int>(std::lround(xy.x())), 0, image.width() - 1);
      const int v = std::clamp(static_cast<int>(std::lround(xy.y())), 0, image.height() - 1);
      sum += image(u, v);
    }
    const auto grey = static_cast<std::uint8_t>(std::lround(sum / track.observations.size()));
    rec.points[k].colour = Rgb8{grey, grey, grey};
  }
  if (!left_out.empty()) {
    std::ostringstream msg;
    msg << "images left out (not connected to the largest overlapping part):";
    for (int i : left_out) msg << " " << i;
    LogWarning(msg.str());
    rec.message = rec.message.empty() ? msg.str() : msg.str() + "; " + rec.message;
  }
  return rec;
}

SurfaceMeshResult MeshReconstruction(const Reconstruction& reconstruction,
                                     const SurfaceMeshOptions& options) {
  std::vector<Eigen::Vector3d> positions;
  for (const ReconstructedPoint& p : reconstruction.points) positions.push_back(p.position);
  SurfaceMeshResult mesh;
  try {
    mesh = ReconstructSurfaceMesh(
        positions, TowardViewerDirections(reconstruction, reconstruction.observations), options);
  } catch (const InvalidArgument& e) {
    mesh.message = WithoutLocation(e.what());
  } catch (const RuntimeError& e) {
    mesh.message = WithoutLocation(e.what());
  }
  if (!mesh.ok) LogWarning("no mesh: " + mesh.message);
  return mesh;
}

namespace {

// The same mirror as MirrorDepth on the mesh: z negated, winding reversed (still outward).
void MirrorMeshDepth(TriangleMesh& mesh) {
  for (Eigen::Vector3d& v : mesh.vertices) v.z() = -v.z();
  for (Eigen::Vector3i& t : mesh.triangles) std::swap(t[1], t[2]);
}

std::string Percent(double fraction) {
  return std::to_string(static_cast<int>(std::lround(100 * fraction))) + "%";
}

}  // namespace

DepthOrder ResolveDepthReversal(Reconstruction& reconstruction, TriangleMesh& mesh,
                                int image_width, int image_height) {
  if (reconstruction.camera_model == "perspective") return {};
  DepthOrder order = CheckDepthOrder(mesh, reconstruction, &reconstruction.observations,
                                     image_width, image_height);
  if (order.tested == 0) return order;
  // Both orders are tested (mirroring is a sign change, exact both ways), so that an undecided
  // case is reported rather than kept silently; the mirror is kept when fewer than half the
  // points lie in front of the first.
  MirrorDepth(reconstruction);
  MirrorMeshDepth(mesh);
  DepthOrder mirrored = CheckDepthOrder(mesh, reconstruction, &reconstruction.observations,
                                        image_width, image_height);
  if (order.Fraction() < 0.5) {
    LogInfo("depth reversal (affine Necker ambiguity) resolved by occlusion: " +
            Percent(order.Fraction()) + " -> " + Percent(mirrored.Fraction()) +
            " of the observed points on the surface nearest their camera");
    mirrored.mirror_fraction = order.Fraction();
    order = mirrored;
  } else {
    MirrorDepth(reconstruction);
    MirrorMeshDepth(mesh);
    order.mirror_fraction = mirrored.Fraction();
  }
  if (order.Fraction() < 0.5) {
    LogWarning("neither depth order puts most observed points in front: the depth order is "
               "uncertain");
  } else if (!order.Decided()) {
    LogWarning("the depth order is not determined by occlusion (" + Percent(order.Fraction()) +
               " and " + Percent(order.mirror_fraction) +
               " of the observed points in front for the two orders): on a nearly flat specimen "
               "the relief may come out inverted; check the sign of a known feature");
  }
  return order;
}

}  // namespace semvis
