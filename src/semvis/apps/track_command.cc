// `semvis track`: model-based edge tracking of one or more rigid bodies through an image
// sequence (thesis ch. 4). Poses stream to a JSON-lines file, flushed per frame.
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/camera/camera_io.h"
#include "semvis/camera/camera_json.h"
#include "semvis/camera/sem_optics.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"
#include "semvis/core/log.h"
#include "semvis/mesh/stl.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/track/overlay.h"
#include "semvis/track/tracker_io.h"

namespace semvis::apps {
namespace {

// Camera from the first image's SEM metadata and a calibration (SemOptics JSON-free flags).
Camera CameraFromMetadata(const SemImage& image, const std::string& file, bool parallel,
                          const SemOptics& optics) {
  const SemMetadata& m = image.metadata;
  SEMVIS_CHECK(std::isfinite(m.magnification) && std::isfinite(m.working_distance_m),
               file << ": no magnification / working distance in the image metadata; give --camera");
  const int w = image.pixels.width(), h = image.pixels.height();
  if (parallel) return optics.Parallel(m.magnification, m.working_distance_m, w, h);
  return optics.Perspective(m.magnification, m.working_distance_m, w, h);
}

// Poses of every body per frame from a simulator ground_truth.jsonl ("frame", "body" name,
// "pose" camera_from_model), bodies in order of first appearance.
struct GroundTruth {
  std::vector<std::string> bodies;
  std::map<std::pair<int, int>, SE3> poses;  // (frame, body index)
};

GroundTruth ReadGroundTruth(const std::string& path) {
  std::ifstream in(path);
  SEMVIS_CHECK_IO(in.good(), path << ": cannot open");
  GroundTruth gt;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    const std::string where = path + ":" + std::to_string(number);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(line);
    } catch (const nlohmann::json::parse_error&) {
      SEMVIS_CHECK(false, where << ": not a JSON line");
    }
    SEMVIS_CHECK(j.contains("frame") && j["frame"].is_number_integer() && j.contains("body") &&
                     j["body"].is_string() && j.contains("pose"),
                 where << ": expected \"frame\", \"body\" and \"pose\"");
    const std::string name = j["body"].get<std::string>();
    auto it = std::find(gt.bodies.begin(), gt.bodies.end(), name);
    const int body = static_cast<int>(it - gt.bodies.begin());
    if (it == gt.bodies.end()) gt.bodies.push_back(name);
    gt.poses[{j["frame"].get<int>(), body}] = PoseFromJsonValue(j["pose"], where + ": pose");
  }
  SEMVIS_CHECK(!gt.bodies.empty(), path << ": no poses");
  return gt;
}

struct ErrorStats {
  double sum_um = 0, max_um = 0, sum_deg = 0, max_deg = 0;
  int count = 0;
  void Add(const SE3& estimate, const SE3& truth) {
    const double t_um = (estimate.translation() - truth.translation()).head<2>().norm() * 1e6;
    const double r_deg = (truth.so3().Inverse() * estimate.so3()).Log().norm() * 180.0 / 3.14159265358979323846;
    sum_um += t_um;
    sum_deg += r_deg;
    max_um = std::max(max_um, t_um);
    max_deg = std::max(max_deg, r_deg);
    ++count;
  }
};

}  // namespace

int RunTrack(int argc, char** argv) {
  CLI::App app("Track rigid bodies (STL models) through SEM images by model-based edge "
               "tracking (thesis ch. 4). Writes one JSON line per frame and body.",
               "semvis track");
  std::string camera_file, options_file, overlay_dir, output, ground_truth_file;
  std::vector<std::string> models, inits, images;
  bool se2 = false;
  SemOptics optics;
  app.add_option("--camera", camera_file, "camera JSON (perspective or parallel); omit to derive "
                 "it from the images' SEM metadata and the calibration (--lambda, --offset)");
  app.add_option("--lambda", optics.lambda_per_m, "calibrated scale lambda of eq. 3.7, 1/m")->capture_default_str();
  app.add_option("--offset", optics.offset_m, "calibrated offset d_o of eq. 3.7, m")->capture_default_str();
  app.add_option("--model", models, "STL model of a body (repeat for several bodies)")->required();
  app.add_option("--init", inits, "pose JSON (camera_from_model) of each body at the first image");
  app.add_option("--ground-truth", ground_truth_file,
                 "ground_truth.jsonl of `semvis simulate`: initial poses from its first frame when "
                 "--init is not given, and the error against it in the summary (bodies in file order)");
  app.add_flag("--se2", se2, "track in SE(2) with the parallel camera (planar objects, sec. 4.5)");
  app.add_option("--options", options_file, "tracker options JSON (see semvis/track/tracker_io.h)");
  app.add_option("--overlay", overlay_dir, "write each frame with model edges and samples to this folder");
  app.add_option("-o,--output", output, "POSES.jsonl to write")->required();
  app.add_option("images", images, "image files in order (TIFF/PNG/PGM, 8 or 16 bit)")->required();
  if (auto code = Parse(app, argc, argv)) return *code;

  GroundTruth truth;
  if (!ground_truth_file.empty()) truth = ReadGroundTruth(ground_truth_file);
  if (inits.empty()) {
    SEMVIS_CHECK(!ground_truth_file.empty(), "give --init (one pose per body) or --ground-truth");
    SEMVIS_CHECK(truth.bodies.size() == models.size(),
                 ground_truth_file << ": has " << truth.bodies.size() << " bodies but " << models.size()
                                   << " --model were given");
  } else {
    SEMVIS_CHECK(models.size() == inits.size(),
                 models.size() << " --model but " << inits.size() << " --init: give one pose per body");
  }
  TrackerOptions options;
  if (!options_file.empty()) options = ReadTrackerOptions(options_file);
  if (se2) options.se2 = true;

  std::vector<EdgeModel> edge_models;
  std::vector<SE3> poses;
  for (std::size_t i = 0; i < models.size(); ++i) {
    StlReadResult stl = ReadStl(models[i]);
    for (const std::string& w : stl.warnings) LogWarning(models[i] + ": " + w);
    try {
      edge_models.push_back(BuildEdgeModel(std::move(stl.mesh), options.edge_classes));
    } catch (const InvalidArgument& e) {
      SEMVIS_CHECK(false, models[i] << ": " << e.what());
    }
    if (!inits.empty()) {
      poses.push_back(ReadPoseFile(inits[i]));
    } else {
      auto it = truth.poses.find({0, static_cast<int>(i)});
      SEMVIS_CHECK(it != truth.poses.end(), ground_truth_file << ": no pose of body " << i << " at frame 0");
      poses.push_back(it->second);
    }
  }
  SemImage first = ReadSemImage(images[0]);
  Camera camera;
  if (!camera_file.empty()) {
    camera = ReadCameraFile(camera_file);
  } else {
    SEMVIS_CHECK(optics.Check(), "--lambda and --offset must be finite and positive");
    camera = CameraFromMetadata(first, images[0], options.se2, optics);
  }
  SEMVIS_CHECK(first.pixels.width() == Width(camera) && first.pixels.height() == Height(camera),
               images[0] << ": image is " << first.pixels.width() << "x" << first.pixels.height()
                         << " but the camera is " << Width(camera) << "x" << Height(camera));
  Tracker tracker(camera, std::move(edge_models), poses, options);
  if (!overlay_dir.empty()) CreateDirectories(overlay_dir);

  std::ofstream out(output, std::ios::trunc);
  SEMVIS_CHECK_IO(out.good(), output << ": cannot open for writing");
  int lost_frames = 0;
  std::vector<ErrorStats> errors(models.size());
  for (std::size_t f = 0; f < images.size(); ++f) {
    const SemImage image = f == 0 ? std::move(first) : ReadSemImage(images[f]);
    SEMVIS_CHECK(image.pixels.width() == Width(camera) && image.pixels.height() == Height(camera),
                 images[f] << ": image size differs from the camera's");
    const TrackResult result = tracker.Track(image.pixels.view());
    for (std::size_t b = 0; b < result.bodies.size(); ++b) {
      out << TrackLineJson(static_cast<int>(f), static_cast<int>(b), result.bodies[b]) << '\n';
      auto gt = truth.poses.find({static_cast<int>(f), static_cast<int>(b)});
      if (gt != truth.poses.end()) errors[b].Add(result.bodies[b].camera_from_model, gt->second);
      if (result.bodies[b].status == TrackStatus::kLost) {
        LogWarning("frame " + std::to_string(f) + " body " + std::to_string(b) + ": lost: " +
                   result.bodies[b].reason);
      }
    }
    out.flush();  // a crash loses nothing already tracked
    SEMVIS_CHECK_IO(out.good(), output << ": write failed");
    if (!result.AllOk()) ++lost_frames;
    if (!overlay_dir.empty()) {
      char name[64];
      std::snprintf(name, sizeof(name), "overlay_%05zu.png", f);
      WriteImage(std::filesystem::path(overlay_dir) / name, DrawTrackerOverlay(image.pixels.view(), tracker));
    }
    LogProgress("track", static_cast<long>(f + 1), static_cast<long>(images.size()));
  }
  EndProgress();
  nlohmann::json summary = {{"frames", images.size()}, {"bodies", models.size()},
                             {"frames_with_lost_bodies", lost_frames}, {"output", output}};
  if (!ground_truth_file.empty()) {
    nlohmann::json per_body = nlohmann::json::array();
    for (const ErrorStats& e : errors) {
      if (e.count == 0) continue;
      per_body.push_back({{"frames", e.count},
                          {"mean_lateral_error_um", e.sum_um / e.count},
                          {"max_lateral_error_um", e.max_um},
                          {"mean_rotation_error_deg", e.sum_deg / e.count},
                          {"max_rotation_error_deg", e.max_deg}});
    }
    summary["error_vs_ground_truth"] = per_body;
  }
  std::printf("%s\n", summary.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
