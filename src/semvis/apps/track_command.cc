// `semvis track`: model-based edge tracking of one or more rigid bodies through an image
// sequence (thesis ch. 4). Poses stream to a JSON-lines file, flushed per frame.
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "semvis/apps/cli.h"
#include "semvis/apps/commands.h"
#include "semvis/camera/camera_io.h"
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

}  // namespace

int RunTrack(int argc, char** argv) {
  CLI::App app("Track rigid bodies (STL models) through SEM images by model-based edge "
               "tracking (thesis ch. 4). Writes one JSON line per frame and body.",
               "semvis track");
  std::string camera_file, options_file, overlay_dir, output;
  std::vector<std::string> models, inits, images;
  bool se2 = false;
  SemOptics optics;
  app.add_option("--camera", camera_file, "camera JSON (perspective or parallel); omit to derive "
                 "it from the images' SEM metadata and the calibration (--lambda, --offset)");
  app.add_option("--lambda", optics.lambda_per_m, "calibrated scale lambda of eq. 3.7, 1/m")->capture_default_str();
  app.add_option("--offset", optics.offset_m, "calibrated offset d_o of eq. 3.7, m")->capture_default_str();
  app.add_option("--model", models, "STL model of a body (repeat for several bodies)")->required();
  app.add_option("--init", inits, "pose JSON (camera_from_model) of each body at the first image")->required();
  app.add_flag("--se2", se2, "track in SE(2) with the parallel camera (planar objects, sec. 4.5)");
  app.add_option("--options", options_file, "tracker options JSON (see semvis/track/tracker_io.h)");
  app.add_option("--overlay", overlay_dir, "write each frame with model edges and samples to this folder");
  app.add_option("-o,--output", output, "POSES.jsonl to write")->required();
  app.add_option("images", images, "image files in order (TIFF/PNG/PGM, 8 or 16 bit)")->required();
  if (auto code = Parse(app, argc, argv)) return *code;

  SEMVIS_CHECK(models.size() == inits.size(),
               models.size() << " --model but " << inits.size() << " --init: give one pose per body");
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
    poses.push_back(ReadPoseFile(inits[i]));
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
  for (std::size_t f = 0; f < images.size(); ++f) {
    const SemImage image = f == 0 ? std::move(first) : ReadSemImage(images[f]);
    SEMVIS_CHECK(image.pixels.width() == Width(camera) && image.pixels.height() == Height(camera),
                 images[f] << ": image size differs from the camera's");
    const TrackResult result = tracker.Track(image.pixels.view());
    for (std::size_t b = 0; b < result.bodies.size(); ++b) {
      out << TrackLineJson(static_cast<int>(f), static_cast<int>(b), result.bodies[b]) << '\n';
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
  std::printf("{\"frames\": %zu, \"bodies\": %zu, \"frames_with_lost_bodies\": %d, \"output\": \"%s\"}\n",
              images.size(), models.size(), lost_frames, output.c_str());
  return kExitOk;
}

}  // namespace semvis::apps
