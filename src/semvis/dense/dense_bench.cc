// bench_dense: the per-pair cost of dense matching at 1024 x 1024 (pre-filter; SGBM both ways,
// left-right check, refinement) and its accuracy on a tilted textured plane with known
// disparities (dense_test_util.h), per pre-filter, with and without a charging-like gain
// (0.6-1.4) and offset (+-15 grey levels) ramp in one image. Counters: rms_px and median_px
// (disparity error), coverage (fraction of the pixels measured).
#include <benchmark/benchmark.h>

#include "semvis/dense/dense_test_util.h"

namespace semvis {
namespace {

constexpr int kSide = 1024;

void BM_MatchPair(benchmark::State& state) {
  DenseOptions options;
  options.prefilter = static_cast<DensePrefilter>(state.range(0));
  const bool charging = state.range(1) != 0;
  const testing::PlanePair p = testing::MakePlanePair(kSide, kSide, 3.0, charging, options);
  DisparityMap map;
  for (auto _ : state) {
    map = MatchPair(p.pair, -8, 48, options);
    benchmark::DoNotOptimize(map.refined);
  }
  const testing::Errors e = testing::Measure(p, map, 8);
  state.counters["rms_px"] = e.rms;
  state.counters["median_px"] = e.median_abs;
  state.counters["coverage"] = e.coverage;
  state.SetLabel(std::string(ToString(options.prefilter)) + (charging ? ", charging" : ""));
}
BENCHMARK(BM_MatchPair)
    ->ArgsProduct({{static_cast<int>(DensePrefilter::kNone),
                    static_cast<int>(DensePrefilter::kLocalNormalization),
                    static_cast<int>(DensePrefilter::kRank)},
                   {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

void BM_FilterImage(benchmark::State& state) {
  DenseOptions options;
  options.prefilter = static_cast<DensePrefilter>(state.range(0));
  ImageU8 image(kSide, kSide);
  const testing::Texture texture(3);
  for (int y = 0; y < kSide; ++y)
    for (int x = 0; x < kSide; ++x) image(x, y) = testing::ToGrey(texture(x, y));
  for (auto _ : state) benchmark::DoNotOptimize(FilterImage(image, options).sgbm.data());
  state.SetLabel(ToString(options.prefilter));
}
BENCHMARK(BM_FilterImage)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
