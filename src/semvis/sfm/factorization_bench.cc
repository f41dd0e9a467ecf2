// CBC start + VarPro refinement on a 100-frame rotation series, 80% missing, 0.5 px noise.
// bench_factorization --benchmark_filter=... ; times in ms.
#include <benchmark/benchmark.h>

#include "semvis/sfm/factorization.h"
#include "semvis/sfm/measurement_matrix.h"

namespace semvis {
namespace {

SyntheticSeries Problem(int points) {
  SyntheticSeriesOptions options;
  options.frames = 100;
  options.points = points;
  options.missing_fraction = 0.8;
  options.noise_px = 0.5;
  options.total_angle_rad = 2.0 * 3.14159265358979323846;
  options.seed = 1;
  return MakeSyntheticRotationSeries(options);
}

void BM_Cbc(benchmark::State& state) {
  const SyntheticSeries s = Problem(static_cast<int>(state.range(0)));
  FactorizationOptions options;
  double rms = 0.0;
  for (auto _ : state) {
    const FactorizationResult r = CameraBasisConstraints(s.data, options);
    rms = r.rms;
    benchmark::DoNotOptimize(r.a.data());
  }
  state.counters["rms_px"] = rms;
}

void BM_Refine(benchmark::State& state) {
  const SyntheticSeries s = Problem(static_cast<int>(state.range(0)));
  FactorizationOptions options;
  const FactorizationResult start = CameraBasisConstraints(s.data, options);
  double rms = 0.0;
  int iterations = 0;
  for (auto _ : state) {
    const FactorizationResult r = RefineFactorization(s.data, start.a, options);
    rms = r.rms;
    iterations = r.iterations;
  }
  state.counters["start_rms_px"] = start.rms;
  state.counters["rms_px"] = rms;
  state.counters["iterations"] = iterations;
}

void BM_Factorize(benchmark::State& state) {
  const SyntheticSeries s = Problem(static_cast<int>(state.range(0)));
  FactorizationOptions options;
  double rms = 0.0;
  for (auto _ : state) {
    const FactorizationResult r = Factorize(s.data, options);
    rms = r.rms;
  }
  state.counters["rms_px"] = rms;
  state.counters["missing"] = s.data.MissingFraction();
}

BENCHMARK(BM_Cbc)->Arg(5000)->Arg(20000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Refine)->Arg(5000)->Arg(20000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Factorize)->Arg(5000)->Arg(20000)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
