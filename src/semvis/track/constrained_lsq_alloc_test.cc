// ConstrainedLsqSolver::Solve allocates nothing once Reserve covers the problem (the header's
// promise): every phase (equalities only, phase 1, active set, minimum-norm refinement) and every
// failure status, on problems of different sizes in turn, so that a decomposition that resized
// its storage to the current block would be seen.
//
// Counting as in tracker_alloc_test.cc: the CMake target links with -Wl,--wrap=malloc (and
// calloc, realloc, posix_memalign, aligned_alloc), which catches Eigen's std::malloc in this
// binary and the static semvis libraries, and operator new is replaced.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <random>
#include <vector>

#include "semvis/track/constrained_lsq.h"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_count{0};
void Count() {
  if (g_counting.load(std::memory_order_relaxed)) g_count.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

extern "C" {
void* __real_malloc(std::size_t size);
void* __real_calloc(std::size_t n, std::size_t size);
void* __real_realloc(void* p, std::size_t size);
int __real_posix_memalign(void** p, std::size_t alignment, std::size_t size);
void* __real_aligned_alloc(std::size_t alignment, std::size_t size);
void __real_free(void* p);
void* __wrap_malloc(std::size_t size) { return Count(), __real_malloc(size); }
void* __wrap_calloc(std::size_t n, std::size_t size) { return Count(), __real_calloc(n, size); }
void* __wrap_realloc(void* p, std::size_t size) { return Count(), __real_realloc(p, size); }
int __wrap_posix_memalign(void** p, std::size_t a, std::size_t size) { return Count(), __real_posix_memalign(p, a, size); }
void* __wrap_aligned_alloc(std::size_t a, std::size_t size) { return Count(), __real_aligned_alloc(a, size); }
void __wrap_free(void* p) { __real_free(p); }
}  // extern "C"

void* operator new(std::size_t size) {
  Count();
  if (void* p = __real_malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void operator delete(void* p) noexcept { __real_free(p); }
void operator delete[](void* p) noexcept { __real_free(p); }
void operator delete(void* p, std::size_t) noexcept { __real_free(p); }
void operator delete[](void* p, std::size_t) noexcept { __real_free(p); }

namespace semvis {
namespace {

struct Qp {
  Eigen::MatrixXd h, e, c;
  Eigen::VectorXd g, e_rhs, c_rhs;
  LsqStatus expected;
};

// H = J^T J of rank `rank`, s random equality rows, q inequalities c_rhs = C x0 + offset.
Qp Make(std::mt19937& rng, int n, int rank, int s, int q, double offset, LsqStatus expected) {
  std::normal_distribution<double> normal;
  auto gaussian = [&](int rows, int cols) {
    Eigen::MatrixXd m(rows, cols);
    for (int j = 0; j < cols; ++j) {
      for (int i = 0; i < rows; ++i) m(i, j) = normal(rng);
    }
    return m;
  };
  const Eigen::MatrixXd j = gaussian(rank, n);
  Qp qp;
  qp.h = j.transpose() * j;
  qp.g = j.transpose() * gaussian(rank, 1);
  const Eigen::VectorXd x0 = gaussian(n, 1);
  qp.e = gaussian(s, n);
  qp.e_rhs = qp.e * x0;
  qp.c = gaussian(q, n);
  qp.c_rhs = qp.c * x0 + Eigen::VectorXd::Constant(q, offset);
  qp.expected = expected;
  return qp;
}

TEST(ConstrainedLsqAllocations, CountingSeesEigen) {
  g_count = 0;
  g_counting = true;
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(5, 5);
  g_counting = false;
  EXPECT_EQ(g_count.load(), 1);
  EXPECT_EQ(m.sum(), 0.0);
}

TEST(ConstrainedLsqAllocations, SolveAllocatesNothingAfterReserve) {
  std::mt19937 rng(3);
  std::vector<Qp> problems;
  problems.push_back(Make(rng, 12, 20, 7, 0, 0.0, LsqStatus::kOk));     // two linked bodies
  problems.push_back(Make(rng, 12, 20, 7, 3, 0.0, LsqStatus::kOk));     // + inequalities
  problems.push_back(Make(rng, 24, 10, 5, 12, -0.3, LsqStatus::kOk));   // phase 1, singular H
  problems.push_back(Make(rng, 5, 3, 0, 6, 0.0, LsqStatus::kOk));       // singular H, tight rows
  // The minimum-norm refinement for certain: x2 unobserved, x1 + x2 <= 0 active with multiplier 0.
  problems.push_back(Make(rng, 2, 2, 0, 1, 0.0, LsqStatus::kOk));
  problems.back().h << 1, 0, 0, 0;
  problems.back().g << 1, 0;
  problems.back().c << 1, 1;
  problems.back().c_rhs << 0;
  problems.push_back(Make(rng, 6, 6, 1, 0, 0.0, LsqStatus::kOk));       // the optical-axis case
  problems.push_back(Make(rng, 3, 3, 3, 0, 0.0, LsqStatus::kNoFreedom));
  problems.push_back(Make(rng, 3, 3, 0, 2, 0.0, LsqStatus::kInfeasible));
  problems.back().c.row(1) = -problems.back().c.row(0);  // a slab of negative width
  problems.back().c_rhs(1) = -problems.back().c_rhs(0) - 1.0;
  problems.push_back(Make(rng, 4, 4, 1, 1, 0.0, LsqStatus::kInvalid));
  problems.back().g(2) = std::numeric_limits<double>::quiet_NaN();

  // Without Reserve, the first solve sizes the workspace (the counting sees the solver's own
  // allocations), the next one allocates nothing.
  {
    ConstrainedLsqSolver fresh;
    const Qp& qp = problems[1];
    const ConstrainedLsqProblem problem{qp.h, qp.g, qp.e, qp.e_rhs, qp.c, qp.c_rhs};
    Eigen::VectorXd x1(qp.h.rows());
    long counts[2];
    for (long& count : counts) {
      g_count = 0;
      g_counting = true;
      fresh.Solve(problem, x1);
      g_counting = false;
      count = g_count.load();
    }
    EXPECT_GT(counts[0], 10);
    EXPECT_EQ(counts[1], 0);
  }

  ConstrainedLsqSolver solver;
  solver.Reserve(24, 12, 12);
  std::vector<Eigen::VectorXd> x;
  for (const Qp& qp : problems) x.emplace_back(qp.h.rows());
  for (int round = 0; round < 3; ++round) {
    for (std::size_t i = 0; i < problems.size(); ++i) {
      const Qp& qp = problems[i];
      const ConstrainedLsqProblem problem{qp.h, qp.g, qp.e, qp.e_rhs, qp.c, qp.c_rhs};
      g_count = 0;
      g_counting = true;
      const ConstrainedLsqResult result = solver.Solve(problem, x[i]);
      const double first_multiplier = qp.c.rows() > 0 ? solver.inequality_multipliers()(0) : 0.0;
      const long free_columns = solver.free_basis().cols();
      g_counting = false;
      EXPECT_EQ(g_count.load(), 0) << "problem " << i << " round " << round;
      EXPECT_EQ(result.status, qp.expected) << "problem " << i << ": " << result.reason;
      EXPECT_GE(first_multiplier, -1e-12);
      EXPECT_EQ(free_columns, result.free_dimensions);
    }
  }
}

}  // namespace
}  // namespace semvis
