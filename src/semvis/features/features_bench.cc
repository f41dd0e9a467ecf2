// Feature detection and matching on 1024x1024 SEM frames (issue 5's speed bar).
// bench_features [--benchmark_filter=...]; times in ms. Frames: the first 4 frame_*.tif of
// $SEMVIS_BENCH_FRAMES (e.g. the bench cache of scripts/bench_reconstruct.sh, .../frames); the
// benchmarks skip themselves when it is unset.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "semvis/microscope/sem_tiff.h"
#include "semvis/features/features.h"
#include "semvis/features/matching.h"

namespace semvis {
namespace {

constexpr int kFrames = 4;

const std::vector<ImageU8>& Frames() {
  static const std::vector<ImageU8> frames = [] {
    std::vector<ImageU8> out;
    const char* dir = std::getenv("SEMVIS_BENCH_FRAMES");
    if (dir == nullptr) return out;
    std::vector<std::filesystem::path> paths;
    for (const auto& entry : std::filesystem::directory_iterator(dir)) {
      const std::string name = entry.path().filename().string();
      if (name.starts_with("frame_") && entry.path().extension() == ".tif") {
        paths.push_back(entry.path());
      }
    }
    std::sort(paths.begin(), paths.end());
    for (int i = 0; i < std::min<int>(kFrames, static_cast<int>(paths.size())); ++i) {
      out.push_back(StretchToU8(ReadSemImage(paths[i]).pixels));
    }
    return out;
  }();
  return frames;
}

bool HaveFrames(benchmark::State& state) {
  if (Frames().empty()) state.SkipWithError("set SEMVIS_BENCH_FRAMES to a folder of frame_*.tif");
  return !Frames().empty();
}

// One detector on every frame, one after another. Args: sift (1) or akaze (0), decimate (1 or
// 2), the detector's threshold in units of 1e-4 (0: default).
void BM_DetectFeatures(benchmark::State& state) {
  if (!HaveFrames(state)) return;
  FeatureOptions options;
  const bool sift = state.range(0) != 0;
  options.sift = sift;
  options.akaze = !sift;
  options.sift_decimate = options.akaze_decimate = static_cast<int>(state.range(1));
  if (state.range(2) > 0) {
    (sift ? options.sift_contrast_threshold : options.akaze_threshold) = 1e-4 * state.range(2);
  }
  double keypoints = 0;
  for (auto _ : state) {
    keypoints = 0;
    for (const ImageU8& frame : Frames()) keypoints += DetectFeatures(frame, options).size();
  }
  state.counters["keypoints_per_frame"] = keypoints / static_cast<double>(Frames().size());
  state.counters["s_per_frame"] = benchmark::Counter(
      static_cast<double>(Frames().size()),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_DetectFeatures)
    ->ArgNames({"sift", "decimate", "threshold_1e-4"})
    ->ArgsProduct({{1}, {1, 2}, {0}})
    ->ArgsProduct({{1}, {2}, {100, 70, 50}})
    ->ArgsProduct({{0}, {1, 2}, {0}})
    ->ArgsProduct({{0}, {2}, {2, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The series front end as Reconstruct() runs it (defaults), on 1 or 2 worker threads.
void BM_DetectSeries(benchmark::State& state) {
  if (!HaveFrames(state)) return;
  FeatureOptions options;
  options.threads = static_cast<int>(state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(DetectSeriesFeatures(Frames(), options).data());
  state.counters["s_per_frame"] = benchmark::Counter(
      static_cast<double>(Frames().size()),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_DetectSeries)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

// Matching of neighbouring frames (the window-1 pairs), 1 thread; arg: guide_min_keypoints.
void BM_MatchPair(benchmark::State& state) {
  if (!HaveFrames(state)) return;
  static const std::vector<FrameFeatures> features = DetectSeriesFeatures(Frames(), {});
  MatchOptions options;
  options.guide_min_keypoints = static_cast<int>(state.range(0));
  double matches = 0;
  for (auto _ : state) {
    matches = 0;
    for (std::size_t i = 0; i + 1 < features.size(); ++i) {
      matches += static_cast<double>(MatchPair(features[i], features[i + 1], options).matches.size());
    }
  }
  state.counters["matches_per_pair"] = matches / static_cast<double>(features.size() - 1);
  state.counters["s_per_pair"] = benchmark::Counter(
      static_cast<double>(features.size() - 1),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_MatchPair)->Arg(MatchOptions().guide_min_keypoints)->Arg(1000)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
