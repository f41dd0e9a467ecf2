// `semvis simulate SCENARIO.json -o DIR`: renders a scenario with the simulated SEM and
// writes DIR/frame_NNNN.tif (16- or 8-bit TIFF with the scan metadata), DIR/camera.json,
// DIR/ground_truth.jsonl (one line per frame and body: the drifted camera_from_model at the
// frame's middle scan time) and DIR/frame_NNNN_lines.json (the start time and dwell of every
// scanned line of that frame). Every file is written atomically (temporary + rename), and a
// frame's truth and line times are on disk before its TIFF, so an interrupted run never leaves
// a frame that looks complete without them. ground_truth.jsonl is rewritten whole after each
// frame (a few hundred bytes per frame and body).
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/calib/calibration_source.h"
#include "semvis/camera/camera_io.h"
#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/core/image_io.h"
#include "semvis/core/log.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis::apps {
namespace {

std::string FrameName(int k) {
  char name[32];
  std::snprintf(name, sizeof(name), "frame_%04d.tif", k);
  return name;
}

// Up to `count` frame indices spread evenly over [0, frames).
std::vector<int> SheetFrames(int frames, int count) {
  std::vector<int> picks;
  if (frames <= count) {
    for (int k = 0; k < frames; ++k) picks.push_back(k);
    return picks;
  }
  for (int i = 0; i < count; ++i) picks.push_back(static_cast<int>((static_cast<long>(i) * (frames - 1)) / (count - 1)));
  return picks;
}

}  // namespace

int RunSimulate(int argc, char** argv) {
  CLI::App app("Render a scenario with the simulated SEM: TIFF frames with scan metadata, "
               "ground-truth poses, line times and the camera",
               "semvis simulate");
  std::string scenario_path, out_dir, sheet_path;
  std::optional<int> frames;
  std::optional<std::uint64_t> seed;
  std::optional<double> speed_um_s, dwell_ns;
  int sheet_columns = 4, sheet_count = 8;
  app.add_option("scenario", scenario_path, "scenario JSON file (see scenarios/)")->required();
  app.add_option("-o,--output", out_dir, "output folder (created)")->required();
  app.add_option("--frames", frames, "number of frames (overrides the scenario)")->check(CLI::PositiveNumber);
  app.add_option("--seed", seed, "noise seed (overrides the scenario)")->check(CLI::NonNegativeNumber);
  std::string calibration_file;
  app.add_option("--calibration", calibration_file,
                 "optics.json (semvis optics-fit: lambda, d_o) or calib.json (semvis calibrate: the camera, "
                 "at the scenario's image size) in place of the scenario's optics or camera");
  app.add_option("--speed-um-s", speed_um_s, "speed of every rectangle/circle path (um/s)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--dwell-ns", dwell_ns, "pixel dwell time (ns, overrides the scenario)")
      ->check(CLI::PositiveNumber);
  app.add_option("--contact-sheet", sheet_path, "also write a PNG contact sheet of a few frames");
  app.add_option("--contact-columns", sheet_columns, "columns of the contact sheet")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--contact-frames", sheet_count, "frames on the contact sheet (spread evenly)")
      ->check(CLI::Range(2, 64))
      ->capture_default_str();
  if (const auto exit_code = Parse(app, argc, argv)) return *exit_code;
  CheckOutputFolder(out_dir);
  if (!sheet_path.empty()) CheckOutputFile(sheet_path);

  ScenarioOverrides overrides;
  overrides.frames = frames;
  overrides.seed = seed;
  if (speed_um_s) overrides.speed_m_per_s = *speed_um_s / 1e6;
  if (dwell_ns) overrides.dwell_s = *dwell_ns / 1e9;
  Scenario scenario = ReadScenario(scenario_path, overrides);
  if (!calibration_file.empty()) ApplyCalibration(ReadCalibrationSource(calibration_file), &scenario);

  // Every file goes to a hidden sibling folder first, and into OUT only when all are written.
  PartialFolder out_folder(out_dir);
  const std::filesystem::path& dir = out_folder.dir();
  WriteCameraFile(dir / "camera.json", scenario.scene.camera);

  SimulatedSem sem(scenario.scene, scenario.sem);
  const ScanRequest request = scenario.FrameRequest();
  const std::vector<int> sheet_frames = SheetFrames(scenario.frames, sheet_count);
  std::vector<ImageU16> sheet;
  std::string ground_truth;
  for (int k = 0; k < scenario.frames; ++k) {
    if (scenario.frame_interval_s > 0) sem.AdvanceTo(scenario.sem.start_s + k * scenario.frame_interval_s);
    const ScanResult scan = sem.Scan(request);

    const double t_mid = scan.MidTime();
    const Eigen::Vector2d drift = sem.DriftM(t_mid);
    for (const BodyPose& body : sem.GroundTruth(t_mid)) {
      nlohmann::json line = {{"frame", k},
                             {"file", FrameName(k)},
                             {"body", body.name},
                             {"time_s", t_mid},
                             {"frame_start_s", scan.start_s},
                             {"frame_duration_s", scan.duration_s},
                             {"pose", PoseToJsonValue(body.camera_from_model)},
                             {"drift_m", {drift.x(), drift.y()}}};
      ground_truth += line.dump() + "\n";
    }
    WriteFileAtomic(dir / "ground_truth.jsonl", ground_truth);

    nlohmann::json lines = nlohmann::json::array();
    for (const ScanLine& l : scan.lines) {
      lines.push_back({l.region, l.v, l.u_begin, l.u_end, l.start_s, l.dwell_s});
    }
    // Truth and line times first, the frame last: every frame on disk has both.
    const std::string frame_lines = nlohmann::json({{"frame", k},
                                                    {"start_s", scan.start_s},
                                                    {"duration_s", scan.duration_s},
                                                    {"columns", {"region", "v", "u_begin", "u_end", "start_s", "dwell_s"}},
                                                    {"lines", lines}})
                                        .dump();
    std::string lines_name = FrameName(k);
    lines_name.replace(lines_name.rfind(".tif"), 4, "_lines.json");
    WriteFileAtomic(dir / lines_name, frame_lines + "\n");
    WriteSemTiff(dir / FrameName(k), scan.image, scan.metadata, scenario.sem.noise.bit_depth);
    if (!sheet_path.empty() && std::find(sheet_frames.begin(), sheet_frames.end(), k) != sheet_frames.end()) {
      sheet.push_back(scan.image);
    }
    LogProgress("simulate", k + 1, scenario.frames);
  }
  EndProgress();
  out_folder.Commit();
  if (!sheet_path.empty()) WriteImage(sheet_path, ContactSheet(sheet, sheet_columns));

  nlohmann::json summary = {{"scenario", scenario_path},
                            {"output", out_dir},
                            {"frames", scenario.frames},
                            {"bodies", scenario.scene.bodies.size()},
                            {"width", Width(scenario.scene.camera)},
                            {"height", Height(scenario.scene.camera)},
                            {"dwell_s", scenario.dwell_s},
                            {"end_time_s", sem.now_s()}};
  if (!sheet_path.empty()) summary["contact_sheet"] = sheet_path;
  std::printf("%s\n", summary.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
