// Compute per ROI frame of the live loop (issue 13: plan + track below 10% of the scan time at
// 1 kHz, i.e. below 100 us). The gripper of scenarios/gripper_rectangle.json (200x, two arms)
// is tracked on one ROI scan, then the next regions are planned, as LiveSession::Step does
// after its scan; the scan itself is outside the timing.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/region_planner.h"
#include "semvis/track/tracker.h"

namespace semvis {
namespace {

struct RoiFrame {
  Scenario scenario;
  std::unique_ptr<SimulatedSem> sem;
  std::unique_ptr<Tracker> tracker;
  ScanRequest full;
  ScanResult scan;
  RegionPlannerOptions planner;
  std::vector<double> row_times;
};

// A tracker that has tracked one full frame and one ROI scan planned from it, and the next
// ROI scan to track.
RoiFrame MakeRoiFrame(double target_hz) {
  RoiFrame f;
  f.scenario = ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_rectangle.json");
  f.sem = std::make_unique<SimulatedSem>(f.scenario.scene, f.scenario.sem);
  f.full = ScanRequest::FullFrame(500, 500, f.scenario.dwell_s);
  std::vector<EdgeModel> models;
  for (const SceneBody& b : f.scenario.scene.bodies) models.push_back(BuildEdgeModel(*b.mesh));
  std::vector<SE3> initial;
  for (const BodyPose& p : f.sem->GroundTruth(0.5 * f.sem->EstimateDuration(f.full))) initial.push_back(p.camera_from_model);
  TrackerOptions options;
  options.motion_prediction = true;
  f.tracker = std::make_unique<Tracker>(f.sem->RequestCamera(f.full), std::move(models), initial, options);
  f.planner = RegionPlannerOptions::FromTracker(options);
  f.planner.target_hz = target_hz;
  const std::vector<Eigen::Vector2d> still(2, Eigen::Vector2d::Zero());
  ScanResult scan = f.sem->Scan(f.full);
  f.tracker->Track(scan.image.view(), scan.MidTime());
  for (int k = 0; k < 2; ++k) {
    const RegionPlan plan = PlanRegions(*f.tracker, still, *f.sem, f.full, f.planner);
    scan = f.sem->Scan(plan.request);
    f.tracker->Track(scan.image.view(), scan.MidTime(), {}, scan.mask.view());
  }
  f.scan = f.sem->Scan(PlanRegions(*f.tracker, still, *f.sem, f.full, f.planner).request);
  return f;
}

void BM_RoiFramePlanAndTrack(benchmark::State& state) {
  RoiFrame f = MakeRoiFrame(static_cast<double>(state.range(0)));
  const std::vector<Eigen::Vector2d> still(2, Eigen::Vector2d::Zero());
  double scan_s = 0;
  for (auto _ : state) {
    const TrackResult r = f.tracker->Track(f.scan.image.view(), f.scan.MidTime(), {}, f.scan.mask.view());
    const RegionPlan plan = PlanRegions(*f.tracker, still, *f.sem, f.full, f.planner);
    benchmark::DoNotOptimize(r.bodies.data());
    scan_s = plan.duration_s;
  }
  state.counters["scan_us"] = scan_s * 1e6;
  state.counters["pixels"] =
      static_cast<double>(PlanRegions(*f.tracker, still, *f.sem, f.full, f.planner).request.PixelCount());
}
BENCHMARK(BM_RoiFramePlanAndTrack)->Arg(100)->Arg(300)->Unit(benchmark::kMicrosecond);

void BM_RoiFrameTrackOnly(benchmark::State& state) {
  RoiFrame f = MakeRoiFrame(static_cast<double>(state.range(0)));
  for (auto _ : state) {
    const TrackResult r = f.tracker->Track(f.scan.image.view(), f.scan.MidTime(), {}, f.scan.mask.view());
    benchmark::DoNotOptimize(r.bodies.data());
  }
}
BENCHMARK(BM_RoiFrameTrackOnly)->Arg(100)->Arg(300)->Unit(benchmark::kMicrosecond);

void BM_RoiFramePlanOnly(benchmark::State& state) {
  RoiFrame f = MakeRoiFrame(static_cast<double>(state.range(0)));
  const std::vector<Eigen::Vector2d> still(2, Eigen::Vector2d::Zero());
  for (auto _ : state) {
    const RegionPlan plan = PlanRegions(*f.tracker, still, *f.sem, f.full, f.planner);
    benchmark::DoNotOptimize(plan.duration_s);
  }
}
BENCHMARK(BM_RoiFramePlanOnly)->Arg(100)->Arg(300)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
