#include "semvis/track/tracker.h"

#include <algorithm>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>

#include "semvis/core/check.h"
#include "semvis/track/pose_solver.h"
#include "semvis/track/smoothing.h"

namespace semvis {
namespace {

constexpr double kCountsToUnit = 1.0 / 65535.0;
// Coarse to fine: a body has been acquired (the weak-direction prior applies again) once its
// search is fine and an update moves no sample more than this.
constexpr double kAcquiredMotionPx = 0.1;

SE3 Embed(const SE2& q, double z) {
  const double c = std::cos(q.angle()), s = std::sin(q.angle());
  Eigen::Matrix3d r;
  r << c, -s, 0, s, c, 0, 0, 0, 1;
  return SE3(SO3::FromMatrix(r), Eigen::Vector3d(q.translation().x(), q.translation().y(), z));
}

// Minimises sum w (J a - d)^2 + (c + a)^T P (c + a) over the update a, where c is the current
// offset from the prior centre (the pose at the start of the image) and P the Tikhonov prior of
// TrackerOptions::weak_direction_prior. `metric` (SPD) measures an update as the squared motion
// it causes on the body (translations in m, rotations times the body radius), so that of two
// motions the image cannot tell apart the prior keeps the smaller physical one (a shift, not
// a tilt). P is diagonal in the eigenbasis of J^T W J relative to `metric` (A v = e G v).
// Returns false when no row carries weight.
template <int N>
bool SolveWithPrior(const NormalEquations<N>& ne, const Eigen::Matrix<double, N, N>& metric,
                    const Eigen::Matrix<double, N, 1>& offset, double tau,
                    Eigen::Matrix<double, N, 1>* alpha, SolveSummary* summary) {
  if (tau <= 0.0) return Solve<N>(ne, alpha, summary);
  if (ne.rows == 0 || ne.weight_sum <= 0.0) return false;
  using Vec = Eigen::Matrix<double, N, 1>;
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::Matrix<double, N, N>> eig(ne.jtwj, metric);
  if (eig.info() != Eigen::Success) return Solve<N>(ne, alpha, summary);
  const Vec& e = eig.eigenvalues();  // ascending; V^T G V = I, V^T A V = diag(e)
  const auto& v = eig.eigenvectors();
  const double e_max = e(N - 1);
  if (!(e_max > 0.0)) return false;
  const Vec g = v.transpose() * ne.jtwd;
  const Vec q = v.transpose() * (metric * offset);  // offset = V q
  const double mu = tau * e_max;
  Vec y;
  int rank = 0;
  for (int k = 0; k < N; ++k) {
    const double ek = std::max(0.0, e(k));
    const double r = ek / mu;
    const double lambda = mu / (1.0 + r * r);
    y(k) = (g(k) - lambda * q(k)) / (ek + lambda);
    if (ek > 1e-9 * e_max) ++rank;
  }
  *alpha = v * y;
  if (summary) {
    summary->rank = rank;
    const double rtwr = ne.dtwd - 2.0 * alpha->dot(ne.jtwd) + alpha->dot(ne.jtwj * *alpha);
    summary->weighted_residual_variance = std::max(0.0, rtwr) / ne.weight_sum;
  }
  return rank > 0;
}

// diag(1, 1, 1, r^2, r^2, r^2): a twist's squared motion on a body of radius r.
Eigen::Matrix<double, 6, 6> BodyMetric(double radius_m) {
  const double r2 = std::max(radius_m, 1e-12) * std::max(radius_m, 1e-12);
  Eigen::Matrix<double, 6, 1> d;
  d << 1, 1, 1, r2, r2, r2;
  return d.asDiagonal();
}

}  // namespace

const char* TrackStatusName(TrackStatus status) {
  return status == TrackStatus::kOk ? "ok" : "lost";
}

bool LossOptions::Check() const {
  return min_samples >= 1 && std::isfinite(found_contrast) && found_contrast > 0 &&
         min_found_fraction >= 0 && min_found_fraction < 1 && collapse_ratio > 0 &&
         collapse_ratio < 1 && max_rms_px > 0 && rms_jump_ratio > 1 && max_motion_px > 0;
}

bool TrackerOptions::Check() const {
  return max_iterations >= 1 && min_iterations >= 1 && min_iterations <= max_iterations &&
         convergence_px > 0 && std::isfinite(weak_direction_prior) && weak_direction_prior >= 0 &&
         weak_direction_prior < 1 && std::isfinite(smoothing_sigma_px) && smoothing_sigma_px >= 0 &&
         smoothing_sigma_px <= 10 &&
         (coarse_half_length_px == 0 || (coarse_half_length_px >= search.half_length_px &&
                                         coarse_half_length_px <= EdgeSearchOptions::kMaxHalfLength)) &&
         search.Check() && weights.Check() && sampling.Check() &&
         edge_classes.Check() && loss.Check();
}

bool TrackResult::AllOk() const {
  return std::all_of(bodies.begin(), bodies.end(),
                     [](const BodyTrackResult& b) { return b.status == TrackStatus::kOk; });
}

Tracker::Tracker(const Camera& camera, std::vector<EdgeModel> models,
                 std::vector<SE3> initial_camera_from_model, const TrackerOptions& options)
    : camera_(camera), options_(options), models_(std::move(models)),
      poses_(std::move(initial_camera_from_model)) {
  SEMVIS_CHECK(CheckCamera(camera_), "invalid camera");
  SEMVIS_CHECK(options_.Check(), "invalid tracker options");
  SEMVIS_CHECK(!models_.empty(), "no model to track");
  SEMVIS_CHECK(models_.size() == poses_.size(),
               models_.size() << " models but " << poses_.size() << " initial poses");
  SEMVIS_CHECK(!options_.se2 || IsParallel(camera_),
               "SE(2) tracking needs a parallel camera (sec. 4.5)");
  state_.resize(models_.size());
  for (std::size_t b = 0; b < models_.size(); ++b) {
    const SE3& h = poses_[b];
    SEMVIS_CHECK(h.matrix().allFinite(), "initial pose of body " << b << " is not finite");
    BodyState& s = state_[b];
    s.last_good = h;
    s.search_half_length = InitialHalfLength();
    s.acquiring = options_.coarse_half_length_px > 0;
    if (options_.se2) {
      s.planar = SE2(std::atan2(h.rotation()(1, 0), h.rotation()(0, 0)), h.translation().head<2>());
      s.plane_z = h.translation().z();
      s.tilt = Embed(s.planar, s.plane_z).Inverse() * h;
      s.planar_good = s.planar;
    }
  }
  // Fix the per-body spacing for the target count, then insist that every body is in view.
  spacing_.assign(models_.size(), options_.sampling.spacing_px);
  const int passes = options_.sampling.target_samples_per_body > 0 ? 3 : 1;
  for (int pass = 0; pass < passes; ++pass) {
    SampleVisibleEdges(camera_, models_, poses_, options_.sampling, &spacing_, &samples_);
  }
  std::vector<int> count(models_.size(), 0);
  for (const EdgeSample& s : samples_) ++count[s.body];
  for (std::size_t b = 0; b < models_.size(); ++b) {
    SEMVIS_CHECK(count[b] > 0, "body " << b
                                       << ": the model does not project into the image at its "
                                          "initial pose (no visible edge samples)");
  }
  kernel_ = GaussianKernel(options_.smoothing_sigma_px);
}

int Tracker::InitialHalfLength() const {
  return options_.coarse_half_length_px > 0 ? options_.coarse_half_length_px
                                            : options_.search.half_length_px;
}

void Tracker::ResetPose(int body, const SE3& camera_from_model) {
  SEMVIS_CHECK(body >= 0 && body < static_cast<int>(models_.size()), "no body " << body);
  SEMVIS_CHECK(camera_from_model.matrix().allFinite(), "pose is not finite");
  Restore(body, camera_from_model);
  BodyState& s = state_[body];
  s.search_half_length = InitialHalfLength();  // a new start: coarse to fine again
  s.acquiring = options_.coarse_half_length_px > 0;
  s.last_image_good = s.consecutive_good = false;
}

void Tracker::Restore(int body, const SE3& camera_from_model) {
  poses_[body] = camera_from_model;
  BodyState& s = state_[body];
  s.last_good = camera_from_model;
  if (options_.se2) {
    const SE3 plane = camera_from_model * s.tilt.Inverse();
    s.planar = SE2(std::atan2(plane.rotation()(1, 0), plane.rotation()(0, 0)),
                   plane.translation().head<2>());
    s.planar_good = s.planar;
  }
}

void Tracker::Predict(double time_s) {
  double ratio = 1.0;
  if (time_s != kNoTime && last_time_s_ != kNoTime && time_before_s_ != kNoTime &&
      last_time_s_ > time_before_s_) {
    ratio = std::clamp((time_s - last_time_s_) / (last_time_s_ - time_before_s_), 0.0, 4.0);
  }
  for (std::size_t b = 0; b < state_.size(); ++b) {
    BodyState& s = state_[b];
    if (!s.consecutive_good || !s.last_image_good) continue;
    if (options_.se2) {
      const Eigen::Vector3d step = (s.planar_before.Inverse() * s.planar_good).Log();
      s.planar = s.planar_good * SE2::Exp(ratio * step);
      poses_[b] = PoseFromPlanar(static_cast<int>(b));
    } else {
      const SE3::Tangent step = (s.good_before.Inverse() * s.last_good).Log();
      poses_[b] = s.last_good * SE3::Exp(ratio * step);
    }
  }
}

void Tracker::Smooth(const ImageView<std::uint16_t>& image) {
  SmoothCounts(image, kernel_, static_cast<float>(kCountsToUnit), &row_scratch_, &scratch_image_,
               &smoothed_);
}

SE3 Tracker::PoseFromPlanar(int body) const {
  const BodyState& s = state_[body];
  return Embed(s.planar, s.plane_z) * s.tilt;
}

Eigen::Vector2d Tracker::ProjectCentre(int body, const SE3& pose) const {
  return Project(camera_, pose * models_[body].centre_in_model);
}

// One Gauss-Newton step for every body; returns the largest predicted sample motion (px).
double Tracker::Iterate(BodyTrackResult* results, bool last) {
  SampleVisibleEdges(camera_, models_, poses_, options_.sampling, &spacing_, &samples_);
  const std::size_t n = samples_.size();
  observations_.resize(n);
  weights_.assign(n, 0.0);
  rows_.resize(n);
  const ImageView<float> image = smoothed_.view();
  EdgeSearchOptions search = options_.search;
  for (std::size_t i = 0; i < n; ++i) {
    const EdgeSample& s = samples_[i];
    search.half_length_px = state_[s.body].search_half_length;
    // A coarse line holds several edges: take the nearest strong one (the smaller motion is
    // the likelier), not the strongest, which may belong to another part of the body.
    search.selection = search.half_length_px > options_.search.half_length_px
                           ? EdgeSelection::kNearestAboveThreshold
                           : options_.search.selection;
    observations_[i] = SearchAlongNormal(image, s.pixel, s.normal, search);
    Eigen::Matrix<double, 1, 6> row = Eigen::Matrix<double, 1, 6>::Zero();
    if (options_.se2) {
      const BodyState& st = state_[s.body];
      const Eigen::Vector3d y = st.tilt * s.p_in_model;
      Eigen::Matrix<double, 2, 3> j = Eigen::Matrix<double, 2, 3>::Zero();
      ProjectPlanar(std::get<ParallelCamera>(camera_), st.planar, y.head<2>(), &j);
      row.head<3>() = s.normal.transpose() * j;
    } else {
      Eigen::Matrix<double, 2, 6> j = Eigen::Matrix<double, 2, 6>::Zero();
      ProjectModelPoint(camera_, poses_[s.body], s.p_in_model, &j);
      row = s.normal.transpose() * j;  // eq. 4.9
    }
    rows_[i] = row;
  }

  double max_motion_px = 0.0;
  // Samples are grouped by body (SampleVisibleEdges emits them body by body).
  std::size_t begin = 0;
  for (int b = 0; b < static_cast<int>(models_.size()); ++b) {
    std::size_t end = begin;
    while (end < n && samples_[end].body == b) ++end;
    BodyTrackResult& r = results[b];
    r.samples = static_cast<int>(end - begin);
    const std::span<const EdgeObservation> obs(observations_.data() + begin, end - begin);
    const std::span<double> w(weights_.data() + begin, end - begin);
    const WeightStats stats = ComputeWeights(obs, options_.weights, w, &weight_scratch_);
    r.used = stats.used;
    ++r.iterations;
    if (stats.used == 0) {
      begin = end;
      continue;
    }
    const int dof = options_.se2 ? 3 : 6;
    // No prior toward the start pose while acquiring from a far start (coarse to fine).
    const double tau = state_[b].acquiring ? 0.0 : options_.weak_direction_prior;
    NormalEquations<6> ne6;
    NormalEquations<3> ne3;
    for (std::size_t i = begin; i < end; ++i) {
      if (weights_[i] <= 0) continue;
      if (dof == 3) {
        ne3.Add(rows_[i].head<3>(), observations_[i].distance_px, weights_[i]);
      } else {
        ne6.Add(rows_[i], observations_[i].distance_px, weights_[i]);
      }
    }
    SolveSummary summary;
    Eigen::Matrix<double, 6, 1> alpha = Eigen::Matrix<double, 6, 1>::Zero();
    bool solved = false;
    Eigen::MatrixXd inv;
    int m = 0;
    if (dof == 3) {
      Eigen::Vector3d a3;
      const Eigen::Vector3d offset = (anchor_planar_[b].Inverse() * state_[b].planar).Log();
      const double radius = std::max(models_[b].radius_m, 1e-12);
      const Eigen::Matrix3d metric = Eigen::Vector3d(1, 1, radius * radius).asDiagonal();
      solved = SolveWithPrior<3>(ne3, metric, offset, tau, &a3, &summary);
      if (solved) alpha.head<3>() = a3;
      if (last) inv = PseudoInverse<3>(ne3.jtwj);
      m = ne3.rows;
    } else if (options_.optical_axis_constraint || IsParallel(camera_)) {
      // Eq. 4.22: alpha = N beta with N spanning the null space of c Ad(H).
      const Eigen::Matrix<double, 1, 6> c = poses_[b].Adjoint().row(2);
      Eigen::JacobiSVD<Eigen::Matrix<double, 1, 6>> svd(c, Eigen::ComputeFullV);
      const Eigen::Matrix<double, 6, 5> null = svd.matrixV().rightCols<5>();
      NormalEquations<5> ne5;
      ne5.jtwj = null.transpose() * ne6.jtwj * null;
      ne5.jtwd = null.transpose() * ne6.jtwd;
      ne5.dtwd = ne6.dtwd;
      ne5.weight_sum = ne6.weight_sum;
      ne5.rows = ne6.rows;
      Eigen::Matrix<double, 5, 1> beta;
      const Eigen::Matrix<double, 5, 1> offset =
          null.transpose() * (anchor_[b].Inverse() * poses_[b]).Log();
      const Eigen::Matrix<double, 5, 5> metric = null.transpose() * BodyMetric(models_[b].radius_m) * null;
      solved = SolveWithPrior<5>(ne5, metric, offset, tau, &beta, &summary);
      if (solved) alpha = null * beta;
      if (last) inv = null * PseudoInverse<5>(ne5.jtwj) * null.transpose();
      m = ne6.rows;
    } else {
      const SE3::Tangent offset = (anchor_[b].Inverse() * poses_[b]).Log();
      solved = SolveWithPrior<6>(ne6, BodyMetric(models_[b].radius_m), offset,
                                 tau, &alpha, &summary);
      if (last) inv = PseudoInverse<6>(ne6.jtwj);
      m = ne6.rows;
    }
    if (solved) {
      if (dof == 3) {
        state_[b].planar = state_[b].planar * SE2::Exp(alpha.head<3>());
        poses_[b] = PoseFromPlanar(b);
      } else {
        poses_[b] = poses_[b] * SE3::Exp(alpha);  // eq. 4.12
      }
      double body_motion_px = 0.0;
      for (std::size_t i = begin; i < end; ++i) {
        body_motion_px = std::max(body_motion_px, std::abs(rows_[i].dot(alpha)));
      }
      max_motion_px = std::max(max_motion_px, body_motion_px);
      // Coarse to fine: shrink the search to three times the motion just made, never below
      // the fine length and never growing back.
      int& half_length = state_[b].search_half_length;
      const double wanted = std::ceil(3.0 * body_motion_px);
      if (wanted < half_length) {
        half_length = std::max(options_.search.half_length_px, static_cast<int>(wanted));
      }
      if (state_[b].acquiring && half_length == options_.search.half_length_px &&
          body_motion_px < kAcquiredMotionPx) {
        state_[b].acquiring = false;
      }
    }
    r.rms_px = std::sqrt(summary.weighted_residual_variance);
    if (last && solved) {
      // sigma^2 (J^T W J)^-1 with sigma^2 = r^T W r / (m - p), the weights' scale cancels.
      const double rtwr = summary.weighted_residual_variance * (dof == 3 ? ne3.weight_sum : ne6.weight_sum);
      const int free = dof == 6 && (options_.optical_axis_constraint || IsParallel(camera_)) ? 5 : dof;
      const double sigma2 = m > free ? rtwr / (m - free) : 0.0;
      r.covariance = sigma2 * inv;
    }
    begin = end;
  }
  return max_motion_px;
}

void Tracker::Finish(std::vector<BodyTrackResult>* results) {
  std::size_t begin = 0;
  for (int b = 0; b < static_cast<int>(models_.size()); ++b) {
    std::size_t end = begin;
    while (end < samples_.size() && samples_[end].body == b) ++end;
    BodyTrackResult& r = (*results)[b];
    BodyState& s = state_[b];
    int found = 0;
    for (std::size_t i = begin; i < end; ++i) {
      const EdgeObservation& o = observations_[i];
      if (o.found && o.strength >= options_.loss.found_contrast * o.background) ++found;
    }
    r.found_fraction = r.samples > 0 ? static_cast<double>(found) / r.samples : 0.0;
    // Against the pose the image started from (the last good pose, or its prediction).
    const double motion_px =
        (ProjectCentre(b, poses_[b]) - ProjectCentre(b, anchor_[b])).norm();

    const LossOptions& loss = options_.loss;
    const bool history = s.good_frames >= 3;
    char reason[160] = "";
    if (r.samples < loss.min_samples) {
      std::snprintf(reason, sizeof(reason), "only %d visible edge samples (left the field of view?)", r.samples);
    } else if (r.found_fraction < loss.min_found_fraction ||
               (history && r.found_fraction < loss.collapse_ratio * s.recent_found_fraction)) {
      std::snprintf(reason, sizeof(reason), "only %.0f%% of samples found an edge (occluded?)",
                    100.0 * r.found_fraction);
    } else if (r.rms_px > loss.max_rms_px ||
               (history && r.rms_px > 1.0 && r.rms_px > loss.rms_jump_ratio * s.recent_rms_px)) {
      std::snprintf(reason, sizeof(reason), "residual RMS jumped to %.2f px", r.rms_px);
    } else if (!poses_[b].matrix().allFinite() || motion_px > loss.max_motion_px) {
      std::snprintf(reason, sizeof(reason), "implausible motion of %.1f px between images", motion_px);
    }
    if (reason[0] != '\0') {
      r.status = TrackStatus::kLost;
      r.reason = reason;
      Restore(b, s.last_good);
      s.last_image_good = s.consecutive_good = false;
    } else {
      r.status = TrackStatus::kOk;
      s.consecutive_good = s.last_image_good;
      s.good_before = s.last_good;
      s.planar_before = s.planar_good;
      s.last_good = poses_[b];
      s.planar_good = s.planar;
      s.last_image_good = true;
      const double a = s.good_frames == 0 ? 1.0 : 0.3;  // exponential memory of good frames
      s.recent_found_fraction = (1 - a) * s.recent_found_fraction + a * r.found_fraction;
      s.recent_rms_px = (1 - a) * s.recent_rms_px + a * r.rms_px;
      ++s.good_frames;
    }
    r.camera_from_model = poses_[b];
    begin = end;
  }
}

TrackResult Tracker::Track(const ImageView<std::uint16_t>& image, double time_s) {
  SEMVIS_CHECK(!image.empty(), "empty image");
  SEMVIS_CHECK(image.width() == Width(camera_) && image.height() == Height(camera_),
               "image is " << image.width() << "x" << image.height() << " but the camera is "
                           << Width(camera_) << "x" << Height(camera_));
  SEMVIS_CHECK(time_s == kNoTime || std::isfinite(time_s), "image time is not finite");
  Smooth(image);
  if (options_.motion_prediction) Predict(time_s);
  time_before_s_ = last_time_s_;
  last_time_s_ = time_s;
  anchor_ = poses_;
  anchor_planar_.resize(state_.size());
  for (std::size_t b = 0; b < state_.size(); ++b) anchor_planar_[b] = state_[b].planar;
  TrackResult result;
  result.bodies.resize(models_.size());
  for (int it = 0; it < options_.max_iterations; ++it) {
    const bool last = it + 1 == options_.max_iterations;
    const double motion = Iterate(result.bodies.data(), last);
    if (!last && it + 1 >= options_.min_iterations && motion < options_.convergence_px) {
      // Converged: one more pass at the final pose gives the residuals and covariance there.
      Iterate(result.bodies.data(), true);
      break;
    }
  }
  Finish(&result.bodies);
  return result;
}

}  // namespace semvis
