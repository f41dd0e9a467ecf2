#include "semvis/microscope/simulated_sem.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/mesh/generators.h"
#include "semvis/microscope/timing.h"

namespace semvis {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Axis-aligned box centred at the origin, outward winding.
TriangleMesh MakeBox(double sx, double sy, double sz) {
  TriangleMesh m;
  for (int i = 0; i < 8; ++i) {
    m.vertices.emplace_back((i & 1 ? 0.5 : -0.5) * sx, (i & 2 ? 0.5 : -0.5) * sy, (i & 4 ? 0.5 : -0.5) * sz);
  }
  const int quads[6][4] = {{0, 1, 3, 2}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 3, 7, 6}, {0, 2, 6, 4}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    for (const Eigen::Vector3i& t : {Eigen::Vector3i(q[0], q[1], q[2]), Eigen::Vector3i(q[0], q[2], q[3])}) {
      const Eigen::Vector3d a = m.vertices[t[0]], b = m.vertices[t[1]], c = m.vertices[t[2]];
      const bool outward = (b - a).cross(c - a).dot((a + b + c) / 3.0) > 0;
      m.triangles.push_back(outward ? t : Eigen::Vector3i(t[0], t[2], t[1]));
    }
  }
  return m;
}

// 500x, WD 10 mm, perspective: 0.893 um pixels, a 228.6 um field; no drift.
Scene TestScene(int width = 256, int height = 256) {
  Scene s = MakeEmptyScene(SemOptics{}, 500, 10e-3, width, height, Projection::kPerspective);
  s.drift.velocity_m_per_s.setZero();
  return s;
}

// Box of size_um micrometres.
void AddBox(Scene* scene, const Eigen::Vector3d& size_um, const Trajectory& trajectory, double yield = 0.5) {
  const Eigen::Vector3d size = size_um * 1e-6;
  SceneBody b;
  b.name = "box" + std::to_string(scene->bodies.size());
  b.mesh = std::make_shared<const TriangleMesh>(MakeBox(size.x(), size.y(), size.z()));
  b.yield = yield;
  b.trajectory = trajectory;
  scene->bodies.push_back(b);
}

SE3 At(double x_um, double y_um, double z_um, double yaw_deg = 0) {
  return SE3(SO3::Exp(Eigen::Vector3d(0, 0, yaw_deg * kPi / 180)), Eigen::Vector3d(x_um, y_um, z_um) * 1e-6);
}

struct Stats {
  double mean = 0, sd = 0;
};
// Mean of `a` and the noise sd from (a - b) / sqrt(2) over a rectangle.
Stats FlatStats(const ImageU16& a, const ImageU16& b, int u0, int v0, int u1, int v1) {
  double s = 0, d = 0, d2 = 0;
  long n = 0;
  for (int v = v0; v < v1; ++v) {
    for (int u = u0; u < u1; ++u) {
      s += a(u, v);
      const double x = static_cast<double>(a(u, v)) - b(u, v);
      d += x;
      d2 += x * x;
      ++n;
    }
  }
  const double md = d / n;
  return {s / n, std::sqrt((d2 / n - md * md) / 2.0)};
}

// Anti-aliasing (issue 12 item 6). Parallel projection, so a shift of the whole scene in the
// camera's x-y plane is the same image shift for bodies and substrate.
Scene ParallelScene(int width, int height) {
  Scene s = MakeEmptyScene(SemOptics{}, 500, 10e-3, width, height, Projection::kParallel);
  s.drift.velocity_m_per_s.setZero();
  return s;
}

// Sub-pixel edge position along a row (or column) by area: for an edge rising from level lo
// to hi between i0 and i1, the sum of (hi - f) / (hi - lo) over [i0, i1] is the edge's
// distance from i0 - 1/2. Exact for an area-sampled step whatever the (normalised) blur, and
// for a brightening profile that moves with the edge, once the window reaches both plateaus.
double AreaEdge(const ScanResult& frame, bool along_row, int line, int i0, int i1, double lo, double hi) {
  double sum = 0;
  for (int i = i0; i <= i1; ++i) {
    const double f = along_row ? frame.image(i, line) : frame.image(line, i);
    sum += (hi - f) / (hi - lo);
  }
  return i0 - 0.5 + sum;
}

TEST(SimulatedSem, StaticSceneDriftingBySubpixelStepsMovesItsEdgesByTheDriftNotByJumps) {
  for (const double step_px : {0.13, 0.37}) {
    const Eigen::Vector2d direction(1.0, 0.6);  // both the left (column) and top (row) edges move
    std::vector<Eigen::Vector2d> edges;  // per frame: mean left-edge u, mean top-edge v
    double worst_row = 0, worst_mean = 0;
    std::vector<std::vector<double>> rows_u, cols_v;
    for (int k = 0; k <= 8; ++k) {
      Scene scene = ParallelScene(128, 96);
      scene.substrate.texture_amplitude = 0;  // flat plateaus for the area locator
      const double px = scene.pixel_size_m;
      // A 40 x 30 px box, edges along columns and rows: the case a pixel-centre sample
      // quantises to whole pixels.
      AddBox(&scene, Eigen::Vector3d(40 * px, 30 * px, 8 * px) * 1e6, Trajectory(At(0, 0, -12)));
      const double k_px_per_m = std::get<ParallelCamera>(scene.camera).k;
      scene.camera_from_world =
          SE3(SO3(), Eigen::Vector3d(direction.x(), direction.y(), 0) * k * step_px / k_px_per_m) *
          scene.camera_from_world;
      SimulatedSemOptions options;
      options.noise.shot_noise = false;
      SimulatedSem sem(scene, options);
      const ScanResult frame = sem.Scan(sem.FullFrameRequest(500e-9));
      // Box: u in [44, 84), v in [33, 63) at k = 0 (the image centre is (63.5, 47.5)).
      const double lo = frame.image(20, 48), hi = frame.image(64, 48);
      ASSERT_GT(hi - lo, 5000);
      std::vector<double> us, vs;
      for (int v = 40; v < 58; ++v) us.push_back(AreaEdge(frame, true, v, 34, 55, lo, hi));
      for (int u = 52; u < 76; ++u) vs.push_back(AreaEdge(frame, false, u, 23, 44, lo, hi));
      rows_u.push_back(us);
      cols_v.push_back(vs);
      double mu = 0, mv = 0;
      for (double x : us) mu += x / us.size();
      for (double x : vs) mv += x / vs.size();
      edges.emplace_back(mu, mv);
    }
    for (int k = 1; k <= 8; ++k) {
      const Eigen::Vector2d expected = k * step_px * direction;
      const Eigen::Vector2d moved = edges[k] - edges[0];
      worst_mean = std::max({worst_mean, std::abs(moved.x() - expected.x()), std::abs(moved.y() - expected.y())});
      // Averaged along 18-24 px of edge: the sample pattern's 1/16 px steps, shifted per
      // pixel, average out to about 0.01 px.
      EXPECT_NEAR(moved.x(), expected.x(), 0.02) << "step " << step_px << " frame " << k;
      EXPECT_NEAR(moved.y(), expected.y(), 0.02) << "step " << step_px << " frame " << k;
      for (std::size_t i = 0; i < rows_u[k].size(); ++i) {
        worst_row = std::max(worst_row, std::abs(rows_u[k][i] - rows_u[0][i] - expected.x()));
      }
      for (std::size_t i = 0; i < cols_v[k].size(); ++i) {
        worst_row = std::max(worst_row, std::abs(cols_v[k][i] - cols_v[0][i] - expected.y()));
      }
    }
    // One row alone: within a few sixteenths of a pixel (the sample pattern's resolution);
    // a pixel-centre sample moves it in whole-pixel jumps.
    EXPECT_LT(worst_row, 0.1) << "step " << step_px;
    std::printf("drift %.2f px/frame: edge error worst %.4f px averaged along an edge, %.4f px in one row\n",
                step_px, worst_mean, worst_row);
  }
}

TEST(SimulatedSem, GrazingFaceContributesInProportionToItsProjectedArea) {
  for (const double angle_deg : {1.0, 2.0, 3.0}) {
    std::vector<double> ratios;
    for (const double shift_px : {0.0, 0.3, 0.55, 0.8}) {
      Scene scene = ParallelScene(64, 64);
      scene.substrate.enabled = false;
      const double px = scene.pixel_size_m;
      const double k_px_per_m = std::get<ParallelCamera>(scene.camera).k;
      // One face through the y axis, turned by angle_deg from the beam (z): 20 px deep, 40 px
      // long, so it projects to a strip 20 tan(angle) px wide (0.35, 0.70, 1.05 px).
      const double depth = 20 * px, half_length = 20 * px, t = std::tan(angle_deg * kPi / 180);
      TriangleMesh face;
      face.vertices = {Eigen::Vector3d(0, -half_length, 0), Eigen::Vector3d(0, half_length, 0),
                       Eigen::Vector3d(depth * t, half_length, depth),
                       Eigen::Vector3d(depth * t, -half_length, depth)};
      face.triangles = {Eigen::Vector3i(0, 1, 2), Eigen::Vector3i(0, 2, 3)};
      SceneBody body;
      body.name = "face";
      body.yield = 0.1;  // 0.58 at the 80 deg tilt clamp: inside the 16-bit range
      body.mesh = std::make_shared<const TriangleMesh>(face);
      body.trajectory = Trajectory(SE3(SO3(), Eigen::Vector3d(shift_px / k_px_per_m, 0, -40e-6)));
      scene.bodies.push_back(body);
      SimulatedSemOptions options;
      options.noise.shot_noise = false;
      options.contrast.edge_gain = 0;  // the face's own yield only
      SimulatedSem sem(scene, options);
      const ScanResult frame = sem.Scan(sem.FullFrameRequest(500e-9));
      const NoiseOptions& noise = options.noise;
      double excess = 0;
      for (int v = 0; v < 64; ++v) {
        for (int u = 0; u < 64; ++u) {
          const double yield = (frame.image(u, v) - noise.offset_counts) / noise.gain_counts_per_yield;
          excess += yield - options.contrast.background_yield;
        }
      }
      const double width_px = depth * t * k_px_per_m;
      const double face_yield = TiltYield(body.yield, std::sin(angle_deg * kPi / 180), options.contrast);
      ratios.push_back(excess / (width_px * 40.0 * (face_yield - options.contrast.background_yield)));
    }
    for (double r : ratios) EXPECT_NEAR(r, 1.0, 0.03) << angle_deg << " deg";
  }
}

TEST(SimulatedSem, SnrOfAFlatAreaGrowsAsSqrtDwell) {
  std::vector<double> snr;
  const std::vector<double> dwells = {250e-9, 500e-9, 1000e-9, 2000e-9};
  for (double dwell : dwells) {
    SimulatedSem sem(TestScene());
    const ScanRequest request = sem.FullFrameRequest(dwell);
    const ScanResult a = sem.Scan(request), b = sem.Scan(request);
    const Stats st = FlatStats(a.image, b.image, 8, 8, 248, 248);
    snr.push_back((st.mean - sem.options().noise.offset_counts) / st.sd);
  }
  for (std::size_t i = 1; i < dwells.size(); ++i) {
    const double expected = std::sqrt(dwells[i] / dwells[0]);
    EXPECT_NEAR(snr[i] / snr[0] / expected, 1.0, 0.05) << dwells[i];
  }
  // Absolute: N delta / sqrt(N delta + sigma_det^2) with N = 99.9, delta = 0.25.
  EXPECT_NEAR(snr[1], 24.97 / std::sqrt(24.97 + 0.25), 0.25);
}

TEST(SimulatedSem, EdgeStepIsFiveNoiseSigmasAt500ns) {
  Scene scene = TestScene();
  AddBox(&scene, {120, 200, 20}, Trajectory(At(-60, 0, -10)));  // top face 20 um above the substrate
  SimulatedSem sem(scene);
  const ScanRequest request = sem.FullFrameRequest(500e-9);
  const ScanResult a = sem.Scan(request), b = sem.Scan(request);
  const Stats body = FlatStats(a.image, b.image, 10, 30, 110, 220);
  const Stats substrate = FlatStats(a.image, b.image, 150, 30, 246, 220);
  const double rose = (body.mean - substrate.mean) / substrate.sd;
  EXPECT_NEAR(rose, 5.0, 1.0);
  EXPECT_NEAR(rose / RoseRatio(0.5, 0.25, 500e-9, sem.options().noise), 1.0, 0.05);
  // Proportionally worse at a shorter dwell.
  SimulatedSem fast(scene);
  const ScanRequest fast_request = fast.FullFrameRequest(250e-9);
  const ScanResult c = fast.Scan(fast_request), d = fast.Scan(fast_request);
  const Stats fs = FlatStats(c.image, d.image, 150, 30, 246, 220);
  const double rose_fast = (FlatStats(c.image, d.image, 10, 30, 110, 220).mean - fs.mean) / fs.sd;
  EXPECT_NEAR(rose_fast / rose, std::sqrt(0.5), 0.05);
}

cv::Mat ToMat(const ImageU16& img) {
  cv::Mat m(img.height(), img.width(), CV_64F);
  for (int v = 0; v < img.height(); ++v) {
    for (int u = 0; u < img.width(); ++u) m.at<double>(v, u) = img(u, v);
  }
  return m;
}

Scene TwoBoxScene();

TEST(SimulatedSem, DriftMeasuredByPhaseCorrelationMatchesTheRate) {
  Scene scene = TwoBoxScene();
  scene.drift.velocity_m_per_s = Eigen::Vector2d(30e-6, -20e-6);  // exaggerated: ~5 px per frame
  SimulatedSem sem(scene);
  const ScanRequest request = sem.FullFrameRequest(500e-9);
  std::vector<ScanResult> frames;
  for (int k = 0; k < 5; ++k) {
    frames.push_back(sem.Scan(request));
    sem.Wait(0.1);
  }
  EXPECT_GT(sem.last_stats().bands, 1);
  cv::Mat window;
  cv::createHanningWindow(window, cv::Size(256, 256), CV_64F);
  const cv::Mat first = ToMat(frames[0].image);
  const Eigen::Vector2d rate_px_s = scene.drift.velocity_m_per_s / scene.pixel_size_m;
  // Least-squares rate through the origin: shift_k = rate * (t_k - t_0).
  Eigen::Vector2d num = Eigen::Vector2d::Zero();
  double den = 0;
  for (int k = 1; k < 5; ++k) {
    const cv::Point2d shift = cv::phaseCorrelate(first, ToMat(frames[k].image), window);
    const double dt = frames[k].MidTime() - frames[0].MidTime();
    const Eigen::Vector2d measured(shift.x, shift.y);
    EXPECT_LT((measured - rate_px_s * dt).norm(), 0.5) << "frame " << k << ": " << measured.transpose();
    num += dt * measured;
    den += dt * dt;
  }
  const Eigen::Vector2d rate = num / den;
  EXPECT_LT((rate - rate_px_s).norm(), 0.05 * rate_px_s.norm())
      << "measured " << rate.transpose() << " px/s, configured " << rate_px_s.transpose();
}

Scene TwoBoxScene() {
  Scene scene = TestScene();
  AddBox(&scene, {80, 60, 20}, Trajectory(At(-40, -30, -10, 20)));
  AddBox(&scene, {50, 90, 30}, Trajectory(At(50, 40, -15, -35)), 0.6);
  return scene;
}

TEST(SimulatedSem, RegionScanEqualsTheSamePixelsOfAFullFrame) {
  for (bool shot_noise : {false, true}) {
    SimulatedSemOptions options;
    options.noise.shot_noise = shot_noise;
    options.seed = 42;
    SimulatedSem full_sem(TwoBoxScene(), options), region_sem(TwoBoxScene(), options);
    const ScanResult full = full_sem.Scan(full_sem.FullFrameRequest(500e-9));
    ScanRequest request = region_sem.FullFrameRequest(500e-9);
    request.regions = {{10, 20, 60, 40, 500e-9}, {70, 60, 90, 70, 500e-9}, {200, 200, 56, 56, 500e-9}};
    const ScanResult part = region_sem.Scan(request);
    long compared = 0, different = 0, outside_nonzero = 0;
    for (int v = 0; v < 256; ++v) {
      for (int u = 0; u < 256; ++u) {
        bool inside = false;
        for (const ScanRegion& r : request.regions) {
          inside = inside || (u >= r.u0 && u < r.u0 + r.width && v >= r.v0 && v < r.v0 + r.height);
        }
        EXPECT_EQ(part.mask(u, v), inside ? 1 : 0);
        if (inside) {
          ++compared;
          different += part.image(u, v) != full.image(u, v);
        } else {
          outside_nonzero += part.image(u, v) != 0;
        }
      }
    }
    EXPECT_EQ(compared, 60 * 40 + 90 * 70 + 56 * 56);
    EXPECT_EQ(different, 0) << "shot noise " << shot_noise;
    EXPECT_EQ(outside_nonzero, 0);
    // The band over a region edge sees a body edge: the regions are not blank.
    EXPECT_NE(part.image(100, 95), part.image(150, 125));
  }
}

// Convex hull (monotone chain) and pixel-centre inside test: an independent silhouette.
std::vector<Eigen::Vector2d> Hull(std::vector<Eigen::Vector2d> p) {
  std::sort(p.begin(), p.end(), [](const auto& a, const auto& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  std::vector<Eigen::Vector2d> h(2 * p.size());
  auto cross = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a - o).x() * (b - o).y() - (a - o).y() * (b - o).x();
  };
  std::size_t k = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    while (k >= 2 && cross(h[k - 2], h[k - 1], p[i]) <= 0) --k;
    h[k++] = p[i];
  }
  for (std::size_t i = p.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(h[k - 2], h[k - 1], p[i - 1]) <= 0) --k;
    h[k++] = p[i - 1];
  }
  h.resize(k - 1);
  return h;
}

bool InsideConvex(const std::vector<Eigen::Vector2d>& hull, const Eigen::Vector2d& q) {
  for (std::size_t i = 0; i < hull.size(); ++i) {
    const Eigen::Vector2d a = hull[i], b = hull[(i + 1) % hull.size()];
    if ((b - a).x() * (q - a).y() - (b - a).y() * (q - a).x() < 0) return false;
  }
  return true;
}

TEST(SimulatedSem, GroundTruthPoseProjectsOntoTheRenderedSilhouette) {
  Scene scene = TestScene();
  scene.drift = DriftModel{};  // the default 10 nm/min is in the ground truth too
  AddBox(&scene, {100, 70, 20}, Trajectory(At(10, -5, -10, 25)));
  SimulatedSemOptions options;
  options.noise.shot_noise = false;
  SimulatedSem sem(scene, options);
  const ScanResult r = sem.Scan(sem.FullFrameRequest(500e-9));
  const SE3 pose = sem.GroundTruth(r.MidTime()).at(0).camera_from_model;
  std::vector<Eigen::Vector2d> corners;
  for (const Eigen::Vector3d& c : scene.bodies[0].mesh->vertices) corners.push_back(Project(scene.camera, pose * c));
  const std::vector<Eigen::Vector2d> hull = Hull(corners);
  const double threshold = 4000 + 40000 * 0.375;  // midway between substrate and body yields
  long both = 0, either = 0, area = 0;
  for (int v = 0; v < 256; ++v) {
    for (int u = 0; u < 256; ++u) {
      const bool rendered = r.image(u, v) > threshold;
      const bool projected = InsideConvex(hull, Eigen::Vector2d(u, v));
      both += rendered && projected;
      either += rendered || projected;
      area += projected;
    }
  }
  EXPECT_GT(area, 8000);
  EXPECT_GT(static_cast<double>(both) / either, 0.98);
}

// Smooth shading: on a coarse icosphere (1280 facets) the tilt yield with facet normals steps
// at every facet edge; with interpolated vertex normals it follows the true sphere's
// delta0 / cos(theta) closely (the vertex normals are the sphere's normals at the vertices).
TEST(SimulatedSem, SmoothShadingFollowsTheTrueSurfaceTilt) {
  Scene scene = MakeEmptyScene(SemOptics{}, 2000, 8e-3, 256, 256, Projection::kParallel);
  scene.drift = DriftModel{};
  scene.substrate.enabled = false;
  SceneBody body;
  body.name = "sphere";
  body.mesh = std::make_shared<const TriangleMesh>(MakeSphere(SphereOptions{20e-6, 8}));
  body.yield = 0.5;
  body.trajectory = Trajectory(At(0, 0, -20));
  scene.bodies.push_back(body);
  SimulatedSemOptions options;
  options.noise.shot_noise = false;
  options.contrast.edge_gain = 0;
  options.contrast.blur_sigma_px = 0;
  // RMS of the rendered yield against delta0 / cos(theta) of the exact sphere, over pixels
  // within 70% of the radius (away from the clamp at max_tilt).
  const auto rms_error = [&](bool smooth) {
    Scene s = scene;
    s.bodies[0].smooth_shading = smooth;
    SimulatedSem sem(s, options);
    const ScanResult r = sem.Scan(sem.FullFrameRequest(500e-9));
    const double radius_px = 10e-6 / s.pixel_size_m;
    double sq = 0;
    long n = 0;
    for (int v = 0; v < 256; ++v) {
      for (int u = 0; u < 256; ++u) {
        const double x = (u - 127.5) / radius_px, y = (v - 127.5) / radius_px;
        if (x * x + y * y > 0.49) continue;
        const double cos_theta = std::sqrt(1 - x * x - y * y);
        const double want = options.noise.offset_counts + options.noise.gain_counts_per_yield * 0.5 / cos_theta;
        sq += std::pow((r.image(u, v) - want) / (want - options.noise.offset_counts), 2);
        ++n;
      }
    }
    return std::sqrt(sq / n);
  };
  const double flat = rms_error(false), smooth = rms_error(true);
  std::printf("relative yield error: flat %.4f, smooth %.4f\n", flat, smooth);
  EXPECT_LT(smooth, 0.25 * flat);
  EXPECT_LT(smooth, 0.01);
}

TEST(SimulatedSem, MotionDuringTheScanShearsAVerticalEdge) {
  Scene scene = TestScene();
  const double speed = 0.5e-3;  // m/s along x
  WaypointMotion motion;
  motion.waypoints = {{0.0, At(-50, 0, -10)}, {1.0, SE3(SO3(), At(-50, 0, -10).translation() + Eigen::Vector3d(speed, 0, 0))}};
  AddBox(&scene, {60, 150, 20}, Trajectory().Then(motion));
  SimulatedSemOptions options;
  options.noise.shot_noise = false;
  SimulatedSem sem(scene, options);
  const ScanResult r = sem.Scan(sem.FullFrameRequest(500e-9));
  EXPECT_GT(sem.last_stats().bands, 100);
  // Left edge per row: the first rising crossing of the midway level, interpolated.
  const double threshold = 4000 + 40000 * 0.375;
  std::vector<double> rows, edges;
  for (int v = 60; v < 196; ++v) {
    for (int u = 1; u < 255; ++u) {
      if (r.image(u - 1, v) < threshold && r.image(u, v) >= threshold) {
        const double a = r.image(u - 1, v), b = r.image(u, v);
        rows.push_back(v);
        edges.push_back(u - 1 + (threshold - a) / (b - a));
        break;
      }
    }
  }
  ASSERT_GT(rows.size(), 120u);
  const double n = rows.size();
  double sv = 0, se = 0, svv = 0, sve = 0;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    sv += rows[i], se += edges[i], svv += rows[i] * rows[i], sve += rows[i] * edges[i];
  }
  const double slope = (n * sve - sv * se) / (n * svv - sv * sv);
  const ScanLine& l = r.lines.front();
  const double line_period = r.lines[1].start_s - l.start_s;
  EXPECT_NEAR(line_period, 256 * 500e-9 + sem.capabilities().line_flyback_s, 1e-12);
  const double expected = speed / scene.pixel_size_m * line_period;  // px per row
  EXPECT_NEAR(slope / expected, 1.0, 0.03) << "slope " << slope << " expected " << expected;
}

TEST(SimulatedSem, StaticSceneIsOneBandAndRegionCostFollowsScannedPixels) {
  Scene scene = TestScene(512, 512);
  AddBox(&scene, {80, 60, 20}, Trajectory(At(-40, -30, -10, 20)));
  AddBox(&scene, {50, 90, 30}, Trajectory(At(50, 40, -15, -35)));
  SimulatedSem sem(scene);
  sem.Scan(sem.FullFrameRequest(500e-9));
  EXPECT_EQ(sem.last_stats().bands, 1);
  const long full = sem.last_stats().rasterized_pixels;
  EXPECT_EQ(full, 512L * 512);
  ScanRequest request = sem.FullFrameRequest(500e-9);
  request.regions = {{100, 100, 81, 81, 500e-9}, {300, 300, 81, 81, 500e-9}, {50, 400, 81, 81, 500e-9},
                     {400, 50, 81, 81, 500e-9}};  // 10% of the frame
  sem.Scan(request);
  EXPECT_EQ(sem.last_stats().scanned_pixels, 4L * 81 * 81);
  EXPECT_EQ(sem.last_stats().bands, 4);
  EXPECT_LT(static_cast<double>(sem.last_stats().rasterized_pixels) / full, 0.2);
}

TEST(SimulatedSem, ClockLineTimesAndMetadata) {
  SimulatedSemOptions options;
  options.start_s = 2.0;
  SimulatedSem sem(TwoBoxScene(), options);
  const ScanRequest request = sem.FullFrameRequest(480e-9);  // quantized to 500 ns
  EXPECT_DOUBLE_EQ(request.regions[0].dwell_s, 500e-9);
  const ScanResult r = sem.Scan(request);
  EXPECT_DOUBLE_EQ(r.start_s, 2.0);
  EXPECT_NEAR(sem.now_s(), 2.0 + sem.EstimateDuration(request), 1e-15);
  const std::vector<ScanLine> expected = ScheduleLines(request, sem.capabilities(), 2.0);
  ASSERT_EQ(r.lines.size(), expected.size());
  EXPECT_DOUBLE_EQ(r.lines[100].start_s, expected[100].start_s);
  EXPECT_NEAR(r.PixelTime(10, 100), expected[100].start_s + 10.5 * 500e-9, 1e-15);
  EXPECT_DOUBLE_EQ(r.metadata.magnification, 500);
  EXPECT_DOUBLE_EQ(r.metadata.working_distance_m, 10e-3);
  EXPECT_NEAR(r.metadata.pixel_size_m, 0.1143 / (500 * 256), 1e-15);
  EXPECT_DOUBLE_EQ(r.metadata.dwell_s, 500e-9);
  EXPECT_EQ(r.metadata.detector, "SE (simulated)");
  EXPECT_DOUBLE_EQ(r.metadata.beam_energy_ev, 20e3);
  sem.Wait(1.0);
  EXPECT_EQ(sem.scan_index(), 1u);
  const ScanResult s = sem.Scan(request);
  EXPECT_NEAR(s.start_s, r.start_s + r.duration_s + 1.0, 1e-12);
}

TEST(SimulatedSem, LargerStepZoomsOut) {
  SimulatedSem sem(TwoBoxScene());
  ScanRequest request = ScanRequest::FullFrame(128, 128, 500e-9, 2);
  const ScanResult r = sem.Scan(request);
  EXPECT_DOUBLE_EQ(r.metadata.magnification, 250);
  EXPECT_NEAR(r.metadata.pixel_size_m, 2 * 0.1143 / (500 * 256), 1e-15);
  const Camera request_camera = sem.RequestCamera(request);
  const PerspectiveCamera cam = std::get<PerspectiveCamera>(request_camera);
  const PerspectiveCamera full = std::get<PerspectiveCamera>(sem.scene().camera);
  EXPECT_DOUBLE_EQ(cam.fu, full.fu / 2);
  EXPECT_DOUBLE_EQ(cam.u0, full.u0 / 2);
}

TEST(SimulatedSem, DeterministicUnderASeed) {
  SimulatedSemOptions a, b;
  a.seed = b.seed = 3;
  SimulatedSem s1(TwoBoxScene(), a), s2(TwoBoxScene(), b);
  const ScanResult r1 = s1.Scan(s1.FullFrameRequest(500e-9)), r2 = s2.Scan(s2.FullFrameRequest(500e-9));
  EXPECT_TRUE(std::equal(r1.image.data(), r1.image.data() + r1.image.size(), r2.image.data()));
  b.seed = 4;
  SimulatedSem s3(TwoBoxScene(), b);
  const ScanResult r3 = s3.Scan(s3.FullFrameRequest(500e-9));
  EXPECT_FALSE(std::equal(r1.image.data(), r1.image.data() + r1.image.size(), r3.image.data()));
}

TEST(SimulatedSem, ChargingAndJitterChangeTheImage) {
  Scene scene = TwoBoxScene();
  scene.charging.enabled = true;
  scene.charging.gain_amplitude = 0.3;
  scene.charging.time_scale_s = 0.5;
  SimulatedSemOptions options;
  options.noise.shot_noise = false;
  SimulatedSem sem(scene, options);
  const ScanRequest request = sem.FullFrameRequest(500e-9);
  double lo = 1e9, hi = 0;
  for (int k = 0; k < 6; ++k) {
    const ScanResult r = sem.Scan(request);
    sem.Wait(0.2);
    const double m = FlatStats(r.image, r.image, 150, 150, 250, 250).mean;
    lo = std::min(lo, m), hi = std::max(hi, m);
  }
  EXPECT_GT(hi - lo, 500);  // substrate ~14000 counts; the gain swings by tens of percent

  Scene jittery = TwoBoxScene();
  jittery.drift.line_jitter_px = 0.5;
  SimulatedSem still(TwoBoxScene(), options), shaky(jittery, options);
  const ScanResult a = still.Scan(still.FullFrameRequest(500e-9)), b = shaky.Scan(shaky.FullFrameRequest(500e-9));
  long differ = 0;
  for (std::size_t k = 0; k < a.image.size(); ++k) differ += a.image.data()[k] != b.image.data()[k];
  EXPECT_GT(differ, 1000);
}

TEST(SimulatedSem, RejectsBadRequestsAndScenes) {
  SimulatedSem sem(TwoBoxScene());
  ScanRequest request = sem.FullFrameRequest(500e-9);
  request.regions[0].width = 300;  // beyond the 256 px grid
  EXPECT_THROW(sem.Scan(request), InvalidArgument);
  Scene bad = TwoBoxScene();
  bad.bodies[0].mesh = nullptr;
  EXPECT_THROW(SimulatedSem{bad}, InvalidArgument);
}

TEST(SimulatedSem, ContactSheetTilesFrames) {
  std::vector<ImageU16> frames(5, ImageU16(20, 10, 1000));
  frames[1](3, 3) = 60000;
  const ImageRgb8 sheet = ContactSheet(frames, 3);
  EXPECT_EQ(sheet.width(), 4 + 3 * 24);
  EXPECT_EQ(sheet.height(), 4 + 2 * 14);
  EXPECT_EQ(sheet(4 + 24 + 3, 4 + 3).r, 255);
  EXPECT_EQ(sheet(4, 4).r, 0);
  EXPECT_EQ(sheet(0, 0).r, 24);  // gutter
}

}  // namespace
}  // namespace semvis
