// `semvis track`: model-based edge tracking of one or more rigid bodies through an image
// sequence (thesis ch. 4). Poses stream to a JSON-lines file, flushed per frame.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/calib/calibration_source.h"
#include "semvis/camera/camera_io.h"
#include "semvis/camera/camera_json.h"
#include "semvis/camera/sem_optics.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/paths.h"
#include "semvis/core/image_io.h"
#include "semvis/core/log.h"
#include "semvis/mesh/cao.h"
#include "semvis/mesh/stl.h"
#include "semvis/microscope/replay.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/track/force_sensing.h"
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
  double sum_um = 0, max_um = 0, sum_deg = 0, max_deg = 0, sum_px = 0, max_px = 0;
  int count = 0;
  // Mean image distance of the body's tracked edge points between estimate and truth: where
  // on the image the model is off (the origin's translation alone says little when the origin
  // is out of view and the rotation is slightly off).
  void AddImage(const Camera& camera, const Tracker& tracker, int body, const SE3& estimate,
                const SE3& truth) {
    const double d = MeanSampleDisplacementPx(camera, tracker.last_samples(), body, estimate, truth);
    if (std::isnan(d)) return;
    sum_px += d;
    max_px = std::max(max_px, d);
  }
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

// Metres per pixel at the body's model origin.
double PixelSizeM(const Camera& camera, const SE3& camera_from_model) {
  return PixelSizeAt(camera, camera_from_model.translation());
}

// What the one-paragraph summary reports per body: frames ok, the tracker's own precision
// (sigma of x and y from the pose covariance, averaged over ok frames) and the sample counts.
struct BodyStats {
  int ok_frames = 0;
  int prior_frames = 0;      // the weak-direction prior held at least one direction
  long protected_samples = 0;
  double sigma_x_m = 0, sigma_y_m = 0, pixel_m = 0;
  long samples = 0, used = 0, iterations = 0;
  void Add(const BodyTrackResult& r, const Camera& camera, const Eigen::Vector3d& centre_in_model) {
    iterations += r.iterations;
    prior_frames += r.prior_directions > 0;
    protected_samples += r.protected_samples;
    if (r.status != TrackStatus::kOk) return;
    ++ok_frames;
    // Camera x-y covariance of the body's centre from the body-frame twist covariance (first
    // order, SE(3) and SE(2) alike: force_sensing.h).
    const Eigen::Matrix2d lateral = PointInCamera(ToTrackedPose(0, 0, r), centre_in_model).covariance;
    sigma_x_m += std::sqrt(std::max(0.0, lateral(0, 0)));
    sigma_y_m += std::sqrt(std::max(0.0, lateral(1, 1)));
    pixel_m += PixelSizeM(camera, r.camera_from_model);
    samples += r.samples;
    used += r.used;
  }
};

std::string Fixed(double value, int digits) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(digits);
  s << value;
  return s.str();
}

// One paragraph of plain text for a person: frames tracked, precision, error against the
// ground truth when known, and the speed measured around Tracker::Track.
// Which priors and constraints shaped the poses (issue 12: never silently).
std::string PriorsSentence(const TrackerOptions& options, const Camera& camera,
                           const ConstraintSet& constraints, const std::vector<BodyStats>& stats,
                           std::size_t frames) {
  std::ostringstream p;
  p << " Priors: motion along the optical axis "
    << (options.se2 ? "excluded (SE(2))"
                    : IsParallel(camera) ? "fixed (unobservable under parallel projection)"
                                         : options.optical_axis_constraint ? "fixed (optical_axis_constraint)"
                                                                           : "free");
  p << "; weak-direction prior ";
  if (options.weak_direction_sigma_px <= 0) {
    p << "off";
  } else {
    p << "(directions determined worse than " << Fixed(options.weak_direction_sigma_px, 2) << " px) held";
    for (std::size_t b = 0; b < stats.size(); ++b) {
      p << (b ? "," : "") << " body " << b << " in " << stats[b].prior_frames << "/" << frames << " frames";
    }
  }
  p << "; constraints: ";
  if (constraints.empty()) p << "none";
  for (std::size_t i = 0; i < constraints.constraints.size(); ++i) {
    const TrackConstraint& c = constraints.constraints[i];
    p << (i ? ", " : "") << ConstraintTypeName(c.type) << " (body " << c.body;
    if (c.other_body >= 0) p << " with body " << c.other_body;
    p << ")";
  }
  long protected_samples = 0;
  for (const BodyStats& s : stats) protected_samples += s.protected_samples;
  p << "; " << protected_samples << " high-leverage samples kept against the rejection.";
  return p.str();
}

std::string SummaryParagraph(std::size_t frames, const std::vector<BodyStats>& stats,
                             const std::vector<ErrorStats>& errors, double track_seconds,
                             bool se2) {
  std::ostringstream p;
  long iterations = 0;
  p << "Tracked " << stats.size() << " bod" << (stats.size() == 1 ? "y" : "ies") << " through "
    << frames << " frames in " << (se2 ? "SE(2)" : "SE(3)") << ".";
  for (std::size_t b = 0; b < stats.size(); ++b) {
    const BodyStats& s = stats[b];
    iterations += s.iterations;
    p << " Body " << b << ": " << s.ok_frames << "/" << frames << " frames ok";
    if (s.ok_frames > 0) {
      const double n = s.ok_frames, pixel_m = s.pixel_m / n;
      p << ", " << s.samples / s.ok_frames << " samples (" << s.used / s.ok_frames
        << " used) per frame, precision of its centre sigma x " << Fixed(s.sigma_x_m / n * 1e9, 1) << " nm ("
        << Fixed(s.sigma_x_m / n / pixel_m, 3) << " px), sigma y " << Fixed(s.sigma_y_m / n * 1e9, 1)
        << " nm (" << Fixed(s.sigma_y_m / n / pixel_m, 3) << " px) from the pose covariance";
    }
    if (b < errors.size() && errors[b].count > 0) {
      const ErrorStats& e = errors[b];
      p << ", image error of its edge points against the ground truth mean " << Fixed(e.sum_px / e.count, 3)
        << " px, max " << Fixed(e.max_px, 3) << " px; model origin lateral error mean " << Fixed(e.sum_um / e.count, 2)
        << " um, max " << Fixed(e.max_um, 2) << " um, rotation mean "
        << Fixed(e.sum_deg / e.count, 3) << " deg";
    }
    p << ".";
  }
  const double per_frame_ms = frames > 0 ? track_seconds * 1e3 / frames : 0.0;
  p << " Speed: " << Fixed(per_frame_ms, 2) << " ms per frame for all bodies ("
    << Fixed(iterations > 0 ? track_seconds * 1e3 / iterations : 0.0, 3)
    << " ms per body-iteration, " << iterations << " body-iterations), excluding file reading.";
  return p.str();
}

}  // namespace

int RunTrack(int argc, char** argv) {
  CLI::App app("Track rigid bodies (STL models) through SEM images by model-based edge "
               "tracking (thesis ch. 4). Writes one JSON line per frame and body.",
               "semvis track");
  std::string camera_file, options_file, overlay_dir, output, ground_truth_file, summary_file;
  std::vector<std::string> models, inits, images;
  bool se2 = false;
  SemOptics optics;
  app.add_option("--camera", camera_file, "camera JSON (perspective or parallel); omit to derive "
                 "it from the images' SEM metadata and the calibration (--lambda, --offset)");
  app.add_option("--lambda", optics.lambda_per_m, "calibrated scale lambda of eq. 3.7, 1/m")->capture_default_str();
  app.add_option("--offset", optics.offset_m, "calibrated offset d_o of eq. 3.7, m")->capture_default_str();
  std::string calibration_file;
  app.add_option("--calibration", calibration_file,
                 "optics.json (semvis optics-fit: lambda, d_o, camera from the metadata) or calib.json "
                 "(semvis calibrate: its camera, at its image size); instead of --camera, --lambda, --offset");
  app.add_option("--model", models, "STL model of a body (repeat for several bodies)")->required();
  app.add_option("--init", inits, "pose JSON (camera_from_model) of each body at the first image");
  app.add_option("--ground-truth", ground_truth_file,
                 "ground_truth.jsonl of `semvis simulate`: initial poses from its first frame when "
                 "--init is not given, and the error against it in the summary (bodies in file order)");
  app.add_flag("--se2", se2, "track in SE(2) with the parallel camera (planar objects, sec. 4.5)");
  app.add_option("--options", options_file, "tracker options JSON (see semvis/track/tracker_io.h)");
  std::string constraints_file;
  app.add_option("--constraints", constraints_file,
                 "constraints JSON (sec. 4.4: planar, optical_axis, linked, kinematics, direction, "
                 "inequality; bodies by index or model file stem; see semvis/track/tracker_io.h)");
  bool compensate_scan = false;
  app.add_flag("--compensate-scan-motion", compensate_scan,
               "compensate the motion during each frame's scan (constant velocity of the last two "
               "frames; needs each image's FRAME_lines.json line times, as `semvis simulate` writes)");
  app.add_option("--overlay", overlay_dir, "write each frame with model edges and samples to this folder");
  app.add_option("--summary", summary_file,
                 "write a one-paragraph text summary (frames tracked, precision, error against "
                 "--ground-truth, speed) to this file");
  app.add_option("-o,--output", output, "POSES.jsonl to write")->required();
  app.add_option("images", images, "image files in order (TIFF/PNG/PGM, 8 or 16 bit)")->required();
  if (auto code = Parse(app, argc, argv)) return *code;
  CheckOutputFile(output);
  if (!summary_file.empty()) CheckOutputFile(summary_file);
  if (!overlay_dir.empty()) CheckOutputFolder(overlay_dir);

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
  if (compensate_scan) options.scan_compensation = true;

  std::vector<EdgeModel> edge_models;
  std::vector<SE3> poses;
  for (std::size_t i = 0; i < models.size(); ++i) {
    // A ViSP .cao model (mesh/cao.h) or an STL, by the file's extension.
    TriangleMesh mesh;
    if (IsCaoPath(models[i])) {
      CaoReadResult cao = ReadCao(models[i]);
      for (const std::string& w : cao.warnings) LogWarning(w);  // each names file:line
      mesh = std::move(cao.mesh);
    } else {
      StlReadResult stl = ReadStl(models[i]);
      for (const std::string& w : stl.warnings) LogWarning(models[i] + ": " + w);
      mesh = std::move(stl.mesh);
    }
    try {
      edge_models.push_back(BuildEdgeModel(std::move(mesh), options.edge_classes));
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
  SEMVIS_CHECK(camera_file.empty() || calibration_file.empty(), "give --camera or --calibration, not both");
  if (!camera_file.empty()) {
    camera = ReadCameraFile(camera_file);
  } else if (!calibration_file.empty()) {
    const SemMetadata& m = first.metadata;
    auto known = [](double x) { return std::isfinite(x) ? std::optional<double>(x) : std::nullopt; };
    camera = ReadCalibrationSource(calibration_file)
                 .CameraFor(first.pixels.width(), first.pixels.height(), known(m.magnification),
                            known(m.working_distance_m), options.se2);
  } else {
    SEMVIS_CHECK(optics.Check(), "--lambda and --offset must be finite and positive");
    camera = CameraFromMetadata(first, images[0], options.se2, optics);
  }
  SEMVIS_CHECK(first.pixels.width() == Width(camera) && first.pixels.height() == Height(camera),
               images[0] << ": image is " << first.pixels.width() << "x" << first.pixels.height()
                         << " but the camera is " << Width(camera) << "x" << Height(camera));
  ConstraintSet constraints;
  if (!constraints_file.empty()) {
    std::vector<std::string> names;
    for (const std::string& m : models) names.push_back(std::filesystem::path(m).stem().string());
    constraints = ReadConstraints(constraints_file, names, options.se2);
  }
  Tracker tracker = [&] {
    try {
      return Tracker(camera, std::move(edge_models), poses, options, constraints);
    } catch (const InvalidArgument& e) {
      if (constraints_file.empty()) throw;
      SEMVIS_CHECK(false, constraints_file << ": " << e.what());
      throw;
    }
  }();
  // Overlays go to a hidden sibling folder and into --overlay when every image is tracked.
  std::optional<PartialFolder> overlays;
  if (!overlay_dir.empty()) overlays.emplace(overlay_dir);

  // Poses stream to OUTPUT.partial and take their name only when every image is tracked.
  PartialFile out(output);
  int lost_frames = 0;
  int timed_frames = 0;
  std::vector<ErrorStats> errors(models.size());
  std::vector<BodyStats> stats(models.size());
  double track_seconds = 0;
  for (std::size_t f = 0; f < images.size(); ++f) {
    const SemImage image = f == 0 ? std::move(first) : ReadSemImage(images[f]);
    SEMVIS_CHECK(image.pixels.width() == Width(camera) && image.pixels.height() == Height(camera),
                 images[f] << ": image size differs from the camera's");
    // Scan times from the frame's sidecar (`semvis simulate` writes FRAME_lines.json): the pose
    // then refers to the frame's middle time and the scan's shear is compensated.
    const std::optional<FrameTimes> times = ReadFrameTimes(images[f], image.pixels.height());
    if (times) ++timed_frames;
    const auto start = std::chrono::steady_clock::now();
    const TrackResult result = times ? tracker.Track(image.pixels.view(), times->mid_s, times->row_times_s)
                                     : tracker.Track(image.pixels.view());
    track_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    for (std::size_t b = 0; b < result.bodies.size(); ++b) {
      out.WriteLine(TrackLineJson(static_cast<int>(f), static_cast<int>(b), result.bodies[b]));
      auto gt = truth.poses.find({static_cast<int>(f), static_cast<int>(b)});
      if (gt != truth.poses.end()) {
        errors[b].Add(result.bodies[b].camera_from_model, gt->second);
        errors[b].AddImage(camera, tracker, static_cast<int>(b), result.bodies[b].camera_from_model, gt->second);
      }
      stats[b].Add(result.bodies[b], camera, tracker.models()[b].centre_in_model);
      if (result.bodies[b].status == TrackStatus::kLost) {
        LogWarning("frame " + std::to_string(f) + " body " + std::to_string(b) + ": lost: " +
                   result.bodies[b].reason);
      }
    }
    if (!result.AllOk()) ++lost_frames;
    if (!overlay_dir.empty()) {
      char name[64];
      std::snprintf(name, sizeof(name), "overlay_%05zu.png", f);
      WriteImage(overlays->dir() / name, DrawTrackerOverlay(image.pixels.view(), tracker));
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
                          {"mean_image_error_px", e.sum_px / e.count},
                          {"max_image_error_px", e.max_px},
                          {"mean_lateral_error_um", e.sum_um / e.count},
                          {"max_lateral_error_um", e.max_um},
                          {"mean_rotation_error_deg", e.sum_deg / e.count},
                          {"max_rotation_error_deg", e.max_deg}});
    }
    summary["error_vs_ground_truth"] = per_body;
  }
  if (!summary_file.empty()) {
    WriteFileAtomic(summary_file,
                    SummaryParagraph(images.size(), stats, errors, track_seconds, options.se2) +
                        PriorsSentence(options, camera, constraints, stats, images.size()) +
                        " Scan-time compensation: " +
                        (timed_frames == 0 ? std::string("off (no FRAME_lines.json line times)")
                                           : std::to_string(timed_frames) + "/" + std::to_string(images.size()) +
                                                 " frames with line times" +
                                                 (options.scan_compensation ? "" : ", not asked for (--compensate-scan-motion)")) +
                        ".\n");
  }
  if (overlays) overlays->Commit();
  out.Commit();
  std::printf("%s\n", summary.dump().c_str());
  return kExitOk;
}

}  // namespace semvis::apps
