// Weighted least squares for the pose update alpha (thesis eq. 4.11, 4.13):
// minimise sum_i w_i (J_i alpha - d_i)^2 over the N generator coefficients.
//
// Rows are accumulated into the N x N normal matrix (fixed size, allocation-free). The solve
// scales columns to unit diagonal first (translations in metres and rotations in radians differ
// by orders of magnitude) and then uses an SVD with a relative singular-value cut-off, so a
// rank-deficient J (eq. 4.11 remark: e.g. motion along the optical axis under parallel
// projection) gives the minimum-norm update instead of garbage.
#pragma once

#include <Eigen/Core>
#include <Eigen/SVD>
#include <cmath>

namespace semvis {

template <int N>
struct NormalEquations {
  using Matrix = Eigen::Matrix<double, N, N>;
  using Vector = Eigen::Matrix<double, N, 1>;
  using Row = Eigen::Matrix<double, 1, N>;

  Matrix jtwj = Matrix::Zero();
  Vector jtwd = Vector::Zero();
  double dtwd = 0.0;
  double weight_sum = 0.0;
  int rows = 0;

  void Clear() { *this = NormalEquations(); }
  void Add(const Row& j, double d, double w) {
    jtwj.noalias() += w * j.transpose() * j;
    jtwd.noalias() += (w * d) * j.transpose();
    dtwd += w * d * d;
    weight_sum += w;
    ++rows;
  }
};

struct SolveSummary {
  int rank = 0;
  double weighted_residual_variance = 0.0;  // r^T W r / (sum w) after the step, px^2
  int prior_directions = 0;  // eigendirections where the weak-direction prior outweighs the data
};

// Pseudo-inverse of the column-scaled normal matrix; singular values below
// `relative_cutoff` times the largest are treated as zero.
template <int N>
Eigen::Matrix<double, N, N> PseudoInverse(const Eigen::Matrix<double, N, N>& a,
                                          int* rank = nullptr, double relative_cutoff = 1e-9) {
  Eigen::Matrix<double, N, 1> scale;
  for (int i = 0; i < N; ++i) scale(i) = a(i, i) > 0 ? 1.0 / std::sqrt(a(i, i)) : 0.0;
  const Eigen::Matrix<double, N, N> scaled = scale.asDiagonal() * a * scale.asDiagonal();
  Eigen::JacobiSVD<Eigen::Matrix<double, N, N>> svd(scaled, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& s = svd.singularValues();
  Eigen::Matrix<double, N, 1> inv = Eigen::Matrix<double, N, 1>::Zero();
  int r = 0;
  for (int i = 0; i < N; ++i) {
    if (s(0) > 0 && s(i) > relative_cutoff * s(0)) {
      inv(i) = 1.0 / s(i);
      ++r;
    }
  }
  if (rank) *rank = r;
  return scale.asDiagonal() * (svd.matrixV() * inv.asDiagonal() * svd.matrixU().transpose()) *
         scale.asDiagonal();
}

// Solves for alpha; returns false when no row carries weight.
template <int N>
bool Solve(const NormalEquations<N>& ne, Eigen::Matrix<double, N, 1>* alpha, SolveSummary* summary) {
  if (ne.rows == 0 || ne.weight_sum <= 0.0) return false;
  int rank = 0;
  const Eigen::Matrix<double, N, N> inv = PseudoInverse<N>(ne.jtwj, &rank);
  *alpha = inv * ne.jtwd;
  if (summary) {
    summary->rank = rank;
    // r^T W r = d^T W d - 2 a^T J^T W d + a^T J^T W J a
    const double rtwr = ne.dtwd - 2.0 * alpha->dot(ne.jtwd) + alpha->dot(ne.jtwj * *alpha);
    summary->weighted_residual_variance = std::max(0.0, rtwr) / ne.weight_sum;
  }
  return rank > 0;
}

}  // namespace semvis
