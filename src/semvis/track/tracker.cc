#include "semvis/track/tracker.h"

#include <algorithm>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "semvis/core/check.h"
#include "semvis/track/constrained_lsq.h"
#include "semvis/track/pose_solver.h"
#include "semvis/track/leverage.h"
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

}  // namespace

// Fixed-capacity workspace of the coupled solve (no allocation per iteration).
using GroupMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxCoupledUnknowns, kMaxCoupledUnknowns>;
using GroupVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxCoupledUnknowns, 1>;

struct Tracker::GroupWorkspace {
  GroupMatrix h, z, reduced, cov_u;
  GroupVector g, offset, scale, gr, qr, lambda, y, u, x, inverse_e;
  ConstraintRows rows;
  ConstraintMatrix equality_u;
  Eigen::JacobiSVD<ConstraintMatrix> svd;
  Eigen::SelfAdjointEigenSolver<GroupMatrix> eigen;
  Eigen::MatrixXd qp_h, qp_c, qp_e;
  Eigen::VectorXd qp_g, qp_b, qp_eb, qp_x;
  ConstrainedLsqSolver qp;
};

namespace {

// With inequality rows (eq. 4.30): the reduced problem with the prior, min 0.5 y^T (A + P) y -
// (g_r - P q)^T y subject to C S Z V y <= c, by the active-set solver (constrained_lsq.h).
void SolveInequalities(const GroupMatrix& z, const GroupVector& scale, int free, Tracker::GroupWorkspace* workspace) {
  Tracker::GroupWorkspace& w = *workspace;
  const auto& e = w.eigen.eigenvalues();
  const auto& v = w.eigen.eigenvectors();
  w.qp_h = (e + w.lambda).asDiagonal();
  w.qp_g = w.gr - w.lambda.cwiseProduct(w.qr);
  w.qp_c = w.rows.inequality * scale.asDiagonal() * z * v;
  w.qp_b = w.rows.bound;
  w.qp_e.resize(0, free);
  w.qp_eb.resize(0);
  const ConstrainedLsqProblem problem{w.qp_h, w.qp_g, w.qp_e, w.qp_eb, w.qp_c, w.qp_b};
  w.qp_x.resize(free);
  const ConstrainedLsqResult result = w.qp.Solve(problem, w.qp_x);
  if (result.status == LsqStatus::kOk || result.status == LsqStatus::kIterationLimit) {
    w.y = w.qp_x;
  } else {
    w.y.setZero(free);  // infeasible at this pose (checked at construction): stay put
  }
}


}  // namespace


const char* TrackStatusName(TrackStatus status) {
  switch (status) {
    case TrackStatus::kOk: return "ok";
    case TrackStatus::kLost: return "lost";
    case TrackStatus::kUnscanned: return "unscanned";
  }
  return "?";
}

bool LossOptions::Check() const {
  return min_samples >= 1 && std::isfinite(found_contrast) && found_contrast > 0 &&
         min_found_fraction >= 0 && min_found_fraction < 1 && collapse_ratio > 0 &&
         collapse_ratio < 1 && std::isfinite(max_rms_px) && max_rms_px >= 0 && rms_jump_ratio > 1 && max_motion_px > 0;
}

bool TrackerOptions::Check() const {
  return max_iterations >= 1 && min_iterations >= 1 && min_iterations <= max_iterations &&
         convergence_px > 0 && std::isfinite(convergence_sigma) && convergence_sigma >= 0 &&
         std::isfinite(velocity_gate_sigma) && velocity_gate_sigma >= 0 &&
         std::isfinite(weak_direction_sigma_px) && weak_direction_sigma_px >= 0 &&
         std::isfinite(weak_direction_relative_info) && weak_direction_relative_info > 0 &&
         weak_direction_relative_info <= 1 &&
         std::isfinite(smoothing_sigma_px) && smoothing_sigma_px >= 0 &&
         smoothing_sigma_px <= 10 &&
         (coarse_half_length_px == 0 || (coarse_half_length_px >= search.half_length_px &&
                                         coarse_half_length_px <= EdgeSearchOptions::kMaxHalfLength)) &&
         search.Check() && edge_profile.Check() && weights.Check() && sampling.Check() &&
         edge_classes.Check() && loss.Check();
}

bool TrackResult::AllOk() const {
  return std::all_of(bodies.begin(), bodies.end(),
                     [](const BodyTrackResult& b) { return b.status == TrackStatus::kOk; });
}

Tracker::~Tracker() = default;
Tracker::Tracker(Tracker&&) noexcept = default;
Tracker& Tracker::operator=(Tracker&&) noexcept = default;

Tracker::Tracker(const Camera& camera, std::vector<EdgeModel> models,
                 std::vector<SE3> initial_camera_from_model, const TrackerOptions& options,
                 const ConstraintSet& constraints)
    : camera_(camera), options_(options), models_(std::move(models)),
      poses_(std::move(initial_camera_from_model)), constraints_(constraints),
      work_(std::make_unique<GroupWorkspace>()) {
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
  CheckConstraints();
}

// Groups, buffers, and the constraints at the initial poses: each group must keep a degree of
// freedom, and its inequalities must admit a step (x = 0 satisfies every homogeneous row).
void Tracker::CheckConstraints() {
  const int bodies = static_cast<int>(models_.size());
  constraints_.Check(bodies, options_.se2);
  groups_ = CoupledGroups(constraints_, bodies);
  normal_.resize(bodies);
  body_range_.resize(bodies);
  planar_poses_.resize(bodies);
  for (int b = 0; b < bodies; ++b) planar_poses_[b] = state_[b].planar;
  GroupWorkspace& w = *work_;
  w.qp.Reserve(kMaxCoupledUnknowns, 0, kMaxConstraintRows);
  const int dof = options_.se2 ? 3 : 6;
  for (const std::vector<int>& group : groups_) {
    BuildConstraintRows(constraints_, group, options_.se2,
                        options_.optical_axis_constraint || IsParallel(camera_), poses_, planar_poses_,
                        &w.rows);
    const int size = dof * static_cast<int>(group.size());
    int rank = 0;
    if (w.rows.equality.rows() > 0) {
      w.svd.compute(w.rows.equality, Eigen::ComputeFullV);
      const auto& sv = w.svd.singularValues();
      for (int i = 0; i < sv.size(); ++i) rank += sv(i) > 1e-9 * sv(0);
    }
    SEMVIS_CHECK(rank < size, "the constraints leave no degree of freedom to body " << group.front()
                                  << (group.size() > 1 ? " and the bodies linked to it" : ""));
    if (w.rows.inequality.rows() == 0) continue;
    const Eigen::MatrixXd h = Eigen::MatrixXd::Identity(size, size);
    const Eigen::VectorXd g = Eigen::VectorXd::Zero(size);
    const Eigen::MatrixXd e = w.rows.equality;
    const Eigen::MatrixXd c = w.rows.inequality;
    const Eigen::VectorXd zero_e = Eigen::VectorXd::Zero(e.rows());
    const Eigen::VectorXd bound = w.rows.bound;
    Eigen::VectorXd x(size);
    const ConstrainedLsqResult result = w.qp.Solve({h, g, e, zero_e, c, bound}, x);
    SEMVIS_CHECK(result.status != LsqStatus::kInfeasible,
                 "the inequality constraints on body " << group.front() << " contradict each other ("
                                                       << result.reason << ")");
  }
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
      s.planar = s.planar_good * SE2::Exp(ratio * s.step.head<3>());
      poses_[b] = PoseFromPlanar(static_cast<int>(b));
    } else {
      poses_[b] = s.last_good * SE3::Exp(ratio * s.step);
    }
  }
}

// The step between the last two good poses, less its components that its own noise explains
// (TrackerOptions::velocity_gate_sigma). The metric is pixels of motion on the body, as for the
// weak-direction prior, so that translations and rotations compare.
Eigen::Matrix<double, 6, 1> Tracker::GatedStep(int body) const {
  using Vector6 = Eigen::Matrix<double, 6, 1>;
  using Matrix6 = Eigen::Matrix<double, 6, 6>;
  const BodyState& s = state_[body];
  Vector6 raw = Vector6::Zero();
  if (options_.se2) {
    raw.head<3>() = (s.planar_before.Inverse() * s.planar_good).Log();
  } else {
    raw = (s.good_before.Inverse() * s.last_good).Log();
  }
  if (options_.velocity_gate_sigma <= 0 || !raw.allFinite()) return raw;
  const double pixel = std::max(PixelSizeAt(body), 1e-15);
  const double radius_px = std::max(models_[body].radius_m, 1e-12) / pixel;
  Vector6 metric = Vector6::Constant(1.0 / pixel);  // u = metric .* twist, px on the body
  if (options_.se2) {
    metric(2) = radius_px;
  } else {
    metric.tail<3>().setConstant(radius_px);
  }
  const Matrix6 cov = metric.asDiagonal() * (s.cov_good + s.cov_before) * metric.asDiagonal();
  if (!cov.allFinite()) return raw;
  const Eigen::SelfAdjointEigenSolver<Matrix6> eigen(cov);  // fixed size: no allocation
  const Matrix6& basis = eigen.eigenvectors();
  Vector6 c = basis.transpose() * metric.cwiseProduct(raw);
  // The long baseline: from the oldest pose of the run of consecutive good images.
  const bool has_long = s.run_length >= 3;
  Vector6 c_long = Vector6::Zero();
  Matrix6 cov_long = Matrix6::Zero();
  if (has_long) {
    Vector6 raw_long = Vector6::Zero();
    if (options_.se2) {
      raw_long.head<3>() = (s.run_planar[0].Inverse() * s.planar_good).Log();
    } else {
      raw_long = (s.run_pose[0].Inverse() * s.last_good).Log();
    }
    c_long = basis.transpose() * metric.cwiseProduct(raw_long);
    cov_long = basis.transpose() * metric.asDiagonal() * (s.cov_good + s.run_cov[0]) * metric.asDiagonal() * basis;
  }
  const double gate = options_.velocity_gate_sigma;
  for (int k = 0; k < 6; ++k) {
    const double sigma = std::sqrt(std::max(eigen.eigenvalues()(k), 0.0));
    if (std::abs(c(k)) > gate * sigma) continue;
    const double sigma_long = std::sqrt(std::max(cov_long(k, k), 0.0));
    const bool persistent = has_long && c(k) * c_long(k) > 0 && std::abs(c_long(k)) > gate * sigma_long;
    if (!persistent) c(k) = 0.0;
  }
  return (basis * c).cwiseQuotient(metric);
}

// Appends the new good pose to the run of consecutive good images (restarted when the image
// before was not good).
void Tracker::PushRun(BodyState* s) {
  if (!s->consecutive_good) s->run_length = 0;
  if (s->run_length == BodyState::kRun) {
    std::rotate(s->run_pose.begin(), s->run_pose.begin() + 1, s->run_pose.end());
    std::rotate(s->run_planar.begin(), s->run_planar.begin() + 1, s->run_planar.end());
    std::rotate(s->run_cov.begin(), s->run_cov.begin() + 1, s->run_cov.end());
    --s->run_length;
  }
  s->run_pose[s->run_length] = s->last_good;
  s->run_planar[s->run_length] = s->planar_good;
  s->run_cov[s->run_length] = s->cov_good;
  ++s->run_length;
}

Eigen::Vector2d Tracker::PredictedCentreMotionPx(int body, double dt_s) const {
  SEMVIS_CHECK(body >= 0 && body < static_cast<int>(models_.size()), "no body " << body);
  const BodyState& s = state_[body];
  if (!s.consecutive_good || !s.last_image_good || !(s.step_dt_s > 0) || !std::isfinite(dt_s)) {
    return Eigen::Vector2d::Zero();
  }
  const double ratio = dt_s / s.step_dt_s;
  SE3 moved;
  if (options_.se2) {
    moved = Embed(s.planar_good * SE2::Exp(ratio * s.step.head<3>()), s.plane_z) * s.tilt;
  } else {
    moved = s.last_good * SE3::Exp(ratio * s.step);
  }
  return ProjectCentre(body, moved) - ProjectCentre(body, s.last_good);
}

void Tracker::Smooth(const ImageView<std::uint16_t>& image) {
  // On a partial scan only the scanned spans are read (LineScanned), so only they are smoothed.
  if (!mask_.empty()) {
    SmoothCountsScanned(image, mask_, kernel_, static_cast<float>(kCountsToUnit), &row_scratch_, &span_scratch_,
                        &scratch_image_, &smoothed_);
    return;
  }
  SmoothCounts(image, kernel_, static_cast<float>(kCountsToUnit), &row_scratch_, &scratch_image_,
               &smoothed_);
}

Tracker::FreeBasis Tracker::FreeDirections(int body) const {
  if (options_.se2) return Eigen::Matrix<double, 6, 6>::Identity().leftCols<3>();
  if (options_.optical_axis_constraint || IsParallel(camera_)) {
    // Eq. 4.22: the null space of c Ad(H), c = [0 0 1 0 0 0].
    const Eigen::Matrix<double, 1, 6> c = poses_[body].Adjoint().row(2);
    Eigen::JacobiSVD<Eigen::Matrix<double, 1, 6>> svd(c, Eigen::ComputeFullV);
    return svd.matrixV().rightCols<5>();
  }
  return Eigen::Matrix<double, 6, 6>::Identity();
}

SE3 Tracker::PoseFromPlanar(int body) const {
  const BodyState& s = state_[body];
  return Embed(s.planar, s.plane_z) * s.tilt;
}

Eigen::Vector2d Tracker::ProjectCentre(int body, const SE3& pose) const {
  return Project(camera_, pose * models_[body].centre_in_model);
}

// The SEM edge-profile offsets (edge_search.h): the profile of each model edge is a property of
// the microscope and the body, so it is fitted once, on the first image's samples, and every
// later search moves its located edge by its edge's offset.
void Tracker::CorrectEdgeProfiles(const ImageView<float>& image) {
  if (!edge_profile_.calibrated()) {
    std::vector<int> edges_per_body;
    for (const EdgeModel& m : models_) edges_per_body.push_back(static_cast<int>(m.edges.size()));
    edge_profile_.Reset(edges_per_body, options_.edge_profile);
    for (std::size_t i = 0; i < samples_.size(); ++i) {
      if (scanned_[i]) edge_profile_.Add(image, samples_[i], observations_[i]);
    }
    edge_profile_.Fit();
  }
  for (std::size_t i = 0; i < samples_.size(); ++i) {
    if (observations_[i].found) observations_[i].distance_px += edge_profile_.Offset(samples_[i]);
  }
}

// One Gauss-Newton step for every body; returns the largest predicted sample motion (px).
double Tracker::Iterate(BodyTrackResult* results, bool last) {
  SampleVisibleEdges(camera_, models_, poses_, options_.sampling, &spacing_, &samples_);
  const std::size_t n = samples_.size();
  observations_.resize(n);
  weights_.assign(n, 0.0);
  rows_.resize(n);
  scanned_.resize(n);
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
    // Scan-time compensation: the sample's row was scanned at row_times_[v], not at the pose's
    // time; to first order the model point was then j (dt xi) away, xi the body's velocity.
    const BodyState& st = state_[s.body];
    double dt = 0.0;
    if (st.velocity_known) {
      const int v = std::clamp(static_cast<int>(std::lround(s.pixel.y())), 0, static_cast<int>(row_times_.size()) - 1);
      if (std::isfinite(row_times_[v])) dt = row_times_[v] - pose_time_s_;
    }
    Eigen::Matrix<double, 1, 6> row = Eigen::Matrix<double, 1, 6>::Zero();
    Eigen::Vector2d shift = Eigen::Vector2d::Zero();
    if (options_.se2) {
      const Eigen::Vector3d y = st.tilt * s.p_in_model;
      Eigen::Matrix<double, 2, 3> j = Eigen::Matrix<double, 2, 3>::Zero();
      ProjectPlanar(std::get<ParallelCamera>(camera_), st.planar, y.head<2>(), &j);
      row.head<3>() = s.normal.transpose() * j;
      if (dt != 0.0) shift = j * (dt * st.velocity.head<3>());
    } else {
      Eigen::Matrix<double, 2, 6> j = Eigen::Matrix<double, 2, 6>::Zero();
      ProjectModelPoint(camera_, poses_[s.body], s.p_in_model, &j);
      row = s.normal.transpose() * j;  // eq. 4.9
      if (dt != 0.0) shift = j * (dt * st.velocity);
    }
    if (mask_.empty() || LineScanned(s.pixel + shift, s.normal, search.half_length_px)) {
      observations_[i] = SearchAlongNormal(image, s.pixel + shift, s.normal, search);
      scanned_[i] = 1;
    } else {
      observations_[i] = EdgeObservation{};  // not found, weight 0, not counted as searched
      scanned_[i] = 0;
    }
    rows_[i] = row;
  }
  if (options_.edge_profile.enabled) CorrectEdgeProfiles(image);

  // Per body: residual-free weights, leverage in the body's free directions, then the robust
  // weights (leverage-protected) and the body's normal equations.
  std::size_t begin = 0;
  leverage_.resize(n);
  for (int b = 0; b < static_cast<int>(models_.size()); ++b) {
    std::size_t end = begin;
    while (end < n && samples_[end].body == b) ++end;
    BodyTrackResult& r = results[b];
    r.samples = 0;
    for (std::size_t i = begin; i < end; ++i) r.samples += scanned_[i];
    r.unscanned = static_cast<int>(end - begin) - r.samples;
    body_range_[b] = {begin, end};
    const std::span<const EdgeObservation> obs(observations_.data() + begin, end - begin);
    const std::span<double> w(weights_.data() + begin, end - begin);
    const std::span<double> h(leverage_.data() + begin, end - begin);
    // Leverage of each sample in the directions the body may move (sec. 4.6), judged with the
    // residual-free weights, protects the samples that alone pin a direction from rejection.
    EdgeWeights(obs, options_.weights, w, &weight_scratch_);
    const int rank = leverage_qr_.Compute(std::span<const JacobianRow>(rows_.data() + begin, end - begin),
                                          w, FreeDirections(b), h);
    const WeightStats stats = ComputeWeights(obs, options_.weights, w, &weight_scratch_, h, rank);
    r.used = stats.used;
    r.protected_samples = stats.protected_from_rejection;
    ++r.iterations;
    NormalEquations<6>& ne = normal_[b];
    ne.Clear();
    for (std::size_t i = begin; i < end; ++i) {
      if (weights_[i] > 0) ne.Add(rows_[i], observations_[i].distance_px, weights_[i]);
    }
    begin = end;
  }
  for (std::size_t b = 0; b < state_.size(); ++b) planar_poses_[b] = state_[b].planar;
  double max_motion_px = 0.0;
  step_sigma_ = 0.0;
  for (const std::vector<int>& group : groups_) {
    max_motion_px = std::max(max_motion_px, SolveGroup(group, results, last));
  }
  return max_motion_px;
}

// On a partial scan (regions of interest) a search line counts only when it lies in scanned
// pixels with room for the smoothing kernel: the unscanned pixels are 0, and the step to them
// at a region's border would be taken for an edge. Checked every 2 px along the line extended
// by the margin at both ends, and at the margin to either side of it.
bool Tracker::LineScanned(const Eigen::Vector2d& pixel, const Eigen::Vector2d& normal, int half_length) const {
  const double margin = std::ceil(3.0 * options_.smoothing_sigma_px) + 2.0;
  const double reach = half_length + 1 + margin;
  const Eigen::Vector2d across(-normal.y(), normal.x());
  auto scanned = [&](const Eigen::Vector2d& p) {
    const int u = static_cast<int>(std::floor(p.x())), v = static_cast<int>(std::floor(p.y()));
    return u >= 0 && v >= 0 && u < mask_.width() && v < mask_.height() && mask_(u, v) != 0;
  };
  for (double k = -reach; k <= reach + 1e-9; k += 2.0) {
    const Eigen::Vector2d p = pixel + k * normal;
    if (!scanned(p) || !scanned(p + margin * across) || !scanned(p - margin * across)) return false;
  }
  return scanned(pixel + reach * normal) && scanned(pixel - reach * normal);
}

double Tracker::PixelSizeAt(int body) const {
  if (const auto* parallel = std::get_if<ParallelCamera>(&camera_)) return 1.0 / parallel->k;
  const double z = (poses_[body] * models_[body].centre_in_model).z();
  return std::abs(z) / std::get<PerspectiveCamera>(camera_).fu;
}

// The coupled bodies' update x = [alpha_1; ...] (eq. 4.23) minimises sum w (J x - d)^2 plus the
// weak-direction prior, subject to the constraint rows (eq. 4.15). Work in u = S^-1 x, S the
// diagonal metric's inverse square root, so that a unit of u is one pixel of motion on the body
// (rotations times the body's radius): the null space, ranks and the prior then compare like
// with like. Returns the largest predicted sample motion of the group (px).
double Tracker::SolveGroup(const std::vector<int>& group, BodyTrackResult* results, bool last) {
  GroupWorkspace& w = *work_;
  const int dof = options_.se2 ? 3 : 6;
  const int size = dof * static_cast<int>(group.size());
  GroupMatrix& hu = w.h;
  GroupVector& gu = w.g;
  GroupVector& offset = w.offset;
  GroupVector& scale = w.scale;
  hu.setZero(size, size);
  gu.setZero(size);
  offset.setZero(size);
  scale.setOnes(size);
  double dtwd = 0.0, weight_sum = 0.0;
  int m = 0;
  bool acquiring = false;
  for (std::size_t k = 0; k < group.size(); ++k) {
    const int b = group[k], c = dof * static_cast<int>(k);
    const NormalEquations<6>& ne = normal_[b];
    const double pixel = std::max(PixelSizeAt(b), 1e-15);
    const double radius_px = std::max(models_[b].radius_m, 1e-12) / pixel;
    for (int i = 0; i < dof; ++i) {
      const bool rotation = options_.se2 ? i == 2 : i >= 3;
      scale(c + i) = rotation ? 1.0 / radius_px : pixel;  // x = S u
    }
    if (options_.se2) {
      offset.segment(c, 3) = (anchor_planar_[b].Inverse() * state_[b].planar).Log();
    } else {
      offset.segment(c, 6) = (anchor_[b].Inverse() * poses_[b]).Log();
    }
    hu.block(c, c, dof, dof) = ne.jtwj.topLeftCorner(dof, dof);
    gu.segment(c, dof) = ne.jtwd.head(dof);
    dtwd += ne.dtwd;
    weight_sum += ne.weight_sum;
    m += ne.rows;
    acquiring = acquiring || state_[b].acquiring;
  }
  if (weight_sum <= 0.0) return 0.0;
  hu = scale.asDiagonal() * hu * scale.asDiagonal();
  gu = scale.asDiagonal() * gu;
  offset = offset.cwiseQuotient(scale);

  // Z: orthonormal basis of the null space of the equality rows, in u.
  BuildConstraintRows(constraints_, group, options_.se2,
                      options_.optical_axis_constraint || IsParallel(camera_), poses_,
                      planar_poses_, &w.rows);
  GroupMatrix& z = w.z;
  if (w.rows.equality.rows() == 0) {
    z.setIdentity(size, size);
  } else {
    w.equality_u = w.rows.equality * scale.asDiagonal();
    w.svd.compute(w.equality_u, Eigen::ComputeFullV);
    const auto& sv = w.svd.singularValues();
    int rank = 0;
    for (int i = 0; i < sv.size(); ++i) rank += sv(i) > 1e-9 * sv(0);
    z = w.svd.matrixV().rightCols(size - rank);
  }
  const int free = static_cast<int>(z.cols());
  if (free == 0) return 0.0;

  // Reduced problem A y = g_r in the eigenbasis of A (unit metric: a unit of y is one pixel).
  w.reduced = z.transpose() * hu * z;
  w.eigen.compute(w.reduced);
  const auto& e = w.eigen.eigenvalues();  // ascending
  const auto& v = w.eigen.eigenvectors();
  const double e_max = e(free - 1);
  if (!(e_max > 0.0)) return 0.0;
  w.gr = v.transpose() * (z.transpose() * gu);
  w.qr = v.transpose() * (z.transpose() * offset);
  int rank = 0;
  double explained = 0.0;
  for (int k = 0; k < free; ++k) {
    if (e(k) > 1e-12 * e_max) {
      ++rank;
      explained += w.gr(k) * w.gr(k) / e(k);
    }
  }
  // Weak-direction prior (TrackerOptions::weak_direction_sigma_px, _relative_info): a direction
  // whose standard deviation from the data, sigma_k = sqrt(s2 / e_k) px, exceeds sigma_p AND
  // whose information is a small fraction of the best direction's gets a Gaussian prior of width
  // sigma_p toward the image's start pose. The weight s2 / sigma_p^2 is ramped in by
  // r^4 / (1 + r^4), r = sigma_k / sigma_p, and by 1 / (1 + rho^2), rho = e_k / (kappa e_max),
  // so well-determined directions keep no bias: on a real 3D scene with cluttered edges every
  // direction may have sigma_k of a few px (noise), yet none is degenerate (e_k / e_max ~ 1e-2),
  // while a flat plate seen frontally has out-of-plane directions at 1e-5 to 1e-7.
  const double sigma_p = acquiring ? 0.0 : options_.weak_direction_sigma_px;
  const double s2 = m > rank ? std::max(0.0, dtwd - explained) / (m - rank) : 0.0;
  w.lambda.setZero(free);
  int prior_directions = 0;
  if (sigma_p > 0.0 && s2 > 0.0) {
    const double full = s2 / (sigma_p * sigma_p);
    for (int k = 0; k < free; ++k) {
      const double ek = std::max(0.0, e(k));
      const double r2 = ek > 0.0 ? full / ek : INFINITY;
      const double ramp = std::isinf(r2) ? 1.0 : r2 * r2 / (1.0 + r2 * r2);
      const double rho = ek / (options_.weak_direction_relative_info * e_max);
      w.lambda(k) = full * ramp / (1.0 + rho * rho);
      if (w.lambda(k) > ek) ++prior_directions;
    }
  }
  w.y.setZero(free);
  for (int k = 0; k < free; ++k) {
    const double denominator = std::max(0.0, e(k)) + w.lambda(k);
    if (denominator > 1e-12 * e_max) w.y(k) = (w.gr(k) - w.lambda(k) * w.qr(k)) / denominator;
  }
  if (w.rows.inequality.rows() > 0) SolveInequalities(z, scale, free, &w);
  w.u = z * (v * w.y);
  w.x = scale.asDiagonal() * w.u;

  // Per body: update, residuals, covariance, coarse-to-fine bookkeeping.
  const double rtwr_total = std::max(0.0, dtwd - 2.0 * w.u.dot(gu) + w.u.dot(hu * w.u));
  const double sigma2 = m > rank ? rtwr_total / (m - rank) : 0.0;
  // The step in units of its own standard deviation, sqrt(u^T A u / s^2): once far below one
  // further iterations only move the pose within its noise.
  const double step = w.u.dot(hu * w.u);
  step_sigma_ = std::max(step_sigma_, sigma2 > 0 ? std::sqrt(step / sigma2) : INFINITY);
  if (last) {
    w.inverse_e.setZero(free);
    for (int k = 0; k < free; ++k) {
      if (e(k) > 1e-12 * e_max) w.inverse_e(k) = 1.0 / e(k);
    }
    w.cov_u = z * v * w.inverse_e.asDiagonal() * v.transpose() * z.transpose();
  }
  double max_motion_px = 0.0;
  for (std::size_t k = 0; k < group.size(); ++k) {
    const int b = group[k], c = dof * static_cast<int>(k);
    BodyTrackResult& r = results[b];
    Eigen::Matrix<double, 6, 1> alpha = Eigen::Matrix<double, 6, 1>::Zero();
    alpha.head(dof) = w.x.segment(c, dof);
    const NormalEquations<6>& ne = normal_[b];
    const double rtwr = ne.dtwd - 2.0 * alpha.dot(ne.jtwd) + alpha.dot(ne.jtwj * alpha);
    r.rms_px = ne.weight_sum > 0 ? std::sqrt(std::max(0.0, rtwr) / ne.weight_sum) : 0.0;
    r.prior_directions = prior_directions;
    if (last) {
      r.covariance = sigma2 * scale.segment(c, dof).asDiagonal() * w.cov_u.block(c, c, dof, dof) *
                     scale.segment(c, dof).asDiagonal();
    }
    if (options_.se2) {
      state_[b].planar = state_[b].planar * SE2::Exp(alpha.head<3>());
      poses_[b] = PoseFromPlanar(b);
    } else {
      poses_[b] = poses_[b] * SE3::Exp(alpha);  // eq. 4.12
    }
    double body_motion_px = 0.0;
    for (std::size_t i = body_range_[b].first; i < body_range_[b].second; ++i) {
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
    const bool unscanned = r.samples < loss.min_samples && r.unscanned >= loss.min_samples;
    if (unscanned) {
      std::snprintf(reason, sizeof(reason), "%d of its %d visible edge samples lie outside the scanned regions",
                    r.unscanned, r.unscanned + r.samples);
    } else if (r.samples < loss.min_samples) {
      std::snprintf(reason, sizeof(reason), "only %d visible edge samples (left the field of view?)", r.samples);
    } else if (r.found_fraction < loss.min_found_fraction ||
               (history && r.found_fraction < loss.collapse_ratio * s.recent_found_fraction)) {
      std::snprintf(reason, sizeof(reason), "only %.0f%% of samples found an edge (occluded?)",
                    100.0 * r.found_fraction);
    } else if ((loss.max_rms_px > 0 && r.rms_px > loss.max_rms_px) ||
               (history && r.rms_px > 1.0 && r.rms_px > loss.rms_jump_ratio * s.recent_rms_px)) {
      std::snprintf(reason, sizeof(reason), "residual RMS jumped to %.2f px", r.rms_px);
    } else if (!poses_[b].matrix().allFinite() || motion_px > loss.max_motion_px) {
      std::snprintf(reason, sizeof(reason), "implausible motion of %.1f px between images", motion_px);
    }
    if (reason[0] != '\0') {
      r.status = unscanned ? TrackStatus::kUnscanned : TrackStatus::kLost;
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
      s.cov_before = s.cov_good;
      s.cov_good.setZero();
      const int dof = static_cast<int>(r.covariance.rows());
      if (dof <= 6 && r.covariance.cols() == dof) s.cov_good.topLeftCorner(dof, dof) = r.covariance;
      s.step_dt_s = last_time_s_ != kNoTime && time_before_s_ != kNoTime ? last_time_s_ - time_before_s_ : 0.0;
      PushRun(&s);
      if (s.consecutive_good) s.step = GatedStep(b);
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

// Constant velocity of each body (body frame, per second) from its last two good poses, for the
// scan-time compensation; only with row times and consecutive good images of known times.
void Tracker::EstimateVelocities(double time_s, std::span<const double> row_times_s) {
  const bool timed = options_.scan_compensation && !row_times_s.empty() && time_s != kNoTime &&
                     last_time_s_ != kNoTime && time_before_s_ != kNoTime && last_time_s_ > time_before_s_;
  for (BodyState& s : state_) {
    s.velocity_known = timed && s.consecutive_good && s.last_image_good;
    if (s.velocity_known) s.velocity = s.step / (last_time_s_ - time_before_s_);
  }
  row_times_ = row_times_s;
  pose_time_s_ = time_s;
}

TrackResult Tracker::Track(const ImageView<std::uint16_t>& image, double time_s,
                           std::span<const double> row_times_s, const ImageView<std::uint8_t>& mask) {
  SEMVIS_CHECK(!image.empty(), "empty image");
  SEMVIS_CHECK(image.width() == Width(camera_) && image.height() == Height(camera_),
               "image is " << image.width() << "x" << image.height() << " but the camera is "
                           << Width(camera_) << "x" << Height(camera_));
  SEMVIS_CHECK(time_s == kNoTime || std::isfinite(time_s), "image time is not finite");
  SEMVIS_CHECK(row_times_s.empty() || static_cast<int>(row_times_s.size()) == image.height(),
               row_times_s.size() << " row times for an image of " << image.height() << " rows");
  SEMVIS_CHECK(row_times_s.empty() || time_s != kNoTime, "row times need the image's time");
  SEMVIS_CHECK(mask.empty() || (mask.width() == image.width() && mask.height() == image.height()),
               "the scan mask is " << mask.width() << "x" << mask.height() << " but the image "
                                   << image.width() << "x" << image.height());
  mask_ = mask;
  Smooth(image);
  EstimateVelocities(time_s, row_times_s);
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
    const bool small = motion < options_.convergence_px || step_sigma_ < options_.convergence_sigma;
    if (!last && it + 1 >= options_.min_iterations && small) {
      // Converged: one more pass at the final pose gives the residuals and covariance there.
      Iterate(result.bodies.data(), true);
      break;
    }
  }
  Finish(&result.bodies);
  return result;
}

}  // namespace semvis
