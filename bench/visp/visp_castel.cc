// bench_visp_castel: the semvis side of the real-video comparison with ViSP (issue 12,
// "Defaults on data we did not make"); scripts/visp_castel.sh drives it.
//
//   compare:  two POSES.jsonl of one sequence (`semvis track` and visp_track_images, both
//             camera_from_model) -> per-frame agreement and status counts as one JSON object,
//             and an overlay PNG of one frame at each tracker's pose (visible model edges).
//   diagnose: runs the semvis Tracker (defaults, or --options) over the images and, for the
//             chosen frames, tabulates its last iteration per model edge: samples, found edges,
//             weights and residuals, and how much each edge adds to the weighted residual RMS
//             that the loss test compares with LossOptions::max_rms_px.
//
// Agreement between two poses: the mean and max image distance (px) between the model points
// on the edges visible at pose A (sampled every 3 px), projected at A and at B; the rotation
// angle of R_A^T R_B (deg) and |t_A - t_B| (metres). No ViSP here: this is C++20 and links
// semvis only.
#include <CLI/CLI.hpp>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

#include "semvis/camera/camera_io.h"
#include "semvis/camera/camera_json.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"
#include "semvis/mesh/cao.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/track/overlay.h"
#include "semvis/track/tracker.h"
#include "semvis/track/tracker_io.h"

namespace semvis::visp_bench {
namespace {

constexpr double kDegPerRad = 180.0 / 3.14159265358979323846;

struct PoseRecord {
  SE3 camera_from_model;
  bool ok = true;
};

// frame -> pose of body 0 from a POSES.jsonl.
std::map<int, PoseRecord> ReadPoses(const std::string& path) {
  std::ifstream in(path);
  SEMVIS_CHECK_IO(in.good(), path << ": cannot open");
  std::map<int, PoseRecord> poses;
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
    SEMVIS_CHECK(j.contains("frame") && j["frame"].is_number_integer(), where << ": no integer \"frame\"");
    if (j.value("body", 0) != 0) continue;
    PoseRecord r;
    r.camera_from_model = PoseFromJsonValue(j, where);
    r.ok = j.value("status", std::string("ok")) == "ok";
    poses[j["frame"].get<int>()] = r;
  }
  SEMVIS_CHECK(!poses.empty(), path << ": no poses");
  return poses;
}

EdgeModel LoadModel(const std::string& path, CaoReadResult* cao) {
  *cao = ReadCao(path);
  return BuildEdgeModel(cao->mesh);
}

struct Agreement {
  double mean_px = 0, max_px = 0, rotation_deg = 0, translation_m = 0;
};

Agreement Compare(const Camera& camera, const EdgeModel& model, const SE3& a, const SE3& b) {
  SamplingOptions sampling;
  sampling.spacing_px = 3;
  sampling.border_px = 0;
  std::vector<double> spacing;
  std::vector<EdgeSample> samples;
  SampleVisibleEdges(camera, std::span<const EdgeModel>(&model, 1), std::span<const SE3>(&a, 1), sampling, &spacing,
                     &samples);
  Agreement g;
  for (const EdgeSample& s : samples) {
    const double d = (Project(camera, b * s.p_in_model) - Project(camera, a * s.p_in_model)).norm();
    g.mean_px += d;
    g.max_px = std::max(g.max_px, d);
  }
  if (!samples.empty()) g.mean_px /= static_cast<double>(samples.size());
  g.rotation_deg = (a.so3().Inverse() * b.so3()).Log().norm() * kDegPerRad;
  g.translation_m = (a.translation() - b.translation()).norm();
  return g;
}

void WriteOverlay(const std::string& path, const Camera& camera, const EdgeModel& model, const SE3& pose,
                  const SemImage& image) {
  Tracker tracker(camera, {model}, {pose}, TrackerOptions{});
  WriteImage(path, DrawTrackerOverlay(image.pixels.view(), tracker));
}

int RunCompare(const std::string& camera_file, const std::string& model_file, const std::string& a_file,
               const std::string& b_file, const std::string& image_file, int overlay_frame,
               const std::string& out_dir, const std::string& per_frame_file) {
  const Camera camera = ReadCameraFile(camera_file);
  CaoReadResult cao;
  const EdgeModel model = LoadModel(model_file, &cao);
  const std::map<int, PoseRecord> a = ReadPoses(a_file), b = ReadPoses(b_file);
  nlohmann::json summary;
  int frames = 0, a_lost = 0, b_lost = 0;
  Agreement mean, worst, last;
  std::string per_frame;
  for (const auto& [frame, ra] : a) {
    auto it = b.find(frame);
    if (it == b.end()) continue;
    const Agreement g = Compare(camera, model, ra.camera_from_model, it->second.camera_from_model);
    ++frames;
    a_lost += ra.ok ? 0 : 1;
    b_lost += it->second.ok ? 0 : 1;
    mean.mean_px += g.mean_px;
    mean.rotation_deg += g.rotation_deg;
    mean.translation_m += g.translation_m;
    worst.mean_px = std::max(worst.mean_px, g.mean_px);
    worst.max_px = std::max(worst.max_px, g.max_px);
    worst.rotation_deg = std::max(worst.rotation_deg, g.rotation_deg);
    worst.translation_m = std::max(worst.translation_m, g.translation_m);
    last = g;
    per_frame += nlohmann::json({{"frame", frame}, {"mean_px", g.mean_px}, {"max_px", g.max_px},
                                 {"rotation_deg", g.rotation_deg}, {"translation_m", g.translation_m},
                                 {"a_ok", ra.ok}, {"b_ok", it->second.ok}})
                     .dump() +
                 "\n";
  }
  SEMVIS_CHECK(frames > 0, a_file << " and " << b_file << ": no frame in common");
  summary = {{"frames", frames},
             {"a_lost", a_lost},
             {"b_lost", b_lost},
             {"mean_image_distance_px", mean.mean_px / frames},
             {"worst_frame_mean_image_distance_px", worst.mean_px},
             {"max_image_distance_px", worst.max_px},
             {"mean_rotation_deg", mean.rotation_deg / frames},
             {"max_rotation_deg", worst.rotation_deg},
             {"mean_translation_mm", mean.translation_m / frames * 1e3},
             {"max_translation_mm", worst.translation_m * 1e3},
             {"last_frame_mean_image_distance_px", last.mean_px},
             {"model_triangles", model.mesh.triangles.size()},
             {"model_faces", cao.faces}};
  if (!per_frame_file.empty()) WriteFileAtomic(per_frame_file, per_frame);
  if (!image_file.empty()) {
    SEMVIS_CHECK(a.contains(overlay_frame) && b.contains(overlay_frame),
                 "--overlay-frame " << overlay_frame << ": not in both pose files");
    CreateDirectories(out_dir);
    const SemImage image = ReadSemImage(image_file);
    WriteOverlay((std::filesystem::path(out_dir) / "overlay_a.png").string(), camera, model,
                 a.at(overlay_frame).camera_from_model, image);
    WriteOverlay((std::filesystem::path(out_dir) / "overlay_b.png").string(), camera, model,
                 b.at(overlay_frame).camera_from_model, image);
  }
  std::printf("%s\n", summary.dump().c_str());
  return 0;
}

// Index of the model edge nearest to a model point (the sample lies on it).
int EdgeOf(const EdgeModel& model, const Eigen::Vector3d& p) {
  int best = -1;
  double best_d = 1e300;
  for (int e = 0; e < static_cast<int>(model.edges.size()); ++e) {
    const Eigen::Vector3d a = model.mesh.vertices[model.edges[e].v0], b = model.mesh.vertices[model.edges[e].v1];
    const double s = std::clamp((p - a).dot(b - a) / std::max((b - a).squaredNorm(), 1e-300), 0.0, 1.0);
    const double d = (a + s * (b - a) - p).norm();
    if (d < best_d) {
      best_d = d;
      best = e;
    }
  }
  return best;
}

std::string EdgeName(const EdgeModel& model, const CaoReadResult& cao, int e) {
  const MeshEdge& edge = model.edges[e];
  std::string name = cao.face_names[cao.triangle_face[edge.t0]];
  if (edge.t1 >= 0 && cao.triangle_face[edge.t1] != cao.triangle_face[edge.t0]) {
    name += "/" + cao.face_names[cao.triangle_face[edge.t1]];
  }
  const Eigen::Vector3d a = model.mesh.vertices[edge.v0] * 1e3, b = model.mesh.vertices[edge.v1] * 1e3;
  char buf[160];
  std::snprintf(buf, sizeof(buf), " %s (%.0f,%.0f,%.0f)-(%.0f,%.0f,%.0f) mm", EdgeClassName(edge.edge_class), a.x(),
                a.y(), a.z(), b.x(), b.y(), b.z());
  return name + buf;
}

int RunDiagnose(const std::string& camera_file, const std::string& model_file, const std::string& init_file,
                const std::string& options_file, const std::vector<int>& frames_wanted,
                const std::vector<std::string>& images) {
  const Camera camera = ReadCameraFile(camera_file);
  CaoReadResult cao;
  const EdgeModel model = LoadModel(model_file, &cao);
  TrackerOptions options;
  if (!options_file.empty()) options = ReadTrackerOptions(options_file);
  Tracker tracker(camera, {model}, {ReadPoseFile(init_file)}, options);
  const int last_wanted = *std::max_element(frames_wanted.begin(), frames_wanted.end());
  for (int f = 0; f < static_cast<int>(images.size()) && f <= last_wanted; ++f) {
    const SemImage image = ReadSemImage(images[f]);
    const TrackResult result = tracker.Track(image.pixels.view());
    const BodyTrackResult& r = result.bodies[0];
    if (std::find(frames_wanted.begin(), frames_wanted.end(), f) == frames_wanted.end()) continue;
    const auto& samples = tracker.last_samples();
    const auto& obs = tracker.last_observations();
    const auto& weights = tracker.last_weights();
    struct Row {
      int samples = 0, found = 0, clear = 0, used = 0, far = 0;
      double sum_abs = 0, wd2 = 0, w = 0;
    };
    std::map<int, Row> rows;
    Row total;
    for (std::size_t i = 0; i < samples.size(); ++i) {
      Row& row = rows[EdgeOf(model, samples[i].p_in_model)];
      const EdgeObservation& o = obs[i];
      const double w = weights[i], d = o.distance_px;
      for (Row* x : {&row, &total}) {
        ++x->samples;
        if (!o.found) continue;
        ++x->found;
        if (o.strength >= options.loss.found_contrast * o.background) ++x->clear;
        if (w > 0) ++x->used;
        if (std::abs(d) > 3) ++x->far;
        x->sum_abs += std::abs(d);
        x->wd2 += w * d * d;
        x->w += w;
      }
    }
    std::printf("frame %d: status %s%s%s, rms %.2f px, %d samples, %d used, found fraction %.2f, %d iterations, "
                "%d direction(s) held by the weak-direction prior\n",
                f, TrackStatusName(r.status), r.reason.empty() ? "" : " (",
                r.reason.empty() ? "" : (r.reason + ")").c_str(), r.rms_px, r.samples, r.used, r.found_fraction,
                r.iterations, r.prior_directions);
    std::printf("  last iteration, before its update: sum w d^2 / sum w = %.2f px^2 (rms %.2f px); "
                "%d of %d found edges lie over 3 px away\n",
                total.w > 0 ? total.wd2 / total.w : 0.0, total.w > 0 ? std::sqrt(total.wd2 / total.w) : 0.0, total.far,
                total.found);
    std::printf("  | edge | samples | found | clear (>= %.0fx background) | used | mean abs d px | > 3 px | "
                "share of sum w d^2 |\n  |---|---|---|---|---|---|---|---|\n",
                options.loss.found_contrast);
    std::vector<std::pair<double, int>> order;
    for (const auto& [e, row] : rows) order.emplace_back(-row.wd2, e);
    std::sort(order.begin(), order.end());
    for (const auto& [key, e] : order) {
      const Row& row = rows[e];
      std::printf("  | %s | %d | %d | %d | %d | %.2f | %d | %.1f%% |\n", e >= 0 ? EdgeName(model, cao, e).c_str() : "?",
                  row.samples, row.found, row.clear, row.used, row.found > 0 ? row.sum_abs / row.found : 0.0, row.far,
                  total.wd2 > 0 ? 100.0 * row.wd2 / total.wd2 : 0.0);
    }
  }
  return 0;
}

int Main(int argc, char** argv) {
  CLI::App app("semvis side of the ViSP real-video comparison (scripts/visp_castel.sh)", "bench_visp_castel");
  app.require_subcommand(1);
  std::string camera_file, model_file, a_file, b_file, image_file, out_dir = ".", per_frame_file, init_file,
      options_file;
  int overlay_frame = 0;
  std::vector<int> frames_wanted;
  std::vector<std::string> images;
  CLI::App* compare = app.add_subcommand("compare", "agreement of two pose files, overlays of one frame");
  compare->add_option("--camera", camera_file, "camera JSON")->required();
  compare->add_option("--model", model_file, ".cao model")->required();
  compare->add_option("--a", a_file, "POSES.jsonl A (semvis)")->required();
  compare->add_option("--b", b_file, "POSES.jsonl B (ViSP)")->required();
  compare->add_option("--overlay-image", image_file, "image of --overlay-frame: write overlay_a.png, overlay_b.png");
  compare->add_option("--overlay-frame", overlay_frame, "frame of the overlays")->capture_default_str();
  compare->add_option("--out-dir", out_dir, "folder of the overlays")->capture_default_str();
  compare->add_option("--per-frame", per_frame_file, "write the per-frame agreement (JSON lines)");
  CLI::App* diagnose = app.add_subcommand("diagnose", "per-edge samples, weights and residuals of the semvis tracker");
  diagnose->add_option("--camera", camera_file, "camera JSON")->required();
  diagnose->add_option("--model", model_file, ".cao model")->required();
  diagnose->add_option("--init", init_file, "initial pose JSON")->required();
  diagnose->add_option("--options", options_file, "tracker options JSON (default: the defaults)");
  std::string frames_text = "0";
  diagnose->add_option("--frames", frames_text, "frames to tabulate, comma-separated")->capture_default_str();
  diagnose->add_option("images", images, "image files in order")->required();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  frames_wanted.clear();
  for (const std::string& f : CLI::detail::split(frames_text, ',')) {
    try {
      frames_wanted.push_back(std::stoi(f));
    } catch (const std::exception&) {
      SEMVIS_CHECK(false, "--frames: '" << f << "' is not a frame number");
    }
  }
  if (compare->parsed()) {
    return RunCompare(camera_file, model_file, a_file, b_file, image_file, overlay_frame, out_dir, per_frame_file);
  }
  return RunDiagnose(camera_file, model_file, init_file, options_file, frames_wanted, images);
}

}  // namespace
}  // namespace semvis::visp_bench

int main(int argc, char** argv) {
  try {
    return semvis::visp_bench::Main(argc, argv);
  } catch (const semvis::InvalidArgument& e) {
    std::fprintf(stderr, "bench_visp_castel: %s\n", semvis::WithoutLocation(e.what()));
    return 2;
  } catch (const semvis::IoError& e) {
    std::fprintf(stderr, "bench_visp_castel: %s\n", semvis::WithoutLocation(e.what()));
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_visp_castel: %s\n", e.what());
    return 1;
  }
}
