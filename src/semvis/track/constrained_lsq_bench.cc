// bench_track_constrained_lsq: the constrained pose update for two linked bodies (issue 12,
// item 3; thesis sec. 4.4.3): 500 random Jacobian rows over the 12 unknowns [alpha_1 alpha_2].
//
// - NormalEquations500: H = J^T W J, g = J^T W d accumulated row by row (NormalEquations<12>,
//   the tracker's way).
// - Solve/<q>: ConstrainedLsqSolver::Solve with 7 equality rows: the arms move together except
//   along one opening direction (eq. 4.24-4.26 with c_2 = -c_1: 5 rows) and each body keeps off
//   the optical axis (eq. 4.22: 2 rows); q = 0 or 3 direction-only inequalities (eq. 4.30), signed
//   against the unconstrained step so that all three are active at the solution.
// - TrackerNullSpace: the tracker's present approach extended to these equalities (SVD null space
//   of the 7 rows, of dimension 6 here, PseudoInverse on the reduced 6 x 6), for comparison.
//   Counters: `difference` = |alpha - x| / |x| against Solve/0 (unknowns scaled by H's diagonal),
//   and each one's reduced residual |N^T (H a - g)| / |g|. The null-space basis in raw units
//   (metres and radians mixed) leaves the column-scaled 6 x 6 with eigenvalues near 1e-9 of the
//   largest, which PseudoInverse's cut-off then drops although the data determine them.
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <random>

#include "semvis/lie/se3.h"
#include "semvis/track/constrained_lsq.h"
#include "semvis/track/pose_solver.h"
#include "semvis/track/pseudo_inverse.h"

namespace semvis {
namespace {

constexpr int kRows = 500;

struct Fixture {
  Eigen::Matrix<double, kRows, 12> j;
  Eigen::Matrix<double, kRows, 1> d, w;
  NormalEquations<12> ne;
  Eigen::Matrix<double, 7, 12> e = Eigen::Matrix<double, 7, 12>::Zero();
  Eigen::Matrix<double, 7, 1> e_rhs = Eigen::Matrix<double, 7, 1>::Zero();
  Eigen::Matrix<double, 3, 12> c = Eigen::Matrix<double, 3, 12>::Zero();
  Eigen::Matrix<double, 3, 1> c_rhs = Eigen::Matrix<double, 3, 1>::Zero();
};

const Fixture& GetFixture() {
  static const Fixture fixture = [] {
    Fixture f;
    std::mt19937 rng(12);
    std::uniform_real_distribution<double> uniform(-1.0, 1.0);
    const double px_per_m = 1.0 / 0.2e-6, radius_m = 30e-6;
    // Both arms rotated about the optical axis only, so that the opening direction (x of arm 1)
    // lies in the image plane: then one of the 7 rows is redundant (the second optical-axis row
    // follows from the first and the link) and 6 directions stay free.
    const SE3 arm1(SO3::Exp(Eigen::Vector3d(0.0, 0.0, 0.3)), Eigen::Vector3d(-40e-6, 5e-6, 0.01));
    const SE3 arm2(SO3::Exp(Eigen::Vector3d(0.0, 0.0, -0.35)), Eigen::Vector3d(40e-6, 5e-6, 0.01));
    for (int i = 0; i < kRows; ++i) {
      // Image-normal rows in the body frame of one arm (half the samples each).
      const double angle = 3.2 * uniform(rng);
      const Eigen::Vector3d normal(std::cos(angle), std::sin(angle), 0.0);
      const Eigen::Vector3d point = radius_m * Eigen::Vector3d(uniform(rng), uniform(rng), uniform(rng));
      Eigen::Matrix<double, 1, 6> row;
      row.head<3>() = px_per_m * normal.transpose();
      row.tail<3>() = px_per_m * point.cross(normal).transpose();
      f.j.row(i).setZero();
      if (i % 2 == 0) {
        f.j.row(i).head<6>() = row * arm1.Adjoint();
      } else {
        f.j.row(i).tail<6>() = row * arm2.Adjoint();
      }
      f.d(i) = uniform(rng);
      f.w(i) = 0.5 + 0.5 * std::abs(uniform(rng));
    }
    for (int i = 0; i < kRows; ++i) f.ne.Add(f.j.row(i), f.d(i), f.w(i));
    // Linked arms (eq. 4.24): c alpha_1 - c Ad(H1^-1 H2) alpha_2 = 0 for every body-frame
    // direction except the opening one (translation along x of arm 1).
    const SE3::AdjointMatrix link = (arm1.Inverse() * arm2).Adjoint();
    for (int r = 0; r < 5; ++r) {
      f.e(r, r + 1) = 1.0;
      f.e.row(r).tail<6>() = -link.row(r + 1);
    }
    f.e.block<1, 6>(5, 0) = arm1.Adjoint().row(2);  // eq. 4.22 for each arm
    f.e.block<1, 6>(6, 6) = arm2.Adjoint().row(2);
    // Direction-only bounds (eq. 4.30) against the equality-constrained step's sign.
    ConstrainedLsqSolver solver;
    Eigen::VectorXd x(12);
    const Eigen::MatrixXd none(0, 12);
    const Eigen::VectorXd none_rhs(0);
    solver.Solve({f.ne.jtwj, f.ne.jtwd, f.e, f.e_rhs, none, none_rhs}, x);
    const int bounded[3] = {0, 3, 11};
    for (int r = 0; r < 3; ++r) f.c(r, bounded[r]) = x(bounded[r]) > 0 ? 1.0 : -1.0;
    return f;
  }();
  return fixture;
}

void BM_NormalEquations500(benchmark::State& state) {
  const Fixture& f = GetFixture();
  for (auto _ : state) {
    NormalEquations<12> ne;
    for (int i = 0; i < kRows; ++i) ne.Add(f.j.row(i), f.d(i), f.w(i));
    benchmark::DoNotOptimize(ne.jtwj.data());
  }
  state.counters["ns_per_row"] = benchmark::Counter(kRows, benchmark::Counter::kIsIterationInvariantRate |
                                                               benchmark::Counter::kInvert);
}
BENCHMARK(BM_NormalEquations500);

void BM_Solve(benchmark::State& state) {
  const Fixture& f = GetFixture();
  const int q = static_cast<int>(state.range(0));
  const Eigen::MatrixXd c = f.c.topRows(q);
  const Eigen::VectorXd c_rhs = f.c_rhs.head(q);
  const ConstrainedLsqProblem problem{f.ne.jtwj, f.ne.jtwd, f.e, f.e_rhs, c, c_rhs};
  ConstrainedLsqSolver solver;
  solver.Reserve(12, 7, q);
  Eigen::VectorXd x(12);
  ConstrainedLsqResult result;
  for (auto _ : state) {
    result = solver.Solve(problem, x);
    benchmark::DoNotOptimize(x.data());
  }
  if (result.status != LsqStatus::kOk) state.SkipWithError("solve failed");
  state.counters["active"] = result.active_inequalities;
  state.counters["iterations"] = result.iterations;
  state.counters["free"] = result.free_dimensions;
}
BENCHMARK(BM_Solve)->Arg(0)->Arg(3);

Eigen::Matrix<double, 12, 1> TrackerNullSpace(const Fixture& f) {
  Eigen::JacobiSVD<Eigen::Matrix<double, 7, 12>> svd(f.e, Eigen::ComputeFullV);
  const Eigen::Matrix<double, 12, 6> null = svd.matrixV().rightCols<6>();
  const Eigen::Matrix<double, 6, 6> h6 = null.transpose() * f.ne.jtwj * null;
  return null * (PseudoInverse<6>(h6) * (null.transpose() * f.ne.jtwd));
}

void BM_TrackerNullSpace(benchmark::State& state) {
  const Fixture& f = GetFixture();
  Eigen::Matrix<double, 12, 1> alpha;
  for (auto _ : state) {
    alpha = TrackerNullSpace(f);
    benchmark::DoNotOptimize(alpha.data());
  }
  ConstrainedLsqSolver solver;
  Eigen::VectorXd x(12);
  const Eigen::MatrixXd none(0, 12);
  const Eigen::VectorXd none_rhs(0);
  solver.Solve({f.ne.jtwj, f.ne.jtwd, f.e, f.e_rhs, none, none_rhs}, x);
  const Eigen::VectorXd scale = f.ne.jtwj.diagonal().cwiseSqrt();
  state.counters["difference"] = (alpha - x).cwiseProduct(scale).norm() / x.cwiseProduct(scale).norm();
  // |N^T (H a - g)| / |g|, N the null space of the 7 rows: how well each solves the reduced system.
  Eigen::JacobiSVD<Eigen::Matrix<double, 7, 12>> svd(f.e, Eigen::ComputeFullV);
  const Eigen::Matrix<double, 12, 6> null = svd.matrixV().rightCols<6>();
  const double g_norm = f.ne.jtwd.norm();
  state.counters["tracker_residual"] = (null.transpose() * (f.ne.jtwj * alpha - f.ne.jtwd)).norm() / g_norm;
  state.counters["solver_residual"] = (null.transpose() * (f.ne.jtwj * x - f.ne.jtwd)).norm() / g_norm;
}
BENCHMARK(BM_TrackerNullSpace);

}  // namespace
}  // namespace semvis

BENCHMARK_MAIN();
