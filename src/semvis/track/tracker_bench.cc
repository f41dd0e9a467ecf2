// bench_track: time per tracker iteration (sample visible edges with exact BVH visibility,
// search along the normals, weights, pose solve) on simulated SEM frames, 512x512, one thread
// (issue 4, Speed: 500 samples at >= 2,000 iterations/s).
//
// - SE3/<samples>/<iterations>: the two gripper arms of scenarios/gripper_static_500x.json
//   (its 500x500 frame widened to 512x512), perspective camera, about 170, 500 and 1000
//   samples in all (half per arm).
// - SE2/<samples>/<iterations>: the cantilever of scenarios/cantilever_static_se2.json,
//   parallel camera.
// - SE3LinkedIteration/500: the same arms linked (sec. 4.4.3) and held on the optical axis.
// Each Track() call runs exactly `iterations` iterations (min = max) from the ground-truth
// pose, so the time per call is smoothing + iterations x iteration + result. Counters:
// us_per_iteration (the call divided by its iterations), samples (per iteration, all bodies),
// ns_per_sample. SE3Iteration/SE2Iteration give the marginal cost of one iteration (without
// the per-image smoothing and result), iterations_per_s and ns_per_sample: the figure of the
// Speed goal.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/core/file.h"
#include "semvis/microscope/scenario.h"
#include "semvis/microscope/simulated_sem.h"
#include "semvis/track/smoothing.h"
#include "semvis/track/tracker.h"
#include "semvis/track/tracker_io.h"

namespace semvis {
namespace {

struct Fixture {
  Camera camera;
  std::vector<EdgeModel> models;
  std::vector<SE3> truth;
  ImageU16 image;
};

// One simulated frame of a scenario at 512x512, with the scenario's own meshes as models.
const Fixture& LoadFixture(const std::string& name) {
  static std::vector<std::pair<std::string, std::unique_ptr<Fixture>>> cache;
  for (const auto& [key, f] : cache) {
    if (key == name) return *f;
  }
  const std::filesystem::path path = std::filesystem::path(SEMVIS_SOURCE_DIR) / "scenarios" / name;
  nlohmann::json doc = nlohmann::json::parse(ReadFile(path, 1u << 20));
  doc["microscope"]["width"] = 512;
  doc["microscope"]["height"] = 512;
  const Scenario scenario = ParseScenario(doc.dump(), path.string(), path.parent_path());
  SimulatedSem sem(scenario.scene, scenario.sem);
  ScanResult scan = sem.Scan(scenario.FrameRequest());
  auto f = std::make_unique<Fixture>();
  f->camera = scenario.scene.camera;
  for (const SceneBody& body : scenario.scene.bodies) f->models.push_back(BuildEdgeModel(*body.mesh));
  for (const BodyPose& body : sem.GroundTruth(scan.MidTime())) f->truth.push_back(body.camera_from_model);
  f->image = std::move(scan.image);
  SEMVIS_CHECK(Width(f->camera) == 512 && f->image.width() == 512, name << ": not 512 px wide");
  cache.emplace_back(name, std::move(f));
  return *cache.back().second;
}

void Run(benchmark::State& state, const std::string& scenario, bool se2) {
  const Fixture& f = LoadFixture(scenario);
  const int total_samples = static_cast<int>(state.range(0));
  const int iterations = static_cast<int>(state.range(1));
  TrackerOptions options;
  options.se2 = se2;
  options.max_iterations = options.min_iterations = iterations;
  options.sampling.target_samples_per_body = total_samples / static_cast<int>(f.models.size());
  Tracker tracker(f.camera, f.models, f.truth, options);
  const ImageView<std::uint16_t> image = f.image.view();
  // Settle the adaptive spacing (it follows the previous iteration's counts).
  for (int i = 0; i < 3; ++i) tracker.Track(image);
  long sample_sum = 0, calls = 0;
  for (auto _ : state) {
    for (int b = 0; b < static_cast<int>(f.truth.size()); ++b) tracker.ResetPose(b, f.truth[b]);
    TrackResult r = tracker.Track(image);
    benchmark::DoNotOptimize(r.bodies.data());
    for (const BodyTrackResult& body : r.bodies) sample_sum += body.samples;
    ++calls;
  }
  const double samples = calls > 0 ? static_cast<double>(sample_sum) / calls : 0.0;
  state.counters["samples"] = samples;
  state.counters["us_per_iteration"] = benchmark::Counter(
      1e-6 * iterations, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.counters["ns_per_sample"] = benchmark::Counter(
      1e-9 * iterations * samples,
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

// The marginal cost of one iteration, without the per-image smoothing and result: each
// benchmark iteration times a 1-iteration and an 11-iteration Track() of the same image back
// to back and reports (t11 - t1) / 10 as its manual time (pairing cancels slow drifts of a
// shared machine).
void RunMarginal(benchmark::State& state, const std::string& scenario, bool se2,
                 const ConstraintSet& constraints = {}) {
  const Fixture& f = LoadFixture(scenario);
  const int total_samples = static_cast<int>(state.range(0));
  constexpr int kLong = 11;
  TrackerOptions options;
  options.se2 = se2;
  options.sampling.target_samples_per_body = total_samples / static_cast<int>(f.models.size());
  options.max_iterations = options.min_iterations = 1;
  Tracker one(f.camera, f.models, f.truth, options, constraints);
  options.max_iterations = options.min_iterations = kLong;
  Tracker many(f.camera, f.models, f.truth, options, constraints);
  const ImageView<std::uint16_t> image = f.image.view();
  for (int i = 0; i < 3; ++i) {
    one.Track(image);
    many.Track(image);
  }
  long sample_sum = 0, calls = 0;
  for (auto _ : state) {
    for (int b = 0; b < static_cast<int>(f.truth.size()); ++b) {
      one.ResetPose(b, f.truth[b]);
      many.ResetPose(b, f.truth[b]);
    }
    const auto t0 = std::chrono::steady_clock::now();
    TrackResult r1 = one.Track(image);
    const auto t1 = std::chrono::steady_clock::now();
    TrackResult r2 = many.Track(image);
    const auto t2 = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(r1.bodies.data());
    benchmark::DoNotOptimize(r2.bodies.data());
    const double seconds = std::chrono::duration<double>((t2 - t1) - (t1 - t0)).count() / (kLong - 1);
    state.SetIterationTime(std::max(seconds, 0.0));
    for (const BodyTrackResult& body : r2.bodies) sample_sum += body.samples;
    ++calls;
  }
  const double samples = calls > 0 ? static_cast<double>(sample_sum) / calls : 0.0;
  state.counters["samples"] = samples;
  state.counters["iterations_per_s"] =
      benchmark::Counter(1.0, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["ns_per_sample"] = benchmark::Counter(
      1e-9 * samples, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

void BM_SE3(benchmark::State& s) { Run(s, "gripper_static_500x.json", false); }
void BM_SE2(benchmark::State& s) { Run(s, "cantilever_static_se2.json", true); }
void BM_SE3Iteration(benchmark::State& s) { RunMarginal(s, "gripper_static_500x.json", false); }
void BM_SE2Iteration(benchmark::State& s) { RunMarginal(s, "cantilever_static_se2.json", true); }
// The two arms linked except along the opening direction and held on the optical axis
// (examples/constraints/gripper_linked.json, read as shipped): one coupled 12-unknown solve.
void BM_SE3LinkedIteration(benchmark::State& s) {
  const std::vector<std::string> arms = {"gripper_left", "gripper_right"};
  const ConstraintSet linked = ReadConstraints(
      std::filesystem::path(SEMVIS_SOURCE_DIR) / "examples" / "constraints" / "gripper_linked.json", arms, false);
  RunMarginal(s, "gripper_static_500x.json", false, linked);
}

// The per-image pre-smoothing (sigma 1 px) of a 512x512 frame: the fast separable pass the
// tracker uses, and the textbook clamp-every-tap loop it replaced (same output).
void BM_Smooth(benchmark::State& state) {
  const Fixture& f = LoadFixture("gripper_static_500x.json");
  const std::vector<float> kernel = GaussianKernel(1.0);
  ImageF32 out, scratch;
  std::vector<float> row;
  for (auto _ : state) {
    if (state.range(0) == 0) {
      SmoothCounts(f.image.view(), kernel, 1.0f / 65535.0f, &row, &scratch, &out);
    } else {
      SmoothCountsReference(f.image.view(), kernel, 1.0f / 65535.0f, &out);
    }
    benchmark::DoNotOptimize(out.data());
  }
}

void Args(benchmark::internal::Benchmark* b) {
  for (int samples : {170, 500, 1000}) {
    for (int iterations : {1, 10}) b->Args({samples, iterations});
  }
  b->ArgNames({"samples", "iterations"})->Unit(benchmark::kMicrosecond);
}
BENCHMARK(BM_SE3)->Apply(Args);
BENCHMARK(BM_SE2)->Apply(Args);
BENCHMARK(BM_SE3Iteration)->ArgName("samples")->Arg(170)->Arg(500)->Arg(1000)->UseManualTime()->MinTime(0.05)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Smooth)->ArgName("reference")->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_SE3LinkedIteration)->ArgName("samples")->Arg(500)->UseManualTime()->MinTime(0.05)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_SE2Iteration)->ArgName("samples")->Arg(170)->Arg(500)->Arg(1000)->UseManualTime()->MinTime(0.05)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
