// bench_simsem: the simulated SEM on a 512x512 frame with the two gripper arms (static, and
// on the 138 um/s rectangle path of Table 4.7), and a 10% region scan (four 81x81 regions).
#include <benchmark/benchmark.h>

#include <memory>

#include "semvis/mesh/generators.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis {
namespace {

Scene GripperScene(bool moving) {
  Scene scene = MakeEmptyScene(SemOptics{}, 500, 10e-3, 512, 512, Projection::kPerspective);
  GripperModel g = MakeGripper();
  Trajectory trajectory(SE3(SO3(), Eigen::Vector3d(0, -60e-6, -25e-6)));
  if (moving) {
    RectanglePath path;
    path.width_m = 150e-6;
    path.height_m = 100e-6;
    path.speed_m_per_s = 138e-6;
    trajectory.After(path);
  }
  for (TriangleMesh* arm : {&g.left_arm, &g.right_arm}) {
    SceneBody b;
    b.name = arm == &g.left_arm ? "left" : "right";
    b.mesh = std::make_shared<const TriangleMesh>(*arm);
    b.trajectory = trajectory;
    scene.bodies.push_back(b);
  }
  return scene;
}

void Run(benchmark::State& state, bool moving, bool region) {
  SimulatedSem sem(GripperScene(moving));
  ScanRequest request = sem.FullFrameRequest(500e-9);
  if (region) {
    request.regions = {{100, 100, 81, 81, 500e-9}, {300, 120, 81, 81, 500e-9},
                       {180, 300, 81, 81, 500e-9}, {330, 330, 81, 81, 500e-9}};
  }
  long pixels = 0;
  for (auto _ : state) {
    ScanResult r = sem.Scan(request);
    benchmark::DoNotOptimize(r.image.data());
    pixels += sem.last_stats().scanned_pixels;
  }
  state.counters["bands"] = sem.last_stats().bands;
  state.counters["ns_per_pixel"] = benchmark::Counter(
      static_cast<double>(pixels), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.SetItemsProcessed(pixels);
}

void BM_FullFrame512Static(benchmark::State& s) { Run(s, false, false); }
void BM_FullFrame512Moving138(benchmark::State& s) { Run(s, true, false); }
void BM_Region10PercentStatic(benchmark::State& s) { Run(s, false, true); }
void BM_Region10PercentMoving138(benchmark::State& s) { Run(s, true, true); }
BENCHMARK(BM_FullFrame512Static)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FullFrame512Moving138)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Region10PercentStatic)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Region10PercentMoving138)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
