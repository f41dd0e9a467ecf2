// Region-of-interest planning (thesis sec. 4.6): synthetic samples for the observability guard
// and the geometry, and the static 500x gripper of the simulated SEM, tracked in process, for the
// selection, the target rate and tracking from the planned regions' pixels only.
#include "semvis/track/region_planner.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "semvis/core/check.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/microscope/timing.h"
#include "semvis/track/sim_test_util.h"

namespace semvis {
namespace {

// Timing only: the planner never scans.
class TimingController : public ScanController {
 public:
  explicit TimingController(ScanCapabilities capabilities) : capabilities_(std::move(capabilities)) {}
  const ScanCapabilities& capabilities() const override { return capabilities_; }
  ScanResult Scan(const ScanRequest&) override { SEMVIS_CHECK_RUNTIME(false, "timing only"); }

 private:
  ScanCapabilities capabilities_;
};

bool InRegion(const ScanRegion& r, const Eigen::Vector2d& p) {
  // Pixel centres are integers: the pixel holding p is its rounding.
  const long u = std::lround(p.x()), v = std::lround(p.y());
  return u >= r.u0 && u < r.u0 + r.width && v >= r.v0 && v < r.v0 + r.height;
}

bool Scanned(const ScanRequest& request, const Eigen::Vector2d& p) {
  return std::any_of(request.regions.begin(), request.regions.end(),
                     [&](const ScanRegion& r) { return InRegion(r, p); });
}

bool Overlap(const ScanRegion& a, const ScanRegion& b) {
  return a.u0 < b.u0 + b.width && b.u0 < a.u0 + a.width && a.v0 < b.v0 + b.height && b.v0 < a.v0 + a.height;
}

void ExpectDisjointInside(const ScanRequest& request) {
  for (std::size_t i = 0; i < request.regions.size(); ++i) {
    const ScanRegion& r = request.regions[i];
    EXPECT_GE(r.u0, 0);
    EXPECT_GE(r.v0, 0);
    EXPECT_LE(r.u0 + r.width, request.image_width);
    EXPECT_LE(r.v0 + r.height, request.image_height);
    for (std::size_t j = i + 1; j < request.regions.size(); ++j) {
      EXPECT_FALSE(Overlap(r, request.regions[j])) << "regions " << i << " and " << j;
    }
  }
}

// Condition number of sum w r r^T of the chosen samples on the eigen-directions of the full
// information with e_k >= e_max / max_condition, in the body metric (computed here, not by the
// planner).
double SelectedCondition(std::span<const PlannerSample> samples, const PlannerBody& body, int body_index,
                         const std::vector<int>& chosen, double max_condition, bool se2) {
  const int dof = se2 ? 3 : 6;
  Eigen::VectorXd scale(dof);
  for (int c = 0; c < dof; ++c) {
    scale(c) = (se2 ? c == 2 : c >= 3) ? 1.0 / body.radius_px : body.pixel_size_m;
  }
  const auto info = [&](auto&& use) {
    Eigen::MatrixXd a = Eigen::MatrixXd::Zero(dof, dof);
    for (std::size_t i = 0; i < samples.size(); ++i) {
      if (samples[i].body != body_index || samples[i].weight <= 0 || !use(static_cast<int>(i))) continue;
      const Eigen::VectorXd r = samples[i].row.head(dof).transpose().cwiseProduct(scale);
      a += samples[i].weight * r * r.transpose();
    }
    return a;
  };
  const Eigen::MatrixXd full = info([](int) { return true; });
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(full);
  const double e_max = es.eigenvalues()(dof - 1);
  std::vector<int> keep;
  for (int k = 0; k < dof; ++k) {
    if (es.eigenvalues()(k) >= e_max / max_condition) keep.push_back(k);
  }
  Eigen::MatrixXd p(dof, keep.size());
  for (std::size_t k = 0; k < keep.size(); ++k) p.col(k) = es.eigenvectors().col(keep[k]);
  const Eigen::MatrixXd sel = info([&](int i) { return std::binary_search(chosen.begin(), chosen.end(), i); });
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> s(p.transpose() * sel * p);
  const double lo = s.eigenvalues()(0), hi = s.eigenvalues()(keep.size() - 1);
  return lo > 0 ? hi / lo : INFINITY;
}

// A planar body (SE(2), parallel camera, k px per metre) seen as an L: a long horizontal edge
// (normal y: it fixes y and the rotation) of `long_count` samples and a short vertical edge at
// its right end (normal x) of `short_count` samples, which alone fix x and so have by far the
// highest leverage.
struct PlanarL {
  std::vector<PlannerSample> samples;
  std::vector<PlannerBody> bodies;
};
PlanarL MakePlanarL(int long_count, int short_count) {
  const double pixel_m = 1e-7, k = 1.0 / pixel_m;
  const Eigen::Vector2d centre(200, 150);
  PlanarL l;
  l.bodies.push_back({pixel_m, 120.0, Eigen::Vector2d(3, -2)});
  const auto add = [&](double x_px, double y_px, const Eigen::Vector2d& n) {
    PlannerSample s;
    s.pixel = centre + Eigen::Vector2d(x_px, y_px);
    const double x = x_px * pixel_m, y = y_px * pixel_m;
    // d p / d [v1 v2 w] = k [1 0 -y; 0 1 x] (eq. 4.36), projected on the normal.
    s.row << k * n.x(), k * n.y(), k * (n.y() * x - n.x() * y), 0, 0, 0;
    s.weight = 1.0;
    l.samples.push_back(s);
  };
  for (int i = 0; i < long_count; ++i) add(-100.0 + 200.0 * i / (long_count - 1), 0.0, {0, 1});
  for (int i = 0; i < short_count; ++i) add(100.0, -6.0 + 12.0 * i / std::max(1, short_count - 1), {1, 0});
  return l;
}

TEST(RegionPlannerOptions, ProblemNamesTheField) {
  EXPECT_EQ(RegionPlannerOptions{}.Problem(), "");
  RegionPlannerOptions o;
  o.lambda = -1;
  EXPECT_NE(o.Problem().find("lambda"), std::string::npos);
  o = {};
  o.target_hz = NAN;
  EXPECT_NE(o.Problem().find("target_hz"), std::string::npos);
  o = {};
  o.max_condition = 0.5;
  EXPECT_NE(o.Problem().find("max_condition"), std::string::npos);
  o = {};
  o.min_region_px = 0;
  EXPECT_NE(o.Problem().find("min_region_px"), std::string::npos);
  o = {};
  o.margin_px = -1;
  EXPECT_NE(o.Problem().find("margin_px"), std::string::npos);
  TrackerOptions t;
  t.search.half_length_px = 16;
  t.se2 = true;
  t.loss.min_samples = 7;
  const RegionPlannerOptions f = RegionPlannerOptions::FromTracker(t);
  EXPECT_EQ(f.search_half_length_px, 16);
  EXPECT_TRUE(f.se2);
  EXPECT_EQ(f.min_samples_per_body, 7);
}

TEST(RegionPlanner, BadInputThrows) {
  const PlanarL l = MakePlanarL(20, 4);
  const TimingController controller(DefaultCapabilities());
  const ScanRequest full = ScanRequest::FullFrame(400, 300, 500e-9);
  RegionPlannerOptions options;
  options.se2 = true;
  options.lambda = -2;
  EXPECT_THROW(PlanRegions(l.samples, l.bodies, controller, full, options), InvalidArgument);
  options.lambda = 1.2;
  std::vector<PlannerSample> bad = l.samples;
  bad[3].body = 1;
  EXPECT_THROW(PlanRegions(bad, l.bodies, controller, full, options), InvalidArgument);
  bad = l.samples;
  bad[2].pixel.x() = NAN;
  EXPECT_THROW(PlanRegions(bad, l.bodies, controller, full, options), InvalidArgument);
  std::vector<PlannerBody> bodies = l.bodies;
  bodies[0].radius_px = 0;
  EXPECT_THROW(PlanRegions(l.samples, bodies, controller, full, options), InvalidArgument);
  ScanRequest empty = full;
  empty.regions.clear();
  EXPECT_THROW(PlanRegions(l.samples, l.bodies, controller, empty, options), InvalidArgument);
}

TEST(RegionPlanner, NoUsedSamplesPlansTheFullFrame) {
  PlanarL l = MakePlanarL(20, 4);
  for (PlannerSample& s : l.samples) s.weight = 0;
  const TimingController controller(DefaultCapabilities());
  const ScanRequest full = ScanRequest::FullFrame(400, 300, 500e-9);
  RegionPlannerOptions options;
  options.se2 = true;
  const RegionPlan plan = PlanRegions(l.samples, l.bodies, controller, full, options);
  EXPECT_EQ(plan.status, RegionPlanStatus::kNoSamples);
  ASSERT_EQ(plan.request.regions.size(), 1u);
  EXPECT_EQ(plan.request.regions[0].width, 400);
  EXPECT_NEAR(plan.duration_s, controller.EstimateDuration(full), 1e-15);
}

// The top-leverage samples alone (the short edge) leave y unobservable; the guard must add
// long-edge samples until the condition number is bounded.
TEST(RegionPlanner, GuardRestoresADegenerateSelection) {
  const PlanarL l = MakePlanarL(100, 4);
  const TimingController controller(DefaultCapabilities());
  const ScanRequest full = ScanRequest::FullFrame(400, 300, 500e-9);
  RegionPlannerOptions options;
  options.se2 = true;
  options.min_samples_per_body = 0;
  options.lambda = 3.0;
  options.max_condition = 50;

  // Check the premise: leverage alone picks exactly the short edge, which is singular.
  std::vector<JacobianRow> rows;
  std::vector<double> w, h(l.samples.size());
  for (const PlannerSample& s : l.samples) {
    rows.push_back(s.row);
    w.push_back(s.weight);
  }
  LeverageQr qr;
  const int rank = qr.Compute(rows, w, Eigen::MatrixXd::Identity(6, 3), h);
  ASSERT_EQ(rank, 3);
  std::vector<int> top;
  for (std::size_t i = 0; i < h.size(); ++i) {
    if (h[i] * l.samples.size() / rank > options.lambda) top.push_back(static_cast<int>(i));
  }
  ASSERT_EQ(top.size(), 4u);
  EXPECT_GE(top.front(), 100);
  EXPECT_TRUE(std::isinf(SelectedCondition(l.samples, l.bodies[0], 0, top, options.max_condition, true)));

  const RegionPlan plan = PlanRegions(l.samples, l.bodies, controller, full, options);
  EXPECT_EQ(plan.status, RegionPlanStatus::kOk);
  ASSERT_EQ(plan.bodies.size(), 1u);
  EXPECT_EQ(plan.bodies[0].selected, 4);
  EXPECT_GT(plan.bodies[0].guard_added, 0);
  EXPECT_LT(plan.bodies[0].guard_added, 50);  // restores, does not take everything
  EXPECT_EQ(plan.bodies[0].determined, 3);
  const double condition = SelectedCondition(l.samples, l.bodies[0], 0, plan.selected, options.max_condition, true);
  EXPECT_LE(condition, options.max_condition);
  EXPECT_NEAR(plan.condition, condition, 1e-6 * condition);
  for (int i : plan.selected) EXPECT_TRUE(Scanned(plan.request, l.samples[i].pixel)) << i;
}

// Random samples of two bodies, with zero-overhead and real timing, region limits: every
// selected sample's reach (search length around it and its predicted position) is scanned,
// regions are disjoint and inside the image.
TEST(RegionPlanner, RegionsCoverTheSelectionWithoutOverlap) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 12; ++trial) {
    std::vector<PlannerSample> samples;
    std::vector<PlannerBody> bodies = {{2e-7, 80, Eigen::Vector2d(4 * u(rng), 4 * u(rng))},
                                       {2e-7, 60, Eigen::Vector2d(4 * u(rng), 4 * u(rng))}};
    for (int i = 0; i < 200; ++i) {
      PlannerSample s;
      s.body = i % 2;
      s.pixel = Eigen::Vector2d(250 + 240 * u(rng), 250 + 240 * u(rng));
      for (int c = 0; c < 6; ++c) s.row(c) = (c < 3 ? 5e6 : 80) * u(rng);
      s.weight = u(rng) > -0.8 ? 1.0 : 0.0;
      samples.push_back(s);
    }
    ScanCapabilities caps = trial % 2 == 0 ? DefaultCapabilities() : ZeroOverheadCapabilities();
    const TimingController controller(caps);
    RegionPlannerOptions options;
    options.lambda = 0.6 + 0.1 * trial;
    options.max_regions = trial % 3 == 0 ? 3 : 0;
    options.search_half_length_px = 10;
    const ScanRequest full = ScanRequest::FullFrame(500, 500, 500e-9);
    const RegionPlan plan = PlanRegions(samples, bodies, controller, full, options);
    ASSERT_EQ(plan.status, RegionPlanStatus::kOk) << plan.reason;
    ASSERT_FALSE(plan.request.regions.empty());
    EXPECT_LE(static_cast<int>(plan.request.regions.size()), options.max_regions > 0 ? 3 : caps.max_regions);
    ExpectDisjointInside(plan.request);
    EXPECT_NO_THROW(controller.CheckRequest(plan.request));
    EXPECT_NEAR(plan.duration_s, controller.EstimateDuration(plan.request), 1e-15);
    for (int i : plan.selected) {
      const PlannerSample& s = samples[i];
      EXPECT_GT(s.weight, 0);
      for (double dx : {-10.0, 10.0}) {
        for (double dy : {-10.0, 10.0}) {
          for (double t : {0.0, 1.0}) {
            Eigen::Vector2d p = s.pixel + t * bodies[s.body].predicted_motion_px + Eigen::Vector2d(dx, dy);
            p = p.cwiseMax(0.0).cwiseMin(499.0);  // the part inside the image
            EXPECT_TRUE(Scanned(plan.request, p)) << "trial " << trial << " sample " << i;
          }
        }
      }
    }
  }
}

// The static 500x gripper, tracked from the truth over two full frames.
struct StaticGripper {
  Scenario scenario;
  std::unique_ptr<SimulatedSem> sem;
  testing::TrackingStart start;
  TrackerOptions options;
  std::unique_ptr<Tracker> tracker;
  ScanResult last_scan;
};

StaticGripper& Gripper() {
  static StaticGripper* g = [] {
    auto* s = new StaticGripper;
    ScenarioOverrides overrides;
    overrides.seed = 3;
    s->scenario = ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_static_500x.json", overrides);
    s->sem = std::make_unique<SimulatedSem>(s->scenario.scene, s->scenario.sem);
    s->start = testing::StartTracking(s->scenario, *s->sem);
    s->tracker = std::make_unique<Tracker>(s->start.camera, s->start.models, s->start.initial, s->options);
    for (int f = 0; f < 2; ++f) {
      s->last_scan = s->sem->Scan(s->start.request);
      const TrackResult r = s->tracker->Track(s->last_scan.image.view(), s->last_scan.MidTime());
      EXPECT_TRUE(r.AllOk());
    }
    return s;
  }();
  return *g;
}

std::vector<Eigen::Vector2d> Still(const StaticGripper& g) {
  return std::vector<Eigen::Vector2d>(g.tracker->models().size(), Eigen::Vector2d::Zero());
}

TEST(RegionPlannerSim, SelectsByLeverageAndCoversEverySearchLine) {
  StaticGripper& g = Gripper();
  const Tracker& tracker = *g.tracker;
  const std::vector<Eigen::Vector2d> motion(tracker.models().size(), Eigen::Vector2d(5.0, -3.0));
  RegionPlannerOptions options = RegionPlannerOptions::FromTracker(g.options);
  int previous_selected = 1 << 30;
  for (double lambda : {0.8, 1.2, 2.0, 3.0}) {
    options.lambda = lambda;
    const RegionPlan plan = PlanRegions(tracker, motion, *g.sem, g.start.request, options);
    ASSERT_EQ(plan.status, RegionPlanStatus::kOk) << plan.reason;
    ASSERT_EQ(plan.bodies.size(), 2u);  // the gripper's two arms
    int selected = 0;
    for (const BodyRegionPlan& body : plan.bodies) {
      std::printf("lambda %.1f: %d of %d used selected, %d by the guard, condition %.3g (full %.3g, %d determined, "
                  "rank %d)\n",
                  lambda, body.selected, body.used, body.guard_added, body.condition, body.full_condition,
                  body.determined, body.rank);
      EXPECT_GT(body.used, 100);
      EXPECT_GE(body.selected, options.min_samples_per_body);
      EXPECT_LE(body.condition, options.max_condition);
      selected += body.selected;
    }
    std::printf("lambda %.1f: %zu regions, %.2f ms (%.1f Hz)\n", lambda, plan.request.regions.size(),
                1e3 * plan.duration_s, plan.rate_hz);
    EXPECT_LE(selected, previous_selected);
    previous_selected = selected;
    EXPECT_LE(plan.condition, options.max_condition);
    EXPECT_NO_THROW(g.sem->CheckRequest(plan.request));
    ExpectDisjointInside(plan.request);
    EXPECT_NEAR(plan.duration_s, g.sem->EstimateDuration(plan.request), 1e-15);
    EXPECT_LT(plan.duration_s, g.sem->EstimateDuration(g.start.request));
    // Every selected sample's search line, now and after the predicted motion, is scanned as
    // the tracker asks with a mask: the line extended by 1 + m px and widened by m px, m =
    // ceil(3 sigma) + 2 (tracker.cc, LineScanned); points outside the image excepted.
    const double m = std::ceil(3.0 * g.options.smoothing_sigma_px) + 2.0;
    const double reach = options.search_half_length_px + 1 + m;
    const int width = g.start.request.image_width, height = g.start.request.image_height;
    for (int i : plan.selected) {
      const EdgeSample& s = tracker.last_samples()[i];
      EXPECT_GT(tracker.last_weights()[i], 0.0);
      const Eigen::Vector2d p = Project(g.start.camera, tracker.poses()[s.body] * s.p_in_model);
      const Eigen::Vector2d across(-s.normal.y(), s.normal.x());
      for (double t : {0.0, 1.0}) {
        for (double k = -reach; k <= reach; k += 0.5) {
          for (double a : {-m, 0.0, m}) {
            const Eigen::Vector2d q = p + t * motion[0] + k * s.normal + a * across;
            if (q.x() < 0 || q.y() < 0 || q.x() >= width || q.y() >= height) continue;
            // The tracker reads the mask at the floor of a position.
            EXPECT_TRUE(Scanned(plan.request, q.array().floor().matrix())) << "lambda " << lambda << " sample " << i;
          }
        }
      }
    }
  }
}

TEST(RegionPlannerSim, BisectionMeetsTheTargetRate) {
  StaticGripper& g = Gripper();
  const double full_hz = 1.0 / g.sem->EstimateDuration(g.start.request);
  RegionPlannerOptions options = RegionPlannerOptions::FromTracker(g.options);
  options.lambda = 0.0;  // all used samples: the slowest plan
  const double slowest_hz = PlanRegions(*g.tracker, Still(g), *g.sem, g.start.request, options).rate_hz;
  options.lambda = 1e9;  // none by leverage: the fastest useful plan
  const double fastest_hz = PlanRegions(*g.tracker, Still(g), *g.sem, g.start.request, options).rate_hz;
  std::printf("full frame %.2f Hz, all samples %.2f Hz, smallest plan %.2f Hz\n", full_hz, slowest_hz, fastest_hz);
  ASSERT_GT(fastest_hz, 4 * slowest_hz);
  for (double fraction : {0.1, 0.3, 0.5, 0.7, 0.9}) {
    options.target_hz = slowest_hz * std::pow(fastest_hz / slowest_hz, fraction);
    const RegionPlan plan = PlanRegions(*g.tracker, Still(g), *g.sem, g.start.request, options);
    std::printf("target %.2f Hz: lambda %.3f, %zu regions, %zu samples, estimated %.2f Hz\n", options.target_hz,
                plan.lambda, plan.request.regions.size(), plan.selected.size(), plan.rate_hz);
    EXPECT_EQ(plan.status, RegionPlanStatus::kOk) << plan.reason;
    EXPECT_TRUE(plan.target_reachable);
    EXPECT_GE(plan.rate_hz, options.target_hz);
    EXPECT_LE(plan.rate_hz, 1.05 * options.target_hz);
    EXPECT_NEAR(plan.duration_s, g.sem->EstimateDuration(plan.request), 1e-15);
    EXPECT_LE(plan.condition, options.max_condition);
    ExpectDisjointInside(plan.request);
  }
  // Slower than every plan: all samples are taken.
  options.target_hz = 0.5 * slowest_hz;
  EXPECT_NEAR(PlanRegions(*g.tracker, Still(g), *g.sem, g.start.request, options).rate_hz, slowest_hz,
              1e-9 * slowest_hz);
}

TEST(RegionPlannerSim, ReportsAnUnreachableTarget) {
  StaticGripper& g = Gripper();
  RegionPlannerOptions options = RegionPlannerOptions::FromTracker(g.options);
  options.lambda = 1e9;
  const RegionPlan smallest = PlanRegions(*g.tracker, Still(g), *g.sem, g.start.request, options);
  options.target_hz = 3 * smallest.rate_hz;
  const RegionPlan plan = PlanRegions(*g.tracker, Still(g), *g.sem, g.start.request, options);
  std::printf("%s\n", plan.reason.c_str());
  EXPECT_EQ(plan.status, RegionPlanStatus::kTargetUnreachable);
  EXPECT_FALSE(plan.target_reachable);
  EXPECT_NE(plan.reason.find("out of reach"), std::string::npos);
  EXPECT_NEAR(plan.rate_hz, smallest.rate_hz, 1e-9 * smallest.rate_hz);
  EXPECT_EQ(plan.request.regions.size(), smallest.request.regions.size());
  EXPECT_LE(plan.condition, options.max_condition);
  // Request overhead alone caps the rate: with 1 ms per request nothing reaches 1 kHz + 1 Hz.
  options.target_hz = 1001;
  EXPECT_EQ(PlanRegions(*g.tracker, Still(g), *g.sem, g.start.request, options).status,
            RegionPlanStatus::kTargetUnreachable);
}

// Median count of an image: the substrate fills most of it.
std::uint16_t Background(const ImageU16& image) {
  std::vector<std::uint16_t> v;
  for (int y = 0; y < image.height(); ++y) {
    for (int x = 0; x < image.width(); ++x) v.push_back(image(x, y));
  }
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// Mean image distance of a body's edge points (the full-frame tracker's last samples) between two poses.
double PoseDistancePx(const Camera& camera, const Tracker& tracker, int body, const SE3& a, const SE3& b) {
  const double d = MeanSampleDisplacementPx(camera, tracker.last_samples(), body, a, b);
  return std::isnan(d) ? INFINITY : d;
}

struct CroppedRun {
  double worst_from_full_px = 0;  // ROI pose against the full frame's, worst body and frame
  double full_error_px = 0;       // mean against the truth
  double roi_error_px = 0;
};

// Tracks the same static frames from the full image and from only the pixels of the regions the
// ROI tracker planned for itself at `rate_factor` times the full frame's rate: the rest set to
// the background level, and with `with_mask` the scan mask given, so that the tracker skips the
// samples whose search line leaves the regions.
CroppedRun TrackCropped(double rate_factor, bool with_mask) {
  ScenarioOverrides overrides;
  overrides.seed = 11;
  const Scenario scenario =
      ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_static_500x.json", overrides);
  SimulatedSem sem(scenario.scene, scenario.sem);
  const testing::TrackingStart start = testing::StartTracking(scenario, sem);
  const TrackerOptions tracker_options;
  Tracker full(start.camera, start.models, start.initial, tracker_options);
  Tracker roi(start.camera, start.models, start.initial, tracker_options);
  RegionPlannerOptions options = RegionPlannerOptions::FromTracker(tracker_options);
  const double full_hz = 1.0 / sem.EstimateDuration(start.request);
  options.target_hz = rate_factor * full_hz;
  const std::vector<Eigen::Vector2d> still(start.models.size(), Eigen::Vector2d::Zero());
  CroppedRun run;
  int count = 0;
  for (int f = 0; f < 6; ++f) {
    const ScanResult scan = sem.Scan(start.request);
    const TrackResult r_full = full.Track(scan.image.view(), scan.MidTime());
    TrackResult r_roi;
    if (f == 0) {
      r_roi = roi.Track(scan.image.view(), scan.MidTime());  // the loop starts from a full frame
    } else {
      const RegionPlan plan = PlanRegions(roi, still, sem, start.request, options);
      EXPECT_EQ(plan.status, RegionPlanStatus::kOk) << plan.reason;
      EXPECT_NEAR(plan.rate_hz, options.target_hz, 0.05 * options.target_hz);
      ImageU16 crop(scan.image.width(), scan.image.height());
      ImageU8 mask(scan.image.width(), scan.image.height());
      const std::uint16_t background = Background(scan.image);
      long scanned = 0;
      for (int y = 0; y < crop.height(); ++y) {
        for (int x = 0; x < crop.width(); ++x) {
          const bool in = Scanned(plan.request, Eigen::Vector2d(x, y));
          crop(x, y) = in ? scan.image(x, y) : background;
          mask(x, y) = in ? 1 : 0;
          scanned += in;
        }
      }
      r_roi = with_mask ? roi.Track(crop.view(), scan.MidTime(), {}, mask.view()) : roi.Track(crop.view(), scan.MidTime());
      std::printf("frame %d: %zu regions, %.0f%% of the pixels, %.2f Hz against %.2f Hz\n", f,
                  plan.request.regions.size(), 100.0 * scanned / (crop.width() * crop.height()), plan.rate_hz, full_hz);
    }
    EXPECT_TRUE(r_full.AllOk());
    EXPECT_TRUE(r_roi.AllOk());
    if (f == 0) continue;
    const std::vector<BodyPose> truth = sem.GroundTruth(scan.MidTime());
    for (int b = 0; b < static_cast<int>(start.models.size()); ++b) {
      const SE3& pose_full = r_full.bodies[b].camera_from_model;
      const SE3& pose_roi = r_roi.bodies[b].camera_from_model;
      const double d = PoseDistancePx(start.camera, full, b, pose_full, pose_roi);
      const double e_full = PoseDistancePx(start.camera, full, b, pose_full, truth[b].camera_from_model);
      const double e_roi = PoseDistancePx(start.camera, full, b, pose_roi, truth[b].camera_from_model);
      std::printf("frame %d body %d: ROI pose %.3f px from the full frame's; from the truth %.3f (full) %.3f (ROI) px\n",
                  f, b, d, e_full, e_roi);
      run.worst_from_full_px = std::max(run.worst_from_full_px, d);
      run.full_error_px += e_full;
      run.roi_error_px += e_roi;
      ++count;
    }
  }
  run.full_error_px /= count;
  run.roi_error_px /= count;
  return run;
}

// At 1.5x the full frame's rate (about half the pixels) the ROI pose stays with the full frame's
// (the image cropped to the regions; every sample searched, as before scan masks).
TEST(RegionPlannerSim, TrackingFromThePlannedRegionsMatchesTheFullFrame) {
  const CroppedRun run = TrackCropped(1.5, false);
  std::printf("worst %.4f px from the full frame; mean from the truth %.3f (full) %.3f (ROI) px\n",
              run.worst_from_full_px, run.full_error_px, run.roi_error_px);
  EXPECT_LT(run.worst_from_full_px, 0.1);
}

// With the scan mask only the samples whose whole search line was scanned count, a different
// subset of edges from the full frame's, and the simulated SEM's edges carry biases of their own
// (the full frame is 0.8 px from the truth): the ROI pose moves off the full frame's by 0.1-0.4 px
// but not away from the truth, at 1.5x and at 3x the full frame's rate.
TEST(RegionPlannerSim, TrackingWithTheScanMaskStaysAsCloseToTheTruth) {
  for (double factor : {1.5, 3.0}) {
    const CroppedRun run = TrackCropped(factor, true);
    std::printf("%.1fx: worst %.4f px from the full frame; mean from the truth %.3f (full) %.3f (ROI) px\n", factor,
                run.worst_from_full_px, run.full_error_px, run.roi_error_px);
    EXPECT_LT(run.roi_error_px, run.full_error_px + 0.05);
    EXPECT_LT(run.worst_from_full_px, 0.5);
  }
}

}  // namespace
}  // namespace semvis
