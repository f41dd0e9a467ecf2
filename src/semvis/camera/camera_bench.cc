// ns per point of ProjectModelPoint with J_pixel_twist (the tracker's inner loop) for both
// models, over 10^6 model points per iteration; also plain projection without Jacobian.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "semvis/camera/camera.h"
#include "semvis/camera/sem_optics.h"

namespace semvis {
namespace {

constexpr int kPoints = 1000000;

const std::vector<Eigen::Vector3d>& ModelPoints() {
  static const std::vector<Eigen::Vector3d> points = [] {
    std::mt19937_64 rng(1);
    std::uniform_real_distribution<double> u(-5e-5, 5e-5);
    std::vector<Eigen::Vector3d> p(kPoints);
    for (auto& x : p) x = Eigen::Vector3d(u(rng), u(rng), u(rng));
    return p;
  }();
  return points;
}

Camera MakeCamera(bool parallel) {
  const SemOptics optics;
  if (parallel) return optics.Parallel(1000, 0.0062, 2048, 1536);
  return optics.Perspective(1000, 0.0062, 2048, 1536);
}

void BM_ProjectWithTwistJacobian(benchmark::State& state) {
  const Camera cam = MakeCamera(state.range(0) != 0);
  const SE3 camera_from_model(SO3::Exp(Eigen::Vector3d(0.1, -0.2, 0.3)),
                              Eigen::Vector3d(1e-6, -2e-6, 0.0462));
  const auto& points = ModelPoints();
  Eigen::Matrix<double, 2, 6> J;
  for (auto _ : state) {
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    for (const Eigen::Vector3d& x : points) {
      sum += ProjectModelPoint(cam, camera_from_model, x, &J);
      sum.x() += J(1, 5);
    }
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(state.iterations() * kPoints);
  state.SetLabel(state.range(0) ? "parallel" : "perspective");
}

void BM_ProjectOnly(benchmark::State& state) {
  const Camera cam = MakeCamera(state.range(0) != 0);
  const SE3 camera_from_model(SO3::Exp(Eigen::Vector3d(0.1, -0.2, 0.3)),
                              Eigen::Vector3d(1e-6, -2e-6, 0.0462));
  const auto& points = ModelPoints();
  for (auto _ : state) {
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    for (const Eigen::Vector3d& x : points) sum += ProjectModelPoint(cam, camera_from_model, x);
    benchmark::DoNotOptimize(sum);
  }
  state.SetItemsProcessed(state.iterations() * kPoints);
  state.SetLabel(state.range(0) ? "parallel" : "perspective");
}

BENCHMARK(BM_ProjectWithTwistJacobian)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ProjectOnly)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
