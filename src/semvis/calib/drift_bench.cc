// MeasureDrift on simulated series of one textured field (the drift tests' substrate at 10,000x):
// 11 frames of 512 x 512 and of 1024 x 1024, a 4 x 4 tile grid. bench_drift; times in ms.
#include <benchmark/benchmark.h>

#include <vector>

#include "semvis/calib/drift.h"
#include "semvis/camera/sem_optics.h"
#include "semvis/microscope/scene.h"
#include "semvis/microscope/simulated_sem.h"

namespace semvis {
namespace {

struct Series {
  std::vector<ImageU16> images;
  std::vector<double> times_s;
};

Series Simulate(int size) {
  Scene scene = MakeEmptyScene(SemOptics{}, 10000, 10e-3, size, size, Projection::kParallel);
  scene.substrate.texture_amplitude = 0.4;
  scene.substrate.grain_size_m = 6 * scene.pixel_size_m;
  scene.drift.velocity_m_per_s = Eigen::Vector2d(8e-9, 6e-9) / 60.0;
  SimulatedSem sem(scene);
  Series s;
  for (int k = 0; k < 11; ++k) {
    sem.AdvanceTo(60.0 * k);
    const ScanResult scan = sem.Scan(sem.FullFrameRequest(500e-9));
    s.images.push_back(scan.image);
    s.times_s.push_back(scan.MidTime());
  }
  return s;
}

void BM_MeasureDrift(benchmark::State& state) {
  const Series s = Simulate(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(MeasureDrift(s.images, s.times_s));
}
BENCHMARK(BM_MeasureDrift)->Arg(512)->Arg(1024)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
