// Time per bundle adjustment: 100 frames x 20,000 points, ~25% observed (band pattern),
// 0.3 px noise, started from cameras turned by 1 degree and shifted by 2 px and points moved by
// 2 px. Arguments: frames, points, threads.
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <random>

#include "semvis/sfm/bundle_adjustment.h"

namespace semvis {
namespace {

struct BenchScene {
  std::vector<BaObservation> observations;
  std::vector<BaCamera> start;
  std::vector<Eigen::Vector3d> start_points;
};

BenchScene MakeScene(int frames, int points) {
  SyntheticSeriesOptions o;
  o.frames = frames;
  o.points = points;
  o.total_angle_rad = 2 * 3.14159265358979323846 * (frames - 1) / frames;
  o.axis_tilt_rad = 0.3;
  o.missing_fraction = 0.75;
  o.noise_px = 0.3;
  o.seed = 3;
  const SyntheticSeries series = MakeSyntheticRotationSeries(o);
  BenchScene scene;
  std::mt19937_64 rng(4);
  std::normal_distribution<double> normal;
  auto unit = [&] { return Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized(); };
  for (int f = 0; f < frames; ++f) {
    BaCamera cam;
    cam.camera_from_world = series.camera_from_world[f];
    cam.translation.head<2>() = series.a_true.block<2, 1>(2 * f, 3);
    cam.scale = series.scales[f];
    if (f > 0) {
      cam.camera_from_world =
          Eigen::AngleAxisd(3.14159265358979323846 / 180, unit()).toRotationMatrix() *
          cam.camera_from_world;
      cam.translation.head<2>() += 2.0 * Eigen::Vector2d(normal(rng), normal(rng)).normalized();
    }
    scene.start.push_back(cam);
  }
  for (int p = 0; p < points; ++p) {
    scene.start_points.push_back(series.b_true.row(p).head<3>().transpose() + 2.0 * unit());
    for (int f = 0; f < frames; ++f) {
      if (series.data.w(2 * f, p) == 0) continue;
      scene.observations.push_back(
          {f, p, Eigen::Vector2d(series.data.m(2 * f, p), series.data.m(2 * f + 1, p))});
    }
  }
  return scene;
}

void BM_BundleAdjustOrthographic(benchmark::State& state) {
  const BenchScene scene =
      MakeScene(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)));
  BundleAdjustmentOptions options;
  options.threads = static_cast<int>(state.range(2));
  BundleAdjustmentResult result;
  for (auto _ : state) {
    state.PauseTiming();
    std::vector<BaCamera> cameras = scene.start;
    std::vector<Eigen::Vector3d> points = scene.start_points;
    state.ResumeTiming();
    result = BundleAdjust(scene.observations, options, cameras, points);
    benchmark::DoNotOptimize(points.data());
  }
  state.counters["observations"] = static_cast<double>(scene.observations.size());
  state.counters["iterations"] = result.iterations;
  state.counters["final_rms_px"] = result.final_rms_px;
  state.counters["converged"] = result.converged;
}
BENCHMARK(BM_BundleAdjustOrthographic)
    ->Args({100, 20000, 2})
    ->Args({36, 2000, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
