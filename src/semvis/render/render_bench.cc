// bench_render: z-buffer rasterization at 512x512 (two boxy bodies of ~2k triangles, a
// 100k-triangle sphere, a 16-row band), BVH ray casting per ray, outline distance.
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>

#include <random>

#include "semvis/render/bvh.h"
#include "semvis/render/raster.h"
#include "semvis/render/ray_caster.h"
#include "semvis/render/test_scenes.h"

namespace semvis {
namespace {

// 512x512 perspective camera at SEM-like scale: a 150 um object spans about 300 px.
PerspectiveCamera Camera512() { return {1000.0, 1000.0, 0.0, 255.5, 255.5, 512, 512}; }

std::vector<RenderBody> TwoBoxes(const TriangleMesh* box) {
  return {{box, SE3(SO3::Exp(Eigen::Vector3d(0.4, -0.3, 0.2)), Eigen::Vector3d(-40e-6, 0, 0.5e-3)), 0},
          {box, SE3(SO3::Exp(Eigen::Vector3d(-0.2, 0.5, 0.1)), Eigen::Vector3d(45e-6, 10e-6, 0.52e-3)), 1}};
}

void BM_RasterizeTwoBoxes(benchmark::State& state) {
  const TriangleMesh box = testing::MakeBox(Eigen::Vector3d(40e-6, 60e-6, 25e-6), 9);  // 972
  const std::vector<RenderBody> bodies = TwoBoxes(&box);
  RenderBuffers buffers;
  RasterStats stats;
  for (auto _ : state) {
    stats = Rasterize(Camera512(), bodies, {}, &buffers);
    benchmark::DoNotOptimize(buffers.depth.data());
  }
  state.counters["triangles"] = stats.triangles;
  state.counters["pixels_written"] = static_cast<double>(stats.pixels_written);
}
BENCHMARK(BM_RasterizeTwoBoxes)->Unit(benchmark::kMillisecond);

void BM_RasterizeBand16Rows(benchmark::State& state) {
  const TriangleMesh box = testing::MakeBox(Eigen::Vector3d(40e-6, 60e-6, 25e-6), 9);
  const std::vector<RenderBody> bodies = TwoBoxes(&box);
  RenderBuffers buffers;
  RasterOptions band;
  band.row_begin = 248;
  band.row_end = 264;
  for (auto _ : state) {
    Rasterize(Camera512(), bodies, band, &buffers);
    benchmark::DoNotOptimize(buffers.depth.data());
  }
}
BENCHMARK(BM_RasterizeBand16Rows)->Unit(benchmark::kMicrosecond);

void BM_RasterizeSphere100k(benchmark::State& state) {
  const TriangleMesh sphere = testing::MakeLatLongSphere(100e-6, 224, 224);  // 99904
  const std::vector<RenderBody> bodies = {
      {&sphere, SE3(SO3::Exp(Eigen::Vector3d(0.3, 0.2, 0)), Eigen::Vector3d(0, 0, 0.5e-3)), 0}};
  RenderBuffers buffers;
  RasterStats stats;
  for (auto _ : state) {
    stats = Rasterize(Camera512(), bodies, {}, &buffers);
    benchmark::DoNotOptimize(buffers.depth.data());
  }
  state.counters["triangles"] = stats.triangles;
  state.counters["drawn"] = stats.triangles_drawn;
}
BENCHMARK(BM_RasterizeSphere100k)->Unit(benchmark::kMillisecond);

void BM_BvhIntersect(benchmark::State& state) {
  const TriangleMesh sphere = testing::MakeLatLongSphere(100e-6, 224, 224);
  const Bvh bvh(sphere);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> pos(-120e-6, 120e-6);
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> rays(4096);
  for (auto& r : rays) {
    // Rays from a camera 0.5 mm away through random points of the sphere's bounding square.
    r.first = Eigen::Vector3d(0, 0, -0.5e-3);
    r.second = (Eigen::Vector3d(pos(rng), pos(rng), 0) - r.first).normalized();
  }
  std::size_t i = 0;
  int hits = 0;
  for (auto _ : state) {
    Bvh::Hit hit;
    const auto& r = rays[i++ & 4095];
    hits += bvh.Intersect(r.first, r.second, 0, 1.0, &hit);
    benchmark::DoNotOptimize(hit);
  }
  state.counters["hit_rate"] = static_cast<double>(hits) / state.iterations();
  state.counters["triangles"] = bvh.num_triangles();
}
BENCHMARK(BM_BvhIntersect);

void BM_BvhBuild100k(benchmark::State& state) {
  const TriangleMesh sphere = testing::MakeLatLongSphere(100e-6, 224, 224);
  for (auto _ : state) {
    Bvh bvh(sphere);
    benchmark::DoNotOptimize(bvh.num_nodes());
  }
}
BENCHMARK(BM_BvhBuild100k)->Unit(benchmark::kMillisecond);

void BM_OutlineDistance(benchmark::State& state) {
  const TriangleMesh box = testing::MakeBox(Eigen::Vector3d(40e-6, 60e-6, 25e-6), 9);
  RenderBuffers buffers;
  Rasterize(Camera512(), TwoBoxes(&box), {}, &buffers);
  ImageF32 distance;
  OutlineOptions options;
  options.max_distance_px = 16;
  for (auto _ : state) {
    OutlineDistance(buffers, 0, 512, options, &distance);
    benchmark::DoNotOptimize(distance.data());
  }
}
BENCHMARK(BM_OutlineDistance)->Unit(benchmark::kMillisecond);

void BM_IsVisible(benchmark::State& state) {
  const TriangleMesh box = testing::MakeBox(Eigen::Vector3d(40e-6, 60e-6, 25e-6), 9);
  const std::vector<RenderBody> bodies = TwoBoxes(&box);
  const Camera camera = Camera512();
  RenderBuffers buffers;
  Rasterize(camera, bodies, {}, &buffers);
  std::vector<Eigen::Vector3d> points;
  for (const Eigen::Vector3d& v : box.vertices) points.push_back(bodies[0].camera_from_model * v);
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(IsVisible(camera, buffers, points[i++ % points.size()], 0.5e-6));
  }
}
BENCHMARK(BM_IsVisible);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
