// A live tracking session (thesis sec. 4.6, 4.7.3, Fig. 4.4): the closed loop
//     scan -> track -> plan -> scan
// over any ScanController, timed by the controller's own clock (ScanController::now_s():
// simulated time for the simulated SEM, wall time for an instrument).
//
// Modes. Full frame: every scan is the whole grid. ROI: after a full frame, each scan is the
// region plan of the previous pose (track/region_planner.h: leverage-selected samples,
// rectangles grown by the motion predicted until they are scanned, lambda by bisection for
// target_hz); optionally a full frame every full_frame_period_s for the operator's view.
// Between scans the tracker predicts with constant velocity (TrackerOptions::motion_prediction).
//
// Loss and re-acquisition (the thesis's sec. 6.3 names both as missing). A body that the
// tracker reports lost is first retried once from its predicted pose (a single bad frame: a
// blanked beam, a burst of charging): in ROI mode on regions planned at that pose from the
// model alone (PlanAtPoses: a full frame takes so long that a fast body has moved on), else on
// a full frame. If it is still lost, the session scans a
// coarse full field (a hardware pyramid: coarse_step field addresses per pixel and a short
// dwell) until Reacquire (track/reacquire.h) finds the lost bodies (searched as one rigid
// group, away from the bodies still tracked), then resets their poses
// and refines them the same way (regions at the re-acquired poses, or a full frame) before it
// goes back to ROI scans. A body whose edges a partial scan left out (TrackStatus::kUnscanned, a
// region that timed out, an aborted scan) is rescanned on a full frame. So no frame reports an
// `ok` pose that it did not measure.
//
// Time. A frame's poses refer to its scan's mid time; its cycle runs from its scan's start to
// the next scan's start: scan, then tracking and planning. A simulated clock does not advance
// while the host computes, so with charge_compute the session adds the measured compute time
// to it (WaitUntil), as a real instrument's wall clock would, and the ROI plan's scan budget
// is the target period less the recent compute time; off, runs are deterministic.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "semvis/microscope/scan.h"
#include "semvis/track/reacquire.h"
#include "semvis/track/region_planner.h"
#include "semvis/track/tracker.h"

namespace semvis {

struct LiveOptions {
  bool roi = false;                 // region-of-interest scans after the first full frame
  double target_hz = 0.0;           // ROI: > 0 chooses the plan's lambda for this rate
  double duration_s = 1.0;          // RunLiveSession stops at start + duration (controller clock)
  double full_frame_period_s = 0.0; // ROI: > 0: a full frame at least this often
  int coarse_step = 4;              // re-acquisition: field addresses per pixel of the coarse scan
  double coarse_dwell_s = 100e-9;   // ... and its dwell (quantized by the controller)
  int retries = 1;        // retries from the predicted pose before a coarse search
  // After a loss, search and reset every body as one rigid group, not only the lost ones: a
  // stage jump moves them all, and a gripper arm searched alone matched elsewhere nearly as
  // well as itself (runner-up ratios 0.92-0.99; docs/live_results.md). False for bodies that
  // move independently (a probe and a cantilever).
  bool search_together = true;
  bool charge_compute = false;      // add the host's compute time to a simulated clock
  // A scan the controller reports incomplete (lost lines, a region that timed out, an abort)
  // may leave a body's pose undetermined along some direction: its ok pose is then not
  // reported but rescanned when the standard deviation it gives the body's edges (RMS over all
  // its visible edge samples, px) is above this many times the body's recent one on complete
  // scans.
  double incomplete_sigma_ratio = 1.5;
  TrackerOptions tracker;           // motion_prediction, scan_compensation on: see Default()
  RegionPlannerOptions planner;     // its tracker-derived fields follow `tracker` (Check)
  ReacquireOptions reacquire;

  // The options of `semvis live`: constant-velocity prediction, and scan-time compensation
  // (a loop at tens of Hz knows the velocity, and an ROI plan's regions at the tips and along
  // an arm are scanned milliseconds apart: at 400 um/s uncompensated, that time shift was
  // fitted as a rotation, 5-9 px of error at the arm's far end). The fine search (12 px) holds a
  // re-acquired pose, good to about one coarse pixel (4 px); the tracker's coarse first search
  // (coarse_half_length_px) stays off: on the gripper at 200x a 24 px line reaches the other
  // arm's edges and lost the left arm even from its true pose.
  static LiveOptions Default();
  std::string Problem() const;  // empty when valid, else the field and its value
  bool Check() const { return Problem().empty(); }
};

enum class LiveScanKind { kFull, kRoi, kCoarse };
const char* LiveScanKindName(LiveScanKind kind);

// One scan of the loop.
struct LiveFrame {
  int index = 0;
  LiveScanKind kind = LiveScanKind::kFull;
  double t_s = 0.0;            // pose time: the scan's mid time
  double start_s = 0.0;        // scan start (controller clock)
  double scan_s = 0.0;         // the scan's duration (ScanResult::duration_s)
  double cycle_s = 0.0;        // scan start to the next scan's start (scan + compute)
  double compute_s = 0.0;      // tracking + planning (+ re-acquisition), host wall time
  double target_hz = 0.0;
  double estimated_hz = 0.0;   // 1 / EstimateDuration(request)
  double measured_hz = 0.0;    // 1 / cycle_s
  std::vector<ScanRegion> regions;
  std::string fault;           // what the controller reported (ScanResult::fault); empty: none
  std::string plan_status;     // ROI plan of the next scan: "ok", "target_unreachable", ...
  std::string event;           // "lost", "searching", "reacquired", "recovered", "rescan"; empty: none
  std::string detail;          // why: the lost bodies' reasons, the search's result
};

// One body in one tracked frame (not in coarse scans).
struct LivePose {
  int body = 0;
  BodyTrackResult result;
  bool has_truth = false;
  double error_px = 0.0;       // mean image distance of the body's edge samples to the truth
  double error_m = 0.0;        // lateral (camera x-y) distance of the body's centre to the truth's
};

struct LiveStep {
  LiveFrame frame;
  std::vector<LivePose> poses;  // empty for coarse scans
};

// camera_from_model of every body at a time, when the controller has a ground truth.
using TruthFunction = std::function<std::vector<SE3>(double t_s)>;

class LiveSession {
 public:
  // `camera` images `full_frame`'s grid; `coarse_camera` images the coarse request
  // (CoarseRequest()). Throws InvalidArgument for invalid options, a full frame the controller
  // rejects, or a tracker that cannot start (tracker.h: a body outside the field, ...).
  LiveSession(ScanController& controller, const ScanRequest& full_frame, const Camera& camera,
              const Camera& coarse_camera, std::vector<EdgeModel> models,
              std::vector<SE3> initial_camera_from_model, const LiveOptions& options,
              const ConstraintSet& constraints = {}, TruthFunction truth = {});
  ~LiveSession();

  // The coarse request for `full_frame`: the same field at coarse_step per pixel.
  static ScanRequest CoarseRequest(const ScanRequest& full_frame, int coarse_step, double dwell_s);

  // One scan, its tracking (or re-acquisition) and the plan of the next scan.
  LiveStep Step();
  // Sets a body's pose from outside the loop (an operator's drag on the viewer) as the start of
  // a search: the next scans are coarse fields until Reacquire finds the body (alone; the others
  // are excluded from the search mask) near this pose, then it is refined and tracked
  // (Tracker::ResetPose: no velocity; the edge-profile calibration is kept). A later loss
  // searches from this pose too. Throws InvalidArgument for a body out of range or a
  // non-finite pose.
  void ResetPose(int body, const SE3& camera_from_model);
  const Tracker& tracker() const { return tracker_; }
  const LiveOptions& options() const { return options_; }
  bool target_reachable() const { return target_reachable_; }
  double best_reachable_hz() const { return best_reachable_hz_; }

 private:
  enum class Mode { kTracking, kRetrying, kSearching };
  ScanRequest NextRequest(LiveScanKind* kind) const;
  void TrackScan(const ScanResult& scan, LiveStep* step);
  void SearchScan(const ScanResult& scan, LiveStep* step);
  void PlanNext(const ScanResult& scan, LiveStep* step);
  std::vector<Eigen::Vector2d> PredictedMotionPx(double until_s) const;
  void AddTruth(double t_s, LiveStep* step) const;
  bool Undetermined(int body, const ScanResult& scan, LivePose* pose);
  const ImageU8& SearchMask(const ScanResult& scan, bool exclude_tracked);
  bool PlanAtPoses(double until_s);

  ScanController& controller_;
  ScanRequest full_frame_, coarse_;
  Camera camera_, coarse_camera_;
  LiveOptions options_;
  TruthFunction truth_;
  Tracker tracker_;
  Mode mode_ = Mode::kTracking;
  int retries_ = 0;
  bool have_plan_ = false;     // plan_ holds the next ROI request
  bool force_full_ = true;     // the next scan is a full frame
  RegionPlan plan_;
  double last_full_s_ = -1e300;
  bool target_reachable_ = true;
  double best_reachable_hz_ = 0.0;
  int frames_ = 0;
  std::vector<double> good_s_;  // per body: the time of its last good pose (NaN: none since a reset)
  std::vector<std::uint8_t> lost_;
  std::vector<double> typical_sigma_px_;  // per body, on complete scans (0: none yet)
  std::vector<SE3> last_ok_pose_;
  std::vector<SE3> last_all_ok_poses_;  // of the last frame with every body ok (group search)
  std::vector<double> row_times_;
  ImageU8 search_mask_;  // the coarse scan's mask less the bodies still tracked
  std::vector<EdgeSample> plan_edges_;  // PlanAtPoses
  std::vector<double> plan_spacing_;
  double compute_ema_s_ = 0.0;  // recent compute time per frame (charge_compute: off the scan budget)
};

struct LiveSummary {
  int frames = 0;
  bool tracked_to_end = false;   // every body ok in the last tracked frame, and never lost
  double mean_measured_hz = 0.0;
  double mean_error_px = 0.0;    // over ok poses with a truth
  double max_error_px = 0.0;
  int ok_poses = 0;
  int lost_events = 0;
  int reacquisitions = 0;
  std::vector<double> reacquire_times_s;  // loss to the first ok pose after it
};

// Steps until the controller's clock passes start + options.duration_s; `on_step` (optional)
// gets every step as it happens (for streaming output).
LiveSummary RunLiveSession(LiveSession& session, ScanController& controller,
                           const std::function<void(const LiveStep&)>& on_step = {});

}  // namespace semvis
