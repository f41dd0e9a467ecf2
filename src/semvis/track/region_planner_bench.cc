// bench_track_region_planner: time of one PlanRegions call (thesis sec. 4.6) after the tracker
// has converged on a simulated frame of the two gripper arms of scenarios/gripper_static_500x.json
// (perspective camera, about 250 samples per arm). Issue 13's budget for plan + track per ROI
// frame is 10% of a 1 kHz frame, 100 us; the planner should take well under that.
//
// - Lambda/<samples>: the fixed threshold lambda = 1.2 (one plan).
// - Target/<samples>: lambda by bisection for a target of 4x the full frame's rate.
// Counters: samples (all bodies), regions, rate_hz (the plan's estimate), bisection builds are
// included in the time.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>
#include <vector>

#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/region_planner.h"
#include "semvis/track/tracker.h"

namespace semvis {
namespace {

struct Fixture {
  Scenario scenario;
  std::unique_ptr<SimulatedSem> sem;
  ScanRequest request;
  std::unique_ptr<Tracker> tracker;
  TrackerOptions options;
};

const Fixture& LoadFixture(int total_samples) {
  static std::vector<std::pair<int, std::unique_ptr<Fixture>>> cache;
  for (const auto& [n, f] : cache) {
    if (n == total_samples) return *f;
  }
  auto f = std::make_unique<Fixture>();
  f->scenario = ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_static_500x.json");
  f->sem = std::make_unique<SimulatedSem>(f->scenario.scene, f->scenario.sem);
  f->request = f->scenario.FrameRequest();
  const Camera camera = f->sem->RequestCamera(f->request);
  std::vector<EdgeModel> models;
  for (const SceneBody& b : f->scenario.scene.bodies) models.push_back(BuildEdgeModel(*b.mesh));
  std::vector<SE3> truth;
  for (const BodyPose& p : f->sem->GroundTruth(0.5 * f->sem->EstimateDuration(f->request))) {
    truth.push_back(p.camera_from_model);
  }
  f->options.sampling.target_samples_per_body = total_samples / static_cast<int>(models.size());
  f->tracker = std::make_unique<Tracker>(camera, std::move(models), std::move(truth), f->options);
  // Three frames settle the adaptive sample spacing.
  for (int i = 0; i < 3; ++i) {
    const ScanResult scan = f->sem->Scan(f->request);
    f->tracker->Track(scan.image.view(), scan.MidTime());
  }
  cache.emplace_back(total_samples, std::move(f));
  return *cache.back().second;
}

void Run(benchmark::State& state, bool target) {
  const Fixture& f = LoadFixture(static_cast<int>(state.range(0)));
  RegionPlannerOptions options = RegionPlannerOptions::FromTracker(f.options);
  if (target) options.target_hz = 4.0 / f.sem->EstimateDuration(f.request);
  const std::vector<Eigen::Vector2d> motion(f.tracker->models().size(), Eigen::Vector2d(2.0, -1.0));
  RegionPlan plan;
  for (auto _ : state) {
    plan = PlanRegions(*f.tracker, motion, *f.sem, f.request, options);
    benchmark::DoNotOptimize(plan.request.regions.data());
  }
  state.counters["samples"] = static_cast<double>(f.tracker->last_samples().size());
  state.counters["regions"] = static_cast<double>(plan.request.regions.size());
  state.counters["rate_hz"] = plan.rate_hz;
}

void BM_Lambda(benchmark::State& state) { Run(state, false); }
void BM_Target(benchmark::State& state) { Run(state, true); }

BENCHMARK(BM_Lambda)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Target)->Arg(500)->Arg(1000)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
