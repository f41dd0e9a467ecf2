// bench_track_reacquire: time of one Reacquire call (issue 13 item 4) on a coarse full field of
// the static 200x gripper (scenarios/gripper_static_200x.json, two arms) after a 50 um jump and a
// 3 deg turn. Argument: the coarse step (4: 125 x 125 at 200 ns; 2: 250 x 250 at 100 ns).
// Counters: hypotheses (grid nodes and refinement evaluations), score, found (1/0).
#include <benchmark/benchmark.h>

#include <filesystem>
#include <memory>
#include <numbers>
#include <vector>

#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/reacquire.h"

namespace semvis {
namespace {

struct Fixture {
  ScanResult scan;
  Camera camera;
  std::vector<EdgeModel> models;
  std::vector<SE3> reference;
};

std::unique_ptr<Fixture> MakeFixture(int step) {
  auto f = std::make_unique<Fixture>();
  const Scenario scenario =
      ReadScenario(std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / "gripper_static_200x.json");
  for (const SceneBody& b : scenario.scene.bodies) f->models.push_back(BuildEdgeModel(*b.mesh));
  for (const BodyPose& p : SimulatedSem(scenario.scene, scenario.sem).GroundTruth(0.0)) f->reference.push_back(p.camera_from_model);
  Scene jumped = scenario.scene;
  const SO3 turn = SO3::Exp(Eigen::Vector3d(0.0, 0.0, 3.0 * std::numbers::pi / 180.0));
  const Eigen::Vector3d pivot(0.0, -150e-6, 0.0);
  const SE3 motion(turn, pivot - turn.matrix() * pivot + Eigen::Vector3d(30e-6, -40e-6, 0.0));
  for (SceneBody& b : jumped.bodies) b.trajectory.After(StaticMotion{motion});
  SimulatedSem sem(jumped, scenario.sem);
  const ScanRequest full = scenario.FrameRequest();
  const ScanRequest coarse =
      ScanRequest::FullFrame(full.image_width / step, full.image_height / step, step == 4 ? 200e-9 : 100e-9, step);
  f->scan = sem.Scan(coarse);
  f->camera = sem.RequestCamera(coarse);
  return f;
}

void BM_Reacquire(benchmark::State& state) {
  const std::unique_ptr<Fixture> f = MakeFixture(static_cast<int>(state.range(0)));
  ReacquireResult r;
  for (auto _ : state) {
    r = Reacquire(f->scan.image.view(), f->scan.mask.view(), f->camera, f->models, f->reference);
    benchmark::ClobberMemory();  // DoNotOptimize(double) of benchmark 1.7 garbles the value under GCC
  }
  state.counters["hypotheses"] = static_cast<double>(r.hypotheses);
  state.counters["score"] = r.score;
  state.counters["found"] = r.status == ReacquireStatus::kFound ? 1.0 : 0.0;
}
BENCHMARK(BM_Reacquire)->Arg(4)->Arg(2)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
