// semvis_sfm_eval: the reconstruction acceptance figures of issue 5 (thesis secs. 5.1-5.3,
// Fig. 5.8) on simulated pollen series with ground truth, plus the real 4-view series.
// Everything runs in process (SimulatedSem + Reconstruct, fixed seeds); prints markdown on
// stdout, with --doc PATH also writes it there (atomically).
//
//   semvis_sfm_eval [--quick] [--no-ba] [--doc docs/reconstruction_results.md]
//   semvis_sfm_eval --scenario PATH [--dump DIR]  (one scenario file, diagnostics as --only)
//   semvis_sfm_eval --only NAME [--dump DIR]   (series whose name contains NAME, with per-frame
//                                              and per-pair diagnostics; DIR: its frames as PNG)
//
// Run from the repository root (scenarios/ and ../shared/data/real are read relative to it).
//
// Ground truth. Rotations: camera_from_model of the scenario trajectory at each frame's mid
// time. Surface: the pollen mesh in its model frame. Alignment: every reconstructed point is
// paired with the true surface point seen at its first measured position (the pixel's ray
// cast into the posed mesh, render/bvh.h); Umeyama's similarity (Eigen::umeyama) maps the
// cloud onto those points, refitted twice on the pairs within 3 median residuals; the affine
// depth reversal is resolved by also fitting the mirrored cloud (z -> -z, R -> D R D) and
// keeping the better fit. Rotation error of frame f: angle(R_f Q^T R_true_f^T), Q the aligned
// model_from_world rotation. Surface distance: aligned point to the nearest mesh triangle.
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/core/image_io.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/sem_tiff.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/render/bvh.h"
#include "semvis/sfm/metric_upgrade.h"
#include "semvis/sfm/observation_refinement.h"
#include "semvis/sfm/bundle_adjustment.h"
#include "semvis/sfm/pipeline.h"
#include "semvis/eval/sim_series.h"
#include "semvis/sfm/surface_mesh.h"
#include "semvis/eval/alignment.h"
#include "semvis/eval/eval_util.h"

namespace semvis {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

using eval::Alignment;
using eval::FitSimilarity;
using eval::Fmt;
using eval::Percentile;
using eval::RefineOnSurface;
using eval::SurfaceDistance;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

double Mean(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m += x;
  return v.empty() ? std::nan("") : m / v.size();
}

struct SeriesSpec {
  std::string name;
  std::string scenario;  // path relative to the repository root
  int frames = 0;        // 0: the scenario's
  std::string note;
};

struct SeriesResult {
  std::string name;
  int frames = 0, frames_used = 0;
  double step_deg = 0;
  Reconstruction rec;
  double simulate_s = 0;
  Alignment alignment;
  std::vector<double> rotation_error_deg;           // cameras aligned to the truth, per frame
  std::vector<double> cloud_rotation_error_deg;     // with the cloud's similarity instead
  std::vector<double> relative_rotation_error_deg;  // |angle(R_f R_0^T) - true|, per frame
  std::vector<double> relative_rotation_signed_deg;  // the same, signed: < 0 for a short angle
  std::vector<double> surface_m;                    // per point
  double diameter_m = 0;
  std::shared_ptr<const TriangleMesh> mesh;
  double mean_keypoints = 0;
  double mean_track_length = 0;
  std::string pair_lines;  // diagnostics
  std::string error_lines;  // diagnostics: observations against the true correspondences
};

// One line per bin [bounds[b], bounds[b + 1]) of `value`: the surface distance of its points.
void SurfaceByBins(std::ostream& out, const std::string& label, const std::vector<double>& value,
                   const std::vector<double>& bounds, const std::vector<double>& surface_m) {
  for (std::size_t b = 0; b + 1 < bounds.size(); ++b) {
    std::vector<double> d;
    for (std::size_t k = 0; k < value.size(); ++k) {
      if (value[k] >= bounds[b] && value[k] < bounds[b + 1]) d.push_back(surface_m[k]);
    }
    if (d.empty()) continue;
    out << label << " " << bounds[b] << "-" << std::min(bounds[b + 1], 999.0) << ": " << d.size()
        << " points, surface mean " << Fmt("%.1f", Mean(d) * 1e9) << " nm, median "
        << Fmt("%.1f", Percentile(d, 0.5) * 1e9) << " nm, 95% "
        << Fmt("%.1f", Percentile(d, 0.95) * 1e9) << " nm\n";
  }
}

bool g_bundle_adjustment = true;  // --no-ba: measure what bundle adjustment buys
ReconstructionOptions g_options;  // --option KEY=VALUE: ablations of the pipeline's settings

// The settings --option can change (the later stages, which ablations vary).
bool SetOption(const std::string& assignment) {
  const std::size_t eq = assignment.find('=');
  if (eq == std::string::npos) return false;
  const std::string key = assignment.substr(0, eq);
  char* end = nullptr;
  const double value = std::strtod(assignment.c_str() + eq + 1, &end);
  if (end == assignment.c_str() + eq + 1 || *end != '\0') return false;
  ObservationRefinementOptions& r = g_options.refinement;
  if (key == "completion.rounds") g_options.completion.rounds = static_cast<int>(value);
  else if (key == "refinement.rounds") r.rounds = static_cast<int>(value);
  else if (key == "refinement.half_width_px") r.half_width_px = static_cast<int>(value);
  else if (key == "refinement.min_ncc") r.min_ncc = value;
  else if (key == "bundle.loss_scale_px") g_options.bundle.loss_scale_px = value;
  else if (key == "outlier_last_px") g_options.outlier_thresholds_px.back() = value;
  else if (key == "refinement.max_iterations") r.max_iterations = static_cast<int>(value);
  else if (key == "refinement.gain_ramp") r.gain_ramp = value != 0;
  else if (key == "refinement.reference_margin_deg") r.reference_margin_deg = value;
  else if (key == "refinement.drop_unmatched") r.drop_unmatched = value != 0;
  else if (key == "refinement.max_shift_px") r.max_shift_px = value;
  else if (key == "refinement.extend_max_angle_deg") r.extend_max_angle_deg = value;
  else if (key == "refinement.extend_min_ncc") r.extend_min_ncc = value;
  else if (key == "refinement.extend_min_step_deg") r.extend_min_step_deg = value;
  else if (key == "refinement.surface_outlier_factor") r.surface_outlier_factor = value;
  else if (key == "refinement.point_sigma_factor") r.point_sigma_factor = value;
  else return false;
  return g_options.Check();
}

// The true correspondences of point k: its reference frame (the least-squares matching's
// choice, ReferenceFrame, from the cloud's jet-fitted normals) and the true surface point its
// measured position there sees (model frame). False when the ray misses the mesh.
struct TrueTrack {
  std::vector<int> frames;  // the observing frames of rec
  int reference = -1;
  Eigen::Vector3d surface = Eigen::Vector3d::Zero();
};

Eigen::Vector3d TrueView(const SimulatedSeries& series, const Reconstruction& rec, int f) {
  return series.camera_from_model[rec.frames[f].image_index].rotation().matrix().row(2).transpose();
}

bool FindTrueTrack(const SimulatedSeries& series, const Reconstruction& rec, const Bvh& bvh,
                   const std::vector<Eigen::Vector3d>& normals, int k, TrueTrack& t) {
  const MeasurementMatrix& obs = rec.observations;
  t.frames.clear();
  for (int f = 0; f < obs.Frames(); ++f) {
    if (obs.w(2 * f, k) != 0) t.frames.push_back(f);
  }
  if (t.frames.size() < 2) return false;
  const int r = t.reference =
      ReferenceFrame(rec, t.frames, normals[k], g_options.refinement.reference_margin_deg);
  const SE3 model_from_camera = series.camera_from_model[rec.frames[r].image_index].Inverse();
  const Ray ray = PixelRay(series.camera, Eigen::Vector2d(obs.m(2 * r, k), obs.m(2 * r + 1, k)));
  const Eigen::Vector3d origin = model_from_camera * ray.origin;
  const Eigen::Vector3d dir = model_from_camera.rotation() * ray.direction;
  Bvh::Hit hit;
  if (!bvh.Intersect(origin, dir, 0.0, std::numeric_limits<double>::infinity(), &hit)) return false;
  t.surface = origin + hit.t * dir;
  return true;
}

// The normals the least-squares matching uses (its normal_neighbours, the eval's options).
std::vector<Eigen::Vector3d> CloudNormals(const Reconstruction& rec) {
  std::vector<Eigen::Vector3d> positions;
  for (const ReconstructedPoint& p : rec.points) positions.push_back(p.position);
  return EstimateNormals(positions, g_options.refinement.normal_neighbours);
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.dot(b), -1.0, 1.0)) / kDeg;
}

// The observations' error e against the true correspondences (FindTrueTrack), per bin of view
// angle from the reference: along the true image motion from the reference (mean and mean
// absolute) and across it (mean absolute), and the share over 1 px.
std::string ObservationErrors(const SimulatedSeries& series, const Reconstruction& rec,
                              const Bvh& bvh) {
  const std::vector<Eigen::Vector3d> normals = CloudNormals(rec);
  const std::vector<double> bounds = {0, 10, 20, 30, 45, 60, 90, 181};
  const std::size_t bins = bounds.size() - 1;
  std::vector<double> along(bins), along_abs(bins), across_abs(bins), over(bins);
  std::vector<int> count(bins);
  const MeasurementMatrix& obs = rec.observations;
  TrueTrack t;
  for (int k = 0; k < obs.Cols(); ++k) {
    if (!FindTrueTrack(series, rec, bvh, normals, k, t)) continue;
    const SE3& camera_from_model_r = series.camera_from_model[rec.frames[t.reference].image_index];
    const Eigen::Vector2d ur = ProjectModelPoint(series.camera, camera_from_model_r, t.surface);
    for (int f : t.frames) {
      if (f == t.reference) continue;
      const Eigen::Vector2d uf = ProjectModelPoint(
          series.camera, series.camera_from_model[rec.frames[f].image_index], t.surface);
      const Eigen::Vector2d e = Eigen::Vector2d(obs.m(2 * f, k), obs.m(2 * f + 1, k)) - uf;
      const Eigen::Vector2d m = (uf - ur).normalized();
      const double angle = AngleDeg(TrueView(series, rec, f), TrueView(series, rec, t.reference));
      const std::size_t b = std::min<std::size_t>(
          bins - 1, std::upper_bound(bounds.begin(), bounds.end(), angle) - bounds.begin() - 1);
      along[b] += e.dot(m);
      along_abs[b] += std::abs(e.dot(m));
      across_abs[b] += std::abs(e.x() * m.y() - e.y() * m.x());
      over[b] += e.norm() > 1.0;
      ++count[b];
    }
  }
  std::ostringstream out;
  for (std::size_t b = 0; b < bins; ++b) {
    if (count[b] == 0) continue;
    const double n = count[b];
    out << "observation error, " << bounds[b] << "-" << bounds[b + 1] << " deg from the reference: "
        << count[b] << " observations, along the motion mean " << Fmt("%+.3f", along[b] / n)
        << " |mean| " << Fmt("%.3f", along_abs[b] / n) << " px, across |mean| "
        << Fmt("%.3f", across_abs[b] / n) << " px, over 1 px " << Fmt("%.1f", 100 * over[b] / n)
        << "%\n";
  }
  return out.str();
}

// --true-correspondences SIGMA [--keep-measured LO,HI]: what the back end makes of exact
// matches. Every observation of the final reconstruction is replaced by its true
// correspondence (FindTrueTrack, projected with the true cameras) plus Gaussian noise of SIGMA
// px, except those LO..HI degrees from the reference, which keep their measured positions;
// then one more bundle adjustment. Separates the error the matching's bias causes from the
// estimator's own.
double g_true_sigma_px = -1;                    // < 0: off
double g_keep_lo_deg = -1, g_keep_hi_deg = -1;  // the measured observations kept

void UseTrueCorrespondences(const SimulatedSeries& series, Reconstruction& rec) {
  const Bvh bvh(*series.mesh);
  MeasurementMatrix& obs = rec.observations;
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, g_true_sigma_px);
  int replaced = 0;
  TrueTrack t;
  const std::vector<Eigen::Vector3d> normals = CloudNormals(rec);
  for (int k = 0; k < obs.Cols(); ++k) {
    if (!FindTrueTrack(series, rec, bvh, normals, k, t)) {
      for (int f = 0; f < obs.Frames(); ++f) obs.w(2 * f, k) = obs.w(2 * f + 1, k) = 0;
      continue;
    }
    for (int f : t.frames) {
      const double angle = AngleDeg(TrueView(series, rec, f), TrueView(series, rec, t.reference));
      if (f == t.reference || (angle >= g_keep_lo_deg && angle < g_keep_hi_deg)) continue;
      const Eigen::Vector2d u = ProjectModelPoint(
          series.camera, series.camera_from_model[rec.frames[f].image_index], t.surface);
      obs.m(2 * f, k) = u.x() + noise(rng);
      obs.m(2 * f + 1, k) = u.y() + noise(rng);
      ++replaced;
    }
  }
  for (std::size_t k = 0; k < rec.points.size(); ++k) rec.point_columns[k] = static_cast<int>(k);
  BundleAdjustmentOptions ba;
  ba.max_initial_error_px = 50;  // the measured positions' misfit can exceed the pipeline's 1 px
  const BundleAdjustmentResult r = BundleAdjustReconstruction(obs, ba, rec);
  std::cerr << "true correspondences: " << replaced << " observations replaced; " << r.message
            << "\n";
}

SeriesResult RunSeries(const SeriesSpec& spec, bool verbose, const std::string& dump) {
  SeriesResult out;
  out.name = spec.name;
  ScenarioOverrides overrides;
  if (spec.frames > 0) overrides.frames = spec.frames;
  const auto t0 = std::chrono::steady_clock::now();
  const SimulatedSeries series = SimulatePollenSeries(ReadScenario(spec.scenario, overrides));
  out.simulate_s = Seconds(t0);
  if (!dump.empty()) {
    std::filesystem::create_directories(dump);
    for (std::size_t f = 0; f < series.images.size(); ++f) {
      WriteImage(std::filesystem::path(dump) / Fmt("frame_%03.0f.png", double(f)),
                 series.images[f]);
    }
  }
  out.frames = static_cast<int>(series.images.size());
  if (out.frames > 1) {
    out.step_deg = RelativeRotationAngle(series.camera_from_model[1].rotation().matrix(),
                                         series.camera_from_model[0].rotation().matrix()) /
                   kDeg;
  }
  const BoundingBox box = ComputeBoundingBox(*series.mesh);
  out.diameter_m = box.size().maxCoeff();
  out.mesh = series.mesh;

  ReconstructionOptions options = g_options;
  options.pixel_size_m = series.pixel_size_m;
  options.bundle_adjustment = g_bundle_adjustment;
  out.rec = Reconstruct(series.images, options);
  if (out.rec.ok && g_true_sigma_px >= 0) UseTrueCorrespondences(series, out.rec);
  const Reconstruction& rec = out.rec;
  for (int k : rec.keypoints_per_frame) out.mean_keypoints += double(k) / out.frames;
  if (verbose) {
    std::ostringstream lines;
    for (const PairMatches& p : rec.pairs) {
      lines << "pair " << p.frame_a << "-" << p.frame_b << ": putative " << p.putative
            << ", after RANSAC " << p.after_ransac << ", after distance filter " << p.after_distance
            << (p.ok ? "" : " (dropped)") << "\n";
    }
    out.pair_lines = lines.str();
  }
  if (!rec.ok) return out;
  out.frames_used = static_cast<int>(rec.frames.size());
  for (const ReconstructedPoint& p : rec.points) {
    out.mean_track_length += double(p.track_length) / rec.points.size();
  }

  const Bvh bvh(*series.mesh);
  const std::optional<Alignment> start = eval::AlignByRays(series, rec, bvh);
  if (!start) return out;
  out.alignment = *start;
  const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
  const SurfaceDistance distance(*series.mesh, 1e-6);
  std::vector<Eigen::Vector3d> positions;
  for (const ReconstructedPoint& p : rec.points) positions.push_back(p.position);
  RefineOnSurface(positions, distance, out.alignment);
  const Alignment& a = out.alignment;

  // Rotation gauge from the cameras alone: Q = argmin sum_f ||R_f Q^T - T_f||_F^2, the
  // projection onto SO(3) of sum_f R_f^T T_f (chordal mean), so that point errors do not leak
  // into the rotation errors through the cloud's alignment.
  auto frame_rotation = [&](std::size_t f) {
    Eigen::Matrix3d r = rec.frames[f].camera_from_world;
    return a.mirrored ? Eigen::Matrix3d(mirror * r * mirror) : r;
  };
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (std::size_t f = 0; f < rec.frames.size(); ++f) {
    sum += frame_rotation(f).transpose() *
           series.camera_from_model[rec.frames[f].image_index].rotation().matrix();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  const Eigen::Matrix3d world_from_model = svd.matrixU() * d * svd.matrixV().transpose();
  for (std::size_t f = 0; f < rec.frames.size(); ++f) {
    const Eigen::Matrix3d r = frame_rotation(f);
    const Eigen::Matrix3d r_true =
        series.camera_from_model[rec.frames[f].image_index].rotation().matrix();
    out.rotation_error_deg.push_back(RelativeRotationAngle(r * world_from_model, r_true) / kDeg);
    out.cloud_rotation_error_deg.push_back(
        RelativeRotationAngle(r * a.model_from_world.transpose(), r_true) / kDeg);
    const Eigen::Matrix3d r_true0 =
        series.camera_from_model[rec.frames[0].image_index].rotation().matrix();
    out.relative_rotation_signed_deg.push_back(
        (RelativeRotationAngle(rec.frames[f].camera_from_world, rec.frames[0].camera_from_world) -
         RelativeRotationAngle(r_true, r_true0)) /
        kDeg);
    out.relative_rotation_error_deg.push_back(std::abs(out.relative_rotation_signed_deg.back()));
  }
  for (const ReconstructedPoint& p : rec.points) {
    const Eigen::Vector3d x = a.mirrored ? Eigen::Vector3d(mirror * p.position) : p.position;
    out.surface_m.push_back(distance(a.scale * a.model_from_world * x + a.translation));
  }
  if (verbose) out.error_lines = ObservationErrors(series, rec, bvh);
  return out;
}

std::string StageTimes(const Reconstruction& rec) {
  std::ostringstream s;
  for (std::size_t k = 0; k < rec.stage_times.size(); ++k) {
    s << (k ? ", " : "") << rec.stage_times[k].stage << " "
      << Fmt("%.1f", rec.stage_times[k].seconds);
  }
  return s.str();
}

struct RealResult {
  std::string name;
  Reconstruction rec;
  std::vector<double> relative_deg;  // consecutive views
  double seconds = 0;
};

RealResult RunReal(const std::string& name, const std::filesystem::path& dir) {
  RealResult out;
  out.name = name;
  std::vector<std::filesystem::path> paths;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() == ".jpg" || e.path().extension() == ".tif") paths.push_back(e.path());
  }
  std::sort(paths.begin(), paths.end());
  std::vector<ImageU8> images;
  for (const auto& p : paths) images.push_back(StretchToU8(ReadSemImage(p).pixels));
  const auto t0 = std::chrono::steady_clock::now();
  out.rec = Reconstruct(images, ReconstructionOptions{});
  out.seconds = Seconds(t0);
  for (std::size_t f = 1; f < out.rec.frames.size(); ++f) {
    out.relative_deg.push_back(RelativeRotationAngle(out.rec.frames[f].camera_from_world,
                                                     out.rec.frames[f - 1].camera_from_world) /
                               kDeg);
  }
  return out;
}

int Main(int argc, char** argv) {
  std::string doc, only, dump, scenario;
  bool quick = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--doc") && i + 1 < argc) {
      doc = argv[++i];
    } else if (!std::strcmp(argv[i], "--only") && i + 1 < argc) {
      only = argv[++i];
    } else if (!std::strcmp(argv[i], "--dump") && i + 1 < argc) {
      dump = argv[++i];
    } else if (!std::strcmp(argv[i], "--scenario") && i + 1 < argc) {
      scenario = argv[++i];
    } else if (!std::strcmp(argv[i], "--option") && i + 1 < argc) {
      if (!SetOption(argv[++i])) {
        std::cerr << "semvis_sfm_eval: --option " << argv[i]
                  << ": unknown key or invalid value (see SetOption in sfm_eval.cc)\n";
        return 2;
      }
    } else if (!std::strcmp(argv[i], "--true-correspondences") && i + 1 < argc) {
      g_true_sigma_px = std::atof(argv[++i]);
    } else if (!std::strcmp(argv[i], "--keep-measured") && i + 1 < argc) {
      if (std::sscanf(argv[++i], "%lf,%lf", &g_keep_lo_deg, &g_keep_hi_deg) != 2) {
        std::cerr << "semvis_sfm_eval: --keep-measured " << argv[i]
                  << ": expected LO,HI in degrees\n";
        return 2;
      }
    } else if (!std::strcmp(argv[i], "--no-ba")) {
      g_bundle_adjustment = false;
    } else if (!std::strcmp(argv[i], "--quick")) {
      quick = true;
    } else {
      std::cerr
          << "usage: semvis_sfm_eval [--quick] [--doc PATH] [--no-ba] [--only NAME [--dump DIR]] "
             "[--scenario PATH] [--option KEY=VALUE ...] [--true-correspondences SIGMA_PX "
             "[--keep-measured LO,HI]]\n";
      return 2;
    }
  }
  std::vector<SeriesSpec> specs = {
      {"rotation 36 x 10 deg", "scenarios/pollen_nanohelix_36.json", 0, ""},
      {"rotation 100 x 3.6 deg", "scenarios/pollen_nanohelix_100.json", 0, ""},
      {"tilt -60..+60 deg, 5 deg", "scenarios/pollen_tilt_60.json", 0, ""},
      // The same series at 1024 x 1024 (56 nm pixels), a frame and a step every 9 s.
      {"rotation 36 x 10 deg, 1024 px", "scenarios/pollen_nanohelix_36_1024.json", 0, ""},
      {"rotation 100 x 3.6 deg, 1024 px", "scenarios/bench_pollen_100x1024.json", 0, ""},
      {"tilt -60..+60 deg, 5 deg, 1024 px", "scenarios/pollen_tilt_60_1024.json", 0, ""},
  };
  if (quick)
    specs = {{"rotation 12 x 10 deg (quick)", "scenarios/pollen_nanohelix_36.json", 12, ""}};
  // One scenario file of the caller's (ablations: contrast, noise, resolution), with diagnostics.
  if (!scenario.empty()) {
    specs = {{scenario, scenario, 0, ""}};
    only = scenario;
  }
  std::ostringstream md;
  md << "# Reconstruction results (issue 5)\n\n"
     << "Generated by `semvis_sfm_eval --doc docs/reconstruction_results.md` (src/semvis/eval/"
        "sfm_eval.cc); simulated series in process with fixed seeds. Wall-clock times were "
        "measured on the shared 2-core machine under load (inflated).\n\n"
     << "## Simulated pollen series (ground truth)\n\n"
     << "Acceptance: every frame's rotation within 0.1 deg; mean surface distance below 0.2% of "
        "the grain diameter; at least 20,000 points for the 100-frame series.\n\n"
     << "| series | frames (used) | step deg | keypoints/frame | tracks | points | mean track | "
        "rms px | rot err max / mean deg | cloud-aligned rot err max deg | rel. rot err max deg | "
        "surface mean / median / 95% nm | mean % diam. | scale | mirror | met |\n"
     << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  std::ostringstream times, diag;
  for (const SeriesSpec& spec : specs) {
    if (!only.empty() && spec.name.find(only) == std::string::npos) continue;
    std::cerr << "series " << spec.name << "\n";
    const SeriesResult r = RunSeries(spec, !only.empty(), dump);
    const Reconstruction& rec = r.rec;
    if (!rec.ok) {
      md << "| " << r.name << " | " << r.frames << " (0) | " << Fmt("%.1f", r.step_deg) << " | "
         << Fmt("%.0f", r.mean_keypoints) << " | " << rec.tracks << " | failed: " << rec.message
         << " |||||||||| no |\n";
    } else {
      const double max_rot =
          *std::max_element(r.rotation_error_deg.begin(), r.rotation_error_deg.end());
      const double max_rel = *std::max_element(r.relative_rotation_error_deg.begin(),
                                               r.relative_rotation_error_deg.end());
      const double mean_surface = Mean(r.surface_m);
      const double percent = 100 * mean_surface / r.diameter_m;
      const bool enough = r.frames < 100 || rec.points.size() >= 20000;
      const bool met = max_rot < 0.1 && percent < 0.2 && enough && r.frames_used == r.frames;
      md << "| " << r.name << " | " << r.frames << " (" << r.frames_used << ") | "
         << Fmt("%.1f", r.step_deg) << " | " << Fmt("%.0f", r.mean_keypoints) << " | " << rec.tracks
         << " | " << rec.points.size() << " | " << Fmt("%.1f", r.mean_track_length) << " | "
         << Fmt("%.3f", rec.rms_px) << " | " << Fmt("%.3f", max_rot) << " / "
         << Fmt("%.3f", Mean(r.rotation_error_deg)) << " | "
         << Fmt("%.3f", *std::max_element(r.cloud_rotation_error_deg.begin(),
                                          r.cloud_rotation_error_deg.end()))
         << " | " << Fmt("%.3f", max_rel) << " | "
         << Fmt("%.1f", mean_surface * 1e9) << " / "
         << Fmt("%.1f", Percentile(r.surface_m, 0.5) * 1e9) << " / "
         << Fmt("%.1f", Percentile(r.surface_m, 0.95) * 1e9) << " | " << Fmt("%.3f", percent)
         << " | " << Fmt("%.5f", r.alignment.scale) << " | "
         << (r.alignment.mirrored ? "yes" : "no") << " | " << (met ? "yes" : "no") << " |\n";
    }
    times << "| " << r.name << " | " << Fmt("%.1f", r.simulate_s) << " | " << StageTimes(rec)
          << " |\n";
    if (!only.empty()) {
      diag << "### " << r.name << "\n\n```\n";
      for (std::size_t f = 0; f < rec.keypoints_per_frame.size(); ++f) {
        diag << "frame " << f << ": keypoints " << rec.keypoints_per_frame[f];
        if (f < r.rotation_error_deg.size()) {
          diag << ", rotation error " << Fmt("%.4f", r.rotation_error_deg[f]) << " deg (relative "
               << Fmt("%+.4f", r.relative_rotation_signed_deg[f]) << "), observations "
               << rec.frames[f].observations << ", rms " << Fmt("%.3f", rec.frames[f].rms_px);
        }
        diag << "\n";
      }
      // Surface distance by track length: where the mean's tail comes from.
      std::vector<double> track_length, point_rms;
      for (const ReconstructedPoint& p : rec.points) {
        track_length.push_back(p.track_length);
        point_rms.push_back(p.reprojection_error_px);
      }
      SurfaceByBins(diag, "track length", track_length, {2, 3, 5, 10, 20, 1e9}, r.surface_m);
      {
        // Diagnostic: the same ICP with a general affine map; far below the similarity's mean,
        // the cloud is globally distorted (cameras), not locally noisy (features).
        const SurfaceDistance surface(*r.mesh, 1e-6);
        const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
        Eigen::Matrix3d lin = r.alignment.scale * r.alignment.model_from_world;
        Eigen::Vector3d off = r.alignment.translation;
        std::vector<Eigen::Vector3d> x;
        for (const ReconstructedPoint& p : rec.points)
          x.push_back(r.alignment.mirrored ? Eigen::Vector3d(mirror * p.position) : p.position);
        std::vector<double> d(x.size());
        for (int it = 0; it < 10; ++it) {
          Eigen::MatrixXd A(x.size(), 4), B(x.size(), 3);
          std::vector<Eigen::Vector3d> q(x.size());
          for (std::size_t k = 0; k < x.size(); ++k) {
            const Eigen::Vector3d y = lin * x[k] + off;
            q[k] = surface.Closest(y);
            d[k] = (y - q[k]).norm();
          }
          const double limit = 3 * Percentile(d, 0.5);
          int n = 0;
          for (std::size_t k = 0; k < x.size(); ++k) {
            if (d[k] > limit) continue;
            A.row(n) << x[k].transpose(), 1.0;
            B.row(n) = q[k].transpose();
            ++n;
          }
          const Eigen::MatrixXd sol = A.topRows(n).colPivHouseholderQr().solve(B.topRows(n));
          lin = sol.topRows(3).transpose();
          off = sol.row(3).transpose();
        }
        for (std::size_t k = 0; k < x.size(); ++k) d[k] = surface(lin * x[k] + off);
        const Eigen::JacobiSVD<Eigen::Matrix3d> svd(lin);
        diag << "affine-aligned surface mean " << Fmt("%.1f", Mean(d) * 1e9) << " nm, median "
             << Fmt("%.1f", Percentile(d, 0.5) * 1e9) << " nm; singular values "
             << Fmt("%.5f", svd.singularValues()(0)) << " " << Fmt("%.5f", svd.singularValues()(1))
             << " " << Fmt("%.5f", svd.singularValues()(2)) << "\n";
      }
      {
        // Surface distance by the angular span of the views (largest angle between two
        // observing frames' view directions): the depth precision of a point.
        std::vector<double> span(rec.points.size(), 0.0);
        for (std::size_t k = 0; k < rec.points.size(); ++k) {
          std::vector<Eigen::Vector3d> dirs;
          for (std::size_t f = 0; f < rec.frames.size(); ++f) {
            if (rec.observations.w(2 * f, k) != 0)
              dirs.push_back(rec.frames[f].camera_from_world.row(2).transpose());
          }
          double min_cos = 1;
          for (const auto& a : dirs)
            for (const auto& b : dirs) min_cos = std::min(min_cos, a.dot(b));
          span[k] = std::acos(std::clamp(min_cos, -1.0, 1.0)) * 180 / 3.14159265358979;
        }
        // PositionSigmas in nm (the world unit is the metre here).
        std::vector<double> sigma_nm = PositionSigmas(rec, rec.observations);
        for (double& v : sigma_nm) v *= 1e9;
        SurfaceByBins(diag, "position sigma (nm per px of noise)", sigma_nm,
                      {0, 25, 50, 100, 200, 400, 1e9}, r.surface_m);
        {
          // The mean without the worst 10, 5 and 2%: how much of it the tail is.
          std::vector<double> sorted = r.surface_m;
          std::sort(sorted.begin(), sorted.end());
          for (const double keep : {0.90, 0.95, 0.98}) {
            const std::size_t n = std::max<std::size_t>(1, static_cast<std::size_t>(keep * sorted.size()));
            double acc = 0;
            for (std::size_t i = 0; i < n; ++i) acc += sorted[i];
            diag << "mean of the best " << Fmt("%.0f", keep * 100) << "%: "
                 << Fmt("%.1f", acc / n * 1e9) << " nm\n";
          }
        }
        SurfaceByBins(diag, "view span (deg)", span, {0, 10, 20, 30, 45, 60, 1e9}, r.surface_m);
      }
      SurfaceByBins(diag, "point rms (px)", point_rms, {0, 0.15, 0.3, 0.45, 0.6, 1e9}, r.surface_m);
      diag << r.error_lines << r.pair_lines << "```\n\n";
    }
  }
  md << "\nPer-stage wall-clock seconds:\n\n| series | simulate | reconstruct stages "
        "|\n|---|---|---|\n"
     << times.str();
  if (only.empty()) {
    md << "\n## Real SEM series (../shared/data/real)\n\n"
       << "| series | views | points | rms px | relative rotations between consecutive views deg | "
          "seconds |\n|---|---|---|---|---|---|\n";
    for (const auto& [name, dir] :
         {std::pair<std::string, std::string>{"brassica", "../shared/data/real/brassica"},
          {"pollen-a", "../shared/data/real/pollen-a"}}) {
      std::cerr << "real " << name << "\n";
      const RealResult r = RunReal(name, dir);
      std::ostringstream rel;
      for (std::size_t k = 0; k < r.relative_deg.size(); ++k)
        rel << (k ? ", " : "") << Fmt("%.2f", r.relative_deg[k]);
      md << "| " << name << " | " << r.rec.frames.size() << " | " << r.rec.points.size() << " | "
         << Fmt("%.3f", r.rec.rms_px) << " | "
         << (r.rec.ok ? rel.str() : "failed: " + r.rec.message) << " | " << Fmt("%.1f", r.seconds)
         << " |\n";
    }
  }
  md << "\n" << diag.str();
  std::cout << md.str();
  if (!doc.empty()) WriteFileAtomic(doc, md.str());
  return 0;
}

}  // namespace
}  // namespace semvis

int main(int argc, char** argv) {
  return semvis::eval::RunMain("semvis_sfm_eval", semvis::Main, argc, argv);
}
