// BuildHeightMap (plane fit, cell-median refit, gridding, hole filling) and the TIFF / PNG
// writers on a dense-sized cloud: 1.5 M points of a 100 um plate with 0.5 um pads on 30% of it
// and 200 nm noise, as semvis_dense_eval's steps cloud.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include "semvis/metrology/height_map.h"
#include "semvis/metrology/height_map_io.h"

namespace {

const std::vector<Eigen::Vector3d>& Cloud(int n) {
  static std::vector<Eigen::Vector3d> points;
  if (static_cast<int>(points.size()) != n) {
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> pos(-50e-6, 50e-6);
    std::normal_distribution<double> noise(0, 200e-9);
    points.clear();
    for (int k = 0; k < n; ++k) {
      const double x = pos(rng), y = pos(rng);
      points.emplace_back(x, y, -((x > 20e-6 ? 0.5e-6 : 0.0) + noise(rng)));  // up = -z
    }
  }
  return points;
}

void BM_BuildHeightMap(benchmark::State& state) {
  const std::vector<Eigen::Vector3d>& points = Cloud(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    const semvis::HeightMapResult r = semvis::BuildHeightMap(points);
    benchmark::DoNotOptimize(r.map.height_m.data());
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_BuildHeightMap)->Arg(100000)->Arg(1500000)->Unit(benchmark::kMillisecond);

void BM_WriteHeightFiles(benchmark::State& state) {
  const semvis::HeightMapResult r = semvis::BuildHeightMap(Cloud(1500000));
  const std::filesystem::path dir = std::filesystem::temp_directory_path();
  for (auto _ : state) {
    semvis::WriteHeightTiff(dir / "semvis_bench_height.tif", r.map);
    semvis::WriteHeightPng(dir / "semvis_bench_height.png", r.map);
  }
}
BENCHMARK(BM_WriteHeightFiles)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
