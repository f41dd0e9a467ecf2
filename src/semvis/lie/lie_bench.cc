// ns per call of Exp and Log for SO3, SE3, SE2 (Google Benchmark). Inputs cycle through 1024
// precomputed random tangents so that branches see a realistic mix of angles.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "semvis/lie/se2.h"
#include "semvis/lie/se3.h"
#include "semvis/lie/so3.h"

namespace semvis {
namespace {

constexpr int kInputs = 1024;

template <int kDoF>
std::vector<Eigen::Matrix<double, kDoF, 1>> RandomTangents() {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> uniform(-1.5, 1.5);
  std::vector<Eigen::Matrix<double, kDoF, 1>> out(kInputs);
  for (auto& x : out) {
    for (int i = 0; i < kDoF; ++i) x(i) = uniform(rng);
  }
  return out;
}

template <typename G, int kDoF>
void BM_Exp(benchmark::State& state) {
  const auto tangents = RandomTangents<kDoF>();
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(G::Exp(tangents[i]));
    i = (i + 1) % kInputs;
  }
  state.SetItemsProcessed(state.iterations());
}

template <typename G, int kDoF>
void BM_Log(benchmark::State& state) {
  const auto tangents = RandomTangents<kDoF>();
  std::vector<G> elements;
  for (const auto& x : tangents) elements.push_back(G::Exp(x));
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(elements[i].Log());
    i = (i + 1) % kInputs;
  }
  state.SetItemsProcessed(state.iterations());
}

BENCHMARK(BM_Exp<SO3, 3>)->Name("SO3/Exp");
BENCHMARK(BM_Log<SO3, 3>)->Name("SO3/Log");
BENCHMARK(BM_Exp<SE3, 6>)->Name("SE3/Exp");
BENCHMARK(BM_Log<SE3, 6>)->Name("SE3/Log");
BENCHMARK(BM_Exp<SE2, 3>)->Name("SE2/Exp");
BENCHMARK(BM_Log<SE2, 3>)->Name("SE2/Log");

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
