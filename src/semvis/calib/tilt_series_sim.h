// Simulated tilt series with ground truth, for the calibration tests, semvis_calib_eval and
// bench_calib (header only: it drives the simulator of semvis::microscope, which semvis::calib
// does not link; its users link both).
//
// The scenario file's microscope block may be overridden (size, magnification, working
// distance, noise seed) before parsing; every frame is scanned at its frame time (full frame,
// StretchToU8). Truth: the scene camera's focal length and principal point, each frame's
// stage tilt (the rotation of camera_from_model relative to frame 0 about image x, degrees,
// plus the first frame's angle0 from the scenario).
#pragma once

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <vector>

#include "semvis/core/file.h"
#include "semvis/features/features.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis {

struct TiltSeriesSimOptions {
  std::optional<int> size_px;  // width = height
  std::optional<double> magnification;
  std::optional<double> working_distance_mm;
  std::optional<std::uint64_t> seed;
  std::optional<int> frames;
  std::optional<double> step_deg;
  std::optional<double> dwell_ns;
  // Multiplies every length of the specimen generator (size, thickness, spacing, bumps,
  // roughness), e.g. 100 / M to keep the 100x specimen's look in pixels at magnification M.
  double specimen_scale = 1.0;
  bool shot_noise = true;
  // Radial distortion of the scan, pixels at the image corner (microscope/simulated_sem.h);
  // 0: none.
  double distortion_corner_px = 0;
  // Merged into the scenario JSON last (RFC 7386), for experiments on the contrast model.
  nlohmann::json patch = nlohmann::json::object();
};

struct SimulatedTiltSeries {
  std::vector<ImageU8> images;
  std::vector<double> tilts_deg;          // stage tilts (truth)
  std::vector<double> relative_tilts_deg;  // measured on the ground-truth poses, vs frame 0
  double f_px = 0;
  Eigen::Vector2d principal_point_px = Eigen::Vector2d::Zero();
  double pixel_size_m = 0;
  double magnification = 0;
  double working_distance_m = 0;
  Camera camera;
  std::vector<SE3> camera_from_model;        // body 0, per frame
  std::shared_ptr<const TriangleMesh> mesh;  // body 0
};

inline SimulatedTiltSeries SimulateTiltSeries(const std::filesystem::path& scenario_path,
                                              const TiltSeriesSimOptions& o = {}) {
  nlohmann::json j = nlohmann::json::parse(ReadFile(scenario_path));
  auto& m = j["microscope"];
  if (o.size_px) m["width"] = m["height"] = *o.size_px;
  if (o.magnification) m["magnification"] = *o.magnification;
  if (o.working_distance_mm) m["working_distance_mm"] = *o.working_distance_mm;
  if (o.seed) m["seed"] = *o.seed;
  if (o.frames) j["sequence"]["frames"] = *o.frames;
  if (o.dwell_ns) m["dwell_ns"] = *o.dwell_ns;
  if (!o.shot_noise) m["shot_noise"] = false;
  if (o.specimen_scale != 1.0) {
    for (auto& [key, value] : j["bodies"][0]["options"].items()) {
      if (key.size() > 3 && key.compare(key.size() - 3, 3, "_um") == 0) {
        value = value.get<double>() * o.specimen_scale;
      }
    }
    auto& body = j["bodies"][0];
    if (body.contains("texture") && body["texture"].contains("grain_um")) {
      body["texture"]["grain_um"] = body["texture"]["grain_um"].get<double>() * o.specimen_scale;
    }
  }
  {
    // Each frame must be scanned between two tilt steps: the step period and the frame
    // interval become 1.5 scan times when a scan is longer than the scenario's period.
    const double pixels = m.value("width", 512) * m.value("height", 512);
    const double scan_s = 1.5 * pixels * m.value("dwell_ns", 500.0) * 1e-9 + 1.0;
    auto& motion = j["bodies"][0]["trajectory"][0];
    if (motion.value("step_period_s", 0.0) < scan_s) {
      motion["step_period_s"] = scan_s;
      j["sequence"]["frame_interval_s"] = scan_s;
    }
  }
  if (o.step_deg) j["bodies"][0]["trajectory"][0]["step_deg"] = *o.step_deg;
  if (o.distortion_corner_px != 0) m["distortion_corner_px"] = o.distortion_corner_px;
  j.merge_patch(o.patch);
  const Scenario scenario =
      ParseScenario(j.dump(), scenario_path.string(), scenario_path.parent_path());
  SimulatedSem sem(scenario.scene, scenario.sem);
  const ScanRequest request = scenario.FrameRequest();
  SimulatedTiltSeries out;
  out.camera = sem.RequestCamera(request);
  const auto& pc = std::get<PerspectiveCamera>(out.camera);
  out.f_px = pc.fu;
  out.principal_point_px = Eigen::Vector2d(pc.u0, pc.v0);
  out.pixel_size_m = scenario.scene.pixel_size_m;
  out.magnification = scenario.scene.magnification;
  out.working_distance_m = scenario.scene.working_distance_m;
  out.mesh = scenario.scene.bodies[0].mesh;
  const double angle0 = j["bodies"][0]["trajectory"][0].value("angle0_deg", 0.0);
  SO3 first;
  for (int k = 0; k < scenario.frames; ++k) {
    sem.AdvanceTo(scenario.sem.start_s + k * scenario.frame_interval_s);
    const ScanResult scan = sem.Scan(request);
    out.images.push_back(StretchToU8(scan.image));
    out.camera_from_model.push_back(sem.GroundTruth(scan.MidTime())[0].camera_from_model);
    const SO3 r = out.camera_from_model.back().so3();
    if (k == 0) first = r;
    const Eigen::Vector3d w = (r * first.Inverse()).Log();
    out.relative_tilts_deg.push_back(w.x() * 180.0 / M_PI);
    out.tilts_deg.push_back(angle0 + out.relative_tilts_deg.back());
  }
  return out;
}

}  // namespace semvis
