#include "semvis/live/live_session.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>

#include "semvis/core/check.h"

namespace semvis {
namespace {

double WallSeconds() {
  using Clock = std::chrono::steady_clock;
  return std::chrono::duration<double>(Clock::now().time_since_epoch()).count();
}

// The pose's precision where it matters: the RMS over all of the body's visible edge samples
// (scanned or not) of the standard deviation of their normal distance, sqrt(J_i C J_i^T), so a
// direction the image barely sees (depth under a long focal length) counts as little as it
// moves the edges.
double EdgeSigmaPx(const Tracker& tracker, int body, const BodyTrackResult& r) {
  const Eigen::Index n = r.covariance.rows();
  if (n == 0 || r.covariance.cols() != n || !r.covariance.allFinite()) return std::numeric_limits<double>::infinity();
  const std::vector<EdgeSample>& samples = tracker.last_samples();
  const std::vector<JacobianRow>& rows = tracker.last_rows();
  double sum = 0.0;
  int count = 0;
  for (std::size_t i = 0; i < samples.size() && i < rows.size(); ++i) {
    if (samples[i].body != body) continue;
    const Eigen::VectorXd j = rows[i].head(n).transpose();
    sum += j.dot(r.covariance * j);
    ++count;
  }
  return count > 0 ? std::sqrt(std::max(0.0, sum / count)) : std::numeric_limits<double>::infinity();
}

bool AllOk(const std::vector<LivePose>& poses) {
  return std::all_of(poses.begin(), poses.end(),
                     [](const LivePose& p) { return p.result.status == TrackStatus::kOk; });
}

}  // namespace

const char* LiveScanKindName(LiveScanKind kind) {
  switch (kind) {
    case LiveScanKind::kFull: return "full";
    case LiveScanKind::kRoi: return "roi";
    case LiveScanKind::kCoarse: return "coarse";
  }
  return "?";
}

LiveOptions LiveOptions::Default() {
  LiveOptions options;
  options.tracker.motion_prediction = true;
  options.tracker.scan_compensation = true;
  options.planner = RegionPlannerOptions::FromTracker(options.tracker);
  return options;
}

std::string LiveOptions::Problem() const {
  std::ostringstream s;
  auto positive_finite = [](double x) { return x > 0 && std::isfinite(x); };
  if (!(target_hz >= 0) || !std::isfinite(target_hz)) s << "target_hz " << target_hz << " (need >= 0, finite)";
  else if (!positive_finite(duration_s)) s << "duration_s " << duration_s << " (need > 0, finite)";
  else if (!(full_frame_period_s >= 0) || !std::isfinite(full_frame_period_s))
    s << "full_frame_period_s " << full_frame_period_s << " (need >= 0, finite)";
  else if (coarse_step < 1 || coarse_step > 64) s << "coarse_step " << coarse_step << " (need 1-64)";
  else if (!positive_finite(coarse_dwell_s)) s << "coarse_dwell_s " << coarse_dwell_s << " (need > 0)";
  else if (retries < 0 || retries > 100) s << "retries " << retries << " (need 0-100)";
  else if (!(incomplete_sigma_ratio >= 1) || !std::isfinite(incomplete_sigma_ratio))
    s << "incomplete_sigma_ratio " << incomplete_sigma_ratio << " (need >= 1, finite)";
  else if (!tracker.Check()) s << "tracker options are invalid";
  else if (const std::string p = planner.Problem(); !p.empty()) s << "planner: " << p;
  else if (const std::string r = reacquire.Problem(); !r.empty()) s << "reacquire: " << r;
  return s.str();
}

ScanRequest LiveSession::CoarseRequest(const ScanRequest& full_frame, int coarse_step, double dwell_s) {
  ScanRequest coarse = ScanRequest::FullFrame(std::max(1, full_frame.image_width / coarse_step),
                                              std::max(1, full_frame.image_height / coarse_step), dwell_s,
                                              full_frame.step * coarse_step);
  coarse.field_origin_x = full_frame.field_origin_x;
  coarse.field_origin_y = full_frame.field_origin_y;
  return coarse;
}

LiveSession::LiveSession(ScanController& controller, const ScanRequest& full_frame, const Camera& camera,
                         const Camera& coarse_camera, std::vector<EdgeModel> models,
                         std::vector<SE3> initial_camera_from_model, const LiveOptions& options,
                         const ConstraintSet& constraints, TruthFunction truth)
    : controller_(controller),
      full_frame_(full_frame),
      camera_(camera),
      coarse_camera_(coarse_camera),
      options_(options),
      truth_(std::move(truth)),
      tracker_(camera, std::move(models), std::move(initial_camera_from_model), options.tracker, constraints) {
  const std::string problem = options_.Problem();
  SEMVIS_CHECK(problem.empty(), "live options: " << problem);
  SEMVIS_CHECK(full_frame.regions.size() == 1, "the full frame must be one region");
  controller_.CheckRequest(full_frame_);
  coarse_ = CoarseRequest(full_frame_, options_.coarse_step, controller_.QuantizeDwell(options_.coarse_dwell_s));
  controller_.CheckRequest(coarse_);
  const std::size_t n = tracker_.models().size();
  good_s_.assign(n, std::numeric_limits<double>::quiet_NaN());
  lost_.assign(n, 0);
  typical_sigma_px_.assign(n, 0.0);
  last_ok_pose_ = tracker_.poses();
  last_all_ok_poses_ = tracker_.poses();
}

LiveSession::~LiveSession() = default;

void LiveSession::ResetPose(int body, const SE3& camera_from_model) {
  SEMVIS_CHECK(body >= 0 && body < static_cast<int>(lost_.size()),
               "reset: body " << body << " does not exist (" << lost_.size() << " bodies)");
  SEMVIS_CHECK(camera_from_model.matrix().allFinite(), "reset: the pose of body " << body << " is not finite");
  tracker_.ResetPose(body, camera_from_model);
  last_ok_pose_[body] = camera_from_model;
  last_all_ok_poses_[body] = camera_from_model;
  good_s_[body] = std::numeric_limits<double>::quiet_NaN();  // velocity unknown
  // A hand-placed pose is rough: tracked from it, a body 20 px off locked onto other edges and
  // was reported ok (the fine search is +-12 px). Searched for as after a loss instead, the body
  // alone from this pose (the others are where they were), it is found, refined, then tracked.
  std::fill(lost_.begin(), lost_.end(), std::uint8_t{0});
  lost_[body] = 1;
  mode_ = Mode::kSearching;
  retries_ = 0;
  force_full_ = true;
  have_plan_ = false;
}

ScanRequest LiveSession::NextRequest(LiveScanKind* kind) const {
  if (mode_ == Mode::kSearching) {
    *kind = LiveScanKind::kCoarse;
    return coarse_;
  }
  const bool operator_view = options_.full_frame_period_s > 0 &&
                             controller_.now_s() - last_full_s_ >= options_.full_frame_period_s;
  if (options_.roi && have_plan_ && !force_full_ && !operator_view) {
    *kind = LiveScanKind::kRoi;
    return plan_.request;
  }
  *kind = LiveScanKind::kFull;
  return full_frame_;
}

LiveStep LiveSession::Step() {
  LiveStep step;
  LiveFrame& frame = step.frame;
  frame.index = frames_++;
  const ScanRequest request = NextRequest(&frame.kind);
  frame.regions = request.regions;
  frame.target_hz = options_.roi && frame.kind == LiveScanKind::kRoi ? options_.target_hz : 0.0;
  frame.estimated_hz = 1.0 / controller_.EstimateDuration(request);
  frame.start_s = controller_.now_s();
  const ScanResult scan = controller_.Scan(request);
  frame.scan_s = scan.duration_s;
  frame.t_s = scan.MidTime();
  frame.fault = scan.fault;
  const double compute_start = WallSeconds();
  if (frame.kind == LiveScanKind::kFull) last_full_s_ = frame.start_s;
  if (frame.kind == LiveScanKind::kCoarse) {
    SearchScan(scan, &step);
  } else {
    TrackScan(scan, &step);
  }
  frame.compute_s = WallSeconds() - compute_start;
  if (frame.kind == LiveScanKind::kRoi) {  // the recurring cost; a full frame's is larger
    compute_ema_s_ = compute_ema_s_ > 0 ? 0.8 * compute_ema_s_ + 0.2 * frame.compute_s : frame.compute_s;
  }
  if (options_.charge_compute) controller_.WaitUntil(controller_.now_s() + frame.compute_s);
  frame.cycle_s = controller_.now_s() - frame.start_s;
  frame.measured_hz = frame.cycle_s > 0 ? 1.0 / frame.cycle_s : 0.0;
  return step;
}

void LiveSession::TrackScan(const ScanResult& scan, LiveStep* step) {
  LiveFrame& frame = step->frame;
  scan.RowTimes(&row_times_);
  const TrackResult result = tracker_.Track(scan.image.view(), frame.t_s, row_times_, scan.mask.view());
  const int n = static_cast<int>(result.bodies.size());
  // The bodies move as one group (search_together): while one is lost, the others' ok poses are
  // not trusted either. After a 50 um jump a retry found one arm lost and reported the other ok
  // 39 px off, on edges that happened to lie where it had been.
  const bool group_lost = options_.search_together &&
                          std::any_of(result.bodies.begin(), result.bodies.end(),
                                      [](const BodyTrackResult& r) { return r.status == TrackStatus::kLost; });
  bool any_lost = false, any_unscanned = false;
  for (int b = 0; b < n; ++b) {
    LivePose pose;
    pose.body = b;
    pose.result = result.bodies[b];
    if (group_lost && pose.result.status == TrackStatus::kOk) {
      pose.result.status = TrackStatus::kLost;
      pose.result.reason = "a body of its group is lost (search_together)";
      pose.result.camera_from_model = last_ok_pose_[b];
    }
    step->poses.push_back(pose);
    const TrackStatus status = pose.result.status;
    any_lost |= status == TrackStatus::kLost;
    any_unscanned |= status == TrackStatus::kUnscanned;
    lost_[b] = status == TrackStatus::kLost;
    if (status == TrackStatus::kOk && Undetermined(b, scan, &step->poses.back())) any_unscanned = true;
    if (step->poses.back().result.status != TrackStatus::kOk) {
      const BodyTrackResult& r = step->poses.back().result;
      frame.detail += (frame.detail.empty() ? "" : "; ") + std::string("body ") + std::to_string(b) + ": " +
                      (r.reason.empty() ? TrackStatusName(r.status) : r.reason);
      continue;
    }
    last_ok_pose_[b] = pose.result.camera_from_model;
    good_s_[b] = frame.t_s;
  }
  AddTruth(frame.t_s, step);
  if (AllOk(step->poses)) last_all_ok_poses_ = tracker_.poses();
  force_full_ = false;
  if (any_lost) {
    // A body the retry's regions missed (unscanned) is as lost as the others: search it too;
    // with search_together every body is (the bodies move as one group). A lost body restarts
    // from its last ok pose, not from where its failed iterations took it.
    for (int b = 0; b < n; ++b) {
      lost_[b] = options_.search_together || step->poses[b].result.status != TrackStatus::kOk;
      if (step->poses[b].result.status == TrackStatus::kLost) tracker_.ResetPose(b, last_ok_pose_[b]);
    }
    // One retry from the predicted pose first; then the coarse search.
    if (mode_ == Mode::kTracking) retries_ = 0;
    if (retries_ < options_.retries) {
      ++retries_;
      mode_ = Mode::kRetrying;
      frame.event = "lost";
    } else {
      mode_ = Mode::kSearching;
      frame.event = "searching";
    }
    // The retry: regions around where the lost bodies should be, when the loop scans regions
    // (a full frame takes so long at speed that the body has moved on); else a full frame.
    have_plan_ = mode_ == Mode::kRetrying && PlanAtPoses(controller_.now_s() + frame.scan_s);
    force_full_ = !have_plan_;
    return;
  }
  if (mode_ != Mode::kTracking) frame.event = "recovered";
  mode_ = Mode::kTracking;
  retries_ = 0;
  if (any_unscanned) {
    // A partial scan left a body's edges out: measure it again on a full frame.
    frame.event = "rescan";
    force_full_ = true;
    have_plan_ = false;
    return;
  }
  if (options_.roi) PlanNext(scan, step);
}

// On an incomplete scan: is body `body`'s ok pose undetermined? Then it is reported unscanned
// at its last ok pose, and the tracker restarts from there. On complete scans the body's
// typical sigma is followed.
bool LiveSession::Undetermined(int body, const ScanResult& scan, LivePose* pose) {
  const double sigma = EdgeSigmaPx(tracker_, body, pose->result);
  double& typical = typical_sigma_px_[body];
  if (scan.complete) {
    if (std::isfinite(sigma)) typical = typical > 0 ? 0.8 * typical + 0.2 * sigma : sigma;
    return false;
  }
  if (typical > 0 && sigma <= options_.incomplete_sigma_ratio * typical) return false;
  std::ostringstream reason;
  reason << "incomplete scan (" << scan.fault << ") left the pose undetermined: sigma " << sigma
         << " px against " << typical << " px on complete scans";
  pose->result.status = TrackStatus::kUnscanned;
  pose->result.reason = reason.str();
  pose->result.camera_from_model = last_ok_pose_[body];
  tracker_.ResetPose(body, last_ok_pose_[body]);
  return true;
}

// The tracker's own constant velocity (significance-gated, TrackerOptions::velocity_gate_sigma),
// so that a static body's regions do not wander with the noise of two poses.
std::vector<Eigen::Vector2d> LiveSession::PredictedMotionPx(double until_s) const {
  std::vector<Eigen::Vector2d> motion(good_s_.size(), Eigen::Vector2d::Zero());
  for (std::size_t b = 0; b < motion.size(); ++b) {
    if (!std::isfinite(good_s_[b])) continue;  // no good pose since the last reset
    motion[b] = tracker_.PredictedCentreMotionPx(static_cast<int>(b), std::max(0.0, until_s - good_s_[b]));
  }
  return motion;
}

// An ROI plan at the tracker's poses without a measurement: every visible edge sample with
// unit weight, its Jacobian row at the pose (eq. 4.9), the squares grown by the predicted
// motion until `until_s`. SE(3) only (SE(2) rows need the tracker's planar state): false, and
// the caller scans a full frame, in SE(2), without regions, or when nothing is visible.
bool LiveSession::PlanAtPoses(double until_s) {
  if (!options_.roi || options_.tracker.se2) return false;
  const std::vector<SE3>& poses = tracker_.poses();
  SampleVisibleEdges(camera_, tracker_.models(), poses, options_.tracker.sampling, &plan_spacing_, &plan_edges_);
  if (plan_edges_.empty()) return false;
  std::vector<PlannerSample> samples(plan_edges_.size());
  for (std::size_t i = 0; i < plan_edges_.size(); ++i) {
    const EdgeSample& e = plan_edges_[i];
    Eigen::Matrix<double, 2, 6> j = Eigen::Matrix<double, 2, 6>::Zero();
    samples[i].body = e.body;
    samples[i].pixel = ProjectModelPoint(camera_, poses[e.body], e.p_in_model, &j);
    samples[i].row = e.normal.transpose() * j;
    samples[i].weight = 1.0;
  }
  const std::vector<Eigen::Vector2d> motion = PredictedMotionPx(until_s);
  std::vector<PlannerBody> bodies(poses.size());
  for (std::size_t b = 0; b < poses.size(); ++b) {
    const EdgeModel& model = tracker_.models()[b];
    bodies[b].pixel_size_m = std::max(PixelSizeAt(camera_, poses[b] * model.centre_in_model), 1e-15);
    bodies[b].radius_px = std::max(model.radius_m, 1e-12) / bodies[b].pixel_size_m;
    bodies[b].predicted_motion_px = motion[b];
  }
  RegionPlannerOptions planner = options_.planner;
  planner.target_hz = options_.target_hz;
  plan_ = PlanRegions(samples, bodies, controller_, full_frame_, planner);
  return plan_.status != RegionPlanStatus::kNoSamples;
}

void LiveSession::PlanNext(const ScanResult& scan, LiveStep* step) {
  RegionPlannerOptions planner = options_.planner;
  planner.target_hz = options_.target_hz;
  // With the compute time on the clock, a cycle is the scan plus the compute: the scan gets
  // the period less the compute time recently taken.
  if (options_.charge_compute && planner.target_hz > 0 && compute_ema_s_ > 0) {
    const double scan_budget_s = 1.0 / planner.target_hz - compute_ema_s_;
    planner.target_hz = scan_budget_s > 0 ? 1.0 / scan_budget_s : 1e9;
  }
  // The next scan ends about one of this scan's durations from now; its regions must hold the
  // edges until then.
  const double until_s = controller_.now_s() + scan.duration_s;
  plan_ = PlanRegions(tracker_, PredictedMotionPx(until_s), controller_, full_frame_, planner);
  step->frame.plan_status = RegionPlanStatusName(plan_.status);
  have_plan_ = plan_.status != RegionPlanStatus::kNoSamples;
  target_reachable_ = plan_.target_reachable;
  best_reachable_hz_ = plan_.rate_hz;
}

// The coarse scan's mask without the bodies still tracked, at their predicted place: a lost
// gripper arm alone matches its twin nearly as well as itself (runner-up ratios of 0.89-0.95),
// and it is not where the other arm is.
const ImageU8& LiveSession::SearchMask(const ScanResult& scan, bool exclude_tracked) {
  search_mask_ = scan.mask;
  if (!exclude_tracked) return search_mask_;
  const std::vector<Eigen::Vector2d> motion = PredictedMotionPx(scan.MidTime());
  const double step = options_.coarse_step;
  const int radius = 3;  // coarse pixels around each edge sample
  const int w = search_mask_.width(), h = search_mask_.height();
  for (const EdgeSample& sample : tracker_.last_samples()) {
    if (lost_[sample.body]) continue;
    const Eigen::Vector2d q = (sample.pixel + motion[sample.body]) / step;
    const int u = static_cast<int>(std::lround(q.x())), v = static_cast<int>(std::lround(q.y()));
    for (int y = std::max(0, v - radius); y <= std::min(h - 1, v + radius); ++y) {
      for (int x = std::max(0, u - radius); x <= std::min(w - 1, u + radius); ++x) search_mask_(x, y) = 0;
    }
  }
  return search_mask_;
}

void LiveSession::SearchScan(const ScanResult& scan, LiveStep* step) {
  std::vector<int> lost;
  std::vector<EdgeModel> models;
  std::vector<SE3> reference;
  for (int b = 0; b < static_cast<int>(lost_.size()); ++b) {
    if (!lost_[b]) continue;
    lost.push_back(b);
    models.push_back(tracker_.models()[b]);
    // As a group: the poses of the last frame in which every body was ok, so that the group's
    // template keeps the bodies' true relative placement (one arm re-locked after a jump and
    // the other at its pose before it match nothing).
    reference.push_back(options_.search_together ? last_all_ok_poses_[b] : tracker_.poses()[b]);
  }
  if (lost.empty()) {  // nothing lost (e.g. after a rescan): back to tracking
    mode_ = Mode::kTracking;
    force_full_ = true;
    return;
  }
  const ReacquireResult found = Reacquire(scan.image.view(), SearchMask(scan, lost.size() < lost_.size()).view(),
                                          coarse_camera_, models, reference, options_.reacquire);
  std::ostringstream detail;
  detail << "score " << found.score << ", runner-up ratio " << found.runner_up_ratio;
  if (!found.reason.empty()) detail << ": " << found.reason;
  step->frame.detail = detail.str();
  if (found.status != ReacquireStatus::kFound) {
    step->frame.event = "searching";
    return;
  }
  for (std::size_t k = 0; k < lost.size(); ++k) {
    tracker_.ResetPose(lost[k], found.camera_from_model[k]);
    good_s_[lost[k]] = std::numeric_limits<double>::quiet_NaN();  // velocity unknown
  }
  // The next scan refines from here (the fine search holds about a coarse pixel): regions at
  // the re-acquired poses, or a full frame.
  step->frame.event = "reacquired";
  mode_ = Mode::kRetrying;
  retries_ = 0;
  have_plan_ = PlanAtPoses(controller_.now_s());
  force_full_ = !have_plan_;
}

void LiveSession::AddTruth(double t_s, LiveStep* step) const {
  if (!truth_) return;
  const std::vector<SE3> truth = truth_(t_s);
  for (LivePose& pose : step->poses) {
    if (pose.body >= static_cast<int>(truth.size())) continue;
    const SE3& estimate = pose.result.camera_from_model;
    const SE3& true_pose = truth[pose.body];
    const double d = MeanSampleDisplacementPx(camera_, tracker_.last_samples(), pose.body, estimate, true_pose);
    const Eigen::Vector3d centre = tracker_.models()[pose.body].centre_in_model;
    pose.has_truth = std::isfinite(d);
    pose.error_px = d;
    pose.error_m = (estimate * centre - true_pose * centre).head<2>().norm();
  }
}

LiveSummary RunLiveSession(LiveSession& session, ScanController& controller,
                           const std::function<void(const LiveStep&)>& on_step) {
  LiveSummary summary;
  const double end_s = controller.now_s() + session.options().duration_s;
  double hz_sum = 0.0, error_sum = 0.0;
  int truth_poses = 0;
  bool ever_lost = false, last_ok = false;
  double lost_since_s = std::numeric_limits<double>::quiet_NaN();
  while (controller.now_s() < end_s) {
    const LiveStep step = session.Step();
    ++summary.frames;
    hz_sum += step.frame.measured_hz;
    if (step.frame.event == "lost" || step.frame.event == "searching") {
      if (std::isnan(lost_since_s)) {
        lost_since_s = step.frame.t_s;
        ++summary.lost_events;
      }
      ever_lost = true;
    }
    if (step.frame.event == "reacquired") ++summary.reacquisitions;
    if (!step.poses.empty()) {
      last_ok = AllOk(step.poses);
      for (const LivePose& p : step.poses) {
        if (p.result.status != TrackStatus::kOk) continue;
        ++summary.ok_poses;
        if (!p.has_truth) continue;
        ++truth_poses;
        error_sum += p.error_px;
        summary.max_error_px = std::max(summary.max_error_px, p.error_px);
      }
      if (last_ok && !std::isnan(lost_since_s)) {
        summary.reacquire_times_s.push_back(step.frame.t_s - lost_since_s);
        lost_since_s = std::numeric_limits<double>::quiet_NaN();
      }
    }
    if (on_step) on_step(step);
  }
  summary.mean_measured_hz = summary.frames ? hz_sum / summary.frames : 0.0;
  summary.mean_error_px = truth_poses ? error_sum / truth_poses : 0.0;
  summary.tracked_to_end = last_ok && !ever_lost;
  return summary;
}

}  // namespace semvis
