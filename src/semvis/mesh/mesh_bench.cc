// ReadStl (parse, weld, drop checks) and ClassifyEdges on the 50000-triangle pollen model.
#include <benchmark/benchmark.h>

#include <filesystem>

#include "semvis/mesh/generators.h"
#include "semvis/mesh/mesh.h"
#include "semvis/mesh/stl.h"

namespace {

const std::string& PollenStl(bool binary) {
  static const std::string bin = semvis::StlBytes(semvis::MakePollen(), true);
  static const std::string ascii = semvis::StlBytes(semvis::MakePollen(), false);
  return binary ? bin : ascii;
}

void BM_ParseStlPollen(benchmark::State& state) {
  const std::string& bytes = PollenStl(state.range(0) != 0);
  for (auto _ : state) {
    semvis::StlReadResult r = semvis::ParseStl(bytes, "pollen.stl");
    benchmark::DoNotOptimize(r.mesh.vertices.data());
  }
  state.SetItemsProcessed(state.iterations() * 50000);
  state.SetBytesProcessed(state.iterations() * static_cast<int64_t>(bytes.size()));
}
BENCHMARK(BM_ParseStlPollen)->Arg(1)->Arg(0)->ArgName("binary")->Unit(benchmark::kMillisecond);

void BM_ClassifyEdgesPollen(benchmark::State& state) {
  const semvis::TriangleMesh mesh = semvis::MakePollen();
  for (auto _ : state) {
    std::vector<semvis::MeshEdge> edges = semvis::ClassifyEdges(mesh);
    benchmark::DoNotOptimize(edges.data());
  }
  state.SetItemsProcessed(state.iterations() * 50000);
}
BENCHMARK(BM_ClassifyEdgesPollen)->Unit(benchmark::kMillisecond);

void BM_MakePollen(benchmark::State& state) {
  for (auto _ : state) {
    semvis::TriangleMesh mesh = semvis::MakePollen();
    benchmark::DoNotOptimize(mesh.vertices.data());
  }
}
BENCHMARK(BM_MakePollen)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
