// semvis_dense_eval: issue 17's dense accuracy acceptance on simulated relief with analytic truth
// (scenarios/relief_*_1024.json: 7 frames, -9..+9 deg, 1024 x 1024). Per scenario, in process and
// seeded: simulate -> Reconstruct (what `semvis reconstruct` runs, with its Poisson mesh and
// ResolveDepthReversal) -> RunDense (dense/dense.h; the sparse points when built without the
// dense layer or with --sparse) -> BuildHeightMap (metrology/) -> the measurements:
//   steps:  each pad's height, ISO 5436-1 style against the substrate ring around it (cells
//           classified by their aligned model position, 2 um clear of every wall), against the
//           truth 0.5 / 1.0 / 1.5 um; bar: 1% or 0.2 px of disparity at the widest pair baseline,
//           whichever is larger;
//   sphere: a sphere fitted (algebraic, then Gauss-Newton on the geometric distance, 3-sigma
//           trimming) to the points within 85% of the cap's base radius (aligned model
//           position); truth 20 um;
//   groove: the walls' angle to the reference plane (planes fitted to the cells 1 um clear of
//           the rims and the bottom); truth 54.74 deg;
//   all:    the mean distance of the points to the true surface after a similarity alignment
//           (eval/alignment.h: ray-cast pairs of the sparse points, Umeyama, trimmed ICP on a
//           subsample of the evaluated cloud) over the object size (the diagonal of the aligned
//           cloud's bounding box in the model frame); the bar is 0.3%; dense / sparse points
//           (bar 50x).
// The truth surface is the generators' meshes (all bodies, in body 0's frame): its vertices lie on the analytic ReliefHeight and
// its chords deviate from it by at most s^2 / 8R = 1.6 nm on the sphere (s = 0.5 um).
//
//   semvis_dense_eval [--only NAME] [--sparse] [--frames N] [--out DIR]
// DIR receives NAME_height.tif and NAME_height.png. Run from the repository root.
#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/eval/alignment.h"
#include "semvis/eval/eval_util.h"
#include "semvis/eval/sim_series.h"
#include "semvis/mesh/generators.h"
#include "semvis/mesh/mesh.h"
#include "semvis/metrology/height_map.h"
#include "semvis/metrology/height_map_io.h"
#include "semvis/metrology/surface_metrics.h"
#include "semvis/microscope/scenario.h"
#include "semvis/render/bvh.h"
#include "semvis/sfm/depth_order.h"
#include "semvis/sfm/pipeline.h"
#include "semvis/sfm/surface_mesh.h"
#ifdef SEMVIS_EVAL_WITH_DENSE
#include "semvis/dense/dense.h"
#endif

namespace semvis {
namespace {

using eval::Alignment;
using eval::Fmt;
using eval::Percentile;

constexpr double kDegPerRad = 180.0 / std::numbers::pi;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

enum class Kind { kSteps, kSphere, kGroove, kPollen };

struct Case {
  const char* name;
  const char* scenario;
  Kind kind;
};

constexpr Case kCases[] = {
    {"steps", "scenarios/relief_steps_1024.json", Kind::kSteps},
    {"sphere", "scenarios/relief_sphere_1024.json", Kind::kSphere},
    {"groove", "scenarios/relief_groove_1024.json", Kind::kGroove},
    {"pollen", "scenarios/relief_pollen_1024.json", Kind::kPollen},
};

// The scenarios' relief options (kept equal to the JSON files; checked against the mesh below).
ReliefOptions CaseRelief(Kind kind) {
  ReliefOptions o;
  o.size_m = 140e-6;
  o.thickness_m = 20e-6;
  o.spacing_m = 0.5e-6;
  o.kind = kind == Kind::kSteps ? ReliefKind::kSteps : kind == Kind::kSphere ? ReliefKind::kSphere
                                                                              : ReliefKind::kGroove;
  return o;
}

struct Options {
  std::string only;
  bool sparse = false;
  int frames = 0;
  std::string out;
};

struct Line {
  std::string name, measure, value, truth, error, bar;
  bool pass = false;
};

struct CaseResult {
  std::string name;
  bool ok = false;
  std::string reason;
  long sparse_points = 0, dense_points = 0;
  double reconstruct_s = 0, dense_s = 0;
  double max_baseline_deg = 0;
  double mean_distance_m = 0, median_distance_m = 0, object_size_m = 0;
  double alignment_scale = 0;
  std::string plane_warning;
  std::string depth_order;
  bool mirrored = false;
  int map_w = 0, map_h = 0;
  double map_pixel_m = 0;
  std::vector<Line> lines;
};

// Sphere fit, robust: rounds of an algebraic fit (|x|^2 = 2 c.x + d) and Gauss-Newton on
// |x - c| - r over the kept points, then keeping those within 3 robust sigmas (1.4826 MAD of all
// residuals): stray dense points would otherwise pull the algebraic start off.
struct SphereFit {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  double radius = 0, rms = 0;
  int points = 0;
};

SphereFit FitSphere(const std::vector<Eigen::Vector3d>& x) {
  SphereFit fit;
  if (x.size() < 10) return fit;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : x) mean += p;
  mean /= static_cast<double>(x.size());
  std::vector<char> keep(x.size(), 1);
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  double r = 0;
  for (int round = 0; round < 5; ++round) {
    std::vector<int> kept;
    for (std::size_t k = 0; k < x.size(); ++k) {
      if (keep[k]) kept.push_back(static_cast<int>(k));
    }
    if (kept.size() < 10) break;
    Eigen::MatrixXd a(kept.size(), 4);
    Eigen::VectorXd b(kept.size());
    for (std::size_t i = 0; i < kept.size(); ++i) {
      const Eigen::Vector3d p = x[kept[i]] - mean;
      a.row(i) << 2 * p.x(), 2 * p.y(), 2 * p.z(), 1;
      b(i) = p.squaredNorm();
    }
    const Eigen::Vector4d s = a.colPivHouseholderQr().solve(b);
    c = s.head<3>();
    r = std::sqrt(std::max(0.0, s(3) + c.squaredNorm()));
    for (int it = 0; it < 10; ++it) {
      Eigen::Matrix4d jtj = Eigen::Matrix4d::Zero();
      Eigen::Vector4d jtr = Eigen::Vector4d::Zero();
      for (int k : kept) {
        const Eigen::Vector3d d = x[k] - mean - c;
        const double n = d.norm();
        if (n == 0) continue;
        Eigen::Vector4d j;
        j << -d / n, -1;
        jtj += j * j.transpose();
        jtr += j * (n - r);
      }
      const Eigen::Vector4d step = jtj.ldlt().solve(-jtr);
      c += step.head<3>();
      r += step(3);
      if (step.norm() < 1e-12 * r) break;
    }
    std::vector<double> e(x.size());
    for (std::size_t k = 0; k < x.size(); ++k) e[k] = std::abs((x[k] - mean - c).norm() - r);
    const double sigma = 1.4826 * Percentile(e, 0.5);
    double sq = 0;
    int n = 0;
    for (std::size_t k = 0; k < x.size(); ++k) {
      keep[k] = e[k] <= 3 * sigma;
      if (keep[k]) {
        sq += e[k] * e[k];
        ++n;
      }
    }
    fit.rms = std::sqrt(sq / std::max(1, n));
    fit.points = n;
  }
  fit.centre = c + mean;
  fit.radius = r;
  return fit;
}

// Model-frame position of each valid height-map cell (its plane point lifted to its height).
struct MapCell {
  Eigen::Vector2i pixel;
  Eigen::Vector3d model;
};

std::vector<MapCell> ModelCells(const HeightMap& map, const Alignment& a) {
  const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
  const Eigen::Isometry3d world_from_plane = map.plane_from_world.inverse();
  std::vector<MapCell> cells;
  for (int v = 0; v < map.height_m.height(); ++v) {
    for (int u = 0; u < map.height_m.width(); ++u) {
      const float z = map.height_m(u, v);
      if (!std::isfinite(z)) continue;
      const Eigen::Vector2d xy = map.PlaneXy(u, v);
      Eigen::Vector3d w = world_from_plane * Eigen::Vector3d(xy.x(), xy.y(), z);
      if (a.mirrored) w = mirror * w;
      cells.push_back({{u, v}, a.scale * a.model_from_world * w + a.translation});
    }
  }
  return cells;
}

std::string Um(double m, const char* format = "%.4f") { return Fmt(format, m * 1e6) + " um"; }

void MeasureSteps(const HeightMap& map, const std::vector<MapCell>& cells, double bar_floor_m,
                  CaseResult& out) {
  const ReliefOptions relief = CaseRelief(Kind::kSteps);
  const double clear = 2e-6, ring = 6e-6;
  for (const ReliefPad& pad : ReliefPads(relief)) {
    std::vector<Eigen::Vector2i> top, around;
    for (const MapCell& c : cells) {
      const double x = c.model.x(), y = c.model.y();
      const double dx = std::max({pad.x0_m - x, x - pad.x1_m, 0.0}), dy = std::max({pad.y0_m - y, y - pad.y1_m, 0.0});
      const double outside = std::hypot(dx, dy);
      const bool inside = x > pad.x0_m + clear && x < pad.x1_m - clear && y > pad.y0_m + clear && y < pad.y1_m - clear;
      if (inside) {
        top.push_back(c.pixel);
      } else if (outside > clear && outside < clear + ring && ReliefHeight(relief, x, y) == 0 &&
                 std::abs(x) < 0.5 * relief.size_m - clear) {
        around.push_back(c.pixel);
      }
    }
    Line line{out.name, Fmt("pad %.1f um step height", pad.height_m * 1e6), "-", Um(pad.height_m), "-", "-", false};
    if (top.size() >= 3 && around.size() >= 3) {
      const StepHeight s = MeasureStepHeight(map, around, top);
      const double bar = std::max(0.01 * pad.height_m, bar_floor_m);
      line.value = Um(s.height_m) + " +- " + Fmt("%.1f", s.height_sigma_m * 1e9) + " nm";
      line.error = Fmt("%+.2f%%", 100 * (s.height_m - pad.height_m) / pad.height_m) + " (" +
                   Fmt("%+.1f", (s.height_m - pad.height_m) * 1e9) + " nm)";
      line.bar = Fmt("%.1f nm", bar * 1e9);
      line.pass = std::abs(s.height_m - pad.height_m) <= bar;
    }
    out.lines.push_back(line);
  }
}

// The points whose aligned model position lies within 85% of the cap's base radius.
void MeasureSphere(const HeightMap& map, const std::vector<Eigen::Vector3d>& points, const Alignment& a,
                   CaseResult& out) {
  const ReliefOptions relief = CaseRelief(Kind::kSphere);
  const double base = std::sqrt(std::pow(relief.sphere_radius_m, 2) - std::pow(relief.sphere_centre_z_m, 2));
  const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
  std::vector<Eigen::Vector3d> cap;
  for (const Eigen::Vector3d& p : points) {
    const Eigen::Vector3d w = a.mirrored ? Eigen::Vector3d(mirror * p) : p;
    const Eigen::Vector3d m = a.scale * a.model_from_world * w + a.translation;
    if (m.head<2>().norm() < 0.85 * base) cap.push_back(p);
  }
  const SphereFit fit = FitSphere(cap);
  Line line{out.name, "sphere radius", "-", Um(relief.sphere_radius_m, "%.3f"), "-", "1%", false};
  if (fit.points >= 10) {
    line.value = Um(fit.radius, "%.3f") + " (" + std::to_string(fit.points) + " points, rms " +
                 Fmt("%.0f", fit.rms * 1e9) + " nm)";
    const double e = (fit.radius - relief.sphere_radius_m) / relief.sphere_radius_m;
    line.error = Fmt("%+.2f%%", 100 * e);
    line.pass = std::abs(e) <= 0.01;
  }
  out.lines.push_back(line);
  // The cap's height above the reference plane: centre height + radius.
  const double centre_z = (map.plane_from_world * fit.centre).z();
  const double cap_true = relief.sphere_radius_m + relief.sphere_centre_z_m;
  out.lines.push_back({out.name, "cap height (centre z + r)", Um(centre_z + fit.radius, "%.3f"), Um(cap_true, "%.3f"),
                       Fmt("%+.2f%%", 100 * (centre_z + fit.radius - cap_true) / cap_true), "(info)", true});
}

void MeasureGroove(const HeightMap& map, const std::vector<MapCell>& cells, CaseResult& out) {
  const ReliefOptions relief = CaseRelief(Kind::kGroove);
  const double half = relief.groove_width_m / 2, clear = 1e-6;
  for (int side : {-1, +1}) {
    std::vector<Eigen::Vector3d> wall;
    for (const MapCell& c : cells) {
      const double x = side * c.model.x();
      if (x > clear && x < half - clear && std::abs(c.model.y()) < 0.4 * relief.size_m) {
        const Eigen::Vector2d xy = map.PlaneXy(c.pixel.x(), c.pixel.y());
        wall.push_back(Eigen::Vector3d(xy.x(), xy.y(), map.height_m(c.pixel.x(), c.pixel.y())));
      }
    }
    Line line{out.name, side < 0 ? "wall angle (-x)" : "wall angle (+x)", "-", Fmt("%.2f deg", relief.groove_wall_deg),
              "-", "(info)", true};
    if (wall.size() >= 10) {
      const PlaneFit f = FitReferencePlane(wall);
      const double angle = std::acos(std::min(1.0, std::abs(f.plane.normal.z()))) * kDegPerRad;
      line.value = Fmt("%.2f deg", angle) + " (" + std::to_string(wall.size()) + " cells)";
      line.error = Fmt("%+.2f deg", angle - relief.groove_wall_deg);
    }
    out.lines.push_back(line);
  }
}

std::vector<Eigen::Vector3d> Subsample(const std::vector<Eigen::Vector3d>& x, std::size_t max) {
  if (x.size() <= max) return x;
  std::vector<Eigen::Vector3d> out;
  const double stride = double(x.size()) / max;
  for (std::size_t k = 0; k < max; ++k) out.push_back(x[static_cast<std::size_t>(k * stride)]);
  return out;
}

CaseResult RunCase(const Case& c, const Options& options) {
  CaseResult out;
  out.name = c.name;
  ScenarioOverrides overrides;
  if (options.frames > 0) overrides.frames = options.frames;
  const Scenario scenario = ReadScenario(c.scenario, overrides);
  const SimulatedSeries series = SimulatePollenSeries(scenario, false);
  // The truth: every body's mesh in body 0's model frame (the grain and its plate move together).
  std::vector<TriangleMesh> parts;
  const SE3 model_from_world = scenario.scene.bodies[0].trajectory.Pose(0).Inverse();
  for (const SceneBody& body : scenario.scene.bodies) {
    TriangleMesh part = *body.mesh;
    Transform(model_from_world * body.trajectory.Pose(0), &part);
    parts.push_back(std::move(part));
  }
  const TriangleMesh truth_mesh = Merge(parts);
  if (c.kind != Kind::kPollen) {
    const TriangleMesh truth = MakeRelief([&] {
      ReliefOptions o = CaseRelief(c.kind);
      o.step_height_m = 0.5e-6;
      return o;
    }());
    bool same = truth.vertices.size() == series.mesh->vertices.size();
    for (std::size_t k = 0; same && k < truth.vertices.size(); ++k) {
      same = (truth.vertices[k] - series.mesh->vertices[k]).norm() < 1e-12;  // um -> m rounding
    }
    SEMVIS_CHECK(same, c.scenario << ": its relief options differ from the eval's (CaseRelief)");
  }

  const auto t0 = std::chrono::steady_clock::now();
  ReconstructionOptions rec_options;
  rec_options.pixel_size_m = series.pixel_size_m;
  Reconstruction rec = Reconstruct(series.images, rec_options);
  if (!rec.ok) {
    out.reason = "reconstruct: " + rec.message;
    return out;
  }
  // As `semvis reconstruct`: the mesh settles the affine depth reversal.
  SurfaceMeshResult mesh = MeshReconstruction(rec, SurfaceMeshOptions());
  if (mesh.ok) {
    const DepthOrder order = ResolveDepthReversal(rec, mesh.mesh, series.images[0].width(), series.images[0].height());
    out.depth_order = Fmt("%.3f", order.Fraction()) + " of " + std::to_string(order.tested) + " in front";
  } else {
    out.depth_order = "no mesh (" + mesh.message + ")";
  }
  out.reconstruct_s = Seconds(t0);
  out.sparse_points = static_cast<long>(rec.points.size());
  // A nearly planar relief leaves the affine depth reversal to the stage's tilt sense: the
  // occlusion test puts every point in front either way. The truth stands in for the operator,
  // who knows which way the stage tilted; the reversal is reported.
  const Bvh bvh(truth_mesh);
  const std::optional<Alignment> sparse_alignment = eval::AlignByRays(series, rec, bvh);
  if (!sparse_alignment) {
    out.reason = "fewer than 10 sparse points see the truth mesh";
    return out;
  }
  if (sparse_alignment->mirrored) {
    MirrorDepth(rec);
    out.mirrored = true;
  }

  std::vector<Eigen::Vector3d> points;
  const auto t1 = std::chrono::steady_clock::now();
#ifdef SEMVIS_EVAL_WITH_DENSE
  if (!options.sparse) {
    const DenseResult dense = RunDense(rec, series.images, DenseOptions());
    if (!dense.ok()) {
      out.reason = std::string("dense: ") + ToString(dense.status) + ": " + dense.reason;
      return out;
    }
    for (const DensePoint& p : dense.points) points.push_back(p.position);
    for (const DensePairStats& p : dense.pairs) out.max_baseline_deg = std::max(out.max_baseline_deg, p.baseline_deg);
  }
#endif
  if (points.empty()) {
    for (const ReconstructedPoint& p : rec.points) points.push_back(p.position);
    out.max_baseline_deg = 18;  // sparse tracks span the series
  }
  out.dense_s = Seconds(t1);
  out.dense_points = static_cast<long>(points.size());

  // Alignment to the truth (for the surface distance and to classify cells by model position).
  std::optional<Alignment> alignment = eval::AlignByRays(series, rec, bvh);
  const eval::SurfaceDistance surface(truth_mesh, 2e-6);
  eval::RefineOnSurface(Subsample(points, 20000), surface, *alignment);
  out.alignment_scale = alignment->scale;
  const Eigen::Matrix3d mirror = Eigen::Vector3d(1, 1, -1).asDiagonal();
  std::vector<double> distance;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = -lo;
  for (const Eigen::Vector3d& p : Subsample(points, 200000)) {
    const Eigen::Vector3d w = alignment->mirrored ? Eigen::Vector3d(mirror * p) : p;
    const Eigen::Vector3d m = alignment->scale * alignment->model_from_world * w + alignment->translation;
    distance.push_back(surface(m));
    lo = lo.cwiseMin(m);
    hi = hi.cwiseMax(m);
  }
  out.object_size_m = (hi - lo).norm();
  double sum = 0;
  for (double d : distance) sum += d;
  out.mean_distance_m = sum / std::max<std::size_t>(1, distance.size());
  out.median_distance_m = Percentile(distance, 0.5);

  // Height map as a user makes it: the viewer's side from the middle frame's camera.
  HeightMapOptions map_options;
  map_options.toward_viewer = -rec.frames[rec.frames.size() / 2].camera_from_world.row(2).transpose();
  const HeightMapResult map = BuildHeightMap(points, map_options);
  out.plane_warning = map.plane.warning;
  out.map_w = map.map.height_m.width();
  out.map_h = map.map.height_m.height();
  out.map_pixel_m = map.map.pixel_size_m;
  if (!options.out.empty()) {
    std::filesystem::create_directories(options.out);
    WriteHeightTiff(std::filesystem::path(options.out) / (out.name + "_height.tif"), map.map);
    WriteHeightPng(std::filesystem::path(options.out) / (out.name + "_height.png"), map.map);
  }
  const std::vector<MapCell> cells = ModelCells(map.map, *alignment);
  // 0.2 px of disparity at the widest baseline beta: a height of 0.2 p / sin(beta).
  const double bar_floor = 0.2 * series.pixel_size_m / std::sin(out.max_baseline_deg / kDegPerRad);
  if (c.kind == Kind::kSteps) MeasureSteps(map.map, cells, bar_floor, out);
  if (c.kind == Kind::kSphere) MeasureSphere(map.map, points, *alignment, out);
  if (c.kind == Kind::kGroove) MeasureGroove(map.map, cells, out);
  const double fraction = out.mean_distance_m / out.object_size_m;
  out.lines.push_back({out.name, "mean surface distance / object size",
                       Fmt("%.1f nm", out.mean_distance_m * 1e9) + " / " + Um(out.object_size_m, "%.1f"),
                       "0", Fmt("%.3f%%", 100 * fraction), "0.3%", fraction <= 0.003});
  const double ratio = double(out.dense_points) / std::max(1L, out.sparse_points);
  out.lines.push_back({out.name, "dense / sparse points",
                       std::to_string(out.dense_points) + " / " + std::to_string(out.sparse_points), "-",
                       Fmt("%.1fx", ratio), "50x", ratio >= 50});
  out.ok = true;
  return out;
}

int Main(int argc, char** argv) {
  Options options;
  for (int k = 1; k < argc; ++k) {
    const std::string a = argv[k];
    const bool has_value = k + 1 < argc;
    if (a == "--only" && has_value) {
      options.only = argv[++k];
    } else if (a == "--sparse") {
      options.sparse = true;
    } else if (a == "--frames" && has_value) {
      options.frames = std::atoi(argv[++k]);
    } else if (a == "--out" && has_value) {
      options.out = argv[++k];
    } else {
      std::fprintf(stderr, "usage: semvis_dense_eval [--only NAME] [--sparse] [--frames N] [--out DIR]\n");
      return 2;
    }
  }
#ifndef SEMVIS_EVAL_WITH_DENSE
  options.sparse = true;
#endif
  std::ostringstream md;
  md << "| scenario | measure | measured | truth | error | bar | pass |\n|---|---|---|---|---|---|---|\n";
  std::ostringstream info;
  for (const Case& c : kCases) {
    if (!options.only.empty() && options.only != c.name) continue;
    const CaseResult r = RunCase(c, options);
    if (!r.ok) {
      md << "| " << r.name << " | failed: " << r.reason << " | | | | | no |\n";
      continue;
    }
    for (const Line& l : r.lines) {
      md << "| " << l.name << " | " << l.measure << " | " << l.value << " | " << l.truth << " | " << l.error
         << " | " << l.bar << " | " << (l.bar == "(info)" ? "" : l.pass ? "yes" : "no") << " |\n";
    }
    info << "- " << r.name << ": " << (options.sparse ? "sparse" : "dense") << " cloud, reconstruct "
         << Fmt("%.1f", r.reconstruct_s) << " s, dense " << Fmt("%.1f", r.dense_s) << " s, widest pair "
         << Fmt("%.1f", r.max_baseline_deg) << " deg, alignment scale " << Fmt("%.5f", r.alignment_scale)
         << (r.mirrored ? "; the sparse result was depth-mirrored (set right by the known tilt sense)" : "") << ", depth order " << r.depth_order
         << ", median surface distance " << Fmt("%.1f", r.median_distance_m * 1e9) << " nm, height map "
         << r.map_w << " x " << r.map_h << " at " << Fmt("%.1f", r.map_pixel_m * 1e9) << " nm"
         << (r.plane_warning.empty() ? "" : "; " + r.plane_warning) << "\n";
    std::cout << md.str() << "\n" << info.str() << std::flush;
    md.str("");
    md << "| scenario | measure | measured | truth | error | bar | pass |\n|---|---|---|---|---|---|---|\n";
    info.str("");
  }
  return 0;
}

}  // namespace
}  // namespace semvis

int main(int argc, char** argv) {
  return semvis::eval::RunMain("semvis_dense_eval", semvis::Main, argc, argv);
}
