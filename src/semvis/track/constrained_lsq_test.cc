// ConstrainedLsqSolver: KKT conditions on random problems, a brute-force reference over all
// active sets, the statuses, the degenerate cases, and the tracker's optical-axis solve (eq. 4.22).
//
// Residuals are measured in the solver's scaled unknowns u = D^-1 x, D_ii = H_ii^-1/2 (for
// H_ii = 0 from the constraint rows: unknown_scale(), checked on its own in UnobservedScale), the
// metric in which the minimum norm is defined, and each is divided by the size of the terms it is
// made of:
//   stationarity  |D (H x - g + E^T l + C^T mu)|_inf / max(|D g|, |D H x|, |l_i| |D E_i|, |mu_i| |D C_i|)
//   feasibility   |E_i x - e_i| / (|D E_i| |u| + |e_i|), and the same for max(0, C_i x - c_i)
//   dual          mu_i |D C_i| >= -tol times the stationarity scale
//   complementary mu_i |D C_i| |c_i - C_i x| / (|D C_i| |u| + |c_i|) <= tol times that scale.
#include "semvis/track/constrained_lsq.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/QR>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "semvis/core/check.h"
#include "semvis/lie/se3.h"
#include "semvis/track/pose_solver.h"
#include "semvis/track/pseudo_inverse.h"

namespace semvis {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kKktTolerance = 1e-10;

struct Qp {
  Eigen::MatrixXd h;
  Eigen::VectorXd g;
  Eigen::MatrixXd e;
  Eigen::VectorXd e_rhs;
  Eigen::MatrixXd c;
  Eigen::VectorXd c_rhs;
  ConstrainedLsqProblem View() const { return {h, g, e, e_rhs, c, c_rhs}; }
};

struct Solved {
  ConstrainedLsqResult result;
  Eigen::VectorXd x, lambda, mu, d;
};

Solved SolveQp(ConstrainedLsqSolver* solver, const Qp& qp) {
  Solved s;
  s.x = Eigen::VectorXd::Constant(qp.h.rows(), kNaN);
  s.result = solver->Solve(qp.View(), s.x);
  s.lambda = solver->equality_multipliers();
  s.mu = solver->inequality_multipliers();
  s.d = solver->unknown_scale();
  return s;
}

struct Kkt {
  double stationarity = 0, feasibility = 0, dual = 0, complementarity = 0;
  double Worst() const { return std::max({stationarity, feasibility, dual, complementarity}); }
};

Kkt Residuals(const Qp& qp, const Solved& s) {
  const Eigen::VectorXd& d = s.d;
  const Eigen::VectorXd u = s.x.cwiseQuotient(d);
  const double u_norm = u.norm();
  Eigen::VectorXd r = qp.h * s.x - qp.g;
  double scale = std::max((d.asDiagonal() * qp.g).lpNorm<Eigen::Infinity>(),
                          (d.asDiagonal() * qp.h * s.x).lpNorm<Eigen::Infinity>());
  Kkt k;
  for (int i = 0; i < qp.e.rows(); ++i) {
    const double row = (qp.e.row(i) * d.asDiagonal()).norm();
    r += s.lambda(i) * qp.e.row(i).transpose();
    scale = std::max(scale, std::abs(s.lambda(i)) * row);
    k.feasibility = std::max(k.feasibility, std::abs(qp.e.row(i).dot(s.x) - qp.e_rhs(i)) /
                                                std::max(row * u_norm + std::abs(qp.e_rhs(i)), 1e-300));
  }
  for (int i = 0; i < qp.c.rows(); ++i) {
    const double row = (qp.c.row(i) * d.asDiagonal()).norm();
    r += s.mu(i) * qp.c.row(i).transpose();
    scale = std::max(scale, std::abs(s.mu(i)) * row);
    const double size = std::max(row * u_norm + std::abs(qp.c_rhs(i)), 1e-300);
    const double slack = qp.c_rhs(i) - qp.c.row(i).dot(s.x);
    k.feasibility = std::max(k.feasibility, std::max(0.0, -slack) / size);
  }
  scale = std::max(scale, 1e-300);
  k.stationarity = (d.asDiagonal() * r).lpNorm<Eigen::Infinity>() / scale;
  for (int i = 0; i < qp.c.rows(); ++i) {
    const double row = (qp.c.row(i) * d.asDiagonal()).norm();
    const double size = std::max(row * u_norm + std::abs(qp.c_rhs(i)), 1e-300);
    const double slack = qp.c_rhs(i) - qp.c.row(i).dot(s.x);
    k.dual = std::max(k.dual, -s.mu(i) * row / scale);
    k.complementarity = std::max(k.complementarity, std::abs(s.mu(i)) * row * std::abs(slack) / size / scale);
  }
  return k;
}

// Orthonormal basis of the null space of `a` (rows), from an SVD with a relative cut-off.
Eigen::MatrixXd NullSpace(const Eigen::MatrixXd& a, int cols, double cutoff = 1e-9) {
  if (a.rows() == 0) return Eigen::MatrixXd::Identity(cols, cols);
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
  const Eigen::VectorXd& sv = svd.singularValues();
  int rank = 0;
  for (int i = 0; i < sv.size(); ++i) rank += sv(i) > cutoff * std::max(sv(0), 1e-300) ? 1 : 0;
  return svd.matrixV().rightCols(cols - rank);
}

// Part of the scaled solution u in null(H_u) ∩ null(E_u) ∩ null(C_u of the tight rows): moving
// along it changes neither the objective nor a tight constraint, so the minimum-norm solution
// has none of it. Returned relative to |u|.
double FreeNullComponent(const Qp& qp, const Eigen::VectorXd& x, const Eigen::VectorXd& d) {
  const int n = static_cast<int>(qp.h.rows());
  const Eigen::VectorXd u = x.cwiseQuotient(d);
  const Eigen::MatrixXd hu = d.asDiagonal() * qp.h * d.asDiagonal();
  std::vector<Eigen::RowVectorXd> rows;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(hu);
  for (int i = 0; i < n; ++i) {
    if (eig.eigenvalues()(i) > 1e-9) rows.push_back(eig.eigenvectors().col(i).transpose());
  }
  for (int i = 0; i < qp.e.rows(); ++i) rows.push_back(qp.e.row(i) * d.asDiagonal());
  for (int i = 0; i < qp.c.rows(); ++i) {
    const Eigen::RowVectorXd row = qp.c.row(i) * d.asDiagonal();
    const double slack = qp.c_rhs(i) - qp.c.row(i).dot(x);
    if (slack <= 1e-8 * (row.norm() * u.norm() + std::abs(qp.c_rhs(i)))) rows.push_back(row.normalized());
  }
  Eigen::MatrixXd a(rows.size(), n);
  for (std::size_t i = 0; i < rows.size(); ++i) a.row(i) = rows[i].normalized();
  const Eigen::MatrixXd null = NullSpace(a, n);
  return (null.transpose() * u).norm() / std::max(u.norm(), 1e-300);
}

// Reference: every subset of the inequalities held as equalities, each subproblem solved for its
// minimum-norm minimiser in u by SVDs; of the feasible ones, the least objective, then the least
// norm. (The minimum-norm optimum is the minimum-norm minimiser of its own active set.)
Eigen::VectorXd BruteForce(const Qp& qp, const Eigen::VectorXd& d, bool* found) {
  const int n = static_cast<int>(qp.h.rows());
  const int q = static_cast<int>(qp.c.rows());
  const Eigen::MatrixXd hu = d.asDiagonal() * qp.h * d.asDiagonal();
  const Eigen::VectorXd gu = d.asDiagonal() * qp.g;
  // (objective, its roundoff scale, u): a far point along a null direction has an objective
  // only good to about eps |H| |u|^2, so objectives are compared within their own roundoff.
  struct Candidate {
    double f, roundoff;
    Eigen::VectorXd u;
  };
  std::vector<Candidate> candidates;
  const double h_norm = hu.norm();
  for (int mask = 0; mask < (1 << q); ++mask) {
    int rows = static_cast<int>(qp.e.rows());
    for (int i = 0; i < q; ++i) rows += (mask >> i) & 1;
    Eigen::MatrixXd a(rows, n);
    Eigen::VectorXd b(rows);
    int r = 0;
    for (int i = 0; i < qp.e.rows(); ++i, ++r) {
      const double norm = (qp.e.row(i) * d.asDiagonal()).norm();
      a.row(r) = qp.e.row(i) * d.asDiagonal() / norm;
      b(r) = qp.e_rhs(i) / norm;
    }
    for (int i = 0; i < q; ++i) {
      if (!((mask >> i) & 1)) continue;
      const double norm = (qp.c.row(i) * d.asDiagonal()).norm();
      a.row(r) = qp.c.row(i) * d.asDiagonal() / norm;
      b(r++) = qp.c_rhs(i) / norm;
    }
    Eigen::VectorXd up = Eigen::VectorXd::Zero(n);
    if (rows > 0) {
      Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
      svd.setThreshold(1e-10);
      up = svd.solve(b);
      if ((a * up - b).norm() > 1e-9 * (1 + b.norm())) continue;  // this set cannot be active
    }
    const Eigen::MatrixXd z = NullSpace(a, n, 1e-10);
    Eigen::VectorXd u = up;
    if (z.cols() > 0) {
      const Eigen::MatrixXd hr = z.transpose() * hu * z;
      const Eigen::VectorXd gr = z.transpose() * (gu - hu * up);
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(hr);
      Eigen::VectorXd y = Eigen::VectorXd::Zero(z.cols());
      for (int i = 0; i < z.cols(); ++i) {
        const double l = eig.eigenvalues()(i);
        if (l > 1e-9) y += eig.eigenvectors().col(i) * (eig.eigenvectors().col(i).dot(gr) / l);
      }
      u += z * y;
    }
    const Eigen::VectorXd x = d.cwiseProduct(u);
    bool feasible = true;
    for (int i = 0; i < q; ++i) {
      const double norm = (qp.c.row(i) * d.asDiagonal()).norm();
      if (qp.c.row(i).dot(x) - qp.c_rhs(i) > 1e-9 * (norm * u.norm() + std::abs(qp.c_rhs(i)))) feasible = false;
    }
    if (!feasible) continue;
    const double f = 0.5 * u.dot(hu * u) - gu.dot(u);
    candidates.push_back({f, h_norm * u.squaredNorm() + gu.norm() * u.norm() + 1e-300, u});
  }
  *found = !candidates.empty();
  if (!*found) return Eigen::VectorXd();
  const Candidate* best = &candidates[0];
  for (const Candidate& c : candidates) {
    if (c.f < best->f) best = &c;
  }
  const Candidate* least = best;
  for (const Candidate& c : candidates) {
    if (c.f <= best->f + 1e-9 * (c.roundoff + best->roundoff) && c.u.norm() < least->u.norm()) least = &c;
  }
  return d.cwiseProduct(least->u);
}

double Uniform(std::mt19937& rng, double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }
int UniformInt(std::mt19937& rng, int a, int b) { return std::uniform_int_distribution<int>(a, b)(rng); }
Eigen::MatrixXd Gaussian(std::mt19937& rng, int rows, int cols) {
  std::normal_distribution<double> normal;
  Eigen::MatrixXd m(rows, cols);
  for (int j = 0; j < cols; ++j) {
    for (int i = 0; i < rows; ++i) m(i, j) = normal(rng);
  }
  return m;
}

// A random feasible problem: unknowns of scales 1e-9 .. 1 (as metres and radians are), H = J^T J
// with J of full rank, short of rows or with unobserved unknowns, g = J^T d; equalities with
// redundant rows; inequalities satisfied by a known point, some tight there, some duplicated,
// some opposite (a slab), some in the span of the equalities.
Qp RandomProblem(std::mt19937& rng, int n, int max_q) {
  Eigen::VectorXd sigma(n);
  const bool scaled = UniformInt(rng, 0, 1) == 1;
  for (int i = 0; i < n; ++i) sigma(i) = scaled ? std::pow(10.0, -Uniform(rng, 0, 9)) : 1.0;
  const Eigen::MatrixXd inv_sigma = sigma.cwiseInverse().asDiagonal();
  const int kind = UniformInt(rng, 0, 3);
  const int m = kind == 1 ? UniformInt(rng, 0, n - 1) : n + UniformInt(rng, 1, 10);
  Eigen::MatrixXd j = Gaussian(rng, m, n);
  if (kind == 2) {
    for (int c = 0; c < n; ++c) {
      if (UniformInt(rng, 0, 3) == 0) j.col(c).setZero();
    }
  }
  if (kind == 3 && n > 1) j.col(UniformInt(rng, 1, n - 1)) = j.col(0) * Uniform(rng, -2, 2);  // dependent columns
  j = j * inv_sigma;
  Qp qp;
  qp.h = j.transpose() * j;
  qp.g = j.transpose() * Gaussian(rng, m, 1);
  const Eigen::VectorXd x0 = sigma.cwiseProduct(Gaussian(rng, n, 1));
  const int s = UniformInt(rng, 0, n - 1);
  Eigen::MatrixXd e0 = Gaussian(rng, s, n);
  for (int i = 1; i < s; ++i) {
    if (UniformInt(rng, 0, 4) == 0) e0.row(i) = Uniform(rng, -2, 2) * e0.row(UniformInt(rng, 0, i - 1)) + Uniform(rng, -2, 2) * e0.row(UniformInt(rng, 0, i - 1));
  }
  qp.e = e0 * inv_sigma;
  qp.e_rhs = qp.e * x0;
  const int q = UniformInt(rng, 0, max_q);
  Eigen::MatrixXd c0 = Gaussian(rng, q, n);
  Eigen::VectorXd slack(q);
  for (int i = 0; i < q; ++i) {
    slack(i) = UniformInt(rng, 0, 2) == 0 ? 0.0 : std::abs(Uniform(rng, -1, 1));
    const int type = UniformInt(rng, 0, 9);
    if (i > 0 && type == 0) c0.row(i) = c0.row(UniformInt(rng, 0, i - 1));       // duplicate
    if (i > 0 && type == 1) c0.row(i) = -c0.row(UniformInt(rng, 0, i - 1));      // opposite
    if (s > 0 && type == 2) c0.row(i) = Uniform(rng, 0.5, 2) * e0.row(UniformInt(rng, 0, s - 1));  // parallel
    if (type == 3) {  // the direction-only constraint of eq. 4.30: +-alpha_j <= 0
      c0.row(i).setZero();
      c0(i, UniformInt(rng, 0, n - 1)) = UniformInt(rng, 0, 1) ? 1.0 : -1.0;
    }
  }
  qp.c = c0 * inv_sigma;
  qp.c_rhs = qp.c * x0 + slack;
  return qp;
}

TEST(ConstrainedLsq, KktOnRandomProblems) {
  std::mt19937 rng(20261217);
  ConstrainedLsqSolver solver;
  solver.Reserve(24, 24, 30);
  double worst = 0, worst_null = 0;
  int with_inequalities_active = 0, rank_deficient = 0, ok = 0;
  for (int trial = 0; trial < 1000; ++trial) {
    const int n = UniformInt(rng, 1, 24);
    const Qp qp = RandomProblem(rng, n, 30);
    const Solved s = SolveQp(&solver, qp);
    ASSERT_TRUE(s.result.status == LsqStatus::kOk || s.result.status == LsqStatus::kNoFreedom)
        << "trial " << trial << ": " << LsqStatusName(s.result.status) << ": " << s.result.reason;
    ok += s.result.status == LsqStatus::kOk;
    ASSERT_TRUE(s.x.allFinite()) << "trial " << trial;
    const Kkt k = Residuals(qp, s);
    EXPECT_LT(k.stationarity, kKktTolerance) << "trial " << trial << " n " << n;
    EXPECT_LT(k.feasibility, kKktTolerance) << "trial " << trial << " n " << n;
    EXPECT_LT(k.dual, kKktTolerance) << "trial " << trial << " n " << n;
    EXPECT_LT(k.complementarity, kKktTolerance) << "trial " << trial << " n " << n;
    worst = std::max(worst, k.Worst());
    const double null = FreeNullComponent(qp, s.x, s.d);
    EXPECT_LT(null, 1e-8) << "trial " << trial << " n " << n;
    worst_null = std::max(worst_null, null);
    with_inequalities_active += s.result.active_inequalities > 0;
    rank_deficient += s.result.reduced_rank < s.result.free_dimensions;
  }
  std::printf("worst KKT residual %.2e, worst free null-space part %.2e; %d ok, %d with active "
              "inequalities, %d rank-deficient\n",
              worst, worst_null, ok, with_inequalities_active, rank_deficient);
  // The generator must exercise the cases it claims to.
  EXPECT_GT(with_inequalities_active, 300);
  EXPECT_GT(rank_deficient, 100);
}

TEST(ConstrainedLsq, MatchesBruteForceOverActiveSets) {
  std::mt19937 rng(7);
  ConstrainedLsqSolver solver;
  int compared = 0;
  double worst = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const int n = UniformInt(rng, 1, 6);
    const Qp qp = RandomProblem(rng, n, 6);
    const Solved s = SolveQp(&solver, qp);
    ASSERT_TRUE(s.result.status == LsqStatus::kOk || s.result.status == LsqStatus::kNoFreedom)
        << "trial " << trial << ": " << s.result.reason;
    bool found = false;
    const Eigen::VectorXd& d = s.d;
    const Eigen::VectorXd reference = BruteForce(qp, d, &found);
    ASSERT_TRUE(found) << "trial " << trial;  // the generator's problems are feasible
    const double error = (s.x - reference).cwiseQuotient(d).norm() /
                         std::max(reference.cwiseQuotient(d).norm(), 1e-300);
    EXPECT_LT(error, 1e-8) << "trial " << trial << " n " << n << " q " << qp.c.rows();
    worst = std::max(worst, error);
    ++compared;
  }
  std::printf("%d problems, worst relative difference to the brute force %.2e\n", compared, worst);
}

Qp Make(Eigen::MatrixXd h, Eigen::VectorXd g) {
  Qp qp;
  const int n = static_cast<int>(h.rows());
  qp.h = std::move(h);
  qp.g = std::move(g);
  qp.e = Eigen::MatrixXd(0, n);
  qp.e_rhs = Eigen::VectorXd(0);
  qp.c = Eigen::MatrixXd(0, n);
  qp.c_rhs = Eigen::VectorXd(0);
  return qp;
}

TEST(ConstrainedLsq, NoFreedom) {
  Qp qp = Make(Eigen::Matrix2d::Identity(), Eigen::Vector2d(5, 5));
  qp.e = Eigen::Matrix2d::Identity();
  qp.e_rhs = Eigen::Vector2d(1, 2);
  ConstrainedLsqSolver solver;
  const Solved s = SolveQp(&solver, qp);
  EXPECT_EQ(s.result.status, LsqStatus::kNoFreedom);
  EXPECT_FALSE(s.result.reason.empty());
  EXPECT_EQ(s.result.free_dimensions, 0);
  EXPECT_NEAR(s.x(0), 1, 1e-15);
  EXPECT_NEAR(s.x(1), 2, 1e-15);
  EXPECT_LT(Residuals(qp, s).Worst(), kKktTolerance);  // l = g - H x = (4, 3)
  EXPECT_NEAR(s.lambda(0), 4, 1e-14);
  EXPECT_NEAR(s.lambda(1), 3, 1e-14);
}

TEST(ConstrainedLsq, ContradictoryInequalities) {
  Qp qp = Make(Eigen::Matrix2d::Identity(), Eigen::Vector2d(0, 0));
  qp.c = (Eigen::Matrix2d() << 1, 0, -1, 0).finished();  // x1 <= -1 and -x1 <= -1
  qp.c_rhs = Eigen::Vector2d(-1, -1);
  ConstrainedLsqSolver solver;
  const Solved s = SolveQp(&solver, qp);
  EXPECT_EQ(s.result.status, LsqStatus::kInfeasible);
  EXPECT_EQ(s.result.reason, "the inequalities contradict each other or the equalities");
  EXPECT_TRUE(s.x.isZero(0));
  // The same pair at the same bound is feasible: x1 = -1 exactly.
  qp.c_rhs = Eigen::Vector2d(-1, 1);
  const Solved t = SolveQp(&solver, qp);
  EXPECT_EQ(t.result.status, LsqStatus::kOk);
  EXPECT_NEAR(t.x(0), -1, 1e-15);
  EXPECT_NEAR(t.x(1), 0, 1e-15);
}

TEST(ConstrainedLsq, InequalitiesAgainstEqualities) {
  // x1 + x2 = 2 with x1 <= 0 and x2 <= 1: no point.
  Qp qp = Make(Eigen::Matrix2d::Identity(), Eigen::Vector2d(0, 0));
  qp.e = (Eigen::MatrixXd(1, 2) << 1, 1).finished();
  qp.e_rhs = Eigen::VectorXd::Constant(1, 2);
  qp.c = Eigen::Matrix2d::Identity();
  qp.c_rhs = Eigen::Vector2d(0, 1);
  ConstrainedLsqSolver solver;
  EXPECT_EQ(SolveQp(&solver, qp).result.status, LsqStatus::kInfeasible);
  // An inequality parallel to the equality: 2 x1 + 2 x2 <= 3 contradicts x1 + x2 = 2 ...
  qp.c = (Eigen::MatrixXd(1, 2) << 2, 2).finished();
  qp.c_rhs = Eigen::VectorXd::Constant(1, 3);
  Solved s = SolveQp(&solver, qp);
  EXPECT_EQ(s.result.status, LsqStatus::kInfeasible);
  EXPECT_EQ(s.result.reason, "an inequality in the span of the equalities cannot hold");
  // ... and 2 x1 + 2 x2 <= 4 holds with equality everywhere on it.
  qp.c_rhs(0) = 4;
  s = SolveQp(&solver, qp);
  EXPECT_EQ(s.result.status, LsqStatus::kOk);
  EXPECT_NEAR(s.x(0), 1, 1e-15);
  EXPECT_NEAR(s.x(1), 1, 1e-15);
  EXPECT_EQ(s.mu(0), 0.0);
}

TEST(ConstrainedLsq, InconsistentAndRedundantEqualities) {
  Qp qp = Make(Eigen::Matrix3d::Identity(), Eigen::Vector3d(1, 2, 3));
  qp.e = (Eigen::MatrixXd(2, 3) << 1, 1, 0, 2, 2, 0).finished();
  qp.e_rhs = Eigen::Vector2d(1, 3);
  ConstrainedLsqSolver solver;
  Solved s = SolveQp(&solver, qp);
  EXPECT_EQ(s.result.status, LsqStatus::kInfeasible);
  EXPECT_EQ(s.result.reason, "the equalities contradict each other");
  // Consistent: the redundant row is dropped. min 0.5|x|^2 - g.x on x1 + x2 = 1: x = (0, 1, 3).
  qp.e_rhs = Eigen::Vector2d(1, 2);
  s = SolveQp(&solver, qp);
  EXPECT_EQ(s.result.status, LsqStatus::kOk);
  EXPECT_EQ(s.result.free_dimensions, 2);
  EXPECT_NEAR(s.x(0), 0, 1e-15);
  EXPECT_NEAR(s.x(1), 1, 1e-15);
  EXPECT_NEAR(s.x(2), 3, 1e-15);
  EXPECT_LT(Residuals(qp, s).Worst(), kKktTolerance);
}

TEST(ConstrainedLsq, InvalidInput) {
  ConstrainedLsqSolver solver;
  Qp qp = Make(Eigen::Matrix2d::Identity(), Eigen::Vector2d(1, 1));
  for (int which = 0; which < 3; ++which) {
    Qp bad = qp;
    if (which == 0) bad.h(0, 1) = kNaN;
    if (which == 1) bad.g(1) = std::numeric_limits<double>::infinity();
    if (which == 2) {
      bad.c = (Eigen::MatrixXd(1, 2) << 1, kNaN).finished();
      bad.c_rhs = Eigen::VectorXd::Zero(1);
    }
    const Solved s = SolveQp(&solver, bad);
    EXPECT_EQ(s.result.status, LsqStatus::kInvalid) << which;
    EXPECT_EQ(s.result.reason, "the problem holds a non-finite value") << which;
    EXPECT_TRUE(s.x.isZero(0)) << which;
  }
  Qp indefinite = Make((Eigen::Matrix2d() << 1, 2, 2, 1).finished(), Eigen::Vector2d(1, 0));
  EXPECT_EQ(SolveQp(&solver, indefinite).result.status, LsqStatus::kInvalid);
  Qp negative = Make((Eigen::Matrix2d() << -1, 0, 0, 1).finished(), Eigen::Vector2d(1, 0));
  EXPECT_EQ(SolveQp(&solver, negative).result.status, LsqStatus::kInvalid);
  Eigen::VectorXd x3(3);
  EXPECT_EQ(solver.Solve(qp.View(), x3).status, LsqStatus::kInvalid);
  Qp mismatch = qp;
  mismatch.e = Eigen::MatrixXd::Ones(1, 2);
  mismatch.e_rhs = Eigen::VectorXd::Zero(2);
  EXPECT_EQ(SolveQp(&solver, mismatch).result.status, LsqStatus::kInvalid);
  EXPECT_THROW(ConstrainedLsqSolver bad(ConstrainedLsqOptions{0.0, 0}), InvalidArgument);
  EXPECT_THROW(ConstrainedLsqSolver bad(ConstrainedLsqOptions{1e-9, -1}), InvalidArgument);
}

TEST(ConstrainedLsq, IterationLimit) {
  // Unconstrained optimum (1, 1, 1) behind three bounds x_i <= 0: at least three iterations.
  Qp qp = Make(Eigen::Matrix3d::Identity(), Eigen::Vector3d(1, 1, 1));
  qp.c = Eigen::Matrix3d::Identity() + 0.1 * Eigen::Matrix3d::Ones();
  qp.c_rhs = Eigen::Vector3d::Zero();
  ConstrainedLsqSolver limited(ConstrainedLsqOptions{1e-9, 2});
  const Solved s = SolveQp(&limited, qp);
  EXPECT_EQ(s.result.status, LsqStatus::kIterationLimit);
  EXPECT_LE((qp.c * s.x - qp.c_rhs).maxCoeff(), 1e-15);  // feasible
  ConstrainedLsqSolver solver;
  const Solved t = SolveQp(&solver, qp);
  EXPECT_EQ(t.result.status, LsqStatus::kOk);
  EXPECT_GT(t.result.iterations, 2);
  EXPECT_LT(Residuals(qp, t).Worst(), kKktTolerance);
}

TEST(ConstrainedLsq, DegenerateInequalities) {
  ConstrainedLsqSolver solver;
  // Duplicate rows, both binding: x = (0, 1) for min 0.5|x - (1, 1)|^2 with x1 <= 0 twice.
  Qp dup = Make(Eigen::Matrix2d::Identity(), Eigen::Vector2d(1, 1));
  dup.c = (Eigen::Matrix2d() << 1, 0, 1, 0).finished();
  dup.c_rhs = Eigen::Vector2d(0, 0);
  Solved s = SolveQp(&solver, dup);
  EXPECT_EQ(s.result.status, LsqStatus::kOk);
  EXPECT_NEAR(s.x(0), 0, 1e-15);
  EXPECT_NEAR(s.x(1), 1, 1e-15);
  EXPECT_NEAR(s.mu.sum(), 1, 1e-14);
  EXPECT_EQ(s.result.active_inequalities, 1);
  EXPECT_LT(Residuals(dup, s).Worst(), kKktTolerance);
  // A bound tight at the unconstrained optimum: x1 <= 1 at x = (1, 1), multiplier 0.
  dup.c_rhs = Eigen::Vector2d(1, 1);
  s = SolveQp(&solver, dup);
  EXPECT_NEAR(s.x(0), 1, 1e-15);
  EXPECT_NEAR(s.mu.norm(), 0, 1e-14);
  // Singular H (x2 unobserved) and a bound on the unobserved direction: x2 >= 1 forces x2 = 1.
  Qp singular = Make((Eigen::Matrix2d() << 1, 0, 0, 0).finished(), Eigen::Vector2d(1, 0));
  singular.c = (Eigen::MatrixXd(1, 2) << 0, -1).finished();
  singular.c_rhs = Eigen::VectorXd::Constant(1, -1);
  s = SolveQp(&solver, singular);
  EXPECT_EQ(s.result.status, LsqStatus::kOk);
  EXPECT_NEAR(s.x(0), 1, 1e-15);
  EXPECT_NEAR(s.x(1), 1, 1e-15);
  // x2 <= 5 does not force anything: minimum norm puts x2 at 0.
  singular.c(0, 1) = 1;
  singular.c_rhs(0) = 5;
  s = SolveQp(&solver, singular);
  EXPECT_NEAR(s.x(1), 0, 1e-15);
  // x1 + x2 <= 0 with x1 = 1 optimal: the least x2 that holds is -1, multiplier 0.
  singular.c = (Eigen::MatrixXd(1, 2) << 1, 1).finished();
  singular.c_rhs(0) = 0;
  s = SolveQp(&solver, singular);
  EXPECT_NEAR(s.x(0), 1, 1e-14);
  EXPECT_NEAR(s.x(1), -1, 1e-14);
  EXPECT_LT(Residuals(singular, s).Worst(), kKktTolerance);
  // A start far from the feasible set, where only phase 1 finds a point, then a null direction:
  // x2 >= 3 and x2 <= 4 with x2 unobserved: x2 = 3, the point of least norm.
  singular.c = (Eigen::MatrixXd(2, 2) << 0, -1, 0, 1).finished();
  singular.c_rhs = Eigen::Vector2d(-3, 4);
  s = SolveQp(&solver, singular);
  EXPECT_NEAR(s.x(0), 1, 1e-14);
  EXPECT_NEAR(s.x(1), 3, 1e-14);
}

// The direction-only constraint (eq. 4.30): diag(c) alpha <= 0 with c_i = -sign(K_i) keeps each
// component on the side the manipulator moved.
TEST(ConstrainedLsq, DirectionOnlyConstraint) {
  Qp qp = Make(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.5, -0.2, 0.3));
  const Eigen::Vector3d kinematics(1.0, 1.0, -1.0);
  qp.c = Eigen::Matrix3d::Zero();
  for (int i = 0; i < 3; ++i) qp.c(i, i) = kinematics(i) >= 0 ? -1.0 : 1.0;
  qp.c_rhs = Eigen::Vector3d::Zero();
  ConstrainedLsqSolver solver;
  const Solved s = SolveQp(&solver, qp);
  EXPECT_EQ(s.result.status, LsqStatus::kOk);
  EXPECT_NEAR(s.x(0), 0.5, 1e-15);
  EXPECT_NEAR(s.x(1), 0.0, 1e-15);  // would move against the manipulator
  EXPECT_NEAR(s.x(2), 0.0, 1e-15);
  EXPECT_EQ(s.result.active_inequalities, 2);
  EXPECT_LT(Residuals(qp, s).Worst(), kKktTolerance);
}

// Units of 1e-9 and 1 side by side: the scaling keeps both exact.
TEST(ConstrainedLsq, MixedScales) {
  const Eigen::Vector2d sigma(1e-9, 1.0);
  Eigen::Matrix2d j;
  j << 1, 0.5, 0.3, 1;
  j = j * sigma.cwiseInverse().asDiagonal();
  const Eigen::Vector2d truth(3e-9, -0.7);
  Qp qp = Make(j.transpose() * j, j.transpose() * (j * truth));
  ConstrainedLsqSolver solver;
  Solved s = SolveQp(&solver, qp);
  EXPECT_NEAR(s.x(0) / truth(0), 1, 1e-13);
  EXPECT_NEAR(s.x(1) / truth(1), 1, 1e-13);
  // Bound the small unknown at 2e-9.
  qp.c = (Eigen::MatrixXd(1, 2) << 1, 0).finished();
  qp.c_rhs = Eigen::VectorXd::Constant(1, 2e-9);
  s = SolveQp(&solver, qp);
  EXPECT_NEAR(s.x(0) / 2e-9, 1, 1e-13);
  EXPECT_LT(Residuals(qp, s).Worst(), kKktTolerance);
}

// An unknown H does not see (H_ii = 0) is scaled by its constraint rows: its entry no larger than
// the row's observed part, else unit largest entry. The minimum norm is taken in that metric.
TEST(ConstrainedLsq, UnobservedScale) {
  ConstrainedLsqSolver solver;
  Qp qp = Make(Eigen::Vector3d(1, 0, 0).asDiagonal(), Eigen::Vector3d(1, 0, 0));
  qp.e = (Eigen::MatrixXd(2, 3) << 1, 1e6, 0, 0, 1, 1e3).finished();
  qp.e_rhs = Eigen::Vector2d(2, 1);
  Solved s = SolveQp(&solver, qp);
  ASSERT_EQ(s.result.status, LsqStatus::kOk);
  EXPECT_DOUBLE_EQ(s.d(0), 1.0);
  EXPECT_DOUBLE_EQ(s.d(1), 1e-6);  // row 0: observed part 1, entry 1e6
  EXPECT_DOUBLE_EQ(s.d(2), 1e-3);  // row 1 has no observed part: 1 / its largest entry
  // Row 1 alone: x2 + 1e3 x3 = 1 with D = (1, 1, 1e-3) is u2 + u3 = 1; least |u|: u2 = u3 = 1/2.
  qp.e = qp.e.bottomRows(1).eval();
  qp.e_rhs = qp.e_rhs.tail(1).eval();
  s = SolveQp(&solver, qp);
  ASSERT_EQ(s.result.status, LsqStatus::kOk);
  EXPECT_DOUBLE_EQ(s.d(1), 1.0);
  EXPECT_DOUBLE_EQ(s.d(2), 1e-3);
  EXPECT_NEAR(s.x(0), 1, 1e-15);
  EXPECT_NEAR(s.x(1), 0.5, 1e-15);
  EXPECT_NEAR(s.x(2), 5e-4, 1e-18);
}

// The tracker's optical-axis solve (Tracker::Iterate, eq. 4.22): alpha = N PseudoInverse(N^T H N)
// N^T g with N the null space of c Ad(H) from an SVD. Rows from a parallel camera see no motion
// along the optical axis, so H alone is singular; the equality row removes that direction.
// The body-frame rotation columns carry the pose's 1 cm lever arm (the adjoint), which makes the
// reduced problem's condition number about 5e6: two correct solves then agree to about 1e-9
// relative, not to roundoff, and the one with the smaller reduced residual is the better one.
TEST(ConstrainedLsq, OpticalAxisMatchesTrackerNullSpaceSolve) {
  std::mt19937 rng(42);
  ConstrainedLsqSolver solver;
  solver.Reserve(6, 1, 0);
  for (int trial = 0; trial < 50; ++trial) {
    SE3::Tangent pose_log;
    for (int i = 0; i < 6; ++i) pose_log(i) = Uniform(rng, -0.5, 0.5);
    pose_log.head<3>() *= 1e-4;
    const SE3 camera_from_model = SE3(SO3::Exp(pose_log.tail<3>()), Eigen::Vector3d(pose_log(0), pose_log(1), 0.01));
    // Body-frame rows: image-plane normal n (px/m for translation, radius-sized lever for
    // rotation), mapped by the adjoint; column 2 of the camera-frame row (z) is zero.
    const double px_per_m = 1.0 / 0.2e-6, radius_m = 20e-6;
    const int m = 200;
    Eigen::MatrixXd j(m, 6);
    Eigen::VectorXd dist(m);
    for (int i = 0; i < m; ++i) {
      const double angle = Uniform(rng, 0, 2 * M_PI);
      const Eigen::Vector3d normal(std::cos(angle), std::sin(angle), 0.0);
      const Eigen::Vector3d point = radius_m * Eigen::Vector3d(Uniform(rng, -1, 1), Uniform(rng, -1, 1), Uniform(rng, -1, 1));
      Eigen::Matrix<double, 1, 6> row_camera;
      row_camera.head<3>() = px_per_m * normal.transpose();
      row_camera.tail<3>() = px_per_m * point.cross(normal).transpose();
      j.row(i) = row_camera * camera_from_model.Adjoint();
      dist(i) = Uniform(rng, -1, 1);
    }
    NormalEquations<6> ne;
    for (int i = 0; i < m; ++i) ne.Add(j.row(i), dist(i), 1.0);
    const Eigen::Matrix<double, 1, 6> c = camera_from_model.Adjoint().row(2);
    Eigen::JacobiSVD<Eigen::Matrix<double, 1, 6>> svd(c, Eigen::ComputeFullV);
    const Eigen::Matrix<double, 6, 5> null = svd.matrixV().rightCols<5>();
    const Eigen::Matrix<double, 5, 5> h5 = null.transpose() * ne.jtwj * null;
    const Eigen::Matrix<double, 6, 1> tracker = null * (PseudoInverse<5>(h5) * (null.transpose() * ne.jtwd));

    Qp qp = Make(ne.jtwj, ne.jtwd);
    qp.e = c;
    qp.e_rhs = Eigen::VectorXd::Zero(1);
    const Solved s = SolveQp(&solver, qp);
    ASSERT_EQ(s.result.status, LsqStatus::kOk) << s.result.reason;
    EXPECT_EQ(s.result.free_dimensions, 5);
    EXPECT_EQ(s.result.reduced_rank, 5);
    const Eigen::VectorXd& d = s.d;
    EXPECT_LT((s.x - tracker).cwiseQuotient(d).norm(), 1e-7 * tracker.cwiseQuotient(d).norm()) << trial;
    EXPECT_LE((null.transpose() * (ne.jtwj * s.x - ne.jtwd)).norm(),
              (null.transpose() * (ne.jtwj * tracker - ne.jtwd)).norm()) << trial;
    EXPECT_LT(std::abs(c.dot(s.x)), 1e-12 * c.cwiseAbs().dot(s.x.cwiseAbs()));
    EXPECT_LT(Residuals(qp, s).Worst(), kKktTolerance);
    // Covariance support: Z (Z^T H Z)^+ Z^T equals the tracker's N PseudoInverse(N^T H N) N^T.
    const Eigen::MatrixXd z = solver.free_basis();
    ASSERT_EQ(z.cols(), 5);
    const Eigen::MatrixXd zhz = z.transpose() * ne.jtwj * z;
    const Eigen::MatrixXd cov = z * zhz.completeOrthogonalDecomposition().pseudoInverse() * z.transpose();
    const Eigen::Matrix<double, 6, 6> tracker_cov = null * PseudoInverse<5>(h5) * null.transpose();
    EXPECT_LT((cov - tracker_cov).norm(), 1e-8 * tracker_cov.norm()) << trial;

    // Without the constraint H is singular (rank 5): the minimum-norm step of PseudoInverse<6>.
    const Solved free = SolveQp(&solver, Make(ne.jtwj, ne.jtwd));
    const Eigen::Matrix<double, 6, 1> pinv = PseudoInverse<6>(ne.jtwj) * ne.jtwd;
    EXPECT_EQ(free.result.reduced_rank, 5);
    EXPECT_LT((free.x - pinv).cwiseQuotient(d).norm(), 1e-8 * pinv.cwiseQuotient(d).norm()) << trial;
  }
}

}  // namespace
}  // namespace semvis
