// The mesh stage (ReconstructSurfaceMesh with its defaults, budget included) on clouds of the
// runaway's shape (sfm/surface_mesh_testing.h): a grain on its substrate plus 3% far points.
// Argument: points. bench/mesh_scaling.sh runs each size in its own process for the peak RSS.
#include <benchmark/benchmark.h>

#include "semvis/sfm/surface_mesh.h"
#include "semvis/sfm/surface_mesh_testing.h"

namespace semvis {
namespace {

void BM_SurfaceMesh(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const int far = n * 3 / 100;
  const GrainCloud cloud = GrainOnSubstrate((n - far) * 2 / 3, (n - far) / 3, far, 1);
  SurfaceMeshResult result;
  for (auto _ : state) {
    result = ReconstructSurfaceMesh(cloud.points, cloud.toward_viewer, SurfaceMeshOptions{});
    benchmark::DoNotOptimize(result.triangles);
  }
  state.counters["points"] = static_cast<double>(cloud.points.size());
  state.counters["poisson_points"] = result.thinned_points;
  state.counters["outliers"] = result.outliers_removed;
  state.counters["triangles"] = result.triangles;
  state.counters["ok"] = result.ok;
}
BENCHMARK(BM_SurfaceMesh)
    ->Arg(10000)
    ->Arg(100000)
    ->Arg(1000000)
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
