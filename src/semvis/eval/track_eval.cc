// semvis_track_eval: the acceptance figures of issues 4 and 12 on the simulated SEM (thesis
// secs. 4.4, 4.7.1-4.7.2, Tables 4.2-4.7), in process (SimulatedSem + Tracker, no files),
// seeded. Prints markdown on stdout; with --doc PATH also writes it there (atomically).
//
//   semvis_track_eval [--quick] [--doc docs/tracking_results.md]
//   semvis_track_eval [--quick] [--doc PATH] --section NAME [--section NAME ...]
//       only the named issue 12 sections (table4.2, table4.4, table4.5, opening), spliced into
//       PATH in place of the sections of the same heading; the rest of PATH is kept
//   semvis_track_eval --trace SCENARIO FRAMES [PRIOR]   (per-frame error against the truth)
//   semvis_track_eval --bias SCENARIO                   (apparent edge offsets, noise-free)
//   semvis_track_eval --frame-diff SCENARIO FRAMES      (noise-free frames against the first)
//   semvis_track_eval --information SCENARIO            (what the edges in view determine)
//
// Run from the repository root (scenarios/*.json are read relative to it). --quick uses
// fewer frames and seeds, for a smoke test. For diagnosis: SEMVIS_EVAL_ONLY=precision|
// cantilever|moving|loss|table4.2|table4.4|table4.5|opening runs one section, SEMVIS_EVAL_PRIOR overrides weak_direction_sigma_px,
// SEMVIS_EVAL_TRACE=1 prints the loss sections frame by frame on stderr, SEMVIS_EVAL_COARSE,
// _PREDICT and _REJECT override coarse_half_length_px, motion_prediction and reject_fraction,
// SEMVIS_EVAL_DUMP="FIRST LAST" (with --trace) prints every sample of those frames and
// SEMVIS_EVAL_PROFILE="ROW U0 U1" the smoothed image along a row.
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iterator>
#include <iostream>
#include <memory>
#include <random>
#include <span>
#include <sstream>
#include <string>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/smoothing.h"
#include "semvis/track/track_test_util.h"
#include "semvis/track/tracker.h"
#include "semvis/track/tracker_io.h"
#include "semvis/eval/eval_util.h"

namespace semvis {
namespace {

constexpr double kUm = 1e-6;

struct Config {
  bool quick = false;
  int converge_frames = 20;  // thesis sec. 4.7.2: "allowed to converge for 20 turns"
  int precision_frames = 100;
  int moving_seeds = 5;
};

using eval::Fmt;

struct Session {
  Scenario scenario;
  std::unique_ptr<SimulatedSem> sem;
  ScanRequest request;
  Camera camera;
  std::vector<EdgeModel> models;
  double pixel_m = 0;
};

Session Open(const std::string& path, const ScenarioOverrides& overrides) {
  Session s;
  s.scenario = ReadScenario(path, overrides);
  s.sem = std::make_unique<SimulatedSem>(s.scenario.scene, s.scenario.sem);
  s.request = s.scenario.FrameRequest();
  s.camera = s.sem->RequestCamera(s.request);
  for (const SceneBody& b : s.scenario.scene.bodies) s.models.push_back(BuildEdgeModel(*b.mesh));
  s.pixel_m = s.scenario.scene.pixel_size_m;
  return s;
}

std::vector<SE3> Truth(const Session& s, double t) {
  std::vector<SE3> out;
  for (const BodyPose& p : s.sem->GroundTruth(t)) out.push_back(p.camera_from_model);
  return out;
}

double Mean(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m += x;
  return v.empty() ? 0.0 : m / v.size();
}
double StdDev(const std::vector<double>& v) {
  if (v.size() < 2) return 0.0;
  const double m = Mean(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / (v.size() - 1));
}

// Per body: sigma of camera-frame translation and of the rotation (rotation vector of
// R_first^T R_i), over the measured frames.
struct Spread {
  double sx = 0, sy = 0, sz = 0, rx = 0, ry = 0, rz = 0;
  double bias_x = 0, bias_y = 0;  // mean - truth, metres
  int samples = 0;
  int lost_frames = 0;
  int measured_frames = 0;     // measured frames in which the body was ok (the sigmas use these)
  double vertex_error_px = 0;  // mean over frames of the visible vertices' largest error
  double rotation_error = 0;   // mean |Log(R_truth^T R)|, rad
};

double MaxVertexDisplacementPx(const struct Session& s, int body, const SE3& a, const SE3& reference);

Spread Measure(const std::vector<SE3>& poses, const std::vector<SE3>& truths) {
  Spread out;
  if (poses.empty()) {  // every measured frame lost: no spread to give
    out.sx = out.sy = out.sz = out.rx = out.ry = out.rz = out.bias_x = out.bias_y = NAN;
    return out;
  }
  std::vector<double> x, y, z, a, b, c, ex, ey;
  for (std::size_t i = 0; i < poses.size(); ++i) {
    x.push_back(poses[i].translation().x());
    y.push_back(poses[i].translation().y());
    z.push_back(poses[i].translation().z());
    const Eigen::Vector3d w = (poses.front().so3().Inverse() * poses[i].so3()).Log();
    a.push_back(w.x());
    b.push_back(w.y());
    c.push_back(w.z());
    ex.push_back(poses[i].translation().x() - truths[i].translation().x());
    ey.push_back(poses[i].translation().y() - truths[i].translation().y());
  }
  out.sx = StdDev(x), out.sy = StdDev(y), out.sz = StdDev(z);
  out.rx = StdDev(a), out.ry = StdDev(b), out.rz = StdDev(c);
  out.bias_x = Mean(ex), out.bias_y = Mean(ey);
  return out;
}

// Tracks a static scenario from the truth: converge frames, then measured frames. A frame in
// which a body is lost returns its last good pose, so only its ok frames enter the sigmas.
std::vector<Spread> StaticPrecision(const std::string& path, const TrackerOptions& options,
                                    const Config& cfg, ScenarioOverrides overrides = {},
                                    const ConstraintSet& constraints = {}) {
  Session s = Open(path, overrides);
  const double t0 = s.sem->now_s() + 0.5 * s.sem->EstimateDuration(s.request);
  Tracker tracker(s.camera, s.models, Truth(s, t0), options, constraints);
  const std::size_t nb = s.models.size();
  std::vector<std::vector<SE3>> poses(nb), truths(nb);
  std::vector<Spread> out(nb);
  std::vector<int> samples(nb, 0), lost(nb, 0);
  std::vector<double> vertex_error(nb, 0.0), rotation_error(nb, 0.0);
  for (int f = 0; f < cfg.converge_frames + cfg.precision_frames; ++f) {
    const ScanResult scan = s.sem->Scan(s.request);
    const TrackResult r = tracker.Track(scan.image.view(), scan.MidTime());
    const std::vector<SE3> truth = Truth(s, scan.MidTime());
    if (std::getenv("SEMVIS_EVAL_TRACE")) {  // body 0, frame by frame
      const SE3& e = r.bodies[0].camera_from_model;
      const Eigen::Vector3d w = (truth[0].so3().Inverse() * e.so3()).Log();
      std::fprintf(stderr, "static %d %s: dt um %.4f %.4f %.4f dw %.5f %.5f %.5f prior dirs %d rms %.3f it %d\n", f,
                   TrackStatusName(r.bodies[0].status), (e.translation().x() - truth[0].translation().x()) / kUm,
                   (e.translation().y() - truth[0].translation().y()) / kUm,
                   (e.translation().z() - truth[0].translation().z()) / kUm, w.x(), w.y(), w.z(),
                   r.bodies[0].prior_directions, r.bodies[0].rms_px, r.bodies[0].iterations);
    }
    for (std::size_t b = 0; b < nb; ++b) {
      if (r.bodies[b].status != TrackStatus::kOk) ++lost[b];
      if (f < cfg.converge_frames || r.bodies[b].status != TrackStatus::kOk) continue;
      poses[b].push_back(r.bodies[b].camera_from_model);
      truths[b].push_back(truth[b]);
      samples[b] += r.bodies[b].samples;
      vertex_error[b] += MaxVertexDisplacementPx(s, static_cast<int>(b), r.bodies[b].camera_from_model, truth[b]);
      rotation_error[b] += (truth[b].so3().Inverse() * r.bodies[b].camera_from_model.so3()).Log().norm();
    }
  }
  for (std::size_t b = 0; b < nb; ++b) {
    const int measured = static_cast<int>(poses[b].size());
    out[b] = Measure(poses[b], truths[b]);
    out[b].measured_frames = measured;
    out[b].samples = samples[b] / std::max(1, measured);
    out[b].lost_frames = lost[b];
    out[b].vertex_error_px = vertex_error[b] / std::max(1, measured);
    out[b].rotation_error = rotation_error[b] / std::max(1, measured);
  }
  return out;
}

TrackerOptions ThesisSE3Options() {
  TrackerOptions o;  // sec. 4.7.1: search 16 px, multiple-edge and strength weights, 5% rejected
  o.search.half_length_px = 16;
  o.sampling.border_px = 18;
  o.weights.reject_fraction = 0.05;
  o.optical_axis_constraint = true;  // the thesis's remaining experiments use it (sec. 4.7.1)
  if (const char* prior = std::getenv("SEMVIS_EVAL_PRIOR")) o.weak_direction_sigma_px = std::atof(prior);
  if (const char* p = std::getenv("SEMVIS_EVAL_PREDICT")) o.motion_prediction = std::atoi(p) != 0;
  if (const char* c = std::getenv("SEMVIS_EVAL_COARSE")) o.coarse_half_length_px = std::atoi(c);
  if (const char* r = std::getenv("SEMVIS_EVAL_REJECT")) o.weights.reject_fraction = std::atof(r);
  return o;
}

TrackerOptions ThesisSE2Options() {
  TrackerOptions o;  // sec. 4.7.2: search 10 px, 2% rejected
  o.se2 = true;
  o.search.half_length_px = 10;
  o.sampling.border_px = 12;
  o.weights.reject_fraction = 0.02;
  if (const char* prior = std::getenv("SEMVIS_EVAL_PRIOR")) o.weak_direction_sigma_px = std::atof(prior);
  return o;
}

struct Doc {
  std::ostringstream md;
  std::vector<std::string> misses;
  std::vector<std::string> notes;  // a section's verdict lines, printed under its tables
};

void PrecisionSection(const Config& cfg, Doc* doc) {
  std::ostringstream& md = doc->md;
  md << "## SE(3) precision on static targets (Tables 4.2-4.4)\n\n"
     << "Perspective camera, optical-axis constraint (eq. 4.22), weak-direction prior 1e-2, "
     << "search +-16 px, 5% largest displacements rejected; tracked from the truth, "
     << cfg.converge_frames << " frames to converge, then sigma over " << cfg.precision_frames
     << " frames. Each gripper arm is a separate body; px = um / pixel size.\n\n"
     << "| case | arm | samples | pixel um | sigma x um (px) | sigma y um (px) | sigma z um | "
        "sigma phi, beta, gamma rad | mean error vs truth: vertices px, rotation rad | lost frames |\n"
     << "|---|---|---|---|---|---|---|---|---|---|\n";
  auto row = [&](const std::string& name, const std::vector<Spread>& sp, double pixel_m) {
    for (std::size_t b = 0; b < sp.size(); ++b) {
      const Spread& s = sp[b];
      md << "| " << name << " | " << (b == 0 ? "left" : "right") << " | " << s.samples << " | "
         << Fmt("%.3f", pixel_m / kUm) << " | " << Fmt("%.4f", s.sx / kUm) << " ("
         << Fmt("%.3f", s.sx / pixel_m) << ") | " << Fmt("%.4f", s.sy / kUm) << " ("
         << Fmt("%.3f", s.sy / pixel_m) << ") | " << Fmt("%.4f", s.sz / kUm) << " | "
         << Fmt("%.4f", s.rx) << ", " << Fmt("%.4f", s.ry) << ", " << Fmt("%.4f", s.rz) << " | "
         << Fmt("%.3f", s.vertex_error_px) << ", " << Fmt("%.4f", s.rotation_error) << " | "
         << s.lost_frames << " |\n";
      if (s.sx >= pixel_m || s.sy >= pixel_m) {
        doc->misses.push_back(name + ": sigma x/y not below the pixel size");
      }
      if (s.lost_frames > 0) doc->misses.push_back(name + ": false lost on a static sequence");
    }
  };
  for (const char* mag : {"200x", "500x", "1000x"}) {
    const std::string path = std::string("scenarios/gripper_static_") + mag + ".json";
    const Session s = Open(path, {});
    row(mag, StaticPrecision(path, ThesisSE3Options(), cfg), s.pixel_m);
    std::cerr << "precision " << mag << " done\n";
  }
  for (int n : {120, 240, 480, 960}) {
    TrackerOptions o = ThesisSE3Options();
    o.sampling.target_samples_per_body = n;
    const std::string path = "scenarios/gripper_static_1000x.json";
    const Session s = Open(path, {});
    row("1000x, ~" + std::to_string(n) + " samples", StaticPrecision(path, o, cfg), s.pixel_m);
    std::cerr << "precision " << n << " samples done\n";
  }
  md << "\n";
}

// Largest image displacement (px) between two poses of the model's vertices that are in the
// image and visible (nothing in front, visible_edges.h) at `reference`.
double MaxVertexDisplacementPx(const Session& s, int body, const SE3& a, const SE3& reference) {
  double m = 0;
  const std::span<const EdgeModel> one(&s.models[body], 1);
  const std::span<const SE3> pose(&reference, 1);
  for (const Eigen::Vector3d& v : s.models[body].mesh.vertices) {
    const Eigen::Vector3d p = reference * v;
    const Eigen::Vector2d pr = Project(s.camera, p);
    if (pr.x() < 0 || pr.y() < 0 || pr.x() > Width(s.camera) - 1 || pr.y() > Height(s.camera) - 1) continue;
    if (!IsPointVisible(s.camera, one, pose, p)) continue;
    m = std::max(m, (Project(s.camera, a * v) - pr).norm());
  }
  return m;
}

void CantileverSection(const Config& cfg, Doc* doc) {
  std::ostringstream& md = doc->md;
  const std::string path = "scenarios/cantilever_static_se2.json";
  const TrackerOptions options = ThesisSE2Options();
  const std::vector<Spread> sp = StaticPrecision(path, options, cfg);
  Session s = Open(path, {});
  const double px = s.pixel_m;
  const Spread& p = sp[0];
  md << "## SE(2) static AFM cantilever (sec. 4.7.2, Fig. 4.8)\n\n"
     << "Parallel camera, 1000x, dwell 500 ns, search +-10 px, 2% rejected, "
     << cfg.converge_frames << " frames to converge, then " << cfg.precision_frames
     << " frames; " << p.samples << " samples.\n\n"
     << "| pixel nm | sigma x nm (px) | sigma y nm (px) | sigma angle rad | bias x, y nm | lost frames |\n"
     << "|---|---|---|---|---|---|\n"
     << "| " << Fmt("%.1f", px / 1e-9) << " | " << Fmt("%.2f", p.sx / 1e-9) << " ("
     << Fmt("%.4f", p.sx / px) << ") | " << Fmt("%.2f", p.sy / 1e-9) << " (" << Fmt("%.4f", p.sy / px)
     << ") | " << Fmt("%.5f", p.rz) << " | " << Fmt("%.1f", p.bias_x / 1e-9) << ", "
     << Fmt("%.1f", p.bias_y / 1e-9) << " | " << p.lost_frames << " |\n\n"
     << "Goal: better than 1/20 px (0.05 px) in x and y: "
     << (p.sx < 0.05 * px && p.sy < 0.05 * px ? "met" : "**missed**") << ".\n\n";
  if (!(p.sx < 0.05 * px && p.sy < 0.05 * px)) doc->misses.push_back("SE(2) cantilever precision >= 1/20 px");

  // Bias and convergence (Figs. 4.9, 4.10): one image, 20 starts uniform in +-3 um (x, y) and
  // +-0.05 rad (angle), one iteration per Track call, 20 iterations each.
  for (int f = 0; f < cfg.converge_frames; ++f) s.sem->Scan(s.request);
  const ScanResult scan = s.sem->Scan(s.request);
  const SE3 truth = Truth(s, scan.MidTime())[0];
  TrackerOptions one = options;
  one.max_iterations = 1;
  one.min_iterations = 1;
  // Starts up to 3 um (13 px) and 0.05 rad off: coarse to fine, +-40 px shrinking to +-10.
  one.coarse_half_length_px = 40;
  if (const char* c = std::getenv("SEMVIS_EVAL_COARSE")) one.coarse_half_length_px = std::atoi(c);
  // The starts are up to ~14 px off: the loss tests would reset them to the start pose.
  one.loss.min_samples = 1;
  one.loss.min_found_fraction = 0.0;
  one.loss.collapse_ratio = 1e-9;
  one.loss.max_rms_px = 1e9;
  one.loss.rms_jump_ratio = 1e9;
  one.loss.max_motion_px = 1e9;
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  constexpr int kStarts = 20, kIterations = 20;
  std::vector<std::vector<SE3>> iterates(kStarts);
  std::vector<double> fx, fy, fa;
  for (int k = 0; k < kStarts; ++k) {
    SE3::Tangent d = SE3::Tangent::Zero();
    d << 3 * kUm * u(rng), 3 * kUm * u(rng), 0, 0, 0, 0.05 * u(rng);
    // Perturb in the camera frame (in-plane motion and rotation about the beam).
    const SE3 start = SE3::Exp(d) * truth;
    Tracker tracker(s.camera, s.models, {start}, one);
    for (int it = 0; it < kIterations; ++it) {
      iterates[k].push_back(tracker.Track(scan.image.view()).bodies[0].camera_from_model);
    }
    const SE3& e = iterates[k].back();
    fx.push_back(e.translation().x());
    fy.push_back(e.translation().y());
    fa.push_back((truth.so3().Inverse() * e.so3()).Log().z());
  }
  // Reference: the mean final pose (x, y; rotation from the first final pose).
  SE3 reference = iterates[0].back();
  Eigen::Vector3d t = reference.translation();
  t.x() = Mean(fx), t.y() = Mean(fy);
  reference = SE3(reference.so3(), t);
  std::vector<double> needed;
  int converged = 0;
  const double tol_px = std::max(0.05, 2.0 * std::max(p.sx, p.sy) / px);
  for (int k = 0; k < kStarts; ++k) {
    int first_within_2 = -1, first_within_tol = -1;
    for (int it = 0; it < kIterations; ++it) {
      const double e = MaxVertexDisplacementPx(s, 0, iterates[k][it], reference);
      if (first_within_2 < 0 && e <= 2.0) first_within_2 = it;
      if (e <= tol_px) {
        if (first_within_tol < 0) first_within_tol = it;
      } else {
        first_within_tol = -1;
      }
    }
    if (first_within_tol >= 0) {
      ++converged;
      if (first_within_2 >= 0) needed.push_back(first_within_tol - first_within_2);
    }
  }
  std::sort(needed.begin(), needed.end());
  md << "### Bias and convergence (Figs. 4.9, 4.10)\n\n"
     << "One image, " << kStarts << " starts uniform within +-3 um (camera x, y) and +-0.05 rad "
     << "(about the beam), " << kIterations << " iterations each.\n\n"
     << "| sigma of final x nm (px) | sigma of final y nm (px) | sigma angle rad | final mean - truth x, y nm | "
        "converged (max vertex error <= " << Fmt("%.3f", tol_px) << " px) | iterations from <= 2 px to converged: median, max |\n"
     << "|---|---|---|---|---|---|\n"
     << "| " << Fmt("%.2f", StdDev(fx) / 1e-9) << " (" << Fmt("%.4f", StdDev(fx) / px) << ") | "
     << Fmt("%.2f", StdDev(fy) / 1e-9) << " (" << Fmt("%.4f", StdDev(fy) / px) << ") | "
     << Fmt("%.2e", StdDev(fa)) << " | " << Fmt("%.1f", (Mean(fx) - truth.translation().x()) / 1e-9)
     << ", " << Fmt("%.1f", (Mean(fy) - truth.translation().y()) / 1e-9) << " | " << converged << "/"
     << kStarts << " | "
     << (needed.empty() ? std::string("-") : std::to_string(static_cast<int>(needed[needed.size() / 2])) +
                                                ", " + std::to_string(static_cast<int>(needed.back())))
     << " |\n\n"
     << "The convergence tolerance is twice the larger static sigma (or 0.05 px if larger); the "
        "error is the largest image displacement of the model's in-view vertices from the mean "
        "final pose.\n\n";
  if (converged < kStarts) doc->misses.push_back("not all 20 starts converged");
  if (StdDev(fx) > 2 * std::max(p.sx, p.sy) || StdDev(fy) > 2 * std::max(p.sx, p.sy)) {
    doc->misses.push_back("spread of converged starts above twice the precision figure");
  }
}

struct RunStats {
  bool tracked = false;
  int lost_frames = 0;
  int false_lost = 0;  // lost while the pose was within 2 px of the truth
  std::vector<double> lateral_px, rot_deg;
};

RunStats TrackMoving(const std::string& path, double speed_m_s, std::uint64_t seed, int frames,
                     bool prediction) {
  ScenarioOverrides ov;
  ov.speed_m_per_s = speed_m_s;
  ov.seed = seed;
  ov.frames = frames;
  Session s = Open(path, ov);
  const double t0 = s.sem->now_s() + 0.5 * s.sem->EstimateDuration(s.request);
  TrackerOptions options = ThesisSE3Options();
  options.search.half_length_px = 12;  // sec. 4.7.3: +-12 px
  options.sampling.border_px = 14;
  options.motion_prediction = prediction;
  Tracker tracker(s.camera, s.models, Truth(s, t0), options);
  RunStats out;
  out.tracked = true;
  for (int f = 0; f < frames; ++f) {
    const ScanResult scan = s.sem->Scan(s.request);
    const TrackResult r = tracker.Track(scan.image.view(), scan.MidTime());
    const std::vector<SE3> truth = Truth(s, scan.MidTime());
    for (std::size_t b = 0; b < truth.size(); ++b) {
      const SE3& est = r.bodies[b].camera_from_model;
      const double e = MaxVertexDisplacementPx(s, static_cast<int>(b), est, truth[b]);
      out.lateral_px.push_back(e);
      out.rot_deg.push_back((truth[b].so3().Inverse() * est.so3()).Log().norm() * 180 / M_PI);
      if (r.bodies[b].status != TrackStatus::kOk) {
        ++out.lost_frames;
        if (e < 2.0) ++out.false_lost;
      }
      if (f + 1 == frames && (r.bodies[b].status != TrackStatus::kOk || e > options.search.half_length_px)) {
        out.tracked = false;
      }
    }
  }
  return out;
}

void MovingSection(const Config& cfg, Doc* doc) {
  std::ostringstream& md = doc->md;
  const int frames = cfg.quick ? 10 : 40;
  md << "## Accuracy on moving targets (Tables 4.6, 4.7)\n\n"
     << "SE(3), perspective 200x, 500x500 full frames at 500 ns (0.151 s per frame), search +-12 px, "
     << frames << " frames per run, " << cfg.moving_seeds
     << " seeds per speed (simulator noise seed). Error: largest image displacement of the arm's "
        "in-view model vertices from the ground truth at the frame's mid time (px; 1 px = "
        "1.14 um), and rotation error. A run is tracked to the end when its last frame is `ok` "
        "for both arms with an error within the search length (12 px), i.e. still on its edges. Mean/max over all frames and arms of all runs.\n\n"
     << "Motion prediction: `TrackerOptions::motion_prediction` (constant velocity from the last "
        "two good poses, scaled by the frames' mid-scan times).\n\n"
     << "| path | speed um/s | px per frame | prediction | tracked to the end | mean error px | max error px | "
        "mean rot deg | max rot deg | lost frames | false lost |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const char* name : {"rectangle", "circle"}) {
    const std::string path = std::string("scenarios/gripper_") + name + ".json";
    for (double speed : {28.0, 36.0, 84.0, 135.0, 138.0}) {
      for (bool prediction : {false, true}) {
        int tracked = 0, lost = 0, false_lost = 0;
        std::vector<double> err, rot;
        for (int seed = 1; seed <= cfg.moving_seeds; ++seed) {
          const RunStats r = TrackMoving(path, speed * kUm, seed, frames, prediction);
          tracked += r.tracked;
          lost += r.lost_frames;
          false_lost += r.false_lost;
          err.insert(err.end(), r.lateral_px.begin(), r.lateral_px.end());
          rot.insert(rot.end(), r.rot_deg.begin(), r.rot_deg.end());
        }
        md << "| " << name << " | " << speed << " | " << Fmt("%.1f", speed * 0.1511 / 1.143) << " | "
           << (prediction ? "on" : "off") << " | " << tracked << "/" << cfg.moving_seeds << " | " << Fmt("%.3f", Mean(err)) << " | "
           << Fmt("%.3f", *std::max_element(err.begin(), err.end())) << " | " << Fmt("%.3f", Mean(rot))
           << " | " << Fmt("%.3f", *std::max_element(rot.begin(), rot.end())) << " | " << lost << " | "
           << false_lost << " |\n";
        if (false_lost > 0) doc->misses.push_back(std::string(name) + ": false lost while on target");
        std::cerr << "moving " << name << " " << speed << (prediction ? " predicted" : "") << " done\n";
      }
    }
  }
  md << "\n";
}

// Loss detection: (a) the left arm leaves the field (the gripper moves -x at 20 um/s, 500x);
// (b) a plate appears over the left arm between two frames. Lost must follow within 3 frames;
// the right arm must stay ok.
void LossSection(const Config& cfg, Doc* doc) {
  std::ostringstream& md = doc->md;
  md << "## Loss detection (sec. 6.3)\n\n"
     << "| event | frame of the event | first lost frame (left arm) | delay frames | right arm lost frames |\n"
     << "|---|---|---|---|---|\n";
  const TrackerOptions options = ThesisSE3Options();
  {
    // (a) Leaving: waypoints move the whole gripper 160 um along -x over 8 s.
    Session s = Open("scenarios/gripper_static_500x.json", {});
    for (SceneBody& b : s.scenario.scene.bodies) {
      WaypointMotion w;
      w.waypoints.push_back({0.0, SE3()});
      w.waypoints.push_back({8.0, SE3(SO3(), Eigen::Vector3d(-160 * kUm, 0, 0))});
      b.trajectory.After(w);
    }
    s.sem = std::make_unique<SimulatedSem>(s.scenario.scene, s.scenario.sem);
    const double t0 = s.sem->now_s() + 0.5 * s.sem->EstimateDuration(s.request);
    Tracker tracker(s.camera, s.models, Truth(s, t0), options);
    int event = -1, first_lost = -1, right_lost = 0;
    std::string reason;
    for (int f = 0; f < 60 && (event < 0 || f < event + 5); ++f) {
      const ScanResult scan = s.sem->Scan(s.request);
      const TrackResult r = tracker.Track(scan.image.view());
      const std::vector<SE3> truth = Truth(s, scan.MidTime());
      // Left the field: at the true pose fewer than min_samples samples remain in view.
      std::vector<double> spacing;
      std::vector<EdgeSample> samples;
      SampleVisibleEdges(s.camera, std::span<const EdgeModel>(s.models.data(), 1),
                         std::span<const SE3>(truth.data(), 1), options.sampling, &spacing, &samples);
      if (event < 0 && static_cast<int>(samples.size()) < options.loss.min_samples) event = f;
      if (std::getenv("SEMVIS_EVAL_TRACE")) {
        std::fprintf(stderr, "leave %d truth samples %zu: left %s %d %.3f px %s, right %s %.3f px\n", f,
                     samples.size(), TrackStatusName(r.bodies[0].status), r.bodies[0].samples,
                     MaxVertexDisplacementPx(s, 0, r.bodies[0].camera_from_model, truth[0]),
                     r.bodies[0].reason.c_str(), TrackStatusName(r.bodies[1].status),
                     MaxVertexDisplacementPx(s, 1, r.bodies[1].camera_from_model, truth[1]));
      }
      if (first_lost < 0 && r.bodies[0].status == TrackStatus::kLost) {
        first_lost = f;
        reason = r.bodies[0].reason;
      }
      if (r.bodies[1].status == TrackStatus::kLost) ++right_lost;
    }
    const int delay = first_lost < 0 || event < 0 ? -1 : first_lost - event;
    md << "| left arm leaves the field (-x, 20 um/s) | " << event << " | " << first_lost << " (" << reason
       << ") | " << delay << " | " << right_lost << " |\n";
    if (first_lost < 0 || event < 0 || delay > 3) doc->misses.push_back("loss when leaving the field not within 3 frames");
    if (right_lost > 0) doc->misses.push_back("right arm falsely lost while the left arm left");
  }
  {
    // (b) Occlusion: from frame 10 a 150 x 300 x 10 um plate 75 um nearer the beam than the
    // gripper's top covers the left arm's part of the field; its edge runs down the middle of
    // the 40 um gap, 20 um (44 px) from either arm's inner edge, beyond the search length.
    Session clear = Open("scenarios/gripper_static_500x.json", {});
    Scenario occluded = clear.scenario;
    SceneBody plate;
    plate.name = "occluder";
    plate.mesh = std::make_shared<TriangleMesh>(testing::MakeBox(150 * kUm, 300 * kUm, 10 * kUm));
    plate.yield = 0.6;
    plate.trajectory = Trajectory(SE3(SO3(), Eigen::Vector3d(-150 * kUm, -150 * kUm, -125 * kUm)));
    occluded.scene.bodies.push_back(plate);
    SimulatedSem occluded_sem(occluded.scene, occluded.sem);
    const double t0 = clear.sem->now_s() + 0.5 * clear.sem->EstimateDuration(clear.request);
    Tracker tracker(clear.camera, clear.models, Truth(clear, t0), options);
    constexpr int kEvent = 10;
    int first_lost = -1, right_lost = 0, lost_before = 0;
    std::string reason;
    for (int f = 0; f < kEvent + 6; ++f) {
      SimulatedSem& sem = f < kEvent ? *clear.sem : occluded_sem;
      sem.AdvanceTo(std::max(clear.sem->now_s(), occluded_sem.now_s()));
      const ScanResult scan = sem.Scan(clear.request);
      const TrackResult r = tracker.Track(scan.image.view());
      if (std::getenv("SEMVIS_EVAL_TRACE")) {
        std::fprintf(stderr, "occl %d: left %s n %d used %d found %.2f rms %.3f it %d %s\n", f,
                     TrackStatusName(r.bodies[0].status), r.bodies[0].samples, r.bodies[0].used,
                     r.bodies[0].found_fraction, r.bodies[0].rms_px, r.bodies[0].iterations,
                     r.bodies[0].reason.c_str());
      }
      if (r.bodies[0].status == TrackStatus::kLost) {
        if (f < kEvent) ++lost_before;
        else if (first_lost < 0) {
          first_lost = f;
          reason = r.bodies[0].reason;
        }
      }
      if (r.bodies[1].status == TrackStatus::kLost) ++right_lost;
    }
    const int delay = first_lost < 0 ? -1 : first_lost - kEvent;
    md << "| plate suddenly over the left arm (edge in the middle of the gap) | " << kEvent << " | " << first_lost << " (" << reason << ") | " << delay
       << " | " << right_lost << " |\n\n";
    if (first_lost < 0 || delay > 2) doc->misses.push_back("loss on sudden occlusion not within 3 frames");
    if (lost_before > 0) doc->misses.push_back("false lost before the occlusion");
    if (right_lost > 0) doc->misses.push_back("right arm falsely lost under the occlusion of the left");
  }
  (void)cfg;
  md << "Delay counts frames after the event frame (0: lost in the event frame itself; "
        "within 3 frames means delay <= 2). For leaving, the event frame is the first whose true "
        "pose leaves fewer than `min_samples` edge samples in view.\n\n";
}

// The information matrix J^T J of ~`samples_per_body` edge samples per body at the true pose
// (unit weights), in the tracker's pixel metric (translations in pixels at the working plane,
// rotations in pixels on the model's radius): per body its eigen-directions, weakest first,
// as the standard deviation for 1 px of edge noise and the direction per pixel of it (um, rad).
// A direction with a standard deviation of thousands of pixels is one the edges in view do not
// determine; plain Gauss-Newton then follows the noise along it.
struct InfoDirection {
  double sigma_px = 0, relative = 0;  // relative: eigenvalue / largest
  Eigen::Matrix<double, 6, 1> per_px;  // [v um, w rad]
};
std::vector<std::vector<InfoDirection>> InformationAtTruth(const Session& s, int samples_per_body) {
  const double t0 = s.sem->now_s() + 0.5 * s.sem->EstimateDuration(s.request);
  const std::vector<SE3> truth = Truth(s, t0);
  SamplingOptions sampling = ThesisSE3Options().sampling;
  sampling.target_samples_per_body = samples_per_body;
  std::vector<double> spacing;
  std::vector<EdgeSample> samples;
  for (int pass = 0; pass < 3; ++pass) SampleVisibleEdges(s.camera, s.models, truth, sampling, &spacing, &samples);
  std::vector<std::vector<InfoDirection>> out(s.models.size());
  for (std::size_t b = 0; b < s.models.size(); ++b) {
    Eigen::Matrix<double, 6, 6> h = Eigen::Matrix<double, 6, 6>::Zero();
    for (const EdgeSample& e : samples) {
      if (e.body != static_cast<int>(b)) continue;
      Eigen::Matrix<double, 2, 6> j = Eigen::Matrix<double, 2, 6>::Zero();
      ProjectModelPoint(s.camera, truth[b], e.p_in_model, &j);
      const Eigen::Matrix<double, 1, 6> row = e.normal.transpose() * j;
      h += row.transpose() * row;
    }
    Eigen::Matrix<double, 6, 1> scale;
    const double radius_px = s.models[b].radius_m / s.pixel_m;
    for (int i = 0; i < 6; ++i) scale(i) = i < 3 ? s.pixel_m : 1.0 / radius_px;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(scale.asDiagonal() * h * scale.asDiagonal());
    for (int k = 0; k < 6; ++k) {
      InfoDirection d;
      const double e = eig.eigenvalues()(k);
      d.sigma_px = e > 0 ? 1.0 / std::sqrt(e) : INFINITY;
      d.relative = e / eig.eigenvalues()(5);
      d.per_px = scale.asDiagonal() * eig.eigenvectors().col(k);
      d.per_px.head<3>() /= kUm;
      out[b].push_back(d);
    }
  }
  return out;
}

std::string DirectionCells(const InfoDirection& d) {
  return (std::isinf(d.sigma_px) ? std::string("inf") : Fmt("%.3g", d.sigma_px)) + " | " + Fmt("%.1e", d.relative) +
         " | " + Fmt("%.4f", d.per_px(0)) + ", " + Fmt("%.4f", d.per_px(1)) + ", " + Fmt("%.4f", d.per_px(2)) +
         " | " + Fmt("%.2e", d.per_px(3)) + ", " + Fmt("%.2e", d.per_px(4)) + ", " + Fmt("%.2e", d.per_px(5));
}

// --information SCENARIO: the above for every body, ~480 samples each.
int Information(const std::string& path) {
  const Session s = Open(path, {});
  const std::vector<std::vector<InfoDirection>> info = InformationAtTruth(s, 480);
  for (std::size_t b = 0; b < info.size(); ++b) {
    std::printf("%s, body %zu (%s): sigma px per px of noise | relative information | v um per px | w rad per px\n",
                path.c_str(), b, s.scenario.scene.bodies[b].name.c_str());
    for (const InfoDirection& d : info[b]) std::printf("  %s\n", DirectionCells(d).c_str());
  }
  return 0;
}

// ---- Issue 12: constraints and linked arms (thesis secs. 4.4.2-4.4.3, 4.7.1, Tables 4.2,
// 4.4, 4.5) and the opening gripper. Every case tracks the gripper's two arms as two bodies;
// the constraints come from the shipped example (arms linked except along the left arm's x,
// the opening direction; optical axis per arm).

constexpr const char* kLinkedExample = "examples/constraints/gripper_linked.json";

struct ConstraintMode {
  const char* name;
  bool linked;
  bool optical_axis;
  // With linked arms, the right arm's optical-axis row is the left arm's plus s (R_left e_x)_z,
  // s the opening: as soon as the left arm's x leaves the image plane by any rounding-level
  // tilt that row locks the opening (see the Table 4.2 notes). So the thesis modes keep the
  // left arm's row only, which holds both arms to within s (R_left e_x)_z; `both_rows` is the
  // example as shipped.
  bool both_rows = false;
};
// Table 4.2's rows, in its order.
constexpr ConstraintMode kTable42Modes[] = {{"unconstrained", false, false},
                                            {"multiple object", true, false},
                                            {"optical axis", false, true},
                                            {"multiple object + optical axis", true, true}};
constexpr ConstraintMode kBothConstraints = kTable42Modes[3];
constexpr ConstraintMode kAsShipped = {"multiple object + optical axis on both arms (example as shipped)", true,
                                       true, true};

// The thesis's figures, um and rad, in the order of the rows above.
struct ThesisRow {
  double x, y, z, phi, beta, gamma;
};
constexpr ThesisRow kThesisTable42[] = {{0.102, 0.279, 40.686, 0.002, 0.009, 0.001},
                                        {0.094, 0.081, 28.105, 0.002, 0.001, 0.001},
                                        {0.076, 0.047, 0.002, 0.004, 0.001, 0.001},
                                        {0.035, 0.037, 0.000, 0.004, 0.001, 0.001}};

// The example's constraints that `mode` uses.
ConstraintSet GripperConstraints(const Session& s, const ConstraintMode& mode) {
  std::vector<std::string> names;
  for (const SceneBody& b : s.scenario.scene.bodies) names.push_back(b.name);
  const ConstraintSet all = ReadConstraints(kLinkedExample, names, false);
  ConstraintSet out;
  int linked = 0, optical = 0;
  for (const TrackConstraint& c : all.constraints) {
    if (c.type == ConstraintType::kLinked) {
      ++linked;
      if (mode.linked) out.constraints.push_back(c);
    } else if (c.type == ConstraintType::kOpticalAxis) {
      ++optical;
      const bool follower = mode.linked && c.body == 1;
      if (mode.optical_axis && (!follower || mode.both_rows)) out.constraints.push_back(c);
      // The example holds one row per linked group (ce72db2); the modes that track the right
      // arm on its own, or that show both rows, take the same row for it.
      if (mode.optical_axis && c.body == 0 && (!mode.linked || mode.both_rows)) {
        TrackConstraint right = c;
        right.body = 1;
        out.constraints.push_back(right);
      }
    }
  }
  SEMVIS_CHECK(linked == 1 && optical == 1 && all.constraints.size() == 2,
               kLinkedExample << ": expected one linked and one optical_axis constraint");
  return out;
}

// Sec. 4.7.1's settings with `prior` for the weak-direction prior (0: plain Gauss-Newton, as
// the thesis) and the spacing chosen for `total_samples` over both arms: when linked, the
// thesis spaced the samples wider so that both arms together had the ~480 of one arm alone.
// The optical axis comes from the constraint set, not the option.
TrackerOptions ConstraintModeOptions(const ConstraintMode& mode, double prior, int total_samples) {
  TrackerOptions o = ThesisSE3Options();
  o.optical_axis_constraint = false;
  o.weak_direction_sigma_px = prior;
  o.sampling.target_samples_per_body = mode.linked ? total_samples / 2 : total_samples;
  return o;
}

// The priors of every table: plain Gauss-Newton (the thesis) and the library default.
std::vector<double> Priors() { return {0.0, TrackerOptions{}.weak_direction_sigma_px}; }
std::string PriorName(double prior) { return prior == 0.0 ? "0 (plain GN)" : Fmt("%g", prior); }

// One arm's row: sigmas (um, px), angles, error against the truth.
std::string SpreadCells(const Spread& s, double pixel_m) {
  return Fmt("%.4f", s.sx / kUm) + " (" + Fmt("%.3f", s.sx / pixel_m) + ") | " + Fmt("%.4f", s.sy / kUm) +
         " (" + Fmt("%.3f", s.sy / pixel_m) + ") | " + Fmt("%.4f", s.sz / kUm) + " | " + Fmt("%.4f", s.rx) +
         ", " + Fmt("%.4f", s.ry) + ", " + Fmt("%.4f", s.rz) + " | " + Fmt("%.3f", s.vertex_error_px) + ", " +
         Fmt("%.3f", s.bias_x / pixel_m) + ", " + Fmt("%.3f", s.bias_y / pixel_m);
}

std::string OkFrames(const std::vector<Spread>& sp, const Config& cfg) {
  std::string out;
  for (const Spread& s : sp) out += (out.empty() ? "" : ", ") + std::to_string(s.measured_frames);
  return out + " of " + std::to_string(cfg.precision_frames);
}

void PrintNotes(Doc* doc) {
  for (const std::string& n : doc->notes) doc->md << "- " << n << "\n";
  doc->notes.clear();
  doc->md << "\n";
}

// A sigma from n frames has a relative standard error of about 1 / sqrt(2 (n - 1)), 7% at 100:
// "best" means no other mode lower by more than that.
bool NotBeaten(double candidate, double other, int frames) {
  return !(other < candidate * (1.0 - 1.0 / std::sqrt(2.0 * std::max(1, frames - 1))));
}

// The thesis's ordering over four left-arm spreads in Table 4.2's order: the optical-axis
// modes hold z (0.002 and 0.000 um there), and both constraints together are best in x and y.
void Table42Verdict(const std::string& label, const std::vector<Spread>& left, const Config& cfg, Doc* doc) {
  const double z_limit = 0.005 * kUm;
  const bool z_held = left[2].sz <= z_limit && left[3].sz <= z_limit;
  bool best = left[3].measured_frames > 0;
  for (int m = 0; m < 3; ++m) {
    best = best && NotBeaten(left[3].sx, left[m].sx, cfg.precision_frames) &&
           NotBeaten(left[3].sy, left[m].sy, cfg.precision_frames);
  }
  if (!z_held) doc->misses.push_back(label + ": an optical-axis mode leaves sigma z above 0.005 um");
  if (!best) doc->misses.push_back(label + ": multiple object + optical axis not best in x and y");
  doc->notes.push_back(label + ": sigma z <= 0.005 um in the optical-axis modes " +
                       (z_held ? "held" : "**missed**") +
                       "; multiple object + optical axis best in x and y (no mode lower by more than the "
                       "7% standard error of a sigma from 100 frames) " +
                       (best ? "held" : "**missed**") + ".");
}

void Table42Section(const Config& cfg, Doc* doc) {
  std::ostringstream& md = doc->md;
  const std::string path = "scenarios/gripper_static_1000x.json";
  const Session s = Open(path, {});
  md << "## Constraints on one gripper arm (Table 4.2)\n\n"
     << "`" << path << "`: perspective camera (so that the unconstrained mode has a free z), 1000x, pixel "
     << Fmt("%.3f", s.pixel_m / kUm) << " um, 500x500 px at 500 ns; search +-16 px, 5% largest "
     << "displacements rejected; tracked from the truth, " << cfg.converge_frames
     << " frames to converge, then sigma over the " << cfg.precision_frames
     << " measured frames in which the arm is `ok`. Both arms are tracked, the left arm is "
        "reported (camera-frame translation; angles: the rotation vector of R_first^T R). "
        "Constraints from `" << kLinkedExample << "`: linked (eq. 4.23-4.26, free along the left "
        "arm's x), optical axis (eq. 4.22) on each unlinked arm, on the left arm only when linked "
        "(the right arm's row then follows from the link; with both rows, the last line, the "
        "opening is locked: see the notes). Samples: ~480 per arm unlinked, ~240 per arm "
        "linked (the thesis's ~480 in all). Error vs truth: mean over frames of the largest "
        "image displacement of the arm's visible vertices, and the mean x, y offsets (px).\n\n"
     << "| mode | prior px | samples left, right | ok frames left, right | sigma x um (px) | sigma y um (px) | "
        "sigma z um | sigma phi, beta, gamma rad | error vs truth px: vertices, x, y | "
        "thesis sigma x, y, z um | thesis phi, beta, gamma rad |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|\n";
  auto row = [&](const ConstraintMode& mode, double prior, const ThesisRow* t) {
    const std::vector<Spread> sp =
        StaticPrecision(path, ConstraintModeOptions(mode, prior, 480), cfg, {}, GripperConstraints(s, mode));
    md << "| " << mode.name << " | " << PriorName(prior) << " | " << sp[0].samples << ", " << sp[1].samples
       << " | " << OkFrames(sp, cfg) << " | " << SpreadCells(sp[0], s.pixel_m) << " | ";
    if (t) {
      md << Fmt("%.3f", t->x) << ", " << Fmt("%.3f", t->y) << ", " << Fmt("%.3f", t->z) << " | "
         << Fmt("%.3f", t->phi) << ", " << Fmt("%.3f", t->beta) << ", " << Fmt("%.3f", t->gamma) << " |\n";
    } else {
      md << "- | - |\n";
    }
    std::cerr << "table 4.2 " << mode.name << " prior " << prior << " done\n";
    return sp[0];
  };
  std::vector<std::pair<std::string, std::vector<Spread>>> verdicts;
  for (double prior : Priors()) {
    std::vector<Spread> left;
    for (std::size_t m = 0; m < std::size(kTable42Modes); ++m) {
      left.push_back(row(kTable42Modes[m], prior, &kThesisTable42[m]));
    }
    verdicts.emplace_back("Table 4.2, prior " + PriorName(prior), left);
  }
  const double def = TrackerOptions{}.weak_direction_sigma_px;
  std::vector<Spread> shipped = verdicts.back().second;
  shipped[3] = row(kAsShipped, def, nullptr);
  verdicts.emplace_back("Table 4.2 with the example as shipped (both optical-axis rows), prior " + PriorName(def),
                        shipped);
  md << "\n";
  for (const auto& [label, left] : verdicts) Table42Verdict(label, left, cfg, doc);
  PrintNotes(doc);
  md << "### What the edges in view determine\n\n"
     << "`semvis_track_eval --information SCENARIO`: the eigen-directions of the left arm's J^T J "
        "(~480 samples at the true pose, unit weights) in the tracker's pixel metric, weakest "
        "first: the standard deviation per pixel of edge noise, and the direction per pixel of it. "
        "Plain Gauss-Newton amplifies the edge noise by that factor along such a direction.\n\n"
     << "| scenario | sigma px per px of noise | information / largest | v x, y, z um | w x, y, z rad |\n"
     << "|---|---|---|---|---|\n";
  for (const char* mag : {"1000x", "500x", "250x"}) {
    const std::string p = std::string("scenarios/gripper_static_") + mag + ".json";
    const std::vector<InfoDirection> left = InformationAtTruth(Open(p, {}), 480)[0];
    const int shown = mag == std::string("1000x") ? 6 : 2;
    for (int k = 0; k < shown; ++k) md << "| " << mag << " | " << DirectionCells(left[k]) << " |\n";
  }
  md << "\n";
}

void Table44Section(const Config& cfg, Doc* doc) {
  std::ostringstream& md = doc->md;
  const std::string path = "scenarios/gripper_static_1000x.json";
  const Session s = Open(path, {});
  constexpr ThesisRow kThesis[] = {{0.075, 0.063, 0.001, 0, 0, 0}, {0.055, 0.043, 0.001, 0, 0, 0},
                                   {0.035, 0.037, 0.000, 0, 0, 0}, {0.036, 0.024, 0.000, 0, 0, 0}};
  md << "## Number of samples (Table 4.4)\n\n"
     << "As Table 4.2, multiple object + optical axis, the left arm; the total over both arms set by "
        "the spacing.\n\n"
     << "| samples (total) | prior px | samples left, right | ok frames left, right | sigma x um (px) | "
        "sigma y um (px) | sigma z um | sigma phi, beta, gamma rad | error vs truth px: vertices, x, y | "
        "thesis sigma x, y, z um |\n"
     << "|---|---|---|---|---|---|---|---|---|---|\n";
  for (double prior : Priors()) {
    std::vector<double> xy;
    int k = 0;
    for (int n : {120, 240, 480, 960}) {
      const std::vector<Spread> sp = StaticPrecision(path, ConstraintModeOptions(kBothConstraints, prior, n),
                                                     cfg, {}, GripperConstraints(s, kBothConstraints));
      xy.push_back(std::hypot(sp[0].sx, sp[0].sy));
      const ThesisRow& t = kThesis[k++];
      md << "| ~" << n << " | " << PriorName(prior) << " | " << sp[0].samples << ", " << sp[1].samples << " | "
         << OkFrames(sp, cfg) << " | " << SpreadCells(sp[0], s.pixel_m) << " | " << Fmt("%.3f", t.x) << ", "
         << Fmt("%.3f", t.y) << ", " << Fmt("%.3f", t.z) << " |\n";
      std::cerr << "table 4.4 " << n << " prior " << prior << " done\n";
    }
    // "Improves with the number of points, but plateaus": from 120 to 480 the combined x-y
    // sigma falls, and by more than from 480 to 960.
    const bool trend = xy[0] > xy[2] && xy[0] - xy[2] > xy[2] - xy[3];
    const std::string label = "Table 4.4, prior " + PriorName(prior);
    if (!trend) doc->misses.push_back(label + ": sigma does not improve then plateau with the samples");
    doc->notes.push_back(label + ": hypot(sigma x, sigma y) " + Fmt("%.4f", xy[0] / kUm) + ", " +
                         Fmt("%.4f", xy[1] / kUm) + ", " + Fmt("%.4f", xy[2] / kUm) + ", " +
                         Fmt("%.4f", xy[3] / kUm) + " um; improves then plateaus: " +
                         (trend ? "held" : "**missed**") + ".");
  }
  md << "\n";
  PrintNotes(doc);
}

void Table45Section(const Config& cfg, Doc* doc) {
  std::ostringstream& md = doc->md;
  // Table 4.1: at 500x500 px, 250 ns gives 16 Hz ... 4000 ns 1 Hz (pixels x dwell, no overheads).
  struct Rate {
    int hz, dwell_ns;
    double thesis_250x[2], thesis_500x[2];  // sigma x, y um
  };
  constexpr Rate kRates[] = {{16, 250, {0.950, 8.429}, {0.682, 0.481}},
                             {8, 500, {0.180, 0.215}, {0.243, 0.315}},
                             {4, 1000, {0.076, 0.107}, {0.093, 0.097}},
                             {2, 2000, {0.106, 0.109}, {0.056, 0.088}},
                             {1, 4000, {0.051, 0.120}, {0.021, 0.063}}};
  md << "## Frame rate (Table 4.5)\n\n"
     << "As Table 4.2, multiple object + optical axis, ~480 samples in all, the left arm, at 250x "
        "(`scenarios/gripper_static_250x.json`) and 500x (`scenarios/gripper_static_500x.json`), "
        "500x500 px. The rate is the thesis's (Table 4.1: 500 x 500 pixels x dwell); the simulated "
        "frame also pays the line flyback and request overhead of timing.h (frame time in the "
        "table). Noise: shot noise of the primary electrons per dwell (simulated_sem.h).\n\n"
     << "| magnification | rate Hz | dwell ns | frame s | prior px | ok frames left, right | sigma x um (px) | "
        "sigma y um (px) | sigma z um | sigma phi, beta, gamma rad | error vs truth px: vertices, x, y | "
        "thesis sigma x, y um |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const char* mag : {"250x", "500x"}) {
    const std::string path = std::string("scenarios/gripper_static_") + mag + ".json";
    const Session s = Open(path, {});
    for (double prior : Priors()) {
      std::vector<double> xy;
      for (const Rate& rate : kRates) {
        ScenarioOverrides ov;
        ov.dwell_s = rate.dwell_ns * 1e-9;
        const Session at = Open(path, ov);
        const std::vector<Spread> sp =
            StaticPrecision(path, ConstraintModeOptions(kBothConstraints, prior, 480), cfg, ov,
                            GripperConstraints(s, kBothConstraints));
        xy.push_back(std::hypot(sp[0].sx, sp[0].sy));
        const double* t = mag == std::string("250x") ? rate.thesis_250x : rate.thesis_500x;
        md << "| " << mag << " | " << rate.hz << " | " << rate.dwell_ns << " | "
           << Fmt("%.3f", at.sem->EstimateDuration(at.request)) << " | " << PriorName(prior) << " | "
           << OkFrames(sp, cfg) << " | " << SpreadCells(sp[0], s.pixel_m) << " | " << Fmt("%.3f", t[0]) << ", "
           << Fmt("%.3f", t[1]) << " |\n";
        std::cerr << "table 4.5 " << mag << " " << rate.hz << " Hz prior " << prior << " done\n";
      }
      // "Sigma falls with lower rates, tapering": 16 Hz worse than 1 Hz, and the fall from
      // 16 to 4 Hz larger than from 4 to 1 Hz.
      const bool trend = xy[0] > xy[4] && xy[0] - xy[2] > xy[2] - xy[4];
      const std::string label = std::string("Table 4.5, ") + mag + ", prior " + PriorName(prior);
      if (!trend) doc->misses.push_back(label + ": sigma does not fall and taper with lower rates");
      std::string values;
      for (double v : xy) values += (values.empty() ? "" : ", ") + Fmt("%.4f", v / kUm);
      doc->notes.push_back(label + ": hypot(sigma x, sigma y) at 16, 8, 4, 2, 1 Hz " + values +
                           " um; falls and tapers: " + (trend ? "held" : "**missed**") + ".");
    }
  }
  md << "\n";
  PrintNotes(doc);
}

// The opening width's error: the left-to-right arm translation along the left arm's x (the
// opening direction; both arm models share the gripper's frame, so at zero opening it is 0),
// estimated against the truth.
struct OpeningStats {
  double rms_px = 0, mean_px = 0, max_px = 0;  // against the truth at the frame's mid time
  double rms_data_px = 0;                      // against the truth at the x samples' mean time
  double width_min_um = 0, width_max_um = 0;   // truth, relative to the closed gap
  double estimate_min_um = 0, estimate_max_um = 0;
  double vertex_error_px[2] = {0, 0};          // mean per arm
  int lost_frames = 0, measured = 0;
  int samples = 0;                             // mean, both arms
  double left_x_m = 0;                         // mean camera-frame x of the left arm
};

double OpeningOffset(const SE3& camera_from_left, const SE3& camera_from_right) {
  return (camera_from_left.Inverse() * camera_from_right).translation().x();
}

// The scan time the opening estimate refers to: the samples' line times, weighted by their
// weight and the information they carry on image x (n_x^2), the direction of the opening.
double OpeningDataTime(const Tracker& tracker, const ScanResult& scan) {
  double sum = 0, weight = 0;
  const std::vector<EdgeSample>& samples = tracker.last_samples();
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const double w = tracker.last_weights()[i] * samples[i].normal.x() * samples[i].normal.x();
    const double t = scan.PixelTime(static_cast<int>(std::lround(samples[i].pixel.x())),
                                    static_cast<int>(std::lround(samples[i].pixel.y())));
    if (w > 0 && std::isfinite(t)) sum += w * t, weight += w;
  }
  return weight > 0 ? sum / weight : scan.MidTime();
}

// Each row's scan time, its line's dwell centre (what `semvis track` reads from a frame's
// FRAME_lines.json sidecar), for the tracker's scan-time compensation.
std::vector<double> RowTimes(const ScanResult& scan) {
  std::vector<double> t(scan.image.height(), NAN);
  for (const ScanLine& l : scan.lines) {
    if (!std::isfinite(t[l.v])) t[l.v] = l.start_s + 0.5 * (l.u_end - l.u_begin) * l.dwell_s;
  }
  return t;
}

OpeningStats TrackOpening(const Scenario& scenario, const TrackerOptions& options, const ConstraintMode& mode,
                          int converge, int frames, bool row_times = true) {
  Session s;
  s.scenario = scenario;
  s.sem = std::make_unique<SimulatedSem>(s.scenario.scene, s.scenario.sem);
  s.request = s.scenario.FrameRequest();
  s.camera = s.sem->RequestCamera(s.request);
  for (const SceneBody& b : s.scenario.scene.bodies) s.models.push_back(BuildEdgeModel(*b.mesh));
  s.pixel_m = s.scenario.scene.pixel_size_m;
  const double t0 = s.sem->now_s() + 0.5 * s.sem->EstimateDuration(s.request);
  Tracker tracker(s.camera, s.models, Truth(s, t0), options, GripperConstraints(s, mode));
  OpeningStats out;
  std::vector<double> err, err_data;
  double wmin = INFINITY, wmax = -INFINITY, emin = INFINITY, emax = -INFINITY;
  for (int f = 0; f < converge + frames; ++f) {
    const ScanResult scan = s.sem->Scan(s.request);
    const std::vector<double> rows = row_times ? RowTimes(scan) : std::vector<double>();
    const TrackResult r = tracker.Track(scan.image.view(), scan.MidTime(), rows);
    const std::vector<SE3> truth = Truth(s, scan.MidTime());
    const bool ok = r.AllOk();
    if (!ok) ++out.lost_frames;
    if (f < converge || !ok) continue;
    const double w_true = OpeningOffset(truth[0], truth[1]);
    const double w_est = OpeningOffset(r.bodies[0].camera_from_model, r.bodies[1].camera_from_model);
    const std::vector<SE3> at_data = Truth(s, OpeningDataTime(tracker, scan));
    err.push_back((w_est - w_true) / s.pixel_m);
    err_data.push_back((w_est - OpeningOffset(at_data[0], at_data[1])) / s.pixel_m);
    wmin = std::min(wmin, w_true), wmax = std::max(wmax, w_true);
    emin = std::min(emin, w_est), emax = std::max(emax, w_est);
    out.left_x_m += r.bodies[0].camera_from_model.translation().x();
    for (int b = 0; b < 2; ++b) {
      out.vertex_error_px[b] += MaxVertexDisplacementPx(s, b, r.bodies[b].camera_from_model, truth[b]);
      out.samples += r.bodies[b].samples;
    }
  }
  out.measured = static_cast<int>(err.size());
  if (err.empty()) return out;
  auto rms = [](const std::vector<double>& v) {
    double sq = 0;
    for (double e : v) sq += e * e;
    return std::sqrt(sq / v.size());
  };
  for (double e : err) out.max_px = std::max(out.max_px, std::abs(e));
  out.rms_px = rms(err);
  out.rms_data_px = rms(err_data);
  out.mean_px = Mean(err);
  out.width_min_um = wmin / kUm, out.width_max_um = wmax / kUm;
  out.estimate_min_um = emin / kUm, out.estimate_max_um = emax / kUm;
  for (double& v : out.vertex_error_px) v /= out.measured;
  out.samples /= out.measured;
  out.left_x_m /= out.measured;
  return out;
}

// The scenario with the opening's amplitude set to `amplitude_um`: the same images without the
// motion, for the static part of the error.
Scenario OpeningScenario(const std::string& path, double amplitude_um) {
  std::string text = ReadFile(path);
  const std::string key = "\"amplitude_um\": 10";
  const std::size_t at = text.find(key);
  SEMVIS_CHECK(at != std::string::npos && text.find(key, at + 1) == std::string::npos,
               path << ": expected one opening with \"amplitude_um\": 10");
  text.replace(at, key.size(), "\"amplitude_um\": " + Fmt("%g", amplitude_um));
  return ParseScenario(text, path, std::filesystem::path(path).parent_path());
}

void OpeningSection(const Config& cfg, Doc* doc) {
  std::ostringstream& md = doc->md;
  const std::string path = "scenarios/gripper_open_close.json";
  const Session s = Open(path, {});
  md << "## Gripper opening and closing, arms linked\n\n"
     << "`" << path << "`: 500x (pixel " << Fmt("%.3f", s.pixel_m / kUm) << " um), 512x512 px at 500 ns ("
     << Fmt("%.3f", s.sem->EstimateDuration(s.request)) << " s per frame); each arm moves 10 um along "
        "its opening direction (the width 0 .. 20 um), 4 s period, in opposite senses. Search +-16 px, "
        "5% rejected, ~480 samples in all, constraints as Table 4.2; tracked from the truth, "
     << cfg.converge_frames << " frames to converge, then " << cfg.precision_frames
     << " frames measured (frames with both arms `ok`); each frame's row times go to the tracker "
        "(scan-time compensation, as `semvis track` with the simulator's line sidecars) unless "
        "the row says otherwise. Opening width error: the left-to-right arm "
        "translation along the left arm's x, estimate minus truth (px), with the truth at the "
        "frame's mid time, and (data time) at the mean line time of the samples that measure x "
        "(weights x n_x^2). Static: the same scenario with the amplitude 0. Goal (issue 12): rms <= "
        "0.1 px with the arms linked.\n\n"
     << "| constraints | prior px | motion | samples | width error px: rms, mean, max abs | rms at the data time px | "
        "width um: truth, estimate (min .. max) | vertex error px: left, right | lost frames |\n"
     << "|---|---|---|---|---|---|---|---|---|\n";
  struct Case {
    ConstraintMode mode;
    double prior;
    bool moving;
    bool row_times = true;
  };
  const double def = TrackerOptions{}.weak_direction_sigma_px;
  const Scenario moving = OpeningScenario(path, 10), still = OpeningScenario(path, 0);
  Scenario clean = still;  // the static images' own bias, without shot noise
  clean.sem.noise.shot_noise = false;
  {
    const OpeningStats o = TrackOpening(clean, ConstraintModeOptions(kBothConstraints, def, 480), kBothConstraints,
                                        cfg.converge_frames, cfg.precision_frames);
    md << "| " << kBothConstraints.name << " | " << PriorName(def) << " | static, no shot noise | " << o.samples
       << " | " << Fmt("%.3f", o.rms_px) << ", " << Fmt("%.3f", o.mean_px) << ", " << Fmt("%.3f", o.max_px)
       << " | - | 0.0 .. 0.0, " << Fmt("%.1f", o.estimate_min_um) << " .. " << Fmt("%.1f", o.estimate_max_um)
       << " | " << Fmt("%.3f", o.vertex_error_px[0]) << ", " << Fmt("%.3f", o.vertex_error_px[1]) << " | "
       << o.lost_frames << " |\n";
  }
  for (const Case& c : {Case{kBothConstraints, def, true}, Case{kBothConstraints, def, true, false},
                        Case{kBothConstraints, def, false},
                        Case{kBothConstraints, 0.0, true}, Case{kAsShipped, def, true},
                        Case{kTable42Modes[1], def, true}, Case{kTable42Modes[2], def, true},
                        Case{kTable42Modes[0], def, true}}) {
    const OpeningStats o = TrackOpening(c.moving ? moving : still, ConstraintModeOptions(c.mode, c.prior, 480),
                                        c.mode, cfg.converge_frames, cfg.precision_frames, c.row_times);
    md << "| " << c.mode.name << " | " << PriorName(c.prior) << " | " << (c.moving ? "opening" : "static")
       << (c.row_times ? "" : ", no row times");
    if (o.measured == 0) {
      md << " | - | every measured frame lost | - | - | - | " << o.lost_frames << " |\n";
    } else {
      md << " | " << o.samples << " | " << Fmt("%.3f", o.rms_px) << ", " << Fmt("%.3f", o.mean_px) << ", "
         << Fmt("%.3f", o.max_px) << " | " << Fmt("%.3f", o.rms_data_px) << " | " << Fmt("%.1f", o.width_min_um)
         << " .. " << Fmt("%.1f", o.width_max_um) << ", " << Fmt("%.1f", o.estimate_min_um) << " .. "
         << Fmt("%.1f", o.estimate_max_um) << " | " << Fmt("%.3f", o.vertex_error_px[0]) << ", "
         << Fmt("%.3f", o.vertex_error_px[1]) << " | " << o.lost_frames << " |\n";
    }
    const bool goal_case = c.mode.linked && c.mode.optical_axis && c.prior == def && c.moving && c.row_times;
    if (goal_case) {
      const bool met = o.measured > 0 && o.rms_px <= 0.1;
      const std::string label = std::string("Opening, ") + c.mode.name + ", default prior";
      if (!met) doc->misses.push_back(label + ": rms opening width error above 0.1 px");
      doc->notes.push_back(label + ": " +
                           (o.measured == 0 ? std::string("every measured frame lost")
                                            : "rms " + Fmt("%.3f", o.rms_px) + " px (" + Fmt("%.3f", o.rms_data_px) +
                                                  " px at the data time)") +
                           " against the goal of 0.1 px: " + (met ? "met" : "**missed**") + ".");
    }
    std::cerr << "opening " << c.mode.name << " prior " << c.prior << (c.moving ? "" : " static") << " done\n";
  }
  md << "\n";
  PrintNotes(doc);
  // The static width error by the simulated contrast's features, noise-free: which of them
  // the edge search turns into an apparent shift of the jaws (the --bias diagnosis, tracked).
  md << "Static, noise-free, by the features of the simulated contrast (" << 5 << " + " << 10
     << " frames; vertex error: left arm):\n\n"
     << "| contrast | width error px (mean) | left arm x error px | vertex error px |\n|---|---|---|---|\n";
  struct Variant {
    const char* name;
    bool edge_gain, substrate;
  };
  for (const Variant& v : {Variant{"as given", true, true}, Variant{"no edge brightening", false, true},
                           Variant{"no substrate", true, false}, Variant{"neither", false, false}}) {
    Scenario sc = clean;
    if (!v.edge_gain) sc.sem.contrast.edge_gain = 0;
    sc.scene.substrate.enabled = v.substrate;
    Session at;
    at.scenario = sc;
    at.sem = std::make_unique<SimulatedSem>(sc.scene, sc.sem);
    at.request = sc.FrameRequest();
    const double mid = at.sem->now_s() + 0.5 * at.sem->EstimateDuration(at.request);
    const double truth_x = Truth(at, mid)[0].translation().x();
    const OpeningStats o =
        TrackOpening(sc, ConstraintModeOptions(kBothConstraints, def, 480), kBothConstraints, 5, 10);
    md << "| " << v.name << " | " << Fmt("%.3f", o.mean_px) << " | " << Fmt("%.3f", (o.left_x_m - truth_x) / s.pixel_m)
       << " | " << Fmt("%.3f", o.vertex_error_px[0]) << " |\n";
  }
  md << "\n";
}

// SEMVIS_EVAL_DUMP="FIRST LAST": with --trace, every sample of the last iteration of those
// frames (body, pixel, normal, distance, strength, edges on the line, weight) on stderr.
void DumpSamples(const Tracker& tracker, int frame) {
  const char* range = std::getenv("SEMVIS_EVAL_DUMP");
  int first = 0, last = -1;
  if (!range || std::sscanf(range, "%d %d", &first, &last) != 2 || frame < first || frame > last) return;
  const std::vector<EdgeSample>& samples = tracker.last_samples();
  const std::vector<EdgeObservation>& obs = tracker.last_observations();
  for (std::size_t i = 0; i < samples.size(); ++i) {
    std::fprintf(stderr, "S %d %d %.2f %.2f %.3f %.3f d %.3f s %.5f b %.5f n %d f %d w %.4f\n", frame,
                 samples[i].body, samples[i].pixel.x(), samples[i].pixel.y(), samples[i].normal.x(),
                 samples[i].normal.y(), obs[i].distance_px, obs[i].strength, obs[i].background, obs[i].edge_count,
                 obs[i].found ? 1 : 0, tracker.last_weights()[i]);
  }
}

// --trace SCENARIO FRAMES [PRIOR]: per-frame error against the truth, for diagnosis.
int Trace(const std::string& path, int frames, double prior) {
  Session s = Open(path, {});
  const double t0 = s.sem->now_s() + 0.5 * s.sem->EstimateDuration(s.request);
  TrackerOptions options = ThesisSE3Options();
  options.weak_direction_sigma_px = prior;
  Tracker tracker(s.camera, s.models, Truth(s, t0), options);
  for (int f = 0; f < frames; ++f) {
    const ScanResult scan = s.sem->Scan(s.request);
    const TrackResult r = tracker.Track(scan.image.view());
    const std::vector<SE3> truth = Truth(s, scan.MidTime());
    for (std::size_t b = 0; b < truth.size(); ++b) {
      const SE3& e = r.bodies[b].camera_from_model;
      const Eigen::Vector3d w = (truth[b].so3().Inverse() * e.so3()).Log();
      const Eigen::Vector3d t = (e.translation() - truth[b].translation()) / kUm;
      std::printf("%d %zu found %.2f err_px %.3f dt_um %.3f %.3f %.3f dw %.4f %.4f %.4f n %d used %d it %d rms %.3f %s\n", f, b, r.bodies[b].found_fraction,
                  MaxVertexDisplacementPx(s, static_cast<int>(b), e, truth[b]), t.x(), t.y(), t.z(), w.x(),
                  w.y(), w.z(), r.bodies[b].samples, r.bodies[b].used, r.bodies[b].iterations,
                  r.bodies[b].rms_px, r.bodies[b].reason.c_str());
    }
    DumpSamples(tracker, f);
    if (const char* prof = std::getenv("SEMVIS_EVAL_PROFILE")) {
      int row = 0, u0 = 0, u1 = -1;
      if (std::sscanf(prof, "%d %d %d", &row, &u0, &u1) == 3) {
        ImageF32 sm, scratch;
        std::vector<float> buf;
        SmoothCounts(scan.image.view(), GaussianKernel(options.smoothing_sigma_px), 1.0f / 65535.0f, &buf, &scratch, &sm);
        std::fprintf(stderr, "P %d", f);
        for (int u = u0; u <= u1; ++u) std::fprintf(stderr, " %.3f", sm(u, row));
        std::fprintf(stderr, "\n");
      }
    }
  }
  return 0;
}

// --bias SCENARIO: the apparent edge position in a noise-free frame. Per body, the edge
// search at the true pose's samples (mean signed distance by normal direction), then the pose
// the tracker settles on from the truth (10 images x 10 iterations) and its vertex error;
// for the scenario's contrast and with edge brightening and blur switched off in turn.
int Bias(const std::string& path) {
  struct Variant {
    const char* name;
    double edge_gain, blur_px;
    bool substrate;
  };
  for (const Variant& v : {Variant{"as given", -1, -1, true}, Variant{"no edge gain", 0, -1, true},
                           Variant{"no edge gain, no blur", 0, 0, true},
                           Variant{"no edge gain, no blur, no substrate", 0, 0, false}}) {
    Session s = Open(path, {});
    s.scenario.sem.noise.shot_noise = false;
    if (v.edge_gain >= 0) s.scenario.sem.contrast.edge_gain = v.edge_gain;
    if (v.blur_px >= 0) s.scenario.sem.contrast.blur_sigma_px = v.blur_px;
    s.scenario.scene.substrate.enabled = v.substrate;
    s.sem = std::make_unique<SimulatedSem>(s.scenario.scene, s.scenario.sem);
    const ScanResult scan = s.sem->Scan(s.request);
    const std::vector<SE3> truth = Truth(s, scan.MidTime());
    TrackerOptions options = ThesisSE3Options();
    ImageF32 smoothed, scratch;
    std::vector<float> row;
    SmoothCounts(scan.image.view(), GaussianKernel(options.smoothing_sigma_px), 1.0f / 65535.0f, &row,
                 &scratch, &smoothed);
    std::vector<double> spacing;
    std::vector<EdgeSample> samples;
    SampleVisibleEdges(s.camera, s.models, truth, options.sampling, &spacing, &samples);
    Tracker tracker(s.camera, s.models, truth, options);
    TrackResult r;
    for (int i = 0; i < 10; ++i) r = tracker.Track(scan.image.view());
    std::printf("%s: %s\n", path.c_str(), v.name);
    // The SEM profile calibration at the truth (edge_search.h), as the tracker does it.
    EdgeProfileCalibration calibration;
    {
      std::vector<int> edges_per_body;
      for (const EdgeModel& m : s.models) edges_per_body.push_back(static_cast<int>(m.edges.size()));
      calibration.Reset(edges_per_body, options.edge_profile);
      for (const EdgeSample& e : samples) {
        calibration.Add(smoothed.view(), e, SearchAlongNormal(smoothed.view(), e.pixel, e.normal, options.search));
      }
      calibration.Fit();
      for (std::size_t b = 0; b < s.models.size(); ++b) {
        for (std::size_t k = 0; k < s.models[b].edges.size(); ++k) {
          const EdgeProfileFit& f = calibration.FitOf(static_cast<int>(b), static_cast<int>(k));
          if (f.samples == 0) continue;
          std::printf("  body %zu edge %zu: %d samples, offset %.3f px, sigma %.3f, lambda %.3f, c %.4f s %.4f r %.4f a %.4f, rms %.5f, %s\n",
                      b, k, f.samples, f.offset_px, f.sigma_px, f.rim_decay_px, f.base, f.step, f.rim, f.line, f.rms,
                      f.sem_profile ? "SEM profile" : (f.fitted ? "plain" : "not fitted"));
          if (std::getenv("SEMVIS_EVAL_PROFILE_DUMP") && f.fitted) {
            std::vector<double> t, y, w;
            calibration.ProfileOf(static_cast<int>(b), static_cast<int>(k)).MeanProfile(&t, &y, &w);
            for (std::size_t i = 0; i < t.size(); ++i) {
              std::printf("    t %.3f y %.5f model %.5f n %.0f\n", t[i], y[i], EvaluateEdgeProfile(f, t[i]), w[i]);
            }
          }
        }
      }
    }
    for (std::size_t b = 0; b < truth.size(); ++b) {
      double sum[4] = {0, 0, 0, 0};
      int count[4] = {0, 0, 0, 0};
      for (const EdgeSample& e : samples) {
        if (e.body != static_cast<int>(b)) continue;
        EdgeObservation o = SearchAlongNormal(smoothed.view(), e.pixel, e.normal, options.search);
        if (!o.found) continue;
        if (options.edge_profile.enabled) o.distance_px += calibration.Offset(e);
        const int k = std::abs(e.normal.x()) > std::abs(e.normal.y()) ? (e.normal.x() > 0 ? 0 : 1)
                                                                       : (e.normal.y() > 0 ? 2 : 3);
        // Signed along the image axis, not the normal: + means the edge lies at larger u (v).
        sum[k] += o.distance_px * (k < 2 ? e.normal.x() : e.normal.y()) / std::abs(k < 2 ? e.normal.x() : e.normal.y());
        ++count[k];
      }
      const SE3& e = r.bodies[b].camera_from_model;
      const Eigen::Vector3d t = (e.translation() - truth[b].translation()) / kUm;
      std::printf("  body %zu at the truth: edge offset along the axis px, n +u %.3f (%d) -u %.3f (%d) +v %.3f (%d) -v %.3f (%d);"
                  " tracked: vertex error %.3f px, dt um %.3f %.3f %.3f, rot %.5f rad, rms %.3f\n",
                  b, count[0] ? sum[0] / count[0] : 0.0, count[0], count[1] ? sum[1] / count[1] : 0.0, count[1],
                  count[2] ? sum[2] / count[2] : 0.0, count[2], count[3] ? sum[3] / count[3] : 0.0, count[3],
                  MaxVertexDisplacementPx(s, static_cast<int>(b), e, truth[b]), t.x(), t.y(), t.z(),
                  (truth[b].so3().Inverse() * e.so3()).Log().norm(), r.bodies[b].rms_px);
    }
  }
  return 0;
}

int FrameDiff(const std::string& path, int frames) {
  Session s = Open(path, {});
  s.scenario.sem.noise.shot_noise = false;
  s.sem = std::make_unique<SimulatedSem>(s.scenario.scene, s.scenario.sem);
  const ScanResult first = s.sem->Scan(s.request);
  for (int f = 1; f < frames; ++f) {
    const ScanResult scan = s.sem->Scan(s.request);
    int diff = 0, du = -1, dv = -1, count = 0;
    for (int v = 0; v < scan.image.height(); ++v) {
      for (int u = 0; u < scan.image.width(); ++u) {
        const int d = std::abs(int(scan.image(u, v)) - int(first.image(u, v)));
        if (d > 0) ++count;
        if (d > diff) diff = d, du = u, dv = v;
      }
    }
    std::printf("frame %d t %.3f: %d pixels differ, max %d at %d,%d\n", f, scan.MidTime(), count, diff, du, dv);
  }
  return 0;
}

// The sections `--section` can regenerate alone, by name, and the prefix of their misses.
struct NamedSection {
  const char* name;
  void (*run)(const Config&, Doc*);
  const char* miss_prefix;
};
constexpr NamedSection kSections[] = {{"table4.2", Table42Section, "Table 4.2"},
                                      {"table4.4", Table44Section, "Table 4.4"},
                                      {"table4.5", Table45Section, "Table 4.5"},
                                      {"opening", OpeningSection, "Opening"}};

constexpr const char* kSplicedNote = "The issue 12 sections";

// Splits markdown into blocks, each starting at a "## " heading (the first block: the text
// before the first heading).
std::vector<std::string> SplitSections(const std::string& text) {
  std::vector<std::string> blocks(1);
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("## ", 0) == 0) blocks.emplace_back();
    blocks.back() += line + "\n";
  }
  return blocks;
}
std::string Heading(const std::string& block) { return block.substr(0, block.find('\n')); }

// --section: replaces the regenerated sections in the existing document (a new one goes
// before "## Goals missed"), and in "## Goals missed" replaces the misses of those sections,
// keeping everything else, hand-written notes included.
std::string Splice(const std::string& old_text, const std::string& new_sections,
                   const std::vector<const NamedSection*>& regenerated, const std::vector<std::string>& misses,
                   double seconds) {
  std::vector<std::string> blocks = SplitSections(old_text);
  const std::vector<std::string> fresh = SplitSections(new_sections);
  for (std::size_t i = 1; i < fresh.size(); ++i) {
    auto same = std::find_if(blocks.begin() + 1, blocks.end(),
                             [&](const std::string& b) { return Heading(b) == Heading(fresh[i]); });
    if (same != blocks.end()) {
      *same = fresh[i];
      continue;
    }
    auto goals = std::find_if(blocks.begin() + 1, blocks.end(),
                              [](const std::string& b) { return Heading(b) == "## Goals missed"; });
    blocks.insert(goals, fresh[i]);
  }
  for (std::string& b : blocks) {
    if (Heading(b) != "## Goals missed") continue;
    std::vector<std::string> kept, rest;
    std::istringstream in(b);
    std::string line;
    std::getline(in, line);  // the heading
    while (std::getline(in, line)) {
      bool ours = false;
      for (const NamedSection* n : regenerated) ours = ours || line.rfind(std::string("- ") + n->miss_prefix, 0) == 0;
      if (line.rfind("- ", 0) == 0 && !ours) kept.push_back(line);
      else if (line.rfind("- ", 0) != 0 && line != "None." && !line.empty() &&
               line.rfind(kSplicedNote, 0) != 0) rest.push_back(line);
    }
    for (const std::string& m : misses) kept.push_back("- " + m);
    std::string names;
    for (const NamedSection* n : regenerated) names += (names.empty() ? "" : ", ") + std::string(n->name);
    b = "## Goals missed\n\n";
    if (kept.empty()) b += "None.\n";
    for (const std::string& k : kept) b += k + "\n";
    b += "\n";
    for (const std::string& r : rest) b += r + "\n";
    b += std::string(kSplicedNote) + " (last regenerated alone with `--section`: " + names + ") took " +
         Fmt("%.0f", seconds) + " s.\n\n";
  }
  std::string out;
  for (const std::string& b : blocks) out += b;
  return out;
}

int Main(int argc, char** argv) {
  if (argc >= 4 && std::string(argv[1]) == "--frame-diff") return FrameDiff(argv[2], std::stoi(argv[3]));
  if (argc >= 3 && std::string(argv[1]) == "--bias") return Bias(argv[2]);
  if (argc >= 3 && std::string(argv[1]) == "--information") return Information(argv[2]);
  if (argc >= 4 && std::string(argv[1]) == "--trace") {
    return Trace(argv[2], std::stoi(argv[3]), argc >= 5 ? std::stod(argv[4]) : 1e-2);
  }
  Config cfg;
  std::string doc_path;
  std::vector<const NamedSection*> sections;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quick") {
      cfg.quick = true;
      cfg.converge_frames = 5;
      cfg.precision_frames = 20;
      cfg.moving_seeds = 1;
    } else if (a == "--doc" && i + 1 < argc) {
      doc_path = argv[++i];
    } else if (a == "--section" && i + 1 < argc) {
      const std::string name = argv[++i];
      const auto* found = std::find_if(std::begin(kSections), std::end(kSections),
                                       [&](const NamedSection& n) { return name == n.name; });
      if (found == std::end(kSections)) {
        std::cerr << "semvis_track_eval: --section " << name << ": expected table4.2, table4.4, table4.5 or opening\n";
        return 2;
      }
      sections.push_back(found);
    } else {
      std::cerr << "usage: semvis_track_eval [--quick] [--doc PATH] [--section NAME]...\n";
      return 2;
    }
  }
  if (!sections.empty()) {
    // Only the named sections, spliced into the existing --doc file (or printed).
    Doc doc;
    const auto begin = std::chrono::steady_clock::now();
    for (const NamedSection* n : sections) n->run(cfg, &doc);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count();
    std::cout << doc.md.str();
    for (const std::string& m : doc.misses) std::cout << "missed: " << m << "\n";
    if (!doc_path.empty()) {
      const std::string old_text = std::filesystem::exists(doc_path) ? ReadFile(doc_path) : std::string();
      WriteFileAtomic(doc_path, Splice(old_text, doc.md.str(), sections, doc.misses, seconds));
    }
    return 0;
  }
  const auto start = std::chrono::steady_clock::now();
  Doc doc;
  doc.md << "# Tracking results (issue 4 acceptance, simulated SEM)\n\n"
         << "Generated by `BUILD/src/semvis/track/semvis_track_eval" << (cfg.quick ? " --quick" : "")
         << " --doc docs/tracking_results.md` (Release, run from the repository root). "
            "Everything runs in process: SimulatedSem renders each frame, the Tracker tracks it; "
            "seeds are fixed, so the figures repeat exactly.\n\n";
  const char* only = std::getenv("SEMVIS_EVAL_ONLY");  // a section name, for diagnosis
  const auto run = [&](const char* name) { return !only || std::string(only) == name; };
  if (run("precision")) PrecisionSection(cfg, &doc);
  if (run("cantilever")) CantileverSection(cfg, &doc);
  if (run("moving")) MovingSection(cfg, &doc);
  if (run("loss")) LossSection(cfg, &doc);
  for (const NamedSection& n : kSections) {
    if (run(n.name)) n.run(cfg, &doc);
  }
  doc.md << "## Goals missed\n\n";
  if (doc.misses.empty()) doc.md << "None.\n";
  for (const std::string& m : doc.misses) doc.md << "- " << m << "\n";
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  doc.md << "\nRun time of the whole evaluation: " << Fmt("%.0f", seconds) << " s.\n";
  std::cout << doc.md.str();
  if (!doc_path.empty()) WriteFileAtomic(doc_path, doc.md.str());
  return 0;
}

}  // namespace
}  // namespace semvis

int main(int argc, char** argv) {
  return semvis::eval::RunMain("semvis_track_eval", semvis::Main, argc, argv);
}
