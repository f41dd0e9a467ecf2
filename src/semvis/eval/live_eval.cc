// semvis_live_eval: the live loop's acceptance figures of issue 13 on the simulated SEM, in
// process (SimulatedSem [+ FaultInjectingController] + LiveSession, no files), seeded. Prints
// markdown on stdout; with --doc PATH also writes it there (atomically).
//
//   semvis_live_eval [--section NAME]... [--seeds N] [--no-compute-time] [--motion-start S]
//                    [--max-speed UM_S] [--doc PATH]
// Sections (all when none is named):
//   speeds     Tables 4.6 (circle) and 4.7 (rectangle): share of seeds tracked to the end at
//              28 ... 138 um/s, then by factors sqrt(2) from 200 um/s while an ROI mode tracks
//              every seed;
//              full frames against ROI at lambda 1.2 (target 0) and ROI at 5x the full-frame rate
//   rate       ROI frame rate against full frames, the static scatter of each mode, and the
//              measured rate against a few targets (one of them out of reach)
//   reacquire  the gripper out of the field for 1 s, and 20 random 50 um jumps
//   faults     every scan-fault kind at probability 0.2 per scan
// By default the host's compute time is charged to the simulated clock (LiveOptions::
// charge_compute, as on an instrument): rates and some outcomes then depend on the machine's
// load. --no-compute-time makes runs deterministic from the seed.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/live/live_session.h"
#include "semvis/microscope/scan_faults.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/visible_edges.h"
#include "semvis/eval/eval_util.h"

namespace semvis {
namespace {

constexpr double kUm = 1e-6;
constexpr double kPi = 3.14159265358979323846;
constexpr double kFarPx = 5.0;
const std::filesystem::path kScenarios = std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios";

struct Config {
  int seeds = 5;
  bool charge_compute = true;
  double max_speed_um_s = 3200;
  // Tracking starts at rest, and the loop is in its steady ROI state when the motion starts:
  // with compute charged, the first frame's tracking (coarse-to-fine first search, the edge
  // profile fit) takes 0.2-0.4 s of host time.
  double path_start_s = 1.0;
};

using eval::Fmt;

// The simulated SEM [behind a fault injector] and a live session on it, started from the
// true poses at the first frame's mid time (as `semvis live`).
struct Rig {
  Scenario scenario;
  std::unique_ptr<SimulatedSem> sem;
  std::unique_ptr<FaultInjectingController> faults;
  ScanController* controller = nullptr;
  ScanRequest full;
  Camera camera;
  std::unique_ptr<LiveSession> session;
};

std::unique_ptr<Rig> StartRig(Scenario scenario, const LiveOptions& options, const ScanFaultOptions& faults = {}) {
  auto rig = std::make_unique<Rig>();
  rig->scenario = std::move(scenario);
  rig->sem = std::make_unique<SimulatedSem>(rig->scenario.scene, rig->scenario.sem);
  SimulatedSem& sem = *rig->sem;
  rig->controller = &sem;
  if (faults.Enabled()) {
    rig->faults = std::make_unique<FaultInjectingController>(sem, faults);
    rig->controller = rig->faults.get();
  }
  const Camera& scene_camera = rig->scenario.scene.camera;
  rig->full = ScanRequest::FullFrame(Width(scene_camera), Height(scene_camera), rig->scenario.dwell_s);
  rig->camera = sem.RequestCamera(rig->full);
  const ScanRequest coarse = LiveSession::CoarseRequest(rig->full, options.coarse_step, options.coarse_dwell_s);
  std::vector<EdgeModel> models;
  for (const SceneBody& b : rig->scenario.scene.bodies) models.push_back(BuildEdgeModel(*b.mesh));
  std::vector<SE3> initial;
  for (const BodyPose& p : sem.GroundTruth(sem.now_s() + 0.5 * sem.EstimateDuration(rig->full))) {
    initial.push_back(p.camera_from_model);
  }
  auto truth = [&sem](double t) {
    std::vector<SE3> poses;
    for (const BodyPose& p : sem.GroundTruth(t)) poses.push_back(p.camera_from_model);
    return poses;
  };
  rig->session = std::make_unique<LiveSession>(*rig->controller, rig->full, rig->camera, sem.RequestCamera(coarse),
                                               std::move(models), std::move(initial), options, ConstraintSet{},
                                               truth);
  return rig;
}

double FullFrameHz(const Scenario& scenario) {
  SimulatedSem sem(scenario.scene, scenario.sem);
  const Camera& c = scenario.scene.camera;
  return 1.0 / sem.EstimateDuration(ScanRequest::FullFrame(Width(c), Height(c), scenario.dwell_s));
}

// Pixel size (m) at the first body's origin at t = 0.
double PixelSizeM(const Scenario& scenario) {
  SimulatedSem sem(scenario.scene, scenario.sem);
  return PixelSizeAt(scenario.scene.camera, sem.GroundTruth(0.0).front().camera_from_model.translation());
}

enum class Mode { kFull, kRoiFixed, kRoiTarget };
constexpr Mode kModes[] = {Mode::kFull, Mode::kRoiFixed, Mode::kRoiTarget};

std::string ModeName(Mode mode) {
  switch (mode) {
    case Mode::kFull: return "full frame";
    case Mode::kRoiFixed: return "ROI, lambda 1.2";
    case Mode::kRoiTarget: return "ROI, 5x full rate";
  }
  return "?";
}

// For diagnosis: SEMVIS_LIVE_EVAL_PREDICT=0|1, _COMPENSATE=0|1 and _LAMBDA=X override
// motion_prediction, scan_compensation and the planner's fixed lambda, _COARSE_DWELL_NS=X the
// coarse scan's dwell; SEMVIS_LIVE_EVAL_FAULT=KIND
// runs the faults section for that kind (or "none") alone.
LiveOptions DefaultOptions() {
  LiveOptions options = LiveOptions::Default();
  if (const char* v = std::getenv("SEMVIS_LIVE_EVAL_PREDICT")) options.tracker.motion_prediction = std::atoi(v) != 0;
  if (const char* v = std::getenv("SEMVIS_LIVE_EVAL_COMPENSATE")) options.tracker.scan_compensation = std::atoi(v) != 0;
  options.planner = RegionPlannerOptions::FromTracker(options.tracker);
  if (const char* v = std::getenv("SEMVIS_LIVE_EVAL_LAMBDA")) options.planner.lambda = std::atof(v);
  if (const char* v = std::getenv("SEMVIS_LIVE_EVAL_COARSE_DWELL_NS")) options.coarse_dwell_s = std::atof(v) * 1e-9;
  return options;
}

LiveOptions Options(Mode mode, double full_hz, double duration_s, const Config& config) {
  LiveOptions options = DefaultOptions();
  options.roi = mode != Mode::kFull;
  options.target_hz = mode == Mode::kRoiTarget ? 5.0 * full_hz : 0.0;
  options.duration_s = duration_s;
  options.charge_compute = config.charge_compute;
  return options;
}

bool AllOk(const LiveStep& step) {
  if (step.poses.empty()) return false;
  for (const LivePose& p : step.poses) {
    if (p.result.status != TrackStatus::kOk) return false;
  }
  return true;
}

double WorstError(const LiveStep& step) {
  double worst = 0;
  for (const LivePose& p : step.poses) worst = std::max(worst, p.error_px);
  return worst;
}

// What one run gives besides LiveSummary.
struct RunStats {
  LiveSummary summary;
  double roi_hz_sum = 0, roi_estimated_sum = 0;
  double roi_estimated_min = INFINITY, roi_estimated_max = 0;  // the plans' own rates
  int roi_frames = 0, full_frames = 0, coarse_frames = 0, rescans = 0, recoveries = 0;
  int far_ok = 0;  // ok poses more than kFarPx from the truth
  bool threw = false;
  std::string what;
  double RoiHz() const { return roi_frames ? roi_hz_sum / roi_frames : 0.0; }
  double RoiEstimatedHz() const { return roi_frames ? roi_estimated_sum / roi_frames : 0.0; }
};

// SEMVIS_LIVE_EVAL_TRACE=1: every frame on stderr, with each body's centre error (estimate
// minus truth, camera x-y, px) and sample counts.
void TraceStep(const Rig& rig, const LiveStep& step) {
  const LiveFrame& f = step.frame;
  std::fprintf(stderr, "frame %d %s t %.4f scan %.4f cycle %.4f regions %zu %s%s%s", f.index, LiveScanKindName(f.kind),
               f.t_s, f.scan_s, f.cycle_s, f.regions.size(), f.event.c_str(), f.fault.empty() ? "" : " fault ",
               f.fault.c_str());
  const std::vector<BodyPose> truth = rig.sem->GroundTruth(f.t_s);
  for (const LivePose& p : step.poses) {
    const Eigen::Vector3d c = rig.session->tracker().models()[p.body].centre_in_model;
    const SE3& t = truth[p.body].camera_from_model;
    const Eigen::Vector2d d = (p.result.camera_from_model * c - t * c).head<2>() / PixelSizeAt(rig.camera, t * c);
    std::fprintf(stderr, " | b%d %s err %.2f dxy %.2f %.2f used %d/%d prior %d it %d", p.body,
                 TrackStatusName(p.result.status), p.error_px, d.x(), d.y(), p.result.used, p.result.samples,
                 p.result.prior_directions, p.result.iterations);
  }
  std::fprintf(stderr, "%s%s\n", f.detail.empty() ? "" : " | ", f.detail.c_str());
}

RunStats RunRig(Rig& rig, const std::function<void(const LiveStep&)>& on_step = {}) {
  RunStats stats;
  const bool trace = std::getenv("SEMVIS_LIVE_EVAL_TRACE") != nullptr;
  try {
    stats.summary = RunLiveSession(*rig.session, *rig.controller, [&](const LiveStep& step) {
      const LiveFrame& f = step.frame;
      if (f.kind == LiveScanKind::kRoi) {
        ++stats.roi_frames;
        stats.roi_hz_sum += f.measured_hz;
        stats.roi_estimated_sum += f.estimated_hz;
        stats.roi_estimated_min = std::min(stats.roi_estimated_min, f.estimated_hz);
        stats.roi_estimated_max = std::max(stats.roi_estimated_max, f.estimated_hz);
      }
      stats.full_frames += f.kind == LiveScanKind::kFull;
      stats.coarse_frames += f.kind == LiveScanKind::kCoarse;
      stats.rescans += f.event == "rescan";
      stats.recoveries += f.event == "recovered" || f.event == "reacquired";
      for (const LivePose& p : step.poses) stats.far_ok += p.result.status == TrackStatus::kOk && p.error_px > kFarPx;
      if (trace) TraceStep(rig, step);
      if (on_step) on_step(step);
    });
  } catch (const std::exception& e) {
    stats.threw = true;
    stats.what = e.what();
  }
  return stats;
}

// ---------------------------------------------------------------------------------------------
// speeds: Tables 4.6 and 4.7.

struct PathCase {
  const char* table;
  const char* file;
  double lap_m;
};

struct Cell {
  int tracked = 0, runs = 0;
  double error_sum = 0, error_max = 0, hz_sum = 0;
  int error_runs = 0, far_ok = 0;
  bool run = false;
};

void SpeedsTable(const PathCase& path, const Config& config, std::ostringstream& md) {
  const Scenario base = ReadScenario(kScenarios / path.file);
  const double full_hz = FullFrameHz(base);
  const double pixel_m = PixelSizeM(base);
  md << "\n### " << path.table << " (" << path.file << ")\n\n"
     << "Full frame " << Fmt("%.2f", full_hz) << " Hz (500x500 at 500 ns), pixel " << Fmt("%.3f", pixel_m / kUm)
     << " um; lap " << Fmt("%.0f", path.lap_m / kUm) << " um. Each run: at rest for " << config.path_start_s
     << " s, then the path for one lap or 2 s, whichever is shorter; " << config.seeds << " seeds; "
     << (config.charge_compute ? "compute time charged" : "compute time not charged") << ".\n\n"
     << "| um/s | px/s | motion s |";
  for (Mode m : kModes) md << " " << ModeName(m) << ": tracked | mean / max px | ok > 5 px | Hz |";
  md << "\n|---|---|---|";
  for (int k = 0; k < 3; ++k) md << "---|---|---|---|";
  md << "\n";
  std::vector<double> speeds = {28, 36, 84, 135, 138};
  for (double s = 200; s <= config.max_speed_um_s * 1.001; s *= std::sqrt(2.0)) speeds.push_back(std::round(s));
  bool dropped[3] = {false, false, false};
  double best_all[3] = {0, 0, 0};
  for (double speed : speeds) {
    const double motion_s = std::min(path.lap_m / (speed * kUm), 2.0);
    Cell cells[3];
    for (int m = 0; m < 3; ++m) {
      if (dropped[m]) continue;
      cells[m].run = true;
      for (int seed = 1; seed <= config.seeds; ++seed) {
        ScenarioOverrides o;
        o.speed_m_per_s = speed * kUm;
        o.path_start_s = config.path_start_s;
        o.seed = seed;
        auto rig = StartRig(ReadScenario(kScenarios / path.file, o),
                            Options(kModes[m], full_hz, config.path_start_s + motion_s, config));
        const RunStats r = RunRig(*rig);
        Cell& c = cells[m];
        ++c.runs;
        c.tracked += r.summary.tracked_to_end;
        c.hz_sum += r.summary.mean_measured_hz;
        c.far_ok += r.far_ok;
        if (r.summary.ok_poses > 0) {
          c.error_sum += r.summary.mean_error_px;
          c.error_max = std::max(c.error_max, r.summary.max_error_px);
          ++c.error_runs;
        }
      }
      if (cells[m].tracked == cells[m].runs) best_all[m] = speed;
      if (cells[m].tracked == 0) dropped[m] = true;  // faster will not track: saves the time
    }
    md << "| " << speed << " | " << Fmt("%.0f", speed * kUm / pixel_m) << " | " << Fmt("%.2f", motion_s) << " |";
    for (const Cell& c : cells) {
      if (!c.run) {
        md << " - | - | - | - |";
        continue;
      }
      md << " " << c.tracked << "/" << c.runs << " | "
         << (c.error_runs ? Fmt("%.2f", c.error_sum / c.error_runs) + " / " + Fmt("%.1f", c.error_max) : "-") << " | "
         << c.far_ok << " | " << Fmt("%.1f", c.hz_sum / c.runs) << " |";
    }
    md << "\n" << std::flush;
    std::cerr << path.table << " " << speed << " um/s done\n";
    const bool roi_tracks = (cells[1].run && cells[1].tracked == cells[1].runs) ||
                            (cells[2].run && cells[2].tracked == cells[2].runs);
    if (speed >= 200 && !roi_tracks) break;
  }
  md << "\nHighest speed tracked " << config.seeds << " of " << config.seeds << ":";
  for (int m = 0; m < 3; ++m) md << " " << ModeName(kModes[m]) << " " << best_all[m] << " um/s;";
  const double roi_best = std::max(best_all[1], best_all[2]);
  md << " ROI / full = " << (best_all[0] > 0 ? Fmt("%.1f", roi_best / best_all[0]) : std::string("inf"))
     << " (goal >= 4). A mode that tracked 0 of " << config.seeds
     << " at a speed is not run faster (\"-\"). Errors: mean over runs of the mean ok-pose error, and the "
        "worst ok pose of any run (px of the edge samples against the truth); ok > 5 px: ok poses of all runs more "
        "than 5 px off. Hz: mean over all frames "
        "of 1 / cycle.\n";
}

// ---------------------------------------------------------------------------------------------
// rate: ROI frame rate and static precision against full frames, and rate targets.

// Scatter of a static body's ok poses: RMS over frames of the mean edge-sample distance (px)
// of each pose to their mean pose, on the samples of the last frame.
struct Scatter {
  std::vector<SE3> poses;
  double mean_error_px = 0;
  int n = 0;
};

SE3 MeanPose(const std::vector<SE3>& poses) {
  Eigen::Matrix<double, 6, 1> sum = Eigen::Matrix<double, 6, 1>::Zero();
  for (const SE3& p : poses) sum += (poses.front().Inverse() * p).Log();
  return poses.front() * SE3::Exp(sum / static_cast<double>(poses.size()));
}

double ScatterPx(const std::vector<SE3>& poses, const Tracker& tracker, int body) {
  if (poses.size() < 2) return NAN;
  const SE3 mean = MeanPose(poses);
  double sum = 0;
  for (const SE3& p : poses) {
    const double d = MeanSampleDisplacementPx(tracker.camera(), tracker.last_samples(), body, p, mean);
    sum += d * d;
  }
  return std::sqrt(sum / static_cast<double>(poses.size()));
}

struct StaticRun {
  double scatter_px = 0;  // the worse of the two bodies
  double mean_error_px = 0;
  double hz = 0;          // measured, over the frames of the mode's kind
  int frames = 0;
  double used = 0;        // mean used samples per ok pose
  double iterations = 0;  // mean tracker iterations per ok pose
};

StaticRun RunStatic(Mode mode, double full_hz, double duration_s, double warmup_s, std::uint64_t seed,
                    const Config& config) {
  ScenarioOverrides o;
  o.seed = seed;
  auto rig = StartRig(ReadScenario(kScenarios / "gripper_static_200x.json", o),
                      Options(mode, full_hz, duration_s, config));
  std::vector<std::vector<SE3>> poses(rig->scenario.scene.bodies.size());
  double error_sum = 0, hz_sum = 0, used_sum = 0, iteration_sum = 0;
  int errors = 0, frames = 0;
  const LiveScanKind kind = mode == Mode::kFull ? LiveScanKind::kFull : LiveScanKind::kRoi;
  RunRig(*rig, [&](const LiveStep& step) {
    if (step.frame.kind != kind || step.frame.t_s < warmup_s) return;
    ++frames;
    hz_sum += step.frame.measured_hz;
    for (const LivePose& p : step.poses) {
      if (p.result.status != TrackStatus::kOk) continue;
      poses[p.body].push_back(p.result.camera_from_model);
      error_sum += p.error_px;
      used_sum += p.result.used;
      iteration_sum += p.result.iterations;
      ++errors;
    }
  });
  StaticRun run;
  for (std::size_t b = 0; b < poses.size(); ++b) {
    run.scatter_px = std::max(run.scatter_px, ScatterPx(poses[b], rig->session->tracker(), static_cast<int>(b)));
  }
  run.mean_error_px = errors ? error_sum / errors : NAN;
  run.hz = frames ? hz_sum / frames : 0;
  run.frames = frames;
  run.used = errors ? used_sum / errors : 0;
  run.iterations = errors ? iteration_sum / errors : 0;
  return run;
}

void StaticTable(const Config& config, std::ostringstream& md) {
  const Scenario base = ReadScenario(kScenarios / "gripper_static_200x.json");
  const double full_hz = FullFrameHz(base);
  const double duration_s = 4.0, warmup_s = 0.5;
  md << "\n## Frame rate and static precision\n\n"
     << "gripper_static_200x.json (both arms), " << duration_s << " s per run, frames after " << warmup_s
     << " s, " << config.seeds << " seeds; " << (config.charge_compute ? "compute time charged" : "compute time not charged")
     << ". Scatter: RMS over frames of the mean edge-sample distance of each ok pose to the mean pose (the "
        "worse arm), averaged over seeds; error: mean ok-pose error against the truth.\n\n"
     << "| mode | frames | measured Hz | rate / full | scatter px | scatter / full | error px | used samples | iterations |\n"
        "|---|---|---|---|---|---|---|---|---|\n";
  double full_scatter = 0, full_rate = 0;
  for (Mode m : kModes) {
    StaticRun mean;
    for (int seed = 1; seed <= config.seeds; ++seed) {
      const StaticRun r = RunStatic(m, full_hz, duration_s, warmup_s, seed, config);
      mean.scatter_px += r.scatter_px / config.seeds;
      mean.mean_error_px += r.mean_error_px / config.seeds;
      mean.hz += r.hz / config.seeds;
      mean.frames += r.frames;
      mean.used += r.used / config.seeds;
      mean.iterations += r.iterations / config.seeds;
    }
    if (m == Mode::kFull) full_scatter = mean.scatter_px, full_rate = mean.hz;
    md << "| " << ModeName(m) << " | " << mean.frames << " | " << Fmt("%.1f", mean.hz) << " | "
       << Fmt("%.2f", mean.hz / full_rate) << " | " << Fmt("%.3f", mean.scatter_px) << " | "
       << Fmt("%.2f", mean.scatter_px / full_scatter) << " | " << Fmt("%.3f", mean.mean_error_px) << " | "
       << Fmt("%.0f", mean.used) << " | " << Fmt("%.1f", mean.iterations) << " |\n"
       << std::flush;
  }
  md << "\nGoal: ROI rate >= 5x full, ROI scatter <= 1.5x full.\n";
}

void TargetsTable(const Config& config, std::ostringstream& md) {
  const double full_hz = FullFrameHz(ReadScenario(kScenarios / "gripper_rectangle.json"));
  // Targets, on the moving rectangle (the plan grows its regions by the predicted motion).
  const double speed = 135;
  md << "\n### Rate targets\n\ngripper_rectangle.json at " << speed << " um/s (after " << config.path_start_s
     << " s at rest), 2 s, seed 1; means over the ROI frames. Charged: the host's compute time is added to the "
        "simulated clock; not charged: the cycle is the scan.\n\n"
     << "| target Hz | reachable | charged: plan Hz (mean, min-max) | measured Hz | within 10% | not charged: plan Hz "
        "(mean, min-max) | measured Hz | within 10% | tracked (charged / not) |\n|---|---|---|---|---|---|---|---|---|\n";
  for (double target : {20.0, 30.0, 40.0, 2000.0}) {
    RunStats runs[2];
    bool reachable = true;
    for (int c = 0; c < 2; ++c) {
      ScenarioOverrides o;
      o.speed_m_per_s = speed * kUm;
      o.path_start_s = config.path_start_s;
      o.seed = 1;
      LiveOptions options = Options(Mode::kRoiTarget, full_hz, 2.0, config);
      options.target_hz = target;
      options.charge_compute = c == 0;
      auto rig = StartRig(ReadScenario(kScenarios / "gripper_rectangle.json", o), options);
      runs[c] = RunRig(*rig);
      reachable = reachable && rig->session->target_reachable();
    }
    // Out of reach, each plan is the smallest useful one, at its own rate: the goal is that rate.
    auto cells = [&](const RunStats& r) {
      const double goal = reachable ? target : r.RoiEstimatedHz();
      return Fmt("%.1f", r.RoiEstimatedHz()) + " (" + Fmt("%.1f", r.roi_estimated_min) + "-" +
             Fmt("%.1f", r.roi_estimated_max) + ") | " + Fmt("%.1f", r.RoiHz()) + " | " +
             (std::abs(r.RoiHz() - goal) <= 0.1 * goal ? "yes" : "no");
    };
    md << "| " << target << " | " << (reachable ? "yes" : "no") << " | " << cells(runs[0]) << " | " << cells(runs[1])
       << " | " << (runs[0].summary.tracked_to_end ? "yes" : "no") << " / "
       << (runs[1].summary.tracked_to_end ? "yes" : "no") << " |\n" << std::flush;
  }
  md << "\nPlan Hz: 1 / EstimateDuration of each ROI request (the plan's own rate). A reachable target is met "
        "when the mean measured rate is within 10% of it; an unreachable one is reported by the plan "
        "(target_unreachable) and then the goal is the smallest useful plan's own rate, which changes "
        "frame by frame.\n";
}

// ---------------------------------------------------------------------------------------------
// reacquire: out of the field and back; random jumps.

struct Offset {
  double t_s;
  double x_um, y_um, rz_deg;
};

// The jump scenario of live_session_test.cc with the gripper's motion given as waypoints.
Scenario WaypointScenario(const std::vector<Offset>& offsets, std::uint64_t seed) {
  std::ostringstream wp;
  for (std::size_t k = 0; k < offsets.size(); ++k) {
    const Offset& o = offsets[k];
    wp << (k ? "," : "") << "{\"time_s\": " << o.t_s << ", \"pose\": {\"translation_um\": [" << o.x_um << ", "
       << o.y_um << ", 0], \"rotation_deg\": [0, 0, " << o.rz_deg << "]}}";
  }
  const std::string text = R"({
    "microscope": {"magnification": 200, "working_distance_mm": 10, "width": 500, "height": 500,
                   "projection": "perspective", "dwell_ns": 500},
    "substrate": {"enabled": true, "offset_um": 200, "yield": 0.25, "texture": 0.15, "grain_um": 2},
    "bodies": [{"name": "gripper", "generator": "gripper", "yield": 0.5,
                "pose": {"translation_um": [0, -200, -25], "rotation_deg": [0, 0, 0]},
                "trajectory": [{"type": "waypoints", "waypoints": [)" + wp.str() + "]}]}]}";
  ScenarioOverrides o;
  o.seed = seed;
  return ParseScenario(text, "waypoints", kScenarios, o);
}

LiveOptions RoiOptions(double duration_s, const Config& config) {
  LiveOptions options = DefaultOptions();
  options.roi = true;
  options.duration_s = duration_s;
  options.charge_compute = config.charge_compute;
  return options;
}

void OutOfFieldTable(const Config& config, std::ostringstream& md) {
  const double leave_s = 0.4, back_s = 1.45, duration_s = 2.4;
  md << "\n### Out of the field for 1 s\n\nThe gripper (rectangle scenario's pose) moves 700 um in x in 50 ms "
        "from t = "
     << leave_s << " s, stays out 1 s, and is back at t = " << back_s
     << " s; ROI at lambda 1.2, " << duration_s
     << " s. Coarse scans after return: coarse scans started at or after its return up to the one that "
        "re-acquired it. First ok error: the worse arm on the first all-ok frame after re-acquisition.\n\n"
     << "| seed | lost at s | coarse scans while out | coarse scans after return | re-acquired at s | first ok "
        "error px | worst ok px (not moving) | ok poses |\n|---|---|---|---|---|---|---|---|\n";
  int within = 0, good_first = 0;
  for (int seed = 1; seed <= config.seeds; ++seed) {
    auto rig = StartRig(WaypointScenario({{leave_s, 0, 0, 0}, {leave_s + 0.05, 700, 0, 0}, {back_s - 0.05, 700, 0, 0},
                                          {back_s, 0, 0, 0}},
                                         seed),
                        RoiOptions(duration_s, config));
    double lost_s = NAN, reacquired_s = NAN, first_error = NAN, worst_ok = 0;
    int coarse_out = 0, coarse_back = 0;
    bool reacquired = false;
    const RunStats r = RunRig(*rig, [&](const LiveStep& step) {
      const LiveFrame& f = step.frame;
      const bool moving = (f.start_s < leave_s + 0.05 && f.start_s + f.scan_s > leave_s) ||
                          (f.start_s < back_s && f.start_s + f.scan_s > back_s - 0.05);
      for (const LivePose& p : step.poses) {
        if (!moving && p.result.status == TrackStatus::kOk) worst_ok = std::max(worst_ok, p.error_px);
      }
      if (std::isnan(lost_s) && (f.event == "lost" || f.event == "searching")) lost_s = f.t_s;
      if (f.kind == LiveScanKind::kCoarse && !reacquired) (f.start_s >= back_s ? coarse_back : coarse_out) += 1;
      if (f.event == "reacquired" && !reacquired) reacquired = true, reacquired_s = f.t_s;
      if (reacquired && std::isnan(first_error) && AllOk(step)) first_error = WorstError(step);
    });
    within += reacquired && coarse_back <= 3;
    good_first += first_error <= 0.5;
    md << "| " << seed << " | " << Fmt("%.3f", lost_s) << " | " << coarse_out << " | " << coarse_back << " | "
       << Fmt("%.3f", reacquired_s) << " | " << Fmt("%.2f", first_error) << " | " << Fmt("%.2f", worst_ok) << " | "
       << r.summary.ok_poses << (r.threw ? " (threw: " + r.what + ")" : "") << " |\n" << std::flush;
  }
  md << "\nRe-acquired within 3 coarse scans of the return: " << within << " of " << config.seeds
     << "; first ok pose <= 0.5 px: " << good_first << " of " << config.seeds << ".\n";
}

// Random 50 um jumps (random direction, rotation step uniform in +-3 deg about the optical
// axis), kept within 60 um of the start so the gripper stays in the field.
std::vector<Offset> JumpOffsets(std::uint64_t seed, const std::vector<double>& jump_s) {
  std::mt19937_64 rng(1000 + seed);
  std::uniform_real_distribution<double> angle(0, 2 * kPi), rot(-3, 3);
  std::vector<Offset> offsets;
  Offset at{0, 0, 0, 0};
  for (double t : jump_s) {
    at.t_s = t;
    offsets.push_back(at);
    double a = angle(rng);
    if (std::hypot(at.x_um + 50 * std::cos(a), at.y_um + 50 * std::sin(a)) > 60) a += kPi;
    at = {t + 0.001, at.x_um + 50 * std::cos(a), at.y_um + 50 * std::sin(a),
          std::clamp(at.rz_deg + rot(rng), -4.0, 4.0)};
    offsets.push_back(at);
  }
  return offsets;
}

void JumpsTable(const Config& config, std::ostringstream& md) {
  const std::vector<double> jump_s = {0.4, 1.0, 1.6, 2.2};
  const double duration_s = 2.8;
  md << "\n### Random 50 um jumps\n\n" << jump_s.size() << " jumps per seed (t = 0.4, 1.0, 1.6, 2.2 s), "
     << config.seeds << " seeds, ROI at lambda 1.2, " << duration_s
     << " s per seed. Re-acquired: an all-ok frame after a \"reacquired\" event before the next jump; loss to ok: "
        "from the first frame that reported the loss to that frame; wrong ok: ok poses > 2 px (scans "
        "straddling a jump excluded); lost bodies: 0 left arm, 1 right arm, at the "
        "first frame that reported the loss; searched: those lost at the last tracked frame before the first "
        "coarse scan (the bodies the coarse search looks for); ambiguous: coarse searches "
        "whose runner-up was above max_runner_up_ratio. A jump while the previous one is still searched for "
        "takes over that search.\n\n"
     << "| seed | jump | lost bodies | searched | coarse scans (ambiguous) | re-acquired | jump to loss s | "
        "loss to ok s | first ok px | wrong ok |\n|---|---|---|---|---|---|---|---|---|---|\n";
  int found = 0, total = 0, wrong_total = 0;
  double worst_time = 0;
  for (int seed = 1; seed <= config.seeds; ++seed) {
    const std::vector<Offset> offsets = JumpOffsets(seed, jump_s);
    if (std::getenv("SEMVIS_LIVE_EVAL_TRACE")) {
      for (const Offset& o : offsets) std::fprintf(stderr, "seed %d offset t %.3f x %.1f y %.1f rz %.2f\n", seed, o.t_s, o.x_um, o.y_um, o.rz_deg);
    }
    auto rig = StartRig(WaypointScenario(offsets, seed), RoiOptions(duration_s, config));
    struct Jump {
      double lost_s = NAN, ok_s = NAN, first_error = NAN;
      int coarse = 0, wrong = 0, ambiguous = 0;
      std::string lost_bodies;  // at the first frame that reported the loss
      std::string searched;     // the bodies lost at the last tracked frame before the first coarse scan
      bool reacquired = false;
    };
    std::vector<Jump> jumps(jump_s.size());
    std::string lost_now;
    RunRig(*rig, [&](const LiveStep& step) {
      const LiveFrame& f = step.frame;
      int k = -1;
      for (std::size_t j = 0; j < jump_s.size(); ++j) k += f.start_s + f.scan_s > jump_s[j];
      if (k < 0) return;
      Jump& jump = jumps[k];
      const bool straddles = f.start_s < jump_s[k] + 0.001;
      for (const LivePose& p : step.poses) {
        if (!straddles && p.result.status == TrackStatus::kOk && p.error_px > 2.0) ++jump.wrong;
      }
      if (std::isnan(jump.lost_s) && (f.event == "lost" || f.event == "searching")) {
        jump.lost_s = f.t_s;
        for (const LivePose& p : step.poses) {
          if (p.result.status == TrackStatus::kLost) jump.lost_bodies += (jump.lost_bodies.empty() ? "" : "+") + std::to_string(p.body);
        }
      }
      if (f.kind == LiveScanKind::kCoarse && jump.coarse == 0) jump.searched = lost_now;
      if (!step.poses.empty()) {
        lost_now.clear();
        for (const LivePose& p : step.poses) {
          if (p.result.status == TrackStatus::kLost) lost_now += (lost_now.empty() ? "" : "+") + std::to_string(p.body);
        }
      }
      jump.coarse += f.kind == LiveScanKind::kCoarse;
      jump.ambiguous += f.kind == LiveScanKind::kCoarse && f.detail.find("ambiguous") != std::string::npos;
      jump.reacquired |= f.event == "reacquired";
      if (jump.reacquired && std::isnan(jump.ok_s) && AllOk(step)) jump.ok_s = f.t_s, jump.first_error = WorstError(step);
    });
    for (std::size_t j = 0; j < jumps.size(); ++j) {
      const Jump& jump = jumps[j];
      ++total;
      found += !std::isnan(jump.ok_s);
      wrong_total += jump.wrong;
      if (!std::isnan(jump.ok_s)) worst_time = std::max(worst_time, jump.ok_s - jump.lost_s);
      md << "| " << seed << " | " << j + 1 << " | " << (std::isnan(jump.lost_s) ? "none" : jump.lost_bodies) << " | "
         << (jump.coarse ? jump.searched : "-") << " | " << jump.coarse << " (" << jump.ambiguous << ") | " << (std::isnan(jump.ok_s) ? "no" : "yes") << " | " << Fmt("%.3f", jump.lost_s - jump_s[j]) << " | "
         << Fmt("%.3f", jump.ok_s - jump.lost_s) << " | " << Fmt("%.2f", jump.first_error) << " | " << jump.wrong
         << " |\n" << std::flush;
    }
  }
  md << "\nRe-acquired " << found << " of " << total << " (goal >= 19 of 20); longest loss to ok "
     << Fmt("%.3f", worst_time) << " s; wrong ok poses " << wrong_total << ".\n";
}

void ReacquireSection(const Config& config, std::ostringstream& md) {
  md << "\n## Re-acquisition\n\n" << (config.charge_compute ? "Compute time charged" : "Compute time not charged")
     << " (the coarse search's Reacquire CPU time then delays the next scan).\n";
  OutOfFieldTable(config, md);
  JumpsTable(config, md);
}

// ---------------------------------------------------------------------------------------------
// faults: every kind at probability 0.2 per scan.

void FaultsSection(const Config& config, std::ostringstream& md) {
  const double speed = 28, duration_s = 2.0;
  const Scenario base = ReadScenario(kScenarios / "gripper_rectangle.json");
  const double full_hz = FullFrameHz(base);
  md << "\n## Scan faults\n\ngripper_rectangle.json at " << speed << " um/s, ROI at 5x the full-frame rate, "
     << duration_s << " s, each kind at probability 0.2 per scan (scan_faults.h defaults otherwise), "
     << config.seeds << " seeds; "
     << (config.charge_compute ? "compute time charged" : "compute time not charged")
     << ". Sums over seeds except the worst error. Injected: scans the injector damaged; recoveries: "
        "\"recovered\" and \"reacquired\" events; rescans: full frames after an incomplete scan.\n\n"
     << "| fault | frames | injected | worst ok px | mean ok px | ok poses | lost events | rescans | recoveries | "
        "coarse scans | ended normally |\n|---|---|---|---|---|---|---|---|---|---|---|\n";
  std::vector<std::pair<std::string, int>> kinds = {{"none", -1}};
  for (int k = 0; k < kScanFaultKindCount; ++k) kinds.push_back({ScanFaultKindName(kAllScanFaultKinds[k]), k});
  const char* only = std::getenv("SEMVIS_LIVE_EVAL_FAULT");  // diagnosis: one kind
  for (const auto& [name, k] : kinds) {
    if (only && name != only) continue;
    int frames = 0, injected = 0, ok = 0, lost = 0, rescans = 0, recoveries = 0, coarse = 0, normal = 0;
    double worst = 0, error_sum = 0;
    for (int seed = 1; seed <= config.seeds; ++seed) {
      ScanFaultOptions faults;
      faults.seed = seed;
      if (k >= 0) faults.SetProbability(kAllScanFaultKinds[k], 0.2);
      ScenarioOverrides o;
      o.speed_m_per_s = speed * kUm;
      o.path_start_s = config.path_start_s;
      o.seed = seed;
      auto rig = StartRig(ReadScenario(kScenarios / "gripper_rectangle.json", o),
                          Options(Mode::kRoiTarget, full_hz, duration_s, config), faults);
      const RunStats r = RunRig(*rig, [&](const LiveStep& step) {
        injected += rig->faults && !rig->faults->last_injected().empty();
        for (const LivePose& p : step.poses) {
          if (p.result.status == TrackStatus::kOk) worst = std::max(worst, p.error_px);
        }
      });
      frames += r.summary.frames;
      ok += r.summary.ok_poses;
      error_sum += r.summary.mean_error_px * r.summary.ok_poses;
      lost += r.summary.lost_events;
      rescans += r.rescans;
      recoveries += r.recoveries;
      coarse += r.coarse_frames;
      normal += !r.threw;
      if (r.threw) std::cerr << name << " seed " << seed << " threw: " << r.what << "\n";
    }
    md << "| " << name << " | " << frames << " | " << injected << " | " << Fmt("%.2f", worst) << " | "
       << Fmt("%.2f", ok ? error_sum / ok : NAN) << " | " << ok << " | " << lost << " | " << rescans << " | "
       << recoveries << " | " << coarse << " | " << normal << "/" << config.seeds << " |\n" << std::flush;
  }
  md << "\nGoal: worst ok-pose error <= 2 px for every kind, every session ends normally.\n";
}

// ---------------------------------------------------------------------------------------------

int Main(int argc, char** argv) {
  Config config;
  std::vector<std::string> sections;
  std::string doc_path;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has_value = i + 1 < argc;
    if (a == "--section" && has_value) {
      sections.push_back(argv[++i]);
    } else if (a == "--seeds" && has_value) {
      config.seeds = std::stoi(argv[++i]);
    } else if (a == "--motion-start" && has_value) {
      config.path_start_s = std::stod(argv[++i]);
    } else if (a == "--max-speed" && has_value) {
      config.max_speed_um_s = std::stod(argv[++i]);
    } else if (a == "--doc" && has_value) {
      doc_path = argv[++i];
    } else if (a == "--no-compute-time") {
      config.charge_compute = false;
    } else {
      std::cerr << "usage: semvis_live_eval [--section speeds|rate|reacquire|faults]... [--seeds N] "
                   "[--no-compute-time] [--motion-start S] [--max-speed UM_S] [--doc PATH]\n";
      return 2;
    }
  }
  SEMVIS_CHECK(config.seeds >= 1 && config.seeds <= 100, "--seeds " << config.seeds << ": need 1-100");
  if (sections.empty()) sections = {"speeds", "rate", "reacquire", "faults"};
  std::ostringstream md;
  const auto start = std::chrono::steady_clock::now();
  for (const std::string& s : sections) {
    std::ostringstream part;
    if (s == "speeds") {
      part << "\n## Tracking speed (Tables 4.6, 4.7)\n";
      SpeedsTable({"Table 4.6, circle", "gripper_circle.json", 2 * kPi * 60 * kUm}, config, part);
      SpeedsTable({"Table 4.7, rectangle", "gripper_rectangle.json", 2 * (150 + 100) * kUm}, config, part);
    } else if (s == "rate" || s == "static") {
      StaticTable(config, part);
      if (s == "rate") TargetsTable(config, part);
    } else if (s == "reacquire") {
      ReacquireSection(config, part);
    } else if (s == "faults") {
      FaultsSection(config, part);
    } else {
      std::cerr << "semvis_live_eval: --section " << s << ": expected speeds, rate, reacquire or faults\n";
      return 2;
    }
    std::cout << part.str() << std::flush;
    md << part.str();
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  md << "\n(" << Fmt("%.0f", seconds) << " s wall time for these sections.)\n";
  if (!doc_path.empty()) WriteFileAtomic(doc_path, md.str());
  return 0;
}

}  // namespace
}  // namespace semvis

int main(int argc, char** argv) {
  return semvis::eval::RunMain("semvis_live_eval", semvis::Main, argc, argv);
}
