#include "semvis/track/leverage.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>
#include <vector>

namespace semvis {
namespace {

// h_ii from the explicit hat matrix A (A^T A)^+ A^T, A = W^1/2 J B (the m x m reference).
std::vector<double> ReferenceLeverage(const std::vector<JacobianRow>& rows, const std::vector<double>& w,
                                      const Eigen::MatrixXd& basis) {
  const int m = static_cast<int>(rows.size());
  Eigen::MatrixXd a(m, basis.cols());
  for (int i = 0; i < m; ++i) a.row(i) = std::sqrt(w[i]) * rows[i] * basis;
  const Eigen::MatrixXd hat = a * a.completeOrthogonalDecomposition().pseudoInverse();
  std::vector<double> h(m);
  for (int i = 0; i < m; ++i) h[i] = hat(i, i);
  return h;
}

TEST(LeverageQr, MatchesTheHatMatrixOnRandomScaledProblems) {
  std::mt19937 rng(7);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.0, 2.0);
  LeverageQr qr;
  for (int trial = 0; trial < 200; ++trial) {
    const int m = 7 + trial % 40;
    const int k = 1 + trial % 6;
    // Columns of very different scale, as translations (1e-6 m) and rotations.
    Eigen::Matrix<double, 1, 6> scale;
    scale << 1e6, 1e6, 1e4, 1.0, 1.0, 30.0;
    std::vector<JacobianRow> rows(m);
    std::vector<double> w(m);
    for (int i = 0; i < m; ++i) {
      for (int c = 0; c < 6; ++c) rows[i](c) = normal(rng) * scale(c);
      w[i] = i % 9 == 0 ? 0.0 : uniform(rng);
    }
    Eigen::MatrixXd basis = Eigen::MatrixXd::Identity(6, 6).leftCols(k);
    if (trial % 3 == 0) basis = Eigen::MatrixXd::Random(6, k);  // a general basis
    std::vector<double> h(m);
    const int rank = qr.Compute(rows, w, basis, h);
    const std::vector<double> expected = ReferenceLeverage(rows, w, basis);
    EXPECT_EQ(rank, k);
    double sum = 0.0;
    for (int i = 0; i < m; ++i) {
      EXPECT_NEAR(h[i], expected[i], 1e-9) << "trial " << trial << " row " << i;
      EXPECT_GE(h[i], -1e-12);
      EXPECT_LE(h[i], 1.0 + 1e-12);
      if (w[i] == 0.0) {
        EXPECT_EQ(h[i], 0.0);
      }
      sum += h[i];
    }
    EXPECT_NEAR(sum, rank, 1e-9);  // trace of a projector
  }
}

TEST(LeverageQr, RankDeficientColumnsAreDropped) {
  // Column 2 is 3 x column 0 and column 5 is zero: rank 4, leverage sums to 4.
  std::mt19937 rng(3);
  std::normal_distribution<double> normal;
  const int m = 30;
  std::vector<JacobianRow> rows(m);
  for (auto& r : rows) {
    for (int c = 0; c < 6; ++c) r(c) = normal(rng);
    r(2) = 3.0 * r(0);
    r(5) = 0.0;
  }
  std::vector<double> w(m, 1.0), h(m);
  LeverageQr qr;
  EXPECT_EQ(qr.Compute(rows, w, Eigen::MatrixXd::Identity(6, 6), h), 4);
  const std::vector<double> expected = ReferenceLeverage(rows, w, Eigen::MatrixXd::Identity(6, 6));
  double sum = 0.0;
  for (int i = 0; i < m; ++i) {
    EXPECT_NEAR(h[i], expected[i], 1e-9);
    sum += h[i];
  }
  EXPECT_NEAR(sum, 4.0, 1e-9);
}

TEST(LeverageQr, TheOnlyRowsThatPinADirectionHaveHighLeverage) {
  // 100 rows see x only; 4 rows also see y: those 4 share the y direction (h ~ 1/4 + x part).
  std::vector<JacobianRow> rows(104, JacobianRow::Zero());
  for (int i = 0; i < 100; ++i) rows[i](0) = 1.0;
  for (int i = 100; i < 104; ++i) {
    rows[i](0) = 0.3;
    rows[i](1) = 1.0;
  }
  std::vector<double> w(104, 1.0), h(104);
  LeverageQr qr;
  EXPECT_EQ(qr.Compute(rows, w, Eigen::MatrixXd::Identity(6, 6), h), 2);
  const double cut = HighLeverageThreshold(2, 104);
  for (int i = 0; i < 100; ++i) EXPECT_LT(h[i], cut);
  for (int i = 100; i < 104; ++i) {
    EXPECT_GT(h[i], 0.25 - 1e-9);
    EXPECT_GT(h[i], cut);
  }
}

}  // namespace
}  // namespace semvis
