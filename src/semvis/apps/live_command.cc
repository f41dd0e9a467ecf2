// `semvis live SCENARIO [--roi] [--target-hz H] [--duration S] [--seed N] -o DIR`: the closed
// loop scan -> track -> plan -> scan (live/live_session.h) on the simulated SEM, from the true
// poses at the start. DIR/poses.jsonl (one line per tracked frame and body, as `semvis track`
// writes, plus "t_s", "error_px" and "error_m" against the simulator's truth, and "truth", the
// simulator's camera_from_model at t_s as {"rotation", "translation"}) and
// DIR/frames.jsonl (one line per scan) stream line by line into *.partial files that are
// renamed when the session ends, so a file under its final name is always complete. A summary
// JSON line goes to stdout.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/calib/calibration_source.h"
#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/core/log.h"
#include "semvis/live/live_io.h"
#include "semvis/live/live_session.h"
#include "semvis/microscope/scan_faults.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/tracker_io.h"

namespace semvis::apps {

int RunLive(int argc, char** argv) {
  CLI::App app("Live closed-loop tracking on the simulated SEM: scan, track, plan the next "
               "regions of interest, scan again (thesis sec. 4.6), with re-acquisition after loss",
               "semvis live");
  std::string scenario_path, out_dir, options_path, constraints_path;
  std::vector<std::string> fault_args;
  bool roi = false, no_compute_time = false, independent = false;
  double target_hz = 0.0, duration_s = 1.0, full_frame_period_s = 0.0;
  std::optional<std::uint64_t> seed;
  std::optional<double> speed_um_s, motion_start_s;
  app.add_option("scenario", scenario_path, "scenario JSON file (see scenarios/)")->required();
  app.add_option("-o,--output", out_dir, "output folder (created): poses.jsonl, frames.jsonl")->required();
  app.add_flag("--roi", roi, "scan regions of interest chosen from the pose's information (sec. 4.6)");
  app.add_option("--target-hz", target_hz, "ROI: frame rate to plan for (0: fixed lambda 1.2)")->capture_default_str();
  app.add_option("--duration", duration_s, "session length on the microscope's clock (s)")->capture_default_str();
  app.add_option("--full-frame-period", full_frame_period_s, "ROI: a full frame at least this often (s; 0: never)")
      ->capture_default_str();
  app.add_option("--seed", seed, "noise seed (overrides the scenario)")->check(CLI::NonNegativeNumber);
  std::string calibration_file;
  app.add_option("--calibration", calibration_file,
                 "optics.json (semvis optics-fit: lambda, d_o) or calib.json (semvis calibrate: the camera, "
                 "at the scenario's image size) in place of the scenario's optics or camera");
  app.add_option("--speed-um-s", speed_um_s, "speed of every rectangle/circle path (um/s)");
  app.add_option("--motion-start", motion_start_s,
                 "start time of every rectangle/circle path (s; at rest before): start tracking at rest");
  app.add_option("--options", options_path, "tracker options JSON (tracker_io.h)");
  app.add_option("--constraints", constraints_path, "constraints JSON (bodies by scenario name or index)");
  app.add_option("--fault", fault_args,
                 "inject scan faults, KIND:PROBABILITY per scan (dropped_lines, region_timeout, partial_scan, "
                 "charging_burst, beam_blanked; repeatable; adds to the scenario's \"faults\")");
  app.add_flag("--independent-bodies", independent,
               "after a loss, search only the lost bodies (default: all, as one rigid group)");
  app.add_flag("--no-compute-time", no_compute_time,
               "do not charge the host's compute time to the simulated clock (deterministic runs)");
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;
  SEMVIS_CHECK(std::isfinite(duration_s) && duration_s > 0, "--duration " << duration_s << ": need a positive, finite time");
  SEMVIS_CHECK(std::isfinite(target_hz) && target_hz >= 0, "--target-hz " << target_hz << ": need >= 0, finite");
  SEMVIS_CHECK(std::isfinite(full_frame_period_s) && full_frame_period_s >= 0,
               "--full-frame-period " << full_frame_period_s << ": need >= 0, finite");
  SEMVIS_CHECK(!speed_um_s || (std::isfinite(*speed_um_s) && *speed_um_s >= 0),
               "--speed-um-s " << *speed_um_s << ": need >= 0, finite");
  SEMVIS_CHECK(target_hz == 0 || roi, "--target-hz needs --roi (full frames scan at the dwell's rate)");

  ScenarioOverrides overrides;
  overrides.seed = seed;
  if (speed_um_s) overrides.speed_m_per_s = *speed_um_s / 1e6;
  SEMVIS_CHECK(!motion_start_s || (std::isfinite(*motion_start_s) && *motion_start_s >= 0),
               "--motion-start " << *motion_start_s << ": need >= 0, finite");
  overrides.path_start_s = motion_start_s;
  Scenario scenario = ReadScenario(scenario_path, overrides);
  if (!calibration_file.empty()) ApplyCalibration(ReadCalibrationSource(calibration_file), &scenario);
  SEMVIS_CHECK(!scenario.scene.bodies.empty(), scenario_path << ": no bodies to track");
  for (const std::string& arg : fault_args) {
    const std::size_t colon = arg.find(':');
    SEMVIS_CHECK(colon != std::string::npos, "--fault " << arg << ": expected KIND:PROBABILITY, e.g. beam_blanked:0.05");
    const ScanFaultKind kind = ParseScanFaultKind(arg.substr(0, colon));
    double p = NAN;
    try {
      std::size_t used = 0;
      p = std::stod(arg.substr(colon + 1), &used);
      if (used != arg.size() - colon - 1) p = NAN;
    } catch (const std::exception&) {
    }
    SEMVIS_CHECK(p >= 0 && p <= 1, "--fault " << arg << ": the probability must be a number in [0, 1]");
    scenario.faults.SetProbability(kind, p);
  }
  if (seed) scenario.faults.seed = *seed;

  LiveOptions options = LiveOptions::Default();
  if (!options_path.empty()) options.tracker = ReadTrackerOptions(options_path, options.tracker);
  options.planner = RegionPlannerOptions::FromTracker(options.tracker);
  options.roi = roi;
  options.target_hz = target_hz;
  options.duration_s = duration_s;
  options.full_frame_period_s = full_frame_period_s;
  options.charge_compute = !no_compute_time;
  options.search_together = !independent;

  // Output paths first: nothing is simulated for a folder we cannot write.
  const std::filesystem::path dir(out_dir);
  CreateDirectories(dir);
  PartialFile poses_file(dir / "poses.jsonl"), frames_file(dir / "frames.jsonl");

  SimulatedSem sem(scenario.scene, scenario.sem);
  // Faults go between the loop and the microscope, as a real controller's would.
  std::optional<FaultInjectingController> injector;
  if (scenario.faults.Enabled()) injector.emplace(sem, scenario.faults);
  ScanController& controller = injector ? static_cast<ScanController&>(*injector) : sem;
  const ScanRequest full = ScanRequest::FullFrame(Width(scenario.scene.camera), Height(scenario.scene.camera),
                                                  scenario.dwell_s);
  const ScanRequest coarse = LiveSession::CoarseRequest(full, options.coarse_step, options.coarse_dwell_s);
  std::vector<EdgeModel> models;
  std::vector<std::string> names;
  for (const SceneBody& body : scenario.scene.bodies) {
    models.push_back(BuildEdgeModel(*body.mesh, options.tracker.edge_classes));
    names.push_back(body.name);
  }
  std::vector<SE3> initial;
  for (const BodyPose& p : sem.GroundTruth(sem.now_s() + 0.5 * sem.EstimateDuration(full))) {
    initial.push_back(p.camera_from_model);
  }
  const ConstraintSet constraints =
      constraints_path.empty() ? ConstraintSet{} : ReadConstraints(constraints_path, names, options.tracker.se2);
  auto truth = [&sem](double t_s) {
    std::vector<SE3> poses;
    for (const BodyPose& p : sem.GroundTruth(t_s)) poses.push_back(p.camera_from_model);
    return poses;
  };
  LiveSession session(controller, full, sem.RequestCamera(full), sem.RequestCamera(coarse), std::move(models),
                      std::move(initial), options, constraints, truth);

  bool warned = false;
  const LiveSummary summary = RunLiveSession(session, controller, [&](const LiveStep& step) {
    std::string frame_line = LiveFrameLineJson(step.frame);
    if (injector && !injector->last_injected().empty()) {  // what the injector did, reported or not
      nlohmann::json kinds = nlohmann::json::array();
      for (ScanFaultKind k : injector->last_injected()) kinds.push_back(ScanFaultKindName(k));
      frame_line.pop_back();
      frame_line += ",\"injected\":" + kinds.dump() + "}";
    }
    frames_file.WriteLine(frame_line);
    const std::vector<SE3> true_poses = step.poses.empty() ? std::vector<SE3>{} : truth(step.frame.t_s);
    for (const LivePose& pose : step.poses) poses_file.WriteLine(LivePoseLineJson(step, pose, true_poses));
    if (!warned && !session.target_reachable()) {
      std::ostringstream message;
      message.precision(3);
      message << "--target-hz " << target_hz << " is out of reach even with the smallest useful regions; running at "
              << "the best reachable rate, about " << session.best_reachable_hz() << " Hz";
      LogWarning(message.str());
      warned = true;
    }
  });
  poses_file.Commit();
  frames_file.Commit();

  double reacquire_max_s = 0.0;
  for (double t : summary.reacquire_times_s) reacquire_max_s = std::max(reacquire_max_s, t);
  const nlohmann::json out = {{"scenario", scenario_path},
                              {"mode", roi ? "roi" : "full"},
                              {"frames", summary.frames},
                              {"tracked_to_end", summary.tracked_to_end},
                              {"mean_measured_hz", summary.mean_measured_hz},
                              {"mean_error_px", summary.mean_error_px},
                              {"max_error_px", summary.max_error_px},
                              {"ok_poses", summary.ok_poses},
                              {"lost_events", summary.lost_events},
                              {"reacquisitions", summary.reacquisitions},
                              {"max_reacquire_s", reacquire_max_s},
                              {"target_reachable", session.target_reachable()},
                              {"output", dir.string()}};
  std::printf("%s\n", out.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
