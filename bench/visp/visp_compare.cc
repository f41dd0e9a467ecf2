// Side by side: ViSP's model-based edge tracker (vpMbGenericTracker, edge features only) and
// the semvis Tracker on the same simulated SEM frames (issue 4, "Side by side with ViSP").
//
// Sequences are rendered in-process by the simulated SEM from scenario files; all bodies of a
// scenario move together and are tracked as one merged rigid model. Both trackers start from
// the ground truth of frame 0 perturbed by the same offset: a camera-frame translation and a
// rotation about the optical axis through the "centre" (the mean of the model points on the
// edges visible at frame 0). ViSP gets our perspective intrinsics (px = fu, py = fv, u0, v0),
// the model as a .cao file (cao_model.h) and 8-bit frames (16-bit counts mapped linearly by
// the first frame's 0.5 / 99.5 percentiles). On a parallel-projection sequence ViSP can only
// fake u = k x + u0 by a pinhole with a huge focal length f at depth Z = f / k: its poses are
// shifted along the optical axis by Z - z_ref (z_ref the true depth of the centre at frame 0)
// going in and back coming out; the error of that approximation itself is printed.
//
// Errors against the ground truth at each frame's middle scan time: the position error of the
// centre (x-y and z, camera frame, um), the rotation angle of R_est R_gt^T and its component
// about the optical axis (deg), and the mean image distance (px, our camera) between the model
// points on the edges visible at the true pose, projected at the estimate and at the truth
// (the truth is the pose at the frame's middle scan time, so on moving sequences the scan-time
// shear adds to it). A frame is "off track" when that distance reaches --lost-px or the tracker
// has no pose; error statistics are over all frames with a pose. Times are wall-clock per Track call (image
// conversion to 8 bits excluded), on whatever core runs this: use taskset for one core.
#include <CLI/CLI.hpp>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <limits>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <cstdint>
#include <optional>
#include <span>
#include <sstream>
#include <string>
#include <vector>

#include "cao_model.h"
#include "visp_edge_tracker.h"
#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/log.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/tracker.h"
#include "semvis/track/tracker_io.h"
#include "semvis/core/image_io.h"
#include "semvis/track/overlay.h"

namespace semvis::visp_bench {
namespace {

struct Frame {
  ImageU16 image;
  SE3 camera_from_model;  // ground truth at the frame's middle scan time
  std::vector<Eigen::Vector3d> check_points;  // model points on the edges visible at the truth
};

struct Sequence {
  std::string name;
  Camera camera;
  TriangleMesh mesh;  // all bodies merged: they move together in these scenarios
  std::vector<Frame> frames;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // mean of frame 0's check points, model frame
};

// Renders a scenario; `force_parallel` replaces its projection by the parallel model, and
// `rectangle_um_s` > 0 adds a 30 x 20 um rectangle path at that speed to every body.
Sequence Render(const std::filesystem::path& path, const std::string& name, int frames,
                bool force_parallel, double rectangle_um_s, std::optional<std::uint64_t> seed) {
  nlohmann::json j = nlohmann::json::parse(ReadFile(path, 1 << 20));
  if (force_parallel) j["microscope"]["projection"] = "parallel";
  if (rectangle_um_s > 0) {
    for (nlohmann::json& b : j["bodies"]) {
      b["trajectory"] = {{{"type", "rectangle"}, {"width_um", 30}, {"height_um", 20}, {"speed_um_s", rectangle_um_s},
                          {"axis_u", {1, 0, 0}}, {"axis_v", {0, 1, 0}}}};
    }
  }
  ScenarioOverrides overrides;
  overrides.frames = frames;
  overrides.seed = seed;
  const Scenario scenario = ParseScenario(j.dump(), path.string(), path.parent_path(), overrides);
  SimulatedSem sem(scenario.scene, scenario.sem);
  Sequence seq;
  seq.name = name;
  seq.camera = scenario.scene.camera;
  std::vector<TriangleMesh> meshes;
  for (const SceneBody& b : scenario.scene.bodies) meshes.push_back(*b.mesh);
  seq.mesh = Merge(meshes);
  const ScanRequest request = scenario.FrameRequest();
  const std::vector<EdgeModel> edge_model = {BuildEdgeModel(seq.mesh)};
  SamplingOptions sampling;
  sampling.spacing_px = 3;
  std::vector<double> spacing;
  std::vector<EdgeSample> samples;
  for (int k = 0; k < scenario.frames; ++k) {
    if (scenario.frame_interval_s > 0) sem.AdvanceTo(scenario.sem.start_s + k * scenario.frame_interval_s);
    ScanResult scan = sem.Scan(request);
    const std::vector<BodyPose> truth = sem.GroundTruth(scan.MidTime());
    for (const BodyPose& b : truth) {
      SEMVIS_CHECK_RUNTIME((b.camera_from_model.matrix() - truth[0].camera_from_model.matrix()).norm() < 1e-12,
                           path << ": bodies move apart; this benchmark tracks them as one rigid model");
    }
    const SE3 pose = truth[0].camera_from_model;
    SampleVisibleEdges(seq.camera, edge_model, std::span<const SE3>(&pose, 1), sampling, &spacing, &samples);
    SEMVIS_CHECK_RUNTIME(samples.size() >= 10, path << ": frame " << k << ": the model is not in view");
    std::vector<Eigen::Vector3d> points;
    for (const EdgeSample& e : samples) points.push_back(e.p_in_model);
    seq.frames.push_back({std::move(scan.image), pose, std::move(points)});
    LogProgress(name, k + 1, scenario.frames);
  }
  EndProgress();
  for (const Eigen::Vector3d& p : seq.frames[0].check_points) seq.centre += p;
  seq.centre /= static_cast<double>(seq.frames[0].check_points.size());
  return seq;
}

// truth perturbed by a rotation about the model centre and a camera-frame translation.
SE3 Perturb(const SE3& truth, const Eigen::Vector3d& centre_in_model, const Eigen::Vector3d& offset_m,
            const Eigen::Vector3d& rotation_rad) {
  const SO3 r = SO3::Exp(rotation_rad);
  const Eigen::Vector3d c = truth * centre_in_model;
  return SE3(r * truth.so3(), r.matrix() * (truth.translation() - c) + c + offset_m);
}

struct FrameError {
  double xy_um = 0, z_um = 0, rotation_deg = 0, in_plane_deg = 0, reprojection_px = 0;
};

FrameError Compare(const Sequence& seq, int frame, const SE3& estimate) {
  const SE3& truth = seq.frames[frame].camera_from_model;
  FrameError e;
  const Eigen::Vector3d d = estimate * seq.centre - truth * seq.centre;
  e.xy_um = d.head<2>().norm() * 1e6;
  e.z_um = std::abs(d.z()) * 1e6;
  const Eigen::Matrix3d r = estimate.rotation() * truth.rotation().transpose();
  const Eigen::AngleAxisd aa(r);
  e.rotation_deg = aa.angle() * 180.0 / M_PI;
  e.in_plane_deg = std::abs(aa.angle() * aa.axis().z()) * 180.0 / M_PI;  // about the optical axis
  double sum = 0;
  const std::vector<Eigen::Vector3d>& points = seq.frames[frame].check_points;
  for (const Eigen::Vector3d& p : points) {
    sum += (Project(seq.camera, estimate * p) - Project(seq.camera, truth * p)).norm();
  }
  e.reprojection_px = sum / static_cast<double>(points.size());
  return e;
}

struct RunSummary {
  std::string tracker, sequence;
  int frames = 0;
  int held = 0;               // frames with a finite pose (statistics are over these)
  int over = 0;               // frames with reprojection >= lost_px (or no pose)
  int first_lost = -1;        // the first of them, -1 if none
  int self_lost = 0;          // frames the tracker itself flagged (semvis lost / ViSP exception)
  int first_self_lost = -1;
  std::string self_lost_reason;
  double mean_ms = 0, median_ms = 0, p10_ms = 0;  // p10: the fastest tenth, least disturbed by load
  double features = 0;        // mean samples / moving-edge sites used per frame
  std::string per_frame;      // JSON lines, one per frame
  FrameError mean, max;
  std::vector<SE3> poses;     // per frame (the truth where the tracker gave no finite pose)
};

void Accumulate(const FrameError& e, int frame, double lost_px, double ms, bool self_lost, RunSummary* s) {
  nlohmann::json line = {{"sequence", s->sequence}, {"tracker", s->tracker}, {"frame", frame},
                         {"ms", ms}, {"self_lost", self_lost}};
  if (std::isfinite(e.reprojection_px)) {
    line.update({{"reprojection_px", e.reprojection_px}, {"xy_um", e.xy_um}, {"z_um", e.z_um},
                 {"rotation_deg", e.rotation_deg}, {"in_plane_deg", e.in_plane_deg}});
  }
  s->per_frame += line.dump() + "\n";
  if (!(e.reprojection_px < lost_px)) {
    ++s->over;
    if (s->first_lost < 0) s->first_lost = frame;
  }
  if (!std::isfinite(e.reprojection_px)) return;
  ++s->held;
  s->mean.xy_um += e.xy_um;
  s->mean.z_um += e.z_um;
  s->mean.rotation_deg += e.rotation_deg;
  s->mean.in_plane_deg += e.in_plane_deg;
  s->mean.reprojection_px += e.reprojection_px;
  s->max.xy_um = std::max(s->max.xy_um, e.xy_um);
  s->max.z_um = std::max(s->max.z_um, e.z_um);
  s->max.rotation_deg = std::max(s->max.rotation_deg, e.rotation_deg);
  s->max.reprojection_px = std::max(s->max.reprojection_px, e.reprojection_px);
}

void Finish(std::vector<double> ms, RunSummary* s) {
  if (s->held > 0) {
    s->mean.xy_um /= s->held;
    s->mean.z_um /= s->held;
    s->mean.rotation_deg /= s->held;
    s->mean.in_plane_deg /= s->held;
    s->mean.reprojection_px /= s->held;
  }
  s->features /= std::max<std::size_t>(ms.size(), 1);
  double sum = 0;
  for (double t : ms) sum += t;
  s->mean_ms = ms.empty() ? 0 : sum / static_cast<double>(ms.size());
  std::sort(ms.begin(), ms.end());
  s->median_ms = ms.empty() ? 0 : ms[ms.size() / 2];
  s->p10_ms = ms.empty() ? 0 : ms[ms.size() / 10];
}

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

RunSummary RunSemvis(const Sequence& seq, const SE3& init, double lost_px, const TrackerOptions& options,
                      const std::string& label) {
  RunSummary s;
  s.tracker = label;
  s.sequence = seq.name;
  s.frames = static_cast<int>(seq.frames.size());
  std::vector<EdgeModel> models;
  models.push_back(BuildEdgeModel(seq.mesh));
  Tracker tracker(seq.camera, std::move(models), {init}, options);
  std::vector<double> ms;
  for (int k = 0; k < s.frames; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    const TrackResult r = tracker.Track(seq.frames[k].image.view());
    const auto t1 = std::chrono::steady_clock::now();
    ms.push_back(Ms(t0, t1));
    const BodyTrackResult& b = r.bodies[0];
    s.features += b.used;
    if (b.status == TrackStatus::kLost) {
      if (s.first_self_lost < 0) {
        s.first_self_lost = k;
        s.self_lost_reason = b.reason;
      }
      ++s.self_lost;
    }
    Accumulate(Compare(seq, k, b.camera_from_model), k, lost_px, ms.back(), b.status == TrackStatus::kLost, &s);
    s.poses.push_back(b.camera_from_model);
  }
  Finish(std::move(ms), &s);
  return s;
}

// 16-bit counts -> 8 bits by the 0.5 / 99.5 percentiles of `reference`.
std::pair<double, double> Levels(const ImageU16& reference) {
  std::vector<std::uint16_t> v(reference.data(), reference.data() + reference.size());
  std::sort(v.begin(), v.end());
  const double lo = v[v.size() / 200], hi = v[v.size() - 1 - v.size() / 200];
  return {lo, std::max(hi, lo + 1)};
}

void ToU8(const ImageU16& image, std::pair<double, double> levels, unsigned char* out) {
  const double scale = 255.0 / (levels.second - levels.first);
  for (int v = 0; v < image.height(); ++v) {
    const std::uint16_t* row = image.row(v);
    for (int u = 0; u < image.width(); ++u) {
      *out++ = static_cast<unsigned char>(std::clamp((row[u] - levels.first) * scale, 0.0, 255.0) + 0.5);
    }
  }
}

// `focal_px` > 0: fake the parallel camera by a pinhole of that focal length.
RunSummary RunVisp(const Sequence& seq, const SE3& init, VispSettings settings, double focal_px, double lost_px,
                    const std::string& label = "ViSP vpMbGenericTracker (edges)") {
  RunSummary s;
  s.sequence = seq.name;
  s.frames = static_cast<int>(seq.frames.size());
  double dz = 0;  // shift along the optical axis of ViSP's poses
  if (const auto* p = std::get_if<PerspectiveCamera>(&seq.camera)) {
    SEMVIS_CHECK(p->s == 0, seq.name << ": ViSP's camera has no skew");
    settings.px = p->fu;
    settings.py = p->fv;
    settings.u0 = p->u0;
    settings.v0 = p->v0;
    s.tracker = label;
  } else {
    const auto& q = std::get<ParallelCamera>(seq.camera);
    SEMVIS_CHECK(focal_px > 0, seq.name << ": a parallel camera needs --focal-px for ViSP");
    SEMVIS_CHECK(q.s == 0, seq.name << ": ViSP's camera has no skew");
    settings.px = settings.py = focal_px;
    settings.u0 = q.u0;
    settings.v0 = q.v0;
    dz = focal_px / q.k - (seq.frames[0].camera_from_model * seq.centre).z();
    char name[96];
    std::snprintf(name, sizeof(name), "ViSP, fake parallel f = %.0e px", focal_px);
    s.tracker = name;
  }
  auto to_visp = [dz](const SE3& pose) {
    Eigen::Matrix4d h = pose.matrix();
    h(2, 3) += dz;
    return h;
  };
  VispEdgeTracker tracker(settings, Width(seq.camera), Height(seq.camera));
  const std::pair<double, double> levels = Levels(seq.frames[0].image);
  ToU8(seq.frames[0].image, levels, tracker.image());
  tracker.Init(to_visp(init));
  std::vector<double> ms;
  for (int k = 0; k < s.frames; ++k) {
    ToU8(seq.frames[k].image, levels, tracker.image());
    std::string reason;
    const auto t0 = std::chrono::steady_clock::now();
    const bool ok = tracker.Track(&reason);
    const auto t1 = std::chrono::steady_clock::now();
    ms.push_back(Ms(t0, t1));
    if (!ok) {
      if (s.first_self_lost < 0) {
        s.first_self_lost = k;
        s.self_lost_reason = reason;
      }
      ++s.self_lost;
    }
    s.features += tracker.NumFeatures();
    Eigen::Matrix4d h = tracker.Pose();
    h(2, 3) -= dz;
    FrameError e;
    e.reprojection_px = std::numeric_limits<double>::infinity();
    SE3 pose = seq.frames[k].camera_from_model;
    if (h.allFinite()) {
      try {
        pose = SE3::FromMatrix(h, 1e-3);
        e = Compare(seq, k, pose);
      } catch (const InvalidArgument&) {
      }
    }
    s.poses.push_back(pose);
    Accumulate(e, k, lost_px, ms.back(), !ok, &s);
  }
  Finish(std::move(ms), &s);
  return s;
}

// The middle and last frames with each run's model edges (cyan) at its pose, for looking at.
void WriteOverlays(const Sequence& seq, const std::vector<const RunSummary*>& runs, const std::filesystem::path& dir) {
  CreateDirectories(dir);
  const int n = static_cast<int>(seq.frames.size());
  for (int k : {n / 2, n - 1}) {
    WriteImage(dir / ("frame" + std::to_string(k) + "_truth.png"),
               DrawTrackerOverlay(seq.frames[k].image.view(),
                                  Tracker(seq.camera, {BuildEdgeModel(seq.mesh)}, {seq.frames[k].camera_from_model}, {})));
    for (std::size_t r = 0; r < runs.size(); ++r) {
      if (static_cast<int>(runs[r]->poses.size()) <= k) continue;
      WriteImage(dir / ("frame" + std::to_string(k) + "_run" + std::to_string(r) + ".png"),
                 DrawTrackerOverlay(seq.frames[k].image.view(),
                                    Tracker(seq.camera, {BuildEdgeModel(seq.mesh)}, {runs[r]->poses[k]}, {})));
    }
  }
}

// Error of the fake itself: the parallel projection against the pinhole at depth f / k, over
// the model vertices at the true pose of frame 0 (max px).
double FakeParallelErrorPx(const Sequence& seq, double focal_px) {
  const auto& q = std::get<ParallelCamera>(seq.camera);
  const SE3& truth = seq.frames[0].camera_from_model;
  const double dz = focal_px / q.k - (truth * seq.centre).z();
  PerspectiveCamera p{focal_px, focal_px, 0, q.u0, q.v0, q.width, q.height};
  double worst = 0;
  for (const Eigen::Vector3d& x : seq.frames[0].check_points) {
    const Eigen::Vector3d c = truth * x;
    worst = std::max(worst, (Project(p, c + Eigen::Vector3d(0, 0, dz)) - Project(q, c)).norm());
  }
  return worst;
}

std::string Row(const RunSummary& s) {
  char buf[512];
  std::string lost = s.first_lost < 0 ? "0" : std::to_string(s.over) + " (first " + std::to_string(s.first_lost) + ")";
  std::string self = s.first_self_lost < 0 ? "-" : std::to_string(s.self_lost) + " (first " +
                                                        std::to_string(s.first_self_lost) + ")";
  std::snprintf(buf, sizeof(buf), "| %s | %s | %.2f / %.2f / %.2f | %.0f | %s | %s | %.3f / %.3f | %.2f | %.3f / %.3f | %.3f | %.3f / %.3f |",
                s.sequence.c_str(), s.tracker.c_str(), s.mean_ms, s.median_ms, s.p10_ms, s.features, lost.c_str(),
                self.c_str(), s.mean.xy_um, s.max.xy_um, s.mean.z_um, s.mean.rotation_deg, s.max.rotation_deg, s.mean.in_plane_deg,
                s.mean.reprojection_px, s.max.reprojection_px);
  return buf;
}

int Main(int argc, char** argv) {
  CLI::App app("ViSP vpMbGenericTracker (edges) vs semvis Tracker on simulated SEM sequences", "visp_compare");
  std::string scenarios = std::string(SEMVIS_SOURCE_DIR) + "/scenarios";
  std::string markdown, per_frame_path, work_dir = (std::filesystem::temp_directory_path() / "semvis_visp_compare").string();
  int static_frames = 30, moving_frames = 40, parallel_frames = 60, cantilever_frames = 40;
  std::vector<std::string> only_cases;
  bool visp_defaults = false;
  double parallel_speed_um_s = 4;
  std::vector<double> focal_px = {1e5, 1e7, 1e9};
  double lost_px = 3.0;
  std::vector<double> offset_um = {1.0, -0.8, 0.0};
  double offset_deg = 0.3;
  VispSettings visp;
  app.add_option("--scenarios", scenarios, "folder with gripper_*.json")->capture_default_str();
  app.add_option("--static-frames", static_frames, "frames of the static 500x sequence")->capture_default_str();
  app.add_option("--moving-frames", moving_frames, "frames of the rectangle sequence")->capture_default_str();
  app.add_option("--parallel-frames", parallel_frames, "frames of the parallel 1000x sequence")->capture_default_str();
  app.add_option("--cantilever-frames", cantilever_frames, "frames of the 50x 6-DoF cantilever sequence")
      ->capture_default_str();
  long long seed = -1;
  app.add_option("--seed", seed, "noise seed of every sequence (default: each scenario's own)");
  app.add_option("--cases", only_cases, "run only the sequences whose name contains one of these words");
  std::vector<std::string> semvis_options;
  app.add_option("--semvis-options", semvis_options,
                 "also run semvis with these tracker options files (tracker_io.h), one row each");
  app.add_flag("--visp-defaults", visp_defaults,
               "on perspective sequences, also run ViSP at its library defaults (only camera and model set)");
  app.add_option("--parallel-speed-um-s", parallel_speed_um_s, "speed of the 1000x parallel rectangle sequence")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--focal-px", focal_px, "focal lengths with which ViSP fakes the parallel camera")->capture_default_str();
  app.add_option("--lost-px", lost_px, "mean image error (px) from which a frame counts as off track")->capture_default_str();
  app.add_option("--offset-um", offset_um, "initial translation offset, camera frame, um")->expected(3);
  app.add_option("--offset-deg", offset_deg, "initial rotation offset about the model centre (optical axis), deg")
      ->capture_default_str();
  app.add_option("--visp-range", visp.range_px, "vpMe range (px)")->capture_default_str();
  app.add_option("--visp-step", visp.sample_step_px, "vpMe sample step (px)")->capture_default_str();
  app.add_option("--visp-threshold", visp.threshold, "vpMe likelihood threshold")->capture_default_str();
  app.add_flag("--visp-scanline", visp.scanline, "ViSP scan-line visibility test");
  app.add_option("--work-dir", work_dir, "where the .cao models go")->capture_default_str();
  app.add_option("--markdown", markdown, "also write the table to this file");
  std::string overlay_dir;
  app.add_option("--overlay-dir", overlay_dir,
                 "write PNGs of the middle and last frame of each sequence with each tracker's model edges");
  app.add_option("--per-frame", per_frame_path, "write per-frame errors and times (JSON lines) to this file");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  CreateDirectories(work_dir);
  const std::filesystem::path dir(scenarios);
  char speed_buf[32];
  std::snprintf(speed_buf, sizeof(speed_buf), "%g", parallel_speed_um_s);
  const std::string speed_name = speed_buf;

  struct Case {
    std::string file, name;
    int frames;
    bool parallel;
    double rectangle_um_s;
    double offset_scale = 1;  // of --offset-um: the same start error in pixels at lower magnification
  };
  const std::vector<Case> cases = {
      {"gripper_static_500x.json", "static 500x, perspective", static_frames, false, 0},
      {"gripper_rectangle.json", "rectangle 28 um/s 200x, perspective", moving_frames, false, 0},
      {"gripper_static_1000x.json", "static 1000x, parallel", parallel_frames, true, 0},
      {"gripper_static_1000x.json", "rectangle " + speed_name + " um/s 1000x, parallel", parallel_frames, true,
       parallel_speed_um_s},
      // Issue 12: 6-DoF motion (24 deg out of plane, 60 um along the optical axis) of a part
      // with real relief; the start offset x5 keeps it about 1 px at 4.6 um/px.
      {"perspective_50x_cantilever.json", "cantilever 50x, perspective, 6-DoF", cantilever_frames, false, 0, 5},
  };
  const Eigen::Vector3d offset_m = Eigen::Vector3d(offset_um[0], offset_um[1], offset_um[2]) * 1e-6;
  const Eigen::Vector3d rotation_rad(0, 0, offset_deg * M_PI / 180.0);

  std::ostringstream out;
  out << "| sequence | tracker | ms/frame mean / median / p10 | features used | frames off track | self-reported loss "
         "| centre x-y error um mean / max | z error um mean | rotation error deg mean / max "
         "| about optical axis deg mean "
         "| reprojection px mean / max |\n"
      << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  std::ostringstream notes;
  std::string per_frame;
  for (const Case& c : cases) {
    if (!only_cases.empty() && std::none_of(only_cases.begin(), only_cases.end(), [&](const std::string& w) {
          return c.name.find(w) != std::string::npos;
        })) {
      continue;
    }
    const Sequence seq = Render(dir / c.file, c.name, c.frames, c.parallel, c.rectangle_um_s,
                                seed >= 0 ? std::optional<std::uint64_t>(seed) : std::nullopt);
    const SE3 init = Perturb(seq.frames[0].camera_from_model, seq.centre, c.offset_scale * offset_m, rotation_rad);
    const CaoModel cao = MeshToCao(seq.mesh);
    const std::filesystem::path cao_path = std::filesystem::path(work_dir) / (c.file + std::to_string(&c - cases.data()) + ".cao");
    WriteFileAtomic(cao_path, CaoText(cao));
    visp.cao_path = cao_path.string();
    notes << "- " << c.name << ": " << seq.frames.size() << " frames, " << Width(seq.camera) << "x"
          << Height(seq.camera) << ", model " << seq.mesh.triangles.size() << " triangles -> " << cao.faces.size()
          << " ViSP polygons; initial reprojection error "
          << Compare(seq, 0, init).reprojection_px << " px\n";
    const RunSummary ours = RunSemvis(seq, init, lost_px, TrackerOptions{}, "semvis Tracker");
    std::vector<RunSummary> variants;
    for (const std::string& file : semvis_options) {
      variants.push_back(RunSemvis(seq, init, lost_px, ReadTrackerOptions(file),
                                   "semvis Tracker, " + std::filesystem::path(file).filename().string()));
    }
    std::vector<RunSummary> theirs;
    if (c.parallel) {
      for (double f : focal_px) {
        notes << "  - pinhole f = " << f << " px at Z = f/k: max deviation from the parallel model "
              << FakeParallelErrorPx(seq, f) << " px\n";
        theirs.push_back(RunVisp(seq, init, visp, f, lost_px));
      }
    } else {
      theirs.push_back(RunVisp(seq, init, visp, 0, lost_px));
      if (visp_defaults) {
        VispSettings defaults = visp;
        defaults.library_defaults = true;
        theirs.push_back(RunVisp(seq, init, defaults, 0, lost_px, "ViSP vpMbGenericTracker (edges), library defaults"));
      }
    }
    if (!overlay_dir.empty()) {
      std::vector<const RunSummary*> all = {&ours};
      for (const RunSummary& v : variants) all.push_back(&v);
      for (const RunSummary& v : theirs) all.push_back(&v);
      WriteOverlays(seq, all, std::filesystem::path(overlay_dir) / std::to_string(&c - cases.data()));
    }
    out << Row(ours) << "\n";
    per_frame += ours.per_frame;
    for (const RunSummary& v : variants) {
      out << Row(v) << "\n";
      per_frame += v.per_frame;
    }
    for (const RunSummary& s : theirs) {
      out << Row(s) << "\n";
      per_frame += s.per_frame;
      if (!s.self_lost_reason.empty()) {
        std::string reason = s.self_lost_reason;
        std::replace(reason.begin(), reason.end(), '\n', ' ');
        notes << "  - " << s.tracker << " first exception (frame " << s.first_self_lost << "): " << reason << "\n";
      }
    }
    if (!ours.self_lost_reason.empty()) {
      notes << "  - semvis first lost (frame " << ours.first_self_lost << "): " << ours.self_lost_reason << "\n";
    }
    std::fflush(stdout);
  }
  const std::string text = out.str() + "\n" + notes.str();
  std::printf("%s", text.c_str());
  if (!markdown.empty()) WriteFileAtomic(markdown, text);
  if (!per_frame_path.empty()) WriteFileAtomic(per_frame_path, per_frame);
  return 0;
}

}  // namespace
}  // namespace semvis::visp_bench

int main(int argc, char** argv) {
  try {
    return semvis::visp_bench::Main(argc, argv);
  } catch (const semvis::InvalidArgument& e) {
    std::fprintf(stderr, "visp_compare: %s\n", e.what());
    return 2;
  } catch (const semvis::IoError& e) {
    std::fprintf(stderr, "visp_compare: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "visp_compare: %s\n", e.what());
    return 1;
  }
}
